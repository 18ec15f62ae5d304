"""What every report module shares: the generated blocks of RESULTS.md and README.md, the
readers of shipped evaluation files, and the table-cell formats.

A block is everything between a ``<!-- NAME: begin -->`` and its ``end`` marker; the prose
around it is hand-written and left as it is. Each report module (one per experiment file in
``experiments/``) declares its :class:`Block` s; :func:`retinakit.report.report` prints, writes
(``--write``, also drawing their figures) or checks (``--check``: the committed files must be
byte for byte what the shipped files give) them all.
"""

from __future__ import annotations

import difflib
import json
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retinakit.errors import ConfigError

#: The repository this package is part of: the report reads its shipped files (results/,
#: model_cards/) and writes its RESULTS.md and README.md.
ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
RESULTS_MD = ROOT / "RESULTS.md"
README_MD = ROOT / "README.md"
FIGURES = ROOT / "docs" / "results"
#: While :func:`reading_run` holds: a run's out_dir whose ``results/`` mirrors the shipped
#: layout (an experiment's stages write each artifact at its reference's path there).
_RUN_ROOT: Path | None = None


def source(path: str | Path) -> Path:
    """The file the report reads for the shipped ``path``: under :func:`reading_run`, the
    run's own file at the same place where it made one, else the shipped file."""
    path = Path(path)
    if _RUN_ROOT is not None:
        try:
            inside = path.resolve().relative_to(ROOT)
        except ValueError:
            return path
        made = _RUN_ROOT / inside
        if made.exists():
            return made
    return path


def source_glob(folder: Path, pattern: str) -> list[Path]:
    """The files matching ``pattern`` in the shipped ``folder`` and, under
    :func:`reading_run`, in the run's copy of it (each name once, the run's preferred)."""
    names = {p.name for p in folder.glob(pattern)}
    if _RUN_ROOT is not None:
        names |= {p.name for p in source(folder).glob(pattern)}
    return [source(folder / name) for name in sorted(names)]


@contextmanager
def reading_run(root: str | Path | None) -> Iterator[None]:
    """Read a run's artifacts where it made them (``root``: its out_dir; None: the shipped
    files only), the shipped files for the rest."""
    global _RUN_ROOT
    before, _RUN_ROOT = _RUN_ROOT, None if root is None else Path(root).resolve()
    try:
        yield
    finally:
        _RUN_ROOT = before


@dataclass(frozen=True)
class Block:
    """One generated block: ``name`` gives its markers, ``markdown()`` its text without them,
    ``figure()`` (``--write`` only) draws the figures it shows; ``target``: the file it is in,
    relative to :data:`ROOT`."""

    name: str
    markdown: Callable[[], str]
    figure: Callable[[], object] | None = None
    target: str = "RESULTS.md"

    @property
    def begin(self) -> str:
        return f"<!-- {self.name}: begin -->"

    @property
    def end(self) -> str:
        return f"<!-- {self.name}: end -->"

    def text(self) -> str:
        """The block as the shipped files give it, markers included (an empty block: the
        markers alone)."""
        content = self.markdown().strip("\n")
        return f"{self.begin}\n\n{content}\n\n{self.end}" if content else \
            f"{self.begin}\n{self.end}"


def made_by(experiment: str, also: str = "") -> str:
    """The line under every generated table naming the experiment file that makes its
    artifacts (``also``: what else it reads, e.g. a shipped probe)."""
    extra = f"; {also}" if also else ""
    return (f"*Made by `retinakit run experiments/{experiment}`{extra}; this block is written "
            "by `retinakit report`.*")


def _pattern(begin: str, end: str) -> re.Pattern[str]:
    return re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)


def current_block(path: Path, begin: str, end: str) -> str:
    """The block as ``path`` has it now (ConfigError when its markers are missing)."""
    found = _pattern(begin, end).search(path.read_text())
    if not found:
        raise ConfigError(f"{path}: no '{begin}' ... '{end}' block")
    return found.group(0)


def replace_block(path: Path, begin: str, end: str, text: str) -> bool:
    """Put ``text`` (which starts with ``begin`` and ends with ``end``) in place of that block;
    whether the file changed."""
    old = path.read_text()
    current_block(path, begin, end)
    new = _pattern(begin, end).sub(lambda _: text, old)
    if new != old:
        path.write_text(new)
    return new != old


def block_diff(path: Path, begin: str, end: str, text: str) -> str:
    """The unified diff from ``path``'s block to ``text``; empty when they are the same."""
    old = current_block(path, begin, end)
    if old == text:
        return ""
    return "\n".join(difflib.unified_diff(old.splitlines(), text.splitlines(), path.name,
                                          "from the shipped files", lineterm="", n=0))


def reward_cell(m: dict | None) -> str:
    """An episode reward as every table gives it: mean ± std, or "(not run)"."""
    return "(not run)" if m is None else f"{m['mean_reward']:.3f} ± {m['std_reward']:.3f}"


def entry(metrics: dict, group: str | None) -> dict | None:
    """The metrics of one entry of a comma-list evaluation (``group``), or all of them."""
    if group is None:
        return metrics
    for row in metrics.get("by_group", []):
        if row["object"] == group:
            return row
    return metrics if metrics.get("object") == group else None


def evaluation_metrics(path: Path, group: str | None = None) -> dict | None:
    """An evaluation's metrics (of ``group``, an entry of a comma-list run), or None where it
    was not run."""
    found = read_evaluation(path)
    return None if found is None else entry(found["metrics"], group)


def read_evaluation(path: Path, eccentricity: bool = False,
                    history: bool = False) -> dict[str, Any] | None:
    """An evaluation artifact's ``metrics``, ``config`` and ``id`` (with ``eccentricity``, its
    error-by-eccentricity table: ``edges``, ``count``, ``mean_error_uv``, ``mean_error_px``;
    with ``history``, the model's training ``history`` where recorded), or None where it was
    not run."""
    import h5py

    path = source(path)
    if not path.exists():
        return None
    with h5py.File(path, "r") as fh:
        out = {"metrics": json.loads(fh.attrs["metrics"]), "config": json.loads(fh.attrs["config"]),
               "id": str(fh.attrs["id"])}
        if eccentricity and "eccentricity" in fh:
            out["eccentricity"] = {k: fh["eccentricity"][k][()].tolist()
                                   for k in ("edges", "count", "mean_error_uv", "mean_error_px")}
        if history and "history" in fh:
            out["history"] = {k: fh["history"][k][()].tolist() for k in fh["history"]}
    return out


def round1_part(round2: dict, round1: dict) -> dict | None:
    """A round-2 network's metrics on the images its round-1 network was tested on (metrics
    dicts of their evaluations): round 2's data merges round 1's first, so that is the first
    input's part of its held-out set (``by_source``), where its count matches; else None."""
    part = (round2.get("by_source") or [None])[0]
    return part if part is not None and part["n"] == round1["n"] else None


def saccade_px(config: dict, metrics: dict) -> int:
    """The spacing of an agent evaluation's fixation grid (``evaluate --saccade``, a fraction of
    the image height) in camera pixels."""
    return round(config["saccade"] * metrics["image_height"])


def plot_validation_loss(ax: Any, history: dict[str, list[float]], **style: Any) -> Any:
    """A model's validation loss by epoch on ``ax`` (matplotlib), with a dot at the first epoch
    of each lower learning rate, so that where a run dropped its rate, and whether it had
    converged, can be seen. Returns the line."""
    import numpy as np

    epoch, val, lr = (np.asarray(history[k], float) for k in ("epoch", "val_loss", "lr"))
    (line,) = ax.plot(epoch, val, **style)
    dropped = np.flatnonzero(lr[1:] < lr[:-1]) + 1
    ax.plot(epoch[dropped], val[dropped], "o", color=line.get_color(), markersize=5)
    return line

"""Replace a generated block of RESULTS.md: the shared step of the ``results_*_tables.py`` scripts.

A block is everything between a ``<!-- NAME tables: begin -->`` and its ``end`` marker; the prose
around it is hand-written and left as it is. Every tables script takes the same arguments
(:func:`main`): none prints the block, ``--write`` puts it into RESULTS.md (and draws its
figures), ``--check`` exits 1 when RESULTS.md's block differs from what the shipped files give
(`make results-tables` writes them all; tests/test_results_tables.py checks them all).
"""

from __future__ import annotations

import difflib
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

RESULTS_MD = Path(__file__).resolve().parents[1] / "RESULTS.md"


def _pattern(begin: str, end: str) -> re.Pattern[str]:
    return re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)


def current_block(results: Path, begin: str, end: str) -> str:
    """The block as RESULTS.md has it now."""
    found = _pattern(begin, end).search(results.read_text())
    if not found:
        raise SystemExit(f"{results}: no '{begin}' ... '{end}' block")
    return found.group(0)


def write_block(results: Path, begin: str, end: str, text: str) -> None:
    """Put ``text`` (which starts with ``begin`` and ends with ``end``) in place of that block."""
    old = results.read_text()
    current_block(results, begin, end)
    results.write_text(_pattern(begin, end).sub(lambda _: text, old))
    print(f"wrote the tables into {results}")


def main(argv: list[str], markdown: Callable[[], str], begin: str, end: str,
         figure: Callable[[], object] | None = None, results: Path = RESULTS_MD) -> None:
    """Print, ``--write`` or ``--check`` the block ``markdown()`` makes."""
    text = markdown()
    if "--check" in argv:
        old = current_block(results, begin, end)
        if old != text:
            diff = difflib.unified_diff(old.splitlines(), text.splitlines(), "RESULTS.md",
                                        "from the shipped files", lineterm="", n=0)
            print("\n".join(diff))
            sys.exit(f"{results.name}: the '{begin}' block is not what the shipped files give; "
                     "run `make results-tables`")
        print(f"{results.name}: '{begin}' block up to date")
    elif "--write" in argv:
        write_block(results, begin, end, text)
        if figure is not None:
            figure()
    else:
        print(text)


def read_evaluation(path: Path, eccentricity: bool = False,
                    history: bool = False) -> dict[str, Any] | None:
    """An evaluation artifact's ``metrics``, ``config`` and ``id`` (with ``eccentricity``, its
    error-by-eccentricity table: ``edges``, ``count``, ``mean_error_uv``, ``mean_error_px``;
    with ``history``, the model's training ``history`` where recorded), or None where it was
    not run."""
    import h5py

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

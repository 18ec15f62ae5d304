"""The zoo shipped in ``model_cards/``: reference models with their cards and small checkpoints.

``model_cards/zoo.json`` lists the entries: name, kind, description, the checkpoint and card files
(relative to ``model_cards/``) and headline metrics read from evaluation artifacts. Everything is
in the repository, so listing and fetching work offline. :func:`add_model` (``retinakit zoo
add``, used by the pipelines) copies an artifact into the zoo without its resumable checkpoint
state, writes its card and records its headline metrics.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py

from retinakit.artifacts import ArtifactInfo, copy_compressed, read_info
from retinakit.config import require
from retinakit.errors import ConfigError
from retinakit.integrity import seal
from retinakit.zoo.cards import (
    card_sections,
    model_card,
    parent_chain,
    parent_summary,
    recorded_parent_summaries,
    std_key,
)
from retinakit.zoo.replay import keep_replay_section

#: The zoo folder of a source checkout (``model_cards/`` next to the package).
ZOO_DIR = Path(__file__).resolve().parents[2] / "model_cards"
INDEX = "zoo.json"

#: Metrics shown by ``zoo list``, per kind, in order (the first that exist).
HEADLINE = {
    "vision_model": ("mae", "mean_error_px", "mse"),
    "agent": ("mean_reward", "success_rate", "mean_moves_needed", "final_error_px_mean"),
}
#: Groups left out of zoo copies: resumable training state, not needed to use the model.
_DROP = ("checkpoint", "replay_buffer")


@dataclass
class ZooEntry:
    """One model of the zoo."""

    name: str
    kind: str
    description: str
    checkpoint: str
    card: str
    artifact_id: str
    metrics: dict[str, Any] = field(default_factory=dict)


def zoo_dir(root: str | os.PathLike | None = None) -> Path:
    """The zoo folder: ``root``, $RETINAKIT_ZOO, or the repository's ``model_cards/``."""
    return Path(root or os.environ.get("RETINAKIT_ZOO") or ZOO_DIR)


def list_models(root: str | os.PathLike | None = None) -> list[ZooEntry]:
    """The zoo's entries (empty when it has none yet)."""
    index = zoo_dir(root) / INDEX
    if not index.exists():
        return []
    return [ZooEntry(**entry) for entry in json.loads(index.read_text())["models"]]


def model_file(spec: str | os.PathLike, what: str = "model",
               root: str | os.PathLike | None = None) -> Path:
    """A model file: ``spec`` itself when it is a file, else the checkpoint of the zoo model of
    that name; ConfigError (one line, naming ``what`` and the zoo's models) for neither."""
    path = Path(spec).expanduser()
    if path.is_file():
        return path
    entries = {e.name: e for e in list_models(root)}
    if str(spec) not in entries:
        known = ", ".join(sorted(entries)) or "none"
        raise ConfigError(f"{what} {str(spec)!r}: no such file, and not a zoo model (known: "
                          f"{known})")
    return zoo_dir(root) / entries[str(spec)].checkpoint


def get_model(
    name: str, out: str | os.PathLike, root: str | os.PathLike | None = None
) -> list[Path]:
    """Copy a zoo model's checkpoint and card into ``out`` as ``NAME.h5`` and ``NAME.md`` (so
    several models share a folder without one card replacing another); returns the paths.

    The checkpoint is all a user needs: a vision model carries its retina."""
    entries = {e.name: e for e in list_models(root)}
    if name not in entries:
        known = ", ".join(sorted(entries)) or "none"
        raise ConfigError(f"no model {name!r} in the zoo (known: {known})")
    entry = entries[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for rel, dst in ((entry.checkpoint, out / f"{name}.h5"), (entry.card, out / f"{name}.md")):
        shutil.copyfile(zoo_dir(root) / rel, dst)
        written.append(dst)
    return written


def _slim_copy(src: Path, dst: Path) -> None:
    """Copy an artifact without its resumable-training groups (same root attributes), its
    unfiltered datasets compressed (the same values in fewer bytes)."""
    tmp = dst.with_name(dst.name + ".partial")
    with h5py.File(src, "r") as fin, h5py.File(tmp, "w") as fout:
        for key, value in fin.attrs.items():
            fout.attrs[key] = value
        for name in fin:
            if name not in _DROP:
                copy_compressed(fin[name], fout, name)
    os.replace(tmp, dst)


def headline_metrics(kind: str, evaluations: list[Path]) -> dict[str, Any]:
    """The first evaluation's headline metrics (with their ``_std`` where recorded)."""
    for path in evaluations:
        with h5py.File(path, "r") as fh:
            metrics = json.loads(fh.attrs.get("metrics", "{}"))
        picked = {}
        for key in HEADLINE[kind]:
            if key in metrics:
                picked[key] = metrics[key]
                std = std_key(metrics, key)
                if std is not None:
                    picked[f"{key}_std"] = metrics[std]
        return picked
    return {}


def _carry_retina(artifact: Path, checkpoint: Path, retina: str | os.PathLike | None) -> None:
    """Make a retina vision model's zoo copy self-contained: it carries its retina (the one
    given, else the one it records); ConfigError when neither is available."""
    from retinakit.vision.api import load
    from retinakit.vision.store import write_retina

    model = load(artifact, retina=retina)
    if model.transform != "retina" or (model.carries_retina and retina is None):
        return
    path = model.retina_path
    if path is None or not Path(path).is_file():
        raise ConfigError(
            f"{artifact}: the retina its training data was converted with "
            f"({path or 'not recorded'}) is not available, and a zoo model must carry it; pass "
            "--retina RETINA.h5"
        )
    with h5py.File(checkpoint, "a") as fh:
        write_retina(fh, path)


def _record_parent_summaries(info: ArtifactInfo, checkpoint: Path) -> None:
    """Keep in the zoo copy what its card shows of each parent (``parent_summaries``), so that
    a card made again after the training data is gone (a new machine, a clean clone) still says
    what the model learnt from; summaries the artifact already carries are kept."""
    summaries = recorded_parent_summaries(info)
    for record, parent in parent_chain(info):
        if parent is not None:
            summaries[record["id"]] = parent_summary(parent)
    with h5py.File(checkpoint, "a") as fh:
        fh.attrs["parent_summaries"] = json.dumps(summaries)


def _best_snapshot_note(checkpoint: Path, description: str) -> str:
    """``description`` and a sentence saying which snapshot the zoo copy's agent is."""
    with h5py.File(checkpoint, "r") as fh:
        seed = int(fh.attrs.get("primary_seed", 0))
        group = fh[f"agents/seed_{seed}"]
        step, reward = int(group.attrs["snapshot_step"]), float(group.attrs["eval_reward"])
    note = (f"Its agent: seed {seed}'s best snapshot ({step:,} steps, noiseless evaluation "
            f"{reward:.3f}; SB3 EvalCallback's best_model), not the agent at the end of "
            "training.")
    text = description.rstrip()
    if text and not text.endswith("."):
        text += "."
    return f"{text} {note}".strip()


def add_model(
    name: str,
    artifact: str | os.PathLike,
    evaluations: list[str | os.PathLike] = (),
    description: str = "",
    root: str | os.PathLike | None = None,
    retina: str | os.PathLike | None = None,
    with_training_state: bool = False,
    snapshot: str = "final",
) -> ZooEntry:
    """Put a model into the zoo: slim checkpoint, generated card, index entry (replacing one).

    An agent is copied inference-only (:func:`retinakit.agent.artifact.slim_copy`: what acting
    needs, a few MB) unless ``with_training_state`` (every seed's whole SB3 model).
    ``snapshot="best"``: the copy's agent is the primary seed's best noiseless-evaluation
    snapshot (SB3 EvalCallback's ``best_model``), and the card says so after the description.

    A vision model on retina images carries its retina into the zoo (``retina``: the retina
    artifact to carry when the recorded one is not available, e.g. rebuilt with ``retinakit
    retina build`` from the same shipped tessellation)."""
    artifact = Path(artifact)
    info = read_info(artifact, ("vision_model", "agent"))
    folder = zoo_dir(root) / name
    folder.mkdir(parents=True, exist_ok=True)
    checkpoint = folder / f"{name}.h5"
    card_text = description  # the card's opening: the description, and which snapshot
    require(snapshot == "final" or (info.kind == "agent" and not with_training_state),
            "snapshot best: an agent's inference-only copy only (not with --with-training-state)")
    if info.kind == "agent" and not with_training_state:
        from retinakit.agent.artifact import slim_copy

        slim_copy(artifact, checkpoint, snapshot=snapshot)
        if snapshot == "best":
            card_text = _best_snapshot_note(checkpoint, description)
    else:
        _slim_copy(artifact, checkpoint)
    if info.kind == "vision_model":
        _carry_retina(artifact, checkpoint, retina)
    _record_parent_summaries(info, checkpoint)
    with h5py.File(checkpoint, "a") as fh:  # what the zoo copy holds now, checksummed
        seal(fh)
    card = folder / "README.md"
    evals = [Path(p) for p in evaluations]
    model_card(artifact, evals, name=name, out=card, description=card_text)
    keep_replay_section(card, name, info.kind)
    entry = ZooEntry(
        name=name,
        kind=info.kind,
        description=description,
        checkpoint=str(checkpoint.relative_to(zoo_dir(root))),
        card=str(card.relative_to(zoo_dir(root))),
        artifact_id=info.id,
        metrics=headline_metrics(info.kind, evals),
    )
    entries = {e.name: e for e in list_models(root)}
    entries[name] = entry
    index = zoo_dir(root) / INDEX
    index.write_text(
        json.dumps(
            {"models": [asdict(e) for e in sorted(entries.values(), key=lambda e: e.name)]},
            indent=2,
        )
        + "\n"
    )
    return entry


def refresh_card(name: str, root: str | os.PathLike | None = None) -> Path:
    """Make zoo entry ``name``'s card again with this code, from its checkpoint; returns the
    card.

    What the checkpoint cannot say again is kept from the card: its "Evaluation" (the
    evaluation artifacts are not shipped), "Compute" (an inference-only agent keeps one seed's
    wall time of several), "Training data" where the checkpoint records no summary of a parent
    (zoo entries added before ``parent_summaries``), and its "Replay" section."""
    entries = {e.name: e for e in list_models(root)}
    if name not in entries:
        raise ConfigError(f"no model {name!r} in the zoo (known: {', '.join(sorted(entries))})")
    entry = entries[name]
    card = zoo_dir(root) / entry.card
    checkpoint = zoo_dir(root) / entry.checkpoint
    old = card_sections(card.read_text()) if card.exists() else {}
    info = read_info(checkpoint)
    recorded = recorded_parent_summaries(info)
    keep = ["Evaluation", "Compute"]
    if any(record.get("id") not in recorded for record in info.parents):
        keep.append("Training data")
    with h5py.File(checkpoint, "r") as fh:
        best = fh.attrs.get("snapshot") == "best"
    text = _best_snapshot_note(checkpoint, entry.description) if best else entry.description
    model_card(checkpoint, name=name, out=card, description=text,
               kept_sections={k: old[k] for k in keep if k in old})
    keep_replay_section(card, name, entry.kind)
    return card

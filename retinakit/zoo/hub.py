"""Zoo models as Hugging Face model repositories: ``retinakit zoo push`` and ``zoo get``.

:func:`push_model` writes a folder laid out like a model on the Hub (upload it with ``hf upload``
or ``git``)::

    README.md          the retinakit card under metadata made by huggingface_hub's card helpers
                       (library_name, license, tags, model-index with the card's evaluation, and
                       ``retinakit``: the checkpoint's name, sha256, kind and artifact id)
    results.json       mean_reward, std_reward, is_deterministic, n_eval_episodes, eval_datetime
                       (agents; a vision model: its metrics, n_eval_images, eval_datetime)
    config.yml         the resolved config the artifact records
    model.safetensors  the network's weights (an agent: its actor with the normaliser folded in,
                       and a features agent's ResNet under ``vision.``), for tools without retinakit
    NAME.h5            the retinakit artifact itself: what ``zoo get`` loads (it carries what
                       safetensors cannot: the retina, the configs, the normaliser's clip)
    replay.mp4         where the zoo entry has one (and its other pictures)

:func:`fetch_model` loads such a folder, or a repo id at a pinned revision through
``huggingface_hub.hf_hub_download``, and checks the checkpoint's sha256 against the card's.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retinakit.artifacts import file_sha256, read_info
from retinakit.errors import ConfigError

#: The files of a pushed folder besides the checkpoint.
CARD, RESULTS, CONFIG, WEIGHTS = "README.md", "results.json", "config.yml", "model.safetensors"
#: Media of a zoo entry copied along when present (replay video, pictures).
MEDIA_SUFFIXES = (".mp4", ".png", ".gif")
#: The model-index metrics, per kind, in order (those the evaluation has).
INDEX_METRICS = {
    "agent": ("mean_reward", "success_rate", "mean_moves_needed", "final_error_px_mean"),
    "vision_model": ("mae", "mean_error_px", "mse"),
}
_TASK = {"agent": "reinforcement-learning", "vision_model": "keypoint-detection"}
_EVAL_LINE = re.compile(r"evaluation artifact `([0-9a-f]+)` \(([^,]+), ([^)]+)\)")
_PROTOCOL = re.compile(r"Protocol: `(\{.*\})`")


def _hub() -> Any:
    try:
        import huggingface_hub
    except ImportError:
        raise ConfigError(
            "zoo push/get of a Hub folder needs huggingface_hub: pip install 'retinakit[hub]'"
        ) from None
    return huggingface_hub


@dataclass
class Evaluation:
    """What a card says of the evaluation its figures come from."""

    artifact_id: str
    file: str
    created_utc: str
    protocol: dict[str, Any]
    metrics: dict[str, Any]


def card_evaluation(card: str, metrics: dict[str, Any]) -> Evaluation | None:
    """The card's first evaluation (the one whose figures the zoo publishes, ``metrics``: the
    zoo entry's exact values, where the card shows them rounded); None without one."""
    found = _EVAL_LINE.search(card)
    if found is None:
        return None
    protocol = _PROTOCOL.search(card, found.end())
    shown: dict[str, Any] = {}  # the card's table: rounded, so only what ``metrics`` lacks
    table = card[protocol.end() if protocol else found.end():].split("\n\n", 2)
    for line in (table[1] if len(table) > 1 else "").splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 2 and re.fullmatch(r"\w+", cells[0]):
            try:
                shown[cells[0]] = int(cells[1])
            except ValueError:
                continue
    return Evaluation(found.group(1), found.group(2), found.group(3),
                      json.loads(protocol.group(1)) if protocol else {}, {**shown, **metrics})


def _results(kind: str, evaluation: Evaluation | None) -> dict[str, Any]:
    if evaluation is None:
        return {}
    m = evaluation.metrics
    if kind == "agent":
        return {
            "mean_reward": m.get("mean_reward"),
            "std_reward": m.get("mean_reward_std", m.get("std_reward")),
            # the cards' Table V runs the actor without exploration noise
            "is_deterministic": True,
            "n_eval_episodes": evaluation.protocol.get("episodes"),
            "eval_datetime": evaluation.created_utc,
            "eval_seed": evaluation.protocol.get("seed"),
            "evaluation_id": evaluation.artifact_id,
            **{k: m[k] for k in INDEX_METRICS["agent"][1:] if k in m},
        }
    return {**{k: v for k, v in m.items() if not isinstance(v, (list, dict))},
            "n_eval_images": m.get("n"), "eval_datetime": evaluation.created_utc,
            "evaluation_id": evaluation.artifact_id}


def _card_data(name: str, kind: str, evaluation: Evaluation | None, tags: list[str],
               meta: dict[str, Any]) -> Any:
    hub = _hub()
    results = []
    if evaluation is not None:
        env = "retinakit/HandEye-v0" if kind == "agent" else "retinakit cortical images"
        dataset = (f"Table V: {evaluation.protocol.get('episodes')} episodes, seed "
                   f"{evaluation.protocol.get('seed')}, object {evaluation.protocol.get('object')}"
                   if kind == "agent" else Path(str(evaluation.protocol.get("data", ""))).name
                   or "held-out images")
        std = evaluation.metrics.get("mean_reward_std", evaluation.metrics.get("std_reward"))
        for key in INDEX_METRICS[kind]:
            value = evaluation.metrics.get(key)
            if not isinstance(value, (int, float)):
                continue
            shown: Any = float(value)
            if key == "mean_reward" and isinstance(std, (int, float)):
                # the RL zoo's "X +/- Y", which the Hub's RL leaderboards read (exact in
                # results.json)
                shown = f"{value:.4g} +/- {std:.4g}"
            results.append(hub.EvalResult(
                task_type=_TASK[kind], dataset_type=env, dataset_name=dataset,
                metric_type=key, metric_name=key, metric_value=shown))
    return hub.ModelCardData(
        library_name="retinakit", license="mit", tags=tags, model_name=name,
        eval_results=results or None, retinakit=meta,
    )


def _card_body(card: str) -> tuple[str, list[str]]:
    """The retinakit card without its front matter, and the tags that front matter gave."""
    tags: list[str] = []
    if card.startswith("---\n"):
        end = card.index("\n---\n", 4)
        front = card[4:end]
        found = re.search(r"^tags: \[(.*)\]$", front, re.M)
        if found:
            tags = [t.strip() for t in found.group(1).split(",") if t.strip()]
        card = card[end + 5:]
    return card.lstrip("\n"), tags


def _weights(checkpoint: Path, kind: str) -> dict[str, Any]:
    """The tensors model.safetensors holds (contiguous fp32/bool CPU tensors)."""
    import torch

    if kind == "agent":
        from retinakit.agent.actor import actor_module

        module, _ = actor_module(checkpoint)
        tensors = dict(module.state_dict())
        from retinakit.agent.artifact import embedded_vision_id

        if embedded_vision_id(checkpoint) is not None:
            import tempfile

            from retinakit.agent.artifact import agent_vision_path
            from retinakit.vision import load

            with tempfile.TemporaryDirectory() as cache:
                vision = load(agent_vision_path(checkpoint, cache=cache))
                tensors.update({f"vision.{k}": v for k, v in vision.net.state_dict().items()})
    else:
        from retinakit.vision import load

        tensors = dict(load(checkpoint).net.state_dict())
    return {k: v.detach().to("cpu").contiguous() if v.dtype != torch.bfloat16 else
            v.detach().float().contiguous() for k, v in tensors.items()}


@dataclass
class PushResult:
    """The folder written and its files."""

    folder: Path
    files: list[Path]


def push_model(
    model: str,
    to: str | os.PathLike,
    root: str | os.PathLike | None = None,
    evaluations: list[str | os.PathLike] = (),
    with_training_state: bool = False,
) -> PushResult:
    """Write ``model`` (a zoo name, or a vision_model/agent artifact file) as a Hugging Face
    model repository folder ``to`` (created; its files replaced). An artifact file's card is
    generated with ``evaluations``; an agent file goes in inference-only unless
    ``with_training_state``."""
    import yaml
    from safetensors.torch import save_file

    from retinakit.zoo.cards import model_card
    from retinakit.zoo.export import user_permissions
    from retinakit.zoo.registry import list_models, zoo_dir

    hub = _hub()
    entries = {e.name: e for e in list_models(root)}
    to = Path(to)
    to.mkdir(parents=True, exist_ok=True)
    media: list[Path] = []
    if model in entries:
        entry = entries[model]
        name, kind = entry.name, entry.kind
        source = zoo_dir(root) / entry.checkpoint
        card_path = zoo_dir(root) / entry.card
        card = card_path.read_text()
        evaluation = card_evaluation(card, entry.metrics)
        media = sorted(p for p in card_path.parent.iterdir() if p.suffix in MEDIA_SUFFIXES)
        checkpoint = to / f"{name}.h5"
        shutil.copyfile(source, checkpoint)
    elif Path(model).is_file():
        source = Path(model)
        info = read_info(source, ("vision_model", "agent"))
        name, kind = source.stem, info.kind
        checkpoint = to / f"{name}.h5"
        if kind == "agent" and not with_training_state:
            from retinakit.agent.artifact import slim_copy

            slim_copy(source, checkpoint)
        else:
            shutil.copyfile(source, checkpoint)
        evals = [Path(p) for p in evaluations]
        card = model_card(source, evals, name=name)
        evaluation = None
        if evals:
            ev = read_info(evals[0], "evaluation")
            evaluation = Evaluation(ev.id, evals[0].name, ev.created_utc, dict(ev.config),
                                    _eval_metrics(evals[0]))
    else:
        known = ", ".join(sorted(entries)) or "none"
        raise ConfigError(f"{model}: neither a zoo model (known: {known}) nor an artifact file")

    info = read_info(checkpoint, ("vision_model", "agent"))
    body, tags = _card_body(card)
    meta = {"checkpoint": checkpoint.name, "sha256": file_sha256(checkpoint), "kind": kind,
            "artifact_id": info.id}
    data = _card_data(name, kind, evaluation, tags, meta)
    hub.ModelCard(f"---\n{data.to_yaml()}\n---\n\n{body}").save(to / CARD)
    (to / RESULTS).write_text(json.dumps(_results(kind, evaluation), indent=2) + "\n")
    (to / CONFIG).write_text(yaml.safe_dump(info.config, sort_keys=True))
    save_file(_weights(checkpoint, kind), str(to / WEIGHTS),
              metadata={"format": "pt", "library": "retinakit", "kind": kind,
                        "artifact_id": info.id, "checkpoint": checkpoint.name})
    user_permissions(to / WEIGHTS)  # safetensors writes through a private temporary file
    for path in media:
        shutil.copyfile(path, to / path.name)
    files = [to / CARD, to / RESULTS, to / CONFIG, to / WEIGHTS, checkpoint]
    return PushResult(to, files + [to / p.name for p in media])


def _eval_metrics(path: Path) -> dict[str, Any]:
    import h5py

    with h5py.File(path, "r") as fh:
        return json.loads(fh.attrs.get("metrics", "{}"))


def _read_meta(card_path: Path) -> dict[str, Any]:
    hub = _hub()
    meta = hub.metadata_load(card_path) or {}
    found = meta.get("retinakit")
    if not isinstance(found, dict) or "checkpoint" not in found or "sha256" not in found:
        raise ConfigError(
            f"{card_path}: not a retinakit model card (no retinakit.checkpoint/sha256 in its "
            "metadata; write one with `retinakit zoo push`)")
    return found


def _check_sha(path: Path, expected: str, where: str) -> None:
    got = file_sha256(path)
    if got != expected:
        raise ConfigError(
            f"{path}: sha256 {got[:12]}... differs from the {expected[:12]}... {where} records "
            "(a changed or partly downloaded file)")


def fetch_model(
    source: str, out: str | os.PathLike, revision: str | None = None,
    cache_dir: str | os.PathLike | None = None,
) -> list[Path]:
    """Copy a pushed model into ``out`` as ``NAME.h5`` and ``NAME.md``: ``source`` is a folder
    :func:`push_model` wrote, or a Hub repo id (``owner/name``, with a pinned ``revision``),
    downloaded with ``hf_hub_download``; the checkpoint's sha256 must match the card's."""
    out = Path(out)
    folder = Path(source)
    if folder.is_dir():
        card = folder / CARD
        if not card.is_file():
            raise ConfigError(f"{folder}: no {CARD} (not a folder written by `zoo push`)")
        meta = _read_meta(card)
        checkpoint = folder / meta["checkpoint"]
        if not checkpoint.is_file():
            raise ConfigError(f"{folder}: the card names {meta['checkpoint']}, which is missing")
    else:
        if not re.fullmatch(r"[\w.-]+/[\w.-]+", source):
            raise ConfigError(
                f"{source}: not a zoo model, a pushed folder or a Hub repo id (owner/name)")
        if not revision:
            raise ConfigError(
                f"{source}: a Hub repo needs --revision (a commit hash), so what is loaded is "
                "what was checked")
        card, checkpoint, meta = _download(source, revision, cache_dir)
    _check_sha(checkpoint, meta["sha256"], "its card")
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(meta["checkpoint"]).stem
    written = [out / f"{stem}.h5", out / f"{stem}.md"]
    shutil.copyfile(checkpoint, written[0])
    shutil.copyfile(card, written[1])
    return written


def _download(repo: str, revision: str, cache_dir: str | os.PathLike | None
              ) -> tuple[Path, Path, dict[str, Any]]:
    hub = _hub()

    def get(filename: str) -> Path:
        try:
            return Path(hub.hf_hub_download(repo, filename, revision=revision,
                                            cache_dir=cache_dir, library_name="retinakit"))
        except Exception as err:  # offline, unknown repo or revision, HTTP errors: one line
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ConfigError(
                f"cannot fetch {filename} of {repo}@{revision} from the Hugging Face Hub "
                f"({type(err).__name__}: {reason[:160]}); with no network use a shipped model "
                "(retinakit zoo list) or a folder written by `zoo push`") from None

    card = get(CARD)
    meta = _read_meta(card)
    return card, get(meta["checkpoint"]), meta

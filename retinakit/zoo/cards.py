"""Model cards generated from artifacts (never hand-edited numbers).

A card follows the Hugging Face model-card layout: YAML front matter, then model details,
intended use and limits, how to get started, training data, training procedure, evaluation,
compute, how to reproduce, citation. Every figure in it is read from the model artifact, its
parents (the datasets it was trained on) and the ``evaluation`` artifacts given.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import h5py

from retinakit.artifacts import (
    RESUMED_SOFTWARE_ATTR,
    ArtifactInfo,
    locate_parent,
    open_artifact,
    read_info,
)
from retinakit.errors import ArtifactError

CITATION = """@inproceedings{boyd2020retina,
  author    = {Boyd, Lewis and Popovic, Vladimir and Siebert, J. Paul},
  title     = {Deep Reinforcement Learning Control of Hand-Eye Coordination with a Software Retina},
  booktitle = {International Joint Conference on Neural Networks (IJCNN)},
  year      = {2020}
}"""

#: Config fields of each training stage that its CLI takes as options, in the order shown.
_OPTIONS = {
    "vision_model": (
        "arch",
        "epochs",
        "batch_size",
        "lr",
        "lr_patience",
        "min_lr",
        "val_fraction",
        "split_by",
        "limit",
        "precision",
        "init_from",
        "seed",
    ),
    "agent": (
        "algo",
        "state",
        "locator",
        "steps",
        "seeds",
        "eval_every",
        "eval_episodes",
        "learning_starts",
        "width",
        "height",
    ),
}
_COMMANDS = {"vision_model": "train-vision", "agent": "train-agent"}
#: The zoo agent a vision model's card runs it with (as a locator) in "How to get started".
LOCATOR_AGENT = "ddpg_dynamics"
#: What "How to get started" runs a model on: the Table V protocol, fewer episodes.
GET_STARTED_EPISODES = 50
#: The object set a model trained on randomised objects is shown on: objects it never saw.
UNSEEN_OBJECTS = "random-test"


def portable(value: Any) -> Any:
    """``value`` with every absolute path in it (strings, lists, dicts) cut to its file name: a
    card travels (the zoo, a Hub repo) and names no folder of the machine that made it."""
    if isinstance(value, str):
        return re.split(r"[\\/]", value.rstrip("/\\"))[-1] if _ABSOLUTE.match(value) else value
    if isinstance(value, (list, tuple)):
        return [portable(v) for v in value]
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    return value


#: An absolute path: POSIX, a home folder, or a Windows drive.
_ABSOLUTE = re.compile(r"(/|~/|[A-Za-z]:[\\/])")


def _attrs(path: Path) -> dict[str, Any]:
    with open_artifact(path) as fh:
        out = {}
        for key, value in fh.attrs.items():
            out[key] = value.item() if hasattr(value, "item") else value
        if "rows_done" not in out:
            for name in ("images", "cortical"):
                if isinstance(fh.get(name), h5py.Dataset):
                    out["rows"] = int(fh[name].shape[0])
        return out


def reproduce_command(info: ArtifactInfo, out: str | None = None) -> str:
    """The ``retinakit`` command that makes this artifact again from its parents."""
    command = _COMMANDS.get(info.kind)
    if command is None:
        raise ArtifactError(f"{info.path}: no training command makes a '{info.kind}' artifact")
    parts = ["retinakit", command]
    config = portable(info.config)
    if info.kind == "vision_model":  # its data: the first parent (the path is not config)
        data = info.parents[0].get("path") if info.parents else None
        parts.append(Path(data).name if data else "cortical.h5")
    if info.kind == "agent" and config.get("vision"):
        parts += ["--vision", str(config["vision"])]
    for key in _OPTIONS[info.kind]:
        value = config.get(key)
        # Unset options are left to their defaults; the seed is always spelled out.
        if value in (None, "", 0) and key not in ("seed", "seeds"):
            continue
        if value is not None:
            if isinstance(value, (list, tuple)):
                value = ",".join(map(str, value))
            parts += [f"--{key.replace('_', '-')}", str(value)]
    parts += ["--out", out or Path(config.get("out") or info.path.name).name]
    return " ".join(parts)


def parent_chain(info: ArtifactInfo) -> list[tuple[dict[str, Any], ArtifactInfo | None]]:
    """Each parent record with its decoded info when the file is still there (or beside the
    artifact, when the run folder moved)."""
    chain = []
    for record in info.parents:
        path = locate_parent(record, Path(info.path).parent)
        try:
            chain.append((record, None if path is None else read_info(path)))
        except ArtifactError:
            chain.append((record, None))
    return chain


def _fmt(value: Any) -> str:
    value = portable(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, dict)):
        return "`" + json.dumps(value) + "`"
    return str(value)


def _table(rows: list[tuple[str, Any]], head: tuple[str, str] = ("field", "value")) -> str:
    lines = [f"| {head[0]} | {head[1]} |", "| --- | --- |"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in rows]
    return "\n".join(lines)


def std_key(metrics: dict[str, Any], key: str) -> str | None:
    """The key of ``key``'s standard deviation: ``X_std``, or ``std_Y`` for ``mean_Y``."""
    for candidate in (
        f"{key}_std",
        key.replace("mean_", "std_", 1) if key.startswith("mean_") else None,
    ):
        if candidate and candidate in metrics:
            return candidate
    return None


def _metrics_rows(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """Scalar metrics, with a mean and its standard deviation shown together as mean ± std."""
    stds = {std_key(metrics, k) for k in metrics} - {None}
    rows = []
    for key in sorted(metrics):
        value = metrics[key]
        if key in stds or not isinstance(value, (int, float)):
            continue
        std = metrics.get(std_key(metrics, key) or "")
        rows.append(
            (key, f"{value:.4g} ± {std:.4g}" if isinstance(std, (int, float)) else _fmt(value))
        )
    for row in metrics.get("by_source", []):  # a merged dataset: each input's held-out part
        name = Path(str(row.get("input", row.get("source")))).name
        rows += [(f"{key} ({name})", _fmt(row[key])) for key in ("n", "mae", "mean_error_px")
                 if key in row]
    for row in metrics.get("by_group", []):  # an agent on several objects: each on its own
        rows.append((f"mean_reward ({row['object']})",
                     f"{row['mean_reward']:.4g} ± {row['std_reward']:.4g}"))
        rows.append((f"success_rate ({row['object']})", _fmt(row["success_rate"])))
    for key, value in sorted(metrics.get("two_objects", {}).items()):
        rows.append((f"two objects: {key}", _fmt(value)))
    return rows


#: A card's evaluation protocol line (what :func:`_evaluation_section` writes).
_PROTOCOL = re.compile(r"^Protocol: `(\{.*\})`$", re.M)
#: A card's sections: heading, body (up to the next section, or the card's last line).
_SECTIONS = re.compile(r"^## ([^\n]+)\n(.*?)(?=^## |^Generated by retinakit|\Z)", re.S | re.M)
#: An absolute path in prose or JSON: after a space, quote, backtick or bracket.
_ABSOLUTE_IN_TEXT = re.compile(r"""(?<=[\s"'`(\[=])(?:/|~/|[A-Za-z]:[\\/])[^\s"'`)\],]+""")


def portable_text(text: str) -> str:
    """``text`` with every absolute path in it cut to its file name (see :func:`portable`)."""
    return _ABSOLUTE_IN_TEXT.sub(lambda m: portable(m.group(0)), text)


def card_sections(card: str) -> dict[str, str]:
    """A card's sections: heading -> body."""
    return {m.group(1).strip(): m.group(2) for m in _SECTIONS.finditer(card)}


def _evaluation_section(paths: list[Path]) -> str:
    if not paths:
        return "No evaluation artifact was given when this card was generated."
    parts = []
    for path in paths:
        info = read_info(path, "evaluation")
        attrs = _attrs(path)
        metrics = json.loads(attrs.get("metrics", "{}"))
        protocol = {k: v for k, v in info.config.items() if k not in ("out", "figures", "video")}
        parts.append(
            f"**{attrs.get('subject', 'evaluation')}** — evaluation artifact `{info.id}` "
            f"({path.name}, {info.created_utc})\n\n"
            f"Protocol: `{json.dumps(portable(protocol), sort_keys=True)}`\n\n"
            + _table(_metrics_rows(metrics), ("metric", "value"))
        )
    return "\n\n".join(parts)


def _details(info: ArtifactInfo, attrs: dict[str, Any]) -> list[tuple[str, Any]]:
    keys = (
        "architecture",
        "n_parameters",
        "feature_dim",
        "transform",
        "cortical_height",
        "cortical_width",
        "image_width",
        "image_height",
        "best_epoch",
        "best_val_loss",
        "epochs_done",
        "stop_reason",
        "n_train",
        "n_test",
        "state",
        "state_dim",
        "timesteps",
        "device",
    )
    rows: list[tuple[str, Any]] = [
        ("artifact kind", info.kind),
        ("artifact id", info.id),
        ("schema version", info.schema_version),
        ("created (UTC)", info.created_utc),
        ("seed", info.seed),
    ]
    rows += [(k, attrs[k]) for k in keys if k in attrs]
    rows.append(("retinakit", info.software.get("retinakit")))
    rows.append(("git commit", info.software.get("git_commit")))
    resumed = json.loads(attrs.get(RESUMED_SOFTWARE_ATTR, "[]"))
    if resumed:  # an interrupted run that went on under other code
        rows.append(("resumed under git commit", ", ".join(
            f"{r.get('git_commit')} ({r.get('utc')})" for r in resumed)))
    return rows


def _wall_time_s(path: Path, attrs: dict[str, Any]) -> float | None:
    for key in ("wall_time_s", "train_seconds"):
        if key in attrs:
            return float(attrs[key])
    with open_artifact(path) as fh:
        if "history/seconds" in fh:  # vision models: seconds per epoch
            return float(fh["history/seconds"][:].sum())
        if "agents" in fh:  # agents: wall time per trained seed
            return float(sum(float(g.attrs.get("wall_s", 0.0)) for g in fh["agents"].values()))
    return None


def parent_summary(parent: ArtifactInfo) -> dict[str, Any]:
    """What a model card shows of a parent artifact: the generation settings that say what its
    data is (objects, randomisation, camera, retina, rows), not where it was written."""
    summary = {
        k: v
        for k, v in parent.config.items()
        if k
        in (
            "n",
            "seed",
            "width",
            "height",
            "renderer",
            "object",
            "nodes",
            "scale",
            "episode_length",
            "source",
            "image_width",
            "image_height",
            "policy_fraction",
            "policy_noise_sigma",
            "randomise",
            "table",
            "colour",
        )
        and v not in (None, "default", [])
    }
    if parent.config.get("policy"):  # guided episodes: name the agent, not its path
        summary["policy"] = Path(str(parent.config["policy"])).name
    if parent.config.get("inputs"):  # made by `retinakit merge`
        summary["merged"] = [Path(str(p)).name for p in parent.config["inputs"]]
    rows = _attrs(parent.path).get("rows_done", _attrs(parent.path).get("rows"))
    if rows is not None:
        summary["rows"] = rows
    return summary


def recorded_parent_summaries(info: ArtifactInfo) -> dict[str, dict[str, Any]]:
    """The parents' summaries a zoo checkpoint recorded when it was added (``parent_summaries``:
    JSON, parent id -> :func:`parent_summary`), for cards made again where the data is gone."""
    return json.loads(info.attrs.get("parent_summaries", "{}"))


def _data_configs(chain: list[tuple[dict[str, Any], ArtifactInfo | None]],
                  recorded: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The configs of the datasets a model was trained on that say which objects they show
    (or their ``recorded`` summaries where the files are gone)."""
    configs = [parent.config if parent is not None else recorded.get(record.get("id"), {})
               for record, parent in chain
               if (parent.kind if parent is not None else record.get("kind"))
               in ("images", "cortical")]
    return [c for c in configs if "object" in c]


def training_objects(chain: list[tuple[dict[str, Any], ArtifactInfo | None]],
                     recorded: dict[str, dict[str, Any]]) -> str:
    """The object spec (``evaluate --object``) a vision model is for: objects it never saw
    (:data:`UNSEEN_OBJECTS`) when it was trained on randomised objects, else the objects its
    data showed (the cube by default)."""
    configs = _data_configs(chain, recorded)
    if any("objects" in (c.get("randomise") or ()) for c in configs):
        return UNSEEN_OBJECTS
    return ",".join(sorted({str(c["object"]) for c in configs})) or "cube"


def _objects_seen(chain: list[tuple[dict[str, Any], ArtifactInfo | None]],
                  recorded: dict[str, dict[str, Any]]) -> str:
    """What the training data showed, from the configs of the datasets it was collected with
    (or their ``recorded`` summaries where the files are gone)."""
    configs = _data_configs(chain, recorded)
    if not configs:
        return "one object class (by default a blue cube)"
    factors = sorted({f for c in configs for f in c.get("randomise") or ()})
    objects = sorted({str(c["object"]) for c in configs})
    if "objects" in factors and objects == ["cube"]:
        objects = ["the train pool (primitives + random-train)"]
    text = "objects drawn from " + ", ".join(objects) if factors or len(objects) > 1 else (
        "one object class (" + objects[0] + ")")
    if factors:
        text += " with domain randomisation (" + ", ".join(factors) + ")"
    return text


def locator_settings(protocols: list[dict[str, Any]]) -> dict[str, Any]:
    """How a vision model is meant to be looked through as a locator: the fixations (and their
    spacing) of the first agent evaluation that used it with more than one (the zoo's any-object
    and 50k models are published with 25), else none."""
    from dataclasses import fields

    from retinakit.agent.evaluate import EvaluateAgentConfig

    saccade = next(f.default for f in fields(EvaluateAgentConfig) if f.name == "saccade")
    for protocol in protocols:
        if protocol.get("locator") == "vision" and (protocol.get("fixations") or 1) > 1:
            settings = {"fixations": protocol["fixations"]}
            if protocol.get("saccade", saccade) != saccade:
                settings["saccade"] = protocol["saccade"]
            return settings
    return {}


def _get_started(info: ArtifactInfo, attrs: dict[str, Any], name: str, objects: str,
                 locator: dict[str, Any]) -> str:
    """The card's first commands: the model run on what it is for. A vision model steers the
    zoo's dynamics agent as its locator, on the objects it is for, at its camera size; an agent
    runs the Table V protocol on the object it was trained on."""
    episodes = f"--episodes {GET_STARTED_EPISODES} --steps 5"
    if info.kind == "vision_model":
        size = ""
        if attrs.get("image_width") and attrs.get("image_height"):
            size = f" --width {attrs['image_width']} --height {attrs['image_height']}"
        looks = "".join(f" --{key} {value}" for key, value in locator.items())
        camera = ("" if attrs.get("transform") != "retina" else """
uv = model.predict_images(camera_uint8)            # (B, H, W, 3) camera images, through the
                                                   # retina the model carries""")
        return f"""```bash
retinakit zoo get {name} --out models/
retinakit zoo get {LOCATOR_AGENT} --out models/    # the agent this model steers as a locator
retinakit evaluate models/{LOCATOR_AGENT}.h5 --locator vision \\
    --vision models/{name}.h5{size} \\
    --object {objects}{looks} {episodes}
retinakit export models/{name}.h5 --format torchscript --out exported/
```

```python
import retinakit.vision as rv
model = rv.load("models/{name}.h5")
uv = model.predict_cortical(cortical_uint8)        # (B, Hc, Wc, 3) -> (B, 2) in [-1, 1]{camera}
features = model.features_cortical(cortical_uint8)  # (B, feature_dim)
```"""
    config = info.config
    target = f" --object {config.get('object') or 'cube'}"
    locator_option = ""
    dynamics = config.get("state", "dynamics") == "dynamics"
    if dynamics and config.get("locator") not in (None, "oracle"):
        locator_option = f" --locator {config['locator']}"
    return f"""```bash
retinakit zoo get {name} --out models/
retinakit evaluate models/{name}.h5{target}{locator_option} {episodes}
retinakit export models/{name}.h5 --format onnx --out exported/
```

```python
import retinakit.agent as ra
agent = ra.load("models/{name}.h5")
action, _ = agent.predict(state, deterministic=True)
```"""


_INTENDED = {
    "vision_model": (
        "Predicts the normalised image position (u, v) of the target object, or gives a feature "
        "vector, from a cortical image made by the software retina (or, for the downscaled "
        "baseline, from a plainly resized camera image). Intended for research on retina-based "
        "vision for hand-eye coordination in the retinakit simulator.",
        "Trained on simulated images of {objects} on a table seen from a downward camera; expect "
        "it to fail on real images, other scenes, other camera geometries and cortical images "
        "from a different retina or scale (refused by the loader).",
    ),
    "agent": (
        "A policy (DDPG, or TD3 / SAC where the reproduce command says --algo) that moves the "
        "end effector in x/y to centre the wrist camera over the "
        "object, from the state it was trained on (dynamics [u, v, x, y] or ResNet features "
        "+ x, y).",
        "Trained in simulation with teleported arm motion; the action scale (0.26 m, 0.40 m) and "
        "the clamp around the object are part of the environment it expects.",
    ),
}


def model_card(
    model_path: str | os.PathLike,
    evaluations: list[str | os.PathLike] = (),
    *,
    name: str | None = None,
    out: str | os.PathLike | None = None,
    description: str = "",
    kept_sections: dict[str, str] | None = None,
) -> str:
    """Markdown model card of a ``vision_model`` or ``agent`` artifact (written to ``out``);
    ``description`` (the zoo entry's: what it is and how to use it) opens it.

    ``kept_sections``: heading -> body of an earlier card's sections ("Evaluation", "Training
    data", "Compute": :func:`card_sections`), used instead of what this card would say, when a
    card is made again where the files behind them are gone (the evaluation artifacts, the
    training data, the seeds an inference-only zoo copy dropped)."""
    model_path = Path(model_path)
    info = read_info(model_path, ("vision_model", "agent"))
    attrs = _attrs(model_path)
    name = name or model_path.stem
    eval_paths = [Path(p) for p in evaluations]
    intended, limits = _INTENDED[info.kind]
    chain = parent_chain(info)
    recorded = recorded_parent_summaries(info)
    if info.kind == "vision_model":
        limits = limits.format(objects=_objects_seen(chain, recorded))
    kept = {k: portable_text(v.strip()) for k, v in (kept_sections or {}).items()}
    if "Evaluation" in kept:
        evaluation = kept["Evaluation"]
        protocols = [json.loads(m) for m in _PROTOCOL.findall(evaluation)]
    else:
        evaluation = _evaluation_section(eval_paths)
        protocols = [read_info(p, "evaluation").config for p in eval_paths]
    get_started = _get_started(info, attrs, name, training_objects(chain, recorded),
                               locator_settings(protocols))

    data_rows: list[tuple[str, Any]] = []
    if not info.parents:
        env = {
            k: v
            for k, v in info.config.items()
            if k in ("state", "locator", "object", "width", "height", "episode_steps", "steps")
        }
        data_rows.append(
            (
                "no dataset",
                f"trained online in the simulator (retinakit/HandEye-v0): {json.dumps(env)}",
            )
        )
    for record, parent in chain:
        label = f"{record.get('kind')} `{record.get('id')}`"
        if parent is not None:
            data_rows.append((label, parent_summary(parent)))
        elif record.get("id") in recorded:  # summarised when the zoo entry was added
            data_rows.append((label, recorded[record["id"]]))
        else:
            data_rows.append((label, f"{Path(record.get('path', '')).name} (file not present)"))

    wall = _wall_time_s(model_path, attrs)
    compute = [
        ("platform", info.software.get("platform")),
        ("device", attrs.get("device", "cpu")),
        ("python", info.software.get("python")),
        ("torch", info.software.get("torch")),
        ("pybullet", info.software.get("pybullet")),
        ("wall time", "unknown" if wall is None else f"{wall / 60:.1f} min"),
    ]
    tags = ["software-retina", "hand-eye-coordination", "pybullet", "retinakit"]
    tags += ["ddpg", "reinforcement-learning"] if info.kind == "agent" else ["resnet", "regression"]

    intro = f"\n{description}\n" if description else ""
    card = f"""---
library_name: retinakit
license: mit
tags: [{", ".join(tags)}]
---

# {name}
{intro}
## Model details

{_table(_details(info, attrs))}

## Intended use and limits

**Intended use.** {intended}

**Limits.** {limits}

## How to get started

{get_started}

## Training data

{kept.get("Training data") or _table(data_rows, ("parent artifact", "generation config"))}

## Training procedure and hyperparameters

{_table(sorted(info.config.items()), ("hyperparameter", "value"))}

## Evaluation

{evaluation}

## Compute

{kept.get("Compute") or _table(compute)}

## How to reproduce

```bash
{reproduce_command(info, out=f"{name}.h5")}
```

## Citation

```bibtex
{CITATION}
```

Generated by retinakit from artifact `{info.id}`; do not edit by hand.
"""
    if out is not None:
        Path(out).write_text(card)
    return card

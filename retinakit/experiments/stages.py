"""The stage kinds an experiment may name in ``run:``: the planner's registry.

A :class:`StageKind` says, for one of the library's stages, which config dataclass its
``config:`` is checked against, which of its inputs are files (and which config field takes each
one), where its output goes, whether that output is an artifact that records its own config and
parents (most are: see :mod:`retinakit.artifacts`) and how to call the library function, the way
its command in ``cli/commands/`` calls it. Adding a stage to experiments is one entry of
:data:`KINDS` (:func:`register`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retinakit.agent.evaluate import EvaluateAgentConfig
from retinakit.agent.tracking import TrackConfig
from retinakit.agent.train import TrainAgentConfig
from retinakit.artifacts import OnExisting, partial_path_for
from retinakit.backends import Backend
from retinakit.config import require
from retinakit.data.collect import CollectConfig
from retinakit.data.convert import ConvertConfig
from retinakit.report import ReportConfig
from retinakit.retina.build import RetinaBuildConfig, RetinaImportConfig
from retinakit.vision.evaluate import EvaluateVisionConfig
from retinakit.vision.train import TrainVisionConfig
from retinakit.zoo.export import ExportConfig


@dataclass(frozen=True)
class Slot:
    """One input of a stage kind: a file the stage reads."""

    #: The config field that takes the file's path; None: the library function takes it as an
    #: argument of its own (collect's retina, zoo card's evaluations).
    field: str | None = None
    required: bool = False
    #: A list of files (zoo card's evaluations, merge's inputs).
    many: bool = False
    #: A retinakit artifact (its id is what the planner compares), else a plain file (its
    #: sha256).
    artifact: bool = True


@dataclass
class StageCall:
    """What a stage kind's ``run`` gets: its config with the input and output paths filled in,
    the output, the inputs by slot, what to do with an existing output, and the backend."""

    config: Any
    out: Path
    inputs: dict[str, Any]
    on_existing: OnExisting
    backend: Backend


@dataclass(frozen=True)
class StageKind:
    """A stage an experiment can run (see the module docstring)."""

    name: str
    config: type
    run: Callable[[StageCall], None]
    summary: str
    inputs: dict[str, Slot] = field(default_factory=dict)
    #: The config field that takes the output path; None: ``run`` passes ``out`` itself.
    out_field: str | None = None
    #: The default output is ``<stage name><suffix>`` in the experiment's ``out_dir``; "" for a
    #: folder.
    suffix: str = ".h5"
    #: The output is an artifact recording its config and parents; else (exports, cards,
    #: figures) the planner keeps that record in ``<out_dir>/.lineage/<stage>.json``.
    writes_artifact: bool = True
    #: An interrupted run leaves a partial output that ``on_existing="resume"`` continues.
    resumable: bool = False
    #: Where an interrupted run's work is (default ``<out>.partial``).
    partial: Callable[[Path], Path] = partial_path_for
    #: Config fields that name more files it writes, relative to ``out_dir`` (figures, video).
    side_outputs: tuple[str, ...] = ()
    #: Named files written besides ``out`` (an input may name one as ``stage:name``).
    extra_outputs: Callable[[Any, Path], dict[str, Path]] | None = None
    #: Config fields that say how it runs, not what it makes: never compared.
    not_compared: tuple[str, ...] = ()
    #: What must exist for the output to be there (default ``out`` itself; a card: its entry).
    product: Callable[[Any, Path], Path] | None = None

    def path_fields(self) -> set[str]:
        """Config fields holding paths (inputs, outputs): compared through the parents."""
        names = {s.field for s in self.inputs.values() if s.field}
        names.update(self.side_outputs)
        if self.out_field:
            names.add(self.out_field)
        return names


# ------------------------------------------------------------------------------------------
# Config dataclasses of the stages whose library function takes more than a config
# ------------------------------------------------------------------------------------------


@dataclass
class CollectStageConfig(CollectConfig):
    """collect's config, plus what ``collect --retina`` takes: with a ``retina`` input it writes
    the cortical artifact straight from the frames."""

    #: With a retina input: the cortical image size factor (None: collect's own default).
    scale: float | None = None
    #: With a retina input: also write the plain-downscale baseline of the same frames to
    #: ``<out stem>_downscale.h5`` (an input names it ``<stage>:downscale``).
    also_downscale: bool = False


@dataclass
class RetinaFigureConfig:
    """``retina show``: the paper's Fig. 2 of one frame."""

    #: With an images artifact: which frame to draw.
    index: int = 0
    #: Cortical scale to draw (None: the retina's).
    scale: float | None = None


@dataclass
class ZooCardConfig:
    """``zoo add``: a model into a zoo folder, with its generated card."""

    #: The zoo entry's name (empty: the stage's name).
    name: str = ""
    description: str = ""
    #: agent: keep every seed's whole SB3 model (default: the inference-only copy).
    with_training_state: bool = False
    #: agent: the copy's agent, the primary seed's final one or its best snapshot (the agent
    #: at its best noiseless evaluation in training: SB3 EvalCallback's best_model).
    snapshot: str = "final"


@dataclass
class MergeConfig:
    """``merge``: images or cortical artifacts into one (no settings)."""


# ------------------------------------------------------------------------------------------
# How each stage is called (as its command in cli/commands/ calls it)
# ------------------------------------------------------------------------------------------


def _downscale_path(out: Path) -> Path:
    return out.with_name(f"{out.stem}_downscale{out.suffix or '.h5'}")


def _collect_extra(cfg: CollectStageConfig, out: Path) -> dict[str, Path]:
    return {"downscale": _downscale_path(out)} if cfg.also_downscale else {}


def _run_collect(call: StageCall) -> None:
    from retinakit.data.collect import camera_description, collect

    cfg = call.config
    base = CollectConfig(**{f.name: getattr(cfg, f.name)
                            for f in dataclasses.fields(CollectConfig)})
    retina = call.inputs.get("retina")
    require(retina is not None or not cfg.also_downscale,
            "collect: also_downscale needs a retina input")
    sink = None
    if retina is not None:
        from retinakit.data.convert import CorticalSink

        base.validate()
        scale = {} if cfg.scale is None else {"scale": cfg.scale}
        sink = CorticalSink(base, camera_description(base), retina,
                            also_downscale=_downscale_path(call.out) if cfg.also_downscale
                            else None, **scale)
    collect(base, call.out, on_existing=call.on_existing, sink=sink, backend=call.backend)


def _run_convert(call: StageCall) -> None:
    from retinakit.data.convert import convert

    convert(call.config, on_existing=call.on_existing, backend=call.backend)


def _run_merge(call: StageCall) -> None:
    from retinakit.data.merge import merge

    merge([str(p) for p in call.inputs["inputs"]], call.out, on_existing=call.on_existing)


def _run_retina_build(call: StageCall) -> None:
    from retinakit.retina.build import build_retina

    build_retina(call.config, on_existing=call.on_existing)


def _run_retina_import(call: StageCall) -> None:
    from retinakit.retina.build import import_retina

    import_retina(call.config, on_existing=call.on_existing)


def _run_retina_figure(call: StageCall) -> None:
    from retinakit.retina.figures import figure_2, read_image
    from retinakit.retina.retina import Retina

    retina = Retina.load(call.inputs["retina"])
    if call.config.scale is not None:
        require(call.config.scale > 0, f"scale must be > 0, found {call.config.scale}")
        retina = retina.with_cortical_scale(call.config.scale)
    call.out.parent.mkdir(parents=True, exist_ok=True)
    figure_2(retina, read_image(call.inputs["image"], call.config.index), call.out)


def _run_train_vision(call: StageCall) -> None:
    from retinakit.run_log import default_log_dir
    from retinakit.vision.train import train_vision

    cfg = call.config
    if not cfg.log_dir:  # TensorBoard logs where `retinakit train-vision` puts them
        cfg = dataclasses.replace(cfg, log_dir=str(default_log_dir(call.out)))
    train_vision(cfg, on_existing=call.on_existing, backend=call.backend)


def _run_evaluate_vision(call: StageCall) -> None:
    from retinakit.threads import set_threads
    from retinakit.vision.evaluate import evaluate_vision

    set_threads(call.config.num_threads)
    evaluate_vision(call.config, backend=call.backend, on_existing=call.on_existing)


def _agent_partial(out: Path) -> Path:
    from retinakit.agent.train import checkpoint_dir

    return checkpoint_dir(out)


def _run_train_agent(call: StageCall) -> None:
    from retinakit.agent.train import train_agent
    from retinakit.run_log import default_log_dir

    train_agent(call.config, call.out, on_existing=call.on_existing, backend=call.backend,
                log_dir=default_log_dir(call.out))


def _run_evaluate_agent(call: StageCall) -> None:
    from retinakit.agent.evaluate import evaluate_agent

    evaluate_agent(call.config, backend=call.backend, out=call.out,
                   on_existing=call.on_existing)


def _run_track(call: StageCall) -> None:
    from retinakit.agent.tracking import track, write_tracking

    result = track(call.config)
    write_tracking(call.config, result, call.out, on_existing=OnExisting.FORCE)


def _run_export(call: StageCall) -> None:
    from retinakit.zoo.export import export_model

    export_model(call.config, on_existing=OnExisting.FORCE)  # the planner said it is stale


def _run_card(call: StageCall) -> None:
    from retinakit.zoo.registry import add_model

    cfg = call.config
    add_model(cfg.name, call.inputs["artifact"], list(call.inputs.get("evaluations") or []),
              cfg.description, call.out, call.inputs.get("retina"),
              with_training_state=cfg.with_training_state, snapshot=cfg.snapshot)


def _run_report(call: StageCall) -> None:
    from retinakit.report import run_report_stage

    run_report_stage(call.config, call.out)


#: Fields of the training and evaluation configs that choose the hardware, not the result.
_HOW = ("device", "num_threads", "torch_threads", "workers", "batch_size_eval")

#: Stage kind name -> kind. ``register`` adds one.
KINDS: dict[str, StageKind] = {}


def register(kind: StageKind) -> StageKind:
    """Add a stage kind to the registry (a new stage for experiment files)."""
    KINDS[kind.name] = kind
    return kind


for _kind in (
    StageKind("retina-build", RetinaBuildConfig, _run_retina_build,
              "a retina for an image size (retinakit retina build)",
              {"tessellation": Slot("tessellation", artifact=False)}, out_field="out"),
    StageKind("retina-import", RetinaImportConfig, _run_retina_import,
              "a retina from RetinaVision data (retinakit retina import)",
              {"file": Slot("file", required=True, artifact=False)}, out_field="out"),
    StageKind("retina-figure", RetinaFigureConfig, _run_retina_figure,
              "the paper's Fig. 2 of a frame through a retina (retinakit retina show)",
              {"retina": Slot(required=True), "image": Slot(required=True, artifact=False)},
              suffix=".png", writes_artifact=False),
    StageKind("collect", CollectStageConfig, _run_collect,
              "camera images and labels (retinakit collect); with a retina input, cortical "
              "images straight from the frames",
              {"retina": Slot(), "policy": Slot("policy")}, resumable=True,
              extra_outputs=_collect_extra,
              not_compared=("workers", "retina", "transform", "also_downscale")),
    StageKind("convert", ConvertConfig, _run_convert,
              "camera images -> cortical images, or the plain downscale (retinakit convert)",
              {"images": Slot("images", required=True), "retina": Slot("retina"),
               "like": Slot("like")}, out_field="out", resumable=True,
              not_compared=("device", "batch_size", "transform_backend")),
    StageKind("merge", MergeConfig, _run_merge, "artifacts into one (retinakit merge)",
              {"inputs": Slot(required=True, many=True)}, resumable=False),
    StageKind("train-vision", TrainVisionConfig, _run_train_vision,
              "a ResNet locator on cortical images (retinakit train-vision)",
              {"data": Slot("data", required=True), "init_from": Slot("init_from")},
              out_field="out", resumable=True,
              not_compared=(*_HOW, "checkpoint_minutes", "cache_max_mb", "log_dir", "wandb")),
    StageKind("evaluate-vision", EvaluateVisionConfig, _run_evaluate_vision,
              "a vision model's test error (retinakit evaluate MODEL --data ...)",
              {"model": Slot("model", required=True), "data": Slot("data", required=True)},
              out_field="out", side_outputs=("figures",), not_compared=(*_HOW, "batch_size")),
    StageKind("train-agent", TrainAgentConfig, _run_train_agent,
              "a DDPG (TD3, SAC) agent (retinakit train-agent)",
              {"vision": Slot("vision")}, resumable=True, partial=_agent_partial,
              not_compared=_HOW),
    StageKind("evaluate-agent", EvaluateAgentConfig, _run_evaluate_agent,
              "an agent by the paper's Table V protocol (retinakit evaluate AGENT)",
              {"agent": Slot("agent", required=True), "vision": Slot("vision")},
              resumable=True, side_outputs=("video",), not_compared=_HOW),
    StageKind("track", TrackConfig, _run_track,
              "an agent following a moving object in closed loop (retinakit track)",
              {"agent": Slot("agent", required=True), "vision": Slot("vision")},
              side_outputs=("video",), not_compared=(*_HOW, "threads")),
    StageKind("export", ExportConfig, _run_export,
              "TorchScript / ONNX / SB3 export with its card (retinakit export)",
              {"artifact": Slot("artifact", required=True)}, out_field="out", suffix="",
              writes_artifact=False),
    StageKind("card", ZooCardConfig, _run_card,
              "a model and its generated card into a zoo folder (retinakit zoo add)",
              {"artifact": Slot(required=True), "evaluations": Slot(many=True),
               "retina": Slot()}, suffix="", writes_artifact=False,
              product=lambda cfg, out: out / cfg.name),
    StageKind("report", ReportConfig, _run_report,
              "RESULTS.md's tables from the shipped files (retinakit report); out: the "
              "section's blocks as they give them",
              {"after": Slot(many=True)}, suffix=".md", writes_artifact=False),
):
    register(_kind)

"""A locator of your own object: the zoo's any-object locator fine-tuned on images of a mesh.

``retinakit finetune-locator MESH`` runs :func:`finetune_locator`: three stages a user could
run one by one, with every setting that must match the starting model read from that model
rather than typed again:

1. the starting model's retina (the one it carries, ``vision/store.py``) written to
   ``WORK/retina.h5``;
2. ``collect --retina``: ``images`` cortical images of the object at the model's camera size
   and cortical scale, the scene randomised (``randomise``; the object's yaw is always drawn),
   a fraction of the episodes guided by the zoo's dynamics agent (``policy``), so the images
   cover the near-centre views an agent sees when it centres the object;
3. ``train-vision --init-from``: the starting model's architecture, input normalisation and
   numerics, a lower learning rate, a few epochs; the best epoch by held-out loss is kept.

The measured sizes behind the defaults (the tutorial, ``docs/tutorials/own-object.md``, gives
them with the centred rates they reached). Every stage is resumable: an interrupted run goes on
with ``--resume``, which keeps what finished.

This module imports nothing heavy at import time (the CLI reads its defaults).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retinakit.config import require
from retinakit.errors import ConfigError

#: The zoo model a fine-tuning starts from unless told.
BASE_MODEL = "resnet64_retina_anyobject"
#: The zoo agent that guides part of the episodes unless told ("" guides none).
GUIDE_AGENT = "ddpg_dynamics"


@dataclass
class FinetuneLocatorConfig:
    """Options of :func:`finetune_locator` (``retinakit finetune-locator``)."""

    #: The object: a mesh (.obj, .stl) or URDF file, a path or relative to pybullet_data (any
    #: ``--object`` spec works: ``retinakit.sim.objects``).
    object: str = ""
    #: The vision_model to write.
    out: str = "locator.h5"
    #: The model to start from: a zoo name or a vision_model file. Its architecture, camera
    #: size, retina, cortical scale, input normalisation and numerics are used as they are.
    base: str = BASE_MODEL
    #: Cortical images to collect of the object (a fifth of the episodes held out).
    images: int = 3000
    #: Passes over them (the best by held-out loss is kept).
    epochs: int = 4
    #: SGD learning rate (a fine-tuning: a fifth of the paper's 0.01).
    lr: float = 0.002
    #: Epochs without a better held-out loss before the rate drops ÷10.
    lr_patience: int = 2
    #: Images per SGD step.
    batch_size: int = 32
    #: Factors drawn per episode (``collect --randomise``): colours, table, light, camera.
    #: The object's yaw is drawn in every episode anyway.
    randomise: tuple[str, ...] = ("table", "light", "camera")
    #: The table top (``collect --table``): a set drawn from with ``table`` in ``randomise``.
    table: str = "train"
    #: Uniform scale of the object's file.
    object_scale: float = 1.0
    #: RGB colour (0-1) of the object; None: its own.
    colour: tuple[float, float, float] | None = None
    #: Which point of the object the labels follow (``collect --label-centre``; "": collect's
    #: default, the middle of its body seen from above: docs/concepts/object-centre.md).
    label_centre: str = ""
    #: A dynamics agent (zoo name or agent file) guiding ``policy_fraction`` of the episodes;
    #: "": random exploration only.
    policy: str = GUIDE_AGENT
    #: Fraction of the episodes it guides.
    policy_fraction: float = 0.5
    #: Seed of the episodes, the split and the batch order.
    seed: int = 0
    #: Folder for the retina and the collected images ("": ``OUT_work/`` beside ``out``).
    work: str = ""
    #: Collect's worker processes (the images do not depend on it).
    workers: int = 1
    #: torch threads of the training (0: every core, or OMP_NUM_THREADS where set).
    num_threads: int = 0
    #: Numerics of the training, fp32 or bf16 ("": the starting model's).
    precision: str = ""
    #: TensorBoard folder of the training ("": none).
    log_dir: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.randomise, str):
            self.randomise = tuple(f for f in self.randomise.split(",") if f)
        self.randomise = tuple(str(f).strip() for f in self.randomise)
        if self.colour is not None:
            self.colour = tuple(float(c) for c in self.colour)  # type: ignore[assignment]

    def validate(self) -> None:
        """One-line ConfigError for an option out of range (the object, the table and the
        factors are checked by the stages, before any work)."""
        require(bool(str(self.object).strip()),
                "MESH: name the object's file (.obj, .stl or .urdf; a path or relative to "
                "pybullet_data)")
        require(self.images >= 10, f"--images: expected >= 10, found {self.images}")
        require(self.epochs >= 1, f"--epochs: expected >= 1, found {self.epochs}")
        require(self.lr > 0, f"--lr: expected > 0, found {self.lr}")
        require(self.batch_size >= 1, f"--batch-size: expected >= 1, found {self.batch_size}")
        require(0.0 <= self.policy_fraction <= 1.0,
                f"--policy-fraction: expected 0..1, found {self.policy_fraction}")
        require(self.precision in ("", "fp32", "bf16"),
                f"--precision: expected fp32 or bf16, found {self.precision!r}")

    def work_dir(self) -> Path:
        """Where the retina and the images go."""
        out = Path(self.out)
        return Path(self.work) if self.work else out.with_name(f"{out.stem}_work")


@dataclass
class FinetuneLocatorResult:
    """What :func:`finetune_locator` wrote, and how long each stage took."""

    path: Path
    data: Path
    retina: Path
    base: Path
    #: The settings read from the starting model (architecture, camera size, scale, precision).
    settings: dict[str, Any]
    best_val_loss: float
    best_epoch: int
    epochs_done: int
    #: Seconds per stage: "collect", "train" (0 for a stage kept from an earlier run).
    seconds: dict[str, float] = field(default_factory=dict)


def base_settings(base: Path) -> dict[str, Any]:
    """What a fine-tuning of ``base`` must keep: architecture, camera size (width, height),
    cortical scale and numerics, read from the model; ConfigError for a model that is not a
    retina locator."""
    from retinakit.vision.api import load

    model = load(base)
    require(model.transform == "retina",
            f"--base {base}: a {model.transform} model; finetune-locator starts from a retina "
            "locator (e.g. the zoo's resnet64_retina_anyobject)")
    require(model.cortical_scale > 0, f"--base {base}: records no cortical scale")
    return {"arch": model.architecture, "width": int(model.image_size[0]),
            "height": int(model.image_size[1]), "scale": float(model.cortical_scale),
            "precision": model.precision}


def write_base_retina(base: Path, path: Path) -> Path:
    """The retina ``base`` was trained through, as a retina artifact at ``path`` (kept when one
    that computes the same images is there already)."""
    from retinakit.artifacts import OnExisting
    from retinakit.retina.retina import Retina
    from retinakit.vision.api import load, model_retina

    retina = model_retina(load(base))
    if path.is_file():
        from retinakit.errors import RetinakitError

        try:
            if Retina.load(path).computes_same(retina):
                return path
        except RetinakitError:
            pass
    path.parent.mkdir(parents=True, exist_ok=True)
    return retina.save(path, on_existing=OnExisting.FORCE)


def finetune_locator(cfg: FinetuneLocatorConfig, *, on_existing: Any = None,
                     progress: bool = True) -> FinetuneLocatorResult:
    """Collect images of ``cfg.object`` and fine-tune ``cfg.base`` on them (module docstring).

    ``on_existing`` (:class:`~retinakit.artifacts.OnExisting`) applies to the output and to the
    collected images alike: refuse (default), resume (an interrupted stage goes on, a finished
    one with the same options is kept), restart, force.
    """
    from retinakit.artifacts import OnExisting, guard_output, on_existing_of, partial_path_for
    from retinakit.data.collect import CollectConfig, camera_description, collect
    from retinakit.data.convert import CorticalSink
    from retinakit.vision.train import TrainVisionConfig, train_vision
    from retinakit.zoo.registry import model_file

    cfg.validate()
    mode = on_existing_of(on_existing)
    base = model_file(cfg.base, "--base")
    policy = model_file(cfg.policy, "--policy") if cfg.policy else None
    settings = base_settings(base)
    out = Path(cfg.out)
    work = cfg.work_dir()
    data = work / "cortical.h5"
    collect_cfg = CollectConfig(
        n=cfg.images, seed=cfg.seed, width=settings["width"], height=settings["height"],
        object=cfg.object, object_scale=cfg.object_scale, colour=cfg.colour,
        randomise=cfg.randomise, table=cfg.table,
        **({"label_centre": cfg.label_centre} if cfg.label_centre else {}),
        policy=None if policy is None else str(policy), policy_fraction=cfg.policy_fraction,
        workers=cfg.workers)
    train_cfg = TrainVisionConfig(
        data=str(data), out=str(out), arch=settings["arch"], epochs=cfg.epochs, lr=cfg.lr,
        lr_patience=cfg.lr_patience, batch_size=cfg.batch_size, seed=cfg.seed,
        init_from=str(base), precision=cfg.precision or settings["precision"],
        num_threads=cfg.num_threads, log_dir=cfg.log_dir)
    collect_cfg.validate()  # the object, table and factors: one line, before any work
    if mode is OnExisting.REFUSE:  # a refusal costs nothing: both outputs checked first
        for path in (data, out):
            if path.exists() or partial_path_for(path).exists():
                raise ConfigError(
                    f"{path}: left by an earlier run; --resume goes on from it (what finished "
                    "with the same options is kept), --restart or --force start again")
    elif mode is not OnExisting.RESUME:
        guard_output(data, mode, resumable=True)
        guard_output(out, mode, resumable=True)
    retina = write_base_retina(base, work / "retina.h5")
    seconds = {}
    start = time.monotonic()
    sink = CorticalSink(collect_cfg, camera_description(collect_cfg), retina, settings["scale"])
    collect(collect_cfg, data, on_existing=mode, sink=sink, progress=progress)
    seconds["collect"] = time.monotonic() - start
    start = time.monotonic()
    trained = train_vision(train_cfg, on_existing=mode, show_progress=progress)
    seconds["train"] = time.monotonic() - start
    return FinetuneLocatorResult(
        path=Path(trained.path), data=data, retina=retina, base=base, settings=settings,
        best_val_loss=trained.best_val_loss, best_epoch=trained.best_epoch,
        epochs_done=trained.epochs_done, seconds=seconds)

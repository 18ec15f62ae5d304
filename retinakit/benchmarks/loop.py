"""``retinakit bench loop``: per-stage latency and rate of the closed tracking loop.

Each setting runs :func:`retinakit.agent.tracking.track` (the zoo's dynamics agent following a
blue cube on a 5 cm/s circle) with the vision locator on one torch thread and reports every
stage (render, retina, network, policy, IK) as mean and p95 over the timed steps, and the loop
rate (1 / the mean time from one state to the next), after ``warmup`` untimed steps:

- 320x200 with the 8k retina: the zoo's ``resnet64_retina`` (ResNet64 on the 42x76 cortex of the
  8k retina it carries, the network the RESULTS runs use);
- 1280x800 with the 50k retina: built from the shipped tessellation as ``make paper`` does
  (lens 926 px, cortex scale 0.7) and an untrained ResNet64 of that cortex's size (no trained
  paper-scale model ships; the weights do not change the work);

each on one torch thread in every precision asked for (bf16 autocast, what the zoo model was
trained in, and fp32), plus the oracle locator at 320x200 (no render: policy and IK alone) and
the first precision on two torch threads. Figures are wall-clock on this machine in one run;
compare them within a run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from retinakit.errors import ConfigError

#: The issue's targets: steps per second of the loop.
TARGET_HZ = {"320x200": 25.0, "1280x800": 5.0}


@dataclass
class LoopBenchRow:
    """One setting's figures."""

    name: str
    loop_rate_hz: float
    target_hz: float
    #: stage -> {"mean", "p95"} in ms, plus "total" (the stages' sum).
    latency_ms: dict[str, dict[str, float]] = field(default_factory=dict)


def _zoo_file(name: str) -> Path:
    from retinakit.zoo.registry import zoo_dir

    path = zoo_dir() / name / f"{name}.h5"
    if not path.exists():
        raise ConfigError(f"bench loop needs the zoo's {name} ({path} is missing)")
    return path


def paper_scale_model(precision: str, lens_width: float = 926.0, scale: float = 0.7):
    """A VisionModel at 1280x800: the 50k retina from the shipped tessellation and an
    untrained ResNet64 of its cortex's size."""
    from retinakit.retina.receptive_fields import FieldRules
    from retinakit.retina.retina import Retina
    from retinakit.retina.tessellation import load_tessellation
    from retinakit.vision.api import VisionModel
    from retinakit.vision.models import build_model

    retina = Retina.build(load_tessellation("50k"), (1280, 800),
                          rules=FieldRules(lens_width=lens_width)).with_cortical_scale(scale)
    net = build_model("resnet64").eval()
    return VisionModel(
        net=net, architecture="resnet64", transform="retina",
        cortical_shape=tuple(retina.cortical_shape), image_size=(1280, 800),
        path=Path("<bench: untrained resnet64, 50k retina>"), precision=precision,
        _camera_to_cortical=lambda images: np.asarray(retina.to_cortical(images,
                                                                         dtype=np.uint8)),
    )


def _row(name: str, target: float, result, warmup: int) -> LoopBenchRow:
    from retinakit.agent.tracking import STAGES

    stage_ms = result.traces["stage_ms"][:, warmup:]
    times = result.traces["time"][0]
    periods = np.diff(times[warmup - 1:]) if warmup > 0 else np.diff(np.r_[0.0, times])
    latency = {s: {"mean": float(stage_ms[..., i].mean()),
                   "p95": float(np.percentile(stage_ms[..., i], 95))}
               for i, s in enumerate(STAGES)}
    total = stage_ms.sum(axis=-1)
    latency["total"] = {"mean": float(total.mean()), "p95": float(np.percentile(total, 95))}
    return LoopBenchRow(name, float(1.0 / periods.mean()), target, latency)


def bench_loop(steps: int = 40, precisions: tuple[str, ...] = ("bf16", "fp32"),
               full_size: bool = True, warmup: int = 5,
               log: Callable[[str], None] | None = None) -> list[LoopBenchRow]:
    """Run every setting (see the module docstring)."""
    from retinakit.agent.tracking import TrackConfig, track
    from retinakit.vision import load

    say = log or (lambda _msg: None)
    agent = str(_zoo_file("ddpg_dynamics"))
    vision = _zoo_file("resnet64_retina")
    n = steps + warmup
    rows = []

    def run(name: str, target: float, **kwargs) -> None:
        options = {"threads": 1, **{k: v for k, v in kwargs.items() if k != "model"}}
        cfg = TrackConfig(agent=agent, motion="circle", speed=0.05, steps=n, acquire_steps=0,
                          **options)
        result = track(cfg, vision_model=kwargs.get("model"), show_progress=False)
        rows.append(_row(name, target, result, warmup))
        say(f"{name}: {rows[-1].loop_rate_hz:.1f} Hz")

    run("320x200 oracle (no render)", 0.0, locator="oracle", width=320, height=200)
    for precision in precisions:
        model = load(vision, precision=precision)
        run(f"320x200, 8k retina, ResNet64 {precision}", TARGET_HZ["320x200"],
            locator="vision", model=model, precision=precision)
    # the same with two torch threads (the loop is one image at a time)
    model = load(vision, precision=precisions[0])
    run(f"320x200, 8k retina, ResNet64 {precisions[0]}, 2 torch threads", TARGET_HZ["320x200"],
        locator="vision", model=model, precision=precisions[0], threads=2)
    if full_size:
        for precision in precisions:
            model = paper_scale_model(precision)
            run(f"1280x800, 50k retina, ResNet64 {precision} ({model.cortical_shape[0]}x"
                f"{model.cortical_shape[1]} cortex)", TARGET_HZ["1280x800"],
                locator="vision", model=model, precision=precision)
    return rows

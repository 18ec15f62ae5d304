"""Task variants of the hand-eye environment: where detail at the centre of the view matters.

The paper's task (a 5 cm blue cube on a wooden table) is easy for a plain downscale of the
whole frame (RESULTS.md, "The paper's camera"). Each variant here is a preset of
:class:`~retinakit.sim.config.HandEyeConfig` fields that makes it harder in one way, and is
registered as its own Gymnasium id (``gymnasium.make("retinakit/HandEye-Lookalike-v0")``);
``collect --task NAME`` and ``evaluate --task NAME`` use the same preset (:func:`task_config`):

- ``small``: the cube's side drawn per episode from 1.2-3 cm (log-uniform): 3-8 px across at
  320x200, one or two pixels in a downscale of the whole frame to the 8k retina's cortex;
- ``lookalike``: three look-alike cubes beside the target; the target carries a fine
  black-and-white checker on its top, the distractors a plain grey mark of the checker's mean
  colour (``scene.py``), so only fine detail says which one to centre on;
- ``clutter``: the blue cube on ``cluttered`` tables (a generated texture every episode, half
  of them with flat shapes of an object's size strewn over it) under a randomised light.

``paper`` is the paper's scene (no preset). The why-a-retina study (``experiments/
why_retina.yaml``, docs/concepts/why-retina.md) compares the front ends on each.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from retinakit.errors import ConfigError

#: Task name -> the HandEyeConfig fields it sets (and a one-line description).
TASKS: dict[str, dict[str, Any]] = {
    "paper": {},
    "small": {"cube_sizes": (0.012, 0.03)},
    "lookalike": {"distractors": 3},
    "clutter": {"table": "cluttered", "randomise": ("light",)},
}
TASK_DESCRIPTIONS = {
    "paper": "the paper's scene: a 5 cm blue cube on the wooden table",
    "small": "a small cube, 1.2-3 cm across (3-8 px at 320x200)",
    "lookalike": "the target among 3 look-alike cubes, told apart by a fine checker mark",
    "clutter": "the blue cube on cluttered, textured tables under a randomised light",
}
#: The Gymnasium id of each variant (``paper`` is ``retinakit/HandEye-v0`` itself).
TASK_IDS = {name: f"retinakit/HandEye-{name.capitalize()}-v0" for name in TASKS if name != "paper"}


def check_task(task: str) -> dict[str, Any]:
    """The preset of ``task``; ConfigError (one line) for an unknown name."""
    if task not in TASKS:
        raise ConfigError(f"task: expected one of {', '.join(TASKS)}, found {task!r}")
    return TASKS[task]


def task_fields(task: str, given: dict[str, Any]) -> dict[str, Any]:
    """HandEyeConfig fields ``given`` with ``task``'s preset put over them; a field the preset
    sets that ``given`` sets otherwise (not to HandEyeConfig's default) is refused in one line,
    so a task never silently overrides an option given on the command line."""
    from retinakit.sim.config import HandEyeConfig

    preset = check_task(task)
    defaults = {f.name: f.default for f in dataclasses.fields(HandEyeConfig)}
    for key, value in preset.items():
        mine = given.get(key, defaults[key])
        if isinstance(mine, list):
            mine = tuple(mine)
        if mine != defaults[key] and mine != value:
            raise ConfigError(f"task {task!r} sets {key} to {value!r}; found {key}={mine!r} "
                              f"as well: drop one")
    return {**given, **preset}


def task_config(config: Any, task: str) -> Any:
    """``config`` (a HandEyeConfig) with ``task``'s preset applied (:func:`task_fields`)."""
    preset = check_task(task)
    if not preset:
        return config
    fields = task_fields(task, {key: getattr(config, key) for key in preset})
    return dataclasses.replace(config, **fields)


def task_env(task: str, **overrides: Any):
    """The Gymnasium entry point of a task variant: a HandEyeEnv with its preset."""
    from retinakit.sim.config import HandEyeConfig
    from retinakit.sim.env import HandEyeEnv

    locator = overrides.pop("locator", None)
    render_mode = overrides.pop("render_mode", None)
    config = task_config(HandEyeConfig(**overrides), task)
    return HandEyeEnv(config, locator=locator, render_mode=render_mode)

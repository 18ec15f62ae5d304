"""The simulated hand-eye task: a Panda with a wrist camera over a table (PyBullet, Gymnasium).

Public API::

    from retinakit.sim import HandEyeConfig, HandEyeEnv, make_env
    env = make_env(HandEyeConfig(observation="dynamics", locator="oracle"))
    env = gymnasium.make("retinakit/HandEye-v0", observation="image", width=160, height=100)

Locators (``OracleLocator``, ``ThresholdLocator``, ``make_locator``) give the target's (u, v);
any object with the :class:`Locator` interface can be passed as ``make_env(cfg, locator=...)``.
Task variants (``tasks.py``: small, lookalike, clutter) are registered as their own ids.
A target can move between steps (``HandEyeConfig.object_motion``; paths in ``motion.py``).
"""

from gymnasium.envs.registration import register, registry

from retinakit.sim.camera import Camera
from retinakit.sim.config import HandEyeConfig
from retinakit.sim.env import HandEyeEnv, make_env
from retinakit.sim.locators import Locator, OracleLocator, ThresholdLocator, make_locator
from retinakit.sim.motion import MOTIONS, ObjectPath, draw_path
from retinakit.sim.tasks import TASK_IDS, TASKS, task_config

#: The registered Gymnasium id.
ENV_ID = "retinakit/HandEye-v0"

if ENV_ID not in registry:
    # No TimeLimit wrapper: the environment truncates after config.max_episode_steps itself.
    register(id=ENV_ID, entry_point="retinakit.sim.env:HandEyeEnv")
for _task, _task_id in TASK_IDS.items():
    # the task variants (tasks.py): the same environment with a preset of options
    if _task_id not in registry:
        register(id=_task_id, entry_point="retinakit.sim.tasks:task_env", kwargs={"task": _task})

__all__ = [
    "ENV_ID",
    "Camera",
    "HandEyeConfig",
    "HandEyeEnv",
    "Locator",
    "MOTIONS",
    "ObjectPath",
    "TASKS",
    "TASK_IDS",
    "OracleLocator",
    "ThresholdLocator",
    "draw_path",
    "make_env",
    "make_locator",
    "task_config",
]

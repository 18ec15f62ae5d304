"""The simulated hand-eye task: a Panda with a wrist camera over a table (PyBullet, Gymnasium).

Public API::

    from retinakit.sim import HandEyeConfig, HandEyeEnv, make_env
    env = make_env(HandEyeConfig(observation="dynamics", locator="oracle"))
    env = gymnasium.make("retinakit/HandEye-v0", observation="image", width=160, height=100)

Locators (``OracleLocator``, ``ThresholdLocator``, ``make_locator``) give the target's (u, v);
any object with the :class:`Locator` interface can be passed as ``make_env(cfg, locator=...)``.
A target can move between steps (``HandEyeConfig.object_motion``; paths in ``motion.py``).
"""

from gymnasium.envs.registration import register, registry

from retinakit.sim.camera import Camera
from retinakit.sim.config import HandEyeConfig
from retinakit.sim.env import HandEyeEnv, make_env
from retinakit.sim.locators import Locator, OracleLocator, ThresholdLocator, make_locator
from retinakit.sim.motion import MOTIONS, ObjectPath, draw_path

#: The registered Gymnasium id.
ENV_ID = "retinakit/HandEye-v0"

if ENV_ID not in registry:
    # No TimeLimit wrapper: the environment truncates after config.max_episode_steps itself.
    register(id=ENV_ID, entry_point="retinakit.sim.env:HandEyeEnv")

__all__ = [
    "ENV_ID",
    "Camera",
    "HandEyeConfig",
    "HandEyeEnv",
    "Locator",
    "MOTIONS",
    "ObjectPath",
    "OracleLocator",
    "ThresholdLocator",
    "draw_path",
    "make_env",
    "make_locator",
]

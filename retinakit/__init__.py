"""retinakit: a software retina, ResNets and DDPG agents for hand-eye coordination.

Implements "Deep Reinforcement Learning Control of Hand-Eye Coordination with a Software
Retina": a simulated arm with an in-wrist camera learns to centre the camera over an object.
Each stage (collect, convert, train-vision, train-agent, evaluate, export) reads and writes
versioned HDF5 artifacts (:mod:`retinakit.artifacts`).
"""

from retinakit.errors import ArtifactError, ConfigError, RetinakitError

__version__ = "0.1.0"

__all__ = ["ArtifactError", "ConfigError", "RetinakitError", "__version__"]

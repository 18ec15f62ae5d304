"""The software retina (Ozimek / Balasuriya): tessellations, receptive fields, cortical images.

Public API::

    from retinakit.retina import Retina, load_tessellation
    retina = Retina.build("50k", image_size=(1280, 800))     # or Retina.load("retina.h5")
    samples = retina.sample(images)          # (B, H, W, C) -> (B, N, C)
    blurred = retina.backproject(samples)    # -> (B, H, W, C)
    cortex = retina.to_cortical(images)      # -> (B, Hc, Wc, C), fused
    # CPU: the native kernels (retina/fast.py) where built; backend="torch": sparse products
"""

from retinakit.retina.cortical import CorticalMap, CorticalRules, cortical_map
from retinakit.retina.interop import import_retinavision, load_array_pickle
from retinakit.retina.module import RetinaModule
from retinakit.retina.receptive_fields import (
    FieldRules,
    gaussian_kernels,
    node_table,
    sample_reference,
    sampling_matrix,
)
from retinakit.retina.retina import Retina, RetinaConfig
from retinakit.retina.tessellation import (
    SSNNConfig,
    generate_ssnn,
    load_tessellation,
    save_tessellation,
)

__all__ = [
    "CorticalMap", "CorticalRules", "FieldRules", "Retina", "RetinaConfig", "RetinaModule",
    "SSNNConfig", "cortical_map", "gaussian_kernels", "generate_ssnn", "import_retinavision",
    "load_array_pickle", "load_tessellation", "node_table", "sample_reference",
    "sampling_matrix", "save_tessellation",
]

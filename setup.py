"""The optional C extension of the retina's CPU path (retinakit/retina/_fastretina.c).

Everything else is declared in pyproject.toml. ``optional=True``: where it does not compile
(no compiler, no Python headers) the install goes on and the retina runs its torch path.
It is built for any x86-64 CPU and picks its AVX-512 kernels at run time.
"""

import sys

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "retinakit.retina._fastretina",
            sources=["retinakit/retina/_fastretina.c"],
            extra_compile_args=[] if sys.platform == "win32" else ["-O3"],
            optional=True,
        )
    ]
)

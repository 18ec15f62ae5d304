"""The optional C extension of the retina's CPU path (retinakit/retina/_fastretina.c).

Everything else is declared in pyproject.toml. ``optional=True``: where it does not compile
(no compiler, no Python headers) the install goes on and the retina runs its torch path, unless
``RETINAKIT_REQUIRE_NATIVE=1`` is set (CI: ``.ci/run``), where a failed compile fails the
install instead of turning the native tests into skips.
It is built for any x86-64 CPU and picks its AVX-512 kernels at run time.
"""

import os
import sys

from setuptools import Extension, setup

#: retinakit.retina.fast.REQUIRE_ENV (not imported: the package needs torch, the build does not)
REQUIRE_ENV = "RETINAKIT_REQUIRE_NATIVE"

setup(
    ext_modules=[
        Extension(
            "retinakit.retina._fastretina",
            sources=["retinakit/retina/_fastretina.c"],
            extra_compile_args=[] if sys.platform == "win32" else ["-O3"],
            optional=os.environ.get(REQUIRE_ENV, "") != "1",
        )
    ]
)

"""The one compiled part of stiffcli, COBA's fused batch loop and its regressor's scan
(stiffcli/estimators/_coba_c.c).

It is optional: without a C compiler the install goes on, COBA runs the numba kernel and the scan
runs in numpy, which give the same numbers and only start or run slower. Everything else is
configured in pyproject.toml.
"""

import sys

from setuptools import Extension, setup

# no fused multiply-add: the C loop must round every product as Python and numba do
_ARGS = [] if sys.platform == "win32" else ["-O2", "-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            "stiffcli.estimators._coba_c",
            sources=["stiffcli/estimators/_coba_c.c"],
            extra_compile_args=_ARGS,
            optional=True,
        )
    ]
)

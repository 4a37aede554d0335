"""The one compiled part of stiffcli, COBA's fused batch loop (stiffcli/estimators/_coba_c.c).

It is optional: without a C compiler the install goes on and COBA runs the numba kernel, which
gives the same numbers and only starts slower. Everything else is configured in pyproject.toml.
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

"""The compiled parts of stiffcli, each optional: without a compiler the install goes on and the
pure-Python path runs instead, with the same results and only slower.

- stiffcli/estimators/_coba_c.c: COBA's fused batch loop and its regressor's scan (else the numba
  kernel, which starts ~0.3 s slower, and the scan in numpy);
- stiffcli/io/_csvio.cpp: plain-number CSV reading (correctly rounded) and writing (shortest
  round-trip digits) on every core (else polars, whose import alone takes ~0.2-0.3 s).

Everything else is configured in pyproject.toml.
"""

import sys

from setuptools import Extension, setup

WINDOWS = sys.platform == "win32"
# no fused multiply-add: the C loop must round every product as Python and numba do
_C_ARGS = [] if WINDOWS else ["-O2", "-ffp-contract=off"]
_CXX_ARGS = ["/std:c++17", "/O2"] if WINDOWS else ["-std=c++17", "-O2", "-pthread"]

setup(
    ext_modules=[
        Extension(
            "stiffcli.estimators._coba_c",
            sources=["stiffcli/estimators/_coba_c.c"],
            extra_compile_args=_C_ARGS,
            optional=True,
        ),
        Extension(
            "stiffcli.io._csvio",
            sources=["stiffcli/io/_csvio.cpp"],
            language="c++",
            extra_compile_args=_CXX_ARGS,
            extra_link_args=[] if WINDOWS else ["-pthread"],
            optional=True,
        ),
    ]
)

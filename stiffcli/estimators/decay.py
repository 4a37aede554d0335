"""The forgetting of one period of the RLS baselines, exp(-dt / tau), computed the same way by the
step path (``rls``) and, compiled, by the batch path (``_rls_kernels``), so both give the same bits.

Within a series bound it is the Taylor series of exp: no call, so the compiled loop over a whole
log vectorises (about 2 ns per sample, against about 13 for a libm exp on irregular stamps).
"""

from __future__ import annotations

import math

__all__ = ["DECAY_SERIES_BOUND", "decay", "decay_series"]

# exp(x) for -DECAY_SERIES_BOUND <= x <= 0 by its Taylor series to x**10: the remainder,
# 0.125**11 / 11! = 6e-18, is below half an ulp of 1
DECAY_SERIES_BOUND = 0.125


def decay(x: float) -> float:
    """exp(x) for x <= 0, the forgetting exp(-dt / tau) of one period, within an ulp or two of
    ``math.exp``; the same arithmetic in the step path and (compiled) in the batch path, so both
    give the same bits. Periods longer than tau / 8 (gaps) take ``math.exp``."""
    if x < -DECAY_SERIES_BOUND:
        return math.exp(x)
    return decay_series(x)


def decay_series(x: float) -> float:
    """The Taylor series of exp(x) to x**10 by Horner's rule; within an ulp of exp(x) for
    |x| <= DECAY_SERIES_BOUND."""
    p = 2.755731922398589e-07  # 1/10!
    p = p * x + 2.7557319223985893e-06  # 1/9!
    p = p * x + 2.48015873015873e-05  # 1/8!
    p = p * x + 0.0001984126984126984  # 1/7!
    p = p * x + 0.001388888888888889  # 1/6!
    p = p * x + 0.008333333333333333  # 1/5!
    p = p * x + 0.041666666666666664  # 1/4!
    p = p * x + 0.16666666666666666  # 1/3!
    p = p * x + 0.5
    p = p * x + 1.0
    return p * x + 1.0

"""Force tracking against the designed response: what a wrong K_sn costs, and what adapting it wins.

The force loop is designed (sec. 3.2.2) so that, when the true stiffness equals K_sn, the force
follows the input force f_k with the closed-loop poles {e^(-T_s/tau_f) twice, 0}: the designed,
critically damped response. With the AOB matched and no noise the state estimate is the state, so
that response is the output of

    x_{k+1} = (Phi - Gamma L_r) x_k + Gamma L_1 f_k,   F_k = C x_k

State feedback moves poles, not zeros, and L_1 sets the DC gain to 1, so this response does not
depend on the K_sn it is computed for. A log is assumed to start at equilibrium (F_0 = f_0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stiffcli.errors import MissingSignalError
from stiffcli.model.controller import design_force_loop
from stiffcli.model.params import ModelParams

__all__ = ["TrackingMetrics", "designed_response", "tracking_metrics"]


def designed_response(reference: np.ndarray, params: ModelParams) -> np.ndarray:
    """The designed force response [N] to the input force ``reference`` f_k [N], shape (N,)."""
    from scipy.signal import lfilter, ss2tf  # imported here: scipy.signal takes most of a second

    f = np.asarray(reference, dtype=float)
    if f.shape[0] == 0:
        return f.copy()
    design = design_force_loop(params)
    plant = design.plant
    A = plant.Phi - np.outer(plant.Gamma, design.L_r)
    B = (plant.Gamma * design.L_1).reshape(-1, 1)
    C = plant.C.reshape(1, -1)
    num, den = ss2tf(A, B, C, np.zeros((1, 1)))
    f0 = f[0]
    return f0 + lfilter(num[0], den, f - f0)


@dataclass(frozen=True)
class TrackingMetrics:
    """Measured force against the designed response.

    Attributes:
        rms_error: RMS of y_k - F_des,k [N].
        max_error: largest |y_k - F_des,k| [N].
        adapted: whether K_sn changed during the log (its nominal_stiffness signal).
        n_retunes: how many times K_sn changed.
    """

    rms_error: float
    max_error: float
    adapted: bool
    n_retunes: int


def tracking_metrics(
    signals: Mapping[str, np.ndarray], params: ModelParams, *, designed: np.ndarray | None = None
) -> TrackingMetrics:
    """Tracking error of a log's measured ``force`` against the designed response to its
    ``reference`` (the input force); ``designed`` is that response when the caller has it already.

    Raises:
        MissingSignalError: if the log has no ``reference`` or ``force``.
    """
    for name in ("force", "reference"):
        if name not in signals:
            raise MissingSignalError(
                f"force tracking needs the signal {name!r} (the input force f_k for 'reference'); "
                f'map it with [signals] {name} = "COLUMN"'
            )
    y = np.asarray(signals["force"], dtype=float)
    if designed is None:
        designed = designed_response(signals["reference"], params)
    err = y - designed
    ksn = signals.get("nominal_stiffness")
    n_retunes = int(np.count_nonzero(np.diff(np.asarray(ksn, dtype=float)))) if ksn is not None else 0
    if err.shape[0] == 0:
        return TrackingMetrics(math.nan, math.nan, n_retunes > 0, n_retunes)
    return TrackingMetrics(
        rms_error=float(np.sqrt(np.mean(err * err))),
        max_error=float(np.max(np.abs(err))),
        adapted=n_retunes > 0,
        n_retunes=n_retunes,
    )

"""COBA, the candidate-observer based algorithm (thesis sec. 4.3, Algorithm 3).

Two force observers (FOBs, eq. 4.2) run the plant model with candidate stiffnesses K_sc1 and
K_sc2 on the logged command u_k. Their a-posteriori force errors against the measured force y_k
lie on a line in K_sc (eq. 4.11); where the line crosses zero is the estimate (eq. 4.14). The slope
G_k (eq. 4.12, in metres: force error per unit stiffness) is the quality: estimates with
|G_k| < G_min keep the previous value (eq. 4.15).

The vectorised path uses that a FOB state is affine in its candidate stiffness,
x_c(K_sc) = h + K_sc g, with h and g two second-order linear filters that do not depend on K_sc
(the third column of Phi is the only one that does, eq. 4.9, and it multiplies the known delayed
command). Then G_k = -g_k and phi_k = y_k - h_k: the estimate is (y_k - h_k) / g_k whatever the
candidates, and with the thesis's 2K_c = 0 it takes three first-order ``lfilter`` passes (one for
the force error y - h, two for g), run over cache-sized blocks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from stiffcli.errors import ConfigError, ModelError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals
from stiffcli.estimators.recursions import fill_held, linear_recursion
from stiffcli.model.params import MAX_STIFFNESS, ModelParams
from stiffcli.model.plant import discretize, force_block

__all__ = ["CobaParams", "Coba", "fob_eigenvalues"]


@dataclass(frozen=True)
class CobaParams:
    """COBA parameters (thesis Tables 6.3 and 7.2, eq. 7.3).

    Attributes:
        candidates: FOB candidate stiffnesses (K_sc1, K_sc2) [N/m], distinct.
        gains: FOB gains (1K_c, 2K_c) on the force and force-derivative states.
        g_min: quality gate G_min [m]; 0 accepts every estimate with G_k != 0.
        compensate: add a low-pass filtered active state to the FOB command (eq. 4.26).
        compensation_tau: time constant of that first-order low-pass filter [s].
        initial_state: "first_sample" starts both FOBs at rest at the first measured force;
            "zero" starts them at zero force (thesis Table 6.3).
        initial_estimate: value held until the first accepted estimate [N/m]; None means the
            model's nominal stiffness (as in thesis sec. 6.5.2).
    """

    TABLE: ClassVar[str] = "coba"  # the config table of these parameters

    candidates: tuple[float, float] = (100.0, 6000.0)
    gains: tuple[float, float] = (0.001, 0.0)
    g_min: float = 0.002
    compensate: bool = False
    compensation_tau: float = 0.05
    initial_state: str = "first_sample"
    initial_estimate: float | None = None

    def __post_init__(self) -> None:
        cand = tuple(float(v) for v in self.candidates)
        if len(cand) != 2 or not all(math.isfinite(v) and v >= 0 for v in cand):
            raise ConfigError(f"[coba] candidates must be two non-negative stiffnesses, got {list(self.candidates)}")
        if abs(cand[1] - cand[0]) < 1e-6 * max(abs(cand[0]), abs(cand[1]), 1.0):
            raise ConfigError(f"[coba] candidates must differ, got {list(cand)}")
        gains = tuple(float(v) for v in self.gains)
        if len(gains) != 2 or not all(math.isfinite(v) for v in gains):
            raise ConfigError(f"[coba] gains must be two numbers (1K_c, 2K_c), got {list(self.gains)}")
        if not math.isfinite(self.g_min) or self.g_min < 0:
            raise ConfigError(f"[coba] g_min must be a non-negative number, got {self.g_min!r}")
        if not math.isfinite(self.compensation_tau) or self.compensation_tau <= 0:
            raise ConfigError(f"[coba] compensation_tau must be positive, got {self.compensation_tau!r}")
        if self.initial_estimate is not None and not (
            math.isfinite(self.initial_estimate) and self.initial_estimate >= 0
        ):
            raise ConfigError(
                f"[coba] initial_estimate must be a non-negative stiffness, got {self.initial_estimate!r}"
            )
        if self.initial_state not in ("first_sample", "zero"):
            raise ConfigError(f"[coba] initial_state must be 'first_sample' or 'zero', got {self.initial_state!r}")
        object.__setattr__(self, "candidates", cand)
        object.__setattr__(self, "gains", gains)
        self._check_bounds()

    def _check_bounds(self) -> None:
        """The physical bounds of the keys (docs/troubleshooting.md)."""
        for v in self.candidates:
            check_range("[coba] candidates", v, 0.0, MAX_STIFFNESS, "N/m")
        for v in self.gains:
            check_range("[coba] gains", v, -1e6, 1e6)
        check_range("[coba] g_min", self.g_min, 0.0, 1e3, "m")
        check_range("[coba] compensation_tau", self.compensation_tau, 0.0, 1e6, "s", open_low=True)
        if self.initial_estimate is not None:
            check_range("[coba] initial_estimate", self.initial_estimate, 0.0, MAX_STIFFNESS, "N/m")


def _stable_gains_hint(gains: tuple[float, float], model: ModelParams) -> str:
    """'; try gains = [...]' with the first of a few usual gain pairs that is stable for this model
    and differs from ``gains`` (with K_D = 0 the force-derivative gain must be non-zero)."""
    for trial in ((0.001, 0.0), (0.001, 0.001), (0.01, 0.01), (0.1, 0.1)):
        if trial != tuple(gains) and np.max(np.abs(fob_eigenvalues(trial, K_D=model.kd, T_s=model.ts))) < 1.0:
            return f"; try gains = [{trial[0]}, {trial[1]}]"
    return ""


def fob_eigenvalues(gains: tuple[float, float], *, K_D: float, T_s: float) -> np.ndarray:
    """Eigenvalues of the force block of the FOB error dynamics (I - K_c C) Phi.

    trace = 1 - k1 - k2 a + c and determinant = (1 - k1) c, with a = (1 - e^(-K_D T_s))/K_D and
    c = e^(-K_D T_s). (The closed form printed as Theorem 4 does not match these.)
    """
    k1, k2 = gains
    a, c = force_block(K_D, T_s)
    trace = 1.0 - k1 - k2 * a + c
    det = (1.0 - k1) * c
    return np.roots([1.0, -trace, det])


class Coba:
    """COBA estimator over one task axis; needs ``force`` and ``command`` (and ``active_state``
    when compensating)."""

    name = "coba"

    def __init__(self, params: CobaParams, model: ModelParams) -> None:
        eig = fob_eigenvalues(params.gains, K_D=model.kd, T_s=model.ts)
        if np.max(np.abs(eig)) >= 1.0:
            shown = ", ".join(f"{v:.4g}" for v in eig)
            raise ModelError(
                f"[coba] gains {list(params.gains)} make the force-observer error unstable "
                f"(eigenvalues {shown}; both need |lambda| < 1){_stable_gains_hint(params.gains, model)}"
            )
        self.params = params
        self.model = model
        self.required_signals: tuple[str, ...] = ("force", "command") + (("active_state",) if params.compensate else ())
        self._Phi = [discretize(K, K_D=model.kd, T_s=model.ts, d=model.delay).Phi for K in params.candidates]
        n = 2 + model.delay
        self._n = n
        self._Gamma = np.zeros(n)
        self._Gamma[-1] = 1.0
        self._K_c = np.zeros(n)
        self._K_c[:2] = params.gains
        self._alpha = -math.expm1(-model.ts / params.compensation_tau)
        self._initial_estimate = (
            model.nominal_stiffness if params.initial_estimate is None else float(params.initial_estimate)
        )
        self.reset()

    def reset(self) -> None:
        self._x: list[np.ndarray] | None = None  # FOB states, set at the first sample
        self._u_prev = 0.0
        self._p_lp: float | None = None
        self._estimate = self._initial_estimate
        self.quality = 0.0

    def _compensated_command(self, sample: Mapping[str, float]) -> float:
        u = float(sample["command"])
        if not self.params.compensate:
            return u
        p = float(sample["active_state"])
        self._p_lp = p if self._p_lp is None else self._p_lp + self._alpha * (p - self._p_lp)
        return u + self._p_lp  # eq. 4.26

    def step(self, sample: Mapping[str, float]) -> float:
        """Take one sample (``force`` y_k [N], ``command`` u_k, optionally ``active_state``) and
        return the estimate K_s,k [N/m]; the quality |G_k| [m] is left in ``self.quality``."""
        y = float(sample["force"])
        if any(abs(float(sample[name])) > MAX_MAGNITUDE for name in self.required_signals):
            check_magnitudes(sample, self.required_signals, "coba")
        if self._x is None:
            x0 = np.zeros(self._n)
            if self.params.initial_state == "first_sample":
                x0[0] = y
            self._x = [x0.copy(), x0.copy()]
        states = self._x
        y_c = []
        for i, Phi_c in enumerate(self._Phi):
            x_pred = Phi_c @ states[i] + self._Gamma * self._u_prev
            y_prior = x_pred[0]  # eq. 4.4
            states[i] = x_pred + self._K_c * (y - y_prior)  # eq. 4.2
            y_c.append(states[i][0])
        K1, K2 = self.params.candidates
        G = (y_c[0] - y_c[1]) / (K2 - K1)  # eq. 4.12
        phi = (y - y_c[1]) - G * K2  # eq. 4.13
        if G != 0.0 and abs(G) >= self.params.g_min:  # eq. 4.15
            self._estimate = -phi / G  # eq. 4.14
        self.quality = abs(G)
        self._u_prev = self._compensated_command(sample)
        return self._estimate

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals (arrays of shape (N,)); equals a loop over ``step``.

        Both FOB states are h + K_sc g (module docstring), so G_k = -g_k, phi_k = y_k - h_k and the
        estimate is (y_k - h_k) / g_k: the candidates cancel. Only the force error e = y - h and
        g are filtered; everything else is a few element-wise passes into preallocated arrays.
        """
        require_signals(signals, self.required_signals, "coba")
        check_magnitudes(signals, self.required_signals, "coba")
        y = np.asarray(signals["force"], dtype=np.float64)
        N = y.shape[0]
        for name in self.required_signals:
            if np.shape(signals[name]) != (N,):
                raise ValueError(f"signal {name!r} has shape {np.shape(signals[name])}, force has ({N},)")
        d = self.model.delay
        head = min(N, d + 1)  # g_k = 0 until the first command has passed the delay
        tail = N - head
        v = self._drive(signals, tail)
        k1, k2 = self.params.gains
        a_, c_ = force_block(self.model.kd, self.model.ts)
        g_unit = discretize(1.0, K_D=self.model.kd, T_s=self.model.ts, d=d).Phi[:2, 2]
        # z_k = M z_{k-1} + k_c y_k + K_sc b v_k, M = (I - k_c e1^T) Phi_1, b = (I - k_c e1^T) g:
        # the force states of both FOBs are h + K_sc g with h driven by y and g by v.
        M = np.array([[1 - k1, (1 - k1) * a_], [-k2, c_ - k2 * a_]])
        b = np.array([(1 - k1) * g_unit[0], g_unit[1] - k2 * g_unit[0]])
        h_init = y[0] if (self.params.initial_state == "first_sample" and N) else 0.0
        estimate = np.empty(N)
        quality = np.empty(N)
        quality[:head] = 0.0  # estimate[:head] is rejected below and needs no value
        if k2 == 0.0:
            self._run_fused(y, v, head, M, b, h_init, estimate, quality)
            return EstimatorTrace(name=self.name, estimate=estimate, extra={"quality": quality}, quality_unit="m")
        elif tail:
            e = y - linear_recursion(M, y, np.array([k1, k2]), np.array([h_init, 0.0]))
            g = linear_recursion(M, v, b, np.zeros(2))
            np.abs(g, out=quality[head:])
            with np.errstate(divide="ignore", invalid="ignore"):
                np.divide(e[head:], g, out=estimate[head:])
        # eq. 4.15: accept when G != 0 and |G| >= G_min (NaN is rejected, as in step()); the first
        # d + 1 samples have G = 0 and are rejected
        accept = quality >= self.params.g_min if self.params.g_min > 0.0 else quality > 0.0
        fill_held(estimate, accept, self._initial_estimate)
        return EstimatorTrace(name=self.name, estimate=estimate, extra={"quality": quality}, quality_unit="m")

    def _drive(self, signals: Mapping[str, np.ndarray], tail: int) -> np.ndarray:
        """v_k = u_c[k-1-d] for k > d, the delayed command that drives the force state into sample
        k (the first ``tail`` commands), plus the low-passed active state when compensating."""
        v = np.asarray(signals["command"], dtype=np.float64)[:tail]
        if self.params.compensate and tail:
            from scipy.signal import lfilter  # imported here: scipy.signal takes most of a second

            p = np.asarray(signals["active_state"], dtype=np.float64)[:tail]
            a = self._alpha
            # p_bar_k = p_bar_{k-1} + a (p_k - p_bar_{k-1}) from p_bar_{-1} = p_0, so p_bar_0 = p_0 (eq. 4.26)
            p_lp, _ = lfilter([a], [1.0, -(1.0 - a)], p, zi=[(1.0 - a) * p[0]])
            v = np.add(v, p_lp, out=p_lp)
        return v

    def _run_fused(
        self,
        y: np.ndarray,
        v: np.ndarray,
        head: int,
        M: np.ndarray,
        b: np.ndarray,
        h_init: float,
        estimate: np.ndarray,
        quality: np.ndarray,
    ) -> None:
        """``run`` for k2 = 0, into ``estimate`` and ``quality``: the three first-order passes, the
        gate (eq. 4.15) and the held estimate in one compiled loop.

        M is upper-triangular and h has one state: h_k = p h_{k-1} + k1 y_k with p = 1 - k1, so
        e_k = y_k - h_k = p (y_k - y_{k-1}) + p e_{k-1}, one pass without the cancellation y - h.
        g: the second state first (pole c), folded into the numerator of the first (pole p).
        """
        p_ = M[0, 0]
        # s: numerator [b_s0, b_s1], pole c = M[1, 1]; then g: pole p
        b_s = [b[0], M[0, 1] * b[1] - b[0] * M[1, 1]]
        coba_fused = _fused_kernel()
        coba_fused(
            np.ascontiguousarray(y),
            np.ascontiguousarray(v),
            head,
            p_,
            float(b_s[0]),
            float(b_s[1]),
            float(M[1, 1]),
            -p_ * h_init,  # the force error filter starts from h_{-1} = h_init
            float(self.params.g_min),
            float(self._initial_estimate),
            estimate,
            quality,
        )


def _fused_kernel():  # type: ignore[no-untyped-def]
    """COBA's fused loop: the compiled C module when the install built it, else the numba kernel
    (the same arithmetic, so the same numbers; numba only takes ~0.3 s longer to start)."""
    try:
        from stiffcli.estimators._coba_c import coba_fused
    except ImportError:
        from stiffcli.estimators._coba_kernels import coba_fused
    return coba_fused

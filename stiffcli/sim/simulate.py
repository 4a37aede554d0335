"""The closed force-control loop of thesis ch. 6, producing the signals a controller log holds.

Per sample k the true plant moves exactly (zero-order hold, input delay d samples): the task
position obeys X'' + K_D X' = u~(t - T_d) with u~ = u + p(o) the command plus an optional additional
disturbance. The force follows from the environment:

- ``spring``: always in contact, dF = K_s(t) dX (K_s constant or piecewise in time, sec. 6.5.2);
  for a constant K_s this is F = K_s (X - X0), the force-state plant G(s) of eq. 3.12.
- ``surface``: a unilateral spring at X0 (sec. 6.5.3), F = K_s (X - X0) while X < X0, else 0:
  free space, impact and contact are real.

The measured force y_k = F_k + bias + noise feeds the AOB force controller, which computes u_k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stiffcli.config import CANONICAL_SIGNALS
from stiffcli.errors import ConfigError
from stiffcli.model.aob import ForceController
from stiffcli.model.params import ModelParams
from stiffcli.model.plant import discretize
from stiffcli.sim.adapt import Adapter, AdaptRule, OnlineEstimator
from stiffcli.sim.inputs import (
    FORCE_LIMIT,
    POSITION_LIMIT,
    STIFFNESS_LIMIT,
    TIME_LIMIT,
    InputForce,
    StepInput,
    bounded,
)

__all__ = ["Disturbance", "SimConfig", "SimResult", "simulate", "time_base", "SIGNALS", "MAX_DURATION", "MAX_SAMPLES"]

MAX_DURATION = 86_400.0  # a run is at most 24 h [s]...
MAX_SAMPLES = 100_000_000  # ...and at most 1e8 samples (800 MB per signal)
SEED_LIMIT = 2**63  # seeds are whole numbers in [0, 2**63): numpy's generator takes them, TOML stores them

SIGNALS = CANONICAL_SIGNALS[1:]  # what a simulated run records besides t


@dataclass(frozen=True)
class Disturbance:
    """Additional input disturbance p_k(o) (thesis sec. 3.3.2), referred to the plant input.

    ``constant``: p = level. ``two_level``: p = -level while the end effector moves towards the
    object (X' < 0) and +level while it leaves it, the friction-like pattern of Fig. 7.5.
    """

    kind: str = "none"
    level: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("none", "constant", "two_level"):
            raise ConfigError(f"disturbance kind must be none, constant or two_level, got {self.kind!r}")
        if not math.isfinite(self.level):
            raise ConfigError(f"disturbance level must be finite, got {self.level!r}")
        bounded("disturbance level", self.level, -FORCE_LIMIT, FORCE_LIMIT, "N")


@dataclass(frozen=True)
class SimConfig:
    """One simulated run.

    Attributes:
        model: control design parameters; ``model.nominal_stiffness`` is K_sn.
        duration: length of the run [s].
        stiffness: ((t_0, K_0), (t_1, K_1), ...): true stiffness [N/m] from each time on.
        environment: "spring" (always in contact) or "surface" (contact only below X0).
        surface_position: X0 [m].
        start_position: initial end-effector position [m] (above X0 for free space first).
        input_force: the input force f_k generator.
        noise_std: force-sensor noise standard deviation [N].
        bias: force-sensor bias [N]; ``bias_after_contact`` replaces it after the first contact.
        disturbance: additional input disturbance p_k(o).
        seed: seed of the random generator (noise and random input forces).
        adapt: adapt K_sn online from an estimator (sec. 3.2.3); ``simulate`` then needs that
            estimator.
    """

    model: ModelParams = field(default_factory=ModelParams)
    duration: float = 2.0
    stiffness: tuple[tuple[float, float], ...] = ((0.0, 1000.0),)
    environment: str = "spring"
    surface_position: float = 0.0
    start_position: float = 0.0
    input_force: InputForce = field(default_factory=StepInput)
    noise_std: float = 0.0
    bias: float = 0.0
    bias_after_contact: float | None = None
    disturbance: Disturbance = field(default_factory=Disturbance)
    seed: int = 0
    adapt: AdaptRule | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"duration must be positive, got {self.duration!r}")
        self._check_size()
        if self.environment not in ("spring", "surface"):
            raise ConfigError(f"environment must be 'spring' or 'surface', got {self.environment!r}")
        if not self.stiffness:
            raise ConfigError("the stiffness schedule is empty")
        times = [t for t, _ in self.stiffness]
        if times != sorted(times):
            raise ConfigError(f"stiffness schedule times must be increasing, got {times}")
        for t, k in self.stiffness:
            if not (math.isfinite(k) and k >= 0):
                raise ConfigError(f"stiffness values must be non-negative, got {k!r}")
            bounded("a stiffness value", k, 0.0, STIFFNESS_LIMIT, "N/m")
            bounded("a stiffness schedule time", t, -TIME_LIMIT, TIME_LIMIT, "s")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ConfigError(f"noise std must be non-negative, got {self.noise_std!r}")
        bounded("noise std", self.noise_std, 0.0, FORCE_LIMIT, "N")
        bounded("bias", self.bias, -FORCE_LIMIT, FORCE_LIMIT, "N")
        if self.bias_after_contact is not None:
            bounded("bias after contact", self.bias_after_contact, -FORCE_LIMIT, FORCE_LIMIT, "N")
        bounded("surface position", self.surface_position, -POSITION_LIMIT, POSITION_LIMIT, "m")
        bounded("start position", self.start_position, -POSITION_LIMIT, POSITION_LIMIT, "m")

    def _check_size(self) -> None:
        """The duration within MAX_DURATION and MAX_SAMPLES; the seed one numpy's generator takes."""
        if self.duration > MAX_DURATION or self.duration / self.model.ts + 1 > MAX_SAMPLES:
            raise ConfigError(
                f"duration must be at most {MAX_DURATION:g} s (24 h) and {MAX_SAMPLES:.0e} samples at ts = "
                f"{self.model.ts:g} s, got {self.duration!r} s; simulate shorter runs"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < SEED_LIMIT:
            raise ConfigError(f"seed must be a whole number in [0, 2**63), got {self.seed!r}")

    @property
    def n_samples(self) -> int:
        return int(math.floor(self.duration / self.model.ts + 1e-9)) + 1


@dataclass(frozen=True)
class SimResult:
    """Signals of a simulated run, each of shape (N,), keyed like the canonical log columns."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    config: SimConfig


def time_base(n: int, ts: float) -> np.ndarray:
    """Sample times k * ts [s], computed from whole nanoseconds so that a log written with integer
    nanosecond stamps (MCAP, bags) reads back to the very same floats."""
    return (np.arange(n, dtype=np.int64) * round(ts * 1e9)).astype(np.float64) / 1e9


def _stiffness_at(schedule: tuple[tuple[float, float], ...], t: np.ndarray) -> np.ndarray:
    K = np.full(t.shape, schedule[0][1])
    for t_i, K_i in schedule:
        K[t >= t_i - 1e-12] = K_i
    return K


def simulate(config: SimConfig, *, estimator: OnlineEstimator | None = None) -> SimResult:
    """Run the closed loop and return the logged signals. Deterministic for a given seed.

    With ``config.adapt``, ``estimator`` (built for ``config.adapt.estimator``) runs on every
    sample and the controller's K_sn follows it by the rule of ``stiffcli.sim.adapt``.

    Raises:
        ConfigError: if ``config.adapt`` is set and no estimator is given.
    """
    adapter = _adapter(config, estimator)
    m = config.model
    rng = np.random.default_rng(config.seed)
    N = config.n_samples
    t = time_base(N, m.ts)
    f = config.input_force.sample(t, rng)
    noise = rng.standard_normal(N) * config.noise_std if config.noise_std > 0 else np.zeros(N)
    K_true = _stiffness_at(config.stiffness, t)
    unit = discretize(1.0, K_D=m.kd, T_s=m.ts, d=m.delay)  # position plant: K_s = 1
    (p11, p12), p22 = unit.Phi[0, :2], unit.Phi[1, 1]
    g1, g2 = unit.Phi[0, 2], unit.Phi[1, 2]
    controller = ForceController(m)
    surface = config.environment == "surface"
    X0 = config.surface_position
    X, V = config.start_position, 0.0
    F = K_true[0] * min(X - X0, 0.0) if surface else K_true[0] * (X - X0)
    delay_line = [0.0] * m.delay  # applied inputs u~_{k-d} ... u~_{k-1}
    touched = False
    out = {name: np.empty(N) for name in SIGNALS}
    dist = config.disturbance
    for k in range(N):
        if k > 0:
            u_acting = delay_line.pop(0) if delay_line else 0.0
            X_prev = X
            X, V = p11 * X + p12 * V + g1 * u_acting, p22 * V + g2 * u_acting
            if surface:
                F = K_true[k] * min(X - X0, 0.0)
            else:
                F = F + K_true[k] * (X - X_prev)
        in_contact = F != 0.0
        touched = touched or in_contact
        bias = config.bias_after_contact if (touched and config.bias_after_contact is not None) else config.bias
        y = F + bias + noise[k]
        u = controller.step(y, f[k])
        delay_line.append(u + _disturbance(dist, V))
        out["force"][k] = y
        out["command"][k] = u
        out["reference"][k] = f[k]
        out["position"][k] = X
        out["active_state"][k] = controller.aob.p_hat
        out["nominal_stiffness"][k] = controller.K_sn
        out["stiffness"][k] = K_true[k] if (not surface or in_contact) else 0.0
        if adapter is not None and estimator is not None:
            _adapt(adapter, estimator, controller, k, float(t[k]), {"force": y, "command": u, "reference": float(f[k])})
    return SimResult(t=t, signals=out, config=config)


def _adapter(config: SimConfig, estimator: OnlineEstimator | None) -> Adapter | None:
    """The K_sn adapter of ``config.adapt`` (None without it), with ``estimator`` reset."""
    if config.adapt is None:
        return None
    if estimator is None:
        raise ConfigError(f"adapting K_sn needs the {config.adapt.estimator} estimator")
    adapter = Adapter(config.adapt, config.model.ts)
    estimator.reset()
    return adapter


def _disturbance(dist: Disturbance, V: float) -> float:
    """The input disturbance p_o added to the command at velocity V (``config.disturbance``)."""
    if dist.kind == "constant":
        return dist.level
    if dist.kind == "two_level":
        return -dist.level if V < 0 else dist.level
    return 0.0


def _adapt(
    adapter: Adapter,
    estimator: OnlineEstimator,
    controller: ForceController,
    k: int,
    t_k: float,
    sample: dict[str, float],
) -> None:
    """Sample k's estimate, from the logged ``sample`` and the controller's state; retune the
    controller when the adaptation rule moves K_sn (it acts from sample k + 1)."""
    sample = {**sample, "active_state": controller.aob.p_hat, "nominal_stiffness": controller.K_sn}
    K_next = adapter.update(k, t_k, estimator.step(sample), controller.K_sn)
    if K_next != controller.K_sn:
        controller.retune(K_next)

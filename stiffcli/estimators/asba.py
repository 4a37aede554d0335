"""ASBA, the active-state based algorithm (thesis sec. 4.2, Algorithms 1-2, Theorem 1).

Offline, for every pair (K_sn, K_sc) of nominal and candidate stiffness, the closed loop (plant with
K_sc, controller and AOB designed for K_sn, steady Kalman gains) is driven by a unit step of the
reference r; the AOB active state's response I^{K_sn,K_sc}, truncated to T_I samples, goes into a
bank cached on disk. Online, every candidate's expected active state is the convolution of its curve
with the reference differences over the last w samples (eq. 4.1, Theorem 1); the candidate whose
curve is closest to the measured active state over T_LSE samples is the proposal, and a proposal
that stays the same for t_u (above K_sn) or t_o (below) samples becomes the estimate (Algorithm 1).
Candidate curves are valid only while a large reference variation lies within the last w samples:
|dr_j| >= T_L times the mean |r| over the w2 samples before j (Algorithm 2, step 1). A curve is the
response under one design, so a change of K_sn (online adaptation) also ends the validity, until the
next large variation after it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import ClassVar

import numpy as np

from stiffcli.errors import ConfigError, StiffcliError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals
from stiffcli.model.aob import steady_kalman_gain
from stiffcli.model.controller import design_force_loop
from stiffcli.model.params import MAX_STIFFNESS, ModelParams
from stiffcli.model.plant import advance

__all__ = ["AsbaParams", "Asba", "CurveBank", "active_state_step_response", "default_cache_dir"]


def _default_candidates() -> tuple[float, ...]:
    return tuple(float(k) for k in range(100, 6001, 100))


@dataclass(frozen=True)
class AsbaParams:
    """ASBA parameters (thesis sec. 4.2.4). Table 6.2 is garbled in the source; the defaults are
    the one consistent set the thesis gives, its illustrative example of sec. 4.2.5 (w = w2 = 835,
    T_L = 0.1, T_LSE = 12, t_u = 6), with S and T_I of sec. 6.4 and t_o = 20 of Table 6.2.

    Attributes:
        candidates: the candidate stiffness set S [N/m], increasing.
        t_i: length T_I of the step responses [s].
        w: convolution window [samples]; None means the whole curve (T_I).
        w2: window of the mean |r| that a large variation is compared with [samples].
        t_l: T_L, how many times that mean a reference variation must exceed.
        t_lse: window of the least-squares match [samples].
        t_u: proposals above K_sn must agree for t_u samples before they are accepted.
        t_o: proposals below K_sn must agree for t_o samples.
        initial_estimate: held until the first accepted estimate [N/m]; None means K_sn.
        max_residual: the match residual (docs/asba.md) above which a match is poor: a proposal is
            accepted only with a residual at most this, and a held estimate whose residual exceeds it
            while another candidate's is lower by more than it becomes NaN (no estimate). A large
            value (1e9, or ``inf`` in Python) turns this off (the thesis's Algorithm 1). A held
            estimate is also kept while the best candidate's residual is good: that one is accepted soon.
        noise_ratio: a held estimate is also kept while the active state since the last large variation
            is within what noise explains: its rms is at most this many times the rms of the active
            state over the w2 samples before that variation (docs/asba.md). 0 turns this off.
        cache: cache the curve bank on disk (under $XDG_CACHE_HOME/stiffcli or ~/.cache/stiffcli).
    """

    TABLE: ClassVar[str] = "asba"  # the config table of these parameters

    candidates: tuple[float, ...] = field(default_factory=_default_candidates)
    t_i: float = 2.0
    w: int | None = 835
    w2: int = 835
    t_l: float = 0.1
    t_lse: int = 12
    t_u: int = 6
    t_o: int = 20
    initial_estimate: float | None = None
    max_residual: float = 0.1
    noise_ratio: float = 4.0
    cache: bool = True

    def __post_init__(self) -> None:
        cand = tuple(float(v) for v in self.candidates)
        if len(cand) < 2 or any(not math.isfinite(v) or v <= 0 for v in cand) or list(cand) != sorted(set(cand)):
            raise ConfigError("[asba] candidates must be at least two distinct positive stiffnesses, increasing")
        object.__setattr__(self, "candidates", cand)
        if not (math.isfinite(self.t_i) and self.t_i > 0):
            raise ConfigError(f"[asba] t_i must be a positive time [s], got {self.t_i!r}")
        for name in ("w2", "t_lse", "t_u", "t_o"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name in ("t_u", "t_o") else 1):
                raise ConfigError(f"[asba] {name} must be a whole number of samples, got {value!r}")
        if self.w is not None and (isinstance(self.w, bool) or not isinstance(self.w, int) or self.w < 1):
            raise ConfigError(f"[asba] w must be a whole number of samples >= 1, got {self.w!r}")
        if not (math.isfinite(self.t_l) and self.t_l > 0):
            raise ConfigError(f"[asba] t_l must be positive, got {self.t_l!r}")
        if self.initial_estimate is not None and not (
            math.isfinite(self.initial_estimate) and self.initial_estimate >= 0
        ):
            raise ConfigError(
                f"[asba] initial_estimate must be a non-negative stiffness, got {self.initial_estimate!r}"
            )
        if isinstance(self.max_residual, bool) or not (self.max_residual > 0):  # also False for NaN
            raise ConfigError(f"[asba] max_residual must be a positive number (1e9: off), got {self.max_residual!r}")
        if isinstance(self.noise_ratio, bool) or not (math.isfinite(self.noise_ratio) and self.noise_ratio >= 0):
            raise ConfigError(f"[asba] noise_ratio must be a non-negative number (0: off), got {self.noise_ratio!r}")
        self._check_bounds()

    def _check_bounds(self) -> None:
        """The physical bounds of the keys (docs/troubleshooting.md)."""
        for v in self.candidates:
            check_range("[asba] candidates", v, 0.0, MAX_STIFFNESS, "N/m", open_low=True)
        check_range("[asba] t_i", self.t_i, 0.0, 60.0, "s", open_low=True)
        check_range("[asba] t_l", self.t_l, 0.0, 1e6, open_low=True)
        for name in ("w", "w2", "t_u", "t_o"):
            if getattr(self, name) is not None:
                check_range(f"[asba] {name}", getattr(self, name), 0, 10_000_000, "samples")
        check_range("[asba] t_lse", self.t_lse, 1, 100_000, "samples")
        check_range("[asba] noise_ratio", self.noise_ratio, 0.0, 1e6)
        if not math.isinf(self.max_residual):  # inf (Python only) turns the residual test off
            check_range("[asba] max_residual", self.max_residual, 0.0, 1e9, open_low=True)
        if self.initial_estimate is not None:
            check_range("[asba] initial_estimate", self.initial_estimate, 0.0, MAX_STIFFNESS, "N/m")


def active_state_step_response(params: ModelParams, K_sn: float, K_sc: np.ndarray, n: int) -> np.ndarray:
    """I^{K_sn,K_sc}: the active state after a unit step of the reference r at k = 0, shape (len(K_sc), n).

    The loop starts at rest; the plant has stiffness K_sc, the controller and AOB are designed for K_sn
    with steady Kalman gains (a log's step comes long after the gains have converged).
    """
    design = design_force_loop(params, K_sn)
    gain = steady_kalman_gain(design, params)
    nx = design.plant.n
    L_r = design.L_r
    K_sc = np.atleast_1d(np.asarray(K_sc, dtype=float))
    m = K_sc.shape[0]
    # each candidate's plant is discretised as the observer's own model is (so I^{K_sn,K_sn} = 0)
    step = partial(advance, K_D=params.kd, T_s=params.ts)
    x = np.zeros((m, nx))  # true plant states
    xh = np.zeros((m, nx + 1))  # AOB states
    u_prev = np.zeros(m)
    out = np.empty((m, n))
    for k in range(n):
        if k > 0:
            x = step(x, u_prev, K_sc)
        # eq. 3.28, with the same kernel as the plant so that a candidate equal to K_sn gives exactly 0
        pred = step(xh[:, :nx], u_prev + xh[:, nx], design.K_sn)
        innovation = x[:, 0] - pred[:, 0]
        xh = np.concatenate([pred, xh[:, nx:]], axis=1) + innovation[:, None] * gain[None, :]
        u_prev = 1.0 - xh[:, :nx] @ L_r - xh[:, nx]  # u_k = r_k - L_r x_k - p_k with r = 1
        out[:, k] = xh[:, nx]
    return out


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "stiffcli"


class CurveBank:
    """Step responses I^{K_sn,K_sc} for the candidates, per nominal stiffness, cached on disk.

    The cache file is keyed by the model parameters (K_sn excluded), the candidates and T_I; rows for
    nominal stiffnesses not yet in it are computed and added.
    """

    def __init__(
        self,
        model: ModelParams,
        candidates: tuple[float, ...],
        n: int,
        *,
        cache: bool = True,
        cache_dir: Path | None = None,
    ) -> None:
        self.model, self.candidates, self.n = model, np.asarray(candidates, dtype=float), n
        key = {k: v for k, v in asdict(model).items() if k != "nominal_stiffness"}
        key.update(candidates=list(candidates), n=n, version=3)
        import hashlib  # for the bank's cache only: not loaded with the estimators
        import zipfile

        digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
        self.path = (cache_dir or default_cache_dir()) / f"asba-bank-{digest}.npz" if cache else None
        self.rows: dict[float, np.ndarray] = {}
        self.computed = 0
        if self.path is not None and self.path.is_file():
            try:
                with np.load(self.path) as data:
                    for k_sn, row in zip(data["k_sn"], data["curves"], strict=True):
                        self.rows[float(k_sn)] = row
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
                self.rows = {}  # a damaged cache (also truncated, empty or failing its CRC) is recomputed
            if not all(self._fits(k_sn, row) for k_sn, row in self.rows.items()):
                self.rows = {}  # a cache with numbers no computation gives is recomputed too

    def _fits(self, k_sn: float, row: np.ndarray) -> bool:
        """A cached row is a finite float curve per candidate and sample, for a positive K_sn."""
        return (
            math.isfinite(k_sn)
            and k_sn > 0
            and row.dtype == np.float64
            and row.shape == (self.candidates.shape[0], self.n)
            and bool(np.isfinite(row).all())
        )

    def row(self, K_sn: float) -> np.ndarray:
        """Curves for nominal stiffness K_sn, shape (len(candidates), n)."""
        K_sn = float(K_sn)
        if K_sn not in self.rows:
            self.rows[K_sn] = active_state_step_response(self.model, K_sn, self.candidates, self.n)
            self.computed += 1
        return self.rows[K_sn]

    def ensure(self, nominals: np.ndarray) -> None:
        """Compute the rows of every K_sn in ``nominals`` and save the cache if anything was added."""
        before = self.computed
        for k in np.unique(nominals):
            self.row(float(k))
        if self.computed > before and self.path is not None:
            self._save(self.path)

    def _save(self, path: Path) -> None:
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            keys = sorted(self.rows)
            np.savez(tmp, k_sn=np.array(keys), curves=np.stack([self.rows[k] for k in keys]))
            os.replace(tmp, path)
        except OSError:
            pass  # a cache that cannot be written only costs time
        finally:  # also when a stop signal interrupts the write
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)


RATIO_CAP = 1e6  # the residual and noise ratio written out: larger values (inf where p_hat is 0) as this
MAX_CURVE = 1_000_000  # samples of a step response (t_i / ts): the bank holds one per candidate and K_sn


class Asba:
    """ASBA over one task axis; needs ``reference`` (the input force f_k) and ``active_state``.

    The nominal stiffness comes from the ``nominal_stiffness`` signal when the log has it, else from
    the model; each K_sn in use gets its own row of candidate curves.
    """

    name = "asba"
    required_signals: tuple[str, ...] = ("reference", "active_state")

    def __init__(self, params: AsbaParams, model: ModelParams, *, cache_dir: Path | None = None) -> None:
        self.params, self.model = params, model
        if params.t_i / model.ts > MAX_CURVE:
            raise ConfigError(
                f"[asba] t_i = {params.t_i!r} s is {params.t_i / model.ts:.3g} samples at ts = {model.ts:g} s, "
                f"more than the {MAX_CURVE:.0e} allowed; use a shorter t_i"
            )
        self.n_curve = int(round(params.t_i / model.ts)) + 1
        self.w = min(params.w if params.w is not None else self.n_curve, self.n_curve)
        self.bank = CurveBank(model, params.candidates, self.n_curve, cache=params.cache, cache_dir=cache_dir)
        self.candidates = np.asarray(params.candidates)
        self._initial = model.nominal_stiffness if params.initial_estimate is None else params.initial_estimate
        self._dc_gains: dict[float, float] = {}
        # a held estimate is contradicted only once a good proposal would have been accepted
        self._grace = params.t_lse + max(params.t_u, params.t_o)
        self.reset()

    def reset(self) -> None:
        w = self.w
        self._dr = np.zeros(w + 1)  # dr_k ... dr_{k-w}, newest first
        self._absr = np.zeros(self.params.w2)  # |r| of the previous w2 samples, newest first
        self._r_prev = 0.0
        self._k = 0
        self._last_large = -(10**18)
        self._last_retune = -(10**18)  # the last sample at which K_sn changed
        self._K_sn_prev: float | None = None
        self._err = np.zeros((self.params.t_lse, self.candidates.shape[0]))  # squared errors, ring
        self._valid_run = 0
        self._proposals: list[float] = []
        self._estimate = float(self._initial)
        m = self.candidates.shape[0]
        self._a2 = np.zeros(self.params.t_lse)  # p_hat^2 of the last t_lse samples, ring
        self._E, self._P, self._since = np.zeros(m), 0.0, 0  # sums since the last large variation
        self._a2_before = np.zeros(self.params.w2)  # p_hat^2 of the previous w2 samples, newest first
        self._pre = math.nan  # mean p_hat^2 over the w2 samples before the last large variation
        self.residual = math.nan  # the match residual of the estimate step() returned last
        self.noise_ratio = math.nan  # the rms ratio of the active state to its level before the step

    def _stretch_rho(self) -> np.ndarray:
        """Each candidate's match residual at this sample (a full least-squares window is valid)."""
        if self._since >= self.params.t_lse:
            return _ratio(self._E, self._P)
        return _ratio(self._err.sum(axis=0), float(self._a2.sum()))

    def _L1(self, K_sn: float) -> float:
        if K_sn not in self._dc_gains:
            self._dc_gains[K_sn] = design_force_loop(self.model, K_sn).L_1
        return self._dc_gains[K_sn]

    def step(self, sample: Mapping[str, float]) -> float:
        """Take ``reference`` f_k [N], ``active_state`` and optionally ``nominal_stiffness``; return K_s,k."""
        p = self.params
        if abs(float(sample["reference"])) > MAX_MAGNITUDE or abs(float(sample["active_state"])) > MAX_MAGNITUDE:
            check_magnitudes(sample, self.required_signals, "asba")
        K_sn = float(sample.get("nominal_stiffness", self.model.nominal_stiffness))
        if self._K_sn_prev is not None and K_sn != self._K_sn_prev:
            self._last_retune = self._k
        self._K_sn_prev = K_sn
        r = self._L1(K_sn) * float(sample["reference"])
        dr = r - self._r_prev
        mean_abs = float(np.mean(self._absr[: min(self._k, p.w2)])) if self._k > 0 else 0.0
        if dr != 0.0 and abs(dr) >= p.t_l * mean_abs:
            self._last_large = self._k
            self._E[:], self._P, self._since = 0.0, 0.0, 0
            self._pre = _mean_before(self._a2_before[: min(self._k, p.w2)])
        self._dr = np.roll(self._dr, 1)
        self._dr[0] = dr
        self._absr = np.roll(self._absr, 1)
        self._absr[0] = abs(r)
        self._r_prev = r
        valid = self._k - self._last_large < self.w and self._last_retune < self._last_large
        curves = self.bank.row(K_sn)[:, : self.w + 1]
        predicted = curves @ self._dr[: curves.shape[1]]  # eq. 4.1
        a = float(sample["active_state"])
        self._err = np.roll(self._err, 1, axis=0)
        self._err[0] = (a - predicted) ** 2
        self._a2 = np.roll(self._a2, 1)
        self._a2[0] = a * a
        self._a2_before = np.roll(self._a2_before, 1)
        self._a2_before[0] = a * a
        self._E += self._err[0]
        self._P += a * a
        self._since += 1
        self._valid_run = self._valid_run + 1 if valid else 0
        self._k += 1
        if self._valid_run < p.t_lse:
            self._proposals.clear()
            return self._estimate
        c = int(np.argmin(self._err.sum(axis=0)))
        proposal = float(self.candidates[c])
        rho = self._stretch_rho()
        self._proposals.append(proposal)
        need = p.t_u if proposal > K_sn else p.t_o
        recent = self._proposals[-(need + 1) :]
        if proposal != K_sn and len(recent) == need + 1 and all(v == proposal for v in recent):
            if rho[c] <= p.max_residual:
                self._estimate = proposal
        del self._proposals[: max(0, len(self._proposals) - (max(p.t_u, p.t_o) + 1))]
        held = self._held_rho(self._estimate, K_sn, rho)
        ms_ratio = _ms_ratio(self._P, self._since, self._pre) if self._since >= p.t_lse else math.nan
        quiet = bool(ms_ratio <= p.noise_ratio**2)  # within noise: nothing to contradict the estimate
        if self._since >= self._grace and not quiet and _contradicted(held, float(rho.min()), p.max_residual):
            self._estimate = math.nan
        self.residual = float(np.minimum(held, RATIO_CAP)) if math.isfinite(self._estimate) else math.nan
        self.noise_ratio = float(np.minimum(math.sqrt(ms_ratio), RATIO_CAP))
        return self._estimate

    def _held_rho(self, estimate: float, K_sn: float, rho: np.ndarray) -> float:
        """The match residual of a held estimate: its candidate's, 1 (or 0) for K_sn outside S
        (the zero curve), NaN for NaN or a value outside S."""
        hit = np.flatnonzero(self.candidates == estimate)
        if hit.size:
            return float(rho[hit[0]])
        if estimate == K_sn:
            return 1.0 if (self._P if self._since >= self.params.t_lse else float(self._a2.sum())) > 0 else 0.0
        return math.nan

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        """Estimate over whole signals; equals a loop over ``step``."""
        require_signals(signals, self.required_signals, "asba")
        check_magnitudes(signals, self.required_signals, "asba")
        p = self.params
        f = np.asarray(signals["reference"], dtype=float)
        a = np.asarray(signals["active_state"], dtype=float)
        N = f.shape[0]
        if "nominal_stiffness" in signals:
            K_sn = np.asarray(signals["nominal_stiffness"], dtype=float)
        else:
            K_sn = np.full(N, float(self.model.nominal_stiffness))
        if N == 0:
            return EstimatorTrace(self.name, np.empty(0), {"proposal": np.empty(0)})
        if not np.isfinite(K_sn).all() or (K_sn <= 0).any():
            raise StiffcliError("asba needs a positive, finite nominal stiffness at every sample")
        self.bank.ensure(K_sn)
        L1 = {k: self._L1(k) for k in np.unique(K_sn)}
        r = f * np.vectorize(L1.__getitem__, otypes=[float])(K_sn)
        dr = np.diff(r, prepend=0.0)
        valid, large = self._valid(r, dr, K_sn)
        # Only samples in a valid run of at least t_lse samples enter a least-squares window: their
        # candidate active states (eq. 4.1) are computed, run by run, and nothing else.
        run_len = _run_lengths(valid)
        ok = run_len >= p.t_lse
        stops = np.flatnonzero(ok & np.append(~ok[1:], True)) + 1  # ends of the runs that propose
        starts = stops - run_len[stops - 1]
        proposal, rho_prop, rho_min = np.full(N, np.nan), np.full(N, np.nan), np.full(N, np.nan)
        pre, ms_ratio = _levels_before(a, large, p.w2), np.full(N, np.nan)
        for s, t in zip(starts.tolist(), stops.tolist(), strict=True):
            run = _Run(s, t, dr, a, large, float(K_sn[s]))  # K_sn is constant over a valid run
            self._propose_run(run, proposal, rho_prop, rho_min, (pre, ms_ratio))
        held, accepted = self._accept(proposal, ok, K_sn, rho_prop)
        rho_held = np.full(N, np.nan)
        for s, t in zip(starts.tolist(), stops.tolist(), strict=True):
            self._held_residuals(_Run(s, t, dr, a, large, float(K_sn[s])), held, rho_held)
        with np.errstate(invalid="ignore"):
            rho_min[ms_ratio <= p.noise_ratio**2] = np.nan  # within noise: nothing contradicts the estimate
        estimate, residual = _no_estimate(held, accepted, ok, rho_held, rho_min, p.max_residual)
        at = np.where(ok, np.arange(N), -1)
        np.maximum.accumulate(at, out=at)
        noise = np.where(at >= 0, np.sqrt(ms_ratio[np.maximum(at, 0)]), np.nan)  # held like the residual
        # the quality column is the match residual (dimensionless: poor above max_residual)
        extra = {"quality": np.minimum(residual, RATIO_CAP), "proposal": proposal}
        return EstimatorTrace(
            self.name, estimate, extra | {"noise_ratio": np.minimum(noise, RATIO_CAP)}, quality_unit="1"
        )

    def _valid(self, r: np.ndarray, dr: np.ndarray, K_sn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Samples within w of the last large variation of r, after the last change of K_sn; and the
        large variations."""
        p = self.params
        N = r.shape[0]
        # large variations: |dr_j| >= T_L mean(|r_{j-w2} .. r_{j-1}|), the mean over fewer at the start
        absr = np.abs(r)
        csum = np.concatenate([[0.0], np.cumsum(absr)])
        idx = np.arange(N)
        lo = np.maximum(idx - p.w2, 0)
        count = idx - lo
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_abs = np.where(count > 0, (csum[idx] - csum[lo]) / np.maximum(count, 1), 0.0)
        large = (dr != 0.0) & (np.abs(dr) >= p.t_l * mean_abs)
        last = np.where(large, idx, -(10**18))
        np.maximum.accumulate(last, out=last)
        retune = np.where(np.concatenate([[False], K_sn[1:] != K_sn[:-1]]), idx, -(10**18))
        np.maximum.accumulate(retune, out=retune)
        return (idx - last < self.w) & (retune < last), large  # a K_sn change ends the curves' validity

    def _pieces(self, run: _Run, rows: np.ndarray) -> _Pieces:
        """Over the valid run, piece by piece: (k_lo, k_hi, lse, rho, since, pw) for the samples
        k_lo .. k_hi - 1 that propose, with each candidate of ``rows``' least squares over the last t_lse samples, its
        match residual (over the samples since the last large variation, at least t_lse), how many
        samples that is (0 while fewer than t_lse) and the sum of p_hat^2 over that stretch."""
        from scipy.signal import oaconvolve  # imported here: scipy.signal takes most of a second

        T = self.params.t_lse
        taps = self.bank.row(run.K_sn)[rows, : self.w + 1]
        carry, carry2 = np.empty((0, rows.shape[0])), np.empty(0)  # the run's last T - 1 samples
        E, P, since = np.zeros(rows.shape[0]), 0.0, 0
        a0 = run.s
        while a0 < run.t:
            a1 = min(a0 + _PIECE, run.t)
            x0 = max(a0 - self.w, 0)
            full = oaconvolve(run.dr[None, x0:a1], taps, axes=1)[:, a0 - x0 : a1 - x0]  # eq. 4.1
            err = np.subtract(run.a[a0:a1, None], full.T)
            np.square(err, out=err)
            a2 = np.square(run.a[a0:a1])
            cum, cum2, since_k, (E, P, since) = _stretch_sums(err, a2, run.large[a0:a1], E, P, since)
            err, a2 = np.concatenate([carry, err]), np.concatenate([carry2, a2])
            base = a1 - err.shape[0]  # sample of err's first row
            # least squares over the last T samples, newest first as in step(); differences of
            # a cumulative sum would cancel catastrophically once a diverging candidate's errors
            # were large. Only the samples of this piece are held: memory does not grow with N.
            k_lo = max(a0, run.s + T - 1)
            if k_lo < a1:
                sel = np.arange(k_lo - base, a1 - base)
                lse, lse2 = err[sel], a2[sel]
                for lag in range(1, T):
                    lse = lse + err[sel - lag]
                    lse2 = lse2 + a2[sel - lag]
                own = since_k[k_lo - a0 :] >= T
                pw = np.where(own, cum2[k_lo - a0 :], lse2)  # the sum of p_hat^2 the residual divides by
                rho = np.where(own[:, None], _ratio(cum[k_lo - a0 :], pw[:, None]), _ratio(lse, pw[:, None]))
                yield k_lo, a1, lse, rho, np.where(own, since_k[k_lo - a0 :], 0), pw
            carry, carry2 = (
                (err[max(0, err.shape[0] - (T - 1)) :], a2[max(0, a2.shape[0] - (T - 1)) :])
                if T > 1
                else (
                    err[:0],
                    a2[:0],
                )
            )
            a0 = a1

    def _propose_run(
        self,
        run: _Run,
        proposal: np.ndarray,
        rho_prop: np.ndarray,
        rho_min: np.ndarray,
        noise: tuple[np.ndarray, np.ndarray],
    ) -> None:
        """Into ``proposal[s + t_lse - 1 : t]``: the candidate whose active state (eq. 4.1) matches
        the logged one best over the last t_lse samples, for the valid run [s, t); its match residual,
        the least residual of any candidate, and into ``noise[1]`` the mean p_hat^2 since the last large
        variation over ``noise[0]``, its level before it."""
        every = np.arange(self.candidates.shape[0])
        pre, ms_ratio = noise
        for k_lo, k_hi, lse, rho, since, pw in self._pieces(run, every):
            rho_min[k_lo:k_hi] = np.where(since >= self._grace, rho.min(axis=1), np.nan)
            ms_ratio[k_lo:k_hi] = np.where(since > 0, _ms_ratio(pw, since, pre[k_lo:k_hi]), np.nan)
            best = np.argmin(lse, axis=1)
            proposal[k_lo:k_hi] = self.candidates[best]
            rho_prop[k_lo:k_hi] = rho[np.arange(best.shape[0]), best]

    def _held_residuals(self, run: _Run, held: np.ndarray, rho_held: np.ndarray) -> None:
        """Into ``rho_held``: the match residual of the held estimate over the valid run (see step())."""
        values = np.unique(held[run.s + self.params.t_lse - 1 : run.t])
        rows = np.flatnonzero(np.isin(self.candidates, values))
        if not rows.size:  # the held values are outside S: one row, only for the shape of the pieces
            rows = np.zeros(1, dtype=np.int64)
        for k_lo, k_hi, _, rho, _, pw in self._pieces(run, rows):
            h = held[k_lo:k_hi]
            out = np.where(h == run.K_sn, np.where(pw > 0, 1.0, 0.0), np.nan)  # K_sn outside S: the zero curve
            for j, row in enumerate(rows.tolist()):
                out = np.where(h == self.candidates[row], rho[:, j], out)
            rho_held[k_lo:k_hi] = out

    def _accept(
        self, proposal: np.ndarray, ok: np.ndarray, K_sn: np.ndarray, rho_prop: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 1, step 3: a proposal that stayed the same for t_u / t_o samples is accepted, if
        its match is not poor; the held estimates and where one was accepted."""
        p = self.params
        N = proposal.shape[0]
        same = np.zeros(N, dtype=np.int64)  # how many consecutive valid samples gave this proposal
        same_prev = np.concatenate([[False], (proposal[1:] == proposal[:-1]) & ok[1:] & ok[:-1]])
        runs = _run_lengths(same_prev)  # extra samples that repeated the proposal
        same[ok] = runs[ok]
        need = np.where(proposal > K_sn, p.t_u, p.t_o)
        accept = ok & (proposal != K_sn) & (same >= need) & (rho_prop <= p.max_residual)
        idx = np.where(accept, np.arange(N), -1)
        np.maximum.accumulate(idx, out=idx)
        return np.where(idx >= 0, proposal[np.maximum(idx, 0)], float(self._initial)), accept


_PIECE = 1 << 13  # samples per convolution of the candidate curves in run(): bounds its memory


_Pieces = Iterator[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class _Run:
    """A valid run [s, t) of run(): the reference differences, the active state and the large
    variations of the whole log, and the run's K_sn."""

    s: int
    t: int
    dr: np.ndarray
    a: np.ndarray
    large: np.ndarray
    K_sn: float


def _stretch_sums(
    err: np.ndarray, a2: np.ndarray, large: np.ndarray, E: np.ndarray, P: float, since: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, float, int]]:
    """Running sums of ``err`` (samples x candidates) and ``a2`` that restart at each large variation,
    added in order from the carried (E, P) as step() adds them; the samples since the last large
    variation; and the carry for the next piece."""
    n = err.shape[0]
    cum, cum2, since_k = np.empty_like(err), np.empty(n), np.empty(n, dtype=np.int64)
    cuts = [0, *np.flatnonzero(large).tolist(), n]
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        if hi <= lo:
            continue
        if large[lo]:
            E, P, since = np.zeros_like(E), 0.0, 0
        cum[lo:hi] = np.cumsum(np.concatenate([E[None, :], err[lo:hi]]), axis=0)[1:]
        cum2[lo:hi] = np.cumsum(np.concatenate([[P], a2[lo:hi]]))[1:]
        since_k[lo:hi] = since + np.arange(1, hi - lo + 1)
        E, P, since = cum[hi - 1].copy(), float(cum2[hi - 1]), int(since_k[hi - 1])
    return cum, cum2, since_k, (E, P, since)


def _no_estimate(
    held: np.ndarray, accepted: np.ndarray, ok: np.ndarray, rho_held: np.ndarray, rho_min: np.ndarray, limit: float
) -> tuple[np.ndarray, np.ndarray]:
    """The estimate (NaN from a sample that contradicts the held estimate until the next accepted
    one) and its match residual, held between proposing samples, NaN where the estimate is."""
    N = held.shape[0]
    contradicted = ok & ~accepted & _contradicted(rho_held, rho_min, limit)
    idx = np.where(accepted | contradicted, np.arange(N), -1)
    np.maximum.accumulate(idx, out=idx)
    estimate = np.where((idx >= 0) & contradicted[np.maximum(idx, 0)], np.nan, held)
    at = np.where(ok, np.arange(N), -1)
    np.maximum.accumulate(at, out=at)
    residual = np.where(at >= 0, rho_held[np.maximum(at, 0)], np.nan)
    residual[np.isnan(estimate)] = np.nan
    return estimate, residual


def _mean_before(a2_newest_first: np.ndarray) -> float:
    """The mean p_hat^2 over the samples before a large variation (NaN if there are none)."""
    return float(np.mean(a2_newest_first)) if a2_newest_first.size else math.nan


def _levels_before(a: np.ndarray, large: np.ndarray, w2: int) -> np.ndarray:
    """For each sample, the mean p_hat^2 over the w2 samples before the last large variation, summed
    newest first as step() does (NaN before the first one, or if it is the first sample)."""
    N = a.shape[0]
    at = np.full(N, np.nan)
    cuts = [*np.flatnonzero(large).tolist(), N]
    for j, nxt in zip(cuts[:-1], cuts[1:], strict=True):
        at[j:nxt] = _mean_before(np.ascontiguousarray(np.square(a[max(j - w2, 0) : j])[::-1]))
    return at


def _ms_ratio(P: float | np.ndarray, since: int | np.ndarray, pre: float | np.ndarray) -> np.ndarray:
    """The mean p_hat^2 over ``since`` samples (sum ``P``) relative to ``pre``: inf for pre = 0 < P."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(np.asarray(P, dtype=float) / since / pre)


def _ratio(E: np.ndarray, P: float | np.ndarray) -> np.ndarray:
    """The match residual sqrt(E / P): 0 for E = P = 0, inf for E > 0 = P."""
    E = np.asarray(E, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sqrt(E / P)
    return np.where(E == 0.0, 0.0, out)


def _contradicted(held: float | np.ndarray, best: float | np.ndarray, max_residual: float) -> np.ndarray:
    """A held estimate is contradicted (becomes NaN) when its residual is poor, another candidate's is
    lower by more than the threshold, and that one is poor too (a good one is accepted soon, so the
    estimate holds until then, as in Algorithm 1)."""
    held, best = np.asarray(held, dtype=float), np.asarray(best, dtype=float)
    with np.errstate(invalid="ignore"):
        return (held > max_residual) & (best < held - max_residual) & (best > max_residual)


def _run_lengths(mask: np.ndarray) -> np.ndarray:
    """For each index, how many consecutive True values end there (0 where False)."""
    n = mask.shape[0]
    idx = np.arange(n)
    last_false = np.where(~mask, idx, -1)
    np.maximum.accumulate(last_false, out=last_false)
    return np.where(mask, idx - last_false, 0)

"""Estimators given arbitrary finite input either work or raise the project's own error.

Every estimator is built as the command line builds it (``config.estimator(name)``). The
properties, for any finite signals of any length and magnitude:

- ``run()`` returns arrays of shape (N,) or raises a StiffcliError; nothing else escapes, and no
  numpy warning (an overflow or an invalid operation means a number was silently lost);
- the estimate is finite (every estimator documents a finite value held before the first
  accepted estimate: K_sn, the initial estimate, or 0 N/m); NaN only in the extra columns that
  document it (rls/rls-joint ``x0``, asba ``proposal``);
- ``run()`` equals the ``step()`` loop where the numbers are well conditioned;
- the input arrays are not changed.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from stiffcli.config import Config
from stiffcli.errors import BadSamplesError, ConfigError, ModelError, StiffcliError
from stiffcli.estimators.anne import AnneParams
from stiffcli.estimators.asba import AsbaParams
from stiffcli.estimators.coba import CobaParams
from stiffcli.estimators.rls import RlsParams
from stiffcli.model.params import ModelParams
from tests.robustness.fuzzkit import ROBUST

# extra columns documented to hold NaN (rls: "x0 ... NaN in free space", quality NaN where there is no
# standard error yet; asba: no proposal yet; anne: no spread before the first full window or with one
# network per K_T)
NAN_EXTRAS = {
    "rls": {"x0", "quality"},
    "rls-joint": {"x0", "quality"},
    "asba": {"proposal", "quality", "noise_ratio"},
    "coba": set(),
    "anne": {"spread"},
}
# asba says "no estimate" with NaN where no candidate explains the active state (docs/asba.md)
NAN_ESTIMATES = {"asba"}
NAMES = ("coba", "asba", "rls", "rls-joint", "anne")

# ASBA with a small candidate set and short curves: its bank is computed once per K_sn and cached
SMALL_ASBA = AsbaParams(candidates=(300.0, 800.0, 2000.0), t_i=0.06, w=40, w2=40, t_lse=4, t_u=2, t_o=3)


@pytest.fixture(scope="module")
def base_config(anne_model_file):
    return Config(params={"asba": SMALL_ASBA, "anne": AnneParams(model=str(anne_model_file))})


def _signals_for(est, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {name: values[name] for name in est.required_signals}


finite = st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True)
SPECIAL = (0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e300, -1e300, 1.7e308, -1.7e308)


@st.composite
def signal_sets(draw, magnitude=finite, max_len=60, bound=math.inf):
    """force, command, reference, position, active_state of one length; sometimes constant or zero;
    and stamps t that never go backwards: uniform, or irregular periods with repeats and gaps."""
    n = draw(st.sampled_from([0, 1, 2, 3]) | st.integers(4, max_len))
    special = st.sampled_from([v for v in SPECIAL if abs(v) <= bound])
    out = {}
    for name in ("force", "command", "reference", "position", "active_state"):
        kind = draw(st.sampled_from(["any", "constant", "zeros", "special"]))
        if kind == "constant":
            arr = np.full(n, draw(magnitude))
        elif kind == "zeros":
            arr = np.zeros(n)
        elif kind == "special":
            arr = np.array(draw(st.lists(special | magnitude, min_size=n, max_size=n)), dtype=float)
        else:
            arr = np.array(draw(st.lists(magnitude, min_size=n, max_size=n)), dtype=float)
        out[name] = arr
    if draw(st.booleans()):
        out["t"] = np.arange(n) * 1.2e-3
    else:
        periods = st.sampled_from([0.0, 1e-9, 0.015, 0.08, 5.0]) | st.floats(0.0, 10.0)
        out["t"] = 1e3 + np.cumsum(np.array(draw(st.lists(periods, min_size=n, max_size=n)), dtype=float))
    return out


def _run_checked(est, signals):
    """run() with every numpy warning an error; returns the trace or the StiffcliError raised."""
    before = {k: v.copy() for k, v in signals.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(over="raise", divide="raise", invalid="raise", under="ignore"):  # subnormals are fine
            try:
                trace = est.run(signals)
            except StiffcliError as err:
                trace = err
            except FloatingPointError as err:  # np.errstate: an overflow or invalid operation
                raise AssertionError(f"{est.name}.run: floating-point {err}") from err
    for k, v in before.items():
        assert np.array_equal(signals[k], v, equal_nan=True), f"{est.name}.run changed its input {k!r}"
    return trace


def _check_trace(name, trace, n):
    assert trace.estimate.shape == (n,)
    bad = np.isinf(trace.estimate) if name in NAN_ESTIMATES else ~np.isfinite(trace.estimate)
    assert not bad.any(), f"{name}: non-finite estimate {trace.estimate[bad][:3]}"
    for key, values in trace.extra.items():
        assert values.shape == (n,), key
        assert not np.isinf(values).any(), f"{name}.{key} holds inf"
        if key not in NAN_EXTRAS[name]:
            assert not np.isnan(values).any(), f"{name}.{key} holds NaN"


# Magnitudes near the float limit are refused with BadSamplesError (beyond MAX_MAGNITUDE = 1e100);
# the same properties must hold for every physically possible magnitude.
physical = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_subnormal=True)


@pytest.mark.parametrize("name", NAMES)
@ROBUST
@given(values=signal_sets())
def test_run_on_arbitrary_finite_signals_works_or_raises_our_error(base_config, name, values):
    est = base_config.estimator(name)
    signals = _signals_for(est, values)
    trace = _run_checked(est, signals)
    if isinstance(trace, StiffcliError):
        return
    _check_trace(name, trace, len(values["force"]))


# Found by the generator only when other tests had loaded more modules first (hypothesis draws
# constants from every local module in sys.modules): a subnormal position made rls-joint's slope
# subnormal and X_0 = X_r - c/a overflow. Given explicitly, it runs in every order.
SUBNORMAL_SLOPE = {
    "force": np.array([0.0, 0.0, 1.0, 2.0]),
    "command": np.zeros(4),
    "reference": np.zeros(4),
    "position": np.array([0.0, 0.0, 0.0, 5e-324]),
    "active_state": np.zeros(4),
    "t": np.arange(4) * 1.2e-3,
}


@pytest.mark.parametrize("name", NAMES)
@ROBUST
@given(values=signal_sets(magnitude=physical, bound=1e6))
@example(values=SUBNORMAL_SLOPE)
def test_run_on_physical_magnitudes_is_finite_and_warning_free(base_config, name, values):
    est = base_config.estimator(name)
    signals = _signals_for(est, values)
    trace = _run_checked(est, signals)
    assert not isinstance(trace, StiffcliError), f"{name} raised {trace!r} on finite physical input"
    _check_trace(name, trace, len(values["force"]))


def _step_loop(est, signals, n):
    est.reset()
    return np.array([est.step({k: float(v[i]) for k, v in signals.items()}) for i in range(n)])


well_scaled = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False, allow_subnormal=False).map(
    lambda v: 0.0 if abs(v) < 1e-3 else v
)


@pytest.mark.parametrize("name", NAMES)
@ROBUST
@given(values=signal_sets(magnitude=well_scaled, max_len=40, bound=0.0))
def test_run_equals_the_step_loop(base_config, name, values):
    est = base_config.estimator(name)
    signals = _signals_for(est, values)
    n = len(values["force"])
    before = {k: v.copy() for k, v in signals.items()}
    trace = est.run(signals)
    stepped = _step_loop(est, signals, n)
    for k, v in before.items():
        assert np.array_equal(signals[k], v), f"{name}.step changed its input {k!r}"
    if name == "coba":
        # the gate |G_k| >= g_min is a discontinuity: skip logs that come within rounding of it,
        # where the two paths may legitimately accept different samples
        g_min = base_config.of("coba").g_min
        q = trace.extra["quality"]
        assume(not np.any(np.abs(q - g_min) <= 1e-7 * max(g_min, 1e-300)))
    if name in ("rls", "rls-joint"):
        # the closed form and the recursion differ by rounding that grows like 1/S_xx: skip
        # regressors that barely excite the fit
        pos = values["position"]
        assume(n == 0 or np.ptp(pos) == 0 or np.ptp(pos) > 1e-2)
    scale = max(1.0, float(np.max(np.abs(stepped), initial=0.0)))
    assert np.allclose(trace.estimate, stepped, rtol=1e-6, atol=1e-6 * scale), (trace.estimate, stepped)


# --- parameters -------------------------------------------------------------------------------

bad_number = st.sampled_from([math.nan, math.inf, -math.inf])


@pytest.mark.parametrize(
    ("cls", "field", "bad"),
    [
        (CobaParams, "g_min", st.floats(max_value=-1e-300) | bad_number),
        (CobaParams, "compensation_tau", st.floats(max_value=0.0) | bad_number),
        (CobaParams, "initial_estimate", st.floats(max_value=-1e-300) | bad_number),
        (CobaParams, "candidates", st.tuples(st.floats(max_value=-1e-300) | bad_number, st.floats(0, 1e4))),
        (CobaParams, "gains", st.tuples(bad_number, st.floats(-1, 1))),
        (CobaParams, "initial_state", st.text(max_size=10).filter(lambda s: s not in ("first_sample", "zero"))),
        (AsbaParams, "t_i", st.floats(max_value=0.0) | bad_number),
        (AsbaParams, "t_l", st.floats(max_value=0.0) | bad_number),
        (AsbaParams, "t_lse", st.integers(max_value=0)),
        (AsbaParams, "w", st.integers(max_value=0)),
        (AsbaParams, "w2", st.integers(max_value=0)),
        (AsbaParams, "t_u", st.integers(max_value=-1)),
        (AsbaParams, "candidates", st.lists(st.floats(max_value=0.0), min_size=1, max_size=4).map(tuple)),
        (AsbaParams, "initial_estimate", st.floats(max_value=-1e-300) | bad_number),
        (RlsParams, "threshold", st.floats(max_value=-1e-300) | bad_number),
        (RlsParams, "forgetting", st.floats(max_value=0.0) | st.floats(min_value=1.0, exclude_min=True) | bad_number),
        (RlsParams, "initial_covariance", st.floats(max_value=0.0) | bad_number),
        (AnneParams, "order", st.integers(max_value=-1)),
        (AnneParams, "neighbours", st.integers(max_value=0)),
        (ModelParams, "ts", st.floats(max_value=0.0) | bad_number),
        (ModelParams, "kd", st.floats(max_value=-1e-300) | bad_number),
        (ModelParams, "nominal_stiffness", st.floats(max_value=0.0) | bad_number),
        (ModelParams, "delay", st.integers(max_value=0)),
    ],
)
@ROBUST
@given(data=st.data())
def test_a_parameter_outside_its_domain_is_refused_at_construction_naming_it(cls, field, bad, data):
    value = data.draw(bad)
    # [model] errors are ModelError, documented in docs/troubleshooting.md (Configuration)
    expected = ModelError if cls is ModelParams else ConfigError
    with pytest.raises(expected) as info:
        cls(**{field: value})
    assert field in str(info.value)


@st.composite
def coba_params(draw):
    k1 = draw(st.floats(0, 1e7))
    k2 = draw(st.floats(0, 1e7).filter(lambda v: abs(v - k1) > 1e-3 * max(k1, v, 1.0)))
    return CobaParams(
        candidates=(k1, k2),
        gains=(draw(st.floats(-1e3, 1e3)), draw(st.floats(-1e3, 1e3))),
        g_min=draw(st.floats(0, 1e3)),
        compensate=draw(st.booleans()),
        compensation_tau=draw(st.floats(1e-9, 1e6)),
        initial_state=draw(st.sampled_from(["first_sample", "zero"])),
        initial_estimate=draw(st.none() | st.floats(0, 1e9)),
    )


@st.composite
def model_params(draw):
    delay = draw(st.integers(1, 4))
    ts = draw(st.floats(1e-6, 1.0))
    return ModelParams(
        ts=ts,
        kd=draw(st.floats(0, min(1e4, 700.0 / ts))),  # ModelParams refuses kd * ts > 700
        tau_f=draw(st.floats(1e-4, 10.0)),
        nominal_stiffness=draw(st.floats(1e-3, 1e8)),
        r_noise=draw(st.floats(1e-9, 1e3)),
        q_noise=tuple(draw(st.lists(st.floats(0, 1e3), min_size=3 + delay, max_size=3 + delay))),
        delay=delay,
    )


@ROBUST
@given(coba=coba_params(), model=model_params(), values=signal_sets(magnitude=physical, bound=1e6, max_len=30))
def test_coba_with_any_valid_parameters_works_or_raises_our_error(coba, model, values):
    try:
        est = Config(model=model, params={"coba": coba}).estimator("coba")
    except StiffcliError:
        return  # e.g. gains that make the observer unstable: ModelError naming the gains
    trace = _run_checked(est, _signals_for(est, values))
    if not isinstance(trace, StiffcliError):
        _check_trace("coba", trace, len(values["force"]))


@ROBUST
@given(
    rls=st.builds(
        RlsParams,
        threshold=st.floats(0, 1e3),
        forgetting=st.floats(1e-6, 1.0),
        initial_covariance=st.floats(1e-12, 1e30),  # its documented bound
    ),
    name=st.sampled_from(["rls", "rls-joint"]),
    values=signal_sets(magnitude=physical, bound=1e6, max_len=30),
)
def test_rls_with_any_valid_parameters_works_or_raises_our_error(rls, name, values):
    est = Config(params={"rls": rls}).estimator(name)
    trace = _run_checked(est, _signals_for(est, values))
    if not isinstance(trace, StiffcliError):
        _check_trace(name, trace, len(values["force"]))


@ROBUST
@given(
    order=st.integers(0, 3),
    extra=st.integers(1, 4),
    k0=st.none() | st.floats(0, 1e6),
    nominal=st.floats(1e-3, 1e6),
    values=signal_sets(magnitude=physical, bound=1e6, max_len=30),
)
def test_anne_with_any_valid_parameters_works_or_raises_our_error(anne_model_file, order, extra, k0, nominal, values):
    anne = AnneParams(model=str(anne_model_file), order=order, neighbours=order + extra, initial_estimate=k0)
    config = Config(model=ModelParams(nominal_stiffness=nominal), params={"anne": anne})
    est = config.estimator("anne")
    trace = _run_checked(est, _signals_for(est, values))
    if not isinstance(trace, StiffcliError):
        _check_trace("anne", trace, len(values["force"]))


@ROBUST
@given(
    t_lse=st.integers(1, 8),
    t_u=st.integers(0, 5),
    t_o=st.integers(0, 5),
    w=st.none() | st.integers(1, 60),
    w2=st.integers(1, 60),
    t_l=st.floats(1e-6, 1e3),
    k_sn=st.sampled_from([250.0, 800.0, 3000.0]),
    with_nominal=st.booleans(),
    values=signal_sets(magnitude=physical, bound=1e6, max_len=40),
)
def test_asba_with_any_valid_parameters_works_or_raises_our_error(
    t_lse, t_u, t_o, w, w2, t_l, k_sn, with_nominal, values
):
    params = replace(SMALL_ASBA, t_lse=t_lse, t_u=t_u, t_o=t_o, w=w, w2=w2, t_l=t_l)
    est = Config(params={"asba": params}).estimator("asba")
    signals = _signals_for(est, values)
    if with_nominal:
        n = len(values["force"])
        signals["nominal_stiffness"] = np.where(np.arange(n) < n // 2, k_sn, 800.0)
    trace = _run_checked(est, signals)
    if not isinstance(trace, StiffcliError):
        _check_trace("asba", trace, len(values["force"]))


def test_rls_step_on_huge_positions_does_not_crash():
    est = Config().estimator("rls")
    assert math.isfinite(est.step({"force": 1.0, "position": 0.0, "t": 0.0}))
    for X in (1e300, -1e300):
        with pytest.raises(BadSamplesError, match="position"):
            est.step({"force": 1.0, "position": X, "t": 1.0})


@ROBUST
@given(
    k2=st.sampled_from([0.0, 1e-3, -1e-3, 0.05, 0.5]),
    k1=st.sampled_from([1e-3, 0.01, 0.3, 1.0]),
    compensate=st.booleans(),
    initial_state=st.sampled_from(["first_sample", "zero"]),
    g_min=st.sampled_from([0.0, 1e-4, 0.002]),
    delay=st.integers(1, 3),
    values=signal_sets(magnitude=well_scaled, max_len=40, bound=0.0),
)
def test_coba_run_equals_step_for_every_option(k2, k1, compensate, initial_state, g_min, delay, values):
    """The batch path's variants (triangular or Schur form, compensation, delays) against the loop."""
    model = ModelParams(delay=delay, q_noise=(1e-4, 1e-12) + (1e-12,) * delay + (1e-4,))
    params = CobaParams(gains=(k1, k2), compensate=compensate, initial_state=initial_state, g_min=g_min)
    try:
        est = Config(model=model, params={"coba": params}).estimator("coba")
    except ModelError:
        return  # gains outside the stable region: refused, naming them
    signals = _signals_for(est, values)
    n = len(values["force"])
    trace = est.run(signals)
    stepped = _step_loop(est, signals, n)
    q = trace.extra["quality"]
    # the gate is a discontinuity; with g_min = 0 every G != 0 is accepted and tiny G are ill-conditioned
    assume(not np.any(np.abs(q - g_min) <= 1e-7 * max(g_min, 1e-12)))
    assume(g_min > 0 or not np.any((q > 0) & (q < 1e-6)))
    scale = max(1.0, float(np.max(np.abs(stepped), initial=0.0)))
    assert np.allclose(trace.estimate, stepped, rtol=1e-6, atol=1e-6 * scale), (trace.estimate, stepped)

"""Every numeric key of every config table has a physical bound: absurd values (1e308, -1e308,
1e-308, huge whole numbers, seeded random huge magnitudes) give our ConfigError or ModelError naming
the key, never an OverflowError, a MemoryError or a traceback — through ``config_from_tables`` and
through ``stiffcli estimate -c`` on a sample log."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.config import _kinds, config_from_tables, dump_toml
from stiffcli.errors import ConfigError, ModelError
from stiffcli.estimators.registry import PARAMETER_TABLES
from stiffcli.model.params import ModelParams
from tests.cli_helpers import invoke, one_line_error

SAMPLE = "sample_logs/matched_ks1000.csv"
TABLES = {"model": ModelParams, **PARAMETER_TABLES}
_RNG = np.random.default_rng(20261217)
_RANDOM = [float(s * 10.0**e) for s, e in zip(_RNG.choice([-1.0, 1.0], 3), _RNG.uniform(12, 308, 3), strict=True)]
HUGE = [1e308, -1e308, *_RANDOM]  # refused by every number key
TINY = [1e-308]  # refused where a positive minimum matters, or accepted and harmless
HUGE_INTS = [2**63 - 1, -(2**63), 10**30]
# the table (for an estimator table: the estimator run with -e) of each table
ESTIMATOR = {"coba": "coba", "coba-window": "coba-window", "asba": "asba", "rls": "rls", "anne": "anne"}


def _value(table, key, kind, v):
    """The table entry that puts ``v`` into ``key`` (for a list, into its every element)."""
    if kind == "numbers":
        n = {"q_noise": 4, "candidates": 2 if table == "coba" else 3, "gains": 2}[key]
        base = {"candidates": [100.0, 2000.0, 6000.0][:n], "gains": [0.001, 0.0], "q_noise": [1e-4, 1e-12, 1e-12, 1e-4]}
        return [base[key][:-1] + [v], [v, *base[key][1:]]]
    return [v]


def _cases():
    cases = []
    for table, cls in TABLES.items():
        for key, kind in _kinds(cls).items():
            if kind in ("number", "numbers"):
                for v in HUGE:
                    cases += [(table, key, entry, True) for entry in _value(table, key, kind, v)]
                for v in TINY:
                    cases += [(table, key, entry, False) for entry in _value(table, key, kind, v)]
            elif kind == "int":
                cases += [(table, key, v, True) for v in HUGE_INTS]
    for v in HUGE:
        cases.append(("log", "offsets", {"force": v}, True))
    return cases


CASES = _cases()
IDS = [f"{t}.{k}={v!r}"[:60] for t, k, v, _ in CASES]


@pytest.mark.parametrize(("table", "key", "value", "refused"), CASES, ids=IDS)
def test_config_from_tables_bounds_every_number(table, key, value, refused):
    try:
        config_from_tables({table: {key: value}})
    except (ConfigError, ModelError) as err:
        assert key in str(err), str(err)
    else:
        assert not refused, f"[{table}] {key} = {value!r} was accepted"


@pytest.mark.parametrize(("table", "key", "value", "refused"), CASES, ids=IDS)
def test_estimate_bounds_every_number_in_one_line(tmp_path, table, key, value, refused):
    conf = tmp_path / "c.toml"
    if table == "log":
        conf.write_text(f"[log.offsets]\nforce = {value['force']!r}\n")
    else:
        conf.write_text(dump_toml({table: {key: value}}))
    args = ["estimate", SAMPLE, "-c", conf, "-o", tmp_path / "out", "--no-plots"]
    if table in ESTIMATOR:
        args += ["-e", ESTIMATOR[table]]
    result = invoke(*args)
    if refused:
        one_line_error(result, key)
    elif result.exit_code != 0:  # accepted, and the run stops with one of our errors (anne: no model)
        one_line_error(result)


def test_a_window_or_curve_too_long_for_the_sampling_time_is_refused():
    from stiffcli.config import Config

    fast = ModelParams(ts=1e-6, kd=10.0)
    config = Config(model=fast, params={"coba-window": PARAMETER_TABLES["coba-window"](window=3600.0)})
    with pytest.raises(ConfigError, match=r"\[coba-window\] window .* samples"):
        config.estimator("coba-window")
    config = Config(model=fast, params={"asba": PARAMETER_TABLES["asba"](t_i=60.0)})
    with pytest.raises(ConfigError, match=r"\[asba\] t_i .* samples"):
        config.estimator("asba")

"""Every estimator refuses samples beyond MAX_MAGNITUDE (docs/troubleshooting.md), in run and step."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.config import Config
from stiffcli.errors import BadSamplesError
from tests.cli_helpers import invoke, one_line_error

_COBAS = ("coba", "coba-window")


def _signals(n=50):
    rng = np.random.default_rng(3)
    return {"force": rng.normal(0.0, 1.0, n), "command": rng.normal(0.0, 1.0, n), "active_state": np.zeros(n)}


@pytest.mark.parametrize("name", _COBAS)
@pytest.mark.parametrize("signal", ["force", "command"])
@pytest.mark.parametrize("value", [1e308, -1e101])
def test_coba_run_refuses_a_sample_beyond_the_limit(name, signal, value):
    signals = _signals()
    signals[signal][20] = value
    with pytest.raises(BadSamplesError, match=f"'{signal}'.*sample 20"):
        Config().estimator(name).run(signals)


@pytest.mark.parametrize("name", _COBAS)
@pytest.mark.parametrize("signal", ["force", "command"])
def test_coba_step_refuses_a_sample_beyond_the_limit(name, signal):
    est = Config().estimator(name)
    est.reset()
    est.step({"force": 1.0, "command": 0.0, "active_state": 0.0})
    with pytest.raises(BadSamplesError, match=f"'{signal}'"):
        est.step({"force": 1.0, "command": 0.0, "active_state": 0.0, signal: 1e308})


@pytest.mark.parametrize("name", _COBAS)
def test_estimate_refuses_a_force_of_1e308_with_coba(tmp_path, name):
    lines = open("sample_logs/matched_ks1000.csv").read().splitlines()
    header = lines[0].split(",")
    row = lines[10].split(",")
    row[header.index("force")] = "1e308"
    lines[10] = ",".join(row)
    log = tmp_path / "big.csv"
    log.write_text("\n".join(lines) + "\n")
    one_line_error(invoke("estimate", log, "-e", name, "-o", tmp_path / "out"), "magnitude")


def test_compensating_coba_refuses_a_huge_active_state_in_run_and_step():
    from dataclasses import replace

    config = Config()
    config = config.with_params("coba", replace(config.of("coba"), compensate=True))
    signals = _signals()
    signals["active_state"][5] = 1e200
    with pytest.raises(BadSamplesError, match="'active_state'"):
        config.estimator("coba").run(signals)
    with pytest.raises(BadSamplesError, match="'active_state'"):
        config.estimator("coba").step({"force": 0.0, "command": 0.0, "active_state": 1e200})

"""Online K_sn adaptation in the simulator (thesis sec. 3.2.3 and 6.5.2, Fig. 6.11)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import pytest

from stiffcli.analysis.tracking import designed_response, tracking_metrics
from stiffcli.app.simulate import Adaptation, adapting_estimator
from stiffcli.config import UserConfig
from stiffcli.errors import ConfigError
from stiffcli.model.params import ModelParams
from stiffcli.sim import ScenarioOptions, SimConfig, StepInput, build_scenario, simulate
from stiffcli.sim.adapt import Adapter, AdaptRule
from tests.cli_helpers import invoke


class Oracle:
    """An estimator that knows the true stiffness, to test the adaptation loop on its own."""

    name = "oracle"

    def __init__(self, K: float) -> None:
        self.K = K
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def step(self, sample: Mapping[str, float]) -> float:
        self.calls += 1
        return self.K


def test_adapter_updates_only_every_period_and_outside_the_deadband():
    rule = AdaptRule(period=0.012, deadband=0.05)
    a = Adapter(rule, ts=0.0012)
    assert a.every == 10
    assert a.update(0, 0.0, 2000.0, 1000.0) == 1000.0  # never at k = 0
    assert a.update(9, 0.0108, 2000.0, 1000.0) == 1000.0  # not a multiple of the period
    assert a.update(10, 0.012, 2000.0, 1000.0) == 2000.0
    assert a.update(20, 0.024, 1040.0, 1000.0) == 1000.0  # 4 % change: inside the 5 % deadband
    assert a.update(20, 0.024, 1060.0, 1000.0) == 1060.0
    assert a.update(20, 0.024, float("nan"), 1000.0) == 1000.0


def test_adapter_filters_clips_and_snaps():
    ts = 0.001
    half = Adapter(AdaptRule(period=ts, gain=0.5, deadband=0.0), ts)
    assert half.update(1, ts, 3000.0, 1000.0) == 2000.0  # K_sn + 0.5 (K_hat - K_sn)
    bounded = Adapter(AdaptRule(period=ts, deadband=0.0, low=100.0, high=5000.0), ts)
    assert bounded.update(1, ts, 1e6, 1000.0) == 5000.0
    assert bounded.update(1, ts, -50.0, 1000.0) == 100.0
    grid = Adapter(AdaptRule(period=ts, deadband=0.0, grid=(100.0, 200.0, 300.0)), ts)
    assert grid.update(1, ts, 240.0, 100.0) == 200.0
    late = Adapter(AdaptRule(period=ts, deadband=0.0, start=0.5), ts)
    assert late.update(10, 0.01, 3000.0, 1000.0) == 1000.0
    assert late.update(500, 0.5, 3000.0, 1000.0) == 3000.0


@pytest.mark.parametrize(
    "kwargs",
    [{"period": 0.0}, {"gain": 0.0}, {"gain": 1.5}, {"deadband": -0.1}, {"low": 0.0}, {"low": 10.0, "high": 5.0}],
)
def test_bad_rules_are_refused(kwargs):
    with pytest.raises(ConfigError, match="adapt"):
        AdaptRule(**kwargs)


def test_retuning_to_the_true_stiffness_before_the_step_gives_the_designed_response():
    """K_sn = 500 on a 2000 N/m spring, retuned to 2000 at the first update (12 ms, the loop still at
    rest): the step response is then the designed critically damped one, to rounding."""
    model = ModelParams(nominal_stiffness=500.0)
    cfg = SimConfig(model=model, duration=1.5, stiffness=((0.0, 2000.0),), input_force=StepInput(((0.3, -5.0),)))
    oracle = Oracle(2000.0)
    adapted = simulate(replace(cfg, adapt=AdaptRule(estimator="oracle")), estimator=oracle)
    fixed = simulate(cfg)
    assert oracle.calls == adapted.t.shape[0]
    ksn = adapted.signals["nominal_stiffness"]
    np.testing.assert_array_equal(ksn[:11], 500.0)  # updated at k = 10, in use from k = 11
    np.testing.assert_array_equal(ksn[11:], 2000.0)
    designed = designed_response(adapted.signals["reference"], model)
    assert np.max(np.abs(adapted.signals["force"] - designed)) < 1e-9
    assert np.max(np.abs(fixed.signals["force"] - designed)) > 0.5  # the mismatch is visible without it


def test_adapting_needs_the_estimator():
    cfg = SimConfig(adapt=AdaptRule())
    with pytest.raises(ConfigError, match="needs the coba estimator"):
        simulate(cfg)


@pytest.mark.parametrize("ksn", [500.0, 1500.0])
@pytest.mark.parametrize("name", ["coba", "coba-window"])
def test_thesis_6_5_2_adaptation_brings_the_force_closer_to_the_designed_response(name, ksn):
    """Fig. 6.11: heterogeneous object 3000 -> 300 N/m under two steps, with force noise."""
    cfg = build_scenario("hetero", ScenarioOptions(noise_std=0.04, seed=5, ksn=ksn))
    fixed = tracking_metrics(simulate(cfg).signals, cfg.model)
    rule, estimator = adapting_estimator(name, cfg.model, UserConfig(), Adaptation(name))
    run = simulate(replace(cfg, adapt=rule), estimator=estimator)
    adapted = tracking_metrics(run.signals, cfg.model)
    assert adapted.adapted and not fixed.adapted
    assert adapted.rms_error < 0.9 * fixed.rms_error
    assert abs(run.signals["nominal_stiffness"][int(1.7 / cfg.model.ts)] / 3000.0 - 1) < 0.05
    if name == "coba-window":
        assert abs(run.signals["nominal_stiffness"][-1] / 300.0 - 1) < 0.05


def test_asba_adapts_on_its_candidate_grid():
    cfg = build_scenario("step", ScenarioOptions(ks=2000.0, ksn=1000.0, duration=1.6, seed=1))
    user = UserConfig(tables={"asba": {"candidates": [500.0, 1000.0, 1500.0, 2000.0, 2500.0]}})
    rule, estimator = adapting_estimator("asba", cfg.model, user, Adaptation("asba"))
    assert rule.grid == (500.0, 1000.0, 1500.0, 2000.0, 2500.0)
    run = simulate(replace(cfg, adapt=rule), estimator=estimator)
    ksn = run.signals["nominal_stiffness"]
    assert set(np.unique(ksn)) <= set(rule.grid)
    first = int(np.flatnonzero(np.diff(ksn))[0]) + 1
    assert ksn[first] == 2000.0  # the first update after the step is ASBA's exact estimate
    # after the retune ASBA's curves (responses under the old design) no longer apply: it proposes
    # nothing more until the next large reference change, so K_sn stays
    assert np.all(ksn[first:] == 2000.0)


def test_position_baselines_cannot_adapt():
    with pytest.raises(ConfigError, match="position"):
        adapting_estimator("rls", ModelParams(), UserConfig(), Adaptation("rls"))


def test_simulate_adapt_and_compare_from_the_command_line(tmp_path):

    common = ["--scenario", "hetero", "--noise-std", "0.04", "--seed", "5"]
    fixed = invoke("simulate", str(tmp_path / "fixed.csv"), *common)
    adapted = invoke("simulate", str(tmp_path / "adapted.csv"), *common, "--adapt", "coba-window")
    assert fixed.exit_code == 0 and adapted.exit_code == 0, adapted.output
    assert "adapted by coba-window: K_sn 1500 ->" in adapted.output
    sidecar = (tmp_path / "adapted.toml").read_text()
    assert 'adapt = "coba-window"' in sidecar and "adapt_period = 0.012" in sidecar
    out = tmp_path / "cmp"
    cmp = invoke("compare", str(tmp_path / "fixed.csv"), str(tmp_path / "adapted.csv"), "-o", str(out))
    assert cmp.exit_code == 0, cmp.output
    rows = {r.split(",")[0]: r.split(",") for r in (out / "tracking.csv").read_text().splitlines()[1:]}
    assert rows["adapted"][1] == "coba-window" and rows["fixed"][1] == "no"
    assert float(rows["adapted"][5]) < float(rows["fixed"][5])  # RMS error against the designed response
    assert "Force tracking against the designed response" in (out / "report.md").read_text()


def test_simulate_refuses_a_model_without_adapt_anne(tmp_path):

    result = invoke("simulate", str(tmp_path / "a.csv"), "--model", str(tmp_path / "m.pt"))
    assert result.exit_code == 2 and "--model is for --adapt anne" in result.output
    assert not (tmp_path / "a.csv").exists()

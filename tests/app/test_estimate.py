"""stiffcli.app.estimate: one log read, checked and estimated; its outputs; simulated logs to estimate."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.app.prepare import with_meta
from stiffcli.config import CommandLine, Resolver, UserConfig, config_from_tables, dump_toml
from stiffcli.errors import (
    BadSamplesError,
    ConfigError,
    MissingSignalError,
    ModelError,
    OutputError,
    TimeStampError,
)
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.estimators.registry import ESTIMATORS
from stiffcli.io import LogOptions, csv_text, read_log, read_log_axes, write_csv_log
from stiffcli.model.params import ModelParams
from stiffcli.report.estimate_files import estimates_table, summary_json, write_estimate_outputs
from stiffcli.sim import ScenarioOptions, SimConfig, StepInput, build_scenario, simulate, simulate_to_file


def _step_config(ks=2000.0, ksn=1000.0, duration=0.8, noise_std=0.0, seed=0):
    return build_scenario(
        "step", ScenarioOptions(ks=ks, ksn=ksn, duration=duration, steps=((0.2, -5.0),), noise_std=noise_std, seed=seed)
    )


@pytest.fixture(scope="module")
def under_log(tmp_path_factory):
    """K_s = 2000 N/m under a controller designed for K_sn = 1000 N/m, with its sidecar."""
    path = tmp_path_factory.mktemp("logs") / "under.csv"
    simulate_to_file(_step_config(), path, scenario="step")
    return path


def test_simulate_to_file_writes_log_and_sidecar(tmp_path):
    config = _step_config(noise_std=0.04, seed=4)
    out = tmp_path / "run.csv"
    result = simulate_to_file(config, out, scenario="step")
    log = read_log(out)
    assert np.array_equal(log.t, result.t)
    for name, values in result.signals.items():
        assert np.array_equal(log.signals[name], values), name
    # the sidecar is the model the log was made with, and reads back to the same parameters
    side = tomllib.loads((tmp_path / "run.toml").read_text())
    assert config_from_tables({"model": side["model"]}).model == config.model
    assert side["simulate"]["scenario"] == "step"
    assert side["simulate"]["seed"] == 4
    assert side["simulate"]["noise_std"] == 0.04
    assert side["simulate"]["stiffness_schedule"] == [[0.0, 2000.0]]
    assert side["simulate"]["input_steps"] == [[0.2, -5.0]]
    assert log.meta == {}  # the reader knows nothing of sidecars; estimate_log adds it
    assert estimate_log(out, estimators=("coba",)).axes[0].log.meta == side


def _with_sidecar(path, logs):
    return with_meta(logs, Resolver(path, UserConfig(), CommandLine()))


def test_with_meta_attaches_the_sidecar(tmp_path):
    result = simulate(_step_config(duration=0.1))
    path = tmp_path / "run.csv"
    write_csv_log(path, result.t, result.signals)
    (tmp_path / "run.toml").write_text('[model]\nts = 0.0012\nkd = 12.5\n\n[simulate]\nscenario = "step"\n')
    log = _with_sidecar(path, {"z": read_log(path)})["z"]
    assert log.meta == {"model": {"ts": 0.0012, "kd": 12.5}, "simulate": {"scenario": "step"}}
    assert log.meta_sources == (str(tmp_path / "run.toml"),)
    assert log.notes == ("model parameters from run.toml",)
    assert np.array_equal(log.signals["force"], result.signals["force"])


def test_with_meta_merges_the_sidecar_over_the_metadata_record_and_notes_last(tmp_path):
    out = tmp_path / "run.mcap"
    simulate_to_file(_step_config(duration=0.1), out, scenario="step", fmt="mcap")
    (tmp_path / "run.toml").write_text("[model]\nkd = 12.5\n")
    logs = read_log_axes(out, options=LogOptions(axis=("x", "z")))
    merged = _with_sidecar(out, logs)
    for axis, log in merged.items():
        assert log.meta["model"]["kd"] == 12.5
        assert {k: v for k, v in log.meta["model"].items() if k != "kd"} == {
            k: v for k, v in logs[axis].meta["model"].items() if k != "kd"
        }
        assert log.meta_sources == (f"{out} (metadata record)", str(tmp_path / "run.toml"))
        assert log.notes == logs[axis].notes + ("model parameters from run.mcap (metadata record) and run.toml",)


def test_with_meta_without_any_metadata_changes_nothing(tmp_path):
    result = simulate(_step_config(duration=0.1))
    path = tmp_path / "run.csv"
    write_csv_log(path, result.t, result.signals)
    logs = {"z": read_log(path)}
    assert _with_sidecar(path, logs) == logs


def test_simulate_to_file_refuses_overwrite(tmp_path):
    out = tmp_path / "run.csv"
    simulate_to_file(_step_config(duration=0.1), out, scenario="step")
    before = out.read_bytes()
    with pytest.raises(OutputError, match="exists; pass --force"):
        simulate_to_file(_step_config(ks=500.0, duration=0.1), out, scenario="step")
    assert out.read_bytes() == before
    simulate_to_file(_step_config(ks=500.0, duration=0.1), out, scenario="step", force=True)
    assert read_log(out).signals["stiffness"][0] == 500.0


def test_simulate_to_file_wants_csv(tmp_path):
    with pytest.raises(ConfigError, match=r"a CSV log is named \*\.csv"):
        simulate_to_file(_step_config(duration=0.1), tmp_path / "run.txt", scenario="step")
    assert list(tmp_path.iterdir()) == []


def test_estimate_log_converges_to_true_stiffness(under_log):
    result = estimate_log(under_log, estimators=("coba",))
    (axis,) = result.axes
    (trace,) = axis.traces
    t = axis.log.t
    assert trace.name == "coba"
    assert trace.estimate.shape == t.shape
    assert trace.estimate[0] == 1000.0  # starts at K_sn, taken from the log's nominal_stiffness
    assert abs(trace.estimate[-1] - 2000.0) < 1e-3 * 2000.0
    assert set(trace.extra) == {"quality"}
    # before the step nothing moves (G = 0): the estimate holds its initial value
    assert np.all(trace.estimate[t < 0.2] == 1000.0)
    coba = axis.summaries["coba"]
    assert coba.final == pytest.approx(2000.0, rel=1e-3)
    assert coba.truth is not None and 0.0 < coba.truth.time_to_band_from_contact_s < 0.2  # after the onset at 0.218 s
    assert axis.truth is not None
    assert [(e.start, e.stop) for e in axis.episodes] and axis.episodes[-1].stop == t.shape[0]


def test_run_equals_a_loop_over_step(under_log):
    (axis,) = estimate_log(under_log, estimators=("coba",)).axes
    est = axis.config.estimator("coba")
    est.reset()
    signals = axis.log.signals
    looped = np.array([est.step({k: signals[k][i] for k in ("force", "command")}) for i in range(len(axis.log))])
    np.testing.assert_allclose(axis.traces[0].estimate, looped, rtol=1e-9, atol=1e-9)


def test_config_layers(under_log, tmp_path):
    user = tmp_path / "user.toml"
    user.write_text("[model]\nkd = 10.0\n[coba]\ng_min = 0.003\ninitial_estimate = 700.0\n")
    result = estimate_log(under_log, user=UserConfig.load(user), estimators=("coba",))
    assert result.config.of("coba").g_min == 0.003
    assert result.config.of("coba").initial_estimate == 700.0  # the user's value is not replaced by K_sn
    assert result.config.model.nominal_stiffness == 1000.0  # from the sidecar
    assert result.config.sources == (str(under_log.with_suffix(".toml")), str(user))
    assert summary_json(result)["config"]["coba"]["g_min"] == 0.003
    assert result.axes[0].traces[0].estimate[0] == 700.0


def test_unknown_signal_is_refused_before_reading(tmp_path):
    with pytest.raises(ConfigError, match="unknown signal 'forse'"):
        estimate_log(tmp_path / "does-not-matter.csv", cli=CommandLine(signals={"forse": "Fz"}), estimators=("coba",))


def test_the_config_builds_every_registered_estimator():
    assert {"coba", "asba"} <= set(ESTIMATORS)
    est = config_from_tables({}).estimator("coba")
    assert isinstance(est, Coba) and est.required_signals == ("force", "command")
    with pytest.raises(ConfigError, match="unknown estimator 'foo'; available: coba, coba-window, asba"):
        config_from_tables({}).estimator("foo")


def test_a_missing_active_state_is_replayed_from_force_and_command(tmp_path):
    result = simulate(_step_config(duration=0.5))
    path = tmp_path / "run.csv"
    signals = {k: v for k, v in result.signals.items() if k != "active_state"}
    path.write_text(csv_text(result.t, signals))
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        dump_toml(
            {
                "model": {
                    "nominal_stiffness": result.config.model.nominal_stiffness,
                    "q_noise": list(result.config.model.q_noise),
                },
                "coba": {"compensate": True},
            }
        )
    )
    out = estimate_log(path, user=UserConfig.load(cfg), estimators=("coba",))
    log = out.axes[0].log
    assert any("recomputed by replaying the AOB" in n for n in log.notes)
    # the replayed active state is the controller's own
    assert np.allclose(log.signals["active_state"], result.signals["active_state"], rtol=0, atol=1e-12)


def test_compensation_without_active_state_or_command_names_what_is_missing(tmp_path):
    t = np.arange(200) * 0.0012
    path = tmp_path / "run.csv"
    path.write_text(csv_text(t, {"force": np.zeros(200)}))
    cfg = tmp_path / "c.toml"
    cfg.write_text("[coba]\ncompensate = true\n")
    with pytest.raises(MissingSignalError, match="coba needs the signals 'command' and 'active_state'"):
        estimate_log(path, user=UserConfig.load(cfg), estimators=("coba",))


def test_unstable_gains():
    with pytest.raises(ModelError, match="unstable"):
        config_from_tables({}).with_params("coba", CobaParams(gains=(2.5, 0.0))).estimator("coba")


def test_duplicate_estimator_names_run_once(under_log):
    assert [tr.name for tr in estimate_log(under_log, estimators=("coba", "coba")).axes[0].traces] == ["coba"]


def test_non_finite_samples_name_signal_column_and_row(tmp_path):
    sim = simulate(SimConfig(duration=0.1, input_force=StepInput(steps=((0.0, -5.0),))))
    force = sim.signals["force"].copy()
    force[9] = np.inf
    path = tmp_path / "inf.csv"
    write_csv_log(path, sim.t, {**sim.signals, "force": force})
    with pytest.raises(
        BadSamplesError,
        match=r"signal 'force' \(column 'force'\) has 1 NaN or infinite sample\(s\), "
        r"the first at row 11 \(t = 0\.0108 s\)",
    ):
        estimate_log(path, estimators=("coba",))


def test_nan_in_an_unused_signal_is_fine(tmp_path):
    sim = simulate(SimConfig(duration=0.1))
    position = sim.signals["position"].copy()
    position[3] = np.nan
    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, {**sim.signals, "position": position})
    assert estimate_log(path, estimators=("coba",)).axes[0].traces[0].estimate.shape == sim.t.shape


def test_without_truth_no_settling_time(tmp_path):
    sim = simulate(_step_config())
    path = tmp_path / "notruth.csv"
    write_csv_log(path, sim.t, {k: v for k, v in sim.signals.items() if k != "stiffness"})
    result = estimate_log(path, estimators=("coba",))
    assert result.axes[0].truth is None and result.axes[0].summaries["coba"].truth is None
    assert summary_json(result)["truth_known"] is False
    assert "time_to_band_from_contact_s" not in summary_json(result)["estimators"]["coba"]


def test_estimates_table_and_outputs(under_log, tmp_path):
    result = estimate_log(under_log, estimators=("coba",))
    text = estimates_table(result)
    lines = text.splitlines()
    assert lines[0] == "t,coba,coba.quality"
    assert len(lines) == 1 + len(result.axes[0].log)
    out = tmp_path / "out"
    write_estimate_outputs(result, out, plots=False)
    assert sorted(p.name for p in out.iterdir()) == ["estimates.csv", "summary.json"]
    assert (out / "estimates.csv").read_text() == text
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(json.dumps(summary_json(result)))
    assert summary["samples"] == len(result.axes[0].log)
    assert summary["time"]["rate_hz"] == pytest.approx(1 / 0.0012)
    with pytest.raises(OutputError, match="not empty"):
        write_estimate_outputs(result, out, plots=False)


def test_estimate_log_does_not_change_the_log(under_log):
    before = under_log.read_bytes(), under_log.with_suffix(".toml").read_bytes()
    estimate_log(under_log, estimators=("coba",))
    assert (under_log.read_bytes(), under_log.with_suffix(".toml").read_bytes()) == before


def test_model_from_sidecar_drives_the_time_check(tmp_path):
    config = replace(_step_config(duration=0.3), model=ModelParams(ts=0.002, nominal_stiffness=1000.0))
    path = tmp_path / "slow.csv"
    simulate_to_file(config, path, scenario="step")
    assert estimate_log(path, estimators=("coba",)).axes[0].time.rate_hz == pytest.approx(500.0)
    path.with_suffix(".toml").unlink()
    with pytest.raises(TimeStampError, match=r"500 Hz\) but the model's ts is 0\.0012 s"):
        estimate_log(path, estimators=("coba",))


def test_initial_estimate_comes_from_the_logged_nominal_stiffness(tmp_path):
    sim = simulate(_step_config(ksn=1000.0))
    path = tmp_path / "nosidecar.csv"
    write_csv_log(path, sim.t, sim.signals)  # no sidecar: the model's K_sn is the default 800 N/m
    result = estimate_log(path, estimators=("coba",))
    assert result.config.model.nominal_stiffness == 800.0
    assert result.config.of("coba").initial_estimate == 1000.0
    assert result.axes[0].traces[0].estimate[0] == 1000.0
    without = tmp_path / "nocolumn.csv"
    write_csv_log(without, sim.t, {k: v for k, v in sim.signals.items() if k != "nominal_stiffness"})
    assert estimate_log(without, estimators=("coba",)).axes[0].traces[0].estimate[0] == 800.0

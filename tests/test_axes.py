"""Several task axes in one run: per-axis CSV columns and topics, outputs per axis, axis errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.config import CommandLine, UserConfig, dump_toml
from stiffcli.errors import ConfigError, MissingSignalError
from stiffcli.io import LogOptions, read_log_axes, write_csv_log
from stiffcli.io.writers import EPOCH_NS, write_message_log
from stiffcli.report.estimate_files import summary_json
from stiffcli.sim import SimConfig, StepInput, simulate
from tests.cli_helpers import invoke

STIFFNESS = {"x": 600.0, "y": 1000.0, "z": 1800.0}
KSN = 1000.0


@pytest.fixture(scope="module")
def runs():
    """One simulated run per axis, each against its own stiffness, with its own noise."""
    from stiffcli.model import ModelParams

    model = ModelParams(nominal_stiffness=KSN)
    out = {}
    for i, (axis, k) in enumerate(STIFFNESS.items()):
        config = SimConfig(
            model=model,
            duration=2.0,
            stiffness=((0.0, k),),
            input_force=StepInput(steps=((0.2, -6.0),)),
            noise_std=0.02,
            seed=30 + i,
        )
        out[axis] = simulate(config)
    return out


def _per_axis(runs, names=("force", "command", "reference", "stiffness")):
    signals = {f"{n}_{a}": r.signals[n] for a, r in runs.items() for n in names}
    signals["nominal_stiffness"] = runs["x"].signals["nominal_stiffness"]  # one K_sn for every axis
    return signals


def _sidecar(path):
    path.with_suffix(".toml").write_text(dump_toml({"model": {"nominal_stiffness": KSN}}))


@pytest.fixture()
def csv_log(tmp_path, runs):
    path = tmp_path / "xyz.csv"
    write_csv_log(path, runs["x"].t, _per_axis(runs))
    _sidecar(path)
    return path


@pytest.fixture()
def mcap_log(tmp_path, runs):
    path = tmp_path / "xyz.mcap"
    n = runs["x"].t.shape[0]
    t_ns = EPOCH_NS + np.arange(n, dtype=np.int64) * 1_200_000
    write_message_log(path, "mcap", t_ns, _per_axis(runs))
    _sidecar(path)
    return path


def _settled(result, axis):
    (on_axis,) = [a for a in result.axes if a.axis == axis]
    return on_axis.summaries["coba"].median_in_contact


@pytest.mark.parametrize("log_fixture", ["csv_log", "mcap_log"])
def test_each_axis_finds_its_own_stiffness(log_fixture, request):
    path = request.getfixturevalue(log_fixture)
    result = estimate_log(path, cli=CommandLine(axis="x,y,z"), estimators=("coba",))
    assert [r.axis for r in result.axes] == ["x", "y", "z"]
    for axis, k in STIFFNESS.items():
        assert _settled(result, axis) == pytest.approx(k, rel=0.05), axis
    # the axes are told apart: no axis reports another's stiffness
    medians = [_settled(result, a) for a in "xyz"]
    assert medians == sorted(medians) and medians[0] < 0.8 * medians[1] < 0.8 * medians[2]


@pytest.mark.parametrize("log_fixture", ["csv_log", "mcap_log"])
def test_one_axis_alone_equals_its_column_of_the_run_of_three(log_fixture, request, tmp_path):
    path = request.getfixturevalue(log_fixture)
    both = invoke("estimate", str(path), "-e", "coba", "--axis", "x,y,z", "-o", str(tmp_path / "xyz"), "-q")
    alone = invoke("estimate", str(path), "-e", "coba", "--axis", "y", "-o", str(tmp_path / "y"), "-q")
    assert both.exit_code == 0, both.output
    assert alone.exit_code == 0, alone.output
    import pandas as pd

    xyz = pd.read_csv(tmp_path / "xyz" / "estimates.csv")
    y = pd.read_csv(tmp_path / "y" / "estimates.csv")
    assert list(xyz.columns) == [
        "t",
        "coba_x",
        "coba_y",
        "coba_z",
        "coba_x.quality",
        "coba_y.quality",
        "coba_z.quality",
    ]
    assert list(y.columns) == ["t", "coba", "coba.quality"]  # one axis: today's layout
    assert np.array_equal(xyz["t"], y["t"])
    assert np.array_equal(xyz["coba_y"], y["coba"])
    assert np.array_equal(xyz["coba_y.quality"], y["coba.quality"])
    assert not np.array_equal(xyz["coba_x"], y["coba"])
    summary = json.loads((tmp_path / "xyz" / "summary.json").read_text())
    single = json.loads((tmp_path / "y" / "summary.json").read_text())
    assert set(summary["axes"]) == {"x", "y", "z"} and "estimators" not in summary
    assert summary["axes"]["y"]["estimators"] == single["estimators"]
    assert summary["axes"]["y"]["signals"] == single["signals"]
    assert "axes" not in single


def test_csv_and_mcap_give_the_same_estimates(csv_log, mcap_log):
    a = estimate_log(csv_log, cli=CommandLine(axis="x,y,z"), estimators=("coba",))
    b = estimate_log(mcap_log, cli=CommandLine(axis="x,y,z"), estimators=("coba",))
    for ra, rb in zip(a.axes, b.axes, strict=True):
        assert np.array_equal(ra.traces[0].estimate, rb.traces[0].estimate), ra.axis


def test_the_log_is_read_once_for_every_axis(csv_log):
    logs = read_log_axes(csv_log, {}, LogOptions(axis=("x", "z")))
    assert list(logs) == ["x", "z"]
    assert logs["x"].t is logs["z"].t  # one read, one time base
    assert logs["x"].sources["force"] == "force_x" and logs["z"].sources["command"] == "command_z"
    assert logs["x"].sources["nominal_stiffness"] == "nominal_stiffness"  # shared by the axes


def test_mcap_axes_come_from_the_wrench_and_per_axis_topics(mcap_log):
    logs = read_log_axes(mcap_log, {}, LogOptions(axis=("x", "y")))
    assert logs["y"].sources["force"] == "/ft_sensor/wrench.wrench.force.y"
    assert logs["y"].sources["command"] == "/force_controller/command_y.data"


def test_an_axis_the_csv_lacks_names_the_ones_it_has(tmp_path, runs):
    path = tmp_path / "xy.csv"
    write_csv_log(path, runs["x"].t, {k: v for k, v in _per_axis(runs).items() if not k.endswith("_z")})
    result = invoke("estimate", str(path), "--axis", "x,z", "-o", str(tmp_path / "out"))
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert "no axis 'z'" in lines[0] and "axes in the log: x, y" in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_plain_log_cannot_serve_several_axes(tmp_path, runs):
    path = tmp_path / "plain.csv"
    write_csv_log(path, runs["x"].t, runs["x"].signals)
    with pytest.raises(MissingSignalError, match=r"no axis 'x'.*no per-axis columns.*'force'"):
        estimate_log(path, cli=CommandLine(axis="x,y"), estimators=("coba",))


def test_a_message_log_without_per_axis_commands_says_which_axis(tmp_path, runs):
    path = tmp_path / "one.mcap"
    n = runs["x"].t.shape[0]
    write_message_log(path, "mcap", EPOCH_NS + np.arange(n, dtype=np.int64) * 1_200_000, runs["z"].signals)
    _sidecar(path)
    with pytest.raises(MissingSignalError, match=r"axis x: coba needs 'command'.*command_x"):
        estimate_log(path, cli=CommandLine(axis="x,z"), estimators=("coba",))
    assert _settled(estimate_log(path, cli=CommandLine(axis="z"), estimators=("coba",)), "z") == pytest.approx(
        STIFFNESS["z"], rel=0.05
    )


def test_signal_map_with_axis_placeholder(tmp_path, runs):
    path = tmp_path / "renamed.csv"
    signals = {f"F{a}": r.signals["force"] for a, r in runs.items()}
    signals.update({f"u{a}": r.signals["command"] for a, r in runs.items()})
    write_csv_log(path, runs["x"].t, signals)
    _sidecar(path)
    result = estimate_log(
        path, cli=CommandLine(axis="x,z", signals={"force": "F{axis}", "command": "u{axis}"}), estimators=("coba",)
    )
    assert result.axes[1].log.sources["force"] == "Fz"
    assert _settled(result, "z") == pytest.approx(STIFFNESS["z"], rel=0.05)
    with pytest.raises(ConfigError, match=r"one column for every axis"):
        estimate_log(
            path, cli=CommandLine(axis="x,z", signals={"force": "Fx", "command": "u{axis}"}), estimators=("coba",)
        )


def test_config_axis_list_and_bad_axes(tmp_path, csv_log):
    config = tmp_path / "c.toml"
    config.write_text('[log]\naxis = ["z", "x"]\n')
    result = estimate_log(csv_log, user=UserConfig.load(config), estimators=("coba",))
    assert [r.axis for r in result.axes] == ["z", "x"]
    assert summary_json(result)["config_sources"][-1] == str(config)
    assert summary_json(result)["axes"]["x"]["config"]["log"]["axis"] == ["z", "x"]
    bad = invoke("estimate", str(csv_log), "--axis", "x,w")
    assert bad.exit_code == 2 and "--axis" in bad.output and "Traceback" not in bad.output


def test_picture_has_a_column_per_axis(tmp_path, csv_log):
    from PIL import Image

    assert invoke("estimate", str(csv_log), "--axis", "x,y,z", "-o", str(tmp_path / "a"), "-q").exit_code == 0
    assert invoke("estimate", str(csv_log), "--axis", "y", "-o", str(tmp_path / "b"), "-q").exit_code == 0
    wide = Image.open(tmp_path / "a" / "stiffness.png").size
    one = Image.open(tmp_path / "b" / "stiffness.png").size
    assert wide[0] > 1.5 * one[0] and wide[1] == one[1]


def test_compare_reports_every_axis_as_its_own_entry(mcap_log, tmp_path):
    """compare --axis x,y,z: one metrics row per log, axis and estimator, each against its axis's truth."""

    out = tmp_path / "cmp"
    result = invoke("compare", str(mcap_log), "--axis", "x,y,z", "-e", "coba", "-o", str(out))
    assert result.exit_code == 0, result.output
    rows = {r["log"]: r for r in csv.DictReader((out / "metrics.csv").open())}
    assert set(rows) == {"xyz-x", "xyz-y", "xyz-z"}
    for axis, k in STIFFNESS.items():
        medians = [float(v) for v in rows[f"xyz-{axis}"]["episode_medians"].split(";")]
        assert abs(np.median(medians) / k - 1.0) < 0.05, (axis, medians)
    assert {p.name for p in out.glob("xyz-*.png")} == {"xyz-x.png", "xyz-y.png", "xyz-z.png"}

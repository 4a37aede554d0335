"""``--axis normal``: the contact normal estimated from the force vector, and every per-axis signal
projected onto it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stiffcli.analysis.normal import contact_normal
from stiffcli.app.estimate import estimate_log
from stiffcli.config import CommandLine, dump_toml
from stiffcli.errors import BadSamplesError
from stiffcli.io import write_csv_log
from stiffcli.io.writers import EPOCH_NS, write_message_log
from stiffcli.sim import SimConfig, StepInput, simulate
from tests.cli_helpers import invoke, ok, one_line_error

K = 1200.0
KSN = 1000.0
TILT = math.radians(22.0)  # the normal, 22 degrees from z...
AZIMUTH = math.radians(35.0)  # ...leaning this way
NORMAL = np.array([math.sin(TILT) * math.cos(AZIMUTH), math.sin(TILT) * math.sin(AZIMUTH), math.cos(TILT)])


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


@pytest.fixture(scope="module")
def run():
    """One simulated run of the loop: the 1-D signals along the normal."""
    from stiffcli.model import ModelParams

    config = SimConfig(
        model=ModelParams(nominal_stiffness=KSN),
        duration=2.0,
        stiffness=((0.0, K),),
        input_force=StepInput(steps=((0.2, -6.0),)),
        noise_std=0.02,
        seed=7,
    )
    return simulate(config)


def _three_axes(run, *, tangent_noise: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    """The run laid along NORMAL: force, command and reference as vectors along it, the position
    along it plus a slide in the tangent plane (which the projection must remove); with
    ``tangent_noise``, a force noise in the tangent plane [N]."""
    u, v = _tangents(NORMAL)
    N = run.t.shape[0]
    rng = np.random.default_rng(seed)
    slide = 0.01 * np.sin(2 * np.pi * 0.7 * run.t)  # 10 mm back and forth while pressing
    signals: dict[str, np.ndarray] = {}
    for i, a in enumerate("xyz"):
        for name in ("force", "command", "reference"):
            signals[f"{name}_{a}"] = run.signals[name] * NORMAL[i]
        signals[f"position_{a}"] = run.signals["position"] * NORMAL[i] + slide * u[i] + 0.002 * v[i]
    if tangent_noise:
        noise = rng.normal(0.0, tangent_noise, (N, 2))
        for i, a in enumerate("xyz"):
            signals[f"force_{a}"] = signals[f"force_{a}"] + noise[:, 0] * u[i] + noise[:, 1] * v[i]
    signals["stiffness"] = run.signals["stiffness"]
    signals["nominal_stiffness"] = run.signals["nominal_stiffness"]
    return signals


def _write(path, t, signals):
    write_csv_log(path, t, signals)
    path.with_suffix(".toml").write_text(dump_toml({"model": {"nominal_stiffness": KSN}}))
    return path


def _one_axis(run):
    return {n: run.signals[n] for n in ("force", "command", "reference", "position", "stiffness", "nominal_stiffness")}


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


def test_the_normal_of_a_tilted_contact_is_found_within_a_degree(run):
    signals = _three_axes(run, tangent_noise=0.05, seed=3)
    force = np.column_stack([signals[f"force_{a}"] for a in "xyz"])
    # the loop presses with a negative force: the force points along -NORMAL
    found = contact_normal(force)
    assert _angle_deg(found.vector, NORMAL) < 1.0
    assert float(np.dot(found.vector, NORMAL)) < 0  # it points along the contact force
    assert found.angle_from_z_deg == pytest.approx(180.0 - 22.0, abs=1.0)


def test_outliers_do_not_tilt_the_normal():
    """A few large spikes off the normal (a knock on the tool) are weighted out."""
    rng = np.random.default_rng(11)
    depth = 4.0 + 3.0 * np.sin(np.linspace(0, 20, 3000))
    force = depth[:, None] * NORMAL + rng.normal(0.0, 0.05, (3000, 3))
    spikes = rng.choice(3000, 60, replace=False)
    force[spikes] = rng.normal(0.0, 1.0, (60, 3)) + [30.0, 0.0, 0.0]
    assert _angle_deg(contact_normal(force).vector, NORMAL) < 1.0
    plain = force.sum(axis=0)  # the plain mean, which the spikes drag over
    assert _angle_deg(plain, NORMAL) > 5.0


def test_a_log_without_contact_has_no_normal():
    force = np.random.default_rng(1).normal(0.0, 0.04, (500, 3))
    with pytest.raises(BadSamplesError, match="normal"):
        contact_normal(force)


def test_estimates_along_the_normal_equal_a_one_axis_log_along_it(tmp_path, run):
    """Force, position, command and reference projected: every estimator gives what it gives on
    the 1-D log (which the tangent slide and the split into x, y, z must not change)."""
    names = ("coba", "rls-joint", "rls")
    three = _write(tmp_path / "xyz.csv", run.t, _three_axes(run))
    one = _write(tmp_path / "n.csv", run.t, _one_axis(run))
    along = estimate_log(three, estimators=names, cli=CommandLine(axis="normal"))
    ref = estimate_log(one, estimators=names)
    assert [a.axis for a in along.axes] == ["normal"]
    got = along.axes[0]
    assert _angle_deg(got.normal.vector, NORMAL) < 1e-6
    # the loop's force is negative in contact: the normal points along it, so the projected
    # force is the 1-D force with its sign turned, and so is the position
    sign = -1.0
    np.testing.assert_allclose(got.log.signals["force"], sign * ref.axes[0].log.signals["force"], atol=1e-9)
    for ref_tr, tr in zip(ref.axes[0].traces, got.traces, strict=True):
        assert tr.name == ref_tr.name
        np.testing.assert_allclose(tr.estimate, ref_tr.estimate, rtol=1e-6, atol=1e-3, equal_nan=True)
    assert got.summaries["coba"].final == pytest.approx(ref.axes[0].summaries["coba"].final, rel=1e-6)


def test_summary_and_terminal_name_the_normal(tmp_path, run):
    three = _write(tmp_path / "xyz.csv", run.t, _three_axes(run))
    out = tmp_path / "out"
    result = ok(invoke("estimate", three, "--axis", "normal", "-o", out))
    summary = json.loads((out / "summary.json").read_text())
    n = np.array(summary["normal"]["vector"])
    assert _angle_deg(n, NORMAL) < 1e-6
    assert summary["normal"]["angle_from_z_deg"] == pytest.approx(180.0 - 22.0, abs=1e-6)
    assert summary["signals"]["force"] == "force_x, force_y, force_z along the normal"
    line = next(x for x in result.stdout.splitlines() if "normal" in x)
    assert "158.0° from z" in line, line


def test_axis_normal_from_the_config(tmp_path, run):
    three = _write(tmp_path / "xyz.csv", run.t, _three_axes(run))
    three.with_suffix(".toml").write_text(dump_toml({"model": {"nominal_stiffness": KSN}, "log": {"axis": "normal"}}))
    result = estimate_log(three, estimators=("rls-joint",))
    assert result.axes[0].axis == "normal" and result.axes[0].normal is not None


def test_normal_of_a_message_log_takes_the_whole_wrench(tmp_path, run):
    """An MCAP log of a WrenchStamped and a PoseStamped: the three components of each."""
    signals = _three_axes(run)
    t_ns = EPOCH_NS + np.round(run.t * 1e9).astype(np.int64)
    path = tmp_path / "run.mcap"
    write_message_log(path, "mcap", t_ns, signals, metadata_toml=dump_toml({"model": {"nominal_stiffness": KSN}}))
    result = estimate_log(path, estimators=("rls-joint",), cli=CommandLine(axis="normal"))
    assert _angle_deg(result.axes[0].normal.vector, NORMAL) < 1e-6


def test_axis_normal_needs_three_force_axes(tmp_path, run):
    one = _write(tmp_path / "n.csv", run.t, _one_axis(run))
    one_line_error(invoke("estimate", one, "--axis", "normal", "-o", tmp_path / "o"), "normal", "force_x")


def test_axis_normal_alone(tmp_path):
    result = invoke("estimate", tmp_path / "x.csv", "--axis", "normal,z")
    assert result.exit_code == 2 and "normal" in result.stderr


def test_inspect_shows_the_map_of_the_normal_axis(tmp_path, run):
    """The map ``inspect --axis normal`` prints names each per-axis path with {axis}, and it reads
    back into the same estimate (it once printed a path ending in ``.force.normal``)."""
    t_ns = EPOCH_NS + np.round(run.t * 1e9).astype(np.int64)
    path = tmp_path / "run.mcap"
    write_message_log(
        path, "mcap", t_ns, _three_axes(run), metadata_toml=dump_toml({"model": {"nominal_stiffness": KSN}})
    )
    shown = ok(invoke("inspect", path, "--axis", "normal")).stdout
    assert 'force = "/ft_sensor/wrench.wrench.force.{axis}"' in shown
    assert 'position = "/end_effector/pose.pose.position.{axis}"' in shown
    assert ".normal" not in shown
    mapped = estimate_log(
        path,
        estimators=("rls-joint",),
        cli=CommandLine(axis="normal", signals={"force": "/ft_sensor/wrench.wrench.force.{axis}"}),
    )
    auto = estimate_log(path, estimators=("rls-joint",), cli=CommandLine(axis="normal"))
    np.testing.assert_array_equal(mapped.axes[0].traces[0].estimate, auto.axes[0].traces[0].estimate)


def test_inspect_of_a_csv_log_shows_the_columns_of_the_axis_asked(tmp_path, run):
    """A CSV log's map follows --axis like a message log's (it once showed the z columns whatever
    the axis), and with --axis normal names the three columns with {axis}."""
    three = _write(tmp_path / "xyz.csv", run.t, _three_axes(run))
    shown = ok(invoke("inspect", three, "--axis", "normal")).stdout
    assert 'force = "force_{axis}"' in shown and 'position = "position_{axis}"' in shown
    assert 'nominal_stiffness = "nominal_stiffness"' in shown
    shown_y = ok(invoke("inspect", three, "--axis", "y")).stdout
    assert 'force = "force_y"' in shown_y and "force_z" not in shown_y.split("as a config")[1]
    mapped = estimate_log(
        three, estimators=("rls-joint",), cli=CommandLine(axis="normal", signals={"force": "force_{axis}"})
    )
    auto = estimate_log(three, estimators=("rls-joint",), cli=CommandLine(axis="normal"))
    np.testing.assert_array_equal(mapped.axes[0].traces[0].estimate, auto.axes[0].traces[0].estimate)

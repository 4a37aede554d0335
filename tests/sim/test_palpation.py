"""``simulate --scenario palpation``: a probe pressing a tilted spring surface while it slides,
logged as a palpation rig logs it (three axes, about 66 Hz on irregular stamps, the reaction
sign, no command), with its truth in the sidecar."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.config import CommandLine, UserConfig
from stiffcli.sim.palpation import PalpationConfig, palpate
from tests.cli_helpers import invoke, ok, one_line_error

K = 480.0


def _simulate(path, *options):
    return ok(invoke("simulate", path, "--scenario", "palpation", *options))


@pytest.fixture(scope="module")
def palpation(tmp_path_factory):
    """A palpation log like the real ones: 22 degrees of tilt, starting in contact, sensor noise."""
    path = tmp_path_factory.mktemp("palpation") / "palp.csv"
    _simulate(path, "--normal-tilt", "22", "--start-in-contact", "--noise-std", "0.05", "--seed", "4")
    return path


def test_the_log_has_three_axes_irregular_stamps_and_no_command(palpation):
    frame = pd.read_csv(palpation)
    assert list(frame.columns) == ["t", "force_x", "force_y", "force_z", "position_x", "position_y", "position_z"]
    dt = np.diff(frame["t"].to_numpy())
    rate = (len(dt)) / float(frame["t"].iloc[-1] - frame["t"].iloc[0])
    assert 62.0 < rate < 70.0
    regular = dt[dt <= 0.0200001]
    assert regular.min() >= 0.0139999 and 0.9 < regular.size / dt.size < 1.0  # a few gaps...
    assert 0.030 <= dt.max() <= 0.080  # ...of at most 80 ms
    assert np.ptp(regular) > 0.004 and np.std(regular) > 0.0005  # irregular, not a uniform grid
    assert frame["position_z"].abs().max() < 0.2  # metres, not millimetres


def test_the_sidecar_records_the_truth_and_the_normal(palpation):
    table = tomllib.loads(palpation.with_suffix(".toml").read_text())["simulate"]
    assert table["scenario"] == "palpation" and table["stiffness_schedule"] == [[0.0, K]]
    n = np.array(table["normal"])
    assert math.degrees(math.acos(n[2])) == pytest.approx(22.0, abs=1e-9)
    assert "model" not in tomllib.loads(palpation.with_suffix(".toml").read_text())  # no force loop, no model


def test_force_is_the_reaction_along_the_outward_normal():
    """Noise-free: F = K max(d, 0) n, d the depth below the surface X . n = s_0; F . n is positive
    when pressing and falls as X . n rises (slope -K), and the force has no tangential part."""
    config = PalpationConfig(tilt_deg=25.0, seed=2)
    run = palpate(config)
    n = config.normal
    F = np.column_stack([run.signals[f"force_{a}"] for a in "xyz"])
    X = np.column_stack([run.signals[f"position_{a}"] for a in "xyz"])
    Fn, Xn = F @ n, X @ n
    np.testing.assert_allclose(F, Fn[:, None] * n[None, :], atol=1e-12)
    contact = run.depth > 0
    assert (Fn[contact] > 0).all() and np.all(Fn[~contact] == 0)
    slope = np.polyfit(Xn[contact], Fn[contact], 1)[0]
    assert slope == pytest.approx(-K, rel=1e-9)
    tangential = X - Xn[:, None] * n[None, :]
    assert np.ptp(np.linalg.norm(tangential, axis=1)) > 0.02  # it slides
    assert (~contact).any() and contact.any()  # it leaves the surface and comes back


@pytest.mark.parametrize("start_in_contact", [False, True])
def test_it_starts_in_contact_only_when_asked(start_in_contact):
    run = palpate(PalpationConfig(start_in_contact=start_in_contact, seed=1))
    assert (run.depth[0] > 0) == start_in_contact
    force = np.linalg.norm([run.signals[f"force_{a}"][0] for a in "xyz"])
    assert (force > 3.0) if start_in_contact else (force == 0.0)


def test_a_seed_makes_the_same_log_and_another_a_different_one(tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    _simulate(a, "--noise-std", "0.05", "--seed", "3")
    _simulate(b, "--noise-std", "0.05", "--seed", "3")
    _simulate(c, "--noise-std", "0.05", "--seed", "5")
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()


def test_estimate_finds_the_tilt_and_scores_against_the_sidecar_truth(tmp_path, palpation):
    out = tmp_path / "out"
    user = tmp_path / "ts.toml"
    user.write_text("[model]\nts = 0.015\n")  # the loop estimators still want a uniform period
    ok(invoke("estimate", palpation, "--axis", "normal", "-e", "rls-joint", "-c", user, "--resample", "-o", out))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["normal"]["angle_from_z_deg"] == pytest.approx(22.0, abs=1.0)
    assert summary["truth_known"] is True
    assert summary["signals"]["stiffness"] == "[simulate] stiffness_schedule"
    # on the reaction sign the joint fit finds -K: its magnitude is right
    assert abs(summary["estimators"]["rls-joint"]["median_in_contact"]) == pytest.approx(K, rel=0.1)


@pytest.mark.parametrize("fmt", ["mcap", "bag"])
def test_message_log_formats_carry_the_whole_wrench(tmp_path, fmt):
    path = tmp_path / f"p.{fmt}"
    _simulate(path, "--format", fmt, "--duration", "8", "--normal-tilt", "15", "--noise-std", "0.05")
    result = estimate_log(
        path,
        estimators=("rls-joint",),
        user=UserConfig(tables={"model": {"ts": 0.015}, "log": {"resample": True}}),
        cli=CommandLine(axis="normal"),
    )
    assert result.axes[0].normal.angle_from_z_deg == pytest.approx(15.0, abs=1.0)
    assert result.axes[0].truth is not None


@pytest.mark.parametrize(
    ("options", "flag"),
    [
        (("--steps", "0.2:-5"), "--steps"),
        (("--ksn", "900"), "--ksn"),
        (("--bias", "0.3"), "--bias"),
        (("--schedule", "0:400,3:600"), "--schedule"),
    ],
)
def test_loop_options_do_not_apply_to_palpation(tmp_path, options, flag):
    one_line_error(invoke("simulate", tmp_path / "p.csv", "--scenario", "palpation", *options), flag, "palpation")
    assert not (tmp_path / "p.csv").exists()


def test_palpation_options_do_not_apply_to_the_loop(tmp_path):
    one_line_error(invoke("simulate", tmp_path / "s.csv", "--normal-tilt", "10"), "--normal-tilt", "step")
    one_line_error(invoke("simulate", tmp_path / "s.csv", "--start-in-contact"), "--start-in-contact", "step")


@pytest.mark.parametrize("options", [("--axis", "x"), ("--adapt", "coba")])
def test_loop_outputs_are_usage_errors_for_palpation(tmp_path, options):
    result = invoke("simulate", tmp_path / "p.csv", "--scenario", "palpation", *options)
    assert result.exit_code == 2 and options[0] in result.stderr and "palpation" in result.stderr


@pytest.mark.parametrize(
    ("option", "value", "what"),
    [
        ("--normal-tilt", "61", "tilt"),
        ("--normal-tilt", "-1", "tilt"),
        ("--normal-tilt", "nan", "tilt"),
        ("--ks", "0", "stiffness"),
        ("--duration", "0.001", "duration"),  # a single sample would be no log
        ("--duration", "1e9", "duration"),
    ],
)
def test_a_value_out_of_range_is_one_line(tmp_path, option, value, what):
    args = ("simulate", tmp_path / "p.csv", "--scenario", "palpation", option, value)
    one_line_error(invoke(*args), what)
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize(("estimator", "within"), [("rls-joint", 0.15), ("rls", 0.30)])
def test_done_when_position_estimators_find_the_truth_with_no_config(tmp_path, palpation, estimator, within):
    """The issue's acceptance: on the palpation-like log (three axes, tilted normal, reaction sign,
    66 Hz irregular stamps, starting in contact), ``estimate LOG -e NAME --axis normal`` with no
    config comes within 15 % (rls-joint) and 30 % (rls) of the true stiffness."""
    out = tmp_path / "out"
    ok(invoke("estimate", palpation, "-e", estimator, "--axis", "normal", "-o", out))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimators"][estimator]["median_in_contact"] == pytest.approx(K, rel=within)

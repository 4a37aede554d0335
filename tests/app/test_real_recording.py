"""The real recording shipped in sample_logs/phantom_compression: five compression tests of one
Ecoflex 00-10 cylinder on an Instron 5900 (Tissue Phantom Material Database, CC BY 4.0), converted
by sample_logs/convert_phantom_compression.py.

The reference is the data itself: the least-squares line F = aX + b over +-1 mm of compression
around a point is the specimen's tangent stiffness there, rising from about 3.9 kN/m at small strain
to about 26 kN/m at 15 mm as the silicone stiffens."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.cli_helpers import invoke, ok, one_line_error

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs" / "phantom_compression"
LOGS = sorted(SAMPLES.glob("ef10_0t_a*.csv"))
RAW_HEAD = ROOT / "tests" / "fixtures" / "phantomdb" / "EF10_0T" / "EF10_0T_A1.csv"


def _converter():
    spec = importlib.util.spec_from_file_location(
        "convert_phantom_compression", SAMPLES.parent / "convert_phantom_compression.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tangent_stiffness(log: pd.DataFrame, at_m: float, half_width_m: float = 1e-3) -> float:
    x, F = log["position"].to_numpy(), log["force"].to_numpy()
    m = np.abs(x - at_m) <= half_width_m
    return float(np.polyfit(x[m], F[m], 1)[0])


def test_five_repeats_are_shipped_with_their_source_and_licence():
    assert [p.name for p in LOGS] == [f"ef10_0t_a{i}.csv" for i in range(1, 6)]
    for path in LOGS:
        head = path.read_text(encoding="utf-8").splitlines()[:11]
        assert any(line.startswith("# data licence: CC BY 4.0") for line in head)
        assert any("tissue-phantom-material-database" in line for line in head)
        assert head[-1] == "t,force,position"
    readme = (ROOT / "sample_logs" / "README.md").read_text(encoding="utf-8")
    assert "phantom_compression" in readme and "CC BY 4.0" in readme


def test_the_conversion_reproduces_the_shipped_log_digit_for_digit():
    """The first 40 rows of the source file (tests/fixtures/phantomdb) convert to exactly the first
    rows of the shipped log: mm to m by moving the decimal point, nothing rounded."""
    converted = _converter().convert(RAW_HEAD).splitlines()
    shipped = LOGS[0].read_text(encoding="utf-8").splitlines()
    assert len(converted) == 11 + 40
    assert converted == shipped[: len(converted)]
    raw = pd.read_csv(RAW_HEAD, skiprows=7)
    ours = pd.read_csv(LOGS[0], comment="#").iloc[:40]
    np.testing.assert_allclose(ours["position"].to_numpy(), raw["Compression (mm)"].to_numpy() / 1000.0, rtol=1e-15)
    np.testing.assert_array_equal(ours["force"].to_numpy(), raw["Load (N)"].to_numpy())


def test_the_conversion_refuses_a_file_that_is_not_a_compression_test(tmp_path):
    bad = tmp_path / "notes.csv"
    bad.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(ValueError, match="no header line"):
        _converter().convert(bad)
    assert _converter().main([str(bad), "-o", str(tmp_path / "out")]) == 1


@pytest.mark.parametrize("path", LOGS, ids=lambda p: p.stem)
def test_rls_joint_follows_the_tangent_stiffness_of_the_silicone(path, tmp_path):
    """On the log's own 10 Hz stamps, with no config: within 10 % of the +-1 mm least-squares slope
    from 1 to 15 mm of compression, where that slope grows sevenfold."""
    ok(invoke("estimate", path, "-e", "rls-joint", "--no-plots", "-o", tmp_path / "out"))
    estimates = pd.read_csv(tmp_path / "out" / "estimates.csv")
    log = pd.read_csv(path, comment="#")
    x = log["position"].to_numpy()
    slopes = []
    for at in (1e-3, 3e-3, 6e-3, 9e-3, 12e-3, 15e-3):
        k = int(np.argmin(np.abs(x - at)))
        slope = _tangent_stiffness(log, at)
        slopes.append(slope)
        assert estimates["rls-joint"].iloc[k] == pytest.approx(slope, rel=0.10), f"{at * 1e3:g} mm"
    assert slopes[-1] > 5 * slopes[0]


def test_a_recording_without_truth_makes_no_claim_about_it(tmp_path):
    result = ok(invoke("estimate", LOGS[0], "-e", "rls", "-e", "rls-joint", "--no-plots", "-o", tmp_path / "out"))
    assert "of the truth" not in result.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["truth_known"] is False
    assert all("truth" not in s for s in summary["estimators"].values())
    assert summary["contact"]["free_space_force_N"] == pytest.approx(0.0, abs=0.1)
    assert len(summary["contact_episodes"]) == 1  # one press, from about 2 s to the end


@pytest.mark.parametrize("estimator", ["coba", "coba-window", "asba"])
def test_model_based_estimators_say_what_can_run_on_it(estimator, tmp_path):
    """A force and position recording without a command: the refusal names the estimators that can run."""
    line = one_line_error(invoke("estimate", LOGS[0], "-e", estimator, "-o", tmp_path / "out"))
    assert "command" in line and "rls, rls-joint can run on this log" in line
    assert not (tmp_path / "out").exists()


def test_compare_runs_over_the_folder_of_repeats(tmp_path):
    result = ok(
        invoke("compare", SAMPLES, "-e", "rls-joint", "--baseline", "rls", "--no-plots", "-o", tmp_path / "cmp")
    )
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert len(summary["logs"]) == 5
    for stem in (p.stem for p in LOGS):
        assert stem in result.stdout


def test_compare_says_why_an_estimator_did_not_run_on_a_log(tmp_path):
    """It printed "coba n/a", the reason only in summary.json."""
    result = ok(invoke("compare", SAMPLES, "-e", "coba", "-e", "rls-joint", "--no-plots", "-o", tmp_path / "cmp"))
    lines = [line for line in result.stdout.splitlines() if " coba " in line]
    assert len(lines) == 5
    assert all("coba not run: coba needs the signal 'command'" in line for line in lines)

"""The compare metrics mean what their names say, on the runs where they used to mislead:
simulated logs (seeded) and the sample logs, through the real command line."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tests.cli_helpers import invoke, ok

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
CONTACT = SAMPLES / "contact_ks6000_ksn3000.csv"


def _rows(folder: Path) -> dict[str, dict[str, str]]:
    with (folder / "metrics.csv").open() as f:
        return {r["estimator"]: r for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def contact_compare(tmp_path_factory) -> dict[str, dict[str, str]]:
    out = tmp_path_factory.mktemp("contact") / "cmp"
    ok(
        invoke(
            "compare", CONTACT, "-e", "coba", "-e", "coba-window", "--baseline", "rls-joint", "-o", out, "--no-plots"
        )
    )
    return _rows(out)


def test_a_held_starting_value_is_no_free_space_estimate(contact_compare) -> None:
    """coba and coba-window hold K_sn = 3000 N/m from the start of the log until they have
    information: that held value is reported as held, not as a false free-space estimate (it read
    1.0 for both, on every log, while rls-joint, which says 0 in free space, read 0)."""
    window, rls = contact_compare["coba-window"], contact_compare["rls-joint"]
    assert float(window["free_space_false_pct"]) == 0.0
    assert float(window["free_space_held_pct"]) == 100.0  # 3000 N/m held over the whole approach
    assert float(rls["free_space_false_pct"]) == 0.0 and float(rls["free_space_held_pct"]) == 0.0
    # coba moves off its starting value before contact (a real estimate in free space): counted
    coba = contact_compare["coba"]
    assert 0.0 < float(coba["free_space_false_pct"]) < 100.0
    assert float(coba["free_space_false_pct"]) + float(coba["free_space_held_pct"]) <= 100.0


def test_estimate_and_compare_give_one_time_to_band(tmp_path, contact_compare) -> None:
    """One definition, from the start of the first contact episode: estimate said 0.2964 s (log
    time) where compare said 0.0888 s for the same coba-window estimate."""
    result = ok(invoke("estimate", CONTACT, "-e", "coba-window", "-o", tmp_path / "est", "--no-plots"))
    summary = json.loads((tmp_path / "est" / "summary.json").read_text())
    from_contact = summary["estimators"]["coba-window"]["time_to_band_from_contact_s"]
    assert from_contact == pytest.approx(0.0888, abs=1e-9)
    assert float(contact_compare["coba-window"]["time_to_band_from_contact_s"]) == from_contact
    onset = summary["contact_episodes"][0]["start_s"]
    assert onset + from_contact == pytest.approx(0.2964, abs=1e-9)  # the log time it used to print
    assert "within ±5 % of the truth 0.0888 s after contact onset" in result.stdout
    assert "0.2964" not in result.stdout


def _simulate(path: Path, *args: str) -> Path:
    ok(invoke("simulate", path, "--scenario", "hetero", "--duration", "3.5", *args))
    return path


def test_consistency_of_a_correct_heterogeneous_run(tmp_path) -> None:
    """Three contacts, the first on 3000 N/m, the others on 300 N/m (the object changes in free
    space): coba-window is right in each, and its episode medians differ tenfold (9.99999...)."""
    log = _simulate(
        tmp_path / "het.csv", "--steps", "0.2:-10,1.4:0,2.0:-10", "--schedule", "0:3000,1.7:300", "--seed", "5"
    )
    ok(invoke("compare", log, "-e", "coba-window", "-o", tmp_path / "cmp", "--no-plots"))
    row = _rows(tmp_path / "cmp")["coba-window"]
    assert float(row["consistency_ratio"]) == pytest.approx(10.0, rel=1e-6)  # the medians, without the truth
    assert float(row["consistency_vs_truth_ratio"]) == pytest.approx(1.0, abs=0.01)
    errors = [float(e) for e in row["episode_errors_pct"].split(";")]
    assert len(errors) == 3 and max(abs(e) for e in errors) < 1.0


def test_consistency_of_an_adapted_run_whose_truth_changed_inside_an_episode(tmp_path) -> None:
    """K_sn adapted by coba-window; two contacts, the truth falls from 3000 to 300 N/m inside the
    second: rls-joint's episode medians agree (1.0007), but the end of the second contact is ten
    times off the truth."""
    log = _simulate(
        tmp_path / "adapted.csv",
        *("--steps", "0.2:-10,1.2:0,1.6:-10", "--schedule", "0:3000,2.8:300"),
        *("--adapt", "coba-window", "--noise-std", "0.04", "--seed", "3"),
    )
    ok(invoke("compare", log, "-e", "coba-window", "--baseline", "rls-joint", "-o", tmp_path / "cmp", "--no-plots"))
    row = _rows(tmp_path / "cmp")["rls-joint"]
    assert float(row["consistency_ratio"]) == pytest.approx(1.0007, abs=5e-4)
    assert float(row["consistency_vs_truth_ratio"]) > 5.0
    first, second = (float(e) for e in row["episode_errors_pct"].split(";"))
    assert abs(first) < 1.0 and second > 500.0

"""Every estimator right, or saying it is not (issue 14's "done when"), on the sponge sample and
three further noisy free-space -> contact runs, and the default estimator on them.

The runs are the sponge command of sample_logs/README.md with K_s 300, 1500 and 4000 N/m
(K_sn = 800 N/m, a -5 N step at 0.1 s, 2 s, force noise 0.04 N, bias 0.05 N then 0.12 N after the
first contact; seed = K_s). Each reaches the surface 4 mm below the start at about 0.19 s; with
K_s = 4000 N/m the controller (K_sn five times too soft) bounces on it until the end.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from stiffcli.estimators import registry
from tests.anne_models import tiny_anne_model
from tests.cli_helpers import invoke, ok

REPO = Path(__file__).resolve().parents[2]
RUNS = {"sponge_contact_ks500": 500.0, "run_ks300": 300.0, "run_ks1500": 1500.0, "run_ks4000": 4000.0}
ALL = [n for n in registry.ESTIMATORS]
LAST_S = 0.5


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("done_when")
    for suffix in (".csv", ".toml"):
        shutil.copy(REPO / "sample_logs" / f"sponge_contact_ks500{suffix}", root)
    for name, ks in RUNS.items():
        if name.startswith("run_"):
            ok(
                invoke(
                    "simulate", root / f"{name}.csv", "--scenario", "contact", "--ks", ks, "--ksn", 800,
                    "--steps", "0.1:-5", "--duration", 2, "--noise-std", 0.04, "--bias", 0.05,
                    "--bias-after-contact", 0.12, "--seed", int(ks),
                )
            )  # fmt: skip
    tiny_anne_model(seed=3).save(root / "anne.pt")  # an ANNE bank that has learnt nothing
    return root


@pytest.mark.parametrize("log", list(RUNS))
def test_every_estimator_is_within_10_percent_or_says_it_has_not_converged(logs: Path, log: str) -> None:
    out = logs / f"out_{log}"
    ok(invoke("estimate", logs / f"{log}.csv", *[a for n in ALL for a in ("-e", n)], "--model", logs / "anne.pt",
              "--no-plots", "-o", out, "--force"))  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    data = np.genfromtxt(out / "estimates.csv", delimiter=",", names=True, deletechars="")
    last = data["t"] >= data["t"][-1] - LAST_S
    truth = RUNS[log]
    verdicts = {}
    for name in ALL:
        median = float(np.median(data[name][last]))
        good = abs(median - truth) <= 0.10 * truth
        converged = summary["estimators"][name]["converged"]
        verdicts[name] = (round(median, 1), converged)
        assert good or not converged, (name, median, summary["estimators"][name]["convergence"])
        if not converged:  # the terminal and summary.json's warnings say so
            assert any(w.startswith(f"{name}: ") and "not converged" in w for w in summary["warnings"])
        if abs(median - truth) <= 0.02 * truth:  # the flag is not a blanket: an accurate estimate passes
            assert converged, (name, median, summary["estimators"][name]["convergence"])
    assert verdicts["rls-joint"][1], verdicts
    assert not verdicts["coba"][1], verdicts  # the history bias of free space (-21 % to -53 %)


@pytest.mark.parametrize("log", list(RUNS))
def test_the_default_estimator_is_within_5_percent(logs: Path, log: str) -> None:
    out = logs / f"default_{log}"
    result = ok(invoke("estimate", logs / f"{log}.csv", "--no-plots", "-o", out, "--force"))
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["estimators"]) == [registry.DEFAULT_ESTIMATOR]
    data = np.genfromtxt(out / "estimates.csv", delimiter=",", names=True, deletechars="")
    last = data["t"] >= data["t"][-1] - LAST_S
    median = float(np.median(data[registry.DEFAULT_ESTIMATOR][last]))
    assert abs(median - RUNS[log]) <= 0.05 * RUNS[log], median
    assert summary["estimators"][registry.DEFAULT_ESTIMATOR]["converged"]
    assert "not converged" not in result.output


def test_without_a_position_the_default_is_the_best_estimator_that_needs_none(logs: Path) -> None:
    """A log of force and command only (COBA's minimum log) runs the most accurate estimator that
    needs no position, and says so."""
    src = np.genfromtxt(logs / "run_ks1500.csv", delimiter=",", names=True)
    minimal = logs / "minimal.csv"
    np.savetxt(minimal, np.column_stack([src["t"], src["force"], src["command"]]), delimiter=",",
               header="t,force,command", comments="")  # fmt: skip
    shutil.copy(logs / "run_ks1500.toml", logs / "minimal.toml")
    out = logs / "default_minimal"
    result = ok(invoke("estimate", minimal, "--no-plots", "-o", out, "--force"))
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["estimators"]) == [registry.DEFAULT_WITHOUT_POSITION]
    assert registry.DEFAULT_WITHOUT_POSITION != registry.DEFAULT_ESTIMATOR
    assert any("no position" in note for note in summary["notes"])
    assert "no position" in result.output
    final = summary["estimators"][registry.DEFAULT_WITHOUT_POSITION]["final"]
    assert abs(final - 1500.0) <= 0.05 * 1500.0


def test_compare_without_e_compares_the_default_and_the_one_that_needs_no_position(logs: Path) -> None:
    out = logs / "cmp_default"
    result = ok(invoke("compare", logs / "run_ks300.csv", "--no-plots", "-o", out, "--force"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["estimators"] == [registry.DEFAULT_ESTIMATOR, registry.DEFAULT_WITHOUT_POSITION]
    lines = result.output.splitlines()
    assert any(line.startswith("run_ks300: rls-joint 300 N/m") for line in lines), result.output
    assert any(line.startswith("run_ks300: coba-window 300 N/m") for line in lines), result.output

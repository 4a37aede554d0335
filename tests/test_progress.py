"""Progress as the work goes: simulate --suite and train-anne say what they finished while they run
(one line each on standard error when it is not a terminal)."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from stiffcli.sim.suites import write_anne_suite
from tests.cli_helpers import invoke, ok

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
SMALL_SUITE = dict(k_t=(400.0, 800.0), k_s=(300.0, 900.0), duration=0.4, test_k_sn=(500.0,), test_k_s=(700.0,))


def test_simulate_suite_says_each_run_as_it_is_simulated(tmp_path, monkeypatch):
    import stiffcli.app.simulate as app_simulate

    monkeypatch.setattr(app_simulate, "write_anne_suite", functools.partial(write_anne_suite, **SMALL_SUITE))
    result = ok(invoke("simulate", tmp_path / "suite", "--suite", "anne-train"))
    runs = json.loads((tmp_path / "suite" / "suite.json").read_text())["runs"]
    assert result.stderr.splitlines() == [
        f"simulated {i}/{len(runs)} runs: {run['path']}" for i, run in enumerate(runs, start=1)
    ]
    assert len(runs) == 5 and result.stdout.startswith("wrote 4 training and 1 test runs")
    assert ok(invoke("simulate", tmp_path / "q", "--suite", "anne-train", "-q")).stderr == ""


def test_suite_progress_comes_before_the_suite_is_in_place(tmp_path):
    out = tmp_path / "suite"
    calls = []

    def progress(done, total, run):
        calls.append((done, total, run.path.as_posix(), out.exists()))

    result = write_anne_suite(out, progress=progress, **SMALL_SUITE)
    assert [c[:3] for c in calls] == [(i, 5, r.path.as_posix()) for i, r in enumerate(result.runs, start=1)]
    assert not any(c[3] for c in calls)  # all while the suite was still being staged


@pytest.fixture(scope="module")
def small_suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("progress-suite") / "anne"
    write_anne_suite(out, **SMALL_SUITE)
    return out


def test_train_anne_says_each_run_read_and_each_epoch(small_suite, tmp_path):
    pytest.importorskip("torch")
    model = tmp_path / "anne.pt"
    args = ("train-anne", small_suite / "train", "-o", model, "--hidden", "2", "--max-epochs", "2", "--members", "2")
    result = ok(invoke(*args, "--samples-per-run", "50"))
    lines = result.stderr.splitlines()
    runs = sorted(p.name for p in (small_suite / "train").glob("*.csv"))
    assert lines[:4] == [f"read {i}/4 runs: {small_suite / 'train' / r}" for i, r in enumerate(runs, start=1)]
    epochs = lines[4:]
    assert [line.split(":")[0] for line in epochs] == [
        f"K_T = {k} N/m, network {m}/2, epoch {e}" for k in (400, 800) for m in (1, 2) for e in (1, 2)
    ]
    assert all("validation RMSE" in line for line in epochs)
    assert ok(invoke(*args, "-q", "--force")).stderr == ""


def test_training_reports_each_run_before_it_reads_the_next(small_suite, tmp_path):
    pytest.importorskip("torch")
    from stiffcli.anne.train import TrainOptions
    from stiffcli.app.train import train_anne

    events: list[tuple[str, object]] = []
    options = TrainOptions(hidden=2, max_epochs=1, samples_per_run=50, members=1)
    train_anne(
        [small_suite / "train"],
        tmp_path / "m.pt",
        options,
        on_run=lambda done, total, path: events.append(("run", (done, total, path.name, (tmp_path / "m.pt").exists()))),
        progress=lambda k_t, member, epoch, rmse: events.append(("epoch", (k_t, member, epoch))),
    )
    runs = [e for kind, e in events if kind == "run"]
    assert [r[:2] for r in runs] == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert not any(r[3] for r in runs)
    assert [e for kind, e in events if kind == "epoch"] == [(400.0, 0, 1), (800.0, 0, 1)]
    assert [kind for kind, _ in events] == ["run"] * 4 + ["epoch"] * 2  # every run is read before training

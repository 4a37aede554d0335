"""Progress as the work goes: compare, estimate over several logs, simulate --suite and train-anne say
what they finished while they run (one line each on standard error when it is not a terminal), and
each log's result is printed when that log is done, before the next one is read."""

from __future__ import annotations

import functools
import gc
import json
import sys
import weakref
from pathlib import Path

import pytest

from stiffcli.sim.suites import write_anne_suite
from tests.cli_helpers import invoke, ok, one_line_error

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
SMALL_SUITE = dict(k_t=(400.0, 800.0), k_s=(300.0, 900.0), duration=0.4, test_k_sn=(500.0,), test_k_s=(700.0,))


def _printed() -> tuple[str, str]:
    """What the command under ``invoke`` has printed so far: (stdout, stderr)."""
    sys.stdout.flush()
    sys.stderr.flush()
    return sys.stdout.buffer.getvalue().decode(), sys.stderr.buffer.getvalue().decode()  # type: ignore[attr-defined]


@pytest.fixture
def two_logs(tmp_path):
    """Two sample logs (with their sidecars) in a folder of their own, in name order a, b."""
    folder = tmp_path / "in"
    folder.mkdir()
    for name, src in (("a", "matched_ks1000"), ("b", "under_ks2000_ksn1000")):
        (folder / f"{name}.csv").write_bytes((SAMPLES / f"{src}.csv").read_bytes())
        (folder / f"{name}.toml").write_bytes((SAMPLES / f"{src}.toml").read_bytes())
    return folder


def _spy(monkeypatch, module: str):
    """Replace ``module.estimate_log`` by one that records, for each log it is asked to read, what
    had been printed by then (and the results it gave, weakly)."""
    import importlib

    mod = importlib.import_module(module)
    real = mod.estimate_log
    seen: dict[str, tuple[str, str]] = {}
    made: list[weakref.ref] = []

    def spy(path, **kwargs):
        gc.collect()
        seen.setdefault(Path(path).name, (*_printed(), [r() is None for r in made]))  # type: ignore[arg-type]
        result = real(path, **kwargs)
        made.append(weakref.ref(result))
        return result

    monkeypatch.setattr(mod, "estimate_log", spy)
    return seen


def test_compare_prints_each_logs_results_before_it_reads_the_next(two_logs, tmp_path, monkeypatch):
    seen = _spy(monkeypatch, "stiffcli.app.compare")
    out = tmp_path / "cmp"
    result = ok(invoke("compare", two_logs, "-e", "coba", "--baseline", "rls", "--no-plots", "-o", out))
    stdout, stderr, _ = seen["b.csv"]
    assert stdout.splitlines() == [line for line in result.stdout.splitlines() if line.startswith("a: ")]
    assert [line.split(": ")[1].split()[0] for line in stdout.splitlines()] == ["coba", "rls"]
    assert stderr.splitlines() == ["compared 1/2 logs: a"]  # not a terminal: one line per finished log
    assert result.stderr.splitlines() == [
        "compared 1/2 logs: a",
        "compared 2/2 logs: b",
        f"writing the report into {out}/",
    ]
    assert result.stdout.splitlines()[-1].startswith(f"wrote {out}/ (")


def test_compare_quiet_prints_no_progress(two_logs, tmp_path):
    result = ok(invoke("compare", two_logs, "-e", "coba", "--no-plots", "-q", "-o", tmp_path / "cmp"))
    assert result.stdout == "" and result.stderr == ""


def test_compare_skipped_logs_count_as_finished(two_logs, tmp_path):
    (two_logs / "c.csv").write_text("t,force\n")
    result = ok(invoke("compare", two_logs, "-e", "coba", "--no-plots", "--skip-bad", "-o", tmp_path / "cmp"))
    assert result.stderr.splitlines() == [
        "compared 1/3 logs: a",
        "compared 2/3 logs: b",
        "compared 3/3 logs: c",
        f"writing the report into {tmp_path / 'cmp'}/",
    ]
    assert result.stdout.splitlines()[-2].startswith(f"left out {two_logs / 'c.csv'}: ")


def test_estimate_writes_and_prints_each_log_before_it_reads_the_next(two_logs, tmp_path, monkeypatch):
    seen = _spy(monkeypatch, "stiffcli.app.estimate")
    out = tmp_path / "OUT"
    result = ok(invoke("estimate", two_logs / "a.csv", two_logs / "b.csv", "-e", "coba", "--no-plots", "-o", out))
    stdout, _, dropped = seen["b.csv"]
    assert stdout.startswith("a.csv: ") and stdout.splitlines()[-1] == f"  wrote {out / 'a'}/"
    assert dropped == [True]  # the first log's result was let go before the second was read
    assert result.stdout.splitlines()[-1] == f"  wrote {out / 'b'}/"


def test_a_bad_log_in_the_middle_keeps_the_outputs_of_those_before_it(two_logs, tmp_path):
    bad = two_logs / "c.csv"
    bad.write_text("t,force\n")
    out = tmp_path / "OUT"
    args = ("estimate", two_logs / "a.csv", bad, two_logs / "b.csv", "-e", "coba", "--no-plots", "-o", out)
    result = invoke(*args)
    line = one_line_error(result, str(bad), "no samples", f"; kept the outputs of the 1 log before it: {out / 'a'}/")
    assert line.endswith(f"; not estimated: {two_logs / 'b.csv'}")
    assert sorted(p.name for p in out.iterdir()) == ["a"]  # no staging folder, nothing of c or b
    assert sorted(p.name for p in (out / "a").iterdir()) == ["estimates.csv", "summary.json"]
    assert result.stdout.splitlines()[-1] == f"  wrote {out / 'a'}/"


def test_a_bad_first_log_writes_nothing(two_logs, tmp_path):
    bad = two_logs / "c.csv"
    bad.write_text("t,force\n")
    out = tmp_path / "OUT"
    line = one_line_error(invoke("estimate", bad, two_logs / "a.csv", "-e", "coba", "-o", out), "no samples")
    assert "kept" not in line and not out.exists()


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


def test_a_reader_that_stops_reading_does_not_stop_the_work(two_logs, tmp_path):
    """``stiffcli compare ... | head -1``: the results are printed as each log is done, so the pipe
    closes before the report is written; the command still writes it, prints nothing more and
    succeeds (here the pipe has no reader at all from the start)."""
    import os
    import subprocess

    read_end, write_end = os.pipe()
    os.close(read_end)
    out = tmp_path / "cmp"
    program = "from stiffcli.cli import run; run()"
    for args in (
        ("compare", two_logs, "-e", "rls", "--no-plots", "-o", out),
        (
            "estimate",
            two_logs / "a.csv",
            two_logs / "b.csv",
            "-e",
            "rls",
            "--no-plots",
            "--json",
            "-o",
            tmp_path / "est",
        ),
    ):
        proc = subprocess.run(
            [sys.executable, "-c", program, *map(str, args)],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=600,
            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
        )
        assert proc.returncode == 0 and "Error" not in proc.stderr and "Exception" not in proc.stderr, proc.stderr
    os.close(write_end)
    assert (out / "summary.json").is_file() and (out / "report.md").is_file()
    assert (tmp_path / "est" / "b" / "summary.json").is_file()


def test_compare_says_it_writes_the_report_before_it_does(two_logs, tmp_path, monkeypatch):
    """The pictures and the report take seconds after the last log: that is said before, too."""
    import stiffcli.report.compare_files as compare_files

    real = compare_files.ComparisonWriter.finish
    seen = []

    def spy(*args, **kwargs):
        seen.append(_printed()[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(compare_files.ComparisonWriter, "finish", spy)
    out = tmp_path / "cmp"
    result = ok(invoke("compare", two_logs, "-e", "rls", "--no-plots", "-o", out))
    assert seen == [f"compared 1/2 logs: a\ncompared 2/2 logs: b\nwriting the report into {out}/\n"]
    assert result.stderr == seen[0]
    assert ok(invoke("compare", two_logs, "-e", "rls", "--no-plots", "-q", "-o", tmp_path / "q")).stderr == ""

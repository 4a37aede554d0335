"""Staging beside an output, between processes: stale staging of a crashed run is removed (only when
provably ours and no live process holds it), and two runs racing into one output never both
succeed without ``--force`` nor leave a mix of their outputs with it.

The other processes are real ones (``python -c``), so the locks and the process checks are the
kernel's; they meet at a file barrier just before their commit, which makes every trial a race.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from stiffcli.errors import OutputError
from stiffcli.io.atomic import (
    STOP_SIGNALS,
    Interrupted,
    staged_dir,
    staged_files,
    stop_on_signals,
    write_files_atomically,
)

ROOT = Path(__file__).resolve().parents[2]
FILES = ("estimates.csv", "summary.json", "stiffness.png")

# enters staged_dir (or staged_files), writes its outputs tagged with RUN, says "staged", waits for
# the barrier (every ready-* file of the trial present, or "go" on stdin), then commits
_RUNNER = f"FILES = {FILES!r}\n" + textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from stiffcli.errors import OutputError
    from stiffcli.io.atomic import staged_dir, staged_files
    mode, out, run, force, barrier, n = sys.argv[1:7]
    out, force, n = Path(out), force == "1", int(n)

    def wait():
        print("staged", flush=True)
        if barrier == "-":
            sys.stdin.readline()
            return
        Path(barrier, f"ready-{run}").touch()
        while len(list(Path(barrier).glob("ready-*"))) < n:
            time.sleep(0.001)

    try:
        if mode == "dir":
            with staged_dir(out, force=force, owned=FILES) as tmp:
                for name in FILES:
                    (tmp / name).write_text(f"{run} {name}")
                wait()
        else:
            with staged_files([out, out.with_suffix(".toml")], force=force) as (log, side):
                log.write_text(f"{run} log")
                side.write_text(f"{run} sidecar")
                wait()
    except OutputError as err:
        print(f"Error: {err}", file=sys.stderr)
        sys.exit(1)
    """
)


def _start(mode: str, out: Path, run: str, *, force: bool = False, barrier: Path | None = None, n: int = 2):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-c", _RUNNER, mode, str(out), run, "1" if force else "0", str(barrier or "-"), str(n)]
    return subprocess.Popen(
        args, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _staged(proc: subprocess.Popen) -> None:
    assert proc.stdout is not None
    assert proc.stdout.readline() == "staged\n", proc.communicate(timeout=60)


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _killed_while_staging(mode: str, out: Path) -> None:
    """A run that dies by SIGKILL (no clean-up at all) while its outputs are staged."""
    proc = _start(mode, out, "dead")
    _staged(proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL


def test_stale_staging_of_a_killed_run_is_removed_by_the_next_run(tmp_path):
    out = tmp_path / "out"
    _killed_while_staging("dir", out)
    assert len(_hidden(tmp_path)) == 2  # its staging folder and the marker naming its pid
    with staged_dir(out, force=False) as tmp:
        (tmp / "estimates.csv").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (out / "estimates.csv").read_text() == "new"


def test_stale_staging_of_a_killed_simulate_is_removed(tmp_path):
    out = tmp_path / "run.csv"
    _killed_while_staging("files", out)
    assert _hidden(tmp_path)
    write_files_atomically({out: "t\n", out.with_suffix(".toml"): "[model]\n"}, force=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.toml"]


def test_staging_of_a_live_run_is_kept_and_that_run_then_loses(tmp_path):
    out = tmp_path / "out"
    proc = _start("dir", out, "slow")
    _staged(proc)
    staging = _hidden(tmp_path)
    with staged_dir(out, force=False) as tmp:
        for name in FILES:
            (tmp / name).write_text(f"fast {name}")
    assert _hidden(tmp_path) == staging  # a live process holds it: not ours to remove
    _, err = proc.communicate("go\n", timeout=60)
    assert proc.returncode == 1
    assert err.splitlines() == [
        f"Error: output folder {out} was written by another run meanwhile; its results "
        "are kept: pass --force to replace them or choose another with -o"
    ]
    assert {name: (out / name).read_text() for name in FILES} == {name: f"fast {name}" for name in FILES}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # the loser's staging is gone


@pytest.mark.parametrize(
    "entry",
    [
        ".out.abcdefgh",  # the same shape of name, but no marker: not provably ours
        ".out.abcdefgh.pid",  # a marker-like file that is not stiffcli's
    ],
)
def test_hidden_entries_that_are_not_provably_ours_are_kept(tmp_path, entry):
    if entry.endswith(".pid"):
        (tmp_path / ".out.abcdefgh").mkdir()
        (tmp_path / entry).write_text("someone else's\n")
    else:
        (tmp_path / entry).mkdir()
        (tmp_path / entry / "estimates.csv").write_text("theirs")
    before = _hidden(tmp_path)
    with staged_dir(tmp_path / "out", force=False) as tmp:
        (tmp / "x").write_text("1")
    assert _hidden(tmp_path) == before


def test_a_marker_of_a_live_pid_is_kept_even_when_unlocked(tmp_path):
    """A marker whose lock is free but whose pid is running (the writer between its create and
    its lock, or another host's lock semantics) is not removed."""
    (tmp_path / ".out.abcdefgh").mkdir()
    (tmp_path / ".out.abcdefgh.pid").write_text(f"stiffcli staging\npid {os.getpid()}\nhost {os.uname().nodename}\n")
    with staged_dir(tmp_path / "out", force=False) as tmp:
        (tmp / "x").write_text("1")
    assert _hidden(tmp_path) == [".out.abcdefgh", ".out.abcdefgh.pid"]


def _race(tmp_path: Path, mode: str, trial: int, *, force: bool, prepare=None) -> tuple[list[int], list[str], Path]:
    barrier = tmp_path / f"barrier-{trial}"
    barrier.mkdir()
    parent = tmp_path / f"trial-{trial}"
    parent.mkdir()
    out = parent / ("out" if mode == "dir" else "run.csv")
    if prepare:
        prepare(out)
    procs = [_start(mode, out, run, force=force, barrier=barrier) for run in ("A", "B")]
    errs = []
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        errs.append(err)
    return [p.returncode for p in procs], errs, out


def _one_run(out: Path, mode: str) -> set[str]:
    """The runs whose outputs ``out`` holds; asserts that they are complete."""
    if mode == "dir":
        texts = {name: (out / name).read_text() for name in FILES}
        assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
        runs = {t.split()[0] for t in texts.values()}
        assert texts == {name: f"{next(iter(runs))} {name}" for name in FILES}, texts
    else:
        runs = {out.read_text().split()[0], out.with_suffix(".toml").read_text().split()[0]}
    return runs


@pytest.mark.parametrize(("mode", "existing"), [("dir", False), ("dir", True), ("files", False)])
def test_two_runs_into_one_new_output_never_both_succeed(tmp_path, mode, existing):
    """``existing``: the folder is there and empty (two runs that both see it empty)."""
    for trial in range(5):
        codes, errs, out = _race(
            tmp_path, mode, trial, force=False, prepare=(lambda o: o.mkdir()) if existing else None
        )
        assert sorted(codes) == [0, 1], (codes, errs)
        loser = errs[codes.index(1)].splitlines()
        assert len(loser) == 1 and "was written by another run meanwhile" in loser[0], loser
        assert len(_one_run(out, mode)) == 1
        assert _one_run(out, mode) == {"AB"[codes.index(0)]}  # the winner's results, intact
        assert _hidden(out.parent) == []


@pytest.mark.parametrize("mode", ["dir", "files"])
def test_two_forced_runs_leave_one_runs_whole_output(tmp_path, mode):
    def earlier(out: Path) -> None:
        if mode == "dir":
            out.mkdir()
            for name in FILES:
                (out / name).write_text(f"old {name}")
        else:
            out.write_text("old log")
            out.with_suffix(".toml").write_text("old sidecar")

    for trial in range(5):
        codes, errs, out = _race(tmp_path, mode, trial, force=True, prepare=earlier)
        assert codes == [0, 0], errs
        assert len(_one_run(out, mode)) == 1  # never a mix of A's and B's
        assert _hidden(out.parent) == []
        if mode == "dir":
            assert _hidden(out) == []


def test_staged_files_refuses_an_existing_target_without_force(tmp_path):
    (tmp_path / "run.toml").write_text("old")
    with pytest.raises(OutputError, match=r"run\.toml exists; pass --force"):
        with staged_files([tmp_path / "run.csv", tmp_path / "run.toml"], force=False):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.toml"]


def test_staged_files_replaces_a_folder_whole(tmp_path):
    bag = tmp_path / "run"
    bag.mkdir()
    (bag / "old.db3").write_text("old")
    with staged_files([bag], force=True) as (tmp,):
        tmp.mkdir()
        (tmp / "run_0.db3").write_text("new")
    assert sorted(p.name for p in bag.iterdir()) == ["run_0.db3"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_stop_signal_while_staging_leaves_nothing_and_handlers_come_back(tmp_path):
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    out = tmp_path / "out"
    with stop_on_signals():
        with pytest.raises(Interrupted) as info:
            with staged_dir(out, force=False) as tmp:
                (tmp / "estimates.csv").write_text("half")
                os.kill(os.getpid(), signal.SIGTERM)
                (tmp / "summary.json").write_text("not reached")  # the handler runs before this line
        assert info.value.signum == signal.SIGTERM and info.value.name == "SIGTERM"
        assert not isinstance(info.value, Exception)  # no `except Exception` swallows it
    assert list(tmp_path.iterdir()) == []
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


def test_an_ignored_sighup_stays_ignored(tmp_path):
    old = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with stop_on_signals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, old)


@pytest.mark.parametrize("ending", [False, True])
def test_a_stop_signal_in_the_final_step_waits_for_it_and_stops_only_what_follows(tmp_path, monkeypatch, ending):
    """A signal as the staged folder moves into place cannot undo the move: it stops the command
    after it (what would follow is not done), but when the step ends the command's work (the last
    log's folder: ``ending``) the new output stands and the command ends as it would have. Never a
    stop reported over an output it replaced."""
    from stiffcli.io import atomic

    real = atomic._commit_dir

    def signalled(*args, **kwargs):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs now, inside the final step
        return real(*args, **kwargs)

    monkeypatch.setattr(atomic, "_commit_dir", signalled)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("earlier")
    with stop_on_signals():
        ended = []
        try:
            with staged_dir(out, force=True, ending=ending) as tmp:
                (tmp / "summary.json").write_text("new")
            ended.append("ended")
            os.kill(os.getpid(), signal.SIGTERM)  # after an ending step, the command finishes
            ended.append("finished")
        except Interrupted as stop:
            ended.append(stop.name)
    assert (out / "summary.json").read_text() == "new"  # the step ran whole either way
    assert ended == (["ended", "finished"] if ending else ["SIGTERM"])

"""A stop signal never leaves a trace: every command (estimate, compare, simulate, train-anne,
inspect), run for real on a one-hour log and sent SIGTERM at seeded random times and at the moment
it starts to write, exits with 128 + 15 and one ``Error:`` line (or finished before the signal,
with its whole output), leaves no staging folder and no process behind, and an earlier output it
was to replace with ``--force`` is unchanged. ``compare --jobs 2`` stops its workers, also when it
is killed outright (SIGKILL), and SIGHUP and SIGINT stop a command the same way.

Each command runs in its own session (process group), so that a worker left behind is found by its
group; the timeouts only stop a hang.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
HANG = 120  # seconds: a command that has not stopped by then hangs
EXITING = 2.0  # seconds for the processes of a command that has ended to finish exiting
RNG_SEED = 14


def _stopped(signum: int = signal.SIGTERM) -> str:
    return f"Error: stopped by {signal.Signals(signum).name}; nothing half-written was left"


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}


def _stiffcli(*args: object, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "stiffcli", *map(str, args)],
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: what it leaves behind is found by it
    )


def _run(*args: object, cwd: Path) -> None:
    proc = _stiffcli(*args, cwd=cwd)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, (args, out, err)


def _repeat_to_an_hour(minute: Path, out: Path) -> None:
    import numpy as np
    import pandas as pd

    piece = pd.read_csv(minute)
    step = float(piece["t"].iloc[1] - piece["t"].iloc[0])
    n = len(piece) * 60
    hour = pd.concat([piece] * 60, ignore_index=True)
    hour["t"] = np.arange(n) * step
    hour.to_csv(out, index=False)


@pytest.fixture(scope="session")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with long.csv (one hour at 833 Hz, 3 M samples), its copies a.csv and b.csv for
    compare, and short runs: small.csv (2 s) and r1.csv (10 s, for training)."""
    folder = tmp_path_factory.mktemp("signals")
    # an hour of a simulated minute repeated: the simulator's own hour takes minutes of CPU
    _run("simulate", "minute.csv", "--duration", 60, "--ks", 2000, "--ksn", 1000, cwd=folder)
    _repeat_to_an_hour(folder / "minute.csv", folder / "long.csv")
    shutil.copy(folder / "minute.toml", folder / "long.toml")
    _run("simulate", "small.csv", "--duration", 2, "--ks", 2000, "--ksn", 1000, cwd=folder)
    _run("simulate", "r1.csv", "--duration", 10, "--ks", 3000, "--ksn", 1000, "--seed", 1, cwd=folder)
    for copy in ("a", "b"):
        os.link(folder / "long.csv", folder / f"{copy}.csv")
        shutil.copy(folder / "long.toml", folder / f"{copy}.toml")
    return folder


def _tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (hidden ones too) and the sha256 of each file."""
    if not root.exists():
        return {}
    if root.is_file():
        return {root.name: hashlib.sha256(root.read_bytes()).hexdigest()}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "/"
        for p in sorted(root.rglob("*"))
    }


def _group(pgid: int) -> list[str]:
    """The live processes (pid and state) still in process group ``pgid`` (a zombie is dead: it
    waits only for its new parent, perhaps an init that never reaps, to collect its status)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after the command name, which may hold spaces
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(f"{entry.name} ({fields[0]})")
    return out


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + HANG
    while not condition():
        assert time.monotonic() < deadline, f"no {what} within {HANG} s"
        time.sleep(0.02)


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _stop(proc: subprocess.Popen, *, after: float | None = None, when=None, signum: int = signal.SIGTERM):
    """Send ``signum`` after ``after`` seconds or once ``when()`` holds (unless the command ended
    first); return its exit status and stderr, once it and every process of its group are gone."""
    if when is not None:
        _wait_for(lambda: when() or proc.poll() is not None, "sign of progress")
    else:
        time.sleep(after or 0.0)
    if proc.poll() is None:
        proc.send_signal(signum)
    _, err = proc.communicate(timeout=HANG)
    # a process may still be in the kernel's last steps of its exit (state R, no command line): the
    # resource tracker of compare's spawned workers ends only once compare has ended and closed
    # its end of the tracker's pipe
    deadline = time.monotonic() + EXITING
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _group(proc.pid) == [], f"left behind: {_group(proc.pid)}"
    return proc.returncode, err


def _check(
    code: int,
    err: str,
    *,
    target: Path,
    earlier: dict[str, str],
    whole: set[str] | None = None,
    signum: int = signal.SIGTERM,
):
    """Stopped: one line, status 128 + ``signum``, the earlier output unchanged. Finished before
    the signal: status 0 and a whole output. Either way no staging folder beside the target."""
    assert "Traceback" not in err, err
    if code == 128 + signum:
        lines = err.splitlines()  # train-anne's lines of progress (runs read, epochs) may come first
        assert lines[-1:] == [_stopped(signum)] and not any(x.startswith("Error: ") for x in lines[:-1]), err
        assert _tree(target) == earlier
    else:
        assert code == 0, err
        if whole is not None:
            assert set(_tree(target)) == whole
    assert _hidden(target.parent) == [], _hidden(target.parent)
    if target.is_dir():
        assert _hidden(target) == []


def _times(n: int, high: float) -> list[float]:
    return sorted(np.random.default_rng(RNG_SEED).uniform(0.3, high, size=n).round(2).tolist())


def _staging_appears(parent: Path, holding: str | None = None):
    """Whether a staging folder (hidden) is in ``parent``; with ``holding``, one with that entry
    (estimate stages its folder before it reads the log, and writes estimates.csv into it later)."""
    return lambda: any(p.name.startswith(".") and (holding is None or (p / holding).exists()) for p in parent.iterdir())


def test_sigterm_during_estimate_leaves_the_earlier_output(logs, tmp_path):
    """SIGTERM at a seeded random time and as the outputs are being written; SIGHUP and SIGINT
    (Ctrl-C) the same way."""
    out = tmp_path / "out"
    _run("estimate", logs / "small.csv", "-o", out, cwd=logs)
    earlier = _tree(out)
    whole = set(earlier)
    at = _times(2, 5.0)
    trials = [(at[0], signal.SIGTERM), (None, signal.SIGTERM), (None, signal.SIGHUP), (at[1], signal.SIGINT)]
    for after, signum in trials:
        proc = _stiffcli("estimate", logs / "long.csv", "-o", out, "--force", cwd=logs)
        when = None if after is not None else _staging_appears(tmp_path, "estimates.csv")
        code, err = _stop(proc, after=after, when=when, signum=signum)
        _check(code, err, target=out, earlier=earlier, whole=whole, signum=signum)
        if code == 0:
            _run("estimate", logs / "small.csv", "-o", out, "--force", cwd=logs)  # the earlier output again
            earlier = _tree(out)


def test_sigterm_during_compare_stops_its_workers(logs, tmp_path):
    out = tmp_path / "report"
    _run("compare", logs / "small.csv", "-e", "coba", "--baseline", "rls", "-o", out, cwd=logs)
    earlier = _tree(out)
    for after in _times(1, 3.0):
        proc = _stiffcli(
            "compare", logs / "a.csv", logs / "b.csv", "-e", "coba", "--jobs", 2, "-o", out, "--force", cwd=logs
        )
        _wait_for(lambda p=proc: len(_children(p.pid)) >= 2, "two workers")  # the signal lands in the pool
        code, err = _stop(proc, after=after)
        assert code == 128 + signal.SIGTERM, err  # a compare of two hours does not end in seconds
        _check(code, err, target=out, earlier=earlier)


def test_the_workers_of_a_killed_compare_die_with_it(logs, tmp_path):
    proc = _stiffcli(
        "compare", logs / "a.csv", logs / "b.csv", "-e", "coba", "--jobs", 2, "-o", tmp_path / "r", cwd=logs
    )
    _wait_for(lambda: len(_children(proc.pid)) >= 2, "two workers")
    proc.send_signal(signal.SIGKILL)  # no clean-up at all: the workers must notice by themselves
    proc.communicate(timeout=HANG)
    _wait_for(lambda: _group(proc.pid) == [], "end of the workers")
    assert list(tmp_path.iterdir()) == []


def test_workers_stopped_while_one_was_sending_a_result_let_the_process_end(tmp_path):
    """A worker ended in the middle of sending a result left the executor's reading thread waiting
    for the rest of the message, and Python's exit waits for that thread: a compare stopped that
    way printed its one line and never ended (seen once in a few runs of the test above)."""
    code = (
        "import multiprocessing, time\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from stiffcli.app.compare import _stop_workers\n"
        "from tests.worker_faults import half_a_result\n"
        "pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'))\n"
        "pool.submit(half_a_result)\n"
        "while not any(p.exitcode is not None for p in list(pool._processes.values())):\n"
        "    time.sleep(0.02)\n"
        "_stop_workers(pool)\n"
        "print('stopped', flush=True)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        out, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"the process did not end after its workers were stopped (printed {out!r})")
    assert out.splitlines() == ["stopped"] and proc.returncode == 0, err


def test_sigterm_during_simulate_leaves_the_earlier_log(logs, tmp_path):
    cases = [
        (("long.csv", "--duration", 3600), _times(1, 3.0)[0]),  # in the simulation of an hour
        (("bag", "--format", "rosbag2", "--duration", 60), None),  # while the ROS 2 bag is written
    ]
    for (name, *options), after in cases:
        target = tmp_path / name
        _run("simulate", name, *options[:-1], 1, "--force", cwd=tmp_path)  # the earlier one: 1 s
        earlier = {**_tree(target), **_tree(tmp_path / (Path(name).stem + ".toml"))}
        proc = _stiffcli("simulate", name, *options, "--ks", 2500, "--force", cwd=tmp_path)
        code, err = _stop(proc, after=after, when=None if after is not None else _staging_appears(tmp_path))
        after_tree = {**_tree(target), **_tree(tmp_path / (Path(name).stem + ".toml"))}
        assert "Traceback" not in err
        if code == 128 + signal.SIGTERM:
            assert err.splitlines() == [_stopped()], err
            assert after_tree == earlier  # the log and its sidecar, both the earlier ones
        else:
            assert code == 0, err
            assert set(after_tree) == set(earlier) and after_tree != earlier  # the new log, whole
        assert _hidden(tmp_path) == []


def test_sigterm_during_train_anne_leaves_the_earlier_model(logs, tmp_path):
    model = tmp_path / "model.pt"
    _run("train-anne", logs / "r1.csv", "-o", model, "--max-epochs", 1, cwd=logs)
    earlier = _tree(model)
    for after in _times(2, 12.0):
        proc = _stiffcli(
            "train-anne",
            logs / "long.csv",
            logs / "r1.csv",
            "-o",
            model,
            "--force",
            "--hidden",
            40,
            "--samples-per-run",
            4000,
            cwd=logs,
        )
        code, err = _stop(proc, after=after)
        _check(code, err, target=model, earlier=earlier, whole={"model.pt"})
        if code == 0:
            _run("train-anne", logs / "r1.csv", "-o", model, "--max-epochs", 1, "--force", cwd=logs)
            earlier = _tree(model)


def test_sigterm_during_inspect(logs):
    for after in _times(1, 3.0):
        code, err = _stop(_stiffcli("inspect", logs / "long.csv", cwd=logs), after=after)
        assert "Traceback" not in err
        assert code == 0 or (code, err.splitlines()) == (128 + signal.SIGTERM, [_stopped()]), err


def test_a_stop_signal_after_the_command_finished_changes_nothing(monkeypatch):
    """A SIGINT that came as a finished estimate was exiting ended it with status -2 (Python's
    KeyboardInterrupt at shutdown) after its output was committed. Once the command has finished,
    the console script's handler ignores stop signals; before, it stops with the one line."""
    import stiffcli.cli as cli

    assert "stiffcli.cli:run" in (ROOT / "pyproject.toml").read_text()
    monkeypatch.setattr(cli, "_FINISHED", threading.Event())
    with pytest.raises(SystemExit) as stopped:
        cli.after_the_command(signal.SIGTERM, None)
    assert stopped.value.code == 128 + signal.SIGTERM
    cli._FINISHED.set()
    assert cli.after_the_command(signal.SIGINT, None) is None


def test_the_console_script_leaves_no_handler_that_stops_a_finished_run(tmp_path):
    """In the installed program, the handler left after main is the one that ignores late signals."""
    code = (
        "import signal, sys\n"
        "import stiffcli.cli as cli\n"
        "sys.argv = ['stiffcli', '--version']\n"
        "try:\n"
        "    cli.run()\n"
        "except SystemExit:\n"
        "    pass\n"
        "h = signal.getsignal(signal.SIGINT)\n"
        "print(h is cli.after_the_command, cli._FINISHED.is_set())\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path, env=_env()
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[-1] == "False True"  # ignored (SIG_IGN) as Python shuts down


def test_sigint_just_after_a_finished_estimate_keeps_its_status(tmp_path):
    """SIGINT 2-100 ms after a finished estimate printed its last line ended the process with -2 (the
    default action, restored by Python's finalisation); its status stays 0 now."""
    sample = ROOT / "sample_logs" / "sponge_contact_ks500.csv"
    for delay in (0.002, 0.02, 0.1):
        proc = _stiffcli(
            "estimate", sample, "-e", "coba", "--no-plots", "-o", tmp_path / "out", "--force", cwd=tmp_path
        )
        assert proc.stdout is not None
        line = proc.stdout.readline()
        while line and not line.strip().startswith("wrote"):
            line = proc.stdout.readline()
        time.sleep(delay)
        try:
            os.kill(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        _, err = proc.communicate(timeout=HANG)
        assert proc.returncode in (0, 128 + signal.SIGINT), (delay, proc.returncode, err)
        assert "Traceback" not in err

"""Logs through streams: FIFOs, pipes (``<(cat run.mcap)``), standard input (``-``).

A stream is read once into a temporary copy, then read as the file would be, under the stream's
name; a FIFO that nobody writes is an error after ``STREAM_TIMEOUT_S``, never a hang (the
subprocess tests' timeouts would catch one).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pandas as pd
import pytest

from stiffcli.io import streams
from tests.cli_helpers import invoke, ok, one_line_error

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_logs"
CSV = SAMPLES / "matched_ks1000.csv"
MCAP = SAMPLES / "sponge_contact_ks500.mcap"
BAG = SAMPLES / "sponge_contact_ks500.bag"


def _cli(*args: str, stdin: bytes | None = None, shell: str | None = None) -> subprocess.CompletedProcess:
    """The real command in a fresh process; a hang fails the test by its timeout."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    command = shell or None
    argv = ["bash", "-c", command] if command else [sys.executable, "-m", "stiffcli", *args]
    if command:
        env["STIFFCLI"] = f"{sys.executable} -m stiffcli"
    return subprocess.run(argv, input=stdin, capture_output=True, timeout=120, env=env, cwd=REPO)


@pytest.fixture(autouse=True)
def _fresh_copies(monkeypatch):
    monkeypatch.setattr(streams, "_copies", {})


def _writer(fifo: Path, data: bytes) -> threading.Thread:
    def write() -> None:
        try:
            with open(fifo, "wb") as fh:
                fh.write(data)
        except BrokenPipeError:  # the reader stopped early (a stream above the cap)
            pass

    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("log", [CSV, MCAP], ids=["csv", "mcap"])
def test_a_log_through_a_fifo_estimates_as_the_file_does(tmp_path, log):
    fifo = tmp_path / "run"
    os.mkfifo(fifo)
    thread = _writer(fifo, log.read_bytes())
    ok(invoke("estimate", fifo, "-o", tmp_path / "fifo", "--no-plots"))
    thread.join(timeout=30)
    ok(invoke("estimate", log, "-o", tmp_path / "file", "--no-plots"))
    fifo_est = pd.read_csv(tmp_path / "fifo" / "estimates.csv")
    file_est = pd.read_csv(tmp_path / "file" / "estimates.csv")
    pd.testing.assert_frame_equal(fifo_est, file_est)
    assert not list(streams._copies.values())[0].is_relative_to(tmp_path)  # noqa: SLF001 (the copy is elsewhere)


def test_a_fifo_without_a_writer_is_an_error_not_a_hang(tmp_path, monkeypatch):
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    monkeypatch.setattr(streams, "STREAM_TIMEOUT_S", 0.3)
    one_line_error(invoke("inspect", fifo), f"{fifo} is a stream and nothing arrived for 0.3 s", "no program opened it")


def test_a_fifo_without_a_writer_stops_the_real_command(tmp_path):
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    proc = _cli("estimate", str(fifo), "-o", str(tmp_path / "out"))
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.decode().splitlines() == [
        f"Error: {fifo} is a stream and nothing arrived for 10 s (no program opened it for writing); "
        "start the program that writes it, or give a file"
    ]
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(shutil.which("bash") is None, reason="process substitution needs bash")
@pytest.mark.parametrize("log", [CSV, MCAP, BAG], ids=["csv", "mcap", "bag"])
def test_process_substitution(log):
    proc = _cli(shell=f"$STIFFCLI inspect <(cat {log})")
    assert proc.returncode == 0, proc.stderr

    def body(text: str) -> list[str]:  # a stream has no sidecar: the file's 'model parameters' line aside
        return [line for line in text.splitlines()[1:] if not line.startswith("model parameters: ")]

    out = proc.stdout.decode()
    assert out.startswith("/dev/fd/") and body(out) == body(_cli("inspect", str(log)).stdout.decode())


@pytest.mark.parametrize("log", [CSV, BAG], ids=["csv", "bag"])
def test_standard_input_as_dash(tmp_path, log):
    proc = _cli("estimate", "-", "-o", str(tmp_path / "out"), "--no-plots", stdin=log.read_bytes())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.decode().startswith("-: 1667 samples")
    assert (tmp_path / "out" / "estimates.csv").is_file()


def test_errors_name_the_stream_not_its_copy():
    proc = _cli("inspect", "-", stdin=b"x,y\n1,2\n")
    assert proc.returncode == 1
    assert proc.stderr.decode().startswith("Error: standard input has no time column 't' (columns: x, y)")
    proc = _cli("inspect", "-", stdin=b"")
    assert proc.stderr.decode() == "Error: standard input is empty\n"


def test_a_stream_that_is_no_log_is_refused_from_its_first_bytes():
    proc = _cli("inspect", "/dev/zero")  # endless: copying it would never finish
    assert proc.returncode == 1
    assert proc.stderr.decode().startswith("Error: /dev/zero holds binary data that is not a known log format")


def test_a_stream_above_the_cap(tmp_path, monkeypatch):
    monkeypatch.setattr(streams, "MAX_STREAM_BYTES", 1000)
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    thread = _writer(fifo, CSV.read_bytes())
    one_line_error(invoke("inspect", fifo), f"{fifo} gives more than 0 GiB, the most stiffcli reads from a stream")
    thread.join(timeout=30)


def test_a_socket_is_named_as_one(tmp_path):
    path = tmp_path / "run.csv"
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(path))
        one_line_error(invoke("estimate", path, "-o", tmp_path / "out"), f"{path} is a socket, not a log")
    assert not (tmp_path / "out").exists()


def test_a_folder_keeps_its_error(tmp_path):
    one_line_error(invoke("inspect", tmp_path), f"{tmp_path} is a folder without metadata.yaml, not a ROS 2 bag")


def test_compare_takes_standard_input_and_pipes(tmp_path):
    proc = _cli(shell=f"cat {CSV} | $STIFFCLI compare - <(cat {MCAP}) -o {tmp_path / 'cmp'}")
    assert proc.returncode == 0, proc.stderr
    metrics = pd.read_csv(tmp_path / "cmp" / "metrics.csv")
    assert len(set(metrics["log"])) == 2, metrics

"""The exit statuses docs/cli.md lists, each from a representative failure of the real program."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli_helpers import invoke

ROOT = Path(__file__).resolve().parents[1]
MATCHED = ROOT / "sample_logs" / "matched_ks1000.csv"


def _documented() -> dict[int, str]:
    """The table of docs/cli.md's "Exit status" section: status -> what it means."""
    text = (ROOT / "docs" / "cli.md").read_text()
    section = text.split("## Exit status", 1)[1].split("\n## ", 1)[0]
    return {int(m[1]): m[2] for m in re.finditer(r"^\| `(\d+)` \| (.+?) \|", section, re.MULTILINE)}


def test_the_documented_statuses_are_the_ones_tested_here():
    assert sorted(_documented()) == [0, 1, 2, 129, 130, 143]


@pytest.mark.parametrize(
    ("status", "args"),
    [
        (0, ("estimate", MATCHED, "-e", "coba", "--no-plots", "-o", "{tmp}/ok")),
        (1, ("estimate", "{tmp}/missing.csv", "-o", "{tmp}/o")),  # a log stiffcli cannot use
        (1, ("estimate", MATCHED, "-c", "{tmp}/missing.toml", "-o", "{tmp}/o")),  # a config
        (1, ("estimate", MATCHED, "-o", "{tmp}/notempty")),  # an output it will not overwrite
        (1, ("compare", MATCHED, "-e", "coba", "--no-plots", "--json", "-o", "{tmp}/notempty")),
        (2, ("estimate", MATCHED, "--no-such-option")),  # a usage error
        (2, ("estimate", MATCHED, "-e", "cobaa")),
        (2, ("compare",)),
    ],
)
def test_each_kind_of_failure_has_its_status(tmp_path, status, args):
    (tmp_path / "notempty").mkdir()
    (tmp_path / "notempty" / "mine.txt").write_text("x")
    result = invoke(*(str(a).format(tmp=tmp_path) for a in args))
    assert result.exit_code == status, result.output
    assert "Traceback" not in result.output and status in _documented()
    if status:
        assert result.stdout == "" and "Error: " in result.stderr


@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_exits_with_128_plus_its_number(tmp_path, signum):
    """The real program, stopped while it waits for a log on a FIFO that nobody writes."""
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    proc = subprocess.Popen(
        [sys.executable, "-c", "from stiffcli.cli import run; run()", "estimate", str(fifo), "-o", str(tmp_path / "o")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        # the program has started waiting once it holds the FIFO open for reading: open it for writing
        with open(fifo, "w"):
            proc.send_signal(signum)
            _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signum and proc.returncode in _documented(), err
    assert err.splitlines()[-1].startswith("Error: stopped by "), err

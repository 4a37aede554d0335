"""simulate onto a full disk, a read-only folder or a wrong kind of target: one error line naming
the output and the cause, nothing left behind, nothing replaced that should not be."""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.cli_helpers import invoke, ok, one_line_error

REPO = Path(__file__).resolve().parents[2]

# (output name, options): every format and storage simulate writes, and a suite
TARGETS = {
    "csv": ("r.csv", ()),
    "mcap": ("r.mcap", ("--format", "mcap")),
    "bag": ("r.bag", ("--format", "bag")),
    "rosbag2-sqlite3": ("r2", ("--format", "rosbag2")),
    "rosbag2-mcap": ("r2", ("--format", "rosbag2", "--storage", "mcap")),
    "suite": ("s", ("--suite", "anne-train")),
}
RUN = ("--duration", "1.5")


def _args(kind: str, folder: Path) -> list[str]:
    name, options = TARGETS[kind]
    return ["simulate", str(folder / name), *options, *(() if kind == "suite" else RUN)]


_LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
from stiffcli.cli import main
sys.argv = ["stiffcli", *sys.argv[1:]]
main()
"""


@pytest.mark.parametrize("kind", list(TARGETS))
def test_a_write_that_fails_midway_is_one_line_naming_the_output_and_leaves_nothing(tmp_path, kind):
    """No file may grow past 20 kB (RLIMIT_FSIZE), as on a disk that fills up while the log is written."""
    pytest.importorskip("resource")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-c", _LIMITED, *_args(kind, tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=300,
    )
    lines = done.stderr.splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    name = TARGETS[kind][0]
    out = tmp_path / name
    assert lines[0].startswith((f"Error: cannot write {out}:", f"Error: cannot write into {out}:")), lines[0]
    assert lines[0].endswith(("File too large", "disk I/O error", "database or disk is full")), lines[0]
    assert sorted(os.listdir(tmp_path)) == []


@pytest.fixture
def read_only(monkeypatch):
    """Nothing can be created in any folder (EROFS), as on a read-only mount."""

    def refused(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    monkeypatch.setattr(tempfile, "mkdtemp", refused)


@pytest.mark.parametrize("kind", list(TARGETS))
def test_a_read_only_folder_is_one_line_naming_the_output(tmp_path, read_only, kind):
    one_line_error(invoke(*_args(kind, tmp_path)), str(tmp_path / TARGETS[kind][0]), "Read-only file system")
    assert sorted(os.listdir(tmp_path)) == []


@pytest.mark.parametrize("kind", ["bag", "rosbag2-sqlite3"])
def test_a_sidecar_that_cannot_be_written_takes_its_new_log_with_it(tmp_path, monkeypatch, kind):
    real = Path.write_text

    def full(self, text, *args, **kwargs):
        if self.suffix == ".toml":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    one_line_error(invoke(*_args(kind, tmp_path)), ".toml: No space left on device")
    assert sorted(os.listdir(tmp_path)) == []


@pytest.fixture
def no_simulation(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("simulated although the output cannot be written")

    monkeypatch.setattr("stiffcli.sim.files.simulate", boom)


@pytest.mark.parametrize("kind", ["csv", "bag", "rosbag2-sqlite3"])
def test_an_existing_sidecar_is_refused_before_simulating(tmp_path, no_simulation, kind):
    name = TARGETS[kind][0]
    (tmp_path / f"{Path(name).stem}.toml").write_text("mine")
    one_line_error(invoke(*_args(kind, tmp_path)), "r.toml exists" if kind != "rosbag2-sqlite3" else "r2.toml exists")


def test_a_pipe_named_as_the_log_is_refused_even_with_force(tmp_path, no_simulation):
    os.mkfifo(tmp_path / "r.csv")
    one_line_error(invoke(*_args("csv", tmp_path), "--force"), "is not a regular file")
    assert stat.S_ISFIFO(os.lstat(tmp_path / "r.csv").st_mode)


def test_a_folder_named_as_a_log_file_is_refused_even_with_force(tmp_path, no_simulation):
    (tmp_path / "r.mcap").mkdir()
    one_line_error(invoke(*_args("mcap", tmp_path), "--force"), f"{tmp_path / 'r.mcap'} is a folder")
    assert (tmp_path / "r.mcap").is_dir()


def test_a_file_named_as_a_ros2_bag_is_refused_even_with_force(tmp_path, no_simulation):
    (tmp_path / "r2").write_text("mine")
    one_line_error(invoke(*_args("rosbag2-sqlite3", tmp_path), "--force"), "is a file, and this output is a folder")
    assert (tmp_path / "r2").read_text() == "mine"


def test_force_still_replaces_a_log_and_its_sidecar(tmp_path):
    for _ in range(2):
        ok(invoke(*_args("bag", tmp_path), "--force"))
    assert sorted(os.listdir(tmp_path)) == ["r.bag", "r.toml"]

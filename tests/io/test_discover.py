"""Finding logs: files with a log suffix and ROS 2 bag folders inside the folders named, and paths
named directly."""

from __future__ import annotations

from pathlib import Path

import pytest

from stiffcli.errors import LogNotFoundError
from stiffcli.io import find_logs


def _touch(path: Path, data: bytes = b"t,force\n") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


@pytest.fixture
def log_folder(tmp_path) -> Path:
    d = tmp_path / "logs"
    for name in ("a.csv", "b.MCAP", "c.bag", "d.db3", "a.toml", "a.png", "README.md", ".hidden.csv", "notes.txt"):
        _touch(d / name)
    _touch(d / "bag2" / "metadata.yaml", b"rosbag2_bagfile_information: {}\n")
    _touch(d / "bag2" / "bag2_0.db3")
    _touch(d / "nested" / "deep.csv")  # a folder without metadata.yaml is not a log, nor searched
    (d / "folder.csv").mkdir()  # a folder named like a log file is not one
    return d


def test_find_logs_in_a_folder(log_folder):
    d = log_folder
    assert find_logs([d]) == [d / "a.csv", d / "b.MCAP", d / "bag2", d / "c.bag", d / "d.db3"]


def test_find_logs_keeps_files_and_bag_folders_given_directly(log_folder):
    d = log_folder
    # a file is kept whatever its suffix (the reader decides by content); a bag folder is one log
    assert find_logs([d / "notes.txt", d / "bag2", d / "nested" / "deep.csv"]) == [
        d / "notes.txt",
        d / "bag2",
        d / "nested" / "deep.csv",
    ]


def test_find_logs_removes_duplicates_in_order(log_folder):
    d = log_folder
    found = find_logs([d / "c.bag", d, d / "a.csv", d])
    assert found == [d / "c.bag", d / "a.csv", d / "b.MCAP", d / "bag2", d / "d.db3"]


def test_find_logs_missing_path(log_folder):
    missing = log_folder / "nope.csv"
    with pytest.raises(LogNotFoundError, match="nope.csv"):
        find_logs([log_folder, missing])


@pytest.mark.parametrize("contents", [(), ("README.md", "run.toml", "plot.png", ".hidden.csv")])
def test_find_logs_folder_without_logs(tmp_path, contents):
    d = tmp_path / "empty"
    d.mkdir()
    for name in contents:
        _touch(d / name)
    (d / "sub").mkdir()
    with pytest.raises(LogNotFoundError, match="no logs in"):
        find_logs([d])

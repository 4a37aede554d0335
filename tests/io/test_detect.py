"""Telling a log's format by its content, and what read_log says about formats it cannot read."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.errors import LogFormatError, LogNotFoundError
from stiffcli.io import read_log, sniff

CSV = b"t,force,command\n0.0,1.0,2.0\n0.0012,1.5,2.5\n"


def _write(tmp_path, name, data: bytes):
    path = tmp_path / name
    path.write_bytes(data)
    return path


def test_csv_text_is_csv(tmp_path):
    assert sniff(_write(tmp_path, "run.csv", CSV)) == "csv"


def test_suffix_does_not_decide(tmp_path):
    # content wins: CSV text named .mcap is CSV, an MCAP named .csv is MCAP
    assert sniff(_write(tmp_path, "run.mcap", CSV)) == "csv"
    assert sniff(_write(tmp_path, "run.csv", b"\x89MCAP0\r\n" + b"\x00" * 32)) == "mcap"


def test_missing_path(tmp_path):
    with pytest.raises(LogNotFoundError, match="log not found") as info:
        sniff(tmp_path / "nope.csv")
    assert isinstance(info.value, FileNotFoundError)
    assert "nope.csv" in str(info.value)


def test_empty_file(tmp_path):
    with pytest.raises(LogFormatError, match="is empty"):
        sniff(_write(tmp_path, "empty.csv", b""))


def test_png_is_named(tmp_path):
    png = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR" + bytes(20)
    with pytest.raises(LogFormatError, match=r"is a PNG image, not a log \(expected CSV, MCAP or a ROS bag\)"):
        sniff(_write(tmp_path, "plot.csv", png))


def test_bytes_with_nul(tmp_path):
    with pytest.raises(LogFormatError, match=r"binary data.*first bytes: 74 2c 00 01"):
        sniff(_write(tmp_path, "bin.csv", b"t,\x00\x01rest of it"))


def test_seeded_garbage_is_rejected(tmp_path):
    data = np.random.default_rng(1).integers(0, 256, size=4096, dtype=np.uint8).tobytes()
    with pytest.raises(LogFormatError, match="expected CSV, MCAP or a ROS bag"):
        sniff(_write(tmp_path, "noise.csv", data))


def test_invalid_utf8(tmp_path):
    data = b"t,force\n0.0,1\n\xff\xfe\n" + b"0.0012,2\n" * 10
    with pytest.raises(LogFormatError, match=r"neither UTF-8 text.*offset 14"):
        sniff(_write(tmp_path, "latin.csv", data))


def test_invalid_utf8_at_end_of_short_file(tmp_path):
    with pytest.raises(LogFormatError):
        sniff(_write(tmp_path, "tail.csv", b"t,force\n0.0,1\n\xff"))


def test_multibyte_character_cut_by_the_window_is_still_csv(tmp_path):
    # the window is 64 KiB: put a two-byte character across its end
    head = b"t,force\n" + b"0.0,1\n" * ((65536 - 8) // 6)
    filler = b"#" * (65535 - len(head))
    data = head + filler + "é".encode() + b"\n"
    assert data[65535:65537] == "é".encode()
    assert sniff(_write(tmp_path, "long.csv", data)) == "csv"


def test_utf8_text_is_csv(tmp_path):
    assert sniff(_write(tmp_path, "units.csv", "t,force\n0.0,1 # µN\n".encode())) == "csv"


@pytest.mark.parametrize(
    ("magic", "kind"),
    [
        (b"\x89MCAP0\r\n", "mcap"),
        (b"#ROSBAG V2.0\n", "rosbag1"),
        (b"SQLite format 3\x00", "sqlite"),
    ],
)
def test_log_magics(tmp_path, magic, kind):
    assert sniff(_write(tmp_path, "log.bin", magic + bytes(64))) == kind


@pytest.mark.parametrize(
    ("magic", "what"),
    [(b"%PDF-1.7\n", "a PDF document"), (b"PK\x03\x04", "a ZIP archive"), (b"\x1f\x8b\x08", "a gzip archive")],
)
def test_other_known_files_are_named(tmp_path, magic, what):
    with pytest.raises(LogFormatError, match=f"is {what}, not a log"):
        sniff(_write(tmp_path, "f.csv", magic + bytes(16)))


def test_rosbag2_folder(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert sniff(bag) == "rosbag2-folder"


def test_folder_without_metadata(tmp_path):
    with pytest.raises(LogFormatError, match="folder without metadata.yaml"):
        sniff(tmp_path)


def test_read_log_on_a_damaged_mcap_says_so(tmp_path):
    path = _write(tmp_path, "run.mcap", b"\x89MCAP0\r\n" + bytes(64))
    with pytest.raises(LogFormatError, match=r"run.mcap is a (truncated|corrupt) MCAP file"):
        read_log(path)


@pytest.mark.parametrize(
    ("name", "magic", "what"),
    [("run.bag", b"#ROSBAG V2.0\n", "ROS 1 bag"), ("run.db3", b"SQLite format 3\x00", "ROS 2 bag")],
)
def test_read_log_on_damaged_bags_says_so(tmp_path, name, magic, what):
    with pytest.raises(LogFormatError, match=f"cannot read .*{name} as a {what}"):
        read_log(_write(tmp_path, name, magic + bytes(64)))


def test_a_ros1_bag_without_the_bag_suffix_is_named_as_one(tmp_path):
    with pytest.raises(LogFormatError, match="is a ROS 1 bag; name it"):
        read_log(_write(tmp_path, "run.log", b"#ROSBAG V2.0\n" + bytes(64)))


def test_read_log_on_rosbag2_folder(tmp_path):
    (tmp_path / "metadata.yaml").write_text("x: 1\n")
    with pytest.raises(LogFormatError, match="cannot read .* as a ROS 2 bag: .*metadata"):
        read_log(tmp_path)


def test_read_log_on_missing_path(tmp_path):
    with pytest.raises(LogNotFoundError):
        read_log(tmp_path / "missing.csv")

"""Truncated and bit-flipped MCAP files, ROS 1 bags and ROS 2 bags never crash stiffcli.

One short simulated run is written in each binary format by ``simulate_to_file`` (so the files come
from the formats' own writers). Each is then cut at every record boundary (sqlite3: every page
boundary) and at a seeded random sample of offsets, and damaged by seeded random bit flips. Every
damaged log must either read (a flip inside a payload may just change a number: the estimates are
then finite, or the damage is a BadSamplesError) or raise a StiffcliError; through the command line,
``estimate`` and ``inspect`` must exit 0, or exit 1 with one ``Error: ...`` line, no traceback and no
output files.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stiffcli.app.estimate import estimate_log
from stiffcli.app.inspect import inspect_log
from stiffcli.errors import StiffcliError
from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file
from tests.cli_helpers import invoke, one_line_error

# stem -> (log name, simulate format, ROS 2 storage)
FORMATS = {
    "mcap": ("run.mcap", "mcap", "sqlite3"),
    "bag": ("run.bag", "bag", "sqlite3"),
    "db3": ("run_db3", "rosbag2", "sqlite3"),
    "r2mcap": ("run_r2mcap", "rosbag2", "mcap"),
}
FLIPS = settings(
    derandomize=True, max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """stem -> (log path, the file inside it to damage, its bytes)."""
    root = tmp_path_factory.mktemp("corrupt")
    config = build_scenario(
        "step", ScenarioOptions(ks=1400.0, ksn=700.0, duration=0.25, steps=((0.05, -5.0),), noise_std=0.04, seed=3)
    )
    out = {}
    for stem, (name, fmt, storage) in FORMATS.items():
        path = root / name
        simulate_to_file(config, path, scenario="step", fmt=fmt, storage=storage)
        target = path if path.is_file() else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
        out[stem] = (path, target, target.read_bytes())
    return out


def _mcap_boundaries(data: bytes) -> list[int]:
    """Offsets where a top-level MCAP record starts (magic, then opcode u8 + length u64 + body)."""
    out, pos = [8], 8
    while pos + 9 <= len(data):
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        pos += 9 + length
        out.append(pos)
    return out


def _bag_boundaries(data: bytes) -> list[int]:
    """Offsets where a top-level ROS 1 bag record starts (header length, header, data length, data)."""
    out, pos = [13], 13
    while pos + 8 <= len(data):
        (hl,) = struct.unpack_from("<I", data, pos)
        (dl,) = struct.unpack_from("<I", data, pos + 4 + hl)
        pos += 8 + hl + dl
        out.append(pos)
    return out


def _sqlite_boundaries(data: bytes) -> list[int]:
    page = struct.unpack_from(">H", data, 16)[0]
    page = 65536 if page == 1 else page
    return list(range(page, len(data), page)) + [100]  # every page, and inside the file header


def _boundaries(data: bytes) -> list[int]:
    if data.startswith(b"\x89MCAP"):
        return _mcap_boundaries(data)
    if data.startswith(b"#ROSBAG"):
        return _bag_boundaries(data)
    return _sqlite_boundaries(data)


def _cut_points(stem: str, data: bytes) -> list[int]:
    edges = _boundaries(data)
    rng = np.random.default_rng(sum(stem.encode()))  # seeded by the stem
    sample = rng.choice(len(data), size=min(24, len(data)), replace=False).tolist()
    points = sorted({p for p in edges + sample + [0, 1, len(data) - 1] if 0 <= p < len(data)})
    assert len(points) > 10  # precondition: many cut points
    return points


def _damaged(logs, stem: str, tmp: Path, data: bytes) -> Path:
    """A copy of the stem's log (and its sidecar) in ``tmp`` whose damaged file holds ``data``; a copy
    made before in ``tmp`` is reused, only the damaged file is written again."""
    path, target, _ = logs[stem]
    out = tmp / path.name
    if path.is_file():
        out.write_bytes(data)
    else:
        if not out.exists():
            shutil.copytree(path, out)
        (out / target.name).write_bytes(data)
    side = path.with_suffix(".toml") if path.is_file() else path.with_name(path.name + ".toml")
    mine = out.with_suffix(".toml") if path.is_file() else out.with_name(out.name + ".toml")
    if side.is_file() and not mine.exists():
        shutil.copy(side, mine)
    return out


def _library_holds(path: Path) -> str:
    """estimate_log and inspect_log: a result with finite estimates, or a StiffcliError."""
    try:
        inspect_log(path)
    except StiffcliError:
        pass
    try:
        result = estimate_log(path)
    except StiffcliError as err:
        return type(err).__name__
    for trace in result.axes[0].traces:
        assert np.isfinite(trace.estimate).all(), f"{path}: non-finite {trace.name} estimates"
    return "ok"


def _cli_holds(path: Path, out: Path) -> None:
    """estimate and inspect: exit 0, or exit 1 with one Error line, no traceback and no outputs."""
    result = invoke("estimate", path, "-o", out, "--no-plots")
    if result.exit_code != 0:
        one_line_error(result)
        assert not out.exists() or not any(out.iterdir()), f"outputs written for a failed run: {list(out.iterdir())}"
    else:
        assert (out / "estimates.csv").is_file()
    result = invoke("inspect", path)
    if result.exit_code != 0:
        one_line_error(result)


@pytest.mark.parametrize("stem", list(FORMATS))
def test_truncated_logs_fail_cleanly(logs, stem, tmp_path):
    _, _, data = logs[stem]
    points = _cut_points(stem, data)
    outcomes = {}
    for k, cut in enumerate(points):
        path = _damaged(logs, stem, tmp_path, data[:cut])
        outcomes[cut] = _library_holds(path)
        if k % 6 == 0:  # the command line on every sixth cut
            _cli_holds(path, tmp_path / f"out{k}")
    assert "ok" not in {outcomes[p] for p in points if p < len(data) // 2}, outcomes  # half a log is not a log


@pytest.mark.parametrize("stem", list(FORMATS))
@FLIPS
@given(where=st.floats(0.0, 1.0, exclude_max=True), bit=st.integers(0, 7), cli=st.booleans())
def test_bit_flipped_logs_fail_cleanly_or_read(logs, stem, tmp_path_factory, where, bit, cli):
    _, _, data = logs[stem]
    at = int(where * len(data))
    bad = bytearray(data)
    bad[at] ^= 1 << bit
    case = tmp_path_factory.mktemp("flip")
    path = _damaged(logs, stem, case, bytes(bad))
    _library_holds(path)
    if cli:
        _cli_holds(path, case / "out")


@pytest.mark.parametrize("stem", list(FORMATS))
def test_flipped_bytes_at_every_record_start(logs, stem, tmp_path):
    """A flipped opcode, header length or page header: the places a parser trusts most."""
    _, _, data = logs[stem]
    points = [p for p in _boundaries(data) if p + 1 < len(data)]
    for at in points:
        bad = bytearray(data)
        bad[at] ^= 0xFF
        bad[at + 1] ^= 0x5A
        _library_holds(_damaged(logs, stem, tmp_path, bytes(bad)))


BROKEN_METADATA = {
    "not yaml": "rosbag2_bagfile_information: [unclosed\n",
    "empty": "",
    "not a mapping": "- a\n- b\n",
    "no topics": "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n",
    "missing file": None,  # relative_file_paths names a file that is not there
    "wrong storage": None,  # storage_identifier: mcap for a sqlite3 file
    "bad counts": None,  # message_count: many
}


@pytest.mark.parametrize("case", list(BROKEN_METADATA))
def test_ros2_bag_with_broken_metadata(logs, tmp_path, case):
    path, target, data = logs["db3"]
    bag = _damaged(logs, "db3", tmp_path, data)
    meta = bag / "metadata.yaml"
    text = BROKEN_METADATA[case]
    if text is None:
        original = meta.read_text()
        if case == "missing file":
            text = original.replace(target.name, "gone.db3")
        elif case == "wrong storage":
            text = original.replace("storage_identifier: sqlite3", "storage_identifier: mcap")
        else:
            text = original.replace("message_count:", "message_count: many #")
        assert text != original  # precondition: the edit applies
    meta.write_text(text)
    _library_holds(bag)
    _cli_holds(bag, tmp_path / "out")


def test_ros2_bag_with_a_database_that_is_not_one(logs, tmp_path):
    path, _, data = logs["db3"]
    bag = _damaged(logs, "db3", tmp_path, b"SQLite format 3\x00" + bytes(200))
    with pytest.raises(StiffcliError, match="ROS 2|db3|damaged"):
        estimate_log(bag)
    _cli_holds(bag, tmp_path / "out")


def _stiffcli() -> Path:
    exe = Path(sys.executable).parent / "stiffcli"
    if not exe.is_file():
        pytest.skip("the stiffcli command is not installed beside this Python")
    return exe


@pytest.mark.parametrize(
    ("stem", "how", "command"),
    [
        ("mcap", "cut", "estimate"),
        ("bag", "flip-header", "inspect"),
        ("db3", "cut", "estimate"),
        ("r2mcap", "cut", "inspect"),
    ],
)
def test_installed_command_on_damaged_logs(logs, tmp_path, stem, how, command):
    """The real installed command, in its own process: exit 1, one Error line, nothing written."""
    _, _, data = logs[stem]
    if how == "cut":
        bad = data[: len(data) // 2]
    else:
        buf = bytearray(data)
        for i in range(16, 40):
            buf[i] ^= 0xFF
        bad = bytes(buf)
    path = _damaged(logs, stem, tmp_path, bad)
    out = tmp_path / "out"
    args = ["estimate", str(path), "-o", str(out), "--no-plots"] if command == "estimate" else ["inspect", str(path)]
    proc = subprocess.run([str(_stiffcli()), *args], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), proc.stderr
    assert str(path) in lines[0]  # it names the log
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not out.exists() or not any(out.iterdir())
    assert not (tmp_path / "stiffcli-out").exists()

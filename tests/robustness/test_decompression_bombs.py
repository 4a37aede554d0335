"""Decompression bombs do not exhaust memory.

A few kilobytes of zstd or lz4 inflate to 300 MiB. Whether the chunk's header declares that size
honestly or says 1000 bytes, ``stiffcli inspect`` (which reads every topic) finishes with exit 0 or
one ``Error: ...`` line, and its peak resident size, measured in a fresh process, stays within a
bound above that of the same command on a small log: ``LYING`` for a header that understates its
chunk (nothing beyond the declared size is inflated), ``STREAMED`` for an MCAP chunk walked as it
inflates (also for eight such chunks in one file: one at a time), and the declared size plus
``LYING`` for a ROS 1 bag chunk, which is inflated whole (at most ``MAX_CHUNK_BYTES``). A ROS 2
bag compressed per message has no declared sizes: each message is inflated to at most
``MAX_MESSAGE_BYTES`` (64 MiB), so a 300 MiB message is refused within ``LYING``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.robustness.bombs import MB, mcap_bomb, rosbag1_bomb, rosbag2_message_bomb
from tests.robustness.fuzzkit import REPO, SAMPLES

LYING = 100 * MB
STREAMED = 150 * MB
INFLATED = 300 * MB

_PEAK = textwrap.dedent(
    """
    import resource, sys
    from stiffcli.cli import main
    try:
        main(sys.argv[1:])
    except SystemExit as exit:
        code = exit.code
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, file=sys.stderr)
    sys.exit(code)
    """
)


def _inspect_peak(log: Path) -> tuple[int, int, list[str]]:
    """(exit status, peak resident bytes, the other lines on stderr) of ``stiffcli inspect LOG``."""
    proc = subprocess.run(
        [sys.executable, "-c", _PEAK, "inspect", str(log)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    *lines, peak = proc.stderr.strip().split("\n")
    return proc.returncode, int(peak), lines


@pytest.fixture(scope="module")
def baseline() -> int:
    code, peak, _ = _inspect_peak(SAMPLES / "sponge_contact_ks500.mcap")
    assert code == 0
    return peak


def _check(log: Path, baseline: int, bound: int) -> list[str]:
    code, peak, lines = _inspect_peak(log)
    assert "Traceback" not in "\n".join(lines)
    assert code in (0, 1), lines
    if code == 1:
        assert len(lines) == 1 and lines[0].startswith("Error: "), lines
    assert peak - baseline < bound, f"{(peak - baseline) / MB:.0f} MiB above a small log's peak"
    return lines


@pytest.mark.parametrize("codec", ["zstd", "lz4"])
def test_an_mcap_chunk_that_understates_its_size(tmp_path, baseline, codec):
    lines = _check(mcap_bomb(tmp_path / "bomb.mcap", codec, INFLATED, 1000), baseline, LYING)
    assert "decompresses to more than the 1000 bytes its header says" in lines[0]


@pytest.mark.parametrize("codec", ["zstd", "lz4"])
def test_an_honest_300_mib_mcap_chunk_is_walked_as_it_inflates(tmp_path, baseline, codec):
    _check(mcap_bomb(tmp_path / "bomb.mcap", codec, INFLATED, INFLATED), baseline, STREAMED)


def test_eight_such_chunks_are_read_one_at_a_time(tmp_path, baseline):
    _check(mcap_bomb(tmp_path / "bomb.mcap", "zstd", INFLATED, INFLATED, chunks=8), baseline, STREAMED)


@pytest.mark.parametrize(("codec", "inflated"), [("lz4", INFLATED), ("bz2", 64 * MB)])  # bz2 compresses slowly
def test_a_ros1_chunk_that_understates_its_size(tmp_path, baseline, codec, inflated):
    lines = _check(rosbag1_bomb(tmp_path / "bomb.bag", codec, inflated, 1000), baseline, LYING)
    assert "decompresses to more than the 1000 bytes its header says" in lines[0]


def test_an_honest_ros1_chunk_is_inflated_once(tmp_path, baseline):
    _check(rosbag1_bomb(tmp_path / "bomb.bag", "lz4", INFLATED, INFLATED), baseline, INFLATED + LYING)


def test_a_ros2_message_that_inflates_beyond_its_bound(tmp_path, baseline):
    lines = _check(rosbag2_message_bomb(tmp_path / "bomb", INFLATED), baseline, LYING)
    assert "inflates to more than the 67108864 bytes (64 MiB)" in lines[0]

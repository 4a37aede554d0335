"""The raw MCAP scanner's errors: one container error, ``truncated`` when the file ends inside a record."""

from __future__ import annotations

import pytest

from stiffcli.io.mcap.raw import scan_mcap
from stiffcli.io.messages.errors import CorruptContainerError
from tests.message_logs import ROS2, T0_NS, TS_NS, float64, write_mcap


@pytest.fixture
def mcap_bytes(tmp_path):
    topics = {"/u": ("std_msgs/msg/Float64", [(T0_NS + k * TS_NS, float64(ROS2, k)) for k in range(50)])}
    return write_mcap(tmp_path / "run.mcap", topics, compress=False).read_bytes()


def test_whole_file_scans(mcap_bytes):
    scan = scan_mcap(mcap_bytes, {"/u"})
    (cid,) = scan.payloads
    assert len(scan.payloads[cid]) == 50 and scan.log_ns[cid].tolist() == [T0_NS + k * TS_NS for k in range(50)]


def test_a_cut_file_is_truncated(mcap_bytes):
    with pytest.raises(CorruptContainerError) as info:
        scan_mcap(mcap_bytes[: len(mcap_bytes) // 2], {"/u"})
    assert info.value.truncated is True


def test_a_wrong_magic_is_corrupt_not_truncated(mcap_bytes):
    with pytest.raises(CorruptContainerError, match="MCAP magic") as info:
        scan_mcap(b"\x00" + mcap_bytes[1:], {"/u"})
    assert info.value.truncated is False

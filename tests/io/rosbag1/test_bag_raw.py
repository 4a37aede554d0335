"""The raw ROS 1 bag scanner's errors: one container error, ``truncated`` when the file ends inside a record."""

from __future__ import annotations

import pytest

from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.rosbag1.raw import read_index, scan_bag
from tests.message_logs import ROS1, T0_NS, TS_NS, float64, write_rosbag1


@pytest.fixture
def bag_bytes(tmp_path):
    topics = {"/u": ("std_msgs/msg/Float64", [(T0_NS + k * TS_NS, float64(ROS1, k)) for k in range(50)])}
    return write_rosbag1(tmp_path / "run.bag", topics).read_bytes()


def test_the_index_carries_the_message_definitions(bag_bytes):
    index = read_index(bag_bytes)
    ((conn, (topic, msgtype)),) = index.connections.items()
    assert (topic, msgtype) == ("/u", "std_msgs/Float64") and index.counts[conn] == 50
    assert "float64 data" in index.definitions[conn]


def test_a_cut_index_is_truncated(bag_bytes):
    with pytest.raises(CorruptContainerError) as info:
        read_index(bag_bytes[:-3])
    assert info.value.truncated is True


def test_a_wrong_magic_is_corrupt_not_truncated(bag_bytes):
    with pytest.raises(CorruptContainerError, match="ROSBAG V2.0") as info:
        scan_bag(b"#ROSBAG V1.2\n" + bag_bytes[13:], {"/u"})
    assert info.value.truncated is False

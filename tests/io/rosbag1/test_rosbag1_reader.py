"""The ROS 1 bag reader against rosbags' reader: compressions, chunk sizes, two publishers on a topic."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io import open_message_log
from tests.message_logs import ROS1
from tests.raw_references import N_RAW, agrees_with, anyreader_reference, raw_messages


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
@pytest.mark.parametrize("chunk_threshold", [1 << 20, 3000])
def test_raw_ros1_bag_reading_equals_rosbags(tmp_path, compression, chunk_threshold):
    from rosbags.rosbag1 import Writer

    rows = raw_messages(ROS1, np.random.default_rng(12))
    path = tmp_path / "raw.bag"
    bag = Writer(path)
    if compression != "none":
        bag.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    bag.chunk_threshold = chunk_threshold
    with bag as writer:
        conns = {}
        for k, (log_ns, topic, msgtype, msg) in enumerate(rows):
            key = (topic, k % 2 if topic == "/cmd" else 0)  # two publishers on /cmd
            if key not in conns:
                conns[key] = writer.add_connection(topic, msgtype, typestore=ROS1, callerid=f"/node{key[1]}")
            writer.write(conns[key], log_ns, bytes(ROS1.serialize_ros1(msg, msgtype)))
    types = {topic: msgtype for _, topic, msgtype, _ in rows}
    mlog = open_message_log(path)
    assert mlog.topics["/cmd"].count == N_RAW
    agrees_with(mlog, anyreader_reference(path, True), lambda data, t: ROS1.deserialize_ros1(data, types[t]))

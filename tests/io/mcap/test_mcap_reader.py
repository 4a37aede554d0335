"""The MCAP reader against the mcap library's reader, over the writer's options (chunk sizes,
compressions, no chunks, no summary, CRCs), for ROS 2 and ROS 1 channels."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io import open_message_log
from tests.message_logs import ROS1, ROS2
from tests.raw_references import agrees_with, mcap_reference, raw_messages

MCAP_OPTIONS = {
    "zstd": {},
    "lz4-small-chunks": {"compression": "LZ4", "chunk_size": 2048},
    "uncompressed-small-chunks": {"compression": "NONE", "chunk_size": 1500},
    "no-chunks": {"use_chunking": False},
    "no-summary": {"use_statistics": False, "use_summary_offsets": False, "chunk_size": 4096},
    "data-crcs": {"enable_data_crcs": True, "chunk_size": 8192},
    "no-crcs": {"enable_crcs": False, "compression": "NONE"},
}


@pytest.mark.parametrize("options", list(MCAP_OPTIONS))
@pytest.mark.parametrize("ros1", [False, True])
def test_raw_mcap_reading_equals_the_mcap_library(tmp_path, options, ros1):
    from mcap.writer import CompressionType, Writer

    store = ROS1 if ros1 else ROS2
    kw = dict(MCAP_OPTIONS[options])
    if "compression" in kw:
        kw["compression"] = getattr(CompressionType, kw["compression"])
    path = tmp_path / "raw.mcap"
    rows = raw_messages(store, np.random.default_rng(11))
    with open(path, "wb") as fh:
        writer = Writer(fh, **kw)
        writer.start(profile="ros1" if ros1 else "ros2", library="stiffcli-tests")
        channels = {}
        for _, topic, msgtype, _ in rows:
            if topic not in channels:
                text, _ = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)
                name = msgtype.replace("/msg/", "/") if ros1 else msgtype
                schema = writer.register_schema(name, "ros1msg" if ros1 else "ros2msg", text.encode())
                channels[topic] = writer.register_channel(topic, "ros1" if ros1 else "cdr", schema)
        for seq, (log_ns, topic, msgtype, msg) in enumerate(rows):
            data = store.serialize_ros1(msg, msgtype) if ros1 else store.serialize_cdr(msg, msgtype)
            writer.add_message(channels[topic], log_time=log_ns, data=bytes(data), publish_time=log_ns, sequence=seq)
        writer.finish()
    types = {topic: msgtype for _, topic, msgtype, _ in rows}

    def deserialize(data, topic):
        return store.deserialize_ros1(data, types[topic]) if ros1 else store.deserialize_cdr(data, types[topic])

    agrees_with(open_message_log(path), mcap_reference(path), deserialize)


@pytest.mark.parametrize("statistics", [True, False])
def test_a_metadata_record_nested_too_deeply_is_a_log_format_error(tmp_path, statistics):
    from stiffcli.errors import LogFormatError
    from stiffcli.io.mcap import METADATA_KEY, METADATA_NAME
    from tests.message_logs import float64, write_mcap

    deep = "[model]\nts = " + "[" * 5000 + "]" * 5000 + "\n"
    topics = {"/force": ("std_msgs/msg/Float64", [(k * 1_200_000, float64(ROS2, 1.0)) for k in range(5)])}
    path = write_mcap(
        tmp_path / "deep.mcap", topics, metadata={METADATA_NAME: {METADATA_KEY: deep}}, statistics=statistics
    )
    with pytest.raises(LogFormatError, match="nests too deeply") as info:
        open_message_log(path)
    assert "corrupt" not in str(info.value)

"""Writing a ROS 1 bag with rosbags' writer, lz4-compressed as ``rosbag record --lz4`` writes it."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["write_rosbag1"]

Messages = Callable[[Any], Iterator[tuple[str, str, int, Any]]]  # type store -> (topic, type, log ns, message)


def write_rosbag1(path: Path, topics: Iterable[tuple[str, str]], messages: Messages) -> None:
    """Write ``topics`` (topic, message type) and ``messages`` (made with ROS 1 Noetic's type store)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    bag = Writer(path)
    bag.set_compression(Writer.CompressionFormat.LZ4)  # as `rosbag record --lz4`
    with bag as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=ts) for topic, msgtype in topics}
        for topic, msgtype, log_ns, msg in messages(ts):
            writer.write(conns[topic], log_ns, bytes(ts.serialize_ros1(msg, msgtype)))

"""Writing a ROS 2 bag folder (version 9) with rosbags' writer, in sqlite3 or mcap storage."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["write_rosbag2"]

Messages = Callable[[Any], Iterator[tuple[str, str, int, Any]]]  # type store -> (topic, type, log ns, message)


def write_rosbag2(path: Path, topics: Iterable[tuple[str, str]], messages: Messages, storage: str = "sqlite3") -> None:
    """Write ``topics`` (topic, message type) and ``messages`` (made with ROS 2 Humble's type store)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=ts) for topic, msgtype in topics}
        for topic, msgtype, log_ns, msg in messages(ts):
            writer.write(conns[topic], log_ns, bytes(ts.serialize_cdr(msg, msgtype)))

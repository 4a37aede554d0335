"""Writing an MCAP file with the ``mcap`` library's writer: ros2msg schemas, CDR messages, and the
model parameters in a metadata record."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from stiffcli.io.mcap.reader import METADATA_KEY, METADATA_NAME

__all__ = ["write_mcap"]

Messages = Callable[[Any], Iterator[tuple[str, str, int, Any]]]  # type store -> (topic, type, log ns, message)


def write_mcap(path: Path, topics: Iterable[tuple[str, str]], messages: Messages, metadata_toml: str = "") -> None:
    """Write ``topics`` (topic, message type) and ``messages`` (made with ROS 2 Humble's type store)."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="stiffcli")
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for topic, msgtype in topics:
            if msgtype not in schemas:
                text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
            channels[topic] = writer.register_channel(topic, "cdr", schemas[msgtype])
        for seq, (topic, msgtype, log_ns, msg) in enumerate(messages(ts)):
            writer.add_message(
                channels[topic],
                log_time=log_ns,
                data=bytes(ts.serialize_cdr(msg, msgtype)),
                publish_time=log_ns,
                sequence=seq,
            )
        if metadata_toml:
            writer.add_metadata(METADATA_NAME, {METADATA_KEY: metadata_toml})
        writer.finish()

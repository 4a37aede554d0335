"""ROS 1 bags and ROS 2 bags (sqlite3 or mcap storage) through ``rosbags``' AnyReader."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.messages import MessageLog
from stiffcli.io.topics import TopicData, TopicInfo, normalize_msgtype

__all__ = ["read_rosbag"]


def _open(path: Path, ros1: bool) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    return AnyReader([path], default_typestore=store)


def read_rosbag(path: Path, *, ros1: bool) -> MessageLog:
    """Open a ROS 1 ``.bag`` file or a ROS 2 bag folder.

    Raises:
        LogFormatError: an unreadable or damaged bag.
    """
    kind = "rosbag1" if ros1 else "rosbag2"
    try:
        with _open(path, ros1) as reader:
            topics: dict[str, TopicInfo] = {}
            for conn in reader.connections:
                enc = "ros1" if ros1 else getattr(conn.ext, "serialization_format", "cdr")
                old = topics.get(conn.topic)
                count = conn.msgcount + (old.count if old else 0)
                topics[conn.topic] = TopicInfo(conn.topic, normalize_msgtype(conn.msgtype), enc, count)
    except Exception as err:  # rosbags raises its own errors and sqlite3/struct errors on damage
        raise LogFormatError(f"cannot read {path} as a {'ROS 1' if ros1 else 'ROS 2'} bag: {err}") from err

    def load(names: set[str]) -> dict[str, TopicData]:
        payloads: dict[str, list[bytes]] = defaultdict(list)
        times: dict[str, list[int]] = defaultdict(list)
        try:
            with _open(path, ros1) as reader:
                conns = [c for c in reader.connections if c.topic in names]
                msgtypes = {c.topic: c.msgtype for c in conns}
                for conn, stamp, raw in reader.messages(connections=conns):
                    payloads[conn.topic].append(bytes(raw))
                    times[conn.topic].append(stamp)
                typestore = reader.typestore
        except Exception as err:
            raise LogFormatError(f"cannot read the messages of {path}: {err}") from err
        out = {}
        for name in names:
            msgtype = msgtypes.get(name, "")
            if ros1:

                def decode(data: bytes, t: str = msgtype) -> Any:
                    return typestore.deserialize_ros1(data, t)
            else:

                def decode(data: bytes, t: str = msgtype) -> Any:
                    return typestore.deserialize_cdr(data, t)

            out[name] = TopicData(
                info=topics[name],
                log_ns=np.asarray(times.get(name, []), dtype=np.int64),
                payloads=payloads.get(name, []),
                decode=decode,
            )
        return out

    return MessageLog(path=path, kind=kind, topics=topics, meta={}, loader=load)

"""ROS 1 bags: the index section and the chunks read directly by ``raw`` (no Python loop per
message), decoded by the fixed-layout decoder or the generic one (rosbags' type store fed the
bag's message definitions)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from stiffcli.errors import LogFormatError
from stiffcli.io.messages.assemble import MessageLog
from stiffcli.io.messages.decode import Decoders, one_line
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.merge import merge_parts
from stiffcli.io.messages.payloads import mapped
from stiffcli.io.messages.topics import TopicData, TopicInfo, normalize_msgtype
from stiffcli.io.rosbag1.raw import read_index, scan_bag

__all__ = ["read_rosbag1"]


def _damage(path: Path, err: CorruptContainerError) -> LogFormatError:
    cut = "truncated" if err.truncated else "corrupt"
    return LogFormatError(
        f"cannot read {path} as a ROS 1 bag, it is {cut}: {err}; re-record it, or try 'rosbag reindex' on a copy"
    )


def read_rosbag1(path: Path) -> MessageLog:
    """Open a ROS 1 ``.bag`` file: its topics, types and message counts from the index section.

    Raises:
        LogFormatError: an unreadable or damaged bag.
    """
    try:
        with mapped(path) as buf:
            index = read_index(buf)
    except CorruptContainerError as err:
        raise _damage(path, err) from err
    except OSError as err:
        raise LogFormatError(f"cannot read {path}: {err.strerror or err}") from err
    topics: dict[str, TopicInfo] = {}
    definitions = []
    for conn, (topic, msgtype) in index.connections.items():
        old = topics.get(topic)
        count = index.counts.get(conn, 0) + (old.count if old else 0)
        topics[topic] = TopicInfo(topic, normalize_msgtype(msgtype), "ros1", count)
        if index.definitions.get(conn):
            definitions.append((normalize_msgtype(msgtype), "msg", index.definitions[conn]))
    decoders = Decoders(path, definitions, ros1=True)

    def load(names: set[str]) -> dict[str, TopicData]:
        raw = _load(path, names)
        out = {}
        for name in names:
            log_ns, payloads = merge_parts(raw.get(name, []))
            decode = decoders.decoder(topics[name].msgtype)
            out[name] = TopicData(info=topics[name], log_ns=log_ns, payloads=payloads, decode=decode)
        return out

    return MessageLog(path=path, kind="rosbag1", topics=topics, meta={}, loader=load)


def _load(path: Path, names: set[str]) -> dict[str, list]:
    """Topic -> its connections' (times, file order, payloads), in connection id order."""
    try:
        with mapped(path) as buf:
            scan = scan_bag(buf, names)
    except CorruptContainerError as err:
        raise _damage(path, err) from err
    except Exception as err:  # numpy and struct errors on damage the raw reader did not foresee
        raise LogFormatError(
            f"cannot read the messages of {path} ({type(err).__name__}: {one_line(err)}); "
            "the bag is damaged: re-record it"
        ) from err
    parts: dict[str, list] = defaultdict(list)
    for conn in sorted(scan.payloads):
        parts[scan.topics[conn]].append((scan.time_ns[conn], scan.order[conn], scan.payloads[conn]))
    return parts

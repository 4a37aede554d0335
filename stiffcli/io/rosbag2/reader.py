"""ROS 2 bags: a bag folder (metadata.yaml and its storage files) or a bare ``.db3``.

The one way in: a folder's metadata.yaml is read once (a bare ``.db3``'s topics table instead); its
storage files, when of a kind in ``STORAGES`` (sqlite3, mcap) and not compressed as whole files, are
read directly, without a Python loop per message (a bag compressed per message has each message
inflated within ``MAX_MESSAGE_BYTES``). Every other bag (compressed as whole files, another storage, metadata this
reader does not take as it is) goes through rosbags' own Reader and its message loop, which also
names what is wrong with a damaged bag.
"""

from __future__ import annotations

import functools
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.detect import refuse_lfs_pointer
from stiffcli.io.messages.assemble import MessageLog
from stiffcli.io.messages.compression import inflate_message
from stiffcli.io.messages.decode import Decoders, Definition, one_line
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.payloads import Payloads
from stiffcli.io.messages.topics import TopicData, TopicInfo, normalize_msgtype
from stiffcli.io.rosbag2.storages import STORAGES, Loaded, sqlite_topic_infos

__all__ = ["read_rosbag2"]


@dataclass(frozen=True)
class _Bag:
    """What the bag says about itself: its topics and its storage files as (kind, path)."""

    topics: dict[str, TopicInfo]
    storages: list[tuple[str, Path]]
    message_codec: str | None = None  # "zstd" when every message is compressed on its own


@functools.lru_cache(maxsize=8)
def _yaml(text: str) -> Any:
    """metadata.yaml parsed (once per content: inspect and estimate open a bag more than once)."""
    from ruamel.yaml import YAML

    return YAML(typ="safe").load(text)


def _plain_bag(path: Path) -> _Bag | None:
    """The bag when its storages can be read directly; None: let rosbags open it (and say what is wrong)."""
    try:
        if path.is_file():  # a bare .db3
            return _Bag(sqlite_topic_infos(path), [("sqlite3", path)])
        info = _yaml((path / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        if int(info["version"]) > 9:
            return None
        mode = str(info.get("compression_mode") or "none").lower()
        codec = str(info.get("compression_format") or "") or None
        if mode not in ("none", "message") or (mode == "message") != (codec == "zstd"):
            return None  # a whole-file compression (or another codec): rosbags opens it
        kind = str(info["storage_identifier"])
        if kind not in STORAGES:
            return None
        storages = [(kind, path / Path(str(p)).name) for p in info["relative_file_paths"]]
        if not storages or not all(f.is_file() for _, f in storages):
            return None
        topics: dict[str, TopicInfo] = {}
        for entry in info["topics_with_message_count"]:
            meta = entry["topic_metadata"]
            name, fmt = str(meta["name"]), str(meta["serialization_format"])
            if fmt != "cdr":
                return None
            old = topics.get(name)
            count = int(entry["message_count"]) + (old.count if old else 0)
            topics[name] = TopicInfo(name, normalize_msgtype(str(meta["type"])), fmt, count)
    except Exception:  # anything unexpected in the metadata: rosbags opens it and names the problem
        return None
    return _Bag(topics, storages, codec if mode == "message" else None)


def read_rosbag2(path: Path) -> MessageLog:
    """Open a ROS 2 bag folder (or a bare ``.db3``): its topics, types and message counts.

    Raises:
        LogFormatError: an unreadable or damaged bag.
    """
    for file in [path] if path.is_file() else sorted(path.iterdir()):
        refuse_lfs_pointer(file)  # metadata.yaml or a storage file left by a clone without 'git lfs pull'
    bag = _plain_bag(path)
    if bag is None:
        return _through_rosbags(path)

    def load(names: set[str]) -> dict[str, TopicData]:
        raw, definitions = _read_storages(path, bag.storages, names)
        if bag.message_codec is not None:
            raw = _inflated(path, raw, bag.message_codec)
        elif path.is_file():
            _refuse_compressed(path, raw)
        return _topic_data(bag.topics, names, raw, Decoders(path, definitions, ros1=False))

    return MessageLog(path=path, kind="rosbag2", topics=bag.topics, meta={}, loader=load)


def _read_storages(path: Path, storages: list[tuple[str, Path]], names: set[str]) -> tuple[Loaded, list[Definition]]:
    """Storage files in the bag's order, each in time order (as rosbags reads a split bag)."""
    times: dict[str, list[np.ndarray]] = defaultdict(list)
    pieces: dict[str, list[Payloads]] = defaultdict(list)
    definitions: list[Definition] = []
    try:
        for kind, file in storages:
            got, defs = STORAGES[kind](file, names)
            definitions.extend(defs)
            for topic, (time, payloads) in got.items():
                times[topic].append(time)
                pieces[topic].append(payloads)
    except LogFormatError:
        raise
    except CorruptContainerError as err:
        raise LogFormatError(f"the mcap storage of {path} is damaged: {err}; check it with 'mcap doctor'") from err
    except Exception as err:  # sqlite3.DatabaseError, OSError on damage
        raise _unreadable_messages(path, err) from err
    return {t: (np.concatenate(times[t]), Payloads.concat(pieces[t])) for t in times}, definitions


def _inflated(path: Path, raw: Loaded, codec: str) -> Loaded:
    """Every message of a bag compressed per message, inflated (each within ``MAX_MESSAGE_BYTES``)."""
    try:
        return {
            t: (time, Payloads.from_list([inflate_message(codec, m) for m in payloads]))
            for t, (time, payloads) in raw.items()
        }
    except CorruptContainerError as err:
        raise LogFormatError(f"cannot read the messages of {path}: {err}; the bag is damaged: re-record it") from err


_COMPRESSED = {b"\x28\xb5\x2f\xfd": "zstd", b"\x04\x22\x4d\x18": "lz4"}  # frame magics


def _refuse_compressed(path: Path, raw: Loaded) -> None:
    """Raise when a bare .db3's messages are compressed (rosbag2's compression_mode: message): only
    the bag's metadata.yaml says so, and with what."""
    for topic, (_, payloads) in raw.items():
        codec = _COMPRESSED.get(bytes(payloads[0][:4])) if len(payloads) else None
        if codec:
            raise LogFormatError(
                f"{path} holds compressed messages ({codec}, on {topic}); the bag's metadata.yaml is needed "
                "to know its compression: open the bag folder that holds both"
            )


def _unreadable_messages(path: Path, err: Exception) -> LogFormatError:
    return LogFormatError(
        f"cannot read the messages of {path} ({type(err).__name__}: {one_line(err)}); the bag is damaged: re-record it"
    )


def _topic_data(topics: dict[str, TopicInfo], names: set[str], raw: Any, decoders: Decoders) -> dict[str, TopicData]:
    out = {}
    for name in names:
        log_ns, payloads = raw.get(name, (np.zeros(0, dtype=np.int64), []))
        decode = decoders.decoder(topics[name].msgtype)
        out[name] = TopicData(info=topics[name], log_ns=log_ns, payloads=payloads, decode=decode)
    return out


def _definition(conn: Any) -> list[Definition]:
    """The message definition rosbags found for a connection, if any."""
    fmt = getattr(getattr(conn.msgdef, "format", None), "name", "NONE")
    if fmt not in ("MSG", "IDL"):
        return []
    return [(conn.msgtype, fmt.lower(), conn.msgdef.data)]


def _through_rosbags(path: Path) -> MessageLog:
    """A bag this reader does not read directly: rosbags' Reader opens it and loops over its messages."""
    from rosbags.rosbag2 import Reader

    topics: dict[str, TopicInfo] = {}
    definitions: list[Definition] = []
    try:
        with Reader(path) as reader:
            for conn in reader.connections:
                old = topics.get(conn.topic)
                count = conn.msgcount + (old.count if old else 0)
                fmt = getattr(conn.ext, "serialization_format", "cdr")
                topics[conn.topic] = TopicInfo(conn.topic, normalize_msgtype(conn.msgtype), fmt, count)
                definitions += _definition(conn)
    except Exception as err:  # rosbags raises its own errors and sqlite3/struct/yaml errors on damage
        raise LogFormatError(
            f"cannot read {path} as a ROS 2 bag: {one_line(err)}; check that the recording finished, or re-record it"
        ) from err

    def load(names: set[str]) -> dict[str, TopicData]:
        try:
            raw = _rosbags_messages(Reader, path, names)
        except Exception as err:  # rosbags' errors on damage
            raise _unreadable_messages(path, err) from err
        return _topic_data(topics, names, raw, Decoders(path, definitions, ros1=False))

    return MessageLog(path=path, kind="rosbag2", topics=topics, meta={}, loader=load)


def _rosbags_messages(reader_class: Any, path: Path, names: set[str]) -> dict[str, tuple[np.ndarray, list[bytes]]]:
    """rosbags' message loop over the connections on ``names``."""
    payloads: dict[str, list[bytes]] = defaultdict(list)
    times: dict[str, list[int]] = defaultdict(list)
    with reader_class(path) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, stamp, raw in reader.messages(connections=conns):
            payloads[conn.topic].append(bytes(raw))
            times[conn.topic].append(stamp)
    return {t: (np.asarray(times[t], dtype=np.int64), payloads[t]) for t in payloads}

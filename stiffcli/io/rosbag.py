"""ROS 1 bags and ROS 2 bags (sqlite3 or mcap storage).

``rosbags``' AnyReader opens the bag (topics, types, counts, the type store). The messages are read
directly, without a Python loop per message: a ROS 1 bag's chunks by ``bagraw``, a ROS 2 bag's sqlite3
database with one query per topic, and its mcap storage by ``mcapraw``. Bags these cannot read as they
are (compressed ROS 2 bags, storages of other kinds) go through AnyReader's message loop.
"""

from __future__ import annotations

import functools
import sqlite3
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.bagraw import CorruptBagError, read_index, scan_bag
from stiffcli.io.mcapraw import CorruptMcapError, scan_mcap
from stiffcli.io.messages import MessageLog
from stiffcli.io.payloads import Payloads, mapped
from stiffcli.io.topics import TopicData, TopicInfo, normalize_msgtype

__all__ = ["read_rosbag"]


def _open(path: Path, ros1: bool) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    return AnyReader([path], default_typestore=store)


def _storages(reader: Any) -> list[tuple[str, Path]] | None:
    """The storage files of a ROS 2 bag that can be read directly, as (kind, path); None when the
    bag needs rosbags' own loop (compression, other storages, another rosbags layout)."""
    try:
        (bag,) = reader.readers
        storage = bag.storage
        if getattr(storage.metadata, "compression_mode", None):
            return None
        out = []
        for part in getattr(storage, "storages", [storage]):
            kind = {"Sqlite3Reader": "sqlite3", "McapReader": "mcap"}.get(type(part).__name__)
            if kind is None:
                return None
            out.append((kind, Path(part.path)))
        return out
    except (AttributeError, TypeError, ValueError):
        return None


def read_rosbag(path: Path, *, ros1: bool) -> MessageLog:
    """Open a ROS 1 ``.bag`` file or a ROS 2 bag folder (or a bare ``.db3``).

    Raises:
        LogFormatError: an unreadable or damaged bag.
    """
    if ros1:
        return _read_ros1(path)
    quick = _ros2_folder(path)
    if quick is not None:
        return quick
    kind, what = "rosbag2", "ROS 2"
    msgtypes: dict[str, str] = {}
    try:
        with _open(path, ros1) as reader:
            topics: dict[str, TopicInfo] = {}
            for conn in reader.connections:
                enc = "ros1" if ros1 else getattr(conn.ext, "serialization_format", "cdr")
                old = topics.get(conn.topic)
                count = conn.msgcount + (old.count if old else 0)
                topics[conn.topic] = TopicInfo(conn.topic, normalize_msgtype(conn.msgtype), enc, count)
                msgtypes.setdefault(conn.topic, conn.msgtype)
            typestore = reader.typestore
            storages = None if ros1 else _storages(reader)
    except Exception as err:  # rosbags raises its own errors and sqlite3/struct/yaml errors on damage
        raise LogFormatError(
            f"cannot read {path} as a {what} bag: {_one_line(err)}; check that the recording finished, or re-record it"
        ) from err

    def decoder(msgtype: str) -> Any:
        return lambda data: typestore.deserialize_cdr(data, msgtype)

    def load(names: set[str]) -> dict[str, TopicData]:
        decoders = {name: decoder(msgtypes.get(name, "")) for name in names}

        def read() -> Loaded:
            return _load_ros2(storages, names) if storages is not None else _load_generic(path, names)

        return _topic_data(path, topics, names, decoders, read)

    return MessageLog(path=path, kind=kind, topics=topics, meta={}, loader=load)


def _one_line(err: Exception, limit: int = 160) -> str:
    """A library's message on one line (YAML and sqlite errors span several), cut to ``limit``."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _ros1_damage(path: Path, err: CorruptBagError) -> LogFormatError:
    cut = "truncated" if err.truncated else "corrupt"
    return LogFormatError(
        f"cannot read {path} as a ROS 1 bag, it is {cut}: {err}; re-record it, or try 'rosbag reindex' on a copy"
    )


class _LazyStore:
    """rosbags' type store of a bag (its message definitions over ROS 1 Noetic's or ROS 2 Humble's),
    opened only when a topic without a fixed layout needs message-by-message decoding."""

    def __init__(self, path: Path, *, ros1: bool) -> None:
        self.path, self.ros1 = path, ros1
        self.store: Any = None
        self.failed: Exception | None = None
        self.msgtypes: dict[str, str] = {}

    def deserialize(self, data: bytes, topic: str) -> Any:
        if self.failed is not None:
            raise self.failed  # once is enough: a damaged bag stays damaged
        if self.store is None:
            try:
                with _open(self.path, self.ros1) as reader:
                    for conn in reader.connections:
                        self.msgtypes.setdefault(conn.topic, conn.msgtype)
                    self.store = reader.typestore
            except Exception as err:
                self.failed = LogFormatError(f"cannot read the message definitions of {self.path}: {_one_line(err)}")
                raise self.failed from err
        if self.ros1:
            return self.store.deserialize_ros1(data, self.msgtypes[topic])
        return self.store.deserialize_cdr(data, self.msgtypes[topic])

    def decoders(self, names: set[str]) -> dict[str, Any]:
        def decoder(topic: str) -> Any:
            return lambda data: self.deserialize(data, topic)

        return {name: decoder(name) for name in names}


@functools.lru_cache(maxsize=8)
def _yaml(text: str) -> Any:
    """metadata.yaml parsed (once per content: inspect and estimate open a bag more than once)."""
    from ruamel.yaml import YAML

    return YAML(typ="safe").load(text)


def _ros2_folder(path: Path) -> MessageLog | None:
    """A ROS 2 bag folder whose metadata.yaml reads plainly (uncompressed sqlite3 or mcap storage,
    files present): opened from that file alone. None: let rosbags open it (and say what is wrong)."""
    meta_file = path / "metadata.yaml"
    if not meta_file.is_file():
        return None
    try:
        info = _yaml(meta_file.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        if int(info["version"]) > 9 or info.get("compression_mode") or info.get("compression_format"):
            return None
        kind = str(info["storage_identifier"])
        if kind not in ("sqlite3", "mcap"):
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
    store = _LazyStore(path, ros1=False)

    def load(names: set[str]) -> dict[str, TopicData]:
        return _topic_data(path, topics, names, store.decoders(names), lambda: _load_ros2(storages, names))

    return MessageLog(path=path, kind="rosbag2", topics=topics, meta={}, loader=load)


def _topic_data(
    path: Path, topics: dict[str, TopicInfo], names: set[str], decoders: dict[str, Any], read: Any
) -> dict[str, TopicData]:
    try:
        raw = read()
    except LogFormatError:
        raise
    except CorruptBagError as err:
        raise _ros1_damage(path, err) from err
    except CorruptMcapError as err:
        raise LogFormatError(f"the mcap storage of {path} is damaged: {err}; check it with 'mcap doctor'") from err
    except Exception as err:  # sqlite3.DatabaseError, OSError, rosbags' errors on damage
        raise LogFormatError(
            f"cannot read the messages of {path} ({type(err).__name__}: {_one_line(err)}); "
            "the bag is damaged: re-record it"
        ) from err
    out = {}
    for name in names:
        log_ns, payloads = raw.get(name, (np.zeros(0, dtype=np.int64), []))
        out[name] = TopicData(info=topics[name], log_ns=log_ns, payloads=payloads, decode=decoders[name])
    return out


def _read_ros1(path: Path) -> MessageLog:
    """A ROS 1 bag: the index section read directly; messages by ``bagraw``."""
    try:
        with mapped(path) as buf:
            index = read_index(buf)
    except CorruptBagError as err:
        raise _ros1_damage(path, err) from err
    except OSError as err:
        raise LogFormatError(f"cannot read {path}: {err.strerror or err}") from err
    topics: dict[str, TopicInfo] = {}
    for conn, (topic, msgtype) in index.connections.items():
        old = topics.get(topic)
        count = index.counts.get(conn, 0) + (old.count if old else 0)
        topics[topic] = TopicInfo(topic, normalize_msgtype(msgtype), "ros1", count)
    store = _LazyStore(path, ros1=True)

    def load(names: set[str]) -> dict[str, TopicData]:
        return _topic_data(path, topics, names, store.decoders(names), lambda: _load_ros1(path, names))

    return MessageLog(path=path, kind="rosbag1", topics=topics, meta={}, loader=load)


Loaded = dict[str, tuple[np.ndarray, Payloads | list[bytes]]]


def _sorted(parts: list[tuple[np.ndarray, np.ndarray, Payloads]]) -> tuple[np.ndarray, Payloads]:
    """Connections of one topic merged by time, ties in file order (as rosbags merges its indexes)."""
    time = np.concatenate([p[0] for p in parts])
    order = np.concatenate([p[1] for p in parts])
    payloads = Payloads.concat([p[2] for p in parts])
    if time.size > 1 and ((np.diff(time) < 0).any() or (np.diff(order) < 0).any()):
        perm = np.lexsort((order, time))
        return time[perm], payloads.take(perm)
    return time, payloads


def _load_ros1(path: Path, names: set[str]) -> Loaded:
    with mapped(path) as buf:
        scan = scan_bag(buf, names)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, Payloads]]] = defaultdict(list)
    for conn in sorted(scan.payloads):
        parts[scan.topics[conn]].append((scan.time_ns[conn], scan.order[conn], scan.payloads[conn]))
    return {topic: _sorted(p) for topic, p in parts.items()}


def _load_ros2(storages: list[tuple[str, Path]], names: set[str]) -> Loaded:
    """Storage files in the bag's order, each in time order (as rosbags reads a split bag)."""
    times: dict[str, list[np.ndarray]] = defaultdict(list)
    pieces: dict[str, list[Payloads]] = defaultdict(list)
    for kind, file in storages:
        got = _sqlite_topics(file, names) if kind == "sqlite3" else _mcap_topics(file, names)
        for topic, (time, payloads) in got.items():
            times[topic].append(time)
            pieces[topic].append(payloads)
    return {t: (np.concatenate(times[t]), Payloads.concat(pieces[t])) for t in times}


_BATCH_IDS = 1 << 20  # message ids per query: one query's concatenated blobs stay far below SQLite's 1 GB limit
_CONCAT = (
    "SELECT group_concat(timestamp, ','), group_concat(id, ','), group_concat(length(data), ','), "
    "CAST(group_concat(data, '') AS BLOB), count(*), "
    "sum(typeof(timestamp) != 'integer' OR typeof(data) != 'blob') "
    "FROM messages WHERE topic_id IN ({marks}) AND id >= ? AND id < ?"
)


def _sqlite_topics(file: Path, names: set[str]) -> dict[str, tuple[np.ndarray, Payloads]]:
    """Each topic's messages in (timestamp, id) order, as rosbags' ``ORDER BY timestamp`` gives them.

    SQLite concatenates the blobs of a range of message ids itself (and lists the stamp, id and
    length of each as text, in the same pass and so the same order), so no Python object is made per
    message; numpy parses and sorts."""
    uri = file.resolve().as_uri() + "?mode=ro&immutable=1"
    con = sqlite3.connect(uri, uri=True)
    try:
        ids: dict[str, list[int]] = defaultdict(list)
        for tid, name in con.execute("SELECT id, name FROM topics ORDER BY id"):
            if name in names:
                ids[name].append(int(tid))
        lo, hi = con.execute("SELECT min(id), max(id) FROM messages").fetchone()
        out = {}
        for name, tids in ids.items():
            query = _CONCAT.format(marks=",".join("?" * len(tids)))
            lists: list[list[str]] = [[], [], []]
            blobs = []
            for start in range(int(lo or 0), int(hi or 0) + 1, _BATCH_IDS):
                *texts, blob, count, bad = con.execute(query, (*tids, start, start + _BATCH_IDS)).fetchone()
                if bad:
                    raise LogFormatError(f"{file}: the messages table of {name} holds values that are not messages")
                if count:
                    for into, text in zip(lists, texts, strict=True):
                        into.append(text)
                    blobs.append(blob)
            out[name] = _sorted_rows(file, name, [",".join(x) for x in lists], b"".join(blobs))
        return out
    finally:
        con.close()


def _sorted_rows(file: Path, name: str, texts: list[str], blob: bytes) -> tuple[np.ndarray, Payloads]:
    try:
        stamps, ids, lengths = (
            np.fromstring(t, dtype=np.int64, sep=",") if t else np.zeros(0, dtype=np.int64) for t in texts
        )
    except ValueError as err:
        raise LogFormatError(f"{file}: the messages of {name} do not read back ({err})") from err
    if not stamps.shape == ids.shape == lengths.shape:
        raise LogFormatError(f"{file}: the messages of {name} do not read back")
    offsets = np.zeros(lengths.shape[0] + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    if int(offsets[-1]) != len(blob):
        raise LogFormatError(f"{file}: the messages of {name} do not add up to their lengths")
    payloads = Payloads(np.frombuffer(blob, dtype=np.uint8), offsets)
    if stamps.size > 1 and ((np.diff(stamps) < 0).any() or (np.diff(ids) <= 0).any()):
        perm = np.lexsort((ids, stamps))
        return stamps[perm], payloads.take(perm)
    return stamps, payloads


def _mcap_topics(file: Path, names: set[str]) -> dict[str, tuple[np.ndarray, Payloads]]:
    with mapped(file) as buf:
        scan = scan_mcap(buf, names)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, Payloads]]] = defaultdict(list)
    for cid in sorted(scan.payloads):
        parts[scan.channels[cid].topic].append((scan.log_ns[cid], scan.order[cid], scan.payloads[cid]))
    return {topic: _sorted(p) for topic, p in parts.items()}


def _load_generic(path: Path, names: set[str]) -> Loaded:
    payloads: dict[str, list[bytes]] = defaultdict(list)
    times: dict[str, list[int]] = defaultdict(list)
    with _open(path, False) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, stamp, raw in reader.messages(connections=conns):
            payloads[conn.topic].append(bytes(raw))
            times[conn.topic].append(stamp)
    return {t: (np.asarray(times[t], dtype=np.int64), payloads[t]) for t in payloads}

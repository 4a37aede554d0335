"""The storages of a ROS 2 bag that are read directly, behind one table: ``sqlite3`` (one query per
topic, no Python object per message) and ``mcap`` (the raw MCAP scanner)."""

from __future__ import annotations

import sqlite3
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.mcap.raw import scan_mcap
from stiffcli.io.mcap.reader import schema_definitions, topics_by_name
from stiffcli.io.messages.decode import Definition
from stiffcli.io.messages.merge import in_time_order, merge_parts
from stiffcli.io.messages.payloads import Payloads, mapped
from stiffcli.io.messages.topics import TopicInfo, normalize_msgtype

__all__ = ["STORAGES", "Loaded", "sqlite_topic_infos"]

# topic -> (stamps [ns], payloads) in the storage's time order
Loaded = dict[str, tuple[np.ndarray, Payloads]]

_BATCH_IDS = 1 << 20  # message ids per query: one query's concatenated blobs stay far below SQLite's 1 GB limit
_CONCAT = (
    "SELECT group_concat(timestamp, ','), group_concat(id, ','), group_concat(length(data), ','), "
    "CAST(group_concat(data, '') AS BLOB), count(*), "
    "sum(typeof(timestamp) != 'integer' OR typeof(data) != 'blob') "
    "FROM messages WHERE topic_id IN ({marks}) AND id >= ? AND id < ?"
)
_DEFINITION_FORMATS = {"ros2msg": "msg", "ros2idl": "idl"}


def _connect(file: Path) -> sqlite3.Connection:
    return sqlite3.connect(file.resolve().as_uri() + "?mode=ro&immutable=1", uri=True)


def sqlite_topic_infos(file: Path) -> dict[str, TopicInfo]:
    """The topics of a bare ``.db3`` (no metadata.yaml): names, types, formats and message counts."""
    con = _connect(file)
    try:
        query = (
            "SELECT t.name, t.type, t.serialization_format, count(m.id) FROM topics t "
            "LEFT JOIN messages m ON m.topic_id = t.id GROUP BY t.id ORDER BY t.id"
        )
        topics: dict[str, TopicInfo] = {}
        for name, msgtype, fmt, count in con.execute(query):
            old = topics.get(name)
            total = int(count) + (old.count if old else 0)
            topics[name] = TopicInfo(str(name), normalize_msgtype(str(msgtype)), str(fmt), total)
        return topics
    finally:
        con.close()


def _sqlite_definitions(con: sqlite3.Connection) -> list[Definition]:
    """The message definitions a sqlite3 storage holds (schema 4 and later), the first of each type."""
    try:
        rows = con.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions ORDER BY id"
        ).fetchall()
    except sqlite3.OperationalError:  # older storages have no such table
        return []
    seen: dict[str, Definition] = {}
    for msgtype, encoding, text in rows:
        if encoding in _DEFINITION_FORMATS and text and msgtype not in seen:
            seen[msgtype] = (normalize_msgtype(str(msgtype)), _DEFINITION_FORMATS[encoding], str(text))
    return list(seen.values())


def _sqlite_topics(file: Path, names: set[str]) -> tuple[Loaded, list[Definition]]:
    """Each topic's messages in (timestamp, id) order, as rosbags' ``ORDER BY timestamp`` gives them.

    SQLite concatenates the blobs of a range of message ids itself (and lists the stamp, id and
    length of each as text, in the same pass and so the same order), so no Python object is made per
    message; numpy parses and sorts."""
    con = _connect(file)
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
            out[name] = _rows(file, name, [",".join(x) for x in lists], b"".join(blobs))
        return out, _sqlite_definitions(con)
    finally:
        con.close()


def _rows(file: Path, name: str, texts: list[str], blob: bytes) -> tuple[np.ndarray, Payloads]:
    """One topic's rows from their stamps, ids and lengths (as text) and concatenated blobs."""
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
    return in_time_order(stamps, ids, Payloads(np.frombuffer(blob, dtype=np.uint8), offsets))


def _mcap_topics(file: Path, names: set[str]) -> tuple[Loaded, list[Definition]]:
    """Each topic's messages in log time order, ties in file order, from the raw MCAP scanner."""
    with mapped(file) as buf:
        scan = scan_mcap(buf, names)
    out = {
        topic: merge_parts([(scan.log_ns[c], scan.order[c], scan.payloads[c]) for c in cids])
        for topic, cids in topics_by_name(scan).items()
    }
    return out, schema_definitions(scan.schemas.values(), "cdr")


# storage_identifier -> reader of one storage file
STORAGES: dict[str, Callable[[Path, set[str]], tuple[Loaded, list[Definition]]]] = {
    "sqlite3": _sqlite_topics,
    "mcap": _mcap_topics,
}

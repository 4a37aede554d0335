"""MCAP files: the summary through the ``mcap`` library, the messages through ``mcapraw`` (whole chunks,
numpy slicing), decoded by the ROS 2 and ROS 1 decoders of ``mcap-ros2-support``/``mcap-ros1-support``
and as JSON where a topic has no fixed layout."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.mcapraw import CorruptMcapError, McapScan, scan_mcap
from stiffcli.io.messages import MessageLog
from stiffcli.io.payloads import Payloads, mapped
from stiffcli.io.topics import TopicData, TopicInfo, normalize_msgtype

__all__ = ["read_mcap", "METADATA_NAME", "METADATA_KEY"]

METADATA_NAME = "stiffcli"  # the MCAP metadata record that carries the model parameters
METADATA_KEY = "config.toml"

_ENCODINGS = {"cdr": "cdr", "ros1": "ros1", "json": "json"}


def _fail(path: Path, err: Exception) -> LogFormatError:
    text = " ".join(str(err).split()) or type(err).__name__  # on one line
    if isinstance(err, CorruptMcapError):
        if err.truncated:
            return _fail(path, EOFError())
        return LogFormatError(
            f"{path} is a corrupt MCAP file: {text}; check it with 'mcap doctor', repair it with 'mcap recover'"
        )
    if "EndOfFile" in type(err).__name__ or "end of file" in text.lower() or isinstance(err, EOFError):
        return LogFormatError(
            f"{path} is a truncated MCAP file (it ends inside a record); re-export it, or repair it with 'mcap recover'"
        )
    return LogFormatError(
        f"{path} is a truncated or corrupt MCAP file ({type(err).__name__}: {text[:120]}); "
        "check it with 'mcap doctor', repair it with 'mcap recover'"
    )


def _decoder_for(channel: Any, schema: Any) -> Any:
    enc = channel.message_encoding
    if enc == "json":
        return lambda data: json.loads(bytes(data))
    if enc == "cdr":
        from mcap_ros2.decoder import DecoderFactory as Ros2Factory

        return Ros2Factory().decoder_for(enc, schema)
    if enc == "ros1":
        from mcap_ros1.decoder import DecoderFactory as Ros1Factory

        return Ros1Factory().decoder_for(enc, schema)
    return None


def read_mcap(path: Path) -> MessageLog:
    """Open an MCAP file: its channels, message counts and stiffcli metadata.

    Raises:
        LogFormatError: a truncated or corrupt file.
    """
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return _read_streaming(path)
            counts = summary.statistics.channel_message_counts
            topics: dict[str, TopicInfo] = {}
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                msgtype = normalize_msgtype(schema.name) if schema is not None else ""
                encoding = _ENCODINGS.get(ch.message_encoding, ch.message_encoding)
                topics[ch.topic] = TopicInfo(ch.topic, msgtype, encoding, int(counts.get(cid, 0)))
            meta = _metadata(path, reader.iter_metadata())
    except LogFormatError:
        raise
    except Exception as err:  # the mcap library raises many kinds on damaged files
        raise _fail(path, err) from err

    def load(names: set[str]) -> dict[str, TopicData]:
        return _topic_data(topics, names, _scan(path, names))

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)


def _scan(path: Path, names: set[str] | None) -> McapScan:
    try:
        with mapped(path) as buf:
            return scan_mcap(buf, names)
    except (CorruptMcapError, OSError) as err:
        raise _fail(path, err) from err


def _in_time_order(log_ns: np.ndarray, order: np.ndarray, payloads: Payloads) -> tuple[Payloads, np.ndarray]:
    """Sort by log time, ties in file order (the library's heap is slow)."""
    if log_ns.size > 1 and ((np.diff(log_ns) < 0).any() or (np.diff(order) < 0).any()):
        perm = np.lexsort((order, log_ns))
        return payloads.take(perm), log_ns[perm]
    return payloads, log_ns


def _topic_data(topics: dict[str, TopicInfo], names: set[str], scan: McapScan) -> dict[str, TopicData]:
    out = {}
    for name in names:
        info = topics[name]
        cids = sorted(c for c, ch in scan.channels.items() if ch.topic == name)
        decode = None
        if cids:
            ch = scan.channels[cids[0]]
            decode = _decoder_for(ch, scan.schemas.get(ch.schema_id))
        if decode is None:

            def decode(_data: bytes, info: TopicInfo = info) -> Any:
                raise LogFormatError(
                    f"{info.name}: no decoder for {info.encoding!r} messages of {info.msgtype or 'unknown type'}"
                )

        empty = np.zeros(0, dtype=np.int64)
        log_ns = np.concatenate([scan.log_ns.get(c, empty) for c in cids]) if cids else empty
        order = np.concatenate([scan.order.get(c, empty) for c in cids]) if cids else empty
        payloads = Payloads.concat([scan.payloads[c] for c in cids if c in scan.payloads])
        payloads, log_ns = _in_time_order(log_ns, order, payloads)
        out[name] = TopicData(info=info, log_ns=log_ns, payloads=payloads, decode=decode)
    return out


def _metadata(path: Path, records: Any) -> dict[str, dict[str, Any]]:
    for record in records:
        if record.name == METADATA_NAME and METADATA_KEY in record.metadata:
            try:
                return tomllib.loads(record.metadata[METADATA_KEY])
            except tomllib.TOMLDecodeError as err:
                raise LogFormatError(f"{path}: the stiffcli metadata record is not valid TOML: {err}") from err
    return {}


def _read_streaming(path: Path) -> MessageLog:
    """Files without a summary section: one pass over every record."""
    scan = _scan(path, None)
    topics = {}
    for cid, ch in scan.channels.items():
        schema = scan.schemas.get(ch.schema_id)
        topics[ch.topic] = TopicInfo(
            ch.topic,
            normalize_msgtype(schema.name) if schema else "",
            _ENCODINGS.get(ch.message_encoding, ch.message_encoding),
            scan.counts.get(cid, 0),
        )
    meta = _metadata(path, [_Meta(name, values) for name, values in scan.metadata])

    def load(names: set[str]) -> dict[str, TopicData]:
        return _topic_data(topics, names, scan)

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)


class _Meta:
    def __init__(self, name: str, metadata: dict[str, str]) -> None:
        self.name, self.metadata = name, metadata

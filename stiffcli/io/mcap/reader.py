"""MCAP files: the summary through the ``mcap`` library, the messages through ``raw`` (whole chunks,
numpy slicing), decoded by the fixed-layout decoder or the generic one (rosbags' type store fed the
file's ros2msg/ros1msg/ros2idl schemas), and as JSON where a channel says so."""

from __future__ import annotations

import tomllib
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from stiffcli.errors import LogFormatError
from stiffcli.io.mcap.raw import McapScan, scan_mcap
from stiffcli.io.messages.assemble import MessageLog
from stiffcli.io.messages.decode import Decoders, Definition, json_decoder, no_decoder
from stiffcli.io.messages.errors import CorruptContainerError
from stiffcli.io.messages.merge import merge_parts
from stiffcli.io.messages.payloads import mapped
from stiffcli.io.messages.topics import TopicData, TopicInfo, normalize_msgtype

__all__ = ["read_mcap", "schema_definitions", "topics_by_name", "METADATA_NAME", "METADATA_KEY"]

METADATA_NAME = "stiffcli"  # the MCAP metadata record that carries the model parameters
METADATA_KEY = "config.toml"

_DEFINITION_FORMATS = {"ros2msg": "msg", "ros1msg": "msg", "ros2idl": "idl", "omgidl": "idl"}


def _fail(path: Path, err: Exception) -> LogFormatError:
    text = " ".join(str(err).split()) or type(err).__name__  # on one line
    if isinstance(err, CorruptContainerError) and not err.truncated:
        return LogFormatError(
            f"{path} is a corrupt MCAP file: {text}; check it with 'mcap doctor', repair it with 'mcap recover'"
        )
    truncated = isinstance(err, CorruptContainerError | EOFError)
    if truncated or "EndOfFile" in type(err).__name__ or "end of file" in text.lower():
        return LogFormatError(
            f"{path} is a truncated MCAP file (it ends inside a record); re-export it, or repair it with 'mcap recover'"
        )
    return LogFormatError(
        f"{path} is a truncated or corrupt MCAP file ({type(err).__name__}: {text[:120]}); "
        "check it with 'mcap doctor', repair it with 'mcap recover'"
    )


def schema_definitions(schemas: Iterable[Any], encoding: str) -> list[Definition]:
    """The message definitions among an MCAP file's schemas for messages of ``encoding`` ("cdr":
    ros2msg and IDL schemas, "ros1": ros1msg schemas), for the generic decoder."""
    wanted = ("ros1msg",) if encoding == "ros1" else ("ros2msg", "ros2idl", "omgidl")
    out = []
    for schema in schemas:
        if schema.encoding in wanted and schema.data:
            text = bytes(schema.data).decode("utf-8", "replace")
            out.append((normalize_msgtype(schema.name), _DEFINITION_FORMATS[schema.encoding], text))
    return out


def _topic_info(channel: Any, schema: Any, count: int) -> TopicInfo:
    msgtype = normalize_msgtype(schema.name) if schema is not None else ""
    return TopicInfo(channel.topic, msgtype, channel.message_encoding, count)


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
                topics[ch.topic] = _topic_info(ch, summary.schemas.get(ch.schema_id), int(counts.get(cid, 0)))
            meta = _metadata(path, ((r.name, r.metadata) for r in reader.iter_metadata()))
    except LogFormatError:
        raise
    except Exception as err:  # the mcap library raises many kinds on damaged files
        raise _fail(path, err) from err

    def load(names: set[str]) -> dict[str, TopicData]:
        return topic_data(path, topics, names, _scan(path, names))

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)


def _scan(path: Path, names: set[str] | None) -> McapScan:
    try:
        with mapped(path) as buf:
            return scan_mcap(buf, names)
    except (CorruptContainerError, OSError) as err:
        raise _fail(path, err) from err


def _decoders(path: Path, scan: McapScan) -> Callable[[TopicInfo], Callable[[bytes], Any]]:
    """The decoder of each topic's messages, by its channel's message encoding."""
    schemas = scan.schemas.values()
    stores = {enc: Decoders(path, schema_definitions(schemas, enc), ros1=enc == "ros1") for enc in ("cdr", "ros1")}

    def decoder(info: TopicInfo) -> Callable[[bytes], Any]:
        if info.encoding == "json":
            return json_decoder
        if info.encoding in stores and info.msgtype:
            return stores[info.encoding].decoder(info.msgtype)
        return no_decoder(info.name, info.encoding, info.msgtype)

    return decoder


def topics_by_name(scan: McapScan) -> dict[str, list[int]]:
    """Topic -> the ids of the channels on it that the scan holds messages of, in id order."""
    out: dict[str, list[int]] = defaultdict(list)
    for cid in sorted(scan.payloads):
        out[scan.channels[cid].topic].append(cid)
    return out


def topic_data(path: Path, topics: Mapping[str, TopicInfo], names: set[str], scan: McapScan) -> dict[str, TopicData]:
    """Each topic of ``names``: its channels' messages merged by log time, ties in file order."""
    decoder = _decoders(path, scan)
    channels = topics_by_name(scan)
    out = {}
    for name in names:
        parts = [(scan.log_ns[c], scan.order[c], scan.payloads[c]) for c in channels.get(name, [])]
        log_ns, payloads = merge_parts(parts)
        out[name] = TopicData(info=topics[name], log_ns=log_ns, payloads=payloads, decode=decoder(topics[name]))
    return out


def _metadata(path: Path, records: Iterable[tuple[str, Mapping[str, str]]]) -> dict[str, dict[str, Any]]:
    for name, values in records:
        if name == METADATA_NAME and METADATA_KEY in values:
            try:
                return tomllib.loads(values[METADATA_KEY])
            except tomllib.TOMLDecodeError as err:
                raise LogFormatError(f"{path}: the stiffcli metadata record is not valid TOML: {err}") from err
            except RecursionError as err:  # tomllib recurses once per nested array or inline table
                raise LogFormatError(
                    f"{path}: the stiffcli metadata record's TOML nests too deeply (arrays or inline tables "
                    "inside each other); rewrite the record with the tables stiffcli simulate writes"
                ) from err
    return {}


def _read_streaming(path: Path) -> MessageLog:
    """Files without a summary section: one pass over every record."""
    scan = _scan(path, None)
    topics = {
        ch.topic: _topic_info(ch, scan.schemas.get(ch.schema_id), scan.counts.get(cid, 0))
        for cid, ch in scan.channels.items()
    }
    meta = _metadata(path, scan.metadata)

    def load(names: set[str]) -> dict[str, TopicData]:
        return topic_data(path, topics, names, scan)

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)

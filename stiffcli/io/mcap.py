"""MCAP files through the ``mcap`` library, with the ROS 2 and ROS 1 decoders and JSON channels."""

from __future__ import annotations

import json
import tomllib
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import LogFormatError
from stiffcli.io.messages import MessageLog
from stiffcli.io.topics import TopicData, TopicInfo, normalize_msgtype

__all__ = ["read_mcap", "METADATA_NAME", "METADATA_KEY"]

METADATA_NAME = "stiffcli"  # the MCAP metadata record that carries the model parameters
METADATA_KEY = "config.toml"

_ENCODINGS = {"cdr": "cdr", "ros1": "ros1", "json": "json"}


def _fail(path: Path, err: Exception) -> LogFormatError:
    text = str(err) or type(err).__name__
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
        payloads: dict[str, list[bytes]] = defaultdict(list)
        times: dict[str, list[int]] = defaultdict(list)
        decoders: dict[str, Any] = {}
        try:
            with open(path, "rb") as fh:
                reader = make_reader(fh, validate_crcs=True)
                # file order, sorted by log time below with numpy (the library's heap is slow)
                for schema, channel, message in reader.iter_messages(topics=sorted(names), log_time_order=False):
                    payloads[channel.topic].append(message.data)
                    times[channel.topic].append(message.log_time)
                    if channel.topic not in decoders:
                        decoders[channel.topic] = _decoder_for(channel, schema)
        except Exception as err:
            raise _fail(path, err) from err
        return _topic_data(topics, names, payloads, times, decoders)

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)


def _in_time_order(payloads: list[bytes], times: list[int]) -> tuple[list[bytes], np.ndarray]:
    log_ns = np.asarray(times, dtype=np.int64)
    if log_ns.size > 1 and (np.diff(log_ns) < 0).any():
        order = np.argsort(log_ns, kind="stable")
        return [payloads[i] for i in order], log_ns[order]
    return payloads, log_ns


def _topic_data(
    topics: dict[str, TopicInfo],
    names: set[str],
    payloads: dict[str, list[bytes]],
    times: dict[str, list[int]],
    decoders: dict[str, Any],
) -> dict[str, TopicData]:
    out = {}
    for name in names:
        info = topics[name]
        decode = decoders.get(name)
        if decode is None:

            def decode(_data: bytes, info: TopicInfo = info) -> Any:
                raise LogFormatError(
                    f"{info.name}: no decoder for {info.encoding!r} messages of {info.msgtype or 'unknown type'}"
                )

        ordered, log_ns = _in_time_order(payloads.get(name, []), times.get(name, []))
        out[name] = TopicData(info=info, log_ns=log_ns, payloads=ordered, decode=decode)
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
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    payloads: dict[str, list[bytes]] = defaultdict(list)
    times: dict[str, list[int]] = defaultdict(list)
    metadata: list[Any] = []
    try:
        with open(path, "rb") as fh:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    topic = channels[record.channel_id].topic
                    payloads[topic].append(record.data)
                    times[topic].append(record.log_time)
                elif isinstance(record, Metadata):
                    metadata.append(record)
    except Exception as err:
        raise _fail(path, err) from err
    topics = {}
    decoders = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        topics[ch.topic] = TopicInfo(
            ch.topic,
            normalize_msgtype(schema.name) if schema else "",
            _ENCODINGS.get(ch.message_encoding, ch.message_encoding),
            len(payloads[ch.topic]),
        )
        decoders[ch.topic] = _decoder_for(ch, schema)
    meta = _metadata(path, metadata)

    def load(names: set[str]) -> dict[str, TopicData]:
        return _topic_data(topics, names, payloads, times, decoders)

    return MessageLog(path=path, kind="mcap", topics=topics, meta=meta, loader=load)

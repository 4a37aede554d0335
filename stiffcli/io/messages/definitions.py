"""The message definitions a log carries, turned into rosbags types one definition at a time.

A log's definitions (MCAP schemas, a bag's connection records) are parsed and checked each on its
own, so a damaged one makes only its own topics undecodable, with the reason, and leaves the others
alone. A definition is refused before rosbags' generated code ever runs on it when it

- refers to a type it does not define (the decoder would fail on every message),
- includes itself (the decoder would recurse without end), or
- asks for more than ``MAX_FIXED_VALUES`` values per message in its fixed-size parts (a
  ``string[1000000000]`` or an array of a billion structs: the decoder would loop for hours before
  it found that the message is far shorter).

ROS 2 service events (``pkg/srv/Name_Event``, recorded by rosbag2 from Iron on) come in two shapes:
the generated event message (``service_msgs/ServiceEventInfo info``, ``Name_Request[<=1]
request``, ``Name_Response[<=1] response``) and the bare ``.srv`` text (request, ``---``,
response); both are read as the event message, which is what the payloads hold.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["MAX_FIXED_VALUES", "DefinitionError", "check_types", "parse_definition", "store_name"]

MAX_FIXED_VALUES = 1_000_000  # values in the fixed-size parts of one message: far above any real type

_SEPARATOR = re.compile(r"^={80}[ \t]*\r?$", re.MULTILINE)
_SERVICE_EVENT = re.compile(r"^([A-Za-z]\w*)/srv/([A-Za-z]\w*)_Event$")
_SRV_REFERENCE = re.compile(r"\b([A-Za-z]\w*)/srv/([A-Za-z]\w*)\b")
_SECTION = "=" * 80 + "\n"
_JOIN = "\n" + _SECTION
_EVENT_INFO = (
    "MSG: service_msgs/ServiceEventInfo\n"
    "uint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\nuint8 RESPONSE_SENT = 2\nuint8 RESPONSE_RECEIVED = 3\n"
    "uint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n"
)
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"


class DefinitionError(Exception):
    """A message definition that parses but cannot be decoded with (see the module's list)."""


def store_name(msgtype: str) -> str:
    """The name rosbags' type store gives the type ``msgtype`` of a log (``pkg/msg/Type``); a
    service event ``pkg/srv/Name_Event`` is kept as ``pkg/msg/Name_Event``."""
    event = _SERVICE_EVENT.match(msgtype)
    if event:
        return f"{event[1]}/msg/{event[2]}_Event"
    parts = msgtype.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return msgtype


def _service_event_text(package: str, service: str, text: str) -> str:
    """The event message of a service from either shape of its definition; type references into
    ``pkg/srv/`` become ``pkg/`` so that they name the types the text defines."""
    main, *rest = (section.strip("\n") for section in _SEPARATOR.split(text))
    lines = main.splitlines()
    if "---" in (line.strip() for line in lines):
        cut = [line.strip() for line in lines].index("---")
        request, response = "\n".join(lines[:cut]), "\n".join(lines[cut + 1 :])
        main = f"service_msgs/ServiceEventInfo info\n{service}_Request[<=1] request\n{service}_Response[<=1] response\n"
        rest = [f"MSG: {package}/{service}_Request\n{request}", f"MSG: {package}/{service}_Response\n{response}", *rest]
        defined = {section.split("\n", 1)[0].replace("/msg/", "/") for section in rest}
        rest += [sec for sec in (_EVENT_INFO, _TIME) if sec.split("\n", 1)[0] not in defined]
    return _SRV_REFERENCE.sub(r"\1/\2", _JOIN.join([main, *rest]) + "\n")


def parse_definition(msgtype: str, fmt: str, text: str) -> dict[str, Any]:
    """rosbags' types (name -> parse tree) of one definition: ``fmt`` "msg" or "idl".

    Raises:
        whatever rosbags' parsers raise on damaged text (TypesysError, and others).
    """
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if fmt == "msg":
        event = _SERVICE_EVENT.match(msgtype)
        if event:
            text = _service_event_text(event[1], event[2], text)
        return dict(get_types_from_msg(text, store_name(msgtype)))
    if text.startswith(f"{_SECTION}IDL: "):  # several IDL files, each after a header line
        types: dict[str, Any] = {}
        for part in text.split(_SECTION)[1:]:
            types.update(get_types_from_idl(part.split("\n", 1)[1]))
        return types
    return dict(get_types_from_idl(text))


def check_types(types: Mapping[str, Any], known: Mapping[str, Any]) -> None:
    """Check the parse trees ``types`` (with the already registered ``known``) as the module says.

    Raises:
        DefinitionError: naming the type that is missing, includes itself, or is too large.
    """
    defs = {**known, **types}
    sizes: dict[str, int] = {}
    for name in types:
        _values(defs, name, (), sizes)


def _values(defs: Mapping[str, Any], name: str, stack: tuple[str, ...], sizes: dict[str, int]) -> int:
    """Values decoded one by one in the fixed-size parts of one message of type ``name``."""
    if name in sizes:
        return sizes[name]
    if name in stack:
        raise DefinitionError(f"{name} includes itself ({' -> '.join((*stack[stack.index(name) :], name))})")
    if name not in defs:
        where = f" (used by {stack[-1]})" if stack else ""
        raise DefinitionError(f"the definition of {name} is missing{where}")
    total = 1
    for _, (node, desc) in defs[name][1]:
        total += _field_values(defs, int(node), desc, (*stack, name), sizes)
        if total > MAX_FIXED_VALUES:
            raise DefinitionError(
                f"{name} has more than {MAX_FIXED_VALUES:,} values in its fixed-size arrays per message"
            )
    sizes[name] = total
    return total


def _field_values(defs: Mapping[str, Any], node: int, desc: Any, stack: tuple[str, ...], sizes: dict[str, int]) -> int:
    from rosbags.interfaces import Nodetype

    if node == Nodetype.BASE:
        return 1
    if node == Nodetype.NAME:
        return _values(defs, str(desc), stack, sizes)
    (inner, inner_desc), count = desc
    one = _field_values(defs, int(inner), inner_desc, stack, sizes)
    if node == Nodetype.ARRAY and (inner != Nodetype.BASE or inner_desc[0] == "string"):
        return int(count) * one  # strings and structs are decoded one by one; numbers as one block
    return one  # a block of numbers, or a sequence, whose length the message itself bounds

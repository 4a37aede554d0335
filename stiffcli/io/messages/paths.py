"""Signal paths as Foxglove and PlotJuggler users write them.

``/ft_sensor/wrench.wrench.force.z``: topic ``/ft_sensor/wrench``, then fields ``wrench``, ``force``,
``z``. ``/cmd.data[2]``: element 2 of the array ``data``. ``/joint_states.position[elbow_joint]``: the
entry of ``position`` at the index where the message's ``name`` array holds ``elbow_joint``. ROS
topic names cannot hold a dot, so the first dot ends the topic. Recorders that write topics without
the leading slash (``rosout``, data_tamer's MCAP files) are matched either way: ``rosout.level`` and
``/rosout.level`` name the same topic (``in_log``).
"""

from __future__ import annotations

import re
from collections.abc import Collection
from dataclasses import dataclass

from stiffcli.errors import ConfigError

__all__ = ["SignalPath", "parse_path", "log_topic", "Field", "Index", "NameIndex"]


@dataclass(frozen=True)
class Field:
    name: str


@dataclass(frozen=True)
class Index:
    index: int


@dataclass(frozen=True)
class NameIndex:
    """An element of a JointState-like array, chosen by the message's ``name`` array."""

    name: str


Step = Field | Index | NameIndex

_TOKEN = re.compile(r"""\.([A-Za-z_][A-Za-z0-9_]*)|\[\s*(-?\d+)\s*\]|\[\s*(?:"([^"]+)"|'([^']+)'|([^\]"']+?))\s*\]""")


@dataclass(frozen=True)
class SignalPath:
    """A topic and the steps from a message to one number."""

    topic: str
    steps: tuple[Step, ...]
    text: str

    def __str__(self) -> str:
        return self.text

    @property
    def field_path(self) -> str:
        """The steps without the topic, e.g. ``wrench.force.z`` or ``data[2]``."""
        return self.text[len(self.topic) :].lstrip(".")

    def in_log(self, topics: Collection[str]) -> SignalPath | None:
        """This path with its topic spelt as in ``topics`` (with or without the leading slash), or
        None when the log has no such topic."""
        name = log_topic(self.topic, topics)
        if name is None or name == self.topic:
            return None if name is None else self
        return SignalPath(topic=name, steps=self.steps, text=name + self.text[len(self.topic) :])


def log_topic(topic: str, topics: Collection[str]) -> str | None:
    """``topic`` as the log spells it: itself, or with the leading slash added or dropped."""
    other = topic[1:] if topic.startswith("/") else "/" + topic
    return topic if topic in topics else other if other in topics else None


def parse_path(text: str) -> SignalPath:
    """Parse ``/topic.field.sub[3]`` or ``/topic.field[joint_name]`` (the leading slash may be left out).

    Raises:
        ConfigError: if the text is not a topic followed by at least one field.
    """
    text = text.strip()
    m = re.match(r"^(/?[A-Za-z0-9_~/{}\-]+?)(?=[.\[]|$)", text)
    if not m:
        raise ConfigError(f"signal path {text!r} must start with a topic name, e.g. /ft_sensor/wrench.wrench.force.z")
    topic = m.group(1)
    rest = text[len(topic) :]
    steps: list[Step] = []
    pos = 0
    while pos < len(rest):
        tok = _TOKEN.match(rest, pos)
        if not tok:
            raise ConfigError(
                f"cannot parse {rest[pos:]!r} in signal path {text!r}; write fields as .name and indices as [2]"
            )
        name, idx, dq, sq, bare = tok.groups()
        if name is not None:
            steps.append(Field(name))
        elif idx is not None:
            steps.append(Index(int(idx)))
        else:
            steps.append(NameIndex(dq or sq or (bare or "").strip()))
        pos = tok.end()
    if not steps:
        raise ConfigError(f"signal path {text!r} names a topic but no field; e.g. {topic}.data")
    if isinstance(steps[0], Index | NameIndex):
        raise ConfigError(f"signal path {text!r}: an index must follow a field name")
    return SignalPath(topic=topic, steps=tuple(steps), text=text)

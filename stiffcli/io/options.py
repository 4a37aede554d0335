"""How a log is read: the canonical signal names, the task axes and the [log] options."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from stiffcli.errors import ConfigError, check_range

__all__ = ["AXES", "AXIS_PLACEHOLDER", "CANONICAL_SIGNALS", "LogOptions", "NORMAL", "SHARED_SIGNALS"]

CANONICAL_SIGNALS = (
    "t",
    "force",
    "command",
    "reference",
    "position",
    "active_state",
    "nominal_stiffness",
    "stiffness",
)

AXES = ("x", "y", "z")
NORMAL = "normal"  # the task axis along the contact normal: read on x, y and z, then projected

# In a run of several axes these may come from one column or topic for every axis; the others are per axis.
SHARED_SIGNALS = ("nominal_stiffness", "stiffness")
AXIS_PLACEHOLDER = "{axis}"  # in a mapped column or signal path: replaced by each axis


def toml_key(name: str) -> str:
    """A key as TOML writes it: bare when it can be, else quoted, so that a line break or a control
    character in a file's key cannot split an error message over lines."""
    return name if name and all(c.isascii() and (c.isalnum() or c in "-_") for c in name) else json.dumps(name)


MAX_OFFSET = 1e6  # [s] of a [log.offsets] entry: about 11.6 days


def number(table: str, key: str, value: Any) -> float:
    """``value`` as a finite float, or a ConfigError naming ``[table] key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"[{table}] {key} must be a number, got {value!r}")
    try:
        as_float = float(value)  # a TOML whole number may exceed the float range
    except OverflowError:
        digits = len(str(abs(value)))
        raise ConfigError(
            f"[{table}] {key} is beyond the range of a number (about 1.8e308): a {digits}-digit value"
        ) from None
    if not math.isfinite(as_float):
        raise ConfigError(f"[{table}] {key} must be finite, got {value!r}")
    return as_float


@dataclass(frozen=True)
class LogOptions:
    """How to read a message log (MCAP, ROS bag); the [log] table.

    Attributes:
        axis: task axis for automatic force/position mapping ("x", "y" or "z"), or several
            (("x", "y", "z"), also written "x,y,z"): each is estimated on its own (``axes``);
            or "normal" (alone): the signals of x, y and z projected onto the contact normal,
            which the caller estimates from the force (``normal``).
        time: "auto" (header stamp when present and non-zero, else log time), "header" or "log".
        offsets: seconds added to the stamps of each named signal ([log.offsets]).
        resample: put logs with gaps, irregular, repeated or out-of-order stamps on a uniform grid
            at the model's ts instead of stopping with an error.
    """

    axis: str | tuple[str, ...] = "z"
    time: str = "auto"
    offsets: Mapping[str, float] = field(default_factory=dict)
    resample: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", _axes(self.axis))
        if self.time not in ("auto", "header", "log"):
            raise ConfigError(f"[log] time must be auto, header or log, got {self.time!r}")
        for name, value in self.offsets.items():
            if name not in CANONICAL_SIGNALS[1:]:
                raise ConfigError(
                    f"[log.offsets] {toml_key(name)}: not a signal; signals are: {', '.join(CANONICAL_SIGNALS[1:])}"
                )
            number("log.offsets", name, value)
            check_range(f"[log.offsets] {toml_key(name)}", value, -MAX_OFFSET, MAX_OFFSET, "s")

    @property
    def axes(self) -> tuple[str, ...]:
        """The task axes to estimate, in the order given."""
        return (self.axis,) if isinstance(self.axis, str) else tuple(self.axis)

    @property
    def normal(self) -> bool:
        """The task axis is the contact normal: the log is read on x, y and z."""
        return self.axis == NORMAL


def _axes(value: Any) -> str | tuple[str, ...]:
    """One axis as a string, several as a tuple; from "z", "x,y,z" or ["x", "y", "z"]."""
    items = value.split(",") if isinstance(value, str) else value
    if not isinstance(items, (list, tuple)) or not items:
        raise ConfigError(f"[log] axis must be x, y, z or normal, or a list of x, y and z, got {value!r}")
    axes = tuple(a.strip() if isinstance(a, str) else a for a in items)
    if axes == (NORMAL,):
        return NORMAL
    if NORMAL in axes:
        raise ConfigError(f"[log] axis normal stands alone (it reads x, y and z itself); got {value!r}")
    for a in axes:
        if a not in AXES:
            raise ConfigError(
                f"[log] axis must be x, y, z or normal, or a list of x, y and z such as x,y,z; got {value!r}"
            )
    if len(set(axes)) != len(axes):
        raise ConfigError(f"[log] axis names an axis twice: {value!r}")
    return axes[0] if len(axes) == 1 else axes

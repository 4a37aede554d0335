"""The in-memory log: a time base and canonical signals, as every reader returns it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Log"]


@dataclass(frozen=True)
class Log:
    """One recorded run of one task axis.

    Attributes:
        path: where it was read from.
        t: sample times [s], shape (N,).
        signals: canonical signal name -> samples, each of shape (N,).
        meta: config tables that came with the log, lowest precedence: its container's own (an MCAP
            metadata record); the pipeline merges the log's sidecar over them.
        sources: for each canonical signal, the column or topic path it was read from.
        notes: what the reader noticed and repaired, for the report.
        first_valid: per signal, the first sample that has a value (message logs: samples before
            the first message of a signal have none).
        timing: per signal, where its time stamps came from, its rate and lag (message logs).
        kind: "csv", "mcap", "rosbag1" or "rosbag2".
        meta_sources: where ``meta`` came from (a metadata record, a sidecar), lowest first.
        unresolved: for signals the log lacks, why and how to map them (message logs).
        first_row: CSV logs: the file line (counted from 1) of the first sample, for messages that
            name a row; 2 below a header line, more after comment lines.
    """

    path: Path
    t: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict[str, dict[str, Any]] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    first_valid: dict[str, int] = field(default_factory=dict)
    timing: dict[str, dict[str, Any]] = field(default_factory=dict)
    kind: str = "csv"
    meta_sources: tuple[str, ...] = ()
    unresolved: dict[str, str] = field(default_factory=dict)
    first_row: int = 2

    @property
    def name(self) -> str:
        return self.path.stem if self.path.suffix else self.path.name

    def __len__(self) -> int:
        return int(self.t.shape[0])

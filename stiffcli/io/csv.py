"""CSV logs: one row per controller sample, a time column ``t`` [s] and one column per signal."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from stiffcli.config import CANONICAL_SIGNALS
from stiffcli.errors import LogFormatError, MissingSignalError
from stiffcli.io.log import Log

__all__ = ["read_csv_log", "write_csv_log", "csv_text"]


def _numeric(frame: pd.DataFrame, column: str, path: Path) -> np.ndarray:
    raw = frame[column]
    if pd.api.types.is_numeric_dtype(raw) and not pd.api.types.is_bool_dtype(raw):
        return raw.to_numpy(dtype=float)
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = np.isnan(values) & raw.notna().to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        raise LogFormatError(f"{path}: column {column!r} is not numeric: {str(raw.iloc[i])[:40]!r} at row {i + 2}")
    return values


def read_csv_log(path: Path, signal_map: Mapping[str, str] | None = None) -> Log:
    """Read a CSV log; ``signal_map`` maps canonical signal names to column names.

    Canonical columns that are present are read even when not mapped; columns that are neither
    mapped nor canonical are ignored.

    Raises:
        LogFormatError: unparsable CSV, no rows, non-numeric values in a used column.
        MissingSignalError: no time column, or a mapped column that does not exist.
    """
    signal_map = dict(signal_map or {})
    try:
        frame = pd.read_csv(path, skipinitialspace=True)
    except pd.errors.EmptyDataError as err:
        raise LogFormatError(f"{path} has no CSV header line") from err
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise LogFormatError(f"{path} is not a readable CSV log: {first}") from err
    frame.columns = [str(c).strip() for c in frame.columns]
    columns = list(frame.columns)
    time_col = signal_map.get("t", "t")
    if time_col not in columns:
        raise MissingSignalError(
            f"{path} has no time column {time_col!r} (columns: {', '.join(columns)}); "
            f'name it with [signals] t = "COLUMN" or --signal t=COLUMN'
        )
    for name, column in signal_map.items():
        if column not in columns:
            raise MissingSignalError(
                f"{path} has no column {column!r} (mapped to {name!r}); columns: {', '.join(columns)}"
            )
    if len(frame) == 0:
        raise LogFormatError(f"{path} has a header but no samples")
    t = _numeric(frame, time_col, path)
    signals: dict[str, np.ndarray] = {}
    sources: dict[str, str] = {"t": time_col}
    for name in CANONICAL_SIGNALS[1:]:
        column = signal_map.get(name, name)
        if column in columns:
            signals[name] = _numeric(frame, column, path)
            sources[name] = column
    return Log(path=path, t=t, signals=signals, sources=sources)


def csv_text(t: np.ndarray, columns: Mapping[str, np.ndarray]) -> str:
    """CSV text with a ``t`` column first; floats in shortest round-trip form."""
    frame = pd.DataFrame({"t": t, **{k: np.asarray(v, dtype=float) for k, v in columns.items()}})
    return frame.to_csv(index=False, lineterminator="\n")


def write_csv_log(path: Path, t: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
    """Write a canonical CSV log (columns in canonical order)."""
    ordered = {name: signals[name] for name in CANONICAL_SIGNALS[1:] if name in signals}
    path.write_text(csv_text(t, ordered))

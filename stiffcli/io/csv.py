"""CSV logs: one row per controller sample, a time column ``t`` [s] and one column per signal.

Files of plain numbers are read by the compiled reader (``_csvio.cpp``: the C++ standard
library's ``from_chars`` on every core) or, where the install did not build it or the file is
less plain, by polars' CSV reader; every other file by pandas' C parser, whose values and errors
define the format. Writing formats floats in shortest round-trip form (``std::to_chars``, or
polars' CSV writer: the same text), NaN as an empty cell.

Several task axes: a signal of axis ``x`` is the column ``<signal>_x`` (``force_x``,
``command_x``, ...), or a mapped column whose name holds ``{axis}`` (``force = "F{axis}"``).
"""

from __future__ import annotations

import csv as _csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import ConfigError, LogFormatError, MissingSignalError
from stiffcli.io.detect import source
from stiffcli.io.log import Log
from stiffcli.io.options import AXIS_PLACEHOLDER, CANONICAL_SIGNALS, SHARED_SIGNALS

__all__ = [
    "read_csv_log",
    "read_csv_axes",
    "write_csv_log",
    "write_csv_columns",
    "csv_columns",
    "csv_text",
]


def _leading_comments(path: Path) -> int:
    """How many lines before the header start with ``#`` (comments that many loggers write first:
    the robot, the date, the units). Looks at the first 1 MiB only."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 20)
    except OSError:
        return 0  # the reading says what is wrong
    lines = head.removeprefix(b"\xef\xbb\xbf").split(b"\n")[:-1]  # whole lines only
    n = 0
    for line in lines:
        if not line.lstrip().startswith(b"#"):
            break
        n += 1
    return n


def csv_columns(path: Path) -> list[str]:
    """The column names of a CSV log's header (after any comment lines), as written."""
    import pandas as pd

    path = source(path)  # a stream: its copy
    comments = _leading_comments(path)
    return [str(c) for c in pd.read_csv(path, nrows=0, skiprows=comments or None).columns]


def _numeric(frame: Any, column: str, path: Path, first_row: int = 2) -> np.ndarray:
    import pandas as pd

    raw = frame[column]
    if pd.api.types.is_numeric_dtype(raw) and not pd.api.types.is_bool_dtype(raw):
        return raw.to_numpy(dtype=float, copy=False)
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = np.isnan(values) & raw.notna().to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        raise LogFormatError(
            f"{path}: column {column!r} is not numeric: {str(raw.iloc[i])[:40]!r} at row {i + first_row}"
        )
    return values


_CHUNK_ROWS = 1 << 16  # rows parsed at a time by the chunked path (about 8 MB of text)
# Files up to this size are parsed in one go: pandas' fastest path, peaking at about 3.8 times the
# log's float arrays (text, tokens and columns at once). Larger files are parsed in chunks of rows,
# about 1.6 times slower, peaking at about 1.7 times the arrays: a long log cannot exhaust memory.
WHOLE_FILE_BYTES = 1 << 30


def _header_names(path: Path, comments: int) -> list[str] | None:
    """The header's cells as the csv module reads them (after ``comments`` lines and any UTF-8
    byte-order mark), or None where it cannot tell (no header line in the first 1 MiB, not UTF-8)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 20)
        lines = head.removeprefix(b"\xef\xbb\xbf").decode().splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    if len(lines) <= comments + 1:  # the header must be a whole line
        return None
    return next(_csv.reader([lines[comments]]))


def _plain_numbers(path: Path, comments: int) -> tuple[list[str], dict[str, np.ndarray]] | None:
    """The columns of a CSV file that holds plain numbers only; None for anything else, which
    pandas' reading defines. Read by the compiled reader (``_compiled_plain``) where it was built
    and takes the file, else by polars (``_polars_plain``).

    Plain: unique, non-empty header names; every cell of every column a float that polars parses
    without help (no spaces, no empty cell, no missing field, no text such as ``NA``); no blank
    line (pandas skips it, polars would make a row of it); no ``-0`` or whole number beyond 2**53
    in a column of whole numbers (pandas reads it as integers, where -0 is 0). Then the values are
    pandas' values: every one of these parsers rounds each number to the nearest float64.
    """
    names = _header_names(path, comments)
    if not names or len({name.strip() for name in names}) != len(names) or not all(names):
        return None
    columns = _compiled_plain(path, comments, names)
    if columns is None:
        columns = _polars_plain(path, comments, names)
    if columns is None or any(_maybe_integers(values) for values in columns.values()):
        return None
    return names, columns


def _threads(size: int) -> int:
    """Threads for reading or writing ``size`` bytes of text: one below 1 MB, else the cores this
    process may run on (at most 8)."""
    if size < 1 << 20:
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, 8))


def _compiled() -> Any:
    """The compiled reader and writer (``_csvio.cpp``), None where the install could not build it."""
    try:
        import stiffcli.io._csvio as csvio  # type: ignore[import-not-found]
    except ImportError:
        return None
    return csvio


def _compiled_plain(path: Path, comments: int, names: list[str]) -> dict[str, np.ndarray] | None:
    """The columns as the compiled reader reads them: rows of plain decimal numbers only
    (``-1.5e-3``, ``.5``; no ``+``, ``inf``, ``nan``, space, quote, empty cell or blank line),
    every number rounded correctly, as polars and pandas round it; None where it was not built or
    the file is not that plain."""
    csvio = _compiled()
    if csvio is None:
        return None
    columns: list[np.ndarray] = []

    def allocate(rows: int) -> list[np.ndarray]:
        columns.extend(np.empty(rows) for _ in names)  # numpy's memory: huge pages for long logs
        return columns

    try:
        plain = csvio.read_plain(os.fsencode(path), comments + 1, len(names), _threads(path.stat().st_size), allocate)
    except OSError:
        return None  # the other readers say what is wrong
    return dict(zip(names, columns, strict=True)) if plain else None


def _polars_plain(path: Path, comments: int, names: list[str]) -> dict[str, np.ndarray] | None:
    """The columns as polars reads them (multi-threaded, and without pandas' start-up); None
    where polars does not read every cell as a float."""
    import polars as pl

    try:
        frame = pl.read_csv(
            path,
            skip_rows=comments,
            schema={name: pl.Float64 for name in names},
            raise_if_empty=True,
        )
    except (pl.exceptions.PolarsError, ValueError, OSError, UnicodeDecodeError):
        return None
    if frame.columns != names or any(frame.null_count().row(0)):
        return None
    # each column out of the frame as it is copied: the log is held about once
    return {name: frame.drop_in_place(name).to_numpy(writable=True) for name in names}


def _maybe_integers(values: np.ndarray) -> bool:
    """Whether pandas may have read the column as integers (every value whole) and then give other
    floats than the text's: 0.0 for -0, or a rounding of its own beyond 2**53."""
    with np.errstate(invalid="ignore"):
        head = values[:1024]
        if not np.all(np.floor(head) == head):  # a fraction early on: floats (most columns)
            return False
        negative_zero = np.signbit(values[values == 0]).any()
        if not negative_zero and not (values.size and np.abs(values).max() >= 2.0**53):
            return False
        return bool(np.all(np.floor(values) == values))


class _Table:
    """The columns of a CSV file, converted to float arrays on demand.

    A file of plain numbers up to ``WHOLE_FILE_BYTES`` is read by the compiled reader, else by
    polars (``_plain_numbers``).
    Every other file is parsed with pandas' default C parser: in one go up to ``WHOLE_FILE_BYTES``,
    else in chunks of rows with each numeric column kept as float64 pieces, so memory stays near
    the size of the arrays themselves on long logs. A used column that did not parse as numbers (in
    every chunk) sends the reading to the whole-file path with ``skipinitialspace``, whose values
    and errors (naming the value and its row) define the format.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.comments = _leading_comments(path)
        self.first_row = self.comments + 2  # the file line of the first sample, for messages
        self._spaced = False
        self._frame: Any = None
        self._pieces: dict[str, list[np.ndarray] | np.ndarray | None] = {}
        try:
            size = path.stat().st_size
        except OSError:
            size = 0  # the reading says what is wrong
        plain = _plain_numbers(path, self.comments) if 0 < size <= WHOLE_FILE_BYTES else None
        if plain is not None:
            names, columns = plain
            self.columns: list[str] = [name.strip() for name in names]
            self._pieces = dict(zip(self.columns, columns.values(), strict=True))
            self.rows = next(iter(columns.values())).shape[0]
        elif size > WHOLE_FILE_BYTES:
            self._read_chunks()
        else:
            self._read(skipinitialspace=False)

    def _read_chunks(self) -> None:
        import pandas as pd

        columns: list[str] | None = None
        rows = 0
        try:
            for chunk in pd.read_csv(self.path, chunksize=_CHUNK_ROWS, skiprows=self.comments or None):
                if columns is None:
                    columns = [str(c).strip() for c in chunk.columns]
                    self._pieces = {c: [] for c in columns}
                for raw_name, name in zip(chunk.columns, columns, strict=True):
                    pieces = self._pieces[name]
                    if not isinstance(pieces, list):
                        continue
                    col = chunk[raw_name]
                    if pd.api.types.is_bool_dtype(col) or not (
                        pd.api.types.is_float_dtype(col) or pd.api.types.is_integer_dtype(col)
                    ):
                        self._pieces[name] = None  # not numbers throughout: the whole-file path decides
                        continue
                    pieces.append(col.to_numpy(dtype=float))
                rows += len(chunk)
        except pd.errors.EmptyDataError as err:
            raise LogFormatError(f"{self.path} has no CSV header line") from err
        except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise LogFormatError(f"{self.path} is not a readable CSV log: {first}") from err
        if columns is None:  # a header and no rows: the whole-file path gives the columns
            self._read(skipinitialspace=False)
            return
        self.columns = columns
        self.rows = rows

    def _read(self, *, skipinitialspace: bool) -> None:
        import pandas as pd

        try:
            frame = pd.read_csv(self.path, skipinitialspace=skipinitialspace, skiprows=self.comments or None)
        except pd.errors.EmptyDataError as err:
            raise LogFormatError(f"{self.path} has no CSV header line") from err
        except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise LogFormatError(f"{self.path} is not a readable CSV log: {first}") from err
        frame.columns = [str(c).strip() for c in frame.columns]
        self._frame = frame
        self._spaced = skipinitialspace
        self.columns = list(frame.columns)
        self.rows = len(frame)

    def values(self, column: str) -> np.ndarray:
        """The column as float64, NaN for empty cells.

        Raises:
            LogFormatError: a value that is not a number (naming the value and its row).
        """
        pieces = self._pieces.get(column)
        if self._frame is None and pieces is not None:
            if isinstance(pieces, list):
                pieces = np.concatenate(pieces) if pieces else np.empty(0)
                self._pieces[column] = pieces  # the pieces are freed
            return pieces
        import pandas as pd

        if self._frame is None:
            self._pieces = {}
            self._read(skipinitialspace=False)
        raw = self._frame[column]
        if not self._spaced and not (pd.api.types.is_float_dtype(raw) or pd.api.types.is_integer_dtype(raw)):
            self._read(skipinitialspace=True)
        return _numeric(self._frame, column, self.path, self.first_row)


def _columns_for_axis(table: _Table, signal_map: Mapping[str, str], axis: str, several: bool) -> dict[str, str]:
    """Canonical signal -> column for one axis."""
    columns = set(table.columns)
    out: dict[str, str] = {}
    for name in CANONICAL_SIGNALS[1:]:
        if name in signal_map:
            text = signal_map[name]
            if AXIS_PLACEHOLDER in text:
                out[name] = text.replace(AXIS_PLACEHOLDER, axis)
            elif not several or name in SHARED_SIGNALS:
                out[name] = text
            else:
                raise ConfigError(
                    f"[signals] {name} = {text!r} is one column for every axis; with several axes write "
                    f'{name} = "{text}_{{axis}}" or another name with {{axis}} in it'
                )
            continue
        if f"{name}_{axis}" in columns:
            out[name] = f"{name}_{axis}"
        elif name in columns and (not several or name in SHARED_SIGNALS):
            out[name] = name
    return out


def _names(columns: Sequence[str]) -> str:
    """Column names for an error message, on one line: a name with a control character (a quoted
    header cell may hold a line break) is shown quoted and escaped."""
    return ", ".join(c if c.isprintable() else json.dumps(c) for c in columns)


def _axes_in(columns: Sequence[str]) -> list[str]:
    return [a for a in ("x", "y", "z") if f"force_{a}" in columns]


def read_csv_axes(
    path: Path, signal_map: Mapping[str, str] | None = None, axes: Sequence[str] = ("z",)
) -> dict[str, Log]:
    """Read a CSV log once and return one Log per task axis in ``axes``.

    Axis ``a`` takes each signal from the column ``<signal>_a`` when the file has it. With one axis,
    the plain canonical column stands in for a missing ``<signal>_a``; with several, only
    ``nominal_stiffness`` and ``stiffness`` may be shared (a plain ``force`` or ``command`` column
    cannot be three axes at once). A mapped name with ``{axis}`` in it is filled per axis.

    Raises:
        LogFormatError: unparsable CSV, no rows, non-numeric values in a used column.
        MissingSignalError: no time column, a mapped column that does not exist, an axis without
            a force column (naming the axes the file has).
        ConfigError: a mapping that cannot serve several axes.
    """
    signal_map = dict(signal_map or {})
    table = _Table(path)
    columns = table.columns
    time_col = signal_map.get("t", "t")
    if time_col not in columns:
        raise MissingSignalError(
            f"{path} has no time column {time_col!r} (columns: {_names(columns)}); "
            f'name it with [signals] t = "COLUMN" or --signal t=COLUMN'
        )
    several = len(axes) > 1
    maps: dict[str, dict[str, str]] = {}
    for axis in axes:
        found = _columns_for_axis(table, signal_map, axis, several)
        for name, column in found.items():
            if column not in columns:
                raise MissingSignalError(
                    f"{path} has no column {column!r} (mapped to {name!r}"
                    + (f" on axis {axis}" if AXIS_PLACEHOLDER in signal_map.get(name, "") else "")
                    + f"); columns: {_names(columns)}"
                )
        if "force" not in found and (several or _axes_in(columns)):
            have = _axes_in(columns)
            where = f"axes in the log: {', '.join(have)}" if have else "the log has no per-axis columns"
            if "force" in columns:
                where += " (its one axis is the column 'force': run it alone)"
            raise MissingSignalError(f"{path} has no axis {axis!r} (no column 'force_{axis}'); {where}")
        maps[axis] = found
    if table.rows == 0:
        raise LogFormatError(f"{path} has a header but no samples")
    t = table.values(time_col)
    cache: dict[str, np.ndarray] = {}
    logs: dict[str, Log] = {}
    for axis, found in maps.items():
        signals: dict[str, np.ndarray] = {}
        for name, column in found.items():
            if column not in cache:
                cache[column] = table.values(column)
            signals[name] = cache[column]
        sources = {"t": time_col, **found}
        notes = (f"skipped {table.comments} comment line(s) before the header",) if table.comments else ()
        logs[axis] = Log(path=path, t=t, signals=signals, sources=sources, notes=notes, first_row=table.first_row)
    return logs


def read_csv_log(path: Path, signal_map: Mapping[str, str] | None = None, *, axis: str = "z") -> Log:
    """Read a CSV log of one axis; ``signal_map`` maps canonical signal names to column names.

    Canonical columns that are present are read even when not mapped; columns that are neither
    mapped nor canonical are ignored. ``force_z`` (for ``axis = "z"``) wins over ``force``.

    Raises:
        LogFormatError: unparsable CSV, no rows, non-numeric values in a used column.
        MissingSignalError: no time column, a mapped column that does not exist, an axis the file's
            per-axis columns do not have.
    """
    return read_csv_axes(path, signal_map, (axis,))[axis]


def _header(names: Sequence[str]) -> bytes:
    buf = io.StringIO()
    _csv.writer(buf, lineterminator="\n").writerow(names)
    return buf.getvalue().encode()


def write_csv_columns(sink: Any, t: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
    """Write a ``t`` column and ``columns`` as CSV to ``sink`` (a path or a binary file object).

    Floats are written in shortest round-trip form, laid out as polars' CSV writer does (reading
    them back gives the same float64; ``0.0012``, ``1e-6``, ``800.0``, fixed-point for
    1e-5 <= |x| < 1e16), NaN as an empty cell, infinities as ``inf``.
    """
    names = ["t", *columns]
    arrays = [np.asarray(t, dtype=np.float64), *(np.asarray(v, dtype=np.float64) for v in columns.values())]
    if isinstance(sink, (str, Path)):
        with open(sink, "wb") as fh:
            _write_rows(fh, _header(names), arrays)
    else:
        _write_rows(sink, _header(names), arrays)


_PIECE_ROWS = 1 << 17  # rows formatted at a time: the text and polars' copies stay a few MB


def _write_rows(sink: Any, header: bytes, arrays: Sequence[np.ndarray]) -> None:
    """The header, then the rows of ``arrays`` (float64, one per column) as CSV text, a piece of
    rows at a time, formatted on every core without the GIL: by the compiled writer where it was
    built, else by polars, which gives the same text."""
    sink.write(header)
    rows = arrays[0].shape[0] if arrays else 0
    csvio = _compiled()
    if csvio is None:
        _write_rows_polars(sink, arrays, rows)
        return
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in arrays]
    threads = _threads(rows * len(arrays) * 20)
    fd = _file_descriptor(sink)
    if fd is not None and rows and hasattr(csvio, "write_rows"):
        sink.flush()  # the header first
        csvio.write_rows(fd, arrays, threads)
        return
    for lo in range(0, rows, 2 * _PIECE_ROWS):
        sink.write(csvio.format_rows(arrays, lo, min(rows, lo + 2 * _PIECE_ROWS), threads))


def _file_descriptor(sink: Any) -> int | None:
    """The descriptor of a sink that is a local file opened for writing, else None."""
    try:
        return int(sink.fileno())
    except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is both of the last two
        return None


def _write_rows_polars(sink: Any, arrays: Sequence[np.ndarray], rows: int) -> None:
    import polars as pl

    for lo in range(0, rows, _PIECE_ROWS):
        # positional names: the header is written above, quoted as the csv module quotes
        piece = pl.DataFrame(
            [pl.Series(str(i), a[lo : lo + _PIECE_ROWS], nan_to_null=True) for i, a in enumerate(arrays)]
        )
        piece.write_csv(sink, include_header=False)


def csv_text(t: np.ndarray, columns: Mapping[str, np.ndarray]) -> str:
    """CSV text with a ``t`` column first; floats in shortest round-trip form."""
    buf = io.BytesIO()
    write_csv_columns(buf, t, columns)
    return buf.getvalue().decode()


def write_csv_log(path: Path, t: np.ndarray, signals: Mapping[str, np.ndarray]) -> None:
    """Write a canonical CSV log (columns in canonical order; per-axis columns such as ``force_x``
    after the canonical ones, in the order given)."""
    ordered = {name: signals[name] for name in CANONICAL_SIGNALS[1:] if name in signals}
    ordered.update({name: v for name, v in signals.items() if name not in ordered})
    write_csv_columns(path, t, ordered)

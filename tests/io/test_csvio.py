"""The compiled CSV reader and writer (stiffcli/io/_csvio.cpp) against independent implementations:
polars' CSV writer and reader, Python's repr (shortest round-trip digits) and float(), pandas'
parser. Where the install could not build the module these tests are skipped: the polars path
then runs, which the rest of the suite covers."""

from __future__ import annotations

import io
import math
import os

import numpy as np
import pytest

import stiffcli.io.csv as csv_module
from stiffcli.io import csv_text, read_log, write_csv_log
from stiffcli.sim import SimConfig, StepInput, simulate

csvio = pytest.importorskip("stiffcli.io._csvio", reason="the compiled CSV reader was not built")


@pytest.fixture(scope="module")
def sim():
    """A short noisy run: every canonical signal, floats with full mantissas."""
    config = SimConfig(
        duration=0.3,
        stiffness=((0.0, 1500.0),),
        input_force=StepInput(steps=((0.05, -5.0),)),
        noise_std=0.04,
        bias=0.1,
        seed=11,
    )
    return simulate(config)


def _polars_text(values: np.ndarray) -> bytes:
    buf = io.BytesIO()
    csv_module._write_rows_polars(buf, [values], values.shape[0])
    return buf.getvalue()


def _awkward_values(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random bit patterns (every exponent, subnormals, NaNs), powers of two and their neighbours
    (the narrow lower interval), short decimals, the fixed-point limits 1e-5 and 1e16 and their
    neighbours, zeros and infinities."""
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64).view(np.float64)
    powers = np.ldexp(1.0, rng.integers(-1074, 1024, size=n // 4))
    short = np.round(10.0 ** rng.uniform(-7, 18, size=n // 4), int(rng.integers(0, 6))) * rng.choice([-1, 1], n // 4)
    edges = np.array([1e-5, 1e16, 1e15, 1e-4, 0.1, 0.3, 2.0**53, 2.0**-17, 0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324])
    edges = np.concatenate([edges, np.nextafter(edges, 0.0), np.nextafter(edges, np.inf)])
    return np.concatenate([bits, powers, np.nextafter(powers, 0.0), short, edges])


def test_the_text_is_polars_text_to_the_byte():
    rng = np.random.default_rng(20261217)
    values = _awkward_values(rng, 400_000)
    assert csvio.format_rows([values], 0, values.shape[0], 3) == _polars_text(values)


def test_every_value_reads_back_and_has_the_shortest_digits():
    """Against Python's repr (David Gay's shortest digits) and float(): each cell is the shortest
    decimal that reads back to the value, the nearest such one."""
    rng = np.random.default_rng(7)
    values = _awkward_values(rng, 40_000)
    values = values[np.isfinite(values)]
    cells = csvio.format_rows([values], 0, values.shape[0], 1).decode().splitlines()
    assert len(cells) == values.shape[0]
    for v, cell in zip(values.tolist(), cells, strict=True):
        assert float(cell) == v and math.copysign(1, float(cell)) == math.copysign(1, v), cell
        assert _digits(cell) == _digits(repr(v)), (cell, repr(v))


def test_fixed_point_cells_are_python_repr():
    """Where repr writes fixed-point too (1e-4 <= |v| < 1e16), the cell is repr's text: values of
    every digit count from 1 to 17, time stamps of an 833 Hz log, powers of two and their neighbours."""
    rng = np.random.default_rng(20261225)
    n = 60_000
    full = rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.integers(-4, 16, n)
    rounded = np.array([round(float(x), int(d)) for x, d in zip(full, rng.integers(-3, 17, n), strict=True)])
    stamps = np.arange(n) * 0.0012
    powers = np.ldexp(1.0, rng.integers(-13, 53, n // 10))
    values = np.concatenate([full, rounded, stamps, powers, np.nextafter(powers, 0.0), np.nextafter(powers, 1e300)])
    values = values[(np.abs(values) >= 1e-4) & (np.abs(values) < 1e16)]
    cells = csvio.format_rows([values], 0, values.shape[0], 2).decode().splitlines()
    assert cells == [repr(v) for v in values.tolist()]


def _digits(text: str) -> tuple[str, int]:
    """The significant digits of a decimal and the exponent of its first one."""
    mantissa, _, exp = text.lower().lstrip("-").partition("e")
    whole, _, fraction = mantissa.partition(".")
    digits = (whole + fraction).lstrip("0")
    lead = len(whole) - (len(whole + fraction) - len((whole + fraction).lstrip("0")))
    return digits.rstrip("0"), lead + int(exp or 0)


def test_nan_is_an_empty_cell_and_rows_join_columns_in_order():
    t = np.array([0.0, 0.5, 1.0])
    a = np.array([np.nan, 2.0, -np.inf])
    b = np.array([1e-6, np.nan, 800.0])
    assert csvio.format_rows([t, a, b], 0, 3, 1) == b"0.0,,1e-6\n0.5,2.0,\n1.0,-inf,800.0\n"
    assert csvio.format_rows([t, a, b], 1, 2, 1) == b"0.5,2.0,\n"


@pytest.mark.parametrize("rows", [0, 1, 40_000, 100_003])
def test_written_to_a_file_in_blocks_equals_the_text_in_one_piece(tmp_path, rows):
    rng = np.random.default_rng(rows)
    columns = [rng.standard_normal(rows) * 10.0 ** rng.integers(-8, 18, rows) for _ in range(3)]
    path = tmp_path / "rows.csv"
    with open(path, "wb") as fh:
        csvio.write_rows(fh.fileno(), columns, 3)
    assert path.read_bytes() == csvio.format_rows(columns, 0, rows, 2)


def test_a_failed_write_raises_oserror(tmp_path):
    read_end, write_end = os.pipe()
    os.close(read_end)  # writing to a pipe without a reader fails (EPIPE)
    try:
        with pytest.raises(OSError):
            csvio.write_rows(write_end, [np.arange(200_000.0)], 2)
    finally:
        os.close(write_end)


def test_columns_that_are_not_contiguous_float64_of_one_length_are_refused():
    with pytest.raises(ValueError):
        csvio.format_rows([np.arange(4.0), np.arange(3.0)], 0, 3, 1)
    with pytest.raises(ValueError):
        csvio.format_rows([np.arange(4, dtype=np.float32)], 0, 4, 1)
    with pytest.raises(ValueError):
        csvio.format_rows([np.arange(8.0)[::2]], 0, 4, 1)
    with pytest.raises(ValueError):
        csvio.format_rows([np.arange(4.0)], 2, 5, 1)


def test_csv_text_and_logs_are_the_same_without_the_compiled_writer(tmp_path, monkeypatch, sim):
    columns = {"coba": _awkward_values(np.random.default_rng(3), 2000)[:2000], "x": np.linspace(-1e17, 1e17, 2000)}
    t = np.arange(2000) * 0.0012
    compiled = csv_text(t, columns)
    write_csv_log(tmp_path / "compiled.csv", sim.t, sim.signals)
    monkeypatch.setattr(csv_module, "_compiled", lambda: None)
    assert csv_text(t, columns) == compiled
    write_csv_log(tmp_path / "polars.csv", sim.t, sim.signals)
    assert (tmp_path / "compiled.csv").read_bytes() == (tmp_path / "polars.csv").read_bytes()


def _read(path, monkeypatch, reader):
    """read_log with only the given plain-number reader ("compiled", "polars") or none (pandas)."""
    with monkeypatch.context() as m:
        if reader != "compiled":
            m.setattr(csv_module, "_compiled_plain", lambda *a: None)
        if reader == "pandas":
            m.setattr(csv_module, "_plain_numbers", lambda *a: None)
        log = read_log(path)
    return {"t": log.t, **log.signals}


def _same_bits(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k].view(np.int64), b[k].view(np.int64)) for k in a)


@pytest.mark.parametrize("threads", [1, 2, 5])
def test_random_decimals_read_as_polars_and_pandas_read_them(tmp_path, monkeypatch, threads):
    """Decimals of every length and exponent, with and without a fraction or exponent, signs, and
    ``\\r\\n`` line ends: the compiled reader's floats equal polars' and pandas' to the bit."""
    rng = np.random.default_rng(threads)
    n = 30_000
    mantissa = rng.integers(0, 10**17, size=(n, 2)).astype(str)
    cells = []
    for (a, b), e, kind in zip(mantissa, rng.integers(-30, 30, n), rng.integers(0, 5, n), strict=True):
        sign = "-" if kind % 2 else ""
        cells.append([f"{sign}{a[: 1 + kind * 3]}.{b}e{e}", f"{sign}{a}.{b[: kind + 1]}", f"{sign}{a[: kind + 1]}"])
    t = np.arange(n) * 0.0012
    body = "".join(f"{repr(float(ti))},{x},{y},{z}\r\n" for ti, (x, y, z) in zip(t, cells, strict=True))
    path = tmp_path / "decimals.csv"
    path.write_text("t,force,command,position\n" + body)
    monkeypatch.setattr(csv_module, "_threads", lambda size: threads)
    taken = []
    real = csv_module._compiled_plain
    monkeypatch.setattr(csv_module, "_compiled_plain", lambda *a: taken.append(real(*a)) or taken[-1])
    compiled = _read(path, monkeypatch, "compiled")
    assert taken and taken[0] is not None  # the compiled reader read it
    assert _same_bits(compiled, _read(path, monkeypatch, "polars"))
    assert _same_bits(compiled, _read(path, monkeypatch, "pandas"))


def _near_halfway(rng: np.random.Generator, n: int) -> list[str]:
    """Decimals of 15 to 19 significant digits within a rounding of the point halfway between two
    neighbouring doubles, whole numbers on and beside such points beyond 2**53, and cells at the
    limits of one-rounding reading (19 and 20 digits, 22 and 23, 27 and 28 after the point)."""
    from decimal import Decimal, localcontext
    from fractions import Fraction

    cells = []
    with localcontext() as context:
        context.prec = 60
        for d in rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.integers(-8, 12, n):
            half = (Fraction(float(d)) + Fraction(math.nextafter(float(d), math.inf))) / 2
            exact = Decimal(half.numerator) / Decimal(half.denominator)
            rounded = (format(Decimal(f"{exact:.{k}g}"), "f") for k in range(15, 20))
            cells += list(rounded)  # without an exponent, as loggers write them
    for k in range(54, 64):
        for middle in (2**k + 2 ** (k - 53), 2**k + 3 * 2 ** (k - 53)):
            cells += [str(middle + step) for step in (-1, 0, 1)] + [f"{middle}.0"]
    cells += ["9007199254740993", "9007199254740993.5", "1234567890123456789", "12345678901234567891"]
    cells += ["0." + "0" * 21 + "7", "0." + "0" * 22 + "7", "0." + "0" * 26 + "7", "0." + "0" * 27 + "7"]
    cells += ["-0.0", "0", ".5", "-.5", "5.", "000123.4500", "-0.000"]
    return cells


def test_decimals_near_halfway_between_doubles_read_as_python_float(tmp_path):
    """CPython's float() rounds correctly: the compiled reader's one-rounding paths must match it
    to the bit where rounding twice (to 64 bits, then to 53) would go the wrong way."""
    rng = np.random.default_rng(19)
    cells = _near_halfway(rng, 20_000)
    path = tmp_path / "near.csv"
    path.write_text("x\n" + "".join(c + "\n" for c in cells))
    columns: list[np.ndarray] = []
    assert csvio.read_plain(os.fsencode(path), 1, 1, 2, lambda rows: columns.extend([np.empty(rows)]) or columns)
    expected = np.array([float(c) for c in cells])
    assert np.array_equal(columns[0].view(np.int64), expected.view(np.int64))


_NOT_PLAIN = {
    "plus sign": b"1,+2,3\n",
    "inf": b"1,inf,3\n",
    "nan": b"1,nan,3\n",
    "space": b"1, 2,3\n",
    "empty cell": b"1,,3\n",
    "missing field": b"1,2\n",
    "extra field": b"1,2,3,4\n",
    "blank line": b"1,2,3\n\n",
    "quote": b'1,"2",3\n',
    "text after a number": b"1,2x,3\n",
    "a lone cr": b"1,2,3\r4,5,6\n",
    "beyond a double": b"1,1e400,3\n",
    "hex": b"1,0x10,3\n",
    "only a sign": b"1,-,3\n",
    "only a point": b"1,.,3\n",
}


@pytest.mark.parametrize("where", ["first row", "last row of many"])
@pytest.mark.parametrize("name", list(_NOT_PLAIN))
def test_a_row_that_is_not_plain_makes_the_file_not_plain(tmp_path, name, where):
    """Wherever the row is (in the last of three parts read side by side, or alone), the answer is
    False, and the file goes to polars and pandas, whose reading defines these cells."""
    good = b"".join(b"%d,%d.5,-%d\n" % (i, i, i) for i in range(50_000)) if where != "first row" else b""
    path = tmp_path / "log.csv"
    path.write_bytes(b"t,force,command\n" + good + _NOT_PLAIN[name])
    columns: list[np.ndarray] = []
    assert (
        csvio.read_plain(
            os.fsencode(path), 1, 3, 3, lambda rows: columns.extend(np.empty(rows) for _ in "abc") or columns
        )
        is False
    )
    assert csv_module._compiled_plain(path, 0, ["t", "force", "command"]) is None
    good_only = tmp_path / "good.csv"
    good_only.write_bytes(b"t,force,command\n" + (good or b"0,1,2\n"))
    assert csv_module._compiled_plain(good_only, 0, ["t", "force", "command"]) is not None


def test_plain_rows_are_read_into_the_columns_given_and_empty_text_is_not_plain(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(b"# robot\nt,force\n0,1.5\n0.5,-2e-3\n1,.25")
    columns = []
    assert csvio.read_plain(
        os.fsencode(path), 2, 2, 2, lambda rows: columns.extend([np.empty(rows), np.empty(rows)]) or columns
    )
    assert columns[0].tolist() == [0.0, 0.5, 1.0] and columns[1].tolist() == [1.5, -2e-3, 0.25]
    path.write_bytes(b"t,force\n")
    assert csvio.read_plain(os.fsencode(path), 1, 2, 1, lambda rows: pytest.fail("allocated")) is False
    with pytest.raises(OSError):
        csvio.read_plain(os.fsencode(tmp_path / "missing.csv"), 1, 2, 1, lambda rows: [])

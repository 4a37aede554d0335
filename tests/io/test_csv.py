"""CSV logs: writer -> reader round trips, column mapping and the errors a user meets."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.config import CANONICAL_SIGNALS
from stiffcli.errors import BadSamplesError, LogFormatError, MissingSignalError
from stiffcli.io import csv_text, read_log, write_csv_log
from stiffcli.io.csv import read_csv_log
from stiffcli.sim import SimConfig, StepInput, simulate

TS = 0.0012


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


def _small_csv(path, header, rows):
    path.write_text(header + "\n" + "".join(r + "\n" for r in rows))
    return path


def test_round_trip_is_exact(tmp_path, sim):
    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, sim.signals)
    log = read_csv_log(path)
    assert np.array_equal(log.t, sim.t)
    assert set(log.signals) == set(CANONICAL_SIGNALS[1:])
    for name, values in sim.signals.items():
        assert log.signals[name].dtype == np.float64
        assert np.array_equal(log.signals[name], values), name
    assert log.sources == {name: name for name in CANONICAL_SIGNALS}
    assert len(log) == sim.t.shape[0]


def test_round_trip_of_extreme_floats(tmp_path):
    rng = np.random.default_rng(5)
    values = rng.standard_normal(2000) * 10.0 ** rng.uniform(-300, 300, 2000)
    values[:4] = [5e-324, -0.0, 1.7976931348623157e308, 0.1 + 0.2]
    t = np.arange(2000) * TS
    path = tmp_path / "extreme.csv"
    write_csv_log(path, t, {"force": values})
    log = read_csv_log(path)
    assert np.array_equal(log.signals["force"], values)
    assert np.array_equal(log.t, t)
    # shortest round-trip form: 0.1 + 0.2 is written as repr() writes it, not rounded
    assert repr(0.1 + 0.2) in path.read_text()


def test_writer_puts_columns_in_canonical_order(tmp_path, sim):
    shuffled = {name: sim.signals[name] for name in reversed(list(sim.signals))}
    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, shuffled)
    assert path.read_text().splitlines()[0].split(",") == list(CANONICAL_SIGNALS)


def test_csv_text_puts_t_first_and_keeps_given_columns():
    text = csv_text(np.array([0.0, TS]), {"b": np.array([1.0, 2.0]), "a": np.array([3, 4])})
    lines = text.splitlines()
    assert lines[0] == "t,b,a" and len(lines) == 3 and text.endswith("\n")
    assert [[float(v) for v in line.split(",")] for line in lines[1:]] == [[0.0, 1.0, 3.0], [TS, 2.0, 4.0]]


def test_csv_text_writes_nan_as_an_empty_cell_and_quotes_odd_names():
    text = csv_text(np.array([0.0, TS]), {"a,b": np.array([np.nan, 1.5]), "c": np.array([np.inf, -0.0])})
    assert text.splitlines() == ['t,"a,b",c', "0.0,,inf", "0.0012,1.5,-0.0"]


def test_writer_is_exact_on_a_long_log(tmp_path):
    """Many rows (several write batches) come back bit for bit, and in order."""
    rng = np.random.default_rng(21)
    n = 200_003
    values = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 12, n)
    t = np.arange(n) * TS
    path = tmp_path / "long.csv"
    write_csv_log(path, t, {"force": values, "command": -values})
    log = read_csv_log(path)
    assert np.array_equal(log.t, t)
    assert np.array_equal(log.signals["force"], values)
    assert np.array_equal(log.signals["command"], -values)


def test_signal_map_reads_renamed_column(tmp_path):
    path = _small_csv(tmp_path / "fz.csv", "t,Fz,force,command", ["0.0,-1.5,9,0.25", "0.0012,-2.5,9,0.5"])
    log = read_csv_log(path, {"force": "Fz"})
    assert np.array_equal(log.signals["force"], [-1.5, -2.5])  # Fz wins over a column called force
    assert np.array_equal(log.signals["command"], [0.25, 0.5])
    assert log.sources["force"] == "Fz"
    assert log.sources["command"] == "command"


def test_signal_map_renames_time_column(tmp_path):
    path = _small_csv(tmp_path / "time.csv", "time,force", ["0.5,1", "0.5012,2"])
    log = read_csv_log(path, {"t": "time"})
    assert np.array_equal(log.t, [0.5, 0.5012])
    assert log.sources["t"] == "time"


def test_headers_and_values_with_spaces_are_read(tmp_path):
    path = _small_csv(tmp_path / "spaced.csv", "t, force , command", ["0.0, 1.25, 2", "0.0012,  3.5, 4"])
    log = read_csv_log(path)
    assert np.array_equal(log.signals["force"], [1.25, 3.5])
    assert np.array_equal(log.signals["command"], [2.0, 4.0])


def test_unknown_columns_are_ignored_even_if_not_numeric(tmp_path):
    path = _small_csv(tmp_path / "extra.csv", "t,force,label", ["0.0,1,left", "0.0012,2,right"])
    log = read_csv_log(path)
    assert set(log.signals) == {"force"}


def test_mapped_column_that_does_not_exist(tmp_path):
    path = _small_csv(tmp_path / "run.csv", "t,force,command", ["0.0,1,2"])
    with pytest.raises(MissingSignalError, match=r"no column 'Fz' \(mapped to 'force'\)") as info:
        read_csv_log(path, {"force": "Fz"})
    assert "columns: t, force, command" in str(info.value)


def test_missing_time_column(tmp_path):
    path = _small_csv(tmp_path / "not.csv", "time,force", ["0.0,1"])
    with pytest.raises(MissingSignalError, match=r"no time column 't'.*--signal t=COLUMN"):
        read_csv_log(path)


def test_non_numeric_value_names_column_and_row(tmp_path):
    path = _small_csv(tmp_path / "bad.csv", "t,force,command", ["0.0,1,2", "0.0012,1,2", "0.0024,oops,2"])
    with pytest.raises(LogFormatError, match=r"column 'force' is not numeric: 'oops' at row 4"):
        read_csv_log(path)


def test_non_numeric_time_stamp_names_row(tmp_path):
    path = _small_csv(tmp_path / "bad.csv", "t,force", ["0.0,1", "noon,1"])
    with pytest.raises(LogFormatError, match=r"column 't' is not numeric: 'noon' at row 3"):
        read_csv_log(path)


def test_empty_cell_becomes_nan_not_an_error(tmp_path):
    path = _small_csv(tmp_path / "gap.csv", "t,force", ["0.0,1", "0.0012,"])
    log = read_csv_log(path)
    assert log.signals["force"][0] == 1.0 and np.isnan(log.signals["force"][1])


def test_header_only_file(tmp_path):
    path = _small_csv(tmp_path / "head.csv", "t,force,command", [])
    with pytest.raises(LogFormatError, match="header but no samples") as info:
        read_csv_log(path)
    assert not isinstance(info.value, MissingSignalError)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("")
    with pytest.raises(LogFormatError, match="no CSV header"):
        read_csv_log(path)


def test_the_sidecar_comes_with_the_log_in_estimate_not_in_the_reader(tmp_path, sim):
    from stiffcli.app.estimate import estimate_log

    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, sim.signals)
    (tmp_path / "run.toml").write_text('[model]\nts = 0.0012\nkd = 12.5\n\n[simulate]\nscenario = "step"\n')
    log = read_log(path)
    assert log.meta == {} and log.meta_sources == () and log.notes == ()
    log = estimate_log(path).axes[0].log
    assert log.meta == {"model": {"ts": 0.0012, "kd": 12.5}, "simulate": {"scenario": "step"}}
    assert any("run.toml" in note for note in log.notes)
    assert np.array_equal(log.signals["force"], sim.signals["force"])


def test_read_log_without_sidecar_has_no_meta(tmp_path, sim):
    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, sim.signals)
    log = read_log(path)
    assert log.meta == {} and log.notes == ()


@pytest.mark.parametrize("chunked", [False, True])
@pytest.mark.parametrize("bom", [b"", b"\xef\xbb\xbf"])
def test_comment_lines_before_the_header_are_skipped(tmp_path, monkeypatch, sim, chunked, bom):
    import stiffcli.io.csv as csv_module

    if chunked:
        monkeypatch.setattr(csv_module, "WHOLE_FILE_BYTES", 0)
    body = tmp_path / "body.csv"
    write_csv_log(body, sim.t, sim.signals)
    path = tmp_path / "commented.csv"
    path.write_bytes(bom + b"# robot: ur5e, wrist F/T sensor\n  # units: N, m, s\n#\n" + body.read_bytes())
    log = read_csv_log(path)
    assert np.array_equal(log.t, sim.t)
    for name, values in sim.signals.items():
        assert np.array_equal(log.signals[name], values), name
    assert log.first_row == 5
    assert any("3 comment line(s)" in note for note in log.notes)
    plain = read_csv_log(body)
    assert plain.first_row == 2 and plain.notes == ()


def test_rows_named_in_errors_count_the_comment_lines(tmp_path):
    """Row numbers are file lines: the user opens the file at the line the message names."""
    from stiffcli.app.estimate import estimate_log
    from stiffcli.errors import TimeStampError

    head = "# exported by a logger\n# second comment\nt,force,command\n"  # the first sample is line 4
    rows = [f"{k * TS!r},-1.0,0.0\n" for k in range(10)]
    bad = _small_csv(tmp_path / "text.csv", head.rstrip("\n"), [r.rstrip("\n") for r in rows])
    lines = bad.read_text().splitlines()
    lines[8] = lines[8].replace("-1.0", "oops")  # file line 9
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogFormatError, match=r"'oops' at row 9\b"):
        read_csv_log(bad)
    back = tmp_path / "back.csv"
    lines = (head + "".join(rows)).splitlines()
    lines[6], lines[7] = lines[7], lines[6]  # file lines 7 and 8: time goes backwards at line 8
    back.write_text("\n".join(lines) + "\n")
    with pytest.raises(TimeStampError, match=r"backwards at row 8 "):
        estimate_log(back)
    nan = tmp_path / "nan.csv"
    lines = (head + "".join(rows)).splitlines()
    lines[9] = lines[9].replace("-1.0", "nan")  # file line 10
    nan.write_text("\n".join(lines) + "\n")
    with pytest.raises(BadSamplesError, match=r"the first at row 10 "):
        estimate_log(nan)


_VARIANTS = {
    "plain": b"t,force,command\n0,1.5,-2\n0.0012,2.5e-3,3\n",
    "integers": b"t,force,command\n0,1,-2\n1,2,3\n",
    "negative zero in integers": b"t,force,command\n0,-0,1\n1,2,3\n",
    "negative zero in floats": b"t,force,command\n0,-0.0,1\n1,2.5,3\n",
    "negative zero beside fractions": b"t,force,command\n0,-0,1\n1,2.5,3\n",
    "negative zero beside whole floats": b"t,force,command\n0,-0,1\n1,2.0,3\n",
    "whole numbers beyond 2**53": b"t,force,command\n0,9007199254740993,1\n1,18446744073709551617,3\n",
    "a whole float beyond 2**53": b"t,force,command\n0,9007199254740993.0,1\n1,2,3\n",
    "extreme": b"t,force,command\n0,5e-324,1.7976931348623157e308\n1,1e400,-1e-400\n",
    "nan and inf": b"t,force,command\n0,nan,inf\n1,NaN,-inf\n2,Infinity,-Infinity\n",
    "na text": b"t,force,command\n0,NA,1\n1,2,3\n",
    "empty cell": b"t,force,command\n0,,1\n1,2,3\n",
    "missing field": b"t,force,command\n0,1\n1,2,3\n",
    "extra field": b"t,force,command\n0,1,2,3\n1,2,3\n",
    "blank line": b"t,force,command\n0,1,2\n\n1,2,3\n",
    "spaces": b"t, force ,command\n0, 1.5,2 \n1,2,3\n",
    "quoted": b't,"force",command\n0,"1.5",2\n1,2,3\n',
    "crlf": b"t,force,command\r\n0,1.5,2\r\n1,2,3\r\n",
    "bom and comments": b"\xef\xbb\xbf# robot\n# units\nt,force,command\n0,1.5,2\n1,2,3\n",
    "text in a column": b"t,force,command,label\n0,1.5,2,left\n1,2,3,right\n",
    "text in force": b"t,force,command\n0,abc,2\n1,2,3\n",
    "duplicate names": b"t,force,force\n0,1,2\n1,2,3\n",
    "empty name": b"t,force,\n0,1,2\n1,2,3\n",
    "header only": b"t,force,command\n",
    "no final newline": b"t,force,command\n0,1.5,2\n1,2,3",
    "booleans": b"t,force,command\n0,True,2\n1,False,3\n",
    "hex": b"t,force,command\n0,0x10,2\n1,2,3\n",
}


@pytest.mark.parametrize("name", list(_VARIANTS))
def test_plain_number_files_read_by_polars_as_pandas_reads_them(tmp_path, monkeypatch, name):
    """polars reads files of plain numbers; every file must give what pandas' reading gives: the
    same values to the bit (-0.0 apart from 0.0), rows and notes, or the same error."""
    import stiffcli.io.csv as csv_module

    path = tmp_path / "log.csv"
    path.write_bytes(_VARIANTS[name])

    def read():
        try:
            log = read_csv_log(path)
        except LogFormatError as err:
            return type(err), str(err)
        arrays = {"t": log.t, **log.signals}
        bits = {
            k: (np.isnan(v).tolist(), np.where(np.isnan(v), 0.0, v).view(np.int64).tolist()) for k, v in arrays.items()
        }
        return bits, log.first_row, log.notes, log.sources

    got = read()
    monkeypatch.setattr(csv_module, "_plain_numbers", lambda path, comments: None)  # pandas only
    assert got == read()


def test_a_log_of_plain_numbers_is_read_by_polars(tmp_path, monkeypatch, sim):
    """The fast path is taken for the logs stiffcli and controllers write, and gives the values."""
    import stiffcli.io.csv as csv_module

    signals = {**sim.signals, "force": sim.signals["force"].copy()}
    signals["force"][0] = -0.0  # a -0 among fractions is read as -0.0 by pandas too
    path = tmp_path / "run.csv"
    write_csv_log(path, sim.t, signals)
    taken = []
    real = csv_module._plain_numbers
    monkeypatch.setattr(csv_module, "_plain_numbers", lambda *a: taken.append(real(*a)) or taken[-1])
    log = read_csv_log(path)
    assert taken and taken[0] is not None
    assert np.array_equal(log.t, sim.t)
    assert np.signbit(log.signals["force"][0])
    for name, values in signals.items():
        assert np.array_equal(log.signals[name], values), name
        log.signals[name][0] = 0.0  # writable, as pandas' arrays are

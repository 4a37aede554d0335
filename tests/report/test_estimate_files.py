"""estimates.csv: every estimate and quality read back from the file is the very float64 the run
gave (NaN as an empty cell), written in its shortest round-trip form."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.report.estimate_files import estimate_columns, write_estimate_outputs

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _read_back(path: Path) -> dict[str, np.ndarray]:
    """The file's columns parsed with Python's own float() (correctly rounded), not stiffcli's reader."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    return {name: np.array([float(r[i]) if r[i] else np.nan for r in body]) for i, name in enumerate(header)}


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit (-0.0 apart from 0.0), NaN equal to NaN."""
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))


@pytest.mark.parametrize(
    ("log", "names"),
    [("sponge_contact_ks500.csv", ("coba", "coba-window", "asba", "rls", "rls-joint")), ("matched_ks1000.csv", ())],
)
def test_estimates_read_back_bit_for_bit(tmp_path, log, names):
    result = estimate_log(SAMPLES / log, estimators=names or None)
    write_estimate_outputs(result, tmp_path / "out", plots=False)
    got = _read_back(tmp_path / "out" / "estimates.csv")
    want = {"t": result.t, **estimate_columns(result)}
    assert list(got) == list(want)
    for name, values in want.items():
        assert _same_bits(got[name], np.asarray(values, dtype=float)), name


def test_every_float_is_written_in_its_shortest_round_trip_form(tmp_path):
    """Each cell holds as few significant digits as repr() needs for that float (not a fixed
    precision that would round, nor 17 digits that bloat the file), and reads back to its bits."""
    from stiffcli.io.csv import write_csv_columns

    rng = np.random.default_rng(3)
    n = 5000
    values = rng.standard_normal(n) * 10.0 ** rng.uniform(-320, 308, n)
    values[:9] = [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1 + 0.2, 1e22, 1e-7, 800.0]
    held = np.repeat(values[::50], 50)  # a held estimate: long runs of one value
    t = np.arange(n) * 0.0012
    path = tmp_path / "estimates.csv"
    write_csv_columns(path, t, {"k": values, "held": held})
    got = _read_back(path)
    for name, want in (("t", t), ("k", values), ("held", held)):
        assert _same_bits(got[name], want), name
    cells = [row[1] for row in csv.reader(path.read_text().splitlines()[1:])]

    def digits(text: str) -> int:
        mantissa = text.lower().lstrip("-").split("e")[0].replace(".", "").strip("0")
        return max(len(mantissa), 1)

    for cell, v in zip(cells, values, strict=True):
        assert digits(cell) == digits(repr(float(v))), (cell, repr(float(v)))


def test_the_table_started_before_judging_holds_the_judged_estimates(tmp_path):
    """estimate_log hands its estimates over once, before any summary exists; the folder written
    from them equals the one written from the judged result."""
    from stiffcli.report.estimate_files import estimate_outputs

    handed = []
    with estimate_outputs(tmp_path / "early", plots=False) as outputs:

        def start(early):
            handed.append(early)
            assert all(a.summaries == {} and a.warnings == () for a in early.axes)
            outputs.start_table(early)

        result = estimate_log(SAMPLES / "sponge_contact_ks500.csv", estimators=("coba", "asba"), on_estimates=start)
        outputs.finish(result)
    assert len(handed) == 1 and all(a.summaries for a in result.axes)
    write_estimate_outputs(result, tmp_path / "late", plots=False)
    for name in ("estimates.csv", "summary.json"):
        assert (tmp_path / "early" / name).read_bytes() == (tmp_path / "late" / name).read_bytes(), name


def test_an_error_while_judging_leaves_no_output_and_keeps_its_own_message(tmp_path, monkeypatch):
    """The table is being written when the judging fails: the folder is not made, no staging
    folder stays behind, and the error is the judging's, though an OSError (not a failure to write)."""
    import stiffcli.app.estimate as app_estimate
    from stiffcli.errors import LogNotFoundError, OutputError
    from stiffcli.report.estimate_files import estimate_outputs

    def fail(*args, **kwargs):
        raise LogNotFoundError("the estimates could not be judged: a file they need is gone")

    monkeypatch.setattr(app_estimate, "_judge_axis", fail)
    with pytest.raises(LogNotFoundError) as caught:
        with estimate_outputs(tmp_path / "out", plots=False) as outputs:
            outputs.finish(estimate_log(SAMPLES / "sponge_contact_ks500.csv", on_estimates=outputs.start_table))
    assert not isinstance(caught.value, OutputError) and "judged" in str(caught.value)
    assert list(tmp_path.iterdir()) == []

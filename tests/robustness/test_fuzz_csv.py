"""The CSV reader and ``stiffcli estimate`` on arbitrary text and bytes.

Whatever the file holds, reading it gives a Log or a StiffcliError, and the command either
succeeds with finite outputs or prints one ``Error: ...`` line and exits with status 1: no
traceback, no output folder left behind, nothing overwritten without --force. NaN and inf samples
give an error that names the signal and the first bad row and time.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from stiffcli.errors import BadSamplesError, StiffcliError
from stiffcli.io import read_log
from tests.cli_helpers import invoke
from tests.robustness.fuzzkit import ROBUST_FILES, SAMPLES, tree_digest

TS = 0.0012
SAMPLE = SAMPLES / "under_ks2000_ksn1000.csv"
SAMPLE_BYTES = SAMPLE.read_bytes()
HEADER = ("t", "force", "command", "reference", "position", "active_state", "nominal_stiffness", "stiffness")

# cells a hand-made or damaged log may hold
junk_cells = st.sampled_from(
    ["", " ", "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e309", "-1e309", "NA", "null", "abc", "1,5",
     "0x10", "1e-320", "+3", "  7 ", "\"4\"", "True", "1.0.0", "--1", "é", "\t"]
)  # fmt: skip
numbers = st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr)


@st.composite
def csv_texts(draw):
    """A log that starts out valid (uniform t at ts, the canonical columns) and is then damaged."""
    n = draw(st.integers(0, 40))
    columns = list(draw(st.lists(st.sampled_from(HEADER[1:]), unique=True, max_size=7)))
    if draw(st.booleans()):
        columns.insert(0, "t")
    if draw(st.integers(0, 4)) == 0:
        columns.append(draw(st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=8)))
    rows = [[repr(round(k * TS, 10))] + [repr(float(np.sin(k + j))) for j in range(len(columns) - 1)] for k in range(n)]
    rows = [r[: len(columns)] for r in rows]
    for _ in range(draw(st.integers(0, 6))):
        if not rows or not columns:
            break
        i, j = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(columns) - 1))
        kind = draw(st.sampled_from(["junk", "number", "ragged", "duplicate", "swap", "blank"]))
        if kind in ("junk", "number") and j >= len(rows[i]):
            continue  # a row already cut short
        if kind == "junk":
            rows[i][j] = draw(junk_cells)
        elif kind == "number":
            rows[i][j] = draw(numbers)
        elif kind == "ragged":
            rows[i] = rows[i][: draw(st.integers(0, len(rows[i])))] + draw(st.lists(numbers, max_size=2))
        elif kind == "duplicate":
            rows.insert(i, list(rows[i]))
        elif kind == "swap" and i + 1 < len(rows):
            rows[i], rows[i + 1] = rows[i + 1], rows[i]
        else:
            rows.insert(i, [])
    sep = draw(st.sampled_from([",", ",", ",", ";", ", "]))
    text = "\n".join([sep.join(columns)] + [sep.join(r) for r in rows])
    if draw(st.booleans()):
        text += "\n"
    if draw(st.integers(0, 5)) == 0:
        text = "\ufeff" + text
    if draw(st.integers(0, 5)) == 0:
        text = text.replace("\n", "\r\n")
    return text


def _estimate(args, cwd: Path):
    """The estimate command with coba in-process; returns (exit code, stdout, stderr)."""
    result = invoke("estimate", "-e", "coba", *args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback: the bug this file looks for
    return result.exit_code, result.stdout, result.stderr


def _check_outcome(code, out, err, outdir: Path):
    if code in (0, 1) and currently_in_test_context():
        event(f"exit status {code}" + ("" if code == 0 else ": " + re.sub(r"\S*/\S*|-?\d[\d.e+-]*", "N", err)[7:50]))
    assert "Traceback" not in out + err
    if code == 0:
        estimates = pd.read_csv(outdir / "estimates.csv")
        assert np.isfinite(estimates["coba"].to_numpy()).all()
        summary = json.loads((outdir / "summary.json").read_text())
        assert summary["samples"] == len(estimates)
    else:
        assert code == 1, (code, err)
        lines = err.strip().split("\n")  # only newlines break a terminal line
        assert len(lines) == 1 and lines[0].startswith("Error: "), err
        assert not outdir.exists(), "an output folder was left behind on error"
        assert not [p for p in outdir.parent.iterdir() if p.name.startswith(f".{outdir.name}.")], "a staging folder"


@ROBUST_FILES
@given(text=csv_texts())
def test_read_log_on_damaged_csv_text_gives_a_log_or_our_error(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.csv"
        path.write_text(text, encoding="utf-8")
        try:
            log = read_log(path)
        except StiffcliError:
            return
        assert log.t.dtype == float and all(v.shape == log.t.shape for v in log.signals.values())


@ROBUST_FILES
@given(text=csv_texts())
def test_estimate_on_damaged_csv_text_succeeds_or_prints_one_error_line(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.csv"
        path.write_text(text, encoding="utf-8")
        outdir = Path(tmp) / "out"
        code, out, err = _estimate([str(path), "-o", str(outdir), "--no-plots"], Path(tmp))
        _check_outcome(code, out, err, outdir)


@ROBUST_FILES
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass")))
def test_estimate_on_arbitrary_bytes_succeeds_or_prints_one_error_line(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.csv"
        path.write_bytes(data)
        outdir = Path(tmp) / "out"
        code, out, err = _estimate([str(path), "-o", str(outdir), "--no-plots"], Path(tmp))
        _check_outcome(code, out, err, outdir)


@st.composite
def damaged_samples(draw):
    """A shipped sample log, truncated anywhere or with bits flipped anywhere (name and sidecar kept)."""
    data = bytearray(SAMPLE_BYTES)
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    for _ in range(draw(st.integers(0 if len(data) < len(SAMPLE_BYTES) else 1, 8))):
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        data[i] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)


@ROBUST_FILES
@given(data=damaged_samples())
def test_estimate_on_truncated_and_bit_flipped_sample_logs(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / SAMPLE.name
        path.write_bytes(data)
        (Path(tmp) / SAMPLE.with_suffix(".toml").name).write_bytes(SAMPLE.with_suffix(".toml").read_bytes())
        outdir = Path(tmp) / "out"
        code, out, err = _estimate([str(path), "-o", str(outdir), "--no-plots"], Path(tmp))
        _check_outcome(code, out, err, outdir)


@ROBUST_FILES
@given(
    signal=st.sampled_from(["force", "command"]),
    row=st.integers(0, 1665),
    bad=st.sampled_from(["nan", "NaN", "inf", "-inf", "", "Infinity", "1e999"]),
    count=st.integers(1, 3),
)
def test_nan_and_inf_samples_name_the_signal_and_the_first_bad_row(signal, row, bad, count):
    frame_lines = SAMPLE_BYTES.decode().splitlines()
    col = HEADER.index(signal)
    rows = sorted({row + 37 * k for k in range(count) if row + 37 * k <= 1665})
    for r in rows:
        cells = frame_lines[r + 1].split(",")
        cells[col] = bad
        frame_lines[r + 1] = ",".join(cells)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / SAMPLE.name
        path.write_text("\n".join(frame_lines) + "\n")
        (Path(tmp) / SAMPLE.with_suffix(".toml").name).write_bytes(SAMPLE.with_suffix(".toml").read_bytes())
        outdir = Path(tmp) / "out"
        code, out, err = _estimate([str(path), "-o", str(outdir), "--no-plots"], Path(tmp))
        _check_outcome(code, out, err, outdir)
        assert code == 1
        first = rows[0]
        t = first * TS
        assert f"signal {signal!r}" in err
        assert f"at row {first + 2} " in err, err  # row N is line N of the file
        m = re.search(r"\(t = ([^ ]+) s\)", err)
        assert m and math.isclose(float(m.group(1)), t, rel_tol=1e-5, abs_tol=1e-9), err
        assert f"{len(rows)} NaN or infinite" in err


def test_a_nan_in_the_library_path_is_a_bad_samples_error(tmp_path):
    from stiffcli.app.estimate import estimate_log

    lines = SAMPLE_BYTES.decode().splitlines()
    cells = lines[11].split(",")
    cells[1] = "nan"
    lines[11] = ",".join(cells)
    path = tmp_path / SAMPLE.name
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        BadSamplesError, match=r"signal 'force' \(column 'force'\) has 1 NaN .* at row 12 \(t = 0.012 s\)"
    ):
        estimate_log(path)


def test_nothing_is_overwritten_without_force(tmp_path):
    outdir = tmp_path / "out"
    outdir.mkdir()
    (outdir / "estimates.csv").write_text("mine\n")
    before = tree_digest(outdir)
    code, out, err = _estimate([str(SAMPLE), "-o", str(outdir), "--no-plots"], tmp_path)
    assert code == 1 and err.startswith("Error: output folder") and "--force" in err
    assert tree_digest(outdir) == before
    code, out, err = _estimate([str(SAMPLE), "-o", str(outdir), "--no-plots", "--force"], tmp_path)
    assert code == 0 and tree_digest(outdir) != before


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"t,force,command\n",
        b"t,force,command\n0,1,2\n0.0012,nan,2\n0.0024,1,2\n",
        SAMPLE_BYTES[: len(SAMPLE_BYTES) // 2 + 7],
        b"\x89PNG\r\n\x1a\n" + SAMPLE_BYTES[:50],
    ],
    ids=["empty", "header-only", "nan", "truncated", "png"],
)
def test_the_installed_command_on_broken_logs(tmp_path, content):
    """A few real processes: the console script, its exit status and its standard error."""
    path = tmp_path / "run.csv"
    path.write_bytes(content)
    exe = Path(sys.executable).with_name("stiffcli")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "stiffcli"]
    proc = subprocess.run(
        [*cmd, "estimate", str(path), "-o", str(tmp_path / "out"), "--no-plots"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    _check_outcome(proc.returncode, proc.stdout, proc.stderr, tmp_path / "out")
    if content != SAMPLE_BYTES[: len(SAMPLE_BYTES) // 2 + 7]:
        assert proc.returncode == 1


def _variants() -> dict[str, str]:
    src = SAMPLE_BYTES.decode()
    lines = src.splitlines()
    return {
        "bom": "\ufeff" + src,
        "crlf": src.replace("\n", "\r\n"),
        "blank-line": "\n".join(lines[:10] + [""] + lines[10:]) + "\n",
        "space-after-comma": "\n".join(", ".join(row.split(",")) for row in lines) + "\n",
        "quoted-cells": "\n".join(",".join(f'"{c}"' for c in row.split(",")) for row in lines) + "\n",
        "padded-header": " " + lines[0].replace(",", " , ") + " \n" + "\n".join(lines[1:]) + "\n",
        "no-final-newline": src.rstrip("\n"),
    }


@pytest.mark.parametrize("variant", list(_variants()))
def test_common_spellings_of_one_log_read_the_same(tmp_path, variant):
    """Spreadsheet and logger exports differ in BOMs, line ends, padding and quoting, not in data."""
    path = tmp_path / SAMPLE.name
    path.write_text(_variants()[variant], encoding="utf-8", newline="")
    got, want = read_log(path), read_log(SAMPLE)
    assert np.array_equal(got.t, want.t)
    assert got.signals.keys() == want.signals.keys()
    for name, values in want.signals.items():
        assert np.array_equal(got.signals[name], values), name


@pytest.mark.parametrize(
    ("command", "existing"),
    [
        (["simulate", "run.csv", "--scenario", "step", "--ks", "2000", "--duration", "0.2"], ["run.csv"]),
        (["simulate", "run.csv", "--scenario", "step", "--ks", "2000", "--duration", "0.2"], ["run.toml"]),
        (["simulate", "run.mcap", "--format", "mcap", "--scenario", "step", "--duration", "0.2"], ["run.mcap"]),
        (["simulate", "run.bag", "--format", "bag", "--scenario", "step", "--duration", "0.2"], ["run.bag"]),
        (["compare", str(SAMPLE), "-o", "cmp", "--no-plots"], ["cmp/metrics.csv"]),
        (["train-anne", str(SAMPLE), "-o", "anne.pt", "--max-epochs", "1"], ["anne.pt"]),
    ],
    ids=["simulate-csv", "simulate-sidecar", "simulate-mcap", "simulate-bag", "compare", "train-anne"],
)
def test_no_command_overwrites_without_force(tmp_path, monkeypatch, command, existing):
    monkeypatch.chdir(tmp_path)
    for name in existing:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("mine\n")
    before = tree_digest(tmp_path)
    result = invoke(*command)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith("Error: ") and "--force" in result.stderr and result.stderr.count("\n") == 1
    assert tree_digest(tmp_path) == before


def test_a_header_cell_with_a_line_break_still_gives_one_error_line(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text('"time\nstamp",force,command\n0,1,2\n0.0012,1,2\n')
    code, out, err = _estimate([str(path), "-o", str(tmp_path / "out"), "--no-plots"], tmp_path)
    _check_outcome(code, out, err, tmp_path / "out")

"""Time stamps against the model's sampling time T_s."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.errors import LogFormatError, TimeStampError
from stiffcli.io import check_timebase

TS = 0.0012


def _regular(n=500, ts=TS, t0=0.0):
    return t0 + np.arange(n) * ts


def test_regular_stamps_pass_and_report_rate():
    info = check_timebase(_regular(), TS)
    assert info.rate_hz == pytest.approx(1 / TS, rel=1e-9)
    assert info.median_period == pytest.approx(TS, rel=1e-9)
    assert info.max_jitter < 1e-15
    assert info.jittered == 0


def test_offset_start_time_is_fine():
    info = check_timebase(_regular(t0=1.7e9), TS)  # a wall-clock epoch stamp: ~1e-7 s resolution
    assert info.rate_hz == pytest.approx(1 / TS, rel=1e-3)


def test_small_jitter_passes_and_is_counted():
    rng = np.random.default_rng(42)
    t = _regular(2000) + rng.uniform(-0.05, 0.05, 2000) * TS
    dev = np.abs(np.diff(t) - TS)
    expected = int((dev > 0.01 * TS).sum())
    info = check_timebase(t, TS)
    assert 0 < expected < 1999  # the test means something
    assert info.jittered == expected
    assert info.max_jitter == pytest.approx(dev.max())
    assert info.max_jitter <= 0.1 * TS
    assert info.rate_hz == pytest.approx(1 / TS, rel=0.01)


def test_backwards_time():
    t = _regular(50)
    t[20] = t[18]  # 0.0216 after 0.024
    with pytest.raises(TimeStampError, match=r"time goes backwards at row 22 \(t = 0\.0216 s\).*sort the log"):
        check_timebase(t, TS)


def test_duplicate_stamps():
    t = _regular(50)
    t[30] = t[29]
    t[40] = t[39]
    with pytest.raises(TimeStampError, match=r"duplicate time stamp at row 32 .*\(2 in all\); remove repeated"):
        check_timebase(t, TS)


def test_gap_of_three_samples():
    t = np.delete(_regular(100), [50, 51, 52])
    with pytest.raises(TimeStampError, match=r"gap of 0\.0048 s \(about 3 missing sample\(s\)\) before row 52") as info:
        check_timebase(t, TS)
    assert "a sample every 0.0012 s" in str(info.value)


def test_displaced_stamp_is_not_called_a_gap_of_zero_samples():
    t = _regular(100)
    t[50] += 0.4 * TS
    with pytest.raises(TimeStampError) as info:
        check_timebase(t, TS)
    assert "about 0 missing" not in str(info.value)


def test_short_period_is_irregular():
    t = _regular(100)
    t[60:] -= 0.4 * TS  # one period of 0.6 ts, no period longer than ts
    with pytest.raises(TimeStampError, match=r"irregular time stamps: a period of 0\.00072 s before row 62"):
        check_timebase(t, TS)


def test_rate_disagrees_with_ts():
    t = _regular(500, ts=0.002)
    with pytest.raises(TimeStampError, match=r"sampled every 0\.002 s \(500 Hz\) but the model's ts is 0\.0012 s") as e:
        check_timebase(t, TS)
    assert "set [model] ts = 0.002" in str(e.value)


def test_rate_within_one_percent_is_accepted():
    info = check_timebase(_regular(500, ts=TS * 1.005), TS)
    assert info.median_period == pytest.approx(TS * 1.005)
    assert info.jittered == 0  # 0.5 % off is not counted as jitter


def test_rate_just_over_one_percent_is_rejected():
    with pytest.raises(TimeStampError, match="model's ts"):
        check_timebase(_regular(500, ts=TS * 1.02), TS)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_stamp(bad):
    t = _regular(50)
    t[7] = bad
    with pytest.raises(TimeStampError, match=r"time stamp at row 9 is (nan|inf); every time stamp must be a finite"):
        check_timebase(t, TS)


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_samples(n):
    with pytest.raises(TimeStampError, match=rf"the log has {n} sample\(s\); at least 2 are needed"):
        check_timebase(_regular(n), TS)


def test_time_stamp_error_is_a_log_format_error():
    with pytest.raises(LogFormatError):
        check_timebase(np.array([0.0, 0.0]), TS)


def test_input_is_not_changed():
    t = _regular(100)
    t[5] = t[4]
    before = t.copy()
    with pytest.raises(TimeStampError):
        check_timebase(t, TS)
    assert np.array_equal(t, before)


# --- a resampled grid far larger than the log ------------------------------------------------------


@pytest.mark.parametrize(
    "t",
    [
        np.arange(100) * 1_200_000.0,  # stamps in ns, read as s
        np.concatenate([np.arange(99) * 0.0012, [1e308]]),
        np.concatenate([[-1e308], np.arange(99) * 0.0012, [1e308]]),
        np.concatenate([np.arange(99) * 0.0012, [1e6]]),
    ],
)
def test_resampling_refuses_a_grid_far_larger_than_the_log(t):
    from stiffcli.io.timebase import resample_uniform

    signals = {"force": np.ones(t.shape[0])}
    with pytest.raises(TimeStampError, match="probably not in seconds"):
        resample_uniform(t, signals, 0.0012)


def test_resampling_a_log_with_gaps_still_works():
    from stiffcli.io.timebase import resample_uniform

    t = np.concatenate([np.arange(50) * 0.0012, 1.0 + np.arange(50) * 0.0012])  # a 1 s gap: 9x the samples
    t_new, out, _ = resample_uniform(t, {"force": np.ones(100)}, 0.0012)
    assert t_new.shape[0] == 883 and out["force"].shape == (883,)


def test_estimate_resample_refuses_nanosecond_stamps_in_one_line(tmp_path):
    from tests.cli_helpers import invoke, one_line_error

    lines = open("sample_logs/matched_ks1000.csv").read().splitlines()
    rows = [line.split(",") for line in lines[1:]]
    for row in rows:
        row[0] = repr(float(row[0]) * 1e9)
    rows[3], rows[4] = rows[4], rows[3]  # out of order: only --resample reads it
    log = tmp_path / "ns.csv"
    log.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")
    one_line_error(invoke("estimate", log, "--resample", "-o", tmp_path / "out"), "probably not in seconds")

"""Long logs do not exhaust memory.

The bounds come from what the design needs, in units of one signal of the log held as float64
(8 bytes per sample, ``8 N``):

- an estimator's batch path returns its estimate and at most two extra columns, and needs a fixed
  number of N-long work arrays (filter states, the gate, the held estimate). Whatever its
  candidate set, network bank or window length, its peak is at most K_ESTIMATOR = 24 such arrays;
  anything that grows with the candidates or networks (an (N, candidates) matrix, an
  (N, inputs) window matrix per network) must be worked through in blocks of samples;
- ``estimate`` holds the log once (C signals), the traces and the summary. Reading may add a
  bounded buffer, so the whole command peaks at K_PIPELINE = 2.25 times the log's arrays
  (``8 N C``) above the interpreter's own footprint (measured: 2.00-2.03, the log, each
  estimator's trace and quality column, and the reader's buffers).

tracemalloc sees numpy's allocations; the command is measured by its peak resident size in a
fresh process, because the CSV parser allocates outside Python's allocator.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import tracemalloc

import numpy as np
import pytest

from stiffcli.config import Config
from stiffcli.estimators.anne import AnneParams
from stiffcli.io import csv_text
from tests.anne_models import tiny_anne_model
from tests.robustness.fuzzkit import SAMPLES

K_ESTIMATOR = 24
K_PIPELINE = 2.25
TS = 0.0012


def _signals(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    k = np.arange(n)
    return {
        "force": -5 + np.sin(k * TS) + 0.04 * rng.normal(size=n),
        "command": 1e-3 * rng.normal(size=n),
        "position": 1e-3 * np.sin(k * TS),
        "reference": np.where(k % 2000 < 1000, -5.0, -10.0),
        "active_state": 1e-3 * rng.normal(size=n),
        "t": k * TS,
    }


def _peak_of_run(est, signals) -> int:
    tracemalloc.start()
    try:
        est.run(signals)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_coba_on_an_hour_long_log_keeps_to_a_few_arrays():
    """3 M samples (an hour at 833 Hz): the estimate, the quality and a few work arrays."""
    n = 3_000_000
    signals = {k: v for k, v in _signals(n).items() if k in ("force", "command")}
    peak = _peak_of_run(Config().estimator("coba"), signals)
    assert peak < 6 * 8 * n, f"coba peak {peak / (8 * n):.1f} arrays of N"


@pytest.fixture(scope="module")
def realistic_anne(tmp_path_factory):
    """The shape of a trained bank: 9 force and 9 command lags, 10 hidden neurons, 7 networks."""
    path = tmp_path_factory.mktemp("anne-real") / "anne.pt"
    k_t = (250.0, 500.0, 1000.0, 1500.0, 2000.0, 3000.0, 4000.0)
    tiny_anne_model(seed=1, k_t=k_t, lags=9, hidden=10, stride=1).save(path)
    return path


@pytest.mark.parametrize(
    "name",
    [
        "coba",
        "rls",
        "rls-joint",
        "anne",
        "asba",
    ],
)
def test_batch_memory_does_not_grow_with_candidates_or_networks(name, realistic_anne):
    n = 200_000
    est = Config(params={"anne": AnneParams(model=str(realistic_anne))}).estimator(name)
    signals = {k: v for k, v in _signals(n).items() if k in est.required_signals}
    # first-call set-up is not the log's: ASBA's curve bank, a compiled kernel's loading
    est.run({k: v[:3000] for k, v in signals.items()})
    peak = _peak_of_run(est, signals)
    assert peak < K_ESTIMATOR * 8 * n, f"{name} peak {peak / (8 * n):.1f} arrays of N"


MEASURE = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import stiffcli.io.csv
    from stiffcli.app.estimate import estimate_log
    from stiffcli.report.estimate_files import write_estimate_outputs

    stiffcli.io.csv.WHOLE_FILE_BYTES = 0  # the path of logs above 1 GiB: parsed in chunks of rows

    def status(key):
        for line in open("/proc/self/status"):
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024

    # coba: the pipeline this budget was set for (the default, rls-joint, writes two more columns)
    warm = estimate_log(Path(sys.argv[1]), estimators=("coba",))  # imports and first-call set-up are not the log's
    write_estimate_outputs(warm, Path(sys.argv[3]) / "warm", plots=False)
    del warm
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # restart the peak resident size (VmHWM) from the current one
    except OSError:
        sys.exit(print("unsupported"))
    base = status("VmRSS")
    result = estimate_log(Path(sys.argv[2]), estimators=("coba",))
    write_estimate_outputs(result, Path(sys.argv[3]) / "long", plots=False)
    print(status("VmHWM") - base)
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the peak resident size from /proc")
def test_estimate_peaks_at_twice_the_log(tmp_path):
    n, rng = 1_000_000, np.random.default_rng(2)  # long enough that a chunk of rows is a small buffer
    t = np.arange(n) * TS
    columns = {
        "force": -5 + np.sin(t) + 0.04 * rng.normal(size=n),
        "command": 1e-3 * rng.normal(size=n),
        "reference": np.full(n, -5.0),
        "position": 1e-3 * np.sin(t),
        "active_state": 1e-3 * rng.normal(size=n),
        "nominal_stiffness": np.full(n, 1000.0),
        "stiffness": np.full(n, 2000.0),
    }
    log = tmp_path / "long.csv"
    log.write_text(csv_text(t, columns))
    proc = subprocess.run(
        [sys.executable, "-c", MEASURE, str(SAMPLES / "under_ks2000_ksn1000.csv"), str(log), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    if proc.stdout.strip() == "unsupported":
        pytest.skip("the peak resident size cannot be reset here")
    arrays = 8 * n * (len(columns) + 1)  # t and the seven signals
    grown = int(proc.stdout.strip().splitlines()[-1])
    assert grown < K_PIPELINE * arrays, f"estimate peaked at {grown / arrays:.2f} x the log's arrays"

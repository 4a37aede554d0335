"""Peak memory of ``stiffcli estimate`` on a long CSV log, against the size of the log.

Writes a one-hour log at 833 Hz (3 M rows, the eight canonical columns) into a temporary folder,
then runs ``stiffcli estimate LOG -e ESTIMATOR --no-plots`` in a child process and prints its
peak resident size above that of the same command on a shipped sample log (the interpreter and
its libraries), as a multiple of the log's float64 arrays (8 bytes x rows x columns) and of the
file:

    python benchmarks/bench_memory.py [--rows 3000000] [-e coba]

(Linux: the peak is the child's VmHWM from /proc.) It runs the command twice: as it reads this
file (parsed in one go, since it is below 1 GiB: pandas' fastest path, about 3 x the log's arrays at
its peak), and as it reads a log above 1 GiB (parsed in chunks of rows). The design needs the log
once, the traces and a bounded read buffer: about 2 x the log's arrays, the bound of the second run
(tests/robustness/test_memory.py holds it too). Figures: docs/performance.md.

With ``--fleet`` it measures instead how the peak grows with the number of logs: ``compare`` and
``estimate`` over 1, 100 and 1000 short logs (a 20 s press of a spring surface at 833 Hz, force and
position, estimated with rls; ``--counts 1,100,1000``, ``--seconds 20``), each count in a fresh
process. compare streams (one log held at a time, its rows appended to the results store), so its
peak stays flat; tests/robustness/test_compare_memory.py holds that too:

    python benchmarks/bench_memory.py --fleet [--counts 1,100,1000] [--no-plots]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import peak_rss_code

from stiffcli.io import csv_text

SAMPLE = Path(__file__).resolve().parents[1] / "sample_logs" / "under_ks2000_ksn1000.csv"
TS = 0.0012


def _peak_rss(args: list[str], cwd: Path, *, chunked: bool = False) -> tuple[int, float]:
    """Peak resident size [bytes] and wall time [s] of ``stiffcli ARGS`` in a fresh process
    (``chunked``: reading CSV files as it reads those above 1 GiB)."""
    prelude = "import stiffcli.io.csv\nstiffcli.io.csv.WHOLE_FILE_BYTES = 0\n" if chunked else ""
    code = peak_rss_code(args, prelude)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, check=True).stdout
    return int(out.strip().splitlines()[-1]) * 1024, time.perf_counter() - t0


def _press_logs(folder: Path, n: int, seconds: float) -> list[Path]:
    """``n`` seeded CSV logs of a 0.5 Hz press into a 500 N/m surface (force and position)."""
    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(0.0, seconds, TS)
    x = -(0.003 + 0.005 * np.sin(2 * np.pi * 0.5 * t + np.pi / 2))
    paths = []
    for i in range(n):
        force = 500.0 * np.minimum(x, 0.0) + np.random.default_rng(i).normal(0.0, 0.04, t.size)
        path = folder / f"press{i:04d}.csv"
        path.write_text(csv_text(t, {"force": force, "position": x}))
        paths.append(path)
    return paths


def fleet(counts: list[int], seconds: float, *, plots: bool) -> None:
    """Peak resident size of compare and estimate over ``counts`` logs, each in a fresh process."""
    extra = [] if plots else ["--no-plots"]
    print(f"logs of {seconds:g} s at {1 / TS:.0f} Hz (force, position), estimator rls{'' if plots else ', --no-plots'}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        logs = _press_logs(root / "logs", max(counts), seconds)
        for n in counts:
            some = [str(p) for p in logs[:n]]
            for command, args in (
                ("compare", ["compare", *some, "-e", "rls", "-q", *extra, "-o", str(root / f"cmp{n}")]),
                ("estimate", ["estimate", *some, "-e", "rls", "-q", *extra, "-o", str(root / f"est{n}")]),
            ):
                peak, wall = _peak_rss(args, root)
                print(f"{command} over {n:4d} log(s): peak {peak / 1e6:6.0f} MB, {wall:6.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=3_000_000)
    ap.add_argument("-e", "--estimator", default="coba")
    ap.add_argument("--fleet", action="store_true", help="peak memory against the number of logs")
    ap.add_argument("--counts", default="1,100,1000")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args()
    if args.fleet:
        fleet([int(c) for c in args.counts.split(",")], args.seconds, plots=not args.no_plots)
        return
    rng = np.random.default_rng(0)
    n = args.rows
    t = np.arange(n) * TS
    columns = {
        "force": -5 + np.sin(t) + 0.04 * rng.normal(size=n),
        "command": 1e-3 * rng.normal(size=n),
        "reference": np.where(np.arange(n) % 2000 < 1000, -5.0, -10.0),
        "position": 1e-3 * np.sin(t),
        "active_state": 1e-3 * rng.normal(size=n),
        "nominal_stiffness": np.full(n, 1000.0),
        "stiffness": np.full(n, 2000.0),
    }
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        log = root / "hour.csv"
        log.write_text(csv_text(t, columns))
        size = log.stat().st_size
        del columns, t
        est = ["-e", args.estimator, "--no-plots", "-q"]
        base, _ = _peak_rss(["estimate", str(SAMPLE), *est, "-o", str(root / "small")], root)
        peak, wall = _peak_rss(["estimate", str(log), *est, "-o", str(root / "hour")], root)
        peak_c, wall_c = _peak_rss(["estimate", str(log), *est, "-o", str(root / "hour-c")], root, chunked=True)
    arrays = 8 * n * 8  # t and seven signals
    print(f"log: {n} rows, {size / 1e6:.0f} MB of CSV, {arrays / 1e6:.0f} MB as float64 arrays")
    name = args.estimator
    for how, p, w, bound in (("in one go", peak, wall, None), ("in chunks (logs above 1 GiB)", peak_c, wall_c, 2.0)):
        grown = p - base
        verdict = f" (bound {bound}: {'PASS' if grown / arrays <= bound else 'FAIL'})" if bound else ""
        print(
            f"estimate -e {name}, CSV parsed {how}: peak {p / 1e6:.0f} MB, "
            f"{grown / 1e6:.0f} MB above a small log, {w:.0f} s"
        )
        print(f"  ratio to the log's arrays: {grown / arrays:.2f}{verdict}; to the file: {grown / size:.2f}")


if __name__ == "__main__":
    main()

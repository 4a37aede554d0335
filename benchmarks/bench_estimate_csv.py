"""CSV speed: the whole ``stiffcli estimate -e coba --no-plots`` on one-hour logs against pandas ``read_csv``.

Writes two one-hour 833 Hz CSV logs (3,000,000 rows by default) with their sidecars into a
temporary folder:

- the three-column log of a force controller's own recording: t, force, command;
- the eight-column log of the shipped sample_logs/*.csv: t, force, command, reference, position,
  active_state, nominal_stiffness, stiffness;

then times, per log and in this one run, alternating (so load from other work falls on both):

- pandas ``read_csv`` on that file (default C engine, default options);
- the command ``stiffcli estimate -e coba LOG -o OUT --no-plots`` as a **subprocess** (interpreter
  start-up, imports, reading, checks, COBA, the summary, estimates.csv and summary.json), OUT a new
  folder in each run, as each log of a fleet has its own; and the same with ``--force`` into the
  folder of the first run, replacing its outputs (printed, not part of the bound: on ext4 replacing
  a file frees the old one's blocks and flushes the new one, about 0.1-0.2 s for 148 MB),

``--repeat`` times each, and prints the best and the median of each, the ratio of the bests and
PASS/FAIL against the bound (4x) for both logs; the exit status is 1 if a log misses it:

    python benchmarks/bench_estimate_csv.py [--rows 3000000] [--repeat 5] [--plots]

``--plots`` also draws stiffness.png (matplotlib's import and the figure: not part of the bound).
Before timing, stiffcli's modules are compiled to bytecode, as ``pip install`` does for an installed
package: an editable install under ``PYTHONDONTWRITEBYTECODE=1`` would otherwise compile every
module from source in every run (about 0.1 s of each).
The log is a seeded 20 s teleoperation run of the simulator (stiffness 1000 N/m, sensor noise
0.04 N) tiled to the length, on a uniform time base, so it passes every time-stamp check.
"""

from __future__ import annotations

import argparse
import compileall
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

BOUND = 4.0
LOGS = {"three-column": ("force", "command"), "eight-column": None}


def _write_logs(folder: Path, rows: int) -> dict[str, Path]:
    """One log per entry of LOGS, ``rows`` long, each with its sidecar."""
    from stiffcli.config import dump_toml
    from stiffcli.io.csv import write_csv_log
    from stiffcli.model import ModelParams
    from stiffcli.sim import SimConfig, TeleopInput, simulate
    from stiffcli.sim.files import sim_tables
    from stiffcli.sim.simulate import time_base

    model = ModelParams(nominal_stiffness=800.0)
    config = SimConfig(
        model=model, duration=20.0, stiffness=((0.0, 1000.0),), input_force=TeleopInput(), noise_std=0.04, seed=1
    )
    base = simulate(config)
    reps = -(-rows // base.t.shape[0])
    signals = {k: np.tile(v, reps)[:rows] for k, v in base.signals.items()}
    paths = {}
    for name, keep in LOGS.items():
        path = folder / f"{name}-{rows}.csv"
        write_csv_log(path, time_base(rows, model.ts), {k: v for k, v in signals.items() if keep is None or k in keep})
        path.with_suffix(".toml").write_text(dump_toml(sim_tables(config, "teleop")))
        paths[name] = path
    return paths


def _wall(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _command(log: Path, out: Path, *, plots: bool, force: bool = False) -> Callable[[], object]:
    cli = [sys.executable, "-m", "stiffcli", "estimate", "-e", "coba", str(log), "-q", "-o", str(out)]
    if force:
        cli.append("--force")
    if not plots:
        cli.append("--no-plots")
    return lambda: subprocess.run(cli, check=True, env={**os.environ, "MPLBACKEND": "Agg"})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=3_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--plots", action="store_true", help="let stiffcli estimate draw stiffness.png too")
    args = ap.parse_args()

    import pandas as pd

    import stiffcli

    compileall.compile_dir(Path(stiffcli.__file__).parent, quiet=1)  # what an installed package has
    with tempfile.TemporaryDirectory(prefix="stiffcli-bench-") as tmp:
        t0 = time.perf_counter()
        logs = _write_logs(Path(tmp), args.rows)
        sizes = ", ".join(f"{name} {p.stat().st_size / 1e6:.0f} MB" for name, p in logs.items())
        print(f"logs: {args.rows} rows; {sizes} (written in {time.perf_counter() - t0:.1f} s)")
        (Path(tmp) / "small").mkdir()
        small = _write_logs(Path(tmp) / "small", 2000)

        times: dict[tuple[str, str], list[float]] = {}
        written: dict[str, list[str]] = {}
        for i in range(args.repeat):
            for name, log in logs.items():
                out = Path(tmp) / f"out-{name}-{i}"  # a new folder, as each log of a fleet has its own
                times.setdefault((name, "read_csv"), []).append(_wall(lambda log=log: pd.read_csv(log)))
                times.setdefault((name, "estimate"), []).append(_wall(_command(log, out, plots=args.plots)))
                written[name] = sorted(p.name for p in out.iterdir())
                # the same into the folder of the run before, replacing its outputs
                times.setdefault((name, "force"), []).append(
                    _wall(_command(log, Path(tmp) / f"out-{name}-0", plots=args.plots, force=True))
                )
                if i:
                    shutil.rmtree(out, ignore_errors=True)
                # what does not depend on the log's length: start-up, imports
                times.setdefault((name, "fixed"), []).append(
                    _wall(_command(small[name], Path(tmp) / f"small-out-{name}-{i}", plots=args.plots))
                )

    failed = False
    what = "estimate -e coba" + ("" if args.plots else " --no-plots")
    print(f"best and median of {args.repeat} runs each [s]; the command runs as a subprocess")
    for name in logs:
        read, run, force, fixed = (times[(name, k)] for k in ("read_csv", "estimate", "force", "fixed"))
        ratio = min(run) / min(read)
        failed |= ratio > BOUND
        print(f"{name} log:")
        print(f"  {'pandas read_csv (C engine)':38s}{min(read):6.2f}  {statistics.median(read):6.2f}")
        print(
            f"  {'stiffcli ' + what:38s}{min(run):6.2f}  {statistics.median(run):6.2f}"
            f"   wrote {', '.join(written[name])}"
        )
        print(
            f"    of which fixed (the same command on a 2000-row log): {min(fixed):.2f}  {statistics.median(fixed):.2f}"
        )
        print(f"  {'  with --force over an earlier output':38s}{min(force):6.2f}  {statistics.median(force):6.2f}")
        print(
            f"  ratio estimate / read_csv: {ratio:.2f}x best, {statistics.median(run) / statistics.median(read):.2f}x"
            f" median (bound {BOUND:g}x on the best): {'FAIL' if ratio > BOUND else 'PASS'}"
        )
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

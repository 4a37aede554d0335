"""CSV speed: the whole ``stiffcli estimate -e coba`` on a one-hour log against pandas ``read_csv``.

Writes a one-hour 833 Hz CSV log (3,000,000 rows by default; the columns of the shipped
sample_logs/*.csv: t, force, command, reference, position, active_state, nominal_stiffness,
stiffness) with its sidecar into a temporary folder, then times, in this one run:

- pandas ``read_csv`` on that file (default C engine, default options; best of ``--repeat``);
- the command ``stiffcli estimate -e coba LOG -o OUT`` as a **subprocess** (interpreter start-up,
  imports, reading, checks, COBA, estimates.csv, summary.json and stiffness.png; best of
  ``--repeat``),

and prints both, their ratio and PASS/FAIL against the bound (6x):

    python benchmarks/bench_estimate_csv.py [--rows 3000000] [--repeat 3] [--no-plots]

The log is a seeded 20 s teleoperation run of the simulator (stiffness 1000 N/m, sensor noise
0.04 N) tiled to the length, on a uniform time base, so it passes every time-stamp check.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import best

BOUND = 6.0


def _write_log(path: Path, rows: int) -> None:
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
    write_csv_log(path, time_base(rows, model.ts), signals)
    path.with_suffix(".toml").write_text(dump_toml(sim_tables(config, "teleop")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=3_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-plots", action="store_true", help="pass --no-plots to stiffcli estimate")
    args = ap.parse_args()

    import pandas as pd

    with tempfile.TemporaryDirectory(prefix="stiffcli-bench-") as tmp:
        log = Path(tmp) / "hour.csv"
        t0 = time.perf_counter()
        _write_log(log, args.rows)
        print(f"log: {args.rows} rows, {log.stat().st_size / 1e6:.0f} MB (written in {time.perf_counter() - t0:.1f} s)")

        t_pandas = best(lambda: pd.read_csv(log), args.repeat)

        cli = [sys.executable, "-m", "stiffcli", "estimate", "-e", "coba", str(log), "-q", "--force"]
        if args.no_plots:
            cli.append("--no-plots")
        out = Path(tmp) / "out"

        def run_cli() -> None:
            subprocess.run([*cli, "-o", str(out)], check=True, env={**os.environ, "MPLBACKEND": "Agg"})

        t_cli = best(run_cli, args.repeat)
        written = sorted(p.name for p in out.iterdir())

        # what does not depend on the log's length: start-up, imports, the first figure
        small = Path(tmp) / "small.csv"
        _write_log(small, 2000)
        small_cli = [str(small) if arg == str(log) else arg for arg in cli]

        def run_small() -> None:
            subprocess.run(
                [*small_cli, "-o", str(Path(tmp) / "small-out")], check=True, env={**os.environ, "MPLBACKEND": "Agg"}
            )

        t_small = best(run_small, args.repeat)

    ratio = t_cli / t_pandas
    print(f"pandas read_csv (C engine)            {t_pandas:7.2f} s")
    print(f"stiffcli estimate -e coba (subprocess) {t_cli:7.2f} s   wrote {', '.join(written)}")
    print(f"  of which fixed (the same command on a 2000-row log): {t_small:.2f} s")
    print(f"ratio estimate / read_csv: {ratio:.2f}x (bound {BOUND:g}x): {'PASS' if ratio <= BOUND else 'FAIL'}")


if __name__ == "__main__":
    main()

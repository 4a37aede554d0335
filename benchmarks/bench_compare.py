"""compare on long logs: the whole ``stiffcli compare`` with pictures against the same run without.

Writes ``--logs`` palpation logs of ``--duration`` seconds (``stiffcli simulate --scenario
palpation``'s simulator: three axes, a tilted normal, about 66 Hz on irregular stamps, sensor noise
0.05 N, pressing at ``--press-hz``: one contact episode per press, 360 for six minutes at 1 Hz;
every other log starts in contact) into a temporary folder, then times, in this one run:

- ``stiffcli compare LOGS -e rls -e rls-joint --axis normal --no-plots -o OUT`` as a subprocess
  (best of ``--repeat``);
- the same command with its pictures (best of ``--repeat``),

and prints both, their ratio, the sizes of report.html and report.md and the number of lines
printed on the terminal:

    python benchmarks/bench_compare.py [--logs 1] [--duration 360] [--press-hz 1] [--repeat 3]

Drawing follows pixels, not episodes or samples (docs/baselines.md, "Long logs"): the pictures should
cost a small multiple of the run without them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _write_logs(folder: Path, logs: int, duration: float, press_hz: float) -> list[Path]:
    from stiffcli.sim.palpation import PalpationConfig, palpation_to_file

    paths = []
    for i in range(logs):
        config = PalpationConfig(
            duration=duration, press_frequency=press_hz, noise_std=0.05, seed=i, start_in_contact=bool(i % 2)
        )
        path = folder / f"palpation{i}.csv"
        palpation_to_file(config, path, fmt="csv", storage="sqlite3", force=True)
        paths.append(path)
    return paths


def _run(logs: list[Path], out: Path, *, plots: bool, repeat: int) -> tuple[float, str]:
    """Best wall time [s] of ``repeat`` runs of the command, and what the last one printed."""
    cmd = [sys.executable, "-m", "stiffcli", "compare", *map(str, logs), "-e", "rls", "-e", "rls-joint"]
    cmd += ["--axis", "normal", "-o", str(out), "--force", *([] if plots else ["--no-plots"])]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    best, printed = float("inf"), ""
    for _ in range(repeat):
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        done = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
        best = min(best, time.perf_counter() - t0)
        printed = done.stdout
    return best, printed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", type=int, default=1)
    ap.add_argument("--duration", type=float, default=360.0, help="length of each log [s]")
    ap.add_argument("--press-hz", type=float, default=1.0, help="presses (contact episodes) per second")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        logs = _write_logs(folder, args.logs, args.duration, args.press_hz)
        bare, _ = _run(logs, folder / "bare", plots=False, repeat=args.repeat)
        drawn, printed = _run(logs, folder / "drawn", plots=True, repeat=args.repeat)
        html = (folder / "drawn" / "report.html").stat().st_size
        md = (folder / "drawn" / "report.md").stat().st_size
        bare_html = (folder / "bare" / "report.html").stat().st_size
    print(f"{args.logs} log(s) of {args.duration:g} s, {args.duration * args.press_hz:.0f} presses each")
    print(f"compare --no-plots     {bare:7.2f} s")
    print(f"compare with pictures  {drawn:7.2f} s  ({drawn / bare:.2f}x)")
    print(f"report.html {html / 1e3:.0f} kB with its pictures, {bare_html / 1e3:.0f} kB without", end="; ")
    print(f"report.md {md / 1e3:.1f} kB")
    lines = printed.splitlines()
    print(f"terminal: {len(lines)} line(s), the longest {max(map(len, lines))} characters")


if __name__ == "__main__":
    main()

"""A fleet of logs: compare's logs per second on this machine and on a Dask cluster, and the peak
memory of estimate against the number of logs.

Simulates ``--logs`` short step logs (``--duration`` seconds at 833 Hz, each its own stiffness and
noise seed) into a temporary folder, then measures, in this one run:

- ``stiffcli compare LOGS -e coba --baseline rls --no-plots -q`` as a subprocess with ``--jobs 1``,
  ``--jobs 2`` and ``--scheduler`` of a local Dask cluster (``distributed.LocalCluster`` on
  127.0.0.1: two worker processes of one thread, no dashboard), in logs per second; the cluster is
  started before the timing and its workers have run stiffcli once (imports, compiled kernels);
- the cluster's overhead per log: its wall time less ``--jobs 2``'s, over the logs (the same two
  processes do the work, so the difference is the scheduler, the pickling of every log's traces and
  the client), and directly: as many tasks that only return a log's pickled result (its size is
  printed), through the same cluster, taken in order;
- the peak resident size of ``stiffcli estimate LOGS -e coba --no-plots -q`` over 10, 100 and all
  the logs (the child's VmHWM from /proc, or ``ru_maxrss``), and its ratio to that over 10.

    python benchmarks/bench_fleet.py [--logs 1000] [--duration 2] [--quick] [--long 0]

``--quick``: 100 logs, estimate over 10 and 100. ``--long N`` adds N one-hour logs (3 M samples each,
about 360 MB of CSV a log: N x 0.4 GB of disk) compared with ``--jobs 2`` and on the cluster.
Figures: docs/performance.md ("Fleets").
"""

from __future__ import annotations

import argparse
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import peak_rss_code

ESTIMATORS = ["-e", "coba", "--baseline", "rls"]


def _simulate(folder: Path, logs: int, duration: float, *, start: int = 0) -> list[Path]:
    from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(start, start + logs):
        steps = ((min(0.2, duration / 4), -5.0),)
        options = ScenarioOptions(ks=400.0 + i % 2000, duration=duration, steps=steps, noise_std=0.02, seed=i)
        path = folder / f"log{i:05d}.csv"
        simulate_to_file(build_scenario("step", options), path, scenario="step", force=True)
        paths.append(path)
    return paths


def _compare(logs: list[Path], out: Path, where: list[str]) -> float:
    """Wall time [s] of one ``stiffcli compare`` over ``logs`` in a fresh process."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "stiffcli", "compare", *map(str, logs), *ESTIMATORS, *where]
    cmd += ["--no-plots", "-q", "-o", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "MPLBACKEND": "Agg"})
    return time.perf_counter() - t0


def _peak_rss(args: list[str], cwd: Path) -> int:
    """Peak resident size [bytes] of ``stiffcli ARGS`` in a fresh process."""
    code = peak_rss_code(args)
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, check=True)
    return int(done.stdout.strip().splitlines()[-1]) * 1024


def _local_cluster():  # -> distributed.LocalCluster
    from distributed import LocalCluster

    return LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)


def _result_bytes(log: Path) -> int:
    """The pickled size of one log's result as compare sends it back without pictures: its part of
    the store and its entries without traces (``log_part``)."""
    import functools

    from stiffcli.app.compare import compare_logs
    from stiffcli.config import CommandLine, UserConfig
    from stiffcli.report.store import RunInfo, log_part

    sent: list[int] = []
    run = RunInfo(("coba", "rls"), "rls")
    prepare = functools.partial(log_part, run=run, user=UserConfig(), cli=CommandLine())
    on_log = lambda result: sent.append(len(pickle.dumps(result)))  # noqa: E731
    compare_logs([log], estimators=["coba"], baseline="rls", on_log=on_log, prepare=prepare, send_traces=False)
    return sent[0]


def _payload(size: int) -> bytes:
    return bytes(size)


def _round_trip(address: str, n: int, size: int) -> float:
    """Wall time [s] per task of ``n`` tasks that return ``size`` bytes each, taken in order as
    compare takes its logs: the scheduler, the transfer and the client, without a log's work."""
    from distributed import Client

    with Client(address, set_as_default=False) as client:
        client.gather(client.map(_payload, [size] * 4, pure=False))  # the workers have the function
        t0 = time.perf_counter()
        for future in client.map(_payload, [size] * n, pure=False):
            future.result()
            future.release()
        return (time.perf_counter() - t0) / n


def _throughput(logs: list[Path], tmp: Path, address: str) -> dict[str, float]:
    runs = {"--jobs 1": ["--jobs", "1"], "--jobs 2": ["--jobs", "2"], "2-worker Dask cluster": ["--scheduler", address]}
    return {name: _compare(logs, tmp / "cmp", where) for name, where in runs.items()}


def _print_throughput(title: str, logs: list[Path], times: dict[str, float]) -> None:
    print(title)
    for name, seconds in times.items():
        print(f"  compare {name:<22} {seconds:8.1f} s  {len(logs) / seconds:8.1f} logs/s")
    overhead = (times["2-worker Dask cluster"] - times["--jobs 2"]) / len(logs)
    print(f"  cluster overhead per log (cluster less --jobs 2): {overhead * 1e3:+.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=2.0, help="length of each short log [s]")
    ap.add_argument("--quick", action="store_true", help="100 logs")
    ap.add_argument("--long", type=int, default=0, help="one-hour logs to add (0: none)")
    args = ap.parse_args()
    n = 100 if args.quick else args.logs
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the start")
    with tempfile.TemporaryDirectory() as tmp_name, _local_cluster() as cluster:
        tmp = Path(tmp_name)
        t0 = time.perf_counter()
        logs = _simulate(tmp / "short", n, args.duration)
        print(f"{n} logs of {args.duration:g} s simulated in {time.perf_counter() - t0:.1f} s")
        _compare(logs[:4], tmp / "warm", ["--scheduler", cluster.scheduler_address])  # the workers' imports
        _print_throughput(f"{n} short logs:", logs, _throughput(logs, tmp, cluster.scheduler_address))
        size = _result_bytes(logs[0])
        per_task = _round_trip(cluster.scheduler_address, n, size)
        print(f"  one log's pickled result: {size / 1e3:.0f} kB; a task returning that many bytes, {n} of them")
        print(f"  through the cluster, fetched one by one in order: {per_task * 1e3:.1f} ms a task")
        counts = [c for c in (10, 100, 1000) if c <= n] + ([n] if n not in (10, 100, 1000) else [])
        peaks = {
            c: _peak_rss(
                ["estimate", *map(str, logs[:c]), "-e", "coba", "--no-plots", "-q", "-o", str(tmp / f"est{c}")], tmp
            )
            for c in counts
        }
        for c, peak in peaks.items():
            ratio = peak / peaks[counts[0]]
            print(f"  estimate over {c:5d} logs: peak RSS {peak / 1e6:7.1f} MB  ({ratio:.2f}x that over {counts[0]})")
        if args.long:
            long_logs = _simulate(tmp / "long", args.long, 3600.0, start=n)
            times = {
                "--jobs 2": _compare(long_logs, tmp / "cmp", ["--jobs", "2"]),
                "2-worker Dask cluster": _compare(long_logs, tmp / "cmp", ["--scheduler", cluster.scheduler_address]),
            }
            print(f"{args.long} one-hour logs:")
            for name, seconds in times.items():
                print(f"  compare {name:<22} {seconds:8.1f} s  {args.long / seconds:8.3f} logs/s")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()

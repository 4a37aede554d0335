"""COBA speed: the vectorised run() against the step() loop, and against one lfilter pass.

Prints samples/s of each and their ratios, all measured in this run on the same log:

    python benchmarks/bench_coba.py [--samples 1000000] [--step-samples 100000]

The step loop is timed on a prefix (``--step-samples``) and scaled per sample; run() equals the
loop over step() (the tests check it), so the ratio compares equal work.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.signal import lfilter

from stiffcli.estimators import Coba, CobaParams
from stiffcli.model import ModelParams
from stiffcli.sim import SimConfig, TeleopInput, simulate


def _best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--step-samples", type=int, default=100_000)
    args = ap.parse_args()

    model = ModelParams(nominal_stiffness=800.0)
    base = simulate(
        SimConfig(
            model=model, duration=20.0, stiffness=((0.0, 1000.0),), input_force=TeleopInput(), noise_std=0.04, seed=1
        )
    )
    reps = -(-args.samples // base.t.shape[0])
    signals = {k: np.tile(v, reps)[: args.samples] for k, v in base.signals.items()}
    n = signals["force"].shape[0]
    coba = Coba(CobaParams(), model)

    t_run = _best(lambda: coba.run(signals))
    m = min(args.step_samples, n)
    rows = [{"force": f, "command": u} for f, u in zip(signals["force"][:m], signals["command"][:m], strict=True)]

    def loop() -> None:
        coba.reset()
        for row in rows:
            coba.step(row)

    t_step = _best(loop, repeat=1) * n / m
    t_lfilter = _best(lambda: lfilter([1.0, 0.5], [1.0, -1.9, 0.9], signals["force"]))

    print(f"log: {n} samples")
    print(f"COBA run()        {n / t_run:14,.0f} samples/s  ({t_run:.3f} s)")
    print(f"COBA step() loop  {n / t_step:14,.0f} samples/s  ({t_step:.3f} s, from {m} samples)")
    print(f"one lfilter pass  {n / t_lfilter:14,.0f} samples/s  ({t_lfilter:.3f} s)")
    print(f"ratio run() / step() loop speed: {t_step / t_run:,.0f}x")
    print(f"ratio run() time / lfilter time: {t_run / t_lfilter:.1f}x")


if __name__ == "__main__":
    main()

"""Estimator speed: each estimator's vectorised run() against its step() loop, all measured in this run.

    python benchmarks/bench_estimators.py [--samples 1000000] [--step-samples 20000] [--repeat 3]

Prints, for coba, coba-window, asba, rls, rls-joint and anne, samples/s of run() and of the
step-by-step replay (``stiffcli.estimators.base.replay``, the path of ``stiffcli estimate --online``)
and their ratio (bound: at least 50x), COBA's run() time over one ``scipy.signal.lfilter`` pass on the same
length (bound: at most 4x), and the AOB replay (``replay_active_state``) against the observer stepped
sample by sample. run() equals the loop over step() (the tests check it), so each ratio compares equal
work. The replay is timed on a prefix (``--step-samples``) and scaled per sample; it builds each
sample from the log's columns, as replaying a log step by step does.

The log is a 20 s simulated teleoperation run (K_s = 1000 N/m, K_sn = 800 N/m, force noise 0.04 N)
tiled to ``--samples``: force, command, reference, position, active_state and nominal_stiffness.
ASBA reads the logged active_state (no replay) and its curve bank is built into a temporary cache
before timing. ANNE uses a bank of three networks with seeded random weights (the speed does not
depend on the training).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _timing import best
from scipy.signal import lfilter

from stiffcli.estimators import Coba, CobaParams
from stiffcli.estimators.anne import Anne, AnneModel, AnneNetwork, AnneParams
from stiffcli.estimators.asba import Asba, AsbaParams
from stiffcli.estimators.base import replay
from stiffcli.estimators.coba_window import CobaWindow, CobaWindowParams
from stiffcli.estimators.rls import Rls, RlsJoint, RlsParams
from stiffcli.model import ModelParams
from stiffcli.model.aob import ActiveObserver, replay_active_state
from stiffcli.model.controller import design_force_loop
from stiffcli.sim import SimConfig, TeleopInput, simulate

STEP_BOUND = 50.0
LFILTER_BOUND = 4.0


def _anne_model(seed: int = 0, hidden: int = 10, lags: int = 9) -> AnneModel:
    rng = np.random.default_rng(seed)
    n_in = 2 * lags
    nets = tuple(
        AnneNetwork(
            k_t=k_t,
            W1=rng.normal(scale=0.3, size=(hidden, n_in)),
            b1=rng.normal(size=hidden),
            W2=rng.normal(size=hidden),
            b2=float(rng.normal()),
            x_mean=rng.normal(scale=0.01, size=n_in),
            x_std=0.01 + rng.random(n_in),
            y_mean=k_t,
            y_std=200.0,
        )
        for k_t in (400.0, 800.0, 1200.0)
    )
    return AnneModel(networks=nets, lags_y=lags, lags_u=lags, representation="diff", stride=1)


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1_000_000, help="log length for run() [samples]")
    ap.add_argument("--step-samples", type=int, default=20_000, help="prefix the step() loop is timed on")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many timings of run()")
    args = ap.parse_args()

    model = ModelParams(nominal_stiffness=800.0)
    base = simulate(
        SimConfig(
            model=model, duration=20.0, stiffness=((0.0, 1000.0),), input_force=TeleopInput(), noise_std=0.04, seed=1
        )
    )
    reps = -(-args.samples // base.t.shape[0])
    names = ("force", "command", "reference", "position", "active_state", "nominal_stiffness")
    signals = {k: np.tile(base.signals[k], reps)[: args.samples] for k in names}
    n = signals["force"].shape[0]
    signals["t"] = np.arange(n) * model.ts  # the stamps the RLS memory [s] reads
    m = min(args.step_samples, n)

    with tempfile.TemporaryDirectory() as cache:
        estimators = {
            "coba": Coba(CobaParams(), model),
            "coba-window": CobaWindow(CobaWindowParams(), model),
            "asba": Asba(AsbaParams(), model, cache_dir=Path(cache)),
            "rls": Rls(RlsParams()),
            "rls-joint": RlsJoint(RlsParams()),
            "anne": Anne(AnneParams(), _anne_model(), model.nominal_stiffness),
        }
        print(f"log: {n} samples (step() loop timed on the first {m}, scaled); ASBA reads the logged active_state")
        print(f"{'estimator':10s} {'run() samples/s':>16s} {'step() samples/s':>17s} {'ratio':>8s}  bound")
        for name, est in estimators.items():
            est.run({k: v[:2000] for k, v in signals.items()})  # warm up; builds ASBA's curve bank
            t_run = best(lambda est=est: est.run(signals), args.repeat)
            prefix = {k: v[:m] for k, v in signals.items()}
            t_step = best(lambda est=est, prefix=prefix: replay(est, prefix), 1) * n / m
            ratio = t_step / t_run
            print(
                f"{name:10s} {n / t_run:16,.0f} {n / t_step:17,.0f} {ratio:7,.0f}x  "
                f">= {STEP_BOUND:.0f}x {_verdict(ratio >= STEP_BOUND)}"
            )

    # COBA against one lfilter pass, interleaved so that both see the same machine load
    coba = Coba(CobaParams(), model)
    t_coba = t_lf = float("inf")
    for _ in range(max(5, 3 * args.repeat)):
        t_coba = min(t_coba, best(lambda: coba.run(signals), 1))
        t_lf = min(t_lf, best(lambda: lfilter([1.0, 0.5], [1.0, -1.9, 0.9], signals["force"]), 1))
    ratio = t_coba / t_lf
    print(
        f"coba run() {t_coba * 1e3:.1f} ms, one lfilter pass {t_lf * 1e3:.1f} ms: "
        f"ratio {ratio:.2f}x  <= {LFILTER_BOUND:.0f}x {_verdict(ratio <= LFILTER_BOUND)}"
    )

    # the AOB replay that ASBA uses when a log has no active_state
    y, u = signals["force"], signals["command"]
    t_replay = best(lambda: replay_active_state(model, y, u), args.repeat)
    observer = ActiveObserver(design_force_loop(model), model)

    def replay_loop() -> None:
        observer.reset()
        u_prev = 0.0
        for y_k, u_k in zip(y[:m].tolist(), u[:m].tolist(), strict=True):
            observer.step(y_k, u_prev)
            u_prev = u_k

    t_replay_loop = best(replay_loop, 1) * n / m
    print(
        f"AOB replay {n / t_replay:,.0f} samples/s, stepped {n / t_replay_loop:,.0f} samples/s: "
        f"ratio {t_replay_loop / t_replay:,.0f}x (no bound)"
    )


if __name__ == "__main__":
    main()

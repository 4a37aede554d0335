"""Suites of simulated runs: the ANNE training and test set of thesis sec. 6.6 (Table 6.4).

``anne-train`` is one 1 s run per training stiffness K_T (the controller's K_sn = K_T) and true
stiffness K_s of Table 6.4, and a test set at nominal stiffnesses that are not training
stiffnesses (sec. 6.6.2: K_sn = 500 N/m, K_s = 1020 N/m) with input forces not used in training.
Every run is a spring environment driven by a teleoperation-like input force; ``suite.json`` in
the suite folder lists the runs.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.errors import ConfigError, OutputError
from stiffcli.model.params import ModelParams
from stiffcli.sim.inputs import TeleopInput
from stiffcli.sim.simulate import SimConfig, simulate

__all__ = [
    "ANNE_TELEOP",
    "SUITES",
    "SUITE_FILE",
    "SUITE_NOISE_STD",
    "SuiteResult",
    "SuiteRun",
    "write_anne_suite",
]

SUITES = ("anne-train",)
SUITE_FILE = "suite.json"
SUITE_NOISE_STD = 0.04  # N: simulate --suite's default force noise, the thesis's JR3 (variance 1.6e-3 N^2)

# The teleop scenario's input with a mean of -6 N instead of -4 N: over 1 s runs the mean sits
# 4 std below zero, so the controller pushes throughout (sec. 7.2.1: little content above a few Hz).
ANNE_TELEOP = TeleopInput(mean=-6.0, std=1.5, bandwidth=2.0, start=0.2)

_TRAIN_K_S = tuple(float(k) for k in range(100, 1601, 50))
_TEST_K_S = (300.0, 500.0, 700.0, 900.0, 1020.0, 1100.0, 1300.0)
_SPLITS = ("train", "test")
_MAX_DRAWS = 50  # input draws per run before giving up on one that keeps the force pushing


@dataclass(frozen=True)
class SuiteRun:
    """One run of a suite.

    Attributes:
        path: the log, relative to the suite folder (``train/kt0400_ks0150.csv``); its sidecar
            ``.toml`` sits beside it.
        split: ``"train"`` or ``"test"``.
        K_sn: nominal stiffness of the controller [N/m] (K_T for a training run).
        K_s: true stiffness [N/m].
        seed: the run's random seed (input force, then noise), as ``stiffcli simulate --seed``.
    """

    path: Path
    split: str
    K_sn: float
    K_s: float
    seed: int


@dataclass(frozen=True)
class SuiteResult:
    """What :func:`write_anne_suite` wrote: the suite folder and its runs, training runs first."""

    outdir: Path
    runs: tuple[SuiteRun, ...]
    samples_per_run: int

    @property
    def train(self) -> tuple[SuiteRun, ...]:
        return tuple(r for r in self.runs if r.split == "train")

    @property
    def test(self) -> tuple[SuiteRun, ...]:
        return tuple(r for r in self.runs if r.split == "test")


def _stiffnesses(values: Sequence[float], name: str, *, allow_empty: bool = False) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if not out and not allow_empty:
        raise ConfigError(f"{name} is empty")
    for v in out:
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} values must be positive stiffnesses [N/m], got {v!r}")
    if len(set(out)) != len(out):
        raise ConfigError(f"{name} repeats a stiffness: {list(out)}")
    return out


def _label(K: float) -> str:
    """0400 for 400 N/m, 0150p5 for 150.5 N/m: file names that sort like the stiffnesses."""
    if K.is_integer():
        return f"{int(K):04d}"
    return f"{int(K):04d}p" + f"{K:.6f}".split(".")[1].rstrip("0")


def _run_seed(seed: int, split: int, index: int, draw: int) -> int:
    """A seed for draw ``draw`` of run ``index`` of split ``split``, derived from the suite seed."""
    return int(np.random.SeedSequence(seed, spawn_key=(split, index, draw)).generate_state(1)[0])


def _pushes(config: SimConfig, ramp: float) -> bool:
    """True if, without sensor noise, the contact force is never positive and is negative from the
    end of the input's ramp on: the end effector pushes on the object throughout."""
    result = simulate(replace(config, noise_std=0.0))
    F = result.signals["force"]
    return bool(np.all(F <= 0.0) and np.all(F[result.t >= ramp - 1e-12] < 0.0))


def write_anne_suite(
    outdir: Path,
    *,
    noise_std: float = 0.0,
    seed: int = 0,
    k_t: Sequence[float] = (400.0, 800.0, 1200.0),
    k_s: Sequence[float] = _TRAIN_K_S,
    duration: float = 1.0,
    test_k_sn: Sequence[float] = (500.0, 900.0),
    test_k_s: Sequence[float] = _TEST_K_S,
    teleop: TeleopInput = ANNE_TELEOP,
    model: ModelParams | None = None,
    force: bool = False,
    progress: Callable[[int, int, SuiteRun], None] | None = None,
) -> SuiteResult:
    """Write the ANNE training and test suite of thesis Table 6.4 into ``outdir``, whole or not at all.

    ``outdir/train/kt<K_T>_ks<K_s>.csv`` is one run per K_T in ``k_t`` and K_s in ``k_s``, with
    the controller designed for K_sn = K_T; ``outdir/test/ksn<K_sn>_ks<K_s>.csv`` one per K_sn in
    ``test_k_sn`` and K_s in ``test_k_s``. Each log has its sidecar ``.toml`` (written by
    :func:`stiffcli.sim.files.simulate_to_file`, as ``stiffcli simulate --scenario teleop`` would
    write it) and ``outdir/suite.json`` lists every run with its path, split, K_sn, K_s and seed.

    Every run is a spring environment (always in contact, from rest), ``duration`` [s] long, under
    the ``model`` control design (default: Table 7.1; its nominal stiffness is replaced per run)
    with force-sensor noise of std ``noise_std`` [N] and no bias, driven by the band-limited
    ``teleop`` input force. Each run gets its own input realisation, drawn so that it pushes
    throughout (:func:`_pick_seed`). The same arguments give byte-identical files. ``progress(done,
    total, run)`` follows each run as it is simulated (staged: the suite is in place when all are).

    Raises:
        ConfigError: for a bad stiffness list, seed, duration, noise or input, or a run for which
            no input draw keeps the force pushing (a loop far beyond its stability limit).
        ModelError: for a bad ``model``.
        OutputError: if ``outdir`` is a file, or a non-empty folder and ``force`` is False (nothing is
            written then), or it cannot be written.
    """
    grids = (
        _stiffnesses(k_t, "k_t"),
        _stiffnesses(k_s, "k_s"),
        _stiffnesses(test_k_sn, "test_k_sn", allow_empty=True),
        _stiffnesses(test_k_s, "test_k_s", allow_empty=True),
    )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"the suite seed must be a non-negative whole number, got {seed!r}")
    if not teleop.mean < 0:
        raise ConfigError(f"the suite's input force must push: its mean must be negative, got {teleop.mean!r} N")
    plans = _plan_runs(model or ModelParams(), grids, float(duration), teleop, float(noise_std))
    _check_outdir(outdir, force)

    from stiffcli.io.atomic import staged_dir  # the writers load only when a suite is written

    with staged_dir(outdir, force=force, owned=(*_SPLITS, SUITE_FILE), ending=True) as tmp:
        runs = _write_runs(tmp, plans, seed, teleop, outdir, progress)
        n = plans[0][0][1].n_samples
        manifest = _manifest(
            runs, seed=seed, noise_std=float(noise_std), duration=float(duration), samples=n, teleop=teleop, grids=grids
        )
        (tmp / SUITE_FILE).write_text(json.dumps(manifest, indent=2, allow_nan=False) + "\n")
    return SuiteResult(outdir=outdir, runs=tuple(runs), samples_per_run=n)


def _check_outdir(outdir: Path, force: bool) -> None:
    """Refuse a file, or a non-empty folder without ``force``, before anything is simulated."""
    if outdir.exists() and not outdir.is_dir():
        raise OutputError(f"{outdir} is a file, not a folder; give the suite a folder")
    if outdir.is_dir() and any(outdir.iterdir()) and not force:
        raise OutputError(f"folder {outdir} is not empty; pass --force to replace its suite or choose another folder")


def _plan_runs(
    model: ModelParams,
    grids: tuple[tuple[float, ...], ...],
    duration: float,
    teleop: TeleopInput,
    noise_std: float,
) -> list[list[tuple[str, SimConfig]]]:
    """Per split (train, test), each run's file name and configuration, without its seed yet."""
    train_k_t, train_k_s, test_ksn, test_ks = grids
    plans: list[list[tuple[str, SimConfig]]] = [[], []]
    for split, (nominal, true, prefix) in enumerate(((train_k_t, train_k_s, "kt"), (test_ksn, test_ks, "ksn"))):
        for K_sn in nominal:
            for K_s in true:
                config = SimConfig(
                    model=replace(model, nominal_stiffness=K_sn),
                    duration=duration,
                    stiffness=((0.0, K_s),),
                    environment="spring",
                    input_force=teleop,
                    noise_std=noise_std,
                )
                name = f"{prefix}{_label(K_sn)}_ks{_label(K_s)}.csv"
                if any(name == other for other, _ in plans[split]):
                    raise ConfigError(f"two runs would both be named {name}; give stiffnesses that differ in mN/m")
                plans[split].append((name, config))
    return plans


def _write_runs(
    tmp: Path,
    plans: list[list[tuple[str, SimConfig]]],
    seed: int,
    teleop: TeleopInput,
    outdir: Path,
    progress: Callable[[int, int, SuiteRun], None] | None = None,
) -> list[SuiteRun]:
    """Simulate every planned run with its seed into ``tmp``/<split>/<name> (log and sidecar).

    Raises:
        OutputError: a file cannot be written, naming ``outdir`` (the suite's folder) and the cause.
    """
    from stiffcli.sim.files import simulate_to_file

    runs: list[SuiteRun] = []
    used: set[int] = set()
    total = sum(len(plan) for plan in plans)
    for split, plan in enumerate(plans):
        (tmp / _SPLITS[split]).mkdir()
        for index, (name, config) in enumerate(plan):
            path = Path(_SPLITS[split]) / name
            run_seed = _pick_seed(config, seed, split, index, used, teleop.start, path.as_posix())
            used.add(run_seed)
            try:
                simulate_to_file(replace(config, seed=run_seed), tmp / path, scenario="teleop")
            except OutputError as err:  # it names a file in the temporary folder: say what failed, and where
                cause = err.__cause__
                reason = (cause.strerror if isinstance(cause, OSError) else None) or cause or err
                raise OutputError(f"cannot write into {outdir}: {reason}") from err
            runs.append(
                SuiteRun(path, _SPLITS[split], config.model.nominal_stiffness, config.stiffness[0][1], run_seed)
            )
            if progress:
                progress(len(runs), total, runs[-1])
    return runs


def _pick_seed(config: SimConfig, seed: int, split: int, index: int, used: set[int], ramp: float, name: str) -> int:
    """The seed of one run's input realisation, derived from the suite's ``seed``, the split and
    the run's index; no two runs of the suite share a seed, so the test inputs are not used in
    training. A draw whose noise-free contact force would become positive somewhere is replaced by
    the next one, so every run pushes throughout; that happens where the loop rings after a strong
    underestimation of K_s (with Table 7.1, K_sn = 400 N/m becomes unstable from K_s = 1480 N/m:
    Table 6.4's runs at K_s = 1500-1600 N/m oscillate with growing amplitude, bounded over 1 s).
    """
    for draw in range(_MAX_DRAWS):
        candidate = _run_seed(seed, split, index, draw)
        if candidate not in used and _pushes(replace(config, seed=candidate), ramp):
            return candidate
    ratio = config.stiffness[0][1] / config.model.nominal_stiffness
    raise ConfigError(
        f"{name}: none of {_MAX_DRAWS} input draws keeps the contact force pushing over the run "
        f"(K_s/K_sn = {ratio:.3g}: the force loop oscillates with growing amplitude); "
        "use a smaller K_s/K_sn or a shorter duration"
    )


def _manifest(
    runs: list[SuiteRun],
    *,
    seed: int,
    noise_std: float,
    duration: float,
    samples: int,
    teleop: TeleopInput,
    grids: tuple[tuple[float, ...], ...],
) -> dict[str, Any]:
    train_k_t, train_k_s, test_ksn, test_ks = grids
    return {
        "suite": "anne-train",
        "stiffcli_version": __version__,
        "seed": seed,
        "noise_std": noise_std,
        "duration": duration,
        "samples_per_run": samples,
        "input": {"kind": "teleop", **{f.name: getattr(teleop, f.name) for f in fields(teleop)}},
        "train": {"K_T": list(train_k_t), "K_s": list(train_k_s)},
        "test": {"K_sn": list(test_ksn), "K_s": list(test_ks)},
        "runs": [
            {"path": r.path.as_posix(), "split": r.split, "K_sn": r.K_sn, "K_s": r.K_s, "seed": r.seed} for r in runs
        ],
    }

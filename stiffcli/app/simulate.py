"""``stiffcli simulate``: one simulated run written as a log, optionally with K_sn adapted online by
an estimator, or the ANNE training suite."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from stiffcli.config import UserConfig, config_from_tables
from stiffcli.errors import ConfigError
from stiffcli.estimators import registry
from stiffcli.estimators.anne import AnneParams
from stiffcli.estimators.asba import Asba, AsbaParams
from stiffcli.estimators.base import Estimator
from stiffcli.model.params import ModelParams
from stiffcli.sim import ScenarioOptions, SimConfig, SimResult, SuiteResult, build_scenario, write_anne_suite
from stiffcli.sim.adapt import AdaptRule
from stiffcli.sim.files import simulate_to_file
from stiffcli.sim.palpation import PalpationConfig, PalpationRun, palpation_to_file
from stiffcli.sim.scenarios import build_palpation
from stiffcli.sim.suites import SUITE_NOISE_STD, SuiteRun

__all__ = [
    "Adaptation",
    "SimulatedPalpation",
    "SimulatedRun",
    "adapting_estimator",
    "simulate_palpation",
    "simulate_run",
    "simulate_suite",
]


@dataclass(frozen=True)
class Adaptation:
    """``simulate --adapt NAME``: K_sn follows estimator ``estimator`` (see ``stiffcli.sim.adapt``).

    Attributes:
        anne_model: the model file, for ``anne``.
    """

    estimator: str
    period: float = 0.012
    gain: float = 1.0
    deadband: float = 0.02
    anne_model: Path | None = None


@dataclass(frozen=True)
class SimulatedRun:
    """What ``simulate_run`` wrote: the log, the run, and the controller's initial design."""

    out: Path
    fmt: str
    config: SimConfig
    result: SimResult


@dataclass(frozen=True)
class SimulatedPalpation:
    """What ``simulate_palpation`` wrote: the log and the run."""

    out: Path
    fmt: str
    config: PalpationConfig
    run: PalpationRun


def adapting_estimator(
    name: str, config: ModelParams, user: UserConfig, adaptation: Adaptation
) -> tuple[AdaptRule, Estimator]:
    """The rule and the estimator for ``simulate --adapt NAME``; ``config`` is the controller's
    initial design, ``user`` the ``-c`` file (its estimator tables). ASBA's K_sn is kept on its
    candidate grid (it has curves only for those nominal stiffnesses).

    Raises:
        ConfigError: for an unknown estimator, one that cannot run online (the position-based
            baselines), or a bad rule parameter.
    """
    if not registry.spec(name).online:
        raise ConfigError(
            f"{name} needs the object position, which the controller does not have; adapt with "
            f"{', '.join(registry.online_names()[:-1])} or {registry.online_names()[-1]}"
        )
    tables = {k: v for k, v in user.tables.items() if k not in ("signals", "log", "simulate")}
    if adaptation.anne_model is not None:
        table = AnneParams.TABLE
        tables = {**tables, table: {**tables.get(table, {}), "model": str(adaptation.anne_model)}}
    est_config = replace(config_from_tables(tables), model=config)
    grid = tuple(est_config.of(AsbaParams.TABLE).candidates) if name == Asba.name else ()
    rule = AdaptRule(
        estimator=name, period=adaptation.period, gain=adaptation.gain, deadband=adaptation.deadband, grid=grid
    )
    return rule, est_config.estimator(name)


def _model(user: UserConfig) -> ModelParams | None:
    """The control design of the ``-c`` file's [model] table, or None for the defaults."""
    if user.path is None:
        return None
    return config_from_tables({"model": user.tables.get("model", {})}).model


def simulate_run(
    out: Path,
    *,
    scenario: str,
    options: ScenarioOptions,
    user: UserConfig | None = None,
    fmt: str = "csv",
    storage: str = "sqlite3",
    axis: str = "z",
    adaptation: Adaptation | None = None,
    force: bool = False,
) -> SimulatedRun:
    """Simulate scenario ``scenario`` under the ``-c`` file's model and write the log ``out``.

    The config's K_sn is the controller's unless ``options.ksn`` says otherwise.

    Raises:
        ConfigError, ModelError: bad options; OutputError: ``out`` exists and ``force`` is False.
    """
    user = user or UserConfig()
    model = _model(user)
    if model is not None and options.ksn is None and "nominal_stiffness" in user.tables.get("model", {}):
        options = replace(options, ksn=model.nominal_stiffness)
    sim_config = build_scenario(scenario, options, model)
    estimator = None
    if adaptation is not None:
        rule, estimator = adapting_estimator(adaptation.estimator, sim_config.model, user, adaptation)
        sim_config = replace(sim_config, adapt=rule)
    result = simulate_to_file(
        sim_config, out, scenario=scenario, force=force, fmt=fmt, storage=storage, axis=axis, estimator=estimator
    )
    return SimulatedRun(out=out, fmt=fmt, config=sim_config, result=result)


def simulate_palpation(
    out: Path, *, options: ScenarioOptions, fmt: str = "csv", storage: str = "sqlite3", force: bool = False
) -> SimulatedPalpation:
    """``simulate --scenario palpation``: a probe pressing a tilted spring surface while it slides,
    logged at about 66 Hz on irregular stamps (``stiffcli.sim.palpation``), written as ``out``.

    Raises:
        ConfigError: options of the loop scenarios, values out of range; OutputError: ``out``
            exists and ``force`` is False.
    """
    config = build_palpation(options)
    run = palpation_to_file(config, out, fmt=fmt, storage=storage, force=force)
    return SimulatedPalpation(out=out, fmt=fmt, config=config, run=run)


def simulate_suite(
    out: Path,
    *,
    noise_std: float = SUITE_NOISE_STD,
    seed: int = 0,
    user: UserConfig | None = None,
    force: bool = False,
    progress: Callable[[int, int, SuiteRun], None] | None = None,
) -> SuiteResult:
    """``simulate --suite anne-train``: the ANNE training and test suite in the folder ``out``, under
    the ``-c`` file's model, with the thesis's force noise (std 0.04 N) unless ``noise_std`` says otherwise.
    ``progress(done, total, run)`` follows each run as it is simulated.

    Raises:
        ConfigError, ModelError, OutputError: see ``write_anne_suite``.
    """
    model = _model(user or UserConfig())
    return write_anne_suite(out, noise_std=noise_std, seed=seed, model=model, force=force, progress=progress)

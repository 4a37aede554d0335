"""The one table of estimators: what each is called, where its parameters live, how it is built.

The command line's ``-e`` choices, the config tables, ``simulate --adapt`` and the colours of
every picture come from ``ESTIMATORS``. Adding an estimator is a new module in this package and
one ``EstimatorSpec`` line below.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

from stiffcli.errors import ConfigError, StiffcliError, did_you_mean
from stiffcli.estimators.anne import Anne, AnneModel, AnneParams
from stiffcli.estimators.asba import Asba, AsbaParams
from stiffcli.estimators.base import Estimator
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.estimators.coba_window import CobaWindow, CobaWindowParams
from stiffcli.estimators.rls import Rls, RlsJoint, RlsParams
from stiffcli.model.params import ModelParams

__all__ = [
    "DEFAULT_ESTIMATOR",
    "DEFAULT_WITHOUT_POSITION",
    "ESTIMATORS",
    "EstimatorSpec",
    "PARAMETER_TABLES",
    "build",
    "default_estimator",
    "online_names",
    "own_stamps_names",
    "runnable",
    "spec",
]


class Parameters(Protocol):
    """A frozen dataclass of an estimator's parameters, with the name of its config table."""

    TABLE: ClassVar[str]


@dataclass(frozen=True)
class EstimatorSpec:
    """One estimator.

    Attributes:
        cls: its class; ``cls.name`` is the name on the command line and in every output
            (``-e coba-window``), written once, in the estimator's own module.
        params: the frozen dataclass of its parameters; ``params.TABLE`` is their config table
            (rls and rls-joint share ``[rls]``) and the field types are the table's key types.
        build: makes the estimator from its parameters and the controller's model.
        online: True when it needs only what the controller has (force, command, K_sn), so it can
            run inside the loop (``simulate --adapt``); False for the position-based baselines.
        colour: its colour in every picture, from the Okabe–Ito palette (colour-blind safe; no
            two estimators' colours are alike under protanopia, deuteranopia or tritanopia, and
            none is the black or grey of the force, the truth and K_sn).
        uniform_period: True when it runs the controller's model, so it needs a sample every
            ``[model] ts``; False when it runs on the log's own stamps, however irregular (rls and
            rls-joint: no model, a memory in seconds).
    """

    cls: type[Estimator]
    params: type[Parameters]
    build: Callable[[Any, ModelParams], Estimator]
    online: bool
    colour: str
    uniform_period: bool = True

    @property
    def name(self) -> str:
        return str(self.cls.name)

    @property
    def table(self) -> str:
        return str(self.params.TABLE)


def _anne(params: AnneParams, model: ModelParams) -> Estimator:
    if not params.model:
        raise ConfigError(f"{Anne.name} needs a trained model: give --model FILE (stiffcli train-anne makes one)")
    return Anne(params, AnneModel.load(Path(params.model)), model.nominal_stiffness)


ESTIMATORS: dict[str, EstimatorSpec] = {
    s.name: s
    for s in (
        EstimatorSpec(Coba, CobaParams, Coba, online=True, colour="#0072B2"),
        EstimatorSpec(CobaWindow, CobaWindowParams, CobaWindow, online=True, colour="#D55E00"),
        EstimatorSpec(Asba, AsbaParams, Asba, online=True, colour="#009E73"),
        EstimatorSpec(Rls, RlsParams, lambda p, _m: Rls(p), online=False, colour="#CC79A7", uniform_period=False),
        EstimatorSpec(
            RlsJoint, RlsParams, lambda p, _m: RlsJoint(p), online=False, colour="#E69F00", uniform_period=False
        ),
        EstimatorSpec(Anne, AnneParams, _anne, online=True, colour="#56B4E9"),
    )
}

# What estimate and compare run without -e: the most accurate across the sample logs and noisy
# free-space -> contact runs (README, "Which estimator"). It needs the end effector's position; a log
# without one runs DEFAULT_WITHOUT_POSITION, the most accurate of those that need force and command only.
DEFAULT_ESTIMATOR = RlsJoint.name
DEFAULT_WITHOUT_POSITION = CobaWindow.name

# table -> parameter class, in the order the tables are written (each table once)
PARAMETER_TABLES: dict[str, type[Parameters]] = {s.table: s.params for s in ESTIMATORS.values()}


def spec(name: str) -> EstimatorSpec:
    """The estimator called ``name``.

    Raises:
        ConfigError: for an unknown name, with the closest known one.
    """
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown estimator {name!r}{did_you_mean(name, list(ESTIMATORS))}; available: {', '.join(ESTIMATORS)}"
        ) from None


def build(name: str, params: Any, model: ModelParams) -> Estimator:
    """Estimator ``name`` with its ``params`` (an instance of its spec's ``params``) and ``model``."""
    return spec(name).build(params, model)


def default_estimator(available: Collection[str], built: Callable[[str], Estimator]) -> str:
    """What runs without -e on a log with the signals ``available``: ``DEFAULT_ESTIMATOR`` where it
    can run, else ``DEFAULT_WITHOUT_POSITION`` (``built`` as for ``runnable``)."""
    return DEFAULT_ESTIMATOR if DEFAULT_ESTIMATOR in runnable(available, built) else DEFAULT_WITHOUT_POSITION


def online_names() -> tuple[str, ...]:
    """The estimators that can run inside the controller (``simulate --adapt``)."""
    return tuple(name for name, s in ESTIMATORS.items() if s.online)


def own_stamps_names() -> tuple[str, ...]:
    """The estimators that run on a log's own stamps, without a uniform period."""
    return tuple(name for name, s in ESTIMATORS.items() if not s.uniform_period)


def runnable(available: Collection[str], built: Callable[[str], Estimator]) -> tuple[str, ...]:
    """The estimators whose required signals are all in ``available``, in the table's order.

    ``built(name)`` makes an estimator as the run would: its parameters decide what it needs (COBA
    with ``compensate`` needs the active state), and one that cannot be built (ANNE without a
    model file) cannot run.
    """
    have = set(available)
    names = []
    for name in ESTIMATORS:
        try:
            needs = built(name).required_signals
        except StiffcliError:
            continue
        if set(needs) <= have:
            names.append(name)
    return tuple(names)

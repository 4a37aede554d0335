"""``stiffcli simulate OUT``: a run of the thesis force-control loop, or a suite of runs."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar, cast

import click

from stiffcli.cli.options import (
    EstimatorChoice,
    PathOrUrl,
    apply_options,
    config_option,
    pairs,
    setup_logging,
    triple,
    verbosity,
)
from stiffcli.cli.progress import Progress
from stiffcli.errors import StiffcliError
from stiffcli.estimators.anne import Anne
from stiffcli.estimators.registry import online_names

__all__ = ["simulate"]

F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class _Run:
    """The options of one run, as given (parsed by ``options``, so --suite can refuse them first)."""

    ks: float | None
    ksn: float | None
    duration: float | None
    noise_std: float
    seed: int
    steps: str | None
    schedule: str | None
    sine: str | None
    teleop: str | None
    surface_gap: float | None
    bias: float
    bias_after_contact: float | None
    disturbance: str | None
    normal_tilt: float | None
    start_in_contact: bool

    def options(self) -> Any:
        """The scenario options, pairs and triples parsed."""
        from stiffcli.sim import ScenarioOptions

        return ScenarioOptions(
            ks=self.ks,
            ksn=self.ksn,
            duration=self.duration,
            noise_std=self.noise_std,
            seed=self.seed,
            steps=pairs(self.steps, "TIME:FORCE", "--steps", "0.2:-5,1.8:-10"),
            schedule=pairs(self.schedule, "TIME:STIFFNESS", "--schedule", "0:3000,1.8:300"),
            sine=triple(self.sine, "AMP,FREQ,OFFSET", "--sine"),
            teleop=triple(self.teleop, "MEAN,STD,BANDWIDTH", "--teleop"),
            surface_gap=self.surface_gap,
            bias=self.bias,
            bias_after_contact=self.bias_after_contact,
            disturbance=_disturbance(self.disturbance),
            normal_tilt=self.normal_tilt,
            start_in_contact=self.start_in_contact,
        )


def _disturbance(text: str | None) -> Any:
    from stiffcli.sim import Disturbance

    if text is None:
        return Disturbance()
    kind, sep, level = text.partition(":")
    try:
        return Disturbance(kind=kind, level=float(level)) if sep else Disturbance(kind="x")
    except (ValueError, StiffcliError):
        raise click.BadParameter(
            f"expected constant:LEVEL or two_level:LEVEL, got {text!r}", param_hint="--disturbance"
        ) from None


@dataclass(frozen=True)
class _Adapt:
    """--adapt and its rule's options; ``estimator`` None: K_sn stays fixed."""

    estimator: str | None
    period: float
    gain: float
    deadband: float
    anne_model: Path | None

    def request(self) -> Any:
        from stiffcli.app.simulate import Adaptation

        if self.estimator is None:
            return None
        return Adaptation(self.estimator, self.period, self.gain, self.deadband, self.anne_model)


def _collect(into: str, cls: type, names: dict[str, str], options: list[Callable[[F], F]]) -> Callable[[F], F]:
    """Click options whose values reach the command as one ``cls`` argument named ``into``
    (``names``: field <- parameter)."""

    def decorate(command: F) -> F:
        @functools.wraps(command)
        def wrapper(**kwargs: Any) -> Any:
            kwargs[into] = cls(**{f: kwargs.pop(p) for f, p in names.items()})
            return command(**kwargs)

        return apply_options(options, cast(F, wrapper))

    return decorate


_scenario_options = _collect(
    "run",
    _Run,
    {
        "ks": "ks",
        "ksn": "ksn",
        "duration": "duration",
        "noise_std": "noise_std",
        "seed": "seed",
        "steps": "steps",
        "schedule": "schedule",
        "sine": "sine",
        "teleop": "teleop",
        "surface_gap": "surface_gap",
        "bias": "bias",
        "bias_after_contact": "bias_after_contact",
        "disturbance": "disturbance",
        "normal_tilt": "normal_tilt",
        "start_in_contact": "start_in_contact",
    },
    [
        click.option("--ks", type=float, help="True stiffness K_s [N/m]."),
        click.option("--ksn", type=float, help="Nominal stiffness K_sn of the controller [N/m]."),
        click.option("--duration", type=float, help="Length of the run [s]."),
        click.option(
            "--noise-std",
            type=float,
            default=0.0,
            show_default=True,
            help="Force-sensor noise std [N] (the thesis's JR3: 0.04).",
        ),
        click.option("--seed", type=int, default=0, show_default=True, help="Random seed."),
        click.option("--steps", metavar="T:F,...", help="Input force steps, e.g. '0.2:-5,1.8:-10' [s:N]."),
        click.option(
            "--schedule",
            metavar="T:K,...",
            help="Piecewise true stiffness instead of --ks, e.g. '0:3000,1.8:300' [s:N/m] (not for contact).",
        ),
        click.option("--sine", metavar="AMP,FREQ,OFFSET", help="Sine input force [N, Hz, N] (default 2.5,0.5,-2.5)."),
        click.option("--teleop", metavar="MEAN,STD,BW", help="Teleoperation-like input [N, N, Hz] (default -4,1.5,2)."),
        click.option("--surface-gap", type=float, help="contact: start this far above the surface [m]."),
        click.option("--bias", type=float, default=0.0, show_default=True, help="Force-sensor bias [N]."),
        click.option("--bias-after-contact", type=float, help="Bias after the first contact [N] (sec. 7.3.3)."),
        click.option(
            "--disturbance", metavar="KIND:LEVEL", help="Additional input disturbance: constant:L or two_level:L."
        ),
        click.option(
            "--normal-tilt",
            type=float,
            metavar="DEG",
            help="palpation: the surface normal's angle from z [deg] (default 20, at most 60).",
        ),
        click.option("--start-in-contact", is_flag=True, help="palpation: start pressed instead of above the surface."),
    ],
)
_adaptation_options = _collect(
    "adaptation",
    _Adapt,
    {
        "estimator": "adapt",
        "period": "adapt_period",
        "gain": "adapt_gain",
        "deadband": "adapt_deadband",
        "anne_model": "anne_model",
    },
    [
        click.option(
            "--adapt",
            type=EstimatorChoice(
                online_names(), why="it needs the object position, which the controller does not have"
            ),
            help="Adapt K_sn online from this estimator's estimate (sec. 3.2.3); see docs/simulation.md.",
        ),
        click.option(
            "--adapt-period", type=float, default=0.012, show_default=True, help="Time between K_sn updates [s]."
        ),
        click.option(
            "--adapt-gain",
            type=float,
            default=1.0,
            show_default=True,
            help="Fraction of the way to the estimate K_sn moves per update (first-order filter), in (0, 1].",
        ),
        click.option(
            "--adapt-deadband",
            type=float,
            default=0.02,
            show_default=True,
            help="Relative change of K_sn below which the controller is not retuned.",
        ),
        click.option(
            "--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for --adapt anne)."
        ),
    ],
)


@click.command(
    short_help="Simulate the thesis force-control loop and write a log with its model, or a suite of logs.",
    epilog="""Examples:

\b
  stiffcli simulate out/step.csv --scenario step --ks 2000 --ksn 1000
  stiffcli simulate out/contact.mcap --scenario contact --ks 500 --format mcap
  stiffcli simulate out/adapted.csv --scenario hetero --adapt coba-window
  stiffcli simulate out/suite --suite anne-train""",
)
@click.argument("out", type=PathOrUrl())
@click.option(
    "--scenario",
    type=click.Choice(["step", "sine", "teleop", "contact", "hetero", "palpation"]),
    default="step",
    show_default=True,
    help="What to simulate (thesis ch. 6); palpation: a probe pressing a tilted surface while sliding, "
    "logged on three axes at about 66 Hz on irregular stamps, with no force loop.",
)
@click.option(
    "--suite",
    type=click.Choice(["anne-train"]),
    help="Write a suite of runs into the folder OUT instead: anne-train = the ANNE training set of Table 6.4 "
    "and a test set, with --noise-std 0.04 unless given. Only --noise-std, --seed, --force and -c apply.",
)
@_scenario_options
@config_option("TOML with a [model] table.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "mcap", "bag", "rosbag2"]),
    default="csv",
    show_default=True,
    help="CSV, MCAP (ROS 2), ROS 1 bag or ROS 2 bag folder.",
)
@click.option(
    "--storage",
    type=click.Choice(["sqlite3", "mcap"]),
    default="sqlite3",
    show_default=True,
    help="Storage of a ROS 2 bag.",
)
@click.option(
    "--axis",
    type=click.Choice(["x", "y", "z"]),
    default="z",
    show_default=True,
    help="Axis of the wrench and pose that carries the simulated axis.",
)
@_adaptation_options
@click.option("--force", is_flag=True, help="Overwrite OUT and its sidecar (with --suite: replace the suite in OUT).")
@verbosity
def simulate(
    out: Path,
    scenario: str,
    suite: str | None,
    run: _Run,
    config_path: Path | None,
    fmt: str,
    storage: str,
    axis: str,
    adaptation: _Adapt,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Simulate the thesis force-control loop and write the log OUT with its model parameters
    (a sidecar OUT.toml, or a metadata record in an MCAP file); with --suite, write a suite of
    logs into the folder OUT."""
    setup_logging(quiet, verbose)
    if adaptation.anne_model is not None and adaptation.estimator != Anne.name:
        raise click.UsageError("--model is for --adapt anne")
    # the simulator loads numpy, scipy and the log writers: imported here, so --help stays instant
    from stiffcli.app.simulate import simulate_run
    from stiffcli.config import UserConfig
    from stiffcli.report.text import simulated_line

    user = UserConfig.load(config_path)
    if suite is not None:
        _suite(suite, out, run, user, force=force, quiet=quiet)
        return
    if scenario == "palpation":
        _palpation(out, run, fmt, storage, force=force, quiet=quiet)
        return
    done = simulate_run(
        out,
        scenario=scenario,
        options=run.options(),
        user=user,
        fmt=fmt,
        storage=storage,
        axis=axis,
        adaptation=adaptation.request(),
        force=force,
    )
    if not quiet:
        click.echo(simulated_line(done, adaptation.estimator))


def _suite(suite: str, out: Path, run: _Run, user: Any, *, force: bool, quiet: bool) -> None:
    """simulate --suite: the runs of the suite, each said as it is simulated."""
    from click.core import ParameterSource

    from stiffcli.app.simulate import simulate_suite
    from stiffcli.report.text import suite_line

    _refuse_single_run_options()
    given = click.get_current_context().get_parameter_source("noise_std") != ParameterSource.DEFAULT
    noise = {"noise_std": run.noise_std} if given else {}  # a suite's own default: the thesis's noise
    with Progress("simulating the suite", "simulated", "runs", quiet=quiet) as progress:
        result = simulate_suite(
            out,
            **noise,
            seed=run.seed,
            user=user,
            force=force,
            progress=lambda _done, total, one: progress.done(one.path.as_posix(), total),
        )
    if not quiet:
        click.echo(suite_line(suite, result, out))


_PALPATION_REFUSED = ("config_path", "axis", "adapt", "adapt_period", "adapt_gain", "adapt_deadband", "anne_model")


def _palpation(out: Path, run: _Run, fmt: str, storage: str, *, force: bool, quiet: bool) -> None:
    """simulate --scenario palpation: no force loop, so no model, no adaptation, and all three axes."""
    from click.core import ParameterSource

    from stiffcli.app.simulate import simulate_palpation
    from stiffcli.report.text import palpation_line

    ctx = click.get_current_context()
    given = [
        max(param.opts, key=len)
        for param in ctx.command.params
        if param.name in _PALPATION_REFUSED
        and ctx.get_parameter_source(param.name or "") not in (None, ParameterSource.DEFAULT)
    ]
    if given:
        raise click.UsageError(
            f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply to the palpation scenario, "
            "which runs no force loop and writes all three axes"
        )
    done = simulate_palpation(out, options=run.options(), fmt=fmt, storage=storage, force=force)
    if not quiet:
        click.echo(palpation_line(done))


_SUITE_OPTIONS = ("out", "suite", "noise_std", "seed", "config_path", "force", "quiet", "verbose")  # what --suite takes


def _refuse_single_run_options() -> None:
    """simulate --suite makes its own runs: refuse the options of a single run."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    given = [
        max(param.opts, key=len)
        for param in ctx.command.params
        if param.name not in _SUITE_OPTIONS
        and ctx.get_parameter_source(param.name or "") not in (None, ParameterSource.DEFAULT)
    ]
    if given:
        raise click.UsageError(
            f"{', '.join(given)} {'does' if len(given) == 1 else 'do'} not apply to --suite, which makes its own "
            "runs; only --noise-std, --seed, --force and -c do"
        )

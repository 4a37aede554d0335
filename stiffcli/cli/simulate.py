"""``stiffcli simulate OUT``: a run of the thesis force-control loop, or a suite of runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from stiffcli.cli.options import EstimatorChoice, config_option, pairs, setup_logging, triple, verbosity
from stiffcli.errors import StiffcliError
from stiffcli.estimators.registry import online_names

__all__ = ["simulate"]


@click.command()
@click.argument("out", type=click.Path(path_type=Path))
@click.option(
    "--scenario",
    type=click.Choice(["step", "sine", "teleop", "contact", "hetero"]),
    default="step",
    show_default=True,
    help="What to simulate (thesis ch. 6).",
)
@click.option(
    "--suite",
    type=click.Choice(["anne-train"]),
    help="Write a suite of runs into the folder OUT instead: anne-train = the ANNE training set of Table 6.4 "
    "and a test set. Only --noise-std, --seed, --force and -c apply.",
)
@click.option("--ks", type=float, help="True stiffness K_s [N/m].")
@click.option("--ksn", type=float, help="Nominal stiffness K_sn of the controller [N/m].")
@click.option("--duration", type=float, help="Length of the run [s].")
@click.option(
    "--noise-std",
    type=float,
    default=0.0,
    show_default=True,
    help="Force-sensor noise std [N] (the thesis's JR3: 0.04).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--steps", metavar="T:F,...", help="Input force steps, e.g. '0.2:-5,1.8:-10' [s:N].")
@click.option(
    "--schedule",
    metavar="T:K,...",
    help="Piecewise true stiffness instead of --ks, e.g. '0:3000,1.8:300' [s:N/m] (not for contact).",
)
@click.option("--sine", metavar="AMP,FREQ,OFFSET", help="Sine input force [N, Hz, N] (default 2.5,0.5,-2.5).")
@click.option("--teleop", metavar="MEAN,STD,BW", help="Teleoperation-like input [N, N, Hz] (default -4,1.5,2).")
@click.option("--surface-gap", type=float, help="contact: start this far above the surface [m].")
@click.option("--bias", type=float, default=0.0, show_default=True, help="Force-sensor bias [N].")
@click.option("--bias-after-contact", type=float, help="Bias after the first contact [N] (sec. 7.3.3).")
@click.option("--disturbance", metavar="KIND:LEVEL", help="Additional input disturbance: constant:L or two_level:L.")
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
@click.option(
    "--adapt",
    type=EstimatorChoice(online_names(), why="it needs the object position, which the controller does not have"),
    help="Adapt K_sn online from this estimator's estimate (sec. 3.2.3); see docs/simulation.md.",
)
@click.option("--adapt-period", type=float, default=0.012, show_default=True, help="Time between K_sn updates [s].")
@click.option(
    "--adapt-gain",
    type=float,
    default=1.0,
    show_default=True,
    help="Fraction of the way to the estimate K_sn moves per update (first-order filter), in (0, 1].",
)
@click.option(
    "--adapt-deadband",
    type=float,
    default=0.02,
    show_default=True,
    help="Relative change of K_sn below which the controller is not retuned.",
)
@click.option("--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for --adapt anne).")
@click.option("--force", is_flag=True, help="Overwrite OUT and its sidecar (with --suite: replace the suite in OUT).")
@verbosity
def simulate(
    out: Path,
    scenario: str,
    suite: str | None,
    ks: float | None,
    ksn: float | None,
    duration: float | None,
    noise_std: float,
    seed: int,
    steps: str | None,
    schedule: str | None,
    sine: str | None,
    teleop: str | None,
    surface_gap: float | None,
    bias: float,
    bias_after_contact: float | None,
    disturbance: str | None,
    config_path: Path | None,
    fmt: str,
    storage: str,
    axis: str,
    adapt: str | None,
    adapt_period: float,
    adapt_gain: float,
    adapt_deadband: float,
    anne_model: Path | None,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Simulate the thesis force-control loop and write the log OUT with its model parameters
    (a sidecar OUT.toml, or a metadata record in an MCAP file); with --suite, write a suite of
    logs into the folder OUT."""
    setup_logging(quiet, verbose)
    if anne_model is not None and adapt != "anne":
        raise click.UsageError("--model is for --adapt anne")
    # the simulator loads numpy, scipy and the log writers: imported here, so --help stays instant
    from stiffcli.app.simulate import Adaptation, simulate_run, simulate_suite
    from stiffcli.config import UserConfig
    from stiffcli.report.text import simulated_line, suite_line

    if suite is not None:
        _refuse_single_run_options()
        result = simulate_suite(out, noise_std=noise_std, seed=seed, user=UserConfig.load(config_path), force=force)
        if not quiet:
            click.echo(suite_line(suite, result, out))
        return
    options = _scenario_options(
        ks,
        ksn,
        duration,
        noise_std,
        seed,
        steps,
        schedule,
        sine,
        teleop,
        surface_gap,
        bias,
        bias_after_contact,
        disturbance,
    )
    adaptation = None if adapt is None else Adaptation(adapt, adapt_period, adapt_gain, adapt_deadband, anne_model)
    run = simulate_run(
        out,
        scenario=scenario,
        options=options,
        user=UserConfig.load(config_path),
        fmt=fmt,
        storage=storage,
        axis=axis,
        adaptation=adaptation,
        force=force,
    )
    if not quiet:
        click.echo(simulated_line(run, adapt))


def _scenario_options(
    ks: float | None,
    ksn: float | None,
    duration: float | None,
    noise_std: float,
    seed: int,
    steps: str | None,
    schedule: str | None,
    sine: str | None,
    teleop: str | None,
    surface_gap: float | None,
    bias: float,
    bias_after_contact: float | None,
    disturbance: str | None,
) -> Any:
    """The scenario options of the command line, its pairs and triples parsed."""
    from stiffcli.sim import Disturbance, ScenarioOptions

    dist = Disturbance()
    if disturbance is not None:
        kind, sep, level = disturbance.partition(":")
        try:
            dist = Disturbance(kind=kind, level=float(level)) if sep else Disturbance(kind="x")
        except (ValueError, StiffcliError):
            raise click.BadParameter(
                f"expected constant:LEVEL or two_level:LEVEL, got {disturbance!r}", param_hint="--disturbance"
            ) from None
    return ScenarioOptions(
        ks=ks,
        ksn=ksn,
        duration=duration,
        noise_std=noise_std,
        seed=seed,
        steps=pairs(steps, "TIME:FORCE", "--steps", "0.2:-5,1.8:-10"),
        schedule=pairs(schedule, "TIME:STIFFNESS", "--schedule", "0:3000,1.8:300"),
        sine=triple(sine, "AMP,FREQ,OFFSET", "--sine"),
        teleop=triple(teleop, "MEAN,STD,BANDWIDTH", "--teleop"),
        surface_gap=surface_gap,
        bias=bias,
        bias_after_contact=bias_after_contact,
        disturbance=dist,
    )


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

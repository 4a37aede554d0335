"""What the commands share on the command line: option groups, value types and logging."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from stiffcli.errors import StiffcliError, did_you_mean
from stiffcli.estimators.registry import ESTIMATORS

__all__ = [
    "EstimatorChoice",
    "PathOrUrl",
    "apply_options",
    "command_line",
    "config_option",
    "estimator_options",
    "json_option",
    "pairs",
    "plot_options",
    "reading_options",
    "setup_logging",
    "signal_overrides",
    "triple",
    "verbosity",
]

F = TypeVar("F", bound=Callable[..., Any])


class PathOrUrl(click.ParamType):
    """A log or an output folder: a path, or a URL (``s3://bucket/runs/*.mcap``; ``file://`` is a
    path), kept whole (a ``click.Path`` would fold its ``//``)."""

    name = "path"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Path:
        if isinstance(value, Path):
            return value
        from stiffcli.io.urls import as_path  # the io package loads numpy: not for --help

        return as_path(str(value))


class EstimatorChoice(click.Choice):
    """An estimator name from the registry (or the ``names`` of it that fit an option); anything
    else is refused before any log is read: a misspelt name with the closest one, a known one that
    does not fit with ``why``."""

    name = "estimator"

    def __init__(self, names: tuple[str, ...] | None = None, *, why: str = "") -> None:
        super().__init__(list(names or ESTIMATORS))
        self.why = why

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter:
            choices = ", ".join(map(str, self.choices))
            if value in ESTIMATORS:
                self.fail(f"{value} cannot be used here: {self.why}; choose from {choices}", param, ctx)
            self.fail(
                f"unknown estimator {value!r}{did_you_mean(str(value), list(ESTIMATORS))}; choose from {choices}",
                param,
                ctx,
            )


def apply_options(options: list[Callable[[F], F]], command: F) -> F:
    """``command`` decorated with ``options``, the first outermost (as when stacked with @)."""
    for option in reversed(options):
        command = option(command)
    return command


def _axes(_ctx: click.Context, _param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    from stiffcli.io import LogOptions  # the io package loads numpy and pandas: not for --help

    try:
        axes = LogOptions(axis=value).axes
    except StiffcliError as err:
        raise click.BadParameter(str(err).removeprefix("[log] axis "), param_hint="--axis") from None
    return ",".join(axes)


def _plot_formats(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    from stiffcli.config import PlotOptions  # the config module loads numpy: not for --help

    formats = tuple(f.strip().lower() for f in value.split(","))
    try:
        PlotOptions(formats=formats)
    except StiffcliError as err:
        message = str(err).removeprefix("[plots] format: ").removeprefix("[plots] format ")
        raise click.BadParameter(message, param_hint="--plot-format") from None
    return formats


def plot_options(command: F) -> F:
    """--plot-format FORMATS and --dpi N: how the pictures are written (over the config's [plots])."""
    return apply_options(
        [
            click.option(
                "--plot-format",
                "plot_formats",
                callback=_plot_formats,
                metavar="FORMAT[,FORMAT...]",
                help="Write each picture in these formats: png, pdf, svg, e.g. png,pdf,svg (default png, or the "
                "config's [plots] format).",
            ),
            click.option(
                "--dpi",
                type=click.IntRange(20, 1200),
                help="Resolution of the PNG pictures in dots per inch (default: each picture's own, or [plots] dpi).",
            ),
        ],
        command,
    )


def reading_options(command: F) -> F:
    """--signal, --axis, --time and --resample: how a log is read."""
    return apply_options(
        [
            click.option(
                "--signal",
                "signals",
                multiple=True,
                metavar="NAME=PATH",
                help="Map a signal to a topic field or CSV column, e.g. force=/ft_sensor/wrench.wrench.force.z or "
                "force=Fz (repeatable, wins over the config).",
            ),
            click.option(
                "--axis",
                callback=_axes,
                metavar="AXIS[,AXIS...]",
                help="Task axis x, y or z (default z), or several such as x,y,z: each is estimated, from one "
                "reading of the log.",
            ),
            click.option(
                "--time",
                "time_source",
                type=click.Choice(["auto", "header", "log"]),
                help="Time stamps of message logs: header stamps, log times, or header when present (default).",
            ),
            click.option(
                "--resample/--no-resample",
                default=None,
                help="Interpolate a log with gaps or irregular stamps onto a uniform grid at the model's ts.",
            ),
        ],
        command,
    )


def estimator_options(verb: str, default: str) -> Callable[[F], F]:
    """-e/--estimator NAME (repeatable, the registry's names; none given is ``()``, and the command
    runs its ``default``, said in the help) and --model FILE (for -e anne)."""
    return lambda command: apply_options(
        [
            click.option(
                "-e",
                "--estimator",
                "estimators",
                type=EstimatorChoice(),
                multiple=True,
                default=(),
                show_default=default,
                help=f"Estimator to {verb} (repeatable).",
            ),
            click.option(
                "--model", "anne_model", type=click.Path(path_type=Path), help="ANNE model file (for -e anne)."
            ),
        ],
        command,
    )


def config_option(help_text: str) -> Callable[[F], F]:
    """-c/--config FILE."""
    return click.option("-c", "--config", "config_path", type=click.Path(path_type=Path), help=help_text)


def verbosity(command: F) -> F:
    """-q/--quiet and -v/--verbose (the command calls ``setup_logging`` with them)."""
    return apply_options(
        [
            click.option("-q", "--quiet", is_flag=True, help="Print errors only: no results, notes or warnings."),
            click.option(
                "-v",
                "--verbose",
                count=True,
                help="Say more on standard error (estimate: where the model came from, the signal map); "
                "-vv: debug detail.",
            ),
        ],
        command,
    )


def json_option(command: F) -> F:
    """--json: one JSON document on standard output, the text for people on standard error."""
    return click.option(
        "--json",
        "as_json",
        is_flag=True,
        help="Print one JSON document for scripts on standard output (see docs/cli.md); the text goes to "
        "standard error. Errors still print one Error: line and nothing on standard output.",
    )(command)


def setup_logging(quiet: bool, verbose: int) -> None:
    """stiffcli's own messages at the level -q/-v ask for; the libraries' (matplotlib's font
    look-ups, Pillow's chunks) at warnings and above whatever the verbosity."""
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=max(level, logging.WARNING), format="%(message)s", stream=sys.stderr, force=True)
    logging.getLogger("stiffcli").setLevel(level)


def signal_overrides(items: tuple[str, ...]) -> dict[str, str]:
    """``--signal NAME=PATH`` entries as a mapping."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise click.BadParameter(f"expected NAME=COLUMN, got {item!r}", param_hint="--signal")
        out[name.strip()] = path.strip()
    return out


def command_line(
    signals: tuple[str, ...],
    axis: str | None = None,
    time_source: str | None = None,
    resample: bool | None = None,
    anne_model: Path | None = None,
) -> Any:
    """The reading options of the command line as the config resolver takes them."""
    from stiffcli.config import CommandLine

    return CommandLine(
        signals=signal_overrides(signals), axis=axis, time=time_source, resample=resample, anne_model=anne_model
    )


def pairs(value: str | None, what: str, param: str, example: str) -> tuple[tuple[float, float], ...] | None:
    """``'0.2:-5,1.8:-10'`` as ((0.2, -5.0), (1.8, -10.0))."""
    if value is None:
        return None
    try:
        out = []
        for item in value.split(","):
            a, b = item.split(":")
            out.append((float(a), float(b)))
        return tuple(out)
    except ValueError:
        raise click.BadParameter(f"expected {what} pairs like {example!r}, got {value!r}", param_hint=param) from None


def triple(value: str | None, what: str, param: str) -> tuple[float, float, float] | None:
    """``'2.5,0.5,-2.5'`` as (2.5, 0.5, -2.5)."""
    if value is None:
        return None
    try:
        a, b, c = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected {what}, got {value!r}", param_hint=param) from None
    return a, b, c

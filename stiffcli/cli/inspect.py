"""``stiffcli inspect LOG``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click

from stiffcli.cli.options import PathOrUrl, command_line, config_option, reading_options, setup_logging, verbosity

__all__ = ["inspect"]


@click.command(
    short_help="Show what a log holds and which of its signals stiffcli would read.",
    epilog="""Examples:

\b
  stiffcli inspect sample_logs/sponge_contact_ks500.mcap
  stiffcli inspect sample_logs/sponge_contact_ks500_ros2 --json""",
)
@click.argument("log_path", metavar="LOG", type=PathOrUrl())
@click.option("--json", "as_json", is_flag=True, help="Print JSON for scripts.")
@reading_options
@config_option("TOML config ([signals], [log]).")
@verbosity
def inspect(
    log_path: Path,
    as_json: bool,
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    config_path: Path | None,
    quiet: bool,
    verbose: int,
) -> None:
    """Show what LOG holds: topics, types, rates, numeric fields and the signal map stiffcli would use
    (for the first axis of --axis)."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.app.inspect import inspect_log
    from stiffcli.config import UserConfig
    from stiffcli.io import log_arguments
    from stiffcli.report.text import inspect_text

    (log_path,) = log_arguments([log_path], most=1)  # a URL glob must match one log
    info = inspect_log(log_path, user=UserConfig.load(config_path), cli=cli)
    if as_json:  # the document a script asked for, with -q too
        click.echo(json.dumps(dataclasses.asdict(info), indent=2))
    elif not quiet:
        click.echo(inspect_text(info))

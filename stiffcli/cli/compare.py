"""``stiffcli compare LOG_OR_DIR...``."""

from __future__ import annotations

import logging
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from stiffcli.cli.options import (
    EstimatorChoice,
    command_line,
    config_option,
    estimator_options,
    reading_options,
    setup_logging,
    verbosity,
)
from stiffcli.estimators.registry import DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION

if TYPE_CHECKING:
    from stiffcli.config import ClusterOptions

__all__ = ["compare"]


@click.command(
    short_help="Run estimators and a baseline on many logs and write their metrics and a report.",
    epilog="""Examples:

\b
  stiffcli compare sample_logs/matched_ks1000.csv sample_logs/under_ks2000_ksn1000.csv -o out/compare
  stiffcli compare sample_logs -e coba -e coba-window --baseline rls-joint -o out/all""",
)
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path), metavar="LOG_OR_DIR...")
@estimator_options("compare", f"{DEFAULT_ESTIMATOR} and {DEFAULT_WITHOUT_POSITION}")
@click.option(
    "--baseline",
    type=EstimatorChoice(),
    help="Estimator shown as the reference, usually a position-based baseline: rls or rls-joint (they need position).",
)
@config_option("TOML config for every log.")
@click.option(
    "-o",
    "--output",
    "outdir",
    type=click.Path(path_type=Path),
    default=Path("stiffcli-compare"),
    show_default=True,
    help="Output folder.",
)
@click.option("--jobs", type=int, default=1, show_default=True, help="Logs estimated in parallel on this machine.")
@click.option(
    "--scheduler",
    metavar="tcp://HOST:PORT",
    help="Run the logs on the Dask cluster of this scheduler (implies --skip-bad; default: [cluster] scheduler "
    "of -c, unless --jobs is given). See docs/clusters.md.",
)
@reading_options
@click.option("--skip-bad", is_flag=True, help="Leave out logs that cannot be read, and list them in the report.")
@click.option("--no-plots", is_flag=True, help="Metrics only, no pictures.")
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
@verbosity
def compare(
    logs: tuple[Path, ...],
    estimators: tuple[str, ...],
    baseline: str | None,
    anne_model: Path | None,
    config_path: Path | None,
    outdir: Path,
    jobs: int,
    scheduler: str | None,
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    skip_bad: bool,
    no_plots: bool,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Run every estimator and a baseline on every log (a folder stands for the logs in it) and write
    metrics.csv, summary.json, pictures, report.html and report.md."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample, anne_model)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.app.compare import compare_logs
    from stiffcli.config import UserConfig, cluster_options
    from stiffcli.io import find_logs
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.compare_files import COMPARE_FILES, write_comparison
    from stiffcli.report.text import comparison_lines

    found = find_logs(logs)
    check_output_dir(outdir, force=force, owned=COMPARE_FILES, inputs=found)
    user = UserConfig.load(config_path)
    cluster = _cluster(cluster_options(user, scheduler), scheduler)
    n_logs = len(found)
    show_bar = sys.stderr.isatty() and not quiet
    with click.progressbar(length=n_logs, label="comparing", file=sys.stderr, hidden=not show_bar) as bar:
        comparison = compare_logs(
            logs,
            estimators=estimators or (DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION),
            baseline=baseline,
            user=user,
            cli=cli,
            jobs=jobs,
            cluster=cluster,
            skip_bad=skip_bad,
            progress=lambda _label: bar.update(1),
        )
    written = write_comparison(comparison, outdir, force=force, plots=not no_plots)
    if not quiet:
        for line in comparison_lines(comparison, outdir, written):
            click.echo(line)


def _cluster(options: ClusterOptions, scheduler: str | None) -> ClusterOptions:
    """The [cluster] options of the run: --jobs on the command line wins over the config's scheduler.
    On a cluster only stiffcli's own messages reach the terminal."""
    if scheduler is None and _given(click.get_current_context(), "jobs"):
        options = replace(options, scheduler=None)
    if options.scheduler is not None:
        # Dask's client logs its reconnection attempts with tracebacks, some through the root logger:
        # what went wrong is said in our one line
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        for handler in logging.getLogger().handlers:
            handler.addFilter(_ours)
    return options


def _given(ctx: click.Context, name: str) -> bool:
    """Whether option ``name`` was given on the command line (not its default)."""
    return ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE


def _ours(record: logging.LogRecord) -> bool:
    return record.name == "stiffcli" or record.name.startswith("stiffcli.")

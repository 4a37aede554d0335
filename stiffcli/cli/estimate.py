"""``stiffcli estimate LOG...``."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from stiffcli.cli.options import (
    PathOrUrl,
    command_line,
    config_option,
    estimator_options,
    plot_options,
    reading_options,
    setup_logging,
    verbosity,
)
from stiffcli.errors import StiffcliError
from stiffcli.estimators.registry import DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION

if TYPE_CHECKING:
    from stiffcli.app.estimate import EstimateResult
    from stiffcli.config import CommandLine, UserConfig

__all__ = ["estimate"]

_BIG_LOG_BYTES = 20_000_000  # a progress bar for logs larger than this (on a terminal)

log = logging.getLogger("stiffcli")


def _targets(logs: tuple[Path, ...], outdir: Path | None) -> list[Path]:
    """The output folder of each log: ``-o`` for one log, ``-o/<name>`` for several, else
    ./stiffcli-out/<name>."""
    names = [p.stem if p.suffix else p.name for p in logs]
    if len(set(names)) != len(names):
        raise StiffcliError("two logs share a name; estimate them in separate runs with -o")
    if outdir is None:
        return [Path("stiffcli-out") / n for n in names]
    return [outdir] if len(logs) == 1 else [outdir / n for n in names]


def _store_writer(
    store: Path | None, estimators: tuple[str, ...], user: UserConfig, cli: CommandLine
) -> Callable[[EstimateResult, str], None]:
    """What appends a log's rows to the results store ``store`` (nothing without one)."""
    if store is None:
        return lambda result, label: None
    from stiffcli.app.compare import log_entries
    from stiffcli.report.store import ResultsStore, RunInfo, config_hash, content_hash, log_rows

    results, run = ResultsStore(store), RunInfo((), None)

    def keep(result: EstimateResult, label: str) -> None:
        names = tuple(tr.name for tr in result.axes[0].traces)
        entries = log_entries(result.path, label, [result])
        config = config_hash(result.path, estimators=estimators or None, baseline=None, user=user, cli=cli)
        content = content_hash(result.path)
        rows = log_rows(entries, content=content, config=config, run=replace(run, estimators=names))
        results.write(rows, content, config)

    return keep


@click.command(
    short_help="Estimate the contact stiffness over each log and write the estimates, a summary and a picture.",
    epilog="""Examples:

\b
  stiffcli estimate sample_logs/matched_ks1000.csv -o out/matched
  stiffcli estimate sample_logs/sponge_contact_ks500.mcap -e coba -e asba -o out/sponge
  stiffcli estimate sample_logs/matched_ks1000.csv sample_logs/under_ks2000_ksn1000.csv -o out/two""",
)
@click.argument("logs", nargs=-1, required=True, type=PathOrUrl())
@estimator_options("run", f"{DEFAULT_ESTIMATOR}, or {DEFAULT_WITHOUT_POSITION} on a log without position")
@config_option("TOML config with [model], [coba], [signals] and [log] tables.")
@click.option(
    "-o",
    "--output",
    "outdir",
    type=PathOrUrl(),
    help="Output folder (default ./stiffcli-out/<log name>/; with several logs, one folder per log inside).",
)
@reading_options
@click.option(
    "--online",
    is_flag=True,
    help="Also replay each estimator sample by sample, as a controller would run it: print the time per "
    "sample against the log's period, and check the estimates equal the batch path's.",
)
@click.option("--no-plots", is_flag=True, help="Do not draw stiffness.png.")
@plot_options
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
@click.option(
    "--store",
    type=click.Path(path_type=Path),
    help="Also append each log's rows to this results store (a folder of Parquet parts, docs/store.md).",
)
@verbosity
def estimate(
    logs: tuple[Path, ...],
    estimators: tuple[str, ...],
    anne_model: Path | None,
    config_path: Path | None,
    outdir: Path | None,
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    online: bool,
    no_plots: bool,
    plot_formats: tuple[str, ...] | None,
    dpi: int | None,
    force: bool,
    store: Path | None,
    quiet: bool,
    verbose: int,
) -> None:
    """Estimate the stiffness over each LOG (CSV, MCAP, ROS 1 bag or ROS 2 bag) and write
    estimates.csv, summary.json and stiffness.png."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample, anne_model)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.app.estimate import estimate_log
    from stiffcli.config import PlotOptions, UserConfig
    from stiffcli.io import log_arguments
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.estimate_files import OUTPUT_FILES, write_estimate_outputs
    from stiffcli.report.text import estimate_lines, source_lines, warning_lines

    logs = tuple(log_arguments(logs))  # a URL glob stands for its matches
    targets = _targets(logs, outdir)
    target_of = dict(zip(logs, targets, strict=True))
    for target in targets:
        check_output_dir(target, force=force, owned=OUTPUT_FILES, inputs=logs)
    user = UserConfig.load(config_path)
    pictures = PlotOptions.resolve(user, formats=plot_formats, dpi=dpi)
    keep = _store_writer(store, estimators, user, cli)
    big = sum(p.stat().st_size for p in logs if p.is_file()) > _BIG_LOG_BYTES
    show_bar = sys.stderr.isatty() and not quiet and (len(logs) > 1 or big)
    results = []
    with click.progressbar(length=2 * len(logs), label="estimating", file=sys.stderr, hidden=not show_bar) as bar:
        for path in logs:
            bar.label = f"estimating {path.name}"
            results.append(estimate_log(path, estimators=estimators or None, user=user, cli=cli, online=online))
            keep(results[-1], target_of[path].name)
            bar.update(1)
        for result, target in zip(results, targets, strict=True):
            bar.label = f"writing {target}"
            write_estimate_outputs(result, target, plots=not no_plots, pictures=pictures, force=force)
            bar.update(1)
    if quiet:
        return
    for result, target in zip(results, targets, strict=True):
        lines = estimate_lines(result, target)
        click.echo(next(lines))
        for line in source_lines(result):
            log.info(line)
        for line in lines:
            click.echo(line)
        for line in warning_lines(result):  # on stderr; -q returned above (summary.json keeps them)
            log.warning(f"Warning: {line}")

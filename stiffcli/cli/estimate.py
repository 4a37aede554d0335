"""``stiffcli estimate LOG...``."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from stiffcli.cli.options import (
    PathOrUrl,
    command_line,
    config_option,
    estimator_options,
    json_option,
    plot_options,
    reading_options,
    setup_logging,
    verbosity,
)
from stiffcli.cli.progress import say
from stiffcli.errors import StiffcliError
from stiffcli.estimators.registry import DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION

if TYPE_CHECKING:
    from stiffcli.app.estimate import EstimateResult
    from stiffcli.config import CommandLine, PlotOptions, UserConfig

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
    from stiffcli.report.store import ResultsStore, RunInfo, log_keys, log_rows

    results, run = ResultsStore(store), RunInfo((), None)
    results.check(option="--store")

    def keep(result: EstimateResult, label: str) -> None:
        names = tuple(tr.name for tr in result.axes[0].traces)
        entries = log_entries(result.path, label, [result])
        content, config = log_keys(result.path, estimators=estimators or None, baseline=None, user=user, cli=cli)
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
    type=PathOrUrl(),
    help="Also append each log's rows to this results store (a folder of Parquet parts, a path or a URL; "
    "docs/store.md).",
)
@json_option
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
    as_json: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Estimate the stiffness over each LOG (CSV, MCAP, ROS 1 bag or ROS 2 bag) and write
    estimates.csv, summary.json and stiffness.png."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample, anne_model)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.config import PlotOptions, UserConfig
    from stiffcli.io import log_arguments
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.estimate_files import OUTPUT_FILES
    from stiffcli.report.json_doc import dumps, estimate_document

    logs = tuple(log_arguments(logs))  # a URL glob stands for its matches
    targets = _targets(logs, outdir)
    for target in targets:
        check_output_dir(target, force=force, owned=OUTPUT_FILES, inputs=logs)
    user = UserConfig.load(config_path)
    run = _Run(
        estimators, user, cli, online, not no_plots, PlotOptions.resolve(user, formats=plot_formats, dpi=dpi),
        force, quiet, as_json, _store_writer(store, estimators, user, cli),
    )  # fmt: skip
    big = sum(p.stat().st_size for p in logs if p.is_file()) > _BIG_LOG_BYTES
    show_bar = sys.stderr.isatty() and not quiet and (len(logs) > 1 or big)
    entries: list[dict[str, Any]] = []
    with click.progressbar(length=2 * len(logs), label="estimating", file=sys.stderr, hidden=not show_bar) as bar:
        for i, (path, target) in enumerate(zip(logs, targets, strict=True)):
            try:
                entry = _estimate_one(path, target, bar, run, ending=i == len(logs) - 1)
            except StiffcliError as err:
                said = _after(err, path, targets[:i], logs[i + 1 :])
                if said is err:
                    raise
                raise said from err
            if as_json:
                entries.append(entry)
    if as_json:
        say(dumps(estimate_document(entries)))


@dataclass(frozen=True)
class _Run:
    """The settings of one ``estimate`` command, the same for each of its logs."""

    estimators: tuple[str, ...]
    user: UserConfig
    cli: CommandLine
    online: bool
    plots: bool
    pictures: PlotOptions
    force: bool
    quiet: bool
    as_json: bool
    keep: Callable[[EstimateResult, str], None]


def _estimate_one(path: Path, target: Path, bar: Any, run: _Run, *, ending: bool) -> dict[str, Any]:
    """Estimate one log, write its folder (and its rows into the results store, with --store) and
    print its lines (on stderr with --json); its entry of the --json document. Nothing of the log
    is kept after it: memory does not grow with the logs. ``ending``: the command's last log (a
    stop signal as its folder moves into place no longer stops the command)."""
    from stiffcli.app.estimate import estimate_log
    from stiffcli.report.estimate_files import OUTPUT_FILES, estimate_outputs
    from stiffcli.report.json_doc import estimate_entry
    from stiffcli.report.text import estimate_lines, source_lines, warning_lines

    bar.label = f"estimating {path.name}"
    # estimates.csv is written while the estimates are judged; not while --online times step()
    with estimate_outputs(target, plots=run.plots, pictures=run.pictures, force=run.force, ending=ending) as outputs:
        result = estimate_log(
            path,
            estimators=run.estimators or None,
            user=run.user,
            cli=run.cli,
            online=run.online,
            on_estimates=None if run.online else outputs.start_table,
        )
        bar.update(1)
        bar.label = f"writing {target}"
        outputs.finish(result)
    run.keep(result, target.name)
    bar.update(1)
    warnings = list(warning_lines(result))
    if not run.quiet:
        if not bar.hidden:
            click.echo("\r\033[K", nl=False, err=True)  # clear the bar's line for the results
        lines = estimate_lines(result, target)
        say(next(lines), err=run.as_json)
        for line in source_lines(result):
            log.info(line)
        for line in lines:
            say(line, err=run.as_json)
        for line in warnings:  # on stderr; not with -q (summary.json keeps them)
            log.warning(f"Warning: {line}")
        bar.render_progress()
    if not run.as_json:
        return {}
    files = [name for name in OUTPUT_FILES if (target / name).is_file()]
    return estimate_entry(result, target, files, warnings)


def _after(err: StiffcliError, path: Path, written: list[Path], rest: tuple[Path, ...]) -> StiffcliError:
    """The error of a log in the middle of several: it names the log, the folders of the logs
    before it (which stay written) and the logs after it (not estimated)."""
    if not written and not rest:
        return err
    text = str(err) if str(path) in str(err) else f"{path}: {err}"
    if written:
        n = len(written)
        text += f"; kept the outputs of the {n} log{'s' if n > 1 else ''} before it: " + ", ".join(
            f"{t}/" for t in written
        )
    if rest:
        text += "; not estimated: " + ", ".join(str(p) for p in rest)
    return type(err)(text)

"""``stiffcli compare LOG_OR_DIR...``."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from stiffcli.cli.options import (
    EstimatorChoice,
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
from stiffcli.cli.progress import Progress, say
from stiffcli.estimators.registry import DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION

if TYPE_CHECKING:
    from stiffcli.app.compare import Comparison, LogResult, Prepare
    from stiffcli.config import ClusterOptions, CommandLine, PlotOptions, UserConfig
    from stiffcli.report.compare_files import ComparisonWriter
    from stiffcli.report.store import ResultsStore, RunInfo

__all__ = ["compare"]


@click.command(
    short_help="Run estimators and a baseline on many logs and write their metrics and a report.",
    epilog="""Examples:

\b
  stiffcli compare sample_logs/matched_ks1000.csv sample_logs/under_ks2000_ksn1000.csv -o out/compare
  stiffcli compare sample_logs -e coba -e coba-window --baseline rls-joint -o out/all""",
)
@click.argument("logs", nargs=-1, required=True, type=PathOrUrl(), metavar="LOG_OR_DIR...")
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
    type=PathOrUrl(),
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
@plot_options
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
@click.option(
    "--store",
    type=PathOrUrl(),
    help="Results store (a folder of Parquet parts, one per log; a path or a URL) to append to; "
    "default: results/ in the output folder.",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Go on with an earlier run into the same output folder and store: skip the logs already in the store "
    "with this configuration, estimate the others and rebuild the report.",
)
@json_option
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
    plot_formats: tuple[str, ...] | None,
    dpi: int | None,
    force: bool,
    store: Path | None,
    resume: bool,
    as_json: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Run every estimator and a baseline on every log (a folder stands for the logs in it) and write
    metrics.csv, summary.json, pictures, report.html and report.md, and each log's rows to a
    results store (docs/store.md)."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample, anne_model)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.app.compare import compare_logs
    from stiffcli.app.estimate import estimator_names
    from stiffcli.config import PlotOptions, UserConfig, cluster_options
    from stiffcli.io import find_logs
    from stiffcli.report.compare_files import ComparisonWriter
    from stiffcli.report.store import RESULTS_DIR, ResultsStore, RunInfo

    found = find_logs(logs)
    names, user = estimators or (DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION), UserConfig.load(config_path)
    pictures = PlotOptions.resolve(user, formats=plot_formats, dpi=dpi)
    cluster = _cluster(cluster_options(user, scheduler), scheduler)
    results = ResultsStore(store or outdir / RESULTS_DIR)
    _check_outputs(outdir, results, found, force=force, resume=resume, default_store=store is None)
    run = RunInfo(estimator_names([*names, *([baseline] if baseline else [])]), baseline)
    writer = ComparisonWriter(
        outdir, results, run, _keys(run, user, cli), force=force or resume, plots=not no_plots, pictures=pictures
    )
    entries: list[dict[str, Any]] = []
    prepare = _prepare(run, user, cli, None if no_plots else pictures, resume=resume)
    with writer.keeping(), Progress("comparing", "compared", "logs", quiet=quiet, total=len(found)) as progress:
        on_log = _each_log(progress, writer, run.estimators, entries, quiet=quiet, as_json=as_json)
        comparison = compare_logs(
            logs, estimators=names, baseline=baseline, user=user, cli=cli, jobs=jobs, cluster=cluster,
            skip_bad=skip_bad, progress=progress.done, on_log=on_log, keep_traces=False,
            done=writer.done if resume else None,
            prepare=prepare, send_traces=prepare is None,
        )  # fmt: skip
    _finish(writer, comparison, entries, quiet=quiet, as_json=as_json)


def _prepare(
    run: RunInfo, user: UserConfig, cli: CommandLine, pictures: PlotOptions | None, *, resume: bool
) -> Prepare | None:
    """What is made of each log where it is compared: its part of the store, its pictures (in
    ``pictures``) included, so that its traces stay there. None with --resume: this process has
    hashed every log already (to skip those done), and makes the parts itself."""
    from stiffcli.report.store import log_part

    return None if resume else functools.partial(log_part, run=run, user=user, cli=cli, pictures=pictures)


def _finish(
    writer: ComparisonWriter, comparison: Comparison, entries: list[dict[str, Any]], *, quiet: bool, as_json: bool
) -> None:
    """Write the report and print the last lines (and the --json document)."""
    from stiffcli.report.json_doc import comparison_document, dumps
    from stiffcli.report.text import comparison_end_lines

    outdir = writer.outdir
    if not quiet:  # the pictures and the report take a while after the last log
        say(f"writing the report into {outdir}/", err=True)
    written = writer.finish(comparison)
    if not quiet:
        for line in comparison_end_lines(comparison, outdir, written):
            say(line, err=as_json)
    if as_json:
        say(dumps(comparison_document(comparison, entries, outdir, written)))


def _check_outputs(
    outdir: Path, results: ResultsStore, found: list[Path], *, force: bool, resume: bool, default_store: bool
) -> None:
    """Refuse an output folder that the run may not write into before any log is read: with
    ``--resume``, one without a results store to go on with."""
    from stiffcli.errors import OutputError
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.compare_files import COMPARE_FILES

    results.check(option="-o" if default_store else "--store")
    if resume and not results.exists():
        raise OutputError(f"no results store at {results.path} to resume from; run without --resume")
    if not resume and not force and default_store and results.exists():
        raise OutputError(
            f"output folder {outdir} holds the results store of an earlier run; pass --resume to go on with it, "
            "--force to start again, or choose another folder with -o"
        )
    check_output_dir(outdir, force=force or resume, owned=COMPARE_FILES, inputs=found)


def _keys(run: RunInfo, user: UserConfig, cli: CommandLine) -> Callable[[Path], tuple[str, str]]:
    """A log's (content hash, config hash) in the store (the writer asks once per log)."""
    from stiffcli.report.store import log_keys

    return functools.partial(log_keys, estimators=run.estimators, baseline=run.baseline, user=user, cli=cli)


def _each_log(
    progress: Progress,
    writer: ComparisonWriter,
    estimators: tuple[str, ...],
    entries: list[dict[str, Any]],
    *,
    quiet: bool,
    as_json: bool,
) -> Callable[[LogResult], None]:
    """What ``compare`` does as each log is done: write its pictures and its part of the results
    store, print its lines (on stderr with --json), and keep its entry of the --json document."""
    from stiffcli.report.json_doc import comparison_entry
    from stiffcli.report.text import log_comparison_lines

    def on_log(done: LogResult) -> None:
        writer.take(done.entries, done.prepared)
        if as_json:
            entries.extend(comparison_entry(lc) for lc in done.entries)
        if not quiet:
            for line in [line for lc in done.entries for line in log_comparison_lines(lc, estimators)]:
                progress.echo(line, err=as_json)

    return on_log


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

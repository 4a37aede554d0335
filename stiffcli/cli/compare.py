"""``stiffcli compare LOG_OR_DIR...``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from stiffcli.cli.options import (
    EstimatorChoice,
    command_line,
    config_option,
    estimator_options,
    json_option,
    reading_options,
    setup_logging,
    verbosity,
)
from stiffcli.cli.progress import Progress, say
from stiffcli.estimators.registry import DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION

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
@click.option("--jobs", type=int, default=1, show_default=True, help="Logs estimated in parallel.")
@reading_options
@click.option("--skip-bad", is_flag=True, help="Leave out logs that cannot be read, and list them in the report.")
@click.option("--no-plots", is_flag=True, help="Metrics only, no pictures.")
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty output folder.")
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
    signals: tuple[str, ...],
    axis: str | None,
    time_source: str | None,
    resample: bool | None,
    skip_bad: bool,
    no_plots: bool,
    force: bool,
    as_json: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Run every estimator and a baseline on every log (a folder stands for the logs in it) and write
    metrics.csv, summary.json, pictures, report.html and report.md."""
    setup_logging(quiet, verbose)
    cli = command_line(signals, axis, time_source, resample, anne_model)
    # the application loads numpy, pandas and the log readers: imported here, so --help stays instant
    from stiffcli.app.compare import compare_logs
    from stiffcli.config import UserConfig
    from stiffcli.io import find_logs
    from stiffcli.io.atomic import check_output_dir
    from stiffcli.report.compare_files import COMPARE_FILES, write_comparison
    from stiffcli.report.json_doc import comparison_document, dumps
    from stiffcli.report.text import comparison_end_lines

    found = find_logs(logs)
    check_output_dir(outdir, force=force, owned=COMPARE_FILES, inputs=found)
    chosen = estimators or (DEFAULT_ESTIMATOR, DEFAULT_WITHOUT_POSITION)
    entries: list[dict[str, Any]] = []
    with Progress("comparing", "compared", "logs", quiet=quiet, total=len(found)) as progress:
        comparison = compare_logs(
            logs,
            estimators=chosen,
            baseline=baseline,
            user=UserConfig.load(config_path),
            cli=cli,
            jobs=jobs,
            skip_bad=skip_bad,
            progress=progress.done,
            on_log=_each_log(progress, [*chosen, *([baseline] if baseline else [])], entries, quiet, as_json),
        )
    if not quiet:  # the pictures and the report take a while after the last log
        say(f"writing the report into {outdir}/", err=True)
    written = write_comparison(comparison, outdir, force=force, plots=not no_plots)
    if not quiet:
        for line in comparison_end_lines(comparison, outdir, written):
            say(line, err=as_json)
    if as_json:
        say(dumps(comparison_document(comparison, entries, outdir, written)))


def _each_log(
    progress: Progress, estimators: list[str], entries: list[dict[str, Any]], quiet: bool, as_json: bool
) -> Callable[[list[Any]], None]:
    """What ``compare`` does as each log is done: print its lines (on stderr with --json), and keep
    its entry of the --json document."""
    from stiffcli.app.estimate import estimator_names
    from stiffcli.report.json_doc import comparison_entry
    from stiffcli.report.text import log_comparison_lines

    names = estimator_names(estimators)  # the order compare_logs gives them, baseline last

    def on_log(done: list[Any]) -> None:
        if as_json:
            entries.extend(comparison_entry(lc) for lc in done)
        if not quiet:
            for line in [line for lc in done for line in log_comparison_lines(lc, names)]:
                progress.echo(line, err=as_json)

    return on_log

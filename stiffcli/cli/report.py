"""``stiffcli report OUT_DIR...``."""

from __future__ import annotations

from pathlib import Path

import click

from stiffcli.cli.options import config_option, plot_options, setup_logging, verbosity
from stiffcli.cli.progress import say

__all__ = ["report"]

_RESULTS = "results"  # compare's store folder in its output folder (stiffcli.report.store.RESULTS_DIR)


def _labels(_ctx: click.Context, _param: click.Parameter, values: tuple[str, ...]) -> tuple[tuple[str, Path], ...]:
    out = []
    for item in values:
        name, sep, folder = item.partition("=")
        name = name.strip()
        if not sep or not name or not folder.strip() or any(c in name for c in "/[]"):
            raise click.BadParameter(
                f"expected NAME=OUT_DIR (a name without /, [ or ]), got {item!r}", param_hint="--label"
            )
        out.append((name, Path(folder.strip())))
    return tuple(out)


def _named(folders: tuple[Path, ...], labels: tuple[tuple[str, Path], ...]) -> list[tuple[str, Path]]:
    """Every input with its run label: the folders in order (named by --label, else by their own
    name, a results/ store by its output folder's), then the labelled folders not among them."""
    given = {path.resolve(): name for name, path in labels}
    out = []
    for path in folders:
        resolved = path.resolve()
        default = resolved.parent.name if resolved.name == _RESULTS else resolved.name
        out.append((given.pop(resolved, default), path))
    out += [(name, path) for name, path in labels if path.resolve() in given]
    if not out:
        raise click.UsageError("give at least one OUT_DIR (an output folder of compare or a results store)")
    return out


@click.command(
    short_help="Build compare's report again from saved results, merging several runs, without estimating.",
    epilog="""Examples:

\b
  stiffcli report out/ab out/cd -o out/abcd
  stiffcli report out/ab --label wide=out/wide -o out/windows
  stiffcli report out/ab/results out/fleet-store -o out/fleet""",
)
@click.argument("folders", nargs=-1, type=click.Path(path_type=Path), metavar="OUT_DIR...")
@click.option(
    "-o",
    "--output",
    "outdir",
    type=click.Path(path_type=Path),
    default=Path("stiffcli-report"),
    show_default=True,
    help="Report folder.",
)
@click.option(
    "--label",
    "labels",
    multiple=True,
    metavar="NAME=OUT_DIR",
    callback=_labels,
    help="Name the run of OUT_DIR (default: the folder's name); when two runs estimated one log with other "
    "settings, each run's estimators are shown as 'coba [NAME]' (repeatable; OUT_DIR need not be given again).",
)
@config_option("TOML config whose [plots] table says how the pictures are written.")
@click.option("--no-plots", is_flag=True, help="Tables and the report only, no pictures.")
@plot_options
@click.option("--force", is_flag=True, help="Overwrite files in a non-empty report folder.")
@verbosity
def report(
    folders: tuple[Path, ...],
    outdir: Path,
    labels: tuple[tuple[str, Path], ...],
    config_path: Path | None,
    no_plots: bool,
    plot_formats: tuple[str, ...] | None,
    dpi: int | None,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Write compare's report (metrics.csv, aggregate.csv, summary.json, pictures, report.html and
    report.md) of the results saved in each OUT_DIR: an output folder of compare (the logs its
    summary.json lists, from its results/ store), or a results store itself (compare --store,
    estimate --store). Several runs are merged into one report (docs/store.md)."""
    setup_logging(quiet, verbose)
    inputs = _named(folders, labels)
    # the report loads numpy, pandas, pyarrow and matplotlib: imported here, so --help stays instant
    from stiffcli.config import PlotOptions, UserConfig
    from stiffcli.report.merge import write_merged_report
    from stiffcli.report.text import comparison_end_lines

    pictures = PlotOptions.resolve(UserConfig.load(config_path), formats=plot_formats, dpi=dpi)
    comparison, written = write_merged_report(inputs, outdir, force=force, plots=not no_plots, pictures=pictures)
    if not quiet:
        for line in comparison_end_lines(comparison, outdir, written):
            say(line)

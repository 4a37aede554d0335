"""``stiffcli train-anne RUN_OR_DIR... -o MODEL``."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import click

from stiffcli.anne.train import LABELS, TrainOptions
from stiffcli.cli.options import PathOrUrl, config_option, setup_logging, verbosity
from stiffcli.cli.progress import Progress
from stiffcli.estimators.anne import REPRESENTATIONS

__all__ = ["train_anne"]

_DEFAULTS = TrainOptions()  # the options' defaults are the library's


@click.command(
    "train-anne",
    short_help="Train ANNE's network bank from labelled runs into a model file for -e anne.",
    epilog="""Examples:

\b
  stiffcli simulate out/suite --suite anne-train
  stiffcli train-anne out/suite/train -o out/anne.pt
  stiffcli estimate sample_logs/matched_ks1000.csv -e anne --model out/anne.pt -o out/anne""",
)
@click.argument("runs", nargs=-1, required=True, type=PathOrUrl(), metavar="RUN_OR_DIR...")
@click.option("-o", "--output", "out", type=PathOrUrl(), required=True, help="Model file to write.")
@click.option(
    "--labels",
    type=click.Choice(LABELS),
    default="truth",
    show_default=True,
    help="Train on the runs' stiffness signal, or on COBA's estimate where the truth is unknown.",
)
@click.option("--hidden", type=int, default=_DEFAULTS.hidden, show_default=True, help="Hidden neurons per network.")
@click.option(
    "--samples-per-run",
    type=int,
    default=_DEFAULTS.samples_per_run,
    show_default=True,
    help="Random instants taken per run.",
)
@click.option(
    "--representation",
    type=click.Choice(REPRESENTATIONS),
    default=_DEFAULTS.representation,
    show_default=True,
    help="Network input: changes of the force's block means, force differences, or the raw window of eq. 5.4.",
)
@click.option(
    "--lags", type=int, default=_DEFAULTS.lags_y, show_default=True, help="Force and command terms in the window."
)
@click.option(
    "--stride",
    type=int,
    default=_DEFAULTS.stride,
    show_default=True,
    help="Samples per block (means, diff): the window spans (lags + 1) x stride samples.",
)
@click.option(
    "--members",
    type=int,
    default=_DEFAULTS.members,
    show_default=True,
    help="Networks per K_T, from different initial weights; their mean is the estimate, their spread its doubt.",
)
@click.option(
    "--max-epochs", type=int, default=_DEFAULTS.max_epochs, show_default=True, help="L-BFGS epochs at most per network."
)
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed (training is deterministic).")
@config_option("TOML config for the runs.")
@click.option("--force", is_flag=True, help="Overwrite the model file.")
@verbosity
def train_anne(
    runs: tuple[Path, ...],
    out: Path,
    labels: str,
    hidden: int,
    samples_per_run: int,
    representation: str,
    lags: int,
    stride: int,
    members: int,
    max_epochs: int,
    seed: int,
    config_path: Path | None,
    force: bool,
    quiet: bool,
    verbose: int,
) -> None:
    """Train ANNE's network bank from labelled runs (one network per nominal stiffness) into the -o file."""
    setup_logging(quiet, verbose)
    # training loads numpy, the log readers and torch: imported here, so --help stays instant
    from stiffcli.app.train import train_anne as train
    from stiffcli.config import UserConfig
    from stiffcli.report.text import training_lines

    options = TrainOptions(
        labels=labels,
        hidden=hidden,
        samples_per_run=samples_per_run,
        seed=seed,
        lags_y=lags,
        lags_u=lags,
        representation=representation,
        stride=stride,
        members=members,
        max_epochs=max_epochs,
    )
    user = UserConfig.load(config_path)
    on_terminal = not quiet and sys.stderr.isatty()
    with Progress("reading the runs", "read", "runs", quiet=quiet) as reading:
        model, report = train(
            runs,
            out,
            options,
            user=user,
            force=force,
            progress=_epochs(reading, members, quiet=quiet, on_terminal=on_terminal),
            on_run=lambda _done, total, path: reading.done(str(path), total),
        )
    if on_terminal:
        click.echo("", err=True)
    if not quiet:
        for line in training_lines(model, report, out):
            click.echo(line)


def _epochs(
    reading: Progress, members: int, *, quiet: bool, on_terminal: bool
) -> Callable[[float, int, int, float], None]:
    """The progress of training: on a terminal one line rewritten each epoch, otherwise one line per
    epoch (none with -q); the bar of reading the runs ends at the first epoch."""

    def progress(k_t: float, member: int, epoch: int, val_rmse: float) -> None:
        reading.close()  # every run is read
        network = f"network {member + 1}/{members}"
        if on_terminal:
            text = f"  K_T = {k_t:6g} N/m  {network}  epoch {epoch:4d}  validation RMSE {val_rmse:8.1f} N/m"
            click.echo(f"\r{text}", nl=False, err=True)
        elif not quiet:
            click.echo(f"K_T = {k_t:g} N/m, {network}, epoch {epoch}: validation RMSE {val_rmse:.1f} N/m", err=True)

    return progress

"""The command line: one module per command, each parsing its options, calling one library function
of ``stiffcli.app`` and a renderer of ``stiffcli.report``. Every error stiffcli raises on purpose
becomes one ``Error: ...`` line and exit status 1, here and only here; anything else is a bug and
keeps its traceback. SIGINT, SIGTERM and SIGHUP stop a command the same way: its clean-ups run (no
staging folder, no worker process is left), it says so in one line and exits with 128 + the
signal's number, as shells expect."""

from __future__ import annotations

import sys
from typing import Any

import click

from stiffcli import __version__
from stiffcli.cli.compare import compare
from stiffcli.cli.estimate import estimate
from stiffcli.cli.inspect import inspect
from stiffcli.cli.simulate import simulate
from stiffcli.cli.train import train_anne
from stiffcli.errors import StiffcliError
from stiffcli.io.atomic import Interrupted, stop_on_signals

__all__ = ["main"]


class _Stiffcli(click.Group):
    def main(self, *args: Any, **kwargs: Any) -> Any:
        with stop_on_signals():
            try:
                return super().main(*args, **kwargs)
            except Interrupted as stop:
                click.echo(f"Error: stopped by {stop.name}; nothing half-written was left", err=True)
                sys.exit(128 + stop.signum)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except StiffcliError as err:
            click.echo(f"Error: {err}", err=True)
            ctx.exit(1)


@click.group(cls=_Stiffcli, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="stiffcli")
def main() -> None:
    """Estimate contact stiffness from force-control logs, without object-position data.

    \b
    stiffcli simulate run.csv --scenario step --ks 2000 --ksn 1000
    stiffcli estimate run.csv -e coba
    """


for _command in (estimate, simulate, compare, train_anne, inspect):
    main.add_command(_command)

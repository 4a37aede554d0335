"""The command line: one module per command, each parsing its options, calling one library function
of ``stiffcli.app`` and a renderer of ``stiffcli.report``. Every error stiffcli raises on purpose
becomes one ``Error: ...`` line and exit status 1, here and only here; anything else is a bug and
keeps its traceback. SIGINT, SIGTERM and SIGHUP stop a command the same way: its clean-ups run (no
staging folder, no worker process is left), it says so in one line and exits with 128 + the
signal's number, as shells expect."""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

import click

from stiffcli import __version__
from stiffcli.cli.compare import compare
from stiffcli.cli.estimate import estimate
from stiffcli.cli.inspect import inspect
from stiffcli.cli.report import report
from stiffcli.cli.simulate import simulate
from stiffcli.cli.train import train_anne
from stiffcli.errors import StiffcliError
from stiffcli.io.atomic import STOP_SIGNALS, Interrupted, stop_on_signals

__all__ = ["main", "run"]


# set once a command has finished (its outputs committed, or its error said): a stop signal from then
# on, while the interpreter shuts down, is too late to stop anything (see ``run``)
_FINISHED = threading.Event()


class _Stiffcli(click.Group):
    def main(self, *args: Any, **kwargs: Any) -> Any:
        with stop_on_signals():
            try:
                return super().main(*args, **kwargs)
            except Interrupted as stop:
                click.echo(f"Error: stopped by {stop.name}; nothing half-written was left", err=True)
                sys.exit(128 + stop.signum)
            finally:
                _FINISHED.set()  # before stop_on_signals gives the signals back to the handler below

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


for _command in (estimate, simulate, compare, report, train_anne, inspect):
    main.add_command(_command)


def after_the_command(signum: int, frame: object) -> None:
    """The stop-signal handler of the ``stiffcli`` process outside ``main``'s own: after the command
    has finished, ignore the signal, so that its exit status and outputs stand (Python's default
    would end the process with a KeyboardInterrupt or a kill as it shuts down); before the command
    started, stop with the one line of a stop."""
    if _FINISHED.is_set():
        return
    click.echo(f"Error: stopped by {Interrupted(signum).name}; nothing half-written was left", err=True)
    sys.exit(128 + signum)


def run() -> None:
    """The console script: ``main`` with ``after_the_command`` handling stop signals around it,
    and the signals ignored once it has returned: Python's finalisation, which can take a tenth of
    a second, hands every handler it did not see ignored back to the default action."""
    _FINISHED.clear()
    for s in STOP_SIGNALS:
        if signal.getsignal(s) is not signal.SIG_IGN:  # nohup's ignored signals stay ignored
            signal.signal(s, after_the_command)
    try:
        main()
    finally:
        for s in STOP_SIGNALS:
            signal.signal(s, signal.SIG_IGN)

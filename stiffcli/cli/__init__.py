"""The command line: one module per command, each parsing its options, calling one library function
of ``stiffcli.app`` and a renderer of ``stiffcli.report``. Every error stiffcli raises on purpose
becomes one ``Error: ...`` line and exit status 1, here and only here; anything else is a bug and
keeps its traceback. SIGINT, SIGTERM and SIGHUP stop a command the same way: its clean-ups run (no
staging folder, no worker process is left), it says so in one line and exits with 128 + the
signal's number, as shells expect."""

from __future__ import annotations

import importlib
import signal
import sys
import threading
from collections.abc import Iterator, Mapping, MutableMapping
from typing import Any

import click

from stiffcli import __version__
from stiffcli.errors import StiffcliError
from stiffcli.io.atomic import STOP_SIGNALS, Interrupted, stop_on_signals

__all__ = ["COMMANDS", "LazyCommands", "main", "run"]


# set once a command has finished (its outputs committed, or its error said): a stop signal from then
# on, while the interpreter shuts down, is too late to stop anything (see ``run``)
_FINISHED = threading.Event()


# name -> "module:attribute" of each command; a command's module is imported when it runs (or its
# help is shown), so that a run of one command pays for no other's imports
COMMANDS = {
    "compare": "stiffcli.cli.compare:compare",
    "estimate": "stiffcli.cli.estimate:estimate",
    "inspect": "stiffcli.cli.inspect:inspect",
    "report": "stiffcli.cli.report:report",
    "simulate": "stiffcli.cli.simulate:simulate",
    "train-anne": "stiffcli.cli.train:train_anne",
}


class LazyCommands(MutableMapping[str, click.Command]):
    """The commands of a group, each imported from its ``"module:attribute"`` the first time it is
    looked up (click's lazily loaded subcommands, as the group's ``commands`` mapping: listing the
    names, as for an unknown command's "Did you mean", imports nothing)."""

    def __init__(self, where: Mapping[str, str]) -> None:
        self._where = dict(where)
        self._loaded: dict[str, click.Command] = {}

    def __getitem__(self, name: str) -> click.Command:
        if name not in self._loaded:
            module, _, attribute = self._where[name].partition(":")
            self._loaded[name] = getattr(importlib.import_module(module), attribute)
        return self._loaded[name]

    def __setitem__(self, name: str, command: click.Command) -> None:
        self._where.pop(name, None)
        self._loaded[name] = command

    def __delitem__(self, name: str) -> None:
        if self._where.pop(name, None) is None:
            del self._loaded[name]
        else:
            self._loaded.pop(name, None)

    def __iter__(self) -> Iterator[str]:
        return iter({**self._where, **self._loaded})

    def __len__(self) -> int:
        return len(self._where.keys() | self._loaded.keys())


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


@click.group(cls=_Stiffcli, commands=LazyCommands(COMMANDS), context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="stiffcli")
def main() -> None:
    """Estimate contact stiffness from force-control logs, without object-position data.

    \b
    stiffcli simulate run.csv --scenario step --ks 2000 --ksn 1000
    stiffcli estimate run.csv -e coba
    """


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

"""Running the real command line in the tests: ``invoke`` it, and check that it succeeded (``ok``)
or failed with one error line (``one_line_error``)."""

from __future__ import annotations

from typing import Any

from click.testing import CliRunner, Result

from stiffcli.cli import main

__all__ = ["invoke", "ok", "one_line_error"]


def invoke(*args: Any) -> Result:
    """``stiffcli ARGS...`` in this process (each argument passed as ``str``); stdout and stderr apart."""
    return CliRunner().invoke(main, [str(a) for a in args])


def ok(result: Result) -> Result:
    """Assert exit status 0 (showing the output and any exception otherwise); return ``result``."""
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def one_line_error(result: Result, *parts: str) -> str:
    """Exit 1 with exactly one 'Error: ...' line on stderr and no traceback; return that line.

    Each of ``parts`` must be in the line.
    """
    assert result.exit_code == 1, (result.output, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception  # not an uncaught exception
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("Error: "), lines[0]
    assert "Traceback" not in result.output
    for part in parts:
        assert part in lines[0], (part, lines[0])
    return lines[0]

"""Running the real command line in the tests: ``invoke`` it, and check that it succeeded (``ok``)
or failed with one error line (``one_line_error``; ``error_after_progress`` where lines of progress
come before it)."""

from __future__ import annotations

from typing import Any

from click.testing import CliRunner, Result

from stiffcli.cli import main

__all__ = ["error_after_progress", "invoke", "ok", "one_line_error"]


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


def error_after_progress(result: Result, *parts: str) -> str:
    """Exit 1 with one 'Error: ...' line, the last on stderr, after the lines of progress of what
    was finished before (none of them an error or a traceback); return that line."""
    assert result.exit_code == 1, (result.output, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception
    lines = result.stderr.splitlines()
    assert lines and [line for line in lines if line.startswith("Error: ")] == lines[-1:], result.stderr
    assert "Traceback" not in result.output
    for part in parts:
        assert part in lines[-1], (part, lines[-1])
    return lines[-1]

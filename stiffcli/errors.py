"""The one error family of stiffcli.

Every error the library raises on purpose derives from :class:`StiffcliError`; the command line
turns these into a one-line ``Error: ...`` and exit status 1. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "check_range",
    "did_you_mean",
    "StiffcliError",
    "ConfigError",
    "ModelError",
    "LogNotFoundError",
    "LogFormatError",
    "MissingSignalError",
    "UnavailableSignalError",
    "BadSamplesError",
    "TimeStampError",
    "OutputError",
    "ModelFileError",
    "ClusterError",
]


class StiffcliError(Exception):
    """Root of all errors raised by stiffcli on purpose."""


class ConfigError(StiffcliError, ValueError):
    """A configuration file or a parameter is invalid."""


class ModelError(StiffcliError, ValueError):
    """A model parameter leads to an unusable design (for example an unstable observer)."""


class LogNotFoundError(StiffcliError, FileNotFoundError):
    """A log file does not exist."""


class LogFormatError(StiffcliError, ValueError):
    """A log cannot be read: unknown format, corrupt or empty content."""


class MissingSignalError(LogFormatError):
    """A signal, column or topic that was asked for is not in the log."""


class UnavailableSignalError(MissingSignalError):
    """The log is readable, but a signal that an estimator needs is not in it."""


class BadSamplesError(LogFormatError):
    """A signal holds NaN, infinite or impossibly large samples."""


class TimeStampError(LogFormatError):
    """Time stamps go backwards, repeat, have gaps or disagree with the model's sampling time."""


class OutputError(StiffcliError, OSError):
    """Outputs cannot be written where asked (for example a non-empty folder without --force)."""


class ModelFileError(StiffcliError, ValueError):
    """An ANNE model file is missing, corrupt or not a stiffcli model."""


class ClusterError(StiffcliError):
    """A Dask cluster cannot be used (no scheduler at the address, Dask not installed), or it lost
    the work of a log."""


def did_you_mean(word: str, choices: Sequence[str]) -> str:
    """`` (did you mean 'force'?)`` naming the closest of ``choices``, or an empty string: the tail of
    an error message about an unknown name."""
    import difflib  # for the message of an error only

    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_range(
    where: str,
    value: float,
    low: float,
    high: float,
    unit: str = "",
    *,
    error: type[StiffcliError] = ConfigError,
    open_low: bool = False,
) -> None:
    """Raise ``error`` naming ``where`` (e.g. ``[coba] g_min``) unless ``value`` is in [low, high]
    ((low, high] with ``open_low``): the physical bound of a parameter (docs/troubleshooting.md)."""
    inside = (low < value if open_low else low <= value) and value <= high  # False for NaN
    if not inside:
        span = f"{'(' if open_low else '['}{low:g}, {high:g}]" + (f" {unit}" if unit else "")
        raise error(f"{where} must be within {span}, got {value!r}")

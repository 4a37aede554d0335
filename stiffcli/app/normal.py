"""``--axis normal``: a log read on x, y and z, its contact normal estimated from the force, and
every per-axis signal projected onto it, so that the estimators see one task axis along the normal."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from stiffcli.analysis.normal import ContactNormal, contact_normal
from stiffcli.errors import BadSamplesError, MissingSignalError
from stiffcli.io import AXES, CANONICAL_SIGNALS, Log, LogOptions, read_log_axes
from stiffcli.io.options import SHARED_SIGNALS

__all__ = ["read_along_normal", "read_three_axes"]

PER_AXIS = tuple(s for s in CANONICAL_SIGNALS[1:] if s not in SHARED_SIGNALS)  # projected; the others shared


def read_along_normal(
    path: Path, signal_map: Mapping[str, str] | None, options: LogOptions
) -> tuple[Log, ContactNormal]:
    """The log at ``path`` along its contact normal: read on x, y and z, the normal taken from the
    force vectors (``stiffcli.analysis.normal``), and force, position, command, reference and
    active state projected onto it (n . v); the shared signals (nominal and true stiffness) as read.

    Raises:
        MissingSignalError: the log lacks a force axis (the normal needs all three).
        BadSamplesError: the force has no contact to take the normal from.
        StiffcliError: see ``read_log_axes``.
    """
    logs = read_three_axes(path, signal_map, options)
    start = max(logs[a].first_valid.get("force", 0) for a in AXES)
    force = np.column_stack([logs[a].signals["force"][start:] for a in AXES])
    try:
        normal = contact_normal(force)
    except BadSamplesError as err:
        raise BadSamplesError(f"{path}: --axis normal: {err}") from None
    return _projected(logs, normal), normal


def read_three_axes(path: Path, signal_map: Mapping[str, str] | None, options: LogOptions) -> dict[str, Log]:
    """The log at ``path`` read on x, y and z, as ``--axis normal`` reads it.

    Raises:
        MissingSignalError: the log lacks a force axis, said as what the normal needs.
        StiffcliError: see ``read_log_axes``.
    """
    try:
        return read_log_axes(path, signal_map, replace(options, axis=AXES))
    except MissingSignalError as err:
        raise MissingSignalError(
            f"--axis normal needs the force on x, y and z (force_x, force_y, force_z, or a wrench): {err}"
        ) from None


def _projected(logs: Mapping[str, Log], normal: ContactNormal) -> Log:
    """One Log whose per-axis signals are those of x, y and z projected onto ``normal``."""
    x = logs["x"]
    n = np.asarray(normal.vector)
    signals = {k: v for k, v in x.signals.items() if k in SHARED_SIGNALS}
    sources = {k: v for k, v in x.sources.items() if k == "t" or k in SHARED_SIGNALS}
    first_valid = {k: v for k, v in x.first_valid.items() if k in SHARED_SIGNALS}
    unresolved = dict(x.unresolved)
    for name in PER_AXIS:
        have = [a for a in AXES if name in logs[a].signals]
        if len(have) < len(AXES):
            if have:
                unresolved[name] = (
                    f"--axis normal projects it from x, y and z, and the log has it on {', '.join(have)} only"
                )
            continue
        signals[name] = n[0] * logs["x"].signals[name] + n[1] * logs["y"].signals[name] + n[2] * logs["z"].signals[name]
        sources[name] = ", ".join(logs[a].sources.get(name, f"{name}_{a}") for a in AXES) + " along the normal"
        first_valid[name] = max(logs[a].first_valid.get(name, 0) for a in AXES)
    nx, ny, nz = normal.vector
    note = (
        f"contact normal ({nx:.4f}, {ny:.4f}, {nz:.4f}), {normal.angle_from_z_deg:.1f}° from z: {normal.rule}; "
        "force, position and the other per-axis signals are projected onto it"
    )
    return replace(
        x,
        signals=signals,
        sources=sources,
        first_valid=first_valid,
        unresolved=unresolved,
        notes=x.notes + (note,),
    )

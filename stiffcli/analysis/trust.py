"""When a number cannot be trusted: the sign of force against position, and the warnings that go
with an estimate (printed as ``Warning: ...`` and kept in summary.json). Plain values in, plain
values out."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stiffcli.analysis.contact import Contact
from stiffcli.analysis.summary import EstimateSummary

__all__ = [
    "PLAUSIBLE_STIFFNESS",
    "estimate_warnings",
    "force_position_sign",
    "no_contact_warning",
    "not_converged_warning",
    "online_warning",
]

PLAUSIBLE_STIFFNESS = 1e9  # [N/m]: no stiffness is beyond this (steel on steel is ~1e8)
CANDIDATE_MARGIN = 10.0  # "far outside" a candidate range: ten times beyond either end
MIN_CORRELATION = 0.3  # |corr(force, position)| in contact below which the sign is not told


def force_position_sign(force: np.ndarray, position: np.ndarray, contact: Contact) -> int:
    """+1 when the force grows with the position in contact (F = K (X - X0)), -1 when it falls
    (the reaction on the tool, F = -K (X - X0)), 0 when the log does not tell (no contact, a
    position that does not move, or a correlation weaker than 0.3)."""
    if not contact.episodes:
        return 0
    f = np.concatenate([force[e.start : e.stop] for e in contact.episodes])
    x = np.concatenate([position[e.start : e.stop] for e in contact.episodes])
    if not (np.isfinite(f).all() and np.isfinite(x).all()):
        return 0
    f, x = f - f.mean(), x - x.mean()
    scale = float(np.sqrt(np.dot(f, f) * np.dot(x, x)))
    if scale == 0.0:
        return 0
    corr = float(np.dot(f, x)) / scale
    return 0 if abs(corr) < MIN_CORRELATION else (1 if corr > 0 else -1)


def no_contact_warning(axis: str, force: np.ndarray | None, contact: Contact | None) -> str | None:
    """A warning when the axis shows no contact at all: its force never leaves the free-space level."""
    if contact is None or contact.episodes or force is None:
        return None
    finite = force[np.isfinite(force)]
    peak = float(np.max(np.abs(finite - contact.free_space_force))) if finite.size else 0.0
    return (
        f"no contact on axis {axis}: the force never moves more than {contact.enter:g} N from its free-space "
        f"level (at most {peak:.3g} N), so no estimate here is of an object; is the contact on another axis "
        "(--axis), or is [contact] enter too high?"
    )


def estimate_warnings(
    name: str, summary: EstimateSummary, *, candidates: Sequence[float] | None = None, fit_sign: str = ""
) -> list[str]:
    """Warnings about one estimator's numbers: negative (its final value, its median in contact or
    an episode's median), beyond 1e9 N/m, or ten times beyond its candidate range [N/m].
    ``fit_sign`` is added to the negative one (what the sign may mean)."""
    values = {"final": summary.final, "median in contact": summary.median_in_contact}
    shown = {what: v for what, v in values.items() if v is not None}
    out = []
    negative = [f"{what} {v:.1f} N/m" for what, v in shown.items() if v < 0]
    medians = [e.median for e in summary.episodes if e.median is not None]
    below = [m for m in medians if m < 0]
    if below:
        negative.append(f"{len(below)} of {len(summary.episodes)} episode medians, down to {min(below):.1f} N/m")
    if negative:
        out.append(f"{name}: negative stiffness ({', '.join(negative)}), which no object has{fit_sign}")
    huge = [f"{what} {v:.3g} N/m" for what, v in shown.items() if v > PLAUSIBLE_STIFFNESS]
    if huge:
        out.append(f"{name}: {', '.join(huge)}, beyond any plausible stiffness (1e+09 N/m)")
    if candidates and not huge:
        lo, hi = min(candidates), max(candidates)
        far = [
            f"{what} {v:.1f} N/m"
            for what, v in shown.items()
            if v >= 0 and (v > CANDIDATE_MARGIN * hi or v < lo / CANDIDATE_MARGIN)
        ]
        if far:
            out.append(
                f"{name}: {', '.join(far)}, far outside its candidates [{lo:g}, {hi:g}] N/m; "
                "check the model parameters and the signals"
            )
    return out


def not_converged_warning(name: str, summary: EstimateSummary) -> str | None:
    """``coba: 359.3 N/m, not converged: ...`` for an estimate the convergence rule does not pass
    (``stiffcli.analysis.convergence``), with its reasons; None otherwise."""
    c = summary.convergence
    if c is None or c.converged:
        return None
    value = "no estimate" if summary.final is None else f"{summary.final:.1f} N/m"
    return f"{name}: {value}, not converged: {'; '.join(c.reasons)}"


def online_warning(name: str, max_seconds: float, period: float) -> str | None:
    """A warning when the slowest sample of an online replay took longer than the period [s]."""
    if not max_seconds > period:
        return None
    return (
        f"{name}, replayed sample by sample, took {max_seconds * 1e6:.3g} µs on its slowest sample, more than "
        f"the period of {period * 1e6:.4g} µs: a controller running it would miss that cycle"
    )

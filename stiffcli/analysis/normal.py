"""The contact normal: the direction of the contact force, from a log's three force axes.

In contact the force a sensor reports lies along the surface normal (plus noise, and friction while
sliding, which tilts it within the friction cone). The normal is taken from the samples whose force
is clearly above the free-space level: |F| above ``max(MIN_CONTACT_FORCE, CONTACT_FRACTION *
|F|_95)``, the 95th percentile of |F| over the log, so that a sensor bias or noise of a few tenths
of a newton does not count as contact. Their force vectors are averaged with Tukey's biweight on
the angle to the current estimate (a few knocks or spikes off the normal get no weight), starting
from the principal direction of the force directions. The normal points along the mean contact force:
with a sensor that reports the reaction on the tool, that is the surface's outward normal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stiffcli.errors import BadSamplesError

__all__ = ["CONTACT_FRACTION", "ContactNormal", "MIN_CONTACT_FORCE", "MIN_CONTACT_SAMPLES", "contact_normal"]

MIN_CONTACT_FORCE = 0.5  # [N]: below it a force is noise or bias (12 sigma of the thesis's JR3)
CONTACT_FRACTION = 0.2  # of the 95th percentile of |F|: the force of a contact worth the name
MIN_CONTACT_SAMPLES = 10
_TUKEY_C = 4.685  # the biweight's tuning constant, in robust standard deviations of the angle
_MIN_SCALE = math.radians(0.5)  # [rad]: the angles' spread is not taken below this
_ITERATIONS = 20


@dataclass(frozen=True)
class ContactNormal:
    """The estimated contact normal.

    Attributes:
        vector: unit vector (n_x, n_y, n_z), along the mean contact force.
        angle_from_z_deg: the angle between ``vector`` and +z [deg], in [0, 180].
        threshold: the force magnitude above which a sample counted as contact [N].
        samples: how many samples counted as contact.
        spread_deg: robust spread of the contact force's direction about ``vector`` [deg] (1.4826
            times the median angle): friction and noise; large means the normal is uncertain.
    """

    vector: tuple[float, float, float]
    angle_from_z_deg: float
    threshold: float
    samples: int
    spread_deg: float

    @property
    def rule(self) -> str:
        """How it was found, in words."""
        return (
            f"the mean direction of the force on the {self.samples} sample(s) with |F| > {self.threshold:.3g} N "
            "(outliers weighted out)"
        )


def contact_normal(force: np.ndarray) -> ContactNormal:
    """The contact normal of the force vectors ``force`` [N], shape (N, 3); NaN rows are ignored.

    Raises:
        BadSamplesError: fewer than ``MIN_CONTACT_SAMPLES`` samples with a force above the
            contact threshold (no contact to take a normal from).
    """
    force = np.asarray(force, dtype=float)
    if force.ndim != 2 or force.shape[1] != 3:
        raise ValueError(f"force must have shape (N, 3), got {force.shape}")
    force = force[np.isfinite(force).all(axis=1)]
    magnitude = np.linalg.norm(force, axis=1)
    high = float(np.percentile(magnitude, 95)) if magnitude.size else 0.0
    threshold = max(MIN_CONTACT_FORCE, CONTACT_FRACTION * high)
    contact = force[magnitude > threshold]
    if contact.shape[0] < MIN_CONTACT_SAMPLES:
        raise BadSamplesError(
            f"the force exceeds {threshold:.3g} N on {contact.shape[0]} sample(s) only: no contact to take the "
            "normal from; choose the axis with --axis x, y or z"
        )
    n = _principal_direction(contact)
    angles = _angles(contact, n)
    for _ in range(_ITERATIONS):
        scale = max(1.4826 * float(np.median(angles)), _MIN_SCALE)
        w = np.clip(1.0 - (angles / (_TUKEY_C * scale)) ** 2, 0.0, None) ** 2
        mean = (w[:, None] * contact).sum(axis=0)
        new = mean / np.linalg.norm(mean)
        converged = float(np.dot(new, n)) > 1.0 - 1e-15
        n, angles = new, _angles(contact, new)
        if converged:
            break
    return ContactNormal(
        vector=(float(n[0]), float(n[1]), float(n[2])),
        angle_from_z_deg=math.degrees(math.acos(max(-1.0, min(1.0, float(n[2]))))),
        threshold=threshold,
        samples=int(contact.shape[0]),
        spread_deg=math.degrees(1.4826 * float(np.median(angles))),
    )


def _principal_direction(force: np.ndarray) -> np.ndarray:
    """The principal axis of the force directions (the unit eigenvector of the largest eigenvalue of
    sum u u^T, u = F / |F|: each sample counts once, however large), turned along the mean force."""
    u = force / np.linalg.norm(force, axis=1)[:, None]
    _, vectors = np.linalg.eigh(u.T @ u)
    n = vectors[:, -1]
    return n if float(np.dot(force.sum(axis=0), n)) >= 0 else -n


def _angles(force: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The angle [rad] between each force vector and ``n``."""
    cos = (force @ n) / np.linalg.norm(force, axis=1)
    return np.arccos(np.clip(cos, -1.0, 1.0))

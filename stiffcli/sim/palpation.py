"""A palpation log: a position-controlled probe pressing a spring surface in a sinusoid while it
slides over it, recorded as a real palpation rig records it (``stiffcli simulate --scenario
palpation``).

No force loop runs here. The surface is the plane X . n = s_0 with outward unit normal n, tilted
``tilt_deg`` from z towards the azimuth ``azimuth_deg``. The probe's depth below the surface is a
sinusoid, d(t) = d_m + d_a sin(2 pi f t + phi) (phi = pi/2: the run starts pressed, at the deepest
point; -pi/2: it starts above the surface), and it slides back and forth along a tangent u:

    X(t) = P_s + s(t) u - d(t) n,        F(t) = K max(d(t), 0) n + noise,

the force as the sensor reports it, the reaction on the tool: pressing gives a positive force along
the outward normal (so F . n falls as X . n rises, dF_n/dX_n = -K). Three force and three position
axes, no command, position in metres. The stamps are irregular like a rig's logger at about 66 Hz:
periods of 14 to 20 ms (most near 14), and now and then a gap of 30 to 80 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stiffcli import __version__
from stiffcli.config import dump_toml
from stiffcli.errors import ConfigError
from stiffcli.io import csv_text, sidecar_path
from stiffcli.io.atomic import check_output_file, write_files_atomically
from stiffcli.sim.files import check_name
from stiffcli.sim.inputs import FORCE_LIMIT, STIFFNESS_LIMIT, bounded

__all__ = ["MAX_TILT_DEG", "PalpationConfig", "PalpationRun", "palpate", "palpation_tables", "palpation_to_file"]

MAX_TILT_DEG = 60.0  # [deg] a surface steeper than this is not palpated from above
MIN_PALPATION_DURATION = 0.2  # [s]: at least three samples, whatever the gaps
MAX_PALPATION_DURATION = 36_000.0  # [s]: ten hours, 2.4 million samples
PERIOD_RANGE = (0.014, 0.020)  # [s] of the regular periods
GAP_RANGE = (0.030, 0.080)  # [s] of the occasional gaps...
GAP_PROBABILITY = 0.005  # ...one period in 200
SURFACE_POINT = (0.012, -0.021, -0.085)  # [m] P_s: a point of the surface in the robot's base frame
SEED_LIMIT = 2**63


@dataclass(frozen=True)
class PalpationConfig:
    """One palpation run.

    Attributes:
        stiffness: K, the surface's stiffness [N/m].
        duration: length of the run [s].
        tilt_deg: angle of the surface's outward normal from z [deg].
        azimuth_deg: direction the normal leans to, from x towards y [deg].
        start_in_contact: start pressed (at the deepest point) instead of above the surface.
        depth_mean, depth_amplitude: d_m and d_a of the pressing [m]; contact where d > 0.
        press_frequency: f of the pressing [Hz].
        slide_amplitude, slide_frequency: the back-and-forth slide along the surface [m, Hz].
        noise_std: force-sensor noise on each axis [N].
        seed: seed of the stamps and the noise.
    """

    stiffness: float = 480.0
    duration: float = 30.0
    tilt_deg: float = 20.0
    azimuth_deg: float = 30.0
    start_in_contact: bool = False
    depth_mean: float = 0.003
    depth_amplitude: float = 0.005
    press_frequency: float = 0.3
    slide_amplitude: float = 0.015
    slide_frequency: float = 0.05
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        bounded("the palpation stiffness (--ks)", self.stiffness, 0.0, STIFFNESS_LIMIT, "N/m", open_low=True)
        bounded("the palpation duration", self.duration, MIN_PALPATION_DURATION, MAX_PALPATION_DURATION, "s")
        bounded("the normal's tilt (--normal-tilt)", self.tilt_deg, 0.0, MAX_TILT_DEG, "deg")
        bounded("the normal's azimuth", self.azimuth_deg, -360.0, 360.0, "deg")
        bounded("noise std", self.noise_std, 0.0, FORCE_LIMIT, "N")
        for what, value in (("depth amplitude", self.depth_amplitude), ("press frequency", self.press_frequency)):
            bounded(what, value, 0.0, 1e3, "m" if "depth" in what else "Hz", open_low=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < SEED_LIMIT:
            raise ConfigError(f"seed must be a whole number in [0, 2**63), got {self.seed!r}")

    @property
    def normal(self) -> np.ndarray:
        """The surface's outward unit normal n, shape (3,)."""
        tilt, azimuth = math.radians(self.tilt_deg), math.radians(self.azimuth_deg)
        return np.array([math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])


@dataclass(frozen=True)
class PalpationRun:
    """A palpation log: ``t`` [s] from 0, and ``signals`` force_x/_y/_z [N], position_x/_y/_z [m]."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    depth: np.ndarray  # d(t) [m]: in contact where positive


def palpate(config: PalpationConfig) -> PalpationRun:
    """The log of one palpation run (see the module's docstring)."""
    rng = np.random.default_rng(config.seed)
    t = _stamps(config.duration, rng)
    n = config.normal
    u = np.cross([0.0, 1.0, 0.0], n)  # a tangent, leaning towards +x
    u /= np.linalg.norm(u)
    phase = math.pi / 2 if config.start_in_contact else -math.pi / 2
    depth = config.depth_mean + config.depth_amplitude * np.sin(2 * math.pi * config.press_frequency * t + phase)
    slide = config.slide_amplitude * np.sin(2 * math.pi * config.slide_frequency * t)
    position = np.asarray(SURFACE_POINT) + slide[:, None] * u - depth[:, None] * n
    force = config.stiffness * np.maximum(depth, 0.0)[:, None] * n
    if config.noise_std > 0:
        force = force + rng.normal(0.0, config.noise_std, force.shape)
    signals = {f"force_{a}": force[:, i].copy() for i, a in enumerate("xyz")}
    signals.update({f"position_{a}": position[:, i].copy() for i, a in enumerate("xyz")})
    return PalpationRun(t=t, signals=signals, depth=depth)


def _stamps(duration: float, rng: np.random.Generator) -> np.ndarray:
    """Irregular stamps from 0 to at most ``duration`` [s]: periods of 14 to 20 ms, most near 14 ms
    (mean 15.2 ms), and one in 200 a gap of 30 to 80 ms."""
    lo, hi = PERIOD_RANGE
    count = int(duration / lo) + 2
    periods = lo + (hi - lo) * rng.beta(1.0, 4.0, count)
    gaps = rng.random(count) < GAP_PROBABILITY
    periods[gaps] = rng.uniform(*GAP_RANGE, int(gaps.sum()))
    t = np.concatenate(([0.0], np.cumsum(periods)))
    return np.round(t[t <= duration], 6)  # a logger's microsecond stamps


def palpation_tables(config: PalpationConfig) -> dict[str, dict[str, object]]:
    """The [simulate] table of a palpation log: how it was made, and its truth (the stiffness)."""
    return {
        "simulate": {
            "scenario": "palpation",
            "seed": config.seed,
            "duration": config.duration,
            "environment": "palpation",
            "stiffness_schedule": [[0.0, config.stiffness]],
            "normal": [float(v) for v in config.normal],
            "normal_tilt_deg": config.tilt_deg,
            "normal_azimuth_deg": config.azimuth_deg,
            "start_in_contact": config.start_in_contact,
            "depth_mean": config.depth_mean,
            "depth_amplitude": config.depth_amplitude,
            "press_frequency": config.press_frequency,
            "slide_amplitude": config.slide_amplitude,
            "slide_frequency": config.slide_frequency,
            "noise_std": config.noise_std,
            "force_sign": "reaction on the tool: pressing gives a positive force along the outward normal",
            "period_range_s": list(PERIOD_RANGE),
            "gap_range_s": list(GAP_RANGE),
            "stiffcli_version": __version__,
        }
    }


def palpation_to_file(
    config: PalpationConfig, out: Path, *, fmt: str = "csv", storage: str = "sqlite3", force: bool = False
) -> PalpationRun:
    """Write a palpation log: CSV (force_x, force_y, force_z, position_x, position_y, position_z, t)
    with a sidecar ``<stem>.toml`` holding its [simulate] table, the truth included; an MCAP file
    (the table in its metadata record) or a ROS bag (a WrenchStamped and a PoseStamped, sidecar
    beside it) with the same stamps.

    Raises:
        OutputError: ``out`` or its sidecar exists and ``force`` is False, or cannot be written.
        ConfigError: an unknown format, or a name that does not fit it.
    """
    from stiffcli.io.writers import EPOCH_NS, write_message_log

    check_name(out, fmt)
    side = sidecar_path(out)
    check_output_file(out, force=force, folder=fmt == "rosbag2")
    if fmt != "mcap":
        check_output_file(side, force=force)
    run = palpate(config)
    header = "Written by stiffcli simulate --scenario palpation: how this log was made, and its true stiffness."
    toml_text = dump_toml(palpation_tables(config), header=header)
    if fmt == "csv":
        write_files_atomically({out: csv_text(run.t, run.signals), side: toml_text}, force=force, ending=True)
        return run
    t_ns = EPOCH_NS + np.round(run.t * 1e9).astype(np.int64)
    write_message_log(
        out,
        fmt,
        t_ns,
        run.signals,
        metadata_toml=toml_text if fmt == "mcap" else "",
        storage=storage,
        force=force,
        sidecars={} if fmt == "mcap" else {side: toml_text},
    )
    return run

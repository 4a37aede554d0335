"""A simulated run written to a file in any log format, with its model parameters beside it (a
sidecar ``<stem>.toml``) or inside it (an MCAP metadata record)."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.config import dump_toml
from stiffcli.errors import ConfigError
from stiffcli.estimators.base import Estimator
from stiffcli.io import csv_text, sidecar_path
from stiffcli.io.atomic import check_output_file, write_files_atomically
from stiffcli.sim.simulate import SimConfig, SimResult, simulate

__all__ = ["check_name", "simulate_to_file", "sim_tables"]


def sim_tables(config: SimConfig, scenario: str) -> dict[str, dict[str, Any]]:
    """The [model] and [simulate] tables that describe how ``config`` made its log."""
    m = config.model
    model = {f.name: getattr(m, f.name) for f in fields(m)}
    model["q_noise"] = list(m.q_noise)
    inp = config.input_force
    simulate_table: dict[str, Any] = {
        "scenario": scenario,
        "seed": config.seed,
        "duration": config.duration,
        "environment": config.environment,
        "stiffness_schedule": [list(p) for p in config.stiffness],
        "input": type(inp).__name__.removesuffix("Input").lower(),
        **{f"input_{f.name}": _plain(getattr(inp, f.name)) for f in fields(inp)},
        "noise_std": config.noise_std,
        "bias": config.bias,
        "disturbance": config.disturbance.kind,
        "disturbance_level": config.disturbance.level,
        "stiffcli_version": __version__,
    }
    if config.environment == "surface":
        simulate_table["surface_position"] = config.surface_position
        simulate_table["start_position"] = config.start_position
    if config.bias_after_contact is not None:
        simulate_table["bias_after_contact"] = config.bias_after_contact
    if config.adapt is not None:
        rule = config.adapt
        simulate_table.update(
            adapt=rule.estimator,
            adapt_period=rule.period,
            adapt_gain=rule.gain,
            adapt_deadband=rule.deadband,
            adapt_bounds=[rule.low, rule.high],
        )
    return {"model": model, "simulate": simulate_table}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def simulate_to_file(
    config: SimConfig,
    out: Path,
    *,
    scenario: str,
    force: bool = False,
    fmt: str = "csv",
    storage: str = "sqlite3",
    axis: str = "z",
    estimator: Estimator | None = None,
) -> SimResult:
    """Simulate and write the log: CSV with a sidecar ``<stem>.toml``, MCAP with the model in a
    metadata record, or a ROS 1 / ROS 2 bag with a sidecar. ``estimator`` drives
    ``config.adapt`` (see ``adapting_estimator``).

    Raises:
        OutputError: if a file exists and ``force`` is False, or is a folder or a device (checked
            before simulating), or cannot be written (nothing is left behind: the log and its
            sidecar appear together or not at all).
        ConfigError: for a CSV output not named *.csv, or an unknown format.
    """
    from stiffcli.io.writers import EPOCH_NS, write_message_log

    check_name(out, fmt)
    side = sidecar_path(out)
    check_output_file(out, force=force, folder=fmt == "rosbag2")  # before a long run is simulated
    if fmt != "mcap":
        check_output_file(side, force=force)
    result = simulate(config, estimator=estimator)
    header = "Written by stiffcli simulate: the model parameters of this log (read by stiffcli estimate)."
    toml_text = dump_toml(sim_tables(config, scenario), header=header)
    if fmt == "csv":
        write_files_atomically({out: csv_text(result.t, result.signals), side: toml_text}, force=force, ending=True)
        return result
    ts_ns = round(config.model.ts * 1e9)
    t_ns = EPOCH_NS + np.arange(result.t.shape[0], dtype=np.int64) * ts_ns
    write_message_log(
        out,
        fmt,
        t_ns,
        result.signals,
        axis=axis,
        metadata_toml=toml_text if fmt == "mcap" else "",
        storage=storage,
        force=force,
        sidecars={} if fmt == "mcap" else {side: toml_text},
    )
    return result


def check_name(out: Path, fmt: str) -> None:
    """Raise ConfigError for an unknown format, or a name that does not fit it."""
    from stiffcli.io.writers import FORMATS

    if fmt not in FORMATS:
        raise ConfigError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt == "csv" and out.suffix.lower() != ".csv":
        raise ConfigError(f"{out}: a CSV log is named *.csv (or choose --format mcap, bag or rosbag2)")
    if fmt == "bag" and out.suffix != ".bag":
        raise ConfigError(f"{out}: a ROS 1 bag is named *.bag")
    if fmt == "mcap" and out.suffix.lower() != ".mcap":
        raise ConfigError(f"{out}: an MCAP file is named *.mcap")
    if fmt == "rosbag2" and out.suffix.lower() in (".csv", ".mcap", ".bag", ".db3", ".toml"):
        raise ConfigError(f"{out}: a ROS 2 bag is a folder; give it a name without {out.suffix}")

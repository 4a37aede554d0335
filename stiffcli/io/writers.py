"""Writing simulated runs as a ROS 2 force controller would record them: MCAP, ROS 1 and ROS 2 bags.

Messages are real ROS types serialised by ``rosbags``; files are written by the formats' own
writers (``mcap.writer.Writer``, ``rosbags.rosbag1.Writer``, ``rosbags.rosbag2.Writer``), each
container's in its package (``mcap.writer``, ``rosbag1.writer``, ``rosbag2.writer``).

Topics: the F/T sensor's ``geometry_msgs/WrenchStamped`` (force on one axis, frame
``ft_sensor_link``), the end effector's ``geometry_msgs/PoseStamped``, and ``std_msgs/Float64`` for
the controller's command, reference, active state and nominal stiffness and for the simulator's
true stiffness. Stamped messages carry the sample time; every message is logged a fraction of a
period after it (the sensor driver's and the controller's latency).

Several axes: a signal keyed ``<name>_<axis>`` (``force_x``, ``command_y``, ...) is that axis's.
``force_<axis>`` and ``position_<axis>`` fill that component of the one WrenchStamped and
PoseStamped; every other per-axis signal gets its own Float64 topic named ``<topic>_<axis>``
(``/force_controller/command_x``), the names ``stiffcli`` maps automatically.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.errors import ConfigError, OutputError
from stiffcli.io.atomic import check_output_file, staged_files

__all__ = ["TOPICS", "FORMATS", "EPOCH_NS", "write_message_log"]

FORMATS = ("csv", "mcap", "bag", "rosbag2")

# canonical signal -> (topic, message type)
TOPICS: dict[str, tuple[str, str]] = {
    "force": ("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped"),
    "position": ("/end_effector/pose", "geometry_msgs/msg/PoseStamped"),
    "command": ("/force_controller/command", "std_msgs/msg/Float64"),
    "reference": ("/force_controller/reference", "std_msgs/msg/Float64"),
    "active_state": ("/force_controller/active_state", "std_msgs/msg/Float64"),
    "nominal_stiffness": ("/force_controller/nominal_stiffness", "std_msgs/msg/Float64"),
    "stiffness": ("/simulation/stiffness", "std_msgs/msg/Float64"),
}
FRAME_ID = "ft_sensor_link"
EPOCH_NS = 1_700_000_000 * 1_000_000_000  # a fixed start time keeps outputs byte-identical
SENSOR_LATENCY_NS = 100_000  # the wrench and pose are logged 0.1 ms after their stamp
CONTROL_LATENCY_NS = 400_000  # u_k is published 0.4 ms after y_k was sampled


def _messages(
    ts: Any, ros1: bool, t_ns: np.ndarray, signals: Mapping[str, np.ndarray], axis: str
) -> Iterator[tuple[str, str, int, Any]]:
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vector3, Wrench, WrenchStamped = (
        T["geometry_msgs/msg/Vector3"],
        T["geometry_msgs/msg/Wrench"],
        T["geometry_msgs/msg/WrenchStamped"],
    )
    Point, Quaternion, Pose, PoseStamped = (
        T["geometry_msgs/msg/Point"],
        T["geometry_msgs/msg/Quaternion"],
        T["geometry_msgs/msg/Pose"],
        T["geometry_msgs/msg/PoseStamped"],
    )
    Float64 = T["std_msgs/msg/Float64"]
    scalars = _scalar_topics(signals)
    forces, positions = _components(signals, "force", axis), _components(signals, "position", axis)
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    for k, stamp in enumerate(t_ns.tolist()):
        sec, nsec = divmod(stamp, 1_000_000_000)
        head = {"stamp": Time(sec=sec, nanosec=nsec), "frame_id": FRAME_ID}
        if ros1:
            head["seq"] = k
        force = Vector3(**{**zero, **{a: float(v[k]) for a, v in forces.items()}})
        yield (
            *TOPICS["force"],
            stamp + SENSOR_LATENCY_NS,
            WrenchStamped(header=Header(**head), wrench=Wrench(force=force, torque=Vector3(**zero))),
        )
        if positions:
            pose_head = {**head, "frame_id": "base_link"}
            point = Point(**{**zero, **{a: float(v[k]) for a, v in positions.items()}})
            yield (
                *TOPICS["position"],
                stamp + SENSOR_LATENCY_NS,
                PoseStamped(
                    header=Header(**pose_head),
                    pose=Pose(position=point, orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                ),
            )
        for key, topic in scalars.items():
            yield (topic, "std_msgs/msg/Float64", stamp + CONTROL_LATENCY_NS, Float64(data=float(signals[key][k])))


_SCALARS = ("command", "reference", "active_state", "nominal_stiffness", "stiffness")


def _components(signals: Mapping[str, np.ndarray], name: str, axis: str) -> dict[str, np.ndarray]:
    """Axis -> values of a vector signal: ``name`` on ``axis``, and ``name_x`` ... on their axes."""
    out = {axis: signals[name]} if name in signals else {}
    out.update({a: signals[f"{name}_{a}"] for a in ("x", "y", "z") if f"{name}_{a}" in signals})
    return out


def _scalar_topics(signals: Mapping[str, np.ndarray]) -> dict[str, str]:
    """Signal key -> Float64 topic, for the scalar signals and their per-axis versions."""
    out = {}
    for name in _SCALARS:
        if name in signals:
            out[name] = TOPICS[name][0]
        for a in ("x", "y", "z"):
            if f"{name}_{a}" in signals:
                out[f"{name}_{a}"] = f"{TOPICS[name][0]}_{a}"
    return out


def _topics(signals: Mapping[str, np.ndarray]) -> list[tuple[str, str]]:
    """(topic, message type) of every topic a log of ``signals`` holds."""
    out = [TOPICS["force"]]
    if _components(signals, "position", "z"):
        out.append(TOPICS["position"])
    out.extend((topic, "std_msgs/msg/Float64") for topic in _scalar_topics(signals).values())
    return out


def _cause(err: OSError | sqlite3.Error) -> str:
    """Why a writer failed, in a few words: the OS's reason (``No space left on device``) or
    SQLite's (``database or disk is full``)."""
    return (err.strerror if isinstance(err, OSError) else None) or str(err) or type(err).__name__


def write_message_log(
    out: Path,
    fmt: str,
    t_ns: np.ndarray,
    signals: Mapping[str, np.ndarray],
    *,
    axis: str = "z",
    metadata_toml: str = "",
    storage: str = "sqlite3",
    force: bool = False,
    sidecars: Mapping[Path, str] | None = None,
) -> None:
    """Write ``signals`` sampled at ``t_ns`` [ns since the epoch] as an MCAP file, a ROS 1 bag or a
    ROS 2 bag folder, with the text files ``sidecars`` beside it, whole or not at all: all of them
    appear in one step (``stiffcli.io.atomic.staged_files``).

    Raises:
        OutputError: ``out`` or a sidecar exists and ``force`` is False; ``out`` is a folder (a file
            for a ROS 2 bag) or a device; it cannot be written (permissions, a full disk: the OS's
            or SQLite's reason), leaving nothing behind.
    """
    if fmt not in ("mcap", "bag", "rosbag2"):
        raise ConfigError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if storage not in ("sqlite3", "mcap"):
        raise ConfigError(f"unknown ROS 2 bag storage {storage!r}; choose sqlite3 or mcap")
    check_output_file(out, force=force, folder=fmt == "rosbag2")
    files = dict(sidecars or {})
    with staged_files([out, *files], force=force, ending=True) as (tmp, *side_tmps):
        try:
            topics = _topics(signals)
            if fmt == "mcap":
                from stiffcli.io.mcap.writer import write_mcap

                write_mcap(tmp, topics, lambda ts: _messages(ts, False, t_ns, signals, axis), metadata_toml)
            elif fmt == "bag":
                from stiffcli.io.rosbag1.writer import write_rosbag1

                write_rosbag1(tmp, topics, lambda ts: _messages(ts, True, t_ns, signals, axis))
            else:
                from stiffcli.io.rosbag2.writer import write_rosbag2

                write_rosbag2(tmp, topics, lambda ts: _messages(ts, False, t_ns, signals, axis), storage)
        except (OSError, sqlite3.Error) as err:  # sqlite3: the ROS 2 bag's storage, e.g. "database or disk is full"
            raise OutputError(f"cannot write {out}: {_cause(err)}") from err
        for side, side_tmp in zip(files, side_tmps, strict=True):
            try:
                side_tmp.write_text(files[side])
            except OSError as err:
                raise OutputError(f"cannot write {side}: {_cause(err)}") from err

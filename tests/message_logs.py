"""Message logs (MCAP, ROS 1 and ROS 2 bags) built by hand in tmp_path with the formats' own writers.

Messages are rosbags types serialised by rosbags' typestores; files are written by
``rosbags.rosbag1.Writer``, ``rosbags.rosbag2.Writer`` and ``mcap.writer.Writer``. The writers
import nothing from stiffcli, so a fixture cannot share a bug with the reader it checks; the CLI
helpers at the end call the real command.

A log is described as ``{topic: (msgtype, [(log_ns, message), ...])}``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_typestore

ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)

TS_NS = 1_200_000  # the default model's sampling time, 1.2 ms
T0_NS = 1_700_000_000 * 1_000_000_000

Topics = Mapping[str, tuple[str, Sequence[tuple[int, Any]]]]


def stamp(store: Any, ns: int) -> Any:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def header(store: Any, ns: int, frame_id: str = "ft_link", seq: int = 0) -> Any:
    kwargs: dict[str, Any] = {"stamp": stamp(store, ns), "frame_id": frame_id}
    if store is ROS1:
        kwargs["seq"] = seq
    return store.types["std_msgs/msg/Header"](**kwargs)


def vector3(store: Any, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return store.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def wrench_stamped(
    store: Any,
    ns: int,
    force: Sequence[float] = (0.0, 0.0, 0.0),
    torque: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    frame_id: str = "ft_link",
    seq: int = 0,
) -> Any:
    T = store.types
    return T["geometry_msgs/msg/WrenchStamped"](
        header=header(store, ns, frame_id, seq),
        wrench=T["geometry_msgs/msg/Wrench"](force=vector3(store, *force), torque=vector3(store, *torque)),
    )


def pose_stamped(
    store: Any,
    ns: int,
    position: Sequence[float] = (0.0, 0.0, 0.0),
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    *,
    frame_id: str = "base_link",
    seq: int = 0,
) -> Any:
    T = store.types
    x, y, z = (float(v) for v in position)
    qx, qy, qz, qw = (float(v) for v in orientation)
    return T["geometry_msgs/msg/PoseStamped"](
        header=header(store, ns, frame_id, seq),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
    )


def float64(store: Any, value: float) -> Any:
    return store.types["std_msgs/msg/Float64"](data=float(value))


def multiarray(store: Any, data: Sequence[float], dims: Iterable[tuple[str, int, int]] = ()) -> Any:
    import numpy as np

    T = store.types
    layout = T["std_msgs/msg/MultiArrayLayout"](
        dim=[
            T["std_msgs/msg/MultiArrayDimension"](label=label, size=size, stride=stride) for label, size, stride in dims
        ],
        data_offset=0,
    )
    return T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(data, dtype=np.float64))


def joint_state(store: Any, ns: int, names: Sequence[str], position: Sequence[float], effort: Sequence[float]) -> Any:
    import numpy as np

    return store.types["sensor_msgs/msg/JointState"](
        header=header(store, ns, ""),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.asarray(effort, dtype=np.float64),
    )


def _in_log_order(topics: Topics) -> list[tuple[int, str, str, Any]]:
    rows = [(int(log_ns), topic, msgtype, msg) for topic, (msgtype, msgs) in topics.items() for log_ns, msg in msgs]
    return sorted(rows, key=lambda r: r[0])  # stable: equal log times keep their order


def write_rosbag2(path: Path, topics: Topics, *, storage: str = "sqlite3", store: Any = ROS2) -> Path:
    """A ROS 2 bag folder; a topic with an empty message list becomes a connection without messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store) for topic, (msgtype, _) in topics.items()
        }
        for log_ns, topic, msgtype, msg in _in_log_order(topics):
            writer.write(conns[topic], log_ns, bytes(store.serialize_cdr(msg, msgtype)))
    return path


def write_rosbag1(path: Path, topics: Topics, *, store: Any = ROS1) -> Path:
    from rosbags.rosbag1 import Writer

    with Writer(path) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store) for topic, (msgtype, _) in topics.items()
        }
        for log_ns, topic, msgtype, msg in _in_log_order(topics):
            writer.write(conns[topic], log_ns, bytes(store.serialize_ros1(msg, msgtype)))
    return path


def write_mcap(
    path: Path,
    topics: Topics,
    *,
    ros1: bool = False,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    compress: bool = True,
    statistics: bool = True,
) -> Path:
    """An MCAP file with ROS 2 (CDR) or ROS 1 channels, written by ``mcap.writer.Writer``."""
    from mcap.writer import CompressionType, Writer

    store = ROS1 if ros1 else ROS2
    with open(path, "wb") as fh:
        writer = Writer(
            fh,
            compression=CompressionType.ZSTD if compress else CompressionType.NONE,
            use_statistics=statistics,
            use_summary_offsets=statistics,
        )
        writer.start(profile="ros1" if ros1 else "ros2", library="stiffcli-tests")
        channels = {}
        for topic, (msgtype, _) in topics.items():
            text, _ = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)
            name = msgtype.replace("/msg/", "/") if ros1 else msgtype
            schema = writer.register_schema(name, "ros1msg" if ros1 else "ros2msg", text.encode())
            channels[topic] = writer.register_channel(topic, "ros1" if ros1 else "cdr", schema)
        for seq, (log_ns, topic, msgtype, msg) in enumerate(_in_log_order(topics)):
            data = store.serialize_ros1(msg, msgtype) if ros1 else store.serialize_cdr(msg, msgtype)
            writer.add_message(channels[topic], log_time=log_ns, data=bytes(data), publish_time=log_ns, sequence=seq)
        for name, record in (metadata or {}).items():
            writer.add_metadata(name, dict(record))
        writer.finish()
    return path


# --- the real command, through click's runner ------------------------------------------------------


# stem -> (file name, simulate format, ROS 2 storage); distinct stems, so no two logs share a sidecar
SIMULATED_FORMATS = {
    "run_csv": ("run_csv.csv", "csv", "sqlite3"),
    "run_mcap": ("run_mcap.mcap", "mcap", "sqlite3"),
    "run_bag": ("run_bag.bag", "bag", "sqlite3"),
    "run_db3": ("run_db3", "rosbag2", "sqlite3"),
    "run_r2mcap": ("run_r2mcap", "rosbag2", "mcap"),
}
SIM_KS, SIM_KSN = 1400.0, 700.0  # K_sn differs from the default model's 800 N/m, so its source shows


def simulate_all_formats(root: Path) -> tuple[dict[str, Path], Any]:
    """One seeded, noisy step run written by ``simulate_to_file`` in every format."""
    from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file

    config = build_scenario(
        "step",
        ScenarioOptions(ks=SIM_KS, ksn=SIM_KSN, duration=0.6, steps=((0.1, -5.0),), noise_std=0.04, seed=7),
    )
    paths = {}
    for stem, (name, fmt, storage) in SIMULATED_FORMATS.items():
        result = simulate_to_file(config, root / name, scenario="step", fmt=fmt, storage=storage)
        paths[stem] = root / name
    return paths, result


def leaf(msg: Any, field_path: str) -> Any:
    """``wrench.force.x`` or ``data[3]`` of a deserialised message, by plain attribute access."""
    obj = msg
    for part in field_path.split("."):
        name, _, index = part.partition("[")
        obj = getattr(obj, name)
        if index:
            obj = obj[int(index.rstrip("]"))]
    return obj

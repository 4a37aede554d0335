"""A small MCAP log of valid messages whose schemas a test may replace: a WrenchStamped force topic,
a Float64 command and a custom status topic (written by ``mcap.writer.Writer``)."""

from __future__ import annotations

import struct
from functools import lru_cache
from pathlib import Path

from tests.message_logs import ROS2, T0_NS, TS_NS, float64, wrench_stamped

__all__ = ["SEP", "STATUS_TEXT", "STATUS_TYPE", "messages", "schemas", "write_log"]

N = 600
STATUS_TYPE = "my_pkg/msg/Status"
STATUS_TEXT = (
    "float64 level\nstring name\nint32[3] counts\nmy_pkg/Part part\n" + "=" * 80 + "\nMSG: my_pkg/Part\nuint8 id\n"
)
SEP = "=" * 80


def _status_payload(k: int) -> bytes:
    name = f"probe{k}".encode() + b"\x00"
    body = struct.pack("<d", k * 0.5) + struct.pack("<I", len(name)) + name
    body += b"\x00" * (-len(body) % 4) + struct.pack("<3i", k, -k, 7) + struct.pack("<B", k % 256)
    return b"\x00\x01\x00\x00" + body


@lru_cache(maxsize=1)
def messages() -> list[tuple[str, int, bytes]]:
    out = []
    for k in range(N):
        ns = T0_NS + k * TS_NS
        force = -5.0 - 0.002 * k if k > 100 else 0.0
        wrench = wrench_stamped(ROS2, ns, (0.0, 0.0, force))
        out.append(("/ft_sensor/wrench", ns, bytes(ROS2.serialize_cdr(wrench, "geometry_msgs/msg/WrenchStamped"))))
        cmd = float64(ROS2, 1e-3 * ((k * 7919) % 13 - 6))
        out.append(("/force_controller/command", ns, bytes(ROS2.serialize_cdr(cmd, "std_msgs/msg/Float64"))))
        if k % 10 == 0:
            out.append(("/probe/status", ns, _status_payload(k)))
    return out


def schemas() -> dict[str, tuple[str, str, bytes]]:
    """topic -> (type, schema encoding, schema text) of the valid file."""
    return {
        "/ft_sensor/wrench": (
            "geometry_msgs/msg/WrenchStamped",
            "ros2msg",
            ROS2.generate_msgdef("geometry_msgs/msg/WrenchStamped", ros_version=2)[0].encode(),
        ),
        "/force_controller/command": ("std_msgs/msg/Float64", "ros2msg", b"float64 data\n"),
        "/probe/status": (STATUS_TYPE, "ros2msg", STATUS_TEXT.encode()),
    }


def write_log(path: Path, topic: str, encoding: str, text: bytes) -> Path:
    """The valid log with the schema of ``topic`` replaced by ``text`` in ``encoding``."""
    from mcap.writer import Writer

    all_schemas = schemas()
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="stiffcli-tests")
        channels = {}
        for name, (msgtype, enc, data) in all_schemas.items():
            if name == topic:
                enc, data = encoding, text
            schema = writer.register_schema(msgtype, enc, data)
            channels[name] = writer.register_channel(name, "ros1" if enc == "ros1msg" else "cdr", schema)
        for seq, (name, ns, data) in enumerate(messages()):
            writer.add_message(channels[name], log_time=ns, publish_time=ns, data=data, sequence=seq)
        writer.finish()
    return path

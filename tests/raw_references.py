"""The raw readers against the libraries' own readers: shared messages and checks.

stiffcli reads MCAP chunks, ROS 1 bag chunks and ROS 2 sqlite3 tables itself. Each file here is
written by the format's own writer with its options (chunk sizes, compressions, no chunks at all,
data CRCs, several connections on one topic, messages written out of time order), and every topic's
log times, payloads and decoded fields must be those the library's reader gives.
"""

from __future__ import annotations

import numpy as np

from stiffcli.io.messages.paths import parse_path
from stiffcli.io.messages.topics import extract
from tests.message_logs import T0_NS, TS_NS, float64, leaf, multiarray, wrench_stamped

WRENCH, FLOAT64, ARRAY = "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray"
JOINTS = "sensor_msgs/msg/JointState"
N_RAW = 240


def raw_messages(store, rng):
    """(log_ns, topic, msgtype, msg) in write order: log times distinct, partly out of order."""
    from tests.message_logs import pose_stamped

    log = T0_NS + np.arange(N_RAW, dtype=np.int64) * TS_NS
    swap = rng.choice(N_RAW - 1, size=20, replace=False)
    log[swap], log[swap + 1] = log[swap + 1].copy(), log[swap].copy()  # some messages written late
    v = rng.normal(size=(N_RAW, 4))
    frames = ["ft", "ft_sensor_link", "a", "abc"]  # several layouts in one topic
    out = []
    for k in range(N_RAW):
        t = int(log[k])
        out.append((t, "/ft", WRENCH, wrench_stamped(store, t - 50_000, v[k, :3], frame_id=frames[k % 4], seq=k)))
        out.append((t + 1, "/cmd", FLOAT64, float64(store, v[k, 3])))
        out.append((t + 2, "/arr", ARRAY, multiarray(store, v[k, : 2 + k % 2])))  # two array lengths
        out.append((t + 3, "/pose", "geometry_msgs/msg/PoseStamped", pose_stamped(store, t, v[k, :3], seq=k)))
        if k % 3 == 0:
            out.append((t + 4, "/js", JOINTS, joints(store, t, v[k])))
    return out


def joints(store, t, v):
    from tests.message_logs import joint_state

    return joint_state(store, t, ["a", "b"], v[:2], v[2:])


def agrees_with(mlog, expected, deserialize):
    """Every topic of ``mlog``: the library's (log_ns, payload) list, and fast columns equal to the
    library's decoded fields."""
    data = mlog.load(set(expected))
    for topic, rows in expected.items():
        got = data[topic]
        assert np.array_equal(got.log_ns, [t for t, _ in rows]), topic
        assert list(got.payloads) == [p for _, p in rows], topic
        msgs = [deserialize(p, topic) for _, p in rows]
        if topic in ("/ft", "/cmd", "/pose"):
            assert got.fixed is not None, topic
            for f in got.fixed.fields():
                assert np.array_equal(got.fixed.column(f), [float(leaf(m, f)) for m in msgs]), (topic, f)
        if topic == "/ft":
            assert len(got.fixed.groups) > 1  # the frame_ids give several layouts
        if topic in ("/arr", "/js"):  # arrays of several lengths, JointState: message by message
            assert got.fixed is None
            first = parse_path(f"{topic}.{'data[1]' if topic == '/arr' else 'position[1]'}")
            want = [m.data[1] if topic == "/arr" else m.position[1] for m in msgs]
            assert np.array_equal(extract(got, first), want)


def mcap_reference(path):
    from mcap.reader import make_reader

    rows: dict[str, list] = {}
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh, validate_crcs=True).iter_messages(log_time_order=True):
            rows.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return rows


def anyreader_reference(path, ros1):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rows: dict[str, list] = {}
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        for conn, stamp, raw in reader.messages():
            rows.setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return rows

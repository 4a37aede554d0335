"""The one generic decoder: rosbags' type store fed each container's message definitions.

For MCAP files the decoders of ``mcap-ros2-support`` and ``mcap-ros1-support`` (the stack it
replaced) are the oracle: every decoded field must agree.
"""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.errors import LogFormatError
from stiffcli.io import open_message_log
from stiffcli.io.messages.decode import Decoders, typestore
from tests.message_logs import ROS1, ROS2, T0_NS, TS_NS, joint_state, multiarray, write_mcap, write_rosbag1

N = 12


def _joint_topics(store):
    msgs = [
        (T0_NS + k * TS_NS, joint_state(store, T0_NS + k * TS_NS, ["a", "b"][: 1 + k % 2], [k, -k][: 1 + k % 2], []))
        for k in range(N)
    ]
    arrays = [(T0_NS + k * TS_NS, multiarray(store, [float(j) for j in range(k % 4)])) for k in range(N)]
    return {
        "/joints": ("sensor_msgs/msg/JointState", msgs),
        "/arr": ("std_msgs/msg/Float64MultiArray", arrays),
    }


def _oracle(path, ros1):
    from mcap.reader import make_reader

    if ros1:
        from mcap_ros1.decoder import DecoderFactory
    else:
        from mcap_ros2.decoder import DecoderFactory
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return out


@pytest.mark.parametrize("ros1", [False, True])
def test_mcap_messages_decode_as_the_mcap_decoders_do(tmp_path, ros1):
    path = write_mcap(tmp_path / "joints.mcap", _joint_topics(ROS1 if ros1 else ROS2), ros1=ros1)
    mlog = open_message_log(path)
    data = mlog.load(set(mlog.topics))
    oracle = _oracle(path, ros1)
    assert data["/joints"].fixed is None  # names and positions change length: message by message
    for ours, theirs in zip(data["/joints"].messages(), oracle["/joints"], strict=True):
        assert list(ours.name) == list(theirs.name)
        assert np.array_equal(ours.position, theirs.position)
        stamp = theirs.header.stamp
        sec, nsec = (stamp.secs, stamp.nsecs) if ros1 else (stamp.sec, stamp.nanosec)
        assert (ours.header.stamp.sec, ours.header.stamp.nanosec) == (sec, nsec)
    for ours, theirs in zip(data["/arr"].messages(), oracle["/arr"], strict=True):
        assert np.array_equal(ours.data, np.asarray(theirs.data, dtype=float))


def test_ros1_bag_messages_decode_from_the_bag_definitions(tmp_path):
    path = write_rosbag1(tmp_path / "joints.bag", _joint_topics(ROS1))
    data = open_message_log(path).load({"/joints"})["/joints"]
    msgs = data.messages()
    assert [list(m.name) for m in msgs] == [["a", "b"][: 1 + k % 2] for k in range(N)]
    assert data.header_ns().tolist() == [T0_NS + k * TS_NS for k in range(N)]


def test_typestore_without_definitions_is_the_distribution_s():
    assert "geometry_msgs/msg/WrenchStamped" in typestore([], ros1=False).types
    assert "seq" in str(typestore([], ros1=True).fielddefs["std_msgs/msg/Header"])


def test_typestore_from_a_definition_knows_only_it():
    text = "float64 stiffness\nstring name\n"
    store = typestore([("my_pkg/msg/Sensor", "msg", text)], ros1=False)
    assert "my_pkg/msg/Sensor" in store.types and "geometry_msgs/msg/WrenchStamped" not in store.types
    msg = store.types["my_pkg/msg/Sensor"](stiffness=1500.0, name="probe")
    decoded = Decoders(__file__, [("my_pkg/msg/Sensor", "msg", text)], ros1=False).decoder("my_pkg/msg/Sensor")(
        bytes(store.serialize_cdr(msg, "my_pkg/msg/Sensor"))
    )
    assert decoded.stiffness == 1500.0 and decoded.name == "probe"


def test_damaged_definitions_say_so_every_time(tmp_path):
    decoders = Decoders(tmp_path / "run.bag", [("my_pkg/msg/Bad", "msg", "flot64 [[[ x\n")], ros1=True)
    decode = decoders.decoder("my_pkg/msg/Bad")
    for _ in range(2):
        with pytest.raises(LogFormatError, match=r"cannot read the message definitions of .*run.bag"):
            decode(b"\x00" * 8)

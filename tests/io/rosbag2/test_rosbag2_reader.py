"""ROS 2 bags: one way in for a folder or a bare .db3; storages read directly when they can be."""

from __future__ import annotations

import numpy as np
import pytest

from stiffcli.io import open_message_log
from stiffcli.io.messages.payloads import Payloads
from stiffcli.io.rosbag2 import reader as rosbag2_reader
from stiffcli.io.rosbag2.storages import STORAGES
from tests.message_logs import ROS2, T0_NS, TS_NS, float64, write_rosbag2
from tests.raw_references import agrees_with, anyreader_reference, raw_messages

N = 40


def _bag(tmp_path, storage="sqlite3"):
    msgs = [(T0_NS + k * TS_NS, float64(ROS2, float(k))) for k in range(N)]
    return write_rosbag2(tmp_path / "bag", {"/u": ("std_msgs/msg/Float64", msgs)}, storage=storage)


def test_the_storage_table_names_sqlite3_and_mcap():
    assert sorted(STORAGES) == ["mcap", "sqlite3"]


def test_a_bare_db3_reads_directly_as_its_folder_does(tmp_path, monkeypatch):
    folder = _bag(tmp_path)
    (db3,) = folder.glob("*.db3")
    monkeypatch.setattr(rosbag2_reader, "_through_rosbags", None)  # the fallback must not be taken
    from_folder = open_message_log(folder)
    from_file = open_message_log(db3)
    assert from_file.topics == from_folder.topics and from_file.topics["/u"].count == N
    a, b = from_folder.load({"/u"})["/u"], from_file.load({"/u"})["/u"]
    assert isinstance(b.payloads, Payloads) and list(a.payloads) == list(b.payloads)
    assert np.array_equal(a.log_ns, b.log_ns)


def test_metadata_yaml_is_read_once_per_content(tmp_path):
    folder = _bag(tmp_path, storage="mcap")
    rosbag2_reader._yaml.cache_clear()
    for _ in range(3):
        open_message_log(folder).load({"/u"})
    info = rosbag2_reader._yaml.cache_info()
    assert info.misses == 1 and info.hits == 2


def test_an_unknown_storage_goes_through_rosbags(tmp_path, monkeypatch):
    folder = _bag(tmp_path)
    calls = []
    real = rosbag2_reader._through_rosbags
    monkeypatch.setattr(rosbag2_reader, "STORAGES", {"mcap": STORAGES["mcap"]})  # as if sqlite3 were unknown
    monkeypatch.setattr(rosbag2_reader, "_through_rosbags", lambda path: calls.append(path) or real(path))
    data = open_message_log(folder).load({"/u"})["/u"]
    assert calls == [folder]
    assert [m.data for m in data.messages()] == [float(k) for k in range(N)]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_raw_ros2_bag_reading_equals_rosbags(tmp_path, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer

    rows = raw_messages(ROS2, np.random.default_rng(13))
    if storage == "sqlite3":  # equal time stamps: the sqlite3 order is (timestamp, id), as rosbags reads it
        rows = [(t - t % 3 if topic == "/cmd" else t, topic, m, msg) for t, topic, m, msg in rows]
    path = tmp_path / "raw"
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for log_ns, topic, msgtype, msg in rows:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ROS2)
            writer.write(conns[topic], log_ns, bytes(ROS2.serialize_cdr(msg, msgtype)))
    types = {topic: msgtype for _, topic, msgtype, _ in rows}
    expected = anyreader_reference(path, False)
    if storage == "mcap":  # the mcap storage goes through stiffcli's MCAP path: log time order
        expected = {t: sorted(r, key=lambda x: x[0]) for t, r in expected.items()}
    agrees_with(open_message_log(path), expected, lambda data, t: ROS2.deserialize_cdr(data, types[t]))


def _zstd_bag(path, mode, rows):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer

    writer = Writer(path, version=9)
    writer.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for log_ns, topic, msgtype, msg in rows:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ROS2)
            writer.write(conns[topic], log_ns, bytes(ROS2.serialize_cdr(msg, msgtype)))
    return path


@pytest.mark.parametrize(("mode", "direct"), [("MESSAGE", True), ("FILE", False)])
def test_compressed_ros2_bag_agrees_with_rosbags(tmp_path, monkeypatch, mode, direct):
    """A bag compressed per message is read directly, each message inflated within its bound; one
    compressed as whole files goes through rosbags' loop; both to rosbags' result."""
    calls = []
    real = rosbag2_reader._through_rosbags
    monkeypatch.setattr(rosbag2_reader, "_through_rosbags", lambda path: calls.append(path) or real(path))
    rows = raw_messages(ROS2, np.random.default_rng(14))
    path = _zstd_bag(tmp_path / "zstd", mode, rows)
    types = {topic: msgtype for _, topic, msgtype, _ in rows}
    expected = anyreader_reference(path, False)
    agrees_with(open_message_log(path), expected, lambda data, t: ROS2.deserialize_cdr(data, types[t]))
    assert (calls == []) == direct

"""Logs that stiffcli did not write: public recordings (tests/fixtures/README.md names them) and
synthetic logs with the same traits."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from stiffcli.io import LogOptions, open_message_log
from tests.cli_helpers import invoke, ok
from tests.message_logs import ROS1, ROS2, T0_NS, TS_NS, header, joint_state, write_rosbag1

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
# a folder holding the full public files (fake_joint_state.bag, ...), when they are at hand
FOREIGN = Path(os.environ.get("STIFFCLI_FOREIGN_FILES", "")) if os.environ.get("STIFFCLI_FOREIGN_FILES") else None


def _foreign(name: str) -> Path:
    """A full public file from STIFFCLI_FOREIGN_FILES; the test is skipped without it."""
    path = FOREIGN / name if FOREIGN else None
    if path is None or not path.is_file():
        pytest.skip(f"{name} (tests/fixtures/README.md) is not at hand; set STIFFCLI_FOREIGN_FILES to its folder")
    return path


def _pad_before_index(path: Path, n: int) -> None:
    """Insert ``n`` zero bytes before a ROS 1 bag's index and move ``index_pos`` past them, as
    PlotJuggler's fake_joint_state.bag has them."""
    buf = bytearray(path.read_bytes())
    at = buf.index(b"index_pos=") + len(b"index_pos=")
    (index_pos,) = struct.unpack_from("<Q", buf, at)
    struct.pack_into("<Q", buf, at, index_pos + n)
    path.write_bytes(bytes(buf[:index_pos]) + bytes(n) + bytes(buf[index_pos:]))


def _joint_bag(path: Path, n: int = 50) -> Path:
    msgs = [
        (T0_NS + k * TS_NS, joint_state(ROS1, T0_NS + k * TS_NS, ["j1", "j2"], [k * 0.1, -k * 0.2], [1.0, 2.0]))
        for k in range(n)
    ]
    return write_rosbag1(path, {"/joint_states": ("sensor_msgs/msg/JointState", msgs)})


@pytest.mark.parametrize("padding", [1, 8, 49])
def test_ros1_bag_with_zero_padding_before_its_index_is_read(tmp_path, padding):
    from rosbags.rosbag1 import Reader

    path = _joint_bag(tmp_path / "padded.bag")
    _pad_before_index(path, padding)
    with Reader(path) as reader:  # the library reads it
        assert reader.message_count == 50
    data = open_message_log(path).load({"/joint_states"})["/joint_states"]
    assert len(data.payloads) == 50
    assert np.array_equal(data.log_ns, T0_NS + np.arange(50) * TS_NS)
    out = ok(invoke("inspect", path)).output
    assert "/joint_states.position[j2]" in out


def test_ros1_bag_with_nonzero_bytes_before_its_index_is_still_refused(tmp_path):
    path = _joint_bag(tmp_path / "bad.bag")
    _pad_before_index(path, 49)
    buf = bytearray(path.read_bytes())
    (index_pos,) = struct.unpack_from("<Q", buf, buf.index(b"index_pos=") + 10)
    buf[index_pos - 3] = 7  # not padding: a damaged record
    path.write_bytes(bytes(buf))
    from tests.cli_helpers import one_line_error

    one_line_error(invoke("inspect", path), "cannot read", "as a ROS 1 bag")


def test_plotjuggler_fake_joint_state_bag_gives_every_message():
    path = _foreign("fake_joint_state.bag")
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        expected = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    mlog = open_message_log(path)
    data = mlog.load(set(mlog.topics))
    assert len(expected) == 2725
    got = [(name, int(t), bytes(p)) for name, d in data.items() for t, p in zip(d.log_ns, d.payloads, strict=True)]
    assert sorted(got) == sorted(expected)


# --- topics without a leading slash (PlotJuggler's out.bag, data_tamer's MCAP samples) ------------

OUT_BAG = FIXTURES / "plotjuggler_out.bag"  # one topic, 'rosout' (rosgraph_msgs/Log)


@pytest.mark.parametrize("spelling", ["rosout.level", "/rosout.level"])
def test_a_topic_without_leading_slash_maps_with_either_spelling(spelling):
    from stiffcli.io import read_log

    log = read_log(OUT_BAG, {"force": spelling}, LogOptions(resample=True))
    expected = [m.level for m in _rosbags_messages(OUT_BAG, "rosout")]
    assert log.sources["force"] == "rosout.level"
    assert sorted(np.unique(log.signals["force"]).tolist()) == sorted(set(float(v) for v in expected))
    out = ok(invoke("inspect", OUT_BAG, "--signal", f"force={spelling}")).output
    assert "force             = rosout.level" in out


def test_a_slash_topic_maps_when_written_without_it(tmp_path):
    from stiffcli.io import read_log

    path = _joint_bag(tmp_path / "js.bag")
    log = read_log(path, {"force": "joint_states.effort[j2]"})
    assert log.sources["force"] == "/joint_states.effort[j2]"
    assert np.array_equal(log.signals["force"], np.full(50, 2.0))


def _rosbags_messages(path: Path, topic: str) -> list:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]


def test_slashless_topics_map_automatically_and_name_their_axes(tmp_path):
    from tests.message_logs import float64, wrench_stamped, write_mcap

    ns = [T0_NS + k * TS_NS for k in range(30)]
    path = write_mcap(
        tmp_path / "tamer.mcap",
        {
            "wrench": (
                "geometry_msgs/msg/WrenchStamped",
                [(t, wrench_stamped(ROS2, t, (0, 0, k))) for k, t in enumerate(ns)],
            )
        },
    )
    out = ok(invoke("inspect", path)).output
    assert "force             = wrench.wrench.force.z" in out
    only_x = write_mcap(
        tmp_path / "x.mcap", {"arm/force_x": ("std_msgs/msg/Float64", [(t, float64(ROS2, 1.0)) for t in ns])}
    )
    assert "axes in the log: x" in ok(invoke("inspect", only_x)).output
    bare_x = write_mcap(
        tmp_path / "bx.mcap", {"force_x": ("std_msgs/msg/Float64", [(t, float64(ROS2, 1.0)) for t in ns])}
    )
    assert "axes in the log: x" in ok(invoke("inspect", bare_x)).output


# --- Git LFS pointers (a clone without 'git lfs pull', as of foxglove/mcap's testdata/) -------------

LFS_POINTER = (
    "version https://git-lfs.github.com/spec/v1\n"
    "oid sha256:4d7a214614ab2935c943f9e0ff69d22eadbb8f32b1258daaa5e2ca24d17e2393\n"
    "size 26430\n"
)


@pytest.mark.parametrize("name", ["run.mcap", "run.csv", "run.bag", "run.db3"])
@pytest.mark.parametrize("command", ["estimate", "inspect"])
def test_a_git_lfs_pointer_is_named(tmp_path, name, command):
    from tests.cli_helpers import one_line_error

    path = tmp_path / name
    path.write_text(LFS_POINTER)
    extra = ("-o", tmp_path / "out") if command == "estimate" else ()
    one_line_error(invoke(command, path, *extra), f"{path} is a Git LFS pointer", "26430 bytes", "git lfs pull")
    assert not (tmp_path / "out").exists()


def test_a_ros2_bag_whose_storage_file_is_a_git_lfs_pointer_is_named(tmp_path):
    from tests.cli_helpers import one_line_error

    bag = tmp_path / "sim_bag"
    ok(invoke("simulate", bag, "--format", "rosbag2", "--storage", "mcap", "--duration", "0.3"))
    storage = next(bag.glob("*.mcap"))
    storage.write_text(LFS_POINTER)
    one_line_error(invoke("inspect", bag), "Git LFS pointer", "git lfs pull")


# --- message constants are not fields ------------------------------------------------------------


def _fix_bag(path: Path, n: int = 20) -> Path:
    T = ROS1.types
    msgs = []
    for k in range(n):
        t = T0_NS + k * TS_NS
        status = T["sensor_msgs/msg/NavSatStatus"](status=1, service=1)
        fix = T["sensor_msgs/msg/NavSatFix"](
            header=header(ROS1, t, "gps"),
            status=status,
            latitude=48.0 + k * 1e-6,
            longitude=11.0,
            altitude=500.0,
            position_covariance=np.zeros(9),
            position_covariance_type=0,
        )
        msgs.append((t, fix))
    return write_rosbag1(path, {"/fix": ("sensor_msgs/msg/NavSatFix", msgs)})


@pytest.mark.parametrize(
    ("log", "constant", "field"),
    [("out", "rosout.DEBUG", "rosout.level"), ("fix", "/fix.status.STATUS_FIX", "/fix.status.status")],
)
def test_message_constants_are_neither_listed_nor_mapped(tmp_path, log, constant, field):
    from tests.cli_helpers import one_line_error

    path = OUT_BAG if log == "out" else _fix_bag(tmp_path / "fix.bag")
    out = ok(invoke("inspect", path)).output
    listed = [line.strip() for line in out.splitlines()]
    assert field in listed
    assert constant not in listed
    assert not any(line.split(".")[-1].isupper() for line in listed if line.startswith(("rosout.", "/fix.")))
    name = constant.rsplit(".", 1)[1]
    bad = invoke("estimate", path, "--signal", f"force={constant}", "-o", tmp_path / "out")
    one_line_error(bad, f"has no field {name!r}", field.split(".", 1)[1])


# --- ros2/rosbag2's topics_and_services.mcap: service events, topics without messages -------------

SERVICES = FIXTURES / "rosbag2_topics_and_services.mcap"


def test_every_topic_of_a_service_event_mcap_has_fields_or_a_reason():
    from stiffcli.app.inspect import inspect_log

    info = inspect_log(SERVICES)
    assert len(info.topics) == 5
    for topic in info.topics:
        assert topic.numeric_fields or topic.problem, topic
        assert not (topic.numeric_fields and topic.problem), topic
    by_name = {t.topic: t for t in info.topics}
    events = by_name["/add_two_ints/_service_event"].numeric_fields
    # requests and responses are different messages of one topic: both are listed
    assert "/add_two_ints/_service_event.request[0].a" in events
    assert "/add_two_ints/_service_event.response[0].sum" in events
    assert not [f for f in events if f.rsplit(".", 1)[-1].isupper()]  # REQUEST_SENT etc. are constants
    assert by_name["/rosout"].problem == "no messages recorded"
    out = ok(invoke("inspect", SERVICES)).output
    assert "  /rosout: none listed, no messages recorded" in out
    assert "Traceback" not in out
    ok(invoke("inspect", SERVICES, "--json"))


# --- a ROS 2 bag opened as its folder and as its storage file ------------------------------------


@pytest.mark.parametrize(("storage", "suffix"), [("mcap", "mcap"), ("sqlite3", "db3")])
@pytest.mark.parametrize("axis", ["z", "x"])
def test_a_ros2_bag_lists_the_same_topics_and_fields_as_folder_and_as_file(tmp_path, storage, suffix, axis):
    from stiffcli.app.inspect import inspect_log

    bag = tmp_path / "run"
    args = ("--format", "rosbag2", "--storage", storage, "--axis", axis, "--duration", "0.3", "--seed", "3")
    ok(invoke("simulate", bag, *args))
    folder, file = inspect_log(bag), inspect_log(next(bag.glob(f"*.{suffix}")))
    assert [t.topic for t in folder.topics] == [t.topic for t in file.topics]
    assert len(folder.topics) >= 5
    for a, b in zip(folder.topics, file.topics, strict=True):
        assert a == b
    assert (folder.messages, folder.duration_s, folder.start_ns) == (file.messages, file.duration_s, file.start_ns)
    assert folder.signal_map == file.signal_map


def test_rosbag2s_own_mcap_lists_the_same_fields_as_its_bag_folder(tmp_path):
    """The bag folder is rebuilt from the metadata.yaml that rosbag2 keeps in the file's last
    'rosbag2' metadata record."""
    from mcap.reader import make_reader

    from stiffcli.app.inspect import inspect_log

    with open(SERVICES, "rb") as fh:
        text = [m.metadata["serialized_metadata"] for m in make_reader(fh).iter_metadata() if m.name == "rosbag2"][-1]
    bag = tmp_path / "services"
    bag.mkdir()
    (bag / "abc_0.mcap").write_bytes(SERVICES.read_bytes())
    body = "".join(f"  {line}\n" for line in text.splitlines())
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n" + body)
    folder, file = inspect_log(bag), inspect_log(SERVICES)
    assert folder.format == "rosbag2-folder"
    assert folder.topics == file.topics
    assert folder.messages == file.messages == 13


# --- a ROS 2 bag's .db3 with compressed messages, without its metadata.yaml -----------------------


def _compressed_bag(path: Path, mode: str) -> Path:
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    from tests.message_logs import wrench_stamped

    writer = Writer(path, version=8)
    writer.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/ft", "geometry_msgs/msg/WrenchStamped", typestore=ROS2)
        for k in range(50):
            msg = wrench_stamped(ROS2, T0_NS + k * TS_NS, (0.0, 0.0, -1.0 - k))
            writer.write(conn, T0_NS + k * TS_NS, bytes(ROS2.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")))
    return path


@pytest.mark.parametrize("command", ["inspect", "estimate"])
def test_a_db3_with_compressed_messages_needs_its_metadata(tmp_path, command):
    from tests.cli_helpers import one_line_error

    bag = _compressed_bag(tmp_path / "bag", "MESSAGE")
    assert "/ft.wrench.force.z" in ok(invoke("inspect", bag)).output  # the folder reads
    alone = tmp_path / "alone.db3"
    alone.write_bytes(next(bag.glob("*.db3")).read_bytes())
    extra = ("-o", tmp_path / "out", "--resample") if command == "estimate" else ()
    one_line_error(
        invoke(command, alone, *extra), str(alone), "zstd", "metadata.yaml is needed to know its compression"
    )


def test_a_file_compressed_storage_is_named_as_an_archive(tmp_path):
    from tests.cli_helpers import one_line_error

    bag = _compressed_bag(tmp_path / "bag", "FILE")
    storage = next(bag.glob("*.zstd"))
    one_line_error(invoke("inspect", storage), f"{storage} is a zstd archive, not a log")


# --- irregular stamps: inspect shows them; summary.json keeps them after --resample ---------------


def _palpation_stamps(n: int = 300, seed: int = 5) -> np.ndarray:
    """66 Hz-like stamps [s]: periods of 14-20 ms, and three gaps of 80 ms."""
    dt = np.random.default_rng(seed).uniform(0.014, 0.020, size=n - 1)
    dt[[40, 150, 260]] = 0.080
    return 100.0 + np.concatenate([[0.0], np.cumsum(dt)])


def _expected_stamps(t: np.ndarray) -> dict:
    dt = np.diff(t)
    gaps = dt > 1.5 * np.median(dt)
    return {
        "period_min_s": float(dt.min()),
        "period_median_s": float(np.median(dt)),
        "period_max_s": float(dt.max()),
        "gaps": int(gaps.sum()),
        "largest_gap_s": float(dt[gaps].max()),
    }


def test_stamp_statistics_of_irregular_stamps():
    from stiffcli.io.timebase import stamp_statistics

    t = _palpation_stamps()
    got = stamp_statistics(t)
    want = _expected_stamps(t)
    assert want["gaps"] == 3 and want["largest_gap_s"] == pytest.approx(0.080)
    for key, value in want.items():
        assert getattr(got, key) == pytest.approx(value, rel=1e-12), key
    assert got.samples == t.shape[0]
    regular = stamp_statistics(np.arange(100) * 0.0012)
    assert regular.gaps == 0 and regular.largest_gap_s is None


def _irregular_csv(path: Path) -> Path:
    t = _palpation_stamps()
    f = -2.0 - np.sin(2 * np.pi * 0.5 * (t - t[0]))
    rows = ["t,force,command"] + [f"{a:.6f},{b:.6f},{-3.0:.6f}" for a, b in zip(t, f, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_inspect_reports_irregular_periods_and_gaps(tmp_path):
    import json

    from tests.message_logs import wrench_stamped, write_mcap

    t = _palpation_stamps()
    ns = (t * 1e9).astype(np.int64)
    mcap = write_mcap(
        tmp_path / "palp.mcap",
        {"/ft": ("geometry_msgs/msg/WrenchStamped", [(int(s), wrench_stamped(ROS2, int(s))) for s in ns])},
    )
    csv = _irregular_csv(tmp_path / "palp.csv")
    want = _expected_stamps(np.round(t, 6))
    for path in (mcap, csv):
        info = json.loads(ok(invoke("inspect", path, "--json")).output)
        stamps = info["topics"][0]["periods"] if path == mcap else info["periods"]
        for key, value in want.items():
            assert stamps[key] == pytest.approx(value, rel=1e-6, abs=2e-9), (path.suffix, key)
        text = ok(invoke("inspect", path)).output
        ms = " / ".join(f"{want[f'period_{k}_s'] * 1e3:.3g}" for k in ("min", "median", "max")) + " ms"
        assert ms in text, text
        assert "3 gaps over 1.5 x the median, the largest 80 ms" in text, text


def test_summary_json_keeps_the_stamps_from_before_resampling(tmp_path):
    import json

    csv = _irregular_csv(tmp_path / "palp.csv")
    ok(invoke("estimate", csv, "--resample", "--no-plots", "-o", tmp_path / "out"))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    want = _expected_stamps(np.round(_palpation_stamps(), 6))
    assert summary["stamps"]["resampled"] is True
    assert summary["stamps"]["samples"] == 300
    for key, value in want.items():
        assert summary["stamps"][key] == pytest.approx(value, rel=1e-6), key
    assert summary["time"]["median_period_s"] == pytest.approx(0.0012)  # the grid the estimators saw


# --- no fixture makes any command print a traceback ----------------------------------------------


@pytest.mark.parametrize("fixture", sorted(p.name for p in FIXTURES.iterdir() if p.suffix in (".bag", ".mcap")))
@pytest.mark.parametrize(
    "args", [("inspect",), ("inspect", "--json"), ("estimate",), ("estimate", "-e", "rls", "--resample")]
)
def test_no_fixture_gives_a_traceback(tmp_path, fixture, args):
    result = invoke(*args, FIXTURES / fixture, *(("-o", tmp_path / "out") if args[0] == "estimate" else ()))
    assert "Traceback" not in result.output
    if result.exit_code:
        assert result.exit_code == 1 and isinstance(result.exception, SystemExit), result.exception
        assert len(result.stderr.splitlines()) == 1 and result.stderr.startswith("Error: "), result.stderr

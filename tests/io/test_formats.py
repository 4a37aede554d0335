"""MCAP files, ROS 1 bags and ROS 2 bags (sqlite3 and mcap storage): writer -> reader round trips and
clear errors on bad input (the raw readers against the libraries' readers: tests/io/mcap,
tests/io/rosbag1, tests/io/rosbag2).

One simulated run is written in all five formats by ``simulate_to_file``; every format must read back
to the very arrays the simulator produced and give byte-identical estimates. Logs recorded by other
programs (other topic names, JSON channels, custom message types) are built with the formats' own
writers in tmp_path.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.errors import LogFormatError, MissingSignalError
from stiffcli.io import LogOptions, csv_text, open_message_log, read_log, sniff
from stiffcli.sim import ScenarioOptions, build_scenario
from tests.cli_helpers import invoke, ok, one_line_error
from tests.message_logs import (
    ROS1,
    ROS2,
    SIM_KS,
    SIM_KSN,
    SIMULATED_FORMATS,
    T0_NS,
    TS_NS,
    float64,
    multiarray,
    simulate_all_formats,
    wrench_stamped,
    write_mcap,
    write_rosbag1,
    write_rosbag2,
)

KS, KSN = SIM_KS, SIM_KSN
WRENCH, FLOAT64, ARRAY = "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray"
FORMATS = SIMULATED_FORMATS


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """One noisy step run (seeded), written in all five formats."""
    root = tmp_path_factory.mktemp("formats")
    paths, result = simulate_all_formats(root)
    return root, paths, result


@pytest.fixture(scope="module")
def estimated(simulated, tmp_path_factory):
    """`stiffcli estimate LOG -e coba --no-plots` (coba: it uses the log's model) on each of the five."""
    _, paths, _ = simulated
    root = tmp_path_factory.mktemp("estimates")
    outs = {}
    for stem, path in paths.items():
        outs[stem] = root / stem
        ok(invoke("estimate", path, "-e", "coba", "-o", outs[stem], "--no-plots"))
    return outs


@pytest.mark.parametrize("stem", list(FORMATS))
def test_every_format_reads_back_the_simulated_arrays(simulated, stem):
    _, paths, result = simulated
    log = read_log(paths[stem])
    assert np.array_equal(log.t, result.t)
    assert sorted(log.signals) == sorted(result.signals)
    for name, values in result.signals.items():
        assert np.array_equal(log.signals[name], values), name
    if stem != "run_csv":
        assert log.sources["t"] == "/ft_sensor/wrench (header stamps)"
        assert log.sources["force"] == "/ft_sensor/wrench.wrench.force.z"
        assert all(timing["dropped"] == 0 for timing in log.timing.values())


@pytest.mark.parametrize(("stem", "kind"), [("run_mcap", "mcap"), ("run_bag", "rosbag1"), ("run_db3", "rosbag2")])
def test_message_logs_use_the_fast_decoders(simulated, stem, kind):
    _, paths, _ = simulated
    mlog = open_message_log(paths[stem])
    assert mlog.kind == kind
    data = mlog.load(set(mlog.topics))
    assert data and all(topic.fixed is not None for topic in data.values())  # every topic is a fast type


def test_sniffed_kinds(simulated):
    _, paths, _ = simulated
    assert [sniff(paths[s]) for s in FORMATS] == ["csv", "mcap", "rosbag1", "rosbag2-folder", "rosbag2-folder"]
    assert sniff(paths["run_db3"] / "run_db3.db3") == "sqlite"


def test_mcap_carries_the_model_and_no_sidecar_is_written(simulated):
    root, paths, _ = simulated
    assert sorted(p.name for p in root.glob("*.toml")) == [
        "run_bag.toml",
        "run_csv.toml",
        "run_db3.toml",
        "run_r2mcap.toml",
    ]
    meta = open_message_log(paths["run_mcap"]).meta
    assert meta["model"]["nominal_stiffness"] == KSN
    assert meta["simulate"]["noise_std"] == 0.04 and meta["simulate"]["seed"] == 7
    log = read_log(paths["run_mcap"])
    assert log.meta == meta and log.meta_sources == (f"{paths['run_mcap']} (metadata record)",)
    assert not any("model parameters" in n for n in log.notes)  # the pipeline names where the model came from
    assert any("model parameters" in n and "metadata" in n for n in estimate_log(paths["run_mcap"]).axes[0].log.notes)


def test_estimates_are_byte_identical_across_formats(estimated):
    ref = (estimated["run_csv"] / "estimates.csv").read_bytes()
    for stem, out in estimated.items():
        assert (out / "estimates.csv").read_bytes() == ref, stem
    assert sorted(p.name for p in estimated["run_mcap"].iterdir()) == ["estimates.csv", "summary.json"]


@pytest.mark.parametrize("stem", list(FORMATS))
def test_estimate_uses_the_logs_model(estimated, stem):
    summary = json.loads((estimated[stem] / "summary.json").read_text())
    assert summary["config"]["model"]["nominal_stiffness"] == KSN
    assert summary["samples"] == 501 and summary["time"]["rate_hz"] == pytest.approx(1 / 0.0012)
    final = summary["estimators"]["coba"]["final"]
    assert abs(final - KS) < 0.05 * KS  # K_s = 2 K_sn is found, from the log's K_sn
    if stem == "run_mcap":  # from the metadata record, not a file
        assert not any(source.endswith(".toml") for source in summary["config_sources"])
        assert any("model parameters" in n and "metadata" in n for n in summary["notes"])
    else:  # the sidecar written beside the log
        assert len(summary["config_sources"]) == 1 and summary["config_sources"][0].endswith(f"{stem}.toml")


def test_mcap_metadata_yields_to_a_sidecar(simulated, tmp_path):
    """A sidecar beside an MCAP file is the user's word; it wins over the metadata record."""
    _, paths, _ = simulated
    log = tmp_path / "copy.mcap"
    log.write_bytes(paths["run_mcap"].read_bytes())
    (tmp_path / "copy.toml").write_text("[model]\nnominal_stiffness = 1234.0\n")
    out = tmp_path / "out"
    ok(invoke("estimate", log, "-o", out, "--no-plots"))
    assert json.loads((out / "summary.json").read_text())["config"]["model"]["nominal_stiffness"] == 1234.0


# --- a bag with its own topic names ----------------------------------------------------------------


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    """A recorded-elsewhere ROS 2 bag: force on x of /robot/ft/wrench, the command in /ctrl/u.data[1],
    and the same data as a CSV."""
    root = tmp_path_factory.mktemp("robot")
    config = build_scenario(
        "step", ScenarioOptions(ks=2000.0, ksn=1000.0, duration=0.5, steps=((0.1, -5.0),), noise_std=0.04, seed=3)
    )
    from stiffcli.sim import simulate

    res = simulate(config)
    S = res.signals
    t_ns = T0_NS + np.arange(res.t.shape[0], dtype=np.int64) * TS_NS
    topics = {
        "/robot/ft/wrench": (
            WRENCH,
            [(t + 100_000, wrench_stamped(ROS2, t, (S["force"][k], 0.5, -1.0))) for k, t in enumerate(t_ns)],
        ),
        "/ctrl/u": (ARRAY, [(t + 300_000, multiarray(ROS2, [0.1, S["command"][k], -0.1])) for k, t in enumerate(t_ns)]),
        "/ctrl/f_ref": (FLOAT64, [(t + 300_000, float64(ROS2, S["reference"][k])) for k, t in enumerate(t_ns)]),
    }
    bag = write_rosbag2(root / "robot", topics)
    csv = root / "robot_csv.csv"
    csv.write_text(csv_text(res.t, {"force": S["force"], "command": S["command"]}))
    model = root / "model.toml"
    model.write_text("[model]\nnominal_stiffness = 1000.0\n")
    return bag, csv, model


ROBOT_MAP = ["--signal", "force=/robot/ft/wrench.wrench.force.x", "--signal", "command=/ctrl/u.data[1]"]


def test_other_topic_names_work_with_signal_lines_alone(robot, tmp_path):
    bag, csv, model = robot
    ok(invoke("estimate", bag, *ROBOT_MAP, "-e", "coba", "-c", model, "-o", tmp_path / "bag", "--no-plots"))
    ok(invoke("estimate", csv, "-e", "coba", "-c", model, "-o", tmp_path / "csv", "--no-plots"))
    assert (tmp_path / "bag" / "estimates.csv").read_bytes() == (tmp_path / "csv" / "estimates.csv").read_bytes()
    summary = json.loads((tmp_path / "bag" / "summary.json").read_text())
    assert summary["signals"]["command"] == "/ctrl/u.data[1]"
    assert summary["signals"]["force"] == "/robot/ft/wrench.wrench.force.x"
    assert summary["topics"]["command"]["median_lag_after_force_s"] == pytest.approx(0.0003, abs=1e-12)


def test_other_topic_names_without_a_map_fail_with_a_signal_hint(robot, tmp_path):
    bag, _, _ = robot
    out = tmp_path / "out"
    one_line_error(invoke("estimate", bag, "-e", "coba", "-o", out, "--no-plots"), "'command'", "--signal command=")
    assert not out.exists()


def test_other_topic_names_without_a_map_list_the_topics(robot, tmp_path):
    bag, _, _ = robot
    line = one_line_error(invoke("estimate", bag, "-e", "coba", "-o", tmp_path / "out", "--no-plots"))
    assert "/ctrl/u" in line and "/ctrl/f_ref" in line


# --- JSON channels, ROS 1 channels and files without a summary in MCAP ---------------------------


def _json_mcap(path: Path, n=30, seed=1):
    from mcap.writer import Writer

    rng = np.random.default_rng(seed)
    f, u = rng.normal(size=n), rng.normal(size=n)
    header_ns = T0_NS + np.arange(n, dtype=np.int64) * TS_NS
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="stiffcli-tests")
        schema = {"type": "object", "properties": {"data": {"type": "number"}}}
        s_force = w.register_schema("Force", "jsonschema", json.dumps(schema).encode())
        s_cmd = w.register_schema("Command", "jsonschema", json.dumps(schema).encode())
        c_force = w.register_channel("/force", "json", s_force)
        c_cmd = w.register_channel("/command", "json", s_cmd)
        for k, t in enumerate(header_ns.tolist()):
            sec, nsec = divmod(t, 1_000_000_000)
            force = {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "ft"}, "data": f[k]}
            log_ns = t + 200_000 + 1_000 * (k % 3)  # log times: later, and a little irregular
            w.add_message(c_force, log_time=log_ns, publish_time=log_ns, data=json.dumps(force).encode())
            w.add_message(
                c_cmd, log_time=t + 300_000, publish_time=t + 300_000, data=json.dumps({"data": u[k]}).encode()
            )
        w.finish()
    return f, u, header_ns


def test_json_channels_read_values_and_header_stamps(tmp_path):
    path = tmp_path / "json.mcap"
    f, u, header_ns = _json_mcap(path)
    log = read_log(path, {"force": "/force.data", "command": "/command.data"})
    assert np.array_equal(log.signals["force"], f) and np.array_equal(log.signals["command"], u)
    assert log.sources["t"] == "/force (header stamps)"
    assert np.array_equal(log.t, (header_ns - header_ns[0]) / 1e9)
    by_log = read_log(path, {"force": "/force.data"}, LogOptions(time="log"))
    assert not np.array_equal(by_log.t, log.t)  # the log times are the irregular ones
    mlog = open_message_log(path)
    assert {t.encoding for t in mlog.topics.values()} == {"json"}
    assert mlog.topics["/force"].msgtype == "Force" and mlog.topics["/force"].count == 30


def test_json_channel_missing_field_names_it(tmp_path):
    path = tmp_path / "json.mcap"
    _json_mcap(path)
    with pytest.raises(
        MissingSignalError, match=r"/force \(Force\) has no field 'nope'; numeric fields: header\.stamp\.sec"
    ):
        read_log(path, {"force": "/force.nope"})


def test_json_channels_through_the_cli(tmp_path):
    path = tmp_path / "json.mcap"
    _json_mcap(path)
    out = tmp_path / "out"
    ok(
        invoke(
            "estimate",
            path,
            "--signal",
            "force=/force.data",
            "--signal",
            "command=/command.data",
            "-o",
            out,
            "--no-plots",
        )
    )
    assert json.loads((out / "summary.json").read_text())["samples"] == 30


def _plain_topics(store, n=25, seed=2):
    rng = np.random.default_rng(seed)
    f, u = rng.normal(size=n), rng.normal(size=n)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * TS_NS
    return (
        f,
        u,
        {
            "/ft": (
                WRENCH,
                [(t + 100_000, wrench_stamped(store, t, (0.0, 0.0, f[k]), seq=k)) for k, t in enumerate(t_ns)],
            ),
            "/force_controller/command": (FLOAT64, [(t + 300_000, float64(store, u[k])) for k, t in enumerate(t_ns)]),
        },
    )


@pytest.mark.parametrize(
    "variant",
    ["mcap", "mcap-ros1", "mcap-uncompressed", "mcap-no-summary", "rosbag1", "rosbag2", "rosbag2-mcap"],
)
def test_hand_written_logs_read_back(tmp_path, variant):
    ros1 = variant in ("mcap-ros1", "rosbag1")
    f, u, topics = _plain_topics(ROS1 if ros1 else ROS2)
    if variant == "rosbag1":
        path = write_rosbag1(tmp_path / "x.bag", topics)
    elif variant.startswith("rosbag2"):
        path = write_rosbag2(tmp_path / "x", topics, storage="mcap" if variant.endswith("mcap") else "sqlite3")
    else:
        path = write_mcap(
            tmp_path / "x.mcap",
            topics,
            ros1=ros1,
            compress=variant != "mcap-uncompressed",
            statistics=variant != "mcap-no-summary",
        )
    log = read_log(path)
    assert np.array_equal(log.signals["force"], f) and np.array_equal(log.signals["command"], u)
    assert np.array_equal(log.t, np.arange(25) * TS_NS / 1e9)
    mlog = open_message_log(path)
    assert mlog.topics["/ft"].encoding == ("ros1" if ros1 else "cdr")
    assert mlog.topics["/ft"].msgtype == WRENCH  # ROS 1 names are normalised
    assert mlog.topics["/ft"].count == 25


def test_ros1_topic_with_two_publishers(tmp_path):
    """A ROS 1 bag has one connection per publisher: a topic's messages come from all of them."""
    from rosbags.rosbag1 import Writer

    f, u, topics = _plain_topics(ROS1, n=30)
    path = tmp_path / "two_pubs.bag"
    with Writer(path) as writer:
        ft = writer.add_connection("/ft", WRENCH, typestore=ROS1)
        cmd_a = writer.add_connection("/force_controller/command", FLOAT64, typestore=ROS1, callerid="/ctrl_a")
        cmd_b = writer.add_connection("/force_controller/command", FLOAT64, typestore=ROS1, callerid="/ctrl_b")
        for log_ns, msg in topics["/ft"][1]:
            writer.write(ft, log_ns, bytes(ROS1.serialize_ros1(msg, WRENCH)))
        for k, (log_ns, msg) in enumerate(topics["/force_controller/command"][1]):
            writer.write(cmd_a if k % 2 else cmd_b, log_ns, bytes(ROS1.serialize_ros1(msg, FLOAT64)))
    mlog = open_message_log(path)
    assert mlog.topics["/force_controller/command"].count == 30
    log = read_log(path)
    assert np.array_equal(log.signals["command"], u) and np.array_equal(log.signals["force"], f)


def test_mcap_written_by_mcap_ros2_reads_back(tmp_path):
    """mcap_ros2's writer has its own CDR serialiser: an independent check of the MCAP path."""
    from mcap_ros2.writer import Writer

    rng = np.random.default_rng(4)
    f = rng.normal(size=12)
    t_ns = T0_NS + np.arange(12) * TS_NS
    with open(tmp_path / "r2.mcap", "wb") as fh:
        w = Writer(fh)
        text, _ = ROS2.generate_msgdef(WRENCH, ros_version=2)
        s_wrench = w.register_msgdef(WRENCH, text)
        s_cmd = w.register_msgdef(FLOAT64, "float64 data")
        zero = {"x": 0.0, "y": 0.0, "z": 0.0}
        for k, t in enumerate(t_ns.tolist()):
            sec, nsec = divmod(t, 1_000_000_000)
            msg = {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "ft"},
                "wrench": {"force": {**zero, "y": float(f[k])}, "torque": zero},
            }
            w.write_message("/ft", s_wrench, msg, log_time=t + 100_000)
            w.write_message("/force_controller/command", s_cmd, {"data": float(k)}, log_time=t + 300_000)
        w.finish()
    log = read_log(tmp_path / "r2.mcap", options=LogOptions(axis="y"))
    assert np.array_equal(log.signals["force"], f)
    assert np.array_equal(log.signals["command"], np.arange(12.0))
    assert log.sources["force"] == "/ft.wrench.force.y"


# --- a custom message type --------------------------------------------------------------------------


SENSOR_MSG = "float64 load\nint32 count\nstring label\nfloat64[3] vec\n"


def _custom_bag(path: Path, n=30):
    """A ROS 2 bag with my_pkg/msg/Sensor, known only from the definition stored in the bag."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(SENSOR_MSG, "my_pkg/msg/Sensor"))
    Sensor = store.types["my_pkg/msg/Sensor"]
    rng = np.random.default_rng(6)
    load = rng.normal(size=n)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * TS_NS
    msgs = [
        (int(t), Sensor(load=float(load[k]), count=k, label="x" * (k % 3), vec=np.array([k, 2.0 * k, -k], dtype=float)))
        for k, t in enumerate(t_ns)
    ]
    cmds = [(int(t) + 300_000, float64(ROS2, 0.5 * k)) for k, t in enumerate(t_ns)]
    write_rosbag2(
        path, {"/sensor": ("my_pkg/msg/Sensor", msgs), "/force_controller/command": (FLOAT64, cmds)}, store=store
    )
    return load


def test_custom_type_is_decoded_from_the_definition_in_the_bag(tmp_path):
    """The generic decoder's type store registers the definition stored in the bag, and reads it."""
    load = _custom_bag(tmp_path / "custom")
    log = read_log(
        tmp_path / "custom", {"force": "/sensor.load", "position": "/sensor.vec[2]", "stiffness": "/sensor.count"}
    )
    assert np.array_equal(log.signals["force"], load)
    assert np.array_equal(log.signals["position"], -np.arange(30.0))
    assert np.array_equal(log.signals["stiffness"], np.arange(30.0))
    assert log.sources["t"] == "/sensor (log stamps)"  # no header: log times
    out = tmp_path / "out"
    ok(invoke("estimate", tmp_path / "custom", "--signal", "force=/sensor.load", "-o", out, "--no-plots"))
    assert json.loads((out / "summary.json").read_text())["samples"] == 30


def test_custom_type_missing_field_lists_the_numeric_fields(tmp_path):
    _custom_bag(tmp_path / "custom")
    out = tmp_path / "out"
    line = one_line_error(
        invoke("estimate", tmp_path / "custom", "--signal", "force=/sensor.nope", "-o", out, "--no-plots"),
        "/sensor.nope",
        "my_pkg/msg/Sensor",
        "numeric fields: load, count, vec[0], vec[1], vec[2]",
    )
    assert "label" not in line.split("numeric fields:")[1]  # a string is not offered
    assert not out.exists()
    with pytest.raises(MissingSignalError):
        read_log(tmp_path / "custom", {"force": "/sensor.nope"})


def test_missing_field_of_a_ros_message_is_named_plainly(tmp_path):
    _custom_bag(tmp_path / "custom")
    with pytest.raises(MissingSignalError) as info:
        read_log(tmp_path / "custom", {"force": "/sensor.nope"})
    assert "has no field 'nope';" in str(info.value)


# --- bad input: one clear error line, no traceback, no output ------------------------------------


def fails_cleanly(tmp_path, log, *args, parts=()):
    out = tmp_path / "out"
    line = one_line_error(invoke("estimate", log, *args, "-o", out, "--no-plots"), *parts)
    assert not out.exists()
    return line


def test_truncated_mcap(simulated, tmp_path):
    _, paths, _ = simulated
    data = paths["run_mcap"].read_bytes()
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[: int(len(data) * 0.6)])
    line = fails_cleanly(tmp_path, bad, parts=(str(bad), "MCAP"))
    assert "truncated" in line or "corrupt" in line


def test_truncated_mcap_without_summary_says_truncated(tmp_path):
    _, _, topics = _plain_topics(ROS2, n=200)
    path = write_mcap(tmp_path / "ns.mcap", topics, statistics=False)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(LogFormatError, match="truncated MCAP file"):
        read_log(path)


def _chunk_span(path: Path) -> tuple[int, int]:
    """Start and length of the first chunk's records (its compressed payload)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        index = make_reader(fh).get_summary().chunk_indexes[0]
    end = index.chunk_start_offset + index.chunk_length
    return end - index.compressed_size, index.compressed_size


def _flipped(src: Path, dst: Path, at: int, n: int = 8) -> Path:
    data = bytearray(src.read_bytes())
    for i in range(at, at + n):
        data[i] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def test_bit_flipped_mcap_header(simulated, tmp_path):
    _, paths, _ = simulated
    # the Header record: magic (8 bytes), opcode, length (8), then the profile and library strings
    bad = _flipped(paths["run_mcap"], tmp_path / "head.mcap", 17, 24)
    line = fails_cleanly(tmp_path, bad, parts=(str(bad), "MCAP file"))
    assert "corrupt" in line or "truncated" in line


def test_bit_flipped_mcap_chunk(simulated, tmp_path):
    _, paths, _ = simulated
    start, size = _chunk_span(paths["run_mcap"])
    bad = _flipped(paths["run_mcap"], tmp_path / "chunk.mcap", start + size // 2)
    fails_cleanly(tmp_path, bad, parts=("corrupt MCAP file",))


def test_damaged_chunk_with_a_crc_is_detected(tmp_path):
    f, _, topics = _plain_topics(ROS2)
    path = write_mcap(tmp_path / "crc.mcap", topics, compress=False)
    data = bytearray(path.read_bytes())
    target = np.float64(f[5]).tobytes()
    at = bytes(data).index(target)  # force sample 5, inside the (uncompressed) chunk
    data[at + 7] ^= 0x01  # one bit of its exponent
    path.write_bytes(bytes(data))
    result = invoke("estimate", path, "-o", tmp_path / "out", "--no-plots")
    assert result.exit_code == 1, read_log(path).signals["force"][5]


@pytest.fixture
def robot_bag(robot):
    return robot[0]  # the bag


def test_mapped_topic_without_messages(tmp_path):
    _, u, topics = _plain_topics(ROS2)
    topics = {**topics, "/ft_spare": (WRENCH, [])}  # a connection that never got a message
    bag = write_rosbag2(tmp_path / "quiet", topics)
    assert open_message_log(bag).topics["/ft_spare"].count == 0
    fails_cleanly(
        tmp_path,
        bag,
        "--signal",
        "force=/ft_spare.wrench.force.z",
        parts=("topic /ft_spare (for 'force') has no messages",),
    )


def test_missing_topic_lists_the_topics(robot_bag, tmp_path):
    fails_cleanly(
        tmp_path,
        robot_bag,
        "--signal",
        "force=/nope.data",
        parts=(
            "topic /nope (for 'force') is not in",
            "topics: /ctrl/f_ref (std_msgs/msg/Float64), /ctrl/u (std_msgs/msg/Float64MultiArray), "
            "/robot/ft/wrench (geometry_msgs/msg/WrenchStamped)",
        ),
    )


def test_non_numeric_field(robot_bag, tmp_path):
    fails_cleanly(
        tmp_path,
        robot_bag,
        "--signal",
        "force=/robot/ft/wrench.header.frame_id",
        "--signal",
        "command=/ctrl/u.data[1]",
        parts=("/robot/ft/wrench.header.frame_id", "str is not a number"),
    )


def test_index_out_of_range(robot_bag, tmp_path):
    fails_cleanly(
        tmp_path,
        robot_bag,
        *ROBOT_MAP[:2],
        "--signal",
        "command=/ctrl/u.data[7]",
        parts=("/ctrl/u.data[7]: index out of range in message 0 of /ctrl/u",),
    )


def test_bad_path_syntax(robot_bag, tmp_path):
    fails_cleanly(
        tmp_path, robot_bag, "--signal", "force=.robot/ft/wrench.wrench.force.x", parts=("must start with a topic",)
    )


def _clock_bag(path: Path, stamps_ns, seed=8):
    rng = np.random.default_rng(seed)
    f = rng.normal(-2.0, 0.5, size=len(stamps_ns))
    t_ns = T0_NS + np.arange(len(stamps_ns), dtype=np.int64) * TS_NS
    topics = {
        "/ft": (
            WRENCH,
            [
                (int(t) + 100_000, wrench_stamped(ROS2, int(s), (0.0, 0.0, f[k])))
                for k, (t, s) in enumerate(zip(t_ns, stamps_ns, strict=True))
            ],
        ),
        "/force_controller/command": (
            FLOAT64,
            [(int(t) + 300_000, float64(ROS2, 0.1 * k)) for k, t in enumerate(t_ns)],
        ),
    }
    return write_rosbag2(path, topics), f


def test_force_time_going_backwards(tmp_path):
    stamps = T0_NS + np.arange(60, dtype=np.int64) * TS_NS
    stamps[[20, 21]] = stamps[[21, 20]]  # two header stamps swapped
    bag, _ = _clock_bag(tmp_path / "back", stamps)
    fails_cleanly(tmp_path, bag, parts=("time goes backwards on /ft at message 21", "--resample"))

    out = tmp_path / "resampled"
    ok(invoke("estimate", bag, "--resample", "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert "force: 1 message(s) out of time order on /ft; sorted by stamp" in summary["notes"]
    assert any(n.startswith("resampled 60 samples onto 60") for n in summary["notes"])
    assert summary["samples"] == 60 and summary["config"]["log"]["resample"] is True


def test_duplicate_force_stamps_are_dropped_and_reported(tmp_path):
    stamps = T0_NS + np.arange(60, dtype=np.int64) * TS_NS
    stamps = np.insert(stamps, [10, 30], stamps[[10, 30]])  # two sensor messages sent twice
    bag, f = _clock_bag(tmp_path / "dup", stamps)
    log = read_log(bag)
    assert len(log) == 60
    keep = np.ones(62, dtype=bool)
    keep[[10, 31]] = False  # of two messages with one stamp, the later is kept
    assert np.array_equal(log.signals["force"], f[keep])
    out = tmp_path / "out"
    ok(invoke("estimate", bag, "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert "force: dropped 2 message(s) with a duplicate stamp on /ft" in summary["notes"]
    assert summary["samples"] == 60


def test_dropped_force_messages_are_counted_in_the_timing(tmp_path):
    stamps = T0_NS + np.arange(60, dtype=np.int64) * TS_NS
    stamps = np.insert(stamps, [10, 30], stamps[[10, 30]])
    bag, _ = _clock_bag(tmp_path / "dup", stamps)
    timing = read_log(bag).timing["force"]
    assert timing["dropped"] == 2 and timing["messages"] == 62, timing

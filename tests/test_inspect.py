"""`stiffcli inspect LOG`: what a log holds, as text and as JSON, and the signal map estimate would use."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stiffcli.io import read_log
from tests.cli_helpers import invoke, ok, one_line_error
from tests.message_logs import (
    ROS2,
    SIMULATED_FORMATS,
    T0_NS,
    TS_NS,
    float64,
    joint_state,
    multiarray,
    simulate_all_formats,
    wrench_stamped,
    write_mcap,
    write_rosbag2,
)

RATE = 1 / 0.0012  # 833.3 Hz
WRENCH, POSE, FLOAT64 = "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PoseStamped", "std_msgs/msg/Float64"
SIM_TOPICS = {  # what `simulate --format ...` writes (docs/logs.md), stated independently of writers.TOPICS
    "/end_effector/pose": POSE,
    "/force_controller/active_state": FLOAT64,
    "/force_controller/command": FLOAT64,
    "/force_controller/nominal_stiffness": FLOAT64,
    "/force_controller/reference": FLOAT64,
    "/ft_sensor/wrench": WRENCH,
    "/simulation/stiffness": FLOAT64,
}
SIM_MAP = {
    "force": "/ft_sensor/wrench.wrench.force.z",
    "command": "/force_controller/command.data",
    "reference": "/force_controller/reference.data",
    "position": "/end_effector/pose.pose.position.z",
    "active_state": "/force_controller/active_state.data",
    "nominal_stiffness": "/force_controller/nominal_stiffness.data",
    "stiffness": "/simulation/stiffness.data",
}
MESSAGE_LOGS = [s for s in SIMULATED_FORMATS if s != "run_csv"]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    paths, _ = simulate_all_formats(tmp_path_factory.mktemp("inspect"))
    return paths


def inspect_json(*args):
    return json.loads(ok(invoke("inspect", *args, "--json")).stdout)


@pytest.mark.parametrize("stem", MESSAGE_LOGS)
def test_json_lists_topics_types_counts_rates_and_the_map(logs, stem):
    info = inspect_json(logs[stem])
    assert info["format"] == {"run_mcap": "mcap", "run_bag": "rosbag1"}.get(stem, "rosbag2-folder")
    topics = {t["topic"]: t for t in info["topics"]}
    assert {name: t["type"] for name, t in topics.items()} == SIM_TOPICS
    assert [t["topic"] for t in info["topics"]] == sorted(SIM_TOPICS)
    for t in topics.values():
        assert t["count"] == 501
        assert t["rate_hz"] == pytest.approx(RATE, rel=1e-9)
        assert t["stamps"] == ("header" if t["type"] != FLOAT64 else "log")
        assert t["fast_decoding"] is True
        assert t["encoding"] == ("ros1" if stem == "run_bag" else "cdr")
    assert info["messages"] == 7 * 501
    # the first message is logged 0.1 ms after sample 0, the last 0.4 ms after sample 500
    assert info["duration_s"] == pytest.approx(500 * 0.0012 + 0.0003, abs=1e-9)
    assert info["signal_map"] == SIM_MAP and info["problem"] is None
    assert info["metadata"] is (stem == "run_mcap")
    assert (info["sidecar"] is None) is (stem == "run_mcap")  # simulate writes the model into the MCAP


@pytest.mark.parametrize("stem", MESSAGE_LOGS)
def test_numeric_fields_are_paths(logs, stem):
    info = inspect_json(logs[stem])
    fields = {t["topic"]: t["numeric_fields"] for t in info["topics"]}
    stamp = ["header.stamp.sec", "header.stamp.nanosec"]
    seq = ["header.seq"] if stem == "run_bag" else []
    assert fields["/ft_sensor/wrench"] == [
        f"/ft_sensor/wrench.{f}" for f in seq + stamp + [f"wrench.{p}.{a}" for p in ("force", "torque") for a in "xyz"]
    ]
    assert fields["/force_controller/command"] == ["/force_controller/command.data"]
    assert "/end_effector/pose.pose.orientation.w" in fields["/end_effector/pose"]


def test_every_offered_field_is_accepted_as_a_signal_path(logs):
    """Each numeric field inspect prints reads as a signal, with the values of that field."""
    path = logs["run_mcap"]
    info = inspect_json(path)
    offered = [f for t in info["topics"] for f in t["numeric_fields"]]
    assert len(offered) == 22
    for field in offered:
        log = read_log(path, {"stiffness": field})
        assert log.sources["stiffness"] == field
        assert np.isfinite(log.signals["stiffness"]).all()
    pose_z = read_log(path, {"stiffness": "/end_effector/pose.pose.position.z"}).signals["stiffness"]
    assert np.array_equal(pose_z, read_log(path).signals["position"])


def test_pasted_field_runs_estimate(tmp_path):
    """A bag with its own names: copy two paths out of inspect's output into estimate --signal."""
    rng = np.random.default_rng(21)
    n = 120
    f, u = rng.normal(-2.0, 0.3, size=n), rng.normal(size=n)
    t_ns = T0_NS + np.arange(n, dtype=np.int64) * TS_NS
    bag = write_rosbag2(
        tmp_path / "robot",
        {
            "/robot/ft/wrench": (
                WRENCH,
                [(t + 100_000, wrench_stamped(ROS2, t, (f[k], 0.0, 0.0))) for k, t in enumerate(t_ns)],
            ),
            "/ctrl/u": (
                "std_msgs/msg/Float64MultiArray",
                [(t + 300_000, multiarray(ROS2, [0.0, u[k], 1.0])) for k, t in enumerate(t_ns)],
            ),
        },
    )
    text = ok(invoke("inspect", bag)).stdout
    offered = [line.strip() for line in text.splitlines() if line.startswith("  /")]
    force = next(p for p in offered if p.endswith("wrench.force.x"))
    command = next(p for p in offered if p.endswith("data[1]"))
    assert (force, command) == ("/robot/ft/wrench.wrench.force.x", "/ctrl/u.data[1]")
    out = tmp_path / "out"
    ok(invoke("estimate", bag, "--signal", f"force={force}", "--signal", f"command={command}", "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["signals"]["force"] == force and summary["signals"]["command"] == command
    log = read_log(bag, {"force": force, "command": command})
    assert np.array_equal(log.signals["force"], f) and np.array_equal(log.signals["command"], u)


def test_joint_state_fields_are_offered_by_name(tmp_path):
    t_ns = T0_NS + np.arange(10, dtype=np.int64) * TS_NS
    effort = np.arange(20.0).reshape(10, 2)
    bag = write_rosbag2(
        tmp_path / "js",
        {
            "/joint_states": (
                "sensor_msgs/msg/JointState",
                [(t, joint_state(ROS2, t, ["j1", "j2"], [0.0, 0.0], effort[k])) for k, t in enumerate(t_ns)],
            )
        },
    )
    info = inspect_json(bag)
    fields = info["topics"][0]["numeric_fields"]
    assert "/joint_states.effort[j2]" in fields and "/joint_states.position[j1]" in fields
    assert info["topics"][0]["fast_decoding"] is False  # not a fixed-layout type
    assert np.array_equal(read_log(bag, {"force": "/joint_states.effort[j2]"}).signals["force"], effort[:, 1])


def test_text_output_has_the_table_the_fields_and_the_signals_block(logs):
    text = ok(invoke("inspect", logs["run_mcap"])).stdout
    lines = text.splitlines()
    assert lines[0].startswith(f"{logs['run_mcap']}: mcap, 7 topics, 3507 messages")
    assert lines[0].endswith("model parameters in metadata")
    row = next(line for line in lines if line.strip().startswith("/ft_sensor/wrench "))
    assert row.split()[1:] == [WRENCH, "501", "833.3", "Hz", "header"]
    assert "numeric fields (paste into --signal NAME=PATH or [signals]):" in lines
    assert "  /ft_sensor/wrench.wrench.force.z" in lines
    block = lines[lines.index("  [signals]") + 1 :]
    assert block == [f'  {k} = "{v}"' for k, v in SIM_MAP.items()]


def test_csv_log_lists_its_columns(logs):
    info = inspect_json(logs["run_csv"])
    assert info["format"] == "csv"
    assert info["columns"] == ["t", *SIM_MAP]
    assert info["samples"] == 501 and info["rate_hz"] == pytest.approx(RATE, rel=1e-9)
    assert {k: v for k, v in info["signal_map"].items() if k != "t"} == {k: k for k in SIM_MAP}
    assert info["signal_map"].get("t", "t") == "t" and info["missing"] == []
    text = ok(invoke("inspect", logs["run_csv"])).stdout
    assert "columns: t, force, command, reference, position, active_state, nominal_stiffness, stiffness" in text
    assert "  [signals]" in text


@pytest.mark.parametrize("axis", ["x", "y"])
def test_axis_changes_the_automatic_map(logs, axis):
    info = inspect_json(logs["run_db3"], "--axis", axis)
    assert info["signal_map"]["force"] == f"/ft_sensor/wrench.wrench.force.{axis}"
    assert info["signal_map"]["position"] == f"/end_effector/pose.pose.position.{axis}"


def two_wrenches(tmp_path):
    t_ns = T0_NS + np.arange(30, dtype=np.int64) * TS_NS
    topics = {
        "/left/wrench": (WRENCH, [(t, wrench_stamped(ROS2, t, (0.0, 0.0, 1.0 * k))) for k, t in enumerate(t_ns)]),
        "/right/wrench": (WRENCH, [(t, wrench_stamped(ROS2, t, (0.0, 0.0, 2.0 * k))) for k, t in enumerate(t_ns)]),
        "/force_controller/command": (FLOAT64, [(t + 300_000, float64(ROS2, k)) for k, t in enumerate(t_ns)]),
    }
    return write_rosbag2(tmp_path / "two", topics)


def test_ambiguous_log_is_reported_not_failed(tmp_path):
    bag = two_wrenches(tmp_path)
    info = inspect_json(bag)
    assert info["signal_map"] == {}
    assert "several topics could give 'force'" in info["problem"]
    assert (
        "--signal force=/left/wrench.wrench.force.z or --signal force=/right/wrench.wrench.force.z" in info["problem"]
    )
    assert len(info["topics"]) == 3  # the rest of the report is all there
    text = ok(invoke("inspect", bag)).stdout
    assert "  problem: several topics could give 'force'" in text
    # estimate on the same log is an error with the same advice
    one_line_error(invoke("estimate", bag, "-o", tmp_path / "out"), "--signal force=/left/wrench.wrench.force.z")
    # and a --signal settles it, in inspect as in estimate
    info = inspect_json(bag, "--signal", "force=/right/wrench.wrench.force.z")
    assert info["problem"] is None
    assert info["signal_map"] == {"force": "/right/wrench.wrench.force.z", "command": "/force_controller/command.data"}


def test_config_signals_settle_it_too(tmp_path):
    bag = two_wrenches(tmp_path)
    cfg = tmp_path / "map.toml"
    cfg.write_text('[signals]\nforce = "/left/wrench.wrench.force.z"\n')
    info = inspect_json(bag, "-c", cfg)
    assert info["signal_map"]["force"] == "/left/wrench.wrench.force.z" and info["problem"] is None


def test_inspect_shows_the_map_of_the_sidecar(tmp_path):
    """The sidecar's [signals] and [log] count for inspect as for estimate (docs/configuration.md)."""
    bag = two_wrenches(tmp_path)
    (tmp_path / "two.toml").write_text('[signals]\nforce = "/right/wrench.wrench.force.x"\n\n[log]\naxis = "y"\n')
    out = tmp_path / "out"
    ok(invoke("estimate", bag, "-o", out, "--no-plots"))
    assert json.loads((out / "summary.json").read_text())["signals"]["force"] == "/right/wrench.wrench.force.x"
    info = inspect_json(bag)
    assert info["problem"] is None
    assert info["signal_map"]["force"] == "/right/wrench.wrench.force.x"
    assert info["sidecar"] == str(tmp_path / "two.toml")


def test_topic_without_messages_and_json_channels(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="stiffcli-tests")
        schema = w.register_schema("Force", "jsonschema", b'{"type": "object"}')
        force = w.register_channel("/force", "json", schema)
        w.register_channel("/silent", "json", schema)
        for k in range(20):
            t = T0_NS + k * TS_NS
            w.add_message(force, log_time=t, publish_time=t, data=json.dumps({"data": 0.5 * k}).encode())
        w.finish()
    info = inspect_json(path)
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/silent"]["count"] == 0 and topics["/silent"]["rate_hz"] is None
    assert topics["/silent"]["numeric_fields"] == []
    assert topics["/force"]["encoding"] == "json" and topics["/force"]["fast_decoding"] is False
    assert topics["/force"]["numeric_fields"] == ["/force.data"]
    assert topics["/force"]["rate_hz"] == pytest.approx(RATE, rel=1e-9)
    # a numeric JSON topic named /force is found as force without a map
    assert info["signal_map"] == {"force": "/force.data"} or "no force topic" in (info["problem"] or "")


def test_unreadable_log_is_one_error_line(logs, tmp_path):
    data = logs["run_mcap"].read_bytes()
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[: int(len(data) * 0.6)])
    one_line_error(invoke("inspect", bad, "--json"), str(bad), "MCAP file")
    one_line_error(invoke("inspect", tmp_path / "nothing.mcap"), "not found")


def test_mcap_with_ros1_channels(tmp_path):
    from tests.message_logs import ROS1

    t_ns = T0_NS + np.arange(15, dtype=np.int64) * TS_NS
    topics = {
        "/ft_sensor/wrench": (
            WRENCH,
            [(t, wrench_stamped(ROS1, t, (0.0, 0.0, 1.0), seq=k)) for k, t in enumerate(t_ns)],
        )
    }
    info = inspect_json(write_mcap(tmp_path / "r1.mcap", topics, ros1=True))
    topic = info["topics"][0]
    assert topic["type"] == WRENCH and topic["encoding"] == "ros1" and topic["fast_decoding"] is True
    assert topic["numeric_fields"][0] == "/ft_sensor/wrench.header.seq"
    assert info["signal_map"] == {"force": "/ft_sensor/wrench.wrench.force.z"}


def test_csv_log_with_comment_lines_lists_its_real_columns(logs, tmp_path):
    path = tmp_path / "commented.csv"
    path.write_bytes(b"# robot: ur5e\n# date: 2026-12-12\n" + logs["run_csv"].read_bytes())
    info = inspect_json(path)
    assert info["columns"] == ["t", *SIM_MAP] and info["comment_lines"] == 2
    assert info["samples"] == 501
    text = ok(invoke("inspect", path)).stdout
    assert "columns: t, force, command" in text and "comments: 2 line(s) before the header, skipped" in text
    assert inspect_json(logs["run_csv"])["comment_lines"] == 0

"""From topics to canonical signals: the signal map, and every signal aligned onto the force clock.

The rule under test (stiffcli/io/messages.py): a message goes to the last force sample stamped at
or before it (a controller computes u_k after it reads y_k), a sample without a new message holds
the previous value. The bags are built by hand with exact stamps, so each expected sample index is
known from the arithmetic alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stiffcli.app.estimate import estimate_log
from stiffcli.config import UserConfig
from stiffcli.errors import ConfigError, MissingSignalError, TimeStampError
from stiffcli.io import LogOptions, read_log
from stiffcli.io.messages import MessageLog, resolve_signal_map
from stiffcli.io.messages.topics import TopicInfo
from tests.cli_helpers import invoke, ok, one_line_error
from tests.message_logs import (
    ROS2,
    T0_NS,
    TS_NS,
    float64,
    joint_state,
    wrench_stamped,
    write_rosbag2,
)

WRENCH, POSE, FLOAT64 = "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PoseStamped", "std_msgs/msg/Float64"
FT, CMD = "/ft_sensor/wrench", "/force_controller/command"
N = 40
SENSOR_LAG = 100_000  # the wrench is logged 0.1 ms after its stamp


def stamps(n=N):
    return T0_NS + np.arange(n, dtype=np.int64) * TS_NS


def force_values(n=N, seed=0):
    return np.round(np.random.default_rng(seed).normal(-3.0, 1.0, size=n), 6)


def bag(path: Path, commands, *, force=None, force_stamps=None, force_log=None, extra=None) -> Path:
    """A ROS 2 bag: WrenchStamped force (header stamps ``force_stamps``, logged at ``force_log``) and
    Float64 commands given as (log_ns, value)."""
    t = stamps() if force_stamps is None else np.asarray(force_stamps)
    f = force_values(len(t)) if force is None else force
    logged = t + SENSOR_LAG if force_log is None else np.asarray(force_log)
    topics = {
        FT: (
            WRENCH,
            [
                (int(lg), wrench_stamped(ROS2, int(s), (0.0, 0.0, f[k])))
                for k, (s, lg) in enumerate(zip(t, logged, strict=True))
            ],
        ),
        **({CMD: (FLOAT64, [(int(lg), float64(ROS2, v)) for lg, v in commands])} if commands is not None else {}),
        **(extra or {}),
    }
    return write_rosbag2(path, topics)


def u_values(n=N):
    return np.arange(n, dtype=float) * 0.5 + 1.0  # distinct per sample: any misplacement shows


# --- the signal map -------------------------------------------------------------------------------


def memory_log(*topics):
    infos = {name: TopicInfo(name, msgtype, "cdr", 10) for name, msgtype in topics}
    return MessageLog(path=Path("mem.mcap"), kind="mcap", topics=infos, meta={}, loader=lambda names: {})


STIFFCLI_TOPICS = [
    (FT, WRENCH),
    ("/end_effector/pose", POSE),
    (CMD, FLOAT64),
    ("/force_controller/reference", FLOAT64),
    ("/force_controller/active_state", FLOAT64),
    ("/force_controller/nominal_stiffness", FLOAT64),
    ("/simulation/stiffness", FLOAT64),
    ("/diagnostics/rate", FLOAT64),  # numeric, but not named like a signal
]


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_automatic_map(axis):
    paths = resolve_signal_map(memory_log(*STIFFCLI_TOPICS), {}, axis).paths
    assert {k: str(v) for k, v in paths.items()} == {
        "force": f"{FT}.wrench.force.{axis}",
        "position": f"/end_effector/pose.pose.position.{axis}",
        "command": f"{CMD}.data",
        "reference": "/force_controller/reference.data",
        "active_state": "/force_controller/active_state.data",
        "nominal_stiffness": "/force_controller/nominal_stiffness.data",
        "stiffness": "/simulation/stiffness.data",
    }


def test_a_numeric_topic_named_force_gives_force():
    paths = resolve_signal_map(memory_log(("/robot/force", "std_msgs/msg/Float32"), (CMD, FLOAT64)), {}, "z").paths
    assert str(paths["force"]) == "/robot/force.data" and str(paths["command"]) == f"{CMD}.data"


def test_ambiguous_force_lists_candidates_and_signal_lines():
    mlog = memory_log(("/left/wrench", WRENCH), ("/right/wrench", WRENCH), (CMD, FLOAT64))
    with pytest.raises(MissingSignalError) as info:
        resolve_signal_map(mlog, {}, "z")
    text = str(info.value)
    assert "several topics could give 'force'" in text
    assert "/left/wrench.wrench.force.z, /right/wrench.wrench.force.z" in text
    assert "--signal force=/left/wrench.wrench.force.z or --signal force=/right/wrench.wrench.force.z" in text
    # naming one settles it, and the map keeps what was named
    paths = resolve_signal_map(mlog, {"force": "/right/wrench.wrench.force.x"}, "z").paths
    assert str(paths["force"]) == "/right/wrench.wrench.force.x"


def test_explicit_entries_win_over_automatic_ones():
    paths = resolve_signal_map(memory_log(*STIFFCLI_TOPICS), {"command": "/force_controller/reference.data"}, "z").paths
    assert str(paths["command"]) == "/force_controller/reference.data"
    assert str(paths["force"]) == f"{FT}.wrench.force.z"


def test_mapped_topic_not_in_log_lists_the_topics():
    with pytest.raises(MissingSignalError) as info:
        resolve_signal_map(memory_log(*STIFFCLI_TOPICS[:3]), {"command": "/nope.data"}, "z")
    text = str(info.value)
    assert "topic /nope (for 'command') is not in" in text
    assert f"{FT} ({WRENCH})" in text and f"{CMD} ({FLOAT64})" in text


def test_no_force_topic_says_how_to_map_one():
    with pytest.raises(
        MissingSignalError, match=r"no force topic .*topics: /u \(std_msgs/msg/Float64\).*--signal force="
    ):
        resolve_signal_map(memory_log(("/u", FLOAT64)), {}, "z")


def test_time_is_not_a_message_log_signal():
    with pytest.raises(ConfigError, match="CSV logs only"):
        resolve_signal_map(memory_log(*STIFFCLI_TOPICS), {"t": "/ft_sensor/wrench.header.stamp.sec"}, "z")


def test_bad_path_in_map_is_a_config_error():
    with pytest.raises(ConfigError, match="must start with a topic"):
        resolve_signal_map(memory_log(*STIFFCLI_TOPICS), {"force": ".ft_sensor/wrench.wrench.force.z"}, "z")


# --- alignment on the force clock ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("lag_ns", "shift"),
    [
        (0, 0),  # stamped exactly with force sample k: "at or before" -> k
        (300_000, 0),  # 0.3 ms after y_k: u_k, not u_{k+1}
        (900_000, 0),  # 0.75 of a period: still k (a nearest-sample rule would say k+1)
        (TS_NS - 1, 0),  # 1 ns before sample k+1
        (TS_NS, 1),  # on sample k+1
        (-1, -1),  # 1 ns before sample k: sample k-1
    ],
)
def test_message_goes_to_the_last_force_sample_at_or_before_it(tmp_path, lag_ns, shift):
    u = u_values()
    path = bag(tmp_path / "b", [(int(s) + lag_ns, u[k]) for k, s in enumerate(stamps())])
    log = read_log(path)
    got = log.signals["command"]
    assert log.sources["t"] == f"{FT} (header stamps)"
    if shift == 0:
        assert np.array_equal(got, u)
    elif shift == 1:  # u_k lands on k+1; sample 0 has no message yet; the last two share sample N-1
        assert np.isnan(got[0]) and np.array_equal(got[1:-1], u[:-2]) and got[-1] == u[-1]
        assert log.first_valid["command"] == 1
        assert log.timing["command"]["dropped"] == 1
    else:  # u_k lands on k-1; u_0 is before the first sample and sets its value, then u_1 overwrites it
        assert np.array_equal(got[:-1], u[1:]) and got[-1] == u[-1]
    assert log.timing["command"]["median_lag_after_force_s"] == pytest.approx((lag_ns % TS_NS) / 1e9, abs=1e-12)


def test_samples_without_a_message_hold_the_last_value(tmp_path):
    u = u_values()
    every_third = [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps()) if k % 3 == 0]
    log = read_log(bag(tmp_path / "b", every_third))
    k = np.arange(N)
    assert np.array_equal(log.signals["command"], u[3 * (k // 3)])
    assert log.timing["command"]["messages"] == len(every_third)
    assert log.timing["command"]["dropped"] == 0


def test_a_gap_in_the_commands_holds_across_it(tmp_path):
    u = u_values()
    msgs = [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps()) if not 10 <= k < 20]
    got = read_log(bag(tmp_path / "b", msgs)).signals["command"]
    assert np.all(got[10:20] == u[9]) and got[20] == u[20] and np.array_equal(got[:10], u[:10])


def test_late_first_message_leaves_nan_and_estimate_skips_those_samples(tmp_path):
    u = u_values()
    late = [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps()) if k >= 3]  # after the 3rd sample
    path = bag(tmp_path / "late", late)
    log = read_log(path)
    assert np.isnan(log.signals["command"][:3]).all() and np.array_equal(log.signals["command"][3:], u[3:])
    assert log.first_valid["command"] == 3 and log.first_valid["force"] == 0

    out = tmp_path / "out"
    ok(invoke("estimate", path, "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == N - 3
    assert "skipped the first 3 sample(s), before the first 'command' message" in summary["notes"]
    estimates = (out / "estimates.csv").read_text().splitlines()
    assert len(estimates) == 1 + N - 3
    assert float(estimates[1].split(",")[0]) == pytest.approx(3 * TS_NS / 1e9, abs=1e-12)  # starts at sample 3


def test_two_commands_on_one_sample_keep_the_last_and_say_so(tmp_path):
    u = u_values()
    msgs = [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps())]
    msgs.append((int(stamps()[7]) + 800_000, 99.0))  # a second command within sample 7's period
    path = bag(tmp_path / "dup", msgs)
    log = read_log(path)
    want = u.copy()
    want[7] = 99.0
    assert np.array_equal(log.signals["command"], want)
    assert log.timing["command"]["dropped"] == 1
    assert log.timing["command"]["messages"] == N + 1
    note = "command: 1 message(s) fell on a force sample that already had one; kept the last"
    assert note in log.notes

    out = tmp_path / "out"
    ok(invoke("estimate", path, "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert note in summary["notes"]
    assert summary["topics"]["command"]["dropped"] == 1


@pytest.mark.parametrize(
    ("offset", "shift"),
    [(-0.001, -1), (-0.0025, -2), (0.001, 1), (0.0, 0), (-0.0002, 0)],
)
def test_per_signal_offset_shifts_the_assignment(tmp_path, offset, shift):
    """Commands logged 0.3 ms after y_k; an offset moves them by round-down((0.3 ms + offset) / ts) samples."""
    u = u_values()
    path = bag(tmp_path / "b", [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps())])
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[log.offsets]\ncommand = {offset!r}\n")
    got = estimate_log(path, user=UserConfig.load(cfg)).axes[0].log.signals["command"]
    direct = read_log(path, options=LogOptions(offsets={"command": offset})).signals["command"]
    if shift <= 0:
        # u_k lands on k+shift; the first -shift commands fall before sample 0 and are overwritten
        s = -shift
        assert np.array_equal(direct[: N - s], u[s:])
        assert np.all(direct[N - s :] == u[-1])
    else:  # u_k lands on k+1; sample 0 has none yet, and the last two commands share the last sample
        assert np.isnan(direct[0]) and np.array_equal(direct[1:-1], u[:-2]) and direct[-1] == u[-1]
    valid = ~np.isnan(direct)
    start = int(np.argmax(valid))
    assert np.array_equal(got, direct[start:])  # estimate_log read the same, minus skipped samples


def test_offset_on_force_moves_the_force_clock_against_the_others(tmp_path):
    u = u_values()
    path = bag(tmp_path / "b", [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps())])
    log = read_log(path, options=LogOptions(offsets={"force": 0.0005}))  # y_k now stamped 0.5 ms later
    got = log.signals["command"]
    assert np.array_equal(got[:-1], u[1:])  # u_k (0.3 ms) is now before y_k: it belongs to k-1
    assert got[-1] == u[-1]  # and the last sample holds it


def test_offset_for_unknown_signal_is_a_config_error(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[log.offsets]\ncomand = -0.001\n")
    path = bag(tmp_path / "b", [(int(s) + 300_000, 1.0) for s in stamps()])
    line = one_line_error(invoke("estimate", path, "-c", cfg, "-o", tmp_path / "out", "--no-plots"), "comand")
    assert "signals are" in line
    assert not (tmp_path / "out").exists()


# --- which stamps make the clock ------------------------------------------------------------------


def jittered_log_times(seed=3):
    """Log times 0.25 ms after the header stamps, give or take 6 us (within the 1 % jitter)."""
    jitter = np.random.default_rng(seed).integers(-6_000, 6_000, size=N)
    return stamps() + 250_000 + jitter


def header_vs_log_bag(tmp_path):
    """Force and command both as WrenchStamped (a Cartesian controller's target wrench), so that
    both carry header stamps; log times differ from those stamps."""
    u = u_values()
    log_t = jittered_log_times()
    cmd = [
        (int(lg) + 100_000, wrench_stamped(ROS2, int(s) + 300_000, (0.0, 0.0, u[k])))
        for k, (s, lg) in enumerate(zip(stamps(), log_t, strict=True))
    ]
    return bag(tmp_path / "hl", None, force_log=log_t, extra={"/ctrl/wrench_target": (WRENCH, cmd)})


def test_time_log_and_header_give_different_force_clocks(tmp_path):
    path = header_vs_log_bag(tmp_path)
    force_only = {"force": f"{FT}.wrench.force.z"}
    header = read_log(path, force_only, LogOptions(time="header"))
    log = read_log(path, force_only, LogOptions(time="log"))
    auto = read_log(path, force_only, LogOptions(time="auto"))
    t_log = jittered_log_times()
    assert np.array_equal(header.t, (stamps() - stamps()[0]) / 1e9)
    assert np.array_equal(log.t, (t_log - t_log[0]) / 1e9)
    assert not np.array_equal(header.t, log.t)
    assert np.array_equal(auto.t, header.t)  # header stamps present and non-zero
    assert header.timing["force"]["stamps"] == "header" and log.timing["force"]["stamps"] == "log"
    assert np.array_equal(header.signals["force"], log.signals["force"])  # same messages, other clock


def test_time_option_through_the_cli(tmp_path):
    path = header_vs_log_bag(tmp_path)
    signals = ["--signal", f"force={FT}.wrench.force.z", "--signal", "command=/ctrl/wrench_target.wrench.force.z"]
    results = {}
    for mode in ("header", "log"):
        out = tmp_path / mode
        ok(invoke("estimate", path, *signals, "--time", mode, "-o", out, "--no-plots"))
        results[mode] = json.loads((out / "summary.json").read_text())
    h, g = results["header"], results["log"]
    assert h["signals"]["t"] == f"{FT} (header stamps)" and g["signals"]["t"] == f"{FT} (log stamps)"
    assert h["topics"]["command"]["stamps"] == "header" and g["topics"]["command"]["stamps"] == "log"
    assert h["time"]["max_jitter_s"] == pytest.approx(0.0, abs=1e-12)  # header stamps are exact
    assert g["time"]["max_jitter_s"] > 5e-6  # log times carry the jitter
    assert h["config"]["log"]["time"] == "header" and g["config"]["log"]["time"] == "log"


def test_time_header_on_a_float64_force_topic_is_an_error(tmp_path):
    f = force_values()
    path = write_rosbag2(
        tmp_path / "f64",
        {
            "/force": (FLOAT64, [(int(s), float64(ROS2, f[k])) for k, s in enumerate(stamps())]),
            "/u": (FLOAT64, [(int(s) + 300_000, float64(ROS2, 1.0)) for s in stamps()]),
        },
    )
    with pytest.raises(TimeStampError, match="/force .*has no header stamps to set the force clock; use --time log"):
        read_log(path, {"force": "/force.data"}, LogOptions(time="header"))
    out = tmp_path / "out"
    one_line_error(
        invoke(
            "estimate",
            path,
            "--signal",
            "force=/force.data",
            "--signal",
            "command=/u.data",
            "--time",
            "header",
            "-o",
            out,
        ),
        "/force (std_msgs/msg/Float64) has no header stamps to set the force clock",
        "--time log",
    )
    assert not out.exists()
    # auto falls back to the log times, and reads the values
    log = read_log(path, {"force": "/force.data"})
    assert log.timing["force"]["stamps"] == "log" and np.array_equal(log.signals["force"], f)


def test_zero_header_stamps_fall_back_to_log_times(tmp_path):
    """A driver that leaves header.stamp at 0: auto uses the log times."""
    f = force_values()
    msgs = [(int(s) + SENSOR_LAG, wrench_stamped(ROS2, 0, (0.0, 0.0, f[k]))) for k, s in enumerate(stamps())]
    path = write_rosbag2(tmp_path / "zero", {FT: (WRENCH, msgs)})
    log = read_log(path)
    assert log.sources["t"] == f"{FT} (log stamps)"
    assert np.array_equal(log.t, (stamps() - stamps()[0]) / 1e9)
    assert np.array_equal(log.signals["force"], f)


def test_time_header_uses_header_stamps_where_a_topic_has_them(tmp_path):
    """--time header: header stamps for the wrench, log times for a headerless Float64 command."""
    u = u_values()
    path = bag(tmp_path / "b", [(int(s) + 300_000, u[k]) for k, s in enumerate(stamps())])
    forced = read_log(path, options=LogOptions(time="header"))
    log = read_log(path)  # auto: the same here, the header stamps being non-zero
    for one in (forced, log):
        assert one.timing["force"]["stamps"] == "header" and one.timing["command"]["stamps"] == "log"
        assert np.array_equal(one.signals["command"], u)


def test_time_header_keeps_zero_header_stamps_that_auto_skips(tmp_path):
    f = force_values()
    msgs = [(int(s) + SENSOR_LAG, wrench_stamped(ROS2, 0, (0.0, 0.0, f[k]))) for k, s in enumerate(stamps())]
    path = write_rosbag2(tmp_path / "zero", {FT: (WRENCH, msgs)})
    assert read_log(path).timing["force"]["stamps"] == "log"
    with pytest.raises(TimeStampError, match="repeat"):
        # every header stamp is 0: as the force clock they collapse onto one instant
        read_log(path, options=LogOptions(time="header"))


# --- JointState entries by joint name -------------------------------------------------------------


def joint_bag(tmp_path):
    rng = np.random.default_rng(11)
    effort = rng.normal(size=(N, 2))
    position = rng.normal(size=(N, 2))
    msgs = [(int(s), joint_state(ROS2, int(s), ["j1", "j2"], position[k], effort[k])) for k, s in enumerate(stamps())]
    cmds = [(int(s) + 300_000, float64(ROS2, v)) for s, v in zip(stamps(), u_values(), strict=True)]
    path = write_rosbag2(tmp_path / "js", {"/joint_states": ("sensor_msgs/msg/JointState", msgs), CMD: (FLOAT64, cmds)})
    return path, effort, position


@pytest.mark.parametrize(
    "text", ["/joint_states.effort[j2]", '/joint_states.effort["j2"]', "/joint_states.effort['j2']"]
)
def test_joint_state_entry_by_name(tmp_path, text):
    path, effort, position = joint_bag(tmp_path)
    log = read_log(path, {"force": text, "position": "/joint_states.position[j1]"})
    assert np.array_equal(log.signals["force"], effort[:, 1])
    assert np.array_equal(log.signals["position"], position[:, 0])
    assert np.array_equal(log.signals["command"], u_values())  # auto-mapped, on the joint-state clock
    assert log.sources["t"] == "/joint_states (header stamps)"


def test_joint_state_entry_through_the_cli(tmp_path):
    path, effort, _ = joint_bag(tmp_path)
    out = tmp_path / "out"
    ok(invoke("estimate", path, "--signal", "force=/joint_states.effort[j2]", "-o", out, "--no-plots"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["signals"]["force"] == "/joint_states.effort[j2]"
    assert summary["signals"]["command"] == f"{CMD}.data"
    assert summary["samples"] == N


def test_joint_names_are_looked_up_per_message(tmp_path):
    """Joint order may change between messages: the name, not the position in the array, decides."""
    msgs = []
    for k, s in enumerate(stamps(6)):
        names, effort = (["j1", "j2"], [10.0 + k, 20.0 + k]) if k % 2 == 0 else (["j2", "j1"], [20.0 + k, 10.0 + k])
        msgs.append((int(s), joint_state(ROS2, int(s), names, [0.0, 0.0], effort)))
    path = write_rosbag2(tmp_path / "swap", {"/joint_states": ("sensor_msgs/msg/JointState", msgs)})
    log = read_log(path, {"force": "/joint_states.effort[j2]"})
    assert np.array_equal(log.signals["force"], 20.0 + np.arange(6))


def test_unknown_joint_name_is_a_missing_signal_naming_it(tmp_path):
    path, _, _ = joint_bag(tmp_path)
    with pytest.raises(MissingSignalError, match=r"/joint_states\.effort\[j9\]: 'j9' is not in list"):
        read_log(path, {"force": "/joint_states.effort[j9]"})
    out = tmp_path / "out"
    one_line_error(invoke("estimate", path, "--signal", "force=/joint_states.effort[j9]", "-o", out), "j9")
    assert not out.exists()

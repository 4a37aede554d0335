"""ROS 2 service events (``/NAME/_service_event``, type ``pkg/srv/Name_Event``) beside a force topic.

rosbag2 (Iron, Jazzy) records them with a ros2msg schema that is either the generated event
message or the bare ``.srv`` text, request and response split by ``---``. Both are read as the
event message the payloads hold; the force topic is read as always.
"""

from __future__ import annotations

import struct

import pytest

from tests.cli_helpers import invoke, ok
from tests.robustness.schema_logs import messages, schemas

SEP = "=" * 80
SRV_TEXT = "int64 a\nint64 b\n---\nint64 sum\n"
EVENT_TEXT = f"""service_msgs/ServiceEventInfo info
AddTwoInts_Request[<=1] request
AddTwoInts_Response[<=1] response
{SEP}
MSG: service_msgs/ServiceEventInfo
uint8 REQUEST_SENT = 0
uint8 REQUEST_RECEIVED = 1
uint8 RESPONSE_SENT = 2
uint8 RESPONSE_RECEIVED = 3
uint8 event_type
builtin_interfaces/Time stamp
char[16] client_gid
int64 sequence_number
{SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
{SEP}
MSG: example_interfaces/srv/AddTwoInts_Request
int64 a
int64 b
{SEP}
MSG: example_interfaces/srv/AddTwoInts_Response
int64 sum
"""
TOPIC = "/add_two_ints/_service_event"


def event_payload(k: int) -> bytes:
    """A RESPONSE_SENT event of AddTwoInts(a=k, b=2k) -> 3k, in CDR (little endian), packed by hand."""
    info = struct.pack("<B3xiI16s4xq", 2, 10 + k, 500, bytes(range(16)), k)
    return b"\x00\x01\x00\x00" + info + struct.pack("<I4xqq", 1, k, 2 * k) + struct.pack("<I4xq", 1, 3 * k)


def write_log(path, schema_text: str):
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="stiffcli-tests")
        channels = {}
        for name, (msgtype, enc, data) in schemas().items():
            channels[name] = writer.register_channel(name, "cdr", writer.register_schema(msgtype, enc, data))
        schema = writer.register_schema("example_interfaces/srv/AddTwoInts_Event", "ros2msg", schema_text.encode())
        event = writer.register_channel(TOPIC, "cdr", schema)
        all_messages = messages()
        for seq, (name, ns, data) in enumerate(all_messages):
            writer.add_message(channels[name], log_time=ns, publish_time=ns, data=data, sequence=seq)
        for k in range(5):
            ns = all_messages[0][1] + k * 100_000_000
            writer.add_message(event, log_time=ns, publish_time=ns, data=event_payload(k), sequence=k)
        writer.finish()
    return path


@pytest.mark.parametrize("text", [SRV_TEXT, EVENT_TEXT], ids=["srv-text", "event-message"])
def test_service_events_decode_and_leave_the_force_topic_alone(tmp_path, text):
    from stiffcli.io import open_message_log

    log = write_log(tmp_path / "run.mcap", text)
    events = open_message_log(log).load({TOPIC})[TOPIC].messages()
    assert [(m.request[0].a, m.request[0].b, m.response[0].sum) for m in events] == [
        (k, 2 * k, 3 * k) for k in range(5)
    ]
    assert [m.info.stamp.sec for m in events] == [10 + k for k in range(5)]
    assert list(events[1].info.client_gid) == list(range(16))
    shown = ok(invoke("inspect", log)).stdout
    assert f"{TOPIC}.response[0].sum" in shown and "/ft_sensor/wrench.wrench.force.z" in shown
    ok(invoke("estimate", log, "-o", tmp_path / "out", "--no-plots"))
    ok(invoke("estimate", log, "-o", tmp_path / "out2", "--no-plots", "--signal", f"command={TOPIC}.response[0].sum"))


def test_an_undecodable_service_event_is_listed_with_its_reason(tmp_path):
    log = write_log(tmp_path / "run.mcap", "int64 a\n---\n---\nint64 sum\n")  # two separators: not a service
    shown = ok(invoke("inspect", log)).stdout
    assert f"{TOPIC}  " in shown  # still in the table of topics
    line = next(x for x in shown.splitlines() if x.startswith(f"  {TOPIC}: none listed, "))
    assert "cannot decode the messages of" in line and "Could not parse" in line
    assert "/ft_sensor/wrench.wrench.force.z" in shown and "/force_controller/command.data" in shown
    ok(invoke("estimate", log, "-o", tmp_path / "out", "--no-plots"))

"""Malformed message definitions in an MCAP file never crash ``inspect`` or ``estimate``.

The messages stay valid (a WrenchStamped force topic, a Float64 command, a custom status topic);
only the schema text of one of them is mutated or generated: bad names and field definitions,
``---`` separators, non-UTF-8 bytes, empty text, a type that includes itself, huge arrays, in the
ros2msg, ros2idl and ros1msg encodings. Each command exits 0, or prints exactly one ``Error: ...``
line with exit status 1; it never shows a traceback, never hangs and leaves nothing behind. A
damaged schema of the status topic must not stop anything else: ``estimate`` still succeeds and
``inspect`` still lists the force topic's fields.
"""

from __future__ import annotations

import signal
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hypothesis import event, example, given, settings
from hypothesis import strategies as st

from tests.cli_helpers import invoke
from tests.robustness.fuzzkit import ROBUST_FILES
from tests.robustness.schema_logs import SEP, STATUS_TEXT, write_log

FEW = settings(ROBUST_FILES, max_examples=30)
FRAGMENTS = [
    "---",
    "---\nint64 sum",
    "int64 a\n---\nint64 b\n---\nint64 c",
    "float64 9bad",
    "int64 a b c",
    "Foo/Bar/Baz x",
    "my_pkg/Status self",
    "my_pkg/Part part",
    "Missing thing",
    "string[1000000000] many",
    "my_pkg/Part[1000000000] parts",
    "my_pkg/Part[<=1000000000] bounded",
    "float64[99999999999999999] huge",
    "int32 X = abc",
    "int32 class",
    "uint8 Y=1\nuint8 Y=2",
    "string<=-1 s",
    f"{SEP}\nMSG: my_pkg/Part\nmy_pkg/Status back",
    f"{SEP}\nMSG: my_pkg/Part\nmy_pkg/Part again",
    f"{SEP}\nMSG: my_pkg/Part\n",
    f"{SEP}\nMSG:\n",
    SEP,
    "module my_pkg { module msg { struct Status { double level; }; }; };",
    "module my_pkg { struct",
    "#include <x.idl>\ntypedef sequence<Status> S;",
    "\u00e9\u00df\u2603",
    "",
]


@st.composite
def schema_texts(draw) -> bytes:
    """Schema text: the valid one damaged, or fragments of bad definitions around parts of it."""
    base = STATUS_TEXT.encode()
    how = draw(st.sampled_from(["fragments", "flip", "cut", "bytes"]))
    if how == "flip":
        out = bytearray(base)
        for _ in range(draw(st.integers(1, 6))):
            out[draw(st.integers(0, len(out) - 1))] ^= 1 << draw(st.integers(0, 7))
        return bytes(out)
    if how == "cut":
        return base[: draw(st.integers(0, len(base) - 1))]
    if how == "bytes":
        return draw(st.binary(max_size=64))
    parts = draw(st.lists(st.sampled_from(FRAGMENTS), min_size=1, max_size=4))
    keep = draw(st.booleans())
    return ("\n".join(([STATUS_TEXT] if keep else []) + parts) + "\n").encode()


@contextmanager
def _no_hang(seconds: int = 60) -> Iterator[None]:
    def stop(*_):
        raise TimeoutError(f"the command did not finish within {seconds} s")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _run(*args: str):
    """The command's result; exit 0, or one 'Error: ' line and exit 1, never a traceback."""
    with _no_hang():
        result = invoke(*args)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert "Traceback" not in result.output
    if result.exit_code != 0:
        assert result.exit_code == 1, result.output
        lines = result.stderr.strip().split("\n")
        assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    return result


def check_commands(topic: str, encoding: str, text: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        log = write_log(root / "run.mcap", topic, encoding, text)
        before = sorted(p.name for p in root.iterdir())
        shown = _run("inspect", log)
        assert sorted(p.name for p in root.iterdir()) == before  # inspect writes nothing
        out = root / "out"
        est = _run("estimate", log, "-o", out, "--no-plots")
        if est.exit_code:
            assert not out.exists()
        event(f"inspect {shown.exit_code}, estimate {est.exit_code}")
        if topic == "/probe/status":  # only the status topic's schema is damaged: nothing else may suffer
            assert shown.exit_code == 0, shown.stderr
            assert "/ft_sensor/wrench.wrench.force.z" in shown.stdout
            assert "/force_controller/command.data" in shown.stdout
            assert est.exit_code == 0, est.stderr
            status_fields = "/probe/status.level" in shown.stdout
            assert status_fields or "/probe/status: none listed, " in shown.stdout, shown.stdout


TOPICS = ["/probe/status", "/probe/status", "/force_controller/command", "/ft_sensor/wrench"]


@FEW
@given(topic=st.sampled_from(TOPICS), encoding=st.sampled_from(["ros2msg", "ros2idl", "ros1msg"]), text=schema_texts())
@example(topic="/probe/status", encoding="ros2msg", text=b"string[1000000000] many\n")
@example(
    topic="/probe/status", encoding="ros2msg", text=f"my_pkg/Part[1000000000] p\n{SEP}\nMSG: my_pkg/Part\n".encode()
)
@example(topic="/probe/status", encoding="ros2msg", text=b"my_pkg/Status self\n")
@example(topic="/probe/status", encoding="ros2msg", text=b"float64 level\n---\nint64 sum\n")
@example(topic="/probe/status", encoding="ros2msg", text=b"\xff\xfefloat64 level\n")
@example(topic="/probe/status", encoding="ros2msg", text=b"")
@example(topic="/ft_sensor/wrench", encoding="ros2msg", text=b"int64 a\n---\nint64 b\n")
@example(topic="/force_controller/command", encoding="ros2idl", text=b"module std_msgs { struct")
def test_malformed_schemas_give_one_line_at_most(topic, encoding, text):
    check_commands(topic, encoding, text)


def test_the_valid_log_shows_every_topic_s_fields():
    """The property above is not vacuous: the undamaged file decodes every topic."""
    with tempfile.TemporaryDirectory() as tmp:
        log = write_log(Path(tmp) / "run.mcap", "", "", b"")
        shown = _run("inspect", log)
        assert shown.exit_code == 0
        for field in (
            "/probe/status.level",
            "/probe/status.counts[2]",
            "/probe/status.part.id",
            "/ft_sensor/wrench.wrench.force.z",
        ):
            assert field in shown.stdout, shown.stdout
        assert "none listed" not in shown.stdout

"""Whole-topic numpy decoding must give exactly what rosbags' per-message deserialisers give.

Every payload is made by rosbags' own serialisers (CDR for ROS 2, the ROS 1 wire format), and the
reference values are read back with rosbags' deserialisers, so the fast columns are checked against
an independent decoder, bit for bit.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from stiffcli.errors import LogFormatError, MissingSignalError
from stiffcli.io.messages.fixed import FAST_TYPES, fixed_topic
from stiffcli.io.messages.paths import parse_path
from stiffcli.io.messages.payloads import Payloads, ragged_take
from stiffcli.io.messages.topics import TopicData, TopicInfo, extract, numeric_fields
from tests.message_logs import ROS1, ROS2, float64, leaf, multiarray, pose_stamped, wrench_stamped

N = 64
STORES = {"cdr": ROS2, "ros1": ROS1}
WRENCH = "geometry_msgs/msg/WrenchStamped"
POSE = "geometry_msgs/msg/PoseStamped"
FLOAT64 = "std_msgs/msg/Float64"
ARRAY = "std_msgs/msg/Float64MultiArray"


def serialize(encoding, msg, msgtype):
    store = STORES[encoding]
    data = store.serialize_cdr(msg, msgtype) if encoding == "cdr" else store.serialize_ros1(msg, msgtype)
    return bytes(data)


def deserialize(encoding, data, msgtype):
    store = STORES[encoding]
    return store.deserialize_cdr(data, msgtype) if encoding == "cdr" else store.deserialize_ros1(data, msgtype)


def topic(name, msgtype, encoding, payloads, *, decode_as=None):
    """TopicData as the readers build it; ``decode_as`` decodes with another type than the declared one."""
    real = decode_as or msgtype
    return TopicData(
        info=TopicInfo(name, msgtype, encoding, len(payloads)),
        log_ns=np.arange(len(payloads), dtype=np.int64),
        payloads=payloads,
        decode=lambda data: deserialize(encoding, data, real),
    )


def random_stamps(rng, encoding, n):
    # ROS 2 seconds are int32 (may be negative); ROS 1 seconds are uint32 on the wire, but rosbags
    # writes and reads them as int32, so stay below 2**31 there (see the xfail test at the end)
    lo, hi = (-(2**31), 2**31 - 1) if encoding == "cdr" else (0, 2**31 - 1)
    sec = rng.integers(lo, hi, size=n, endpoint=True)
    sec[:2] = (lo, hi)
    nsec = rng.integers(0, 999_999_999, size=n, endpoint=True)
    nsec[:2] = (999_999_999, 0)
    return [int(s) * 1_000_000_000 + int(ns) for s, ns in zip(sec, nsec, strict=True)]


def awkward_doubles(rng, shape):
    x = rng.normal(scale=50.0, size=shape)
    flat = x.reshape(-1)
    flat[:6] = (0.0, -0.0, 5e-324, -1.7976931348623157e308, np.inf, -np.inf)[: flat.size]
    return x


def header_fields(encoding):
    return ["header.stamp.sec", "header.stamp.nanosec"] + (["header.seq"] if encoding == "ros1" else [])


def make_topic(kind, encoding, rng, *, frame_id="ft_link", n_array=3, dims=()):
    """Payloads of one topic with a fixed layout, and the field paths a decoder must expose."""
    store = STORES[encoding]
    if kind == FLOAT64:
        values = awkward_doubles(rng, N)
        msgs = [float64(store, v) for v in values]
        expected = ["data"]
    elif kind == WRENCH:
        stamps, v = random_stamps(rng, encoding, N), awkward_doubles(rng, (N, 6))
        msgs = [
            wrench_stamped(store, s, v[k, :3], v[k, 3:], frame_id=frame_id, seq=k * 7919) for k, s in enumerate(stamps)
        ]
        expected = header_fields(encoding) + [f"wrench.{p}.{a}" for p in ("force", "torque") for a in "xyz"]
    elif kind == POSE:
        stamps, v = random_stamps(rng, encoding, N), awkward_doubles(rng, (N, 7))
        msgs = [pose_stamped(store, s, v[k, :3], v[k, 3:], frame_id=frame_id, seq=k) for k, s in enumerate(stamps)]
        expected = header_fields(encoding) + [f"pose.position.{a}" for a in "xyz"]
        expected += [f"pose.orientation.{a}" for a in "xyzw"]
    else:
        values = awkward_doubles(rng, (N, n_array))
        msgs = [multiarray(store, values[k], dims) for k in range(N)]
        expected = [f"data[{i}]" for i in range(n_array)]
    return [serialize(encoding, m, kind) for m in msgs], expected


CASES = [
    (FLOAT64, {}),
    (WRENCH, {"frame_id": "ft_sensor_link"}),
    (WRENCH, {"frame_id": ""}),
    (WRENCH, {"frame_id": "abc"}),  # a string that ends exactly on the 4-byte boundary in CDR
    (POSE, {"frame_id": "base_link"}),
    (POSE, {"frame_id": "a"}),
    (ARRAY, {"n_array": 3}),
    (ARRAY, {"n_array": 1, "dims": [("rows", 1, 1)]}),
    (ARRAY, {"n_array": 6, "dims": [("rows", 2, 6), ("cols", 3, 3)]}),
]


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@pytest.mark.parametrize(("kind", "options"), CASES)
def test_fast_columns_equal_rosbags_deserialize(kind, options, encoding):
    rng = np.random.default_rng(zlib.crc32(f"{kind} {encoding} {options}".encode()))  # stable across runs
    payloads, expected = make_topic(kind, encoding, rng, **options)
    fixed = fixed_topic(payloads, kind, encoding)
    assert fixed is not None
    assert sorted(fixed.fields()) == sorted(expected)
    msgs = [deserialize(encoding, p, kind) for p in payloads]
    for field in expected:
        want = np.array([float(leaf(m, field)) for m in msgs])
        got = fixed.column(field)
        assert got.dtype == np.float64 and got.shape == (N,)
        assert np.array_equal(got, want), field
    assert fixed.column("no.such.field") is None
    stamps = fixed.stamps_ns()
    if kind in (WRENCH, POSE):
        want = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs], dtype=np.int64)
        assert stamps.dtype == np.int64
        assert np.array_equal(stamps, want)
    else:
        assert stamps is None


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
@pytest.mark.parametrize(("kind", "options"), CASES)
def test_extract_fast_and_generic_agree(kind, options, encoding):
    """The same payloads through the fast path and through rosbags' deserialiser (declared under the
    ROS 1 style name, which the fast path does not know) give identical arrays for every numeric field."""
    rng = np.random.default_rng(17)
    payloads, _ = make_topic(kind, encoding, rng, **options)
    fast = topic("/t", kind, encoding, payloads)
    generic = topic("/t", kind.replace("/msg/", "/"), encoding, payloads, decode_as=kind)
    assert fast.fixed is not None and generic.fixed is None
    fields = list(numeric_fields(deserialize(encoding, payloads[0], kind)))
    for f in fast.fixed.fields():
        assert f in fields  # every fast column is a path inspect offers
    for f in fields:
        path = parse_path(f"/t.{f}")
        assert np.array_equal(extract(fast, path), extract(generic, path)), f
    if kind in (WRENCH, POSE):
        assert np.array_equal(fast.header_ns(), generic.header_ns())
    else:
        assert fast.header_ns() is None and generic.header_ns() is None


# --- layouts the fast path must refuse ------------------------------------------------------------


def _wrenches(encoding, frames, rng):
    store = STORES[encoding]
    forces = rng.normal(size=(len(frames), 3))
    msgs = [wrench_stamped(store, 1_000_000_000 + k, forces[k], frame_id=f, seq=k) for k, f in enumerate(frames)]
    return [serialize(encoding, m, WRENCH) for m in msgs], forces


def _assert_wrench_agrees(encoding, payloads, forces):
    """The fast topic's columns and stamps equal rosbags' deserialiser, field by field."""
    fast = topic("/ft", WRENCH, encoding, payloads)
    generic = topic("/ft", "geometry_msgs/WrenchStamped", encoding, payloads, decode_as=WRENCH)
    assert fast.fixed is not None and generic.fixed is None
    for i, axis in enumerate("xyz"):
        assert np.array_equal(extract(fast, parse_path(f"/ft.wrench.force.{axis}")), forces[:, i])
    for f in fast.fixed.fields():
        assert np.array_equal(extract(fast, parse_path(f"/ft.{f}")), extract(generic, parse_path(f"/ft.{f}")))
    assert np.array_equal(fast.header_ns(), generic.header_ns())
    assert np.array_equal(fast.header_ns(), 1_000_000_000 + np.arange(len(payloads)))


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_varying_frame_id_lengths_are_decoded_by_group(encoding):
    rng = np.random.default_rng(1)
    frames = ["ft", "ft_sensor_link", "ft", "x", "ft_sensor_link"] * 5
    payloads, forces = _wrenches(encoding, frames, rng)
    assert len({len(p) for p in payloads}) >= 2  # precondition: several payload lengths
    fixed = fixed_topic(payloads, WRENCH, encoding)
    assert fixed is not None and len(fixed.groups) == 3
    _assert_wrench_agrees(encoding, payloads, forces)


def test_frame_ids_padded_to_one_length_are_told_apart_by_their_length_prefix():
    """In CDR "a" and "abc" give payloads of the same length (padding before the doubles): the length
    prefix of frame_id is what tells the layouts apart."""
    rng = np.random.default_rng(2)
    payloads, forces = _wrenches("cdr", ["a", "abc", "ab", "a"], rng)
    assert len({len(p) for p in payloads}) == 1  # precondition: one payload length
    assert len(fixed_topic(payloads, WRENCH, "cdr").groups) == 3
    _assert_wrench_agrees("cdr", payloads, forces)


def test_too_many_layouts_fall_back():
    rng = np.random.default_rng(7)
    frames = ["f" * k for k in range(40)]  # 40 frame_id lengths
    payloads, forces = _wrenches("ros1", frames, rng)
    assert fixed_topic(payloads, WRENCH, "ros1") is None
    t = topic("/ft", WRENCH, "ros1", payloads)
    assert np.array_equal(extract(t, parse_path("/ft.wrench.force.z")), forces[:, 2])


def test_same_length_frame_ids_keep_the_fast_path():
    rng = np.random.default_rng(3)
    payloads, forces = _wrenches("cdr", ["left", "rite"] * 4, rng)
    fixed = fixed_topic(payloads, WRENCH, "cdr")
    assert fixed is not None
    assert np.array_equal(fixed.column("wrench.force.y"), forces[:, 1])


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_varying_array_length_falls_back(encoding):
    store = STORES[encoding]
    rng = np.random.default_rng(4)
    rows = [rng.normal(size=3 if k % 2 else 2) for k in range(10)]
    payloads = [serialize(encoding, multiarray(store, r), ARRAY) for r in rows]
    assert fixed_topic(payloads, ARRAY, encoding) is None
    t = topic("/u", ARRAY, encoding, payloads)
    assert np.array_equal(extract(t, parse_path("/u.data[1]")), np.array([r[1] for r in rows]))
    with pytest.raises(MissingSignalError, match=r"index out of range in message 0 of /u"):
        extract(t, parse_path("/u.data[2]"))  # the first message has two entries only


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_same_length_but_other_array_layout_falls_back(encoding):
    """A dimension label 8 bytes longer and one double fewer: equal payload lengths, other offsets."""
    store = STORES[encoding]
    a = serialize(encoding, multiarray(store, [1.0, 2.0], [("abcdefgh", 2, 2)]), ARRAY)
    b = serialize(encoding, multiarray(store, [3.0, 4.0, 5.0], [("", 3, 3)]), ARRAY)
    assert len(a) == len(b)  # precondition
    assert fixed_topic([a, b], ARRAY, encoding) is None
    t = topic("/u", ARRAY, encoding, [a, b])
    assert np.array_equal(extract(t, parse_path("/u.data[1]")), [2.0, 4.0])


def test_big_endian_cdr_falls_back_and_decodes():
    rng = np.random.default_rng(5)
    values = rng.normal(size=12)
    forces = rng.normal(size=(12, 3))
    be = [bytes(ROS2.serialize_cdr(float64(ROS2, v), FLOAT64, little_endian=False)) for v in values]
    assert all(p[:4] == b"\x00\x00\x00\x00" for p in be)  # precondition: CDR_BE encapsulation
    assert fixed_topic(be, FLOAT64, "cdr") is None
    assert np.array_equal(extract(topic("/f", FLOAT64, "cdr", be), parse_path("/f.data")), values)

    msgs = [wrench_stamped(ROS2, 5_000_000_123 + k, forces[k]) for k in range(12)]
    be_w = [bytes(ROS2.serialize_cdr(m, WRENCH, little_endian=False)) for m in msgs]
    assert fixed_topic(be_w, WRENCH, "cdr") is None
    t = topic("/ft", WRENCH, "cdr", be_w)
    assert np.array_equal(extract(t, parse_path("/ft.wrench.force.x")), forces[:, 0])
    assert np.array_equal(t.header_ns(), 5_000_000_123 + np.arange(12))


def test_one_big_endian_message_among_little_endian_ones_falls_back():
    values = np.array([1.5, -2.25, 3.125, 4.0])
    payloads = [
        bytes(ROS2.serialize_cdr(float64(ROS2, v), FLOAT64, little_endian=(k != 2))) for k, v in enumerate(values)
    ]
    assert fixed_topic(payloads, FLOAT64, "cdr") is None
    assert np.array_equal(extract(topic("/f", FLOAT64, "cdr", payloads), parse_path("/f.data")), values)


@pytest.mark.parametrize(
    ("msgtype", "encoding"),
    [
        ("std_msgs/msg/Float32", "cdr"),
        ("sensor_msgs/msg/JointState", "cdr"),
        ("my_pkg/msg/Sensor", "ros1"),
        ("geometry_msgs/WrenchStamped", "ros1"),  # not normalised: the readers normalise first
        (FLOAT64, "json"),
        (FLOAT64, "protobuf"),
    ],
)
def test_unknown_types_and_encodings_fall_back(msgtype, encoding):
    payloads = [serialize("cdr", float64(ROS2, 1.0), FLOAT64)] * 3
    assert fixed_topic(payloads, msgtype, encoding) is None


def test_fast_types_are_the_four_documented_ones():
    assert set(FAST_TYPES) == {FLOAT64, WRENCH, POSE, ARRAY}


def test_no_payloads_give_no_fast_topic():
    assert fixed_topic([], FLOAT64, "cdr") is None


def test_payloads_too_short_for_the_layout():
    """Cut-off payloads: the fast path refuses them and the generic decoder reports a format error."""
    whole = serialize("cdr", wrench_stamped(ROS2, 1, (1.0, 2.0, 3.0)), WRENCH)
    cut = [whole[:30]] * 4
    assert fixed_topic(cut, WRENCH, "cdr") is None
    with pytest.raises(LogFormatError, match=r"cannot decode the messages of /ft"):
        extract(topic("/ft", WRENCH, "cdr", cut), parse_path("/ft.wrench.force.z"))


def test_float64_in_ros1_has_no_encapsulation_header():
    """ROS 1 payloads start with the data itself; CDR ones 4 bytes later."""
    r1 = serialize("ros1", float64(ROS1, 2.5), FLOAT64)
    cdr = serialize("cdr", float64(ROS2, 2.5), FLOAT64)
    assert len(r1) == 8 and len(cdr) == 12
    assert fixed_topic([r1], FLOAT64, "ros1").column("data")[0] == 2.5
    assert fixed_topic([cdr], FLOAT64, "cdr").column("data")[0] == 2.5
    assert fixed_topic([r1 + b"\x00" * 4], FLOAT64, "cdr") is None  # no CDR header: refused, not misread


def test_ros1_stamps_past_2038_agree_between_fast_and_generic():
    whole = bytearray(serialize("ros1", wrench_stamped(ROS1, 7), WRENCH))
    whole[4:8] = (2**32 - 1).to_bytes(4, "little")  # secs = 4294967295
    payloads = [bytes(whole)] * 2
    fast = topic("/ft", WRENCH, "ros1", payloads)
    generic = topic("/ft", "geometry_msgs/WrenchStamped", "ros1", payloads, decode_as=WRENCH)
    assert fast.fixed is not None and generic.fixed is None
    assert np.array_equal(fast.header_ns(), generic.header_ns())


# --- Payloads: a topic's payloads as one byte array and offsets, as the raw readers give them --------


def test_payloads_behave_as_the_list_of_bytes():
    rng = np.random.default_rng(8)
    items = [bytes(rng.integers(0, 256, size=int(n), dtype=np.uint8)) for n in rng.integers(0, 40, size=50)]
    p = Payloads.from_list(items)
    assert len(p) == 50 and list(p) == items and p[-1] == items[-1] and p[3:7] == items[3:7]
    order = rng.permutation(50)
    assert list(p.take(order)) == [items[i] for i in order]
    halves = Payloads.concat([Payloads.from_list(items[:20]), Payloads.from_list(items[20:])])
    assert list(halves) == items
    with pytest.raises(IndexError):
        p[50]


def test_ragged_take_equals_slicing_and_refuses_pieces_past_the_end():
    rng = np.random.default_rng(9)
    buf = rng.integers(0, 256, size=500, dtype=np.uint8)
    starts = np.sort(rng.choice(450, size=30, replace=False))
    lengths = rng.integers(0, 50, size=30)
    data, offsets = ragged_take(buf, starts, lengths)
    for k in range(30):
        assert data[offsets[k] : offsets[k + 1]].tobytes() == buf[starts[k] : starts[k] + lengths[k]].tobytes()
    with pytest.raises(ValueError, match="past the end"):
        ragged_take(buf, np.array([490]), np.array([20]))


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_fixed_topic_on_payloads_equals_on_a_list(encoding):
    rng = np.random.default_rng(10)
    payloads, forces = _wrenches(encoding, ["ft", "ft_sensor_link", "abc", "a"] * 6, rng)
    on_list = fixed_topic(payloads, WRENCH, encoding)
    on_array = fixed_topic(Payloads.from_list(payloads), WRENCH, encoding)
    assert on_list is not None and on_array is not None
    for f in on_list.fields():
        assert np.array_equal(on_list.column(f), on_array.column(f))
    assert np.array_equal(on_array.column("wrench.force.x"), forces[:, 0])
    assert np.array_equal(on_list.stamps_ns(), on_array.stamps_ns())

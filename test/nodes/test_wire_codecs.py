"""The 1 kHz topics' CDR codecs (JointStateIO.encode/decode, WrenchIO) against rclpy's own."""

from __future__ import annotations

import itertools
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from kinova_safe_compliance.wire import (DecodedJointState, DecodedWrench, JointStateError, JointStateIO,
                                         WrenchDecodeError, WrenchIO, WrenchValueError, typestore)

FIELDS = ("position", "velocity", "effort")
STAMP = Time(sec=1_797_000_123, nanosec=456_789)
IO = JointStateIO()
LAYOUTS = [dict(zip(FIELDS, present)) for present in itertools.product((False, True), repeat=3)]


def _make(stamp, frame_id="", **values) -> JointState:
    """The rclpy message ``IO.encode`` should write the bytes of."""
    msg = JointState(name=IO.joints, **{field: array.tolist() for field, array in values.items()})
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    return msg


def _values(layout) -> dict:
    rng = np.random.default_rng(sum(layout.values()))
    return {field: rng.normal(size=7) for field, present in layout.items() if present}


def _same(decoded, msg: JointState) -> bool:
    stamps = decoded.header.stamp, msg.header.stamp
    return (stamps[0].sec == stamps[1].sec and stamps[0].nanosec == stamps[1].nanosec
            and decoded.header.frame_id == msg.header.frame_id and list(decoded.name) == list(msg.name)
            and all(np.array_equal(np.asarray(getattr(decoded, f)), np.asarray(getattr(msg, f))) for f in FIELDS))


@pytest.mark.parametrize("frame_id", ["", "base", "abc", "tool_ü"])
@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda layout: "+".join(f[0] for f in FIELDS if layout[f]) or "none")
def test_encoded_joint_state_is_what_rclpy_reads_and_rclpys_bytes_decode_directly(layout, frame_id):
    values = _values(layout)
    msg = _make(STAMP, frame_id, **values)
    ours = IO.encode(STAMP, frame_id, **values)
    assert _same(deserialize_message(ours, JointState), msg)
    theirs = serialize_message(msg)  # uninitialised padding and trailing slack included
    decoded = IO.decode(theirs)
    assert isinstance(decoded, DecodedJointState)  # the direct path, not the fallback
    assert _same(decoded, msg)
    assert _same(IO.decode(ours), msg)


def test_decoded_joint_state_reads_like_the_message():
    values = _values(dict(position=True, velocity=True, effort=True))
    raw = IO.encode(STAMP, **values)
    for got, want in zip(IO.read(IO.decode(raw)), values.values()):
        assert np.array_equal(got, want)


@pytest.mark.parametrize("names", [["joint_2", "joint_1", "joint_3", "joint_4", "joint_5", "joint_6", "joint_7"],
                                   ["joint_1"], ["j1", "j2", "j3", "j4", "j5", "j6", "j7"]])
def test_other_names_are_read_field_by_field_and_rejected_as_before(names):
    msg = JointState(name=names, position=[0.0] * len(names))
    decoded = IO.decode(serialize_message(msg))
    assert isinstance(decoded, DecodedJointState) and decoded.name == names
    with pytest.raises(JointStateError, match="joint names must be"):
        IO.read(decoded, ("position",))


def test_the_field_by_field_reader_reads_what_rclpy_reads():
    rng = np.random.default_rng(3)
    for k in range(200):
        n = int(rng.integers(0, 9))
        names = ["".join(rng.choice(list("abcxyz_é"), size=int(rng.integers(1, 12)))) for _ in range(n)]
        arrays = [rng.normal(size=int(rng.integers(0, 10))).tolist() for _ in range(3)]
        msg = JointState(name=names, position=arrays[0], velocity=arrays[1], effort=arrays[2])
        msg.header.frame_id = "f" * int(rng.integers(0, 6))
        msg.header.stamp = Time(sec=k, nanosec=7 * k)
        raw = serialize_message(msg)
        mine, theirs = IO.decode(raw), deserialize_message(raw, JointState)
        assert (mine.header.frame_id, tuple(mine.header.stamp)) == (theirs.header.frame_id, (k, 7 * k))
        assert list(mine.name) == list(theirs.name)
        for field in ("position", "velocity", "effort"):
            assert np.array_equal(getattr(mine, field), np.array(getattr(theirs, field)))


def test_wrong_lengths_and_non_finite_values_are_caught_after_decoding():
    short = JointState(name=IO.joints, position=[0.0] * 6)
    with pytest.raises(JointStateError, match="position must have 7 values"):
        IO.read(IO.decode(serialize_message(short)), ("position",))
    raw = bytearray(IO.encode(STAMP, position=np.zeros(7)))  # ..., last position, 0 velocities, 0 efforts
    struct.pack_into("<d", raw, len(raw) - 16, float("nan"))
    decoded = IO.decode(bytes(raw))
    assert isinstance(decoded, DecodedJointState) and np.isnan(decoded.position[-1])
    with pytest.raises(JointStateError, match="non-finite"):
        IO.read(decoded, ("position",))


def test_encode_refuses_non_finite_values_and_wrong_lengths():
    with pytest.raises(JointStateError, match="refusing to publish effort"):
        IO.encode(STAMP, effort=[0.0, 1.0, np.inf, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(JointStateError, match="refusing to publish position"):
        IO.encode(STAMP, position=np.zeros(6))


@pytest.mark.parametrize("frame_id", ["", "ft_frame", "abc", "abcd", "tool_frame_x"])
def test_wrench_codec_round_trips_with_rclpy(frame_id):
    wrench = (1.5, -2.0, 3.25, 0.1, -0.2, 0.3)
    msg = WrenchStamped()
    msg.header.stamp, msg.header.frame_id = STAMP, frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = wrench
    ours = WrenchIO(frame_id).encode(STAMP, wrench)
    assert deserialize_message(ours, WrenchStamped) == msg
    for raw in (ours, serialize_message(msg)):
        decoded = WrenchIO.decode(raw)
        assert isinstance(decoded, DecodedWrench)
        assert decoded.header.frame_id == frame_id and tuple(decoded.header.stamp) == (STAMP.sec, STAMP.nanosec)
        assert (*decoded.wrench.force, *decoded.wrench.torque) == wrench


def test_wrench_encode_refuses_non_finite_and_short_wrenches():
    io = WrenchIO("ft_frame")
    with pytest.raises(WrenchValueError, match="refusing"):
        io.encode(STAMP, (0.0, float("nan"), 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(WrenchValueError, match="refusing"):
        io.encode(STAMP, (0.0,) * 5)
    with pytest.raises(WrenchValueError, match="refusing"):
        io.encode(STAMP, (1e308, 1e308, float("inf"), 0.0, 0.0, 0.0))
    huge = (1e308, 1e308, 0.0, 0.0, 0.0, 0.0)  # finite, though their sum overflows
    assert WrenchIO.decode(io.encode(STAMP, huge)).wrench.force.x == 1e308


def test_anything_but_little_endian_cdr_goes_to_rosbags(monkeypatch):
    from kinova_safe_compliance.wire import joint_state, wrench

    calls = []
    fake = lambda raw, kind: calls.append(kind) or "rosbags"  # noqa: E731
    monkeypatch.setattr(joint_state, "deserialize", fake)
    monkeypatch.setattr(wrench, "deserialize", fake)
    big_endian = b"\x00\x00\x00\x00" + IO.encode(STAMP, effort=np.zeros(7))[4:]
    assert IO.decode(big_endian) == "rosbags"
    assert WrenchIO.decode(b"\x00\x00\x00\x00" + WrenchIO("f").encode(STAMP, (0.0,) * 6)[4:]) == "rosbags"
    assert calls == ["sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped"]


def test_big_endian_cdr_reads_like_the_little_endian_message():
    values = _values(dict(position=True, velocity=True, effort=True))
    store = typestore()
    little = IO.encode(STAMP, "base", **values)
    big = bytes(store.serialize_cdr(store.deserialize_cdr(little, "sensor_msgs/msg/JointState"),
                                    "sensor_msgs/msg/JointState", little_endian=False))
    assert big[:2] == b"\x00\x00"
    decoded = IO.decode(big)
    assert not isinstance(decoded, DecodedJointState) and _same(decoded, _make(STAMP, "base", **values))
    for got, want in zip(IO.read(decoded), values.values()):
        assert np.array_equal(got, want)
    wrench = (1.5, -2.0, 3.25, 0.1, -0.2, 0.3)
    little = WrenchIO("ft_frame").encode(STAMP, wrench)
    big = bytes(store.serialize_cdr(store.deserialize_cdr(little, "geometry_msgs/msg/WrenchStamped"),
                                    "geometry_msgs/msg/WrenchStamped", little_endian=False))
    decoded = WrenchIO.decode(big)
    f, m = decoded.wrench.force, decoded.wrench.torque
    assert decoded.header.frame_id == "ft_frame" and (f.x, f.y, f.z, m.x, m.y, m.z) == wrench


@pytest.mark.parametrize("raw", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 37,
                                 b"\x00\x00\x00\x00" + b"\x00" * 12 + b"\xff\xff\xff\x7f"])
def test_bytes_that_are_no_message_raise_the_codecs_typed_error(raw):
    with pytest.raises(JointStateError, match="are not a sensor_msgs/JointState") as caught:
        IO.decode(raw)
    assert caught.value.cause == "undecodable"
    with pytest.raises(WrenchDecodeError, match="are not a geometry_msgs/WrenchStamped") as caught:
        WrenchIO.decode(raw)
    assert caught.value.cause == "undecodable"


def test_read_names_the_cause_of_each_rejection():
    causes = {}
    for label, kwargs in (("length", {"position": np.zeros(6)}), ("non_finite", {"position": np.full(7, np.nan)})):
        msg = JointState(name=[f"joint_{i}" for i in range(1, 8)], **{k: v.tolist() for k, v in kwargs.items()})
        with pytest.raises(JointStateError) as caught:
            IO.read(msg, ("position",))
        causes[label] = caught.value.cause
    with pytest.raises(JointStateError) as caught:
        IO.read(JointState(name=["a"]), ("position",))
    causes["names"] = caught.value.cause
    assert causes == {"length": "length", "non_finite": "non_finite", "names": "names"}

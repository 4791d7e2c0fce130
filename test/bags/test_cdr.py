"""The replay's fast CDR: the same bytes as rosbags when writing, the same values as rclpy's when reading."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from kinova_safe_compliance.bags import TYPESTORE, BagError
from kinova_safe_compliance.bags.cdr import JointStateEncoder, WrenchEncoder, decode_joint_state, decode_wrench
from kinova_safe_compliance.wire import Stamp, decode_batch

NAMES = [f"joint_{i}" for i in range(1, 8)]


def test_encoders_write_what_rosbags_writes():
    rng = np.random.default_rng(3)
    js, ws = JointStateEncoder(NAMES), WrenchEncoder("ft_frame")
    for sec, nanosec in ((0, 0), (12, 999_000_000), (1_790_000_000, 123)):
        effort, wrench = rng.normal(size=7), rng.normal(size=6) * 1e3
        raw = js.encode(Stamp(sec, nanosec), effort)
        msg = TYPESTORE.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
        assert bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")) == raw
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (sec, nanosec, "")
        assert list(msg.name) == NAMES and msg.position.size == msg.velocity.size == 0
        assert msg.effort.tobytes() == effort.tobytes()
        raw = ws.encode(Stamp(sec, nanosec), wrench)
        msg = TYPESTORE.deserialize_cdr(raw, "geometry_msgs/msg/WrenchStamped")
        assert bytes(TYPESTORE.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")) == raw
        f, m = msg.wrench.force, msg.wrench.torque
        assert np.array([f.x, f.y, f.z, m.x, m.y, m.z]).tobytes() == wrench.tobytes()
    with pytest.raises(BagError):
        js.encode(Stamp(0, 0), np.zeros(6))


@pytest.mark.parametrize("fields", [((), (), [1.5] * 7), ([0.1] * 7, [0.2] * 7, [0.3] * 7), ([1.0], (), ()),
                                    ((), (), ())])
def test_decoders_read_rclpy_bytes_whatever_the_padding(fields):
    """rclpy leaves padding bytes uninitialised and the buffer longer: the values still decode exactly."""
    position, velocity, effort = fields
    msg = JointState(name=NAMES[: max(1, len(effort) or len(position) or 1)], position=list(position),
                     velocity=list(velocity), effort=list(effort))
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 5, 77, "abc"
    decoded = decode_joint_state(bytes(serialize_message(msg)))
    assert decoded.header.stamp == (5, 77) and decoded.header.frame_id == "abc"
    assert decoded.name == list(msg.name)
    for field in ("position", "velocity", "effort"):
        assert getattr(decoded, field).tobytes() == np.array(getattr(msg, field), dtype=float).tobytes()
    w = WrenchStamped()
    w.header.frame_id, w.wrench.force.y, w.wrench.torque.z = "ft_frame", -2.5, 1e-300
    decoded = decode_wrench(bytes(serialize_message(w)))
    assert decoded.header.frame_id == "ft_frame" and decoded.wrench.force.y == -2.5
    assert decoded.wrench.torque.z == 1e-300


def test_garbage_is_a_bag_error():
    for raw in (b"\x00\x01\x00\x00\xff\xff\xff\x7f", b"\x00\x01", b"\x00\x01\x00\x00" + b"\x01" * 40):
        with pytest.raises(BagError, match="cannot decode"):
            decode_joint_state(raw)
        with pytest.raises(BagError, match="cannot decode"):
            decode_wrench(raw[:12])


def _rclpy_joint_state(k, names=NAMES, n=7, frame=""):
    msg = JointState(name=list(names), position=[0.1 * k + i for i in range(n)],
                     velocity=[-0.2 * k - i for i in range(n)], effort=[1e-3 * k * i for i in range(n)])
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = k // 1000, (k % 1000) * 1_000_000 + 7, frame
    return bytes(serialize_message(msg))


def _rclpy_wrench(k, frame="ft_frame"):
    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id = k, 3 * k, frame
    w.wrench.force.x, w.wrench.torque.z = float(k), -1.0 / (k + 1)
    return bytes(serialize_message(w))


def test_batch_decoding_gives_what_one_by_one_gives():
    """Rows of the batch are the one-by-one decoder's values bit for bit; odd ones are left out."""
    js = [_rclpy_joint_state(k) for k in range(50)]
    js[10] = _rclpy_joint_state(10, names=NAMES[::-1])       # other names: same length, other strings
    js[20] = _rclpy_joint_state(20, n=6, names=NAMES[:6])    # another length, fewer values per field
    js[30] = b"\x00\x01\x00\x00\xff\xff\xff\x7f"              # garbage
    js[40] = _rclpy_joint_state(40, frame="other")
    batch = decode_batch(js, "joint_state")
    for k, raw in enumerate(js):
        if k == 30:
            assert not batch.fast[k]
            continue
        one = decode_joint_state(raw)
        if not batch.fast[k]:
            continue
        assert (batch.sec[k], batch.nanosec[k]) == one.header.stamp
        assert decode_joint_state(js[batch.template[k]]).name == one.name
        assert decode_joint_state(js[batch.template[k]]).header.frame_id == one.header.frame_id
        for column, field in zip(batch.values, ("position", "velocity", "effort")):
            assert column[k].tobytes() == getattr(one, field).tobytes()
    # Message 0 is the template of its length: 10 and 40 differ from it in strings, 20 in the number of
    # values (the common length's count wins), 30 is garbage; those are left to one-by-one decoding.
    assert batch.fast.sum() == 46 and not batch.fast[[10, 20, 30, 40]].any()
    assert set(batch.template[batch.fast].tolist()) == {0}
    wrenches = [_rclpy_wrench(k) for k in range(20)] + [_rclpy_wrench(3, frame="tool")]
    batch = decode_batch(wrenches, "wrench")
    for k, raw in enumerate(wrenches[:20]):
        one = decode_wrench(raw)
        f, m = one.wrench.force, one.wrench.torque
        assert batch.fast[k] and batch.values[0][k].tolist() == [f.x, f.y, f.z, m.x, m.y, m.z]
        assert (batch.sec[k], batch.nanosec[k]) == one.header.stamp
    assert not batch.fast[20]  # another frame_id: another string
    assert decode_batch([], "wrench").fast.shape == (0,)


def test_batch_encoding_writes_what_encode_writes():
    rng = np.random.default_rng(4)
    sec, nanosec = np.array([0, 5, 1_790_000_000]), np.array([0, 999_999_999, 123])
    js, ws = JointStateEncoder(NAMES), WrenchEncoder("ft_frame")
    efforts, wrenches = rng.normal(size=(3, 7)), rng.normal(size=(3, 6))
    assert js.encode_many(sec, nanosec, efforts) == [js.encode(Stamp(int(s), int(n)), e)
                                                      for s, n, e in zip(sec, nanosec, efforts)]
    assert ws.encode_many(sec, nanosec, wrenches) == [ws.encode(Stamp(int(s), int(n)), w)
                                                      for s, n, w in zip(sec, nanosec, wrenches)]
    with pytest.raises(BagError):
        js.encode_many(sec, nanosec, np.zeros((3, 6)))


@pytest.mark.parametrize("msgtype", ["rosgraph_msgs/msg/Clock", "sensor_msgs/msg/JointState"])
def test_the_leading_stamp_is_read_in_either_byte_order(msgtype):
    from kinova_safe_compliance.bags import header_stamp_ns
    from kinova_safe_compliance.wire.cdr import CdrError, leading_stamp_ns

    t = TYPESTORE.types
    time = t["builtin_interfaces/msg/Time"](sec=12, nanosec=345_000_000)
    msg = (t[msgtype](clock=time) if msgtype.endswith("Clock") else
           t[msgtype](header=t["std_msgs/msg/Header"](stamp=time, frame_id=""), name=[],
                      position=np.zeros(0), velocity=np.zeros(0), effort=np.zeros(0)))
    little = bytes(TYPESTORE.serialize_cdr(msg, msgtype))
    big = bytes(TYPESTORE.serialize_cdr(msg, msgtype, little_endian=False))
    assert little[1] == 1 and big[1] == 0
    assert leading_stamp_ns(little) == leading_stamp_ns(big) == header_stamp_ns(msgtype, big) == 12_345_000_000
    with pytest.raises(CdrError, match="11 bytes are too few"):
        leading_stamp_ns(little[:11])

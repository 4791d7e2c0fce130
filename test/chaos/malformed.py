"""Malformed messages for every subscribed topic: bytes no node may accept, and none it may crash on.

Each message is invalid by construction, so a node that handles it correctly rejects it and its
results do not change: either undecodable as the topic's type (random bytes, a valid message cut
short, a sequence or string length past the end, bit flips; every candidate is checked with
rclpy's own deserialiser and kept only if that fails), or decodable but breaking the contract
(NaN and inf values, wrong joint names, arrays of the wrong length, a wrong frame).
"""

from __future__ import annotations

import math
import struct

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

NAMES = [f"joint_{i}" for i in range(1, 8)]
BAD_FLOATS = (math.nan, math.inf, -math.inf)


def _joint_state(rng, names=NAMES, n=7, bad=None) -> JointState:
    values = [rng.normal(size=n).tolist() for _ in range(3)]
    if bad is not None:  # in every array: each node reads other fields (the driver no velocity)
        for array in values:
            array[rng.integers(n)] = bad
    return JointState(header=_header(rng), name=list(names), position=values[0], velocity=values[1],
                      effort=values[2])


def _header(rng):
    from std_msgs.msg import Header

    return Header(stamp=Time(sec=int(rng.integers(0, 100)), nanosec=int(rng.integers(0, 10**9))), frame_id="")


def _wrench(rng, frame="ft_frame", bad=None) -> WrenchStamped:
    msg = WrenchStamped(header=_header(rng))
    msg.header.frame_id = frame
    values = rng.normal(size=6).tolist()
    if bad is not None:
        values[rng.integers(6)] = bad
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = values
    return msg


def _pose(rng, frame="tool", bad=None) -> PoseStamped:
    msg = PoseStamped(header=_header(rng))
    msg.header.frame_id = frame
    values = [0.3, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0]
    if bad is not None:
        values[rng.integers(7)] = bad
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = values
    return msg


#: type -> (a valid example, invalid-but-decodable examples), each a function of the generator
KINDS = {
    JointState: (lambda rng: _joint_state(rng),
                 (lambda rng: _joint_state(rng, bad=BAD_FLOATS[rng.integers(3)]),
                  lambda rng: _joint_state(rng, names=NAMES[::-1]),
                  lambda rng: _joint_state(rng, names=NAMES[:6], n=6),
                  lambda rng: _joint_state(rng, names=[], n=int(rng.integers(0, 9))))),
    WrenchStamped: (lambda rng: _wrench(rng),
                    (lambda rng: _wrench(rng, bad=BAD_FLOATS[rng.integers(3)]),
                     lambda rng: _wrench(rng, bad=BAD_FLOATS[rng.integers(3)], frame="no_such_body"))),
    PoseStamped: (lambda rng: _pose(rng),
                  (lambda rng: _pose(rng, bad=BAD_FLOATS[rng.integers(3)]),
                   lambda rng: _pose(rng, frame="not_the_tool"))),
    Float64: (lambda rng: Float64(data=1.0), (lambda rng: Float64(data=BAD_FLOATS[rng.integers(3)]),)),
    Float64MultiArray: (lambda rng: Float64MultiArray(data=[1.0, 0.1]),
                        (lambda rng: Float64MultiArray(data=[BAD_FLOATS[rng.integers(3)], 0.1]),
                         lambda rng: Float64MultiArray(data=[0.5, BAD_FLOATS[rng.integers(3)]]),
                         lambda rng: Float64MultiArray(data=rng.normal(size=int(rng.integers(3, 6))).tolist()))),
}


def _decodes(raw: bytes, msg_type) -> bool:
    try:
        deserialize_message(raw, msg_type)
    except Exception:  # what the nodes must survive: RMWError, MemoryError, UnicodeDecodeError
        return False
    return True


def _undecodable(rng, valid: bytes) -> bytes:
    """One candidate of the undecodable classes (not yet checked)."""
    kind = rng.integers(4)
    if kind == 0:  # random bytes, with or without a plausible encapsulation
        body = rng.bytes(int(rng.integers(0, 100)))
        return (b"\x00\x01\x00\x00" + body) if rng.integers(2) else body
    if kind == 1:  # a valid message cut short
        return valid[:int(rng.integers(0, max(len(valid) - 8, 1)))]
    data = bytearray(valid)
    if kind == 2:  # a length field (any 4-aligned u32 past the stamp) made huge
        offsets = list(range(4, len(data) - 3, 4))
        at = offsets[rng.integers(len(offsets))]
        struct.pack_into("<I", data, at, int(rng.choice([0x7FFFFFFF, 0xFFFFFFFF, len(data) * 4 + 1])))
        return bytes(data)
    for _ in range(int(rng.integers(1, 9))):  # bit flips
        at = int(rng.integers(len(data)))
        data[at] ^= 1 << int(rng.integers(8))
    return bytes(data)


def malformed(msg_type, count: int, seed: int = 0, decodable_only: bool = False) -> list[bytes]:
    """``count`` invalid messages for a topic of ``msg_type``: a third decodable but breaking the
    contract, the rest undecodable (checked); ``decodable_only``: all decodable.

    What is undecodable here may not stay so on its way through DDS, which may rewrite a sample's
    encapsulation (a graph run once took 12 random bytes on /sim/payload as a mass of 4.9e-312 kg,
    a valid one). Where any decodable value may be a valid one (a Float64), a graph run sends the
    decodable-but-invalid kind only, and the callbacks take the rest in-process."""
    rng = np.random.default_rng(seed)
    valid_of, invalid = KINDS[msg_type]
    out: list[bytes] = []
    while len(out) < count:
        if decodable_only or rng.integers(3) == 0:
            out.append(serialize_message(invalid[rng.integers(len(invalid))](rng)))
            continue
        candidate = _undecodable(rng, serialize_message(valid_of(rng)))
        if not _decodes(candidate, msg_type):
            out.append(candidate)
    return out

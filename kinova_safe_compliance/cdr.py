"""What the bag tools and the nodes share about the CDR of the 1 kHz messages (no ROS import).

The shapes a decoded JointState or WrenchStamped takes (named tuples with the message's field
names, so code reading ``msg.header.stamp.sec`` or ``msg.wrench.force.x`` works on either), the
CDR constants, and the direct reader of a WrenchStamped. Who falls back to what when the direct
path does not apply differs: the bag tools to rosbags (:mod:`kinova_safe_compliance.bags.cdr`),
the nodes to rclpy (:mod:`kinova_safe_compliance.nodes.common.wrench`).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

__all__ = ["CDR_LE", "DecodedJointState", "DecodedWrench", "Header", "SIX", "STAMP", "Stamp", "U32", "Vector3",
           "Wrench", "cdr_string", "read_wrench"]

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
U32 = struct.Struct("<I")
STAMP = struct.Struct("<iI")
SIX = struct.Struct("<6d")  # a wrench: force then torque


class Stamp(NamedTuple):
    """builtin_interfaces/Time."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """std_msgs/Header."""

    stamp: Stamp
    frame_id: str


class DecodedJointState(NamedTuple):
    """The fields of a sensor_msgs/JointState (what JointStateIO reads)."""

    header: Header
    name: list
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class Vector3(NamedTuple):
    x: float
    y: float
    z: float


class Wrench(NamedTuple):
    force: Vector3
    torque: Vector3


class DecodedWrench(NamedTuple):
    """The fields of a geometry_msgs/WrenchStamped."""

    header: Header
    wrench: Wrench


def cdr_string(text: str) -> bytes:
    """A CDR string (at a 4-aligned offset): its length with the NUL, its bytes, the NUL."""
    data = text.encode("utf-8") + b"\0"
    return U32.pack(len(data)) + data


def read_wrench(raw: bytes) -> DecodedWrench | None:
    """A WrenchStamped from plain little-endian CDR bytes, or None for anything else (another
    encapsulation, a bad frame string, a size that is not the message's, up to 8 bytes of
    slack): the caller's full deserialiser then decides."""
    size = len(raw)
    if size < 16 or raw[:2] != CDR_LE[:2]:
        return None
    (length,) = U32.unpack_from(raw, 12)
    pos = 16 + length
    pos += -(pos - 4) % 8  # the doubles are 8-aligned in the body (after the 4-byte encapsulation)
    if not length or not pos + 48 <= size < pos + 56 or raw[15 + length] != 0:
        return None
    try:
        frame_id = raw[16:15 + length].decode("utf-8")
    except UnicodeDecodeError:
        return None
    v = SIX.unpack_from(raw, pos)
    return DecodedWrench(Header(Stamp(*STAMP.unpack_from(raw, 4)), frame_id),
                         Wrench(Vector3(*v[:3]), Vector3(*v[3:])))

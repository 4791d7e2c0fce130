"""The CDR of the 1 kHz messages: constants, decoded shapes and direct readers (no ROS import).

The shapes a decoded JointState or WrenchStamped takes (named tuples with the message's field
names, so code reading ``msg.header.stamp.sec`` or ``msg.wrench.force.x`` works on either), the
CDR constants, and the direct readers of plain little-endian CDR: a WrenchStamped, and any
JointState checked field by field (bad bytes raise :class:`CdrError`; rclpy's deserialiser would
also print a line on stderr for some of them, which a flood of bad messages would turn into a
flood of lines). Another encapsulation (big-endian CDR) goes to rosbags' typestore deserialiser,
:func:`deserialize`, which is pure Python and checks every length against the buffer.
"""

from __future__ import annotations

import functools
import struct
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["CDR_LE", "CdrError", "DecodedJointState", "DecodedWrench", "Header", "SIX", "STAMP", "Stamp", "U32",
           "Vector3", "Wrench", "cdr_string", "deserialize", "leading_stamp_ns", "read_joint_state", "read_wrench",
           "typestore"]

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
U32 = struct.Struct("<I")
STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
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


class CdrError(KinovaSafeComplianceError):
    """Little-endian CDR bytes that are not the message they are read as."""

    cause = "undecodable"


@functools.lru_cache(maxsize=None)
def typestore():
    """rosbags' ROS 2 Jazzy typestore, made on first use (a node needs it only for big-endian CDR)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def deserialize(raw: bytes, msgtype: str):
    """A rosbags message of ``msgtype`` (``pkg/msg/Name``) from CDR bytes of any encapsulation.

    Raises:
        CdrError: the bytes are not a ``msgtype`` (the deserialiser's error type and text).
    """
    try:
        return typestore().deserialize_cdr(raw, msgtype)
    except Exception as error:  # noqa: BLE001 - malformed CDR raises several types
        raise CdrError(f"{type(error).__name__}: {error}") from None


def _string(raw: bytes, pos: int) -> tuple[str, int]:
    """A CDR string at ``pos`` (raw offset; 4-aligned in the body as in the raw bytes)."""
    pos += -pos % 4
    if pos + 4 > len(raw):
        raise CdrError(f"a string length at byte {pos} is past the end ({len(raw)} bytes)")
    (length,) = U32.unpack_from(raw, pos)
    end = pos + 4 + length
    if length == 0 or end > len(raw) or raw[end - 1] != 0:
        raise CdrError(f"a string of {length} bytes at byte {pos} does not fit or lacks its NUL")
    try:
        return raw[pos + 4:end - 1].decode("utf-8"), end
    except UnicodeDecodeError:
        raise CdrError(f"the string at byte {pos} is not UTF-8") from None


def _doubles(raw: bytes, pos: int) -> tuple[np.ndarray, int]:
    pos += -pos % 4
    if pos + 4 > len(raw):
        raise CdrError(f"a sequence length at byte {pos} is past the end ({len(raw)} bytes)")
    (count,) = U32.unpack_from(raw, pos)
    pos += 4
    if count == 0:
        return np.zeros(0), pos
    pos += -(pos - 4) % 8  # doubles 8-aligned in the body
    if pos + 8 * count > len(raw):
        raise CdrError(f"{count} doubles at byte {pos} do not fit in {len(raw)} bytes")
    return np.frombuffer(raw, "<f8", count, pos), pos + 8 * count


def leading_stamp_ns(raw: bytes) -> int:
    """The stamp [ns] that a message's CDR bytes begin with (a Header's, or a Clock's time), in
    either byte order.

    Raises:
        CdrError: bytes too few to hold an encapsulation and a stamp.
    """
    if len(raw) < 12:
        raise CdrError(f"{len(raw)} bytes are too few for a stamp")
    sec, nanosec = (STAMP if raw[1] == 1 else _STAMP_BE).unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec


def read_joint_state(raw: bytes) -> DecodedJointState | None:
    """Any JointState (any names, any array lengths) from plain little-endian CDR bytes, checked
    field by field; None for another encapsulation (for :func:`deserialize`).

    Raises:
        CdrError: little-endian bytes that are no JointState (a length past the end, a string
            without its NUL or not UTF-8).
    """
    if len(raw) < 4 or raw[:2] != CDR_LE[:2]:
        return None
    if len(raw) < 16:
        raise CdrError(f"{len(raw)} bytes are too few for a JointState")
    frame_id, pos = _string(raw, 12)
    pos += -pos % 4
    if pos + 4 > len(raw):
        raise CdrError("the name count is past the end")
    (count,) = U32.unpack_from(raw, pos)
    pos += 4
    if count > (len(raw) - pos) // 5:  # each name takes at least a length and a NUL
        raise CdrError(f"{count} names do not fit in {len(raw)} bytes")
    names = []
    for _ in range(count):
        name, pos = _string(raw, pos)
        names.append(name)
    arrays = []
    for _ in range(3):
        values, pos = _doubles(raw, pos)
        arrays.append(values)
    return DecodedJointState(Header(Stamp(*STAMP.unpack_from(raw, 4)), frame_id), names, *arrays)


def read_wrench(raw: bytes) -> DecodedWrench | None:
    """A WrenchStamped from plain little-endian CDR bytes, or None for anything else (another
    encapsulation, a bad frame string, a size that is not the message's, up to 8 bytes of
    slack): the caller decides (see :meth:`~kinova_safe_compliance.wire.wrench.WrenchIO.decode`)."""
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

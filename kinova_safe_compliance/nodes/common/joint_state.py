"""sensor_msgs/JointState <-> numpy for the contract's joint order, checked and reused.

The 1 kHz topics travel as serialized CDR bytes (``raw=True`` subscriptions, ``publish(bytes)``):
measured here with Fast DDS shared memory, taking a JointState as a Python message costs ~70 µs
against ~20 µs raw, and building one ~20 µs. :meth:`JointStateIO.encode` writes the CDR of a
message with the contract's names directly (zero padding; what ``serialize_message`` gives);
:meth:`JointStateIO.decode` reads the layout a contract message has (the names compared as one
byte string, the arrays by offset) and hands anything else to rclpy's ``deserialize_message``,
so every message is read exactly as rclpy would and :meth:`JointStateIO.read` checks it the same.
"""

from __future__ import annotations

import struct
from array import array as pyarray
from typing import NamedTuple

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from kinova_safe_compliance.description import JOINT_NAMES
from kinova_safe_compliance.errors import KinovaSafeComplianceError

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False
_FIELDS = ("position", "velocity", "effort")


class Stamp(NamedTuple):
    """builtin_interfaces/Time of a decoded message."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """std_msgs/Header of a decoded message."""

    stamp: Stamp
    frame_id: str


class DecodedJointState(NamedTuple):
    """A JointState read from CDR bytes: the fields JointStateIO reads (arrays read-only)."""

    header: Header
    name: list
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _cdr_string(text: str) -> bytes:
    """A CDR string (at a 4-aligned offset): its length with the NUL, its bytes, the NUL."""
    data = text.encode("utf-8") + b"\0"
    return _U32.pack(len(data)) + data


def _pad(pos: int, alignment: int) -> bytes:
    return b"\0" * (-pos % alignment)

__all__ = ["DecodedJointState", "Header", "JointStateError", "JointStateIO", "Stamp"]


class JointStateError(KinovaSafeComplianceError):
    """A JointState whose names, lengths or values break the contract."""


class JointStateIO:
    """Reads and writes JointState messages ordered joint_1..joint_7.

    Incoming names must equal the contract's list exactly (order included): a reordered or
    partial message is a malformed command, not something to guess about.
    """

    def __init__(self, joints: tuple[str, ...] = JOINT_NAMES):
        self.joints = list(joints)
        self.n = len(joints)
        names, pos = _U32.pack(self.n), 4
        for joint in self.joints:
            names += _pad(pos, 4)
            names += _cdr_string(joint)
            pos = len(names)
        # The names as they follow a 4-aligned offset; padding inside them (a name whose length
        # + 1 is not a multiple of 4) may be uninitialised in a received message, which then
        # takes the general path.
        self._names_block = names
        self._layouts = {}

    def read(self, msg: JointState, fields: tuple[str, ...] = ("position", "velocity", "effort")):
        """Arrays of the requested fields, in order.

        Raises:
            JointStateError: wrong names, a field of the wrong length, or a non-finite value.
        """
        if msg.name != self.joints and list(msg.name) != self.joints:
            raise JointStateError(f"joint names must be {self.joints}, got {list(msg.name)}")
        out = []
        for field in fields:
            values = getattr(msg, field)
            if len(values) != self.n:
                raise JointStateError(f"{field} must have {self.n} values, got {len(values)}")
            array = np.array(values, dtype=float)  # array('d') of a received message: via its buffer
            if not np.isfinite(array).all():
                raise JointStateError(f"{field} has a non-finite value: {list(values)}")
            out.append(array)
        return out

    def make(self, stamp, frame_id: str = "", position=None, velocity=None, effort=None) -> JointState:
        """A new JointState with the contract's names; None fields stay empty.

        Raises:
            JointStateError: if a value is non-finite (nothing non-finite is ever published).
        """
        msg = JointState()
        msg.header.stamp = stamp
        msg.header.frame_id = frame_id
        msg.name = self.joints
        for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
            if values is None:
                continue
            values = np.asarray(values, dtype=float)
            if values.shape != (self.n,) or not np.isfinite(values).all():
                raise JointStateError(f"refusing to publish {field} = {values.tolist()}")
            # array('d') passes the message's setter without its per-element checks.
            setattr(msg, field, _as_array(values))
        return msg

    def encode(self, stamp, frame_id: str = "", position=None, velocity=None, effort=None) -> bytes:
        """The CDR bytes of :meth:`make`'s message (for ``publish(bytes)``); ``stamp`` is anything
        with ``sec`` and ``nanosec``.

        Raises:
            JointStateError: if a value is non-finite or a field is not n values.
        """
        arrays = []
        for field, values in zip(_FIELDS, (position, velocity, effort)):
            if values is None:
                arrays.append(b"")
                continue
            values = np.asarray(values, dtype="<f8")
            if values.shape != (self.n,) or not np.isfinite(values).all():
                raise JointStateError(f"refusing to publish {field} = {values.tolist()}")
            arrays.append(values.tobytes())
        key = (frame_id, position is not None, velocity is not None, effort is not None)
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _layout(self._names_block, frame_id, key[1:], self.n)
        a, b, c, d = layout
        return b"".join((_CDR_LE, _STAMP.pack(stamp.sec, stamp.nanosec), a, arrays[0], b, arrays[1], c,
                         arrays[2], d))

    def decode(self, raw: bytes):
        """A received JointState's CDR bytes as a message to :meth:`read`: a
        :class:`DecodedJointState` for a message with the contract's names (each array empty or
        n long), else rclpy's own ``deserialize_message``."""
        n, size = self.n, len(raw)
        if size >= 16 and raw[:2] == _CDR_LE[:2]:
            (length,) = _U32.unpack_from(raw, 12)
            pos = 16 + length
            block = self._names_block
            if length and pos <= size and raw[pos - 1] == 0:
                pos += -pos % 4  # raw offset = body offset + 4: the same 4-alignment
                if raw[pos:pos + len(block)] == block:
                    pos += len(block)
                    arrays = []
                    for _ in _FIELDS:
                        pos += -pos % 4
                        if pos + 4 > size:
                            break
                        (count,) = _U32.unpack_from(raw, pos)
                        pos += 4
                        if count == 0:
                            arrays.append(_EMPTY)
                            continue
                        pos += -(pos - 4) % 8  # doubles 8-aligned in the body
                        if count != n or pos + 8 * n > size:
                            break
                        arrays.append(np.frombuffer(raw, "<f8", n, pos))
                        pos += 8 * n
                    # rmw's serialized length may end with up to 4 bytes of slack per empty array
                    if len(arrays) == 3 and pos <= size < pos + 16:
                        try:
                            frame_id = raw[16:16 + length - 1].decode("utf-8")
                        except UnicodeDecodeError:
                            frame_id = None
                        if frame_id is not None:
                            return DecodedJointState(Header(Stamp(*_STAMP.unpack_from(raw, 4)), frame_id),
                                                     self.joints, *arrays)
        return deserialize_message(raw, JointState)


def _layout(names_block: bytes, frame_id: str, present: tuple[bool, bool, bool], n: int) -> tuple:
    """The fixed bytes of a JointState around its three arrays: (a, b, c, d) with the body
    stamp + a + position + b + velocity + c + effort + d (a present array has n doubles)."""
    chunks, chunk, pos = [], _cdr_string(frame_id), 8  # body offsets; the stamp is 0..8
    pos += len(chunk)
    chunk += _pad(pos, 4) + names_block
    pos = 8 + len(chunk)
    for has in present:
        head = _pad(pos, 4) + _U32.pack(n if has else 0)
        pos += len(head)
        if has:
            head += _pad(pos, 8)
            pos += -pos % 8
        chunk += head
        chunks.append(chunk)
        chunk = b""
        if has:
            pos += 8 * n
    return (*chunks, b"")


def _as_array(values: np.ndarray) -> pyarray:
    out = pyarray("d")
    out.frombytes(values.tobytes())
    return out

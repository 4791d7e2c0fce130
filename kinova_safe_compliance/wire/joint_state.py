"""sensor_msgs/JointState CDR <-> numpy for the contract's joint order, checked and reused.

The 1 kHz topics travel as serialized CDR bytes (``raw=True`` subscriptions, ``publish(bytes)``):
with Fast DDS shared memory, taking a JointState as a Python message costs ~70 µs against ~20 µs
raw. :meth:`JointStateIO.encode` writes the CDR of a message with the contract's names directly
(zero padding; what ``serialize_message`` gives); :meth:`JointStateIO.decode` reads the layout a
contract message has (the names compared as one byte string, the arrays by offset) and anything
else with :func:`decode_joint_state`: any little-endian JointState field by field
(:func:`~kinova_safe_compliance.wire.cdr.read_joint_state`), another encapsulation with rosbags
(:func:`~kinova_safe_compliance.wire.cdr.deserialize`). :meth:`JointStateIO.read` checks every
kind the same. Bytes that are no JointState raise :class:`JointStateError` with cause
``undecodable``. No ROS import: the nodes and the bag tools share this code.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.wire.cdr import (
    CDR_LE, STAMP, U32, CdrError, DecodedJointState, Header, Stamp, cdr_string, deserialize, read_joint_state)

__all__ = ["DecodedJointState", "Header", "JointStateError", "JointStateIO", "Stamp", "decode_joint_state"]

_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False
_FIELDS = ("position", "velocity", "effort")


def _pad(pos: int, alignment: int) -> bytes:
    return b"\0" * (-pos % alignment)


class JointStateError(KinovaSafeComplianceError):
    """A JointState whose bytes, names, lengths or values break the contract."""


def decode_joint_state(raw: bytes):
    """Any JointState's CDR bytes: a :class:`DecodedJointState` for little-endian CDR (read field
    by field), rosbags' message for another encapsulation; both read like the message.

    Raises:
        JointStateError: (cause ``undecodable``) if the bytes are no JointState at all.
    """
    try:
        decoded = read_joint_state(raw)
        return decoded if decoded is not None else deserialize(raw, "sensor_msgs/msg/JointState")
    except CdrError as error:
        raise JointStateError(f"{len(raw)} bytes are not a sensor_msgs/JointState: {error}",
                              cause="undecodable") from None


class JointStateIO:
    """Reads and writes JointState messages ordered joint_1..joint_7.

    Incoming names must equal the contract's list exactly (order included): a reordered or
    partial message is a malformed command, not something to guess about.
    """

    def __init__(self, joints: tuple[str, ...] | None = None):
        self.joints = list(load_contract().joints if joints is None else joints)
        self.n = len(self.joints)
        names, pos = U32.pack(self.n), 4
        for joint in self.joints:
            names += _pad(pos, 4)
            names += cdr_string(joint)
            pos = len(names)
        # The names as they follow a 4-aligned offset; padding inside them (a name whose length
        # + 1 is not a multiple of 4) may be uninitialised in a received message, which then
        # takes the general path.
        self._names_block = names
        self._layouts = {}

    def read(self, msg, fields: tuple[str, ...] = ("position", "velocity", "effort")):
        """Arrays of the requested fields, in order.

        Raises:
            JointStateError: wrong names, a field of the wrong length, or a non-finite value.
        """
        if msg.name != self.joints and list(msg.name) != self.joints:
            raise JointStateError(f"joint names must be {self.joints}, got {list(msg.name)}", cause="names")
        out = []
        for field in fields:
            values = getattr(msg, field)
            if len(values) != self.n:
                raise JointStateError(f"{field} must have {self.n} values, got {len(values)}", cause="length")
            array = np.array(values, dtype=float)  # array('d') of a received message: via its buffer
            if not np.isfinite(array).all():
                raise JointStateError(f"{field} has a non-finite value: {list(values)}", cause="non_finite")
            out.append(array)
        return out

    def encode(self, stamp, frame_id: str = "", position=None, velocity=None, effort=None) -> bytes:
        """A JointState's CDR bytes with the contract's names (for ``publish(bytes)``); None fields
        stay empty; ``stamp`` is anything with ``sec`` and ``nanosec``.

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
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), a, arrays[0], b, arrays[1], c,
                         arrays[2], d))

    def decode(self, raw: bytes):
        """A received JointState's CDR bytes as a message to :meth:`read`: a
        :class:`DecodedJointState` (directly for a message with the contract's names and arrays
        empty or n long), else what :func:`decode_joint_state` gives.

        Raises:
            JointStateError: (cause ``undecodable``) if the bytes are no JointState at all.
        """
        decoded = self._read_contract_layout(raw)
        return decoded if decoded is not None else decode_joint_state(raw)

    def _read_contract_layout(self, raw: bytes) -> DecodedJointState | None:
        """The direct path of :meth:`decode`; None where the bytes are not laid out like a
        contract message (another encapsulation or names, an array neither empty nor n long)."""
        n, size, block = self.n, len(raw), self._names_block
        if size < 16 or raw[:2] != CDR_LE[:2]:
            return None
        (length,) = U32.unpack_from(raw, 12)
        pos = 16 + length
        if not length or pos > size or raw[pos - 1] != 0:
            return None
        pos += -pos % 4  # raw offset = body offset + 4: the same 4-alignment
        if raw[pos:pos + len(block)] != block:
            return None
        pos += len(block)
        arrays = []
        for _ in _FIELDS:
            pos += -pos % 4
            if pos + 4 > size:
                return None
            (count,) = U32.unpack_from(raw, pos)
            pos += 4
            if count == 0:
                arrays.append(_EMPTY)
                continue
            pos += -(pos - 4) % 8  # doubles 8-aligned in the body
            if count != n or pos + 8 * n > size:
                return None
            arrays.append(np.frombuffer(raw, "<f8", n, pos))
            pos += 8 * n
        if not pos <= size < pos + 16:  # rmw's length may end with up to 4 bytes of slack per empty array
            return None
        try:
            frame_id = raw[16:16 + length - 1].decode("utf-8")
        except UnicodeDecodeError:
            return None
        return DecodedJointState(Header(Stamp(*STAMP.unpack_from(raw, 4)), frame_id), self.joints, *arrays)


def _layout(names_block: bytes, frame_id: str, present: tuple[bool, bool, bool], n: int) -> tuple:
    """The fixed bytes of a JointState around its three arrays: (a, b, c, d) with the body
    stamp + a + position + b + velocity + c + effort + d (a present array has n doubles)."""
    chunks, chunk, pos = [], cdr_string(frame_id), 8  # body offsets; the stamp is 0..8
    pos += len(chunk)
    chunk += _pad(pos, 4) + names_block
    pos = 8 + len(chunk)
    for has in present:
        head = _pad(pos, 4) + U32.pack(n if has else 0)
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

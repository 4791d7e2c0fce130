"""Fast CDR for the estimator's messages (JointState, WrenchStamped), for offline replay speed.

rosbags' generic (de)serialiser costs ~10-40 µs a message, as much as the estimator's own work, so
the replay reads and writes these two types directly, and many messages at once with array
operations (:func:`decode_batch`, ``encode_many``: about 1 µs a message). Values are the IEEE
doubles of the bytes, unchanged. Encoding writes exactly what rosbags writes (zero padding; a test checks byte
equality); decoding accepts any padding content (rclpy's publisher leaves it uninitialised) and
falls back to rosbags for big-endian data.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.bags.io import TYPESTORE, BagError, deserialize
from kinova_safe_compliance.cdr import (CDR_LE, STAMP, U32, DecodedJointState, DecodedWrench, Header, Stamp,
                                        read_wrench)

__all__ = ["Batch", "DecodedJointState", "DecodedWrench", "JointStateEncoder", "Stamp", "WrenchEncoder",
           "decode_batch", "decode_joint_state", "decode_wrench"]

_STAMP_DTYPE = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])  # the same, for arrays of stamps
_EMPTY = np.zeros(0)


def _string(body: memoryview, pos: int) -> tuple[str, int]:
    pos += -pos % 4
    (length,) = U32.unpack_from(body, pos)
    pos += 4
    end = pos + length
    if length == 0 or end > len(body):
        raise ValueError("string out of bounds")
    return bytes(body[pos:end - 1]).decode("utf-8"), end


def _header(body: memoryview) -> tuple[Header, int]:
    sec, nanosec = STAMP.unpack_from(body, 0)
    frame_id, pos = _string(body, 8)
    return Header(Stamp(sec, nanosec), frame_id), pos


def _doubles(body: memoryview, pos: int) -> tuple[np.ndarray, int]:
    pos += -pos % 4
    (count,) = U32.unpack_from(body, pos)
    pos += 4
    if count == 0:
        return _EMPTY, pos
    pos += -pos % 8
    return np.frombuffer(body, dtype="<f8", count=count, offset=pos).astype(np.float64), pos + 8 * count


def decode_joint_state(raw: bytes, where: str = "joint state") -> DecodedJointState:
    """A JointState's fields from CDR bytes.

    Raises:
        BagError: the bytes are not a JointState.
    """
    if raw[:2] == CDR_LE[:2]:
        try:
            body = memoryview(raw)[4:]
            header, pos = _header(body)
            pos += -pos % 4
            (count,) = U32.unpack_from(body, pos)
            pos += 4
            if count > len(body):
                raise ValueError("name count out of bounds")
            names = []
            for _ in range(count):
                name, pos = _string(body, pos)
                names.append(name)
            position, pos = _doubles(body, pos)
            velocity, pos = _doubles(body, pos)
            effort, pos = _doubles(body, pos)
            return DecodedJointState(header, names, position, velocity, effort)
        except (ValueError, struct.error, UnicodeDecodeError):
            pass  # let rosbags say what is wrong
    return deserialize(raw, "sensor_msgs/msg/JointState", where)


def decode_wrench(raw: bytes, where: str = "wrench") -> DecodedWrench:
    """A WrenchStamped's fields from CDR bytes.

    Raises:
        BagError: the bytes are not a WrenchStamped.
    """
    decoded = read_wrench(raw)
    if decoded is not None:
        return decoded
    return deserialize(raw, "geometry_msgs/msg/WrenchStamped", where)


class JointStateEncoder:
    """JointState bytes with fixed names and frame, empty position and velocity, n efforts."""

    def __init__(self, names, frame_id: str = ""):
        t = TYPESTORE.types
        n = len(names)
        template = t["sensor_msgs/msg/JointState"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                            frame_id=frame_id),
            name=list(names), position=_EMPTY, velocity=_EMPTY, effort=np.zeros(n))
        raw = bytes(TYPESTORE.serialize_cdr(template, "sensor_msgs/msg/JointState"))
        self._middle = raw[12:len(raw) - 8 * n]
        self._n = n

    def encode(self, stamp, effort: np.ndarray) -> bytes:
        values = np.asarray(effort, dtype="<f8")
        if values.shape != (self._n,):
            raise BagError(f"expected {self._n} efforts, got shape {values.shape}")
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values.tobytes()))

    def encode_many(self, sec, nanosec, efforts: np.ndarray) -> list[bytes]:
        """:meth:`encode` of n messages at once: stamps (n,) [s, ns], efforts (n, names)."""
        return _encode_many(self._middle, sec, nanosec, efforts, self._n)


class WrenchEncoder:
    """WrenchStamped bytes with a fixed frame."""

    def __init__(self, frame_id: str):
        t = TYPESTORE.types
        vector = t["geometry_msgs/msg/Vector3"]
        template = t["geometry_msgs/msg/WrenchStamped"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                            frame_id=frame_id),
            wrench=t["geometry_msgs/msg/Wrench"](force=vector(0.0, 0.0, 0.0), torque=vector(0.0, 0.0, 0.0)))
        raw = bytes(TYPESTORE.serialize_cdr(template, "geometry_msgs/msg/WrenchStamped"))
        self._middle = raw[12:len(raw) - 48]

    def encode(self, stamp, wrench) -> bytes:
        values = np.asarray(wrench, dtype="<f8")
        if values.shape != (6,):
            raise BagError(f"expected 6 wrench values, got shape {values.shape}")
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values.tobytes()))

    def encode_many(self, sec, nanosec, wrenches: np.ndarray) -> list[bytes]:
        """:meth:`encode` of n messages at once: stamps (n,) [s, ns], wrenches (n, 6)."""
        return _encode_many(self._middle, sec, nanosec, wrenches, 6)


def _encode_many(middle: bytes, sec, nanosec, values: np.ndarray, width: int) -> list[bytes]:
    """n messages laid out as encapsulation, stamp, ``middle``, ``width`` doubles: one array
    for all of them, cut into n byte strings (the same bytes as n calls of ``encode``)."""
    values = np.asarray(values, dtype="<f8")
    n = len(values)
    if values.shape != (n, width):
        raise BagError(f"expected (n, {width}) values, got shape {values.shape}")
    size = 12 + len(middle) + 8 * width
    out = np.empty((n, size), dtype=np.uint8)
    out[:, :4] = np.frombuffer(CDR_LE, dtype=np.uint8)
    stamps = np.empty(n, dtype=_STAMP_DTYPE)
    stamps["sec"], stamps["nanosec"] = sec, nanosec
    out[:, 4:12] = stamps.view(np.uint8).reshape(n, 8)
    out[:, 12:size - 8 * width] = np.frombuffer(middle, dtype=np.uint8)
    out[:, size - 8 * width:] = values.view(np.uint8).reshape(n, 8 * width)
    data = out.tobytes()
    return [data[k * size:(k + 1) * size] for k in range(n)]


# --- many messages at once (offline replay) ---------------------------------------------------

class _Layout(NamedTuple):
    """Where a message's variable parts sit, learnt from one message (the template)."""

    template: np.ndarray  # the template's bytes
    fixed: np.ndarray     # byte positions that must equal the template's (not stamp, values, padding)
    blocks: tuple         # (offset, count) of each run of doubles, in field order


def _layout(raw: bytes, kind: str) -> _Layout | None:
    """The layout of one little-endian JointState or WrenchStamped, or None if it is not one.

    Walks the CDR as the decoders above do and marks the bytes that define the message's shape
    and strings: the encapsulation, string lengths and characters, sequence counts. Padding and
    trailing bytes are left out (rclpy leaves them uninitialised).
    """
    if raw[:2] != CDR_LE[:2]:
        return None
    fixed = np.zeros(len(raw), dtype=bool)
    fixed[:4] = True
    body, blocks = memoryview(raw)[4:], []

    def string(pos):
        pos += -pos % 4
        (length,) = U32.unpack_from(body, pos)
        if length == 0 or pos + 4 + length > len(body):
            raise ValueError("string out of bounds")
        fixed[4 + pos:4 + pos + 4 + length] = True
        return pos + 4 + length

    def doubles(pos, count=None):
        if count is None:
            pos += -pos % 4
            (count,) = U32.unpack_from(body, pos)
            fixed[4 + pos:4 + pos + 4] = True
            pos += 4
        if count:
            pos += -pos % 8
            if pos + 8 * count > len(body):
                raise ValueError("doubles out of bounds")
        blocks.append((4 + pos, count))
        return pos + 8 * count

    try:
        pos = string(8)  # after the stamp: frame_id
        if kind == "joint_state":
            pos += -pos % 4
            (count,) = U32.unpack_from(body, pos)
            if count > len(body):
                raise ValueError("name count out of bounds")
            fixed[4 + pos:4 + pos + 4] = True
            pos += 4
            for _ in range(count):
                pos = string(pos)
            for _ in range(3):  # position, velocity, effort
                pos = doubles(pos)
        else:
            doubles(pos, 6)  # force, torque
    except (ValueError, struct.error):
        return None
    return _Layout(np.frombuffer(raw, dtype=np.uint8), np.flatnonzero(fixed), tuple(blocks))


class Batch(NamedTuple):
    """Many messages of one type read at once; see :func:`decode_batch`.

    Attributes:
        fast: (n,) True where the row was read here (its template's shape and strings).
        template: per row, the index of the message whose decoded fields it shares (names,
            frame_id); -1 where not ``fast``.
        sec, nanosec: (n,) header stamps (0 where not ``fast``).
        values: one (n, count) float array per field (position, velocity, effort; or the
            wrench's six values as one field); rows not ``fast`` hold NaN.
    """

    fast: np.ndarray
    template: np.ndarray
    sec: np.ndarray
    nanosec: np.ndarray
    values: tuple



def decode_batch(raws: list, kind: str) -> Batch:
    """Read many JointState (``kind="joint_state"``) or WrenchStamped (``"wrench"``) messages.

    Messages are grouped by length; the first of each group is the template of its layout, and
    every message whose shape and strings equal its template's is read with a few array
    operations over the whole group: the same IEEE doubles as :func:`decode_joint_state` /
    :func:`decode_wrench` give one by one. The most common length sets the number of values
    per field. The others (another shape, garbage, big-endian) are left to the caller, to decode
    one by one (which raises on garbage).
    """
    n = len(raws)
    fields = 3 if kind == "joint_state" else 1
    fast, template = np.zeros(n, dtype=bool), np.full(n, -1, dtype=np.int64)
    stamps = np.zeros(n, dtype=_STAMP_DTYPE)
    values: list | None = None
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=n)
    sizes, counts = np.unique(lengths, return_counts=True)
    widths = None  # values per field: those of the most common length's layout
    for size in sizes[np.argsort(-counts, kind="stable")].tolist():
        rows = np.flatnonzero(lengths == size)
        layout = _layout(raws[rows[0]], kind)
        if layout is None or (widths is not None and [c for _, c in layout.blocks] != widths):
            continue
        if widths is None:
            widths = [c for _, c in layout.blocks]
            values = [np.full((n, c), np.nan) for c in widths]
        data = np.frombuffer(b"".join([raws[i] for i in rows.tolist()]), dtype=np.uint8).reshape(len(rows), size)
        same = (data[:, layout.fixed] == layout.template[layout.fixed]).all(axis=1)
        rows, data = rows[same], data[same]
        fast[rows], template[rows] = True, rows[0] if rows.size else -1
        stamps[rows] = data[:, 4:12].copy().view(_STAMP_DTYPE)[:, 0]
        for column, (offset, count) in zip(values, layout.blocks):
            column[rows] = data[:, offset:offset + 8 * count].copy().view("<f8")
    if values is None:
        values = [np.full((n, 0), np.nan)] * fields
    return Batch(fast, template, stamps["sec"].astype(np.int64), stamps["nanosec"].astype(np.int64),
                 tuple(values))

"""Many JointState / WrenchStamped messages at once, both ways, for offline replay speed.

rosbags' generic (de)serialiser costs ~10-40 µs a message, as much as the estimator's own work, so
the bag replay reads and writes these two types with array operations (:func:`decode_batch`,
``encode_many``: about 1 µs a message). Values are the IEEE doubles of the bytes, unchanged.
Encoding writes exactly what rosbags writes (zero padding; a test checks byte equality); decoding
accepts any padding content (rclpy's publisher leaves it uninitialised) and leaves every message
it cannot read this way (another shape, garbage, big-endian) to the one-by-one readers
(:func:`~kinova_safe_compliance.wire.joint_state.decode_joint_state`,
:meth:`~kinova_safe_compliance.wire.wrench.WrenchIO.decode`).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.wire.cdr import CDR_LE, STAMP, U32, typestore
from kinova_safe_compliance.wire.joint_state import JointStateError
from kinova_safe_compliance.wire.wrench import WrenchValueError

__all__ = ["Batch", "JointStateEncoder", "WrenchEncoder", "decode_batch"]

_STAMP_DTYPE = np.dtype([("sec", "<i4"), ("nanosec", "<u4")])  # the same, for arrays of stamps
_EMPTY = np.zeros(0)


class JointStateEncoder:
    """JointState bytes with fixed names and frame, empty position and velocity, n efforts.

    Attributes:
        error: what :meth:`encode` raises for values of the wrong shape (the bags: BagError).
    """

    error: type[Exception] = JointStateError

    def __init__(self, names, frame_id: str = ""):
        t = typestore().types
        n = len(names)
        template = t["sensor_msgs/msg/JointState"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                            frame_id=frame_id),
            name=list(names), position=_EMPTY, velocity=_EMPTY, effort=np.zeros(n))
        raw = bytes(typestore().serialize_cdr(template, "sensor_msgs/msg/JointState"))
        self._middle = raw[12:len(raw) - 8 * n]
        self._n = n

    def encode(self, stamp, effort: np.ndarray) -> bytes:
        values = np.asarray(effort, dtype="<f8")
        if values.shape != (self._n,):
            raise self.error(f"expected {self._n} efforts, got shape {values.shape}")
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values.tobytes()))

    def encode_many(self, sec, nanosec, efforts: np.ndarray) -> list[bytes]:
        """:meth:`encode` of n messages at once: stamps (n,) [s, ns], efforts (n, names)."""
        return _encode_many(self._middle, sec, nanosec, efforts, self._n, self.error)


class WrenchEncoder:
    """WrenchStamped bytes with a fixed frame.

    Attributes:
        error: what :meth:`encode` raises for values of the wrong shape (the bags: BagError).
    """

    error: type[Exception] = WrenchValueError

    def __init__(self, frame_id: str):
        t = typestore().types
        vector = t["geometry_msgs/msg/Vector3"]
        template = t["geometry_msgs/msg/WrenchStamped"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                            frame_id=frame_id),
            wrench=t["geometry_msgs/msg/Wrench"](force=vector(0.0, 0.0, 0.0), torque=vector(0.0, 0.0, 0.0)))
        raw = bytes(typestore().serialize_cdr(template, "geometry_msgs/msg/WrenchStamped"))
        self._middle = raw[12:len(raw) - 48]

    def encode(self, stamp, wrench) -> bytes:
        values = np.asarray(wrench, dtype="<f8")
        if values.shape != (6,):
            raise self.error(f"expected 6 wrench values, got shape {values.shape}")
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values.tobytes()))

    def encode_many(self, sec, nanosec, wrenches: np.ndarray) -> list[bytes]:
        """:meth:`encode` of n messages at once: stamps (n,) [s, ns], wrenches (n, 6)."""
        return _encode_many(self._middle, sec, nanosec, wrenches, 6, self.error)


def _encode_many(middle: bytes, sec, nanosec, values: np.ndarray, width: int, error: type) -> list[bytes]:
    """n messages laid out as encapsulation, stamp, ``middle``, ``width`` doubles: one array
    for all of them, cut into n byte strings (the same bytes as n calls of ``encode``)."""
    values = np.asarray(values, dtype="<f8")
    n = len(values)
    if values.shape != (n, width):
        raise error(f"expected (n, {width}) values, got shape {values.shape}")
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

    Walks the CDR as the one-by-one readers do and marks the bytes that define the message's shape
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
    operations over the whole group: the same IEEE doubles as the one-by-one readers give. The
    most common length sets the number of values per field. The others (another shape, garbage,
    big-endian) are left to the caller, to decode one by one (which raises on garbage).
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

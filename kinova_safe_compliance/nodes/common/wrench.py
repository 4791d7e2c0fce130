"""geometry_msgs/WrenchStamped as CDR bytes, both ways, for the 1 kHz wrench topics.

The same reasoning and rules as :mod:`kinova_safe_compliance.nodes.common.joint_state`: encode
with zero padding, decode a plain little-endian message directly and hand anything else to
rclpy's ``deserialize_message``.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.nodes.common.joint_state import Header, Stamp

__all__ = ["DecodedWrench", "WrenchIO", "WrenchValueError"]

_CDR_LE = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_SIX = struct.Struct("<6d")


class WrenchValueError(KinovaSafeComplianceError):
    """A wrench that must not be published (not six finite values)."""


class Vector3(NamedTuple):
    x: float
    y: float
    z: float


class Wrench(NamedTuple):
    force: Vector3
    torque: Vector3


class DecodedWrench(NamedTuple):
    """A WrenchStamped read from CDR bytes (the fields the nodes read)."""

    header: Header
    wrench: Wrench


class WrenchIO:
    """WrenchStamped bytes with one frame_id (encode) and of any frame (decode)."""

    def __init__(self, frame_id: str = ""):
        data = frame_id.encode("utf-8") + b"\0"
        middle = _U32.pack(len(data)) + data  # body offset 8 onward
        self._middle = middle + b"\0" * (-(8 + len(middle)) % 8)  # the doubles are 8-aligned

    def encode(self, stamp, wrench) -> bytes:
        """(fx, fy, fz, mx, my, mz) [N, N.m] stamped ``stamp`` (``sec``, ``nanosec``).

        Raises:
            WrenchValueError: if the wrench is not six finite values.
        """
        try:
            values = _SIX.pack(*wrench)
        except (struct.error, TypeError) as error:
            raise WrenchValueError(f"refusing to publish wrench {wrench!r}: {error}") from None
        if not math.isfinite(sum(_SIX.unpack(values))):
            raise WrenchValueError(f"refusing to publish wrench {list(wrench)!r}")
        return b"".join((_CDR_LE, _STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values))

    @staticmethod
    def decode(raw: bytes):
        """A received WrenchStamped's bytes: a :class:`DecodedWrench`, or rclpy's message for
        anything but plain little-endian CDR."""
        size = len(raw)
        if size >= 16 and raw[:2] == _CDR_LE[:2]:
            (length,) = _U32.unpack_from(raw, 12)
            pos = 16 + length
            pos += -(pos - 4) % 8
            if length and pos + 48 <= size < pos + 56 and raw[15 + length] == 0:
                try:
                    frame_id = raw[16:15 + length].decode("utf-8")
                except UnicodeDecodeError:
                    frame_id = None
                if frame_id is not None:
                    v = _SIX.unpack_from(raw, pos)
                    return DecodedWrench(Header(Stamp(*_STAMP.unpack_from(raw, 4)), frame_id),
                                         Wrench(Vector3(*v[:3]), Vector3(*v[3:])))
        return deserialize_message(raw, WrenchStamped)

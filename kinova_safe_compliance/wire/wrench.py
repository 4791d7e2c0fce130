"""geometry_msgs/WrenchStamped as CDR bytes, both ways, for the 1 kHz wrench topics.

The same reasoning and rules as :mod:`kinova_safe_compliance.wire.joint_state`: encode with zero
padding, decode a plain little-endian message directly (other little-endian bytes are no
WrenchStamped) and hand another encapsulation to rosbags
(:func:`~kinova_safe_compliance.wire.cdr.deserialize`). No ROS import.
"""

from __future__ import annotations

import math
import struct

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.wire.cdr import (CDR_LE, SIX, STAMP, CdrError, DecodedWrench, cdr_string, deserialize,
                                             read_wrench)

__all__ = ["DecodedWrench", "WrenchDecodeError", "WrenchIO", "WrenchValueError"]


class WrenchValueError(KinovaSafeComplianceError):
    """A wrench that must not be published (not six finite values)."""


class WrenchDecodeError(KinovaSafeComplianceError):
    """Received bytes that are no WrenchStamped."""


class WrenchIO:
    """WrenchStamped bytes with one frame_id (encode) and of any frame (decode)."""

    def __init__(self, frame_id: str = ""):
        middle = cdr_string(frame_id)  # body offset 8 onward
        self._middle = middle + b"\0" * (-(8 + len(middle)) % 8)  # the doubles are 8-aligned

    def encode(self, stamp, wrench) -> bytes:
        """(fx, fy, fz, mx, my, mz) [N, N.m] stamped ``stamp`` (``sec``, ``nanosec``).

        Raises:
            WrenchValueError: if the wrench is not six finite values.
        """
        try:
            values = SIX.pack(*wrench)
        except (struct.error, TypeError) as error:
            raise WrenchValueError(f"refusing to publish wrench {wrench!r}: {error}") from None
        floats = SIX.unpack(values)
        # a sum is NaN or inf if an entry is; only a finite sum that overflowed needs each one
        if not math.isfinite(sum(floats)) and not all(map(math.isfinite, floats)):
            raise WrenchValueError(f"refusing to publish wrench {list(wrench)!r}")
        return b"".join((CDR_LE, STAMP.pack(stamp.sec, stamp.nanosec), self._middle, values))

    @staticmethod
    def decode(raw: bytes):
        """A received WrenchStamped's bytes: a :class:`DecodedWrench`, or rosbags' message for
        anything but plain little-endian CDR (both read like the message).

        Raises:
            WrenchDecodeError: (cause ``undecodable``) if the bytes are no WrenchStamped at all.
        """
        decoded = read_wrench(raw)
        if decoded is not None:
            return decoded
        if raw[:2] == CDR_LE[:2]:  # plain little endian, yet not a WrenchStamped's layout
            raise WrenchDecodeError(f"{len(raw)} bytes are not a geometry_msgs/WrenchStamped "
                                    "(little-endian CDR of another size or a bad frame_id)", cause="undecodable")
        try:
            return deserialize(raw, "geometry_msgs/msg/WrenchStamped")
        except CdrError as error:
            raise WrenchDecodeError(f"{len(raw)} bytes are not a geometry_msgs/WrenchStamped: {error}",
                                    cause="undecodable") from None

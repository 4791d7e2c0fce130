"""The bags' side of the wire codecs (:mod:`kinova_safe_compliance.wire`): the same readers and
encoders, raising :class:`~kinova_safe_compliance.bags.io.BagError` with where the bytes came from.

A corrupt record in a bag is the bag's fault, so one by one the bag tools read a message with the
wire readers and report a :class:`BagError`; many at once they use
:func:`~kinova_safe_compliance.wire.batch.decode_batch`.
"""

from __future__ import annotations

from kinova_safe_compliance.bags.io import BagError
from kinova_safe_compliance.wire import batch, joint_state
from kinova_safe_compliance.wire.batch import Batch, decode_batch
from kinova_safe_compliance.wire.cdr import DecodedJointState, DecodedWrench, Stamp
from kinova_safe_compliance.wire.wrench import WrenchDecodeError, WrenchIO

__all__ = ["Batch", "DecodedJointState", "DecodedWrench", "JointStateEncoder", "Stamp", "WrenchEncoder",
           "decode_batch", "decode_joint_state", "decode_wrench"]


def decode_joint_state(raw: bytes, where: str = "joint state"):
    """A JointState's fields from CDR bytes (:func:`kinova_safe_compliance.wire.decode_joint_state`).

    Raises:
        BagError: the bytes are not a JointState.
    """
    try:
        return joint_state.decode_joint_state(raw)
    except joint_state.JointStateError as error:
        raise BagError(f"{where}: cannot decode a sensor_msgs/msg/JointState: {error}") from None


def decode_wrench(raw: bytes, where: str = "wrench"):
    """A WrenchStamped's fields from CDR bytes (:meth:`kinova_safe_compliance.wire.WrenchIO.decode`).

    Raises:
        BagError: the bytes are not a WrenchStamped.
    """
    try:
        return WrenchIO.decode(raw)
    except WrenchDecodeError as error:
        raise BagError(f"{where}: cannot decode a geometry_msgs/msg/WrenchStamped: {error}") from None


class JointStateEncoder(batch.JointStateEncoder):
    """:class:`kinova_safe_compliance.wire.JointStateEncoder` raising :class:`BagError`."""

    error = BagError


class WrenchEncoder(batch.WrenchEncoder):
    """:class:`kinova_safe_compliance.wire.WrenchEncoder` raising :class:`BagError`."""

    error = BagError

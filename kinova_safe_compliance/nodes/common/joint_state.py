"""sensor_msgs/JointState <-> numpy for the contract's joint order, checked and reused."""

from __future__ import annotations

from array import array as pyarray

import numpy as np
from sensor_msgs.msg import JointState

from kinova_safe_compliance.description import JOINT_NAMES
from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["JointStateError", "JointStateIO"]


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


def _as_array(values: np.ndarray) -> pyarray:
    out = pyarray("d")
    out.frombytes(values.tobytes())
    return out

"""The static weight of a tool beyond an F/T sensor, subtracted from its wrench, with no robot model.

A wrench publisher for any box (not only on a Gen3) needs, to remove a tool's weight, the tool's
mass m and centre of mass c in the sensor frame (parameters) and gravity's direction in the
sensor frame at the moment of the record. It receives the latter as a ``geometry_msgs/
Vector3Stamped``, gravity in the sensor frame [m/s²] (topic ``/ft_sensor/gravity``): the smallest
standard message that carries exactly what the compensation needs, one that any source can
publish without knowing this node (the Gen3 driver from its model, a TF lookup of the sensor
frame, an IMU on the tool), where a ``PoseStamped`` or TF would also need the base frame's
gravity and the sensor frame's place in a tree. A gravity older than the node's
``silence_timeout_s`` withholds the wrench rather than let an uncompensated one out.

Tool inertia (dynamic loads) is not compensated, and the box must be biased without the tool.
"""

from __future__ import annotations

import math

import numpy as np

from kinova_safe_compliance.rdt.errors import RdtError

__all__ = ["ToolGravity", "com_reason", "tool_gravity_wrench"]


def com_reason(com, frame: str = "ft_frame") -> str | None:
    """Why ``com`` [m] is no tool centre of mass in ``frame`` (3 values within 1 m), or None."""
    com = list(com)
    if len(com) != 3:
        return f"tool_com_m must have 3 values (x, y, z in {frame}) [m], got {len(com)}: {com}"
    if any(abs(x) > 1.0 for x in com):
        return f"tool_com_m must lie within 1 m of the {frame} origin on each axis [m], got {com}"
    return None


def tool_gravity_wrench(mass: float, com, gravity_ft) -> np.ndarray:
    """The wrench a static tool's weight applies on the robot at the sensor (contract sign).

    Args:
        mass: Tool mass m [kg].
        com: Tool centre of mass c in the sensor frame [m], shape (3,).
        gravity_ft: Gravity in the sensor frame's axes, ⁰R_ftᵀ g [m/s²], shape (3,).

    Returns:
        ``[F; c × F]`` with F = m ⁰R_ftᵀ g [N, N·m], moments about the sensor frame's origin.
    """
    force = mass * np.asarray(gravity_ft, dtype=float)
    return np.concatenate([force, np.cross(np.asarray(com, dtype=float), force)])


class ToolGravity:
    """The newest gravity in the sensor frame, and the compensation of a wrench with it.

    The gravity is written by one thread (the executor's subscription) and read by another (the
    socket reader): it is one tuple, replaced whole, so a reader sees one consistent pair.

    Args:
        frame: the sensor frame, which every gravity must be expressed in.
    """

    def __init__(self, frame: str = "ft_frame") -> None:
        self.frame = frame
        self._gravity: tuple[np.ndarray, float] | None = None  # (⁰R_ftᵀ g [m/s²], arrival [s])

    def update(self, gravity_ft, frame: str, now: float) -> None:
        """Keep ``gravity_ft`` [m/s²] in ``frame``, arrived at ``now`` [s].

        Raises:
            RdtError: ``frame`` is not the sensor frame (cause ``frame``), or the gravity is not
                3 finite values (cause ``non_finite``); the newest good gravity is kept.
        """
        if frame != self.frame:
            raise RdtError(f"gravity must be in {self.frame!r}, got header.frame_id {frame!r}", cause="frame")
        vector = np.asarray(gravity_ft, dtype=float)
        if vector.shape != (3,) or not all(math.isfinite(x) for x in vector.tolist()):
            raise RdtError(f"gravity must be 3 finite values [m/s^2], got {np.ravel(vector).tolist()}",
                           cause="non_finite")
        self._gravity = (vector, now)

    def clear(self) -> None:
        """Forget the gravity (compensation turned off)."""
        self._gravity = None

    def fresh(self, now: float, max_age: float) -> bool:
        """Whether a gravity younger than ``max_age`` [s] is known at ``now``."""
        gravity = self._gravity
        return gravity is not None and now - gravity[1] <= max_age

    def compensate(self, wrench, mass: float, com, now: float, max_age: float) -> np.ndarray | None:
        """``wrench`` without the tool's weight; ``wrench`` itself when ``mass`` is 0; None when no
        fresh gravity is known (the wrench must then not be published)."""
        if mass <= 0.0:
            return wrench
        gravity = self._gravity  # read once: the other thread replaces it
        if gravity is None or now - gravity[1] > max_age:
            return None
        return wrench - tool_gravity_wrench(mass, com, gravity[0])

    def __repr__(self) -> str:
        known = "none" if self._gravity is None else np.array2string(self._gravity[0], precision=3)
        return f"ToolGravity(gravity_ft={known})"

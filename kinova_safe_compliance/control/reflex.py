"""Collision reflexes: thresholds on the estimated external torque and contact force, latched.

Like Kortex's and Franka's collision behaviour: a tick whose τ̂e exceeds a per-joint threshold,
|τ̂e_i| > τ_th,i [N.m], or whose estimated contact force at the tool exceeds one,
‖F̂‖ > F_th [N] with F̂ the force part of (J Jᵀ + μ² I)⁻¹ J τ̂e (the damped (Jᵀ)⁺τ̂e of
:meth:`~kinova_safe_compliance.control.constraints.ForceLimit.contact_wrench`, base axes), latches
a :class:`ReflexEvent`. The controller's pipeline then reacts once, in the same tick (so the
latency is that of τ̂e itself, not of the reflex): ``stop`` holds the current pose stiffly
(targets from the state, γ → 0 at once), ``comply`` ramps γ of both tasks to 1, ``none`` only
reports. The reflex stays latched, and nothing is checked again, until :meth:`CollisionReflex.clear`
(the node's ``~/clear_reflex``).

The state machine is pure (no rclpy, no clock): :meth:`CollisionReflex.check` takes the tick's
stamp, τ̂e and the contact force; :class:`ContactForce` computes ‖F̂‖ from (q, τ̂e) with its own
Pinocchio data, only when the joint thresholds did not trip.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin

from kinova_safe_compliance.control.constraints.force_limit import contact_wrench
from kinova_safe_compliance.control.exceptions import ControlError

__all__ = ["REACTIONS", "CollisionReflex", "ContactForce", "ReflexError", "ReflexEvent"]

REACTIONS = ("stop", "comply", "none")


class ReflexError(ControlError):
    """A reflex parameter out of its range or not finite."""


@dataclasses.dataclass(frozen=True)
class ReflexEvent:
    """What latched the reflex.

    Attributes:
        stamp_ns: the joint state's stamp of the tick [ns].
        cause: ``joint_torque`` or ``contact_force``.
        joint: the joint's name (``joint_3``), or "" for the contact force.
        value: |τ̂e_i| [N.m] or ‖F̂‖ [N].
        threshold: the threshold it crossed, same unit.
        reaction: ``stop``, ``comply`` or ``none``.
    """

    stamp_ns: int
    cause: str
    joint: str
    value: float
    threshold: float
    reaction: str

    @property
    def unit(self) -> str:
        return "N.m" if self.cause == "joint_torque" else "N"

    def text(self) -> str:
        """One line: what crossed, by how much, and the reaction."""
        what = f"|tau_hat_e| of {self.joint}" if self.cause == "joint_torque" else "contact force |F_hat| at the tool"
        return (f"collision reflex at t = {self.stamp_ns / 1e9:.3f} s: {what} {self.value:.2f} {self.unit} > "
                f"{self.threshold:.2f} {self.unit}; reaction {self.reaction}; latched until ~/clear_reflex")


def _finite_in(owner: str, name: str, value: float, low: float, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not (
            math.isfinite(value) and low <= value <= high):
        raise ReflexError(f"{owner}: {name} must be a finite number in [{low:g}, {high:g}] {unit}, got {value!r}")
    return float(value)


class CollisionReflex:
    """The latched threshold check (module docstring).

    Args:
        joint_torque_thresholds: τ_th (7) [N.m], each in [0.1, 500].
        contact_force_threshold: F_th [N] in [0.1, 5000].
        reaction: one of :data:`REACTIONS`.
        joints: the joint names, for the report.

    Raises:
        ReflexError: on a value out of range, not finite, mis-sized, or an unknown reaction.
    """

    def __init__(self, joint_torque_thresholds, contact_force_threshold: float, reaction: str = "stop",
                 joints=tuple(f"joint_{i}" for i in range(1, 8))):
        values = list(joint_torque_thresholds)
        if len(values) != len(joints):
            raise ReflexError(f"CollisionReflex: joint_torque_thresholds must have {len(joints)} values, "
                              f"got {len(values)}")
        self.joint_torque_thresholds = np.array(
            [_finite_in("CollisionReflex", f"joint_torque_thresholds[{i}]", x, 0.1, 500.0, "N.m")
             for i, x in enumerate(values)])
        self.contact_force_threshold = _finite_in("CollisionReflex", "contact_force_threshold",
                                                  contact_force_threshold, 0.1, 5000.0, "N")
        if reaction not in REACTIONS:
            raise ReflexError(f"CollisionReflex: reaction must be one of {', '.join(REACTIONS)}, got {reaction!r}")
        self.reaction, self.joints = reaction, tuple(joints)
        self.latched: ReflexEvent | None = None
        self.count = 0  # reflexes latched since start

    def joint_event(self, stamp_ns: int, tau_ext) -> ReflexEvent | None:
        """The joint whose |τ̂e_i| exceeds its threshold the most (by ratio), or None."""
        ratio = np.abs(np.asarray(tau_ext, dtype=float)) / self.joint_torque_thresholds
        i = int(np.argmax(ratio))
        if not ratio[i] > 1.0:
            return None
        return ReflexEvent(stamp_ns, "joint_torque", self.joints[i], float(abs(tau_ext[i])),
                           float(self.joint_torque_thresholds[i]), self.reaction)

    def force_event(self, stamp_ns: int, force: float) -> ReflexEvent | None:
        """The contact-force event if ‖F̂‖ exceeds its threshold, or None."""
        if not force > self.contact_force_threshold:
            return None
        return ReflexEvent(stamp_ns, "contact_force", "", float(force), self.contact_force_threshold, self.reaction)

    def check(self, stamp_ns: int, tau_ext, contact_force) -> ReflexEvent | None:
        """The event latched by this tick, or None (none crossed, or already latched).

        Args:
            stamp_ns: the tick's stamp [ns].
            tau_ext: τ̂e (7) [N.m].
            contact_force: ‖F̂‖ [N], or a callable giving it (called only if no joint tripped).
        """
        if self.latched is not None:
            return None
        event = self.joint_event(stamp_ns, tau_ext)
        if event is None:
            event = self.force_event(stamp_ns, contact_force() if callable(contact_force) else contact_force)
        if event is not None:
            self.latched = event
            self.count += 1
        return event

    def clear(self) -> ReflexEvent | None:
        """Unlatch; the event that was latched (None: nothing was)."""
        event, self.latched = self.latched, None
        return event

    def __repr__(self) -> str:
        return (f"CollisionReflex(joint_torque_thresholds={self.joint_torque_thresholds.tolist()}, "
                f"contact_force_threshold={self.contact_force_threshold:g}, reaction={self.reaction!r}, "
                f"latched={self.latched is not None})")


class ContactForce:
    """‖F̂‖ [N] at a frame from (q, τ̂e): the force part of the force limit's
    :func:`~kinova_safe_compliance.control.constraints.force_limit.contact_wrench`, J in base axes
    (inf where it has none).

    Args:
        dynamics: a ``Gen3Dynamics`` (its Pinocchio model; this class keeps its own data).
        frame: the frame (default ``tool``).
    """

    def __init__(self, dynamics, frame: str = "tool"):
        self.model = dynamics.model
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(frame)

    def __call__(self, q, tau_ext) -> float:
        J = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, dtype=float), self.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        force = float(np.linalg.norm(contact_wrench(J, np.asarray(tau_ext, dtype=float))[:3]))
        return force if math.isfinite(force) else math.inf

"""6D pose task on a frame of the Gen3 (default ``tool``), with a feedforward trajectory.

Frames: every 6-vector of this task — error, twist, acceleration, rows of J — is expressed with
its origin at the task frame and the axes of the base (world) frame, ordered [linear; angular]
(``reference="world"`` of :class:`~kinova_safe_compliance.dynamics.Gen3Dynamics`). The error is

    e = [p − pᵒ ; log(R Rᵒᵀ)]  [m; rad],

the orientation part being the rotation vector (SO(3) log) that turns Rᵒ into R, in base axes.
Its time derivative is J q̇ − ẋᵒ = [ṗ − ṗᵒ; ω − ωᵒ] exactly for the position and to first order in
‖log(R Rᵒᵀ)‖ for the orientation (the usual choice of mc_rtc's transform task); the closed loop
(eq. (19)) converges either way.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from kinova_safe_compliance.control._validation import as_array
from kinova_safe_compliance.control.exceptions import InvalidTarget, TaskDefinitionError
from kinova_safe_compliance.control.tasks.task import Task
from kinova_safe_compliance.description import FRAMES

__all__ = ["EePoseTask"]


def _rigid_parts(T: np.ndarray, tol: float = 1e-6):
    """(Rᵀ, p) as nested lists if T = [R p; 0 1] with R orthonormal and det R = +1 (within
    tol), else None.

    On Python floats: a feedforward target arrives every tick, and these 13 numbers cost less
    this way than a handful of numpy calls on 3x3 arrays.
    """
    (a, b, c, p), (d, e, f, r), (g, h, i, s), (w, x, y, z) = T.tolist()
    error = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
                abs(a * c + d * f + g * i), abs(b * c + e * f + h * i),  # RᵀR − I
                abs(w), abs(x), abs(y), abs(z - 1.0))  # bottom row − [0 0 0 1]
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (error <= tol and det > 0):
        return None
    return [[a, d, g], [b, e, h], [c, f, i]], [p, r, s]


class EePoseTask(Task):
    """Track ⁰Tᵒ(t) with a frame: the operational-space task of §II-C-2.

    Args:
        frame: the controlled frame, one of :data:`~kinova_safe_compliance.description.FRAMES`.
        weight: w_k [-], scalar or 6 values (position axes then orientation axes).
        stiffness: λ_k,2 [1/s²], scalar or 6 values.
        damping: λ_k,1 [1/s], scalar or 6 values; default 2√λ_k,2 (critical damping).
        gamma: γ_k ∈ [0, 1], scalar or 6 values (compliance per axis).

    Raises:
        TaskDefinitionError: on an unknown frame or a bad gain.
        InvalidGamma: if γ_k is outside [0, 1] or not finite.
    """

    def __init__(self, frame: str = "tool", weight=1.0, stiffness=100.0, damping=None,
                 gamma=0.0):
        if frame not in FRAMES:
            raise TaskDefinitionError(
                f"EePoseTask: unknown frame {frame!r}; frames: {', '.join(FRAMES)}")
        self.frame = frame
        super().__init__(6, weight, stiffness, damping, gamma)
        self.target_pose = None
        self.target_twist = self.target_accel = self._zero

    def set_target(self, pose, twist=None, acceleration=None) -> None:
        """Set xᵒ(t): ⁰Tᵒ (4x4 [m]), ẋᵒ (6 [m/s; rad/s]), ẍᵒ (6 [m/s²; rad/s²]); all copied.

        Raises:
            InvalidTarget: if the pose is not a finite rigid transform or a vector is malformed;
                the previous target is then kept whole.
        """
        pose = as_array("EePoseTask", "pose", pose, (4, 4), InvalidTarget)
        parts = _rigid_parts(pose)
        if parts is None:
            raise InvalidTarget(f"EePoseTask: pose must be a rigid transform, got {pose!r}")
        # no feedforward: the shared zero, which the base class skips instead of subtracting
        twist = self._zero if twist is None else as_array(
            "EePoseTask", "twist", twist, (6,), InvalidTarget)
        accel = self._zero if acceleration is None else as_array(
            "EePoseTask", "acceleration", acceleration, (6,), InvalidTarget)
        # all checked: now switch the whole target at once
        self.target_pose, self.target_twist, self.target_accel = pose, twist, accel
        self._target_Rt, self._target_p = np.array(parts[0]), np.array(parts[1])

    def set_target_from_state(self, state) -> None:
        """Hold the frame where it is at this tick (zero twist and acceleration)."""
        self.set_target(state.frame_pose(self.frame))

    def compute_error(self, state) -> np.ndarray:
        """e = [p − pᵒ; log(R Rᵒᵀ)] [m; rad], base axes.

        Raises:
            InvalidTarget: if no target was set.
        """
        if self.target_pose is None:
            raise InvalidTarget("EePoseTask: no target; call set_target() first")
        T = state.frame_pose(self.frame)
        return np.concatenate((T[:3, 3] - self._target_p, pin.log3(T[:3, :3].dot(self._target_Rt))))

    def compute_jacobian(self, state) -> np.ndarray:
        """J (6x7): [ṗ; ω] = J q̇, origin at the frame, base axes."""
        return state.frame_jacobian(self.frame, "world")

    def compute_jacobian_dot_v(self, state) -> np.ndarray:
        """J̇ q̇ (6): the frame's classical acceleration [p̈; ω̇] at q̈ = 0, base axes."""
        return state.frame_jacobian_dot_v(self.frame, "world")

    def target_velocity(self, state) -> np.ndarray:
        """ẋᵒ = [ṗᵒ; ωᵒ] [m/s; rad/s]."""
        return self.target_twist

    def target_acceleration(self, state) -> np.ndarray:
        """ẍᵒ = [p̈ᵒ; ω̇ᵒ] [m/s²; rad/s²]."""
        return self.target_accel

    def __repr__(self) -> str:
        return f"EePoseTask(frame={self.frame!r}, {self._gains_repr()})"

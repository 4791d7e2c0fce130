"""Null-space posture task (task 0 of §II-C-3): J = I, a reference posture q*."""

from __future__ import annotations

import math

import numpy as np

from kinova_safe_compliance.control._validation import as_array
from kinova_safe_compliance.control.exceptions import InvalidTarget
from kinova_safe_compliance.control.tasks.task import Task

__all__ = ["PostureTask"]

_TWO_PI = 2.0 * math.pi


class PostureTask(Task):
    """w_0 ‖q̈ʳ − q̈* − γ_0 q̈ᵉ‖² with q̈* = −λ_0,1 q̇ − λ_0,2 (q ⊖ q*) (eqs. (19), (24)).

    q ⊖ q* is q − q* on limited joints and the shortest angle, wrapped to (−π, π], on continuous
    joints (1, 3, 5, 7 on the Gen3), so the task never unwinds a continuous joint by 2π.

    Args:
        weight: w_0 [-], scalar or 7 values.
        stiffness: λ_0,2 [1/s²], scalar or 7 values.
        damping: λ_0,1 [1/s], scalar or 7 values; default 2√λ_0,2 (critical damping).
        gamma: γ_0 ∈ [0, 1], scalar or 7 values; 1 gives null-space compliance.
        nv: number of joints.

    Raises:
        TaskDefinitionError: on a negative, non-finite or mis-shaped gain or weight.
        InvalidGamma: if γ_0 is outside [0, 1] or not finite.
    """

    jacobian_is_identity = True

    def __init__(self, weight=1e-2, stiffness=10.0, damping=None, gamma=0.0, nv: int = 7):
        super().__init__(nv, weight, stiffness, damping, gamma)
        self.target_q = None
        self._identity = np.eye(nv)
        self._identity.flags.writeable = False
        self._continuous = None  # (spec.continuous, indices of the continuous joints)

    def set_target(self, q_star) -> None:
        """Set the reference posture q* [rad] (copied).

        Raises:
            InvalidTarget: if q* is not nv finite values.
        """
        self.target_q = as_array("PostureTask", "q_star", q_star, (self.dim,), InvalidTarget)

    def set_target_from_state(self, state) -> None:
        """Hold the posture of this tick."""
        self.set_target(state.q)

    def compute_error(self, state) -> np.ndarray:
        """e_0 = q ⊖ q* [rad], shortest angle on continuous joints.

        Raises:
            InvalidTarget: if no target was set.
        """
        if self.target_q is None:
            raise InvalidTarget("PostureTask: no target; call set_target() first")
        e = state.q - self.target_q
        if self._continuous is None or self._continuous[0] is not state.spec.continuous:
            self._continuous = (state.spec.continuous,
                                [int(j) for j in np.flatnonzero(state.spec.continuous)])
        if self._continuous[1]:
            # wrap_angle's formula, π − ((π − x) mod 2π), on the continuous joints' Python
            # floats: Python's float % and np.mod round alike, so the result is bit for bit
            # wrap_angle's, for a fifth of its numpy calls.
            values = e.tolist()
            for j in self._continuous[1]:
                values[j] = math.pi - (math.pi - values[j]) % _TWO_PI
            e = np.array(values)
        return e

    def compute_jacobian(self, state) -> np.ndarray:
        """J_0 = I (nv x nv)."""
        return self._identity

    def compute_jacobian_dot_v(self, state) -> np.ndarray:
        """J̇_0 q̇ = 0."""
        return self._zero

    def __repr__(self) -> str:
        return f"PostureTask({self._gains_repr()})"

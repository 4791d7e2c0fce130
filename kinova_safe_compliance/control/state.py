"""The controller's view of one tick: q, q̇, dynamics terms, τ̂e and q̈ᵉ, computed once.

Like mink's ``Configuration``, one :class:`ControlState` lives as long as the controller and is
updated each tick with :meth:`ControlState.update`; tasks and constraints then read from it, so
Pinocchio runs once per tick and every consumer sees the same numbers.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from kinova_safe_compliance.control._validation import as_array, as_scalar
from kinova_safe_compliance.control.exceptions import InvalidControlState
from kinova_safe_compliance.dynamics import DynamicsTerms, Gen3Dynamics

__all__ = ["ControlState"]


class ControlState:
    """Per-tick state of the QP motion generator.

    Args:
        dynamics: the Gen3 model. Default: a fresh :class:`Gen3Dynamics`. It may be shared
            with an estimator in the same process that sees the same joint states (its terms
            at a given (q, q̇) are then computed once); any other ``compute`` on it between
            :meth:`update` and this tick's frame queries would change their kinematics.
        dt: control period T_c [s] > 0; the default λ_v and λ_θ are 1/T_c.
        use_external_torque: if False, τ̂e is treated as 0 everywhere (torque equation (10) and
            the γ_k terms of (24)): the "without" row of the paper's Table II.

    Raises:
        InvalidControlState: if dt is not a finite positive number.
    """

    def __init__(self, dynamics: Gen3Dynamics | None = None, dt: float = 1e-3,
                 use_external_torque: bool = True):
        self.dynamics = Gen3Dynamics() if dynamics is None else dynamics
        self.spec = self.dynamics.spec
        self.nv = self.dynamics.nv
        self.dt = as_scalar("ControlState", "dt", dt, 0.0, np.inf, InvalidControlState,
                            open_low=True)
        self.use_external_torque = bool(use_external_torque)
        self.q = self.v = self.terms = None
        self.tau_ext_measured = self.tau_ext = self.qdd_ext = None
        self._bias = None
        self._frames = {}

    def update(self, q, v, tau_ext=None) -> None:
        """Compute the tick's terms at (q [rad], q̇ [rad/s]) with estimate τ̂e [N.m] (default 0).

        q̈ᵉ = M_motor⁻¹ τ̂e [rad/s²] (eq. (24)): the motor-side inertia, because the command must
        also accelerate the rotors.

        Raises:
            DynamicsError: if q or q̇ is not 7 finite values.
            InvalidControlState: if τ̂e is not 7 finite values.
        """
        nv = self.nv
        measured = np.zeros(nv) if tau_ext is None else as_array(
            "ControlState", "tau_ext", tau_ext, (nv,), InvalidControlState)
        self.terms: DynamicsTerms = self.dynamics.compute(q, v)
        self.q = np.array(q, dtype=float)
        self.v = np.array(v, dtype=float)
        self._frames = {}
        self.tau_ext_measured = measured
        if self.use_external_torque:
            self.tau_ext = measured
            self.qdd_ext = self._solve_motor(measured)
        else:
            self.tau_ext = self.qdd_ext = np.zeros(nv)
        # C q̇ + g − τ̂e, shared by the torque limit and eq. (10): computed once per tick.
        self._bias = self.terms.Cv + self.terms.g - self.tau_ext
        self._bias.flags.writeable = False

    def _solve_motor(self, tau: np.ndarray) -> np.ndarray:
        """M_motor⁻¹ τ by Cholesky (M_motor is symmetric positive definite)."""
        _, x, info = lapack.dposv(self.terms.M_motor, tau)
        return x if info == 0 else np.linalg.solve(self.terms.M_motor, tau)

    def torque(self, qdd_r: np.ndarray) -> np.ndarray:
        """τʳ = M_motor q̈ʳ + C q̇ + g − τ̂e [N.m] (eq. (10)); τ̂e = 0 without external torque."""
        return self.terms.M_motor.dot(qdd_r) + self._bias

    def bias_torque(self) -> np.ndarray:
        """The part of τʳ that does not depend on q̈ʳ: C q̇ + g − τ̂e [N.m] (read-only)."""
        return self._bias

    def frame_pose(self, frame: str) -> np.ndarray:
        """⁰T_frame (4x4, [m]) at this tick's q (read-only, cached for the tick).

        Raises:
            DynamicsError: on an unknown frame.
            InvalidControlState: before the first :meth:`update`.
        """
        return self._frame_terms(frame, "world")[0]

    def frame_jacobian(self, frame: str, reference: str = "world") -> np.ndarray:
        """Frame Jacobian (6x7, rows [linear; angular]); "world": origin at the frame, base axes.

        Raises:
            DynamicsError: on an unknown frame or reference.
            InvalidControlState: before the first :meth:`update`.
        """
        return self._frame_terms(frame, reference)[1]

    def frame_jacobian_dot_v(self, frame: str, reference: str = "world") -> np.ndarray:
        """J̇ q̇ (6, [m/s²; rad/s²]): the frame's classical acceleration at q̈ = 0.

        Raises:
            DynamicsError: on an unknown frame or reference.
            InvalidControlState: before the first :meth:`update`.
        """
        return self._frame_terms(frame, reference)[2]

    def _frame_terms(self, frame: str, reference: str) -> tuple:
        """(⁰T, J, J̇ q̇) of a frame, all three computed at its first query of the tick.

        A task that uses a frame asks for all three (a pose task does), and one cache miss
        instead of three saves ~5 µs a tick at 1 kHz; a lone pose query pays ~2 µs extra.
        """
        key = (frame, reference)
        value = self._frames.get(key)
        if value is None:
            if self.terms is None:
                raise InvalidControlState(
                    "ControlState: call update(q, v, tau_ext) before queries")
            dynamics = self.dynamics
            value = (dynamics.frame_pose(frame), dynamics.frame_jacobian(frame, reference),
                     dynamics.frame_jacobian_dot_v(frame, reference))
            for array in value:
                array.setflags(write=False)  # shared by every task this tick
            self._frames[key] = value
        return value

    def __repr__(self) -> str:
        return (f"ControlState(dt={self.dt}, use_external_torque={self.use_external_torque}, "
                f"q={None if self.q is None else np.round(self.q, 4).tolist()})")

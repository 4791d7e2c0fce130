"""The readable reference of the external-torque estimator: numpy, eqs. (3)-(8) as written.

:class:`ReferenceEstimator` is what :class:`~kinova_safe_compliance.estimation.ExternalTorqueEstimator`
computes in C++ (``_estimator_core``), kept in Python so that the compiled sample can be held
against it: the tests compare the two bit for bit (test/estimation/test_estimation_compiled.py).
It is not a production code path. One ``update`` runs ``Gen3Dynamics.compute`` once and reuses
its link-side terms for the residual (:class:`~.residual.MomentumResidual`) and its kinematics
for τ_sensor = Σ J_lᵀ F_l, filtered by :class:`~.fusion.ComplementaryFilter`.

Its behaviour (first sample, bumpless gain change and sensor switch, hold of a missing wrench,
reset) is the one the public estimator documents in :mod:`~kinova_safe_compliance.estimation.estimator`.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.estimation.estimator import EstimatorOutput
from kinova_safe_compliance.estimation.fusion import ComplementaryFilter
from kinova_safe_compliance.estimation.residual import MomentumResidual
from kinova_safe_compliance.estimation.sensor_torque import sensor_joint_torque
from kinova_safe_compliance.estimation.validation import check_gain, check_sensor_frames, check_vector, is_finite

__all__ = ["ReferenceEstimator"]


class ReferenceEstimator:
    """τ̂e of eq. (7) in numpy: the reference of the compiled ExternalTorqueEstimator.

    Args:
        dynamics: the controller's ``Gen3Dynamics`` model; default: the nominal one.
        gain: K_I [1/s] of the residual and the matched filter, 0 < K_I < 1/dt.
        dt: sampling period [s].
        use_ft_sensor: fuse the F/T sensors (True) or return the residual alone (False).
        sensor_frames: measuring frame of each F/T sensor, in the order of the wrenches.

    Raises:
        EstimationError: on an invalid K_I or dt, or no or an unknown sensor frame.
    """

    def __init__(self, dynamics=None, gain: float = 10.0, dt: float = 0.001,
                 use_ft_sensor: bool = True, sensor_frames=("ft_frame",)):
        if dynamics is None:
            from kinova_safe_compliance.dynamics import Gen3Dynamics  # builds Pinocchio: lazy
            dynamics = Gen3Dynamics()
        self.dynamics = dynamics
        self.sensor_frames = check_sensor_frames(sensor_frames)
        nv = dynamics.nv
        self._residual = MomentumResidual(gain, dt, nv)
        self._filter = ComplementaryFilter(gain, dt, nv)
        self._use_ft = bool(use_ft_sensor)
        self._rebase_pending = False

    @property
    def gain(self) -> float:
        """K_I [1/s]."""
        return self._residual.gain

    @property
    def dt(self) -> float:
        """Sampling period dt [s]."""
        return self._residual.dt

    @property
    def use_ft_sensor(self) -> bool:
        """Whether the F/T sensors are fused; switching is bumpless (see the module docstring)."""
        return self._use_ft

    @use_ft_sensor.setter
    def use_ft_sensor(self, value: bool) -> None:
        value = bool(value)
        if value and not self._use_ft:
            self._rebase_pending = True
        self._use_ft = value

    def set_residual_gain(self, gain: float) -> None:
        """Change K_I [1/s] live in the residual and the filter, without a jump in τ̂e.

        Raises:
            EstimationError: on an invalid K_I; the running gain is then unchanged.
        """
        gain = check_gain(gain, self.dt)  # checked once so that both change or neither
        self._residual.set_gain(gain)
        self._filter.set_gain(gain)

    def reset(self) -> None:
        """Restart from sample 0 (p_0 taken again, r = τ_filtered = 0)."""
        self._residual.reset()
        self._filter.reset()
        self._rebase_pending = False

    def update(self, q, v, tau_measured, wrenches=None) -> EstimatorOutput:
        """Advance one tick.

        Args:
            q: joint positions [rad].
            v: joint velocities q̇ [rad/s].
            tau_measured: joint torques from the output-side torque sensors [N.m].
            wrenches: None (no F/T sample this tick) or one wrench (f [N], m [N.m]) per sensor
                frame, applied by the environment on the robot, in that frame's own axes.

        Raises:
            EstimationError: on a non-finite or wrongly sized input; the state is then unchanged.
        """
        q, v, tau = self._check_inputs(q, v, tau_measured)
        terms = self.dynamics.compute(q, v)
        if wrenches is None:
            tau_sensor = np.zeros(self.dynamics.nv)
        else:
            tau_sensor = sensor_joint_torque(self.dynamics, self.sensor_frames, wrenches)
        first = not self._residual.started
        # τ was checked above and the terms are fresh arrays of the dynamics: no second check.
        r = self._residual.advance(tau, terms.p, terms.CTv, terms.g)
        used = self._use_ft and wrenches is not None
        tau_filtered = self._filter.advance(self._filter_input(used, first, tau_sensor))
        return EstimatorOutput(tau_ext=r + tau_filtered, r=r, tau_filtered=tau_filtered,
                               tau_sensor=tau_sensor, sensor_used=used)

    def _check_inputs(self, q, v, tau_measured):
        """(q, q̇, τ) as checked float arrays: one conversion and one test for the three, and
        the per-vector checks (their messages) only when that fails."""
        nv = self.dynamics.nv
        try:
            stacked = np.array((q, v, tau_measured), dtype=float)
        except (TypeError, ValueError):
            stacked = None
        if stacked is not None and stacked.shape == (3, nv) and is_finite(stacked.ravel()):
            return stacked[0], stacked[1], stacked[2]
        return (check_vector("q [rad]", q, nv), check_vector("v [rad/s]", v, nv),
                check_vector("tau_measured [N.m]", tau_measured, nv))

    def _filter_input(self, used: bool, first: bool, tau_sensor: np.ndarray):
        if not used:
            return None  # hold: τ_filtered decays with the residual's pole
        if not first and (self._rebase_pending or not self._filter.started):
            # Switched on (or a first sensor sample after sample 0): no step in τ̂e.
            self._filter.rebase(tau_sensor)
        self._rebase_pending = False
        return tau_sensor

    def __repr__(self) -> str:
        return (f"ReferenceEstimator(gain={self.gain!r}, dt={self.dt!r}, "
                f"use_ft_sensor={self._use_ft}, sensor_frames={self.sensor_frames})")

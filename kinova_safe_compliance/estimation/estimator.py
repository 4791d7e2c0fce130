"""The external-torque estimator: residual (3) + F/T high-pass (6), fused as τ̂e = r + τ_f (7).

One ``update`` per control tick is one call into the compiled core ``_estimator_core``
(csrc/estimation/): the Gen3's dynamics in Pinocchio's C++ API (the model of the given
``Gen3Dynamics``, bit for bit), the residual, the filter and, for the node, the equivalent wrench
(Jᵀ)⁺τ̂e. Its arithmetic is the numpy reference's, operation by operation, and its matrix products
are the BLAS/LAPACK routines numpy and scipy run, so it equals
:class:`~kinova_safe_compliance.estimation.reference.ReferenceEstimator` bit for bit (the tests
hold it to that). Measured here: ~4 µs a sample (5.3 µs with the equivalent wrench) against
~15 µs (18.5 µs) for the reference, whose numpy and Pinocchio calls cost ~1 µs each.

The F/T switch is bumpless in both directions, by acting on the high-pass input only:

* off (``use_ft_sensor = False``, or no wrench this tick): the filter input is held, so
  τ_filtered decays with the residual's own pole 1 − K_I dt and τ̂e slides to r over about 5/K_I
  instead of dropping τ_filtered at once. If τ̂e was exact and τe stays constant, τe − r and
  τ_filtered are equal and both shrink by (1 − K_I dt) per step, so τ̂e even stays τe exactly.
* back on: the filter is re-based on the first new τ_sensor, so only the sensor's changes from
  then on enter τ̂e; what changed while it was off is left to the residual.

A single missing sample while the switch is on is held and not re-based: its change enters with the
next sample, as if the sample were late. A longer outage is the caller's to detect; it should switch
``use_ft_sensor`` off. Eq. (8) (τ̂e = τ_sensor to rounding) holds when every external force passes
through the sensors and the sensor is used from the first sample, including across gain changes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.estimation import _estimator_core
from kinova_safe_compliance.estimation.validation import check_dt, check_gain, check_sensor_frames

__all__ = ["EstimatorOutput", "ExternalTorqueEstimator"]

#: Relative cut-off of small singular values of the SVD fallback of (Jᵀ)⁺ (numpy.linalg.pinv's).
EE_RCOND = 1e-10


class EstimatorOutput(NamedTuple):
    """One tick of the estimator. Arrays are indexed joint_1..joint_7, in [N.m].

    A named tuple: built every sample (by the compiled core, as ``tuple.__new__`` does).

    Attributes:
        tau_ext: τ̂e = r + τ_filtered (eq. (7)); with the sensor off τ_filtered decays, leaving r.
        r: momentum residual (eq. (3)).
        tau_filtered: high-passed sensor torque (eq. (6)).
        tau_sensor: Σ J_lᵀ F_l of this tick's wrenches; zeros when none were given.
        sensor_used: True if this tick's wrenches entered the filter.
    """

    tau_ext: np.ndarray
    r: np.ndarray
    tau_filtered: np.ndarray
    tau_sensor: np.ndarray
    sensor_used: bool


class ExternalTorqueEstimator:
    """τ̂e of eq. (7) from joint states, measured joint torques and F/T wrenches.

    Args:
        dynamics: the controller's ``Gen3Dynamics`` model; default: the nominal one. The compiled
            core builds its own Pinocchio model from it (``model_arrays``) and does not call it.
        gain: K_I [1/s] of the residual and the matched filter, 0 < K_I < 1/dt.
        dt: sampling period [s].
        use_ft_sensor: fuse the F/T sensors (True) or return the residual alone (False).
        sensor_frames: measuring frame of each F/T sensor, in the order of the wrenches.

    Raises:
        EstimationError: on an invalid K_I or dt, or no or an unknown sensor frame.
    """

    def __init__(self, dynamics=None, gain: float = 10.0, dt: float = 0.001,
                 use_ft_sensor: bool = True, sensor_frames=("ft_frame",)):
        from kinova_safe_compliance.dynamics import Gen3Dynamics, model_arrays  # Pinocchio: lazy
        if dynamics is None:
            dynamics = Gen3Dynamics()
        self._dynamics = dynamics
        self.sensor_frames = check_sensor_frames(sensor_frames)
        dt = check_dt(dt)
        self._core = _estimator_core.Estimator(model_arrays(dynamics), check_gain(gain, dt), dt,
                                               bool(use_ft_sensor), list(self.sensor_frames), EstimatorOutput)

    @property
    def dynamics(self):
        """The ``Gen3Dynamics`` the core was built from, computed at the last sample's (q, q̇).

        The core does not use it; it is brought to the last sample when read, so that frame
        queries on it (``sensor_torque.equivalent_wrench``, for one) see that tick's kinematics.
        """
        state = self._core.last_state()
        if state is not None:
            self._dynamics.compute(*state)
        return self._dynamics

    @property
    def gain(self) -> float:
        """K_I [1/s]."""
        return self._core.gain

    @property
    def dt(self) -> float:
        """Sampling period dt [s]."""
        return self._core.dt

    @property
    def use_ft_sensor(self) -> bool:
        """Whether the F/T sensors are fused; switching is bumpless (see the module docstring)."""
        return self._core.use_ft_sensor

    @use_ft_sensor.setter
    def use_ft_sensor(self, value: bool) -> None:
        self._core.use_ft_sensor = bool(value)  # switched on: the core re-bases on the next sample

    def set_residual_gain(self, gain: float) -> None:
        """Change K_I [1/s] live in the residual and the filter, without a jump in τ̂e.

        Raises:
            EstimationError: on an invalid K_I; the running gain is then unchanged.
        """
        self._core.set_gain(check_gain(gain, self.dt))

    def reset(self) -> None:
        """Restart from sample 0 (p_0 taken again, r = τ_filtered = 0)."""
        self._core.reset()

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
        return self._core.update(q, v, tau_measured, wrenches)

    def update_with_wrench(self, q, v, tau_measured, wrenches=None, rcond: float = EE_RCOND):
        """:meth:`update` and the equivalent wrench at the first sensor frame, in one call.

        Returns:
            (EstimatorOutput, F): F = (Jᵀ)⁺τ̂e (f [N], m [N.m]) in the frame's own axes, as
            ``sensor_torque.equivalent_wrench(dynamics, sensor_frames[0], out.tau_ext)`` gives it.

        Raises:
            EstimationError: as :meth:`update`; or if τ̂e is not finite (the tick is then taken).
        """
        return self._core.update_ee(q, v, tau_measured, wrenches, rcond)

    def equivalent_wrench(self, tau, rcond: float = EE_RCOND) -> np.ndarray:
        """F = (Jᵀ)⁺τ at the first sensor frame (its own axes) and the last sample's kinematics.

        Raises:
            EstimationError: if tau is not 7 finite values.
        """
        return self._core.equivalent_wrench(tau, rcond)

    def __repr__(self) -> str:
        return (f"ExternalTorqueEstimator(gain={self.gain!r}, dt={self.dt!r}, "
                f"use_ft_sensor={self.use_ft_sensor}, sensor_frames={self.sensor_frames})")

"""The external-torque estimator: residual (3) + F/T high-pass (6), fused as τ̂e = r + τ_f (7).

One ``update`` per control tick runs ``Gen3Dynamics.compute`` once (the expensive call) and reuses
its link-side terms for the residual and its kinematics for τ_sensor = Σ J_lᵀ F_l.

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

from kinova_safe_compliance.description import FRAMES
from kinova_safe_compliance.estimation.fusion import ComplementaryFilter
from kinova_safe_compliance.estimation.residual import MomentumResidual
from kinova_safe_compliance.estimation.sensor_torque import sensor_joint_torque
from kinova_safe_compliance.estimation.validation import EstimationError, check_gain, check_vector, is_finite

__all__ = ["EstimatorOutput", "ExternalTorqueEstimator"]


class EstimatorOutput(NamedTuple):
    """One tick of the estimator. Arrays are indexed joint_1..joint_7, in [N.m].

    A named tuple: built every sample, it costs half of a frozen dataclass.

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
        self.sensor_frames = tuple(sensor_frames)
        if not self.sensor_frames:
            raise EstimationError("sensor_frames must name at least one frame, got ()")
        unknown = [f for f in self.sensor_frames if f not in FRAMES]
        if unknown:
            raise EstimationError(f"unknown sensor frame(s) {unknown}; frames: {', '.join(FRAMES)}")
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
        return (f"ExternalTorqueEstimator(gain={self.gain!r}, dt={self.dt!r}, "
                f"use_ft_sensor={self._use_ft}, sensor_frames={self.sensor_frames})")

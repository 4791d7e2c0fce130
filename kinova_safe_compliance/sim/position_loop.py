"""The actuators' POSITION mode: a stand-in for Kinova's position/velocity/current cascade.

Kinova's cascade runs far faster than 1 ms and is not published. At a 1 ms zero-order hold a
fixed-gain PD cannot be both stiff on a 2 kg.m² shoulder and stable on a 0.016 kg.m² wrist, so
the stand-in is shaped by the motor-side inertia: τ = M(q)(ω² e − 2ζω q̇), which puts every joint's
closed-loop poles at ω = 2π·bandwidth_hz (damping ζ) whatever the configuration. At 20 Hz the
joint_2 stiffness at home is about 1e4 N.m/rad and the gravity sag stays below 0.1 deg (no
integral action: the real actuator does not know g either). When M(q)·a would exceed an actuator
limit, the whole acceleration vector is scaled down until none does: clipping joints one by one
would break the M-shaping (the off-diagonal terms of M) and can accelerate a fast wrist joint
instead of braking it. The caller still clips to the limits.

A hold torque τ_h can be added, τ = τ_h + s·M(ω² e − 2ζω q̇), s ≤ 1 the largest scale that keeps
every joint within its limit (τ_h itself is within them): the fault stop (kortex.py) starts the
hold from the torque that was holding the arm, so taking over from TORQUE is bumpless.
"""

from __future__ import annotations

import math

import numpy as np

from kinova_safe_compliance.sim.config import PositionLoopConfig

__all__ = ["PositionLoop", "wrap"]


def wrap(x: np.ndarray) -> np.ndarray:
    """Angles (or angle errors) to (−π, π]: errors are taken the short way round."""
    return np.pi - np.mod(np.pi - x, 2.0 * np.pi)


class PositionLoop:
    """τ = M (ω² e − 2ζω q̇) on the POSITION actuators [N.m].

    Args:
        config: bandwidth [Hz] and damping ratio.
        tau_max: actuator torque limits [N.m] (7 values); None: no scaling.
    """

    def __init__(self, config: PositionLoopConfig, tau_max=None):
        omega = 2.0 * math.pi * config.bandwidth_hz
        self.kp, self.kd = omega**2, 2.0 * config.damping_ratio * omega
        self.tau_max = None if tau_max is None else np.asarray(tau_max, dtype=float)
        self._acc = np.zeros(7)

    def torque(self, target: np.ndarray, measured: np.ndarray, velocity: np.ndarray,
               mass_matrix: np.ndarray, active: np.ndarray, out: np.ndarray,
               hold: np.ndarray | None = None) -> np.ndarray:
        """Write the loop torque of the ``active`` joints into ``out`` (others untouched).

        Args:
            target: commanded angles [rad]. measured: measured angles [rad].
            velocity: joint velocities [rad/s]. mass_matrix: motor-side M(q) (7x7) [kg.m^2].
            active: seven flags, True for the joints in POSITION mode.
            hold: hold torque τ_h [N.m] added on the active joints, within the limits; None: 0.
        """
        acc = self._acc
        np.multiply(self.kp, wrap(target - measured), out=acc)
        acc -= self.kd * velocity
        acc[~active] = 0.0  # TORQUE joints are not accelerated by the loop
        tau = mass_matrix @ acc
        if hold is None:
            if self.tau_max is not None:
                excess = np.max(np.abs(tau[active]) / self.tau_max[active], initial=0.0)
                if excess > 1.0:  # keep the direction of M·a: scale it into the limits
                    tau /= excess
        else:
            if self.tau_max is not None:
                tau *= self._scale(tau, hold, active)
            tau += hold
        np.copyto(out, tau, where=active)
        return out

    def _scale(self, tau: np.ndarray, hold: np.ndarray, active: np.ndarray) -> float:
        """The largest s ≤ 1 with |τ_h + s·τ| ≤ τ_max on the active joints (|τ_h| ≤ τ_max)."""
        total = tau + hold
        if np.all(np.abs(total[active]) <= self.tau_max[active]):
            return 1.0
        room = np.where(tau > 0.0, self.tau_max - hold, self.tau_max + hold)
        with np.errstate(divide="ignore"):
            limits = np.where(active & (tau != 0.0), np.maximum(room, 0.0) / np.abs(tau), np.inf)
        return float(min(1.0, limits.min()))

    def __repr__(self) -> str:
        return f"PositionLoop(kp={self.kp:.4g} 1/s^2, kd={self.kd:.4g} 1/s)"

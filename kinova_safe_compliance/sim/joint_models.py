"""Per-joint models of what sits between the physics and the Kortex feedback.

* :class:`JointFriction`: motor-side friction τ_f(q̇), before the output torque sensor.
* :class:`TorqueSensor`: τ_out → the torque reading (sign, bias, SetTorqueOffset, noise).
* :class:`Encoder`: true angle → measured angle (quantisation, wrapping of continuous joints).

All work in place on preallocated arrays: they run once per 1 ms step.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.sim.config import FrictionConfig, TorqueSensorConfig
from kinova_safe_compliance.sim.errors import SimulationError

__all__ = ["Encoder", "JointFriction", "TorqueSensor"]

_BLOCK = 1024  # noise samples drawn per generator call (one call per ~1 s of simulation)


def _by_size(large: np.ndarray, large_value: float, small_value: float) -> np.ndarray:
    return np.where(large, large_value, small_value).astype(float)


class JointFriction:
    """Smooth Coulomb + viscous friction τ_f = τ_c·tanh(q̇/v_s) + b·q̇ [N.m], opposing q̇.

    Args:
        config: the friction levels per actuator size.
        large: seven flags, True for the large actuators (joints 1-4).
    """

    def __init__(self, config: FrictionConfig, large: np.ndarray):
        self.coulomb = _by_size(large, config.coulomb_large, config.coulomb_small)
        self.viscous = _by_size(large, config.viscous_large, config.viscous_small)
        self.smoothing_velocity = config.smoothing_velocity
        self.enabled = bool(np.any(self.coulomb) or np.any(self.viscous))
        self._work = np.zeros(7)
        self._inverse_vs = np.full(7, 1.0 / config.smoothing_velocity)  # arrays, not scalars:
        # a Python float operand costs more than the 7-element ufunc itself

    def torque(self, velocity: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write τ_f(q̇) [N.m] for joint velocities q̇ [rad/s] into ``out`` and return it."""
        if not self.enabled:
            out[:] = 0.0
            return out
        np.multiply(velocity, self._inverse_vs, out=self._work)
        np.tanh(self._work, out=self._work)
        np.multiply(self.coulomb, self._work, out=out)
        np.multiply(self.viscous, velocity, out=self._work)
        out += self._work
        return out

    def core_parameters(self) -> dict:
        """The constants of :meth:`torque` for the compiled step (``_sim_core.SimCore``)."""
        return {"coulomb": self.coulomb, "viscous": self.viscous, "inverse_vs": self._inverse_vs,
                "friction_enabled": self.enabled}

    def __repr__(self) -> str:
        return (f"JointFriction(coulomb={self.coulomb.tolist()}, viscous={self.viscous.tolist()}, "
                f"v_s={self.smoothing_velocity})")


class TorqueSensor:
    """Joint torque sensor at the output: reading = s·(τ_out + n) + b − offset [N.m].

    s is the feedback sign (kortex_torque_mode.md §5), n ~ N(0, σ²) white noise, b a constant
    per-joint bias (explicit, or drawn once from ``rng``), offset what Kortex's SetTorqueOffset
    stores (zero at start; :meth:`set_offset`).

    Args:
        config: noise, bias and sign.
        large: seven flags, True for the large actuators.
        rng: generator of the bias draw and of the noise stream.
    """

    def __init__(self, config: TorqueSensorConfig, large: np.ndarray, rng: np.random.Generator):
        self.sign = float(config.feedback_sign)
        self._sign = np.full(7, self.sign)
        self.noise_std = _by_size(large, config.noise_std_large, config.noise_std_small)
        bias_std = _by_size(large, config.bias_std_large, config.bias_std_small)
        drawn = rng.normal(0.0, 1.0, 7) * bias_std  # drawn even if overridden: streams stay put
        self.bias = np.array(config.bias, dtype=float) if config.bias else drawn
        self.offset = np.zeros(7)
        self._shift = self.bias - self.offset
        self._rng = rng
        self._noisy = bool(np.any(self.noise_std))
        self._block = np.zeros((_BLOCK, 7))
        self._next = _BLOCK

    def set_offset(self, offset) -> None:
        """Kortex ``SetTorqueOffset``: subtract ``offset`` [N.m] (7 values) from every reading.

        Raises:
            SimulationError: if offset is not 7 finite values.
        """
        offset = np.array(offset, dtype=float)
        if offset.shape != (7,) or not np.all(np.isfinite(offset)):
            raise SimulationError(f"torque offset must be 7 finite values [N.m], got {offset!r}")
        self.offset[:] = offset
        np.subtract(self.bias, self.offset, out=self._shift)

    def read(self, tau_out: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write the reading for the true output torque ``tau_out`` [N.m] into ``out``."""
        np.multiply(tau_out, self._sign, out=out)
        if self._noisy:
            if self._next == _BLOCK:
                self._refill()
            out += self._block[self._next]
            self._next += 1
        out += self._shift
        return out

    def _refill(self) -> None:
        # One generator call per _BLOCK steps, pre-scaled by sign·σ: the 1 ms path adds a row.
        self._rng.standard_normal(out=self._block)
        self._block *= self.sign * self.noise_std
        self._next = 0

    def core_parameters(self) -> dict:
        """The constants of :meth:`read` and where the noise stream stands, for the compiled
        step (``_sim_core.SimCore``), which then reads the rows and calls :meth:`_refill`."""
        return {"sign": self._sign, "noisy": self._noisy, "noise_next": self._next,
                "noise_rows": _BLOCK}

    def core_shared(self) -> dict:
        """The noise block and the shift b − offset, which the compiled step reads in place
        (updated here by :meth:`_refill` and :meth:`set_offset`, never rebound)."""
        return {"shift": self._shift, "noise": self._block}

    def __repr__(self) -> str:
        return (f"TorqueSensor(sign={self.sign:+g}, noise_std={self.noise_std.tolist()}, "
                f"bias={np.round(self.bias, 4).tolist()}, offset={self.offset.tolist()})")


class Encoder:
    """Measured angle = wrap(resolution·round(q/resolution)); also the wrapped true angle.

    Continuous joints are wrapped to (−π, π] with :func:`wrap_angle`'s formula (bit for bit).

    Args:
        resolution: quantisation step [rad]; 0 turns quantisation off.
        continuous: seven flags, True for the joints that wrap.
    """

    def __init__(self, resolution: float, continuous: np.ndarray):
        self.resolution = float(resolution)
        self.continuous = np.asarray(continuous, dtype=bool)
        self._inverse = np.full(7, 1.0 / self.resolution if self.resolution > 0.0 else 0.0)
        self._step = np.full(7, self.resolution)
        self._mask = np.vstack([self.continuous, self.continuous])
        self._wrapped = np.zeros((2, 7))
        self._pi, self._two_pi = np.full((2, 7), np.pi), np.full((2, 7), 2.0 * np.pi)

    def measure(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write [measured; true] angles [rad] (a 2x7 array ``out``) for true angles ``q``."""
        measured, true = out[0], out[1]
        true[:] = q
        if self.resolution > 0.0:
            np.multiply(q, self._inverse, out=measured)
            np.rint(measured, out=measured)
            np.multiply(measured, self._step, out=measured)
        else:
            measured[:] = q
        # wrap_angle's formula on both rows at once, kept for the continuous joints only.
        wrapped = self._wrapped
        np.subtract(self._pi, out, out=wrapped)
        np.mod(wrapped, self._two_pi, out=wrapped)
        np.subtract(self._pi, wrapped, out=wrapped)
        np.copyto(out, wrapped, where=self._mask)
        return out

    def core_parameters(self) -> dict:
        """The constants of :meth:`measure` for the compiled step (``_sim_core.SimCore``)."""
        return {"resolution": self.resolution, "encoder_inverse": self._inverse,
                "encoder_step": self._step, "continuous": self.continuous.tolist()}

    def __repr__(self) -> str:
        return f"Encoder(resolution={self.resolution:g} rad)"


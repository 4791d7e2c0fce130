"""Complementary high-pass of eq. (6) on τ_sensor, and the fusion (7) τ̂e = r + τ_filtered.

Eq. (6), τ_filtered = s/(K_I + s) τ_sensor, is discretised with the SAME pole as the explicit-Euler
residual (see :mod:`~kinova_safe_compliance.estimation.residual`), a = K_I dt:

    l_k = (1 − a) l_{k-1} + a τs_k,        τ_filtered,k = τs_k − l_k.

The residual is r_k = (1 − a) r_{k-1} + a τe_k, so H_r(z) = a z/(z − (1 − a)) and the filter is
H_f(z) = 1 − H_r(z): H_r + H_f ≡ 1 exactly in discrete time. With τs = τe, the difference
r_k − l_k = (1 − a)(r_{k-1} − l_{k-1}) starts at r_0 − l_0 = 0 − 0, hence τ̂e_k = τs_k to
rounding at every sample: eq. (8). (The authors' code uses a = 1 − exp(−K_I dt) for the F/T
low-pass, which differs from the Euler residual's a = K_I dt by O((K_I dt)²) and so is only
approximately complementary.)

Equivalently τ_filtered,k = (1 − a)(τ_filtered,k-1 + τs_k − τs_{k-1}): the high-pass passes sensor
*changes* and forgets them with the residual's pole. This form gives the two bumpless operations:

* holding (no sample): the input is held, τs_k = τs_{k-1}, so τ_filtered decays by (1 − a) a step;
* re-basing on a new input x (sensor switched back on): l ← x − τ_filtered, so the next update with
  x continues τ_filtered,k = (1 − a) τ_filtered,k-1 instead of jumping by x − (old held input).

A gain change needs nothing: the state l is kept and only a changes, so τ_filtered steps by
(τs_k − τs_{k-1}) − a'(τs_k − l_{k-1}) like any other sample; the residual re-bases its integral
the same way, so the difference r − l, and hence the exactness of (8), survives the change.

Several sensors (τ_sensor = Σ_l J_lᵀ F_l): the filter is linear, so one filter on the sum equals the
sum of one filter per sensor; feed it the sum from
:func:`~kinova_safe_compliance.estimation.sensor_torque.sensor_joint_torque`.

This class is the readable reference: production runs the same filter in the compiled core
(csrc/estimation/estimator_core.hpp, ``HighPass``), and the tests hold the two to bit equality
through :class:`~kinova_safe_compliance.estimation.reference.ReferenceEstimator`.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.estimation.validation import (
    EstimationError, GainStage, check_gain, check_vector, is_finite)

__all__ = ["ComplementaryFilter", "fuse"]


def fuse(r, tau_filtered) -> np.ndarray:
    """Eq. (7): τ̂e = r + τ_filtered [N.m]."""
    return np.asarray(r, dtype=float) + np.asarray(tau_filtered, dtype=float)


class ComplementaryFilter(GainStage):
    """The high-pass s/(K_I + s) of eq. (6), matched to the residual's discrete pole 1 − K_I dt.

    Args:
        gain: K_I [1/s] > 0 with K_I·dt < 1, the residual's gain.
        dt: sampling period [s].
        nv: number of joints.

    Raises:
        EstimationError: on an invalid K_I or dt.
    """

    @property
    def started(self) -> bool:
        """True once a first sensor torque has been fed."""
        return self._input is not None

    @property
    def low_pass(self) -> np.ndarray:
        """The low-pass state l_k [N.m], the part of τ_sensor the residual already carries."""
        return self._low.copy()

    @property
    def tau_filtered(self) -> np.ndarray:
        """The last output τ_filtered [N.m] (zeros before the first sample)."""
        return self._out.copy()

    def reset(self) -> None:
        """Forget everything: the next sample is sample 0 again (l_0 = 0, like r_0 = 0)."""
        self._input = None
        self._low = np.zeros(self._nv)
        self._out = np.zeros(self._nv)

    def set_gain(self, gain: float) -> None:
        """Change K_I [1/s]; bumpless as it is (the state l is kept).

        Raises:
            EstimationError: on an invalid K_I; the running gain is then unchanged.
        """
        self._gain = check_gain(gain, self._dt)

    def rebase(self, tau_sensor) -> None:
        """Make the next ``update(tau_sensor)`` continue τ_filtered without a step.

        Sets l ← τs − τ_filtered (and the held input to τs), so the sensor's change since the last
        input it saw is left to the residual. Use it when the sensor is switched back on.

        Raises:
            EstimationError: if tau_sensor is not nv finite values.
        """
        x = check_vector("tau_sensor [N.m]", tau_sensor, self._nv)
        self._low = x - self._out
        self._input = x

    def update(self, tau_sensor=None) -> np.ndarray:
        """Advance one sample and return τ_filtered,k [N.m].

        Args:
            tau_sensor: τs_k = Σ J_lᵀ F_l [N.m]; None holds the last input (τ_filtered decays
                with the pole 1 − K_I dt; before any input the output stays zero).

        Raises:
            EstimationError: if tau_sensor is not nv finite values; the state is then unchanged.
        """
        if tau_sensor is not None:
            tau_sensor = check_vector("tau_sensor [N.m]", tau_sensor, self._nv)
        return self.advance(tau_sensor)

    def advance(self, tau_sensor: np.ndarray | None) -> np.ndarray:
        """:meth:`update` for an input the caller made (nv floats, not modified afterwards), as
        the estimator does with its Jᵀ F; only its finiteness is checked (an overflow).

        Raises:
            EstimationError: if tau_sensor is not finite; the state is then unchanged.
        """
        if tau_sensor is None:
            if self._input is None:
                return self._out.copy()
            x = self._input
        elif not is_finite(tau_sensor):
            raise EstimationError(f"tau_sensor [N.m] must be finite, got {tau_sensor.tolist()}")
        else:
            x = tau_sensor
        if self._input is None:
            # Sample 0 mirrors the residual's r_0 = 0: l_0 = 0, so (8) is exact from k = 0.
            self._low = np.zeros(self._nv)
        else:
            a = self._gain * self._dt
            self._low = (1.0 - a) * self._low + a * x
        self._input = x
        self._out = x - self._low
        return self._out.copy()

    def __repr__(self) -> str:
        return (f"ComplementaryFilter(gain={self._gain!r}, dt={self._dt!r}, nv={self._nv}, "
                f"started={self.started})")

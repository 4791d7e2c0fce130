"""Momentum residual of eq. (3): r = K_I [p(t) − ∫₀ᵗ (τ + Cᵀq̇ − g + r) ds − p(0)].

Discretisation (the authors' choice: explicit Euler at dt, using the previous r):

    I_0 = 0,  r_0 = 0,
    I_k = I_{k-1} + dt (τ_k + Cᵀq̇_k − g_k + r_{k-1}),
    r_k = K_I (p_k − p_0 − I_k).

Why it is a first-order filter of τe. Suppose the discrete momentum balance holds,
p_k − p_{k-1} = dt (τ_k + Cᵀq̇_k − g_k + τe_k). Subtracting r_{k-1} = K_I (p_{k-1} − p_0 − I_{k-1})
from r_k gives

    r_k − r_{k-1} = K_I [(p_k − p_{k-1}) − (I_k − I_{k-1})]
                  = K_I dt [(τ_k + Cᵀq̇_k − g_k + τe_k) − (τ_k + Cᵀq̇_k − g_k + r_{k-1})]
                  = K_I dt (τe_k − r_{k-1}),

so r_k = (1 − K_I dt) r_{k-1} + K_I dt τe_k: the discrete counterpart of r/τe = K_I/(K_I + s) (5),
with pole 1 − K_I dt (stable and monotone for 0 < K_I dt < 1). The same pole is used by
:class:`~kinova_safe_compliance.estimation.fusion.ComplementaryFilter`, which makes (8) exact.

On a Gen3 the joint torque sensor sits at the actuator output, so the measured torque τ drives the
link side only: p, Cᵀq̇ and g must be the link-side terms (``DynamicsTerms.p = M_link q̇``, ``CTv``,
``g``), never the motor-side inertia with the armature.

Bumpless gain change: ``set_gain`` re-bases the integral, I ← p_{k-1} − p_0 − r_{k-1}/K_I', so that
K_I'(p_{k-1} − p_0 − I) is still r_{k-1}; from then on r follows the recursion above with K_I'.

This class is the readable reference: production runs the same recursion in the compiled core
(csrc/estimation/estimator_core.hpp, ``Residual``), operation by operation, and the tests hold
the two to bit equality through :class:`~kinova_safe_compliance.estimation.reference.ReferenceEstimator`.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.estimation.validation import (
    EstimationError, GainStage, check_gain, check_vector, is_finite)

__all__ = ["MomentumResidual"]


class MomentumResidual(GainStage):
    """Discrete momentum residual r of eq. (3), an estimate of the external joint torque τe.

    Args:
        gain: K_I [1/s] > 0 with K_I·dt < 1; the cut-off of (5) is K_I/(2π) [Hz].
        dt: sampling period [s].
        nv: number of joints.

    Raises:
        EstimationError: on an invalid K_I or dt.
    """

    @property
    def r(self) -> np.ndarray:
        """The last residual r_k [N.m] (zeros before the first update)."""
        return self._r.copy()

    @property
    def started(self) -> bool:
        """True once a first sample has set p_0."""
        return self._p0 is not None

    def reset(self) -> None:
        """Forget p_0, I and r: the next update is sample 0 again (r_0 = 0)."""
        self._p0 = None
        self._p_last = np.zeros(self._nv)
        self._integral = np.zeros(self._nv)
        self._r = np.zeros(self._nv)

    def set_gain(self, gain: float) -> None:
        """Change K_I [1/s] between two updates without a jump in r (integral re-based).

        Raises:
            EstimationError: on an invalid K_I; the running gain and state are then unchanged.
        """
        gain = check_gain(gain, self._dt)
        if self.started:
            self._integral = self._p_last - self._p0 - self._r / gain
        self._gain = gain

    def update(self, tau, p, CTv, g) -> np.ndarray:
        """Advance one sample and return r_k [N.m].

        Args:
            tau: measured (link-side) joint torque τ_k [N.m].
            p: link-side generalized momentum p_k = M_link q̇_k [N.m.s] (eq. (4)).
            CTv: C(q_k, q̇_k)ᵀ q̇_k [N.m].
            g: gravity torque g(q_k) [N.m].

        Raises:
            EstimationError: if an input is not nv finite values; the state is then unchanged.
        """
        n = self._nv
        tau, p = check_vector("tau [N.m]", tau, n), check_vector("p [N.m.s]", p, n)
        CTv, g = check_vector("CTv [N.m]", CTv, n), check_vector("g [N.m]", g, n)
        return self.advance(tau, p, CTv, g)

    def advance(self, tau: np.ndarray, p: np.ndarray, CTv: np.ndarray, g: np.ndarray
                ) -> np.ndarray:
        """:meth:`update` for inputs the caller has already checked (nv finite floats, not
        modified afterwards), as the estimator does: the same step without re-validating four
        vectors per sample. The result is still checked, so an overflow cannot enter r.

        Raises:
            EstimationError: if the step would make r or I non-finite; the state is unchanged.
        """
        if self._p0 is None:
            # Sample 0 only anchors p(0): nothing has been integrated yet, so r_0 = 0 (eq. (3)).
            self._p0 = check_vector("p [N.m.s]", p, self._nv)
        else:
            integral = self._integral + self._dt * (tau + CTv - g + self._r)
            r = self._gain * (p - self._p0 - integral)
            if not is_finite(r):
                raise EstimationError(
                    f"the residual step is not finite (r = {r.tolist()}); inputs: "
                    f"tau {tau.tolist()}, p {p.tolist()}, CTv {CTv.tolist()}, g {g.tolist()}")
            self._integral, self._r = integral, r
        self._p_last = p
        return self._r.copy()

    def __repr__(self) -> str:
        return (f"MomentumResidual(gain={self._gain!r}, dt={self._dt!r}, nv={self._nv}, "
                f"started={self.started})")

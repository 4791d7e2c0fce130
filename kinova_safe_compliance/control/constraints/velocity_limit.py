"""Joint velocity limits (11) at the acceleration level (12)."""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.control._validation import as_scalar
from kinova_safe_compliance.control.constraints.constraint import Constraint, Inequalities
from kinova_safe_compliance.control.exceptions import ConstraintDefinitionError

__all__ = ["VelocityLimit"]


class VelocityLimit(Constraint):
    """λ_v (q̇⁻ − q̇) ≤ q̈ʳ ≤ λ_v (q̇⁺ − q̇) (eq. (12)), q̇± = ±fraction · v_max.

    Derivation: with the explicit update q̇_{k+1} = q̇_k + T_c q̈ʳ, the upper bound reads
    q̇_{k+1} ≤ q̇_k + λ_v T_c (q̇⁺ − q̇_k); for 0 < λ_v T_c ≤ 1 the right side is a convex blend of
    q̇_k and q̇⁺, so a joint inside the limit stays inside and one outside returns geometrically.
    λ_v = 1/T_c returns in one tick. The bound holds on the *real* acceleration only if q̈ = q̈ʳ,
    i.e. when τ̂e is compensated in (10): the point of the paper's Table II.

    Args:
        fraction: share of the hardware limit ``spec.v_max`` [rad/s] allowed, in (0, 1].
        gain: λ_v [1/s]; default 1/T_c with T_c the state's dt.

    Raises:
        ConstraintDefinitionError: if the fraction is outside (0, 1] or the gain is not > 0.
    """

    def __init__(self, fraction: float = 0.8, gain: float | None = None):
        self.fraction = as_scalar("VelocityLimit", "fraction", fraction, 0.0, 1.0,
                                  ConstraintDefinitionError, open_low=True)
        self.gain = None if gain is None else as_scalar(
            "VelocityLimit", "gain", gain, 0.0, np.inf, ConstraintDefinitionError, open_low=True)
        self._G = None  # [I; −I], built once
        self._limit = (None, None, None)  # (spec, fraction, fraction · q̇_max), kept between ticks

    def compute_qp_inequalities(self, state) -> Inequalities:
        """14 rows: both bounds of (12) on every joint."""
        lam = 1.0 / state.dt if self.gain is None else self.gain
        spec, fraction, v_lim = self._limit
        if spec is not state.spec or fraction != self.fraction:
            v_lim = self.fraction * state.spec.v_max
            self._limit = (state.spec, self.fraction, v_lim)
        if self._G is None or self._G.shape[1] != state.nv:
            eye = np.eye(state.nv)
            self._G = np.vstack([eye, -eye])
            self._G.flags.writeable = False
        h = np.concatenate((v_lim - state.v, v_lim + state.v))
        h *= lam
        return Inequalities(self._G, h)

    def __repr__(self) -> str:
        gain = "1/dt" if self.gain is None else f"{self.gain:g}"
        return f"VelocityLimit(fraction={self.fraction:g}, gain={gain})"

"""Joint torque limits (9) written on q̈ʳ through the torque equation (10)."""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.control._validation import as_scalar
from kinova_safe_compliance.control.constraints.constraint import Constraint, Inequalities
from kinova_safe_compliance.control.exceptions import ConstraintDefinitionError

__all__ = ["TorqueLimit"]


class TorqueLimit(Constraint):
    """τ⁻ ≤ τʳ ≤ τ⁺ with τʳ = M q̈ʳ + C q̇ + g − τ̂e (eqs. (9)-(10)).

    Derivation: M is the motor-side inertia M_link + diag(armature), since the command must drive
    the rotors as well; with b = C q̇ + g − τ̂e (τ̂e = 0 when the state ignores it),

        −τ_max − b ≤ M q̈ʳ ≤ τ_max − b   ⇔   G = [M; −M],  h = [τ_max − b; τ_max + b].

    Args:
        fraction: share of the hardware limit ``spec.tau_max`` [N.m] allowed, in (0, 1].

    Raises:
        ConstraintDefinitionError: if the fraction is outside (0, 1].
    """

    def __init__(self, fraction: float = 1.0):
        self.fraction = as_scalar("TorqueLimit", "fraction", fraction, 0.0, 1.0,
                                  ConstraintDefinitionError, open_low=True)
        self._limit = (None, None, None)  # (spec, fraction, fraction · τ_max), kept between ticks

    def compute_qp_inequalities(self, state) -> Inequalities:
        """14 rows: both bounds of (9) on every joint."""
        spec, fraction, tau_max = self._limit
        if spec is not state.spec or fraction != self.fraction:
            tau_max = self.fraction * state.spec.tau_max
            self._limit = (state.spec, self.fraction, tau_max)
        b, M = state.bias_torque(), state.terms.M_motor
        # Inequalities.two_sided(M, −τ_max − b, τ_max − b), written with fewer array calls
        return Inequalities(np.concatenate((M, -M)), np.concatenate((tau_max - b, tau_max + b)))

    def __repr__(self) -> str:
        return f"TorqueLimit(fraction={self.fraction:g})"

"""Joint position limits (13) through a velocity damper (eqs. (14)-(18), signs corrected).

Derivation (upper limit of a limited joint j; the lower one is its mirror image). Let
d_j = q⁺_j − q_j be the distance to the limit (15). Inside the influence distance d_i the joint's
speed toward the limit is capped by the damper reference (14)/(18)

    q̇_j ≤ q̇̄ᵈ_j = ξ (d_j − d_s)/(d_i − d_s),

which falls linearly from ξ at d_j = d_i to 0 at the safety distance d_s. Since ḋ_j = −q̇_j this
gives ḋ_j ≥ −ξ (d_j − d_s)/(d_i − d_s), so d_j − d_s decays at most exponentially and never reaches
0. On q̈ʳ (first-order tracking of q̇̄ᵈ with gain λ_θ), the *correct* sign of (17) is

    q̈ʳ_j ≤ λ_θ (q̇̄ᵈ_j − q̇_j)          (row  e_jᵀ q̈ʳ ≤ h),
    q̈ʳ_j ≥ λ_θ (q̲̇ᵈ_j − q̇_j),  q̲̇ᵈ_j = −ξ (d_j − d_s)/(d_i − d_s)
                                      (row −e_jᵀ q̈ʳ ≤ −λ_θ (q̲̇ᵈ_j − q̇_j)).

With λ_θ = 1/T_c, a semi-implicit step (q̇_{k+1} = q̇_k + T_c q̈, q_{k+1} = q_k + T_c q̇_{k+1})
and q̈ = q̈ʳ (τ̂e compensated), d_{k+1} − d_s ≥ (d_k − d_s)(1 − T_c ξ/(d_i − d_s)) > 0 whenever
T_c ξ < d_i − d_s: the discrete loop never passes q⁺ − d_s either.

ξ (16): when d_j crosses under d_i, ξ is recomputed so that the damper starts at the current
approach speed u_j = q̇_j (upper) or −q̇_j (lower), plus ξ_off:

    ξ (d_j − d_s)/(d_i − d_s) = u_j + ξ_off (d_j − d_s)/(d_i − d_s)
    ⇔ ξ = (d_i − d_s)/(d_j − d_s) · max(u_j, 0) + ξ_off,

which is the paper's (16) with q̇_j read as the rate ḋ_j = −u_j. A joint moving away gets ξ_off.
Continuous joints have no limit and no row.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.control._validation import as_scalar
from kinova_safe_compliance.control.constraints.constraint import Constraint, Inequalities
from kinova_safe_compliance.control.exceptions import ConstraintDefinitionError

__all__ = ["JointLimitDamper"]

_SIDES = np.array([1.0, -1.0])  # row 0: upper limit q⁺, row 1: lower limit q⁻


class JointLimitDamper(Constraint):
    """Velocity damper on every limited joint (eqs. (14)-(18), signs as derived above).

    Stateful: ξ per joint and side is kept from the tick d_j crossed under d_i; :meth:`reset`
    forgets it. Defaults: d_i = 0.2 rad, d_s = 0.02 rad, ξ_off = 0.1 rad/s (the paper gives no
    numbers; mc_rtc's damper uses a 0.1 offset too).

    Attributes:
        xi: ξ [rad/s], shape (2, number of limited joints): row 0 the upper limits, row 1 the
            lower ones, columns the limited joints in order (2, 4, 6 on the Gen3); None until
            the first call.

    Args:
        d_i: influence distance d_i [rad]; the damper acts when d_j < d_i.
        d_s: safety distance d_s [rad], 0 ≤ d_s < d_i; q stays at least d_s inside its range.
        xi_off: ξ_off [rad/s] ≥ 0, speed allowed on top of the approach speed at crossing.
        gain: λ_θ [1/s]; default 1/T_c with T_c the state's dt.

    Raises:
        ConstraintDefinitionError: on a negative or non-finite distance, d_s ≥ d_i, ξ_off < 0 or
            a gain that is not > 0.
    """

    def __init__(self, d_i: float = 0.2, d_s: float = 0.02, xi_off: float = 0.1,
                 gain: float | None = None):
        owner, err = "JointLimitDamper", ConstraintDefinitionError
        self.d_i = as_scalar(owner, "d_i", d_i, 0.0, np.inf, err, open_low=True)
        self.d_s = as_scalar(owner, "d_s", d_s, 0.0, np.inf, err)
        if self.d_s >= self.d_i:
            raise err(f"{owner}: d_s must be smaller than d_i, got d_s={d_s!r}, d_i={d_i!r}")
        self.xi_off = as_scalar(owner, "xi_off", xi_off, 0.0, np.inf, err)
        self.gain = None if gain is None else as_scalar(owner, "gain", gain, 0.0, np.inf, err,
                                                        open_low=True)
        self.reset()

    def reset(self) -> None:
        """Forget ξ and the sides the joints are inside of."""
        self.xi = None  # (2, n_limited) [rad/s]: row 0 upper, row 1 lower
        self._inside = None  # 2 n_limited flags, upper sides first (the order of xi.ravel())
        self._joints = None  # indices of the limited joints

    @property
    def xi(self):
        """ξ [rad/s], (2, n_limited), read-only (None before the first tick); see the class."""
        return self._xi

    @xi.setter
    def xi(self, value) -> None:
        # the array and the Python floats the 1 kHz path reads are set together
        if value is None:
            self._xi = self._xi_list = None
            return
        self._xi = np.array(value, dtype=float).reshape(2, -1)
        self._xi.flags.writeable = False
        self._xi_list = self._xi.ravel().tolist()

    def distances(self, state) -> np.ndarray:
        """d (2 x nv) [rad]: row 0 q⁺ − q, row 1 q − q⁻ (eq. (15)); +inf on continuous joints."""
        joints = self._limited(state)
        d = np.full((2, state.nv), np.inf)
        d[:, joints] = np.reshape(self._distances(state.q.tolist()), (2, -1))
        return d

    def compute_qp_inequalities(self, state) -> Inequalities:
        """One row per joint side with d_j < d_i; empty when no joint is near a limit.

        On Python floats: 2 x 3 numbers per tick cost less this way than twenty numpy calls,
        with the same IEEE operations in the same order (the same rows, bit for bit).
        """
        self._limited(state)
        d_i, d_s = self.d_i, self.d_s
        d = self._distances(state.q.tolist())
        active = [x < d_i for x in d]
        if True not in active:
            self._inside = active
            return self._empty
        v = state.v.tolist()
        approach = [v[j] if upper else -v[j] for j, _, upper in self._sides]  # u_j
        self._update_xi(d, approach, active)
        xi, lam = self._xi_list, 1.0 / state.dt if self.gain is None else self.gain
        rows = tuple([n for n, a in enumerate(active) if a])
        # q̇̄ᵈ = ξ (d − d_s)/(d_i − d_s) (18); h = λ_θ (q̇̄ᵈ − u_j) on the row ±e_jᵀ q̈ʳ ≤ h
        h = [(xi[n] * (d[n] - d_s) / (d_i - d_s) - approach[n]) * lam for n in rows]
        G = self._row_blocks.get(rows)
        if G is None:  # a few sets of sides occur; each block is made once (read-only)
            if len(self._row_blocks) >= 64:
                self._row_blocks.clear()
            G = self._row_blocks[rows] = self._rows[list(rows)]
            G.flags.writeable = False
        return Inequalities(G, np.array(h))

    def _limited(self, state) -> np.ndarray:
        if self._joints is None:
            self._joints = np.flatnonzero(~state.spec.continuous)
            n = self._joints.size
            self.xi = np.full((2, n), self.xi_off)
            self._inside = [False] * (2 * n)
            self._index = [int(j) for j in self._joints]
            # (joint, limit, upper?) per side, upper sides first: the order of xi.ravel()
            self._sides = ([(j, float(state.spec.q_max[j]), True) for j in self._index]
                           + [(j, float(state.spec.q_min[j]), False) for j in self._index])
            # Row (side, k) of G: ±e_jᵀ for limited joint j = joints[k]; a tick picks the active.
            self._rows = np.zeros((2 * n, state.nv))
            self._rows[np.arange(2 * n), np.tile(self._joints, 2)] = np.repeat(_SIDES, n)
            self._row_blocks = {}  # active rows (tuple) -> their G block
            self._empty = Inequalities(np.zeros((0, state.nv)), np.zeros(0))
            self._empty.G.flags.writeable = self._empty.h.flags.writeable = False
        return self._joints

    def _distances(self, q: list) -> list:
        """d [rad] of every (side, limited joint), upper sides first: q⁺ − q, then q − q⁻."""
        return [limit - q[j] if upper else q[j] - limit for j, limit, upper in self._sides]

    def _update_xi(self, d: list, approach: list, active: list) -> None:
        """Recompute ξ (16) where d_j has just crossed under d_i."""
        inside = self._inside
        entering = [n for n, a in enumerate(active) if a and not inside[n]]
        if entering:
            xi, d_s = list(self._xi_list), self.d_s
            for n in entering:
                margin = d[n] - d_s
                scale = (self.d_i - d_s) / max(margin, 1e-12) if margin > 0 else 0.0
                xi[n] = scale * max(approach[n], 0.0) + self.xi_off
            self.xi = np.reshape(xi, (2, -1))
        self._inside = active

    def max_rows(self, state) -> int:
        """Two rows per limited joint at most."""
        return 2 * self._limited(state).size

    def __repr__(self) -> str:
        gain = "1/dt" if self.gain is None else f"{self.gain:g}"
        return (f"JointLimitDamper(d_i={self.d_i:g}, d_s={self.d_s:g}, "
                f"xi_off={self.xi_off:g}, gain={gain})")

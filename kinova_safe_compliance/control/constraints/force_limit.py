"""Contact-force limit along the measured contact direction, on q̈ʳ through eq. (10).

The paper's closing remark, "force limit constraints to enhance control safety in stiff tasks",
written like its velocity limits (12) and velocity damper (14)-(18): one row G q̈ʳ ≤ h that holds
the contact force at a frame below ``max_force`` however stiff the tasks are (γ_k = 0).

Estimate. F̂ = (Jᵀ)⁺ τ̂e = (J Jᵀ + μ² I)⁻¹ J τ̂e, the wrench the environment applies on the robot
at the frame origin, in base axes (J: the frame's 6x7 Jacobian, origin at the frame, base axes;
μ² = 1e-6 keeps the solve defined at a singularity, where a force along the lost direction makes no
joint torque and is estimated as 0). f̂ = F̂_lin, F̂_N = ‖f̂‖ [N], n = f̂ / F̂_N: the force the surface
pushes the robot with, i.e. the outward surface normal. The measured τ̂e is used (the state's
``tau_ext_measured``) also when ``use_external_torque`` is false, see "conservative" below.

Contact model. A linear spring of stiffness k_e [N/m] along n: F_N = k_e δ, δ the penetration,
so with the frame's linear velocity ẋ = J_lin q̇ and acceleration ẍ = J_lin q̈ + (J̇ q̇)_lin,

    δ̇ = u = −nᵀ ẋ  (speed into the surface),   δ̈ = a = −nᵀ ẍ,   Ḟ_N = k_e u.

Row. Keep F_N ≤ F_max, i.e. δ ≤ δ_max = F_max / k_e, with the second-order (exponential) barrier
used for relative-degree-2 limits — a velocity damper like (14)-(17) whose speed bound is then
tracked as in (12), with both gains set by one bandwidth ω [1/s] (``gain``), critically damped:

    ḧ + 2ω ḣ + ω² h ≥ 0  on  h = δ_max − δ = (F_max − F̂_N)/k_e   ⇔   a ≤ ω² (F_max − F̂_N)/k_e − 2ω u.

The paper's torque equation (10) with τ̂e compensated gives q̈ = q̈ʳ, so a = −nᵀ(J_lin q̈ʳ + (J̇q̇)_lin)
and, with v_n = nᵀ J_lin q̇ = −u and d_n = nᵀ (J̇ q̇)_lin,

    −nᵀ J_lin q̈ʳ ≤ ω² (F_max − F̂_N)/k_e + 2ω v_n + d_n       (G = −nᵀ J_lin,  h = right side).

Held with equality, e = δ − δ_max obeys ë + 2ω ė + ω² e = 0: F_N tends to F_max without overshoot
whenever the row starts with u₀ ≤ ω (F_max − F̂_N)/k_e (for F̂_N = ``activation_force`` and the
defaults, u₀ ≤ 50·130/75 000 ≈ 8.7 cm/s); faster, it overshoots by at most about
k_e (u₀ − ω h₀)/(e ω) [N] (e = Euler's number). Steady state (u = a = 0): the row reads
−nᵀ J_lin q̈ʳ ≤ d_n, i.e. no acceleration into the surface at F̂_N = F_max, a retreat above it —
whatever k_e is. With the semi-implicit 1 ms step, ω T_c = 0.05 ≪ 1: the discrete loop behaves as
the continuous one. Below ``activation_force`` the constraint has no row (n is noise there).

Assumptions: quasi-static contact (the steady limit is what ISO/TS 15066's quasi-static values
bound; a transient impact is limited only as far as the row is active before it); normal force
only (friction tilts f̂, and n with it); contact at the frame origin (elsewhere, J_lin misses the
ω × r part of the contact point's speed); a linear spring; τ̂e unbiased and without lag (the
residual lags the true force by ~1/K_I; the F/T fusion, with the contact beyond the sensor, by
about one tick). F̂ lagging makes the row late while the force rises (overshoot), never at steady
state. A force that is not a contact (a payload, a hand pulling) is taken for one: it limits
motion toward it (zero the estimator, or set ``activation_force`` above it).

Conservative or not. Softer real contact (k < k_e): ë + 2ω ė + ω² (k/k_e) e = 0 is overdamped,
F_N creeps up to F_max more slowly (time constant ≈ 2 k_e/(ω k)) and never overshoots:
conservative. Stiffer (κ = k/k_e > 1): not conservative. The loop is underdamped, ζ = 1/√κ,
rings at ω√κ and overshoots F_max in the transient by exp(−π/√(κ − 1)) of the force step taken
while the row is active (κ = 4: 16 %, κ = 10: 35 %, κ = 100: 73 %); the steady state is still
F_max, and the 1 ms loop stays stable while ω √κ T_c < 2 (κ < 1600 at the defaults), less with
τ̂e lag. Without τ̂e in (10) (``use_external_torque`` false) the real acceleration is
q̈ʳ + M⁻¹ τe; for a contact force alone the extra term −nᵀ J_lin M⁻¹ J_linᵀ n F_N ≤ 0 points out of
the surface, so the row errs on the safe side there too.

Defaults. ``max_force`` = 140 N: ISO/TS 15066:2016 Annex A, Table A.2, quasi-static maximum
permissible force for the body region "hands and fingers" (lower arms and wrist: 160 N; transient
contact: twice those); the smaller of the two regions a tool meets. ``contact_stiffness`` =
75 000 N/m: the effective spring constant 75 N/mm the same annex gives for hands and fingers
(lower arms 40 N/mm): the stiffer body region, so a softer real contact is the conservative side.
These are the widely published values of the annex; the standard's own text could not be consulted
here to verify them (a third-party summary of the spring constants agrees for the regions it
shows; another web summary gives different force figures), so check them against your copy before
relying on them. ``activation_force`` = 10 N (no standard value: about five times the paper's worst
τ̂e RMSE, 2 N, and well below ``max_force``); ``gain`` ω = 50 1/s (see the first-contact bound
above). The Gen3's own torque limits (39 / 9 N.m) often cap the tool force below 140 N (at the home
pose, pressing down, joint 6 gives way near 44 N), so on this arm the default binds rarely; set a
lower ``max_force`` for a task or an experiment.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from kinova_safe_compliance.control._validation import as_scalar
from kinova_safe_compliance.control.constraints.constraint import Constraint, Inequalities
from kinova_safe_compliance.control.exceptions import ConstraintDefinitionError
from kinova_safe_compliance.description import FRAMES

__all__ = ["ForceLimit", "JACOBIAN_DAMPING", "contact_wrench"]

#: μ² [-] added to the diagonal of J Jᵀ in F̂ = (J Jᵀ + μ² I)⁻¹ J τ̂e.
JACOBIAN_DAMPING = 1e-6


def contact_wrench(J: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
    """F̂ = (J Jᵀ + μ² I)⁻¹ J τ̂e [N; N.m]: the wrench at a frame that τ̂e amounts to, J (6x7) the
    frame's Jacobian in base axes; NaN where J Jᵀ + μ² I is not positive definite."""
    JJt = J.dot(J.T)
    JJt.flat[::7] += JACOBIAN_DAMPING  # the diagonal of the 6x6
    _, F, info = lapack.dposv(JJt, J.dot(tau_ext))
    return F if info == 0 else np.full(6, np.nan)


class ForceLimit(Constraint):
    """−nᵀ J_lin q̈ʳ ≤ ω² (F_max − F̂_N)/k_e + 2ω nᵀ J_lin q̇ + nᵀ (J̇ q̇)_lin (module docstring).

    Stateless: each tick's row depends only on the state (q, q̇, τ̂e).

    Args:
        max_force: F_max [N] in (0, 1000], the contact force allowed along n.
        activation_force: F̂_N [N] below which there is no row, in (0, max_force).
        contact_stiffness: k_e [N/m] in (0, 1e7], the contact model's spring.
        gain: ω [1/s] in (0, 500], the bandwidth of the force-space barrier.
        frame: where the contact force is estimated, one of
            :data:`~kinova_safe_compliance.description.FRAMES`.

    Raises:
        ConstraintDefinitionError: on a value out of its range or not finite, an activation force
            not below the maximum, or an unknown frame.
    """

    def __init__(self, max_force: float = 140.0, activation_force: float = 10.0,
                 contact_stiffness: float = 75_000.0, gain: float = 50.0, frame: str = "tool"):
        owner, err = "ForceLimit", ConstraintDefinitionError
        self.max_force = as_scalar(owner, "max_force", max_force, 0.0, 1000.0, err, open_low=True)
        self.activation_force = as_scalar(owner, "activation_force", activation_force, 0.0, 1000.0, err,
                                          open_low=True)
        if self.activation_force >= self.max_force:
            raise err(f"{owner}: activation_force must be smaller than max_force, got "
                      f"activation_force={activation_force!r}, max_force={max_force!r}")
        self.contact_stiffness = as_scalar(owner, "contact_stiffness", contact_stiffness, 0.0, 1e7, err,
                                           open_low=True)
        self.gain = as_scalar(owner, "gain", gain, 0.0, 500.0, err, open_low=True)
        if frame not in FRAMES:
            raise err(f"{owner}: unknown frame {frame!r}; frames: {', '.join(FRAMES)}")
        self.frame = frame
        self._gain2, self._gain_x2 = self.gain * self.gain, 2.0 * self.gain  # ω², 2ω

    def contact_wrench(self, state) -> np.ndarray:
        """F̂ [N; N.m] at the frame, base axes, from this tick's τ̂e as measured (:func:`contact_wrench`)."""
        return contact_wrench(state.frame_jacobian(self.frame, "world"), state.tau_ext_measured)

    def compute_qp_inequalities(self, state) -> Inequalities:
        """One row while F̂_N ≥ ``activation_force``, none below (or if F̂ is not finite).

        On Python floats for the 3-vectors, numpy (BLAS) for the products with J, in the order
        the compiled twin (csrc/control/force_limit.hpp) repeats.
        """
        fx, fy, fz = self.contact_wrench(state)[:3].tolist()
        force = math.sqrt(fx * fx + fy * fy + fz * fz)  # F̂_N [N]
        if not force >= self.activation_force:  # also NaN
            return Inequalities.empty(state.nv)
        n = [fx / force, fy / force, fz / force]
        J = state.frame_jacobian(self.frame, "world")
        J_lin = J[:3]
        a, b, c = J_lin.dot(state.v).tolist()  # ẋ = J_lin q̇
        d, e, f = state.frame_jacobian_dot_v(self.frame, "world")[:3].tolist()
        v_n = n[0] * a + n[1] * b + n[2] * c
        d_n = n[0] * d + n[1] * e + n[2] * f
        h = self._gain2 * (self.max_force - force) / self.contact_stiffness + self._gain_x2 * v_n + d_n
        G = -J_lin.T.dot(np.array(n))
        return Inequalities(G[None, :], np.array([h]))

    def max_rows(self, state) -> int:
        """One row at most."""
        return 1

    def __repr__(self) -> str:
        return (f"ForceLimit(max_force={self.max_force:g}, activation_force={self.activation_force:g}, "
                f"contact_stiffness={self.contact_stiffness:g}, gain={self.gain:g}, frame={self.frame!r})")

"""Base class of acceleration-level tasks: the only place that builds a task's QP objective.

A task k has an error e_k(q, t) = x(q) − xᵒ(t) (§II-C-2), a Jacobian J_k and a drift J̇_k q̇. The
base class turns them into the term of the compliant QP (eq. (24)):

    w_k ‖J_k q̈ʳ + J̇_k q̇ − ẍᵒ − ë*_k − γ_k J_k q̈ᵉ‖²,  ë*_k = −λ_k,1 ė_k − λ_k,2 e_k  (eq. (19)),

with ė_k = J_k q̇ − ẋᵒ and q̈ᵉ = M_motor⁻¹ τ̂e. Gains, weights and γ_k are per task axis (a
scalar is broadcast); W = diag(w_k) so the term is rᵀ W r.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.control._validation import as_gamma, as_vector

__all__ = ["Objective", "Task"]


class Objective(NamedTuple):
    """A quadratic cost ½ xᵀ H x + cᵀ x on x = q̈ʳ (the constant is dropped).

    Attributes:
        H: Hessian (nv x nv), symmetric positive semi-definite.
        c: linear term (nv).
    """

    H: np.ndarray
    c: np.ndarray

    def value(self, x: np.ndarray) -> float:
        """½ xᵀ H x + cᵀ x."""
        return float(0.5 * x @ self.H @ x + self.c @ x)


def _gain_property(name: str, doc: str, check=None, derived=None) -> property:
    """A per-axis vector attribute stored as ``_<name>``, validated on every assignment.

    ``derived(vec)``, if given, returns (attribute, value) pairs precomputed from the new value
    once here, so that the 1 kHz path does not redo them.
    """
    attr = "_" + name

    def fset(self, value):
        owner = type(self).__name__
        vec = (check(owner, value, self.dim) if check is not None
               else as_vector(owner, name, value, self.dim))
        setattr(self, attr, vec)
        for key, val in (derived(vec) if derived is not None else ()):
            setattr(self, key, val)

    return property(lambda self: getattr(self, attr).copy(), fset, doc=doc)


def _weight_column(w: np.ndarray):
    """2 W as a column, as a vector and as a matrix: the factors of H = 2 Jᵀ W J and
    c = 2 Jᵀ W b, and H itself when J = I (read-only: shared by every tick's objective)."""
    w2 = 2.0 * w
    diagonal = np.diag(w2)
    diagonal.flags.writeable = False
    return (("_weight2_col", w2[:, None]), ("_weight2", w2), ("_weight2_diag", diagonal))


class Task(abc.ABC):
    """An acceleration-level task of dimension ``dim`` (eqs. (19)-(24)).

    Args:
        dim: number of task axes.
        weight: w_k [-] (scalar or ``dim`` values, >= 0).
        stiffness: λ_k,2 [1/s²] (scalar or ``dim`` values, >= 0).
        damping: λ_k,1 [1/s] (scalar or ``dim`` values, >= 0); None: 2√λ_k,2 (critical).
        gamma: γ_k ∈ [0, 1] (scalar or ``dim`` values); 0 resists τ̂e, 1 yields to it.

    Raises:
        TaskDefinitionError: on a negative, non-finite or mis-shaped gain or weight.
        InvalidGamma: if γ_k is outside [0, 1] or not finite.
    """

    def __init__(self, dim: int, weight, stiffness, damping, gamma):
        self.dim = dim
        self._zero = np.zeros(dim)
        self._zero.flags.writeable = False
        self.weight = weight
        self.stiffness = stiffness
        self.damping = 2.0 * np.sqrt(self._stiffness) if damping is None else damping
        self.gamma = gamma

    weight = _gain_property("weight", "w_k per task axis [-] (a copy); setting validates it.",
                            derived=_weight_column)
    stiffness = _gain_property("stiffness", "λ_k,2 per task axis [1/s²] (a copy).")
    damping = _gain_property("damping", "λ_k,1 per task axis [1/s] (a copy).")
    gamma = _gain_property("gamma", "γ_k per task axis (a copy); setting validates it "
                                    "(InvalidGamma), so it can be changed live.", as_gamma,
                           derived=lambda g: (("_yields", bool(g.any())),))

    @abc.abstractmethod
    def compute_error(self, state) -> np.ndarray:
        """e_k(q, t) (dim)."""

    @abc.abstractmethod
    def compute_jacobian(self, state) -> np.ndarray:
        """J_k (dim x nv): ė_k = J_k q̇ − ẋᵒ."""

    @abc.abstractmethod
    def compute_jacobian_dot_v(self, state) -> np.ndarray:
        """J̇_k q̇ (dim)."""

    def target_velocity(self, state) -> np.ndarray:
        """ẋᵒ (dim), the feedforward target velocity; zero unless a subclass has one."""
        return self._zero

    def target_acceleration(self, state) -> np.ndarray:
        """ẍᵒ (dim), the feedforward target acceleration; zero unless a subclass has one."""
        return self._zero

    #: True in a subclass whose J_k is the identity (dim = nv) at every state: the base class
    #: then skips the products with I, which give the same numbers bit for bit.
    jacobian_is_identity = False

    def compute_error_velocity(self, state) -> np.ndarray:
        """ė_k = J_k q̇ − ẋᵒ (dim)."""
        return self._error_velocity(self.compute_jacobian(state), state)

    def _error_velocity(self, J: np.ndarray, state) -> np.ndarray:
        Jv = state.v if self.jacobian_is_identity else J.dot(state.v)
        target = self.target_velocity(state)
        return Jv if target is self._zero else Jv - target

    def compute_desired_error_acceleration(self, state) -> np.ndarray:
        """ë*_k = −λ_k,1 ė_k − λ_k,2 e_k (eq. (19))."""
        return (-self._damping * self.compute_error_velocity(state)
                - self._stiffness * self.compute_error(state))

    def compute_residual_terms(self, state) -> tuple[np.ndarray, np.ndarray]:
        """(J_k, b_k) with the (24) residual r_k = J_k q̈ʳ + b_k.

        b_k = J̇_k q̇ − ẍᵒ − ë*_k − γ_k ⊙ (J_k q̈ᵉ).
        """
        J = self.compute_jacobian(state)  # asked once: ė_k reuses it
        # b = ((J̇_k q̇ − ẍᵒ) + λ_k,1 ė_k) + λ_k,2 e_k − γ_k J_k q̈ᵉ, summed in this order; a term
        # that is exactly zero (the shared zero vector, γ_k = 0) is skipped, which leaves every
        # sum bit for bit the same and saves a numpy call (~1 µs each at 1 kHz).
        drift, accel = self.compute_jacobian_dot_v(state), self.target_acceleration(state)
        if accel is not self._zero:
            drift = drift - accel
        b = self._damping * self._error_velocity(J, state)
        if drift is not self._zero:
            b = drift + b
        b += self._stiffness * self.compute_error(state)
        if self._yields:
            b -= self._gamma * (state.qdd_ext if self.jacobian_is_identity
                                else J.dot(state.qdd_ext))
        return J, b

    def compute_qp_objective(self, state) -> Objective:
        """w_k ‖J_k q̈ʳ + b_k‖² as ½ xᵀ H x + cᵀ x: H = 2 Jᵀ W J, c = 2 Jᵀ W b (eq. (24))."""
        J, b = self.compute_residual_terms(state)
        if self.jacobian_is_identity:  # H = 2 W (made when w_k is set), c = 2 W b
            return Objective(self._weight2_diag, self._weight2 * b)  # (H, c)
        WJ = self._weight2_col * J
        return Objective(J.T.dot(WJ), WJ.T.dot(b))

    def _gains_repr(self) -> str:
        def short(x):
            return f"{x[0]:g}" if np.all(x == x[0]) else np.round(x, 4).tolist()
        return (f"weight={short(self._weight)}, stiffness={short(self._stiffness)}, "
                f"damping={short(self._damping)}, gamma={short(self._gamma)}")

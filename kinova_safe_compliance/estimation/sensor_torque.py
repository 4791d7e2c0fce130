"""Joint torque of measured wrenches, τ_sensor = Σ_l J_lᵀ F_l (eqs. (2), (6)), and its inverse.

Conventions. A wrench F = (f [N], m [N.m]) is the one applied BY the environment ON the robot
beyond the sensor, at the origin of its measuring frame (``ft_frame`` on the Gen3) and expressed in
that frame's own axes, as an F/T sensor reports it. The "world"-reference Jacobian of the frame has
its origin at the frame and the base axes, so the wrench is rotated, not moved:

    F⁰ = (R f, R m),   τ = J⁰(q)ᵀ F⁰,   R = ⁰R_frame.

This equals J_localᵀ F with the frame's "local" Jacobian, since J_local = diag(Rᵀ, Rᵀ) J⁰, which
is how it is computed: one Jacobian and one product, no rotation. Every function reads the
kinematics of the last ``Gen3Dynamics.compute(q, v)``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from kinova_safe_compliance.estimation.validation import EstimationError, check_vector

__all__ = ["equivalent_wrench", "sensor_joint_torque", "wrench_to_joint_torque"]

_REFERENCES = ("world", "local")
# (J Jᵀ)⁻¹ J τ is used when the estimated 1-norm condition of J's Cholesky factor (≈ cond J) is
# below 1/this: the normal equations then lose at most ~cond(J)² ε ≈ 1e-8 relative. Closer to a
# singularity, the SVD pseudo-inverse (with its rcond cut-off) takes over.
_CHOLESKY_RCOND = 1e-4


def wrench_to_joint_torque(dyn, frame: str, wrench) -> np.ndarray:
    """τ = Jᵀ F [N.m] of one wrench F = (f [N], m [N.m]) given in ``frame``'s own axes.

    Args:
        dyn: a ``Gen3Dynamics`` on which ``compute(q, v)`` has been called this tick.
        frame: the measuring frame (origin = point of application, e.g. "ft_frame").
        wrench: 6 values (f_x, f_y, f_z, m_x, m_y, m_z) in the frame's axes.

    Raises:
        EstimationError: if the wrench is not 6 finite values.
        DynamicsError: on an unknown frame or before ``compute``.
    """
    F = check_vector(f"wrench at {frame!r} [N, N.m]", wrench, 6)
    return dyn.frame_jacobian(frame, reference="local").T.dot(F)


def sensor_joint_torque(dyn, frames, wrenches) -> np.ndarray:
    """τ_sensor = Σ_l J_lᵀ F_l [N.m], one wrench per sensor frame (see wrench_to_joint_torque).

    Raises:
        EstimationError: if the counts differ or a wrench is not 6 finite values.
        DynamicsError: on an unknown frame or before ``compute``.
    """
    frames, wrenches = tuple(frames), list(wrenches)
    if len(wrenches) != len(frames):
        raise EstimationError(
            f"expected {len(frames)} wrench(es), one per sensor frame {frames}, "
            f"got {len(wrenches)}")
    if not frames:
        return np.zeros(dyn.nv)
    tau = wrench_to_joint_torque(dyn, frames[0], wrenches[0])  # a new array: summed into in place
    for frame, wrench in zip(frames[1:], wrenches[1:]):
        tau += wrench_to_joint_torque(dyn, frame, wrench)
    return tau


def equivalent_wrench(dyn, frame: str, tau, reference: str = "local",
                      rcond: float = 1e-10) -> np.ndarray:
    """The wrench at ``frame`` that best explains a joint torque: F = (Jᵀ)⁺ τ, for analysis.

    F = (f [N], m [N.m]) is applied by the environment on the robot at the frame origin (moments
    about that origin), expressed in the frame's own axes (``reference="local"``, comparable with
    an F/T reading) or the base axes (``"world"``). (Jᵀ)⁺ is the Moore-Penrose pseudo-inverse, i.e.
    the least-squares F minimising ‖Jᵀ F − τ‖; on the 7-DoF Gen3 away from singularities J has full
    row rank 6, so τ = Jᵀ F₀ gives back F₀ exactly and the part of τ outside range(Jᵀ) (torque no
    wrench at this frame can produce) is dropped.

    With J of full row rank, (Jᵀ)⁺ = (J Jᵀ)⁻¹ J: a 6x6 Cholesky solve, several times cheaper
    than the SVD of ``numpy.linalg.pinv`` (it runs once per estimator sample). Near a
    singularity (J's condition estimated above 1e4) the SVD is used, with ``rcond``. J is taken
    in the axes of ``reference``, which gives F in those axes directly.

    Args:
        dyn: a ``Gen3Dynamics`` on which ``compute(q, v)`` has been called this tick.
        frame: where the wrench is taken.
        tau: joint torque, e.g. τ̂e [N.m].
        reference: "local" (frame axes) or "world" (base axes).
        rcond: relative cut-off of small singular values, as in ``numpy.linalg.pinv``.

    Raises:
        EstimationError: if tau is not nv finite values or reference is unknown.
        DynamicsError: on an unknown frame or before ``compute``.
    """
    if reference not in _REFERENCES:
        raise EstimationError(
            f"unknown reference {reference!r}; choose one of {', '.join(_REFERENCES)}")
    tau = check_vector("tau [N.m]", tau, dyn.nv)
    J = dyn.frame_jacobian(frame, reference=reference)
    factor, F, info = lapack.dposv(J.dot(J.T), J.dot(tau))
    if info == 0 and lapack.dtrcon(factor)[0] > _CHOLESKY_RCOND:
        return F
    return np.linalg.pinv(J.T, rcond=rcond).dot(tau)

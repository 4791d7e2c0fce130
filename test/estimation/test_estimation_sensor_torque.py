"""Tests of τ_sensor = Jᵀ F and the equivalent wrench (Jᵀ)⁺ τ."""

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kinova_safe_compliance.description import MJCF_PATH
from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.estimation import (
    EstimationError,
    equivalent_wrench,
    sensor_joint_torque,
    wrench_to_joint_torque,
)


@pytest.fixture(scope="module")
def dyn():
    return Gen3Dynamics()


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    return model, mujoco.MjData(model)


def random_states(n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-2.0, 2.0, 7), np.concatenate([rng.normal(0, 20, 3), rng.normal(0, 2, 3)]))
            for _ in range(n)]


@pytest.mark.parametrize("q, wrench", random_states(5, 6))
def test_matches_mujoco_apply_ft(dyn, mj, q, wrench):
    # MuJoCo's own map of a world force/torque at a point of a body: independent of Pinocchio.
    model, data = mj
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    body = model.body("ft_frame").id
    R = data.xmat[body].reshape(3, 3)
    expected = np.zeros(7)
    mujoco.mj_applyFT(model, data, R @ wrench[:3], R @ wrench[3:], data.xpos[body], body, expected)
    dyn.compute(q, np.zeros(7))
    np.testing.assert_allclose(wrench_to_joint_torque(dyn, "ft_frame", wrench), expected,
                               rtol=0, atol=1e-10)


@pytest.mark.parametrize("q, wrench", random_states(3, 7))
def test_matches_virtual_work_by_finite_differences(dyn, q, wrench):
    # τ_i = f·∂p/∂q_i + m·∂θ/∂q_i, with f, m in base axes and ∂θ the rotation vector of
    # R(q + h e_i) R(q − h e_i)ᵀ over 2h (central differences, error O(h²) ≈ 1e-10).
    h = 1e-5
    dyn.compute(q, np.zeros(7))
    R = dyn.frame_pose("ft_frame")[:3, :3]
    f, m = R @ wrench[:3], R @ wrench[3:]
    expected = np.zeros(7)
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        dyn.compute(q + dq, np.zeros(7))
        T_plus = dyn.frame_pose("ft_frame")
        dyn.compute(q - dq, np.zeros(7))
        T_minus = dyn.frame_pose("ft_frame")
        dp = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
        dtheta = Rotation.from_matrix(T_plus[:3, :3] @ T_minus[:3, :3].T).as_rotvec() / (2 * h)
        expected[i] = f @ dp + m @ dtheta
    dyn.compute(q, np.zeros(7))
    np.testing.assert_allclose(wrench_to_joint_torque(dyn, "ft_frame", wrench), expected,
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("q, wrench", random_states(5, 8))
def test_pseudo_inverse_gives_back_the_wrench(dyn, q, wrench):
    dyn.compute(q, np.zeros(7))
    J = dyn.frame_jacobian("ft_frame", "world")
    assert np.linalg.svd(J, compute_uv=False)[-1] > 1e-3  # away from a singularity
    tau = wrench_to_joint_torque(dyn, "ft_frame", wrench)
    np.testing.assert_allclose(equivalent_wrench(dyn, "ft_frame", tau), wrench, atol=1e-9)
    R = dyn.frame_pose("ft_frame")[:3, :3]
    np.testing.assert_allclose(equivalent_wrench(dyn, "ft_frame", tau, reference="world"),
                               np.concatenate([R @ wrench[:3], R @ wrench[3:]]), atol=1e-9)
    # Torque in null(J) (self-motion) is produced by no wrench at the frame: it is dropped.
    null = np.linalg.svd(J)[2][-1]
    np.testing.assert_allclose(equivalent_wrench(dyn, "ft_frame", tau + 3.0 * null), wrench,
                               atol=1e-9)


def test_sensors_sum_and_a_wrench_moved_along_the_tool_is_the_same(dyn):
    # "tool" is 50 mm along ft_frame's z with the same axes: a wrench (f, m) at the tool is
    # (f, m + r × f) at ft_frame, r = (0, 0, 0.05) m.
    q, wrench = random_states(1, 9)[0]
    dyn.compute(q, np.zeros(7))
    moved = np.concatenate([wrench[:3], wrench[3:] + np.cross([0.0, 0.0, 0.05], wrench[:3])])
    np.testing.assert_allclose(wrench_to_joint_torque(dyn, "tool", wrench),
                               wrench_to_joint_torque(dyn, "ft_frame", moved), atol=1e-10)
    total = sensor_joint_torque(dyn, ("ft_frame", "tool"), [moved, -wrench])
    np.testing.assert_allclose(total, np.zeros(7), atol=1e-10)


def test_rejections(dyn):
    dyn.compute(np.zeros(7), np.zeros(7))
    with pytest.raises(EstimationError) as err:
        sensor_joint_torque(dyn, ("ft_frame",), [np.zeros(6), np.zeros(6)])
    assert str(err.value) == "expected 1 wrench(es), one per sensor frame ('ft_frame',), got 2"
    with pytest.raises(EstimationError) as err:
        wrench_to_joint_torque(dyn, "ft_frame", np.zeros(3))
    assert str(err.value) == "wrench at 'ft_frame' [N, N.m] must have shape (6,), got shape (3,)"
    with pytest.raises(EstimationError) as err:
        equivalent_wrench(dyn, "ft_frame", np.zeros(7), reference="base")
    assert str(err.value) == "unknown reference 'base'; choose one of world, local"


def test_cholesky_pseudo_inverse_equals_the_svd_one(dyn):
    """(J Jᵀ)⁻¹ J τ, the fast path, against numpy's SVD pinv away from singularities (both references)."""
    rng = np.random.default_rng(11)
    for q, _ in random_states(20, 12):
        dyn.compute(q, np.zeros(7))
        tau = rng.normal(scale=5.0, size=7)
        for reference in ("local", "world"):
            J = dyn.frame_jacobian("ft_frame", reference)
            expected = np.linalg.pinv(J.T, rcond=1e-10) @ tau
            np.testing.assert_allclose(equivalent_wrench(dyn, "ft_frame", tau, reference=reference), expected,
                                       rtol=0, atol=1e-10 * np.abs(expected).max())


def test_near_a_singularity_the_svd_takes_over(dyn):
    """Straight up with the wrist aligned, the tool Jacobian loses rank: the SVD pseudo-inverse (with its
    cut-off) is used, and gives numpy's answer exactly."""
    q = np.zeros(7)  # joints 1, 3, 5, 7 share the vertical axis
    dyn.compute(q, np.zeros(7))
    J = dyn.frame_jacobian("ft_frame", "local")
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-12
    tau = np.arange(1.0, 8.0)
    assert equivalent_wrench(dyn, "ft_frame", tau).tobytes() == (np.linalg.pinv(J.T, rcond=1e-10).dot(tau)).tobytes()

"""Pinocchio (the controller's model) against MuJoCo (the simulation) on the one MJCF."""

import mujoco
import numpy as np
import pytest

from kinova_safe_compliance.description import MJCF_PATH, load_spec
from kinova_safe_compliance.dynamics import DynamicsError, Gen3Dynamics

N_STATES = 200
REL_TOL = 1e-8


def rel_err(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12)


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_path(str(MJCF_PATH))
    return model, mujoco.MjData(model)


@pytest.fixture(scope="module")
def states():
    spec = load_spec()
    rng = np.random.default_rng(20261213)
    lo = np.where(spec.continuous, -np.pi, spec.q_min)
    hi = np.where(spec.continuous, np.pi, spec.q_max)
    return [(rng.uniform(lo, hi), rng.uniform(-spec.v_max, spec.v_max)) for _ in range(N_STATES)]


def mujoco_terms(mj, q, v):
    model, data = mj
    data.qpos[:], data.qvel[:] = q, v
    mujoco.mj_forward(model, data)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(model, data, M)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    g = data.qfrc_bias.copy()
    data.qvel[:] = v
    mujoco.mj_forward(model, data)
    return M, g, data.qfrc_bias.copy()


def site_or_body_jacobian(mj, name):
    model, data = mj
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    if site >= 0:
        mujoco.mj_jacSite(model, data, jp, jr, site)
    else:
        mujoco.mj_jacBody(model, data, jp, jr, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))
    return np.vstack([jp, jr])


def test_joint_space_terms_agree(mj, states):
    dyn = Gen3Dynamics()
    worst = {"M_motor": 0.0, "M_link": 0.0, "g": 0.0, "bias": 0.0}
    for q, v in states:
        t = dyn.compute(q, v)
        M, g, bias = mujoco_terms(mj, q, v)
        worst["M_motor"] = max(worst["M_motor"], rel_err(t.M_motor, M))
        worst["M_link"] = max(worst["M_link"], rel_err(t.M_link, M - np.diag(mj[0].dof_armature)))
        worst["g"] = max(worst["g"], rel_err(t.g, g))
        worst["bias"] = max(worst["bias"], rel_err(t.Cv + t.g, bias))
    assert max(worst.values()) < REL_TOL, worst


@pytest.mark.parametrize("frame", ["flange", "ft_frame"])
def test_frame_jacobians_agree(mj, states, frame):
    dyn = Gen3Dynamics()
    mj_name = {"flange": "flange", "ft_frame": "ft_site"}[frame]  # ft_site sits at ft_frame's origin
    worst = 0.0
    for q, v in states:
        dyn.compute(q, v)
        mujoco_terms(mj, q, v)
        worst = max(worst, rel_err(dyn.frame_jacobian(frame), site_or_body_jacobian(mj, mj_name)))
    assert worst < REL_TOL


def test_every_served_frame_is_where_mujoco_puts_it(mj, states):
    dyn = Gen3Dynamics()
    model, data = mj
    for q, v in states[:20]:
        dyn.compute(q, v)
        mujoco_terms(mj, q, v)
        for frame in ("bracelet_link", "ft_sensor", "ft_frame", "tool"):
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame)
            T = dyn.frame_pose(frame)
            np.testing.assert_allclose(T[:3, 3], data.xpos[body], atol=1e-12)
            np.testing.assert_allclose(T[:3, :3], data.xmat[body].reshape(3, 3), atol=1e-12)


def test_coriolis_satisfies_mdot_identity(states):
    """Ṁ = C + Cᵀ (the property eq. (3) relies on), checked by finite differences."""
    dyn = Gen3Dynamics()
    h = 1e-7
    for q, v in states[:20]:
        t = dyn.compute(q, v)
        Mdot = (dyn.compute(q + h * v, v).M_link - dyn.compute(q - h * v, v).M_link) / (2 * h)
        np.testing.assert_allclose(Mdot, t.C + t.C.T, atol=1e-6)


def test_jacobian_dot_v_matches_finite_differences(states):
    dyn = Gen3Dynamics()
    h = 1e-6
    for q, v in states[:20]:
        dyn.compute(q, v)
        jdv = dyn.frame_jacobian_dot_v("tool")
        dyn.compute(q + h * v, v)
        jp = dyn.frame_jacobian("tool")
        dyn.compute(q - h * v, v)
        jm = dyn.frame_jacobian("tool")
        np.testing.assert_allclose((jp - jm) / (2 * h) @ v, jdv, atol=1e-6)


def test_bad_queries_raise_with_the_valid_choices():
    dyn = Gen3Dynamics()
    with pytest.raises(DynamicsError, match="call compute"):
        dyn.frame_pose("tool")
    dyn.compute(np.zeros(7), np.zeros(7))
    with pytest.raises(DynamicsError, match=r"unknown frame 'ft_site'; frames: base_link, .*tool"):
        dyn.frame_jacobian("ft_site")
    with pytest.raises(DynamicsError, match="unknown reference 'global'; choose one of world, local"):
        dyn.frame_jacobian("tool", reference="global")
    with pytest.raises(DynamicsError, match="q must be 7 finite values"):
        dyn.compute(np.full(7, np.nan), np.zeros(7))
    with pytest.raises(DynamicsError, match="v must be 7 finite values"):
        dyn.compute(np.zeros(7), np.zeros(6))


def test_the_same_state_again_is_not_recomputed_and_another_is():
    """compute() at the (q, q̇) it computed last returns those terms; any other state is computed afresh, and
    coming back to the first gives its terms again bit for bit (what an estimator and a controller sharing one
    model rely on)."""
    rng = np.random.default_rng(3)
    dyn, fresh = Gen3Dynamics(), Gen3Dynamics()
    (qa, va), (qb, vb) = [(rng.uniform(-2, 2, 7), rng.normal(size=7)) for _ in range(2)]
    first = dyn.compute(qa, va)
    assert dyn.compute(qa.copy(), list(va)) is first
    jacobian = dyn.frame_jacobian("tool")
    other = dyn.compute(qa, vb)  # same q, another q̇
    assert other is not first and not np.array_equal(other.CTv, first.CTv)
    dyn.compute(qb, vb)
    again = dyn.compute(qa, va)
    assert again is not first
    for name in ("M_link", "M_motor", "C", "Cv", "CTv", "g", "p"):
        assert getattr(again, name).tobytes() == getattr(first, name).tobytes() == \
            getattr(fresh.compute(qa, va), name).tobytes(), name
    assert dyn.frame_jacobian("tool").tobytes() == jacobian.tobytes()
    np.testing.assert_array_equal(first.M_link, first.M_link.T)  # the full matrix, exactly symmetric

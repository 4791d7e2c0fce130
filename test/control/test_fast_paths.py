"""The 1 kHz shortcuts give the same numbers as the plain formulas, bit for bit."""

import numpy as np
import pytest

from kinova_safe_compliance.control import (
    EePoseTask, InvalidControlState, JointLimitDamper, PostureTask, Task, TorqueLimit,
    VelocityLimit, build_qp,
)
from kinova_safe_compliance.control._validation import all_finite, as_vector
from kinova_safe_compliance.description import wrap_angle
from kinova_safe_compliance.dynamics import DynamicsError

TAU_E = np.array([2.0, -1.0, 0.5, 3.0, -0.3, 0.2, 0.1])


class _PlainPosture(PostureTask):
    """The posture task through the generic J products (J = I, no shortcut)."""

    jacobian_is_identity = False


def test_identity_jacobian_shortcut_is_exact(state_factory, q_home):
    rng = np.random.default_rng(1)
    for _ in range(20):
        state = state_factory(q=q_home + rng.normal(scale=0.3, size=7),
                              v=rng.normal(size=7), tau_ext=rng.normal(scale=3.0, size=7))
        tasks = []
        for cls in (PostureTask, _PlainPosture):
            task = cls(weight=rng.uniform(0.01, 1.0, 7), stiffness=25.0, gamma=0.7)
            tasks.append(task)
        target = q_home + rng.normal(scale=0.2, size=7)
        for task in tasks:
            task.set_target(target)
            task.weight = tasks[0].weight
        fast, plain = (t.compute_qp_objective(state) for t in tasks)
        np.testing.assert_array_equal(fast.H, plain.H)
        np.testing.assert_array_equal(fast.c, plain.c)
        np.testing.assert_array_equal(tasks[0].compute_error_velocity(state),
                                      tasks[1].compute_error_velocity(state))
    assert PostureTask.jacobian_is_identity and not Task.jacobian_is_identity


def _reference_damper_rows(damper, state, inside, xi):
    """The damper's rows with numpy, as first written (eqs. (14)-(18), ξ of (16))."""
    spec, sides = state.spec, np.array([1.0, -1.0])
    joints = np.flatnonzero(~spec.continuous)
    q, v = state.q[joints], state.v[joints]
    d = np.vstack([spec.q_max[joints] - q, q - spec.q_min[joints]])
    active = d < damper.d_i
    if not active.any():
        return np.zeros((0, 7)), np.zeros(0), np.zeros_like(active), xi
    approach = sides[:, None] * v
    entering = active & ~inside
    if entering.any():
        margin = d - damper.d_s
        scale = np.where(margin > 0, (damper.d_i - damper.d_s) / np.maximum(margin, 1e-12), 0.0)
        xi = np.where(entering, scale * np.maximum(approach, 0.0) + damper.xi_off, xi)
    side, k = np.nonzero(active)
    sign = sides[side]
    v_ref = xi[side, k] * (d[side, k] - damper.d_s) / (damper.d_i - damper.d_s)
    G = np.zeros((side.size, 7))
    G[np.arange(side.size), joints[k]] = sign
    lam = 1.0 / state.dt if damper.gain is None else damper.gain
    return G, lam * (v_ref - sign * v[k]), active, xi


@pytest.mark.parametrize("damper", [JointLimitDamper(),
                                    JointLimitDamper(d_i=0.4, d_s=0.1, xi_off=0.0, gain=50.0)],
                         ids=repr)
def test_damper_rows_match_the_numpy_formulas(damper, state_factory, q_home):
    rng = np.random.default_rng(5)
    spec = state_factory().spec
    inside, xi = np.zeros((2, 3), dtype=bool), np.full((2, 3), damper.xi_off)
    rows_seen = set()
    for _ in range(300):  # joints 2, 4, 6 wander in and out of d_i on either side
        q = q_home.copy()
        for j in (1, 3, 5):
            side = rng.choice([-1.0, 1.0])
            q[j] = side * (spec.q_max[j] - rng.uniform(0.0, 0.5))
        state = state_factory(q=q, v=rng.normal(scale=0.5, size=7))
        G, h = damper.compute_qp_inequalities(state)
        G_ref, h_ref, inside, xi = _reference_damper_rows(damper, state, inside, xi)
        np.testing.assert_array_equal(G, G_ref)
        np.testing.assert_array_equal(h, h_ref)
        np.testing.assert_array_equal(damper.xi, xi)
        rows_seen.add(G.shape[0])
    assert len(rows_seen) >= 3  # inactive, one side, several sides


def test_finiteness_shortcut_handles_overflow_and_nan():
    huge = np.full(7, 1e308)  # finite, but its sum overflows
    assert all_finite(huge) and all_finite(np.zeros((4, 4)))
    assert not all_finite(np.array([0.0, np.nan])) and not all_finite(np.array([np.inf, -np.inf]))
    np.testing.assert_array_equal(as_vector("X", "w", huge, 7), huge)


def test_huge_finite_tau_ext_is_accepted_and_nan_refused(home_state, q_home):
    home_state.update(q_home, np.zeros(7), np.full(7, 1e308))
    with pytest.raises(InvalidControlState):
        home_state.update(q_home, np.zeros(7), np.full(7, np.nan))


def test_posture_error_wraps_like_wrap_angle_bit_for_bit(state_factory, q_home):
    rng = np.random.default_rng(7)
    task = PostureTask()
    task.set_target(q_home)
    spec = state_factory().spec
    edges = [np.pi, -np.pi, 3.0 * np.pi, 2.0 * np.pi, 0.0, -0.0, 1e-12, 40.0 * np.pi + 1e-9]
    for k in range(200):
        offset = rng.normal(scale=rng.choice([1e-6, 1.0, 20.0]), size=7)
        if k < len(edges):
            offset[[0, 2, 4, 6]] = edges[k]  # continuous joints exactly on the wrap points
        q = q_home + offset
        q[[1, 3, 5]] = np.clip(q[[1, 3, 5]], spec.q_min[[1, 3, 5]], spec.q_max[[1, 3, 5]])
        e = task.compute_error(state_factory(q=q))
        expected = wrap_angle(q - q_home, spec.continuous)
        np.testing.assert_array_equal(e.view(np.int64), expected.view(np.int64))  # sign of 0 too


@pytest.mark.parametrize("gamma", [0.0, 0.6])
def test_skipped_zero_terms_leave_the_objective_unchanged(state_factory, q_home, gamma):
    """No feedforward (the shared zero is skipped) against explicit zeros (subtracted)."""
    state = state_factory(v=np.linspace(-0.3, 0.3, 7), tau_ext=TAU_E)
    pose = state.frame_pose("tool").copy()
    pose[:3, 3] += [0.01, -0.02, 0.005]
    skipped, explicit = EePoseTask(gamma=gamma), EePoseTask(gamma=gamma)
    skipped.set_target(pose)
    explicit.set_target(pose, np.zeros(6), np.zeros(6))
    a, b = skipped.compute_qp_objective(state), explicit.compute_qp_objective(state)
    np.testing.assert_array_equal(a.H, b.H)
    np.testing.assert_array_equal(a.c, b.c)
    assert skipped.target_twist is not explicit.target_twist


def test_frame_terms_are_the_models_and_read_only(state_factory):
    state = state_factory(v=np.full(7, 0.2))
    dynamics = state.dynamics
    J = state.frame_jacobian("tool")  # first query: all three of the frame are made
    np.testing.assert_array_equal(J, dynamics.frame_jacobian("tool"))
    np.testing.assert_array_equal(state.frame_pose("tool"), dynamics.frame_pose("tool"))
    np.testing.assert_array_equal(state.frame_jacobian_dot_v("tool"),
                                  dynamics.frame_jacobian_dot_v("tool"))
    np.testing.assert_array_equal(state.frame_jacobian("tool", "local"),
                                  dynamics.frame_jacobian("tool", "local"))
    assert state.frame_jacobian("tool") is J  # cached for the tick
    for array in (J, state.frame_pose("tool"), state.frame_jacobian_dot_v("tool")):
        with pytest.raises(ValueError):
            array[0] = 1.0
    with pytest.raises(DynamicsError, match="unknown frame"):
        state.frame_pose("elbow_of_nowhere")
    with pytest.raises(DynamicsError, match="unknown reference"):
        state.frame_jacobian("tool", "sideways")


def test_row_layout_follows_the_constraints_and_their_sizes(state_factory, q_home):
    torque, velocity, damper = TorqueLimit(), VelocityLimit(), JointLimitDamper()
    far, near = state_factory(), state_factory(q=np.r_[q_home[:3], -2.50, q_home[4:]])
    tasks = [PostureTask()]
    tasks[0].set_target(q_home)
    assert build_qp(far, tasks, [torque, velocity, damper]).rows_of(damper) == slice(28, 28)
    problem = build_qp(near, tasks, [torque, velocity, damper])  # joint 4 inside d_i: 1 row
    assert problem.rows_of(damper) == slice(28, 29) and problem.G.shape == (29, 7)
    problem = build_qp(near, tasks, [damper, torque, velocity])  # same sizes, another order
    assert [problem.rows_of(c) for c in (damper, torque, velocity)] == [
        slice(0, 1), slice(1, 15), slice(15, 29)]
    other = TorqueLimit()
    problem = build_qp(near, tasks, [damper, other, velocity])  # same sizes, another object
    assert problem.rows_of(other) == slice(1, 15)
    with pytest.raises(KeyError):
        problem.rows_of(torque)


def test_damper_xi_is_read_only_and_assignable(state_factory, q_home):
    damper = JointLimitDamper()
    state = state_factory(q=np.r_[q_home[:3], -2.50, q_home[4:]], v=np.r_[0, 0, 0, -0.5, 0, 0, 0])
    G, h = damper.compute_qp_inequalities(state)
    with pytest.raises(ValueError):
        damper.xi[1, 1] = 5.0  # in place would leave the 1 kHz copy stale: refused
    damper.xi = np.full((2, 3), 0.3)  # assigned whole: the next rows use it
    damper._inside = [True] * 6  # already inside: ξ is not recomputed
    _, h2 = damper.compute_qp_inequalities(state)
    d = state.q[3] - state.spec.q_min[3]
    expected = (0.3 * (d - damper.d_s) / (damper.d_i - damper.d_s) - 0.5) * 1e3
    assert h2[0] == pytest.approx(expected)


def test_gamma_switched_live_turns_the_yield_term_on_and_off(state_factory, q_home):
    state = state_factory(v=np.full(7, 0.1), tau_ext=TAU_E)
    task = PostureTask(weight=0.5, stiffness=10.0, gamma=0.0)
    task.set_target(q_home)
    stiff = task.compute_qp_objective(state).c
    task.gamma = 1.0
    np.testing.assert_allclose(task.compute_qp_objective(state).c,
                               stiff - 2 * 0.5 * state.qdd_ext, rtol=1e-12, atol=1e-12)
    task.gamma = 0.0
    np.testing.assert_array_equal(task.compute_qp_objective(state).c, stiff)

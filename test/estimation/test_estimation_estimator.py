"""Tests of ExternalTorqueEstimator on a synthetic plant whose momentum balance is exact."""

import math

import numpy as np
import pytest

from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.estimation import EstimationError, ExternalTorqueEstimator
from kinova_safe_compliance.estimation.reference import ReferenceEstimator

DT = 0.001
Q0 = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])  # the "home" keyframe


@pytest.fixture(scope="module")
def plant_dyn():
    return Gen3Dynamics()


def make_plant(plant_dyn, n, wrench_of_k, tau_unsensed=None, moving=True, seed=10):
    """q, q̇, measured τ and the wrench at ft_frame with p_k − p_{k-1} = dt(τ + Cᵀq̇ − g + τe).

    τe_k = J_localᵀ F_k (+ τ_unsensed, a torque the sensor does not see); J_local is used here
    rather than the estimator's rotated world Jacobian, so the two paths are independent.
    """
    rng = np.random.default_rng(seed)
    amp, freq = rng.uniform(0.1, 0.4, 7) * moving, rng.uniform(0.5, 2.0, 7)
    t = np.arange(n) * DT
    q = Q0 + amp * np.sin(2 * np.pi * freq * t[:, None])
    v = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t[:, None])
    wrenches = np.array([wrench_of_k(k) for k in range(n)])
    tau_e, tau, p_prev = np.empty((n, 7)), np.empty((n, 7)), None
    for k in range(n):
        terms = plant_dyn.compute(q[k], v[k])
        tau_e[k] = plant_dyn.frame_jacobian("ft_frame", "local").T @ wrenches[k]
        if tau_unsensed is not None:
            tau_e[k] += tau_unsensed
        step = 0.0 if p_prev is None else (terms.p - p_prev) / DT
        tau[k] = step - terms.CTv + terms.g - tau_e[k]
        p_prev = terms.p
    return q, v, tau, wrenches, tau_e


def random_wrench(seed=11):
    rng = np.random.default_rng(seed)
    w0, w1, f1 = rng.normal(0, [10, 10, 10, 1, 1, 1]), rng.normal(0, 5, 6), rng.uniform(1, 5, 6)
    jumps = rng.normal(0, [20, 20, 20, 2, 2, 2], (4, 6))
    return lambda k: (w0 + w1 * np.sin(2 * np.pi * f1 * k * DT) + jumps[k // 250]
                      + 0.5 * np.sin(k * 1.7))


def run(est, q, v, tau, wrenches, events=None, none_at=()):
    out = []
    for k in range(len(q)):
        if events and k in events:
            events[k](est)
        w = None if k in none_at else [wrenches[k]]
        out.append(est.update(q[k], v[k], tau[k], w))
    return out


def test_fused_estimate_is_exact_when_all_force_goes_through_the_sensor(plant_dyn):
    # Eq. (8) in discrete time, with live gain changes in the middle of the run.
    q, v, tau, wrenches, tau_e = make_plant(plant_dyn, 1000, random_wrench())
    est = ExternalTorqueEstimator(gain=10.0)
    events = {300: lambda e: e.set_residual_gain(0.5), 700: lambda e: e.set_residual_gain(25.0)}
    out = run(est, q, v, tau, wrenches, events)
    tau_hat = np.array([o.tau_ext for o in out])
    error = np.max(np.abs(tau_hat - tau_e))
    assert error < 1e-9
    np.testing.assert_allclose([o.tau_sensor for o in out], tau_e, atol=1e-9)
    assert np.max(np.abs(np.array([o.r for o in out]) - tau_e)) > 1.0  # r alone lags far


def test_one_dynamics_call_per_update_in_the_reference_none_in_the_compiled_core(plant_dyn):
    # The reference reuses one Gen3Dynamics.compute per tick; the compiled core has its own
    # Pinocchio model and never calls the Python one (it only syncs it when .dynamics is read).
    q, v, tau, wrenches, _ = make_plant(plant_dyn, 5, random_wrench())
    for cls, expected in ((ReferenceEstimator, 5), (ExternalTorqueEstimator, 0)):
        dyn = Gen3Dynamics()
        calls = []
        compute = dyn.compute
        dyn.compute = lambda *a, compute=compute, calls=calls: calls.append(1) or compute(*a)
        run(cls(dyn), q, v, tau, wrenches)
        assert len(calls) == expected, cls


def test_gain_change_is_bumpless_with_an_unsensed_torque(plant_dyn):
    # τ̂e_k − τ̂e_{k-1} = Δτs_k + a_k (τu − (r − l)_{k-1}) with τu the unsensed part, so the step
    # beyond the sensor's own change is at most a_k·2|τu|; a gain change without re-basing would
    # rescale r by K_I'/K_I instead (here ≈ 2 N.m at once).
    tau_u = np.array([2.0, -1.5, 1.0, 0.5, -0.3, 0.2, 0.1])
    q, v, tau, wrenches, _ = make_plant(plant_dyn, 900, random_wrench(12), tau_unsensed=tau_u)
    est = ExternalTorqueEstimator(gain=10.0)
    events = {400: lambda e: e.set_residual_gain(0.5), 600: lambda e: e.set_residual_gain(10.0)}
    out = run(est, q, v, tau, wrenches, events)
    d_hat = np.diff([o.tau_ext for o in out], axis=0)
    d_sensor = np.diff([o.tau_sensor for o in out], axis=0)
    beyond = np.max(np.abs(d_hat - d_sensor), axis=1)
    assert np.all(beyond <= 10.0 * DT * 2 * np.max(np.abs(tau_u)) + 1e-9)
    r_before = out[399].r
    assert np.max(np.abs(r_before * (0.5 / 10.0 - 1.0))) > 1.5


def test_switching_the_sensor_off_and_on_is_bumpless(plant_dyn):
    # Static arm; F1 until k = 400, then F2. Off at k = 200, back on at k = 450.
    f1, f2 = np.array([5.0, -3.0, 8.0, 0.2, 0.1, -0.3]), np.array([-10.0, 4.0, -2.0, 0.0, 0.5, 0.4])
    q, v, tau, wrenches, tau_e = make_plant(plant_dyn, 1200, lambda k: f1 if k < 400 else f2,
                                            moving=False)
    est = ExternalTorqueEstimator(gain=10.0)
    events = {200: lambda e: setattr(e, "use_ft_sensor", False),
              450: lambda e: setattr(e, "use_ft_sensor", True)}
    out = run(est, q, v, tau, wrenches, events)
    tau_hat = np.array([o.tau_ext for o in out])
    # Off with a steady force: τ_filtered decays exactly as r rises, τ̂e stays τe.
    assert np.max(np.abs(tau_hat[:400] - tau_e[:400])) < 1e-9
    assert [o.sensor_used for o in out[199:201]] == [True, False]
    # The step F1 → F2 while off is seen through the residual only: a step of a·|ΔF-torque|.
    jump = np.abs(tau_e[400] - tau_e[399])
    np.testing.assert_allclose(np.abs(tau_hat[400] - tau_hat[399]), 10.0 * DT * jump, atol=1e-9)
    # Back on: re-based, so no jump of (τe2 − r); still a residual-sized step.
    assert np.all(np.abs(tau_hat[450] - tau_hat[449]) <= 10.0 * DT * jump + 1e-9)
    assert np.max(np.abs(tau_e[450] - tau_hat[449])) > 3.0  # what a plain restart would add
    # And it converges: after 5/K_I the error is below e^{-5} of the step.
    assert np.all(np.abs(tau_hat[950] - tau_e[950]) <= math.exp(-5) * jump + 1e-9)


def test_a_missing_sample_is_held(plant_dyn):
    f1 = np.array([5.0, -3.0, 8.0, 0.2, 0.1, -0.3])
    q, v, tau, wrenches, tau_e = make_plant(plant_dyn, 50, lambda k: f1, moving=False)
    out = run(ExternalTorqueEstimator(gain=10.0), q, v, tau, wrenches, none_at=(20, 21))
    assert not out[20].sensor_used
    np.testing.assert_array_equal(out[20].tau_sensor, np.zeros(7))
    assert np.max(np.abs(np.array([o.tau_ext for o in out]) - tau_e)) < 1e-9


@pytest.mark.parametrize("gain, reason", [
    (0, "K_I [1/s] must be > 0, got 0.0"), (-1, "K_I [1/s] must be > 0, got -1.0"),
    (math.nan, "K_I [1/s] must be finite, got nan"),
    (math.inf, "K_I [1/s] must be finite, got inf"),
])
def test_bad_gain_is_rejected_and_nothing_changes(plant_dyn, gain, reason):
    q, v, tau, wrenches, _ = make_plant(plant_dyn, 20, random_wrench())
    est, twin = ExternalTorqueEstimator(gain=10.0), ExternalTorqueEstimator(gain=10.0)
    run(est, q[:10], v[:10], tau[:10], wrenches[:10])
    run(twin, q[:10], v[:10], tau[:10], wrenches[:10])
    with pytest.raises(EstimationError) as err:
        est.set_residual_gain(gain)
    assert str(err.value) == reason + "; valid range: 0 < K_I < 1/dt = 1000 [1/s] at dt = 0.001 s"
    assert est.gain == 10.0
    a = run(est, q[10:], v[10:], tau[10:], wrenches[10:])
    b = run(twin, q[10:], v[10:], tau[10:], wrenches[10:])
    np.testing.assert_array_equal([o.tau_ext for o in a], [o.tau_ext for o in b])


def test_bad_inputs_are_rejected_and_nothing_changes(plant_dyn):
    q, v, tau, wrenches, _ = make_plant(plant_dyn, 3, random_wrench())
    est, twin = ExternalTorqueEstimator(gain=10.0), ExternalTorqueEstimator(gain=10.0)
    est.update(q[0], v[0], tau[0], [wrenches[0]])
    twin.update(q[0], v[0], tau[0], [wrenches[0]])
    bad = q[1].copy()
    bad[0] = math.nan
    with pytest.raises(EstimationError, match=r"^q \[rad\] must be finite"):
        est.update(bad, v[1], tau[1], [wrenches[1]])
    with pytest.raises(EstimationError, match=r"^tau_measured \[N.m\] must have shape \(7,\)"):
        est.update(q[1], v[1], tau[1][:6], [wrenches[1]])
    with pytest.raises(EstimationError, match=r"^wrench at 'ft_frame' \[N, N.m\] must be finite"):
        est.update(q[1], v[1], tau[1], [np.full(6, math.inf)])
    with pytest.raises(EstimationError, match=r"^expected 1 wrench\(es\)"):
        est.update(q[1], v[1], tau[1], [])
    np.testing.assert_array_equal(est.update(q[1], v[1], tau[1], [wrenches[1]]).tau_ext,
                                  twin.update(q[1], v[1], tau[1], [wrenches[1]]).tau_ext)
    with pytest.raises(EstimationError) as err:
        ExternalTorqueEstimator(est.dynamics, sensor_frames=("ft",))
    assert str(err.value).startswith("unknown sensor frame(s) ['ft']; frames: base_link, ")
    assert repr(est) == ("ExternalTorqueEstimator(gain=10.0, dt=0.001, use_ft_sensor=True, "
                         "sensor_frames=('ft_frame',))")


def test_reset_restarts_and_residual_only_mode(plant_dyn):
    q, v, tau, wrenches, tau_e = make_plant(plant_dyn, 200, random_wrench())
    est = ExternalTorqueEstimator(gain=10.0, use_ft_sensor=False)
    out = run(est, q, v, tau, wrenches)
    np.testing.assert_array_equal(out[-1].tau_ext, out[-1].r)
    np.testing.assert_array_equal(out[-1].tau_filtered, np.zeros(7))
    est.reset()
    est.use_ft_sensor = True
    first = est.update(q[0], v[0], tau[0], [wrenches[0]])
    np.testing.assert_array_equal(first.r, np.zeros(7))
    np.testing.assert_allclose(first.tau_ext, tau_e[0], atol=1e-12)  # exact again from k = 0

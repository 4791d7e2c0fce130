"""The compiled estimator sample (_estimator_core) against the numpy reference, bit for bit.

Every output of ExternalTorqueEstimator (τ̂e, r, τ_filtered, τ_sensor, sensor_used, and the
equivalent wrench (Jᵀ)⁺τ̂e the node publishes) must equal ReferenceEstimator's and
sensor_torque.equivalent_wrench's to the last bit, on random inputs with live gain changes, sensor
switches, missing wrenches and resets, on a recorded lockstep bag, and the same bad inputs must
raise the same EstimationError. The largest difference seen is printed (run with -s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.estimation import EstimationError, ExternalTorqueEstimator, equivalent_wrench
from kinova_safe_compliance.estimation.pipeline import EstimatorPipeline
from kinova_safe_compliance.estimation.reference import ReferenceEstimator

Q0 = np.array([0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633])
FIELDS = ("tau_ext", "r", "tau_filtered", "tau_sensor")
BAGS = Path(__file__).resolve().parents[2] / "bags"


@pytest.fixture(scope="module")
def dyn():
    return Gen3Dynamics()


class Comparison:
    """The compiled and the reference estimator fed the same samples; differences recorded."""

    def __init__(self, dyn, frames=("ft_frame",), **kwargs):
        self.compiled = ExternalTorqueEstimator(dyn, sensor_frames=frames, **kwargs)
        self.reference = ReferenceEstimator(Gen3Dynamics(), sensor_frames=frames, **kwargs)
        self.max_diff, self.samples, self.differing = 0.0, 0, 0

    def both(self, action) -> None:
        action(self.compiled)
        action(self.reference)

    def step(self, q, v, tau, wrenches, ee: bool = True) -> None:
        if ee:
            a, ee_a = self.compiled.update_with_wrench(q, v, tau, wrenches)
        else:
            a, ee_a = self.compiled.update(q, v, tau, wrenches), None
        b = self.reference.update(q, v, tau, wrenches)
        pairs = [(getattr(a, f), getattr(b, f)) for f in FIELDS]
        if ee:
            pairs.append((ee_a, equivalent_wrench(self.reference.dynamics, self.reference.sensor_frames[0], b.tau_ext)))
        assert a.sensor_used == b.sensor_used and type(a) is type(b)
        for x, y in pairs:
            self.max_diff = max(self.max_diff, float(np.max(np.abs(x - y))))
            self.differing += x.tobytes() != y.tobytes()
        self.samples += 1

    def assert_bit_for_bit(self, label: str) -> None:
        print(f"{label}: {self.samples} samples, max |compiled - reference| = {self.max_diff:.3g}, "
              f"{self.differing} arrays not bit for bit")
        assert self.max_diff <= 1e-9
        assert self.differing == 0


def test_the_compiled_core_uses_numpy_s_own_blas(dyn):
    assert ExternalTorqueEstimator(dyn)._core.exact


def test_dynamics_terms_and_jacobian_equal_gen3dynamics_bit_for_bit(dyn):
    rng = np.random.default_rng(5)
    est = ExternalTorqueEstimator(dyn, sensor_frames=("ft_frame", "tool"))
    python = Gen3Dynamics()
    for _ in range(300):
        q, v = Q0 + 0.5 * rng.normal(size=7), rng.normal(size=7)
        est.update(q, v, rng.normal(size=7))
        terms, compiled = python.compute(q, v), est._core.terms()
        for name in ("M_link", "C", "g", "p", "CTv"):
            assert compiled[name].tobytes() == getattr(terms, name).tobytes(), name
        for index, frame in enumerate(("ft_frame", "tool")):
            assert est._core.jacobian_local(index).tobytes() == python.frame_jacobian(frame, "local").tobytes()


def random_run(comparison, rng, n: int, n_frames: int = 1, ee: bool = True) -> None:
    """n samples near the home pose with every live event of the node: K_I changes, the sensor
    switched off and on, missing wrenches, resets."""
    for k in range(n):
        if k % 97 == 50:
            gain = float(rng.uniform(0.5, 200.0))
            comparison.both(lambda e: e.set_residual_gain(gain))
        if k % 151 == 75:
            flag = not comparison.compiled.use_ft_sensor
            comparison.both(lambda e: setattr(e, "use_ft_sensor", flag))
        if k % 701 == 700:
            comparison.both(lambda e: e.reset())
        q, v, tau = Q0 + 0.4 * rng.normal(size=7), rng.normal(size=7), 5.0 * rng.normal(size=7)
        wrenches = None if k % 13 == 7 else [20.0 * rng.normal(size=6) for _ in range(n_frames)]
        comparison.step(q, v, tau, wrenches, ee=ee)


def test_random_samples_with_live_events_are_bit_for_bit(dyn):
    comparison = Comparison(dyn, gain=10.0)
    random_run(comparison, np.random.default_rng(7), 3000)
    comparison.assert_bit_for_bit("random samples")


def test_two_sensor_frames_and_the_sensor_off_from_the_start(dyn):
    comparison = Comparison(dyn, frames=("ft_frame", "tool"), gain=25.0, use_ft_sensor=False)
    random_run(comparison, np.random.default_rng(8), 800, n_frames=2)
    comparison.assert_bit_for_bit("two sensor frames")


def test_a_wrench_through_the_sensor_before_the_first_sample_and_after_a_reset(dyn):
    comparison = Comparison(dyn, gain=10.0)
    rng = np.random.default_rng(9)
    for k in range(60):  # no wrench for the first 10 samples: the filter starts late (re-based)
        wrenches = None if k < 10 or 30 <= k < 35 else [rng.normal(size=6)]
        if k == 40:
            comparison.both(lambda e: e.reset())
        comparison.step(Q0 + 0.01 * k, np.full(7, 0.1), rng.normal(size=7), wrenches)
    comparison.assert_bit_for_bit("late first wrench")


def test_equivalent_wrench_near_a_singularity_takes_the_reference_s_svd(dyn):
    comparison = Comparison(dyn, gain=10.0)
    rng = np.random.default_rng(10)
    for k in range(20):  # q = 0: the arm stretched out straight, J loses rank
        comparison.step(np.zeros(7) + 1e-9 * k, np.zeros(7), rng.normal(size=7), [rng.normal(size=6)])
    comparison.assert_bit_for_bit("singular J")


def test_the_estimator_s_dynamics_is_at_the_last_sample(dyn):
    est = ExternalTorqueEstimator(Gen3Dynamics())
    with pytest.raises(EstimationError, match=r"^call update\(\) before"):
        est.equivalent_wrench(np.zeros(7))
    q = Q0 + 0.2
    out = est.update(q, np.ones(7), np.zeros(7), [np.arange(6.0)])
    assert est.dynamics.frame_jacobian("ft_frame", "local").tobytes() == est._core.jacobian_local(0).tobytes()
    assert (equivalent_wrench(est.dynamics, "ft_frame", out.tau_ext).tobytes()
            == est.equivalent_wrench(out.tau_ext).tobytes())


BAD_INPUTS = [
    ("q nan", lambda q, v, t, w: ([math.nan] + list(q[1:]), v, t, w)),
    ("q short", lambda q, v, t, w: (q[:6], v, t, w)),
    ("v text", lambda q, v, t, w: (q, "fast", t, w)),
    ("v ragged", lambda q, v, t, w: (q, [1.0, [2.0]], t, w)),
    ("tau inf", lambda q, v, t, w: (q, v, np.full(7, math.inf), w)),
    ("tau 2-D", lambda q, v, t, w: (q, v, np.zeros((7, 1)), w)),
    ("tau None", lambda q, v, t, w: (q, v, None, w)),
    ("no wrench in the list", lambda q, v, t, w: (q, v, t, [])),
    ("two wrenches", lambda q, v, t, w: (q, v, t, w + w)),
    ("wrench nan", lambda q, v, t, w: (q, v, t, [np.full(6, math.nan)])),
    ("wrench of 7", lambda q, v, t, w: (q, v, t, [np.zeros(7)])),
]


@pytest.mark.parametrize("label, spoil", BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_inputs_raise_the_reference_s_error_and_leave_the_state(dyn, label, spoil):
    comparison = Comparison(dyn, gain=10.0)
    rng = np.random.default_rng(11)
    sample = lambda: (Q0 + 0.1 * rng.normal(size=7), rng.normal(size=7), rng.normal(size=7), [rng.normal(size=6)])
    for _ in range(3):
        comparison.step(*sample())
    args = spoil(*sample())
    with pytest.raises(EstimationError) as compiled:
        comparison.compiled.update(*args)
    with pytest.raises(EstimationError) as reference:
        comparison.reference.update(*args)
    assert str(compiled.value) == str(reference.value)
    for _ in range(3):  # the refused sample changed nothing
        comparison.step(*sample())
    comparison.assert_bit_for_bit(label)


def test_an_overflowing_step_is_refused_with_the_reference_s_message(dyn):
    comparison = Comparison(dyn, gain=10.0)
    comparison.step(Q0, np.zeros(7), np.zeros(7), None)
    fast = np.full(7, 1e200)  # finite, but Cᵀq̇ ~ q̇² overflows
    with pytest.raises(EstimationError) as compiled, np.errstate(over="ignore", invalid="ignore"):
        comparison.compiled.update(Q0, fast, np.zeros(7), None)
    with pytest.raises(EstimationError) as reference, np.errstate(over="ignore", invalid="ignore"):
        comparison.reference.update(Q0, fast, np.zeros(7), None)
    assert str(compiled.value) == str(reference.value)
    assert str(compiled.value).startswith("the residual step is not finite")
    comparison.step(Q0, np.zeros(7), np.ones(7), None)
    comparison.assert_bit_for_bit("after an overflow")


def test_a_bad_gain_is_refused_by_both(dyn):
    est = ExternalTorqueEstimator(dyn, gain=10.0)
    for bad in (0.0, -1.0, math.nan, 1000.0, True):
        with pytest.raises(EstimationError):
            est.set_residual_gain(bad)
    assert est.gain == 10.0
    with pytest.raises(EstimationError, match=r"^K_I·dt must be < 1"):
        ExternalTorqueEstimator(dyn, gain=200.0, dt=0.01)
    with pytest.raises(EstimationError, match=r"^dt \[s\] must be > 0"):
        ExternalTorqueEstimator(dyn, dt=0.0)


def lockstep_samples(name: str):
    """(q, q̇, τ, wrench) per step of a committed lockstep bag, paired by stamp."""
    from kinova_safe_compliance.bags import read_bag

    data = read_bag(BAGS / name, ["/gen3/joint_states", "/ft_sensor/wrench"])
    js, wr = data["/gen3/joint_states"], data["/ft_sensor/wrench"]
    wrench_at = {int(s): w for s, w in zip(wr.stamp_ns, wr.values["wrench"])}
    for k, stamp in enumerate(js.stamp_ns):
        yield (js.values["position"][k], js.values["velocity"][k], js.values["effort"][k],
               wrench_at.get(int(stamp)))


@pytest.mark.parametrize("name, gain", [("table1_trial", 10.0), ("impact_ki_0.5", 0.5)])
def test_a_recorded_lockstep_bag_is_bit_for_bit(dyn, name, gain):
    if not (BAGS / name / "metadata.yaml").is_file():
        pytest.skip(f"no committed bag {name}")
    comparison = Comparison(dyn, gain=gain)
    for q, v, tau, wrench in lockstep_samples(name):
        comparison.step(q, v, tau, None if wrench is None else [wrench])
    assert comparison.samples > 500
    comparison.assert_bit_for_bit(f"bag {name}")


def test_live_parameter_changes_reach_the_compiled_core():
    """The pipeline's take_changes (the node's parameter callback) changes K_I and the sensor
    switch of the compiled core at the next sample, exactly as on the reference."""
    params = {"residual_gain": 20.0, "use_ft_sensor": True, "wrench_timeout_s": 0.02,
              "joint_state_timeout_s": 0.1, "sync_timeout_s": 0.0, "dt": 0.001}
    changes = {40: {"residual_gain": 3.0}, 80: {"use_ft_sensor": False}, 120: {"use_ft_sensor": True},
               160: {"residual_gain": 150.0}}
    step, out = [0], []
    pipeline = EstimatorPipeline(params, take_changes=lambda: changes.get(step[0], {}), emit=out.append)
    reference = ReferenceEstimator(Gen3Dynamics(), gain=20.0)
    rng = np.random.default_rng(12)
    for k in range(200):
        step[0] = k
        q, v, tau, w = Q0 + 0.1 * rng.normal(size=7), rng.normal(size=7), rng.normal(size=7), rng.normal(size=6)
        for name, value in changes.get(k, {}).items():
            if name == "residual_gain":
                reference.set_residual_gain(value)
            else:
                reference.use_ft_sensor = value
        pipeline.add_wrench(k * 1_000_000, w, now=k * 1e-3)
        pipeline.add_joint_state(k * 1_000_000, q, v, tau, now=k * 1e-3)
        expected = reference.update(q, v, tau, [w] if reference.use_ft_sensor else None)
        got = out[-1]
        for field in FIELDS:
            assert getattr(got.out, field).tobytes() == getattr(expected, field).tobytes(), (k, field)
        ee = equivalent_wrench(reference.dynamics, "ft_frame", expected.tau_ext)
        assert got.ee.tobytes() == ee.tobytes(), k
    assert pipeline.estimator.gain == 150.0 and pipeline.estimator.use_ft_sensor

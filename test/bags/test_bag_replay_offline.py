"""bag_replay offline: the estimator without DDS, equal to the node bit for bit on a lockstep run."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kinova_safe_compliance.bags import BagWriter, bag_topics, qos_profile, read_bag
from kinova_safe_compliance.bags.replay import (
    ESTIMATOR_INPUTS,
    ESTIMATOR_OUTPUTS,
    JOINT_STATES,
    WRENCH,
    EstimatorReplay,
    compare_with_recorded,
    estimator_parameters,
    is_lockstep,
    read_inputs,
    replay_estimator,
)
from kinova_safe_compliance.estimation import ExternalTorqueEstimator, equivalent_wrench

ROOT = Path(__file__).resolve().parents[2]
BAG_REPLAY = [sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay"]


def run(args, **kwargs):
    return subprocess.run(BAG_REPLAY + [str(a) for a in args], capture_output=True, text=True, timeout=120,
                          cwd=ROOT, **kwargs)


@pytest.mark.slow
def test_lockstep_run_replays_bit_for_bit(lockstep_bag, tmp_path):
    """The graph in lockstep (payload, torque mode, ~1 s), recorded; the replay equals the node."""
    counts = {topic: n for topic, (_, n) in bag_topics(lockstep_bag).items()}
    assert counts["/gen3/joint_states"] >= 1100 and counts["/torque_estimator/external_torque"] >= 1100, counts
    assert is_lockstep(lockstep_bag)
    out = tmp_path / "replayed"
    proc = run(["offline", lockstep_bag, "-o", out, "--compare"])
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "lockstep bag" in proc.stdout
    for topic in ESTIMATOR_OUTPUTS:
        assert f"{topic}: {counts[topic]} of {counts[topic]} recorded messages bit for bit" in proc.stdout
    # Independently of --compare: the replayed bag's arrays equal the recorded ones exactly.
    recorded, replayed = read_bag(lockstep_bag, list(ESTIMATOR_OUTPUTS)), read_bag(out)
    assert set(bag_topics(out)) == set(ESTIMATOR_OUTPUTS)
    for topic in ESTIMATOR_OUTPUTS:
        a, b = recorded[topic], replayed[topic]
        assert a.msgtype == b.msgtype == ESTIMATOR_OUTPUTS[topic]
        np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
        key = "effort" if "effort" in a.values else "wrench"
        assert a.values[key].tobytes() == b.values[key].tobytes(), topic
    # The run did something: the payload loads the arm, τ̂e tracks the true external torque.
    tau_hat = recorded["/torque_estimator/external_torque"].values["effort"]
    truth = read_bag(lockstep_bag, ["/sim/external_torque"])["/sim/external_torque"].values["effort"]
    assert np.max(np.abs(tau_hat[-1])) > 2.0
    n = min(len(tau_hat), len(truth))
    assert np.sqrt(np.mean((tau_hat[n // 2:n] - truth[n // 2:n]) ** 2)) < 1.0


def test_replay_equals_the_core_fed_by_hand(synthetic_bag):
    """Paired by stamp, each output is the core's update on the same arrays, in order."""
    params = estimator_parameters(None, {"sync_timeout_s": 0.5, "residual_gain": 20.0})
    result = replay_estimator(synthetic_bag, params)
    data = read_bag(synthetic_bag)
    js, wr = data["/gen3/joint_states"], data["/ft_sensor/wrench"]
    core = ExternalTorqueEstimator(gain=20.0, dt=0.001)
    for k in range(200):
        out = core.update(js.values["position"][k], js.values["velocity"][k], js.values["effort"][k],
                          [wr.values["wrench"][k]])
        assert out.tau_ext.tobytes() == result.tau_ext[k].tobytes()
        assert equivalent_wrench(core.dynamics, "ft_frame", out.tau_ext).tobytes() == result.ee_wrench[k].tobytes()
    assert result.counters["sync_matched"] == len(result) == 10_000
    assert result.matched.all() and (result.wrench_stamp_ns == result.stamp_ns).all()


def test_offline_replay_is_faster_than_real_time(synthetic_bag, tmp_path):
    """Measured on this process's CPU time (other processes' load does not count), printed with wall time."""
    params = estimator_parameters(None, {"sync_timeout_s": 0.5})
    start, cpu = time.perf_counter(), time.process_time()
    result = replay_estimator(synthetic_bag, params)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    print(f"offline replay of a 10 s bag (10000 joint states + 10000 wrenches, 4 output topics): "
          f"{cpu:.2f} s CPU = {10.0 / cpu:.1f}x real time ({elapsed:.2f} s wall = {10.0 / elapsed:.1f}x)")
    assert len(result) == 10_000
    assert 10.0 / cpu >= 3.0, f"{10.0 / cpu:.1f}x real time"
    cpu = time.process_time()
    lean = replay_estimator(synthetic_bag, params, outputs=["/torque_estimator/external_torque"])
    cpu = time.process_time() - cpu
    print(f"  τ̂e only (no equivalent wrench): {cpu:.2f} s CPU = {10.0 / cpu:.1f}x real time")
    assert lean.tau_ext.tobytes() == result.tau_ext.tobytes() and np.isnan(lean.ee_wrench).all()
    assert set(lean.messages) == {"/torque_estimator/external_torque"}


@pytest.mark.integration  # starts a process
def test_outputs_as_npz_and_parameters_from_options(synthetic_bag, tmp_path):
    config = tmp_path / "estimator.yaml"
    config.write_text("torque_estimator:\n  ros__parameters:\n    residual_gain: 5.0\n    use_ft_sensor: false\n")
    out = tmp_path / "out.npz"
    proc = run(["offline", synthetic_bag, "-o", out, "--config", config, "--residual-gain", "50"])
    assert proc.returncode == 0, proc.stderr
    with np.load(out) as arrays:
        tau_ext, r, tau_f = arrays["tau_ext"], arrays["r"], arrays["tau_filtered"]
        assert "residual_gain: 50.0" in str(arrays["params"]) and "use_ft_sensor: false" in str(arrays["params"])
        assert tau_ext.shape == (10_000, 7) and arrays["stamp_ns"][1] - arrays["stamp_ns"][0] == 1_000_000
    np.testing.assert_array_equal(tau_f, 0.0)  # use_ft_sensor false from the file
    np.testing.assert_array_equal(tau_ext, r)
    data = read_bag(synthetic_bag, ["/gen3/joint_states"])["/gen3/joint_states"]
    core = ExternalTorqueEstimator(gain=50.0, dt=0.001, use_ft_sensor=False)  # K_I from the option
    for k in range(50):
        expected = core.update(data.values["position"][k], data.values["velocity"][k], data.values["effort"][k])
        assert expected.tau_ext.tobytes() == tau_ext[k].tobytes()
    assert not out.with_name(out.name + ".partial").exists()


@pytest.mark.integration  # starts a process
def test_a_lockstep_bag_replays_the_same_whatever_the_recorder_interleaved(synthetic_bag, tmp_path):
    """A recorder back from a pause takes its ready joint states before the ready wrenches (a
    recorded run had 54 in a row): the replay pairs by stamp as the node did."""
    messages = read_inputs(synthetic_bag)  # wrench k, joint state k, wrench k + 1, ...
    head, batch, tail = messages[:200], messages[200:320], messages[320:]  # steps 100-159
    taken = head + [m for m in batch if m[0] == JOINT_STATES] + [m for m in batch if m[0] == WRENCH] + tail
    writer = BagWriter(tmp_path / "interleaved")
    for topic, msgtype in ESTIMATOR_INPUTS.items():
        writer.add_topic(topic, msgtype, qos_profile("best_effort", depth=5))
    for i, (topic, _, _, raw) in enumerate(taken):  # the bag's order is its timestamps' order
        writer.write(topic, 1_700_000_000_000_000_000 + i * 500_000, raw)
    interleaved = writer.close()
    params = estimator_parameters(None, {"sync_timeout_s": 0.5})
    as_taken = EstimatorReplay(params)
    as_taken.feed_all(read_inputs(interleaved))
    assert as_taken.finish().counters["sync_missed"] > 0  # in the recorder's order, some give up waiting
    for bag, name in ((synthetic_bag, "in_order.npz"), (interleaved, "interleaved.npz")):
        proc = run(["offline", bag, "-o", tmp_path / name])
        assert proc.returncode == 0 and "lockstep bag" in proc.stdout and "10000 paired by stamp, 0 not" in proc.stdout, \
            proc.stdout + proc.stderr
    with np.load(tmp_path / "in_order.npz") as a, np.load(tmp_path / "interleaved.npz") as b:
        for key in ("stamp_ns", "tau_ext", "tau_filtered", "ee_wrench"):
            assert a[key].tobytes() == b[key].tobytes(), key


@pytest.mark.integration  # starts a process
def test_invalid_parameters_are_refused_with_one_line(synthetic_bag, tmp_path):
    for args, words in ((["-p", "residual_gain:=0"], "residual_gain"),
                        (["-p", "dt:=0.01", "-p", "residual_gain:=200.0"], "K_I·dt must be < 1"),
                        (["-p", "gamma:=1.0"], "not a torque_estimator parameter")):
        proc = run(["offline", synthetic_bag, "-o", tmp_path / "x", *args])
        assert proc.returncode == 1 and words in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
        assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_compare_reports_a_difference(lockstep_bag, tmp_path):
    """Another K_I than the run's: not bit for bit, and --compare says so (exit 3)."""
    proc = run(["offline", lockstep_bag, "-o", tmp_path / "other", "--compare", "--residual-gain", "20"])
    assert proc.returncode == 3, proc.stdout + proc.stderr
    n = bag_topics(lockstep_bag)["/torque_estimator/external_torque"][1]
    assert f"external_torque: {n} of {n}" not in proc.stdout  # (sample 0 agrees: r_0 = 0 at any K_I)
    report = compare_with_recorded(lockstep_bag, replay_estimator(
        lockstep_bag, estimator_parameters(None, {"sync_timeout_s": 0.5, "residual_gain": 20.0})))
    assert report["/torque_estimator/external_torque"]["max_abs_diff"] > 1e-3


def test_batch_feeding_equals_feeding_one_by_one(bagkit, tmp_path):
    """feed_all decodes and checks every message at once; it must decide exactly as feed() does message by
    message: the same outputs bit for bit and the same rejections, counted the same."""
    from kinova_safe_compliance.bags import iter_messages

    writer = BagWriter(tmp_path / "odd")
    for topic, msgtype in (("/gen3/joint_states", "sensor_msgs/msg/JointState"),
                           ("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")):
        writer.add_topic(topic, msgtype, qos_profile("best_effort"))
    rng = np.random.default_rng(2)
    q0 = np.array([0.0, 0.3, 3.1, -2.2, 0.0, 1.0, 1.6])
    names = [f"joint_{i}" for i in range(1, 8)]
    for k in range(300):
        tau, w = rng.normal(size=7), rng.normal(size=6)
        js_names, frame = names, "ft_frame"
        if k == 50:
            js_names = names[::-1]  # rejected: wrong names
        if k == 60:
            tau[2] = np.nan  # rejected: non-finite
        if k == 70:
            frame = "tool"  # wrench rejected: wrong frame
        if k == 80:
            w[4] = np.inf  # wrench rejected: non-finite
        stamp = k - 1 if k == 90 else k  # a duplicate stamp: rejected
        t = 1_000_000_000 + k * 1_000_000
        writer.write("/ft_sensor/wrench", t, bagkit.wrench_cdr(k, w, frame=frame))
        writer.write("/gen3/joint_states", t + 1, bagkit.joint_state_cdr(stamp, q0 + 0.01 * k, np.full(7, 0.1), tau,
                                                                      names=js_names))
    bag = writer.close()
    params = estimator_parameters(None, {"sync_timeout_s": 0.5})
    messages = list(iter_messages(bag))
    one_by_one, batch = EstimatorReplay(params), EstimatorReplay(params)
    for message in messages:
        one_by_one.feed(*message)
    batch.feed_all(messages)
    a, b = one_by_one.finish(), batch.finish()
    assert a.counters == b.counters
    assert a.counters["joint_states_rejected"] == 3 and a.counters["wrenches_rejected"] == 2, a.counters
    for field in ("recv_ns", "stamp_ns", "tau_ext", "r", "tau_filtered", "tau_sensor", "ee_wrench", "sensor_used",
                  "wrench_stamp_ns", "matched"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    assert a.records == b.records and a.messages == b.messages


@pytest.mark.integration  # starts a process
def test_compare_on_a_bag_without_outputs_says_so(synthetic_bag, tmp_path):
    proc = run(["offline", synthetic_bag, "-o", tmp_path / "out.npz", "--compare"])
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "the bag has no recorded /torque_estimator outputs" in proc.stderr and "Traceback" not in proc.stderr

"""bag_replay online: a bag's topics published into a running graph, at the recorded timing, with /clock."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from kinova_safe_compliance.bags import read_bag

ROOT = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
DEEP = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1000)


@pytest.mark.slow
def test_a_lockstep_bag_replayed_into_a_live_estimator_gives_the_recorded_estimates(
        lockstep_bag, spawn, rclpy_context, tmp_path):
    """The bag's joint states and wrenches into a real torque_estimator (lockstep pairing): the same τ̂e."""
    params = tmp_path / "lockstep.yaml"
    params.write_text("torque_estimator:\n  ros__parameters:\n    sync_timeout_s: 0.5\n")
    estimator = spawn([str(ROOT / ".venv/bin/torque_estimator"), "--ros-args", "--params-file",
                       str(ROOT / "config/torque_estimator.yaml"), "--params-file", str(params)])
    peer = rclpy.create_node("bag_replay_online_test", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(peer)
    got = {}
    peer.create_subscription(JointState, "/torque_estimator/external_torque",
                             lambda m: got.__setitem__(m.header.stamp.sec * NS + m.header.stamp.nanosec, m), DEEP)
    try:
        deadline = time.monotonic() + 30
        while peer.count_publishers("/torque_estimator/external_torque") < 1:
            assert time.monotonic() < deadline and estimator.poll() is None, "the estimator did not start"
            executor.spin_once(timeout_sec=0.05)
        recorded = read_bag(lockstep_bag, ["/gen3/joint_states", "/torque_estimator/external_torque"])
        # Paced like the lockstep driver: each joint state once the previous one's τ̂e came back.
        player = spawn([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", "online", str(lockstep_bag),
                        "--topics", "/gen3/joint_states", "/ft_sensor/wrench", "--no-clock",
                        "--answered-by", "/torque_estimator/external_torque", "--delay", "2"], cwd=ROOT)
        # (--delay: the estimator's side of discovery may lag the player's on a loaded machine, and
        # a best-effort sample sent before it matched is lost)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.01)
        out = player.stdout.read()
        assert player.returncode == 0, out
        n = len(recorded["/gen3/joint_states"].stamp_ns)
        assert f"/gen3/joint_states: {n} messages published" in out, out
        assert "0 /gen3/joint_states samples not answered" in out, out
        expected = recorded["/torque_estimator/external_torque"]
        end = time.monotonic() + 2.0
        while not set(expected.stamp_ns.tolist()) <= set(got) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        missing = set(expected.stamp_ns.tolist()) - set(got)
        assert not missing, f"{len(missing)} of {len(expected.stamp_ns)} estimates not received"
        live = np.array([got[s].effort for s in expected.stamp_ns.tolist()])
        assert live.tobytes() == expected.values["effort"].tobytes()  # the live node = the recording
    finally:
        executor.shutdown()
        peer.destroy_node()


@pytest.mark.stress
def test_clock_is_published_from_the_stamps_when_the_bag_has_none(synthetic_bag, spawn, rclpy_context):
    peer = rclpy.create_node("bag_replay_clock_test", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(peer)
    clock, states, arrivals = [], [], []
    peer.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec * NS + m.clock.nanosec), DEEP)
    peer.create_subscription(JointState, "/gen3/joint_states",
                             lambda m: (states.append(m.header.stamp.sec * NS + m.header.stamp.nanosec),
                                        arrivals.append(time.monotonic())), DEEP)
    try:
        player = spawn([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", "online", str(synthetic_bag),
                        "--rate", "2", "--topics", "/gen3/joint_states"], cwd=ROOT)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.01)
        out = player.stdout.read()
        assert player.returncode == 0, out
        assert "/clock from stamps" in out and "/gen3/joint_states: 10000 messages published" in out
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        peer.destroy_node()
    played = arrivals[-1] - arrivals[0]
    print(f"10 s of bag at --rate 2 played in {played:.2f} s")
    assert played == pytest.approx(10.0 / 2, rel=0.3)  # (a loaded machine slows the player's 4 kHz)
    # Best effort at 4 kHz into this test's Python subscriber: many may drop on a loaded machine.
    assert len(clock) > 1000 and len(states) > 1000
    assert all(b > a for a, b in zip(clock, clock[1:]))  # strictly increasing sim time
    assert set(clock) <= {k * 1_000_000 for k in range(10_000)}  # the recorded stamps

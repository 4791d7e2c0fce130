"""bag_replay offline --controller: the qp_controller without DDS, equal to the node bit for bit on a lockstep run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinova_safe_compliance.bags import read_bag
from kinova_safe_compliance.bags.replay import COMMAND, ControllerReplay, controller_parameters, replay_controller
from kinova_safe_compliance.timing_modes import mode_overrides

ROOT = Path(__file__).resolve().parents[2]


def lockstep_parameters() -> dict:
    """The controller's parameters in the recorded trial: config/qp_controller.yaml, then bringup's
    lockstep overrides that are controller parameters (sync_timeout_s; the rest is ROS or scheduling)."""
    return controller_parameters(None, {"sync_timeout_s": mode_overrides("lockstep")["qp_controller"]["sync_timeout_s"]})


@pytest.mark.slow
def test_every_recorded_command_is_recomputed_bit_for_bit(lockstep_bag):
    recorded = read_bag(lockstep_bag, [COMMAND])[COMMAND]
    result = replay_controller(lockstep_bag, lockstep_parameters())
    replayed = {}
    for stamp, effort, q in zip(result.stamp_ns.tolist(), result.effort, result.position):
        replayed.setdefault(stamp, (effort.tobytes(), q.tobytes()))
    assert len(recorded.stamp_ns) >= 1000 and set(recorded.stamp_ns.tolist()) == set(replayed)
    for k, stamp in enumerate(recorded.stamp_ns.tolist()):  # a repeated command too
        assert recorded.values["effort"][k].tobytes() == replayed[stamp][0], (k, stamp)
        assert recorded.values["position"][k].tobytes() == replayed[stamp][1], (k, stamp)
    c = result.counters
    assert c["sync_matched"] == c["commands"] == len(replayed) and c["sync_missed"] == c["fallbacks"] == 0, c
    assert np.abs(result.effort).max() > 1.0  # the run commanded something (gravity, payload)


@pytest.mark.slow
def test_the_command_line_compares_the_commands(lockstep_bag, tmp_path):
    out = tmp_path / "replayed"
    proc = subprocess.run([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", "offline",
                           str(lockstep_bag), "-o", str(out), "--controller", "--compare"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    n = len(set(read_bag(lockstep_bag, [COMMAND])[COMMAND].stamp_ns.tolist()))
    assert f"{COMMAND}: {n} of {n} recorded messages bit for bit" in proc.stdout
    assert read_bag(out, [COMMAND])[COMMAND].values["effort"].shape == (n, 7)


def test_a_different_gain_changes_the_commands(bagkit, tmp_path):
    """On a synthetic lockstep bag (joint states and τ̂e stamped alike): every joint state is paired and
    answered once; another stiffness gives other commands."""
    from kinova_safe_compliance.bags import BagWriter, qos_profile

    writer = BagWriter(tmp_path / "synthetic")
    for topic in ("/gen3/joint_states", "/torque_estimator/external_torque"):
        writer.add_topic(topic, "sensor_msgs/msg/JointState", qos_profile("best_effort"))
    q0 = np.array([0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633])
    for k in range(60):
        t = 1_000_000_000 + k * 1_000_000
        q = q0 + 0.001 * k
        writer.write("/gen3/joint_states", t, bagkit.joint_state_cdr(k, q, np.full(7, 0.01), np.zeros(7)))
        writer.write("/torque_estimator/external_torque", t + 1,
                     bagkit.joint_state_cdr(k, np.zeros(7), np.zeros(7), np.full(7, 0.5)))
    bag = writer.close()
    params = lockstep_parameters()
    stiff = replay_controller(bag, params)
    soft = replay_controller(bag, {**params, "tasks.posture.stiffness": 1.0})
    assert len(stiff) == len(soft) == 60 and stiff.counters["sync_matched"] == 60
    assert (stiff.stamp_ns == np.arange(60) * 1_000_000).all()
    assert stiff.effort.tobytes() != soft.effort.tobytes()
    assert ControllerReplay(params).finish().effort.shape == (0, 7)

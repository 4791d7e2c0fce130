"""Bags shared by the bag tests: a synthetic 10 s lockstep-stamped bag, and one recorded lockstep run.

The recorded run is the whole graph (driver, wrench publisher, estimator, qp_controller) in
lockstep on a short scenario (payload, torque mode, end at 1.1 s), recorded by ``bag_record``
through the experiments' :class:`~kinova_safe_compliance.experiments.trial.TrialRunner` (the
driver's start gate counts the recorder, and the wrench publisher's does on /ft_sensor/wrench, so
no sample is published before the recorder listens, and the driver holds the graph while the
recorder is more than 50 steps behind: ``lockstep_recorder_lag_s``). Made once per session, and
never again: a recording that lacks a step's joint state or wrench fails every test that uses it,
naming the steps. Nothing else makes up for a loss: the 1 kHz topics are best effort (the
contract's ``sensor_data``; a reliable reader would not match their writers), so a recorder kept
within 50 steps of the graph that still loses one is a bug to find, not to record around.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from kinova_safe_compliance.bags import TYPESTORE, BagWriter, qos_profile, read_bag

from ..conftest import session_ros_environment

NAMES = [f"joint_{i}" for i in range(1, 8)]
Q0 = np.array([0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633])
LOCKSTEP_TOPICS = ("/gen3/joint_states", "/ft_sensor/wrench", "/torque_estimator/external_torque",
                   "/torque_estimator/residual", "/torque_estimator/ft_filtered", "/torque_estimator/ee_wrench",
                   "/gen3/joint_command", "/clock", "/sim/external_torque")
LOCKSTEP_SCENARIO = ({"t": 0.0, "action": "attach_payload", "mass": 1.25},
                     {"t": 0.1, "action": "start_torque_mode"},
                     {"t": 1.1, "action": "end"})


def _types():
    t = TYPESTORE.types
    return (t["sensor_msgs/msg/JointState"], t["geometry_msgs/msg/WrenchStamped"], t["std_msgs/msg/Header"],
            t["builtin_interfaces/msg/Time"], t["geometry_msgs/msg/Wrench"], t["geometry_msgs/msg/Vector3"])


def joint_state_cdr(k: int, q, v, tau, names=NAMES) -> bytes:
    JS, _, H, T, _, _ = _types()
    stamp = T(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg = JS(header=H(stamp=stamp, frame_id=""), name=list(names), position=np.asarray(q, float),
             velocity=np.asarray(v, float), effort=np.asarray(tau, float))
    return bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def wrench_cdr(k: int, w, frame="ft_frame") -> bytes:
    _, WS, H, T, W, V3 = _types()
    stamp = T(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg = WS(header=H(stamp=stamp, frame_id=frame), wrench=W(force=V3(*w[:3]), torque=V3(*w[3:])))
    return bytes(TYPESTORE.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


def make_synthetic_bag(path, seconds: float, seed: int = 0, corrupt_at: int | None = None, compress: bool = False,
                       chunk_s: float | None = None):
    """Joint states and wrenches stamped k ms (a lockstep run's pairing), smooth motion, noise.

    ``corrupt_at``: the joint state of that sample is written as garbage bytes (undecodable).
    ``chunk_s``: the writer's flush interval on a clock at the bag's time (1 ms a sample), so an
    MCAP chunk holds ``chunk_s`` of samples; default: the writer's own on the real clock (a chunk
    per 0.5 s of writing or per MiB, whichever comes first).
    """
    rng = np.random.default_rng(seed)
    fake_s = [0.0]
    timing = {} if chunk_s is None else {"flush_interval_s": chunk_s, "clock": lambda: fake_s[0]}
    writer = BagWriter(path, compress=compress, **timing)
    writer.add_topic("/gen3/joint_states", "sensor_msgs/msg/JointState", qos_profile("best_effort", depth=5))
    writer.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped", qos_profile("best_effort", depth=5))
    recv0 = 1_700_000_000_000_000_000
    w = np.arange(1, 8)
    for k in range(int(round(seconds * 1000))):
        t = fake_s[0] = k * 1e-3
        q, v = Q0 + 0.1 * np.sin(w * t), 0.1 * w * np.cos(w * t)
        writer.write("/ft_sensor/wrench", recv0 + k * 1_000_000, wrench_cdr(k, rng.normal(size=6)))
        raw = b"\x00\x01\x00\x00\xff\xff\xff\x7f" if k == corrupt_at else joint_state_cdr(k, q, v, rng.normal(size=7))
        writer.write("/gen3/joint_states", recv0 + k * 1_000_000 + 200_000, raw)
    return writer.close()


@pytest.fixture(scope="session")
def bagkit():
    """The helpers above, for test modules (importlib mode: a conftest is not importable)."""
    return types.SimpleNamespace(make=make_synthetic_bag, joint_state_cdr=joint_state_cdr, wrench_cdr=wrench_cdr,
                                 lockstep_topics=LOCKSTEP_TOPICS)


@pytest.fixture(scope="session")
def synthetic_bag(tmp_path_factory):
    """A 10 s synthetic bag (10 000 joint states, 10 000 wrenches)."""
    return make_synthetic_bag(tmp_path_factory.mktemp("synthetic") / "bag10s", 10.0)


@pytest.fixture(scope="session")
def lockstep_bag(tmp_path_factory):
    """A recorded lockstep run of the whole graph (see the module docstring)."""
    from kinova_safe_compliance.experiments.trial import Trial, TrialRunner

    runner = TrialRunner(session_ros_environment(), timeout_s=150.0, retries=0)
    directory = tmp_path_factory.mktemp("lockstep")
    bag = runner.run(Trial("lockstep", LOCKSTEP_SCENARIO, {}, LOCKSTEP_TOPICS), directory).bag
    incomplete = incomplete_steps(bag)
    if incomplete:
        pytest.fail(f"the lockstep recording lacks the joint state or the wrench of steps {incomplete} "
                    f"(the first 20, in ms): best-effort DDS dropped them although the graph waits for the "
                    f"recorder; recorder log: {directory / 'bag_record.log'}", pytrace=False)
    return bag


def incomplete_steps(bag) -> list[int]:
    """Steps (stamp in ms) up to the last joint state's that lack a joint state or its wrench:
    the replay cannot reproduce the estimator from there on (at most 20 listed)."""
    data = read_bag(bag, ["/gen3/joint_states", "/ft_sensor/wrench"])
    steps = {topic: set((data[topic].stamp_ns // 1_000_000).tolist()) for topic in data}
    both = steps["/gen3/joint_states"] & steps["/ft_sensor/wrench"]
    return sorted(set(range(max(steps["/gen3/joint_states"]) + 1)) - both)[:20]

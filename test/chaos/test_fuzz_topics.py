"""Fuzzing every subscribed topic of the graph: no node crashes, and what they do is unchanged.

Two lockstep runs of one scenario: a clean one, and one during which this process publishes
malformed messages (:mod:`.malformed`) on every topic a node of the graph subscribes to: 14,000
on each 1 kHz topic (of which each node must take and reject at least 10,000), and a paced 50-100 decodable-but-invalid ones on the user topics (``/sim/*``,
the target pose: DDS may rewrite a sample's encapsulation, and random bytes that became a
Float64 were once a valid mass), which
a node serves one callback per executor turn (every 20 ms, shared with its status timers) so
that no flood of them can starve its 1 kHz loop: a reliable writer faster than that fills up. Every node must stay up to the scenario's end, count what it rejected per
topic and cause in its diagnostics, and answer everything else exactly as before: lockstep
makes the two runs bit for bit equal exactly when their final simulated states are, which the
driver's ``state digest`` line says (and no wall-clock timeout may fire: the trial runner
checks). The user topics' handlers then take 10,000 malformed messages each in-process, through
the same subscription callbacks, and change nothing.
"""

from __future__ import annotations

import re
import threading
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from kinova_safe_compliance.experiments.exactness import final_counters, lockstep_problems
from kinova_safe_compliance.experiments.processes import RosEnvironment
from kinova_safe_compliance.experiments.trial import Trial, TrialRunner
from kinova_safe_compliance.nodes.common import qos_for

from ..conftest import DOMAIN_ID
from .malformed import malformed

pytestmark = pytest.mark.chaos

#: Each topic a graph node subscribes to: its type, the nodes that take it, how many malformed
#: messages the graph run gets and at what rate [Hz]. (The wrench publisher takes
#: /ft_sensor/gravity only with tool compensation on, which this run leaves off; /clock is
#: rclpy's own subscription.)
TOPICS = {
    "/gen3/joint_command": (JointState, ("gen3_driver",), 14_000, 1000.0),
    "/gen3/joint_states": (JointState, ("torque_estimator", "qp_controller"), 14_000, 1000.0),
    "/ft_sensor/wrench": (WrenchStamped, ("torque_estimator",), 14_000, 1000.0),
    "/torque_estimator/external_torque": (JointState, ("qp_controller",), 14_000, 1000.0),
    "/qp_controller/target_pose": (PoseStamped, ("qp_controller",), 100, 10.0),
    "/sim/payload": (Float64, ("gen3_driver",), 50, 5.0),
    "/sim/drop_weight": (Float64MultiArray, ("gen3_driver",), 50, 5.0),
    "/sim/apply_wrench": (WrenchStamped, ("gen3_driver",), 50, 5.0),
}
IN_PROCESS = 10_000  # malformed messages per user topic through the node's own callback
#: How each node names a topic in its rejection counts ("rejected <source> <cause>").
SOURCES = {("torque_estimator", "/gen3/joint_states"): "joint_states", ("torque_estimator", "/ft_sensor/wrench"): "wrench"}
SCENARIO = ({"t": 0.0, "action": "attach_payload", "mass": 1.25},
            {"t": 0.1, "action": "start_torque_mode"},
            {"t": 20.0, "action": "end"})


class Fuzzer(threading.Thread):
    """Publishes every topic's malformed messages at its rate, side by side, once the graph listens."""

    def __init__(self, domain_id: int):
        super().__init__(daemon=True)
        # 20 % more than needed: DDS refuses to send some byte strings at all (no reader could
        # receive them); those are skipped and counted as refused
        # the user topics' undecodable kinds go through the callbacks in-process (malformed())
        self.messages = {topic: iter(malformed(kind, int(count * 1.2), seed=i, decodable_only=count < 1000))
                         for i, (topic, (kind, _, count, _)) in enumerate(TOPICS.items())}
        self.domain_id, self.sent, self.error = domain_id, dict.fromkeys(TOPICS, 0), None
        self.refused = dict.fromkeys(TOPICS, 0)
        self.finished_with_listeners = None  # every topic still had its subscribers at the end

    def run(self) -> None:
        context = rclpy.context.Context()
        rclpy.init(args=[], context=context, domain_id=self.domain_id)
        node = rclpy.create_node("fuzzer", context=context)
        try:
            pubs = {topic: node.create_publisher(kind, topic, qos_for(topic)) for topic, (kind, *_) in TOPICS.items()}
            deadline = time.monotonic() + 60.0
            while any(pubs[t].get_subscription_count() < len(TOPICS[t][1]) for t in TOPICS):
                if time.monotonic() > deadline:
                    raise AssertionError("the graph's subscribers never all matched")
                time.sleep(0.01)  # discovery: polled, no event to wait on
            # every message's due time, merged: each topic at its own rate
            due = sorted((k / rate, topic) for topic, (_, _, count, rate) in TOPICS.items() for k in range(count))
            start = time.monotonic()
            for at, topic in due:
                lag = start + at - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
                while not self._publish(pubs[topic], next(self.messages[topic])):
                    self.refused[topic] += 1
                self.sent[topic] += 1
            self.finished_with_listeners = all(pubs[t].get_subscription_count() >= len(TOPICS[t][1]) for t in TOPICS)
        except BaseException as error:  # reported by the test
            self.error = error
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)

    @staticmethod
    def _publish(pub, raw: bytes) -> bool:
        """Whether DDS took ``raw`` (Fast DDS refuses some byte strings: "cannot publish data")."""
        try:
            pub.publish(raw)
        except _rclpy.RCLError:
            return False
        return True


def _least(sent: int) -> int:
    """The fewest rejections a node must count: 10,000 of each 1 kHz flood (14,000 are sent: its
    5-deep best-effort queue drops some while the node is descheduled), a fifth of a user topic's
    (its 10-deep queue drops what the executor, one callback every 20 ms shared with the status
    timers, does not take in time)."""
    return 10_000 if sent >= 1000 else sent // 5


def _sim_requests(trial_dir) -> list[str]:
    """The /sim requests the driver applied (its "/sim: ..." lines, without their wall times)."""
    return [line.split("]: ", 1)[1] for line in (trial_dir / "bringup.log").read_text().splitlines()
            if "[gen3_driver]: /sim: " in line]


def _digest(trial_dir) -> str:
    found = re.findall(r"state digest ([0-9a-f]{16})", (trial_dir / "bringup.log").read_text())
    assert len(found) == 1, (trial_dir / "bringup.log").read_text()[-3000:]
    return found[0]


@pytest.mark.timeout(600)
def test_malformed_messages_on_every_topic_change_nothing(tmp_path, chaos_report):
    domain = DOMAIN_ID
    runner = TrialRunner(RosEnvironment(domain), timeout_s=240.0, retries=0)
    clean = runner.run(Trial("clean", SCENARIO, {}, ("/gen3/joint_states",)), tmp_path / "clean")
    fuzzer = Fuzzer(domain)
    fuzzer.start()
    runner.require_exact = False  # checked below: a flood may displace real messages from a queue
    fuzzed = runner.run(Trial("fuzzed", SCENARIO, {}, ("/gen3/joint_states",)), tmp_path / "fuzzed")
    fuzzer.join(timeout=60)
    assert fuzzer.error is None, repr(fuzzer.error)
    assert fuzzer.finished_with_listeners, "the scenario ended before the fuzzing did: lengthen it"
    assert fuzzer.sent == {topic: count for topic, (_, _, count, _) in TOPICS.items()}
    counters = final_counters(fuzzed.bag)
    rejected = {(node, topic): sum(int(v) for k, v in counters[node].items()
                                   if k.startswith(f"rejected {SOURCES.get((node, topic), topic)} "))
                for topic, (_, nodes, _, _) in TOPICS.items() for node in nodes}
    for (node, topic), count in sorted(rejected.items(), key=lambda item: item[0][1]):
        sent = TOPICS[topic][2]
        chaos_report.add(f"fuzz {topic} (graph)", f"{node}: malformed messages rejected, node up",
                         f"{count} of {sent} sent", f">= {_least(sent)}", count >= _least(sent))
    # The malformed messages share the subscribers' queues (5 deep) with the real ones: a node
    # descheduled for a few ms while both arrive loses real ones too, which lockstep's timeout
    # rules then bridge (counted). Such a run is not exact and says so; an exact one is equal.
    problems, steps = lockstep_problems(fuzzed.bag), int(SCENARIO[-1]["t"] * 1000)
    displaced = sum(int(p.rsplit("= ", 1)[1]) for p in problems if " = " in p)
    same = _digest(tmp_path / "fuzzed") == _digest(tmp_path / "clean")
    chaos_report.add("fuzz every subscribed topic (graph)", "steps a displaced real message left to a timeout",
                     f"{displaced} of {steps}", "<= 1 %", displaced <= 0.01 * steps)
    chaos_report.add("fuzz every subscribed topic (graph)", "run exact: final state digest as the clean run's",
                     "same" if same else f"different ({'; '.join(problems)})", "same when exact",
                     same or bool(problems))
    assert not any(p.endswith("no diagnostics recorded") for p in problems), problems  # every node reported
    assert _sim_requests(tmp_path / "fuzzed") == _sim_requests(tmp_path / "clean")  # none taken from the fuzz
    assert displaced <= 0.01 * steps, problems
    assert same or problems, "an exact fuzzed run must end in the clean run's state"
    assert all(count >= _least(TOPICS[topic][2]) for (_, topic), count in rejected.items()), rejected
    assert clean.attempts == fuzzed.attempts == 1


@pytest.mark.timeout(300)
def test_the_user_topics_handlers_take_10000_malformed_messages_each(rclpy_context, chaos_report):
    from rclpy.parameter import Parameter

    from kinova_safe_compliance.nodes.gen3_driver import Gen3DriverNode
    from kinova_safe_compliance.nodes.qp_controller import QpControllerNode

    driver = Gen3DriverNode(context=rclpy_context, parameter_overrides=[
        Parameter("ft_box.enabled", value=False), Parameter("spin_mode", value="executor")])
    controller = QpControllerNode(context=rclpy_context, parameter_overrides=[Parameter("spin_mode", value="executor")])
    try:
        before = driver.sim.data.qpos.copy(), driver.sim.data.qvel.copy(), driver.sim.model.nbody
        for node in (driver, controller):
            for sub in node.subscriptions:
                if sub.topic_name not in TOPICS or TOPICS[sub.topic_name][2] >= IN_PROCESS:
                    continue
                start = node.rejections.total(sub.topic_name)
                for raw in malformed(TOPICS[sub.topic_name][0], IN_PROCESS, seed=99):
                    sub.callback(raw)
                count = node.rejections.total(sub.topic_name) - start
                chaos_report.add(f"fuzz {sub.topic_name} (in-process)", f"{node.get_name()}: malformed messages rejected",
                                 f"{count} of {IN_PROCESS}", f"{IN_PROCESS}", count == IN_PROCESS)
                assert count == IN_PROCESS, sub.topic_name
        after = driver.sim.data.qpos, driver.sim.data.qvel, driver.sim.model.nbody
        assert all(a.tobytes() == b.tobytes() for a, b in zip(before[:2], after[:2])) and before[2] == after[2]
        assert controller.counters.target_poses == 0 and controller.pipeline.pose_request is None
    finally:
        driver.destroy_node()
        controller.destroy_node()

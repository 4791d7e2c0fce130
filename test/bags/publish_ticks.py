"""Test helper (run as a script): publish joint states, wrench, τ̂e and command at a fixed rate, counted.

Usage: publish_ticks.py [--progress N] SECONDS SUBSCRIBERS [RATE_HZ [TOPIC ...]] (1000 Hz and the
four topics by default). Waits until every topic has SUBSCRIBERS matched subscriptions, prints
``publishing``, then publishes one message per topic per tick (absolute deadlines) for SECONDS,
stamped k / RATE_HZ for tick k, and prints ``published <topic> <count>`` per topic. With
``--progress N`` it also prints ``tick <k> <CLOCK_MONOTONIC ns>`` once tick k of every topic is
published, for every k divisible by N (how far it was at a given time, for a test that kills a
recorder).
"""

import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from kinova_safe_compliance.nodes.common import qos_for

TOPICS = {"/gen3/joint_states": JointState, "/ft_sensor/wrench": WrenchStamped,
          "/torque_estimator/external_torque": JointState, "/gen3/joint_command": JointState}
NAMES = [f"joint_{i}" for i in range(1, 8)]


def main() -> int:
    argv = sys.argv[1:]
    progress = 0
    if argv[:1] == ["--progress"]:
        progress, argv = int(argv[1]), argv[2:]
    seconds, subscribers = float(argv[0]), int(argv[1])
    rate = float(argv[2]) if len(argv) > 2 else 1000.0
    topics = {topic: TOPICS[topic] for topic in argv[3:]} or TOPICS
    rclpy.init()
    node = rclpy.create_node("publish_ticks")
    pubs = {topic: node.create_publisher(kind, topic, qos_for(topic)) for topic, kind in topics.items()}
    msgs = {}
    for topic, kind in topics.items():
        msg = kind()
        if kind is JointState:
            msg.name = NAMES
            msg.position = [0.1 * i for i in range(7)]
            msg.velocity = [] if topic != "/gen3/joint_states" else [0.0] * 7
            msg.effort = [1.0 * i for i in range(7)]
        else:
            msg.header.frame_id = "ft_frame"
        msgs[topic] = msg
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() < subscribers for p in pubs.values()):
        if time.monotonic() > deadline:
            print("publish_ticks: no recorder", flush=True)
            return 1
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)  # the subscriber's side of discovery
    print("publishing", flush=True)
    counts = dict.fromkeys(topics, 0)
    period_ns = int(round(1e9 / rate))
    ticks = int(round(seconds * rate))
    start = time.monotonic()
    late = 0
    for k in range(ticks):
        due = start + k * period_ns * 1e-9
        while (wait := due - time.monotonic()) > 0:
            time.sleep(wait if wait > 2e-4 else 0)
        if time.monotonic() - due > 0.005:
            late += 1
        for topic, msg in msgs.items():
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * period_ns, 1_000_000_000)
            pubs[topic].publish(msg)
            counts[topic] += 1
        if progress and k % progress == 0:
            print(f"tick {k} {time.monotonic_ns()}", flush=True)
    elapsed = time.monotonic() - start
    # Keep the writers alive a moment: best-effort samples still in flight when the process ends
    # would be lost with it, and the recorder is only stopped after this process exits.
    time.sleep(1.0)
    for topic, count in counts.items():
        print(f"published {topic} {count}", flush=True)
    print(f"rate {ticks / elapsed:.1f} Hz, {late} ticks over 5 ms late", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

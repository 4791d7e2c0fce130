"""What ``ros2 topic hz`` sees: message rates of topics, from a plain rclpy process.

Issue #18 asks whether a user can look at the running graph with the standard tools: next to the
realtime graph (four SCHED_FIFO processes) a subscriber at the default priority only gets the CPU
the graph leaves. This is that subscriber: one process, no real-time priority, the contract's QoS
for each topic, raw messages (counted, not decoded, as ``ros2 topic hz`` only counts them), for a
fixed window of wall time after the first message of every topic has arrived. ``scripts/bench``
runs it during its realtime window and reports the rates (``probe_rate_hz``).

    python -m kinova_safe_compliance.tools.topic_rate --seconds 10 --out rates.json \\
        /gen3/joint_states /gen3/joint_command

Writes ``{"rate_hz": {topic: Hz}, "seconds": window}`` (and prints it); exit code 1 when some
topic sent nothing within ``--wait`` seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node

from kinova_safe_compliance.contract import load_contract, message_type
from kinova_safe_compliance.nodes.common import qos_for

__all__ = ["main", "measure"]


def measure(node: Node, topics: list[str], seconds: float, wait_s: float) -> dict | None:
    """Count each topic's messages over ``seconds`` once all have sent one; None if one never did."""
    counts = dict.fromkeys(topics, 0)
    contract = load_contract()

    def counter(topic: str):
        def on_message(_raw) -> None:
            counts[topic] += 1
        return on_message

    for topic in topics:
        node.create_subscription(message_type(contract.topic(topic)["type"]), topic, counter(topic),
                                 qos_for(topic), raw=True)
    deadline = time.monotonic() + wait_s
    while not all(counts.values()):
        if time.monotonic() > deadline:
            return None
        rclpy.spin_once(node, timeout_sec=0.01)
    start, first = time.monotonic(), dict(counts)
    while time.monotonic() - start < seconds:
        rclpy.spin_once(node, timeout_sec=0.01)
    span = time.monotonic() - start
    return {"rate_hz": {t: (counts[t] - first[t]) / span for t in topics}, "seconds": span}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("topics", nargs="+", help="topics of the contract")
    parser.add_argument("--seconds", type=float, default=10.0, help="counting window [s]")
    parser.add_argument("--wait", type=float, default=30.0, help="wait for every topic's first message [s]")
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    rclpy.init()
    node = Node("topic_rate")
    try:
        result = measure(node, args.topics, args.seconds, args.wait)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if result is None:
        print(f"topic_rate: no message within {args.wait:g} s on one of {args.topics}", file=sys.stderr)
        return 1
    text = json.dumps(result)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``bag_record``: record the graph's topics to a rosbag2 bag (MCAP by default) with rosbags.

rosbag2 (C++) is not installable here; this recorder subscribes to the chosen topics with raw
(serialised) subscriptions, so each message costs one copy and one write, and writes a standard
bag that Jazzy's ``ros2 bag info`` and Foxglove open. Queues are deep (10000 per topic, and a
shared-memory port of 8192 messages: ``config/fastdds_bag_record.xml``, unless the environment
names a Fast DDS profile already), so a recorder that stalls for 100 steps of the graph loses
nothing (:mod:`kinova_safe_compliance.tools.fastdds`). So that its port is made with that size,
it first removes its domain's port files that no process uses. It stops on Ctrl-C, SIGTERM or
after ``--duration`` (not on Ctrl-Z: a stopped recorder can hold up the graph), takes what is
still queued, prints the count per topic and only then moves the bag from ``<out>.partial/<name>``
to ``<out>``.

Until then the bag is in ``<out>.partial/<name>`` (its startup line names it), and all that the
recorder took more than 0.55 s ago is on disk: :class:`~kinova_safe_compliance.bags.BagWriter`
writes an MCAP chunk out once its oldest message is 0.5 s old, checked at each message and, when
none arrive, every 50 ms. A recorder killed with SIGKILL (or by a crash, or the OOM killer)
leaves that directory with an unfinished MCAP file and no ``metadata.yaml``; ``bag_replay`` and
:func:`~kinova_safe_compliance.bags.read_bag` read it up to its last complete chunk and say how
much that is.

While it records ``/gen3/joint_states`` it reports on ``/bag_record/progress`` the stamp of the
newest one written (:mod:`kinova_safe_compliance.bags.progress`); a lockstep driver with
``lockstep_recorder_lag_s`` holds the graph while the recorder is that far behind, so a lockstep
recording keeps every sample however slow the recorder is.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinova_safe_compliance.bags import FLUSH_INTERVAL_S, BagError, BagWriter, qos_profile
from kinova_safe_compliance.bags.progress import ProgressReport
from kinova_safe_compliance.contract import load_contract, message_type
from kinova_safe_compliance.tools.fastdds import BAG_RECORD_PROFILE, remove_unused_ports, with_profile
from kinova_safe_compliance.wire.cdr import CdrError, leading_stamp_ns
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["BagRecorder", "default_topics", "main"]

_DEPTH = 10000  # 2.5 s of the four 1 kHz streams: a recorder starved of CPU for a while catches up
_STATES = TOPICS.gen3.joint_states  # the stream whose progress the recorder reports
_PROGRESS = TOPICS.bag_record.progress
_CAUGHT_UP_S = 0.001  # a wait this long with nothing new, and the recorder reports that it has caught up


def default_topics() -> list[str]:
    """Every topic of the contract (the graph's outputs, its inputs and the ground truth) but the
    recorder's own progress."""
    contract = load_contract()
    return [topic for topic in contract.topics if contract.topic(topic)["publisher"] != "bag_record"]


def contract_qos(topic: str, **changes) -> QoSProfile:
    """The QoS profile the contract gives ``topic``, as rclpy's, with ``changes`` (QoSProfile's
    keywords) applied: the nodes' ``qos_for``, read here so that the bag tools need no node code.

    Raises:
        ContractError: if the topic is not in the contract.
    """
    profile = load_contract().topic(topic)["qos_profile"]
    policies = dict(reliability=ReliabilityPolicy.get_from_short_key(profile["reliability"]),
                    durability=DurabilityPolicy.get_from_short_key(profile["durability"]),
                    history=HistoryPolicy.get_from_short_key(profile["history"]), depth=int(profile["depth"]))
    return QoSProfile(**{**policies, **changes})


class BagRecorder(Node):
    """Subscribes to ``topics`` (raw) and writes every message to ``writer``.

    :meth:`take` waits on the subscriptions and drains each one with ``take_message`` directly:
    the executor's per-message task and callback machinery would cost several times more CPU,
    which at 4 kHz of messages on a loaded 2-core machine is what decides whether any is lost.
    (Spinning the node in an executor works too: the callbacks write the same way, and report
    every joint state's progress.)
    """

    def __init__(self, writer: BagWriter, topics: list[str], **kwargs):
        super().__init__("bag_record", **kwargs)
        self.writer = writer
        self._subs: list = []
        contract = load_contract()
        for topic in topics:
            entry = contract.topic(topic)
            msgtype, offered = entry["type"], entry["qos_profile"]
            qos = contract_qos(topic, history=HistoryPolicy.KEEP_LAST, depth=_DEPTH)
            # The publisher's profile goes into metadata.yaml, so `ros2 bag play` offers the same.
            writer.add_topic(topic, msgtype, qos_profile(offered["reliability"], offered["durability"],
                                                         offered["history"], offered["depth"]))
            sub = self.create_subscription(message_type(msgtype), topic, self._writer_for(topic), qos, raw=True)
            self._subs.append((sub, topic))
        self._wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self.context.handle)
        self.progress = ProgressReport()
        self._pub_progress = None
        if _STATES in topics:
            entry = contract.topic(_PROGRESS)
            self._pub_progress = self.create_publisher(message_type(entry["type"]), _PROGRESS,
                                                       contract_qos(_PROGRESS))
        self._sim_time = self.get_parameter("use_sim_time").value

    def _now_ns(self) -> int:
        # ROS time is the system clock unless use_sim_time: then ask the node's clock.
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def take(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for messages, write every one queued, and report the progress
        when it is due; returns how many were written. With a progress not yet reported it waits
        only ``_CAUGHT_UP_S``, then reports it: the lockstep driver may be holding for it."""
        if self._pub_progress is not None and self.progress.pending:
            timeout_s = min(timeout_s, _CAUGHT_UP_S)
        wait_set = self._wait_set
        wait_set.clear_entities()
        for sub, _ in self._subs:
            wait_set.add_subscription(sub.handle)
        wait_set.wait(int(timeout_s * 1e9))
        ready = wait_set.get_ready_entities("subscription")
        count = 0
        for sub, topic in self._subs:
            if sub.handle.pointer not in ready:
                continue
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                    self.writer.write(topic, self._now_ns(), taken[0])
                    count += 1
                    if topic == _STATES:
                        self._written(taken[0])
        self._report(caught_up=count == 0)
        return count

    def _written(self, raw: bytes) -> None:
        try:
            self.progress.written(leading_stamp_ns(raw))
        except CdrError:  # too short for a stamp: written to the bag as it came, not progress
            pass

    def _report(self, caught_up: bool) -> None:
        if self._pub_progress is None:
            return
        stamp = self.progress.due(caught_up)
        if stamp is not None:
            msg = self._pub_progress.msg_type()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp, 1_000_000_000)
            self._pub_progress.publish(msg)

    def _writer_for(self, topic: str):
        clock = self.get_clock()

        def write(data: bytes) -> None:
            self.writer.write(topic, clock.now().nanoseconds, data)
            if topic == _STATES:  # a callback cannot tell that it has caught up: report each one
                self._written(data)
                self._report(caught_up=True)
        return write


def _drain(node: BagRecorder, quiet_s: float = 0.2, limit_s: float = 2.0) -> None:
    """Take what is still queued after the stop: until ``quiet_s`` passes with nothing new."""
    end = time.monotonic() + limit_s
    quiet_since = time.monotonic()
    while time.monotonic() < end and time.monotonic() - quiet_since < quiet_s:
        if node.take(0.02):
            quiet_since = time.monotonic()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bag_record", description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, default=Path(time.strftime("bags/rosbag2_%Y_%m_%d-%H_%M_%S")))
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    parser.add_argument("--topics", nargs="+", default=None, help="default: every topic of the contract")
    parser.add_argument("--duration", type=float, default=0.0, help="[s] of wall time; 0: until Ctrl-C")
    parser.add_argument("--compress", action="store_true", help="zstd-compress the MCAP chunks")
    parser.add_argument("--custom-data", nargs="+", default=[], metavar="KEY=VALUE",
                        help="string pairs stored in metadata.yaml's custom_data (how the bag was made)")
    args, ros_args = parser.parse_known_args(argv)
    topics = args.topics or default_topics()
    custom = dict(item.partition("=")[::2] for item in args.custom_data)
    try:
        writer = BagWriter(args.output, storage=args.storage, custom_data=custom, compress=args.compress)
    except BagError as error:
        print(f"bag_record: {error}", file=sys.stderr)
        return 1
    os.environ.update(with_profile(os.environ, BAG_RECORD_PROFILE))  # read when rclpy makes the participant
    # A port file left by a killed process would be opened again with its old size instead of the profile's.
    domain = os.environ.get("ROS_DOMAIN_ID") or "0"
    removed = remove_unused_ports(int(domain)) if domain.isdigit() else []  # rcl reports a bad id
    if removed:
        print(f"bag_record: removed {len(removed)} unused shared-memory port files of this domain", flush=True)
    rclpy.init(args=ros_args)
    node = BagRecorder(writer, topics)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    # Stopped inside a shared-memory port's lock, the recorder holds up every node that publishes to it.
    signal.signal(signal.SIGTSTP, lambda *_: print("bag_record: Ctrl-Z ignored: a stopped recorder can hold up "
                                                   "the nodes publishing to it (Ctrl-C ends it)", flush=True))
    end = time.monotonic() + args.duration if args.duration else None
    print(f"bag_record: recording {len(topics)} topics to {args.output} (until it stops cleanly: in "
          f"{writer.staged}, on disk but for its last {FLUSH_INTERVAL_S:g} s)", flush=True)
    try:
        while not stop and (end is None or time.monotonic() < end):
            node.take(0.05)
            writer.flush_if_due()  # when nothing arrives, the last messages still reach the disk
        _drain(node)
    finally:
        counts = dict(writer.counts)
        node.destroy_node()
        rclpy.shutdown()
        path = writer.close()
    for topic, count in counts.items():
        print(f"bag_record: {topic}: {count} messages", flush=True)
    print(f"bag_record: wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The node loop (nodes.common.spin) and real-time priorities (nodes.common.realtime).

The loop runs in a thread on a context of its own; the test's peer node (another context, the
standard executor) publishes to it and calls its parameter service, so both halves are exercised:
the hot subscription on the loop's wait set, and the executor's turn for everything else.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
import types

import pytest
import rclpy
import rclpy.node
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Int64

from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority
from kinova_safe_compliance.nodes.common.spin import FastLoop, HotPublisher, hot_group


QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
WAIT = 20.0


class LoopNode(rclpy.node.Node):
    """A hot subscription, a 2 ms deadline and a parameter: what the loop serves."""

    def __init__(self, context, spin_mode="waitset"):
        super().__init__("spin_test_node", context=context)
        self.spin_mode = spin_mode
        self.received, self.deadlines, self.threads = [], 0, set()
        self.declare_parameter("gain", 1.0)
        self.hot_subscriptions = [self.create_subscription(
            Int64, "/spin_test/in", self._on_message, QOS, callback_group=hot_group(spin_mode))]
        self._next = time.monotonic()

    def _on_message(self, msg):
        self.received.append(msg.data)
        self.threads.add(threading.get_ident())

    def loop_deadline(self):
        return self._next

    def on_loop_deadline(self):
        self.deadlines += 1
        self._next += 0.002


@pytest.fixture
def loop_context():
    context = Context()
    rclpy.init(context=context)  # the domain conftest set for this run
    yield context
    if context.ok():
        rclpy.shutdown(context=context)


def _spin_until(executor, condition, what):
    deadline = time.monotonic() + WAIT
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.01)


def test_loop_takes_hot_messages_calls_deadlines_and_serves_services(loop_context, rclpy_context):
    node = LoopNode(loop_context)
    executor = SingleThreadedExecutor(context=loop_context)
    executor.add_node(node)
    loop = FastLoop([node], executor)
    thread = threading.Thread(target=loop.spin, daemon=True)
    thread.start()

    peer = rclpy.create_node("spin_test_peer", context=rclpy_context)
    peer_exec = SingleThreadedExecutor(context=rclpy_context)
    peer_exec.add_node(peer)
    pub = peer.create_publisher(Int64, "/spin_test/in", QOS)
    client = peer.create_client(SetParameters, "/spin_test_node/set_parameters")
    try:
        _spin_until(peer_exec, lambda: pub.get_subscription_count() >= 1 and client.service_is_ready(),
                    "discovery")
        for i in range(200):
            pub.publish(Int64(data=i))
            time.sleep(0.0005)
        _spin_until(peer_exec, lambda: len(node.received) == 200, "the 200 messages")
        assert node.received == list(range(200))  # all of them, in order (reliable, depth 10)
        assert node.threads == {thread.ident}

        # A parameter service call: answered in the executor's turn between the loop's waits.
        request = SetParameters.Request(parameters=[ParameterMsg(
            name="gain", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5))])
        future = client.call_async(request)
        _spin_until(peer_exec, future.done, "the set_parameters answer")
        assert future.result().results[0].successful
        assert node.get_parameter("gain").value == 2.5

        before, start = node.deadlines, time.monotonic()
        time.sleep(0.2)
        calls = node.deadlines - before
        elapsed = time.monotonic() - start
        # A 2 ms deadline: ~100 calls in 0.2 s (loose: this is not a timing test).
        assert 0.3 * elapsed / 0.002 < calls <= elapsed / 0.002 + 5
    finally:
        rclpy.try_shutdown(context=loop_context)
        thread.join(timeout=5.0)
        peer.destroy_node()
    assert not thread.is_alive(), "the loop did not end with its context"
    node.destroy_node()


def test_the_executor_never_runs_a_loop_owned_subscription(loop_context):
    node = LoopNode(loop_context)
    executor = SingleThreadedExecutor(context=loop_context)
    executor.add_node(node)
    pub = node.create_publisher(Int64, "/spin_test/in", QOS)
    for i in range(5):
        pub.publish(Int64(data=i))
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    assert node.received == []  # only the loop takes them
    # The same node in spin_mode executor: the executor delivers.
    plain = LoopNode(loop_context, spin_mode="executor")
    executor.add_node(plain)
    _spin_until(executor, lambda: pub.get_subscription_count() >= 2, "discovery")
    pub.publish(Int64(data=7))
    _spin_until(executor, lambda: plain.received == [7], "delivery by the executor")
    assert node.received == []
    node.destroy_node()
    plain.destroy_node()


def test_a_hot_subscription_outside_the_loop_group_is_refused(loop_context):
    node = LoopNode(loop_context, spin_mode="executor")
    with pytest.raises(ValueError, match="hot_group"):
        FastLoop([node], SingleThreadedExecutor(context=loop_context))
    with pytest.raises(ValueError, match="spin_mode"):
        hot_group("fast")
    node.destroy_node()


class CountingPublisher:
    """An rclpy publisher that counts what goes to DDS."""

    def __init__(self, publisher):
        self.publisher, self.sent = publisher, 0

    def publish(self, msg):
        self.sent += 1
        self.publisher.publish(msg)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


LOCAL, REPLY = "local", "reply"  # topics, under a prefix of the test's own (discovery lingers)
DEEP = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)  # nothing lost to an outsider


class LocalNode(rclpy.node.Node):
    """A node of a composed graph: hot raw subscriptions logging to ``events``, hot publishers;
    ``source`` publishes 0, 1, 2, ... on /spin_test/local at its 2 ms deadline, up to ``count``;
    with ``chain`` it publishes 0 there and each next one when the reply to the last comes (what
    the lockstep driver does: a step, hence a state, per command)."""

    def __init__(self, context, name, events, prefix, subscribe=(), publish=(), source=False, count=0,
                 chain=False):
        super().__init__(name, context=context)
        self.prefix, self.chain = prefix, chain
        self.spin_mode, self.events, self.sent = "waitset", events, 0
        self.pubs = {topic: HotPublisher(CountingPublisher(self.create_publisher(Int64, prefix + topic, DEEP)))
                     for topic in publish}
        self.hot_publishers = list(self.pubs.values())
        self.hot_subscriptions = [
            self.create_subscription(Int64, prefix + topic, lambda data, t=topic: self._on(t, data), DEEP,
                                     callback_group=hot_group("waitset"), raw=True) for topic in subscribe]
        self.count, self._next = count, time.monotonic() if source else None

    def _on(self, topic, data):
        value = deserialize_message(data, Int64).data
        self.events.append((self.get_name(), topic, value, threading.get_ident()))
        if REPLY in self.pubs:  # answer at once, like the controller a joint state
            self.pubs[REPLY].publish(serialize_message(Int64(data=value)))
        if self.chain and topic == REPLY and self.sent < self.count:
            self._publish_next()

    def _publish_next(self):
        self.pubs[LOCAL].publish(serialize_message(Int64(data=self.sent)))
        self.sent += 1

    def loop_deadline(self):
        return self._next

    def on_loop_deadline(self):
        self._publish_next()
        self._next = None if self.sent >= self.count or self.chain else self._next + 0.002


def _composed(loop_context, events, count, prefix, chain=False):
    """source → (answerer, listener) on /spin_test/local; answerer → source on /spin_test/reply."""
    nodes = [LocalNode(loop_context, "spin_source", events, prefix, subscribe=[REPLY],
                       publish=[LOCAL], source=True, count=count, chain=chain),
             LocalNode(loop_context, "spin_answerer", events, prefix, subscribe=[LOCAL],
                       publish=[REPLY]),
             LocalNode(loop_context, "spin_listener", events, prefix, subscribe=[LOCAL])]
    executor = SingleThreadedExecutor(context=loop_context)
    for node in nodes:
        executor.add_node(node)
    return nodes, executor


@pytest.mark.parametrize("outside_listener", [False, True])
def test_nodes_on_one_loop_deliver_in_process_once_each_newest_first(loop_context, rclpy_context,
                                                                      outside_listener):
    events, count = [], 50
    prefix = f"/spin_test/composed_{int(outside_listener)}/"
    nodes, executor = _composed(loop_context, events, count, prefix)
    source = nodes[0]
    outside, peer, peer_exec = [], None, None
    if outside_listener:  # another process's view: DDS must still carry every message
        peer = rclpy.create_node("spin_test_outside", context=rclpy_context)
        peer_exec = SingleThreadedExecutor(context=rclpy_context)
        peer_exec.add_node(peer)
        peer.create_subscription(Int64, prefix + LOCAL, lambda m: outside.append(m.data), DEEP)
        # discovery on both sides: 2 in-process + 1 outside subscriber
        _spin_until(peer_exec, lambda: source.pubs[LOCAL].get_subscription_count() >= 3,
                    "the outside subscriber")
    source._next = time.monotonic()  # start publishing now
    thread = threading.Thread(target=FastLoop(nodes, executor).spin, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + WAIT
        while len(events) < 3 * count or (outside_listener and len(outside) < count):
            assert time.monotonic() < deadline, f"{len(events)} events, {len(outside)} outside"
            if peer_exec is not None:
                peer_exec.spin_once(timeout_sec=0.01)
            else:
                time.sleep(0.01)
        time.sleep(0.1)  # nothing more may come: no second delivery of a DDS copy
    finally:
        rclpy.try_shutdown(context=loop_context)
        thread.join(timeout=5.0)
    assert not thread.is_alive()
    # Each message once per subscriber, in the loop thread, and what it causes first: the
    # answerer's reply reaches the source before the listener gets the message.
    assert [e[:3] for e in events] == [row for k in range(count) for row in (
        ("spin_answerer", LOCAL, k), ("spin_source", REPLY, k),
        ("spin_listener", LOCAL, k))]
    assert {e[3] for e in events} == {thread.ident}
    sent = source.pubs[LOCAL].publisher.sent
    replies = nodes[1].pubs[REPLY].publisher.sent
    if outside_listener:
        assert sorted(outside) == list(range(count)) and sent == count  # DDS carried each once
    else:
        assert sent == 0  # nobody outside: DDS carried nothing
    assert replies == 0
    if peer is not None:
        peer.destroy_node()
    for node in nodes:
        node.destroy_node()


def test_in_process_messages_caused_by_a_delivery_keep_each_subscriptions_order(loop_context):
    """Lockstep in one process: each reply makes the next message at once; the answerer is served
    first every time, the listener (last in node order) afterwards, and still in order."""
    events, count = [], 30
    nodes, executor = _composed(loop_context, events, count, "/spin_test/chain/", chain=True)
    thread = threading.Thread(target=FastLoop(nodes, executor).spin, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + WAIT
        while len(events) < 3 * count:
            assert time.monotonic() < deadline, f"{len(events)} events"
            time.sleep(0.01)
    finally:
        rclpy.try_shutdown(context=loop_context)
        thread.join(timeout=5.0)
    assert [e[:3] for e in events] == [row for k in range(count) for row in (
        ("spin_answerer", LOCAL, k), ("spin_source", REPLY, k))] + [("spin_listener", LOCAL, k) for k in range(count)]
    for node in nodes:
        node.destroy_node()


def test_a_hot_publisher_off_a_shared_loop_publishes_by_dds(loop_context):
    events = []
    nodes, executor = _composed(loop_context, events, 0, "/spin_test/off_loop/")
    nodes[0]._next = None  # no deadline: only what the test publishes
    local = nodes[0].pubs[LOCAL]
    local.publish(serialize_message(Int64(data=3)))  # no loop: plain DDS
    assert local.publisher.sent == 1
    loop = FastLoop(nodes, executor)  # connected...
    local.publish(serialize_message(Int64(data=4)))
    assert local.publisher.sent == 1  # ...in-process only, until the loop ends
    thread = threading.Thread(target=loop.spin, daemon=True)
    thread.start()
    answered = lambda: [e[2] for e in events if e[0] == "spin_answerer"]  # noqa: E731
    deadline = time.monotonic() + WAIT
    while sorted(answered()) != [3, 4]:  # 3 by DDS, the queued 4 in-process
        assert time.monotonic() < deadline, f"the answerer got {answered()}"
        time.sleep(0.01)
    time.sleep(0.1)
    rclpy.try_shutdown(context=loop_context)
    thread.join(timeout=5.0)
    assert not thread.is_alive()
    assert sorted(answered()) == [3, 4]  # each once
    local.publisher.publisher = types.SimpleNamespace(publish=lambda msg: None)  # context is down
    local.publish(serialize_message(Int64(data=5)))
    assert local.publisher.sent == 2  # the loop has ended: DDS again
    for node in nodes:
        node.destroy_node()


def test_priority_zero_does_nothing_and_a_refusal_is_logged_not_raised(monkeypatch):
    said = []
    assert apply_realtime_priority(0, said.append) is False and said == []

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert apply_realtime_priority(40, said.append) is False
    assert len(said) == 1 and "refused" in said[0] and "normal scheduling" in said[0]


@pytest.mark.integration  # starts a process
def test_priority_reaches_every_thread_of_the_process_where_allowed():
    # In a child process: the test runner itself must not become a real-time process.
    code = """
import os, threading, time
from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority
stop = threading.Event()
worker = threading.Thread(target=stop.wait); worker.start()
said = []
ok = apply_realtime_priority(30, said.append)
policies = {int(t): os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')}
late = []
t2 = threading.Thread(target=lambda: late.append(os.sched_getscheduler(0))); t2.start(); t2.join()
stop.set(); worker.join()
print(ok, sorted(set(policies.values())) == [os.SCHED_FIFO], late == [os.SCHED_FIFO], len(policies), said[0])
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    ok, every, inherited, threads, message = out.stdout.split(" ", 4)
    allowed = os.geteuid() == 0 or "refused" not in message
    if allowed:  # root here: every thread (the worker too), and a thread started later inherits
        assert (ok, every, inherited) == ("True", "True", "True") and int(threads) >= 2, out.stdout
        assert "SCHED_FIFO priority 30" in message
    else:
        assert ok == "False" and "refused" in message


def test_start_up_objects_leave_the_collectors_view():
    import gc

    from kinova_safe_compliance.nodes.common.main import freeze_start_up_objects

    try:
        freeze_start_up_objects()
        assert gc.get_freeze_count() > 1000  # everything imported so far: never scanned again
    finally:
        gc.unfreeze()
    assert gc.get_freeze_count() == 0


_SIGNAL_IN_OK = """
import threading, time, rclpy
from rclpy.signals import SignalHandlerOptions
from kinova_safe_compliance.nodes.common import main
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
context = rclpy.get_default_context()
with context._lock:  # where the main thread is when Ctrl-C lands inside Context.ok()
    main._shut_down(2, None)
deadline = time.monotonic() + 5.0
while rclpy.ok() and time.monotonic() < deadline:
    time.sleep(0.01)
print("shut down" if not rclpy.ok() else "still running")
"""


@pytest.mark.integration  # starts a process
def test_ctrl_c_inside_context_ok_still_shuts_down():
    """The signal handler may run while the main thread holds the context's lock: it must not
    wait for that lock itself (it did, and a node then never stopped)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    try:
        out = subprocess.run([sys.executable, "-c", _SIGNAL_IN_OK], capture_output=True, text=True,
                             timeout=30, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("the signal handler deadlocked on the context's lock")
    assert out.stdout.strip().endswith("shut down"), out.stdout + out.stderr


_INSPECT_PRIMED = """
import inspect
from kinova_safe_compliance.nodes.common import main
before = len(inspect.modulesbyfile)
main.freeze_start_up_objects()
print(before, inspect.getabsfile(main) in inspect.modulesbyfile)
"""


@pytest.mark.integration  # starts a process
def test_start_up_fills_the_module_map_the_logger_walks():
    """rclpy's logger finds its caller through inspect.getmodule; the first call in a process walks
    every module (~35 ms, a stall in a 1 kHz loop), so start-up does it before the loop."""
    out = subprocess.run([sys.executable, "-c", _INSPECT_PRIMED], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ["0", "True"], out.stdout + out.stderr

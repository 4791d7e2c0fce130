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

import pytest
import rclpy
import rclpy.node
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int64

from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority
from kinova_safe_compliance.nodes.common.spin import FastLoop, hot_group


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


def test_priority_zero_does_nothing_and_a_refusal_is_logged_not_raised(monkeypatch):
    said = []
    assert apply_realtime_priority(0, said.append) is False and said == []

    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert apply_realtime_priority(40, said.append) is False
    assert len(said) == 1 and "refused" in said[0] and "normal scheduling" in said[0]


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


def test_start_up_fills_the_module_map_the_logger_walks():
    """rclpy's logger finds its caller through inspect.getmodule; the first call in a process walks
    every module (~35 ms, a stall in a 1 kHz loop), so start-up does it before the loop."""
    out = subprocess.run([sys.executable, "-c", _INSPECT_PRIMED], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ["0", "True"], out.stdout + out.stderr

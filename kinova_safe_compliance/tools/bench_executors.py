"""The project's wait-set loop against rclpy's EventsExecutor on the driver → controller → driver hop.

Issue #17: rclpy 7.1.6 ships ``rclpy.experimental.EventsExecutor`` (C++), and the wait-set loop
(:mod:`kinova_safe_compliance.nodes.common.spin`) uses rclpy internals, so it has to be measurably
faster to stay. Two processes play a ping-pong at 1 kHz with the shape of the real hop: a *ping*
process (the driver) publishes a 7-joint ``sensor_msgs/JointState`` as CDR bytes every 1 ms on
absolute deadlines; a *pong* process (the controller) takes it on a ``raw=True`` subscription,
decodes it (``wire.JointStateIO``), and answers with a JointState command as CDR bytes carrying
the same stamp, which ping takes on a raw subscription. QoS is the contract's for
``/gen3/joint_states`` and ``/gen3/joint_command`` (best effort, depth 5); both processes also
have the nodes' housekeeping (a 10 Hz status and a 1 Hz diagnostics timer, parameter services).

Each executor mode runs both processes:

* ``waitset``: ``spin_nodes`` of ``nodes.common.main`` as the nodes use it (the :class:`FastLoop`
  with the hot subscriptions on its wait set, ping's tick as ``loop_deadline``, a
  ``SingleThreadedExecutor`` turn every 20 ms for the rest);
* ``events``: ``rclpy.experimental.EventsExecutor``, ping's tick a 1 ms timer (what the driver
  does under ``spin_mode: executor``), the same raw subscriptions. It is turned by
  ``spin_once(timeout_sec=0.05)`` while the context is ok, not by ``spin()``: in the pinned rclpy
  (ros-jazzy-rclpy 7.1.6, rclpy 7.1.5) a 1 ms timer fires at most once under ``spin()``, a
  shutdown from another thread never returns (it blocks in the executor's ``wake()``, called on
  shutdown), and a publish from another thread to a subscription of the spinning process blocks
  for ever (``--role features`` checks the first two);
* ``executor``: rclpy's ``SingleThreadedExecutor`` for everything (``spin_mode: executor``), for
  reference only (``--modes waitset,events,executor``).

Rounds alternate the order of the modes (A B, B A, ...) so that a change of the host's load
falls on both. Per run: round-trip latency (ping's publish → ping's callback for the answer)
p50/p99/max, the fraction answered before ping's next tick, the unanswered fraction, and per
process the CPU time per message (ping: per tick, a state published and an answer taken; pong:
per state taken and answered), of the spinning thread (``time.thread_time``: the executor's
own cost, least sensitive to load) and of the whole process (DDS and the EventsExecutor's timer
thread included). The host's load average is recorded at each run. ``--role features`` (run
once, in a child process) checks what the nodes need of the EventsExecutor: raw subscriptions,
timers, parameter services, guard conditions, callback groups, wake-ups from another thread,
shutdown.

Usage: scripts/bench_executors [--seconds S] [--rounds R] [--warmup W] [--modes waitset,events]
                               [--priority P] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

__all__ = ["MODES", "main", "run_benchmark", "summarise"]

MODES = ("waitset", "events", "executor")  # executor: rclpy's SingleThreadedExecutor (the fallback)
PERIOD_S = 1e-3
STATE_TOPIC, COMMAND_TOPIC = "/bench_executors/joint_states", "/bench_executors/joint_command"
_QOS_OF = {STATE_TOPIC: "/gen3/joint_states", COMMAND_TOPIC: "/gen3/joint_command"}
_START_ALLOWANCE_S = 4.0   # [s] process start-up (imports, rclpy.init) before ping's first tick
_TAIL_S = 0.3              # [s] ping keeps ticking after the window so that pong sees its end
_NS = 1_000_000_000
_MODULE = "kinova_safe_compliance.tools.bench_executors"  # the children run this (not __main__)


# ------------------------------------------------------------------------------------ children
class _Window:
    """The measurement window [t0, t1) on the shared monotonic clock, and the CPU times and
    message counts inside it."""

    def __init__(self, start_at: float, warmup_s: float, seconds: float):
        self.t0, self.t1 = start_at + warmup_s, start_at + warmup_s + seconds
        self.messages = 0
        self._start = self._end = None

    def count(self, now: float) -> bool:
        """Note one message handled at ``now``; True once the window is over (ended here)."""
        if now < self.t0:
            return False
        if self._start is None:
            self._start = (now, time.thread_time(), time.process_time())
        if now < self.t1:
            self.messages += 1
            return False
        if self._end is None:
            self._end = (now, time.thread_time(), time.process_time())
        return True

    def figures(self) -> dict:
        """CPU per message [µs] of the spinning thread and of the process, over the window."""
        if self._start is None or self._end is None or not self.messages:
            return {"messages": self.messages, "thread_cpu_us_per_msg": None, "process_cpu_us_per_msg": None}
        wall, thread, process = (b - a for a, b in zip(self._start, self._end))
        return {"messages": self.messages, "wall_s": wall,
                "thread_cpu_us_per_msg": 1e6 * thread / self.messages,
                "process_cpu_us_per_msg": 1e6 * process / self.messages,
                "process_cpu_fraction": process / wall}


def _make_node(name: str, spin_mode: str):
    """A node with the nodes' housekeeping: parameters (their services), a status and a
    diagnostics timer publishing small messages."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.node import Node

    node = Node(name)
    node.spin_mode = spin_mode
    node.declare_parameter("gain", 1.0)
    status = node.create_publisher(DiagnosticStatus, f"/bench_executors/{name}/status", 10)
    message = DiagnosticStatus(name=name, message="ok")
    node.create_timer(0.1, lambda: status.publish(message))
    node.create_timer(1.0, lambda: status.publish(message))
    return node


def _qos(topic: str):
    from kinova_safe_compliance.nodes.common.qos import qos_for

    return qos_for(_QOS_OF[topic])


def _finish(node, result: dict, path: str) -> None:
    """Write ``result`` to ``path`` and shut the context down (the spin then returns)."""
    Path(path).write_text(json.dumps(result))
    node.context.try_shutdown()


class _Ping:
    """The driver's side: a state every 1 ms on absolute deadlines, latency of each answer."""

    def __init__(self, node, args):
        from kinova_safe_compliance.nodes.common.spin import HotPublisher, hot_group
        from kinova_safe_compliance.wire.joint_state import JointStateIO
        from sensor_msgs.msg import JointState

        self.node, self.args, self.io = node, args, JointStateIO()
        self.window = _Window(args.start_at, args.warmup, args.seconds)
        self._deadline, self._seq, self._last_tick = args.start_at, 0, None
        self._sent: dict[int, float] = {}  # seq → when published
        self.latency_us: list[float] = []
        self.on_time = self.answered = self.late_ticks = 0
        self._q = np.linspace(-1.0, 1.0, 7)
        self._pub = HotPublisher(node.create_publisher(JointState, STATE_TOPIC, _qos(STATE_TOPIC)))
        node.hot_publishers = [self._pub]
        node.hot_subscriptions = [node.create_subscription(
            JointState, COMMAND_TOPIC, self._on_command, _qos(COMMAND_TOPIC),
            callback_group=hot_group("waitset" if args.mode == "waitset" else "executor"), raw=True)]
        if args.mode == "waitset":
            node.loop_deadline, node.on_loop_deadline = self._loop_deadline, self._on_loop_deadline
        else:
            self._timer = node.create_timer(PERIOD_S, self._tick)

    def _loop_deadline(self) -> float:
        return self._deadline

    def _on_loop_deadline(self) -> None:
        self._tick()
        self._deadline += PERIOD_S

    def _tick(self) -> None:
        now = time.monotonic()
        if now < self.args.start_at:
            return
        if self._last_tick is not None and now - self._last_tick > 2 * PERIOD_S:
            self.late_ticks += 1  # a gap of more than a period: a step lost
        self._last_tick = now
        self.window.count(now)  # ping's message: one state published, one answer taken
        if now >= self.window.t1 + _TAIL_S:
            _finish(self.node, self.result(), self.args.result)
            return
        self._seq += 1
        data = self.io.encode(_Stamp(self._seq // _NS, self._seq % _NS), position=self._q, velocity=self._q,
                              effort=self._q)
        published = time.monotonic()
        if self.window.t0 <= published < self.window.t1:
            self._sent[self._seq] = published
        self._pub.publish(data)

    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        stamp = self.io.decode(data).header.stamp
        seq = stamp.sec * _NS + stamp.nanosec
        sent = self._sent.pop(seq, None)
        if sent is None:
            return
        self.answered += 1
        self.latency_us.append(1e6 * (now - sent))
        self.on_time += seq == self._seq  # no newer state published yet: the next step would use it

    def result(self) -> dict:
        """What ping measured: states sent in the window, answers, latencies, CPU per message."""
        sent = self.answered + len(self._sent)
        return {"role": "ping", "mode": self.args.mode, "sent": sent, "answered": self.answered,
                "on_time": self.on_time, "late_ticks": self.late_ticks,
                "latency_us": [round(x, 1) for x in self.latency_us], **self.window.figures()}


class _Stamp:
    """``sec`` and ``nanosec``, what ``JointStateIO.encode`` reads of a stamp."""

    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int):
        self.sec, self.nanosec = sec, nanosec


class _Pong:
    """The controller's side: decode each state, answer with a command of the same stamp."""

    def __init__(self, node, args):
        from kinova_safe_compliance.nodes.common.spin import HotPublisher, hot_group
        from kinova_safe_compliance.wire.joint_state import JointStateIO
        from sensor_msgs.msg import JointState

        self.node, self.args, self.io = node, args, JointStateIO()
        self.window = _Window(args.start_at, args.warmup, args.seconds)
        self.received, self.not_bytes = 0, 0
        self._pub = HotPublisher(node.create_publisher(JointState, COMMAND_TOPIC, _qos(COMMAND_TOPIC)))
        node.hot_publishers = [self._pub]
        group = hot_group("waitset" if args.mode == "waitset" else "executor")
        node.hot_subscriptions = [node.create_subscription(
            JointState, STATE_TOPIC, self._on_state, _qos(STATE_TOPIC), callback_group=group, raw=True)]
        node.create_timer(0.5, self._watchdog)  # ping gone: end anyway

    def _on_state(self, data) -> None:
        self.received += 1
        if not isinstance(data, bytes):
            self.not_bytes += 1
            return
        msg = self.io.decode(data)
        q, v = self.io.read(msg, ("position", "velocity"))
        self._pub.publish(self.io.encode(msg.header.stamp, position=q, velocity=v, effort=-0.5 * v))
        if self.window.count(time.monotonic()):
            _finish(self.node, self.result(), self.args.result)

    def _watchdog(self) -> None:
        if time.monotonic() > self.window.t1 + 5.0:
            _finish(self.node, self.result(), self.args.result)

    def result(self) -> dict:
        """What pong measured: states received, CPU per message."""
        return {"role": "pong", "mode": self.args.mode, "received": self.received,
                "not_bytes": self.not_bytes, **self.window.figures()}


def _spin(node, mode: str) -> None:
    """Spin ``node`` until its context shuts down, the way ``mode`` says."""
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from kinova_safe_compliance.nodes.common.main import freeze_start_up_objects, spin_nodes

    if mode == "events":
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)
    freeze_start_up_objects()
    try:
        if mode == "events":
            # Not spin(): in this rclpy its timers fire at most once and a shutdown from another
            # thread deadlocks in wake() (module docstring).
            while node.context.ok():
                executor.spin_once(timeout_sec=0.05)
        else:
            spin_nodes([node], executor)  # FastLoop for waitset, executor.spin() for executor
    except ExternalShutdownException:
        pass


def _run_child(args) -> int:
    """One ping or pong process: run until its window is over, its figures in ``args.result``."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, lambda *_: threading.Thread(target=rclpy.try_shutdown, daemon=True).start())
    node = _make_node(f"bench_{args.role}", args.mode)
    try:
        (_Ping if args.role == "ping" else _Pong)(node, args)
        apply_realtime_priority(args.priority, print)
        _spin(node, args.mode)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# -------------------------------------------------------------------------- EventsExecutor support
def _wait_for(executor, done, timeout_s: float) -> bool:
    """Spin ``executor`` in short turns until ``done()`` or ``timeout_s``; whether it came true."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return bool(done())


def _check_messaging(executor) -> dict:
    """Raw subscriptions, timers, a parameter service called by another node, callback groups."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Int64

    from kinova_safe_compliance.nodes.common.spin import hot_group

    server, peer = Node("feature_server"), Node("feature_peer")
    server.declare_parameter("gain", 2.5)
    got, ticks, loop_owned = [], [], []
    server.create_subscription(Int64, "/feature/raw", got.append, 10, raw=True)
    server.create_subscription(Int64, "/feature/raw", loop_owned.append, 10, raw=True,
                               callback_group=hot_group("waitset"))
    server.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    pub = peer.create_publisher(Int64, "/feature/raw", 10)
    client = peer.create_client(GetParameters, "/feature_server/get_parameters")
    for node in (server, peer):
        executor.add_node(node)
    _wait_for(executor, lambda: pub.get_subscription_count() >= 2 and client.service_is_ready(), 10.0)
    pub.publish(serialize_message(Int64(data=7)))
    _wait_for(executor, lambda: got and len(ticks) >= 10, 5.0)
    future = client.call_async(GetParameters.Request(names=["gain"]))
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    response = future.result() if future.done() else None
    for node in (server, peer):
        executor.remove_node(node)
        node.destroy_node()
    return {"raw_subscription": bool(got) and all(isinstance(m, bytes) for m in got),
            "timer_10ms_ticks_seen": len(ticks),
            "parameter_service": response is not None and response.values[0].double_value == 2.5,
            "callback_groups_honoured": not loop_owned}  # False: a LOOP_OWNED group is ignored


def _check_wake_and_shutdown(executor) -> dict:
    """A task handed over from another thread (the wake-up a reader thread would need), and a
    shutdown of the context from another thread while ``spin_once`` turns run."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    node = Node("feature_wake")
    executor.add_node(node)
    ran = []
    handed = time.monotonic()
    threading.Thread(target=lambda: executor.create_task(lambda: ran.append(time.monotonic()))).start()
    _wait_for(executor, lambda: ran, 2.0)
    wake_us = 1e6 * (ran[0] - handed) if ran else None
    threading.Timer(0.2, rclpy.try_shutdown).start()
    start, outcome = time.monotonic(), "no exception"
    try:
        while node.context.ok() and time.monotonic() - start < 5.0:
            executor.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        outcome = "ExternalShutdownException"
    ended = time.monotonic() - start - 0.2
    node.destroy_node()
    return {"task_from_thread_runs": bool(ran), "task_from_thread_us": wake_us,
            "shutdown_from_thread_ends_spin_once": f"{outcome} after {ended:.3f} s" if not node.context.ok() else "no"}


def _check_spin(found: dict, path: str) -> None:
    """``spin()`` with a 1 ms timer and a shutdown from another thread after 1 s: how often the
    timer fired and whether ``spin()`` returned (written first as "hung": the process is killed
    if it never does)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    found["spin"] = "never returned: killed after the check's timeout"
    Path(path).write_text(json.dumps(found))
    # The kernel ends the process if spin() never returns, even with no one left to stop it
    # (a hung spin() kept using 20-45 % of a core).
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(10)
    rclpy.init()
    node, ticks = Node("feature_spin"), []
    node.create_timer(PERIOD_S, lambda: ticks.append(1))
    executor = EventsExecutor()
    executor.add_node(node)
    threading.Timer(1.0, rclpy.try_shutdown).start()
    start = time.monotonic()
    try:
        executor.spin()
    except ExternalShutdownException:
        pass
    found["spin"] = f"returned after {time.monotonic() - start:.2f} s, 1 ms timer fired {len(ticks)} times"
    Path(path).write_text(json.dumps(found))


def _check_guard_condition() -> dict:
    """A node with a guard condition on an EventsExecutor (the C++ code refuses them)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    node = Node("feature_guard")
    fired = []
    node.create_guard_condition(lambda: fired.append(1)).trigger()
    executor = EventsExecutor()
    try:
        executor.add_node(node)
        executor.spin_once(timeout_sec=0.2)
        outcome = "fired" if fired else "not fired"
    except Exception as error:
        outcome = f"{type(error).__name__}: {error}"
    node.destroy_node()
    rclpy.try_shutdown()
    return {"guard_condition": outcome}


def _run_features(path: str) -> int:
    """Every check, each written to ``path`` as soon as it is done (a crash keeps the earlier ones)."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    found: dict = {}
    checks = (("messaging", _check_messaging), ("wake_and_shutdown", _check_wake_and_shutdown))
    for name, check in checks:
        rclpy.init()
        try:
            found.update(check(EventsExecutor()))
        except Exception as error:
            found[name] = f"failed: {type(error).__name__}: {error}"
        rclpy.try_shutdown()
        Path(path).write_text(json.dumps(found))
    rclpy.init()
    found.update(_check_guard_condition())
    Path(path).write_text(json.dumps(found))
    _check_spin(found, path)
    return 0


# ---------------------------------------------------------------------------------- orchestrator
def _percentile(values, q: float):
    return float(np.percentile(values, q)) if len(values) else None


def _run_pair(mode: str, args, env: dict, directory: Path, index: int) -> dict:
    """One run of ``mode``: pong, then ping, in their own processes; both stopped whatever happens."""
    from kinova_safe_compliance.experiments.processes import ManagedProcess

    start_at = time.monotonic() + _START_ALLOWANCE_S
    common = ["--mode", mode, "--start-at", repr(start_at), "--warmup", str(args.warmup),
              "--seconds", str(args.seconds), "--priority", str(args.priority)]
    files = {role: directory / f"{index:02d}_{mode}_{role}.json" for role in ("pong", "ping")}
    processes = []
    load_before = os.getloadavg()
    try:
        for role in ("pong", "ping"):
            command = [sys.executable, "-m", _MODULE, "--role", role, "--result", str(files[role]), *common]
            processes.append(ManagedProcess(command, directory / f"{index:02d}_{mode}_{role}.log", env))
        budget = _START_ALLOWANCE_S + args.warmup + args.seconds + 20.0
        for process in reversed(processes):  # ping ends first, pong on ping's last messages
            process.wait(budget)
            budget = 5.0
    finally:
        codes = [process.stop(grace_s=5.0) for process in processes]
    results = {"mode": mode, "load_average": [*load_before, *os.getloadavg()], "exit_codes": codes}
    for role, path in files.items():
        results[role] = json.loads(path.read_text()) if path.exists() else None
    return results


def _run_summary(run: dict) -> dict:
    """The figures of one run (the latencies themselves left out)."""
    ping, pong = run.get("ping") or {}, run.get("pong") or {}
    latency = ping.get("latency_us") or []
    sent = ping.get("sent") or 0
    return {
        "mode": run["mode"], "load_average_1min": run["load_average"][0],
        "sent": sent, "latency_p50_us": _percentile(latency, 50), "latency_p99_us": _percentile(latency, 99),
        "latency_max_us": max(latency) if latency else None,
        "on_time_fraction": ping.get("on_time", 0) / sent if sent else None,
        "unanswered_fraction": 1 - ping.get("answered", 0) / sent if sent else None,
        "late_ticks": ping.get("late_ticks"),
        "ping_thread_cpu_us_per_msg": ping.get("thread_cpu_us_per_msg"),
        "ping_process_cpu_us_per_msg": ping.get("process_cpu_us_per_msg"),
        "pong_thread_cpu_us_per_msg": pong.get("thread_cpu_us_per_msg"),
        "pong_process_cpu_us_per_msg": pong.get("process_cpu_us_per_msg"),
        "exit_codes": run["exit_codes"]}


_FIGURES = ("latency_p50_us", "latency_p99_us", "latency_max_us", "on_time_fraction", "unanswered_fraction",
            "ping_thread_cpu_us_per_msg", "ping_process_cpu_us_per_msg", "pong_thread_cpu_us_per_msg",
            "pong_process_cpu_us_per_msg")


def summarise(runs: list[dict], modes) -> dict:
    """Per mode: each figure's median over its runs, and pooled latency percentiles; relative to
    the first mode: the ratio of the medians (< 1: the other mode needs less)."""
    per_mode = {}
    for mode in modes:
        mine = [run for run in runs if run["mode"] == mode]
        rows = [_run_summary(run) for run in mine]
        pooled = [x for run in mine for x in ((run.get("ping") or {}).get("latency_us") or [])]
        medians = {}
        for figure in _FIGURES:
            values = [row[figure] for row in rows if row[figure] is not None]
            medians[figure] = float(np.median(values)) if values else None
        medians["pooled_latency_p50_p99_max_us"] = [
            _percentile(pooled, 50), _percentile(pooled, 99), max(pooled) if pooled else None]
        per_mode[mode] = {"runs": rows, "median_of_runs": medians}
    base = per_mode[modes[0]]["median_of_runs"]
    relative = {mode: {figure: (per_mode[mode]["median_of_runs"][figure] / base[figure]
                                if base[figure] and per_mode[mode]["median_of_runs"][figure] is not None else None)
                       for figure in _FIGURES}
                for mode in modes[1:]}
    return {"per_mode": per_mode, f"relative_to_{modes[0]}": relative}


def _run_features_child(env: dict, directory: Path) -> dict:
    """The EventsExecutor checks in a process of their own (a refused guard condition may abort it)."""
    from kinova_safe_compliance.experiments.processes import ManagedProcess

    path = directory / "features.json"
    process = ManagedProcess([sys.executable, "-m", _MODULE, "--role", "features", "--result", str(path)],
                             directory / "features.log", env)
    try:
        process.wait(25.0)
    finally:
        code = process.stop(grace_s=5.0)
    found = json.loads(path.read_text()) if path.exists() else {}
    found["exit_code"] = code
    if code:
        found["log_tail"] = (directory / "features.log").read_text(errors="replace").splitlines()[-5:]
    return found


def run_benchmark(args) -> dict:
    """Every round of every mode, alternating their order, in one ROS domain; the raw runs, the
    summary and the EventsExecutor checks."""
    from kinova_safe_compliance.experiments.processes import RosEnvironment, default_domain_id

    modes = tuple(args.modes)
    domain = default_domain_id()  # the caller's ROS_DOMAIN_ID, else a free one
    env = RosEnvironment(domain).variables()
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_executors_") as scratch:
        directory = Path(args.logs) if args.logs else Path(scratch)
        directory.mkdir(parents=True, exist_ok=True)
        features = _run_features_child(env, directory) if "events" in modes else {}
        for round_index in range(args.rounds):
            order = modes if round_index % 2 == 0 else modes[::-1]
            for mode in order:
                run = _run_pair(mode, args, env, directory, len(runs))
                run["round"] = round_index
                runs.append(run)
                print(_format_row(_run_summary(run)), file=sys.stderr, flush=True)
    return {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "domain_id": domain,
            "cpus": os.cpu_count(), "seconds": args.seconds, "warmup_s": args.warmup, "rounds": args.rounds,
            "priority": args.priority, "events_executor_support": features,
            "summary": summarise(runs, modes),
            "runs": [{**_run_summary(run), "round": run["round"], "load_average": run["load_average"]}
                     for run in runs]}


def _fmt(value, digits: int = 0) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _format_row(row: dict) -> str:
    return (f"{row['mode']:8s} load {_fmt(row['load_average_1min'], 2):>5s}  latency p50/p99/max "
            f"{_fmt(row['latency_p50_us'])}/{_fmt(row['latency_p99_us'])}/{_fmt(row['latency_max_us'])} µs  "
            f"on time {_fmt(row['on_time_fraction'], 4)}  unanswered {_fmt(row['unanswered_fraction'], 4)}  "
            f"CPU/msg thread ping {_fmt(row['ping_thread_cpu_us_per_msg'], 1)} pong "
            f"{_fmt(row['pong_thread_cpu_us_per_msg'], 1)}, process ping "
            f"{_fmt(row['ping_process_cpu_us_per_msg'], 1)} pong {_fmt(row['pong_process_cpu_us_per_msg'], 1)} µs")


def _print_report(report: dict) -> None:
    """The medians per mode, the ratios, and what the EventsExecutor supports."""
    summary = report["summary"]
    print(f"{report['rounds']} rounds × {report['seconds']:g} s per mode, domain {report['domain_id']}, "
          f"{report['cpus']} CPUs, priority {report['priority']}")
    for mode, figures in summary["per_mode"].items():
        m = figures["median_of_runs"]
        print(f"{mode:8s} (median of runs)  p50/p99/max {_fmt(m['latency_p50_us'])}/{_fmt(m['latency_p99_us'])}/"
              f"{_fmt(m['latency_max_us'])} µs  on time {_fmt(m['on_time_fraction'], 4)}  "
              f"CPU/msg thread ping/pong {_fmt(m['ping_thread_cpu_us_per_msg'], 1)}/"
              f"{_fmt(m['pong_thread_cpu_us_per_msg'], 1)}  process ping/pong "
              f"{_fmt(m['ping_process_cpu_us_per_msg'], 1)}/{_fmt(m['pong_process_cpu_us_per_msg'], 1)} µs")
    for key, relative in summary.items():
        if key.startswith("relative_to_"):
            for mode, ratios in relative.items():
                print(f"{mode} / {key[len('relative_to_'):]}: "
                      + ", ".join(f"{name} {_fmt(value, 2)}" for name, value in ratios.items()))
    if report["events_executor_support"]:
        print("EventsExecutor:", json.dumps(report["events_executor_support"]))


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured seconds per run (default 10)")
    parser.add_argument("--warmup", type=float, default=2.0, help="seconds before each measurement (default 2)")
    parser.add_argument("--rounds", type=int, default=3, help="runs per mode, order alternating (default 3)")
    parser.add_argument("--modes", type=lambda text: text.split(","), default=["waitset", "events"],
                        help=f"comma-separated, of {','.join(MODES)} (default waitset,events; the first is the base)")
    parser.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority of both processes (0: none)")
    parser.add_argument("--out", help="write the report as JSON here")
    parser.add_argument("--logs", help="keep the processes' logs and results in this directory")
    parser.add_argument("--role", choices=("ping", "pong", "features"), help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=MODES, help=argparse.SUPPRESS)
    parser.add_argument("--start-at", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    return parser


def main(argv=None) -> int:
    """Run the benchmark (or, with the hidden ``--role``, one of its child processes)."""
    args = _parser().parse_args(argv)
    if args.role == "features":
        return _run_features(args.result)
    if args.role:
        return _run_child(args)
    unknown = set(args.modes) - set(MODES)
    if unknown or len(args.modes) < 1:
        print(f"unknown modes {sorted(unknown)}; choose from {MODES}", file=sys.stderr)
        return 2
    # SIGTERM as Ctrl-C: the runs' finally blocks then stop their processes.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    report = run_benchmark(args)
    _print_report(report)
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

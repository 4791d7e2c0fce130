"""Fault reactions of the whole graph (issue #15 item 2): kill, freeze or flood a node of a
lockstep graph in torque mode, measure the driver's fault stop, recover with its services.

The four nodes run as processes of their own (not through bringup, which stops the graph when a
node dies), in lockstep: the driver steps when the command answering its state arrives, and after
``lockstep_timeout_s`` of wall time without one. That timeout is 0.5 s while the graph is
healthy; each test lowers it to 5 ms when it injects its fault, so a silent controller gives
200 silent steps a second and the watchdog (20 steps) trips 0.1 s of wall time into a 0.5 s
SIGSTOP. Stamps are simulation time: every figure below is in simulation time, from
``/gen3/joint_states`` (measured q, q̇); the step of the fault is the one the driver's log line
names ("fault at t = ... s").

Figures (``chaos_report``): the largest joint speed during the reaction against the speed at the
fault (target: ≤ + 5 deg/s), the time to rest (every |q̇| < 0.5 deg/s; target ≤ 0.5 s), the largest
excursion from the faulted pose, and whether ``~/clear_faults`` + ``~/start_torque_mode`` (and, for
a killed node, its restart) gave a graph whose commands the driver accepts again.
"""

from __future__ import annotations

import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kinova_safe_compliance.description import JOINT_NAMES
from kinova_safe_compliance.experiments.processes import free_udp_port
from kinova_safe_compliance.nodes.common import qos_for
from kinova_safe_compliance.timing_modes import mode_overrides
from kinova_safe_compliance.tools.bringup import GRAPH, _params_files

pytestmark = [pytest.mark.chaos, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
NS, STEP_NS = 1_000_000_000, 1_000_000
REST = math.radians(0.5)      # [rad/s] at rest
MARGIN = math.radians(5.0)    # [rad/s] above the speed at the fault
REST_TARGET_S = 0.5
SILENT_TIMEOUT_S = 0.005      # lockstep_timeout_s while a fault is injected
HEALTHY_TIMEOUT_S = 0.5
WAIT = 60.0


class Graph:
    """The four node processes, their logs, and a probe node that records states and status."""

    def __init__(self, spawn, context, tmp: Path):
        self.spawn, self.tmp = spawn, tmp
        port = free_udp_port()
        overrides = mode_overrides("lockstep")
        overrides["gen3_driver"].update({"ft_box.port": port, "lockstep_timeout_s": HEALTHY_TIMEOUT_S,
                                         "status_rate_hz": 100.0})
        overrides["wrench_publisher"]["sensor_port"] = port
        # The command path as in realtime: the controller takes the newest τ̂e and never waits for
        # the matching one, so a dead estimator shows what it does to the arm, not the pairing wait.
        overrides["qp_controller"]["sync_timeout_s"] = 0.0
        self._victim = None
        self.files = _params_files(GRAPH, ROOT / "config", overrides, tmp)
        self.procs, self.logs = {}, {}
        self.node = rclpy.create_node("chaos_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.status: dict = {}
        for name in ("wrench_publisher", "torque_estimator", "qp_controller"):
            self.start(name)
        self.spin_until(lambda: {"wrench_publisher", "torque_estimator", "qp_controller"}
                        <= set(self.node.get_node_names()), what="the nodes in the graph")
        # The probe subscribes only now: the driver's start gate counts the estimator and controller.
        node = self.node
        node.create_subscription(JointState, "/gen3/joint_states", self._on_state, qos_for("/gen3/joint_states"))
        node.create_subscription(DiagnosticStatus, "/gen3/status", self._on_status, qos_for("/gen3/status"))
        self.command_pub = node.create_publisher(JointState, "/gen3/joint_command", qos_for("/gen3/joint_command"))
        self.clients = {name: node.create_client(Trigger, f"/gen3_driver/{name}")
                        for name in ("start_torque_mode", "clear_faults")}
        self.param_client = node.create_client(SetParameters, "/gen3_driver/set_parameters")
        self.start("gen3_driver")
        self.spin_until(lambda: len(self.states) > 50, what="the driver's first states")

    # ---------------------------------------------------------------- processes
    def start(self, name: str) -> None:
        args = [sys.executable, "-m", f"kinova_safe_compliance.nodes.{name}", "--ros-args"]
        for path in self.files[name]:
            args += ["--params-file", path]
        log = self.tmp / f"{name}-{len(self.logs)}.log"
        with open(log, "w") as out:
            self.procs[name] = self.spawn(args, stdout=out)
        self.logs.setdefault(name, []).append(log)

    def signal(self, name: str, sig) -> None:
        os.killpg(self.procs[name].pid, sig)
        if sig == signal.SIGKILL:
            self.procs[name].wait(timeout=10)

    def log(self, name: str) -> str:
        return "".join(path.read_text() for path in self.logs[name])

    # ---------------------------------------------------------------- probe
    def _on_state(self, msg: JointState) -> None:
        k = (msg.header.stamp.sec * NS + msg.header.stamp.nanosec) // STEP_NS
        self.states[k] = (np.array(msg.position), np.array(msg.velocity))

    def _on_status(self, msg: DiagnosticStatus) -> None:
        self.status = {kv.key: kv.value for kv in msg.values}
        self.status["_message"] = msg.message

    @property
    def last(self) -> int:
        return max(self.states)

    def spin_until(self, condition, timeout=WAIT, what="condition") -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            dead = [n for n, p in self.procs.items() if p.poll() is not None and n != getattr(self, "_victim", None)]
            assert not dead, f"{dead} ended:\n" + "\n".join(self.log(n)[-3000:] for n in dead)
            assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
            self.executor.spin_once(timeout_sec=0.005)

    def run_for(self, steps: int) -> int:
        target = self.last + steps
        self.spin_until(lambda: self.last >= target, what=f"state {target}")
        return self.last

    def call(self, name: str) -> Trigger.Response:
        client = self.clients[name]
        self.spin_until(client.service_is_ready, what=f"service {name}")
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, what=f"service {name}")
        return future.result()

    def set_timeout(self, seconds: float) -> None:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=seconds)
        request = SetParameters.Request(parameters=[ParameterMsg(name="lockstep_timeout_s", value=value)])
        self.spin_until(self.param_client.service_is_ready, what="set_parameters")
        future = self.param_client.call_async(request)
        self.spin_until(future.done, what="set_parameters")
        assert future.result().results[0].successful

    def wait_status(self, condition, what: str) -> dict:
        self.status = {}
        self.spin_until(lambda: bool(self.status) and condition(self.status), what=what)
        return self.status

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def graph(spawn, rclpy_context, tmp_path):
    g = Graph(spawn, rclpy_context, tmp_path)
    yield g
    g.close()


def enter_torque_mode(graph) -> int:
    response = graph.call("start_torque_mode")
    assert response.success, response.message
    graph.wait_status(lambda v: v["_message"] == "SERVOING_LOW_LEVEL", "torque mode")
    return graph.run_for(300)


def fault_step(graph, after: int) -> int | None:
    """The step of the first fault logged after state ``after`` (from the driver's log line)."""
    for match in re.finditer(r"fault at t = ([0-9.]+) s: (.*?); the arm", graph.log("gen3_driver")):
        k = round(float(match.group(1)) * 1000)
        if k > after:
            return k
    return None


def reaction(graph, k_fault: int) -> dict:
    """Figures of the fault reaction from the recorded states (simulation time)."""
    steps = sorted(k for k in graph.states if k >= k_fault - 5)
    q = np.array([graph.states[k][0] for k in steps])
    v = np.array([graph.states[k][1] for k in steps])
    at = next(i for i, k in enumerate(steps) if k >= k_fault)  # the faulted state (or the next)
    after = v[at + 1:]
    moving = np.flatnonzero((np.abs(after) >= REST).any(axis=1))
    rest = at + 1 + (int(moving[-1]) + 1 if moving.size else 0)
    wrapped = (q[at:] - q[at] + np.pi) % (2 * np.pi) - np.pi
    return {"speed_at_fault": float(np.abs(v[at]).max()), "peak_after": float(np.abs(after).max()),
            "margin_ok": bool(np.all(np.abs(after).max(axis=0) <= np.abs(v[at]) + MARGIN)),
            "rest_s": (steps[min(rest, len(steps) - 1)] - k_fault) * 1e-3,
            "excursion_deg": float(np.degrees(np.abs(wrapped).max())), "samples": len(steps)}


def report_reaction(chaos_report, fault: str, r: dict) -> None:
    d = math.degrees
    chaos_report.add(fault, "largest joint speed after the fault vs at it",
                     f"{d(r['peak_after']):.2f} vs {d(r['speed_at_fault']):.2f} deg/s",
                     "<= at the fault + 5 deg/s (per joint)", r["margin_ok"])
    chaos_report.add(fault, "time to rest (every joint below 0.5 deg/s)", f"{r['rest_s']:.3f} s",
                     f"<= {REST_TARGET_S} s", r["rest_s"] <= REST_TARGET_S)
    chaos_report.add(fault, "largest excursion from the faulted pose", f"{r['excursion_deg']:.3f} deg",
                     "< 1 deg", r["excursion_deg"] < 1.0)


def wait_for_commands(graph, count: int = 20) -> None:
    """Until ``count`` more commands reached the driver (refused while IN_FAULT / SINGLE_LEVEL).

    start_torque_mode sends the first frame itself (position = measured), so it succeeds with
    no controller streaming; called before a restarted controller's subscription has matched
    (its node is in the graph ~1 s before), the watchdog then trips 20 steps later and none of
    the new controller's commands is ever accepted: the recovery failure of issue #15.
    """
    first = graph.wait_status(lambda v: True, "status")
    arrived = lambda v: (int(v["commands_rejected"]) + int(v["commands_accepted"])
                         >= int(first["commands_rejected"]) + int(first["commands_accepted"]) + count)
    graph.wait_status(arrived, "commands of the (restarted) controller")


def recover(graph, chaos_report, fault: str) -> None:
    """Once commands arrive: clear_faults, start_torque_mode, then 300 steps of accepted commands
    and no new fault."""
    graph.set_timeout(HEALTHY_TIMEOUT_S)
    wait_for_commands(graph)
    cleared = graph.call("clear_faults")
    ready = graph.wait_status(lambda v: v["_message"] == "SERVOING_READY", "SERVOING_READY")
    started = graph.call("start_torque_mode")
    status = graph.wait_status(lambda v: v["_message"] != "SERVOING_READY", "torque mode or a fault")
    accepted = int(status["commands_accepted"])
    graph.run_for(300)
    after = graph.wait_status(lambda v: True, "status")
    ok = (cleared.success and started.success and ready["fault_bank_a"] == ",".join(["0x0"] * 7)
          and after["_message"] == "SERVOING_LOW_LEVEL" and int(after["commands_accepted"]) >= accepted + 250)
    chaos_report.add(fault, "recovery: clear_faults, start_torque_mode, commands accepted",
                     f"{cleared.success}/{started.success}, "
                     f"{int(after['commands_accepted']) - accepted} accepted in 300 steps, {after['_message']}",
                     "both succeed, >= 250 accepted, SERVOING_LOW_LEVEL", ok)
    assert ok, (cleared.message, started.message, after)


def measure(graph, chaos_report, fault: str, k0: int) -> dict:
    graph.spin_until(lambda: fault_step(graph, k0) is not None, what="the fault")
    k_fault = fault_step(graph, k0)
    graph.spin_until(lambda: graph.last >= k_fault + 700, what="0.7 s after the fault")
    r = reaction(graph, k_fault)
    report_reaction(chaos_report, fault, r)
    return r


def assert_gentle(r: dict) -> None:
    assert r["margin_ok"], r
    assert r["rest_s"] <= REST_TARGET_S, r


@pytest.mark.timeout(300)
def test_controller_killed(graph, chaos_report):
    k0 = enter_torque_mode(graph)
    graph._victim = "qp_controller"
    graph.signal("qp_controller", signal.SIGKILL)
    graph.set_timeout(SILENT_TIMEOUT_S)
    r = measure(graph, chaos_report, "qp_controller SIGKILL", k0)
    assert "WATCHDOG_TRIGGERED on joint_1, joint_2" in graph.log("gen3_driver")
    graph.start("qp_controller")
    graph._victim = None
    graph.spin_until(lambda: "qp_controller" in graph.node.get_node_names(), what="the new controller")
    recover(graph, chaos_report, "qp_controller SIGKILL")
    assert_gentle(r)


@pytest.mark.timeout(300)
def test_controller_frozen_for_half_a_second(graph, chaos_report):
    k0 = enter_torque_mode(graph)
    graph.set_timeout(SILENT_TIMEOUT_S)
    graph.run_for(2)  # the driver takes a parameter change at its next step: the stop must come after it
    graph.signal("qp_controller", signal.SIGSTOP)
    stop = time.monotonic()
    graph.spin_until(lambda: time.monotonic() - stop > 0.5, what="0.5 s")
    graph.signal("qp_controller", signal.SIGCONT)
    r = measure(graph, chaos_report, "qp_controller SIGSTOP 0.5 s", k0)
    recover(graph, chaos_report, "qp_controller SIGSTOP 0.5 s")
    assert_gentle(r)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("victim", ["torque_estimator", "wrench_publisher"])
def test_an_upstream_node_killed(graph, chaos_report, victim):
    """Without τ̂e (or the wrench) the controller carries on with τ̂e = 0 (or the residual only):
    no fault is expected; the figures say how the arm took it, and the node's restart is checked."""
    k0 = enter_torque_mode(graph)
    graph._victim = victim
    graph.signal(victim, signal.SIGKILL)
    graph.set_timeout(SILENT_TIMEOUT_S)  # the lockstep waits for the dead node's stamps go quickly
    graph.run_for(700)
    steps = [k for k in sorted(graph.states) if k > k0]
    speed = max(float(np.abs(graph.states[k][1]).max()) for k in steps)
    k_fault = fault_step(graph, k0)
    fault = f"{victim} SIGKILL"
    chaos_report.add(fault, "fault latched in 0.7 s", "none" if k_fault is None else f"at t = {k_fault / 1e3:.3f} s",
                     "none (the controller carries on)", k_fault is None)
    chaos_report.add(fault, "largest joint speed in 0.7 s", f"{math.degrees(speed):.2f} deg/s", "< 5 deg/s",
                     speed < MARGIN)
    graph.start(victim)
    graph._victim = None
    graph.set_timeout(HEALTHY_TIMEOUT_S)
    graph.spin_until(lambda: victim in graph.node.get_node_names(), what=f"the new {victim}")
    if k_fault is not None:
        recover(graph, chaos_report, fault)
    status = graph.wait_status(lambda v: True, "status")
    accepted = int(status["commands_accepted"])
    graph.run_for(300)
    status = graph.wait_status(lambda v: True, "status")
    chaos_report.add(fault, "after the restart: commands accepted", f"{int(status['commands_accepted']) - accepted} "
                     f"in 300 steps, {status['_message']}", ">= 250, SERVOING_LOW_LEVEL",
                     int(status["commands_accepted"]) - accepted >= 250)
    assert k_fault is None and speed < MARGIN


@pytest.mark.timeout(300)
def test_commands_of_a_million_newton_metres(graph, chaos_report):
    """1e6 N.m on every joint with the measured position echoed, next to the controller: Kortex
    has no range check on torque_joint (§4, §7), the actuators saturate (39 / 9 N.m, clipped) and
    the arm runs away until MAXIMUM_VELOCITY trips; the fault stop then brakes it."""
    k0 = enter_torque_mode(graph)
    graph.signal("qp_controller", signal.SIGSTOP)  # the flood alone answers the states
    graph.set_timeout(SILENT_TIMEOUT_S)
    flood = threading.Event()

    def answer(msg):  # the flood answers every state first, so the driver steps on it
        if not flood.is_set():
            command = JointState(name=list(JOINT_NAMES), position=list(msg.position), effort=[1e6] * 7)
            command.header.stamp = msg.header.stamp
            graph.command_pub.publish(command)
    sub = graph.node.create_subscription(JointState, "/gen3/joint_states", answer, qos_for("/gen3/joint_states"))
    r = measure(graph, chaos_report, "1e6 N.m commands", k0)
    flood.set()
    graph.node.destroy_subscription(sub)
    graph.signal("qp_controller", signal.SIGCONT)
    log = graph.log("gen3_driver")
    chaos_report.add("1e6 N.m commands", "what stopped it", re.findall(r"fault at t = [0-9.]+ s: (.*?); the arm", log)[-1],
                     "MAXIMUM_VELOCITY (torque clipped to the motor limits)", "MAXIMUM_VELOCITY" in log)
    recover(graph, chaos_report, "1e6 N.m commands")
    assert_gentle(r)

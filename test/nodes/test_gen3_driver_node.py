"""The gen3_driver node on a live (in-process) ROS graph, and its executable.

Almost every test runs the node in lockstep inside the test process: a peer node answers each
/gen3/joint_states message with a /gen3/joint_command carrying the same header.stamp (that is how
the driver recognises the answer), so the driver takes exactly one step per answer and every run
sees the same messages in the same order. State k is the one stamped k ms; the answer to it is
applied over the step k -> k+1. Scenario requests (/sim/*) and services are issued while the
driver waits for the answer to a state, and the peer waits until the node has taken them, so
they too land between the same two steps in every run.

Expected values come from the package's own Pinocchio model (Gen3Dynamics), an independent path
from MuJoCo: gravity compensation, the payload's J_toolᵀ m (g − a_tool), the fault thresholds.
One test runs the installed executable as a subprocess (realtime mode, exit codes).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from kinova_safe_compliance.description import JOINT_NAMES, load_spec
from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.nodes.common import qos_for
from kinova_safe_compliance.nodes.gen3_driver import Gen3DriverNode
from kinova_safe_compliance.rdt import RdtClient

ROOT = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
STEP_NS = 1_000_000
G = np.array([0.0, 0.0, -9.81])  # gen3.xml <option gravity>, also Pinocchio's default
PAYLOAD = 1.25  # [kg] the paper's Table I weight
SPEC = load_spec()
V_MAX = np.radians(np.where(SPEC.large, 120.0, 200.0))  # UG85 MAXIMUM_VELOCITY error thresholds
FE = math.radians(5.0)  # UG85 FOLLOWING_ERROR threshold
WAIT = 10.0  # [s] bound on every wait for the graph


def lockstep(**params) -> dict:
    """Parameters of a lockstep driver without the UDP box (no port to collide on)."""
    base = {"clock_mode": "lockstep", "ft_box.enabled": False, "lockstep_timeout_s": 5.0,
            "status_rate_hz": 200.0, "lockstep_start_settle_s": 0.0}  # in-process: no late reader
    base.update(params)
    return base


def wrap(x):
    return np.pi - np.mod(np.pi - np.asarray(x), 2.0 * np.pi)


class Rig:
    """The driver under test and a peer that answers its states and records everything.

    ``controller(k, q, v, tau_measured)`` returns the effort for state k, or ``(position,
    effort)`` to override the echoed position; the peer answers states below ``stop_at`` only.
    """

    def __init__(self, context, params: dict, rdt: bool = False):
        # In-process rigs spin the standard executor; the FastLoop has its own tests (test_spin.py).
        overrides = [Parameter(name, value=value) for name, value in {"spin_mode": "executor", **params}.items()]
        self.node = Gen3DriverNode(context=context, parameter_overrides=overrides)
        self.peer = rclpy.create_node("gen3_driver_test_peer", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        peer = self.peer
        self.cmd_pub = peer.create_publisher(JointState, "/gen3/joint_command",
                                             qos_for("/gen3/joint_command"))
        self.payload_pub = peer.create_publisher(Float64, "/sim/payload", qos_for("/sim/payload"))
        self.wrench_pub = peer.create_publisher(WrenchStamped, "/sim/apply_wrench",
                                                qos_for("/sim/apply_wrench"))
        self.states: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.tau_e: dict[int, np.ndarray] = {}
        self.ft: dict[int, np.ndarray] = {}
        self.clock: list[int] = []
        self.status: list[tuple[float, dict]] = []  # (receive time, values incl. _level)
        self.sent: dict[int, np.ndarray] = {}  # effort sent in answer to state k
        self.records: dict[int, object] = {}  # RDT samples by the step of the state they came with
        self.controller = None
        self.stop_at = 0
        self.inject: dict[int, list[JointState]] = {}  # bad commands to send before answering k
        self.rdt = None
        self.closed = False
        subs = [
            peer.create_subscription(JointState, "/gen3/joint_states", self._on_state,
                                     qos_for("/gen3/joint_states")),
            peer.create_subscription(
                JointState, "/sim/external_torque",
                lambda m: self.tau_e.__setitem__(step_of(m), np.array(m.effort)),
                qos_for("/sim/external_torque")),
            peer.create_subscription(
                WrenchStamped, "/sim/ft_wrench",
                lambda m: self.ft.__setitem__(step_of(m), wrench_array(m)),
                qos_for("/sim/ft_wrench")),
            peer.create_subscription(Clock, "/clock", lambda m: self.clock.append(
                m.clock.sec * NS + m.clock.nanosec), qos_for("/clock")),
            peer.create_subscription(DiagnosticStatus, "/gen3/status", self._on_status,
                                     qos_for("/gen3/status")),
        ]
        self.clients = {name: peer.create_client(Trigger, f"/gen3_driver/{name}")
                        for name in ("start_torque_mode", "stop_torque_mode", "clear_faults")}
        if rdt:
            self.rdt = RdtClient("127.0.0.1", self.node.box.address[1])
            self.rdt.start()
        self.spin_until(lambda: self.cmd_pub.get_subscription_count() >= 1
                        and self.payload_pub.get_subscription_count() >= 1
                        and self.wrench_pub.get_subscription_count() >= 1
                        and all(s.get_publisher_count() >= 1 for s in subs[:2])
                        and all(c.service_is_ready() for c in self.clients.values())
                        and 0 in self.states, what="discovery and state 0")

    # ----------------------------------------------------------------- peer callbacks
    def _on_state(self, msg: JointState) -> None:
        k = step_of(msg)
        if k in self.states:  # state 0 is republished until the first answer
            return
        self.states[k] = (np.array(msg.position), np.array(msg.velocity), np.array(msg.effort))
        if self.rdt is not None:
            sample = self.rdt.drain()  # the record of step k left before its state
            if sample is not None:
                self.records[k] = sample
        if k < self.stop_at:
            self._answer(k)

    def _answer(self, k: int) -> None:
        for bad in self.inject.pop(k, []):  # each taken (spun, nested) before the good answer
            before = self.node.counters["malformed"]
            bad.header.stamp = stamp(k)
            self.cmd_pub.publish(bad)
            self.spin_until(lambda: self.node.counters["malformed"] > before,
                            what=f"rejection of a bad command at state {k}")
        if self.controller is None:
            return
        q, v, tau = self.states[k]
        out = self.controller(k, q, v, tau)
        if out is None:
            return
        position, effort = out if isinstance(out, tuple) else (q, out)
        self.sent[k] = np.array(effort, dtype=float)
        self.cmd_pub.publish(command(k, position, effort))

    def _on_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        values["_level"], values["_message"] = msg.level, msg.message
        self.status.append((time.monotonic(), values))

    # ------------------------------------------------------------------------ driving
    @property
    def last(self) -> int:
        return max(self.states)

    def spin_until(self, condition, timeout=WAIT, what="condition"):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.005)

    def run(self, steps: int, controller=None, timeout=None) -> int:
        """Answer the pending state and the next ones until ``steps`` more states arrived;
        returns the index of the newest state, which stays unanswered."""
        if controller is not None:
            self.controller = controller
        start = self.last
        self.stop_at = start + steps
        if start < self.stop_at:
            self._answer(start)
        self.spin_until(lambda: self.last >= self.stop_at and self.last in self.tau_e
                        and self.last in self.ft, timeout=timeout or 10.0 + steps * 0.01,
                        what=f"state {self.stop_at} and its ground truth")
        return self.last

    def call(self, name: str) -> Trigger.Response:
        future = self.clients[name].call_async(Trigger.Request())
        self.spin_until(future.done, what=f"service {name}")
        return future.result()

    def publish_payload(self, mass: float) -> None:
        self.payload_pub.publish(Float64(data=float(mass)))
        state = "attached" if mass > 0 else "free"
        self.spin_until(lambda: self.node.sim.payload_state == state, what="the payload request")

    def apply_wrench(self, body: str, force, torque=(0.0, 0.0, 0.0), duration=0.0) -> None:
        msg = WrenchStamped()
        msg.header.frame_id = body
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(duration * NS), NS)
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = (float(x) for x in force)
        m.x, m.y, m.z = (float(x) for x in torque)
        self.wrench_pub.publish(msg)
        self.spin_until(lambda: self.node.sim.scenario.has_wrenches, what="the wrench request")

    def set_timeout(self, seconds: float) -> None:
        result = self.node.set_parameters([Parameter("lockstep_timeout_s", value=seconds)])[0]
        assert result.successful, result.reason

    def quiesce(self) -> None:
        """Back to a long lockstep timeout: the driver then waits for the newest state's answer
        (returns once the peer has that state)."""
        self.set_timeout(5.0)
        self.wait_status(lambda v: sim_step(v) == self.last, what="the driver to wait")

    def wait_status(self, condition, timeout=5.0, what="status") -> dict:
        """The first /gen3/status values from now on that satisfy ``condition``."""
        start = len(self.status)
        found = []

        def check():
            for _, values in self.status[start:]:
                if condition(values):
                    found.append(values)
                    return True
            return False

        self.spin_until(check, timeout=timeout, what=what)
        return found[0]

    def arrays(self, field: int, steps) -> np.ndarray:
        return np.array([self.states[k][field] for k in steps])

    def close(self):
        if self.closed:
            return
        self.closed = True
        if self.rdt is not None:
            self.rdt.close()
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


def step_of(msg) -> int:
    ns = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
    assert ns % STEP_NS == 0, f"lockstep stamps are whole milliseconds, got {ns} ns"
    return ns // STEP_NS


def stamp(k: int) -> Time:
    return Time(sec=(k * STEP_NS) // NS, nanosec=(k * STEP_NS) % NS)


def command(k, position, effort, names=JOINT_NAMES) -> JointState:
    msg = JointState(name=list(names), position=[float(x) for x in position],
                     effort=[float(x) for x in effort])
    msg.header.stamp = stamp(k)
    return msg


def wrench_array(msg) -> np.ndarray:
    f, m = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


def bits(values: dict) -> list[int]:
    return [int(x, 16) for x in values["fault_bank_a"].split(",")]


def sim_step(values: dict) -> int:
    return round(float(values["sim_time"]) * 1000)


@pytest.fixture(scope="module")
def dyn():
    return Gen3Dynamics()


def gravity(dyn, extra=None):
    """A controller sending τ = g(q) (+ extra) with position = measured."""
    extra = np.zeros(7) if extra is None else np.asarray(extra, dtype=float)

    def control(k, q, v, tau):
        return dyn.compute(q, np.zeros(7)).g + extra
    return control


@pytest.fixture
def make_rig(rclpy_context):
    rigs = []

    def make(rdt=False, **params):
        for rig in rigs:  # one driver on the graph at a time: they share every name
            rig.close()
        rig = Rig(rclpy_context, lockstep(**params), rdt=rdt)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


def start_torque(rig):
    response = rig.call("start_torque_mode")
    assert response.success, response.message
    return response


# --------------------------------------------------------------------------- lockstep
def compliant(dyn, payload=0.0, damping=1.0, extra=None):
    """τ = g(q) − J_toolᵀ m g⃗ − D q̇ (+ extra): nominal model, a known payload, damping."""
    extra = np.zeros(7) if extra is None else np.asarray(extra, dtype=float)

    def control(k, q, v, tau):
        g = dyn.compute(q, np.zeros(7)).g
        J = dyn.frame_jacobian("tool")[:3]
        return g - payload * J.T @ G - damping * v + extra
    return control


def determinism_scenario(rig, dyn):
    """2 s, reality gap on: torque mode under the nominal model's gravity compensation (which
    the simulated mass error, friction and sensor bias make imperfect) with some damping, a
    1.25 kg payload at 0.5 s (compensated), a 0.2 s push on the forearm at 1.0 s, 1 N.m more on
    joint_7 from 1.5 s."""
    start_torque(rig)
    rig.run(500, compliant(dyn))
    rig.publish_payload(PAYLOAD)
    rig.run(500, compliant(dyn, PAYLOAD))
    rig.apply_wrench("forearm_link", (5.0, -3.0, 2.0), duration=0.2)
    rig.run(500)
    rig.run(500, compliant(dyn, PAYLOAD, extra=[0, 0, 0, 0, 0, 0, 1.0]))
    assert rig.last == 2000
    steps = range(2001)
    return {"position": rig.arrays(0, steps), "velocity": rig.arrays(1, steps),
            "effort": rig.arrays(2, steps),
            "tau_e": np.array([rig.tau_e[k] for k in range(1, 2001)]),
            "ft": np.array([rig.ft[k] for k in range(1, 2001)]),
            "counters": dict(rig.node.counters),
            "faults": rig.node.sim.kortex_status().fault_bank_a}


def test_lockstep_runs_are_identical_bit_for_bit(rclpy_context, dyn):
    runs = []
    for _ in range(2):
        rig = Rig(rclpy_context, lockstep(reality_gap=True, seed=7))
        try:
            runs.append(determinism_scenario(rig, dyn))
            clock = set(rig.clock)
        finally:
            rig.close()
    a, b = runs
    for key in ("position", "velocity", "effort", "tau_e", "ft"):
        assert np.array_equal(a[key], b[key]), key
    assert a["counters"] == b["counters"]
    assert a["counters"]["steps"] == 2000 and a["counters"]["missed_ticks"] == 0
    assert a["counters"]["late"] == 0 and a["counters"]["malformed"] == 0
    assert a["faults"] == (0,) * 7  # the scenario stays in torque mode: not trivially static
    # ...and it is not trivial: the arm moved, the readings are noisy, the payload shows.
    assert np.ptp(a["position"], axis=0).max() > 1e-3
    assert np.std(np.diff(a["effort"][:400, 6])) > 1e-3  # sensor noise on joint 7
    assert np.abs(a["tau_e"][600]).max() > 1.0 and np.abs(a["tau_e"][400]).max() < 1e-9
    # /clock carries the state stamps (simulation time), nothing else
    assert clock and clock <= {k * STEP_NS for k in range(2001)}
    assert len(clock) > 1000


def test_state_0_waits_until_the_start_gate_has_held_for_the_settle_time(rclpy_context):
    params = lockstep(lockstep_start_settle_s=0.3, spin_mode="executor")
    driver = Gen3DriverNode(context=rclpy_context,
                            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    probe = rclpy.create_node("gen3_driver_gate_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    try:
        executor.add_node(driver)
        executor.add_node(probe)
        first = []
        created = time.monotonic()  # no match, so no gate, before the subscription exists
        probe.create_subscription(JointState, "/gen3/joint_states", lambda m: first.append(time.monotonic()),
                                  qos_for("/gen3/joint_states"))
        deadline = created + WAIT
        while not first and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.001)
        assert first, "no state 0"
        assert first[0] - created >= 0.3  # held for the settle time (a lower bound: load only adds)
    finally:
        executor.shutdown()
        probe.destroy_node()
        driver.destroy_node()


def test_a_recorder_behind_holds_the_answered_step_until_it_reports_or_leaves(make_rig, dyn):
    """lockstep_recorder_lag_s 10 ms: before any report the recorder counts as behind from before
    state 0, so the answered state 10 is held; a malformed report is rejected and holds on; a
    report of 5 ms releases the graph until state 16; the recorder leaving releases it for good."""
    rig = make_rig(reality_gap=False, lockstep_recorder_lag_s=0.01)
    recorder = rig.peer.create_publisher(Clock, "/bag_record/progress", qos_for("/bag_record/progress"))
    rig.spin_until(lambda: rig.node._sub_progress.get_publisher_count() >= 1, what="the recorder's match")
    rig.controller, rig.stop_at = gravity(dyn), 40  # refused outside torque mode, but each one steps

    def held_at(k: int, holds: int) -> None:
        rig.spin_until(lambda: rig.node.counters["recorder_holds"] == holds, what=f"hold {holds}")
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:  # 0.2 s of wall time: nothing steps while held
            rig.executor.spin_once(timeout_sec=0.005)
        assert rig.last == k and rig.node.counters["steps"] == k

    rig._answer(rig.last)
    held_at(10, holds=1)
    recorder.publish(b"\x00\x01\x00\x00\x05")  # 5 bytes: no stamp
    rig.spin_until(lambda: rig.node.rejections.total("/bag_record/progress") == 1, what="the rejection")
    held_at(10, holds=1)
    recorder.publish(Clock(clock=stamp(5)))
    held_at(16, holds=2)  # 16 ms - 5 ms > 10 ms
    rig.peer.destroy_publisher(recorder)
    rig.spin_until(lambda: rig.last == 40, what="the run without its recorder")
    assert rig.node.counters["recorder_holds"] == 2 and rig.node.counters["missed_ticks"] == 0


def test_another_seed_gives_another_run(make_rig):
    first = make_rig(reality_gap=True, seed=7).states[0][2]
    other = make_rig(reality_gap=True, seed=8).states[0][2]
    assert not np.array_equal(first, other)  # per-joint bias and noise are drawn from the seed


# ------------------------------------------------------------------- torque mode, payload
def test_gravity_compensation_holds_and_an_ignored_payload_falls(make_rig, dyn):
    rig = make_rig(reality_gap=False)
    assert "at the first cyclic command" in start_torque(rig).message
    low = rig.wait_status(lambda v: v["servoing_mode"] == "LOW_LEVEL", what="LOW_LEVEL servoing")
    assert low["control_modes"] == ",".join(["POSITION"] * 7)  # TORQUE comes with the first command
    rig.run(1, gravity(dyn))
    status = rig.wait_status(lambda v: v["_level"] == DiagnosticStatus.OK, what="torque mode")
    assert status["_message"] == "SERVOING_LOW_LEVEL"
    assert status["control_modes"] == ",".join(["TORQUE"] * 7)

    # 2 s of τ = g(q) from the nominal model: the flange stays put.
    end = rig.run(2000, gravity(dyn))
    flange = []
    for k in range(end + 1):
        dyn.compute(rig.states[k][0], np.zeros(7))
        flange.append(dyn.frame_pose("flange")[:3, 3])
    drift = np.linalg.norm(np.array(flange) - flange[0], axis=1).max()
    assert drift < 1e-3  # the acceptance criterion
    assert drift < 1e-9  # in fact exact: nominal model = simulated model with the gap off
    assert all(not rig.tau_e[k].any() for k in range(1, end + 1))

    # A 1.25 kg point mass at payload_site (= tool) that the command ignores.
    attach = rig.last
    rig.publish_payload(PAYLOAD)
    end = rig.run(60)  # joint_6 then turns at ~80 deg/s, well below its 200 deg/s limit
    first = attach + 1
    errors = []
    for k in range(first, end + 1):
        q, v, _ = rig.states[k]
        expected, static = payload_torque(dyn, q, v, rig.sent[k - 1])
        errors.append(np.abs(rig.tau_e[k] - expected).max())
        if k == first:
            first_static = static
    assert max(errors) < 1e-6  # τe = J_toolᵀ m (g − a_tool) at every step, the first included
    # At the first step after attaching the arm is still at rest (q̇ = q̈·dt ≈ 0) but already
    # accelerating: τe is the weight minus the payload's inertial force, not the weight alone.
    assert np.abs(rig.tau_e[first] - first_static).max() > 1.0
    dyn.compute(rig.states[attach][0], np.zeros(7))
    tool_before = dyn.frame_pose("tool")[:3, 3]
    dyn.compute(rig.states[end][0], np.zeros(7))
    assert np.linalg.norm(dyn.frame_pose("tool")[:3, 3] - tool_before) > 5e-3  # it moves

    # Now the command compensates the payload and brakes (q̈ = −50 q̇): at rest, τe is
    # J_toolᵀ·(m g⃗) itself.
    end = rig.run(600, brake_with_payload(dyn))
    q, v, _ = rig.states[end]
    assert np.abs(v).max() < 1e-9
    dyn.compute(q, np.zeros(7))
    weight = dyn.frame_jacobian("tool")[:3].T @ (PAYLOAD * G)
    assert np.abs(rig.tau_e[end] - weight).max() < 1e-6
    status = rig.wait_status(lambda v: sim_step(v) == end)
    assert status["_level"] == DiagnosticStatus.OK and bits(status) == [0] * 7


def brake_with_payload(dyn, rate=50.0):
    """τ = g_aug(q) + C q̇ − rate·M_aug q̇ for the arm carrying the payload at the tool."""
    def control(k, q, v, tau):
        terms = dyn.compute(q, v)
        J = dyn.frame_jacobian("tool")[:3]
        M = terms.M_motor + PAYLOAD * J.T @ J
        return terms.g - PAYLOAD * J.T @ G + terms.Cv - rate * M @ v
    return control


def payload_torque(dyn, q, v, tau):
    """τe of a point mass m rigidly at the tool origin, and its static part J_lᵀ m g.

    The arm + point mass dynamics (motor side, no friction, reality gap off):
    (M_motor + m J_lᵀJ_l) q̈ = τ − C q̇ − g + m J_lᵀ (g⃗ − J̇_l q̇),
    τe = m J_lᵀ (g⃗ − a_tool), a_tool = J_l q̈ + J̇_l q̇ (J_l: linear rows of the tool Jacobian,
    world axes; C q̇ and g of the bare arm, which is what the simulation's τe excludes).
    """
    terms = dyn.compute(q, v)
    J = dyn.frame_jacobian("tool")[:3]
    Jdv = dyn.frame_jacobian_dot_v("tool")[:3]
    qdd = np.linalg.solve(terms.M_motor + PAYLOAD * J.T @ J,
                          tau - terms.Cv - terms.g + PAYLOAD * J.T @ (G - Jdv))
    return PAYLOAD * J.T @ (G - J @ qdd - Jdv), PAYLOAD * J.T @ G


# ------------------------------------------------------------------------ commands stop
@pytest.mark.parametrize("path", ["watchdog", "following_error"])
def test_commands_stop_in_torque_mode_then_recover(make_rig, dyn, path):
    """The peer stops answering: the driver steps every lockstep_timeout_s without a command.
    Kortex (sim/kortex.py): the last torque is held and the echoed position goes stale; a joint
    that moves > 5 deg trips FOLLOWING_ERROR, else WATCHDOG_TRIGGERED is raised in the state of
    the N-th silent step, N = watchdog_timeout / dt; the actuators then hold where the arm was at
    the fault (the fault stop), not the stale commanded position."""
    rig = make_rig(reality_gap=False, **{"kortex.watchdog_timeout": 0.1})
    start_torque(rig)
    rig.run(100, gravity(dyn))
    # The last command: gravity only (the arm stays still), or 0.5 N.m more on joint_7.
    extra = np.zeros(7) if path == "watchdog" else np.array([0, 0, 0, 0, 0, 0, 0.5])
    k0 = rig.run(1, gravity(dyn, extra))  # state k0 is never answered
    q_cmd = rig.states[k0 - 1][0]  # the position echoed by the last accepted command
    rig.stop_at = 0  # silence
    rig.set_timeout(0.002)
    rig.spin_until(lambda: rig.last >= k0 + 400, what="silent steps")
    rig.quiesce()
    assert rig.node.counters["missed_ticks"] >= 400

    if path == "watchdog":  # the 100th silent step (watchdog_timeout / dt) returns the fault
        fault_step, expected_bits = k0 + 100, [0x800000] * 7
    else:
        moved = [k for k in range(k0, rig.last + 1)
                 if abs(wrap(rig.states[k][0][6] - q_cmd[6])) > FE]
        fault_step, expected_bits = moved[0], [0] * 6 + [0x1]
        assert fault_step < k0 + 100  # before the watchdog would have fired
        before = rig.states[fault_step - 1][0]
        assert np.abs(wrap(before - q_cmd)).max() <= FE
    for _, values in rig.status:
        step = sim_step(values)
        if step < fault_step:
            assert values["_level"] != DiagnosticStatus.ERROR, step
        else:
            assert values["_level"] == DiagnosticStatus.ERROR, step
            assert values["_message"] == "IN_FAULT" and bits(values) == expected_bits
            assert values["control_modes"] == ",".join(["POSITION"] * 7)
    seen = [sim_step(v) for _, v in rig.status]
    assert any(k0 < step < fault_step for step in seen)  # silent, not yet in fault...
    assert any(step >= fault_step for step in seen)  # ...then in fault from fault_step on
    # Held where it was at the fault, at rest, 0.3 s after it.
    q_fault = rig.states[fault_step][0]
    for k in range(fault_step + 300, rig.last + 1):
        q, v, _ = rig.states[k]
        assert np.abs(wrap(q - q_fault)).max() < math.radians(0.05), k
        assert np.abs(v).max() < math.radians(0.5), k

    # Recovery: clear_faults, then start_torque_mode, and the arm is compliant again.
    assert not rig.call("start_torque_mode").success  # still in fault
    cleared = rig.call("clear_faults")
    assert cleared.success, cleared.message
    ready = rig.wait_status(lambda v: v["_message"] == "SERVOING_READY")
    assert ready["_level"] == DiagnosticStatus.WARN and bits(ready) == [0] * 7
    start_torque(rig)
    end = rig.run(200, gravity(dyn))
    status = rig.wait_status(lambda v: sim_step(v) == end)
    assert status["_level"] == DiagnosticStatus.OK and status["_message"] == "SERVOING_LOW_LEVEL"
    assert int(status["fault_count"]) == 1
    q_resume = rig.states[end - 200][0]
    assert np.abs(wrap(rig.states[end][0] - q_resume)).max() < 1e-6  # compensated, holds


# ------------------------------------------------------------------------------ faults
def test_following_error_fault(make_rig, dyn):
    """Torque on joint_7 while the echoed position stays at the start: > 5 deg trips."""
    rig = make_rig(reality_gap=False)
    start_torque(rig)
    q0 = rig.states[0][0].copy()
    push = np.array([0, 0, 0, 0, 0, 0, 0.5])
    end = rig.run(150, lambda k, q, v, tau: (q0, dyn.compute(q, np.zeros(7)).g + push))
    error = np.array([abs(wrap(rig.states[k][0][6] - q0[6])) for k in range(end + 1)])
    fault_step = int(np.argmax(error > FE))
    assert 10 < fault_step < end
    speed = max(abs(rig.states[k][1][6]) for k in range(fault_step + 1))
    assert speed < V_MAX[6]  # nothing else could have tripped
    status = rig.wait_status(lambda v: v["_message"] == "IN_FAULT")
    assert sim_step(status) >= fault_step and status["_level"] == DiagnosticStatus.ERROR
    assert bits(status) == [0] * 6 + [0x1]
    assert status["faults"] == "FOLLOWING_ERROR on joint_7"
    # the fault stop holds joint_7 where it was at the fault, not back at the stale command (q0)
    end = rig.run(400)
    assert abs(wrap(rig.states[end][0][6] - rig.states[fault_step][0][6])) < math.radians(0.05)
    assert abs(wrap(rig.states[end][0][6] - q0[6])) > FE


def test_velocity_fault(make_rig, dyn):
    """3 N.m beyond gravity on joint_7, position echoed: joint_7 passes 200 deg/s."""
    rig = make_rig(reality_gap=False)
    start_torque(rig)
    end = rig.run(60, gravity(dyn, [0, 0, 0, 0, 0, 0, 3.0]))
    speed = np.array([abs(rig.states[k][1][6]) for k in range(end + 1)])
    fault_step = int(np.argmax(speed > V_MAX[6]))
    assert fault_step > 5
    assert all(np.all(np.abs(rig.states[k][1]) <= V_MAX) for k in range(fault_step))
    status = rig.wait_status(lambda v: v["_message"] == "IN_FAULT")
    assert sim_step(status) >= fault_step
    assert bits(status) == [0] * 6 + [0x2] and "MAXIMUM_VELOCITY" in status["faults"]


@pytest.mark.parametrize("case", ["threshold_104.5_51.3_shock", "lowered_threshold_push"])
def test_torque_reading_fault(make_rig, dyn, case):
    """The torque sensor reading passes its threshold under /sim/apply_wrench.

    UG85 thresholds (104.5 / 51.3 N.m) are beyond what the motors can apply (39 / 9 N.m): a
    reading that high needs a shock. A 60 N.m moment about joint_7's axis on bracelet_link for
    5 ms: the reading ≈ −A q̈ jumps past 51.3 N.m within one step, and so does the speed, so
    both bits are set. With the large actuators' threshold lowered to 14 N.m, a steady 10 N push
    on the tool of the arm held in position (joint_2 reads 10.3 N.m at rest, +5.4 N.m from the
    push) trips MAXIMUM_TORQUE on joint_2 alone, at a few deg/s.
    """
    if case.startswith("threshold"):
        rig = make_rig(reality_gap=False)
        rig.run(1, lambda k, q, v, tau: np.zeros(7))  # position hold (commands rejected)
        dyn.compute(rig.states[rig.last][0], np.zeros(7))
        axis = dyn.frame_jacobian("bracelet_link")[3:, 6]
        rig.apply_wrench("bracelet_link", (0, 0, 0), 60.0 * axis, duration=0.005)
        joint, limit, expected = 6, 51.3, [0] * 6 + [0x22]
    else:
        rig = make_rig(reality_gap=False, **{"kortex.max_torque_large": 14.0})
        rig.run(300, lambda k, q, v, tau: np.zeros(7))  # settle in position hold
        assert np.abs(rig.states[rig.last][2][1]) < 14.0
        rig.apply_wrench("tool", (0, 0, -10.0), duration=0.2)
        joint, limit, expected = 1, 14.0, [0, 0x20, 0, 0, 0, 0, 0]
    start = rig.last
    end = rig.run(50)
    readings = np.array([abs(rig.states[k][2][joint]) for k in range(start, end + 1)])
    fault_step = start + int(np.argmax(readings > limit))
    assert fault_step > start
    status = rig.wait_status(lambda v: v["_message"] == "IN_FAULT")
    assert sim_step(status) >= fault_step and status["_level"] == DiagnosticStatus.ERROR
    assert bits(status) == expected and "MAXIMUM_TORQUE" in status["faults"]
    if case.startswith("lowered"):
        speed = max(np.abs(rig.states[k][1]).max() for k in range(start, fault_step + 1))
        assert speed < math.radians(20.0)  # a push on a held arm, not a shock


# ------------------------------------------------------------------------- bad commands
def bad_commands(q, effort):
    """One of each kind of malformed command (the stamp is set when sent)."""
    names = list(JOINT_NAMES)
    nan, inf = list(effort), list(q)
    nan[3], inf[5] = math.nan, math.inf
    neg_inf = list(effort)
    neg_inf[0] = -math.inf
    return {
        "wrong names": JointState(name=[f"j{i}" for i in range(1, 8)], position=list(q),
                                  effort=list(effort)),
        "wrong order": JointState(name=names[::-1], position=list(q)[::-1],
                                  effort=list(effort)[::-1]),
        "missing joint": JointState(name=names[:6], position=list(q)[:6], effort=list(effort)[:6]),
        "effort too short": JointState(name=names, position=list(q), effort=list(effort)[:6]),
        "position too long": JointState(name=names, position=list(q) + [0.0], effort=list(effort)),
        "no position": JointState(name=names, effort=list(effort)),
        "NaN effort": JointState(name=names, position=list(q), effort=nan),
        "inf position": JointState(name=names, position=inf, effort=list(effort)),
        "-inf effort": JointState(name=names, position=list(q), effort=neg_inf),
    }


def bad_command_run(rig, dyn, inject: bool):
    start_torque(rig)
    control = gravity(dyn)
    rig.controller = control
    kinds = bad_commands(rig.states[0][0], control(0, *rig.states[0]))
    if inject:  # one kind every 20 steps, each sent just before the good answer
        for i, msg in enumerate(kinds.values()):
            rig.inject[20 * (i + 1)] = [msg]
    end = rig.run(20 * len(kinds) + 20)
    return kinds, np.array([np.concatenate(rig.states[k]) for k in range(end + 1)])


def test_bad_commands_are_rejected_counted_and_change_nothing(make_rig, dyn):
    reference = make_rig(reality_gap=True, seed=3)
    _, clean = bad_command_run(reference, dyn, inject=False)
    clean_status = reference.wait_status(lambda v: sim_step(v) == reference.last)
    assert clean_status["malformed"] == "0"
    rig = make_rig(reality_gap=True, seed=3)  # closes the reference driver
    kinds, dirty = bad_command_run(rig, dyn, inject=True)
    assert not rig.inject  # every one was sent, and each was counted (Rig._answer waits)
    assert np.array_equal(clean, dirty)  # the arm is unaffected, bit for bit
    status = rig.wait_status(lambda v: sim_step(v) == rig.last)
    assert int(status["malformed"]) == len(kinds) == 9
    assert status["commands_accepted"] == str(rig.last) and status["late"] == "0"
    assert status["_level"] == DiagnosticStatus.OK  # rejected commands fault nothing


def test_commands_outside_low_level_are_refused_by_kortex(make_rig):
    rig = make_rig(reality_gap=False)
    q0 = rig.states[0][0]
    end = rig.run(20, lambda k, q, v, tau: (q0 + 0.2, np.full(7, 5.0)))  # would move the arm
    status = rig.wait_status(lambda v: sim_step(v) == end)
    assert status["commands_rejected"] == "20" and status["commands_accepted"] == "0"
    assert status["last_error"].startswith("WRONG_SERVOING_MODE")
    assert np.abs(wrap(rig.states[end][0] - q0)).max() < math.radians(0.1)  # still holding


# ---------------------------------------------------------------------------- services
def test_service_preconditions_fail_with_the_kortex_error_name(make_rig, dyn):
    rig = make_rig(reality_gap=False)
    assert rig.call("clear_faults").success  # nothing to clear is not an error
    assert rig.call("stop_torque_mode").success  # already single level, position

    start_torque(rig)
    rig.run(10, gravity(dyn))
    # A tick without a command: no current position command to switch on.
    rig.set_timeout(0.002)
    rig.spin_until(lambda: rig.node.counters["missed_ticks"] >= 1)
    rig.quiesce()
    for name in ("stop_torque_mode", "start_torque_mode"):
        response = rig.call(name)
        assert not response.success
        assert response.message.startswith("CONTROL_WRONG_STARTING_POINT: no current position")
    # A current command whose echoed position is 1 deg off on joint_3 (warning band < 5 deg).

    def off(k, q, v, tau):
        return q + np.radians([0, 0, 1.0, 0, 0, 0, 0]), dyn.compute(q, np.zeros(7)).g
    rig.run(1, off)
    response = rig.call("stop_torque_mode")
    assert not response.success and response.message.startswith("CONTROL_WRONG_STARTING_POINT")
    assert "joint_3" in response.message and "1.000 deg" in response.message
    rig.run(1, gravity(dyn))
    response = rig.call("stop_torque_mode")
    assert response.success, response.message

    # In fault: start_torque_mode refuses until clear_faults.
    start_torque(rig)
    rig.run(60, gravity(dyn, [0, 0, 0, 0, 0, 0, 3.0]))  # velocity fault
    rig.wait_status(lambda v: v["_message"] == "IN_FAULT")
    response = rig.call("start_torque_mode")
    assert not response.success and response.message.startswith("ROBOT_IN_FAULT")
    assert rig.call("clear_faults").success
    start_torque(rig)


# ----------------------------------------------------------------------------- RDT box
def test_rdt_box_streams_one_record_per_step_with_the_true_wrench(make_rig, dyn):
    rig = make_rig(rdt=True, reality_gap=False, **{"ft_box.enabled": True, "ft_box.port": 0})
    assert rig.node.box.address[1] != 49152
    start_torque(rig)
    rig.run(50, gravity(dyn))
    rig.publish_payload(PAYLOAD)  # a wrench that changes every step as the arm falls
    end = rig.run(100)
    quantum = 1.0 / 1e6  # ft_box.counts_per_force = counts_per_torque = 1e6 counts per unit
    assert sorted(rig.records) == list(range(end + 1))  # one record with every state
    copies = rig.records[1].rdt_sequence - 2  # of state 0's record, while it waited for its answer
    for k in range(end + 1):
        sample = rig.records[k]
        assert sample.ft_sequence == 7 * k
        assert sample.rdt_sequence == (k + 1 + copies if k > 0 else 1)
        if k > 0:
            assert np.abs(sample.wrench - rig.ft[k]).max() <= quantum / 2 + 1e-12
    assert np.abs(rig.ft[50]).max() < 1e-9 and np.linalg.norm(rig.ft[end][:3]) > 3.0  # payload
    counters = rig.rdt.counters
    assert counters.lost == 0 and counters.out_of_order == 0
    status = rig.wait_status(lambda v: sim_step(v) == end)
    assert status["ft_box_records_sent"] == str(end + 1 + copies)


def test_state_0_is_republished_with_the_same_rdt_record_until_answered(make_rig, dyn):
    rig = make_rig(rdt=True, reality_gap=False, **{"ft_box.enabled": True, "ft_box.port": 0})
    first, copies = rig.records[0], []  # the rig does not answer state 0 yet
    rig.spin_until(lambda: (copies.extend(rig.rdt.drain_all()), len(copies) >= 3)[1], what="three copies")
    assert [c.rdt_sequence for c in copies] == list(range(first.rdt_sequence + 1, first.rdt_sequence + 1 + len(copies)))
    assert all(c.ft_sequence == 0 and c.wrench.tobytes() == first.wrench.tobytes() and c.status == first.status
               for c in copies)  # the same sample: whichever copy a subscriber gets, it pairs the same
    assert rig.rdt.counters.lost == 0 and rig.rdt.counters.out_of_order == 0
    rig.run(3, gravity(dyn))
    assert [rig.records[k].ft_sequence for k in (1, 2, 3)] == [7, 14, 21]
    assert rig.records[1].rdt_sequence >= first.rdt_sequence + 1 + len(copies)
    rig.rdt.drain_all()
    later = time.monotonic() + 0.3  # three republish periods: state 0 was answered, no more copies
    rig.spin_until(lambda: time.monotonic() > later)
    assert rig.rdt.drain_all() == [] and rig.rdt.counters.records == len(copies) + 4


def test_gravity_in_the_sensor_frame_is_published_only_while_subscribed(make_rig, dyn):
    rig = make_rig(reality_gap=True)  # measured angles (encoder steps) differ from the true ones
    received = {}  # step -> (frame_id, gravity [m/s^2])
    rig.run(3, gravity(dyn))
    assert rig.node._gravity._dynamics is None  # nobody listened: the model was never built
    sub = rig.peer.create_subscription(
        Vector3Stamped, "/ft_sensor/gravity",
        lambda m: received.__setitem__(step_of(m), (m.header.frame_id, [m.vector.x, m.vector.y, m.vector.z])),
        qos_for("/ft_sensor/gravity"))
    rig.spin_until(lambda: rig.node._pub_gravity.get_subscription_count() == 1, what="the gravity reader")
    last = rig.run(5)
    rig.spin_until(lambda: last in received, what="the gravity of the newest state")
    assert len(received) >= 5
    for k, (frame, vector) in received.items():
        dyn.compute(rig.states[k][0], np.zeros(7))  # the published angles, as the wrench publisher did
        assert frame == "ft_frame"
        assert np.allclose(vector, dyn.frame_pose("ft_frame")[:3, :3].T @ G, rtol=0.0, atol=1e-12)
    rig.peer.destroy_subscription(sub)
    rig.spin_until(lambda: rig.node._pub_gravity.get_subscription_count() == 0, what="the reader to go")
    before = len(received)
    rig.run(3)
    assert len(received) == before


# ------------------------------------------------------------------------- the executable
@pytest.mark.stress
def test_executable_publishes_and_exits_cleanly(spawn, rclpy_context):
    def driver(*params):
        args = ["--ros-args", "--params-file", str(ROOT / "config" / "gen3_driver.yaml")]
        for param in params:
            args += ["-p", param]
        return spawn([str(ROOT / ".venv" / "bin" / "gen3_driver"), *args])

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:  # a port someone holds
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        reasons = {"seed": driver("ft_box.port:=0", "seed:=-1"),
                   "clock_mode": driver("ft_box.port:=0", "clock_mode:=fast"),
                   "cannot bind the simulated F/T box": driver(f"ft_box.port:={port}")}
        for needle, proc in reasons.items():  # refused at start: exit 1, one line, no traceback
            out, _ = proc.communicate(timeout=30)
            assert proc.returncode == 1, out
            lines = [line for line in out.splitlines() if line.strip()]
            assert len(lines) == 1 and "cannot start" in lines[0] and needle in lines[0], out

    proc = driver("ft_box.port:=0")
    node = rclpy.create_node("gen3_driver_exe_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    stamps = []

    def keep(msg):
        stamps.append(msg.header.stamp.sec * NS + msg.header.stamp.nanosec)

    node.create_subscription(JointState, "/gen3/joint_states", keep, qos_for("/gen3/joint_states"))
    try:
        deadline = time.monotonic() + 30.0
        while len(stamps) < 500 and time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.01)
        assert len(stamps) >= 500, proc.stdout.read() if proc.poll() is not None else "too few"
        # realtime: wall-clock stamps 1 ms apart on average
        assert 0.5e6 < np.mean(np.diff(stamps[-400:])) < 2.0e6
    finally:
        executor.shutdown()
        node.destroy_node()
    os.killpg(proc.pid, signal.SIGINT)
    began = time.monotonic()
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    assert time.monotonic() - began < 5.0
    assert "Traceback" not in out

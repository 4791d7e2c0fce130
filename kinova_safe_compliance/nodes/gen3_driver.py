"""The ``gen3_driver`` node: the simulated Gen3, behaving like Kinova's Kortex API in torque mode.

A thin adapter around :class:`~kinova_safe_compliance.sim.Gen3Simulation` (MuJoCo, Kortex-like
actuators and safeties, the reality gap) that also hosts a simulated ATI Net F/T box speaking RDT
over UDP, fed with the simulated wrench. Timing (parameter ``clock_mode``):

* ``realtime``: one step per 1 ms of wall time with the newest command (absolute deadlines, so
  the average rate stays 1 kHz); a tick with no new command is counted as missed, a command that
  does not answer the latest published state as late.
* ``lockstep``: the node publishes ``/clock`` and steps only when the command answering the
  current state (``header.stamp`` equal to the state's) has arrived, or after
  ``lockstep_timeout_s`` of wall time without one (counted as missed). Runs are then reproducible
  bit for bit whatever the load. Start-up gate: state 0 is published once a joint-state
  subscriber is matched and, with the F/T box on, a client streams from it, and that has held for
  ``lockstep_start_settle_s`` (the counts are this side of each match; a recorder whose side came
  a few ms later lost states 0-8), or after 10 s; it is
  republished every 0.1 s until the first answering command comes, with its F/T record (the same
  sample again): a subscriber whose side of the match came late misses the first message, and
  the estimator once took state 0 without its wrench (0.5 s later, unfused) while the recorder
  had it, so the replay of that bag differed from the live run at every step.

Both are driven by the node loop (:mod:`kinova_safe_compliance.nodes.common.spin`): the steps
(realtime) or the 1 ms lockstep checks are the driver's deadlines, ``/gen3/joint_command`` its
hot subscription, everything else (services, /sim requests, status) waits for the executor's turn.

Per step, in this order: the RDT record of the step, ``/clock`` (lockstep), ``/gen3/joint_states``,
then the ground truth under ``/sim/``. Stamps are simulation time in lockstep, wall time in
realtime. The record of state k carries ``ft_sequence = 7k``, so a wrench publisher stamping from
the sequence (``stamp_mode: sequence``) reproduces the state's simulation time.

Commands (``/gen3/joint_command``) with wrong names, lengths or non-finite values are rejected,
counted, logged (throttled) and never applied. Faults, watchdog and mode switches follow the
simulation core (see kinova_safe_compliance.sim.kortex).
"""

from __future__ import annotations

import collections
import hashlib
import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.nodes.common import ContractParameters, JointStateError, JointStateIO, qos_for, run_node
from kinova_safe_compliance.nodes.common.inputs import checked_subscription
from kinova_safe_compliance.nodes.common.spin import HotPublisher, hot_group
from kinova_safe_compliance.nodes.common.timing import TimingLog
from kinova_safe_compliance.nodes.common.wrench import WrenchIO
from kinova_safe_compliance.nodes.driver_messages import kortex_status_message, stamp_from_ns
from kinova_safe_compliance.rdt import SimulatedNetFt, Transducer
from kinova_safe_compliance.rejections import RejectionCounts
from kinova_safe_compliance.sim import Gen3Simulation, JointCommand, SimConfig, parameter_specs
from kinova_safe_compliance.sim.schedule import ScenarioSchedule

__all__ = ["Gen3DriverNode", "main"]

NAME = "gen3_driver"
_NS = 1_000_000_000
_STEP_NS = 1_000_000  # 1 ms: the simulation step [ns]
_START_GATE_S = 10.0  # lockstep: publish state 0 after this long even if the graph is not complete
_REPUBLISH_S = 0.1    # lockstep: republish the state awaiting its first command this often
_FT_STEP = 7          # ft_sequence per step: a Net F/T samples at 7 kHz
_WATCH_S = 0.001      # lockstep: period of the start gate / republish / timeout checks [s]
_ANSWER_WINDOW = 200  # timing log: a state not answered within this many steps never was


def _ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


class Gen3DriverNode(Node):
    """The simulated Gen3 at 1 kHz; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ContractParameters(self, NAME)
        values = self.params.values
        try:
            config = SimConfig.from_dict({s.key: values[s.key] for s in parameter_specs()})
            self.sim = Gen3Simulation(config)
            self.schedule = ScenarioSchedule.from_file(values["scenario_file"]) if values["scenario_file"] \
                else ScenarioSchedule()
        except KinovaSafeComplianceError as error:  # run_node reports ValueError without a traceback
            raise ValueError(str(error)) from error
        self.lockstep = values["clock_mode"] == "lockstep"
        self.spin_mode, self.realtime_priority = values["spin_mode"], values["realtime_priority"]
        # Per step: when it was published [s, monotonic], how long the first command answering it
        # (same stamp) took to arrive [us] whenever it came (NaN: none within _ANSWER_WINDOW
        # steps), and whether that was before the next step (1/0): scripts/bench's rate,
        # latency and deadline hits.
        self.timing = TimingLog(values["timing_log_file"], ("step_s", "latency_us", "on_time"))
        self._unanswered = collections.OrderedDict()  # stamp [ns] -> (row, published [ns])
        self.io = JointStateIO()
        self.box = self._make_box(values, self.sim.effective_config) if values["ft_box.enabled"] else None
        self.rejections = RejectionCounts()
        self.counters = {"malformed": 0, "late": 0, "missed_ticks": 0, "overruns": 0, "steps": 0}
        self._faults_logged = 0  # Kortex's fault count when the last latched fault was logged
        self._newest: JointCommand | None = None
        self._awaiting_ns: int | None = None  # stamp of the published state awaiting its command
        self._waiting_since = time.monotonic()
        self._started = not self.lockstep
        self._answered = False
        self._started_at = math.inf  # monotonic time state 0 was first published (lockstep)
        self.exit_code = 0
        self._created = time.monotonic()
        self._ready_since: float | None = None  # the start gate has held since then
        self._make_interfaces(values)
        if not self.lockstep:
            self._apply_due()

    # ------------------------------------------------------------------ construction
    def _make_box(self, values: dict, config: SimConfig) -> SimulatedNetFt:
        seed = np.random.SeedSequence([config.seed, 0x4154])  # independent of the sim's draws
        transducer = Transducer(counts_per_force=values["ft_box.counts_per_force"],
                                counts_per_torque=values["ft_box.counts_per_torque"],
                                noise_std=config.ft_sensor.noise_std(),
                                sensor_bias=config.ft_sensor.sensor_bias(),
                                rng=np.random.default_rng(seed))
        try:
            return SimulatedNetFt(values["ft_box.address"], values["ft_box.port"], transducer=transducer,
                                  ft_sequence_step=_FT_STEP, ft_sequence_start=(-_FT_STEP) % 2**32,
                                  allow_takeover=values["ft_box.allow_takeover"])
        except OSError as error:
            raise ValueError(f"cannot bind the simulated F/T box to {values['ft_box.address']}:"
                             f"{values['ft_box.port']}: {error}") from error

    def _make_interfaces(self, values: dict) -> None:
        pub = self.create_publisher
        self._pub_state = HotPublisher(pub(JointState, "/gen3/joint_states", qos_for("/gen3/joint_states")))
        self.hot_publishers = [self._pub_state]  # in-process to a composed graph's nodes (spin.py)
        self._pub_status = pub(DiagnosticStatus, "/gen3/status", qos_for("/gen3/status"))
        self._pub_diag = pub(DiagnosticArray, "/diagnostics", qos_for("/diagnostics"))
        self._pub_clock = pub(Clock, "/clock", qos_for("/clock")) if self.lockstep else None
        self._truth = values["publish_ground_truth"]
        if self._truth:
            self._ft_truth_io = WrenchIO("ft_frame")
            self._pub_tau_e = pub(JointState, "/sim/external_torque", qos_for("/sim/external_torque"))
            self._pub_ft = pub(WrenchStamped, "/sim/ft_wrench", qos_for("/sim/ft_wrench"))
        sub = self.create_subscription
        self.hot_subscriptions = [sub(JointState, "/gen3/joint_command", self._on_command,
                                      qos_for("/gen3/joint_command"), callback_group=hot_group(self.spin_mode),
                                      raw=True)]
        for msg_type, topic, callback in ((Float64, "/sim/payload", self._on_payload),
                                          (Float64MultiArray, "/sim/drop_weight", self._on_drop_weight),
                                          (WrenchStamped, "/sim/apply_wrench", self._on_apply_wrench)):
            checked_subscription(self, msg_type, topic, callback, qos_for(topic),
                                 lambda error, topic=topic: self._reject(topic, error))
        for name, call in (("start_torque_mode", self.sim.start_torque_mode),
                           ("stop_torque_mode", self.sim.stop_torque_mode),
                           ("clear_faults", self.sim.clear_faults)):
            self.create_service(Trigger, f"~/{name}", self._trigger(name, call))
        self.create_timer(1.0 / values["status_rate_hz"], self._publish_status)
        self.create_timer(1.0, self._publish_diagnostics)
        # Every step in realtime, every _WATCH_S in lockstep (start gate, republishing, timeout):
        # the FastLoop calls on_loop_deadline at self._deadline (spin_mode waitset); with the
        # standard executor a timer does (the driver then runs in any executor, tests' included).
        self._deadline = time.monotonic()
        if self.spin_mode == "executor":
            self.create_timer(_WATCH_S if self.lockstep else self.sim.dt, self._on_timer)

    # ------------------------------------------------------------------------ timing
    def loop_deadline(self) -> float | None:
        """Monotonic time [s] of the next step (realtime) or lockstep check; None: on a timer."""
        return self._deadline if self.spin_mode == "waitset" else None

    def _on_timer(self) -> None:
        if self.lockstep:
            self._lockstep_watch()
        else:
            self._realtime_tick()

    def on_loop_deadline(self) -> None:
        """Realtime: one step, absolute deadlines (the average rate stays 1 kHz); lockstep: the watch."""
        now = time.monotonic()
        if self.lockstep:
            self._deadline = now + _WATCH_S
            self._lockstep_watch()
            return
        self._realtime_tick()
        self._deadline += self.sim.dt
        if now - self._deadline > 0.05:  # stalled for 50 steps: resynchronise, don't race to catch up
            self.counters["overruns"] += 1
            self._deadline = now

    def _realtime_tick(self) -> None:
        command, self._newest = self._newest, None
        if command is None:
            self.counters["missed_ticks"] += 1
        self._step(command)

    def _lockstep_watch(self) -> None:
        now = time.monotonic()
        if not self._started:
            if self.box is not None:
                self.box.poll()  # the wrench publisher's start request must get through
            if not self._graph_ready():
                self._ready_since = None
            elif self._ready_since is None:
                self._ready_since = now
            settled = (self._ready_since is not None
                       and now - self._ready_since >= self.params.values["lockstep_start_settle_s"])
            if settled or now - self._created > _START_GATE_S:
                self._started, self._started_at = True, now
                self._apply_due()
                self._publish(self.sim.state)
            return
        waited = now - self._waiting_since
        if not self._answered:
            if now - self._started_at > self.params.values["lockstep_start_timeout_s"]:
                self._give_up_start()
                return
            if waited > _REPUBLISH_S:  # late joiners (best-effort QoS) still get state 0
                if self.box is not None:  # and its F/T record: a reader that matched late lost it
                    self.box.poll()
                    self.box.republish()
                self._pub_state.publish(self._state_message(self.sim.state))
                self._waiting_since = now
        elif waited > self.params.values["lockstep_timeout_s"]:
            self.counters["missed_ticks"] += 1
            self._step(None)

    def _give_up_start(self) -> None:
        """State 0 never answered: say so and end (exit code 2) rather than republish for ever."""
        self.exit_code = 2
        self.get_logger().error(
            f"lockstep: no command answered state 0 within {self.params.values['lockstep_start_timeout_s']:g} s "
            f"({self._pub_state.get_subscription_count()} subscribers on /gen3/joint_states); is the "
            "qp_controller running, on this ROS_DOMAIN_ID, with clock_mode lockstep? Stopping.")
        self.publish_final_report()
        self.context.try_shutdown()

    def _graph_ready(self) -> bool:
        values = self.params.values
        streaming = self.box is None or not values["lockstep_wait_for_ft_client"] or self.box.client is not None
        return streaming and self._pub_state.get_subscription_count() >= values["lockstep_min_subscribers"]

    # ---------------------------------------------------------------------- stepping
    def _step(self, command: JointCommand | None) -> None:
        self.params.take_changes()  # only lockstep_timeout_s is dynamic; read from values
        state = self.sim.step(command)
        if state.kortex.counters.faults != self._faults_logged:
            self._log_fault(state)
        if self._apply_due():
            state = self.sim.state  # refreshed by the scenario change
        if not self.context.ok():  # the scenario ended
            return
        self.counters["steps"] += 1
        self._publish(state)

    def _log_fault(self, state) -> None:
        """One line when a fault latches: which joints, which cause, and how to recover."""
        self._faults_logged = state.kortex.counters.faults
        self.get_logger().error(
            f"fault at t = {state.time:.3f} s: {state.kortex.fault_summary()}; the arm stops where it is "
            "(IN_FAULT, position hold): call ~/clear_faults, then ~/start_torque_mode")

    def _publish(self, state) -> None:
        stamp = stamp_from_ns(state.step * _STEP_NS) if self.lockstep else self.get_clock().now().to_msg()
        if self.box is not None:
            self.box.poll()
            self.box.publish(state.ft_wrench)
        if self._pub_clock is not None:
            self._pub_clock.publish(Clock(clock=stamp))
        published_ns = time.monotonic_ns()
        self._pub_state.publish(self._state_message(state, stamp))
        if self.timing.enabled:
            self._unanswered[_ns(stamp)] = (self.timing.add(published_ns * 1e-9, math.nan, 0.0), published_ns)
            if len(self._unanswered) > _ANSWER_WINDOW:
                self._unanswered.popitem(last=False)
        if self._truth:  # simulation-only topics: skipped while nobody listens (~40 µs each)
            if self._pub_tau_e.get_subscription_count():
                self._pub_tau_e.publish(self.io.encode(stamp, effort=state.external_torque))
            if self._pub_ft.get_subscription_count():
                self._pub_ft.publish(self._ft_truth_io.encode(stamp, state.ft_wrench.tolist()))
        self._awaiting_ns = _ns(stamp)
        self._waiting_since = time.monotonic()

    def _state_message(self, state, stamp=None) -> bytes:
        """The JointState of ``state`` as CDR bytes (see nodes.common.joint_state)."""
        if stamp is None:
            stamp = stamp_from_ns(state.step * _STEP_NS)
        return self.io.encode(stamp, position=state.position, velocity=state.velocity, effort=state.torque)

    # --------------------------------------------------------------------- callbacks
    def _on_command(self, msg: JointState | bytes) -> None:
        try:
            if isinstance(msg, bytes):  # the hot subscription delivers CDR bytes
                msg = self.io.decode(msg)
            position, torque = self.io.read(msg, ("position", "effort"))
        except JointStateError as error:
            self._reject("/gen3/joint_command", error)
            return
        command = JointCommand(torque=torque, position=position, frame_id=self.counters["steps"] % 65536)
        stamp_ns = _ns(msg.header.stamp)
        answers = stamp_ns == self._awaiting_ns
        if not answers:
            self.counters["late"] += 1
        if self._unanswered:
            self._log_answer(stamp_ns, answers)
        if not self.lockstep:
            self._newest = command
        elif answers and self._started:
            self._answered = True
            self._step(command)

    def _log_answer(self, stamp_ns: int, on_time: bool) -> None:
        """The first command with a published state's stamp: its latency into the timing log."""
        entry = self._unanswered.pop(stamp_ns, None)
        if entry is not None:
            row, published_ns = entry
            self.timing.set("latency_us", row, (time.monotonic_ns() - published_ns) * 1e-3)
            self.timing.set("on_time", row, 1.0 if on_time else 0.0)

    def _apply_due(self) -> bool:
        """Apply the scenario actions due at the current time (before the next step)."""
        actions = self.schedule.due(self.sim.time, self.sim.dt)
        for action in actions:
            if action.action == "end":  # the scenario is over: stop the node, exit code 0
                self.get_logger().info(f"scenario ended at t = {self.sim.time:.3f} s, "
                                       f"state digest {self._state_digest()}")
                self.publish_final_report()
                self.context.try_shutdown()
                return False
            self._scenario(lambda: self._checked(action.apply(self.sim)), f"scheduled {action.action} {action.args}")
        return bool(actions)

    def _state_digest(self) -> str:
        """A short hash of the simulated state's bytes (time, q, q̇ of every body): two lockstep
        runs of one scenario agree bit for bit exactly when their digests do."""
        data = self.sim.data
        return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                       for a in (data.time, data.qpos, data.qvel))).hexdigest()[:16]

    @staticmethod
    def _checked(result):
        if getattr(result, "ok", True) is False:  # a Kortex call that failed: say so in the log
            raise ValueError(result.message)
        return result

    def _reject(self, topic: str, error) -> None:
        """Counts (per topic and cause) and logs, at most once a second, a rejected message."""
        self.counters["malformed"] += topic == "/gen3/joint_command"
        line = self.rejections.reject(topic, error, time.monotonic())
        if line is not None:
            self.get_logger().warning(line)

    def _on_payload(self, msg: Float64) -> None:
        self._scenario(lambda: self.sim.attach_payload(msg.data), f"payload {msg.data} kg", "/sim/payload")

    def _on_drop_weight(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 2:
            self._reject("/sim/drop_weight", KinovaSafeComplianceError(
                f"needs [mass kg, height m], got {list(msg.data)}", cause="length"))
            return
        mass, height = msg.data
        self._scenario(lambda: self.sim.drop_weight(mass, height), f"drop {mass} kg from {height} m",
                       "/sim/drop_weight")

    def _on_apply_wrench(self, msg: WrenchStamped) -> None:
        f, m = msg.wrench.force, msg.wrench.torque
        duration = _ns(msg.header.stamp) / _NS or None  # the stamp carries the duration [s]
        self._scenario(lambda: self.sim.apply_wrench(msg.header.frame_id, (f.x, f.y, f.z), (m.x, m.y, m.z),
                                                     duration), f"wrench on {msg.header.frame_id}", "/sim/apply_wrench")

    def _scenario(self, action, what: str, topic: str | None = None) -> None:
        """Apply a scenario change; one refused (a value out of range, a body that does not
        exist) is logged, and, requested on ``topic``, counted as that topic's rejection."""
        try:
            action()
        except (KinovaSafeComplianceError, ValueError) as error:
            if topic is not None:
                self._reject(topic, error)
            else:
                self.get_logger().warning(f"{what} refused: {error}")
            return
        self.get_logger().info(f"/sim: {what} at t = {self.sim.time:.3f} s")

    def _trigger(self, name: str, call):
        def serve(request, response):
            result = call()
            response.success, response.message = result.ok, result.message
            # One call site per severity: rclpy raises ValueError ("Logger severity cannot be
            # changed between calls") when one line logs at two severities.
            if result.ok:
                self.get_logger().info(f"{name}: {result.message}")
            else:
                self.get_logger().warning(f"{name}: {result.message}")
            return response
        return serve

    # ------------------------------------------------------------------------ status
    def _status(self):
        extra = dict(self.counters, **self.rejections.key_values(), sim_time=f"{self.sim.time:.3f}", clock_mode=self.params.values["clock_mode"])
        if self.box is not None:
            extra["ft_box_client"] = str(self.box.client)
            extra["ft_box_records_sent"] = self.box.counters.records_sent
        return kortex_status_message(self.sim.kortex_status(), extra)

    def _publish_status(self) -> None:
        self._pub_status.publish(self._status())

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self._status()]
        self._pub_diag.publish(msg)

    def publish_final_report(self) -> None:
        """The diagnostics once more before the node stops, acknowledged by reliable readers (a
        recorder) within 0.5 s: a run's last counts, which the experiments check."""
        self._publish_diagnostics()
        self._pub_diag.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self):
        if self.box is not None:
            self.box.close()
        path = self.timing.save()
        if path is not None:
            self.get_logger().info(f"timing of {len(self.timing)} steps written to {path}")
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Gen3DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

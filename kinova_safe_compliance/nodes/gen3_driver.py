"""The ``gen3_driver`` node: the simulated Gen3, behaving like Kinova's Kortex API in torque mode.

A thin adapter around :class:`~kinova_safe_compliance.sim.driver_core.DriverCore` (the
:class:`~kinova_safe_compliance.sim.Gen3Simulation` with MuJoCo, Kortex-like actuators and
safeties, the reality gap, and the timed scenario) that also hosts a simulated ATI Net F/T box
speaking RDT over UDP, fed with the simulated wrench. The in-process lockstep engine
(:mod:`kinova_safe_compliance.engine`) steps the same core. Timing (parameter ``clock_mode``):

* ``realtime``: one step per 1 ms of wall time with the newest command (absolute deadlines, so
  the average rate stays 1 kHz); a tick with no new command is counted as missed, a command that
  does not answer the latest published state as late.
* ``lockstep``: the node publishes ``/clock`` and steps when the command answering the current
  state (same ``header.stamp``) arrives, so runs are reproducible bit for bit whatever the load;
  :class:`~kinova_safe_compliance.sim.lockstep_gate.LockstepGate` decides the start, the
  republishing of state 0, the give-up and the step without a command after ``lockstep_timeout_s``.
  With ``lockstep_recorder_lag_s`` > 0, an answered state's step is held while a recorder reporting
  on ``/bag_record/progress`` is that far behind
  (:class:`~kinova_safe_compliance.sim.lockstep_gate.RecorderPace`), so the recording keeps every
  best-effort sample; a recorder that leaves no longer holds the graph.

The node loop (:mod:`kinova_safe_compliance.nodes.common.spin`) drives both: the steps or the 1 ms
lockstep checks are its deadlines, ``/gen3/joint_command`` its hot subscription; services, /sim
requests and status wait for the executor's turn.

Per step, in this order: the RDT record (``ft_sequence = 7k`` for state k, so a wrench publisher
with ``stamp_mode: sequence`` reproduces the state's time), ``/clock`` (lockstep),
``/gen3/joint_states``, ``/ft_sensor/gravity`` (gravity in the sensor frame at the published joint
angles, from the Pinocchio model: a wrench publisher subtracts a tool's weight with it and needs
no robot model) and the ground truth under ``/sim/``, the last two only while subscribed. Stamps
are simulation time in lockstep, wall time in realtime. Malformed commands are rejected, counted,
logged (throttled) and never applied; faults, watchdog and mode switches follow
:mod:`kinova_safe_compliance.sim.kortex`.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from kinova_safe_compliance.contract import load_contract, message_type
from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.nodes.common import ContractParameters, JointStateError, qos_for, run_node
from kinova_safe_compliance.nodes.common.inputs import checked_subscription
from kinova_safe_compliance.nodes.common.spin import HotPublisher, hot_group
from kinova_safe_compliance.nodes.common.timing import TimingLog
from kinova_safe_compliance.nodes.driver_messages import (
    AnswerTiming, SensorGravity, driver_status, sim_request, stamp_from_ns, trigger_service)
from kinova_safe_compliance.rejections import RejectionCounts
from kinova_safe_compliance.sim import JointCommand
from kinova_safe_compliance.sim.driver_core import FT_STEP, DriverCore, DriverMessages, simulated_box, stamp_ns
from kinova_safe_compliance.sim.lockstep_gate import GateAction, LockstepGate, RecorderPace
from kinova_safe_compliance.wire.cdr import CdrError, leading_stamp_ns
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["Gen3DriverNode", "main"]

NAME = "gen3_driver"
_NS = 1_000_000_000
_WATCH_S = 0.001      # lockstep: period of the start gate / republish / timeout checks [s]

# Topics: names, types and QoS from the contract.
STATES, COMMAND, STATUS = TOPICS.gen3.joint_states, TOPICS.gen3.joint_command, TOPICS.gen3.status
CLOCK, DIAGNOSTICS, GRAVITY = TOPICS.clock, TOPICS.diagnostics, TOPICS.ft_sensor.gravity
TRUE_TAU_E, TRUE_WRENCH = TOPICS.sim.external_torque, TOPICS.sim.ft_wrench
PAYLOAD, DROP_WEIGHT, APPLY_WRENCH = TOPICS.sim.payload, TOPICS.sim.drop_weight, TOPICS.sim.apply_wrench
RECORDER_PROGRESS = TOPICS.bag_record.progress
_CONTRACT = load_contract()


def _endpoint(topic: str) -> tuple:
    """(message class, name, QoS) of a contract topic, for create_publisher/create_subscription."""
    return message_type(_CONTRACT.topic(topic)["type"]), topic, qos_for(topic)


def _ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


class Gen3DriverNode(Node):
    """The simulated Gen3 at 1 kHz; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ContractParameters(self, NAME)
        values = self.params.values
        try:
            self.core = DriverCore(values, log=self._log)
        except KinovaSafeComplianceError as error:  # run_node reports ValueError without a traceback
            raise ValueError(str(error)) from error
        self.sim, self.schedule = self.core.sim, self.core.schedule
        self.lockstep = values["clock_mode"] == "lockstep"
        self.spin_mode, self.realtime_priority = values["spin_mode"], values["realtime_priority"]
        # Per step: when it was published, how long its first answer took, whether in time.
        self.timing = AnswerTiming(TimingLog(values["timing_log_file"], ("step_s", "latency_us", "on_time")))
        self.messages = DriverMessages(_CONTRACT.topic(TRUE_WRENCH)["frame_id"])
        self.io = self.messages.io
        self.box = simulated_box(values, self.sim.effective_config, FT_STEP) if values["ft_box.enabled"] else None
        self.rejections = RejectionCounts()
        self.counters = {"malformed": 0, "late": 0, "missed_ticks": 0, "overruns": 0, "steps": 0,
                         "recorder_holds": 0}
        self._newest: JointCommand | None = None
        self._held: JointCommand | None = None  # lockstep: the answer whose step waits for the recorder
        self._awaiting_ns: int | None = None  # stamp of the published state awaiting its command
        self.gate = LockstepGate(time.monotonic(), values["lockstep_start_settle_s"],
                                 values["lockstep_start_timeout_s"]) if self.lockstep else None
        self.pace = RecorderPace(round(values["lockstep_recorder_lag_s"] * _NS) if self.lockstep else 0)
        self.exit_code = 0
        self._status_mode = None  # the servoing mode of the last /gen3/status
        self._make_interfaces(values)
        if not self.lockstep:
            self._apply_due()

    # ------------------------------------------------------------------ construction
    def _make_interfaces(self, values: dict) -> None:
        pub, sub = self.create_publisher, self.create_subscription
        self._pub_state = HotPublisher(pub(*_endpoint(STATES)))
        self.hot_publishers = [self._pub_state]  # in-process to a composed graph's nodes (spin.py)
        self._pub_status, self._pub_diag = pub(*_endpoint(STATUS)), pub(*_endpoint(DIAGNOSTICS))
        self._pub_clock = pub(*_endpoint(CLOCK)) if self.lockstep else None
        self._pub_gravity = pub(*_endpoint(GRAVITY))
        self._gravity = SensorGravity(_CONTRACT.topic(GRAVITY)["frame_id"])
        self._truth = values["publish_ground_truth"]
        if self._truth:
            self._pub_tau_e, self._pub_ft = pub(*_endpoint(TRUE_TAU_E)), pub(*_endpoint(TRUE_WRENCH))
        command_type, _, command_qos = _endpoint(COMMAND)
        self.hot_subscriptions = [sub(command_type, COMMAND, self._on_command, command_qos,
                                      callback_group=hot_group(self.spin_mode), raw=True)]
        self._sub_progress = None
        if self.pace.lag_ns:
            # On the loop's wait set, not the executor's: there (a turn every 20 ms, one message
            # a turn) the reports fell behind, and a 5 s trial took 51 s of wall time, not 16.
            progress_type, _, progress_qos = _endpoint(RECORDER_PROGRESS)
            self._sub_progress = sub(progress_type, RECORDER_PROGRESS, self._on_recorder_progress, progress_qos,
                                     callback_group=hot_group(self.spin_mode), raw=True)
            self.hot_subscriptions.append(self._sub_progress)
        for topic in (PAYLOAD, DROP_WEIGHT, APPLY_WRENCH):
            msg_type, _, qos = _endpoint(topic)
            checked_subscription(self, msg_type, topic, lambda msg, topic=topic: self._on_sim_request(topic, msg),
                                 qos, lambda error, topic=topic: self._reject(topic, error))
        for name, call in (("start_torque_mode", lambda: self.sim.start_torque_mode(at_first_command=True)),
                           ("stop_torque_mode", self.sim.stop_torque_mode),
                           ("clear_faults", self.sim.clear_faults),
                           ("calibrate_torque_offsets", self.core.calibrate_torque_offsets)):
            self.create_service(Trigger, f"~/{name}", trigger_service(name, call, self.get_logger()))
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
        self._lockstep_watch() if self.lockstep else self._realtime_tick()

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
        if self._held is not None:  # answered: only the recorder's progress is awaited
            self._step_held()
            return
        gate, ready = self.gate, False
        if not gate.started:
            if self.box is not None:
                self.box.poll()  # the wrench publisher's start request must get through
            ready = self._graph_ready()
        action = gate.tick(time.monotonic(), ready, self.params.values["lockstep_timeout_s"])
        if action is GateAction.PUBLISH_FIRST:
            state = self.core.first_state()
            if state is None:
                self._end()
            elif self.context.ok():
                self._publish(state)
        elif action is GateAction.REPUBLISH:  # late joiners (best-effort QoS) still get state 0
            if self.box is not None:  # and its F/T record: a reader that matched late lost it
                self.box.poll()
                self.box.republish()
            self._pub_state.publish(self._state_message(self.sim.state))
        elif action is GateAction.STEP_WITHOUT_COMMAND:
            self.counters["missed_ticks"] += 1
            self._step(None)
        elif action is GateAction.GIVE_UP:
            self._give_up_start()

    def _give_up_start(self) -> None:
        """State 0 never answered: say so and end (exit code 2) rather than republish for ever."""
        self.exit_code = 2
        self.get_logger().error(
            f"lockstep: no command answered state 0 within {self.gate.start_timeout_s:g} s "
            f"({self._pub_state.get_subscription_count()} subscribers on {STATES}); is the "
            "qp_controller running, on this ROS_DOMAIN_ID, with clock_mode lockstep? Stopping.")
        self.publish_final_report()
        self.context.try_shutdown()

    def _graph_ready(self) -> bool:
        values = self.params.values
        streaming = self.box is None or not values["lockstep_wait_for_ft_client"] or self.box.client is not None
        return streaming and self._pub_state.get_subscription_count() >= values["lockstep_min_subscribers"]

    # ---------------------------------------------------------------------- stepping
    def _step(self, command) -> None:
        self.params.take_changes()  # only lockstep_timeout_s is dynamic; read from values
        state = self.core.step(command)
        if state is None:  # the scenario ended
            self._end()
            return
        if not self.context.ok():
            return
        self.counters["steps"] = self.core.steps
        self._publish(state)
        if self.sim.kortex.servoing_mode is not self._status_mode:  # the controller follows it
            self._publish_status()

    def _end(self) -> None:
        """The scenario's ``end`` action: the last counts on /diagnostics, then stop (exit code 0)."""
        self.publish_final_report()
        self.context.try_shutdown()

    def _log(self, kind: str, text: str) -> None:
        """The core's lines: faults at ERROR, refused scenario changes at WARN, the rest at INFO
        (one call site per severity: rclpy refuses a call site that changes it)."""
        if kind == "fault":
            self.get_logger().error(text)
        elif kind == "refused":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish(self, state) -> None:
        stamp = stamp_from_ns(stamp_ns(state)) if self.lockstep else self.get_clock().now().to_msg()
        if self.box is not None:
            self.box.poll()
            self.box.publish(state.ft_wrench)
        if self._pub_clock is not None:
            self._pub_clock.publish(Clock(clock=stamp))
        published_ns = time.monotonic_ns()
        self._pub_state.publish(self._state_message(state, stamp))
        self.timing.published(_ns(stamp), published_ns)
        if self._pub_gravity.get_subscription_count():  # only while a wrench publisher compensates
            self._pub_gravity.publish(self._gravity.message(state.position, stamp))
        if self._truth:  # simulation-only topics: skipped while nobody listens (~40 µs each)
            if self._pub_tau_e.get_subscription_count():
                self._pub_tau_e.publish(self.messages.external_torque(state, stamp))
            if self._pub_ft.get_subscription_count():
                self._pub_ft.publish(self.messages.ft_wrench(state, stamp))
        self._awaiting_ns = _ns(stamp)
        if self.gate is not None:
            self.gate.published(time.monotonic())

    def _state_message(self, state, stamp=None) -> bytes:
        """The JointState of ``state`` as CDR bytes (kinova_safe_compliance.wire)."""
        return self.messages.joint_state(state, stamp_from_ns(stamp_ns(state)) if stamp is None else stamp)

    # --------------------------------------------------------------------- callbacks
    def _on_command(self, msg) -> None:
        try:
            if isinstance(msg, bytes):  # the hot subscription delivers CDR bytes
                msg = self.io.decode(msg)
            position, torque = self.io.read(msg, ("position", "effort"))
        except JointStateError as error:
            self._reject(COMMAND, error)
            return
        command = self.core.command(position, torque)
        answered_ns = _ns(msg.header.stamp)
        answers = answered_ns == self._awaiting_ns
        if not answers:
            self.counters["late"] += 1
        self.timing.answered(answered_ns, answers, time.monotonic_ns())
        if not self.lockstep:
            self._newest = command
        elif answers and self.gate.on_answer():
            self._held = command
            if not self._step_held():
                self.counters["recorder_holds"] += 1

    def _step_held(self) -> bool:
        """Lockstep: the answered state steps unless a recorder still present is too far behind;
        returns whether it stepped."""
        if self.pace.behind(self._awaiting_ns) and self._sub_progress.get_publisher_count():
            return False
        command, self._held = self._held, None
        self._step(command)
        return True

    def _on_recorder_progress(self, msg) -> None:
        try:
            self.pace.progress(leading_stamp_ns(msg))
        except CdrError as error:
            self._reject(RECORDER_PROGRESS, error)
            return
        if self._held is not None:
            self._step_held()

    def _apply_due(self) -> None:
        """Realtime: apply the scenario actions due at the start, ending at once on ``end``."""
        self.core.apply_due()
        if self.core.ended:
            self._end()

    def _reject(self, topic: str, error) -> None:
        """Counts (per topic and cause) and logs, at most once a second, a rejected message."""
        self.counters["malformed"] += topic == COMMAND
        line = self.rejections.reject(topic, error, time.monotonic())
        if line is not None:
            self.get_logger().warning(line)

    def _on_sim_request(self, topic: str, msg) -> None:
        try:
            change, what = sim_request(msg)
        except KinovaSafeComplianceError as error:
            self._reject(topic, error)
            return
        error = self.core.apply(lambda: change(self.sim), what)  # refused: counted as the topic's rejection
        if error is not None:
            self._reject(topic, error)

    # ------------------------------------------------------------------------ status
    def _status(self):
        return driver_status(self.sim, self.box, dict(self.counters, **self.rejections.key_values(),
                                                      clock_mode=self.params.values["clock_mode"]))

    def _publish_status(self) -> None:
        self._status_mode = self.sim.kortex.servoing_mode
        self._pub_status.publish(self._status())

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray(status=[self._status()])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def publish_final_report(self) -> None:
        """The diagnostics once more before the node stops, acknowledged by reliable readers (a
        recorder) within 0.5 s: a run's last counts, which the experiments check."""
        self._publish_diagnostics()
        self._pub_diag.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self):
        if self.box is not None:
            self.box.close()
        path = self.timing.log.save()
        if path is not None:
            self.get_logger().info(f"timing of {len(self.timing.log)} steps written to {path}")
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(Gen3DriverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

"""The ``qp_controller`` node: τʳ of eq. (10) from the compliant QP (24), once per joint state.

A thin adapter around :mod:`kinova_safe_compliance.control`: per joint state it updates the
:class:`~kinova_safe_compliance.control.ControlState` with (q, q̇, τ̂e), builds the QP over an
end-effector pose task, a posture task and the torque, velocity and joint-limit constraints,
solves it and publishes one ``/gen3/joint_command`` stamped like the joint state (the lockstep
driver steps on exactly that stamp), with the measured position echoed (Kortex's following-error
rule) and τʳ as effort. The decisions it takes, and why:

* Pairing with τ̂e. ``sync_timeout_s = 0`` (realtime): the newest τ̂e is used at once.
  ``> 0`` (lockstep): a joint state waits for the τ̂e of a given stamp, so a run is reproducible.
  With ``external_torque_pairing: same`` (default) it is the τ̂e of the same stamp (no delay; the
  estimator and the controller in series). With ``previous`` it is the previous joint state's τ̂e,
  one step old, as in realtime, where the controller answers a state while the estimator is still
  working on it: estimator and controller then run side by side, and the command path is the
  controller alone (lockstep runs 1.3-1.5× faster here, ``scripts/bench``); the first joint state
  has no previous one and gets τ̂e = 0. Not the default: the published results were made with
  ``same`` (README, *Two timing modes*). It stops waiting after ``sync_timeout_s``
  of wall time, when a τ̂e stamped later has arrived (the matching one was skipped), when τ̂e is
  stale, when it is not used (``use_external_torque`` false) or when too many joint states are
  held.
* τ̂e staleness is judged on stamps (joint-state stamp minus the newest τ̂e's stamp, or the first
  joint state's before any τ̂e), never on arrival, for reproducibility. A stale τ̂e is taken as 0:
  the controller then acts like one without an estimator instead of compensating an old force.
* Joint states. Malformed ones (names, lengths, NaN) and stamps not after the previous one are
  rejected and counted: no command. The same stamp as the last answered one is the lockstep
  driver asking again (its first command can be lost before discovery completes): the same
  command is sent again, without another tick. With no joint state nothing is sent, so the
  driver's watchdog takes over; a stamp gap above ``joint_state_timeout_s`` restarts the
  controller (targets taken from the state are taken again, the damper's ξ is forgotten).
* Failures. A QP without a usable solution, or a non-finite τʳ, gives the core's fallback torque
  (gravity plus damping, within the limits) for that tick, counted and flagged (status ERROR).
* Parameters, the target topic included, are queued by their callbacks and applied at the start
  of the next tick, so a tick never sees half an update; γ changes go through a
  :class:`~kinova_safe_compliance.control.GammaRamp` (``gamma_ramp_time_s``).

Per-axis pose gains: 6-vectors (x y z rx ry rz in base_link axes), never a scalar, because
position and orientation errors are different quantities and usually get different gains.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time

import numpy as np
import pinocchio as pin
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.control import (
    ControlError,
    ControlState,
    EePoseTask,
    GammaRamp,
    JointLimitDamper,
    NoSolutionFound,
    PostureTask,
    QPSolver,
    TorqueLimit,
    VelocityLimit,
    build_qp,
    compute_torque,
    fallback_torque,
)
from kinova_safe_compliance.dynamics import DynamicsError
from kinova_safe_compliance.nodes.common import (
    ContractParameters,
    JointStateError,
    JointStateIO,
    qos_for,
    run_node,
)
from kinova_safe_compliance.nodes.common.inputs import checked_subscription
from kinova_safe_compliance.nodes.common.spin import HotPublisher, hot_group
from kinova_safe_compliance.nodes.common.timing import TimingLog
from kinova_safe_compliance.rejections import RejectionCounts

__all__ = ["Counters", "QpControllerNode", "main"]

NAME = "qp_controller"
JOINT_STATES, EXTERNAL_TORQUE = "/gen3/joint_states", "/torque_estimator/external_torque"
TARGET_POSE, COMMAND = "/qp_controller/target_pose", "/gen3/joint_command"
STATUS, DIAGNOSTICS = "/qp_controller/status", "/diagnostics"

_NS = 1_000_000_000
_TAU_BUFFER = 64    # τ̂e kept for matching: in lockstep the estimator runs at most a few ahead
_MAX_PENDING = 50   # joint states held for their τ̂e; beyond this the oldest stops waiting
_TICK_WINDOW = 1000  # ticks whose durations the status summarises (1 s at 1 kHz)
# A row is counted active when its slack is below this (rows in rad/s² or N.m): ten times OSQP's
# default absolute tolerance, so rows held by the solver are not missed.
_ACTIVE_SLACK = 1e-3
_LOG_PERIOD_S = 1.0  # a repeated warning is logged at most this often
_QUATERNION_TOLERANCE = 1e-3  # |‖q‖ − 1| accepted (and then normalised) in a target pose
_GAMMAS = ("tasks.ee_pose.gamma", "tasks.posture.gamma")
_GAINS = ("weight", "stiffness", "damping")


@dataclasses.dataclass
class Counters:
    """Message and tick counts since start, reported in diagnostics."""

    joint_states: int = 0            # valid joint states received
    joint_states_rejected: int = 0   # malformed, non-finite, or stamped before the previous one
    repeats: int = 0                 # the last answered stamp again: its command re-sent
    external_torques: int = 0
    external_torques_rejected: int = 0
    target_poses: int = 0
    target_poses_rejected: int = 0
    commands: int = 0                # ticks that published a command
    sync_matched: int = 0            # lockstep ticks with the τ̂e of the same stamp
    sync_missed: int = 0             # lockstep ticks without it (newest τ̂e, or 0 if stale)
    external_torque_stale: int = 0   # ticks controlled with τ̂e = 0 because it was stale
    fallbacks: int = 0               # ticks that commanded the fallback torque
    restarts: int = 0                # controller restarted after a stamp gap


@dataclasses.dataclass(frozen=True)
class _Sample:
    stamp: object  # builtin_interfaces/Time or a decoded Stamp (sec, nanosec), copied to the command
    stamp_ns: int
    q: np.ndarray
    v: np.ndarray
    arrival: float  # perf_counter [s]
    pair_ns: int | None  # lockstep: stamp of the τ̂e this state waits for (None: none, τ̂e = 0)


def _stamp_ns(stamp) -> int:
    """A stamp (builtin_interfaces/Time or a decoded Stamp) in nanoseconds."""
    return stamp.sec * _NS + stamp.nanosec


def _pose_matrix(xyz_quat) -> np.ndarray:
    """⁰T (4x4) of [x y z qx qy qz qw] (ROS order), the quaternion normalised."""
    values = np.array(xyz_quat, dtype=float)
    values[3:] /= np.linalg.norm(values[3:])
    return pin.XYZQUATToSE3(values).homogeneous


def _quaternion_reason(name: str, quaternion) -> str | None:
    norm = float(np.linalg.norm(quaternion))
    if not abs(norm - 1.0) <= _QUATERNION_TOLERANCE:
        return (f"{name}: the quaternion (qx qy qz qw) must have norm 1 within "
                f"{_QUATERNION_TOLERANCE:g}, got norm {norm:.6g}")
    return None


def _gain(value: float):
    """λ_v or λ_θ for the core: the parameter's 0 means the core's default 1/dt."""
    return None if value == 0.0 else value


def _make_validator():
    specs = load_contract().parameters(NAME)
    array_ranges = {name: spec for name, spec in specs.items()
                    if spec.type == "double_array" and spec.range is not None}

    def validate(values: dict) -> str | None:
        # The contract's range of an array applies to each element; ContractParameters only
        # checks the range of scalars, so the elements are checked here.
        for name, spec in array_ranges.items():
            lo, hi = spec.range
            for i, x in enumerate(values[name]):
                if not lo <= x <= hi:
                    return f"{name}[{i}] must be in [{lo}, {hi}] {spec.unit}, got {x!r}"
        if values["constraints.joint_limit.d_s"] >= values["constraints.joint_limit.d_i"]:
            return (f"constraints.joint_limit.d_s ({values['constraints.joint_limit.d_s']!r} rad) "
                    f"must be smaller than constraints.joint_limit.d_i "
                    f"({values['constraints.joint_limit.d_i']!r} rad)")
        target = values["tasks.ee_pose.target"]
        if len(target) == 7:
            return _quaternion_reason("tasks.ee_pose.target", target[3:])
        return None

    return validate


class QpControllerNode(Node):
    """τʳ = M q̈ʳ + C q̇ + g − τ̂e (eq. (10)) with q̈ʳ from the QP (24); see the module docstring.

    Args:
        **kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).

    Raises:
        ValueError: if a parameter value (for example from the params file) is invalid.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self._params = ContractParameters(self, NAME, validator=_make_validator())
        self._applied = dict(self._params.values)
        self._pair_same = self._applied["external_torque_pairing"] == "same"
        self._make_core(self._applied)
        self._io = JointStateIO()
        self.counters = Counters()
        self.rejections = RejectionCounts()  # per input and cause, in diagnostics
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._target_frame = load_contract().topic(TARGET_POSE)["frame_id"]
        self._tau: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._newest_tau: tuple[int, np.ndarray] | None = None  # (stamp_ns, τ̂e) last received
        self._pending: collections.deque[_Sample] = collections.deque()
        self._first_ns = self._last_received_ns = self._last_processed_ns = None
        self._last_command: tuple[int, bytes] | None = None  # (stamp [ns], the command as CDR bytes)
        self._last_js_arrival = None
        self._pose_request = None  # ⁰Tᵒ from the topic, applied at the next tick
        self._tick = {}  # what the last tick did, for the status
        self._logged: dict[str, float] = {}  # key → last time logged [s], for _log
        self._reported_fallbacks = {STATUS: 0, DIAGNOSTICS: 0}  # counts at each last report
        self.tick_times_us: collections.deque[float] = collections.deque(maxlen=_TICK_WINDOW)
        self.latencies_us: collections.deque[float] = collections.deque(maxlen=_TICK_WINDOW)
        self._flush_timer = None
        self._configure_flush_timer()

        self._command_pub = HotPublisher(self.create_publisher(JointState, COMMAND, qos_for(COMMAND)))
        self.hot_publishers = [self._command_pub]  # in-process to a composed graph's driver (spin.py)
        self._status_pub = self.create_publisher(DiagnosticStatus, STATUS, qos_for(STATUS))
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos_for(DIAGNOSTICS))
        self.spin_mode, self.realtime_priority = self._applied["spin_mode"], self._applied["realtime_priority"]
        # Per tick [us]: the dynamics (ControlState.update), the QP (build, solve, τʳ), the whole
        # tick from the joint state's arrival to the command's publication: for scripts/bench.
        self.timing = TimingLog(self._applied["timing_log_file"], ("dynamics_us", "qp_us", "tick_us"))
        group = hot_group(self.spin_mode)
        # τ̂e first: on a wake-up with both, the joint state then finds its τ̂e (lockstep pairing).
        self.hot_subscriptions = [
            self.create_subscription(JointState, EXTERNAL_TORQUE, self._on_external_torque,
                                     qos_for(EXTERNAL_TORQUE), callback_group=group, raw=True),
            self.create_subscription(JointState, JOINT_STATES, self._on_joint_state, qos_for(JOINT_STATES),
                                     callback_group=group, raw=True)]  # CDR bytes: nodes.common.joint_state
        checked_subscription(self, PoseStamped, TARGET_POSE, self._on_target_pose, qos_for(TARGET_POSE),
                             lambda error: self._reject_target_pose(error, error.cause))
        contract = load_contract()
        self.create_timer(1.0 / float(contract.topic(STATUS)["rate_hz"]), self._publish_status,
                          clock=self._steady)
        self._diag_window = (time.monotonic(), 0)
        self.create_timer(1.0 / float(contract.topic(DIAGNOSTICS)["rate_hz"]),
                          self._publish_diagnostics, clock=self._steady)

    # --- the core objects, from the parameters ---------------------------------------------

    def _make_core(self, values: dict) -> None:
        try:
            self._state = ControlState(dt=values["dt"],
                                       use_external_torque=values["use_external_torque"])
            self._pose = EePoseTask(frame=values["tasks.ee_pose.frame"], gamma=values[_GAMMAS[0]],
                                    **{g: values[f"tasks.ee_pose.{g}"] for g in _GAINS})
            self._posture = PostureTask(gamma=values[_GAMMAS[1]], nv=self._state.nv,
                                        **{g: values[f"tasks.posture.{g}"] for g in _GAINS})
            self._ramps = {name: self._make_ramp(values[name]) for name in _GAMMAS}
            self._constraints = {prefix: make(values) for prefix, make in _CONSTRAINTS.items()}
            # Targets from the parameters now; an empty one is taken from the first joint state.
            self._set_pose_target(values["tasks.ee_pose.target"])
            self._set_posture_target(values["tasks.posture.target"])
        except ControlError as error:  # run_node reports ValueError without a traceback
            raise ValueError(f"{NAME}: {error}") from error
        self._solver = QPSolver(solver=values["qp_solver"])

    def _make_ramp(self, target: float, start: float | None = None) -> GammaRamp:
        ramp = GammaRamp(target if start is None else start, self._applied["gamma_ramp_time_s"],
                         self._applied["dt"])
        if start is not None:
            ramp.set_target(target)
        return ramp

    def _set_pose_target(self, value) -> None:
        if len(value) == 0:
            self._hold_pose = self._pose_from_state = True  # taken at the next tick
        else:
            self._pose.set_target(_pose_matrix(value))
            self._hold_pose = self._pose_from_state = False

    def _set_posture_target(self, value) -> None:
        if len(value) == 0:
            self._hold_posture = self._posture_from_state = True
        else:
            self._posture.set_target(value)
            self._hold_posture = self._posture_from_state = False

    # --- inputs ----------------------------------------------------------------------------

    def _on_joint_state(self, msg: JointState | bytes) -> None:
        arrival = time.perf_counter()
        try:
            if isinstance(msg, bytes):
                msg = self._io.decode(msg)
            q, v = self._io.read(msg, ("position", "velocity"))
        except JointStateError as error:
            self._reject_joint_state(error)
            return
        stamp_ns, last = _stamp_ns(msg.header.stamp), self._last_received_ns
        if stamp_ns == last:  # the lockstep driver asking again: the same answer, no second tick
            self.counters.repeats += 1
            if self._last_command is not None and self._last_command[0] == stamp_ns:
                self._command_pub.publish(self._last_command[1])
            return  # (still waiting for its τ̂e: it will be answered once)
        if last is not None and 0 < last - stamp_ns <= self._applied["joint_state_timeout_s"] * _NS:
            self._reject_joint_state(f"stamp {stamp_ns} ns is not after the previous one ({last} ns)", "stamp")
            return
        self._last_received_ns = stamp_ns
        if self._first_ns is None:
            self._first_ns = stamp_ns
        self.counters.joint_states += 1
        self._last_js_arrival = time.monotonic()
        pair_ns = stamp_ns if self._pair_same else last
        self._pending.append(_Sample(msg.header.stamp, stamp_ns, q, v, arrival, pair_ns))
        self._drain()

    def _on_external_torque(self, msg: JointState | bytes) -> None:
        try:
            if isinstance(msg, bytes):
                msg = self._io.decode(msg)
            (tau,) = self._io.read(msg, ("effort",))
        except JointStateError as error:
            self.counters.external_torques_rejected += 1
            self.rejections.count(EXTERNAL_TORQUE, error.cause)
            self._log("tau", f"rejected external torque "
                      f"({self.counters.external_torques_rejected} so far): {error}")
            return
        self.counters.external_torques += 1
        stamp_ns = _stamp_ns(msg.header.stamp)
        self._newest_tau = (stamp_ns, tau)
        self._tau[stamp_ns] = tau
        if len(self._tau) > _TAU_BUFFER:
            self._tau.popitem(last=False)
        self._drain()

    def _on_target_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        values = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)
        if msg.header.frame_id != self._target_frame:
            reason = f"frame_id must be {self._target_frame!r}, got {msg.header.frame_id!r}"
        elif not np.all(np.isfinite(values)):
            reason = f"non-finite value in {values.tolist()}"
        else:
            reason = _quaternion_reason(TARGET_POSE, values[3:])
        if reason is not None:
            self._reject_target_pose(reason, "frame" if reason.startswith("frame_id") else "value")
            return
        self.counters.target_poses += 1
        self._pose_request = _pose_matrix(values)

    def _reject_target_pose(self, reason, cause: str) -> None:
        self.counters.target_poses_rejected += 1
        self.rejections.count(TARGET_POSE, cause)
        self._log("target", f"rejected target pose: {reason}")

    def _reject_joint_state(self, reason, cause: str | None = None) -> None:
        self.counters.joint_states_rejected += 1
        self.rejections.count(JOINT_STATES, cause or getattr(reason, "cause", "invalid"))
        self._log("joint_state",
                  f"rejected joint state ({self.counters.joint_states_rejected} so far): {reason}")

    def _log(self, key: str, text: str, error: bool = False) -> None:
        """Log at most once per second per ``key``.

        Throttled by hand: rclpy's ``throttle_duration_sec`` inspects the caller's frame on every
        call (measured ≈ 270 µs here), too slow on a path that may run every 1 ms tick.
        """
        now = time.monotonic()
        if now - self._logged.get(key, -math.inf) < _LOG_PERIOD_S:
            return
        self._logged[key] = now
        if error:  # one call site per severity: rclpy refuses a call site that changes it
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)

    # --- pairing ---------------------------------------------------------------------------

    def _drain(self) -> None:
        """Tick on the held joint states, oldest first, as soon as each may go."""
        while self._pending:
            sample = self._pending[0]
            matched = self._tau.get(sample.pair_ns)
            if matched is None and self._should_wait(sample):
                break
            self._pending.popleft()
            self._process(sample, matched)
        if self._flush_timer is not None:
            # The timer runs only while something waits, so a node in step costs nothing.
            if self._pending and self._flush_timer.is_canceled():
                self._flush_timer.reset()
            elif not self._pending and not self._flush_timer.is_canceled():
                self._flush_timer.cancel()

    def _should_wait(self, sample: _Sample) -> bool:
        timeout = self._applied["sync_timeout_s"]
        if (timeout <= 0.0 or not self._state.use_external_torque or sample.pair_ns is None
                or len(self._pending) > _MAX_PENDING or self._is_tau_stale(sample.stamp_ns)):
            return False
        if self._newest_tau is not None and self._newest_tau[0] > sample.pair_ns:
            return False  # a later τ̂e came first: the matching one was skipped
        return time.perf_counter() - sample.arrival < timeout

    def _is_tau_stale(self, stamp_ns: int) -> bool:
        # Before any τ̂e, count from the first joint state: the estimator is expected from then on.
        reference = self._newest_tau[0] if self._newest_tau is not None else self._first_ns
        return stamp_ns - reference > self._applied["external_torque_timeout_s"] * _NS

    def _configure_flush_timer(self) -> None:
        if self._flush_timer is not None:
            self.destroy_timer(self._flush_timer)
            self._flush_timer = None
        timeout = self._applied["sync_timeout_s"]
        if timeout > 0.0:
            self._flush_timer = self.create_timer(timeout, self._drain, clock=self._steady,
                                                  autostart=False)

    def _external_torque(self, sample: _Sample, matched) -> np.ndarray:
        """τ̂e for this tick: the match, else the newest, else (stale or none) zero."""
        if self._applied["sync_timeout_s"] > 0.0 and self._state.use_external_torque:
            if sample.pair_ns is None:  # the first state, paired with the previous: none yet
                self._tick["external_torque_stale"] = False
                return np.zeros(self._state.nv)
            if matched is not None:
                self.counters.sync_matched += 1
            else:
                self.counters.sync_missed += 1
        stale = matched is None and (self._newest_tau is None or self._is_tau_stale(sample.stamp_ns))
        self._tick["external_torque_stale"] = stale and self._state.use_external_torque
        if stale:
            if self._state.use_external_torque:
                self.counters.external_torque_stale += 1
                self._log("stale", "external torque stale: controlling with tau_hat_e = 0")
            return np.zeros(self._state.nv)
        return matched if matched is not None else self._newest_tau[1]

    # --- the tick --------------------------------------------------------------------------

    def _process(self, sample: _Sample, matched) -> None:
        start = time.perf_counter()
        self._apply_changes()
        self._restart_on_gap(sample.stamp_ns)
        self._last_processed_ns = sample.stamp_ns
        tau_ext = self._external_torque(sample, matched)
        effort = self._control(sample, tau_ext)
        try:
            msg = self._io.encode(sample.stamp, position=sample.q, effort=effort)
        except JointStateError as error:  # cannot happen after the checks; never send garbage
            self._log("command", f"not commanding: {error}", error=True)
            return
        self._command_pub.publish(msg)
        self._last_command = (sample.stamp_ns, msg)
        self.counters.commands += 1
        end = time.perf_counter()
        self.tick_times_us.append((end - start) * 1e6)
        self.latencies_us.append((end - sample.arrival) * 1e6)
        self.timing.add(self._tick.get("dynamics_time_us", float("nan")),
                        self._tick.get("qp_time_us", float("nan")), (end - sample.arrival) * 1e6)

    def _control(self, sample: _Sample, tau_ext: np.ndarray) -> np.ndarray:
        """τʳ of this tick, or the fallback torque when the QP gives nothing usable."""
        try:
            t0 = time.perf_counter()
            self._state.update(sample.q, sample.v, tau_ext)
            self._tick["dynamics_time_us"] = (time.perf_counter() - t0) * 1e6
            self._apply_targets()
            for task, name in ((self._pose, _GAMMAS[0]), (self._posture, _GAMMAS[1])):
                if not self._ramps[name].done:  # the setter validates: skip it when steady
                    task.gamma = self._ramps[name].step()
            t0 = time.perf_counter()
            problem = build_qp(self._state, (self._pose, self._posture),
                               self._constraints.values())
            qdd_r = self._solver.solve(problem)
            tau = compute_torque(self._state, qdd_r)
            self._tick["qp_time_us"] = (time.perf_counter() - t0) * 1e6
            if not np.all(np.isfinite(tau)):
                raise NoSolutionFound(problem, "non-finite torque")
        except NoSolutionFound as error:
            return self._fallback(error.status)
        except (ControlError, DynamicsError) as error:
            return self._fallback(str(error))
        damper = problem.rows_of(self._constraints["joint_limit"])
        # The active rows are counted when a status is published (10-50 Hz), not every tick.
        self._tick.update(fallback=False, solution=(problem, qdd_r), damper_rows=damper.stop - damper.start)
        return tau

    def _active_rows(self, problem, qdd_r: np.ndarray) -> dict:
        """Rows of each constraint that q̈ʳ holds at their bound (slack < _ACTIVE_SLACK)."""
        slack = problem.h - problem.G @ qdd_r
        return {prefix: int(np.count_nonzero(slack[problem.rows_of(c)] < _ACTIVE_SLACK))
                for prefix, c in self._constraints.items()}

    def _fallback(self, reason: str) -> np.ndarray:
        self.counters.fallbacks += 1
        self._tick.update(fallback=True, fallback_reason=reason, solution=None)
        self._log("fallback", f"QP failed ({reason}): fallback torque "
                              f"({self.counters.fallbacks} so far)", error=True)
        return fallback_torque(self._state, self._applied["fallback.damping"])

    def _apply_targets(self) -> None:
        """Targets queued since the last tick, and those to take from this tick's state."""
        if self._pose_request is not None:
            self._pose.set_target(self._pose_request)
            self._pose_request = None
            self._hold_pose = self._pose_from_state = False
        if self._hold_pose:
            self._pose.set_target_from_state(self._state)
            self._hold_pose = False
        if self._hold_posture:
            self._posture.set_target_from_state(self._state)
            self._hold_posture = False

    def _restart_on_gap(self, stamp_ns: int) -> None:
        if self._last_processed_ns is None:
            return
        gap = abs(stamp_ns - self._last_processed_ns)
        limit = self._applied["joint_state_timeout_s"] * _NS
        if gap <= limit:
            return
        self.counters.restarts += 1
        self._hold_pose, self._hold_posture = self._pose_from_state, self._posture_from_state
        self._constraints["joint_limit"].reset()
        # τ̂e from before the gap (or from a previous run, on a jump back) must not be used.
        for old in [t for t in self._tau if abs(t - stamp_ns) > limit]:
            del self._tau[old]
        if self._newest_tau is not None and abs(self._newest_tau[0] - stamp_ns) > limit:
            self._newest_tau = None
        self._first_ns = stamp_ns
        self._log("restart", f"joint-state stamps jumped by {gap / _NS:.3f} s: controller restarted")

    # --- parameters ------------------------------------------------------------------------

    def _apply_changes(self) -> None:
        changes = self._params.take_changes()
        if not changes:
            return
        self._applied.update(changes)
        for name, value in changes.items():
            prefix = name.split(".")[1] if name.startswith("constraints.") else None
            if name in _GAMMAS:
                self._ramps[name] = self._make_ramp(value, start=self._ramps[name].value[0])
            elif name == "gamma_ramp_time_s":
                self._ramps = {g: self._make_ramp(r.target[0], start=r.value[0])
                               for g, r in self._ramps.items()}
            elif prefix is not None:
                self._constraints[prefix] = _CONSTRAINTS[prefix](self._applied)
            else:
                self._apply_change(name, value)

    def _apply_change(self, name: str, value) -> None:
        task, _, gain = name.partition(".")[2].partition(".")
        if name == "use_external_torque":
            self._state.use_external_torque = bool(value)
        elif name == "sync_timeout_s":
            self._configure_flush_timer()
        elif name == "tasks.ee_pose.target":
            self._set_pose_target(value)
        elif name == "tasks.posture.target":
            self._set_posture_target(value)
        elif gain in _GAINS:  # validated by the callback, so the core's setter accepts it
            setattr(self._pose if task == "ee_pose" else self._posture, gain, value)
        # Other names (timeouts, fallback.damping) are read from self._applied when used.

    # --- outputs ---------------------------------------------------------------------------

    def _joint_states_stale(self) -> bool:
        limit = self._applied["joint_state_timeout_s"]
        return self._last_js_arrival is None or time.monotonic() - self._last_js_arrival > limit

    def _status(self, topic: str) -> DiagnosticStatus:
        # ERROR while the last tick fell back, and also when one fell back since this topic's last
        # report: a single failed tick between two reports is not missed.
        tick = self._tick
        fallback = bool(tick.get("fallback")) or self.counters.fallbacks > self._reported_fallbacks[topic]
        self._reported_fallbacks[topic] = self.counters.fallbacks
        js_stale, tau_stale = self._joint_states_stale(), bool(tick.get("external_torque_stale"))
        problems = [text for flag, text in (
            (fallback, f"fallback torque: {tick.get('fallback_reason', '')}"),
            (js_stale, "no joint states: not commanding"),
            (tau_stale, "external torque stale: treated as zero")) if flag]
        level = (DiagnosticStatus.ERROR if fallback else
                 DiagnosticStatus.WARN if problems else DiagnosticStatus.OK)
        result = self._solver.last_result
        solution = tick.get("solution")  # this tick's problem and q̈ʳ: statuses run between ticks
        active = self._active_rows(*solution) if solution is not None else {}
        times = np.array(self.tick_times_us) if self.tick_times_us else np.zeros(1)
        values = {
            "qp_time_us": f"{tick.get('qp_time_us', 0.0):.1f}",
            "osqp_time_us": f"{(result.run_time if result else 0.0) * 1e6:.1f}",
            "iterations": str(result.iterations if result else 0),
            "active_constraints": str(sum(active.values())),
            **{f"active.{prefix}": str(n) for prefix, n in active.items()},
            "joint_limit_rows": str(tick.get("damper_rows", 0)),
            "gamma.ee_pose": f"{self._pose.gamma[0]:.4f}",
            "gamma.posture": f"{self._posture.gamma[0]:.4f}",
            "gamma_target.ee_pose": f"{self._ramps[_GAMMAS[0]].target[0]:.4f}",
            "gamma_target.posture": f"{self._ramps[_GAMMAS[1]].target[0]:.4f}",
            "fallback": str(bool(tick.get("fallback"))).lower(),
            "fallback_count": str(self.counters.fallbacks),
            "fallback_reason": tick.get("fallback_reason", ""),
            "external_torque_stale": str(tau_stale).lower(),
            "joint_states_stale": str(js_stale).lower(),
            "use_external_torque": str(self._state.use_external_torque).lower(),
            "tick_time_us_median": f"{np.median(times):.1f}",
            "tick_time_us_max": f"{times.max():.1f}",
            "commands": str(self.counters.commands),
        }
        values.update(self._task_errors())
        return DiagnosticStatus(level=level, name=NAME, message="; ".join(problems) or "solving",
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _task_errors(self) -> dict:
        if self._state.terms is None or self._pose.target_pose is None:
            return {}
        error = self._pose.compute_error(self._state)
        return {"ee_position_error_mm": f"{np.linalg.norm(error[:3]) * 1e3:.3f}",
                "ee_orientation_error_deg": f"{np.degrees(np.linalg.norm(error[3:])):.3f}"}

    def _publish_status(self) -> None:
        self._status_pub.publish(self._status(STATUS))

    def _publish_diagnostics(self) -> None:
        status = self._status(DIAGNOSTICS)
        now, commands = time.monotonic(), self.counters.commands
        start, before = self._diag_window
        self._diag_window = (now, commands)
        status.values += [KeyValue(key=k, value=str(v))
                          for k, v in {**dataclasses.asdict(self.counters), **self.rejections.key_values()}.items()]
        status.values.append(KeyValue(key="command_rate_hz",
                                      value=f"{(commands - before) / max(now - start, 1e-9):.1f}"))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def publish_final_report(self) -> None:
        """The diagnostics once more on stop, acknowledged by reliable readers (a recorder)
        within 0.5 s: the last counts of a run, which the experiments check."""
        self._publish_diagnostics()
        self._diag_pub.wait_for_all_acked(Duration(seconds=0.5))

    def destroy_node(self):
        path = self.timing.save()
        if path is not None:
            self.get_logger().info(f"timing of {len(self.timing)} ticks written to {path}")
        return super().destroy_node()


#: Constraint name (parameter prefix ``constraints.<name>.``) → its factory from the parameters.
_CONSTRAINTS = {
    "torque_limit": lambda v: TorqueLimit(v["constraints.torque_limit.fraction"]),
    "velocity_limit": lambda v: VelocityLimit(v["constraints.velocity_limit.fraction"],
                                              _gain(v["constraints.velocity_limit.gain"])),
    "joint_limit": lambda v: JointLimitDamper(v["constraints.joint_limit.d_i"],
                                              v["constraints.joint_limit.d_s"],
                                              v["constraints.joint_limit.xi_off"],
                                              _gain(v["constraints.joint_limit.gain"])),
}


def main(args=None) -> int:
    """Entry point of ``ros2 run kinova_safe_compliance qp_controller``."""
    return run_node(QpControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

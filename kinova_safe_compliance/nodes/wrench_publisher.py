"""The ``wrench_publisher`` node: an ATI Net F/T or Axia box, over RDT, to ``/ft_sensor/wrench``.

A thin adapter around :class:`~kinova_safe_compliance.rdt.RdtClient`: it starts the stream,
publishes the newest record as a ``geometry_msgs/WrenchStamped`` in ``frame_id``, serves
``~/bias`` and reports on ``/diagnostics``. The decisions it takes, and why:

* Receiving. rclpy cannot wait on a file descriptor, so a reader thread blocks in ``select`` on
  the client's socket, drains it as soon as a datagram arrives and publishes from that thread
  every record it found (two or three after a late wake-up: 3.9 % of 10 000 records on an idle
  machine when only the newest was published).
  Measured on the project's 2-core machine against a 1 kHz box in another process (10 s runs,
  shared machine): a 0.5 ms rclpy timer draining the socket republished 963-987 Hz at 67-85 % of
  a core; a thread waking the executor through a guard condition 915-994 Hz at 75-77 %; a reader
  thread publishing itself 993-997 Hz at 29-30 %, with the lowest latency. So: the thread.
  Services, parameters, joint states and diagnostics stay on the executor; one lock guards the
  client and the counters. ``poll_period_s > 0`` spaces the drains instead (a box streaming
  at 7 kHz does not need 7000 wake-ups a second: the newest record of each drain is published).
* Fault status. A record whose status decodes to ERROR (saturation, a hardware fault) is not
  published: its counts are clipped or meaningless, and a consumer given a wrong wrench cannot
  know it, whereas a missing one shows as a stale stream (the estimator then falls back to the
  residual). Diagnostics say ERROR with the status names. WARN records (a latched monitor
  condition, "healthy" per ATI) are published.
* Silence. No valid record for ``silence_timeout_s`` (wall time, because a silent box carries no
  stamp) makes diagnostics ERROR, and the start request is re-sent every ``silence_timeout_s``
  (the start itself may have been lost, or the box rebooted), so the node reconnects by itself.
  A re-sent start keeps the datagrams already waiting: they arrived after the silence was judged.
  A pending socket error is not a waiting datagram: with nothing at the address, each start
  comes back as ICMP "port unreachable", which makes the socket readable (the node used to take
  that for records and said "records from ... again" after every re-sent start).
* Link events, one log line each, once per event: "no box at ADDR" when the client counts an
  ICMP destination-unreachable error and no record came since; "no record from ADDR" on silence
  before any record; "lost the stream from ADDR" on silence after records (counted in
  ``streams_lost``); "records from ADDR" when records arrive after any of these (and at the
  first record). A real box streams only to the newest requester, so when another client takes
  the stream this node just sees silence; it takes the stream back with its re-sent start, and
  the first record after it tells what happened: rdt_sequence going on means the records were
  lost on the way; a new stream with ft_sequence (never reset by a start) further on means the
  box went on running (another client's start, or a stop); ft_sequence going back means it
  rebooted. Two clients that both re-send on silence take the stream from each other in turn:
  each loss is logged and counted.
* Start gate. With ``min_subscribers > 0`` the first start request waits until that many
  subscribers are matched on ``/ft_sensor/wrench``: a best-effort sample published before a
  subscriber matched is lost to it, and in lockstep the estimator and a recorder must both get
  the first wrench (the driver's own gate waits for this node's stream in turn). Silence is
  counted from the start request, ``~/bias`` is refused until then, and the gate stays open.
* Stamps. ``receive_time``: the node clock when the record was read (what a real box allows:
  RDT carries no time). ``sequence``: ``ft_sequence × sequence_period_s``; the simulated box
  advances ft_sequence by 7 per 1 ms step, so with the default 1/7000 s the stamp is the
  simulation time of the step and the estimator pairs joint states and wrenches by stamp,
  deterministically. The u32 ft_sequence rollover is unwrapped.
* Tool weight. With ``tool_mass_kg > 0`` the static gravity wrench of a tool beyond the sensor,
  from the sensor orientation of the newest ``/gen3/joint_states`` (Pinocchio, frame
  ``ft_frame``), is subtracted. Without a fresh joint state (younger than
  ``silence_timeout_s``) the record is not published rather than published uncompensated.
  Tool inertia (dynamic loads) is not compensated, and the box must be biased without the tool.
"""

from __future__ import annotations

import dataclasses
import select
import threading
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.nodes.common import (
    ContractParameters,
    JointStateError,
    JointStateIO,
    qos_for,
    run_node,
)
from kinova_safe_compliance.nodes.common.spin import HotPublisher
from kinova_safe_compliance.nodes.common.wrench import WrenchIO
from kinova_safe_compliance.rdt import RdtClient, RdtError, StatusLevel
from kinova_safe_compliance.rejections import RejectionCounts

__all__ = ["Counters", "WrenchPublisherNode", "main", "tool_gravity_wrench"]

NAME = "wrench_publisher"
WRENCH, JOINT_STATES, DIAGNOSTICS = "/ft_sensor/wrench", "/gen3/joint_states", "/diagnostics"
MODEL_FRAME = "ft_frame"  # the sensor's measuring frame in the Pinocchio model

_NS = 1_000_000_000
_U32 = 2**32
_HOUSEKEEPING_PERIOD = 0.02  # [s] silence checks; well below any sensible silence_timeout_s
_SELECT_TIMEOUT = 0.05  # [s] the reader looks at the stop flag at least this often
# The link to the box, as diagnostics' "link" says; every change is logged once (module docstring).
_HOLDING, _STARTING, _STREAMING = "holding", "starting", "streaming"
_SILENT, _LOST, _NO_BOX = "silent", "lost", "no_box"
_LEVELS = {StatusLevel.OK: DiagnosticStatus.OK, StatusLevel.WARN: DiagnosticStatus.WARN,
           StatusLevel.ERROR: DiagnosticStatus.ERROR}


@dataclasses.dataclass
class Counters:
    """What the node did with the records the client accepted, reported in diagnostics."""

    published: int = 0
    fault_withheld: int = 0           # status ERROR: not published
    uncompensated_withheld: int = 0   # tool compensation on, no fresh joint state
    non_finite_withheld: int = 0      # cannot happen with finite inputs; guarded anyway
    start_requests: int = 0           # 0x0002 sent: the first, re-sends while silent, biases
    start_failures: int = 0           # a request that could not be sent (nobody at the address)
    streams_lost: int = 0             # silence after records: another client took it, or the box stopped
    biases: int = 0
    joint_states_rejected: int = 0
    reader_errors: int = 0            # unexpected exceptions in the reader thread, survived


def tool_gravity_wrench(mass: float, com, gravity_ft) -> np.ndarray:
    """The wrench a static tool's weight applies on the robot at the sensor (contract sign).

    Args:
        mass: Tool mass m [kg].
        com: Tool centre of mass c in ``ft_frame`` [m], shape (3,).
        gravity_ft: Gravity in ``ft_frame`` axes, ⁰R_ftᵀ g [m/s²], shape (3,).

    Returns:
        ``[F; c × F]`` with F = m ⁰R_ftᵀ g [N, N·m], moments about the ``ft_frame`` origin.
    """
    force = mass * np.asarray(gravity_ft, dtype=float)
    return np.concatenate([force, np.cross(np.asarray(com, dtype=float), force)])


class _SequenceClock:
    """ft_sequence → stamp [ns], unwrapping the u32 rollover (every 7.1 days at 7 kHz)."""

    def __init__(self, period_s: float):
        self._period_ns = period_s * _NS
        self._wraps, self._last = 0, None

    def stamp_ns(self, ft_sequence: int) -> int:
        if self._last is not None and self._last - ft_sequence > _U32 // 2:
            self._wraps += 1
        self._last = ft_sequence
        # Rounded to the ns: 7k × (1/7000 s) lands on k ms exactly, like the simulation clock.
        return round((ft_sequence + self._wraps * _U32) * self._period_ns)


def _validate(values: dict) -> str | None:
    com = list(values["tool_com_m"])
    if len(com) != 3:
        return f"tool_com_m must have 3 values (x, y, z in ft_frame) [m], got {len(com)}: {com}"
    if any(abs(x) > 1.0 for x in com):
        return f"tool_com_m must lie within 1 m of the ft_frame origin on each axis [m], got {com}"
    for name in ("sensor_address", "frame_id"):
        if not values[name].strip():
            return f"{name} must not be empty"
    silence, poll = values["silence_timeout_s"], values["poll_period_s"]
    if silence <= 2.0 * poll:  # records are read once per poll period: that is not silence
        return (f"silence_timeout_s ({silence} s) must exceed 2 * poll_period_s ({poll} s), "
                "or every pause between drains would count as a silent box")
    return None


class WrenchPublisherNode(Node):
    """Publishes the F/T box's wrench at the stream rate; see the module docstring.

    Args:
        **kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).

    Raises:
        ValueError: a parameter value is invalid, or the sensor address cannot be resolved.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self._params = ContractParameters(self, NAME, validator=_validate)
        values = self._params.values
        try:
            self._client = RdtClient(values["sensor_address"], values["sensor_port"],
                                     values["counts_per_force"], values["counts_per_torque"],
                                     device=values["device"])
        except RdtError as error:
            raise ValueError(str(error)) from None
        self.counters = Counters()
        self.rejections = RejectionCounts()  # per input and cause, in diagnostics
        self._lock = threading.Lock()  # the client and the counters: reader vs executor
        self._poll_period = values["poll_period_s"]
        self.realtime_priority = values["realtime_priority"]  # run_node applies it, reader thread included
        self._sequence_clock = (_SequenceClock(values["sequence_period_s"])
                                if values["stamp_mode"] == "sequence" else None)
        self._wire = WrenchIO(values["frame_id"])  # published as CDR bytes (nodes.common.wrench)
        self._io = JointStateIO()
        self._dynamics = self._joint_sub = None
        self._gravity_ft = None  # (⁰R_ftᵀ g [m/s²], arrival [s]) of the newest joint state
        self._last_sample = None
        self._last_record_time = self._last_start_time = time.monotonic()
        self._silent = False
        self._last_error = ""
        self._min_subscribers = values["min_subscribers"]
        self._holding = self._min_subscribers > 0  # the start gate (module docstring)
        self._link = _HOLDING if self._holding else _STARTING
        self._unreachable_seen = 0  # the client's ICMP error count at the last link check
        self._loss = None  # (rdt_sequence, ft_sequence, time) of the newest record when the stream was lost

        # In-process to a composed graph's estimator (nodes.common.spin), else DDS.
        self._pub = HotPublisher(self.create_publisher(WrenchStamped, WRENCH, qos_for(WRENCH)))
        self.hot_publishers = [self._pub]
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos_for(DIAGNOSTICS))
        self.create_service(Trigger, "~/bias", self._on_bias)
        self._update_tool_subscription()
        if self._holding:
            self.get_logger().info(f"holding the stream until {self._min_subscribers} subscribers "
                                   f"are matched on {WRENCH}")
        else:
            self._send_start()
        # Steady clocks: a silent box must be noticed even when /clock stops (lockstep pause).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(_HOUSEKEEPING_PERIOD, self._housekeeping, clock=steady)
        period = 1.0 / float(load_contract().topic(DIAGNOSTICS)["rate_hz"])
        self._diag_window = (time.monotonic(), 0, 0, 0)
        self.create_timer(period, self._publish_diagnostics, clock=steady)
        self._stopping = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name=f"{NAME}_rdt", daemon=True)
        self._reader.start()

    # --- the reader thread: socket → wrench ------------------------------------------------

    def _read_loop(self) -> None:
        fd, next_drain = self._client.fileno(), 0.0
        while not self._stopping.is_set():
            try:
                wait = next_drain - time.monotonic()
                if wait > 0.0 and self._stopping.wait(wait):
                    break
                readable, _, _ = select.select([fd], [], [], _SELECT_TIMEOUT)
                if readable and not self._stopping.is_set():
                    self._receive()
                    next_drain = time.monotonic() + self._poll_period
            except Exception as error:  # a reader that died would stop the stream for good
                if self._stopping.is_set() or not self.context.ok():
                    break
                self.counters.reader_errors += 1
                self.get_logger().error(f"RDT reader: {error!r}", throttle_duration_sec=1.0)
                self._stopping.wait(0.01)  # no hot loop if the error repeats

    def poll_on_loop(self):
        """Give the socket to the :class:`~kinova_safe_compliance.nodes.common.spin.FastLoop` this
        node shares with others (``bringup --composed``): the reader thread stops, and the loop
        calls the returned function on each of its turns (non-blocking, ``poll_period_s`` kept).

        In one process the thread cost the loop's thread more than its own work: each datagram
        made it take the GIL in the middle of the others' ticks (the controller's QP took 327 µs at
        the median against 169 µs with a drain every 5 ms, ``scripts/bench --composed``).
        """
        self._stopping.set()
        self._reader.join(timeout=1.0)
        self._stopping = threading.Event()  # the thread is done, the node is not: destroy_node closes
        next_drain = 0.0

        def poll() -> None:
            nonlocal next_drain
            now = time.monotonic()
            if now >= next_drain and self._receive():
                next_drain = now + self._poll_period
        return poll

    def _receive(self) -> bool:
        """Drain the socket and publish; whether there was anything."""
        with self._lock:
            samples = self._client.drain_all()
            if not samples:
                return False
            now = time.monotonic()
            if self._link != _STREAMING:
                self._records_again(samples[0], now)
            self._last_sample, self._last_record_time = samples[-1], now
            # poll_period_s = 0 republishes every record, also those of a burst (a late wake-up
            # of this thread finds two or three); > 0 publishes the newest of each drain.
            for sample in samples if self._poll_period == 0.0 else samples[-1:]:
                self._handle(sample, now)
        return True

    def _handle(self, sample, now: float) -> None:
        if sample.status.level is StatusLevel.ERROR:
            self.counters.fault_withheld += 1
            return
        wrench = self._compensate(sample.wrench, now)
        if wrench is None:
            self.counters.uncompensated_withheld += 1
        elif not np.all(np.isfinite(wrench)):
            self.counters.non_finite_withheld += 1
        else:
            self._publish(wrench, sample.ft_sequence)

    def _compensate(self, wrench: np.ndarray, now: float) -> np.ndarray | None:
        values = self._params.values  # one consistent snapshot: the callback swaps the dict
        mass = values["tool_mass_kg"]
        if mass <= 0.0:
            return wrench
        gravity = self._gravity_ft  # read once: the executor replaces it
        if not self._is_fresh(gravity, now):
            return None
        return wrench - tool_gravity_wrench(mass, values["tool_com_m"], gravity[0])

    def _is_fresh(self, gravity, now: float) -> bool:
        return gravity is not None and now - gravity[1] <= self._params.values["silence_timeout_s"]

    def _publish(self, wrench: np.ndarray, ft_sequence: int) -> None:
        if self._sequence_clock is None:
            stamp = self.get_clock().now().to_msg()
        else:
            ns = self._sequence_clock.stamp_ns(ft_sequence)
            stamp = Time(sec=ns // _NS, nanosec=ns % _NS)
        self._pub.publish(self._wire.encode(stamp, wrench.tolist()))  # finite: checked upstream
        self.counters.published += 1

    # --- the executor: joint states, bias, silence, diagnostics ------------------------------

    def _on_joint_state(self, raw: bytes) -> None:
        try:
            (q,) = self._io.read(self._io.decode(raw), ("position",))
        except JointStateError as error:
            self.counters.joint_states_rejected += 1
            line = self.rejections.reject(JOINT_STATES, error, time.monotonic())
            if line is not None:
                self.get_logger().warning(line)
            return
        self._dynamics.compute(q, np.zeros(self._io.n))
        rotation = self._dynamics.frame_pose(MODEL_FRAME)[:3, :3]
        self._gravity_ft = (rotation.T @ self._gravity, time.monotonic())

    def _update_tool_subscription(self) -> None:
        # Subscribed only while compensating: 1 kHz of joint states costs CPU for nothing else.
        wanted = self._params.values["tool_mass_kg"] > 0.0
        if wanted and self._joint_sub is None:
            if self._dynamics is None:
                self._dynamics = Gen3Dynamics()
                self._gravity = self._dynamics.model.gravity.linear.copy()
            self._joint_sub = self.create_subscription(  # CDR bytes: decoded inside the node's checks
                JointState, JOINT_STATES, self._on_joint_state, qos_for(JOINT_STATES), raw=True)
        elif not wanted and self._joint_sub is not None:
            self.destroy_subscription(self._joint_sub)
            self._joint_sub, self._gravity_ft = None, None

    def _on_bias(self, request, response):
        if self._holding:  # the bias restarts the stream, which the gate holds back
            response.success = False
            response.message = f"bias not sent: holding the stream until {self._min_subscribers} subscribers listen"
            return response
        with self._lock:
            try:
                self._client.bias(restart=True)  # 0x0042, then the start again
            except RdtError as error:
                self._last_error = str(error)
                response.success, response.message = False, f"bias not sent: {error}"
                return response
            self.counters.biases += 1
            self.counters.start_requests += 1
        response.success = True
        response.message = ("software bias (RDT 0x0042) sent, then streaming restarted (0x0002); "
                            "RDT has no acknowledgement: the records that follow show the result")
        self.get_logger().info(response.message)
        return response

    def _send_start(self, discard_pending: bool = True) -> None:
        self._last_start_time = time.monotonic()
        with self._lock:
            try:
                self._client.start(discard_pending=discard_pending)
                self.counters.start_requests += 1
            except RdtError as error:  # e.g. nobody listens yet: keep trying while silent
                self.counters.start_failures += 1
                self._last_error = str(error)

    def _housekeeping(self) -> None:
        if "tool_mass_kg" in self._params.take_changes():
            self._update_tool_subscription()
        if self._holding:
            self._open_gate_when_matched()
            return
        now = time.monotonic()
        timeout = self._params.values["silence_timeout_s"]
        # Datagrams waiting mean a busy reader, not a silent box (a pending ICMP error is none).
        silent = now - self._last_record_time > timeout and not self._datagram_waiting()
        with self._lock:  # the reader may have taken records since: judge on its latest time
            silent = silent and now - self._last_record_time > timeout
            self._judge_link(silent, timeout)
        self._silent = silent
        if silent and now - self._last_start_time >= timeout:
            # A record may have come in since the check above: it is new, keep it. (In lockstep
            # the stream pauses whenever the graph does; a discarded record was a lost step.)
            self._send_start(discard_pending=False)

    def _open_gate_when_matched(self) -> None:
        matched = self._pub.get_subscription_count()
        if matched < self._min_subscribers:
            return
        self._holding, self._link = False, _STARTING
        self.get_logger().info(f"{matched} subscribers matched on {WRENCH}: starting the stream")
        self._send_start()
        self._last_record_time = self._last_start_time  # silence counts from the start request

    def _datagram_waiting(self) -> bool:
        with self._lock:
            return self._client.datagram_waiting()  # reads and counts a pending ICMP error

    def _judge_link(self, silent: bool, timeout: float) -> None:
        """Log and count a change of the link seen from the housekeeping timer (lock held)."""
        name, log = self._sensor_name(), self.get_logger()
        resend = f"re-sending the start request every {timeout} s"
        if silent and self._link == _STREAMING:
            self._link = _LOST
            self.counters.streams_lost += 1
            last = self._last_sample
            self._loss = (last.rdt_sequence, last.ft_sequence, self._last_record_time)
            log.warning(f"lost the stream from {name} (another client took it, or the box "
                        f"stopped): {resend} (loss {self.counters.streams_lost})")
            return
        unreachable = self._client.unreachable
        refused, self._unreachable_seen = unreachable > self._unreachable_seen, unreachable
        if refused and self._link not in (_STREAMING, _NO_BOX):
            self._link = _NO_BOX
            log.warning(f"no box at {name} (ICMP destination unreachable): {resend}")
        elif silent and self._link == _STARTING:
            self._link = _SILENT
            log.warning(f"no record from {name} for {timeout} s: {resend}")

    def _records_again(self, first, now: float) -> None:
        """Log the records that end a silence, a loss or a missing box, or begin the stream."""
        message = f"records from {self._sensor_name()}"
        if self._loss is not None:
            rdt, ft, since = self._loss
            message += f" again after {now - since:.3f} s: {self._after_loss(first, rdt, ft)}"
        self._link, self._loss = _STREAMING, None
        self.get_logger().info(message)

    @staticmethod
    def _after_loss(first, rdt: int, ft: int) -> str:
        """What the first record after a loss says about it (module docstring)."""
        ft_step = (first.ft_sequence - ft) % _U32
        if ft_step >= _U32 // 2:
            return (f"ft_sequence went back from {ft} to {first.ft_sequence}, "
                    "so the box restarted")
        if ft_step == 0:
            return "ft_sequence unchanged: the box has not sampled since (a paused simulator)"
        if first.rdt_sequence != 1 and 0 < (first.rdt_sequence - rdt) % _U32 < _U32 // 2:
            return (f"the same stream went on (rdt_sequence {rdt} to {first.rdt_sequence}): "
                    "its records were lost on the way")
        return (f"a new stream (rdt_sequence {first.rdt_sequence}) from the re-sent start; "
                f"ft_sequence +{ft_step}, so the box went on running: another client's start "
                "or a stop had ended the stream")

    def _sensor_name(self) -> str:
        values = self._params.values
        return f"{values['sensor_address']}:{values['sensor_port']}"

    def report(self) -> tuple[int, str, dict]:
        """The diagnostics of now: (level, message, values); values are strings by name."""
        with self._lock:
            rdt, node = self._client.counters, dataclasses.replace(self.counters)
            sample = self._last_sample
        counts = {**dataclasses.asdict(rdt), **dataclasses.asdict(node)}
        withheld = node.fault_withheld + node.uncompensated_withheld + node.non_finite_withheld
        params = self._params.values
        values = {k: str(v) for k, v in counts.items()}
        values.update(self.rejections.key_values())
        values.update(superseded=str(max(rdt.records - node.published - withheld, 0)),
                      silent=str(self._silent).lower(),
                      silent_for_s=f"{time.monotonic() - self._last_record_time:.3f}",
                      sensor=self._sensor_name(), device=self._client.device.value,
                      stamp_mode=params["stamp_mode"],
                      tool_compensation=str(params["tool_mass_kg"] > 0.0).lower(),
                      last_error=self._last_error, link=self._link,
                      holding_for_subscribers=str(self._holding).lower())
        if sample is not None:
            status = sample.status
            values.update(status_word=f"0x{status.word:08x}", status_level=status.level.name,
                          status_names=",".join(status.names),
                          saturated=str(status.saturated).lower(),
                          rdt_sequence=str(sample.rdt_sequence),
                          ft_sequence=str(sample.ft_sequence))
        return (*self._assess(sample, values), values)

    def _assess(self, sample, values: dict) -> tuple[int, str]:
        if self._holding:
            matched = self._pub.get_subscription_count()
            return DiagnosticStatus.OK, (f"holding the stream: {matched} of {self._min_subscribers} "
                                         f"subscribers matched on {WRENCH}")
        resent = f"start re-sent ({values['start_requests']} sent, {values['start_failures']} failed)"
        if self._link == _NO_BOX:
            return DiagnosticStatus.ERROR, (
                f"no box at {values['sensor']}: {values['unreachable']} ICMP destination "
                f"unreachable errors; {resent}")
        if self._silent and self._link == _LOST:
            return DiagnosticStatus.ERROR, (
                f"box silent for {values['silent_for_s']} s, the stream lost (another client "
                f"took it, or the box stopped; {values['streams_lost']} losses): {resent}")
        if self._silent:
            return DiagnosticStatus.ERROR, f"box silent for {values['silent_for_s']} s: {resent}"
        status = sample.status if sample is not None else None
        if status is not None and status.level is not StatusLevel.OK:
            withheld = "; records not published" if status.level is StatusLevel.ERROR else ""
            names = ", ".join(status.names)
            return _LEVELS[status.level], f"status 0x{status.word:08x} ({names}){withheld}"
        compensating = values["tool_compensation"] == "true"
        if compensating and not self._is_fresh(self._gravity_ft, time.monotonic()):
            return DiagnosticStatus.ERROR, ("tool compensation on, no fresh joint state: "
                                            "records not published")
        if sample is None:
            return DiagnosticStatus.OK, "waiting for the first record"
        return DiagnosticStatus.OK, "streaming"

    def _publish_diagnostics(self) -> None:
        level, message, values = self.report()
        now = time.monotonic()
        published, records, lost = (int(values[k]) for k in ("published", "records", "lost"))
        start, published_0, records_0, lost_0 = self._diag_window
        elapsed = max(now - start, 1e-9)
        self._diag_window = (now, published, records, lost)
        if level == DiagnosticStatus.OK and lost > lost_0:
            level = DiagnosticStatus.WARN
            message = f"{lost - lost_0} records lost in {elapsed:.1f} s"
        values = {"publish_rate_hz": f"{(published - published_0) / elapsed:.1f}",
                  "record_rate_hz": f"{(records - records_0) / elapsed:.1f}", **values}
        status = DiagnosticStatus(level=level, name=NAME, message=message,
                                  hardware_id=values["sensor"],
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def destroy_node(self):
        """Stop the reader, send the stop request and close the socket, then destroy the node."""
        stopping = getattr(self, "_stopping", None)
        if stopping is not None and not stopping.is_set():
            stopping.set()
            self._reader.join(timeout=1.0)
            with self._lock:
                try:
                    self._client.stop()
                except RdtError:
                    pass  # nobody listens: there is no stream to stop
                self._client.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Entry point of ``ros2 run kinova_safe_compliance wrench_publisher``."""
    return run_node(WrenchPublisherNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

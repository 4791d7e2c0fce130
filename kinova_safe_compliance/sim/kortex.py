"""The Kortex-like actuator and safety state machine of the simulated Gen3 (no MuJoCo, no ROS).

Behaviour (kortex_torque_mode.md; §n below):

* Start: SINGLE_LEVEL servoing, arm SERVOING_READY, every actuator in POSITION holding its pose.
* Cyclic commands (:meth:`KortexArm.refresh`) are accepted only in LOW_LEVEL, else rejected with
  WRONG_SERVOING_MODE (§4, §12.1). In LOW_LEVEL a POSITION actuator tracks the command's position,
  a TORQUE actuator applies its torque (motor side, no gravity compensation, §9).
* Switching an actuator to TORQUE or back to POSITION needs LOW_LEVEL and a *current* command
  (accepted in the latest step) whose position equals the measured one within
  ``switch_tolerance_deg`` (§2 step 5, §3): else CONTROL_WRONG_STARTING_POINT.
* Safeties (§6, §7; UG85 error thresholds), checked after every step while not in fault:
  FOLLOWING_ERROR when |measured − commanded position| exceeds the threshold (every actuator:
  "only active when in servoing state"), MAXIMUM_VELOCITY on |q̇|, MAXIMUM_TORQUE on |reading|.
* Watchdog (§8, the unverified part made explicit): when LOW_LEVEL commands stop while an
  actuator is in TORQUE, the last torque keeps being applied and the command's position stays
  stale, so a joint that moves trips FOLLOWING_ERROR; if none does, WATCHDOG_TRIGGERED is raised
  on the TORQUE actuators in the state returned by the N-th consecutive step without a command,
  N = round(watchdog_timeout / dt) (20 by default: see KortexConfig). Either way the actuators
  stop from the next step on.
* A fault latches: the arm goes IN_FAULT, leaves low level and every actuator goes to POSITION.
  The fault stop holds where the arm is *at the fault*, not the last commanded position: the
  hold target is the measured angle of the faulted state and the POSITION loop starts with the
  torque that was being applied as its hold torque (bumpless), except on a joint that torque was
  driving the way it moves faster than 1 deg/s (a runaway command: dropped); the hold torque
  fades (30 ms) as the loop's stiffness takes the load over. The loop is a damper, −2ζω M q̇,
  that brings the arm to rest, plus the stiffness that keeps it there: no
  joint moves faster than it did at the fault, and nothing snaps back. A deliberate departure
  from I#104 (§6: after a following error the actuator "will promptly go back to the initial
  position"): the return to a stale position is the hazard this stop removes (a 2 s old target
  was reached at 66-94 deg/s); Kortex's own wording for a joint fault is "robot stops" (I#144).
  Recovery is :meth:`clear_faults` (→ SERVOING_READY, holding where it stopped), then
  :meth:`start_torque_mode` (§7), whose first frame echoes the measured position and continues
  the hold's torque. That frame is the driver's, not the controller's: the call succeeds whether
  or not a controller streams, and with none (one restarted but not yet matched) the watchdog
  stops the arm again 20 steps later — call it once the controller's commands arrive (refused,
  WRONG_SERVOING_MODE, until then).

The POSITION mode's loop is :class:`~kinova_safe_compliance.sim.position_loop.PositionLoop`.
"""

from __future__ import annotations

import math

import numpy as np

from kinova_safe_compliance.description import RobotSpec
from kinova_safe_compliance.sim.config import DT, KortexConfig, PositionLoopConfig
from kinova_safe_compliance.sim.kortex_types import (
    ArmState, ControlMode, Fault, KortexCounters, KortexStatus, Result, ServoingMode)
from kinova_safe_compliance.sim.position_loop import PositionLoop, wrap

__all__ = ["KortexArm"]

_ACCEPTED = Result(True, "accepted")
# [rad/s] the fault stop keeps the applied torque of a joint slower than this whatever its sign
# (a held joint drifts either way); faster, only a torque against the motion is kept.
_STILL = math.radians(1.0)
# [s] time constant of the hold torque's fade: the loop's stiffness takes the load over (gravity
# sags the arm by < 0.1 deg, 20 Hz loop) 4x slower than the loop's own 8 ms, so the arm is at
# rest on the loop alone ~0.15 s after the fault, and a torque that was not a lasting load (a
# brace against a push that has ended) is gone as quickly.
_HOLD_FADE_S = 0.03
_HOLD_DECAY = math.exp(-DT / _HOLD_FADE_S)
_HOLD_ZERO = 1e-3  # [N.m] below this on every joint the hold torque is over


class KortexArm:
    """Servoing mode, arm state, per-actuator control mode, safeties, watchdog and counters.

    Args:
        config: safety thresholds, watchdog timeout, switch tolerance.
        loop: the POSITION-mode loop bandwidth and damping.
        spec: the robot's joint facts (actuator sizes).
        position: the measured joint angles at start [rad]; they become the hold targets.
    """

    def __init__(self, config: KortexConfig, loop: PositionLoopConfig, spec: RobotSpec,
                 position: np.ndarray):
        large = spec.large
        self._fe = math.radians(config.following_error_deg)
        self._v_max = np.radians(np.where(large, config.max_velocity_large_deg_s,
                                          config.max_velocity_small_deg_s))
        self._tau_max = np.where(large, config.max_torque_large, config.max_torque_small)
        self._tolerance = math.radians(config.switch_tolerance_deg)
        self._watchdog_steps = max(1, round(config.watchdog_timeout / DT))
        self.position_loop = PositionLoop(loop, spec.tau_max)
        self._tau_max_motor = np.asarray(spec.tau_max, dtype=float)
        # The fault stop's hold torque [N.m] on POSITION joints (0 until a fault sets it).
        self.hold_torque, self._holding = np.zeros(7), False
        # |error|, |q̇|, |reading| thresholds side by side: one vectorised check per step.
        self._limits = np.vstack([np.full(7, self._fe), self._v_max, self._tau_max])
        self._check, self._over = np.zeros((3, 7)), np.zeros((3, 7), dtype=bool)
        # What the feedback is compared with: [commanded position; 0; 0] (see update()).
        self._reference = np.zeros((3, 7))
        self.servoing_mode, self.arm_state = ServoingMode.SINGLE_LEVEL, ArmState.SERVOING_READY
        self.control_modes = np.full(7, ControlMode.POSITION, dtype=int)
        self.fault_bank_a = np.zeros(7, dtype=np.int64)
        self.commanded_position = self._reference[0]
        self.commanded_position[:] = position
        self.commanded_torque = np.zeros(7)
        self.measured_position = self.commanded_position.copy()
        self.applied_torque = np.zeros(7)
        self._accepted = self._rejected = self._missed = self._faults = 0
        self.frame_id, self.last_error = 0, ""
        self._current, self._silent = False, 0
        # start_torque_mode(at_first_command=True) waiting for its first cyclic command, and the
        # result of the switch made then (for the host to report; it clears it).
        self.torque_requested, self.torque_switch = False, None
        self._modes_changed()
        self._faults_changed()

    # ------------------------------------------------------------- configuration calls
    def set_servoing_mode(self, mode) -> Result:
        """Base.SetServoingMode. Leaving LOW_LEVEL puts every actuator in POSITION hold."""
        if mode not in (ServoingMode.SINGLE_LEVEL, ServoingMode.LOW_LEVEL):
            return Result(False, f"INVALID_PARAM: servoing mode {mode!r}; valid: "
                                 "SINGLE_LEVEL (2), LOW_LEVEL (3)")
        if self.arm_state == ArmState.IN_FAULT:
            if mode == ServoingMode.SINGLE_LEVEL:
                return Result(True, "SINGLE_LEVEL (arm still IN_FAULT)")
            return Result(False, "ROBOT_IN_FAULT: clear_faults first")
        if mode == ServoingMode.LOW_LEVEL and self.servoing_mode != mode:
            self.servoing_mode, self.arm_state = mode, ArmState.SERVOING_LOW_LEVEL
            self._current, self._silent = False, 0
        elif mode == ServoingMode.SINGLE_LEVEL:
            self.servoing_mode, self.arm_state = mode, ArmState.SERVOING_READY
            self.torque_requested = False
            self._set_modes(slice(None), ControlMode.POSITION)
        return Result(True, mode.name)

    def set_control_mode(self, device_id: int, mode) -> Result:
        """ActuatorConfig.SetControlMode for one actuator (device id 1..7 = joint_1..joint_7)."""
        if isinstance(device_id, bool) or not isinstance(device_id, (int, np.integer)) or not (
                1 <= device_id <= 7):
            return Result(False, f"INVALID_DEVICE: device id {device_id!r}; actuators are 1..7 "
                                 "(0 is the base, which has no control mode)")
        if mode not in (ControlMode.POSITION, ControlMode.TORQUE):
            return Result(False, f"INVALID_PARAM: control mode {mode!r}; simulated: "
                                 "POSITION (1), TORQUE (3)")
        failed = self._switch_precondition([device_id - 1])
        if failed is not None:
            return failed
        self._set_modes(device_id - 1, mode)
        return Result(True, f"joint_{device_id} {ControlMode(mode).name}")

    def start_torque_mode(self, at_first_command: bool = False) -> Result:
        """The Kortex sequence (§2): LOW_LEVEL servoing, a first frame equal to the feedback
        (position = measured, torque = the torque being applied, for continuity), then every
        actuator to TORQUE. Already in LOW_LEVEL, the current cyclic command is that frame. The
        actuators still in POSITION carry the torque they applied on as hold torque.

        Args:
            at_first_command: switch the actuators at the first accepted cyclic command instead
                of now. A Kortex client streams before it switches; when the stream comes from
                another process (the controller node, which waits for LOW_LEVEL), switching now
                would leave the first frame in force until that process starts, and its watchdog
                could trip first. Until then the actuators hold in POSITION (no watchdog); the
                switch's result is left in :attr:`torque_switch`.
        """
        if self.arm_state == ArmState.IN_FAULT:
            return Result(False, "ROBOT_IN_FAULT: clear_faults first")
        if self.servoing_mode == ServoingMode.SINGLE_LEVEL:
            self.set_servoing_mode(ServoingMode.LOW_LEVEL)
            self.commanded_position[:] = self.measured_position
            self.commanded_torque[:] = self.applied_torque
            self._current = True
            # The loop's target moves to where the arm is, so its spring no longer carries the
            # load: the torque being applied goes on as hold torque and fades as the spring takes
            # the load again (bumpless, as at a fault stop) until the first command switches the
            # actuators to TORQUE.
            np.copyto(self.hold_torque, np.where(self._position_mask, self.applied_torque, 0.0))
            self._holding = bool(self.hold_torque.any())
        if at_first_command and not self._all_torque:
            self.torque_requested = True
            return Result(True, "LOW_LEVEL servoing: TORQUE on joint_1..joint_7 at the first cyclic command")
        return self._switch_to_torque()

    def _switch_to_torque(self) -> Result:
        self.torque_requested = False
        failed = self._switch_precondition(range(7))
        if failed is not None:
            self.last_error = failed.message
            return failed
        self._set_modes(slice(None), ControlMode.TORQUE)
        return Result(True, "TORQUE on joint_1..joint_7")

    def stop_torque_mode(self) -> Result:
        """Every actuator to POSITION holding the current command's position, then SINGLE_LEVEL
        (§3); needs a current position command."""
        if self.arm_state == ArmState.IN_FAULT:
            return Result(True, "already POSITION hold (arm IN_FAULT: clear_faults to recover)")
        if self.servoing_mode == ServoingMode.LOW_LEVEL:
            failed = self._switch_precondition(range(7))
            if failed is not None:
                return failed
        self.set_servoing_mode(ServoingMode.SINGLE_LEVEL)
        return Result(True, "POSITION on joint_1..joint_7, SINGLE_LEVEL")

    def clear_faults(self) -> Result:
        """Base.ClearFaults: clear the fault banks; the arm is SERVOING_READY, holding."""
        if self.arm_state != ArmState.IN_FAULT:
            return Result(True, "no fault to clear")
        self.fault_bank_a[:] = 0
        self._faults_changed()
        self.arm_state, self.servoing_mode = ArmState.SERVOING_READY, ServoingMode.SINGLE_LEVEL
        return Result(True, "faults cleared, SERVOING_READY")

    def _set_modes(self, joints, mode) -> None:
        self.control_modes[joints] = mode
        if mode == ControlMode.TORQUE and self._holding:  # the command replaces the hold
            self.hold_torque[joints] = 0.0
            self._holding = bool(self.hold_torque.any())
        self._modes_changed()

    def _modes_changed(self) -> None:
        # Cached: the modes change on RPCs and faults only, the step reads them 1000 times/s.
        self._torque_mask = self.control_modes == ControlMode.TORQUE
        self._position_mask = ~self._torque_mask
        self._all_torque = bool(self._torque_mask.all())
        self._modes = tuple(ControlMode(int(m)) for m in self.control_modes)

    def _faults_changed(self) -> None:
        self._fault_tuple = tuple(int(b) for b in self.fault_bank_a)

    def _switch_precondition(self, joints) -> Result | None:
        if self.arm_state == ArmState.IN_FAULT:
            return Result(False, "ROBOT_IN_FAULT: clear_faults first")
        if self.servoing_mode != ServoingMode.LOW_LEVEL:
            return Result(False, "WRONG_SERVOING_MODE: control modes change in LOW_LEVEL only")
        if not self._current:
            return Result(False, "CONTROL_WRONG_STARTING_POINT: no current position command "
                                 "(send a cyclic command with position = measured first)")
        error = np.abs(wrap(self.commanded_position - self.measured_position))
        for j in joints:
            if error[j] > self._tolerance:
                return Result(False, (
                    f"CONTROL_WRONG_STARTING_POINT: joint_{j + 1} commanded position differs "
                    f"from the measured one by {math.degrees(error[j]):.3f} deg; tolerance "
                    f"{math.degrees(self._tolerance):g} deg"))
        return None

    # ------------------------------------------------------------------- cyclic calls
    def refresh(self, position: np.ndarray, torque: np.ndarray, frame_id: int) -> Result:
        """BaseCyclic.Refresh with a (validated) command: position [rad], torque [N.m]."""
        if self.servoing_mode != ServoingMode.LOW_LEVEL:
            self._rejected += 1
            self.last_error = "WRONG_SERVOING_MODE: cyclic commands need LOW_LEVEL servoing"
            return Result(False, self.last_error)
        self.commanded_position[:] = position
        self.commanded_torque[:] = torque
        self.frame_id, self._current, self._silent = frame_id, True, 0
        self._accepted += 1
        self.last_error = ""  # the stream is accepted: no error stands
        if self.torque_requested:
            self.torque_switch = self._switch_to_torque()
        return _ACCEPTED

    def miss(self) -> None:
        """A tick passed without a command (counted in LOW_LEVEL only)."""
        self._current = False
        if self.servoing_mode == ServoingMode.LOW_LEVEL:
            self._missed += 1
            self._silent += 1

    def reject(self, reason: str) -> None:
        """Count a malformed command (NaN, inf, wrong shape), which changes nothing else."""
        self._rejected += 1
        self.last_error = f"INVALID_PARAM: {reason}"

    @property
    def needs_mass_matrix(self) -> bool:
        """True if some actuator runs the POSITION loop (which needs M(q))."""
        return not self._all_torque

    def actuator_torque(self, velocity: np.ndarray, mass_matrix: np.ndarray | None,
                        out: np.ndarray) -> np.ndarray:
        """Motor torque [N.m] of every actuator for this step, before the actuator limits.

        Args:
            velocity: joint velocities q̇ [rad/s].
            mass_matrix: motor-side M(q) (7x7) [kg.m^2], needed when :attr:`needs_mass_matrix`
                (None for a loop that takes M(q) from the simulation itself: the compiled
                loop Gen3Simulation installs as :attr:`position_loop`).
        """
        out[:] = self.commanded_torque
        if self._all_torque:
            return out
        self.position_loop.torque(self.commanded_position, self.measured_position, velocity,
                                  mass_matrix, self._position_mask, out,
                                  self.hold_torque if self._holding else None)
        if self._holding:  # fades out: the loop's stiffness takes the load over
            self.hold_torque *= _HOLD_DECAY
            if np.abs(self.hold_torque).max() < _HOLD_ZERO:
                self.hold_torque[:], self._holding = 0.0, False
        self.applied_torque[:] = out  # the first frame of start_torque_mode continues it
        return out

    def update(self, feedback: np.ndarray) -> None:
        """After a step: store the measured angles, run the safeties and the watchdog.

        Args:
            feedback: 3x7 array, rows: measured angle [rad], velocity [rad/s], torque reading
                [N.m] per actuator (BaseCyclic.Feedback's position, velocity, torque).
        """
        position = feedback[0]
        self.measured_position[:] = position
        if self.arm_state == ArmState.IN_FAULT:
            return
        check = self._check
        np.subtract(feedback, self._reference, out=check)
        np.abs(check, out=check)
        np.greater(check, self._limits, out=self._over)
        self.decide(feedback, np.count_nonzero(self._over))

    def decide(self, feedback: np.ndarray, over: int) -> None:
        """The safeties and the watchdog after the per-step threshold test.

        :meth:`update` runs the test in numpy; the compiled step (``_sim_core.SimCore.check``)
        runs the same test, writes ``_over`` and :attr:`measured_position`, then calls this.

        Args:
            feedback: the 3x7 feedback of :meth:`update`.
            over: how many entries of ``|feedback − [commanded position; 0; 0]|`` exceed their
                threshold (``_over`` holds which).
        """
        if self.arm_state == ArmState.IN_FAULT:
            return
        watchdog = self._silent >= self._watchdog_steps and not self._position_mask.all()
        if watchdog or over:
            self._slow_check(feedback[0], feedback[1], watchdog)

    def core_arrays(self) -> dict:
        """The arrays the compiled step reads and writes in place (never rebound)."""
        return {"commanded_torque": self.commanded_torque, "reference": self._reference,
                "limits": self._limits, "over": self._over,
                "measured_position": self.measured_position}

    def _slow_check(self, position: np.ndarray, velocity: np.ndarray, watchdog: bool) -> None:
        # Rare path: the angle error taken the short way (continuous joints), then the bits.
        over = self._over
        over[0] = np.abs(wrap(position - self.commanded_position)) > self._fe
        bits = (np.where(over[0], Fault.FOLLOWING_ERROR, 0)
                | np.where(over[1], Fault.MAXIMUM_VELOCITY, 0)
                | np.where(over[2], Fault.MAXIMUM_TORQUE, 0))
        if watchdog:
            bits |= np.where(self._torque_mask, Fault.WATCHDOG_TRIGGERED, 0)
        if bits.any():
            self._fault(bits, velocity)

    def _fault(self, bits: np.ndarray, velocity: np.ndarray) -> None:
        self.fault_bank_a |= bits
        self._faults_changed()
        self._faults += 1
        self.arm_state, self.servoing_mode = ArmState.IN_FAULT, ServoingMode.SINGLE_LEVEL
        self.torque_requested = False
        self._brake(velocity)
        self._current = False
        self.last_error = "SAFETY_THRESHOLD_REACHED: " + ", ".join(
            f"joint_{j + 1} {Fault(int(b)).name}" for j, b in enumerate(bits) if b)

    def _brake(self, velocity: np.ndarray) -> None:
        """The fault stop: every actuator to POSITION, holding the measured angles of the
        faulted state, the applied torque kept as hold torque unless it drove a moving joint."""
        limit = self._tau_max_motor
        applied = np.where(self._torque_mask, np.clip(self.commanded_torque, -limit, limit),
                           self.applied_torque)
        keep = (np.abs(velocity) < _STILL) | (applied * velocity <= 0.0)
        self._set_modes(slice(None), ControlMode.POSITION)
        self.commanded_position[:] = self.measured_position
        np.copyto(self.hold_torque, np.where(keep, applied, 0.0))
        self._holding = bool(self.hold_torque.any())

    @property
    def counters(self) -> KortexCounters:
        return KortexCounters(self._accepted, self._rejected, self._missed, self._faults)

    def status(self) -> KortexStatus:
        """An immutable snapshot of the state machine."""
        return KortexStatus(self.servoing_mode, self.arm_state, self._modes, self._fault_tuple,
                            KortexCounters(self._accepted, self._rejected, self._missed,
                                           self._faults),
                            self.frame_id, self.last_error)

    def __repr__(self) -> str:
        modes = "".join("T" if m == ControlMode.TORQUE else "P" for m in self.control_modes)
        return (f"KortexArm({self.servoing_mode.name}, {self.arm_state.name}, modes={modes}, "
                f"faults={[hex(int(b)) for b in self.fault_bank_a]})")

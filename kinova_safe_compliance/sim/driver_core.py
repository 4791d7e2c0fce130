"""What the ``gen3_driver`` node does with its simulation per step, without ROS.

:class:`DriverCore` is the simulated Gen3 as the node steps it: the simulation built from the
node's parameters, the timed scenario (``scenario_file``, :mod:`~kinova_safe_compliance.sim.schedule`)
applied before the step that starts at each action's time, a fault logged once when it latches,
the ``end`` action, and the commands numbered as Kortex's ``frame_id``. :class:`DriverMessages`
turns a state into the CDR bytes the node publishes (``/gen3/joint_states`` and the ``/sim/``
ground truth) and :func:`simulated_box` builds the node's simulated Net F/T box. The node adds
the ROS plumbing (publishers, the lockstep gate, services); the in-process lockstep engine
(:mod:`kinova_safe_compliance.engine`) calls the same code, so both step the same simulation.

Lockstep stamps are simulation time: state k is stamped k ms (:func:`stamp_ns`).
"""

from __future__ import annotations

import hashlib
from typing import Callable

import numpy as np

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.rdt import SimulatedNetFt, Transducer
from kinova_safe_compliance.sim.config import SimConfig
from kinova_safe_compliance.sim.kortex_types import Result, ServoingMode
from kinova_safe_compliance.sim.params import parameter_specs
from kinova_safe_compliance.sim.schedule import ScenarioSchedule
from kinova_safe_compliance.sim.simulation import Gen3Simulation
from kinova_safe_compliance.sim.state import JointCommand, SimState
from kinova_safe_compliance.wire import JointStateIO, Stamp, WrenchIO

__all__ = ["FRAME_IDS", "FT_STEP", "STEP_NS", "DriverCore", "DriverMessages", "checked", "simulated_box",
           "stamp_ns", "state_digest", "state_stamp"]

STEP_NS = 1_000_000  # 1 ms: the simulation step [ns]
FT_STEP = 7          # ft_sequence per step: a Net F/T samples at 7 kHz
FRAME_IDS = 65536    # Kortex's frame_id wraps at 16 bits
_NS = 1_000_000_000


def stamp_ns(state: SimState) -> int:
    """The lockstep stamp of ``state`` [ns]: its simulation time."""
    return state.step * STEP_NS


def state_stamp(state: SimState) -> Stamp:
    """The lockstep stamp of ``state`` as (sec, nanosec)."""
    return Stamp(*divmod(stamp_ns(state), _NS))


def state_digest(data) -> str:
    """A short hash of a MuJoCo state's bytes (time, q, q̇ of every body): two lockstep runs of
    one scenario agree bit for bit exactly when their digests do."""
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes()
                                   for a in (data.time, data.qpos, data.qvel))).hexdigest()[:16]


def checked(result):
    """``result``, or ValueError with its message when it is a failed Kortex call (so it is logged)."""
    if getattr(result, "ok", True) is False:
        raise ValueError(result.message)
    return result


def simulated_box(values: dict, config: SimConfig, ft_step: int = FT_STEP) -> SimulatedNetFt:
    """The simulated Net F/T of the driver's ``ft_box.*`` parameters, its noise and bias from
    ``config`` and drawn independently of the simulation's (seed ``[config.seed, 0x4154]``).

    Raises:
        ValueError: the address cannot be bound (the node then stops with that reason).
    """
    seed = np.random.SeedSequence([config.seed, 0x4154])
    transducer = Transducer(counts_per_force=values["ft_box.counts_per_force"],
                            counts_per_torque=values["ft_box.counts_per_torque"],
                            noise_std=config.ft_sensor.noise_std(), sensor_bias=config.ft_sensor.sensor_bias(),
                            rng=np.random.default_rng(seed))
    try:
        return SimulatedNetFt(values["ft_box.address"], values["ft_box.port"], transducer=transducer,
                              ft_sequence_step=ft_step, ft_sequence_start=(-ft_step) % 2**32,
                              allow_takeover=values["ft_box.allow_takeover"],
                              network_namespace=values.get("ft_box.network_namespace", ""))
    except OSError as error:
        where = values.get("ft_box.network_namespace", "")
        raise ValueError(f"cannot bind the simulated F/T box to {values['ft_box.address']}:"
                         f"{values['ft_box.port']}{f' in network namespace {where}' if where else ''}: {error}") from error


def _quiet(kind: str, text: str) -> None:
    pass


class DriverCore:
    """The simulation, scenario and commands of the ``gen3_driver`` node (module docstring).

    Args:
        values: the node's parameters by name (``config/gen3_driver.yaml`` and overrides): the
            simulator's (:func:`~kinova_safe_compliance.sim.parameter_specs`) and ``scenario_file``.
        log: called as ``log(kind, text)``: ``applied`` (a scenario change), ``refused`` (a
            scheduled one, or the torque switch, that failed), ``mode`` (the actuators switched
            to TORQUE at the first command), ``fault`` (a fault latched), ``ended`` (the end).

    Attributes:
        sim: the :class:`Gen3Simulation`.
        schedule: the timed scenario.
        steps: states published after a step (state k is the k-th); the next command's frame_id.
        ended: the scenario's ``end`` action has come.

    Raises:
        KinovaSafeComplianceError: an invalid simulator parameter or scenario file.
    """

    def __init__(self, values: dict, log: Callable[[str, str], None] = _quiet):
        self.sim = Gen3Simulation(SimConfig.from_dict({s.key: values[s.key] for s in parameter_specs()}))
        self.schedule = (ScenarioSchedule.from_file(values["scenario_file"]) if values["scenario_file"]
                         else ScenarioSchedule())
        self.steps, self.ended = 0, False
        self._log = log
        self._faults_logged = 0  # Kortex's fault count when the last latched fault was logged

    def first_state(self) -> SimState | None:
        """State 0 as lockstep publishes it: after the actions due at t = 0; None if one is ``end``."""
        self.apply_due()
        return None if self.ended else self.sim.state

    def command(self, position, torque) -> JointCommand:
        """The command of a ``/gen3/joint_command`` (q echoed [rad], τʳ [N.m]), numbered by step."""
        return JointCommand(torque=torque, position=position, frame_id=self.steps % FRAME_IDS)

    def step(self, command: JointCommand | None) -> SimState | None:
        """One 1 ms step with ``command`` (None: none came), then the actions now due; the state to
        publish, or None when the scenario ended (nothing more is published).

        Raises:
            CommandError: a malformed command (counted by Kortex as rejected; nothing changes).
        """
        state = self.sim.step(command)
        kortex = self.sim.kortex
        if kortex.torque_switch is not None:  # ~/start_torque_mode completed by this command
            result, kortex.torque_switch = kortex.torque_switch, None
            self._log("mode" if result.ok else "refused",
                      f"{result.message} at t = {state.time - self.sim.dt:.3f} s (the first command after "
                      f"start_torque_mode)" if result.ok else f"start_torque_mode: {result.message}")
        if state.kortex.counters.faults != self._faults_logged:
            self._log_fault(state)
        if self.apply_due():
            state = self.sim.state  # refreshed by the scenario change
        if self.ended:
            return None
        self.steps += 1
        return state

    def apply_due(self) -> bool:
        """Apply the scenario actions due at the current time (before the next step); whether there
        were any. At ``end`` the rest is left and :attr:`ended` set."""
        actions = self.schedule.due(self.sim.time, self.sim.dt)
        for action in actions:
            if action.action == "end":  # the scenario is over
                self.ended = True
                self._log("ended", f"scenario ended at t = {self.sim.time:.3f} s, "
                                   f"state digest {state_digest(self.sim.data)}")
                return False
            error = self.apply(lambda: checked(action.apply(self.sim)), f"scheduled {action.action} {action.args}")
            if error is not None:
                self._log("refused", f"scheduled {action.action} {action.args} refused: {error}")
        return bool(actions)

    def apply(self, change: Callable[[], object], what: str) -> Exception | None:
        """Run a scenario change (``/sim`` request or scheduled action); the error that refused it
        (a value out of range, a body that does not exist), or None once applied (logged)."""
        try:
            change()
        except (KinovaSafeComplianceError, ValueError) as error:
            return error
        self._log("applied", f"/sim: {what} at t = {self.sim.time:.3f} s")
        return None

    def calibrate_torque_offsets(self) -> Result:
        """``~/calibrate_torque_offsets``: Kinova's candle-pose "Set Offset" on every actuator
        (:meth:`~kinova_safe_compliance.sim.Gen3Simulation.calibrate_torque_offsets`), which a
        user runs before torque mode: an uncalibrated sensor bias (``torque_sensor.bias_std_*``)
        reaches τ̂e through the residual, and a stiff task then holds against that phantom torque
        and sags. Refused in LOW_LEVEL servoing, where the real procedure cannot run."""
        if self.sim.kortex.servoing_mode == ServoingMode.LOW_LEVEL:
            return Result(False, "WRONG_SERVOING_MODE: the offsets are set in SINGLE_LEVEL servoing "
                                 "(call ~/stop_torque_mode first)")
        offsets = self.sim.calibrate_torque_offsets()
        return Result(True, "torque offsets set [N.m]: " + " ".join(f"{x:+.3f}" for x in offsets))

    def _log_fault(self, state: SimState) -> None:
        """One line when a fault latches: which joints, which cause, and how to recover."""
        self._faults_logged = state.kortex.counters.faults
        self._log("fault", f"fault at t = {state.time:.3f} s: {state.kortex.fault_summary()}; the arm stops where "
                           "it is (IN_FAULT, position hold): call ~/clear_faults, then ~/start_torque_mode")


class DriverMessages:
    """A state's messages as the node publishes them, CDR bytes (:mod:`kinova_safe_compliance.wire`).

    Args:
        truth_frame: frame_id of ``/sim/ft_wrench`` (the contract's).
    """

    def __init__(self, truth_frame: str):
        self.io = JointStateIO()
        self._truth_io = WrenchIO(truth_frame)

    def joint_state(self, state: SimState, stamp) -> bytes:
        """``/gen3/joint_states``: measured q [rad], q̇ [rad/s], τ [N.m]."""
        return self.io.encode(stamp, position=state.position, velocity=state.velocity, effort=state.torque)

    def external_torque(self, state: SimState, stamp) -> bytes:
        """``/sim/external_torque``: the true τe [N.m] as effort."""
        return self.io.encode(stamp, effort=state.external_torque)

    def ft_wrench(self, state: SimState, stamp) -> bytes:
        """``/sim/ft_wrench``: the true wrench on the robot at ft_frame [N, N.m]."""
        return self._truth_io.encode(stamp, state.ft_wrench.tolist())

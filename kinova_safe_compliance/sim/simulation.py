"""`Gen3Simulation`: the simulated Gen3 behind the ``gen3_driver`` node, one call per 1 ms step.

Per :meth:`Gen3Simulation.step` (state x_k known, forward dynamics at x_k valid):

1. the command goes to the Kortex state machine (accepted, rejected or missing);
2. each actuator's motor torque (TORQUE: the command; POSITION: the position loop), clipped to
   the actuator limits (RobotSpec.tau_max), is held for the step (zero-order hold);
3. MuJoCo integrates 1 ms (the acceleration at x_k, semi-implicit Euler);
4. friction is evaluated at the new velocity and the forward dynamics recomputed at x_{k+1}
   with the same motor torque, so acceleration, sensor torque, τe and the F/T wrench of the
   returned state all belong to one instant;
5. the sensors (encoder, torque sensor) are read and Kortex runs its safeties.

Joint torque bookkeeping (motor side → output → link side), with A = diag(armature):
τ_out = τ_motor − A q̈ − τ_f + τ_stop (a joint-limit stop is taken to sit in the actuator), so
that M_link q̈ + C q̇ + g = τ_out + τe, τe = Σ_b J_bᵀ F_b over the wrenches F_b the environment
applies on arm body b (MuJoCo's ``cfrc_ext`` below the F/T sensor; beyond it, the wrench the
sensor carries, which includes the attached payload's reaction). MuJoCo's force/torque sensor
gives the force the sensor body exerts on the subtree beyond it; the environment's wrench on the
robot is its negative because that subtree is massless (checked by test/sim).

Steps 2 to 5 (actuator torques, POSITION loop included, the integration, applied wrenches,
friction, dynamics, sensors and Kortex's threshold test) run in the compiled core
``_sim_core.SimCore`` (csrc/sim/) on this simulation's MjModel/MjData, which stay Python's. The
command's acceptance, Kortex's state machine (counters, modes, faults, the hold torque's fade),
the noise draws (numpy Generator, in blocks), a wrench's end and every scenario change stay
here. :class:`~kinova_safe_compliance.sim.reference.ReferenceSimulation` is the same step in
readable numpy, the definition the core equals bit for bit (test/sim/test_compiled_core.py).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from kinova_safe_compliance.description import load_spec
from kinova_safe_compliance.sim._sim_core import PositionLoop as CorePositionLoop
from kinova_safe_compliance.sim._sim_core import SimCore, finite7
from kinova_safe_compliance.sim.config import DT, SimConfig
from kinova_safe_compliance.sim.errors import CommandError, SimulationError
from kinova_safe_compliance.sim.joint_models import Encoder, JointFriction, TorqueSensor
from kinova_safe_compliance.sim.kortex import KortexArm
from kinova_safe_compliance.sim.kortex_types import KortexStatus, Result
from kinova_safe_compliance.sim.scenario import Scenario
from kinova_safe_compliance.sim.scene import ARM_BODIES, build_scene
from kinova_safe_compliance.sim.sim_api import SimulationApi
from kinova_safe_compliance.sim.state import STATE_LAYOUT, JointCommand, SimState

__all__ = ["Gen3Simulation", "checked_command"]

_NO_COMMAND = Result(True, "no command")
_SIZE = sum(size for _, size in STATE_LAYOUT)


def _command_problem(torque: np.ndarray, position: np.ndarray, frame_id) -> str | None:
    """Why a command cannot be applied, or None."""
    for name, x in (("torque", torque), ("position", position)):
        if x.shape != (7,):
            return f"command {name} must be 7 values, got shape {x.shape}"
    # Fast finiteness test: a Python float sum is NaN or inf if any entry is (it never raises
    # or warns); only an overflow of huge finite values needs the exact test.
    for name, x in (("torque", torque), ("position", position)):
        if not math.isfinite(sum(x.tolist())) and not np.isfinite(x).all():
            return f"command {name} must be finite, got {x.tolist()!r}"
    if isinstance(frame_id, bool) or not isinstance(frame_id, (int, np.integer)):
        return f"command frame_id must be an integer, got {frame_id!r}"
    return None


def checked_command(command, kortex: KortexArm):
    """(position, torque, frame_id) of a command, or CommandError (counted as rejected)."""
    try:
        torque = np.asarray(command.torque, dtype=float)
        position = np.asarray(command.position, dtype=float)
        frame_id = command.frame_id
    except (AttributeError, TypeError, ValueError) as exc:
        reason = f"malformed command {command!r}: {exc}"
    else:
        reason = _command_problem(torque, position, frame_id)
    if reason is not None:
        kortex.reject(reason)
        raise CommandError(reason)
    return position, torque, int(frame_id)


class Gen3Simulation(SimulationApi):
    """The MuJoCo Gen3 with Kortex-like actuators, at 1 ms steps. Deterministic per seed.

    Args:
        config: a :class:`SimConfig`, a dict of parameters (see :meth:`SimConfig.from_dict`)
            or None for the defaults.

    Raises:
        SimulationError: on an invalid configuration.
    """

    dt = DT

    def __init__(self, config: SimConfig | dict | None = None):
        # A SimConfig built by hand is validated too (through its flat form).
        config = SimConfig.from_dict(config.to_dict() if isinstance(config, SimConfig) else config)
        self.config, self.effective_config = config, config.effective()
        cfg = self.effective_config
        self.spec = load_spec()
        model_rng, sensor_rng = (np.random.default_rng(s)
                                 for s in np.random.SeedSequence(cfg.seed).spawn(2))
        self.scene = build_scene(cfg, model_rng)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.scenario = Scenario(self.scene, self.data, cfg.scene)
        self.friction = JointFriction(cfg.friction, self.spec.large)
        self.torque_sensor = TorqueSensor(cfg.torque_sensor, self.spec.large, sensor_rng)
        self.encoder = Encoder(cfg.encoder.resolution, self.spec.continuous)
        self._init_buffers()
        self._init_core()
        self.data.qpos[:7] = cfg.initial_position
        self._steps = 0
        mujoco.mj_forward(self.model, self.data)
        self._read_sensors()
        self.kortex = KortexArm(cfg.kortex, cfg.position_loop, self.spec, self._buf[:7].copy())
        self._bind_core()
        self._state = self._snapshot(_NO_COMMAND)

    def _init_buffers(self) -> None:
        # Views into MjData stay valid for its lifetime: taken once, not at every step.
        data, ids = self.data, self.scene.ids
        first, last = ids[f"body:{ARM_BODIES[0]}"], ids[f"body:{ARM_BODIES[-1]}"]
        if last - first != len(ARM_BODIES) - 1:
            raise SimulationError("the arm bodies are not numbered base to tip in the MjModel")
        model = self.model
        limited = model.actuator_ctrllimited.astype(bool).all() and not (
            model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
        if not limited or not np.array_equal(model.actuator_ctrlrange[:, 1], self.spec.tau_max):
            raise SimulationError("the actuators must clamp ctrl to RobotSpec.tau_max")
        self._qpos, self._qvel, self._qacc = data.qpos[:7], data.qvel[:7], data.qacc[:7]
        self._force, self._ctrl = data.actuator_force, data.ctrl
        self._applied, self._cdof = data.qfrc_applied[:7], data.cdof[:7]
        self._cfrc_ext = data.cfrc_ext[first:last + 1]
        self._cfrc_int_ft = data.cfrc_int[ids["body:ft_frame"]]
        self._ft_sensor = data.sensordata[:6]
        self._armature = np.array(self.model.dof_armature[:7])
        self._M = np.zeros((self.model.nv, self.model.nv))
        self._F = np.zeros((len(ARM_BODIES) + 1, 6))  # spatial forces, base to sensor subtree
        self._S, self._FS = np.zeros_like(self._F), np.zeros((7, 6))
        self._buf = np.zeros(_SIZE)
        start = 0
        for name, size in STATE_LAYOUT:  # self._position, self._velocity, ...: views of _buf
            setattr(self, f"_{name}", self._buf[start:start + size])
            start += size
        rows = self._buf[:28].reshape(4, 7)  # position, velocity, torque, position_true
        self._feedback, self._angles = rows[:3], rows[::3]  # Kortex feedback; [measured; true]

    def _init_core(self) -> None:
        """The compiled per-step core on this MjModel/MjData and these joint models."""
        ids, layout, start = self.scene.ids, {}, 0
        for name, size in STATE_LAYOUT:
            layout[name], start = start, start + size
        params = {"first_body": ids[f"body:{ARM_BODIES[0]}"], "n_bodies": len(ARM_BODIES),
                  "ft_body": ids["body:ft_frame"], "armature": self._armature,
                  "layout": layout, "buffer_size": _SIZE, **self.friction.core_parameters(),
                  **self.encoder.core_parameters(), **self.torque_sensor.core_parameters()}
        shared = {"buffer": self._buf, **self.torque_sensor.core_shared()}
        # np.tanh through numpy's own loop: the compiled friction equals the reference's.
        self._core = SimCore(self.model, self.data, params, shared, np.tanh,
                             self.torque_sensor._refill)

    def _bind_core(self) -> None:
        """Kortex's arrays into the core, and Kortex's POSITION loop onto the core's M(q)."""
        self._core.bind_kortex(self.kortex.core_arrays())
        loop = self.kortex.position_loop
        self.kortex.position_loop = CorePositionLoop(self._core, loop.kp, loop.kd, loop.tau_max)

    # --------------------------------------------------------------------- stepping
    @property
    def state(self) -> SimState:
        """The latest state (the one the last :meth:`step` returned, refreshed by scenario
        changes)."""
        return self._state

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return self._steps * DT

    def step(self, command: JointCommand | None = None) -> SimState:
        """Advance 1 ms. ``command=None`` means no command arrived this tick.

        Raises:
            CommandError: if the command's torque or position is not 7 finite values or its
                frame_id is not an integer; it is counted as rejected and nothing else changes.
        """
        kortex = self.kortex
        if command is None:
            kortex.miss()
            result = _NO_COMMAND
        else:
            position, torque, frame_id = self._check_command(command)
            result = kortex.refresh(position, torque, frame_id)
            if not result.ok:
                kortex.miss()
        # All TORQUE: the core applies the command; else Kortex runs its (compiled) loop.
        position_loop = kortex.needs_mass_matrix
        if position_loop:
            self._apply_actuators()
        self._steps += 1
        wrenches = self.scenario.wrench_table(self.time)
        if wrenches is None:  # a wrench ends at this step: Scenario.write_wrenches removes it
            self._core.integrate(not position_loop)
            self._forward()
            over = self._core.check()
        else:
            over = self._core.step(not position_loop, wrenches)
        kortex.decide(self._feedback, over)
        self._state = self._snapshot(result)
        return self._state

    def _check_command(self, command):
        # Fast path: float64 arrays of 7 finite values and an int frame_id, which
        # checked_command would return unchanged; anything else goes through it.
        try:
            torque, position, frame_id = command.torque, command.position, command.frame_id
        except Exception:  # noqa: BLE001 - checked_command says what is wrong, or raises it
            return checked_command(command, self.kortex)
        if type(frame_id) is int and finite7(torque, position):
            return position, torque, frame_id
        return checked_command(command, self.kortex)

    def _apply_actuators(self) -> None:
        # Kortex's POSITION loop, compiled, takes M(q) from MuJoCo itself; into ctrl, which
        # MuJoCo clamps to the actuator ctrlrange = RobotSpec.tau_max (same MJCF numbers).
        self.kortex.actuator_torque(self._qvel, None, self._ctrl)

    def _forward(self) -> None:
        """Wrenches at the new pose, then friction, forward dynamics and sensors (compiled)."""
        if self.scenario.has_wrenches:
            mujoco.mj_kinematics(self.model, self.data)
            self.scenario.write_wrenches(self.time)
        self._core.forward()

    def _read_sensors(self) -> None:
        self._core.read_sensors()

    def _snapshot(self, result: Result) -> SimState:
        return SimState(self.time, self._steps, self._buf.copy(), self.kortex.status(), result)

    def refresh_state(self) -> SimState:
        """Recompute the forward dynamics at the current state (after a scenario change)."""
        self._forward()
        self._state = self._snapshot(self._state.command_result)
        return self._state

    def kortex_status(self) -> KortexStatus:
        """The Kortex status now (counters include rejections since the last step)."""
        return self.kortex.status()

    def __repr__(self) -> str:
        return (f"Gen3Simulation(t={self.time:.3f} s, reality_gap={self.config.reality_gap}, "
                f"seed={self.config.seed}, {self.kortex!r}, {self.scenario!r})")

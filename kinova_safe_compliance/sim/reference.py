"""`ReferenceSimulation`: :class:`Gen3Simulation` with its per-step work in readable numpy.

The production step (:mod:`~kinova_safe_compliance.sim.simulation`) runs the compiled core
``_sim_core.SimCore``; this class is the same simulation with that core's work written out in
Python, step for step as :mod:`~kinova_safe_compliance.sim.simulation`'s docstring describes it.
It is the definition the compiled core is held to (test/sim/test_compiled_core.py: equal bit
for bit over a scenario with payload, push and noise), and the place to read what a step does.
Everything else (construction, Kortex RPCs, scenario requests) is Gen3Simulation's own.
"""

from __future__ import annotations

import mujoco
import numpy as np

from kinova_safe_compliance.sim.simulation import _NO_COMMAND, Gen3Simulation, checked_command
from kinova_safe_compliance.sim.state import JointCommand, SimState

__all__ = ["ReferenceSimulation"]

_SKIP_POS_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


class ReferenceSimulation(Gen3Simulation):
    """The simulated Gen3 with the per-step work in numpy (same arguments as Gen3Simulation)."""

    def _init_core(self) -> None:
        self._core = None  # nothing compiled: every step runs the methods below

    def _bind_core(self) -> None:
        pass

    def step(self, command: JointCommand | None = None) -> SimState:
        """Advance 1 ms (see :meth:`Gen3Simulation.step`)."""
        if command is None:
            self.kortex.miss()
            result = _NO_COMMAND
        else:
            position, torque, frame_id = checked_command(command, self.kortex)
            result = self.kortex.refresh(position, torque, frame_id)
            if not result.ok:
                self.kortex.miss()
        self._apply_actuators()
        # Acceleration at x_k with this step's torque, then semi-implicit Euler. mj_Euler equals
        # the MJCF's implicitfast here: nothing in the model depends on velocity (friction is
        # an explicit torque), so there is no damping to treat implicitly.
        mujoco.mj_forwardSkip(self.model, self.data, _SKIP_POS_VEL, 1)
        mujoco.mj_Euler(self.model, self.data)
        self._steps += 1
        self._forward()
        self.kortex.update(self._feedback)
        self._state = self._snapshot(result)
        return self._state

    def _apply_actuators(self) -> None:
        mass = None
        if self.kortex.needs_mass_matrix:
            mujoco.mj_fullM(self.model, self.data, self._M)
            mass = self._M[:7, :7]
        # MuJoCo clamps ctrl to the actuator ctrlrange = RobotSpec.tau_max (same MJCF numbers).
        self.kortex.actuator_torque(self._qvel, mass, self._ctrl)

    def _forward(self) -> None:
        """Friction at the new velocity, wrenches at the new pose, forward dynamics, sensors."""
        if self.friction.enabled:
            np.negative(self.friction.torque(self._qvel, self._friction_torque), out=self._applied)
        if self.scenario.has_wrenches:
            mujoco.mj_kinematics(self.model, self.data)
            self.scenario.write_wrenches(self.time)
        mujoco.mj_forward(self.model, self.data)
        self._read_sensors()

    def _read_sensors(self) -> None:
        self.encoder.measure(self._qpos, self._angles)
        self._velocity[:] = self._qvel
        self._acceleration[:] = self._qacc
        self._motor_torque[:] = self._force
        out = self._output_torque
        np.multiply(self._armature, self._qacc, out=out)
        np.subtract(self._force, out, out=out)
        if self.friction.enabled:
            out -= self._friction_torque
        if self.data.nl:
            out += self._limit_torque()
        self._external_torque_into(self._external_torque)
        np.negative(self._ft_sensor, out=self._ft_wrench)
        self.torque_sensor.read(out, self._torque)

    def _limit_torque(self) -> np.ndarray:
        data = self.data
        rows = slice(data.ne + data.nf, data.ne + data.nf + data.nl)
        jac = data.efc_J.reshape(data.nefc, self.model.nv)[rows, :7]
        return jac.T @ data.efc_force[rows]

    def _external_torque_into(self, out: np.ndarray) -> None:
        # τe_j = cdof_j · Σ_{b beyond joint j} F_b (a serial chain: suffix sums of the spatial
        # forces, all com-based at the same origin). Beyond the sensor: −cfrc_int of ft_frame.
        # Usually nothing touches the arm below the sensor: then every joint sees only that.
        if not np.count_nonzero(self._cfrc_ext):
            np.matmul(self._cdof, self._cfrc_int_ft, out=out)
            np.negative(out, out=out)
            return
        F, S = self._F, self._S
        F[:-1] = self._cfrc_ext
        np.negative(self._cfrc_int_ft, out=F[-1])
        np.cumsum(F[::-1], axis=0, out=S)
        np.multiply(self._cdof, S[-1:-8:-1], out=self._FS)
        self._FS.sum(axis=1, out=out)

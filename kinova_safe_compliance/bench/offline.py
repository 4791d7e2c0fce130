"""Issue 8's ``offline_realtime_factor``: the three cores stepped back to back, without DDS.

Simulated seconds per wall second when, in one Python process and one thread, each 1 ms step runs
what the graph's nodes run, without messages:

1. ``Gen3Simulation.step`` (MuJoCo, Kortex, the default reality gap: friction, noise, bias,
   quantisation, model error) with the last torque command;
2. ``ExternalTorqueEstimator.update``: residual (3) + F/T fusion (6)-(7) on the simulation's
   measured joint state and its true F/T wrench (no RDT codec, no sensor noise);
3. the QP controller, as the ``qp_controller`` node runs it with the shipped gains
   (``config/qp_controller.yaml``): ``ControlState.update`` with τ̂e, ``build_qp`` over the pose
   and posture tasks and the torque, velocity and joint-limit constraints, ``QPSolver.solve``,
   τʳ of eq. (10), or the fallback torque.

Estimator and controller share one ``Gen3Dynamics`` (``share_dynamics``): they see the same
(q, q̇) each step, so its terms are computed once (in the graph each node computes its own; with
``share_dynamics=False`` the loop does too). Scenario (simulation steps of 1 ms): the tool holds
its pose (γ_pose = 0, γ_posture = 1 from the YAML), a 1.25 kg payload is attached at 1 s, a 15 N
push on the elbow acts from 3 s to 3.5 s, the payload is released at 6 s.

No ROS import: ``scripts/bench_offline`` prints it, ``scripts/bench`` reports it.
"""

from __future__ import annotations

import os
import time

import numpy as np
import yaml

from kinova_safe_compliance.control import NoSolutionFound, build_qp, compute_torque, fallback_torque
from kinova_safe_compliance.control.pipeline import from_parameters
from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.estimation import ExternalTorqueEstimator
from kinova_safe_compliance.resources import config_path
from kinova_safe_compliance.sim import Gen3Simulation, JointCommand
from kinova_safe_compliance.sim.params import flatten

__all__ = ["COMPONENTS", "OfflineLoop", "node_parameters", "offline_realtime_factor"]

#: The parts of a step, timed separately [µs per step].
COMPONENTS = ("sim", "estimator", "controller")


def node_parameters(node: str) -> dict:
    """A node's shipped parameters, ``config/<node>.yaml``, as flat dotted names."""
    text = config_path(f"{node}.yaml").read_text(encoding="utf-8")
    return flatten(yaml.safe_load(text)[node]["ros__parameters"])


class _Controller:
    """The qp_controller node's core per tick (:func:`from_parameters`), with the pose held."""

    def __init__(self, p: dict, dynamics: Gen3Dynamics, q, v, solver: str):
        self.core = from_parameters({**p, "qp_solver": solver}, dynamics)
        self.state = self.core.state
        self.state.update(q, v)
        self.core.pose.set_target_from_state(self.state)
        self.core.posture.set_target_from_state(self.state)
        self.constraints = tuple(self.core.constraints.values())
        self.damping = p["fallback.damping"]
        self.fallbacks = 0

    def tick(self, q, v, tau_ext) -> np.ndarray:
        """τʳ [N.m] for this joint state and τ̂e (eq. (10)), or the fallback torque."""
        self.state.update(q, v, tau_ext)
        try:
            problem = build_qp(self.state, self.core.tasks, self.constraints)
            return compute_torque(self.state, self.core.solver.solve(problem))
        except NoSolutionFound:
            self.fallbacks += 1
            return fallback_torque(self.state, self.damping)


def _scenario(sim: Gen3Simulation, k: int) -> None:
    if k == 1000:
        sim.attach_payload(1.25)
    elif k == 3000:
        sim.apply_wrench("forearm_link", (0.0, 15.0, 0.0), duration=0.5)
    elif k == 6000:
        sim.detach_payload()


class OfflineLoop:
    """The simulation, the estimator and the controller of the graph in one loop (module docstring).

    Args:
        solver: the controller's QPSolver back-end, ``"osqp"`` (shipped) or ``"daqp"``.
        share_dynamics: one ``Gen3Dynamics`` for estimator and controller (computed once per step).

    Attributes:
        tau: the torque command for the next step [N.m].
    """

    def __init__(self, solver: str = "osqp", share_dynamics: bool = True):
        self.sim = Gen3Simulation()
        est = node_parameters("torque_estimator")
        dynamics = Gen3Dynamics()
        self.estimator = ExternalTorqueEstimator(dynamics, gain=est["residual_gain"], dt=est["dt"],
                                                 use_ft_sensor=est["use_ft_sensor"])
        st = self.sim.state
        self.controller = _Controller(node_parameters("qp_controller"),
                                      dynamics if share_dynamics else Gen3Dynamics(),
                                      st.position, st.velocity, solver)
        result = self.sim.start_torque_mode()
        if not result.ok:
            raise RuntimeError(f"start_torque_mode failed: {result.message}")
        self.tau = self.controller.tick(st.position, st.velocity, np.zeros(7))
        self._previous = node_parameters("qp_controller")["external_torque_pairing"] == "previous"
        self._tau_ext = np.zeros(7)  # the previous step's τ̂e (none before the first: 0)
        self.steps = 0

    def step(self, times: np.ndarray | None = None) -> None:
        """One 1 ms step; ``times`` (4,), if given, receives the wall time [s] of the simulation,
        the estimator, the controller, and the thread CPU time of the whole step."""
        _scenario(self.sim, self.steps)  # rare model edits: counted in the total, not in the parts
        clock, cpu = time.perf_counter, time.thread_time
        c0, t0 = cpu(), clock()
        st = self.sim.step(JointCommand(torque=self.tau, position=self.sim.state.position, frame_id=self.steps))
        t1 = clock()
        out = self.estimator.update(st.position, st.velocity, st.torque, (st.ft_wrench,))
        t2 = clock()
        # The graph's pairing (qp_controller's external_torque_pairing); previous: τ̂e one step old.
        tau_ext, self._tau_ext = (self._tau_ext, out.tau_ext) if self._previous else (out.tau_ext, None)
        self.tau = self.controller.tick(st.position, st.velocity, tau_ext)
        t3, c3 = clock(), cpu()
        self.steps += 1
        if times is not None:
            times[:] = (t1 - t0, t2 - t1, t3 - t2, c3 - c0)


def _stats(samples_s: np.ndarray) -> dict:
    us = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "mean": float(us.mean())}


def offline_realtime_factor(seconds: float = 10.0, solver: str = "osqp", share_dynamics: bool = True) -> dict:
    """Run :class:`OfflineLoop` for ``seconds`` of simulated time and time it.

    Args:
        seconds: simulated time [s] (steps of 1 ms).
        solver: ``"osqp"`` or ``"daqp"`` (the controller's QPSolver back-end).
        share_dynamics: see :class:`OfflineLoop`.

    Returns:
        ``offline_realtime_factor`` (simulated s per wall s of the loop), ``cpu_time_factor``
        (the same on the steps' thread CPU time: what the loop reaches with a core to itself),
        ``wall_s``, ``step_us`` per component (``sim``, ``estimator``, ``controller``, and
        ``cpu`` for the whole step; each median / p99 / mean [µs]), ``fallbacks`` (QP ticks that
        fell back), ``faults`` (Kortex), ``arm_state``, ``load_average`` (1 min, at the start),
        and the arguments.

    Raises:
        ControlError: on an unknown solver.
    """
    steps = int(round(seconds * 1000))
    load = os.getloadavg()[0]
    loop = OfflineLoop(solver, share_dynamics)
    times = np.empty((steps, 4))
    start = time.perf_counter()
    for k in range(steps):
        loop.step(times[k])
    wall = time.perf_counter() - start
    kortex = loop.sim.kortex_status()
    return {"offline_realtime_factor": steps * 1e-3 / wall, "cpu_time_factor": steps * 1e-3 / times[:, 3].sum(),
            "wall_s": wall, "seconds": steps * 1e-3, "solver": solver, "share_dynamics": share_dynamics,
            "step_us": {key: _stats(times[:, i]) for i, key in enumerate(COMPONENTS + ("cpu",))},
            "fallbacks": loop.controller.fallbacks, "faults": kortex.counters.faults,
            "arm_state": kortex.arm_state.name, "load_average": load}

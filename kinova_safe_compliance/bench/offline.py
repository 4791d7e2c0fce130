"""Issue 8's ``offline_realtime_factor``: the lockstep engine's cores, timed, without DDS.

Simulated seconds per wall second of :class:`~kinova_safe_compliance.engine.LockstepEngine`, the
loop ``scripts/reproduce`` runs its trials in: in one Python process and one thread, each 1 ms
step runs what the graph's nodes run, in the lockstep graph's order, without messages on DDS and
recording nothing. Timed per step:

1. ``sim``: the driver's step (``Gen3Simulation.step`` with MuJoCo, Kortex, the default reality
   gap: friction, noise, bias, quantisation, model error; the scenario's actions) and its F/T
   record through the simulated box and the wrench publisher's RDT client (loopback UDP);
2. ``estimator``: the estimator pipeline: residual (3) + F/T fusion (6)-(7), paired by stamp;
3. ``controller``: the controller pipeline as the ``qp_controller`` node runs it with the shipped
   gains (``config/qp_controller.yaml``): ``ControlState.update`` with τ̂e, ``build_qp`` over the
   pose and posture tasks and the torque, velocity and joint-limit constraints, ``QPSolver.solve``,
   τʳ of eq. (10), or the fallback torque.

Estimator and controller share one ``Gen3Dynamics`` (``share_dynamics``): they see the same
(q, q̇) each step, so its terms are computed once (in the graph each node computes its own; with
``share_dynamics=False`` the loop does too; the commands are the same to the bit). Scenario
(:data:`SCENARIO`, simulation time): torque mode from the start, the tool holds its pose
(γ_pose = 0, γ_posture = 1 from the YAML), a 1.25 kg payload attached at 1 s, a 15 N push on the
elbow from 3 s to 3.5 s, the payload released at 6 s.

No ROS import: ``scripts/bench_offline`` prints it, ``scripts/bench`` reports it.
"""

from __future__ import annotations

import os
import time

import numpy as np

from kinova_safe_compliance.engine import COMPONENTS, LockstepEngine, lockstep_parameters

__all__ = ["COMPONENTS", "SCENARIO", "bench_engine", "offline_realtime_factor"]

#: The bench's timed actions; the run ends after ``seconds``.
SCENARIO = ({"t": 0.0, "action": "start_torque_mode"},
            {"t": 1.0, "action": "attach_payload", "mass": 1.25},
            {"t": 3.0, "action": "apply_wrench", "body": "forearm_link", "force": [0.0, 15.0, 0.0], "duration": 0.5},
            {"t": 6.0, "action": "detach_payload"})


def bench_engine(seconds: float, solver: str = "osqp", share_dynamics: bool = True) -> LockstepEngine:
    """The engine on :data:`SCENARIO` for ``seconds`` of simulated time, the controller on ``solver``.

    Raises:
        KinovaSafeComplianceError: an unknown solver (the contract's choices: osqp, daqp).
    """
    params = lockstep_parameters({"qp_controller": {"qp_solver": solver}})
    return LockstepEngine(params, scenario=[*SCENARIO, {"t": seconds, "action": "end"}],
                          share_dynamics=share_dynamics)


def _stats(samples_s: np.ndarray) -> dict:
    us = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "mean": float(us.mean())}


def offline_realtime_factor(seconds: float = 10.0, solver: str = "osqp", share_dynamics: bool = True) -> dict:
    """Run :func:`bench_engine` for ``seconds`` of simulated time and time it.

    Args:
        seconds: simulated time [s] (steps of 1 ms).
        solver: ``"osqp"`` or ``"daqp"`` (the controller's QPSolver back-end).
        share_dynamics: see the module docstring.

    Returns:
        ``offline_realtime_factor`` (simulated s per wall s of the loop), ``cpu_time_factor``
        (the same on the steps' thread CPU time: what the loop reaches with a core to itself),
        ``wall_s``, ``step_us`` per component (``sim``, ``estimator``, ``controller``, and
        ``cpu`` for the whole step; each median / p99 / mean [µs]), ``fallbacks`` (QP ticks that
        fell back), ``faults`` (Kortex), ``arm_state``, ``load_average`` (1 min, at the start),
        and the arguments.

    Raises:
        KinovaSafeComplianceError: on an unknown solver.
    """
    steps = int(round(seconds * 1000))
    load = os.getloadavg()[0]
    engine = bench_engine(steps * 1e-3, solver, share_dynamics)
    times = np.empty((steps, 4))
    start = time.perf_counter()
    steps = engine.run(times)
    wall = time.perf_counter() - start
    times = times[:steps]
    kortex = engine.driver.sim.kortex_status()
    return {"offline_realtime_factor": steps * 1e-3 / wall, "cpu_time_factor": steps * 1e-3 / times[:, 3].sum(),
            "wall_s": wall, "seconds": steps * 1e-3, "solver": solver, "share_dynamics": share_dynamics,
            "step_us": {key: _stats(times[:, i]) for i, key in enumerate(COMPONENTS + ("cpu",))},
            "fallbacks": engine.controller.counters.fallbacks, "faults": kortex.counters.faults,
            "arm_state": kortex.arm_state.name, "load_average": load}

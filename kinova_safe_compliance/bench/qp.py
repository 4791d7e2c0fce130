"""Time the QP motion generator per 1 ms tick on a realistic trajectory (no ROS).

What is timed is the controller's compiled tick (``control._controller_core``, driven through
:class:`~kinova_safe_compliance.control.compiled.CompiledCore` as ControllerPipeline drives it),
each stage measured from Python as the node calls it; ``--path reference`` times the readable
Python reference (ControlState, build_qp, QPSolver, compute_torque) instead, for comparison.

The tool frame follows a horizontal circle (feedforward pose, twist and acceleration) while a
posture task holds the null space, with torque, velocity and joint-limit constraints, a mild
external push and γ ramps; gains, weights and limits are the shipped ones
(config/qp_controller.yaml, built by ``control.pipeline.from_parameters`` as the node builds them),
and γ is stepped only while a ramp runs, as the node does. The
loop is closed through Pinocchio forward dynamics with the motor-side inertia,
q̈ = M_motor⁻¹(τʳ − C q̇ − g + τe); the simulation is not timed. Printed per tick [µs], as
median / p90 / p99 / max: the dynamics update, the QP part (target and γ updates, the QP build,
its solve, τʳ by eq. (10)) and its stages, both together, the whole tick as one call
(``tick``: the compiled update + solve, the figure issue #17 asks ≤ 50 µs p50, ≤ 100 µs p99 of;
the compiled stages build/solve/τʳ are timed inside the core) (issue 6:
median < 200 µs, p99 < 500 µs), the thread CPU time of both, the solver's own time; plus the
solver's iterations and any failures. ``--solver daqp`` times the loop with the DAQP back-end
instead of OSQP. With ``--repeat R`` the run is repeated R times (fresh controller each time)
and the median over the runs of each figure is printed too: the machine is shared, so read
single runs with care and note its load (printed).

``--compare-solvers`` records the QPs of two trajectories — this circle, and a push that drives
joint 4 into its velocity limit and its joint-limit damper (constraints active) — and solves
each recorded QP, in order and warm-started like the controller does, with QPSolver's two
back-ends: OSQP (the default; also with OSQP's own default of 10 scaling passes, for reference)
and DAQP, a dense dual active-set solver from PyPI (pinned in requirements.txt; the comparison
is skipped with a note if it is missing). Each is timed per
QPSolver.solve call, data conversion included; the solutions are compared with a reference
(DAQP's exact active-set solution, checked against OSQP at 1e-10).

Usage: scripts/bench_qp [--steps N] [--warmup N] [--repeat R] [--solver osqp|daqp]
                        [--path compiled|reference] [--json FILE] [--compare-solvers]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from kinova_safe_compliance.bags.replay import node_parameters
from kinova_safe_compliance.control import (ControlError, NoSolutionFound, QPProblem, QPSolver, SolveResult, build_qp,
                                            compute_torque, fallback_torque)
from kinova_safe_compliance.control import _controller_core
from kinova_safe_compliance.control.compiled import CompiledCore, _osqp_options
from kinova_safe_compliance.control.pipeline import GAMMAS, from_parameters

__all__ = ["Circle", "Push", "main", "run"]

Q0 = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])
RADIUS, OMEGA = 0.05, 2.0 * np.pi * 0.5  # [m], [rad/s]
STAGES = ("dyn", "targets", "build", "solve", "torque")
LABELS = {
    "dyn": "dynamics (update)",
    "targets": "  targets + γ ramp",
    "build": "  QP build (eq. 24)",
    "solve": "  QP solve (+ the call)",
    "torque": "  τʳ (eq. 10)",
    "tick": "compiled tick, one call",
    "qp": "QP (targets, build, solve, τʳ)",
    "total": "QP + dynamics per tick",
    "cpu": "same, thread CPU time",
    "osqp": "of which the solver's own time",
}


def circle_target(center_pose, t):
    """Pose, twist and acceleration of a point on a horizontal circle around center_pose."""
    pose = center_pose.copy()
    c, s = np.cos(OMEGA * t), np.sin(OMEGA * t)
    pose[:3, 3] += RADIUS * np.array([c - 1.0, s, 0.0])
    twist = np.concatenate((RADIUS * OMEGA * np.array([-s, c, 0.0]), np.zeros(3)))
    accel = np.concatenate((-RADIUS * OMEGA**2 * np.array([c, s, 0.0]), np.zeros(3)))
    return pose, twist, accel


def stats(samples_s):
    """median, p90, p99, max [µs] of samples in seconds."""
    us = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(us)), "p90": float(np.percentile(us, 90)),
            "p99": float(np.percentile(us, 99)), "max": float(us.max())}


def fmt(s):
    return (f"median {s['median']:7.1f}  p90 {s['p90']:7.1f}  p99 {s['p99']:7.1f}  "
            f"max {s['max']:8.1f}")


def controller(scenario, solver: str = "osqp"):
    """The qp_controller's core from its shipped parameters (``config/qp_controller.yaml``), with
    the scenario's posture γ_0 and the given QP back-end (:func:`from_parameters`)."""
    params = {**node_parameters("qp_controller"), "qp_solver": solver, GAMMAS[1]: scenario.gamma_posture}
    return from_parameters(params)


class Circle:
    """The timed scenario: tool circle, posture γ ramps 0 ↔ 1, a 2 N.m push every other second."""

    q0 = Q0
    gamma_posture = 0.0

    def __init__(self, core, compiled=None):
        self.ee, self.posture = core.pose, core.posture
        self.ee.set_target_from_state(core.state)
        self.posture.set_target_from_state(core.state)
        self.center = self.ee.target_pose.copy()
        self.ramp = core.ramps[GAMMAS[1]]  # over gamma_ramp_time_s (0.2 s)
        self.tasks = [self.ee, self.posture]
        self.compiled = compiled  # the compiled tick the changes are copied into, or None
        if compiled is not None:
            compiled.push_task(self.ee)
            compiled.push_task(self.posture)

    def external_torque(self, k):
        return np.zeros(7) if (k // 1000) % 2 == 0 else np.array([0, 0, 0, 2.0, 0, 0, 0])

    def prepare(self, k, dt):
        """Untimed per-tick work (the trajectory generator); returns what apply() needs."""
        if k % 1000 == 500:
            self.ramp.set_target(1.0 - self.ramp.target[0])
        return circle_target(self.center, k * dt)

    def apply(self, target):
        """Timed per-tick work outside build/solve: γ ramp and the feedforward target."""
        if not self.ramp.done:  # as the node: the setter validates, skip it when steady
            self.posture.gamma = self.ramp.step()
            if self.compiled is not None:
                self.compiled.push_gamma(self.posture)
        self.ee.set_target(*target)
        if self.compiled is not None:
            self.compiled.push_target(self.ee)


class Push(Circle):
    """Constraints active: joint 4 starts 0.3 rad from its limit; a 25 N.m push, compliant
    posture (γ = 1), drives it into its velocity limit and then into the joint-limit damper."""

    q0 = np.array([0.0, 0.26, 3.14, -2.25, 0.0, 0.96, 1.57])
    gamma_posture = 1.0

    def __init__(self, core, compiled=None):
        super().__init__(core, compiled)
        self.tasks = [self.posture]
        if compiled is not None:
            compiled.core.set_tasks(["posture"])

    def external_torque(self, k):
        tau = np.zeros(7)
        tau[3] = -25.0 if (k // 1500) % 2 == 0 else 25.0
        return tau

    def prepare(self, k, dt):
        return None

    def apply(self, target):
        pass


def run(steps, warmup, scenario=Circle, record=False, solver="osqp", path="compiled"):
    """Close the loop for warmup + steps ticks; time the last ``steps``. Returns a dict.

    ``path``: ``"compiled"`` (the controller's compiled tick) or ``"reference"`` (the Python one;
    ``record`` keeps its QPs).
    """
    core = controller(scenario, solver)
    if path == "compiled":
        return _run_compiled(steps, warmup, scenario, CompiledCore(core))
    state, solver, constraints, dt = core.state, core.solver, list(core.constraints.values()), core.state.dt
    q, v = scenario.q0.copy(), np.zeros(7)
    state.update(q, v)
    sc = scenario(core)
    times = {key: [] for key in STAGES + ("cpu", "osqp")}
    iters, failures, problems = [], 0, []
    clock, cpu = time.perf_counter, time.thread_time
    for k in range(steps + warmup):
        tau_e = sc.external_torque(k)
        target = sc.prepare(k, dt)  # the trajectory generator is not timed
        c0, t0 = cpu(), clock()
        state.update(q, v, tau_e)
        t1 = clock()
        sc.apply(target)
        t2 = clock()
        problem = build_qp(state, sc.tasks, constraints)
        t3 = clock()
        try:
            qdd_r = solver.solve(problem)
            t4 = clock()
            tau = compute_torque(state, qdd_r)
        except NoSolutionFound:
            t4 = clock()
            tau, failures = fallback_torque(state), failures + 1
        t5, c5 = clock(), cpu()
        if k >= warmup:
            for key, a, b in zip(STAGES, (t0, t1, t2, t3, t4), (t1, t2, t3, t4, t5)):
                times[key].append(b - a)
            times["cpu"].append(c5 - c0)
            times["osqp"].append(solver.last_result.run_time)
            iters.append(solver.last_result.iterations)
            if record:
                problems.append(tuple(np.array(a) for a in
                                      (problem.P, problem.q, problem.G, problem.h)))
        q, v = _plant(state.terms, tau, tau_e, q, v, dt)
    return _result(times, iters, failures, problems, sc, state, scenario)


def _plant(terms, tau, tau_e, q, v, dt):
    """One step of q̈ = M_motor⁻¹(τʳ − C q̇ − g + τe), semi-implicit (not timed)."""
    a = np.linalg.solve(terms.M_motor, tau - terms.Cv - terms.g + tau_e)
    v = v + dt * a
    return q + dt * v, v


def _result(times, iters, failures, problems, sc, state, scenario):
    t = {key: np.array(val) for key, val in times.items()}
    t["qp"] = t["targets"] + t["build"] + t["solve"] + t["torque"]
    t["total"] = t["dyn"] + t["qp"]
    err = sc.ee.compute_error(state) if scenario is Circle else np.zeros(6)
    return {"times": t, "iters": np.array(iters), "failures": failures, "problems": problems,
            "tracking_error": (float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:])))}


def _run_compiled(steps, warmup, scenario, core):
    """The loop of :func:`run` on the compiled tick: update, the scenario's changes, solve."""
    compiled, dt = core.compiled, core._state.dt
    q, v = scenario.q0.copy(), np.zeros(7)
    core.update(q, v, np.zeros(7))
    sc = scenario(core, compiled)
    times = {key: [] for key in STAGES + ("cpu", "osqp", "tick")}
    iters, failures = [], 0
    clock, cpu = time.perf_counter, time.thread_time
    for k in range(steps + warmup):
        tau_e = sc.external_torque(k)
        target = sc.prepare(k, dt)
        c0, t0 = cpu(), clock()
        core.update(q, v, tau_e)
        t1 = clock()
        sc.apply(target)
        t2 = clock()
        try:
            tau = compiled.solve()
        except ControlError:
            tau, failures = compiled.fallback_torque(None), failures + 1
        t3, c3 = clock(), cpu()
        if k >= warmup:
            build, solve, torque = compiled.core.stage_us
            for key, value in (("dyn", t1 - t0), ("targets", t2 - t1), ("build", build * 1e-6),
                               ("solve", (t3 - t2) - (build + torque) * 1e-6), ("torque", torque * 1e-6),
                               ("cpu", c3 - c0), ("tick", (t1 - t0) + (t3 - t2))):
                times[key].append(value)
            result = compiled.last_result()
            times["osqp"].append(result.run_time)
            iters.append(result.iterations)
        q, v = _plant(core.state.terms, tau, tau_e, q, v, dt)  # the Python state: the plant's model
    return _result(times, iters, failures, [], sc, core.state, scenario)


def report_runs(args):
    keys = ("dyn", "targets", "build", "solve", "torque", "qp", "total", "cpu", "osqp")
    keys += ("tick",) if args.path == "compiled" else ()
    per_run = []
    for r in range(args.repeat):
        res = run(args.steps, args.warmup, solver=args.solver, path=args.path)
        s = {key: stats(res["times"][key]) for key in keys}
        per_run.append(s)
        print(f"run {r + 1}/{args.repeat}: {args.steps} ticks at 1 ms (after {args.warmup} "
              f"warm-up ticks), {args.path} tick, solver {args.solver!r} [µs], load average "
              f"{os.getloadavg()[0]:.2f}")
        for key in keys:
            print(f"  {LABELS[key]:32s} {fmt(s[key])}")
        it = res["iters"]
        print(f"  solver iterations: median {np.median(it):.0f}, p99 {np.percentile(it, 99):.0f}, "
              f"max {it.max()}; failures (fallback torque): {res['failures']}")
        e = res["tracking_error"]
        print(f"  final tracking error: {e[0] * 1e3:.2f} mm, {e[1] * 1e3:.2f} mrad")
    summary = {key: {q: float(np.median([s[key][q] for s in per_run]))
                     for q in ("median", "p90", "p99", "max")} for key in keys}
    if args.repeat > 1:
        print(f"median over {args.repeat} runs [µs]:")
        for key in keys:
            print(f"  {LABELS[key]:32s} {fmt(summary[key])}")
    total = summary["total"]
    verdict = "meets" if total["median"] < 200 and total["p99"] < 500 else "MISSES"
    cpu = summary["cpu"]
    print(f"QP + dynamics: median {total['median']:.1f} µs, p99 {total['p99']:.1f} µs — "
          f"{verdict} issue 6 (median < 200 µs, p99 < 500 µs); thread CPU time: median "
          f"{cpu['median']:.1f} µs, p99 {cpu['p99']:.1f} µs (the wall clock also counts the "
          f"time other processes held the CPU: load average {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs)")
    return {"runs": per_run, "summary": summary}


# ------------------------------------------------------------------ solver comparison
def _daqp_available():
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


def _solve_all(problems, solver):
    """Solve recorded (P, q, G, h) in order with one QPSolver (warm-started as in the loop)."""
    xs, times, cpu_times, iters, fails = [], [], [], [], 0
    clock, cpu = time.perf_counter, time.thread_time
    for P, q, G, h in problems:
        problem = QPProblem(P=P, q=q, G=G, h=h, constraint_rows=(), row_capacity=34)
        c0, t0 = cpu(), clock()
        try:
            x = solver.solve(problem)
        except NoSolutionFound:
            x, fails = np.full(P.shape[0], np.nan), fails + 1
        t1, c1 = clock(), cpu()
        times.append(t1 - t0)
        cpu_times.append(c1 - c0)
        xs.append(x)
        iters.append(solver.last_result.iterations)
    return np.array(xs), np.array(times), np.array(iters), fails, np.array(cpu_times)


class _CompiledOsqp:
    """The controller core's compiled OSQP behind QPSolver's solve(problem) / last_result."""

    def __init__(self):
        self._solver = _controller_core.OsqpSolver(_osqp_options(QPSolver()))
        self.last_result = None

    def solve(self, problem):
        status, x = self._solver.solve(problem.P, problem.q, problem.G, problem.h, problem.row_capacity)
        text, status_val, iterations, run_time = self._solver.solve_info
        self.last_result = SolveResult(x, text, status_val, iterations, run_time)
        if status:
            raise NoSolutionFound(problem, text, self.last_result)
        return x


def compare_solvers(args):
    if not _daqp_available():
        print("solver comparison skipped: daqp is not installed (scripts/setup installs the "
              "pinned version; or .venv/bin/pip install daqp)")
        return None
    out = {}
    for scenario in (Circle, Push):
        problems = run(args.steps, args.warmup, scenario, record=True, path="reference")["problems"]
        # Reference: DAQP (exact active set), cross-checked against OSQP at 1e-10.
        ref = _solve_all(problems, QPSolver(solver="daqp"))[0]
        tight = _solve_all(problems, QPSolver(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000))[0]
        rows = {}
        for name, make in (("OSQP (QPSolver default)", lambda: QPSolver()),
                           ("OSQP compiled (the controller's)", _CompiledOsqp),
                           ("OSQP, OSQP's scaling=10", lambda: QPSolver(scaling=10)),
                           ("DAQP (QPSolver solver='daqp')", lambda: QPSolver(solver="daqp"))):
            runs = [_solve_all(problems, make()) for _ in range(args.repeat)]
            xs, _, iters, fails, _ = runs[0]
            t = np.median([[stats(r[i])[k] for i in (1, 4) for k in ("median", "p99")]
                           for r in runs], axis=0)
            err = np.abs(xs - ref).max(axis=1)
            viol = np.array([max(float(np.max(G @ x - h, initial=0.0)), 0.0)
                             for x, (_, _, G, h) in zip(xs, problems)])
            rows[name] = {"median_us": float(t[0]), "p99_us": float(t[1]),
                          "cpu_median_us": float(t[2]), "cpu_p99_us": float(t[3]),
                          "iterations_median": float(np.median(iters)),
                          "iterations_max": int(iters.max()), "failures": int(fails),
                          "dx_max": float(np.nanmax(err)), "dx_median": float(np.nanmedian(err)),
                          "violation_max": float(np.nanmax(viol))}
        active = [int(np.count_nonzero(G @ x - h > -1e-6)) for x, (_, _, G, h)
                  in zip(ref, problems)]
        out[scenario.__name__] = {
            "qps": len(problems), "active_rows_median": float(np.median(active)),
            "active_rows_max": int(max(active)),
            "reference_gap": float(np.abs(ref - tight).max()), "solvers": rows}
        print(f"\n{scenario.__name__}: {len(problems)} recorded QPs (7 variables, "
              f"{min(p[2].shape[0] for p in problems)}-{max(p[2].shape[0] for p in problems)} "
              f"rows; active rows at the optimum median {np.median(active):.0f}, max "
              f"{max(active)}); reference DAQP vs OSQP at 1e-10: "
              f"{out[scenario.__name__]['reference_gap']:.1e} rad/s²")
        print(f"  {'solver':31s} {'median µs':>9s} {'p99 µs':>8s} {'CPU med':>8s} {'CPU p99':>8s} "
              f"{'iter med/max':>12s} {'|Δx|∞ med':>10s} {'|Δx|∞ max':>10s} {'viol max':>9s} "
              f"{'fail':>4s}")
        for name, r in rows.items():
            print(f"  {name:31s} {r['median_us']:9.1f} {r['p99_us']:8.1f} "
                  f"{r['cpu_median_us']:8.1f} {r['cpu_p99_us']:8.1f} "
                  f"{r['iterations_median']:6.0f}/{r['iterations_max']:<5d} "
                  f"{r['dx_median']:10.1e} {r['dx_max']:10.1e} {r['violation_max']:9.1e} "
                  f"{r['failures']:4d}")
    print("  (time per QPSolver.solve, wall clock and thread CPU time, median over the repeats; "
          "|Δx|∞ [rad/s²] from the reference; viol = max(Gx − h) [rad/s² or N.m]; load average "
          f"{os.getloadavg()[0]:.2f})")
    return out


def main(argv=None) -> int:
    """``scripts/bench_qp``: the timed loop, or ``--compare-solvers``; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=1, help="runs (median over them)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    parser.add_argument("--solver", choices=("osqp", "daqp"), default="osqp",
                        help="QPSolver back-end of the timed loop (default: osqp, the shipped one)")
    parser.add_argument("--path", choices=("compiled", "reference"), default="compiled",
                        help="the compiled tick (default: what the node runs) or the Python reference")
    parser.add_argument("--compare-solvers", action="store_true",
                        help="OSQP vs DAQP on recorded QPs instead of the timed loop")
    args = parser.parse_args(argv)
    result = {"load_average": os.getloadavg()[0], "cpus": os.cpu_count(), "solver": args.solver, "path": args.path}
    if args.compare_solvers:
        result["solvers"] = compare_solvers(args)
    else:
        result.update(report_runs(args))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

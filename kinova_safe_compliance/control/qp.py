"""Assemble the compliant QP (24) on q̈ʳ, solve it with OSQP, and map q̈ʳ to τʳ (10).

:func:`build_qp` returns a plain, inspectable :class:`QPProblem`; :class:`QPSolver` keeps one
OSQP workspace whose sparsity pattern is fixed at set-up (P dense upper triangle, A dense with a
reserved number of rows) so each tick only updates values, warm-started from the last solution
(or, with ``solver="daqp"``, a DAQP workspace with the same duties).

Speed: at 1 kHz every numpy call on these 7-vectors costs about a microsecond of overhead, more
than its arithmetic, so the per-tick path is written with few calls; the tasks and constraints
keep the shape of mink/pink (compute_error / compute_jacobian / compute_qp_inequalities).
"""

from __future__ import annotations

import math
import operator
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.control._osqp import INF, SOLVED, OsqpWorkspace, SolveResult
from kinova_safe_compliance.control.exceptions import (
    ConstraintDefinitionError, ControlError, NoSolutionFound)

__all__ = ["QPProblem", "QPSolver", "SolveResult", "build_qp", "compute_torque"]


class QPProblem(NamedTuple):
    """min ½ xᵀ P x + qᵀ x  s.t.  G x ≤ h, on x = q̈ʳ [rad/s²] (eq. (24)).

    Immutable; a named tuple because one is made every tick (a third of a frozen dataclass).

    Attributes:
        P: (nv x nv) symmetric Hessian; q: (nv) linear term.
        G: (m x nv) stacked constraint rows; h: (m).
        constraint_rows: (constraint, slice of rows of G and h) for every constraint, in order.
        row_capacity: rows the solver reserves (sum of the constraints' ``max_rows``).
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    constraint_rows: tuple
    row_capacity: int

    @property
    def nv(self) -> int:
        return self.P.shape[0]

    def rows_of(self, constraint) -> slice:
        """The rows of G and h that belong to ``constraint`` (KeyError if absent)."""
        for owner, rows in self.constraint_rows:
            if owner is constraint:
                return rows
        raise KeyError(f"{constraint!r} is not part of this problem")

    def describe_rows(self) -> str:
        """e.g. ``TorqueLimit(...)[0:14], VelocityLimit(...)[14:28]``."""
        return ", ".join(f"{c!r}[{r.start}:{r.stop}]" for c, r in self.constraint_rows) or "none"

    def max_violation(self, x: np.ndarray) -> float:
        """max(G x − h, 0): how far x breaks the constraints."""
        return float(np.max(self.G @ x - self.h, initial=0.0))


def build_qp(state, tasks, constraints=(), regularization: float = 1e-9) -> QPProblem:
    """Sum the tasks' objectives and stack the constraints' rows at this tick (eq. (24)).

    Args:
        state: the tick's :class:`~kinova_safe_compliance.control.state.ControlState`.
        tasks: iterable of :class:`~kinova_safe_compliance.control.tasks.Task`.
        constraints: iterable of :class:`~kinova_safe_compliance.control.constraints.Constraint`.
        regularization: ε [-] added as ε I to P so the QP stays strictly convex.

    Raises:
        ConstraintDefinitionError: if a constraint returns rows of the wrong shape.
    """
    nv = state.nv
    P = q = None
    for task in tasks:
        H, c = task.compute_qp_objective(state)
        if P is None:  # new arrays from the first task's terms, then summed in place
            P, q = H + _scaled_identity(nv, regularization), c.copy()
        else:
            P += H
            q += c
    if P is None:
        P, q = _scaled_identity(nv, regularization).copy(), np.zeros(nv)
    G, h, rows, capacity = _stack_constraints(state, constraints)
    P += P.T  # P exactly symmetric (OSQP reads its upper triangle): ½ (P + Pᵀ) in two steps
    P *= 0.5
    return QPProblem(P, q, G, h, rows, capacity)


_SCALED_IDENTITY = {}


def _scaled_identity(nv: int, scale: float) -> np.ndarray:
    """A shared read-only ε I (nv x nv), made once per (nv, ε)."""
    key = (nv, scale)
    eye = _SCALED_IDENTITY.get(key)
    if eye is None:
        eye = _SCALED_IDENTITY[key] = scale * np.eye(nv)
        eye.flags.writeable = False
    return eye


def _stack_constraints(state, constraints):
    """(G, h, ((constraint, rows), ...), reserved rows) of every constraint, in order."""
    nv = state.nv
    G_blocks, h_blocks, sizes = [], [], []
    for constraint in constraints:
        G, h = constraint.compute_qp_inequalities(state)
        shape = G.shape
        if len(shape) != 2 or shape[1] != nv or h.shape != shape[:1]:
            raise ConstraintDefinitionError(
                f"{constraint!r} returned G {shape} and h {h.shape}; expected (m, {nv}) and (m,)")
        G_blocks.append(G)
        h_blocks.append(h)
        sizes.append(shape[0])
    if not G_blocks:
        return np.zeros((0, nv)), np.zeros(0), (), 0
    rows, capacity = _row_layout(state, constraints, sizes)
    return np.concatenate(G_blocks), np.concatenate(h_blocks), rows, capacity


_LAST_LAYOUT = [None, None, None, None]  # spec, constraints, sizes, (rows, capacity)


def _row_layout(state, constraints, sizes: list):
    """((constraint, rows), ...) and the reserved rows for blocks of these sizes, remembered
    for the last (spec, constraints, sizes): a tick's layout is almost always the last one's,
    and then no slice is built."""
    constraints = tuple(constraints)
    spec, last_constraints, last_sizes, layout = _LAST_LAYOUT
    if (spec is state.spec and last_sizes == sizes and len(last_constraints) == len(constraints)
            and all(map(operator.is_, last_constraints, constraints))):
        return layout
    rows, start, capacity = [], 0, 0
    for constraint, m in zip(constraints, sizes):
        rows.append((constraint, slice(start, start + m)))
        start += m
        capacity += max(constraint.max_rows(state), m)
    layout = (tuple(rows), capacity)
    _LAST_LAYOUT[:] = (state.spec, constraints, list(sizes), layout)
    return layout


def compute_torque(state, qdd_r: np.ndarray) -> np.ndarray:
    """τʳ = M_motor q̈ʳ + C q̇ + g − τ̂e [N.m] (eq. (10))."""
    return state.torque(qdd_r)


class QPSolver:
    """OSQP (or DAQP) on :class:`QPProblem`, set up once and updated in place each tick.

    The workspace reserves ``problem.row_capacity`` rows of A; rows a tick does not use are
    0 ≤ +inf. It is rebuilt only if a problem brings more rows or another nv.

    Args:
        eps_abs, eps_rel: OSQP's absolute and relative tolerances (q̈ʳ rows in [rad/s²],
            torque rows in [N.m]). The defaults hold a bound to ~1e-2 rad/s² on q̈ʳ, i.e.
            ~1e-5 rad/s on the next tick's q̇ at 1 ms, and measured ≤ 4e-3 rad/s² from the exact
            optimum, in ~10 iterations (p99 ~35) on a tracking run.
        max_iter: iteration cap per solve (reaching it counts as a failure). A QP pressed hard
            against many bounds (a push into the velocity limits) can take a few hundred.
        check_termination: check convergence every this many iterations.
        scaling: Ruiz equilibration passes. OSQP reruns them on every update of P and A, i.e.
            every tick: measured (osqp 1.1.3, this QP) update_data_mat ≈ 55 µs with OSQP's
            default 10 passes against ≈ 7 µs with 2, and no more iterations (a push into the
            limits: median 15 against 20). 0 or 1 lose accuracy on the torque rows.
        time_limit: OSQP's wall-time cap per solve [s]; None: no cap.
        solver: ``"osqp"`` (ADMM, the tolerances above) or ``"daqp"``, a dense dual active-set
            solver (pinned in requirements.txt, imported on first use) that returns the exact
            minimiser, warm-started from the last active set; with it only ``max_iter`` and
            ``time_limit`` apply. Side by side: ``scripts/bench_qp --compare-solvers``.

    Raises:
        ControlError: on an unknown solver.

    Attributes:
        setups: how many times the workspace was (re)built; 1 in steady operation.
        last_result: the :class:`SolveResult` of the last solve (x, status, iterations, run
            time), kept also after a failure.
    """

    def __init__(self, eps_abs: float = 1e-4, eps_rel: float = 1e-5, max_iter: int = 4000,
                 check_termination: int = 5, time_limit: float | None = None,
                 scaling: int = 2, solver: str = "osqp"):
        if solver not in _WORKSPACES:
            raise ControlError(f"QPSolver: solver must be one of {', '.join(_WORKSPACES)}, "
                               f"got {solver!r}")
        self.solver = solver
        if solver == "osqp":
            # polishing stays off: OSQP 1.1 prints "Polishing not needed" to stdout even when
            # quiet. A fixed adaptive-rho interval keeps iterations independent of timing.
            self.settings = dict(eps_abs=eps_abs, eps_rel=eps_rel, max_iter=max_iter,
                                 check_termination=check_termination, polishing=False,
                                 warm_starting=True, adaptive_rho_interval=25, verbose=False,
                                 scaling=scaling)
        else:
            self.settings = dict(iter_limit=max_iter)
        if time_limit is not None:
            self.settings["time_limit"] = time_limit
        self.setups = 0
        self.last_result = None
        self._workspace = None  # holds the reserved rows of A and u, reused every tick

    def solve(self, problem: QPProblem) -> np.ndarray:
        """q̈ʳ [rad/s²] minimising the problem.

        Raises:
            NoSolutionFound: on non-finite data, a status other than solved, or a non-finite x;
                the error carries the problem.
        """
        m = problem.G.shape[0]
        workspace = self._workspace
        if workspace is None or workspace.shape[1] != problem.nv or m > workspace.shape[0]:
            self._setup(problem)  # checks the data first; raises before any set-up
        elif not workspace.load(problem.P, problem.q, problem.G, problem.h):
            raise NoSolutionFound(problem, "non-finite problem data")
        else:
            workspace.update()
        result = self.last_result = self._workspace.solve()
        if result.status_val != self._solved or not math.isfinite(sum(result.x.tolist())):
            self._workspace.reset_warm_start()
            raise NoSolutionFound(problem, result.status, result)
        return result.x

    def _setup(self, problem: QPProblem) -> None:
        checksum = problem.P.sum() + problem.q.sum() + problem.G.sum() + problem.h.sum()
        if not np.isfinite(checksum):  # NaN and ±inf propagate through the sums
            raise NoSolutionFound(problem, "non-finite problem data")
        m = max(problem.row_capacity, problem.G.shape[0], 1)
        A, u = np.zeros((m, problem.nv)), np.full(m, INF)
        A[:problem.G.shape[0]], u[:problem.G.shape[0]] = problem.G, problem.h
        workspace, self._solved = _WORKSPACES[self.solver]()
        self._workspace = workspace(problem.P, problem.q, A, u, self.settings)
        self.setups += 1

    def __repr__(self) -> str:
        solver = "" if self.solver == "osqp" else f"solver={self.solver!r}, "
        return f"QPSolver(setups={self.setups}, {solver}{self.settings})"


def _osqp_workspace():
    return OsqpWorkspace, SOLVED


def _daqp_workspace():
    from kinova_safe_compliance.control._daqp import SOLVED as DAQP_SOLVED, DaqpWorkspace
    return DaqpWorkspace, DAQP_SOLVED


#: solver name → (workspace class, its "solved" status code), imported when first set up
_WORKSPACES = {"osqp": _osqp_workspace, "daqp": _daqp_workspace}

"""The one module that talks to OSQP (1.1.x): a workspace with a fixed sparsity pattern.

P is stored as its full upper triangle and A as a dense (m x n) block, every entry explicit, so
each tick's update only replaces values (OSQP then refactors its KKT matrix in place). Rows a
tick does not use are 0 ≤ +inf.

Speed note, measured on osqp 1.1.3: the public ``OSQP.solve()`` builds a namespace of every info
field on each call (≈ 17 µs here) and ``OSQP.update()`` clips the bounds again. When the wrapper
exposes its workspace (``OSQP._solver``, which those methods call themselves), it is driven
directly; otherwise the public methods are used. Both paths give the same numbers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

__all__ = ["INF", "SOLVED", "OsqpWorkspace", "SolveResult"]

INF = 1e30  # OSQP_INFTY: a bound at or beyond it is treated as absent
SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


class SolveResult(NamedTuple):
    """What one OSQP solve returned.

    Attributes:
        x: primal solution (a copy); status: OSQP's status text; status_val: its code;
        iterations: ADMM iterations; run_time: OSQP's own time [s].
    """

    x: np.ndarray
    status: str
    status_val: int
    iterations: int
    run_time: float


class OsqpWorkspace:
    """min ½ xᵀ P x + qᵀ x s.t. A x ≤ u (l = −inf on every row), values updated in place.

    The values OSQP is given each tick — P's upper triangle, q, A column by column, u — live
    in one flat buffer, filled in place by :meth:`load`, so that a single sum tells whether
    any of them is NaN or infinite before anything reaches OSQP.
    """

    def __init__(self, P: np.ndarray, q: np.ndarray, A: np.ndarray, u: np.ndarray,
                 settings: dict):
        n, m = P.shape[0], A.shape[0]
        self.shape = A.shape
        cols, rows = np.tril_indices(n)  # column-major order of the upper triangle
        ntri = rows.size
        self._triu = (rows, cols)
        self._triu_flat = np.ravel_multi_index(self._triu, (n, n))
        self._buf = np.zeros(ntri + n + m * n + m)
        self._Px = self._buf[:ntri]
        self._q = self._buf[ntri:ntri + n]
        self._Ax = self._buf[ntri + n:ntri + n + m * n]
        self._A = self._Ax.reshape(n, m).T  # (m x n) view: column j is Ax[j m:(j+1) m]
        self._u = self._buf[ntri + n + m * n:]
        self._u[:] = INF
        self._used = m
        self.load(P, q, A, u)
        P_csc = sp.csc_matrix((self._Px.copy(), rows, np.r_[0, np.cumsum(np.arange(1, n + 1))]),
                              shape=(n, n))
        A_csc = sp.csc_matrix((self._Ax.copy(), np.tile(np.arange(m), n),
                               np.arange(0, m * n + 1, m)), shape=(m, n))
        self._osqp = osqp.OSQP()
        self._osqp.setup(P_csc, self._q.copy(), A_csc, np.full(m, -INF), self._u.copy(),
                         **settings)
        raw = getattr(self._osqp, "_solver", None)
        self._raw = raw if all(hasattr(raw, a) for a in
                               ("update_data_vec", "update_data_mat", "solve", "solution",
                                "info")) else None

    def load(self, P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray) -> bool:
        """Copy P (upper triangle), q, the rows G x ≤ h (the first G.shape[0] rows; the rows
        after them become 0 ≤ +inf) into the buffer; False if any value is not finite."""
        m = G.shape[0]
        np.take(P, self._triu_flat, out=self._Px)
        self._q[:] = q
        self._A[:m] = G
        self._u[:m] = h
        if m < self._used:
            self._A[m:self._used] = 0.0
            self._u[m:self._used] = INF
        self._used = m
        return math.isfinite(self._buf.sum())  # NaN and ±inf propagate through the sum

    def update(self) -> None:
        """Hand the loaded values to OSQP (same sparsity pattern; it refactors in place)."""
        if self._raw is None:
            self._osqp.update(q=self._q, u=self._u, Px=self._Px, Ax=self._Ax)
        else:
            # positional (q, l, u) and (P_x, P_i, A_x, A_i): pybind11 parses keywords slower
            self._raw.update_data_vec(self._q, None, self._u)
            self._raw.update_data_mat(self._Px, None, self._Ax, None)

    def solve(self) -> SolveResult:
        """Run OSQP, warm-started from the previous solution."""
        if self._raw is None:
            res = self._osqp.solve(raise_error=False)
            x, info = np.array(res.x, dtype=float), res.info
        else:
            self._raw.solve()
            x, info = self._raw.solution.x, self._raw.info  # x: a new float64 array per access
        return SolveResult(x, str(info.status), int(info.status_val), int(info.iter),
                           float(info.run_time))

    def reset_warm_start(self) -> None:
        """Start the next solve from zero (after a failure, the iterates may be garbage)."""
        self._osqp.warm_start(x=np.zeros(self.shape[1]), y=np.zeros(self.shape[0]))

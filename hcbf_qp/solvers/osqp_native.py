r"""OSQP with a persistent workspace, for the control loop.

One ``osqp.OSQP`` workspace is set up for a problem structure and updated in place
for every later problem with the same structure: :math:`q`, :math:`l`, :math:`u` each
call, the values of :math:`P` (upper triangle) and :math:`A` only when they changed.
Each solve starts cold (``DEFAULT_OPTIONS`` says why; ``warm_start`` of :meth:`solve` still
starts from the given ``x``). A new structure (other
``k``, ``r``, or bounds appearing/disappearing) triggers a new setup, counted in
``extras["setups"]``.

The constraint matrix is :math:`[G; A; I]` (equality rows with ``l = u = b``, OSQP's
native equality; the identity only when the problem has bounds, with :math:`\pm\infty`
where a bound is absent), stored with a *dense* sparsity pattern (explicit zeros kept) so
that any new ``G`` fits the same pattern.

Why it once ran to ``MAX_ITER`` (issue 10, item 8): the shield's relaxed QP puts the l1
penalty ``q = 1e4`` of its slack beside ``P = 2``; ADMM at ``eps = 1e-9`` did not converge
in 20000 iterations from a cold start. Scaled by the objective normalisation every backend
now gets (:mod:`~hcbf_qp.solvers.prepare`, ``q`` to 1), it converges in about 3000.

Options as :mod:`~hcbf_qp.solvers.osqp_` (eps 1e-9, polishing), and the same
``STATUS_MAP``. OSQP's polishing message on ``sys.stdout`` is discarded.
"""

from __future__ import annotations

import sys
import time
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status
from .base import Backend, exception_message, failure, result
from .osqp_ import DEFAULT_OPTIONS as _QPSOLVERS_OPTIONS
from .osqp_ import DISCARD, STATUS_MAP, osqp_option_names, osqp_status_names

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "OsqpNativeBackend"]

DEFAULT_OPTIONS: dict[str, Any] = {
    **{k: v for k, v in _QPSOLVERS_OPTIONS.items() if k != "raise_error"},
    "warm_starting": False,
    "adaptive_rho_interval": 25,
}
"""OSQP settings passed to ``setup``: the qpsolvers route's (eps 1e-9, polishing), and

* ``warm_starting=False``: every solve starts from zero. Measured on the shield's one-row QP
  (``python benchmarks/bench_solvers.py --osqp-anatomy``, docs/speed-native.md): from zero the
  random states converge by the first termination check (25 iterations in the median, where the
  warm start takes 50; 50 either way on a smooth trajectory), and from the previous answer an
  inactive row ends within ``eps`` of ``u_b = 0`` instead of at it (polishing is skipped when no
  row is active): about 74 % of the answers exact to 1e-12 with the warm start, 100 % without.
* ``adaptive_rho_interval=25``: ``rho`` is adapted every 25 iterations, not on an interval
  OSQP derives from its measured setup time (``0``, its default), so that the iterations, the
  time and the answers to the last bits do not depend on the machine's load (under load the
  timed interval took 150 iterations in the median on the same states). The relaxed QP of
  issue 10 then takes 3,075 iterations instead of 1,500.
"""

_perf = time.perf_counter


class _Workspace:
    """An OSQP solver for one structure ``(k, r, with_bounds)`` and its data buffers."""

    def __init__(self, problem: QPProblem, options: dict[str, Any], fast_path: bool) -> None:
        import osqp
        import scipy.sparse as spa

        k, r0, me = problem.k, problem.r, problem.me
        self.key = _key(problem)
        with_bounds = self.key[3]
        r = r0 + me  # rows of [G; A]
        self.r0 = r0
        m = r + (k if with_bounds else 0)
        # P: upper triangle, dense pattern, column by column
        rows, cols = [], []
        for j in range(k):
            for i in range(j + 1):
                rows.append(i)
                cols.append(j)
        self.P_rows = np.array(rows)
        self.P_cols = np.array(cols)
        P_indptr = np.concatenate([[0], np.cumsum(np.arange(1, k + 1))])
        self.Px = np.array(problem.P[self.P_rows, self.P_cols])
        P_csc = spa.csc_matrix((self.Px.copy(), self.P_rows.copy(), P_indptr), shape=(k, k))
        # A = [G; I]: each column holds its r entries of G, then 1 on row r + j
        per_col = r + (1 if with_bounds else 0)
        indices: list[int] = []
        for j in range(k):
            indices.extend(range(r))
            if with_bounds:
                indices.append(r + j)
        self.Ax = np.ones(k * per_col)
        self.Ax_view = self.Ax.reshape(k, per_col)  # row j = column j of A
        if r:
            self.Ax_view[:, :r] = _rows(problem).T
        A_csc = spa.csc_matrix(
            (self.Ax.copy(), np.array(indices, dtype=np.int64), np.arange(k + 1) * per_col), shape=(m, k)
        )
        self.solver = osqp.OSQP()
        self.inf = float(self.solver.constant("OSQP_INFTY"))
        self.l = np.full(m, -self.inf)
        self.u = np.full(m, self.inf)
        self.q = np.array(problem.q)
        self._fill_bounds(problem)
        self.solver.setup(P=P_csc, q=self.q.copy(), A=A_csc, l=self.l.copy(), u=self.u.copy(), **options)
        self.G_list = _rows(problem).tolist() if r else None
        self.P_list = problem.P.tolist()
        raw = getattr(self.solver, "_solver", None)
        self.raw = raw if fast_path and all(
            hasattr(raw, n) for n in ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        ) else None

    def _fill_bounds(self, problem: QPProblem) -> None:
        r0, me = problem.r, problem.me
        r = r0 + me
        inf = self.inf
        if r0 and problem.h is not None:
            np.minimum(problem.h, inf, out=self.u[:r0])
        if me and problem.b is not None:
            self.u[r0:r] = problem.b
            self.l[r0:r] = problem.b
        if self.key[3]:
            if problem.lb is None:
                self.l[r:] = -inf
            else:
                np.maximum(problem.lb, -inf, out=self.l[r:])
            if problem.ub is None:
                self.u[r:] = inf
            else:
                np.minimum(problem.ub, inf, out=self.u[r:])

    def update(self, problem: QPProblem) -> None:
        """Load ``problem``'s numbers (same structure) into the workspace."""
        self._fill_bounds(problem)
        self.q[:] = problem.q
        Px = Ax = None
        P_list = problem.P.tolist()
        if P_list != self.P_list:
            self.Px[:] = problem.P[self.P_rows, self.P_cols]
            Px = self.Px
            self.P_list = P_list
        r = problem.r + problem.me
        if r:
            M = _rows(problem)
            G_list = M.tolist()
            if G_list != self.G_list:
                self.Ax_view[:, :r] = M.T
                Ax = self.Ax
                self.G_list = G_list
        raw = self.raw
        if raw is not None:
            raw.update_data_vec(q=self.q, l=self.l, u=self.u)
            if Px is not None or Ax is not None:
                raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
        else:
            kwargs: dict[str, Any] = {"q": self.q, "l": self.l, "u": self.u}
            if Px is not None:
                kwargs["Px"] = Px
            if Ax is not None:
                kwargs["Ax"] = Ax
            self.solver.update(**kwargs)

    def run(self) -> tuple[int, int, int, np.ndarray, np.ndarray]:
        """Solve; return ``(status_val, iterations, status_polish, x, y)`` (copies)."""
        raw = self.raw
        if raw is not None:
            raw.solve()
            info = raw.info
            sol = raw.solution
            return int(info.status_val), int(info.iter), int(info.status_polish), sol.x, sol.y
        res = self.solver.solve(raise_error=False)
        info = res.info
        return int(info.status_val), int(info.iter), int(info.status_polish), np.array(res.x), np.array(res.y)


def _key(problem: QPProblem) -> tuple[int, int, int, bool]:
    """Workspace structure: ``(k, r, m_e, with_bounds)``."""
    return (problem.k, problem.r, problem.me, problem.lb is not None or problem.ub is not None)


def _rows(problem: QPProblem) -> np.ndarray:
    """``[G; A]`` (either may be absent)."""
    G, A = problem.G, problem.A
    if A is None:
        return G if G is not None else np.zeros((0, problem.k))
    return A if G is None else np.vstack([G, A])


class OsqpNativeBackend(Backend):
    """OSQP with a persistent workspace updated in place (re-setup on structure change)."""

    name: ClassVar[str] = "osqp_native"
    kind: ClassVar[str] = "ADMM"
    tolerance: ClassVar[float] = 1e-6
    persistent: ClassVar[bool] = True
    description: ClassVar[str] = (
        "OSQP persistent workspace updated in place, eps 1e-9 + polishing; "
        "handles semidefinite P"
    )
    STATUS_MAP: ClassVar[dict[Any, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    def __init__(self, *, fast_path: bool = True, **options: Any) -> None:
        super().__init__(**options)
        self.fast_path = bool(fast_path)
        """Call OSQP's compiled solver object directly (``OSQP._solver``: update and solve
        without the Python wrapper's per-call dict building), when the installed osqp has
        it; ``False`` uses the public ``update``/``solve`` only."""
        self._ws: _Workspace | None = None
        self._names = osqp_status_names()
        self.setups = 0
        """Number of workspace setups so far (1 + the re-setups)."""

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """OSQP settings (introspected), except ``raise_error``."""
        return osqp_option_names() - {"raise_error"}

    def reset(self) -> None:
        """Drop the workspace (the next call sets up a new one)."""
        self._ws = None

    def polish_wanted(self, raw: QPSolution) -> bool:
        """When OSQP's own polishing failed or was not run (``status_polish`` not 1 or 2)."""
        return raw.extras.get("status_polish") not in (1, 2)

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve, updating the workspace in place when the structure is unchanged."""
        t0 = _perf()
        ws = self._ws
        resetup = False
        saved = sys.stdout
        sys.stdout = DISCARD  # type: ignore[assignment]
        try:
            key = _key(problem)
            if ws is None or ws.key != key:
                ws = self._ws = None
                ws = _Workspace(problem, self.options, self.fast_path)
                self._ws = ws
                self.setups += 1
                resetup = True
            else:
                ws.update(problem)
            if x0 is not None:
                ws.solver.warm_start(x=x0)  # OSQP turns warm_starting on for good: off again below
            t1 = _perf()
            status_val, iters, polish, x, y = ws.run()
            if x0 is not None and not self.options.get("warm_starting", True):
                ws.solver.update_settings(warm_starting=False)
        except Exception as exc:  # a backend failure never escapes as an exception
            self._ws = None
            return failure(self, Status.SOLVER_ERROR, exception_message(exc), extras={"exception": exc})
        finally:
            sys.stdout = saved
        t2 = _perf()
        native = self._names.get(status_val, status_val)
        status = STATUS_MAP.get(native)
        extras = {"native_status": native, "setups": self.setups, "resetup": resetup,
                  "status_polish": polish, "fast_path": ws.raw is not None}
        if status is None:
            return failure(self, Status.SOLVER_ERROR, f"unmapped native status {native!r}",
                           setup_time=t1 - t0, solve_time=t2 - t1, extras=extras)
        r0, me = problem.r, problem.me
        z = y[:r0] if r0 else None
        ye = y[r0:r0 + me] if me else None
        z_box = y[r0 + me:] if problem.has_finite_bounds else None
        return result(
            self, problem, status, x, z=z, z_box=z_box, y=ye, iterations=iters,
            setup_time=t1 - t0, solve_time=t2 - t1, message=str(native), extras=extras,
        )

r"""DAQP through its own Python API (``daqp.Model``): a persistent workspace.

A ``daqp.Model`` is set up once per structure ``(k, r, m_e)`` and updated in place
(``Model.update``) for every later problem with the same structure; DAQP then starts
from the previous active set. ``H`` and ``A`` are passed to ``update`` only when they
changed. The layout is DAQP's: ``k`` simple bounds first (``+/-1e30`` where absent,
so the layout depends only on ``(k, r, m_e)``), then the ``r`` rows, then the ``m_e``
equality rows (DAQP's native equality: sense ``ACTIVE | IMMUTABLE``, ``blower = bupper``).

Options: ``primal_tol = 1e-12`` (as :mod:`~hcbf_qp.solvers.daqp_`), same ``STATUS_MAP``.
``warm_start`` is ignored: the previous active set is the warm start.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status
from .base import Backend, exception_message, failure, result
from .daqp_ import DAQP_EQUALITY, DAQP_INF, DEFAULT_OPTIONS, STATUS_MAP, daqp_option_names

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "DaqpNativeBackend"]

_perf = time.perf_counter


class _Workspace:
    """A ``daqp.Model`` for one structure ``(k, r)`` and its writable buffers."""

    def __init__(self, problem: QPProblem, options: dict[str, Any]) -> None:
        import daqp

        k, r, me = problem.k, problem.r, problem.me
        self.key = (k, r, me)
        self.H = np.array(problem.P)
        self.f = np.array(problem.q)
        blocks = [m for m in (problem.G, problem.A) if m is not None]
        self.A = np.vstack(blocks) if blocks else np.zeros((0, k))
        self.bu = np.empty(k + r + me)
        self.bl = np.full(k + r + me, -DAQP_INF)
        self.sense = np.zeros(k + r + me, dtype=np.intc)
        self.sense[k + r:] = DAQP_EQUALITY
        self._fill_bounds(problem)
        self.model = daqp.Model()
        if options:
            self.model.settings = dict(options)
        self.flag = int(self.model.setup(self.H, self.f, self.A, self.bu, self.bl, self.sense)[0])
        """Exit flag of the last setup/update (< 0: DAQP refused the data, e.g. -1 for a
        zero row with h < 0 detected while forming the LDP; the model must be set up again)."""
        self.P_list = problem.P.tolist()
        self.G_list = self.A.tolist() if r + me else None

    def _fill_bounds(self, problem: QPProblem) -> None:
        k, r, me = self.key
        bu, bl = self.bu, self.bl
        if problem.ub is None:
            bu[:k] = DAQP_INF
        else:
            np.minimum(problem.ub, DAQP_INF, out=bu[:k])
        if problem.lb is None:
            bl[:k] = -DAQP_INF
        else:
            np.maximum(problem.lb, -DAQP_INF, out=bl[:k])
        if r:
            bu[k:k + r] = problem.h
        if me:
            bu[k + r:] = problem.b
            self.bl[k + r:] = problem.b

    def update(self, problem: QPProblem) -> None:
        """Load the numbers of ``problem`` (same structure) into the model."""
        self._fill_bounds(problem)
        self.f[:] = problem.q
        H = A = None
        P_list = problem.P.tolist()
        if P_list != self.P_list:
            self.H[:] = problem.P
            H = self.H
            self.P_list = P_list
        _, r, me = self.key
        if r + me:
            if me:
                M = problem.A if not r else np.vstack([problem.G, problem.A])  # type: ignore[list-item]
            else:
                M = problem.G
            G_list = M.tolist()  # type: ignore[union-attr]
            if G_list != self.G_list:
                self.A[:] = M
                A = self.A
                self.G_list = G_list
        self.flag = int(self.model.update(H=H, f=self.f, A=A, bupper=self.bu, blower=self.bl))


class DaqpNativeBackend(Backend):
    """DAQP ``Model`` kept between calls (re-setup on a structure change)."""

    name: ClassVar[str] = "daqp_native"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-9
    persistent: ClassVar[bool] = True
    description: ClassVar[str] = (
        "DAQP dual active set through daqp.Model, updated in place, warm-started from the "
        "previous active set; the fastest general backend for small dense QPs"
    )
    STATUS_MAP: ClassVar[dict[Any, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self._ws: _Workspace | None = None
        self.setups = 0
        """Number of workspace setups so far (1 + the re-setups)."""

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """DAQP settings (introspected)."""
        return daqp_option_names()

    def reset(self) -> None:
        """Drop the workspace (the next call sets up a new one)."""
        self._ws = None

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve, updating the model in place when ``(k, r, m_e)`` is unchanged.

        ``x0`` is unused: the previous active set is the warm start.
        """
        t0 = _perf()
        ws = self._ws
        resetup = False
        try:
            if ws is None or ws.key != (problem.k, problem.r, problem.me):
                self._ws = None
                ws = _Workspace(problem, self.options)
                self._ws = ws
                self.setups += 1
                resetup = True
            else:
                ws.update(problem)
            t1 = _perf()
            info: dict[str, Any]
            if ws.flag < 0:  # refused at setup/update: its flag is the verdict; start afresh next time
                self._ws = None
                x, exitflag, info = None, ws.flag, {"lam": None, "iterations": 0}
            else:
                x, _, exitflag, info = ws.model.solve()
        except Exception as exc:  # a backend failure never escapes as an exception
            self._ws = None
            return failure(self, Status.SOLVER_ERROR, exception_message(exc), extras={"exception": exc})
        t2 = _perf()
        native = int(exitflag)
        extras = {"native_status": native, "setups": self.setups, "resetup": resetup,
                  "refused_at_update": ws.flag < 0}
        status = STATUS_MAP.get(native)
        if status is None:
            return failure(self, Status.SOLVER_ERROR, f"unmapped native status {native!r}",
                           setup_time=t1 - t0, solve_time=t2 - t1, extras=extras)
        k, r = problem.k, problem.r
        lam = info["lam"]
        z = lam[k:k + r] if r and lam is not None else None
        y = lam[k + r:] if problem.me and lam is not None else None
        z_box = lam[:k] if lam is not None and problem.has_finite_bounds else None
        return result(
            self, problem, status, x, z=z, z_box=z_box, y=y, iterations=int(info["iterations"]),
            setup_time=t1 - t0, solve_time=t2 - t1, message=f"exit flag {native}", extras=extras,
        )

r"""CasADi ``conic`` QP solvers called through ``Function.buffer()``: the fastest path.

A ``casadi.conic`` Function is built once per structure ``(k, r)`` (dense ``H`` and
``A`` sparsity) and bound to preallocated numpy buffers with ``Function.buffer()``; a
call copies the numbers of the problem into the input buffers, fires the trigger and
reads the output buffers, with no CasADi conversion in between (the ordinary call
costs 20-30 us of conversion, the buffered one under 1 us). Bounds ``lbx``/``ubx`` are
always inputs (``+/-inf`` where absent), so the structure is only ``(k, r)``.

The conic is built with ``error_on_fail=True``: a successful call returns without
touching CasADi's statistics (``stats()`` costs ~4 us); a failed one raises, and only
then are the statistics read to map the native ``return_status`` onto our Status.

Backends: ``casadi_daqp`` (DAQP plugin, exit flags as :mod:`~hcbf_qp.solvers.daqp_`)
and ``casadi_qpoases`` (qpOASES plugin, messages mapped below). qpOASES prints a
copyright banner on C ``stdout`` whenever a solver memory is created (at construction
and at ``buffer()``); those steps run under :func:`~hcbf_qp.solvers.base.quiet_stdout`
(once per structure), and it prints ``ERROR: ...`` lines when a QP fails, whatever
``printLevel`` says; CasADi relays those through Python's ``sys.stdout``, so every
qpOASES call runs with ``sys.stdout`` swapped for a discarding writer (~0.2 us; not
thread-safe for other threads' prints during the call).

CasADi's bundled DAQP (unlike daqp 0.11's ``Model``) fails on a semidefinite ``H``
(exit flag 0 at setup), so ``casadi_daqp`` requires ``P`` positive definite; it was
also seen returning success on a problem with a zero row ``0 x <= h < 0``, which the
rule of :func:`~hcbf_qp.solvers.base.finish` turns into INFEASIBLE.

Duals: CasADi's ``lam_a`` (rows) and ``lam_x`` (bounds) follow the qpsolvers sign
convention (positive at an active upper bound, negative at an active lower bound).

Equality rows ``A x = b`` are rows of the conic's ``a`` after ``G`` with ``lba = uba = b``
(both plugins treat equal bounds as an equality natively); the structure is then
``(k, r, m_e)``.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Hashable, Mapping
from typing import Any, ClassVar

import numpy as np

from ..errors import UnknownNameError
from ..qp import QPProblem, QPSolution, Status
from .base import (
    DISCARD,
    Backend,
    exception_message,
    failure,
    quiet_stdout,
    result,
)
from .daqp_ import STATUS_MAP as _DAQP_STATUS_MAP

__all__ = [
    "DAQP_STATUS_MAP",
    "QPOASES_STATUS_MAP",
    "UNIFIED_STATUS_MAP",
    "CasadiDaqpBackend",
    "CasadiQpoasesBackend",
]

_perf = time.perf_counter

UNIFIED_STATUS_MAP: dict[str, Status] = {
    "SOLVER_RET_SUCCESS": Status.OPTIMAL,
    "SOLVER_RET_LIMITED": Status.MAX_ITER,
    "SOLVER_RET_INFEASIBLE": Status.INFEASIBLE,
    "SOLVER_RET_NAN": Status.NUMERICAL_ERROR,
    "SOLVER_RET_EXCEPTION": Status.SOLVER_ERROR,
    "SOLVER_RET_UNKNOWN": Status.SOLVER_ERROR,
}
"""CasADi ``unified_return_status`` -> Status: used only when a plugin's own
``return_status`` is not in its map."""

DAQP_STATUS_MAP: dict[Hashable, Status] = dict(_DAQP_STATUS_MAP)
"""CasADi's DAQP plugin reports DAQP's exit flag as ``return_status``."""

QPOASES_STATUS_MAP: dict[Hashable, Status] = {
    "Successful return.": Status.OPTIMAL,
    "Premature homotopy termination because QP is infeasible.": Status.INFEASIBLE,
    "QP is infeasible.": Status.INFEASIBLE,
    "Premature homotopy termination because QP is unbounded.": Status.DUAL_INFEASIBLE,
    "QP is unbounded.": Status.DUAL_INFEASIBLE,
    "Initial QP could not be solved due to infeasibility!": Status.INFEASIBLE,
    "Initial QP could not be solved due to unboundedness!": Status.DUAL_INFEASIBLE,
    "Maximum number of working set recalculations performed.": Status.MAX_ITER,
    "Initial QP could not be solved.": Status.NUMERICAL_ERROR,
    "Abnormal termination due to TQ factorisation.": Status.NUMERICAL_ERROR,
}
"""qpOASES ``return_status`` message -> Status (others: via ``unified_return_status``)."""


class _Workspace:
    """A conic Function for ``(k, r)`` bound to numpy buffers."""

    def __init__(
        self, plugin: str, k: int, r: int, options: Mapping[str, Any], quiet: bool, me: int = 0
    ) -> None:
        import casadi

        self.key = (k, r, me)
        self.r0 = r
        quiet_ctx = quiet_stdout() if quiet else contextlib.nullcontext()
        r = r + me
        with quiet_ctx:
            self.fn = casadi.conic(
                f"hcbf_{plugin}_{k}x{r}" + (f"e{me}" if me else ""), plugin,
                {"h": casadi.Sparsity.dense(k, k), "a": casadi.Sparsity.dense(r, k)},
                {**options, "error_on_fail": True},
            )
            self.buf, self.trigger = self.fn.buffer()
        fn = self.fn
        self.inp = {fn.name_in(i): np.zeros(fn.sparsity_in(i).nnz()) for i in range(fn.n_in())}
        self.out = {fn.name_out(i): np.zeros(fn.sparsity_out(i).nnz()) for i in range(fn.n_out())}
        for i in range(fn.n_in()):
            self.buf.set_arg(i, memoryview(self.inp[fn.name_in(i)]))  # type: ignore[call-arg, arg-type]
        for i in range(fn.n_out()):
            self.buf.set_res(i, memoryview(self.out[fn.name_out(i)]))  # type: ignore[call-arg, arg-type]
        self.h = self.inp["h"]
        self.g = self.inp["g"]
        self.a = self.inp["a"]
        self.a_mat = self.a.reshape(k, r)  # column-major storage of A (r x k): row j = column j
        self.lba = self.inp["lba"]
        self.uba = self.inp["uba"]
        self.lbx = self.inp["lbx"]
        self.ubx = self.inp["ubx"]
        self.x0 = self.inp["x0"]
        self.lba[:] = -np.inf
        self.x = self.out["x"]
        self.lam_a = self.out["lam_a"]
        self.lam_x = self.out["lam_x"]

    def load(self, problem: QPProblem) -> None:
        """Copy the numbers of ``problem`` into the input buffers."""
        P, q, G, h, lb, ub = problem._w
        A, b = problem._e
        self.h[:] = P.reshape(-1)  # symmetric: row- and column-major agree
        self.g[:] = q
        r0 = self.r0
        if G is not None:
            self.a_mat[:, :r0] = G.T
            self.uba[:r0] = h
        if A is not None:
            self.a_mat[:, r0:] = A.T
            self.uba[r0:] = b
            self.lba[r0:] = b
        if lb is None:
            self.lbx[:] = -np.inf
        else:
            self.lbx[:] = lb
        if ub is None:
            self.ubx[:] = np.inf
        else:
            self.ubx[:] = ub


class _CasadiConicBackend(Backend):
    """A CasADi conic plugin through ``Function.buffer()`` (one Function per ``(k, r)``)."""

    plugin: ClassVar[str]
    quiet_setup: ClassVar[bool] = False
    """Build the Function under :func:`quiet_stdout` (plugins printing banners)."""
    quiet_calls: ClassVar[bool] = False
    """Swap ``sys.stdout`` for a discarding writer during every call (plugins whose
    messages CasADi relays to Python's ``sys.stdout``)."""
    uses_warm_start: ClassVar[bool] = False
    STATUS_MAP: ClassVar[dict[Hashable, Status]]

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self._ws: _Workspace | None = None
        self.setups = 0
        """Number of conic Functions built so far (1 + the re-setups)."""
        if options:  # CasADi checks option names itself: probe with a 1-variable problem
            try:
                _Workspace(self.plugin, 1, 0, self.options, self.quiet_setup)
            except RuntimeError as exc:
                raise UnknownNameError(
                    "options", options, f"options accepted by CasADi's {self.plugin!r} conic plugin",
                    str(exc).strip().splitlines()[-1][:200],
                ) from exc

    @classmethod
    def option_names(cls) -> frozenset[str] | None:
        """None: CasADi validates the options itself (probed in ``__init__``)."""
        return None

    def reset(self) -> None:
        """Drop the conic Function (the next call builds a new one)."""
        self._ws = None

    def _native(self, ws: _Workspace) -> tuple[Hashable, Status]:
        stats = ws.buf.stats()
        native = stats.get("return_status")
        status = self.STATUS_MAP.get(native)
        if status is None:
            unified = str(stats.get("unified_return_status"))
            status = UNIFIED_STATUS_MAP.get(unified, Status.SOLVER_ERROR)
            if status is Status.OPTIMAL:  # success but an unknown native text: be modest
                status = Status.OPTIMAL_INACCURATE
        return native, status

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve through the buffered conic of ``problem``'s structure."""
        if not self.uses_warm_start:
            x0 = None
        t0 = _perf()
        ws = self._ws
        resetup = False
        try:
            if ws is None or ws.key != (problem.k, problem.r, problem.me):
                self._ws = None
                ws = _Workspace(self.plugin, problem.k, problem.r, self.options, self.quiet_setup, problem.me)
                self._ws = ws
                self.setups += 1
                resetup = True
            ws.load(problem)
            if x0 is not None:
                ws.x0[:] = x0
        except Exception as exc:  # a backend failure never escapes as an exception
            self._ws = None
            return failure(self, Status.SOLVER_ERROR, exception_message(exc), extras={"exception": exc})
        t1 = _perf()
        try:
            if self.quiet_calls:
                saved = sys.stdout
                sys.stdout = DISCARD  # type: ignore[assignment]
                try:
                    ws.trigger()
                finally:
                    sys.stdout = saved
            else:
                ws.trigger()
        except RuntimeError as exc:  # error_on_fail: the solver did not succeed
            t2 = _perf()
            try:
                native, status = self._native(ws)
            except Exception as exc2:  # pragma: no cover - statistics unreadable
                return failure(self, Status.SOLVER_ERROR, exception_message(exc2), extras={"exception": exc})
            if status.has_x and status is not Status.OPTIMAL_INACCURATE:
                status = Status.SOLVER_ERROR  # a failure flagged by CasADi is not an optimum
            extras = {"native_status": native, "setups": self.setups, "resetup": resetup}
            return failure(self, status, f"{native}", setup_time=t1 - t0, solve_time=t2 - t1, extras=extras)
        except Exception as exc:  # pragma: no cover - anything else the plugin may raise
            return failure(self, Status.SOLVER_ERROR, exception_message(exc), extras={"exception": exc})
        t2 = _perf()
        extras = {"native_status": self.success_status, "setups": self.setups, "resetup": resetup}
        r0 = problem.r
        return result(
            self, problem, Status.OPTIMAL, ws.x.copy(), z=ws.lam_a[:r0].copy() if r0 else None,
            y=ws.lam_a[r0:].copy() if problem.me else None,
            z_box=ws.lam_x.copy() if problem.has_finite_bounds else None,
            setup_time=t1 - t0, solve_time=t2 - t1, message=str(self.success_status), extras=extras,
        )

    success_status: ClassVar[Hashable] = "success"


class CasadiDaqpBackend(_CasadiConicBackend):
    """DAQP through a buffered CasADi conic."""

    name: ClassVar[str] = "casadi_daqp"
    plugin: ClassVar[str] = "daqp"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-9
    persistent: ClassVar[bool] = True
    requires_definite: ClassVar[bool] = True
    description: ClassVar[str] = (
        "DAQP through a CasADi conic built once per structure and called via Function.buffer(); "
        "the fastest general backend"
    )
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = DAQP_STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = {"daqp": {"primal_tol": 1e-12}}
    success_status: ClassVar[Hashable] = 1


class CasadiQpoasesBackend(_CasadiConicBackend):
    """qpOASES (online active set) through a buffered CasADi conic."""

    name: ClassVar[str] = "casadi_qpoases"
    plugin: ClassVar[str] = "qpoases"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-8
    persistent: ClassVar[bool] = True
    quiet_setup: ClassVar[bool] = True
    quiet_calls: ClassVar[bool] = True
    # CasADi hot-starts qpOASES from the previous QP; after a row with a stale multiplier it
    # can return a feasible, non-optimal point as success: the certificate of every answer
    # (KKT with complementarity, base.finish) reports such a point OPTIMAL_INACCURATE.
    description: ClassVar[str] = (
        "qpOASES online active set through a CasADi conic via Function.buffer(); its C prints "
        "(banner at setup, ERROR lines on failure) are silenced"
    )
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = QPOASES_STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = {"printLevel": "none"}
    success_status: ClassVar[Hashable] = "Successful return."

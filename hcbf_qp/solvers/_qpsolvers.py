"""Shared implementation of the backends that go through ``qpsolvers.solve_problem``.

Each concrete backend (``osqp_``, ``clarabel_``, ...) states its qpsolvers name, its
options, its ``STATUS_MAP`` and how to read the native status from the
``qpsolvers.Solution`` (:meth:`QpsolversBackend.native_status`); this class does the
rest: conversion, one ``solve_problem`` call, status mapping, the rules of
:func:`~hcbf_qp.solvers.base.finish`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status
from .base import Backend, exception_message, failure, result

__all__ = ["QpsolversBackend"]

_perf = time.perf_counter


class QpsolversBackend(Backend):
    """A backend that calls ``qpsolvers.solve_problem(problem, solver, **options)``."""

    solver: ClassVar[str]
    """The qpsolvers name of the solver."""
    uses_warm_start: ClassVar[bool] = False
    """Whether ``warm_start`` is passed on as ``initvals`` (else it is ignored)."""
    writable_arrays: ClassVar[bool] = False
    """Pass writable copies (DAQP and quadprog refuse read-only arrays)."""
    emits_warnings: ClassVar[bool] = False
    """Whether qpsolvers' wrapper warns on failure (then warnings are caught: the
    status says it all)."""
    accepts_sparse: ClassVar[bool] = False
    """Whether the solver takes scipy.sparse matrices: a problem given sparse is then
    handed on in CSC form (dense backends get the dense arrays)."""

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """Read the native status from the ``qpsolvers.Solution`` (key of ``STATUS_MAP``).

        ``caught`` holds the warnings qpsolvers emitted during the call (recorded only
        when :attr:`emits_warnings`).
        """
        raise NotImplementedError  # pragma: no cover

    def iterations(self, sol: Any) -> int | None:
        """Iteration count from the solution's extras, if the backend reports it."""
        return None

    def prepare(self, problem: QPProblem) -> Any:
        """The ``qpsolvers.Problem`` handed to the solver.

        CSC matrices for sparse input when the solver takes them.
        """
        sparse = self.accepts_sparse and problem._sparse
        return problem._to_qpsolvers(copy=self.writable_arrays, sparse=sparse)

    def postprocess(self, problem: QPProblem, sol: Any) -> tuple[Any, Any, Any, Any]:
        """``(x, z, z_box, y)`` from the qpsolvers solution (hook for backends that adapt)."""
        bounded = (problem.lb is not None or problem.ub is not None) and problem.has_finite_bounds
        return (sol.x, sol.z if problem.r else None, sol.z_box if bounded else None,
                sol.y if problem.me else None)

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve ``problem`` with one ``qpsolvers.solve_problem`` call (see :class:`Backend`)."""
        solve_problem = _solve_problem()
        if not self.uses_warm_start:
            x0 = None
        t0 = _perf()
        qp = self.prepare(problem)
        caught: list[Any] = []
        try:
            if self.emits_warnings:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    sol = solve_problem(qp, self.solver, initvals=x0, **self.options)
            else:
                sol = solve_problem(qp, self.solver, initvals=x0, **self.options)
        except Exception as exc:  # a backend failure never escapes as an exception
            return failure(
                self, Status.SOLVER_ERROR, exception_message(exc), solve_time=_perf() - t0,
                extras={"exception": exc},
            )
        t2 = _perf()
        build = sol.build_time or 0.0
        solve = sol.solve_time if sol.solve_time is not None else t2 - t0 - build
        try:
            native = self.native_status(sol, problem, caught)
        except Exception as exc:  # pragma: no cover - defensive: unreadable native status
            return failure(self, Status.SOLVER_ERROR, exception_message(exc), extras={"exception": exc})
        status = self.STATUS_MAP.get(native)
        extras: dict[str, Any] = {"native_status": native, "qpsolvers_extras": sol.extras}
        if caught and self.emits_warnings:
            extras["warnings"] = [str(w.message) for w in caught]
        setup = t2 - t0 - solve
        if status is None:
            return failure(
                self, Status.SOLVER_ERROR, f"unmapped native status {native!r}",
                setup_time=setup, solve_time=solve, extras=extras,
            )
        x, z, z_box, y = self.postprocess(problem, sol)
        return result(
            self, problem, status, x, z=z, z_box=z_box, y=y, iterations=self.iterations(sol),
            setup_time=setup, solve_time=solve, message=str(native), extras=extras,
        )


_SOLVE_PROBLEM: list[Any] = []


def _solve_problem() -> Any:
    """``qpsolvers.solve_problem``, imported on first use.

    Looked up on the module at each call, so that tests can monkeypatch it.
    """
    if not _SOLVE_PROBLEM:
        import qpsolvers

        _SOLVE_PROBLEM.append(qpsolvers)
    return _SOLVE_PROBLEM[0].solve_problem


def as_int(value: Any) -> int | None:
    """``int(value)`` for a scalar or the first entry of an array, else None."""
    if value is None:
        return None
    try:
        return int(value[0] if hasattr(value, "__getitem__") else value)
    except (TypeError, ValueError, IndexError):
        return None

"""OSQP (ADMM) through ``qpsolvers.solve_problem``.

Options: ``eps_abs = eps_rel = 1e-9``, ``polishing=True`` (an active-set refinement
after ADMM that gives near-exact answers), ``max_iter=20000``, ``raise_error=False``
(avoids OSQP's ``PendingDeprecationWarning``).

Quirks found
------------
* OSQP prints ``Polishing not needed - no active set detected at optimal point``
  through Python's ``sys.stdout`` even with ``verbose=False`` whenever no constraint is
  active (the common case of an inactive barrier). The call is made with ``sys.stdout``
  swapped for a discarding writer (not thread-safe; a few hundred nanoseconds).
* On infeasible problems ``x`` holds huge numbers (~1e9): it is dropped.
* A new workspace per call costs ~350 us: use ``osqp_native`` in a control loop.
"""

from __future__ import annotations

import sys
from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status
from ._qpsolvers import QpsolversBackend
from .base import DISCARD

__all__ = ["DEFAULT_OPTIONS", "DISCARD", "STATUS_MAP", "OsqpBackend"]

STATUS_MAP: dict[Hashable, Status] = {
    "OSQP_SOLVED": Status.OPTIMAL,
    "OSQP_SOLVED_INACCURATE": Status.OPTIMAL_INACCURATE,
    "OSQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.DUAL_INFEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "OSQP_TIME_LIMIT_REACHED": Status.TIME_LIMIT,
    "OSQP_NON_CVX": Status.NUMERICAL_ERROR,
    "OSQP_SIGINT": Status.NOT_SOLVED,
    "OSQP_UNSOLVED": Status.NOT_SOLVED,
}
"""OSQP ``SolverStatus`` name (from ``info.status_val``) -> Status."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "polishing": True,
    "max_iter": 20000,
    "raise_error": False,
    "verbose": False,
}


def osqp_option_names() -> frozenset[str]:
    """OSQP settings accepted by ``OSQP.setup`` plus ``raise_error`` and ``verbose``."""
    from osqp import ext_builtin

    names = {n for n in dir(ext_builtin.OSQPSettings()) if not n.startswith("_")}
    return frozenset(names | {"raise_error", "verbose"})


def osqp_status_names() -> dict[int, str]:
    """``status_val`` -> ``SolverStatus`` name."""
    from osqp import SolverStatus

    return {int(s.value): s.name for s in SolverStatus}


class OsqpBackend(QpsolversBackend):
    """OSQP (ADMM with polishing) through qpsolvers; a fresh workspace per call."""

    name: ClassVar[str] = "osqp"
    solver: ClassVar[str] = "osqp"
    kind: ClassVar[str] = "ADMM"
    tolerance: ClassVar[float] = 1e-6
    description: ClassVar[str] = (
        "OSQP ADMM via qpsolvers, eps 1e-9 + polishing; robust, handles semidefinite P; "
        "~390 us per call (new workspace)"
    )
    uses_warm_start: ClassVar[bool] = True
    emits_warnings: ClassVar[bool] = True
    accepts_sparse: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self._names = osqp_status_names()

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """OSQP settings (introspected from the installed osqp)."""
        return osqp_option_names()

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``SolverStatus`` name of ``extras['info'].status_val``."""
        val = int(sol.extras["info"].status_val)
        return self._names.get(val, val)

    def iterations(self, sol: Any) -> int | None:
        """``info.iter``."""
        return int(sol.extras["info"].iter)

    def polish_wanted(self, raw: QPSolution) -> bool:
        """When OSQP's own polishing failed or was not run (``status_polish`` not 1 or 2)."""
        info = (raw.extras.get("qpsolvers_extras") or {}).get("info")
        return getattr(info, "status_polish", None) not in (1, 2)

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve with ``sys.stdout`` discarded (OSQP's polishing message)."""
        saved = sys.stdout
        sys.stdout = DISCARD  # type: ignore[assignment]
        try:
            return super()._solve(problem, x0)
        finally:
            sys.stdout = saved

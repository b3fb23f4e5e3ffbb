"""Clarabel (interior point) through ``qpsolvers.solve_problem``.

Options: ``tol_gap_abs = tol_gap_rel = tol_feas = 1e-10``, ``tol_ktratio = 1e-8``.
At its defaults (1e-8) Clarabel missed the exact answer by more than 1e-6 on 5 of 5000
random two-variable one-row QPs (worst 3e-5; the reported ~1e-4 on ~1 in 1000), and by
5e-5 on the degenerate ``redundant_rows`` reference problem. At 1e-12 it stopped with
``InsufficientProgress`` on 95 of 1500 problems with a far-inactive row (a small ``a``
with a huge ``b``, as the paper's CBF row near the region's centre; see
``benchmarks/solver_sweep.py``); at 1e-10 none failed, the worst error was 1.6e-8, and
the worst on the reference problems 4.9e-6 (degenerate ``redundant_rows``; a *weakly
active* row, active with a zero multiplier, costs about 1e-6). Since every interior-point answer
is polished on its active set (:func:`hcbf_qp.solvers.verdict.polish`), the worst error on
the battery and sweeps of ``benchmarks/solver_accuracy.py`` is 9e-11: stated 1e-6 (was 1e-5).
Tighter (1e-14) is worse: ``AlmostSolved`` with errors up to 5e-4 and
``InsufficientProgress`` on 1 % of random problems.

Quirks found
------------
* qpsolvers does not call Clarabel on a problem without rows or finite bounds: it
  solves ``P x = -q`` with SciPy's LSQR (tolerance ~1e-8, raises when unbounded).
  This backend keeps Clarabel in charge by adding the vacuous row ``0 x <= 1``
  (its multiplier is dropped).
* Degenerate problems (redundant rows, multipliers not unique) converge to only about
  the square root of the tolerance, as for every interior-point method.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, Status
from ._qpsolvers import QpsolversBackend

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "ClarabelBackend"]

STATUS_MAP: dict[Hashable, Status] = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.OPTIMAL_INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": Status.DUAL_INFEASIBLE,
    "MaxIterations": Status.MAX_ITER,
    "MaxTime": Status.TIME_LIMIT,
    "NumericalError": Status.NUMERICAL_ERROR,
    "InsufficientProgress": Status.NUMERICAL_ERROR,
    "CallbackTerminated": Status.NOT_SOLVED,
    "Unsolved": Status.NOT_SOLVED,
}
"""``str(clarabel.SolverStatus)`` -> Status."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "tol_ktratio": 1e-8,
}


class ClarabelBackend(QpsolversBackend):
    """Clarabel (interior point) through qpsolvers, with tightened tolerances."""

    name: ClassVar[str] = "clarabel"
    solver: ClassVar[str] = "clarabel"
    kind: ClassVar[str] = "interior-point"
    screen_far_rows: ClassVar[bool] = True
    tolerance: ClassVar[float] = 1e-6
    description: ClassVar[str] = (
        "Clarabel interior point via qpsolvers, tolerances 1e-12; handles semidefinite P; "
        "~190 us per call"
    )
    emits_warnings: ClassVar[bool] = True
    accepts_sparse: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """Attributes of ``clarabel.DefaultSettings`` (introspected)."""
        import clarabel

        return frozenset(n for n in dir(clarabel.DefaultSettings()) if not n.startswith("_")) - {"default"}

    def prepare(self, problem: QPProblem) -> Any:
        """Add the vacuous row ``0 x <= 1`` to problems without rows, equalities or finite bounds."""
        if problem.r or problem.me or problem.has_finite_bounds:
            return super().prepare(problem)
        from qpsolvers import Problem

        return Problem(problem.P, problem.q, np.zeros((1, problem.k)), np.ones(1))

    def postprocess(self, problem: QPProblem, sol: Any) -> tuple[Any, Any, Any, Any]:
        """Drop the vacuous row's multiplier."""
        if problem.r or problem.me or problem.has_finite_bounds:
            return super().postprocess(problem, sol)
        return sol.x, None, None, None

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``str(extras['status'])``."""
        return str(sol.extras["status"])

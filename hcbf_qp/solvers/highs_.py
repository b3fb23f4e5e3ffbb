"""HiGHS (primal active set QP) through ``qpsolvers.solve_problem``.

Options: ``output_flag=False``, ``qp_regularization_value=0`` and feasibility and
optimality tolerances 1e-10.

Quirks found
------------
* By default HiGHS regularises the Hessian (``qp_regularization_value = 1e-7``): answers
  are off by ~1e-7, and an *unbounded* problem comes back ``kOptimal`` with
  ``|x| ~ 1e7`` (1 / regularisation). With the regularisation off, a semidefinite
  ``P`` gives ``kSolveError``. This backend therefore turns the regularisation off and
  accepts positive definite ``P`` only (``requires_definite``); unboundedness cannot
  occur then, so HiGHS' ``kUnboundedOrInfeasible`` maps to INFEASIBLE.
* HiGHS prints its banner (``Running HiGHS ...``) on C ``stdout`` when the first
  ``highspy.Highs`` of a process is constructed, whatever ``output_flag`` says: the
  backend's constructor builds that first one under
  :func:`~hcbf_qp.solvers.base.quiet_stdout` (if nothing else did before).
* HiGHS 1.16's QP solver stops with ``kSolveError`` when the origin (its starting
  point) violates an active row by a tiny amount: with ``P = I``, ``q`` = 0 or
  ``(-1, 0)``, and the row ``x0 <= -10^e``, every ``e`` from -9 to -4 fails (``e <= -10``,
  ``e >= -3`` and every positive right-hand side are solved), with presolve on or off
  and whatever the tolerance and regularisation options; at HiGHS' default tolerances
  (1e-7) the band is 1e-6 to 1e-4 and smaller violations are accepted as feasible
  (``x0 = 0`` returned, 1e-7 from the answer). In a random sweep (5000 two-variable
  one-row problems, a quarter with ``|h|`` between 1e-9 and 1e-5) 328 came back
  ``kSolveError``. The failure is safe (no ``x``,
  SOLVER_ERROR), but HiGHS is not recommended for the shield, whose rows sit exactly
  at such small right-hand sides when a barrier is about to activate.
* For a small *positive* right-hand side the answer can be plain wrong by up to about
  ``h / max|a|``: ``P = I``, ``q = (-1, 0)``, row ``0.1 x0 <= 1e-5`` gives ``x = (0, 0)``
  instead of ``(1e-4, 0)``, reported ``kOptimal``; and a row with a tiny coefficient
  (``P = I``, ``q = (0, 1)``, row ``1.2e-7 x0 + x1 <= 0``) gave ``x = (0, 0)`` instead of
  ``(0, -1)``, also ``kOptimal``. This backend therefore checks every optimal answer
  against the KKT conditions with HiGHS' duals (as every backend's, in ``base.finish``) and reports a failing
  one as OPTIMAL_INACCURATE. Stated tolerance 1e-3 (what passes that check); on
  problems without tiny coefficients or right-hand sides HiGHS is exact to ~1e-12
  with the regularisation off.
* qpsolvers 4.13 drops HiGHS' model status: the backend maps ``found`` to ``kOptimal``
  and recovers the status of a failure with one native HiGHS solve of the same data
  (failure path only).
* The slowest backend here (~800 us per call, building a model every time).
* HiGHS 1.16's QP solver never returns on a far row: the paper's row next to the region's
  centre, ``4.2e-5 u0 - 3.6e-3 u1 <= 1.2e10`` (``x* = 0``), which ``prepare`` hands on as
  ``0.015 u0 - 1.3 u1 <= 4.4e12``, ran for minutes (``tests/test_shield.py`` draws its cases from
  ``hash()``, so the suite hung on some runs). Far rows are therefore screened for HiGHS as for
  the interior-point backends (``screen_far_rows``; a dropped row is checked at the answer and the
  problem solved again with it where it fails; ``tests/test_crosscheck_robust.py``).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..errors import UnknownNameError
from ..qp import QPProblem, Status
from ._qpsolvers import QpsolversBackend
from .base import quiet_stdout

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "HighsBackend"]

STATUS_MAP: dict[Hashable, Status] = {
    "kOptimal": Status.OPTIMAL,
    "kInfeasible": Status.INFEASIBLE,
    "kUnboundedOrInfeasible": Status.INFEASIBLE,  # P definite: cannot be unbounded
    "kUnbounded": Status.DUAL_INFEASIBLE,
    "kIterationLimit": Status.MAX_ITER,
    "kTimeLimit": Status.TIME_LIMIT,
    "kSolveError": Status.SOLVER_ERROR,
    "kPresolveError": Status.SOLVER_ERROR,
    "kPostsolveError": Status.SOLVER_ERROR,
    "kModelError": Status.SOLVER_ERROR,
    "kLoadError": Status.SOLVER_ERROR,
    "kMemoryLimit": Status.SOLVER_ERROR,
    "kModelEmpty": Status.NOT_SOLVED,
    "kNotset": Status.NOT_SOLVED,
    "kUnknown": Status.NOT_SOLVED,
    "kInterrupt": Status.NOT_SOLVED,
    "kHighsInterrupt": Status.NOT_SOLVED,
    "kObjectiveBound": Status.NOT_SOLVED,
    "kObjectiveTarget": Status.NOT_SOLVED,
    "kSolutionLimit": Status.NOT_SOLVED,
}
"""``highspy.HighsModelStatus`` name -> Status."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "output_flag": False,
    "qp_regularization_value": 0.0,
    "primal_feasibility_tolerance": 1e-10,
    "dual_feasibility_tolerance": 1e-10,
    "optimality_tolerance": 1e-10,
}

_banner_silenced = False


def _silence_banner_once() -> None:
    """Construct the process' first ``highspy.Highs`` with C stdout silenced.

    HiGHS prints its banner when the first ``Highs`` object of a process is built; later
    objects print nothing.
    """
    global _banner_silenced
    if not _banner_silenced:
        import highspy

        with quiet_stdout():
            highspy.Highs()
        _banner_silenced = True


def _native_model_status(problem: QPProblem, options: dict[str, Any]) -> str:
    """Solve ``problem`` with highspy directly and return the model status name."""
    import highspy
    import scipy.sparse as spa

    P, q, G, h, lb, ub = problem._w
    Ae, be = problem._e
    if Ae is not None and be is not None:  # equalities: rows with row_lower = row_upper = b
        G = Ae if G is None else np.vstack([G, Ae])
        h = be if h is None else np.concatenate([h, be])
    k, r = problem.k, (0 if G is None else G.shape[0])
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    lp.num_col_ = k
    lp.num_row_ = r
    lp.col_cost_ = np.array(q)
    lp.col_lower_ = np.full(k, -inf) if lb is None else np.maximum(lb, -inf)
    lp.col_upper_ = np.full(k, inf) if ub is None else np.minimum(ub, inf)
    if r and G is not None and h is not None:
        A = spa.csc_matrix(G)
        lp.row_lower_ = np.full(r, -inf)
        if problem.me:
            lp.row_lower_[problem.r:] = be
        lp.row_upper_ = np.array(h)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = A.indptr
        lp.a_matrix_.index_ = A.indices
        lp.a_matrix_.value_ = A.data
        lp.a_matrix_.num_col_ = k
        lp.a_matrix_.num_row_ = r
    H = spa.csc_matrix(np.tril(P))
    hessian = highspy.HighsHessian()
    hessian.dim_ = k
    hessian.format_ = highspy.HessianFormat.kTriangular
    hessian.start_ = H.indptr
    hessian.index_ = H.indices
    hessian.value_ = H.data
    model = highspy.HighsModel()
    model.lp_ = lp
    model.hessian_ = hessian
    solver = highspy.Highs()
    for key, value in options.items():
        solver.setOptionValue(key, value)
    solver.passModel(model)
    solver.run()
    return str(solver.getModelStatus().name)


class HighsBackend(QpsolversBackend):
    """HiGHS (active-set QP) through qpsolvers; ``P`` must be definite (see notes)."""

    name: ClassVar[str] = "highs"
    solver: ClassVar[str] = "highs"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-3
    requires_definite: ClassVar[bool] = True
    accepts_sparse: ClassVar[bool] = True
    screen_far_rows: ClassVar[bool] = True  # it never returns on a far row (module notes)
    description: ClassVar[str] = (
        "HiGHS active-set QP via qpsolvers, regularisation off, tolerances 1e-10; "
        "P must be positive definite; ~850 us per call"
    )
    emits_warnings: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        import highspy

        _silence_banner_once()
        probe = highspy.Highs()
        for key in options:
            if probe.getOptionType(key)[0] != highspy.HighsStatus.kOk:
                raise UnknownNameError("options", key, "a HiGHS option name (see HiGHS' option list)")

    @classmethod
    def option_names(cls) -> frozenset[str] | None:
        """None: HiGHS option names are checked against HiGHS itself in ``__init__``."""
        return None

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``kOptimal`` when found; otherwise the status of a native re-solve."""
        if sol.found:
            return "kOptimal"
        return _native_model_status(problem, self.options)


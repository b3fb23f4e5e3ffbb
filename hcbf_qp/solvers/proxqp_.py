"""ProxQP (proximal augmented Lagrangian, dense) through ``qpsolvers.solve_problem``.

Options: ``eps_abs = eps_rel = 1e-11`` and the duality-gap check at 1e-11. With
``eps_abs = 1e-10`` alone, 208 of 3000 random 2-4 variable problems with rows and boxes
missed the exact answer by more than 1e-6 (worst 1e-5, at degenerate vertices); with
these options the worst was 3e-10. A purely absolute 1e-12 ran into ``max_iter`` on a
problem whose solution has ``|x| = 50``.

Quirks found
------------
* ProxQP declares some *feasible* problems ``PROXQP_PRIMAL_INFEASIBLE``: 3 to 4 in 3000
  random 2-variable problems with one row and box bounds (``x = 0`` feasible), cold or
  warm-started alike (so the warm start reported to trigger it is not the cause); its
  infeasibility test uses ``eps_primal_inf = 1e-4``, which ``proxqp.dense.solve`` (the
  qpsolvers path) cannot change. This backend therefore verifies every infeasibility
  claim with an LP (:func:`~hcbf_qp.qp.diagnose_infeasibility`); when the constraints
  are feasible it solves again with ``primal_infeasibility_solving=True``, whose
  ``PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE`` answer is then the optimum (checked by the
  residual rule), reported ``OPTIMAL`` with ``extras["false_infeasibility"] = True``.
* ``warm_start`` is ignored (no gain for small dense problems; one source of trouble
  fewer).
* At the default ``eps_abs = 1e-5`` an infeasible problem ran to ``max_iter`` (30 ms)
  and came back ``PROXQP_MAX_ITER_REACHED``; with ``eps_abs = 1e-10`` the reference
  infeasible problems are detected as ``PROXQP_PRIMAL_INFEASIBLE``.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status, diagnose_infeasibility
from ._qpsolvers import QpsolversBackend

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "ProxqpBackend"]

STATUS_MAP: dict[Hashable, Status] = {
    "PROXQP_SOLVED": Status.OPTIMAL,
    "PROXQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "PROXQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE": Status.INFEASIBLE,
    "PROXQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "PROXQP_NOT_RUN": Status.NOT_SOLVED,
}
"""``proxqp.QPSolverOutput`` name (from ``extras['info'].status``) -> Status.
``SOLVED_CLOSEST_PRIMAL_FEASIBLE`` (only with ``primal_infeasibility_solving``) means
the problem is infeasible and ``x`` is a least-violation point: INFEASIBLE."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "eps_abs": 1e-11,
    "eps_rel": 1e-11,
    "check_duality_gap": True,
    "eps_duality_gap_abs": 1e-11,
    "eps_duality_gap_rel": 1e-11,
}

_OPTION_NAMES = frozenset({
    "eps_abs", "eps_rel", "rho", "mu_eq", "mu_in", "verbose", "compute_preconditioner",
    "compute_timings", "max_iter", "initial_guess", "check_duality_gap", "eps_duality_gap_abs",
    "eps_duality_gap_rel", "primal_infeasibility_solving", "default_H_eigenvalue_estimate", "backend",
})
"""Keyword arguments of ``proxsuite.proxqp.dense.solve`` (0.8) plus qpsolvers' ``backend``."""


class ProxqpBackend(QpsolversBackend):
    """ProxQP (dense) through qpsolvers; ``warm_start`` ignored (see module notes)."""

    name: ClassVar[str] = "proxqp"
    solver: ClassVar[str] = "proxqp"
    kind: ClassVar[str] = "augmented-Lagrangian"
    tolerance: ClassVar[float] = 1e-6
    description: ClassVar[str] = (
        "ProxQP proximal augmented Lagrangian (dense) via qpsolvers, eps 1e-11 + gap check; "
        "handles semidefinite P; ~46 us per call"
    )
    accepts_sparse: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """Keyword arguments of ``proxqp.dense.solve`` (see ``_OPTION_NAMES``)."""
        return _OPTION_NAMES

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``extras['info'].status.name``."""
        return sol.extras["info"].status.name

    def iterations(self, sol: Any) -> int | None:
        """``info.iter``."""
        return int(sol.extras["info"].iter)

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve; an infeasibility claim is verified, and re-solved if false (module notes)."""
        out = super()._solve(problem, x0)
        if out.extras.get("native_status") != "PROXQP_PRIMAL_INFEASIBLE" or diagnose_infeasibility(problem):
            return out
        saved_options, saved_map = self.options, self.STATUS_MAP
        self.options = {**saved_options, "primal_infeasibility_solving": True}
        self.STATUS_MAP = {  # type: ignore[misc]
            **saved_map, "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE": Status.OPTIMAL,
        }
        try:
            retry = super()._solve(problem, None)
        finally:
            self.options, self.STATUS_MAP = saved_options, saved_map  # type: ignore[misc]
        retry.extras["false_infeasibility"] = True
        retry.message = f"PROXQP_PRIMAL_INFEASIBLE refuted by LP; re-solved: {retry.message}"
        retry.setup_time += out.setup_time
        retry.solve_time += out.solve_time
        return retry

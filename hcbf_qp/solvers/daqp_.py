"""DAQP (dual active set) through ``qpsolvers.solve_problem``.

Options: ``primal_tol = 1e-12``. DAQP accepts a row violated by up to ``primal_tol``
and stops there, so its answer is off by up to ``primal_tol / |a|``: at the default 1e-6 that
is 1e-6 and more; at 1e-9 a weakly scaled row (``-1.5 x1 <= 1e-9``) still cost 1.3e-9.
DAQP regularises a semidefinite ``P`` itself (``eps_prox``) and reports unbounded
problems (exit flag -3).

Quirks found
------------
* qpsolvers 4.13 drops DAQP's exit flag: on failure the ``Solution`` has ``found=False``
  and nothing else. This backend recovers the flag with one native ``daqp.solve`` of
  the same data, on the failure path only.
* DAQP (Cython memoryviews) refuses read-only arrays (``buffer source array is
  read-only``): the backend passes writable copies.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, Status
from ._qpsolvers import QpsolversBackend

__all__ = ["DAQP_EQUALITY", "DAQP_INF", "DEFAULT_OPTIONS", "STATUS_MAP", "DaqpBackend", "daqp_data"]

STATUS_MAP: dict[Hashable, Status] = {
    1: Status.OPTIMAL,  # EXIT_OPTIMAL
    2: Status.OPTIMAL,  # EXIT_SOFT_OPTIMAL (soft constraints; none are used here)
    -1: Status.INFEASIBLE,  # EXIT_INFEASIBLE
    -2: Status.NUMERICAL_ERROR,  # EXIT_CYCLE
    -3: Status.DUAL_INFEASIBLE,  # EXIT_UNBOUNDED
    -4: Status.MAX_ITER,  # EXIT_ITERLIMIT
    -5: Status.NUMERICAL_ERROR,  # EXIT_NONCONVEX
    -6: Status.NUMERICAL_ERROR,  # EXIT_OVERDETERMINED_INITIAL
}
"""DAQP exit flag -> Status (names from DAQP's ``constants.h``; any other flag, e.g. a
time limit flag of a newer DAQP, becomes SOLVER_ERROR "unmapped native status")."""

DEFAULT_OPTIONS: dict[str, Any] = {"primal_tol": 1e-12}

DAQP_INF = 1e30
"""DAQP's infinity (bounds beyond it are treated as absent)."""


def daqp_option_names() -> frozenset[str]:
    """Keys of ``daqp.Model().settings`` (introspected)."""
    import daqp

    return frozenset(daqp.Model().settings)


DAQP_EQUALITY = 5
"""DAQP's sense flag of an equality row (``ACTIVE | IMMUTABLE``): native, never two rows."""


def daqp_data(problem: QPProblem) -> tuple[np.ndarray, ...]:
    """``(H, f, A, bupper, blower, sense)`` in DAQP's layout: bounds, rows, then equalities.

    Every variable gets a bound entry (``+/-1e30`` where infinite) so that the layout
    depends only on ``(k, r, m_e)``; an equality row has ``bupper = blower = b`` and sense
    :data:`DAQP_EQUALITY`. (Rows with ``h = +inf`` never reach here: see
    :mod:`~hcbf_qp.solvers.prepare`.)
    """
    P, q, G, h, lb, ub = problem._w
    Ae, be = problem._e
    k, r, me = problem.k, problem.r, problem.me
    bu = np.empty(k + r + me)
    bl = np.empty(k + r + me)
    if ub is None:
        bu[:k] = DAQP_INF
    else:
        np.minimum(ub, DAQP_INF, out=bu[:k])
    if lb is None:
        bl[:k] = -DAQP_INF
    else:
        np.maximum(lb, -DAQP_INF, out=bl[:k])
    if r:
        bu[k:k + r] = h
    bl[k:k + r] = -DAQP_INF
    sense = np.zeros(k + r + me, dtype=np.intc)
    blocks = [G] if G is not None else []
    if me:
        bu[k + r:] = be
        bl[k + r:] = be
        sense[k + r:] = DAQP_EQUALITY
        blocks.append(Ae)
    A = np.vstack(blocks) if blocks else np.zeros((0, k))
    return P.copy(), q.copy(), A, bu, bl, sense


class DaqpBackend(QpsolversBackend):
    """DAQP (dual active set) through qpsolvers; exit flag recovered on failure."""

    name: ClassVar[str] = "daqp"
    solver: ClassVar[str] = "daqp"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-9
    description: ClassVar[str] = (
        "DAQP dual active set via qpsolvers, primal_tol 1e-12; exact up to rounding; ~17 us per call"
    )
    uses_warm_start: ClassVar[bool] = True
    writable_arrays: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """DAQP settings (introspected)."""
        return daqp_option_names()

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """1 when found; otherwise the exit flag of a native re-solve."""
        if sol.found:
            return 1
        import daqp

        H, f, A, bu, bl, sense = daqp_data(problem)
        _, _, exitflag, _ = daqp.solve(H, f, A, bu, bl, sense, **self.options)
        return int(exitflag)

"""quadprog (Goldfarb-Idnani dual active set) through ``qpsolvers.solve_problem``.

Needs ``P`` positive definite (``requires_definite``: a semidefinite ``P`` raises
:class:`~hcbf_qp.errors.UnsupportedProblemError`). Exact up to rounding.
``warm_start`` is ignored (quadprog has none).

Quirks found
------------
* quadprog has no status: it returns, or raises ``ValueError``. qpsolvers turns
  ``constraints are inconsistent, no solution`` into ``found=False`` silently and any
  other ``ValueError`` into a warning (so that one may reach the user, once per
  process under Python's default filters). The backend maps ``found`` to ``"solved"``
  and, on the failure path only, re-runs ``quadprog.solve_qp`` on the same data to read
  the error: ``"inconsistent"`` (INFEASIBLE) or the message (SOLVER_ERROR). Catching
  warnings on every call instead would cost ~3 us per call.
* quadprog refuses read-only arrays and qpsolvers then reports ``found=False``
  *silently*, as if infeasible: the backend passes writable copies.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, Status
from ._qpsolvers import QpsolversBackend, as_int

__all__ = ["STATUS_MAP", "QuadprogBackend"]

STATUS_MAP: dict[Hashable, Status] = {
    "solved": Status.OPTIMAL,
    "inconsistent": Status.INFEASIBLE,
}
"""Reconstructed quadprog outcome -> Status (any other message: SOLVER_ERROR)."""


class QuadprogBackend(QpsolversBackend):
    """quadprog (Goldfarb-Idnani) through qpsolvers; ``P`` must be definite."""

    name: ClassVar[str] = "quadprog"
    solver: ClassVar[str] = "quadprog"
    kind: ClassVar[str] = "active-set"
    tolerance: ClassVar[float] = 1e-9
    requires_definite: ClassVar[bool] = True
    description: ClassVar[str] = (
        "quadprog Goldfarb-Idnani dual active set via qpsolvers; exact up to rounding; "
        "P must be positive definite; ~21 us per call"
    )
    writable_arrays: ClassVar[bool] = True
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """``factorized`` (the only option of ``quadprog.solve_qp``)."""
        return frozenset({"factorized"})

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``"solved"``; on failure ``"inconsistent"`` or the error of a native re-run."""
        if sol.found:
            return "solved"
        import quadprog

        P, q, G, h, lb, ub = problem._w
        rows = [] if G is None else [G]
        rhs = [] if h is None else [h]
        eye = np.eye(problem.k)
        for bound, sign in ((lb, -1.0), (ub, 1.0)):
            if bound is not None:
                idx = np.flatnonzero(np.isfinite(bound))
                rows.append(sign * eye[idx])
                rhs.append(sign * bound[idx])
        Ae, be = problem._e
        meq = problem.me
        if meq:  # quadprog's equalities are its first meq constraints (native, never two rows)
            rows.insert(0, -Ae)
            rhs.insert(0, -be)
        C = np.vstack(rows) if rows else np.zeros((0, problem.k))
        b = np.concatenate(rhs) if rhs else np.zeros(0)
        try:
            quadprog.solve_qp(np.array(P), -np.array(q), -C.T.copy(), -b, meq)
        except ValueError as exc:
            text = str(exc)
            return "inconsistent" if "inconsistent" in text or "no solution" in text else text
        return "solved on re-run"  # pragma: no cover - qpsolvers failed where quadprog did not

    def iterations(self, sol: Any) -> int | None:
        """First entry of quadprog's ``iterations`` output."""
        return as_int((sol.extras or {}).get("iterations"))

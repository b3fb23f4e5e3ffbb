r"""PIQP (proximal interior point) through ``qpsolvers.solve_problem``.

Options: ``eps_abs = eps_rel = 1e-12`` and duality-gap tolerances 1e-12. At its
defaults PIQP missed the degenerate ``redundant_rows`` reference problem by 3e-5; at
1e-12 without the gap tolerances 5 of 3000 random 2-4 variable problems with rows and
boxes were off by more than 1e-6 (worst 3e-6, weakly active bounds). At 1e-14 it was
exact to 7e-12 on those, but it never converged (``MAX_ITER``) on far-inactive rows such
as the paper's CBF row near the region's centre (``x* = 0``, a row 490 units away): the
absolute duality-gap target is out of reach there. 1e-12 with the gap tolerances solves
both (checked by the tests and ``benchmarks/solver_sweep.py``).
``warm_start`` is ignored (PIQP has none).

Rows with a large right-hand side
---------------------------------
PIQP stops at its iteration limit on an inactive row whose right-hand side is large beside its
coefficients: ``min |x|^2`` subject to ``x0 <= 2e6`` and ``x1 <= 1000`` (both inactive, ``x* =
0``) never meets the 1e-12 gap targets, for the gap carries :math:`h_j z_j` and :math:`z_j` must
fall below :math:`10^{-18}`; the same row written ``5e-7 x0 <= 1`` solves. Far
rows are screened (:mod:`~hcbf_qp.solvers.prepare`), but a second, nearer row lifts the length
scale by which a row is far (the ``per_axis`` cross-check, case 12 of seed 0: rows
``-1.8e-7 u0 <= 1`` and ``-6.5e-4 u1 <= 1``, which ``prepare`` normalises to ``|h| = 4e6`` and
``2e3``). So each row whose ``|h_j|`` exceeds :math:`2^4 \max_i |G_{ji}|` is divided by the power of
two nearest to :math:`|h_j|` before PIQP sees it (exact in floating point; the feasible set and
the minimiser are unchanged) and its multiplier mapped back, :math:`z_j = s_j \hat z_j`
(:func:`rhs_equilibrated`; ``tests/test_crosscheck_robust.py``).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Hashable, Iterator
from typing import Any, ClassVar

import numpy as np

from ..qp import QPProblem, QPSolution, Status
from ._qpsolvers import QpsolversBackend
from .base import quiet_stdout

_PIQP_INF = 1e29  # PIQP treats |h| near its infinity (1e30) as absent, and says so on stdout

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "PiqpBackend", "rhs_equilibrated"]

STATUS_MAP: dict[Hashable, Status] = {
    "PIQP_SOLVED": Status.OPTIMAL,
    "PIQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "PIQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "PIQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "PIQP_NUMERICS": Status.NUMERICAL_ERROR,
    "PIQP_UNSOLVED": Status.NOT_SOLVED,
    "PIQP_INVALID_SETTINGS": Status.SOLVER_ERROR,
}
"""``piqp.Status`` name (from ``extras['info'].status``) -> Status."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "eps_abs": 1e-12,
    "eps_rel": 1e-12,
    "eps_duality_gap_abs": 1e-12,
    "eps_duality_gap_rel": 1e-12,
}


class PiqpBackend(QpsolversBackend):
    """PIQP (proximal interior point) through qpsolvers."""

    name: ClassVar[str] = "piqp"
    solver: ClassVar[str] = "piqp"
    kind: ClassVar[str] = "interior-point"
    screen_far_rows: ClassVar[bool] = True
    tolerance: ClassVar[float] = 1e-6
    description: ClassVar[str] = (
        "PIQP proximal interior point via qpsolvers, eps 1e-12; handles semidefinite P; ~27 us per call"
    )
    STATUS_MAP: ClassVar[dict[Hashable, Status]] = STATUS_MAP
    DEFAULT_OPTIONS: ClassVar[dict[str, Any]] = DEFAULT_OPTIONS

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """Attributes of PIQP's dense solver settings, plus qpsolvers' ``backend``."""
        import piqp

        settings = piqp.DenseSolver().settings
        return frozenset(n for n in dir(settings) if not n.startswith("_")) | {"backend"}

    def native_status(self, sol: Any, problem: QPProblem, caught: list[Any]) -> Hashable:
        """``extras['info'].status.name``."""
        return sol.extras["info"].status.name

    def iterations(self, sol: Any) -> int | None:
        """``info.iter``."""
        return int(sol.extras["info"].iter)

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve with large right-hand sides equilibrated (module notes), multipliers mapped back."""
        scaled = rhs_equilibrated(problem)
        if scaled is None:
            return self._solve_quiet(problem, x0)
        sol = self._solve_quiet(scaled[0], x0)
        if sol.z is not None:
            sol.z = np.asarray(sol.z, dtype=np.float64) * scaled[1]
        return sol

    def _solve_quiet(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve; PIQP's C note on rows with ``|h| >= 1e30`` (it drops them) is silenced.

        PIQP writes "h_l[i] and h_u[i] are both close to -/+ infinity ..." to the C ``stderr``
        for such rows; only then does the call run with the standard descriptors silenced
        (a file-descriptor swap, too slow for every call).
        """
        w = problem._w
        huge = any(
            a is not None and a.size and float(np.abs(np.where(np.isfinite(a), a, 0.0)).max()) >= _PIQP_INF
            for a in (w[3], w[4], w[5])
        )
        if huge:
            with quiet_stdout(), _quiet_stderr():
                return super()._solve(problem, x0)
        return super()._solve(problem, x0)


def rhs_equilibrated(problem: QPProblem) -> tuple[QPProblem, np.ndarray] | None:
    r"""``problem`` with every row of large right-hand side divided by it, and the row factors.

    A finite row with :math:`|h_j| > 2^4 \max_i |G_{ji}|` (and :math:`|h_j| < 10^{29}`, which
    PIQP drops itself) is multiplied by :math:`s_j`, the power of two nearest to
    :math:`1/|h_j|`; every other row keeps :math:`s_j = 1`. The multipliers of the scaled rows
    map back as :math:`z_j = s_j \hat z_j`.

    Parameters
    ----------
    problem : QPProblem
        The problem PIQP is to solve (already prepared).

    Returns
    -------
    (QPProblem, ndarray) or None
        The scaled problem (bounds, equalities and objective unchanged) and :math:`s`; None
        when no row needs it.
    """
    P, q, G, h, lb, ub = problem._w
    if G is None or h is None:
        return None
    norms = np.abs(G).max(axis=1)
    mag = np.abs(h)
    big = np.isfinite(h) & (mag > 16.0 * norms) & (mag < _PIQP_INF) & (mag > 0.0)
    if not big.any():
        return None
    s = np.ones(h.shape[0])
    s[big] = np.ldexp(1.0, -np.round(np.log2(mag[big])).astype(int))
    A, b = problem._e
    scaled = QPProblem._trusted(P, q, G * s[:, None], h * s, lb, ub, problem.row_names, problem.var_names,
                                A, b, problem.eq_names, copy=False)
    if "_definite" in problem.__dict__:
        scaled.__dict__["_definite"] = problem.__dict__["_definite"]
    scaled.__dict__["_sparse"] = problem._sparse
    return scaled, s


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C ``stderr`` (descriptor 2), where PIQP writes its note."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)

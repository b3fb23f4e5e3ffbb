"""PIQP (proximal interior point) through ``qpsolvers.solve_problem``.

Options: ``eps_abs = eps_rel = 1e-12`` and duality-gap tolerances 1e-12. At its
defaults PIQP missed the degenerate ``redundant_rows`` reference problem by 3e-5; at
1e-12 without the gap tolerances 5 of 3000 random 2-4 variable problems with rows and
boxes were off by more than 1e-6 (worst 3e-6, weakly active bounds). At 1e-14 it was
exact to 7e-12 on those, but it never converged (``MAX_ITER``) on far-inactive rows such
as the paper's CBF row near the region's centre (``x* = 0``, a row 490 units away): the
absolute duality-gap target is out of reach there. 1e-12 with the gap tolerances solves
both (checked by the tests and ``benchmarks/solver_sweep.py``).
``warm_start`` is ignored (PIQP has none).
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

__all__ = ["DEFAULT_OPTIONS", "STATUS_MAP", "PiqpBackend"]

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

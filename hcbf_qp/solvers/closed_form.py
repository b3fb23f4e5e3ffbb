r"""The exact one-row QP: the closed form behind the paper's law (eqs. 3 and 9).

For :math:`P \succ 0`, at most one row :math:`a^\top x \le b` and no finite bounds,

.. math::

    x_0 = -P^{-1} q,\qquad
    x^* = \begin{cases} x_0 & a^\top x_0 \le b \\
          x_0 - \dfrac{a^\top x_0 - b}{a^\top P^{-1} a}\, P^{-1} a & \text{otherwise}
          \end{cases}

with row multiplier :math:`z = \max(0, a^\top x_0 - b) / (a^\top P^{-1} a)`. With
:math:`P = I`, :math:`q = 0` this is eq. 3 of the paper,
:math:`u_b = -(I - Q)\, L_g B^\top / (L_g B\, L_g B^\top)` when :math:`I > Q`. A zero row
(:math:`a = 0`) with :math:`b < 0` is infeasible (the paper's :math:`L_g B = 0`,
:math:`I > Q`). The row is scaled to unit max-norm before use, so tiny or huge rows
neither underflow nor overflow.

One and two variables are computed in plain Python floats (no numpy call in the
arithmetic): this is the control-loop fast path.
"""

from __future__ import annotations

import math
import time
from typing import ClassVar

import numpy as np

from ..errors import UnsupportedProblemError
from ..qp import QPProblem, QPSolution, Status
from .base import Backend, failure, result

__all__ = ["STATUS_MAP", "ClosedFormBackend"]

STATUS_MAP: dict[str, Status] = {
    "unconstrained": Status.OPTIMAL,
    "row inactive": Status.OPTIMAL,
    "row active": Status.OPTIMAL,
    "zero row with h < 0": Status.INFEASIBLE,
}
"""Closed-form outcomes -> Status."""

_perf = time.perf_counter
_DEF = 1e-12  # relative pivot below which P is not treated as definite


def _unsupported(problem: QPProblem, why: str) -> UnsupportedProblemError:
    return UnsupportedProblemError(
        "problem", problem, "P positive definite, at most one row and no finite bounds (closed_form)", why
    )


class ClosedFormBackend(Backend):
    """Exact solution of a one-row QP with ``P`` positive definite (no iterations)."""

    name: ClassVar[str] = "closed_form"
    kind: ClassVar[str] = "exact"
    tolerance: ClassVar[float] = 1e-12
    requires_definite: ClassVar[bool] = True
    description: ClassVar[str] = (
        "exact projection for at most one row and no finite bounds, P definite; "
        "the paper's law as a QP; about 3.5 us per call for 2 variables"
    )
    STATUS_MAP: ClassVar[dict[str, Status]] = STATUS_MAP

    @classmethod
    def option_names(cls) -> frozenset[str]:
        """No options."""
        return frozenset()

    supports_equalities: ClassVar[bool] = False

    def check(self, problem: QPProblem) -> None:
        """Raise unless ``problem`` has ``P`` definite, <= 1 finite row, no equality and no finite bound."""
        super().check(problem)
        h = problem.h
        r = 0 if h is None else sum(1 for v in h.tolist() if v < math.inf)
        if r > 1:
            raise _unsupported(problem, f"{r} rows")
        if problem.has_finite_bounds:
            raise _unsupported(problem, f"finite bounds {', '.join(problem.bound_names)}")

    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Solve exactly (``x0`` is not needed)."""
        t0 = _perf()
        P, q, G, h, _, _ = problem._w
        k = q.shape[0]
        if k <= 2:
            out = self._solve_small(problem, P, q, G, h, k)
        else:
            out = self._solve_numpy(problem, P, q, G, h)
        if out is None:
            raise _unsupported(problem, "P is not positive definite")
        x, z, outcome, obj, res = out
        t1 = _perf()
        if outcome != "zero row with h < 0" and not (math.isfinite(obj) and math.isfinite(res)):
            return failure(
                self, Status.NUMERICAL_ERROR, f"{outcome}: result not representable in float64",
                solve_time=t1 - t0, extras={"native_status": outcome},
            )
        if outcome == "zero row with h < 0":
            return failure(
                self, Status.INFEASIBLE, "zero row with h < 0: 0 <= h fails", solve_time=t1 - t0,
                extras={"native_status": outcome},
            )
        return result(
            self, problem, Status.OPTIMAL, x, z=z, iterations=0, solve_time=t1 - t0, message=outcome,
            extras={"native_status": outcome},
        )

    @staticmethod
    def _solve_small(
        problem: QPProblem, P: np.ndarray, q: np.ndarray, G: np.ndarray | None, h: np.ndarray | None, k: int
    ) -> tuple[np.ndarray | None, np.ndarray | None, str, float, float] | None:
        """Plain-float version for k = 1, 2 (None if P is not definite)."""
        if k == 1:
            p = P[0, 0].item()
            if not p > _DEF * max(1.0, abs(p)):
                return None
            x0 = -q[0].item() / p
            if G is None or h is None:
                return np.array([x0]), None, "unconstrained", 0.5 * q[0].item() * x0, 0.0
            a = G[0, 0].item()
            b = h[0].item()
            v = a * x0 - b
            if v <= 0.0:
                return np.array([x0]), np.zeros(1), "row inactive", 0.5 * q[0].item() * x0, 0.0
            s = abs(a)
            if s == 0.0:
                return None, None, "zero row with h < 0", math.nan, math.nan
            an, vn = a / s, v / s
            w = an / p
            zs = vn / (an * w)
            x = x0 - zs * w
            res = max(0.0, a * x - b)
            return np.array([x]), np.array([zs / s]), "row active", 0.5 * p * x * x + q[0].item() * x, res
        (p00, p01), (_, p11) = P.tolist()
        scale = max(1.0, abs(p00), abs(p01), abs(p11))
        det = p00 * p11 - p01 * p01
        if not (p00 > _DEF * scale and det > _DEF * scale * p00):
            return None
        q0, q1 = q.tolist()
        # x0 = -P^{-1} q with P^{-1} = [[p11, -p01], [-p01, p00]] / det
        x0 = (p01 * q1 - p11 * q0) / det
        x1 = (p01 * q0 - p00 * q1) / det
        if G is None or h is None:
            obj = 0.5 * (q0 * x0 + q1 * x1)
            return np.array([x0, x1]), None, "unconstrained", obj, 0.0
        a0, a1 = G[0].tolist()
        b = h[0].item()
        v = a0 * x0 + a1 * x1 - b
        if v <= 0.0:
            obj = 0.5 * (q0 * x0 + q1 * x1)
            return np.array([x0, x1]), np.zeros(1), "row inactive", obj, 0.0
        s = max(abs(a0), abs(a1))
        if s == 0.0:
            return None, None, "zero row with h < 0", math.nan, math.nan
        a0n, a1n, vn = a0 / s, a1 / s, v / s
        w0 = (p11 * a0n - p01 * a1n) / det
        w1 = (p00 * a1n - p01 * a0n) / det
        zs = vn / (a0n * w0 + a1n * w1)
        x0 -= zs * w0
        x1 -= zs * w1
        obj = 0.5 * (p00 * x0 * x0 + 2.0 * p01 * x0 * x1 + p11 * x1 * x1) + q0 * x0 + q1 * x1
        res = max(0.0, a0 * x0 + a1 * x1 - b)
        return np.array([x0, x1]), np.array([zs / s]), "row active", obj, res

    @staticmethod
    def _solve_numpy(
        problem: QPProblem, P: np.ndarray, q: np.ndarray, G: np.ndarray | None, h: np.ndarray | None
    ) -> tuple[np.ndarray | None, np.ndarray | None, str, float, float] | None:
        """Cholesky version for k >= 3 (None if P is not definite)."""
        try:
            L = np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return None
        scale = max(1.0, float(np.abs(P).max()))
        if float(np.diag(L).min()) ** 2 <= _DEF * scale:
            return None

        def solve(rhs: np.ndarray) -> np.ndarray:
            return np.linalg.solve(L.T, np.linalg.solve(L, rhs))

        x0 = -solve(q)
        if G is None or h is None:
            return x0, None, "unconstrained", problem._objective(x0), 0.0
        a = G[0]
        b = float(h[0])
        v = float(a @ x0) - b
        if v <= 0.0:
            return x0, np.zeros(1), "row inactive", problem._objective(x0), 0.0
        s = float(np.abs(a).max())
        if s == 0.0:
            return None, None, "zero row with h < 0", math.nan, math.nan
        an = a / s
        w = solve(an)
        zs = (v / s) / float(an @ w)
        x = x0 - zs * w
        return x, np.array([zs / s]), "row active", problem._objective(x), max(0.0, float(a @ x) - b)

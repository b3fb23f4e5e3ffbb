r"""Independent checks of a backend's verdict, and the active-set polish of an answer.

Used by :func:`~hcbf_qp.solvers.base.finish` for every backend, in one place, beside the
optimality certificate (:mod:`hcbf_qp.certificate`):

* :func:`refute_infeasible`: a phase-one LP (HiGHS through :func:`scipy.optimize.linprog`)
  looks for a point meeting every row, equality and bound; a point that our own residual
  accepts refutes an ``INFEASIBLE`` claim.
* :func:`refute_unbounded`: the objective is unbounded below on a non-empty feasible set
  iff some recession direction :math:`d` (``G d <= 0``, ``A d = 0``, ``d_j >= 0`` where
  ``lb_j`` is finite, ``d_j <= 0`` where ``ub_j`` is) has :math:`P d = 0` and
  :math:`q^\top d < 0`. ``P`` positive definite refutes a ``DUAL_INFEASIBLE`` claim at
  once; otherwise an LP over the null space of ``P`` looks for such a ``d``.
* :func:`confirm_infeasible`, :func:`confirm_unbounded`: the same LPs the other way round,
  for a backend that stopped without a verdict (``MAX_ITER``, ``NUMERICAL_ERROR``) or
  whose claimed optimum is not even feasible: the proven verdict replaces it.
* :func:`polish`: guess the active set from an approximate answer (a multiplier larger
  than its slack), solve the equality-constrained KKT system on it, and return the result
  if it is primal feasible with multipliers of the right sign: interior-point, ADMM and
  augmented-Lagrangian answers become exact where the guess is right.
"""

from __future__ import annotations

import math

import numpy as np

from ..qp import QPProblem

__all__ = ["confirm_infeasible", "confirm_unbounded", "polish", "refute_infeasible", "refute_unbounded"]

_TINY = 1e-300
_POLISH_TOL = 1e-10
_POLISH_ROUNDS = 4
_INF = math.inf


def _length_scale(problem: QPProblem, x: np.ndarray) -> float:
    """``max(1, |x|_inf)``: the unit in which primal residuals and slacks are measured."""
    return max(1.0, float(np.abs(x).max()))


# -- verdicts --------------------------------------------------------------------------


def _stack(problem: QPProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None,
                                        list[tuple[float | None, float | None]]]:
    """Finite rows scaled to unit max-norm, equalities likewise, and the bounds for linprog."""
    _, _, G, h, lb, ub = problem._w
    A, b = problem._e
    k = problem.k
    if G is not None and h is not None:
        keep = np.isfinite(h)
        Gk, hk = G[keep], h[keep]
        n = np.abs(Gk).max(axis=1)
        n = np.where(n > 0.0, n, 1.0)
        Gk, hk = Gk / n[:, None], hk / n
    else:
        Gk, hk = np.zeros((0, k)), np.zeros(0)
    Ak = bk = None
    if A is not None and b is not None:
        n = np.abs(A).max(axis=1)
        n = np.where(n > 0.0, n, 1.0)
        Ak, bk = A / n[:, None], b / n
    lo = [None] * k if lb is None else [None if not math.isfinite(v) else v for v in lb.tolist()]
    hi = [None] * k if ub is None else [None if not math.isfinite(v) else v for v in ub.tolist()]
    return Gk, hk, Ak, bk, list(zip(lo, hi))


def refute_infeasible(problem: QPProblem) -> str | None:
    """Why an INFEASIBLE claim on ``problem`` is false, or None when it may be true.

    A phase-one LP (HiGHS dual simplex, rows and equalities scaled to unit max-norm) looks
    for a feasible point; the claim is refuted only when the LP's point meets every row,
    equality and bound of the *original* problem to ``1e-9 max(1, |x|)`` (our own residual,
    not the LP's tolerance).
    """
    from scipy.optimize import linprog

    Gk, hk, Ak, bk, bounds = _stack(problem)
    k = problem.k
    if Gk.shape[0] == 0 and Ak is None and all(lo is None or hi is None or lo <= hi for lo, hi in bounds):
        return "the problem has no finite rows or equalities and its bounds are consistent"
    res = linprog(np.zeros(k), A_ub=Gk if Gk.shape[0] else None, b_ub=hk if Gk.shape[0] else None,
                  A_eq=Ak, b_eq=bk, bounds=bounds, method="highs")
    if res.status != 0 or res.x is None:
        return None
    xf = np.asarray(res.x, dtype=np.float64)
    viol = problem._residual(xf)
    if viol == viol and viol <= 1e-9 * _length_scale(problem, xf):
        return f"a phase-one LP found a point meeting every constraint to {viol:.1e}"
    return None


def confirm_infeasible(problem: QPProblem) -> str | None:
    """Why ``problem`` is infeasible (the phase-one LP proves it), or None.

    For a backend that stopped without a verdict (``MAX_ITER``, ``NUMERICAL_ERROR``) or
    claimed an optimum its certificate refutes on primal feasibility: HiGHS' LP declaring the
    rows, equalities and bounds (scaled as in :func:`refute_infeasible`) infeasible.
    """
    from scipy.optimize import linprog

    Gk, hk, Ak, bk, bounds = _stack(problem)
    if any(lo is not None and hi is not None and lo > hi for lo, hi in bounds):  # pragma: no cover
        return "a lower bound exceeds its upper bound"
    if Gk.shape[0] == 0 and Ak is None:
        return None
    res = linprog(np.zeros(problem.k), A_ub=Gk if Gk.shape[0] else None, b_ub=hk if Gk.shape[0] else None,
                  A_eq=Ak, b_eq=bk, bounds=bounds, method="highs")
    if res.status == 2:
        return "a phase-one LP (HiGHS) finds the rows, equalities and bounds infeasible"
    return None


def _descent_direction(problem: QPProblem) -> tuple[float, int] | None:
    """``(LP optimum, null-space dimension)`` of the recession-direction LP, or None if P is definite."""
    from scipy.optimize import linprog

    P, q, G, h, lb, ub = problem._w
    A, _ = problem._e
    N, _ = _null_space(P)
    if N.shape[1] == 0:
        return None
    c = N.T @ q
    rows = []
    if G is not None and h is not None:
        keep = np.isfinite(h)
        if keep.any():
            rows.append(G[keep] @ N)
    k = problem.k
    eye = np.eye(k)
    if lb is not None:
        idx = np.flatnonzero(np.isfinite(lb))
        if idx.size:
            rows.append(-eye[idx] @ N)
    if ub is not None:
        idx = np.flatnonzero(np.isfinite(ub))
        if idx.size:
            rows.append(eye[idx] @ N)
    A_ub = np.vstack(rows) if rows else None
    b_ub = np.zeros(A_ub.shape[0]) if A_ub is not None else None
    A_eq = (A @ N) if A is not None else None
    b_eq = np.zeros(A_eq.shape[0]) if A_eq is not None else None
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=[(-1.0, 1.0)] * N.shape[1],
                  method="highs")
    if res.status != 0:
        return None
    return float(res.fun), int(N.shape[1])


def confirm_unbounded(problem: QPProblem) -> str | None:
    """Why ``problem`` is unbounded below (a feasible point and a recession direction of descent), or None."""
    found = _descent_direction(problem)
    if found is None:
        return None
    fun, dim = found
    qn = max(float(np.abs(problem.q).max()), _TINY)
    if fun < -1e-6 * qn and refute_infeasible(problem) is not None:
        return (f"the constraints are feasible and recede along a direction of descent in the "
                f"{dim}-dimensional null space of P (LP optimum {fun:.3g})")
    return None


def _null_space(P: np.ndarray) -> tuple[np.ndarray, float]:
    """Orthonormal basis of the (numerical) null space of ``P``, and ``lambda_min(P)``."""
    w, V = np.linalg.eigh(P)
    scale = max(float(np.abs(w).max()), _TINY)
    return V[:, w <= 1e-9 * scale], float(w[0])


def refute_unbounded(problem: QPProblem) -> str | None:
    r"""Why a DUAL_INFEASIBLE (unbounded) claim on ``problem`` is false, or None.

    ``P`` positive definite (:math:`\lambda_{min} > 10^{-9} \max|\lambda|`) refutes it;
    otherwise the LP :math:`\min (N^\top q)^\top w` over recession directions
    :math:`d = N w`, :math:`|w| \le 1` (``N`` a basis of the null space of ``P``) refutes it
    when its optimum is :math:`\ge -10^{-9} \|q\|`: no direction of descent exists, so the
    objective is bounded below on any feasible set.
    """
    found = _descent_direction(problem)
    if found is None:
        _, lam = _null_space(problem.P)
        if lam > 0.0:
            return f"P is positive definite (smallest eigenvalue {lam:.3g}): the objective is bounded below"
        return None
    fun, dim = found
    qn = max(float(np.abs(problem.q).max()), _TINY)
    if fun >= -1e-9 * qn:
        return (f"no direction of descent along which the constraints recede (LP optimum {fun:.2g} "
                f"over the {dim}-dimensional null space of P): the objective is bounded below")
    return None


# -- polish ----------------------------------------------------------------------------


def polish(
    problem: QPProblem,
    x: np.ndarray,
    z: np.ndarray | None,
    z_box: np.ndarray | None,
    y: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None] | None:
    r"""An exact answer on the active set guessed from ``(x, z, z_box)``, or None.

    A row (bound) is taken active when its multiplier exceeds its slack, both in the
    problem's units (the backends see normalised problems, :mod:`~hcbf_qp.solvers.prepare`),
    or, without multipliers, when its slack is below ``1e-7 max(1, |x|)``. On that set the
    KKT system

    .. math::

        \begin{bmatrix} P_{FF} & C_F^\top \\ C_F & 0 \end{bmatrix}
        \begin{bmatrix} x_F \\ \lambda \end{bmatrix} =
        \begin{bmatrix} -q_F - P_{FB} x_B \\ d - C_B x_B \end{bmatrix},
        \qquad C = \begin{bmatrix} G_I \\ A \end{bmatrix},\ d = \begin{bmatrix} h_I \\ b \end{bmatrix}

    (variables at active bounds fixed, ``B``; free ones ``F``) is solved by least squares.
    Up to four rounds correct the guess as an active-set method would (a row or bound with a
    multiplier of the wrong sign leaves the set, a violated one enters). The result is
    returned only when it is finite, meets every row, equality and bound to
    ``1e-10 max(1, |x|)`` relative, and its row and bound multipliers have the right sign
    (to ``1e-10`` of their scale); the caller compares its certificate with the original's.
    """
    _, _, G, h, lb, ub = problem._w
    k = problem.k
    L = _length_scale(problem, x)
    act_tol = 1e-7 * L
    if G is not None and h is not None:
        slack = h - G @ x
        if z is not None:
            act = (z > slack) & np.isfinite(h)
        else:
            act = (slack <= act_tol) & np.isfinite(h)
        I = np.flatnonzero(act)
    else:
        I = np.zeros(0, dtype=int)
    lo = np.full(k, -_INF) if lb is None else lb
    hi = np.full(k, _INF) if ub is None else ub
    if z_box is not None:
        fix_lo = np.isfinite(lo) & (-z_box > x - lo)
        fix_hi = np.isfinite(hi) & (z_box > hi - x) & ~fix_lo
    else:
        fix_lo = np.isfinite(lo) & (x - lo <= act_tol)
        fix_hi = np.isfinite(hi) & (hi - x <= act_tol) & ~fix_lo
    r = 0 if G is None else G.shape[0]
    in_set = np.zeros(r, dtype=bool)
    in_set[I] = True
    limit_scale = max(1.0, _row_scale(problem))
    for _ in range(_POLISH_ROUNDS):
        out = _kkt_on(problem, np.flatnonzero(in_set), fix_lo, fix_hi)
        if out is None:
            return None
        xs, zn, zb, yv, dscale = out
        Lx = max(L, _length_scale(problem, xs))
        ptol = _POLISH_TOL * Lx * limit_scale
        dtol = _POLISH_TOL * dscale
        changed = False
        if G is not None and h is not None and zn is not None:
            drop = in_set & (zn < -dtol)
            add = ~in_set & np.isfinite(h) & (G @ xs - h > ptol)
            if drop.any() or add.any():
                in_set = (in_set & ~drop) | add
                changed = True
        if zb is not None:
            wrong_lo = fix_lo & (zb > dtol)
            wrong_hi = fix_hi & (zb < -dtol)
            viol_lo = ~fix_lo & ~fix_hi & np.isfinite(lo) & (lo - xs > ptol)
            viol_hi = ~fix_lo & ~fix_hi & np.isfinite(hi) & (xs - hi > ptol)
            if wrong_lo.any() or wrong_hi.any() or viol_lo.any() or viol_hi.any():
                fix_lo = (fix_lo & ~wrong_lo) | viol_lo
                fix_hi = (fix_hi & ~wrong_hi) | viol_hi
                changed = True
        if not changed:
            viol = problem._residual(xs)
            if not (viol == viol and viol <= ptol):
                return None
            if zn is not None:
                zn = np.maximum(zn, 0.0)
            return xs, zn, zb, yv
    return None


def _kkt_on(
    problem: QPProblem, I: np.ndarray, fix_lo: np.ndarray, fix_hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None, float] | None:
    """Solve the KKT system with rows ``I`` active and the given bounds fixed (see :func:`polish`)."""
    P, q, G, h, lb, ub = problem._w
    A, b = problem._e
    k = problem.k
    lo = np.full(k, -_INF) if lb is None else lb
    hi = np.full(k, _INF) if ub is None else ub
    fixed = fix_lo | fix_hi
    xB = np.where(fix_lo, lo, np.where(fix_hi, hi, 0.0))
    F = np.flatnonzero(~fixed)
    blocks_C = []
    blocks_d = []
    if I.size and G is not None and h is not None:
        blocks_C.append(G[I])
        blocks_d.append(h[I])
    if A is not None and b is not None:
        blocks_C.append(A)
        blocks_d.append(b)
    C = np.vstack(blocks_C) if blocks_C else np.zeros((0, k))
    d = np.concatenate(blocks_d) if blocks_d else np.zeros(0)
    nF, nC = F.size, C.shape[0]
    xs = xB.copy()
    lam = np.zeros(nC)
    if nF or nC:
        K = np.zeros((nF + nC, nF + nC))
        K[:nF, :nF] = P[np.ix_(F, F)]
        K[:nF, nF:] = C[:, F].T
        K[nF:, :nF] = C[:, F]
        rhs = np.concatenate([-q[F] - P[np.ix_(F, np.flatnonzero(fixed))] @ xB[fixed], d - C @ xB])
        try:
            sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        except np.linalg.LinAlgError:
            return None
        if not np.isfinite(sol).all():
            return None
        xs[F] = sol[:nF]
        lam = sol[nF:]
    nI = I.size
    zi = lam[:nI]
    yv = lam[nI:] if A is not None else None
    zn = None
    if G is not None:
        zn = np.zeros(G.shape[0])
        zn[I] = zi
    grad = P @ xs + q
    if zn is not None and G is not None:
        grad = grad + G.T @ zn
    if yv is not None and A is not None:
        grad = grad + A.T @ yv
    zb = None
    if problem.has_finite_bounds:
        zb = np.where(fixed, -grad, 0.0)
    dscale = max(float(np.abs(lam).max(initial=0.0)), float(np.abs(q).max()),
                 float(np.abs(zb).max()) if zb is not None else 0.0, _TINY)
    return xs, zn, zb, yv, dscale


def _row_scale(problem: QPProblem) -> float:
    G, A = problem.G, problem.A
    m = 1.0
    if G is not None:
        m = max(m, float(np.abs(G).max()))
    if A is not None:
        m = max(m, float(np.abs(A).max()))
    return m

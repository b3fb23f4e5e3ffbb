r"""The answer check every route shares: a scale-relative KKT certificate of one QP answer.

For the convex QP

.. math::

    \min_x\ \tfrac12 x^\top P x + q^\top x \quad\text{s.t.}\quad
    G x \le h,\quad A x = b,\quad lb \le x \le ub

a point :math:`x` with multipliers :math:`z` (rows, :math:`z \ge 0`), :math:`y` (equalities,
free) and :math:`z_{box}` (bounds: :math:`z_{box,i} > 0` only at an upper bound,
:math:`< 0` only at a lower one) is optimal exactly when the four KKT conditions hold:

primal feasibility
    :math:`\max_j \frac{(G_j x - h_j)_+}{\max(\|G_j\|_\infty, |h_j|)}`,
    :math:`\max_i \frac{|A_i x - b_i|}{\max(\|A_i\|_\infty, |b_i|)}` and
    :math:`\frac{(lb_i - x_i)_+}{\max(1, |lb_i|)}`, :math:`\frac{(x_i - ub_i)_+}{\max(1, |ub_i|)}`
    (each row in its own units: the equilibration of the shield's rows);
stationarity
    :math:`\|P x + q + G^\top z + A^\top y + z_{box}\|_\infty / S`;
dual sign
    :math:`\max_j (-z_j)_+ \|G_j\|_\infty / S`, and :math:`|z_{box,i}| / S` for a bound
    multiplier pushing against a side without a bound;
complementarity
    :math:`\max_j \frac{|z_j| \|G_j\|_\infty}{S} \cdot \frac{(h_j - G_j x)_+}{\max(\|G_j\|_\infty, |h_j|)}`
    and the same for the bounds (a multiplier on a slack constraint: the optimum of another
    problem);

with the gradient scale

.. math::

    S = \max\bigl(\|P x\|_\infty,\ \|q\|_\infty,\ \max_j |z_j| \|G_j\|_\infty,\
        \max_i |y_i| \|A_i\|_\infty,\ \|z_{box}\|_\infty,\ \max|P|\bigr)

(``1`` when all of these are zero). Every term of :math:`S` is in the objective's units, so a
positive factor on :math:`P` and :math:`q` (which does not move the minimiser and scales the
multipliers by the same factor) leaves all four residuals, and the verdict, unchanged; the
last term (:math:`\max|P|` times a unit step in :math:`x`) keeps the test meaningful where
the answer and the gradient are both zero, in line with a backend's tolerance being a bound
on the error of :math:`x`.

When the multipliers are not given (the closed form, a kernel that returns only ``x``) they
are recovered on the near-active set (rows and bounds whose relative slack is at most
``active_tol``, every equality): least squares first; where that gives a negative row
multiplier, non-negative least squares. A recovered set whose only defect is the sign is
reported as a dual-sign failure, not a stationarity one. An answer is accepted (``ok``)
when all four residuals are at most ``tol``.

A non-finite ``x`` is refused with a primal residual of :math:`+\infty`, a non-finite
multiplier with a dual-sign residual of :math:`+\infty` (the comparisons of the residuals would
otherwise skip a NaN).

Rows with :math:`h_j = +\infty` are absent (a multiplier on one counts as complementarity).
Sparse ``G``/``A``/``P`` (anything with ``toarray``) are densified: the check is meant for
the small problems of a shield step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from .errors import InvalidInputError, ShapeError

__all__ = ["Certificate", "certify", "certify_problem"]

_INF = math.inf


class Certificate(NamedTuple):
    """The verdict on one answer of a QP (frozen; see the module docstring for the maths).

    Attributes
    ----------
    ok : bool
        All four residuals are at most ``tol``.
    primal, stationarity, dual_sign, complementarity : float
        The scaled residuals (dimensionless, 0 at an exact optimum).
    tol : float
        The tolerance the residuals were held to.
    scale : float
        The gradient scale :math:`S` used.
    reason : str
        ``""`` when ``ok``, else what failed (the part, the worst row or variable, the values).
    z : tuple of float
        Row multipliers used (given or recovered), one per row of ``G``.
    y : tuple of float
        Equality multipliers used, one per row of ``A``.
    z_box : tuple of float
        Bound multipliers used, one per variable.
    recovered : bool
        The multipliers were recovered (not given).
    active : tuple of int
        Rows of ``G`` holding with equality (relative slack in ``[-tol, tol]``).
    active_lower, active_upper : tuple of int
        Variables at their lower / upper bound (relative distance at most ``tol``).
    """

    ok: bool
    primal: float
    stationarity: float
    dual_sign: float
    complementarity: float
    tol: float
    scale: float
    reason: str
    z: tuple[float, ...]
    y: tuple[float, ...]
    z_box: tuple[float, ...]
    recovered: bool
    active: tuple[int, ...]
    active_lower: tuple[int, ...]
    active_upper: tuple[int, ...]


def _dense(name: str, value: Any, ndim: int) -> np.ndarray:
    if hasattr(value, "toarray"):
        value = value.toarray()
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, value, "a real array") from exc
    if arr.ndim == ndim - 1:  # one row as a vector, one number as a vector
        arr = arr.reshape(1, -1) if ndim == 2 else arr.reshape(1)
    if arr.ndim != ndim:
        raise ShapeError(name, value, f"a real array of {ndim} dimension(s)", f"got shape {arr.shape}")
    if np.isnan(arr).any():
        raise InvalidInputError(name, value, "no NaN")
    return arr


def _row_pair(
    mname: str, vname: str, count: str, M: Any, v: Any, k: int
) -> tuple[list[list[float]], list[float]]:
    """Rows and right-hand sides of ``M x <= v`` (or ``M x = v``) as lists, checked; empty for none."""
    if (M is None) != (v is None):
        raise InvalidInputError(mname if M is None else vname, None, f"{mname} and {vname} given together")
    if M is None:
        return [], []
    Mv = _dense(mname, M, 2)
    vv = _dense(vname, v, 1).reshape(-1)
    if not Mv.shape[0]:
        return [], []
    if Mv.shape[1] != k or vv.shape != (Mv.shape[0],):
        raise ShapeError(mname, M, f"{mname} of shape ({count}, {k}) and {vname} of shape ({count},)",
                         f"got {Mv.shape}, {vv.shape}")
    return Mv.tolist(), vv.tolist()


def certify(
    P: Any,
    q: Any,
    G: Any = None,
    h: Any = None,
    A: Any = None,
    b: Any = None,
    lb: Any = None,
    ub: Any = None,
    *,
    x: Any,
    z: Any = None,
    y: Any = None,
    z_box: Any = None,
    tol: float,
    active_tol: float | None = None,
    hl: Any = None,
) -> Certificate:
    r"""Certify ``x`` (with its multipliers, or recovered ones) as an optimum of the QP.

    Parameters
    ----------
    P : array_like, shape (k, k)
        The cost matrix (dense, or sparse with ``toarray``).
    q : array_like, shape (k,)
        The cost vector.
    G : array_like, shape (r, k), optional
        Inequality rows :math:`G x \le h`.
    h : array_like, shape (r,), optional
        Their right-hand sides; ``+inf`` drops a row.
    A : array_like, shape (e, k), optional
        Equality rows :math:`A x = b`.
    b : array_like, shape (e,), optional
        Their right-hand sides (finite).
    lb, ub : array_like, shape (k,), optional
        Bounds (``-inf`` / ``+inf`` for none).
    x : array_like, shape (k,)
        The answer to certify.
    z : array_like, shape (r,), optional
        Row multipliers (:math:`\ge 0`).
    y : array_like, shape (e,), optional
        Equality multipliers (free sign).
    z_box : array_like, shape (k,), optional
        Bound multipliers, ``z_ub - z_lb`` (positive at an active upper bound).
    tol : float
        Each scaled residual must be at most this (e.g. ten times a backend's tolerance).
    active_tol : float, optional
        Relative slack below which a constraint takes part in recovering multipliers;
        default :math:`\min(10^{-2}, \max(\sqrt{tol}, 10\,tol))`.
    hl : array_like, shape (r,), optional
        Lower row bounds, :math:`hl \le G x \le h` (``-inf`` for none). Each two-sided row is
        certified as the two rows :math:`G_j x \le h_j` and :math:`-G_j x \le -hl_j`; its
        multiplier :math:`z_j` is then free in sign (positive at the upper side, negative at
        the lower), and a reason's ``row r + j`` is row ``j``'s lower side.

    Returns
    -------
    Certificate
        The residuals and the verdict. Missing multipliers (any of those the problem needs)
        are all recovered together.

    Raises
    ------
    ShapeError
        Inconsistent shapes.
    InvalidInputError
        NaN anywhere, ``tol`` not positive, ``G`` without ``h`` (or ``A`` without ``b``).
    """
    tol_f = float(tol)
    if not tol_f > 0.0 or not math.isfinite(tol_f):
        raise InvalidInputError("tol", tol, "a finite tolerance > 0")
    xv = _dense("x", x, 1)
    k = xv.shape[0]
    if not np.isfinite(xv).all():
        raise InvalidInputError("x", x, "a finite answer")
    Pv = _dense("P", P, 2)
    qv = _dense("q", q, 1)
    if Pv.shape != (k, k) or qv.shape != (k,):
        raise ShapeError("P", P, f"P of shape ({k}, {k}) and q of shape ({k},)",
                         f"got {Pv.shape}, {qv.shape}")
    rows, hs = _row_pair("G", "h", "r", G, h, k)
    eq, bs = _row_pair("A", "b", "e", A, b, k)
    lbl = None if lb is None else _dense("lb", lb, 1).tolist()
    ubl = None if ub is None else _dense("ub", ub, 1).tolist()
    for nm, v in (("lb", lbl), ("ub", ubl)):
        if v is not None and len(v) != k:
            raise ShapeError(nm, v, f"a vector of shape ({k},)")
    zl = None if z is None else _dense("z", z, 1).tolist()
    yl = None if y is None else _dense("y", y, 1).tolist()
    zbl = None if z_box is None else _dense("z_box", z_box, 1).tolist()
    for nm, v, n in (("z", zl, len(rows)), ("y", yl, len(eq)), ("z_box", zbl, k)):
        if v is not None and len(v) != n:
            raise ShapeError(nm, v, f"a vector of shape ({n},)")
    if hl is None:
        return _certify_lists(Pv.tolist(), qv.tolist(), xv.tolist(), rows, hs, eq, bs, lbl, ubl, zl, yl, zbl,
                              tol_f, active_tol)
    hlv = _dense("hl", hl, 1).reshape(-1).tolist()
    r = len(rows)
    if len(hlv) != r:
        raise ShapeError("hl", hl, f"a vector of shape ({r},)")
    if _INF in hlv or any(lo > hi for lo, hi in zip(hlv, hs)):
        raise InvalidInputError("hl", hl, "lower row bounds < +inf and <= h")
    rows2 = rows + [[-a for a in row] for row in rows]
    hs2 = hs + [-v for v in hlv]
    z2 = None if zl is None else [v if v > 0.0 else 0.0 for v in zl] + [-v if v < 0.0 else 0.0 for v in zl]
    c = _certify_lists(Pv.tolist(), qv.tolist(), xv.tolist(), rows2, hs2, eq, bs, lbl, ubl, z2, yl, zbl,
                       tol_f, active_tol)
    return c._replace(z=tuple(c.z[j] - c.z[r + j] for j in range(r)),
                      active=tuple(sorted({j % r for j in c.active})) if r else ())


def certify_problem(
    problem: Any,
    x: Any,
    z: Any = None,
    z_box: Any = None,
    *,
    y: Any = None,
    tol: float,
    active_tol: float | None = None,
) -> Certificate:
    """:func:`certify` applied to a :class:`~hcbf_qp.qp.QPProblem` (or anything with its fields).

    Parameters
    ----------
    problem : QPProblem
        Read through ``P, q, G, h, lb, ub`` and, where present, ``A, b``.
    x : array_like, shape (k,)
        The answer.
    z, z_box : array_like, optional
        Row and bound multipliers (recovered when missing).
    y : array_like, optional
        Equality multipliers.
    tol : float
        The tolerance of each scaled residual.
    active_tol : float, optional
        As in :func:`certify`.

    Returns
    -------
    Certificate
    """
    return certify(
        problem.P, problem.q, problem.G, problem.h, getattr(problem, "A", None), getattr(problem, "b", None),
        problem.lb, problem.ub, x=x, z=z, y=y, z_box=z_box, tol=tol, active_tol=active_tol,
    )


def _norm(row: Sequence[float]) -> float:
    s = 0.0
    for v in row:
        if v > s:
            s = v
        elif -v > s:
            s = -v
    return s


def _recover(
    g: list[float],
    normals: list[list[float]],
    free: int,
    scale0: float,
    tol: float,
) -> tuple[list[float], list[float] | None]:
    """Multipliers ``lam`` (the first ``free`` unsigned, the rest >= 0) with g + N^T lam ~ 0.

    Returns ``(lam, lam_ls)``: the chosen multipliers, and the least-squares ones when the
    only defect of the non-negative fit is the sign (else None).
    """
    n = len(normals)
    if n == 0:
        return [], None
    if n == 1:
        nv = normals[0]
        nn = 0.0
        gn = 0.0
        for a, c in zip(nv, g):
            nn += a * a
            gn += a * c
        lam = -gn / nn if nn > 0.0 else 0.0
        if lam >= 0.0 or free:
            return [lam], None
        return [0.0], _sign_only(g, nv, lam, scale0, tol)
    N = np.array(normals)
    gv = np.array(g)
    ls = np.linalg.lstsq(N.T, -gv, rcond=None)[0]
    if (ls[free:] >= 0.0).all():
        return [float(v) for v in ls], None
    from scipy.optimize import nnls

    # free multipliers split as y = y+ - y-; the rest non-negative
    M = np.hstack([N[:free].T, -N[:free].T, N[free:].T]) if free else N.T
    sol = nnls(M, -gv)[0]
    lv = np.concatenate([sol[:free] - sol[free : 2 * free], sol[2 * free :]]) if free else sol
    res = float(np.abs(gv + N.T @ lv).max())
    sc = max(scale0, float(np.max(np.abs(lv) * np.abs(N).max(axis=1))))
    if res <= tol * sc:
        return [float(v) for v in lv], None
    res_ls = float(np.abs(gv + N.T @ ls).max())
    sc_ls = max(scale0, float(np.max(np.abs(ls) * np.abs(N).max(axis=1))))
    return [float(v) for v in lv], ([float(v) for v in ls] if res_ls <= tol * sc_ls else None)


def _certify_lists(
    P: list[list[float]],
    q: list[float],
    x: list[float],
    G: list[list[float]],
    h: list[float],
    A: list[list[float]],
    b: list[float],
    lb: list[float] | None,
    ub: list[float] | None,
    z: list[float] | None,
    y: list[float] | None,
    z_box: list[float] | None,
    tol: float,
    active_tol: float | None = None,
) -> Certificate:
    """The certificate on plain lists, trusted (no validation): the shield's hot path.

    Same arguments and result as :func:`certify`, every array a list of floats (``G``, ``A``
    lists of rows; empty lists for no rows; ``lb``/``ub`` None for no bounds).
    """
    k = len(x)
    r = len(G)
    e = len(A)
    act_tol = min(1e-2, max(math.sqrt(tol), 10.0 * tol)) if active_tol is None else active_tol
    # -- primal feasibility, and the relative slacks ------------------------------------
    primal = 0.0
    where = ""
    gn = [_norm(row) for row in G]
    slack: list[float] = []
    for j in range(r):
        hj = h[j]
        if hj == _INF:
            slack.append(_INF)
            continue
        acc = -hj
        for a, v in zip(G[j], x):
            acc += a * v
        sc = gn[j]
        if hj > sc:
            sc = hj
        elif -hj > sc:
            sc = -hj
        if sc == 0.0:
            sc = 1.0
        s = -acc / sc
        slack.append(s)
        if -s > primal:
            primal = -s
            where = f"row {j}"
    an = [_norm(row) for row in A]
    for i in range(e):
        acc = -b[i]
        for a, v in zip(A[i], x):
            acc += a * v
        sc = max(an[i], abs(b[i]))
        if sc == 0.0:
            sc = 1.0
        v = abs(acc) / sc
        if v > primal:
            primal = v
            where = f"equality {i}"
    lo_sl: list[float] = [_INF] * k
    up_sl: list[float] = [_INF] * k
    if lb is not None:
        for i in range(k):
            lo = lb[i]
            if lo > -_INF:
                s = (x[i] - lo) / (lo if lo > 1.0 else (-lo if lo < -1.0 else 1.0))
                lo_sl[i] = s
                if -s > primal:
                    primal = -s
                    where = f"lower bound of x{i}"
    if ub is not None:
        for i in range(k):
            hi = ub[i]
            if hi < _INF:
                s = (hi - x[i]) / (hi if hi > 1.0 else (-hi if hi < -1.0 else 1.0))
                up_sl[i] = s
                if -s > primal:
                    primal = -s
                    where = f"upper bound of x{i}"
    # -- the gradient and its floor scale --------------------------------------------------
    g = []
    scale0 = 0.0
    pmax = 0.0
    for Prow, qi in zip(P, q):
        acc = qi
        for pij, xj in zip(Prow, x):
            acc += pij * xj
            if pij > pmax:
                pmax = pij
            elif -pij > pmax:
                pmax = -pij
        g.append(acc)
        d = acc - qi  # (P x)_i
        if d > scale0:
            scale0 = d
        elif -d > scale0:
            scale0 = -d
        if qi > scale0:
            scale0 = qi
        elif -qi > scale0:
            scale0 = -qi
    if pmax > scale0:
        scale0 = pmax
    # -- multipliers: given, or recovered on the near-active set ----------------------------
    recovered = (r > 0 and z is None) or (e > 0 and y is None) or (
        z_box is None and (lb is not None or ub is not None)
    )
    sign_only: list[float] | None = None
    if recovered:
        normals: list[list[float]] = list(A)
        idx: list[tuple[int, int]] = []  # (kind, index): 0 row, 1 lower, 2 upper
        for j in range(r):
            if slack[j] <= act_tol:
                normals.append(G[j])
                idx.append((0, j))
        for i in range(k):
            if lo_sl[i] <= act_tol:
                nv = [0.0] * k
                nv[i] = -1.0
                normals.append(nv)
                idx.append((1, i))
            if up_sl[i] <= act_tol:
                nv = [0.0] * k
                nv[i] = 1.0
                normals.append(nv)
                idx.append((2, i))
        lam, sign_only = _recover(g, normals, e, scale0 if scale0 > 0.0 else 1.0, tol)
        if sign_only is not None:
            lam = sign_only
        yv = lam[:e]
        zv = [0.0] * r
        zb = [0.0] * k
        for (kind, i), lv in zip(idx, lam[e:]):
            if kind == 0:
                zv[i] = lv
            elif kind == 1:
                zb[i] -= lv
            else:
                zb[i] += lv
    else:
        zv = [] if z is None else list(z)  # None only without rows (else recovered)
        yv = [] if y is None else list(y)  # None only without equalities
        zb = list(z_box) if z_box is not None else [0.0] * k
    # -- stationarity, dual sign, complementarity ------------------------------------------
    scale = scale0
    res = list(g)
    for j in range(r):
        zj = zv[j]
        if zj != 0.0:
            t = abs(zj) * gn[j]
            if t > scale:
                scale = t
            for i, a in enumerate(G[j]):
                res[i] += zj * a
    for j in range(e):
        yj = yv[j]
        if yj != 0.0:
            t = abs(yj) * an[j]
            if t > scale:
                scale = t
            for i, a in enumerate(A[j]):
                res[i] += yj * a
    for i in range(k):
        zi = zb[i]
        if zi != 0.0:
            if abs(zi) > scale:
                scale = abs(zi)
            res[i] += zi
    if not scale > 0.0:
        scale = 1.0
    worst = 0.0
    wi = 0
    for i, v in enumerate(res):
        if v > worst:
            worst = v
            wi = i
        elif -v > worst:
            worst = -v
            wi = i
    stat = worst / scale
    dual = 0.0
    dual_where = ""
    comp = 0.0
    comp_where = ""
    for j in range(r):
        zj = zv[j]
        if zj == 0.0:
            continue
        t = abs(zj) * gn[j] / scale
        if zj < 0.0 and t > dual:
            dual = t
            dual_where = f"row {j}"
        s = slack[j]
        c = t if s == _INF else (t * s if s > 0.0 else 0.0)
        if c > comp:
            comp = c
            comp_where = f"row {j}"
    for i in range(k):
        zi = zb[i]
        if zi == 0.0:
            continue
        t = abs(zi) / scale
        s = up_sl[i] if zi > 0.0 else lo_sl[i]
        if s == _INF:  # a multiplier against a side without a bound
            if t > dual:
                dual = t
                dual_where = f"{'upper' if zi > 0.0 else 'lower'} bound of x{i} (none)"
        elif s > 0.0 and t * s > comp:
            comp = t * s
            comp_where = f"{'upper' if zi > 0.0 else 'lower'} bound of x{i}"
    # -- not finite: refused (the comparisons above skip a NaN) -------------------------------
    for i, v in enumerate(x):
        if not v - v == 0.0:
            primal = _INF
            where = f"x{i} (not finite)"
            break
    for label, vals in (("row {}", zv), ("equality {}", yv), ("bound of x{}", zb)):
        for i, v in enumerate(vals):
            if not v - v == 0.0:
                dual = _INF
                dual_where = label.format(i) + " (multiplier not finite)"
                break
    reason = _reason(primal, where, stat, wi, dual, dual_where, comp, comp_where, recovered, tol)
    if reason and recovered and primal <= tol:  # a dependent near-active set: refit in slack order
        from .multipliers import refit_by_slack

        refit = refit_by_slack(P, q, x, G, h, A, b, lb, ub, tol, g, scale0, slack, lo_sl, up_sl, act_tol)
        if refit is not None:
            return refit
    act: tuple[int, ...] = ()
    for j in range(r):
        if -tol <= slack[j] <= tol:
            act += (j,)
    alo: tuple[int, ...] = ()
    aup: tuple[int, ...] = ()
    if lb is not None or ub is not None:
        alo = tuple(i for i in range(k) if -tol <= lo_sl[i] <= tol)
        aup = tuple(i for i in range(k) if -tol <= up_sl[i] <= tol)
    return Certificate(
        not reason,
        primal,
        stat,
        dual,
        comp,
        tol,
        scale,
        reason,
        tuple(zv),
        tuple(yv),
        tuple(zb),
        recovered,
        act,
        alo,
        aup,
    )


def _reason(
    primal: float, where: str, stat: float, wi: int, dual: float, dual_where: str, comp: float,
    comp_where: str, recovered: bool, tol: float,
) -> str:
    """What failed, worst place first per part; ``""`` when every residual is within ``tol``."""
    parts = []
    if not primal <= tol:
        parts.append(f"primal feasibility {primal:.3g} at {where}")
    if not stat <= tol:
        parts.append(f"stationarity {stat:.3g} at x{wi}")
    if not dual <= tol:
        rec = " (recovered multipliers)" if recovered else ""
        parts.append(f"dual sign {dual:.3g} at {dual_where}{rec}")
    if not comp <= tol:
        parts.append(f"complementarity {comp:.3g} at {comp_where}")
    return "; ".join(parts) + f" (relative; tolerance {tol:.3g})" if parts else ""


def _sign_only(
    g: list[float], nv: Sequence[float], lam: float, scale0: float, tol: float
) -> list[float] | None:
    """``[lam]`` when the one-normal fit with a negative ``lam`` is stationary and ``0`` is not."""
    w0 = 0.0
    w1 = 0.0
    for a, c in zip(nv, g):
        if abs(c) > w0:
            w0 = abs(c)
        t = c + lam * a
        if abs(t) > w1:
            w1 = abs(t)
    if w0 <= tol * scale0:
        return None
    sc = scale0
    t = -lam * _norm(nv)
    if t > sc:
        sc = t
    return [lam] if w1 <= tol * sc else None


def _certify_row(
    P: list[list[float]],
    q: list[float],
    x: Sequence[float],
    a: Sequence[float],
    b: float,
    z: float | None,
    tol: float,
    pmax: float | None = None,
    pdiag: list[float] | None = None,
) -> Certificate:
    """:func:`_certify_lists` for one row ``a x <= b`` (finite ``b``), no equalities, no bounds.

    The shield's closed form and one-row kernel and fused steps; the same arithmetic in the
    same order as the general routine, so that the two agree bit for bit (tested). ``pmax``
    is ``max|P|`` when the caller knows it (a shield's constant Hessian); ``pdiag`` the
    diagonal of ``P`` when ``P`` is diagonal (then ``P`` is not read: the same gradient
    without the zero products).

    Two inputs, both given (the shield's steps): the same arithmetic unrolled, in the same
    order; an answer it does not accept is recomputed by the loop below, which words the
    reason.
    """
    k = len(x)
    if k == 2 and z is not None and pdiag is not None and pmax is not None:
        primal, stat, dual, comp, scale, s = _residuals2(q, x, a, b, z, pmax, pdiag)
        if primal <= tol and stat <= tol and dual <= tol and comp <= tol:
            return tuple.__new__(Certificate, (
                True, primal, stat, dual, comp, tol, scale, "", (z,), (), (0.0, 0.0), False,
                (0,) if -tol <= s <= tol else (), (), (),
            ))
    acc = -b
    gn = 0.0
    for ak, v in zip(a, x):
        acc += ak * v
        if ak > gn:
            gn = ak
        elif -ak > gn:
            gn = -ak
    sc = gn
    if b > sc:
        sc = b
    elif -b > sc:
        sc = -b
    if sc == 0.0:
        sc = 1.0
    s = -acc / sc
    primal = -s if -s > 0.0 else 0.0
    if pmax is None:
        pmax = 0.0
        for Prow in P:
            for pij in Prow:
                if pij > pmax:
                    pmax = pij
                elif -pij > pmax:
                    pmax = -pij
    g = []
    scale0 = 0.0
    for i, qi in enumerate(q):
        if pdiag is None:
            acc = qi
            for pij, xj in zip(P[i], x):
                acc += pij * xj
        else:
            acc = qi + pdiag[i] * x[i]
        g.append(acc)
        d = acc - qi
        if d > scale0:
            scale0 = d
        elif -d > scale0:
            scale0 = -d
        if qi > scale0:
            scale0 = qi
        elif -qi > scale0:
            scale0 = -qi
    if pmax > scale0:
        scale0 = pmax
    recovered = z is None
    if z is None:
        lam = 0.0
        if s <= min(1e-2, max(math.sqrt(tol), 10.0 * tol)):
            nn = 0.0
            gg = 0.0
            for ak, c in zip(a, g):
                nn += ak * ak
                gg += ak * c
            lam = -gg / nn if nn > 0.0 else 0.0
            if lam < 0.0 and _sign_only(g, a, lam, scale0 if scale0 > 0.0 else 1.0, tol) is None:
                lam = 0.0
    else:
        lam = z
    scale = scale0
    worst = 0.0
    wi = 0
    if lam != 0.0:
        t = abs(lam) * gn
        if t > scale:
            scale = t
        for i in range(k):
            v = g[i] + lam * a[i]
            if v > worst:
                worst = v
                wi = i
            elif -v > worst:
                worst = -v
                wi = i
    else:
        for i in range(k):
            v = g[i]
            if v > worst:
                worst = v
                wi = i
            elif -v > worst:
                worst = -v
                wi = i
    if not scale > 0.0:
        scale = 1.0
    stat = worst / scale
    dual = 0.0
    comp = 0.0
    if lam != 0.0:
        t = abs(lam) * gn / scale
        if lam < 0.0:
            dual = t
        if s > 0.0:
            comp = t * s
    where = dual_where = "row 0"
    for i, v in enumerate(x):  # not finite: refused, as by the general routine
        if not v - v == 0.0:
            primal = _INF
            where = f"x{i} (not finite)"
            break
    if not lam - lam == 0.0:
        dual = _INF
        dual_where = "row 0 (multiplier not finite)"
    ok = primal <= tol and stat <= tol and dual <= tol and comp <= tol
    reason = "" if ok else _reason(primal, where, stat, wi, dual, dual_where, comp, "row 0", recovered, tol)
    return tuple.__new__(Certificate, (
        ok, primal, stat, dual, comp, tol, scale, reason, (lam,), (), (0.0,) * k, recovered,
        (0,) if -tol <= s <= tol else (), (), (),
    ))


def _residuals2(
    q: Sequence[float] | None, x: Sequence[float], a: Sequence[float], b: float, z: float, pmax: float,
    pdiag: Sequence[float],
) -> tuple[float, float, float, float, float, float]:
    """``(primal, stationarity, dual_sign, complementarity, scale, s)`` of :func:`_certify_row`.

    For two inputs, a diagonal ``P`` (``pdiag``, ``pmax = max|P|``) and a given multiplier
    ``z``: the loop's arithmetic unrolled, in the same order (so the same bits; ``s`` is the
    row's relative slack). ``q=None`` is a zero linear term (the min-norm objective). The
    shield's closed form and fused steps call it directly, and build a :class:`Certificate`
    (with :func:`_certify_row`) only for an answer it rejects.
    No ``abs()``: the comparisons, like the loop's, give +0.0 and never -0.0.
    """
    x0, x1 = x
    a0, a1 = a
    acc = -b + a0 * x0 + a1 * x1
    gn = 0.0
    if a0 > gn:
        gn = a0
    elif -a0 > gn:
        gn = -a0
    if a1 > gn:
        gn = a1
    elif -a1 > gn:
        gn = -a1
    sc = gn
    if b > sc:
        sc = b
    elif -b > sc:
        sc = -b
    if sc == 0.0:
        sc = 1.0
    s = -acc / sc
    scale = pmax  # max(|P x|, |q|, max|P|), as the loop's (0 when all are 0)
    if q is None:  # q = 0: g = P x (0.0 + v differs from v only in the sign of a zero, never read)
        g0 = pdiag[0] * x0
        g1 = pdiag[1] * x1
        if g0 > scale:
            scale = g0
        elif -g0 > scale:
            scale = -g0
        if g1 > scale:
            scale = g1
        elif -g1 > scale:
            scale = -g1
    else:
        q0, q1 = q
        g0 = q0 + pdiag[0] * x0
        g1 = q1 + pdiag[1] * x1
        t = g0 - q0
        if t > scale:
            scale = t
        elif -t > scale:
            scale = -t
        if q0 > scale:
            scale = q0
        elif -q0 > scale:
            scale = -q0
        t = g1 - q1
        if t > scale:
            scale = t
        elif -t > scale:
            scale = -t
        if q1 > scale:
            scale = q1
        elif -q1 > scale:
            scale = -q1
    dual = 0.0
    comp = 0.0
    if z != 0.0:
        zabs = z if z > 0.0 else -z
        t = zabs * gn
        if t > scale:
            scale = t
        g0 += z * a0
        g1 += z * a1
        if not scale > 0.0:
            scale = 1.0
        t = t / scale
        if z < 0.0:
            dual = t
        if s > 0.0:
            comp = t * s
    elif not scale > 0.0:
        scale = 1.0
    worst = 0.0
    if g0 > worst:
        worst = g0
    elif -g0 > worst:
        worst = -g0
    if g1 > worst:
        worst = g1
    elif -g1 > worst:
        worst = -g1
    primal = -s if -s > 0.0 else 0.0
    if not (x0 - x0 == 0.0 and x1 - x1 == 0.0):  # not finite: refused, as by the loop
        primal = _INF
    if not z - z == 0.0:
        dual = _INF
    return primal, worst / scale, dual, comp, scale, s

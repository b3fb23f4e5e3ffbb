r"""The batched shield: the CBF-QP of N states at once, each certified like a single step.

For every state :math:`n` the same QP as :meth:`hcbf_qp.shield.Shield.step`,

.. math::

    \min_{u_b}\ \|u_b - d_n\|_W^2 \quad\text{s.t.}\quad a_{nj} u_b \le b_{nj}\ (j < r),\qquad
    u_{min} - u_{c,n} \le u_b \le u_{max} - u_{c,n},

with :math:`d_n = 0` (``"min_norm"``) or :math:`d_n = u_{ref,n} - u_{c,n}` (``"reference"``),
is solved in numpy over all states together (no slack rows: a shield with ``soft`` rows is
refused).

Method
------
*One row, no limits* (the paper's law): the closed form
:math:`u_b = d - \max(0, a d - b)\,W^{-1}a^\top / (a W^{-1} a^\top)`, with the identity weight
and min-norm objective written exactly as the shield's closed form (the same floating-point
operations, so the same bits).

*Otherwise*: the :math:`K = r + {}` (finite bound sides) constraints, each equilibrated as the
shield does (a row divided by :math:`\max(\max|a|, |b|)`, a bound side by
:math:`\max(1, |u_{lim}|)`), and a vectorised enumeration of the active sets of at most two
constraints. For a candidate set :math:`S` the equality-constrained minimiser is
:math:`u_S = d - W^{-1} G_S^\top \mu_S` with :math:`(G_S W^{-1} G_S^\top)\mu_S = G_S d - h_S`.
A candidate with :math:`\mu_S \ge 0` gives a dual-feasible point whose dual value is
:math:`\|u_S - d\|_W^2`; by weak duality none exceeds the optimum, which one of them attains
(when the optimum has at most two linearly independent active constraints), so the answer
is the dual-feasible candidate of largest :math:`\|u_S - d\|_W^2`, found by one ``argmax``
without testing every candidate for primal feasibility.

Certificate
-----------
Every answer of the enumeration is then checked, state by state in arrays, exactly as the
shield checks a backend's answer, at ``10 * tolerance``: primal feasibility (equilibrated row
residuals, bound residuals relative to :math:`\max(1, |u_{lim}|)`), stationarity
:math:`\|g + G^\top\lambda\|_\infty \le \text{tol}\cdot g_{scale}` with
:math:`g = 2W(u_b - d)`, :math:`g_{scale} = \max(1, \max_i |g_i| + |q_i|)`, the multipliers'
sign :math:`\lambda \ge -\text{tol}\cdot g_{scale}`, and complementarity (a constraint with
:math:`\lambda > 0` holds with equality to tol). A state the certificate does not accept
(its optimum needs three or more active constraints, ill-conditioned pairs, an infeasible
problem, a zero row) is solved by the single-step :class:`~hcbf_qp.shield.Shield` (its
backend, its certificate, its status). So every state's status means what a single step's
status means.

Statuses
--------
One :class:`~hcbf_qp.qp.Status` per state: ``OPTIMAL`` (certified here, or by the single
step), or the single step's verdict (``OPTIMAL_INACCURATE``, ``RELAXED``, ``FALLBACK``); a
state whose single step raised :class:`~hcbf_qp.errors.InfeasibleError` or
:class:`~hcbf_qp.errors.SolverError` is reported ``INFEASIBLE`` (or the error's status) with
``u_b = 0`` and the message in :attr:`BatchSolution.messages`: check
:attr:`BatchSolution.ok` before applying ``u_b``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import (
    InvalidInputError,
    NonFiniteInputError,
    ShapeError,
    SolverError,
    UnsupportedProblemError,
)
from .qp import Status

__all__ = ["STATUSES", "BatchShield", "BatchSolution", "solve_batch"]

STATUSES: tuple[Status, ...] = tuple(Status)
"""The order of the codes in :attr:`BatchSolution.code` (``STATUSES[code]`` is the status)."""
_CODE = {s: np.int8(k) for k, s in enumerate(STATUSES)}
_OPTIMAL = _CODE[Status.OPTIMAL]
_CHUNK2 = 2048  # states per block of the pair stage
_CHUNK = 4096  # states per vectorised block (the temporaries stay in cache)
_PAIR_DET = 1e-10  # a pair whose Gram determinant is below this (relative) is treated as parallel


class BatchSolution:
    r"""The answers of :func:`solve_batch` / :meth:`BatchShield.step` for N states.

    Parameters
    ----------
    u_b : ndarray, shape (N, m)
        Stored as the attribute of the same name.
    code : ndarray of int8, shape (N,)
        Status codes (indices into :data:`STATUSES`).
    batched : ndarray of bool, shape (N,)
        True where the vectorised path answered (and certified) the state.
    active : ndarray of bool, shape (N, K)
        Stored as the attribute of the same name.
    constraint_names : tuple of str
        The K constraint names (rows, then ``u_min[k]`` / ``u_max[k]``).
    messages : dict of int to str
        Messages of the states the single step answered with a message.

    Attributes
    ----------
    u_b : ndarray, shape (N, m)
        The corrections (0 where the state has no answer: see ``ok``).
    code : ndarray of int8, shape (N,)
        ``STATUSES[code[n]]`` is state n's :class:`~hcbf_qp.qp.Status`.
    batched : ndarray of bool, shape (N,)
        The state was answered by the vectorised path (else by the single step).
    active : ndarray of bool, shape (N, K)
        Constraints holding with equality (to the tolerance), in ``constraint_names`` order.
        For states the single step answered, from its ``Solution.active_rows``.
    constraint_names : tuple of str
    messages : dict of int to str
    """

    __slots__ = ("active", "batched", "code", "constraint_names", "messages", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        code: np.ndarray,
        batched: np.ndarray,
        active: np.ndarray,
        constraint_names: tuple[str, ...],
        messages: dict[int, str],
    ) -> None:
        self.u_b = u_b
        self.code = code
        self.batched = batched
        self.active = active
        self.constraint_names = constraint_names
        self.messages = messages

    def __len__(self) -> int:
        return int(self.code.shape[0])

    @property
    def status(self) -> np.ndarray:
        """The per-state :class:`~hcbf_qp.qp.Status` (an object array, shape (N,))."""
        return np.array(STATUSES, dtype=object)[self.code]

    @property
    def ok(self) -> np.ndarray:
        """Where the state has an answer to apply (``OPTIMAL``, ``RELAXED`` or ``FALLBACK``)."""
        good = [_CODE[Status.OPTIMAL], _CODE[Status.RELAXED], _CODE[Status.FALLBACK]]
        return np.isin(self.code, good)

    def counts(self) -> dict[str, int]:
        """How many states have each status (statuses that occur), and how many were batched."""
        vals, cnt = np.unique(self.code, return_counts=True)
        out = {STATUSES[int(v)].value: int(c) for v, c in zip(vals, cnt)}
        out["batched"] = int(self.batched.sum())
        return out

    def u(self, u_c: Any) -> np.ndarray:
        """The applied inputs :math:`u_c + u_b` for the nominal inputs ``u_c`` (shape (N, m))."""
        return np.asarray(u_c, dtype=float) + self.u_b

    def __repr__(self) -> str:
        return f"BatchSolution(N={len(self)}, counts={self.counts()!r})"


# ---------------------------------------------------------------------------
# argument checks
# ---------------------------------------------------------------------------


def _real(name: str, value: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, value, expected) from exc
    if arr.ndim != len(shape) or any(s is not None and s != k for s, k in zip(shape, arr.shape)):
        raise ShapeError(name, value, expected, f"got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).sum())
        raise NonFiniteInputError(name, value, "finite values", f"{bad} not finite")
    return arr


def _limits(input_limits: Any, m: int) -> tuple[np.ndarray, np.ndarray] | None:
    from .shield import InputLimits

    if input_limits is None:
        return None
    if isinstance(input_limits, InputLimits):
        lim = InputLimits.make(input_limits.lower, input_limits.upper, m)
    else:
        try:
            lo, hi = input_limits
        except (TypeError, ValueError) as exc:
            raise ShapeError("input_limits", input_limits, "an InputLimits or a pair (lower, upper)") from exc
        lim = InputLimits.make(lo, hi, m)
    lo_a, hi_a = np.array(lim.lower), np.array(lim.upper)
    if np.all(np.isinf(lo_a)) and np.all(np.isinf(hi_a)):
        return None
    return lo_a, hi_a


def _weight(weight: Any, m: int) -> np.ndarray:
    if weight is None:
        return np.eye(m)
    W = np.asarray(weight, dtype=float)
    if W.ndim == 0:
        W = np.full(m, float(W))
    if W.ndim == 1:
        if W.shape != (m,) or not np.all(W > 0) or not np.isfinite(W).all():
            raise InvalidInputError(
                "weight", weight, f"a positive scalar, {m} positive values or an SPD matrix"
            )
        return np.diag(W)
    if W.shape != (m, m) or not np.isfinite(W).all() or not np.allclose(W, W.T):
        raise InvalidInputError("weight", weight, f"a symmetric positive definite ({m}, {m}) matrix")
    try:
        np.linalg.cholesky(W)
    except np.linalg.LinAlgError as exc:
        raise InvalidInputError("weight", weight, "a positive definite matrix") from exc
    return W


# ---------------------------------------------------------------------------
# the vectorised solve
# ---------------------------------------------------------------------------


def _closed_form(
    a: np.ndarray, b: np.ndarray, d: np.ndarray | None, W: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row, no limits: ``(u_b (N, m), answered (N,), active (N,))``, the shield's closed form.

    With the identity weight and no reference: ``u_b = (b / a.a) a`` where ``b < 0`` (the
    shield's own operations: ``aa`` summed from 0 in axis order, ``c = b / aa``, ``c * a_k``).
    """
    N, m = a.shape
    if d is None and np.array_equal(W, np.eye(m)):
        ub = np.empty((N, m))
        ok = np.empty(N, dtype=bool)
        act = b <= 0.0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for s0 in range(0, N, 8 * _CHUNK):  # blocks that stay in cache
                s1 = min(N, s0 + 8 * _CHUNK)
                ab, bb = a[s0:s1], b[s0:s1]
                aa = ab[:, 0] * ab[:, 0]
                for k in range(1, m):
                    aa += ab[:, k] * ab[:, k]
                neg = bb < 0.0
                c = np.zeros(s1 - s0)
                np.divide(bb, aa, out=c, where=neg)
                u = ub[s0:s1]
                np.multiply(c[:, None], ab, out=u)
                good = np.isfinite(u.sum(axis=1)) & (~neg | (aa > 0.0))
                ok[s0:s1] = good
        bad = ~ok
        if bad.any():
            ub[bad] = 0.0
        return ub, ok, act & ok
    Winv = np.linalg.inv(W)
    dd = np.zeros((N, m)) if d is None else d
    wa = a @ Winv.T
    awa = np.einsum("nk,nk->n", a, wa)
    viol = np.einsum("nk,nk->n", a, dd) - b
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c = np.where(viol > 0.0, viol / np.where(awa > 0.0, awa, 1.0), 0.0)
        ub = dd - c[:, None] * wa
    ok = ((viol <= 0.0) | (awa > 0.0)) & np.isfinite(ub).all(axis=1)
    ub[~ok] = 0.0
    return ub, ok, (viol >= 0.0) & ok


def _certify(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray,
    ia: np.ndarray, ib: np.ndarray | None, ma: np.ndarray, mb: np.ndarray | None, tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate ``u = d - W^{-1}(G_ia^T ma + G_ib^T mb)`` and its KKT certificate.

    ``ib`` / ``mb`` None: a candidate of at most one constraint.

    The shield's check of a backend answer, in arrays: primal feasibility of every
    (equilibrated) constraint to ``tol``; stationarity ``|g + G^T lambda| <= tol * gscale`` with
    ``g = 2 W (u - d)``, ``lambda = 2 mu``, ``gscale = max(1, max_i |g_i| + |q_i|)``; the
    multipliers' sign; complementarity (a positive multiplier's constraint holds to ``tol``).
    Returns ``(u (m, n), certified (n,), resid (K, n))``.
    """
    K1, m, n = G.shape
    K = K1 - 1
    cols = np.arange(n)
    two = ib is not None
    Ga = np.array([G[ia, k, cols] for k in range(m)])  # (m, n), contiguous
    Gb = np.array([G[ib, k, cols] for k in range(m)]) if two else None
    if WG is G:
        Wa, Wb = Ga, Gb
    else:
        Wa = np.array([WG[ia, k, cols] for k in range(m)])
        Wb = np.array([WG[ib, k, cols] for k in range(m)]) if two else None
    corr = Wa * ma
    if ib is not None and Wb is not None and mb is not None:
        corr += Wb * mb
    u = d - corr
    resid = G[:K, 0] * u[0] - h[:K]  # equilibrated residuals (K, n)
    for k in range(1, m):
        resid += G[:K, k] * u[k]
    rr = np.vstack([resid, np.zeros((1, n))])  # slot K: the zero constraint
    la = 2.0 * ma
    comp = np.where(la > 0.0, np.abs(rr[ia, cols]), 0.0)
    lam_min = la
    q = -2.0 * (W @ d)
    g = 2.0 * (W @ u) + q
    g_st = g + Ga * la
    if ib is not None and Gb is not None and mb is not None:
        lb = 2.0 * mb
        comp = np.maximum(comp, np.where(lb > 0.0, np.abs(rr[ib, cols]), 0.0))
        lam_min = np.minimum(la, lb)
        g_st += Gb * lb
    gscale = np.maximum(1.0, (np.abs(g) + np.abs(q)).max(axis=0))
    st = np.abs(g_st).max(axis=0)
    cert = (
        (resid.max(axis=0) <= tol)
        & (st <= tol * gscale)
        & (lam_min >= -tol * gscale)
        & (comp <= tol)
        & np.isfinite(u.sum(axis=0))
    )
    return u, cert, resid


def _stage1(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray, tol: float
) -> tuple[np.ndarray, ...]:
    r"""The best of the empty set and the singletons, certified.

    ``G`` (K + 1, m, n) and ``h`` (K + 1, n): equilibrated constraints ``G_j u <= h_j``, the
    last one all zero (the "no constraint" slot); ``d`` (m, n); ``WG`` the columns
    :math:`W^{-1} G_j^\top`. A singleton's multiplier is ``mu = v / M_ii`` (``v = G d - h``)
    and its dual value ``v^2 / M_ii``, dual feasible where ``v > 0``; an optimum with one
    active constraint is the singleton of largest dual value.
    Returns ``(u, certified, resid, best, v, diag, f1, mu1, ia, ma)`` (the chosen slot and
    multiplier last).
    """
    K1, m, n = G.shape
    K = K1 - 1
    v = G[:, 0] * d[0] - h  # G d - h, (K + 1, n)
    for k in range(1, m):
        v += G[:, k] * d[k]
    diag = G[:K, 0] * WG[:K, 0]
    for k in range(1, m):
        diag += G[:K, k] * WG[:K, k]
    best = np.zeros(n)
    ia = np.full(n, K, dtype=np.intp)
    ma = np.zeros(n)
    mu1 = v[:K] / diag
    f1 = mu1 * v[:K]
    f1[~((diag > 0.0) & (v[:K] > 0.0))] = -np.inf
    for i in range(K):
        take = f1[i] > best
        np.copyto(best, f1[i], where=take)
        ia[take] = i
        np.copyto(ma, mu1[i], where=take)
    u, cert, resid = _certify(G, h, d, W, WG, ia, None, ma, None, tol)
    return u, cert, resid, best, v, diag, f1, mu1, ia, ma


def _stage15(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray, tol: float,
    best1: np.ndarray, v: np.ndarray, diag: np.ndarray, ia1: np.ndarray, ma1: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs that contain the stage-1 choice, against it, certified: ``(u, certified, resid)``.

    The optimal pair usually contains the best singleton's constraint; when it does, it is
    the best dual-feasible of these ``K - 1`` pairs, and the certificate accepts it (else the
    state goes on to every pair, :func:`_stage2`).
    """
    K1, m, n = G.shape
    K = K1 - 1
    cols = np.arange(n)
    i = np.minimum(ia1, K - 1)  # slot K (the empty set) never reaches here with a pair to try
    Mii = diag[i, cols]
    vi = v[i, cols]
    Mij = G[:K, 0] * WG[i, 0, cols]
    for k in range(1, m):
        Mij += G[:K, k] * WG[i, k, cols]
    Mjj, vj = diag, v[:K]
    det = Mii * Mjj - Mij * Mij
    MUI = (Mjj * vi - Mij * vj) / det
    MUJ = (Mii * vj - Mij * vi) / det
    f2 = MUI * vi
    f2 += MUJ * vj
    ok = np.minimum(MUI, MUJ) >= 0.0
    ok &= det > _PAIR_DET * Mii * Mjj
    ok &= np.arange(K)[:, None] != i
    score = np.vstack([np.where(ok, f2, -np.inf), best1[None, :]])
    score[np.isnan(score)] = -np.inf
    pick = np.ascontiguousarray(score.T).argmax(axis=1)
    two = pick < K
    jj = np.where(two, pick, 0)
    ib = np.where(two, jj, K)
    ma = np.where(two, MUI[jj, cols], ma1)
    mb = np.where(two, MUJ[jj, cols], 0.0)
    ia = np.where(two, i, ia1)
    return _certify(G, h, d, W, WG, ia, ib, ma, mb, tol)


def _stage2(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray, tol: float,
    best1: np.ndarray, v: np.ndarray, diag: np.ndarray, f1: np.ndarray, mu1: np.ndarray,
    pairs: list[tuple[int, int, bool]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Every pair of constraints against the stage-1 best, certified: ``(u, certified, resid)``.

    A pair solves :math:`(M_{SS})\mu = v_S` by Cramer's rule, dual feasible where both
    multipliers are ``>= 0``; ``pairs`` lists ``(i, j, orthogonal)`` (``orthogonal``: two
    bounds on different axes under a diagonal weight, :math:`M_{ij} = 0`; informational).
    """
    K1, m, n = G.shape
    K = K1 - 1
    P = len(pairs)
    I = np.array([q[0] for q in pairs], dtype=np.intp)
    J = np.array([q[1] for q in pairs], dtype=np.intp)
    score = np.empty((P + 1, n))
    score[P] = best1
    # every pair at once, (P, n) arrays
    Mii, Mjj, vi, vj = diag[I], diag[J], v[I], v[J]
    Mij = G[J, 0] * WG[I, 0]
    for k in range(1, m):
        Mij += G[J, k] * WG[I, k]
    det = Mii * Mjj - Mij * Mij
    MUI = (Mjj * vi - Mij * vj) / det
    MUJ = (Mii * vj - Mij * vi) / det
    f2 = MUI * vi
    f2 += MUJ * vj
    ok = np.minimum(MUI, MUJ) >= 0.0
    ok &= det > _PAIR_DET * Mii * Mjj
    np.copyto(score[:P], np.where(ok, f2, -np.inf))
    score[np.isnan(score)] = -np.inf
    pick = np.ascontiguousarray(score.T).argmax(axis=1)
    cols = np.arange(n)
    two = pick < P
    pp = np.where(two, pick, 0)
    # the stage-1 choice where no pair beats it: recompute the best singleton
    s1 = np.vstack([np.zeros((1, n)), f1]).argmax(axis=0)  # 0: the empty set
    ia1 = np.where(s1 > 0, s1 - 1, K)
    ma1 = np.where(s1 > 0, mu1[np.maximum(s1 - 1, 0), cols], 0.0)
    ia = np.where(two, I[pp], ia1)
    ib = np.where(two, J[pp], K)
    ma = np.where(two, MUI[pp, cols], ma1)
    mb = np.where(two, MUJ[pp, cols], 0.0)
    return _certify(G, h, d, W, WG, ia, ib, ma, mb, tol)


def _pairs(kinds: list[tuple[int, float] | None], diagonal: bool) -> list[tuple[int, int, bool]]:
    """The constraint pairs worth trying: ``(i, j, orthogonal)``; two sides of one axis never."""
    out = []
    K = len(kinds)
    for i in range(K):
        for j in range(i + 1, K):
            ki, kj = kinds[i], kinds[j]
            if ki is not None and kj is not None:
                if ki[0] == kj[0]:
                    continue  # both sides of one axis: parallel
                out.append((i, j, diagonal))
            else:
                out.append((i, j, False))
    return out


class _Problem:
    """Validated arrays of a batch: rows, limits, objective; and the single-step fallback."""

    def __init__(
        self,
        A: np.ndarray,
        b: np.ndarray,
        u_c: np.ndarray,
        limits: tuple[np.ndarray, np.ndarray] | None,
        W: np.ndarray,
        d: np.ndarray | None,
        row_names: tuple[str, ...],
    ) -> None:
        self.A, self.b, self.u_c, self.limits, self.W, self.d = A, b, u_c, limits, W, d
        self.N, self.r, self.m = A.shape
        names = list(row_names)
        sides: list[tuple[int, float, float]] = []  # (axis, sign, limit)
        if limits is not None:
            lo, hi = limits
            for k in range(self.m):
                if lo[k] > -np.inf:
                    sides.append((k, -1.0, float(lo[k])))
                    names.append(f"u_min[{k}]")
                if hi[k] < np.inf:
                    sides.append((k, 1.0, float(hi[k])))
                    names.append(f"u_max[{k}]")
        self.sides = sides
        self.names = tuple(names)

    def solve(self, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""``(u_b (N, m), certified (N,), active (N, K), infeasible (N,))`` of the vectorised path.

        ``infeasible`` marks states with a certificate of infeasibility: a row that no input
        within the limits satisfies, :math:`\sum_k \min(a_k l_k, a_k u_k) > b` (by more than
        the tolerance, equilibrated).
        """
        N, r, m = self.A.shape
        if r == 1 and self.limits is None:
            ub, ok, act = _closed_form(self.A[:, 0, :], self.b[:, 0], self.d, self.W)
            return ub, ok, act[:, None], np.zeros(N, dtype=bool)
        K = len(self.names)
        Winv = np.linalg.inv(self.W)
        ident = bool(np.array_equal(self.W, np.eye(m)))
        diagonal = bool(np.all(self.W == np.diag(np.diag(self.W))))
        kinds: list[tuple[int, float] | None] = [None] * r + [(k, sg) for k, sg, _ in self.sides]
        pairs = _pairs(kinds, diagonal) if m >= 2 else []
        u_out = np.zeros((m, N))
        cert_out = np.zeros(N, dtype=bool)
        act_out = np.zeros((K, N), dtype=bool)
        inf_out = np.zeros(N, dtype=bool)
        rest: list[tuple[np.ndarray, ...]] = []
        # constraint-major layout, once: rows (r, m, N) equilibrated, right-hand sides (r, N)
        At = self.A.transpose(1, 2, 0).copy()  # copies: scaled in place below
        bt = self.b.T.copy()
        sc = np.abs(bt)
        for k in range(m):
            np.maximum(sc, np.abs(At[:, k]), out=sc)
        sc[sc == 0.0] = 1.0
        At /= sc[:, None, :]
        bt /= sc
        uct = np.ascontiguousarray(self.u_c.T)
        dt = None if self.d is None else np.ascontiguousarray(self.d.T)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for s0 in range(0, N, _CHUNK):
                s1 = min(N, s0 + _CHUNK)
                n = s1 - s0
                G = np.zeros((K + 1, m, n))
                h = np.zeros((K + 1, n))
                G[:r] = At[:, :, s0:s1]
                h[:r] = bt[:, s0:s1]
                for j, (k, sign, lim) in enumerate(self.sides, start=r):
                    s = max(1.0, abs(lim))
                    G[j, k] = sign / s
                    h[j] = sign * (lim - uct[k, s0:s1]) / s
                d = np.zeros((m, n)) if dt is None else dt[:, s0:s1]
                WG = G if ident else np.einsum("ik,jkn->jin", Winv, G)
                u, cert, resid, best, v, diag, f1, mu1, ia1, ma1 = _stage1(G, h, d, self.W, WG, tol)
                u_out[:, s0:s1] = u
                cert_out[s0:s1] = cert
                act_out[:, s0:s1] = resid >= -tol
                if not cert.all() and pairs:
                    keep = np.flatnonzero(~cert & (ia1 < K))
                    if keep.size:  # the pairs with the stage-1 constraint, on the states left
                        u15, c15, r15 = _stage15(
                            G[:, :, keep], h[:, keep], d[:, keep], self.W, WG[:, :, keep], tol,
                            best[keep], v[:, keep], diag[:, keep], ia1[keep], ma1[keep],
                        )
                        u_out[:, s0 + keep] = u15
                        cert[keep] = c15
                        cert_out[s0 + keep] = c15
                        act_out[:, s0 + keep] = r15 >= -tol
                    keep = np.flatnonzero(~cert)
                if not cert.all() and pairs:
                    rest.append((s0 + keep, G[:, :, keep], h[:, keep], d[:, keep], WG[:, :, keep],
                                 best[keep], v[:, keep], diag[:, keep], f1[:, keep], mu1[:, keep]))
            if rest:  # stage 2 on every state stage 1 did not settle, in large blocks
                parts = [np.concatenate(x, axis=-1) for x in zip(*rest)]
                idx_all = parts[0]
                for q0 in range(0, idx_all.size, _CHUNK2):
                    sl = slice(q0, q0 + _CHUNK2)
                    G, h, d, WG, best, v, diag, f1, mu1 = (x[..., sl] for x in parts[1:])
                    u, cert, resid = _stage2(G, h, d, self.W, WG, tol, best, v, diag, f1, mu1, pairs)
                    ii = idx_all[sl]
                    u_out[:, ii] = u
                    cert_out[ii] = cert
                    act_out[:, ii] = resid >= -tol
            bad = np.flatnonzero(~cert_out)
            if bad.size and self.limits is not None:
                A, b = self.A[bad], self.b[bad]
                sc = np.maximum(np.abs(A).max(axis=2), np.abs(b))
                sc[sc == 0.0] = 1.0
                inf_out[bad] = self._box_conflict(A / sc[:, :, None], b / sc, self.u_c[bad], tol)
        return np.ascontiguousarray(u_out.T), cert_out, np.ascontiguousarray(act_out.T), inf_out

    def _box_conflict(self, A: np.ndarray, b: np.ndarray, uc: np.ndarray, tol: float) -> np.ndarray:
        """States where some (equilibrated) row has ``min over the box of a u_b > b + tol``."""
        assert self.limits is not None
        lo = self.limits[0][None, None, :] - uc[:, None, :]
        hi = self.limits[1][None, None, :] - uc[:, None, :]
        with np.errstate(invalid="ignore"):
            lo_t = np.where(A == 0.0, 0.0, A * lo)
            hi_t = np.where(A == 0.0, 0.0, A * hi)
            low = np.minimum(lo_t, hi_t).sum(axis=2)  # (n, r); -inf where unbounded
        return (low > b + tol).any(axis=1)


def _finish(prob: _Problem, tol: float, single: Any, infeasible_here: bool) -> BatchSolution:
    """Solve, certify, and send the states the certificate refused to ``single(n)`` (a Solution).

    With ``infeasible_here`` (the single step would raise), a state with a certificate of
    infeasibility is reported ``INFEASIBLE`` without the single step.
    """
    ub, cert, act, infeas = prob.solve(tol)
    code = np.full(prob.N, _OPTIMAL, dtype=np.int8)
    messages: dict[int, str] = {}
    index = {nm: j for j, nm in enumerate(prob.names)}
    if infeasible_here and infeas.any():
        ub[infeas] = 0.0
        act[infeas] = False
        code[infeas] = _CODE[Status.INFEASIBLE]
        for n in np.flatnonzero(infeas).tolist():
            messages[n] = "a row conflicts with the input limits (no input within them satisfies it)"
    for n in np.flatnonzero(~cert & ~(infeas & infeasible_here)).tolist():
        act[n] = False
        try:
            sol = single(n)
        except SolverError as exc:  # InfeasibleError included: a status per state
            ub[n] = 0.0
            st = exc.status if isinstance(exc.status, Status) else Status.INFEASIBLE
            code[n] = _CODE[st]
            messages[n] = str(exc)
            continue
        ub[n] = sol.u_b
        code[n] = _CODE[sol.status]
        for nm in sol.active_rows:
            if nm in index:
                act[n, index[nm]] = True
        if sol.message:
            messages[n] = sol.message
    return BatchSolution(ub, code, cert, act, prob.names, messages)


# ---------------------------------------------------------------------------
# raw arrays
# ---------------------------------------------------------------------------


class _RawRows:
    """A row source whose rows are its parameters (the single-step fallback of raw arrays)."""

    n = None

    def __init__(self, r: int, m: int) -> None:
        self.name = "row"
        self.m = m
        self.n_rows = r
        self.parameters = {"A": r * m, "b": r}
        self.rate_names: tuple[str, ...] = ()

    def row_values(
        self, x: Any, u_c: Any, params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        A, b = params["A"], params["b"]
        return [(A[j].tolist(), float(b[j])) for j in range(self.n_rows)]

    def rows(self, x: Any, u_c: Any, params: Mapping[str, Any], rates: Mapping[str, Any]) -> list[Any]:
        raise NotImplementedError  # pragma: no cover - the shield calls row_values


def solve_batch(
    A: Any,
    b: Any,
    *,
    u_c: Any = None,
    input_limits: Any = None,
    weight: Any = None,
    u_ref: Any = None,
    tolerance: float = 1e-12,
    backend: str = "auto",
) -> BatchSolution:
    r"""Solve the shield's QP for N states given as raw rows.

    Parameters
    ----------
    A : array_like, shape (N, r, m) or (N, m)
        Row normals :math:`a_{nj}` of the rows :math:`a_{nj} u_b \le b_{nj}` (``(N, m)``: one row).
    b : array_like, shape (N, r) or (N,)
        Right-hand sides.
    u_c : array_like, shape (N, m), optional
        Nominal inputs (for the limits and the reference objective); default 0.
    input_limits : InputLimits or (lower, upper), optional
        Limits on the applied input :math:`u_c + u_b`, shared by every state (as the shield's).
    weight : float, array_like (m,) or (m, m), optional
        :math:`W` (default the identity).
    u_ref : array_like, shape (N, m), optional
        Reference inputs: the objective :math:`\|u_c + u_b - u_{ref}\|_W^2` (default
        :math:`\|u_b\|_W^2`).
    tolerance : float
        The stated tolerance of the vectorised path; its certificate accepts at ``10 *
        tolerance`` (the shield's rule). Default 1e-12, the closed form's.
    backend : str
        The single-step shield's backend for the states the certificate refuses.

    Returns
    -------
    BatchSolution

    Raises
    ------
    InvalidInputError
        Shapes, non-finite values, bad limits or weight (before any work).
    """
    Aa = np.asarray(A, dtype=float) if not isinstance(A, (str, bytes)) else None
    if Aa is None or Aa.ndim not in (2, 3):
        raise ShapeError("A", A, "an array of shape (N, r, m) or (N, m)")
    if Aa.ndim == 2:
        Aa = Aa[:, None, :]
    N, r, m = Aa.shape
    if N == 0 or r == 0 or m == 0:
        raise ShapeError("A", A, "at least one state, one row and one input", f"got shape {Aa.shape}")
    Aa = _real("A", Aa, (N, r, m), "finite values of shape (N, r, m)")
    bb = np.asarray(b, dtype=float)
    if bb.ndim == 1 and r == 1:
        bb = bb[:, None]
    bb = _real("b", bb, (N, r), f"shape ({N}, {r}) (or ({N},) for one row)")
    uc = np.zeros((N, m)) if u_c is None else _real("u_c", u_c, (N, m), f"shape ({N}, {m})")
    W = _weight(weight, m)
    lim = _limits(input_limits, m)
    d = None if u_ref is None else _real("u_ref", u_ref, (N, m), f"shape ({N}, {m})") - uc
    tol = _tolerance(tolerance)
    prob = _Problem(Aa, bb, uc, lim, W, d, ("row",) if r == 1 else tuple(f"row[{j}]" for j in range(r)))
    shield: Any = None

    def single(n: int) -> Any:
        nonlocal shield
        if shield is None:
            from .shield import Shield

            shield = Shield(
                _RawRows(r, m),
                weight=W,
                input_limits=None if lim is None else (lim[0], lim[1]),
                objective="min_norm" if d is None else "reference",
                backend=backend,
            )
        params = {"A": Aa[n], "b": bb[n]}
        uref = None if u_ref is None else (d[n] + uc[n]).tolist()  # type: ignore[index]
        return shield.step([0.0], uc[n].tolist(), params, {}, u_ref=uref)

    return _finish(prob, tol, single, True)


def _tolerance(tolerance: Any) -> float:
    from ._validate import as_float

    return 10.0 * as_float("tolerance", tolerance, positive=True)


# ---------------------------------------------------------------------------
# a shield's row sources
# ---------------------------------------------------------------------------


def _per_state(value: Any, n: int, N: int, dim: int) -> Any:
    """State n's value of a batched parameter (``(N, dim)``, ``(N,)`` for dim 1) or the shared one."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N and N != 1):
        row = arr[n]
        return float(row) if row.ndim == 0 else row.tolist()
    if arr.ndim == 0:
        return float(arr)
    return arr.tolist()


class _Shared:
    """A parameter value shared by every state (what :func:`_per_state` returns for any n)."""

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value


def _per_state_all(value: Any, N: int, dim: int) -> list[Any] | _Shared:
    """``[_per_state(value, n, N, dim) for n in range(N)]`` in one conversion, or the shared value."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N and N != 1):
        if arr.shape[0] != N:
            return [_per_state(value, n, N, dim) for n in range(N)]  # its own error, as before
        return arr.tolist()  # rows as lists, or floats for a (N,) array: as _per_state's
    return _Shared(float(arr) if arr.ndim == 0 else arr.tolist())


class BatchShield:
    r"""A :class:`~hcbf_qp.shield.Shield` applied to N states at once.

    Parameters
    ----------
    shield : Shield
        The single-step shield: its rows, weight, limits, objective and tolerance define the
        batch's QP and certificate, and it answers the states the batch's certificate refuses.
        A shield with ``soft`` rows is refused.

    Notes
    -----
    Rows of :class:`~hcbf_qp.barrier.ZeroingBarrier` and
    :class:`~hcbf_qp.barrier.GrowthBarrier` sources come from
    :meth:`~hcbf_qp.barrier.SymbolicBarrier.batch` (one mapped CasADi call); other sources
    (e.g. :class:`~hcbf_qp.region.RegionLaw`) are evaluated state by state with their
    ``row_values``.
    """

    def __init__(self, shield: Any) -> None:
        from .shield import Shield

        if not isinstance(shield, Shield):
            raise ShapeError("shield", shield, "a hcbf_qp.shield.Shield")
        if shield.soft:
            raise UnsupportedProblemError("shield", shield, "a shield without soft rows for the batch")
        self.shield = shield
        lim = shield.limits
        self._limits = None if lim is None else (np.array(lim.lower), np.array(lim.upper))
        self._tol = 10.0 * max(shield.tolerance, 1e-12)

    def _source_rows(
        self, src: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any]
    ) -> tuple[np.ndarray, np.ndarray]:
        from .barrier import GrowthBarrier, ZeroingBarrier

        N, m = UC.shape
        if isinstance(src, (ZeroingBarrier, GrowthBarrier)):
            ev = src.barrier.batch(X, p, rt)
            lg = ev.LgB
            dot = np.zeros(N)
            for k in range(m):
                dot += lg[:, k] * UC[:, k]
            if isinstance(src, ZeroingBarrier):
                bz = ev.LfB + dot + ev.dB_dt + src.gamma * ev.B
                return -lg[:, None, :], bz[:, None]
            if (ev.B < 0.0).any():
                from .errors import NotACBFError

                k = int(np.flatnonzero(ev.B < 0.0)[0])
                raise NotACBFError(
                    f"row {src.name!r}: B < 0 at state {k}; Definition 1 needs a non-negative B"
                )
            Ival = ev.LfB + ev.dB_dt
            for k in range(m):
                Ival = Ival + lg[:, k] * UC[:, k]
            bg = (src.K * ev.B + src.C) - Ival
            return lg[:, None, :].copy(), bg[:, None]
        c = int(getattr(src, "n_rows", 1))
        A = np.empty((N, c, m))
        b = np.empty((N, c))
        dims = dict(src.parameters)
        rdims = {k: dims.get(k, 1) for k in (getattr(src, "rate_names", None) or dims)}
        fast = getattr(src, "row_values", None)
        # each value split per state once (a list of N, or the shared value): the same values as
        # _per_state(v, n, ...) gives, without converting per state
        pcols = {k: _per_state_all(v, N, dims.get(k, 1)) for k, v in p.items()}
        rcols = {k: _per_state_all(v, N, rdims.get(k, 1)) for k, v in rt.items()}
        xs, us = X.tolist(), UC.tolist()
        for n in range(N):
            pn = {k: (v[n] if isinstance(v, list) else v.value) for k, v in pcols.items()}
            rn = {k: (v[n] if isinstance(v, list) else v.value) for k, v in rcols.items()}
            xl, ul = xs[n], us[n]
            vals = fast(xl, ul, pn, rn) if fast is not None else [
                (row.a.tolist(), float(row.b)) for row in src.rows(xl, ul, pn, rn)
            ]
            for j, (a, bj) in enumerate(vals):
                A[n, j] = a
                b[n, j] = bj
        return A, b

    def step(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
        *,
        u_ref: Any = None,
    ) -> BatchSolution:
        r"""Filter N nominal inputs.

        Parameters
        ----------
        x : array_like, shape (N, n)
            The states.
        u_c : array_like, shape (N, m)
            The nominal inputs.
        params : mapping of str to array_like
            As :meth:`Shield.step`, each value per state (shape (N, dim), or (N,) for
            dimension 1) or shared (shape (dim,) or a float).
        rates : mapping of str to array_like
            Their rates, the same shapes.
        u_ref : array_like, shape (N, m), optional
            The reference inputs (``objective="reference"`` only).

        Returns
        -------
        BatchSolution
            Row names as the shield's, then the limits' ``u_min[k]`` / ``u_max[k]``.
        """
        sh = self.shield
        X = np.asarray(x, dtype=float)
        if X.ndim != 2 or (sh.n is not None and X.shape[1] != sh.n) or X.shape[0] == 0:
            raise ShapeError("x", x, f"an array of shape (N, {sh.n})")
        N = X.shape[0]
        X = _real("x", X, (N, None), f"shape ({N}, n)")
        UC = _real("u_c", u_c, (N, sh.m), f"shape ({N}, {sh.m})")
        if sh.objective == "reference":
            if u_ref is None:
                raise InvalidInputError("u_ref", None, "the reference inputs (objective='reference')")
            UR = _real("u_ref", u_ref, (N, sh.m), f"shape ({N}, {sh.m})")
            d = UR - UC
        else:
            if u_ref is not None:
                raise InvalidInputError("u_ref", u_ref, "None (objective='min_norm' takes no reference)")
            UR = None
            d = None
        ps = sh._split("params", params, sh._param_names, sh._src_params)
        rs = sh._split("rates", rates, sh._rate_names, sh._src_rates)
        blocks = [self._source_rows(src, X, UC, p, r) for src, p, r in zip(sh.sources, ps, rs)]
        A = np.concatenate([blk[0] for blk in blocks], axis=1)
        b = np.concatenate([blk[1] for blk in blocks], axis=1)
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            from .errors import NumericalRangeError

            raise NumericalRangeError("the batch's rows", "a row is not finite")
        prob = _Problem(A, b, UC, self._limits, sh.W, d, sh.row_names)
        pm = params or {}
        rm = rates or {}
        pdims = {k: v for s in sh.sources for k, v in dict(s.parameters).items()}

        def single(n: int) -> Any:
            pn = {k: _per_state(v, n, N, pdims.get(k, 1)) for k, v in pm.items()}
            rn = {k: _per_state(v, n, N, pdims.get(k, 1)) for k, v in rm.items()}
            ur = None if UR is None else UR[n].tolist()
            return sh.step(X[n].tolist(), UC[n].tolist(), pn, rn, u_ref=ur)

        return _finish(prob, self._tol, single, self.shield.infeasible == "raise")

    def __repr__(self) -> str:
        return f"BatchShield({self.shield!r})"

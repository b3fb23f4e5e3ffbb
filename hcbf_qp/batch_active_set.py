r"""The batched shield's vectorised active-set enumeration, its certificate and its fallback.

For N states of the QP of :mod:`hcbf_qp.batch` (rows :math:`a_{nj} u_b \le b_{nj}`, input
limits, weight :math:`W`, objective :math:`\|u_b - d_n\|_W^2`) with more than one row or with
limits. (One row without limits goes to :mod:`hcbf_qp.batch_closed_form`.)

Method: the :math:`K = r + {}` (finite bound sides) constraints, each equilibrated as the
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

:func:`_finish` runs the solve and sends the refused states to the single step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .batch_closed_form import _CHUNK, _closed_form
from .batch_result import _CODE, _OPTIMAL, BatchSolution
from .errors import SolverError
from .qp import Status

__all__: list[str] = []

_CHUNK2 = 2048  # states per block of the pair stage
_PAIR_DET = 1e-10  # a pair whose Gram determinant is below this (relative) is treated as parallel


def _certify(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray,
    ia: np.ndarray, ib: np.ndarray | None, ma: np.ndarray, mb: np.ndarray | None, tol: float,
    ic: np.ndarray | None = None, mc: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate ``u = d - W^{-1}(G_ia^T ma + G_ib^T mb [+ G_ic^T mc])`` and its KKT certificate.

    ``ib`` / ``mb`` None: a candidate of at most one constraint; ``ic`` / ``mc`` a third one
    (:func:`_stage3`).

    The shield's check of a backend answer, in arrays: primal feasibility of every
    (equilibrated) constraint to ``tol``; stationarity ``|g + G^T lambda| <= tol * gscale`` with
    ``g = 2 W (u - d)``, ``lambda = 2 mu``, ``gscale = max(1, max_i |g_i| + |q_i|)``; the
    multipliers' sign; complementarity (a positive multiplier's constraint holds to ``tol``).
    Returns ``(u (m, n), certified (n,), resid (K, n))``.
    """
    K1, m, n = G.shape
    K = K1 - 1
    cols = np.arange(n)
    sets = [(ia, ma)] + ([(ib, mb)] if ib is not None and mb is not None else []) + (
        [(ic, mc)] if ic is not None and mc is not None else [])
    Gs = [np.array([G[i, k, cols] for k in range(m)]) for i, _ in sets]  # (m, n) each, contiguous
    Ws = Gs if WG is G else [np.array([WG[i, k, cols] for k in range(m)]) for i, _ in sets]
    corr = Ws[0] * ma
    for Wx, (_, mx) in zip(Ws[1:], sets[1:]):
        corr += Wx * mx
    u = d - corr
    # an active constraint along one axis (a bound side) holds with equality exactly: its
    # coordinate from the bound, not from d - W^-1 G^T mu (an l1 slack's d is -1 / (2 L1_REG),
    # and the slack computed as the difference of such terms is off by ~1e-6 where it is 0)
    for Gx, (ix, mx) in zip(Gs, sets):
        nz = Gx != 0.0
        one = (nz.sum(axis=0) == 1) & (mx > 0.0)
        if one.any():
            c1 = np.flatnonzero(one)
            ax = nz[:, c1].argmax(axis=0)
            u[ax, c1] = h[ix[c1], c1] / Gx[ax, c1]
    resid = G[:K, 0] * u[0] - h[:K]  # equilibrated residuals (K, n)
    for k in range(1, m):
        resid += G[:K, k] * u[k]
    rr = np.vstack([resid, np.zeros((1, n))])  # slot K: the zero constraint
    q = -2.0 * (W @ d)
    g = 2.0 * (W @ u) + q
    g_st = g.copy()
    comp = np.zeros(n)
    lam_min = np.full(n, np.inf)
    for Gx, (ix, mx) in zip(Gs, sets):
        lx = 2.0 * mx
        comp = np.maximum(comp, np.where(lx > 0.0, np.abs(rr[ix, cols]), 0.0))
        lam_min = np.minimum(lam_min, lx)
        g_st += Gx * lx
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


def _stage3(
    G: np.ndarray, h: np.ndarray, d: np.ndarray, W: np.ndarray, WG: np.ndarray, tol: float,
    v: np.ndarray, triples: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The best dual-feasible triple of constraints, certified: ``(u, certified, resid)``.

    For the states stages 1-2 left (an optimum with three active constraints: a soft row's
    slack makes the QP three-dimensional, e.g. the soft row, a hard row and a bound). Each
    triple ``S`` solves :math:`M_{SS}\mu = v_S` (Cramer's rule, the cofactors of the symmetric
    3 x 3 system in arrays), dual feasible where :math:`\mu \ge 0` and the system is well conditioned
    (determinant above ``_PAIR_DET`` times the product of the diagonal); the one of largest
    dual value :math:`\mu^	op v_S` is the optimum when it has three independent active
    constraints, and the certificate judges it like every other answer.
    """
    _, m, n = G.shape
    cols = np.arange(n)
    I = triples.T  # (3, T)

    def dot(a: int, c: int) -> np.ndarray:  # M_ac = G_{I[a]} . WG_{I[c]}, (T, n)
        acc = G[I[a], 0] * WG[I[c], 0]
        for k in range(1, m):
            acc += G[I[a], k] * WG[I[c], k]
        return acc

    M00, M11, M22 = dot(0, 0), dot(1, 1), dot(2, 2)
    M01, M02, M12 = dot(0, 1), dot(0, 2), dot(1, 2)  # M is symmetric (W symmetric)
    v0, v1, v2 = v[I[0]], v[I[1]], v[I[2]]
    # Cramer's rule with the cofactors of the symmetric 3 x 3 system
    C00 = M11 * M22 - M12 * M12
    C01 = M02 * M12 - M01 * M22
    C02 = M01 * M12 - M02 * M11
    C11 = M00 * M22 - M02 * M02
    C12 = M01 * M02 - M00 * M12
    C22 = M00 * M11 - M01 * M01
    det = M00 * C00 + M01 * C01 + M02 * C02
    mu0 = (C00 * v0 + C01 * v1 + C02 * v2) / det
    mu1 = (C01 * v0 + C11 * v1 + C12 * v2) / det
    mu2 = (C02 * v0 + C12 * v1 + C22 * v2) / det
    f = mu0 * v0 + mu1 * v1 + mu2 * v2
    ok = det > _PAIR_DET * (M00 * M11 * M22)
    ok &= np.minimum(np.minimum(mu0, mu1), mu2) >= 0.0
    ok &= np.isfinite(f)
    score = np.where(ok, f, -np.inf)
    pick = np.ascontiguousarray(score.T).argmax(axis=1)
    idx = triples[pick]  # (n, 3)
    mus = np.stack([mu0[pick, cols], mu1[pick, cols], mu2[pick, cols]], axis=1)
    return _certify(G, h, d, W, WG, idx[:, 0], idx[:, 1], mus[:, 0], mus[:, 1], tol, idx[:, 2], mus[:, 2])


def _triples(kinds: list[tuple[int, float] | None]) -> np.ndarray:
    """The constraint triples worth trying, ``(T, 3)``: two sides of one axis never together."""
    out = []
    K = len(kinds)
    for i in range(K):
        for j in range(i + 1, K):
            for k in range(j + 1, K):
                axes = [kk[0] for kk in (kinds[i], kinds[j], kinds[k]) if kk is not None]
                if len(set(axes)) == len(axes):
                    out.append((i, j, k))
    return np.array(out, dtype=np.intp).reshape(-1, 3)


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
    """Validated arrays of a batch: rows, limits, objective; and the single-step fallback.

    With ``n_u`` < the columns of ``A`` the last columns are slack variables
    (:class:`~hcbf_qp.batch.BatchShield` of a shield with ``soft`` rows): excluded from a row's
    equilibration scale (the slack stays in its row's units, as the shield's), each bounded
    below by 0 through ``limits``, named ``slack[<row>]`` in ``slack_names``; their bound
    sides are not reported among the active constraints (as the shield's ``active_rows``).
    """

    def __init__(
        self,
        A: np.ndarray,
        b: np.ndarray,
        u_c: np.ndarray,
        limits: tuple[np.ndarray, np.ndarray] | None,
        W: np.ndarray,
        d: np.ndarray | None,
        row_names: tuple[str, ...],
        n_u: int | None = None,
        slack_names: tuple[str, ...] = (),
    ) -> None:
        self.A, self.b, self.u_c, self.limits, self.W, self.d = A, b, u_c, limits, W, d
        self.N, self.r, self.m = A.shape
        self.m_u = self.m if n_u is None else n_u
        self.slack_names = tuple(slack_names)
        names = list(row_names)
        sides: list[tuple[int, float, float]] = []  # (axis, sign, limit)
        report = list(range(self.r))
        if limits is not None:
            lo, hi = limits
            for k in range(self.m):
                is_slack = k >= self.m_u
                if lo[k] > -np.inf:
                    sides.append((k, -1.0, float(lo[k])))
                    if not is_slack:
                        report.append(len(names))
                    names.append(f"slack[{slack_names[k - self.m_u]}] >= 0" if is_slack else f"u_min[{k}]")
                if hi[k] < np.inf:
                    sides.append((k, 1.0, float(hi[k])))
                    if not is_slack:
                        report.append(len(names))
                    names.append(f"u_max[{k}]")
        self.sides = sides
        self.all_names = tuple(names)
        """Every constraint: rows, then the bound sides (the slacks' included)."""
        self.report = np.array(report, dtype=np.intp)
        """The columns of :attr:`all_names` reported (all but the slacks' bounds)."""
        self.names = tuple(names[j] for j in report)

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
        K = len(self.all_names)
        Winv = np.linalg.inv(self.W)
        ident = bool(np.array_equal(self.W, np.eye(m)))
        diagonal = bool(np.all(self.W == np.diag(np.diag(self.W))))
        kinds: list[tuple[int, float] | None] = [None] * r + [(k, sg) for k, sg, _ in self.sides]
        pairs = _pairs(kinds, diagonal) if m >= 2 else []
        # triples where a slack makes the QP three-dimensional or more (soft rows)
        triples = _triples(kinds) if m >= 3 and self.m_u < m else None
        u_out = np.zeros((m, N))
        cert_out = np.zeros(N, dtype=bool)
        act_out = np.zeros((K, N), dtype=bool)
        inf_out = np.zeros(N, dtype=bool)
        rest: list[tuple[np.ndarray, ...]] = []
        # constraint-major layout, once: rows (r, m, N) equilibrated, right-hand sides (r, N)
        At = self.A.transpose(1, 2, 0).copy()  # copies: scaled in place below
        bt = self.b.T.copy()
        sc = np.abs(bt)
        for k in range(self.m_u):  # a slack column is not in its row's scale (the shield's rule)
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
                    left = np.flatnonzero(~cert)
                    if left.size and triples is not None and triples.size:
                        u3, c3, r3 = _stage3(G[:, :, left], h[:, left], d[:, left], self.W, WG[:, :, left],
                                             tol, v[:, left], triples)
                        jj = ii[left]
                        take = np.flatnonzero(c3)
                        u_out[:, jj[take]] = u3[:, take]
                        cert_out[jj[take]] = True
                        act_out[:, jj[take]] = r3[:, take] >= -tol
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
    v, cert, act_all, infeas = prob.solve(tol)
    mu = prob.m_u
    ub = np.ascontiguousarray(v[:, :mu])
    slack = np.ascontiguousarray(v[:, mu:]) if mu < prob.m else None
    act = act_all if prob.report.size == act_all.shape[1] else np.ascontiguousarray(act_all[:, prob.report])
    code = np.full(prob.N, _OPTIMAL, dtype=np.int8)
    messages: dict[int, str] = {}
    index = {nm: j for j, nm in enumerate(prob.names)}
    soft_names = prob.slack_names
    if infeasible_here and infeas.any():
        ub[infeas] = 0.0
        if slack is not None:
            slack[infeas] = 0.0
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
            if slack is not None:
                slack[n] = 0.0
            st = exc.status if isinstance(exc.status, Status) else Status.INFEASIBLE
            code[n] = _CODE[st]
            messages[n] = str(exc)
            continue
        ub[n] = sol.u_b
        if slack is not None:
            slack[n] = [sol.slack.get(nm, 0.0) for nm in soft_names]
        code[n] = _CODE[sol.status]
        for nm in sol.active_rows:
            if nm in index:
                act[n, index[nm]] = True
        if sol.message:
            messages[n] = sol.message
    answered = cert | (infeas & infeasible_here)  # certified optimal, or certified infeasible
    return BatchSolution(ub, code, answered, act, prob.names, messages, slack=slack, slack_names=soft_names)

r"""What every backend is handed: the problem with its never-binding rows gone, rescaled.

:func:`prepare` turns a :class:`~hcbf_qp.qp.QPProblem` into the problem a backend solves
and remembers how to map the answer back (:meth:`Prepared.unmap`):

* **Rows that never bind are dropped**: rows with ``h = +inf`` always; with ``screen``,
  also *far* rows, whose distance :math:`h_i / \|G_i\|_\infty` exceeds
  :data:`FAR_RATIO` times the problem's own length scale (the largest finite bound,
  equality distance, nearer row distance and :math:`\|q\|_\infty / \|P\|_\infty`, at least
  1). Dropping a row changes nothing when the answer of the smaller problem satisfies it
  (the smaller problem's optimum is feasible for the larger one and no worse, so it is its
  optimum); :meth:`~hcbf_qp.solvers.base.Backend.solve` checks that, and solves again with
  every finite row when it fails. Interior-point methods need many iterations to drive a
  far row's multiplier to zero (PIQP ran to its iteration limit on ``x0 <= 1e6``, Clarabel
  reported a feasible problem with a row at ``1e11`` infeasible): the screened problem
  never contains such a row. Dropped rows get multiplier 0.
* **Rows and objective are normalised**: each row of ``G`` and ``A`` whose largest entry
  lies outside :math:`[2^{-4}, 2^{4}]` is multiplied by the power of two nearest to the
  inverse of that entry (right-hand side with it), and the objective by the power of two
  nearest to :math:`1 / \max(\max|P|, \|q\|_\infty)` when that is outside the same band
  (but never so small that :math:`\max|P|` falls below :math:`2^{-30}`).
  Powers of two make the scaling exact in floating point. The minimiser is unchanged; the
  multipliers come back as :math:`z_i = s_i \hat z_i / \sigma`, :math:`y_l = t_l \hat y_l /
  \sigma`, :math:`z_{box} = \hat z_{box} / \sigma` (row scales :math:`s, t`, objective
  scale :math:`\sigma`). OSQP ran to its iteration limit on the shield's relaxed QP, whose
  l1 penalty puts ``q = 1e4`` beside ``P = 2``, and solves it at once when scaled.

A problem that needs none of this (the shield's own rows are already normalised) is
handed on as it is, at the cost of a few float comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..qp import QPProblem

__all__ = ["BAND", "FAR_RATIO", "Prepared", "prepare"]

FAR_RATIO = 1e4
"""A row is *far* when its distance exceeds this many times the problem's length scale."""

BAND = 4
"""Rows and the objective are rescaled when their magnitude is outside ``[2**-BAND, 2**BAND]``."""

_INF = math.inf
_SMALL = 64


@dataclass(frozen=True)
class Prepared:
    """A problem as handed to a backend, and how its answer maps back to the original.

    Attributes
    ----------
    problem : QPProblem
        What the backend solves (``original`` itself when nothing was changed).
    original : QPProblem
        The problem the caller asked.
    rows : ndarray of int or None
        Original index of each row of ``problem`` (None: the same rows in the same order).
    row_scale : ndarray or None
        Factor applied to each row of ``problem`` (None: 1).
    eq_scale : ndarray or None
        Factor applied to each equality row (None: 1).
    sigma : float
        Factor applied to the objective.
    far : ndarray of int or None
        Original indices of the far rows dropped (to be checked at the answer).
    """

    problem: QPProblem
    original: QPProblem
    rows: np.ndarray | None = None
    row_scale: np.ndarray | None = None
    eq_scale: np.ndarray | None = None
    sigma: float = 1.0
    far: np.ndarray | None = None

    @property
    def changed(self) -> bool:
        """Whether the backend gets another problem than the original."""
        return self.problem is not self.original

    def describe(self) -> dict[str, object]:
        """What was done, for a solution's ``extras["prepared"]``."""
        r = self.original.r
        kept = r if self.rows is None else int(self.rows.size)
        return {
            "rows_dropped": r - kept,
            "far_rows_dropped": 0 if self.far is None else int(self.far.size),
            "objective_scale": self.sigma,
            "rows_scaled": 0 if self.row_scale is None else int(np.count_nonzero(self.row_scale != 1.0)),
            "equalities_scaled": 0 if self.eq_scale is None else int(np.count_nonzero(self.eq_scale != 1.0)),
        }

    def unmap(
        self, z: np.ndarray | None, z_box: np.ndarray | None, y: np.ndarray | None
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Multipliers of the backend's problem -> multipliers of the original (see module)."""
        if not self.changed:
            return z, z_box, y
        orig = self.original
        s = self.sigma
        zo: np.ndarray | None = None
        if orig.r:
            if z is None and self.problem.r:
                zo = None
            else:
                zz = np.zeros(self.problem.r) if z is None else np.asarray(z, dtype=np.float64)
                if self.row_scale is not None:
                    zz = zz * self.row_scale
                if s != 1.0:
                    zz = zz / s
                if self.rows is None:
                    zo = zz
                else:
                    zo = np.zeros(orig.r)
                    zo[self.rows] = zz
        yo: np.ndarray | None = None
        if orig.me and y is not None:
            yo = np.asarray(y, dtype=np.float64)
            if self.eq_scale is not None:
                yo = yo * self.eq_scale
            if s != 1.0:
                yo = yo / s
        zbo = z_box
        if z_box is not None and s != 1.0:
            zbo = np.asarray(z_box, dtype=np.float64) / s
        return zo, zbo, yo

    def far_rows_hold(self, x: np.ndarray) -> bool:
        """Whether every dropped far row holds at ``x`` (``G_i x <= h_i``)."""
        if self.far is None:
            return True
        G, h = self.original.G, self.original.h
        assert G is not None and h is not None
        return bool((G[self.far] @ x <= h[self.far]).all())


def _pow2(m: float) -> float:
    """The power of two nearest to ``1 / m`` when ``m`` is outside the band, else 1."""
    if m == 0.0 or not math.isfinite(m):
        return 1.0
    e = math.log2(m)
    if -BAND <= e <= BAND:
        return 1.0
    return math.ldexp(1.0, -round(e))


def prepare(problem: QPProblem, screen: bool = True) -> Prepared:
    """The problem a backend solves, and the map back (see the module notes).

    Parameters
    ----------
    problem : QPProblem
        The caller's problem.
    screen : bool
        Drop far rows too (not only rows with ``h = +inf``).

    Returns
    -------
    Prepared
    """
    P, q, G, h, lb, ub = problem._w
    A, b = problem._e
    k = problem.k
    small = k * k <= _SMALL and (G is None or G.size <= _SMALL) and A is None
    # objective scale
    if small:
        mP = max(map(abs, P.ravel().tolist()))
        mq = max(map(abs, q.tolist()))
    else:
        mP = float(np.abs(P).max())
        mq = float(np.abs(q).max())
    sigma = _pow2(max(mP, mq))
    if sigma < 1.0 and mP > 0.0:  # never push P towards underflow: keep max|P| >= 2**-30
        sigma = max(sigma, math.ldexp(1.0, -30 - math.frexp(mP)[1]))
    rows = None
    far = None
    row_scale = None
    if G is not None and h is not None:
        if small:
            hl = h.tolist()
            norms = [max(map(abs, g)) for g in G.tolist()]
            inf_rows = _INF in hl
            scales = [_pow2(n) for n in norms]
            need_scale = any(s != 1.0 for s in scales)
            # a far row needs h_i > FAR_RATIO * norm_i; a cheap necessary test first
            maybe_far = screen and any(hi > FAR_RATIO * ni and hi < _INF for hi, ni in zip(hl, norms))
        else:
            norms_a = np.abs(G).max(axis=1)
            inf_rows = bool(np.isinf(h).any())
            scales_a = np.array([_pow2(float(n)) for n in norms_a])
            need_scale = bool((scales_a != 1.0).any())
            maybe_far = screen and bool(((h > FAR_RATIO * norms_a) & np.isfinite(h)).any())
            norms = norms_a.tolist()
            scales = scales_a.tolist()
        keep = None
        if inf_rows or maybe_far:
            hv = np.asarray(h)
            nv = np.asarray(norms)
            finite = np.isfinite(hv)
            keep_mask = finite.copy()
            if maybe_far:
                far_mask = _far_rows(problem, hv, nv, finite)
                if far_mask.any():
                    far = np.flatnonzero(far_mask)
                    keep_mask &= ~far_mask
            if not keep_mask.all():
                keep = np.flatnonzero(keep_mask)
        if keep is not None:
            rows = keep
            sc = np.asarray(scales)[keep]
            row_scale = sc if (sc != 1.0).any() else None
        elif need_scale:
            row_scale = np.asarray(scales)
    eq_scale = None
    if A is not None:
        es = np.array([_pow2(float(n)) for n in np.abs(A).max(axis=1)])
        eq_scale = es if (es != 1.0).any() else None
    if sigma == 1.0 and rows is None and row_scale is None and eq_scale is None:
        return Prepared(problem, problem)
    Pn, qn = (P, q) if sigma == 1.0 else (P * sigma, q * sigma)
    Gn = hn = None
    names = problem.row_names
    if G is not None and h is not None:
        Gn, hn = (G, h) if rows is None else (G[rows], h[rows])
        if rows is not None:
            names = tuple(problem.row_names[i] for i in rows)
        if row_scale is not None:
            Gn = Gn * row_scale[:, None]
            hn = hn * row_scale
        if Gn.shape[0] == 0:
            Gn = hn = None
            names = ()
    An, bn = A, b
    if A is not None and b is not None and eq_scale is not None:
        An = A * eq_scale[:, None]
        bn = b * eq_scale
    new = QPProblem._trusted(
        Pn if Pn is not P else P, qn if qn is not q else q, Gn, hn, lb, ub, names, problem.var_names,
        An, bn, problem.eq_names, copy=False,
    )
    if "_definite" in problem.__dict__:
        new.__dict__["_definite"] = problem.__dict__["_definite"]
    new.__dict__["_sparse"] = problem._sparse
    return Prepared(new, problem, rows, row_scale, eq_scale, sigma, far)


def _far_rows(problem: QPProblem, h: np.ndarray, norms: np.ndarray, finite: np.ndarray) -> np.ndarray:
    """Mask of the far rows (module notes): distance > FAR_RATIO * the problem's length scale."""
    P, q, _, _, lb, ub = problem._w
    A, b = problem._e
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where((norms > 0.0) & finite, h / np.where(norms > 0.0, norms, 1.0), 0.0)
    scale = 1.0
    for bound in (lb, ub):
        if bound is not None:
            fb = bound[np.isfinite(bound)]
            if fb.size:
                scale = max(scale, float(np.abs(fb).max()))
    if A is not None and b is not None:
        an = np.abs(A).max(axis=1)
        nz = an > 0.0
        if nz.any():
            scale = max(scale, float((np.abs(b[nz]) / an[nz]).max()))
    mP = float(np.abs(P).max())
    if mP > 0.0:
        scale = max(scale, float(np.abs(q).max()) / mP)
    near = np.abs(dist) <= FAR_RATIO
    if near.any():
        scale = max(scale, float(np.abs(dist[near]).max()))
    return finite & (norms > 0.0) & (dist > FAR_RATIO * scale)

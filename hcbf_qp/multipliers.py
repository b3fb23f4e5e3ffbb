r"""Recovered multipliers on an over-complete near-active set: a refit in the order of the slacks.

The certificate (:mod:`hcbf_qp.certificate`) recovers the multipliers of an answer that came
without them from every constraint whose relative slack is at most ``active_tol``
(:math:`\min(10^{-2}, \max(\sqrt{tol}, 10\,tol))`, so 3e-3 at a loose solver's 1e-5). When
those normals are linearly dependent (two parallel rows, as a region row and a zeroing row of
the same distance; a bound beside the rows that already pin the answer) the fit is not unique
and least squares returns the minimum-norm multipliers, which spread the weight over every
normal of the set, including one that is off by a relative slack :math:`s > 0`. That
multiplier :math:`z` then fails complementarity (:math:`|z| s / S > tol`) although the answer is
optimal and other multipliers prove it:

* two parallel rows :math:`a^\top u \le b_0` and :math:`a^\top u \le b_1` with
  :math:`b_1 < b_0` and :math:`b_0 - b_1 \approx 10^{-6} |b_0|`: the answer is on row 1 and its
  multiplier belongs to row 1 alone; least squares gives each row half;
* a relaxed QP whose slack :math:`\sigma \approx 10^{-3}` is within ``active_tol`` of its lower
  bound 0 while the rows and the input bound already determine every multiplier.

:func:`refit_by_slack` is the certificate's second try, only after the first fit was refused: it
fits again on the near-active constraints taken in increasing order of their slack, each prefix
that ends between two different slacks (the tightest constraint first, then the two tightest,
...), and returns the certificate of the first prefix whose multipliers pass all four checks.

Why this is sound: the certificate accepts an answer when *some* multipliers satisfy the four
KKT conditions within ``tol`` (given ones are judged by the same arithmetic); a refit changes
which witness is tried, never a check or its tolerance. An answer with no valid multipliers on
any prefix keeps the first fit's verdict and reason, so a wrong answer is refused as before
(``tests/test_multipliers.py`` injects them), and the hot path (a first fit that certifies) is
untouched.
"""

from __future__ import annotations

from typing import Any

__all__ = ["refit_by_slack"]


def refit_by_slack(
    P: list[list[float]],
    q: list[float],
    x: list[float],
    G: list[list[float]],
    h: list[float],
    A: list[list[float]],
    b: list[float],
    lb: list[float] | None,
    ub: list[float] | None,
    tol: float,
    g: list[float],
    scale0: float,
    slack: list[float],
    lo_slack: list[float],
    up_slack: list[float],
    active_tol: float,
) -> Any:
    r"""The certificate of the first slack-ordered prefix of the near-active set that passes, or None.

    Parameters
    ----------
    P, q, x, G, h, A, b, lb, ub, tol
        The QP, the answer and the tolerance, as :func:`hcbf_qp.certificate._certify_lists`
        received them (lists; ``lb``/``ub`` None for none).
    g : list of float
        The gradient :math:`P x + q`.
    scale0 : float
        The gradient's floor scale (:math:`\max(\|Px\|_\infty, \|q\|_\infty, \max|P|)`).
    slack : list of float
        Each row's relative slack (``inf`` for a dropped row).
    lo_slack, up_slack : list of float
        Each variable's relative distance to its lower / upper bound (``inf`` for none).
    active_tol : float
        The relative slack up to which a constraint is near-active (the first fit's set).

    Returns
    -------
    Certificate or None
        The accepted certificate (``recovered`` true: the multipliers are the refit's), or None
        when no shorter prefix certifies (the caller keeps the first fit's verdict).

    Notes
    -----
    With the near-active constraints :math:`c_1, \dots, c_n` sorted by relative slack
    :math:`s_1 \le \dots \le s_n`, the prefixes tried are :math:`\{c_1..c_p\}` for every
    :math:`p < n` with :math:`s_p < s_{p+1}` (constraints of equal slack stay together; the
    empty prefix too, where the gradient alone is stationary). Equalities are in every fit.
    Each fit is :func:`hcbf_qp.certificate._recover` (least squares, non-negative where a row
    multiplier would be negative); at most :math:`n` fits of at most :math:`n` normals, only on
    an answer the first fit refused.
    """
    from .certificate import _certify_lists, _recover

    k = len(x)
    r = len(G)
    e = len(A)
    # (relative slack, kind: 0 row / 1 lower bound / 2 upper bound, index, normal)
    cands: list[tuple[float, int, int, list[float]]] = []
    for j in range(r):
        if slack[j] <= active_tol:
            cands.append((slack[j], 0, j, G[j]))
    for i in range(k):
        if lo_slack[i] <= active_tol:
            nv = [0.0] * k
            nv[i] = -1.0
            cands.append((lo_slack[i], 1, i, nv))
        if up_slack[i] <= active_tol:
            nv = [0.0] * k
            nv[i] = 1.0
            cands.append((up_slack[i], 2, i, nv))
    if not cands:
        return None
    cands.sort(key=lambda c: c[0])
    floor = scale0 if scale0 > 0.0 else 1.0
    for p in range(len(cands)):  # prefixes shorter than the whole set (the first fit's)
        if p and cands[p - 1][0] == cands[p][0]:
            continue  # a cut between equal slacks: they stay together
        prefix = cands[:p]
        lam, sign_only = _recover(g, list(A) + [c[3] for c in prefix], e, floor, tol)
        if sign_only is not None:
            continue  # only a negative row multiplier fits this prefix
        zv = [0.0] * r
        zb = [0.0] * k
        for (_, kind, i, _), lv in zip(prefix, lam[e:]):
            if kind == 0:
                zv[i] = lv
            elif kind == 1:
                zb[i] -= lv
            else:
                zb[i] += lv
        cert = _certify_lists(P, q, x, G, h, A, b, lb, ub, zv, lam[:e], zb, tol, active_tol)
        if cert.ok:
            return cert._replace(recovered=True)
    return None

r"""The batched closed form: one row, no limits, N states.

:math:`u_b = d - \max(0, a d - b)\,W^{-1}a^\top / (a W^{-1} a^\top)`; with the identity weight
and the min-norm objective written exactly as the shield's closed form (the same floating-point
operations, so the same bits). Used by :mod:`hcbf_qp.batch_active_set` for a one-row problem.
"""

from __future__ import annotations

import numpy as np

__all__: list[str] = []

_CHUNK = 4096  # states per vectorised block (the temporaries stay in cache)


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

"""Exact KKT enumeration for small convex QPs: an independent solver for the tests.

min 1/2 z' P z + q' z  s.t.  G z <= h, with P positive definite: for every subset S of the
constraints, solve the equality-constrained KKT system; the point that is primal feasible
with non-negative multipliers is the unique minimiser.
"""

from __future__ import annotations

import itertools

import numpy as np


def kkt_solve(P, q, G, h, tol=1e-9):
    P = np.asarray(P, float)
    q = np.asarray(q, float)
    G = np.asarray(G, float).reshape(-1, P.shape[0])
    h = np.asarray(h, float)
    n, k = P.shape[0], G.shape[0]
    scale = np.maximum(np.abs(G).max(axis=1), np.abs(h))
    scale[scale == 0] = 1.0
    best = None
    for size in range(0, min(n, k) + 1):
        for S in itertools.combinations(range(k), size):
            S = list(S)
            GS = G[S]
            K = np.block([[P, GS.T], [GS, np.zeros((size, size))]])
            rhs = np.concatenate([-q, h[S]])
            try:
                sol = np.linalg.solve(K, rhs)
            except np.linalg.LinAlgError:
                continue
            if not np.isfinite(sol).all():
                continue
            z, lam = sol[:n], sol[n:]
            if ((G @ z - h) / scale > tol).any() or (lam < -tol * max(1.0, np.abs(lam).max(initial=0))).any():
                continue
            val = 0.5 * z @ P @ z + q @ z
            if best is None or val < best[0]:
                best = (val, z, S)
    if best is None:
        raise AssertionError("KKT enumeration found no optimum (infeasible QP)")
    return best[1], best[2]

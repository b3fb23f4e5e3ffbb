"""Accuracy sweep of every installed QP backend on random small QPs with exact answers.

Random 2-4 variable problems of the kinds a shield builds: positive definite P, 1-3 rows
(some active, some far inactive: a small a with a huge b, as the paper's row near the
region's centre), optional asymmetric boxes, and the rows equilibrated as the shield does.
The exact answer comes from enumerating active sets (KKT). Reports, per backend, the
failures by status and the error distribution against its stated tolerance.

    python benchmarks/solver_sweep.py --problems 2000
    python benchmarks/solver_sweep.py --backends piqp clarabel --problems 5000
"""

from __future__ import annotations

import argparse
import itertools
from collections import Counter

import numpy as np

from hcbf_qp import solvers
from hcbf_qp.qp import QPProblem


def exact(P: np.ndarray, q: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """min 1/2 x'Px + q'x s.t. A x <= b by active-set enumeration (None if infeasible)."""
    k = P.shape[0]
    best = None
    for size in range(0, min(k, A.shape[0]) + 1):
        for S in itertools.combinations(range(A.shape[0]), size):
            AS = A[list(S)]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            try:
                sol = np.linalg.solve(M, np.concatenate([-q, b[list(S)]]))
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(A @ x <= b + 1e-10 * np.maximum(1, np.abs(b))) and np.all(lam >= -1e-10):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0]:
                    best = (val, x)
    return None if best is None else best[1]


def random_problem(rng: np.random.Generator) -> tuple[QPProblem, np.ndarray] | None:
    k = int(rng.integers(2, 5))
    L = rng.normal(size=(k, k))
    P = L @ L.T + 0.1 * np.eye(k)
    q = rng.normal(size=k) * 2
    r = int(rng.integers(1, 4))
    G = rng.normal(size=(r, k))
    h = rng.normal(size=r)
    if rng.random() < 0.4:  # a far-inactive CBF-like row: small a, huge b
        j = int(rng.integers(r))
        G[j] *= 10.0 ** rng.uniform(-3, -1)
        h[j] = 10.0 ** rng.uniform(2, 6)
    sc = np.maximum(np.abs(G).max(axis=1), np.abs(h))
    G, h = G / sc[:, None], h / sc
    lb = ub = None
    if rng.random() < 0.5:
        lb = -rng.uniform(0.2, 3, size=k)
        ub = rng.uniform(0.2, 3, size=k)
    A, b = G, h
    if lb is not None:
        A = np.vstack([G, np.eye(k), -np.eye(k)])
        b = np.concatenate([h, ub, -lb])
    x = exact(P, q, A, b)
    if x is None:
        return None
    return QPProblem(P, q, G, h, lb, ub), x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problems", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backends", nargs="*", default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    cases = []
    while len(cases) < args.problems:
        c = random_problem(rng)
        if c is not None:
            cases.append(c)
    names = args.backends or list(solvers.available_backends())
    print(f"{len(cases)} feasible random problems, seed {args.seed}\n")
    print(
        "| backend | stated tolerance | failures (status: count) | error > tolerance | worst error "
        "| median error |"
    )
    print("|---|---|---|---|---|---|")
    for name in names:
        be = solvers.get_backend(name)
        errs, fails = [], Counter()
        for prob, x in cases:
            if not be.supports(prob):
                fails["unsupported"] += 1
                continue
            sol = be.solve(prob)
            if sol.x is None:
                fails[sol.status.name] += 1
                continue
            errs.append(float(np.abs(sol.x - x).max() / max(1.0, np.abs(x).max())))
        e = np.array(errs) if errs else np.array([np.nan])
        over = int(np.sum(e > be.tolerance))
        fail = ", ".join(f"{k}: {v}" for k, v in fails.items()) or "none"
        print(f"| {name} | {be.tolerance:g} | {fail} | {over} | {np.nanmax(e):.2g} | {np.nanmedian(e):.2g} |")


if __name__ == "__main__":
    main()

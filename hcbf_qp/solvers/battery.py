r"""A battery of QPs with exact answers, for every backend: the basis of the stated tolerances.

Our own problems, in the spirit of a general QP layer's test suite (not the shield's own
tiny problems): random and structured, 2 to 500 variables, inequality rows, equality rows,
infinite row bounds and bounds, degenerate and weakly active constraints, badly scaled
rows and objectives, infeasible and unbounded cases. Each carries an exact reference:

* **constructed** problems are built *from* their answer: integer ``P`` (positive
  definite), integer ``x*``, an active set with integer multipliers (``0`` for a weakly
  active constraint), and ``q = -(P x* + G^T z* + A^T y* + z_box*)``, ``h`` and ``b`` chosen
  so that the KKT conditions hold at ``x*``. All data are integers (or integers times a power
  of two), so the float problem is *exactly* the one whose optimum is ``x*``; with ``P``
  definite ``x*`` is the unique minimiser, and with linearly independent active constraints
  the multipliers are unique too.
* **rational** problems are small random integer QPs whose answer is the solution of the
  KKT system on the right active set in exact rational arithmetic (:mod:`fractions`),
  verified in rationals (primal feasible, multipliers of the right sign): a proof of
  optimality for a convex QP. The active set is found by enumeration (at most 2^r sets).
* **infeasible** and **unbounded** problems are infeasible (unbounded) by construction (a
  Farkas combination of rows, or a recession direction of descent), stated in
  :attr:`BatteryProblem.why`.

:func:`battery` returns the default set (seeded, deterministic; about 90 problems, a few of
them large); ``battery(heavy=True)`` adds a larger sweep. ``tests/test_qp_battery.py`` runs
every installed backend on it and ``benchmarks/solver_accuracy.py`` derives the tolerance
table of ``docs/solvers.md`` from it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..qp import QPProblem, Status

__all__ = ["BatteryProblem", "battery", "rational_kkt"]

_INF = math.inf


@dataclass(frozen=True)
class BatteryProblem:
    """One battery problem and its exact answer.

    Attributes
    ----------
    name : str
        Identifier (test id): family and index.
    family : str
        ``constructed``, ``rational``, ``infeasible`` or ``unbounded``.
    problem : QPProblem
        The problem.
    status : Status
        The true verdict: ``OPTIMAL``, ``INFEASIBLE`` or ``DUAL_INFEASIBLE``.
    x : ndarray or None
        The exact minimiser (unique: ``P`` definite, or shown unique by the construction).
    z, y, z_box : ndarray or None
        The exact multipliers where they are unique (None where they are not: degenerate
        problems).
    tags : tuple of str
        What the problem exercises (``equality``, ``inf_rows``, ``weakly_active``,
        ``degenerate``, ``scaled``, ``semidefinite``, ``large``, ...).
    why : str
        For infeasible and unbounded problems: the argument.
    """

    name: str
    family: str
    problem: QPProblem
    status: Status
    x: np.ndarray | None = None
    z: np.ndarray | None = None
    y: np.ndarray | None = None
    z_box: np.ndarray | None = None
    tags: tuple[str, ...] = ()
    why: str = ""


# -- constructed problems ----------------------------------------------------------------


def _int_spd(rng: np.random.Generator, k: int, density: float = 1.0, semidefinite: int = 0) -> np.ndarray:
    """An integer symmetric positive (semi)definite matrix ``M^T M + D``."""
    m = max(k - semidefinite, 1)
    M = rng.integers(-2, 3, size=(m, k)).astype(float)
    if density < 1.0:
        M *= rng.random((m, k)) < density
    P = M.T @ M
    if not semidefinite:
        P += np.diag(rng.integers(1, 4, size=k).astype(float))
    return P


def constructed(
    rng: np.random.Generator,
    name: str,
    k: int,
    r: int,
    me: int = 0,
    *,
    bounds: bool = False,
    weakly: int = 0,
    degenerate: bool = False,
    inf_rows: int = 0,
    row_scale: float = 1.0,
    obj_scale: float = 1.0,
    density: float = 1.0,
    tags: tuple[str, ...] = (),
) -> BatteryProblem:
    """A problem built from its answer (module notes).

    ``r`` rows, of which about half active (``weakly`` of those with multiplier 0); ``me``
    equalities; with ``bounds`` about a quarter of the variables at a bound; ``inf_rows``
    extra rows with ``h = +inf``; ``degenerate`` duplicates an active row (multipliers then
    not unique); rows multiplied by ``row_scale ** u`` (``u`` uniform in [-1, 1], powers of
    two) and the objective by ``obj_scale`` (a power of two).
    """
    P = _int_spd(rng, k, density)
    x = rng.integers(-3, 4, size=k).astype(float)
    n_act = max(0, min(r // 2 + (r % 2), k - me - 1)) if r else 0
    G = rng.integers(-3, 4, size=(r, k)).astype(float)
    if density < 1.0:
        G *= rng.random((r, k)) < max(density, 3.0 / k)
    for i in range(r):  # no zero row
        if not G[i].any():
            G[i, rng.integers(k)] = 1.0
    z = np.zeros(r)
    h = G @ x
    act = np.arange(n_act)
    z[act] = rng.integers(1, 4, size=n_act).astype(float)
    if weakly:
        z[act[:weakly]] = 0.0
    inactive = np.arange(n_act, r)
    h[inactive] += rng.integers(1, 5, size=inactive.size).astype(float)
    A = b = y = None
    if me:
        A = rng.integers(-2, 3, size=(me, k)).astype(float)
        for i in range(me):
            if not A[i].any():
                A[i, i % k] = 1.0
        b = A @ x
        y = rng.integers(-3, 4, size=me).astype(float)
    lb = ub = zb = None
    if bounds:
        lb = np.full(k, -_INF)
        ub = np.full(k, _INF)
        zb = np.zeros(k)
        nb = max(1, k // 4)
        idx = rng.permutation(k)
        at_lo, at_hi = idx[: nb // 2 + nb % 2], idx[nb // 2 + nb % 2 : nb]
        lb[at_lo] = x[at_lo]
        zb[at_lo] = -rng.integers(1, 3, size=at_lo.size).astype(float)
        ub[at_hi] = x[at_hi]
        zb[at_hi] = rng.integers(1, 3, size=at_hi.size).astype(float)
        rest = idx[nb:]
        lb[rest[: rest.size // 2]] = x[rest[: rest.size // 2]] - 2.0
        ub[rest[rest.size // 3 :]] = x[rest[rest.size // 3 :]] + 3.0
    # stationarity defines q
    g = P @ x + G.T @ z
    if A is not None and y is not None:
        g += A.T @ y
    if zb is not None:
        g += zb
    q = -g
    # multipliers are unique iff the active constraint normals are independent (LICQ)
    normals = [G[act]]
    if A is not None:
        normals.append(A)
    if zb is not None and lb is not None and ub is not None:
        fixed = np.flatnonzero((lb == x) | (ub == x))
        normals.append(np.eye(k)[fixed])
    N = np.vstack(normals)
    unique_duals = N.shape[0] == 0 or int(np.linalg.matrix_rank(N)) == N.shape[0]
    if degenerate and n_act:
        G = np.vstack([G, G[:1]])
        h = np.concatenate([h, h[:1]])
        z = np.concatenate([z, [0.0]])
        unique_duals = False
    if inf_rows:
        Gi = rng.integers(-3, 4, size=(inf_rows, k)).astype(float)
        Gi[:, 0] += 1.0 * (~Gi.any(axis=1))
        G = np.vstack([G, Gi])
        h = np.concatenate([h, np.full(inf_rows, _INF)])
        z = np.concatenate([z, np.zeros(inf_rows)])
    if row_scale != 1.0 and G.shape[0]:
        e = rng.integers(-1, 2, size=G.shape[0]) * round(math.log2(row_scale))
        s = np.ldexp(1.0, e)
        G = G * s[:, None]
        h = h * s
        z = z / s
    if obj_scale != 1.0:
        P, q = P * obj_scale, q * obj_scale
        z = z * obj_scale
        y = None if y is None else y * obj_scale
        zb = None if zb is None else zb * obj_scale
    problem = QPProblem(P, q, G if G.shape[0] else None, h if G.shape[0] else None, lb, ub, A=A, b=b)
    if zb is not None and not problem.has_finite_bounds:  # pragma: no cover - nb >= 1 always
        zb = None
    return BatteryProblem(
        name, "constructed", problem, Status.OPTIMAL, x,
        z if unique_duals and r else None, y if unique_duals else None,
        zb if unique_duals else None, tags,
    )


# -- rational problems -------------------------------------------------------------------


def rational_kkt(
    P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray,
) -> tuple[list[Fraction], list[Fraction]] | None:
    """The exact optimum of ``min 1/2 x'Px + q'x, G x <= h`` (integer data), or None if infeasible.

    Enumerates active sets, smallest first; on each, solves the KKT system
    ``[P G_S^T; G_S 0] [x; z_S] = [-q; h_S]`` in rationals (Gaussian elimination on
    :class:`~fractions.Fraction`) and accepts the first solution that is primal feasible with
    ``z_S >= 0`` exactly: for a convex QP with ``P`` definite that is the unique optimum.
    """
    k, r = P.shape[0], G.shape[0]
    Pf = [[Fraction(int(v)) for v in row] for row in P.tolist()]
    qf = [Fraction(int(v)) for v in q.tolist()]
    Gf = [[Fraction(int(v)) for v in row] for row in G.tolist()]
    hf = [Fraction(int(v)) for v in h.tolist()]
    for size in range(0, min(k, r) + 1):
        for S in itertools.combinations(range(r), size):
            n = k + size
            M = [[Fraction(0)] * (n + 1) for _ in range(n)]
            for i in range(k):
                for j in range(k):
                    M[i][j] = Pf[i][j]
                for c, s in enumerate(S):
                    M[i][k + c] = Gf[s][i]
                M[i][n] = -qf[i]
            for c, s in enumerate(S):
                for j in range(k):
                    M[k + c][j] = Gf[s][j]
                M[k + c][n] = hf[s]
            sol = _solve_exact(M, n)
            if sol is None:
                continue
            x, zS = sol[:k], sol[k:]
            if any(v < 0 for v in zS):
                continue
            if all(sum(Gf[i][j] * x[j] for j in range(k)) <= hf[i] for i in range(r)):
                z = [Fraction(0)] * r
                for c, s in enumerate(S):
                    z[s] = zS[c]
                return x, z
    return None


def _solve_exact(M: list[list[Fraction]], n: int) -> list[Fraction] | None:
    """Gauss-Jordan on the augmented ``n x (n+1)`` matrix; None when singular."""
    for col in range(n):
        piv = next((i for i in range(col, n) if M[i][col] != 0), None)
        if piv is None:
            return None
        M[col], M[piv] = M[piv], M[col]
        p = M[col][col]
        row = [v / p for v in M[col]]
        M[col] = row
        for i in range(n):
            if i != col and M[i][col] != 0:
                f = M[i][col]
                Mi = M[i]
                M[i] = [a - f * c for a, c in zip(Mi, row)]
    return [M[i][n] for i in range(n)]


def rational(rng: np.random.Generator, name: str, k: int, r: int) -> BatteryProblem | None:
    """A small random integer QP with its exact rational answer (None if infeasible)."""
    P = _int_spd(rng, k)
    q = rng.integers(-6, 7, size=k).astype(float)
    G = rng.integers(-3, 4, size=(r, k)).astype(float)
    for i in range(r):
        if not G[i].any():
            G[i, 0] = 1.0
    h = rng.integers(-3, 4, size=r).astype(float)
    ref = rational_kkt(P, q, G, h)
    if ref is None:
        return None
    x, z = ref
    xs = np.array([float(v) for v in x])
    zs = np.array([float(v) for v in z])
    # multipliers are unique when the active rows (z > 0 or slack 0) are independent
    act = [i for i in range(r) if sum(Fraction(int(G[i, j])) * x[j] for j in range(k)) == Fraction(int(h[i]))]
    unique = np.linalg.matrix_rank(G[act]) == len(act) if act else True
    weak = any(z[i] == 0 for i in act)
    tags = ("weakly_active",) if weak else ()
    return BatteryProblem(name, "rational", QPProblem(P, q, G, h), Status.OPTIMAL, xs,
                          zs if unique else None, None, None, tags)


# -- infeasible and unbounded --------------------------------------------------------------


def infeasible(rng: np.random.Generator, name: str, k: int, kind: str) -> BatteryProblem:
    """An infeasible problem of one of the kinds ``rows``, ``equalities``, ``bounds``, ``inf_rows``."""
    P = _int_spd(rng, k)
    q = rng.integers(-3, 4, size=k).astype(float)
    a = rng.integers(-3, 4, size=k).astype(float)
    a[0] = 1.0 + abs(a[0])
    extra = rng.integers(-3, 4, size=(2, k)).astype(float)
    extra[:, 0] += 1.0 * (~extra.any(axis=1))
    if kind == "rows":  # a x <= -1 and -a x <= -1 (a x >= 1): 1 * row0 + 1 * row1 gives 0 <= -2
        G = np.vstack([a, -a, extra])
        h = np.array([-1.0, -1.0, 5.0, 5.0])
        return BatteryProblem(name, "infeasible", QPProblem(P, q, G, h), Status.INFEASIBLE,
                              tags=("rows",), why="a x <= -1 and a x >= 1")
    if kind == "equalities":  # a x = 1 and 2a x = 3
        A = np.vstack([a, 2.0 * a])
        return BatteryProblem(name, "infeasible", QPProblem(P, q, extra, [5.0, 5.0], A=A, b=[1.0, 3.0]),
                              Status.INFEASIBLE, tags=("equality",), why="a x = 1 and 2 a x = 3")
    if kind == "bounds":  # sum of x >= 2k under x <= 1
        G = -np.ones((1, k))
        return BatteryProblem(name, "infeasible", QPProblem(P, q, G, [-2.0 * k], ub=np.ones(k)),
                              Status.INFEASIBLE, tags=("bounds",), why="sum x >= 2k with every x <= 1")
    # inf rows beside a contradiction between an equality and a bound
    A = np.zeros((1, k))
    A[0, 0] = 1.0
    G = np.vstack([a, extra])
    h = np.array([_INF, _INF, 1.0])
    lb = np.full(k, -_INF)
    lb[0] = 2.0
    return BatteryProblem(name, "infeasible", QPProblem(P, q, G, h, lb=lb, A=A, b=[1.0]), Status.INFEASIBLE,
                          tags=("inf_rows", "equality"), why="x0 = 1 and x0 >= 2")


def unbounded(rng: np.random.Generator, name: str, k: int, with_rows: bool) -> BatteryProblem:
    """An unbounded problem: ``P e_last = 0``, ``q_last = -1``, and no row stops ``+e_last``."""
    P = np.zeros((k, k))
    P[: k - 1, : k - 1] = _int_spd(rng, k - 1)
    q = rng.integers(-3, 4, size=k).astype(float)
    q[-1] = -1.0
    if with_rows:
        G = rng.integers(-3, 4, size=(3, k)).astype(float)
        G[:, -1] = -np.abs(G[:, -1])  # G e_last <= 0: the direction recedes
        G[:, 0] += 1.0 * (~G.any(axis=1))
        h = rng.integers(1, 5, size=3).astype(float)
        p = QPProblem(P, q, G, h, lb=np.full(k, -5.0), ub=np.concatenate([np.full(k - 1, 5.0), [_INF]]))
    else:
        p = QPProblem(P, q)
    return BatteryProblem(name, "unbounded", p, Status.DUAL_INFEASIBLE, tags=("semidefinite",),
                          why="P e_last = 0, q e_last = -1 < 0, G e_last <= 0, no upper bound on x_last")


# -- the set ------------------------------------------------------------------------------


def battery(seed: int = 2026, heavy: bool = False) -> tuple[BatteryProblem, ...]:
    """The battery (module notes): deterministic for a given ``seed``.

    Parameters
    ----------
    seed : int
        Seed of the generators.
    heavy : bool
        Add the heavy sweep (more and larger problems, for ``-m nightly`` and the benchmark).

    Returns
    -------
    tuple of BatteryProblem
    """
    rng = np.random.default_rng(seed)
    out: list[BatteryProblem] = []

    def add(p: BatteryProblem | None) -> None:
        if p is not None:
            out.append(p)

    sizes = (2, 3, 4, 5, 8, 12, 20)
    for i, k in enumerate(sizes):
        add(constructed(rng, f"constructed_rows_{k}", k, max(1, k // 2 + 1), tags=("rows",)))
        add(constructed(rng, f"constructed_box_{k}", k, max(1, k // 2), bounds=True, tags=("bounds",)))
        if k >= 3:
            add(constructed(rng, f"constructed_eq_{k}", k, k // 2, me=max(1, k // 3), bounds=i % 2 == 0,
                            tags=("equality",)))
        add(constructed(rng, f"constructed_weak_{k}", k, max(2, k // 2 + 2), weakly=1, bounds=True,
                        tags=("weakly_active",)))
        add(constructed(rng, f"constructed_inf_{k}", k, max(1, k // 2), bounds=True, inf_rows=2,
                        tags=("inf_rows",)))
    for k in (3, 6, 10):
        add(constructed(rng, f"constructed_degenerate_{k}", k, k // 2 + 1, degenerate=True,
                        tags=("degenerate",)))
        add(constructed(rng, f"constructed_rowscale_{k}", k, k // 2 + 1, bounds=True, row_scale=2.0 ** 14,
                        tags=("scaled",)))
        add(constructed(rng, f"constructed_objscale_small_{k}", k, k // 2 + 1, obj_scale=2.0 ** -26,
                        tags=("scaled",)))
        add(constructed(rng, f"constructed_objscale_large_{k}", k, k // 2 + 1, obj_scale=2.0 ** 26,
                        tags=("scaled",)))
    for k, r, me in ((60, 30, 5), (150, 60, 10), (500, 120, 20)):
        add(constructed(rng, f"constructed_large_{k}", k, r, me=me, bounds=True, weakly=1, density=0.05,
                        tags=("large", "equality", "weakly_active")))
    n = 0
    while n < 24:
        k = int(rng.integers(2, 6))
        r = int(rng.integers(1, 6))
        p = rational(rng, f"rational_{n}", k, r)
        if p is not None:
            out.append(p)
            n += 1
    for i, kind in enumerate(("rows", "equalities", "bounds", "inf_rows")):
        for k in (2, 7):
            out.append(infeasible(rng, f"infeasible_{kind}_{k}", k, kind))
        del i
    for k in (2, 5, 30):
        out.append(unbounded(rng, f"unbounded_free_{k}", k, False))
        out.append(unbounded(rng, f"unbounded_rows_{k}", k, True))
    if heavy:
        for j in range(40):
            k = int(rng.integers(2, 40))
            r = int(rng.integers(1, 2 * k))
            me = int(rng.integers(0, max(1, k // 3)))
            add(constructed(rng, f"heavy_{j}", k, r, me=me, bounds=bool(j % 2), weakly=int(j % 3 == 0),
                            inf_rows=2 * int(j % 4 == 0), tags=("heavy",)))
        for k, r, me in ((300, 100, 10), (500, 250, 30)):
            add(constructed(rng, f"heavy_large_{k}", k, r, me=me, bounds=True, density=0.02,
                            tags=("heavy", "large")))
        n = 0
        while n < 60:
            k = int(rng.integers(2, 6))
            r = int(rng.integers(1, 7))
            p = rational(rng, f"heavy_rational_{n}", k, r)
            if p is not None:
                out.append(p)
                n += 1
    return tuple(out)

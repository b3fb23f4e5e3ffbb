"""Every installed backend on the battery of exact-answer QPs (hcbf_qp.solvers.battery).

Per backend: every feasible bounded problem it accepts comes back OPTIMAL, within the
backend's stated tolerance of the exact minimiser, with the exact multipliers where they
are unique (to the tolerance, relative to their size); no infeasible or unbounded problem
comes back with an ``x``, and each gets the true verdict. The references are checked
independently here (rational KKT in exact arithmetic, the construction's KKT identity).
``-m nightly`` runs the heavy sweep too.
"""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest

from hcbf_qp.qp import QPProblem, Status
from hcbf_qp.solvers import available_backends, get_backend
from hcbf_qp.solvers.battery import battery, rational_kkt

BACKENDS = available_backends()
BATTERY = battery()


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max())))


def test_battery_covers_what_it_promises():
    fam = {p.family for p in BATTERY}
    assert fam == {"constructed", "rational", "infeasible", "unbounded"}
    sizes = [p.problem.k for p in BATTERY]
    assert min(sizes) == 2 and max(sizes) == 500
    tags = {t for p in BATTERY for t in p.tags}
    for t in ("equality", "inf_rows", "weakly_active", "degenerate", "scaled", "large", "semidefinite"):
        assert t in tags, t
    assert any(p.problem.me for p in BATTERY if p.status is Status.OPTIMAL)
    assert any(p.problem.h is not None and np.isinf(p.problem.h).any() for p in BATTERY)
    assert sum(p.status is Status.INFEASIBLE for p in BATTERY) >= 8
    assert sum(p.status is Status.DUAL_INFEASIBLE for p in BATTERY) >= 6
    assert len({p.name for p in BATTERY}) == len(BATTERY)


@pytest.mark.parametrize("bp", [p for p in BATTERY if p.status is Status.OPTIMAL], ids=lambda p: p.name)
def test_reference_satisfies_kkt_exactly(bp):
    """The stated answer is optimal: primal feasible and stationary with signed multipliers."""
    p = bp.problem
    x = bp.x
    assert p.residuals(x) <= 1e-12 * max(1.0, float(np.abs(x).max()))
    if bp.z is not None or p.r == 0:
        g = p.P @ x + p.q
        if p.r:
            assert (bp.z >= 0).all()
            g = g + p.G.T @ bp.z
            fin = np.isfinite(p.h)
            comp = np.abs(bp.z[fin] * (p.h[fin] - p.G[fin] @ x))
            if bp.family == "constructed":  # integer data: exact
                assert np.all(comp == 0.0)
            else:  # rational answers rounded to float
                assert comp.max(initial=0.0) <= 1e-13 * max(1.0, float(np.abs(bp.z).max()))
            assert np.all(bp.z[~fin] == 0.0)
        if p.me:
            if bp.y is None:
                return
            g = g + p.A.T @ bp.y
        if p.has_finite_bounds:
            if bp.z_box is None:
                return
            g = g + bp.z_box
        assert np.abs(g).max() <= 1e-12 * max(1.0, float(np.abs(p.q).max()))


def test_rational_reference_is_exact_and_checked():
    """rational_kkt's answer verified in rationals, and its failure mode (infeasible) is None."""
    P = np.array([[2.0, 1.0], [1.0, 2.0]])
    q = np.array([-3.0, 1.0])
    G = np.array([[1.0, 1.0], [-1.0, 0.0]])
    h = np.array([1.0, 0.0])
    x, z = rational_kkt(P, q, G, h)
    # by hand: unconstrained (7/3, -5/3) is feasible for row 0 (2/3 <= 1) and row 1 (x0 >= 0)
    assert x == [Fraction(7, 3), Fraction(-5, 3)] and z == [0, 0]
    x, z = rational_kkt(P, q, G, np.array([0.0, 0.0]))  # row 0 active: x0 + x1 = 0
    g = [sum(Fraction(int(P[i, j])) * x[j] for j in range(2)) + int(q[i])
         + sum(Fraction(int(G[s, i])) * z[s] for s in range(2)) for i in range(2)]
    assert g == [0, 0] and all(v >= 0 for v in z) and x[0] + x[1] == 0
    assert rational_kkt(P, q, np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0])) is None


def _solve(be, p: QPProblem):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return be.solve(p)


def _run(name: str, problems) -> None:
    be = get_backend(name)
    tol = be.tolerance
    failures = []
    n = 0
    for bp in problems:
        p = bp.problem
        if not be.supports(p):
            continue
        n += 1
        sol = _solve(be, p)
        if bp.status is Status.OPTIMAL:
            if sol.status is not Status.OPTIMAL:
                failures.append(f"{bp.name}: {sol.status.name} ({sol.message[:160]})")
                continue
            err = _rel(sol.x, bp.x)
            if not err <= tol:
                failures.append(f"{bp.name}: x off by {err:.2g} > {tol:g}")
            for got, want, what in ((sol.z, bp.z, "z"), (sol.y, bp.y, "y"), (sol.z_box, bp.z_box, "z_box")):
                if want is None:
                    continue
                if got is None:
                    failures.append(f"{bp.name}: no {what}")
                    continue
                derr = float(np.abs(got - want).max() / max(1.0, float(np.abs(want).max())))
                if not derr <= max(tol, 1e-9) * 100:
                    failures.append(f"{bp.name}: {what} off by {derr:.2g}")
        else:
            if sol.status.has_x or sol.x is not None:
                failures.append(f"{bp.name}: WRONG {sol.status.name} on a {bp.status.name} problem")
            elif sol.status is not bp.status:
                failures.append(f"{bp.name}: {sol.status.name} instead of {bp.status.name} "
                                f"({sol.message[:120]})")
    assert n > 0
    assert not failures, f"{name}: {len(failures)} of {n}:\n" + "\n".join(failures)


@pytest.mark.parametrize("name", BACKENDS)
def test_backend_on_the_battery(name):
    _run(name, BATTERY)


@pytest.mark.nightly
@pytest.mark.parametrize("name", BACKENDS)
def test_backend_on_the_heavy_battery(name):
    _run(name, [p for p in battery(heavy=True) if p.name.startswith("heavy_")])


def test_documented_tolerances_are_the_backends():
    """docs/solvers.md: the accuracy table (written by benchmarks/solver_accuracy.py) and the
    backend table state each backend's own tolerance, and the data support it."""
    from pathlib import Path

    from hcbf_qp.solvers import REGISTRY

    text = (Path(__file__).resolve().parent.parent / "docs" / "solvers.md").read_text(encoding="utf-8")
    start, end = text.index("<!-- accuracy-table:start -->"), text.index("<!-- accuracy-table:end -->")
    rows = {}
    for line in text[start:end].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 9 and cells[0].startswith("`"):
            rows[cells[0].strip("`")] = cells
    stated = {s.name: s.tolerance for s in REGISTRY}
    assert set(rows) >= set(BACKENDS)
    for name, cells in rows.items():
        assert float(cells[1]) == stated[name], name
        assert "too small" not in cells[8], name
        assert float(cells[8].split()[0]) <= stated[name], name  # supported by data <= stated
        assert cells[7] == "0", name  # no x on an infeasible or unbounded problem
    for s in REGISTRY:  # the backend table near the top
        assert f"| `{s.name}` |" in text
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| `{s.name}` |"))
        assert float(line.strip("|").split("|")[2]) == s.tolerance, s.name

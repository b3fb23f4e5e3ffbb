"""Recovered multipliers on a dependent near-active set (hcbf_qp.multipliers): optimal answers
the first least-squares fit refused are certified, wrong answers are still refused.

Each problem is solved by hand; each refusal on the old code is asserted through the first fit
alone (``refit_by_slack`` switched off), so the tests fail without the refit.
"""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp import certificate
from hcbf_qp.certificate import certify


@pytest.fixture
def first_fit_only(monkeypatch):
    """The certificate as it was: no second fit."""
    import hcbf_qp.multipliers as mult

    monkeypatch.setattr(mult, "refit_by_slack", lambda *a, **k: None)


def parallel_rows(delta):
    r"""min |u - d|^2 over a.u <= b1 and a.u <= b1 + delta (the same normal), a = (3, 4), d = (2, 1).

    a.d = 10 > b1 = 5: the answer is the projection onto row 1, u = d - (a.d - b1) a/|a|^2
    = d - a/5 = (1.4, 0.2); stationarity 2(u - d) + z1 a = 0 gives z1 = 2/5 = 0.4, z0 = 0.
    """
    a = [3.0, 4.0]
    P, q = 2.0 * np.eye(2), [-4.0, -2.0]
    G, h = [a, a], [5.0 + delta, 5.0]
    return P, q, G, h, [1.4, 0.2]


def relaxed(sigma_floor_gap):
    r"""An exact-penalty relaxed QP whose slack sits ``sigma_floor_gap`` above its bound 0.

    Variables (u, sigma): min u^2 + rho sigma + (eps/2) sigma^2 over u - sigma <= -1 (the relaxed
    row), u >= -1 + g (a hard input bound) and sigma >= 0, rho = 1000, eps = 0.002. With rho
    large the slack is the least that meets the row at the bound: u = -1 + g, sigma = g.
    Stationarity: in sigma, eps sigma + rho - z = 0, z = rho + eps g; in u, 2u + z + zb_u = 0,
    zb_u = -(z + 2u) < 0 (the lower bound pushes up); the slack's bound multiplier is 0.
    """
    g = sigma_floor_gap
    P = np.diag([2.0, 0.002])
    q = [0.0, 1000.0]
    G, h = [[1.0, -1.0]], [-1.0]
    lb, ub = [-1.0 + g, 0.0], [5.0, np.inf]
    z = 1000.0 + 0.002 * g
    return P, q, G, h, lb, ub, [-1.0 + g, g], z, -(z + 2.0 * (-1.0 + g))


# -- parallel rows (RegionLaw + Zeroing of one distance: issue 12) --------------------------------


@pytest.mark.parametrize("delta", [5e-6, 5e-5, 1e-4])
def test_parallel_rows_are_certified_with_the_multiplier_on_the_binding_row(delta):
    P, q, G, h, x = parallel_rows(delta)
    c = certify(P, q, G, h, x=x, tol=1e-8)
    assert c.ok, c.reason
    assert c.recovered
    assert c.z == pytest.approx((0.0, 0.4), abs=1e-12)
    assert c.active == (1,)


def test_parallel_rows_were_refused_by_the_first_fit(first_fit_only):
    P, q, G, h, x = parallel_rows(5e-5)
    c = certify(P, q, G, h, x=x, tol=1e-8)
    assert not c.ok and "complementarity" in c.reason and "row 0" in c.reason
    assert c.z == pytest.approx((0.2, 0.2))  # least squares split the multiplier in two


def test_parallel_rows_wrong_answers_are_still_refused():
    P, q, G, h, x = parallel_rows(5e-5)
    along = np.array([4.0, -3.0]) / 5.0  # along the rows: feasible, not optimal
    for bad, part in (
        (np.array(x) + 1e-4 * along, "stationarity"),
        (np.array(x) - 1e-3 * np.array([3.0, 4.0]) / 5.0, "stationarity"),  # inside both rows
        (np.array(x) + 2e-5 * np.array([3.0, 4.0]) / 5.0, "primal"),  # past the binding row
    ):
        c = certify(P, q, G, h, x=bad.tolist(), tol=1e-8)
        assert not c.ok and part in c.reason, (bad, c.reason)


def test_exact_answer_on_the_looser_row_of_a_pair_is_not_the_optimum():
    # the answer of the looser row alone violates the tighter one: primal, whatever the fit
    P, q, G, h, _ = parallel_rows(5e-5)
    x = np.array([2.0, 1.0]) - (10.0 - h[0]) * np.array([3.0, 4.0]) / 25.0
    c = certify(P, q, G, h, x=x.tolist(), tol=1e-8)
    assert not c.ok and "primal" in c.reason


# -- a relaxed QP with its slack just above 0 (the obstacle cross-check: issue 12) -------------


@pytest.mark.parametrize("gap", [1e-3, 2e-3])
def test_relaxed_slack_near_its_bound_is_certified(gap):
    P, q, G, h, lb, ub, x, z, zb = relaxed(gap)
    c = certify(P, q, G, h, lb=lb, ub=ub, x=x, tol=1e-5)  # active_tol sqrt(1e-5) = 3.2e-3 > gap
    assert c.ok, c.reason
    assert c.z == pytest.approx((z,), rel=1e-12)
    assert c.z_box == pytest.approx((zb, 0.0), rel=1e-12, abs=1e-12)


def test_relaxed_slack_near_its_bound_was_refused_by_the_first_fit(first_fit_only):
    P, q, G, h, lb, ub, x, _, _ = relaxed(1e-3)
    c = certify(P, q, G, h, lb=lb, ub=ub, x=x, tol=1e-5)
    assert not c.ok and "complementarity" in c.reason and "lower bound of x1" in c.reason


def test_relaxed_wrong_answers_are_still_refused():
    P, q, G, h, lb, ub, x, _, _ = relaxed(1e-3)
    for bad, part in (
        ([x[0] + 1e-3, x[1] + 1e-3], ""),  # off the bound, more slack than needed
        ([x[0], x[1] + 1e-3], ""),  # slack the row does not need
        ([x[0] - 1e-3, x[1]], "primal"),  # past the hard bound
    ):
        c = certify(P, q, G, h, lb=lb, ub=ub, x=bad, tol=1e-5)
        assert not c.ok and part in c.reason, (bad, c.reason)


# -- random problems: the refit never accepts what the exact answer refutes ---------------------


def _exact(P, q, G, h):
    import itertools

    k, r = len(q), len(h)
    for size in range(0, min(k, r) + 1):
        for S in itertools.combinations(range(r), size):
            S = list(S)
            K = np.block([[P, G[S].T], [G[S], np.zeros((size, size))]])
            try:
                sol = np.linalg.solve(K, np.concatenate([-q, h[S]]))
            except np.linalg.LinAlgError:
                continue
            if (G @ sol[:k] <= h + 1e-12).all() and (sol[k:] >= -1e-12).all():
                return sol[:k]
    raise AssertionError("no KKT point")


@pytest.mark.parametrize("seed", range(6))
def test_duplicated_rows_random(seed):
    """Random QPs with every row doubled (a copy moved out by a relative 1e-6): the exact answer is
    certified; the answer moved 1e-4 along a row or off it is refused."""
    rng = np.random.default_rng(seed)
    k, r = 3, 3
    M = rng.normal(size=(k, k))
    P = M @ M.T + 0.5 * np.eye(k)
    q = rng.normal(size=k) * 3.0
    G = rng.normal(size=(r, k))
    h = G @ rng.normal(size=k) * 0.2 - np.abs(rng.normal(size=r)) * 0.1
    G2 = np.vstack([G, G])
    h2 = np.concatenate([h, h + 1e-6 * np.maximum(1.0, np.abs(h))])
    x = _exact(P, q, G2, h2)
    c = certify(P, q, G2, h2, x=x, tol=1e-8)
    assert c.ok, c.reason
    assert min(c.z) >= 0.0
    d = rng.normal(size=k)
    for bad in (x + 1e-4 * d / np.abs(d).max(), x * (1 + 1e-4) + 1e-4):
        c = certify(P, q, G2, h2, x=bad, tol=1e-8)
        assert not c.ok


def test_refit_is_not_tried_on_a_primal_violation(monkeypatch):
    import hcbf_qp.multipliers as mult

    calls = []
    monkeypatch.setattr(mult, "refit_by_slack", lambda *a, **k: calls.append(1))
    P, q, G, h, x = parallel_rows(5e-5)
    certificate.certify(P, q, G, h, x=[x[0] + 1e-3, x[1]], tol=1e-8)
    assert not calls
    certificate.certify(P, q, G, h, x=x, tol=1e-8)
    assert calls == [1]

"""The certificate alone: exact optima pass, injected wrong answers fail for the right reason,
and a positive factor on the objective never changes a verdict."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp

from hcbf_qp.certificate import Certificate, certify, certify_problem
from hcbf_qp.errors import InvalidInputError, ShapeError
from hcbf_qp.qp import QPProblem, Status
from hcbf_qp.solvers.reference import reference_problems

TOL = 1e-9


def exact_qp(P, q, G, h):
    """Independent exact solve of min 1/2 x'Px + q'x s.t. Gx <= h by active-set enumeration.

    Returns (x, z): the KKT point (P definite, small r), multipliers z >= 0.
    """
    k, r = len(q), len(h)
    best = None
    for size in range(0, min(k, r) + 1):
        for S in itertools.combinations(range(r), size):
            S = list(S)
            GS = G[S]
            K = np.block([[P, GS.T], [GS, np.zeros((size, size))]])
            rhs = np.concatenate([-q, h[S]])
            try:
                sol = np.linalg.solve(K, rhs)
            except np.linalg.LinAlgError:
                continue
            x, zS = sol[:k], sol[k:]
            if (G @ x <= h + 1e-12).all() and (zS >= -1e-12).all():
                z = np.zeros(r)
                z[S] = np.maximum(zS, 0.0)
                best = (x, z)
                break
        if best is not None:
            break
    assert best is not None
    return best


def random_qp(rng, k=3, r=4):
    M = rng.normal(size=(k, k))
    P = M @ M.T + 0.5 * np.eye(k)
    q = rng.normal(size=k)
    G = rng.normal(size=(r, k))
    h = G @ rng.normal(size=k) + np.abs(rng.normal(size=r)) * 0.3  # feasible by construction
    return P, q, G, h


@pytest.mark.parametrize("seed", range(40))
def test_exact_optimum_passes_with_given_and_recovered_multipliers(seed):
    rng = np.random.default_rng(seed)
    P, q, G, h = random_qp(rng)
    x, z = exact_qp(P, q, G, h)
    given = certify(P, q, G, h, x=x, z=z, tol=TOL)
    rec = certify(P, q, G, h, x=x, tol=TOL)
    assert given.ok, given.reason
    assert rec.ok, rec.reason
    assert not given.recovered and rec.recovered
    assert given.reason == "" == rec.reason
    np.testing.assert_allclose(rec.z, z, atol=1e-8 * max(1.0, np.abs(z).max()))
    assert set(given.active) == set(np.flatnonzero(z > 1e-9)) | set(given.active)


@pytest.mark.parametrize("seed", range(20))
def test_injected_wrong_answers_fail_for_their_reason(seed):
    rng = np.random.default_rng(100 + seed)
    P, q, G, h = random_qp(rng)
    x, z = exact_qp(P, q, G, h)
    # infeasible: pushed across its nearest row by 2e-3 of the row's scale
    j = int(np.argmax(G @ x - h))
    sc = max(np.abs(G[j]).max(), abs(h[j]))
    xb = x + (h[j] + 2e-3 * sc - G[j] @ x) * G[j] / (G[j] @ G[j])
    c = certify(P, q, G, h, x=xb, tol=1e-6)
    assert not c.ok and c.primal >= 2e-3 * (1 - 1e-9) and "primal feasibility" in c.reason
    # a multiplier of the wrong sign on a row (x exact)
    zb = z.copy()
    zb[1] = -0.5
    c = certify(P, q, G, h, x=x, z=zb, tol=TOL)
    assert not c.ok and c.dual_sign > TOL and "dual sign" in c.reason
    # a multiplier on a row that does not hold with equality: complementarity
    slackest = int(np.argmax(h - G @ x))
    zc = z.copy()
    zc[slackest] += 1.0
    c = certify(P, q, G, h, x=x, z=zc, tol=TOL)
    assert not c.ok and c.complementarity > TOL and "complementarity" in c.reason
    # the given multipliers do not match x: stationarity
    c = certify(P, q, G, h, x=x, z=np.zeros_like(z) if z.any() else z + 0.0, tol=TOL)
    if z.any():
        assert not c.ok and c.stationarity > TOL and "stationarity" in c.reason


def test_feasible_but_suboptimal_fails_stationarity():
    # min |x - (2, 0)|^2 s.t. x0 <= 1: the optimum is (1, 0); (0, 0) is feasible, interior
    P, q = 2 * np.eye(2), np.array([-4.0, 0.0])
    G, h = np.array([[1.0, 0.0]]), np.array([1.0])
    assert certify(P, q, G, h, x=[1.0, 0.0], tol=TOL).ok
    c = certify(P, q, G, h, x=[0.0, 0.0], tol=TOL)
    assert not c.ok and c.stationarity == pytest.approx(1.0) and c.recovered
    # feasible, on the row, but off along it: the row's multiplier cannot fix the x1 gradient
    c = certify(P, q, G, h, x=[1.0, 0.3], tol=TOL)
    assert not c.ok and "stationarity" in c.reason and "x1" in c.reason


def test_pushed_onto_an_input_limit_for_no_reason_fails():
    # min |x|^2 with -1 <= x <= 1: optimum 0; x = (1, 0) sits on a bound that is not needed
    P, q = 2 * np.eye(2), np.zeros(2)
    lb, ub = -np.ones(2), np.ones(2)
    assert certify(P, q, lb=lb, ub=ub, x=[0.0, 0.0], tol=TOL).ok
    c = certify(P, q, lb=lb, ub=ub, x=[1.0, 0.0], tol=TOL)
    # the least-squares multiplier pulls the upper bound (z_box0 = -2): a lower-bound multiplier
    # at x0 = 1, two units from its bound
    assert not c.ok and c.stationarity == 0.0 and c.complementarity == pytest.approx(2.0)
    assert c.z_box == (-2.0, 0.0) and "complementarity" in c.reason
    assert c.active_upper == (0,)
    # the same with a bound multiplier given of the wrong sign
    c = certify(P, q, lb=lb, ub=ub, x=[1.0, 0.0], z_box=[-2.0, 0.0], tol=TOL)
    assert not c.ok
    # a bound multiplier where there is no bound
    c = certify(P, q, lb=[-1.0, -np.inf], ub=[1.0, np.inf], x=[0.0, 0.0], z_box=[0.0, 1.0], tol=TOL)
    assert not c.ok and "dual sign" in c.reason and "(none)" in c.reason


def test_limit_that_binds_is_accepted_with_recovered_multiplier():
    # min |x - (3, 0)|^2, x0 <= 1 as a bound: z_box0 = 4
    P, q = 2 * np.eye(2), np.array([-6.0, 0.0])
    c = certify(P, q, lb=[-1.0, -1.0], ub=[1.0, 1.0], x=[1.0, 0.0], tol=TOL)
    assert c.ok, c.reason
    assert c.z_box == pytest.approx((4.0, 0.0)) and c.active_upper == (0,)
    c = certify(P, q, lb=[-1.0, -1.0], ub=[1.0, 1.0], x=[1.0, 0.0], z_box=[4.0, 0.0], tol=TOL)
    assert c.ok and not c.recovered


@pytest.mark.parametrize("weight", [1e-8, 1e-4, 1.0, 1e4, 1e8, 1e12])
@pytest.mark.parametrize("seed", range(6))
def test_positive_factor_on_the_objective_leaves_the_verdict(weight, seed):
    rng = np.random.default_rng(200 + seed)
    P, q, G, h = random_qp(rng)
    lb, ub = -np.full(3, 2.0), np.full(3, 2.0)
    x, z = exact_qp(P, q, G, h)
    answers = [
        (x, z),  # exact
        (x + 1e-4, z),  # a little off
        (x * 0.5, None),  # suboptimal, recovered multipliers
        (x, -z - 0.1),  # wrong sign
    ]
    for xa, za in answers:
        zb = None if za is None else np.zeros(3)
        base = certify(P, q, G, h, lb=lb, ub=ub, x=xa, z=za, z_box=zb, tol=1e-6)
        sc = certify(weight * P, weight * q, G, h, lb=lb, ub=ub, x=xa, z=None if za is None else weight * za,
                     z_box=zb, tol=1e-6)
        assert sc.ok == base.ok
        for f in ("primal", "stationarity", "dual_sign", "complementarity"):
            assert getattr(sc, f) == pytest.approx(getattr(base, f), rel=1e-6, abs=1e-14), f
        assert sc.scale == pytest.approx(weight * base.scale, rel=1e-9)


def test_zero_row_with_negative_h_is_infeasible_whatever_x():
    P, q = np.eye(2), np.zeros(2)
    G, h = np.zeros((1, 2)), np.array([-0.5])
    c = certify(P, q, G, h, x=[0.0, 0.0], tol=1e-6)
    assert not c.ok and c.primal == pytest.approx(1.0) and "row 0" in c.reason
    assert c.active == ()  # a violated row is not listed as active


def test_equalities_have_free_multipliers():
    # min |x|^2 s.t. x0 + x1 = 2: x = (1, 1), y = -2 (free sign)
    P, q = 2 * np.eye(2), np.zeros(2)
    A, b = np.array([[1.0, 1.0]]), np.array([2.0])
    c = certify(P, q, A=A, b=b, x=[1.0, 1.0], tol=TOL)
    assert c.ok and c.y == pytest.approx((-2.0,))
    assert certify(P, q, A=A, b=b, x=[1.0, 1.0], y=[-2.0], tol=TOL).ok
    # x0 + x1 = -2: y = +2, also fine
    assert certify(P, q, A=A, b=-b, x=[-1.0, -1.0], y=[2.0], tol=TOL).ok
    c = certify(P, q, A=A, b=b, x=[2.0, 0.0], tol=TOL)  # feasible, not optimal
    assert not c.ok and "stationarity" in c.reason
    c = certify(P, q, A=A, b=b, x=[1.0, 0.9], tol=TOL)  # infeasible
    assert not c.ok and "equality 0" in c.reason


def test_equality_and_rows_with_nnls_recovery():
    # min |x - (2, 2, 2)|^2 s.t. x0 + x1 + x2 = 3, x0 <= 0.5, x1 <= 0.5 (and a redundant copy)
    P, q = 2 * np.eye(3), -4.0 * np.ones(3)
    A, b = np.ones((1, 3)), np.array([3.0])
    G = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 1.0, 0]])
    h = np.array([0.5, 0.5, 0.5])
    x = np.array([0.5, 0.5, 2.0])  # x2 = 2, y = 0; rows 0,1 with z = 3 (shared by the copy)
    c = certify(P, q, G, h, A, b, x=x, tol=TOL)
    assert c.ok, c.reason
    assert min(c.z) >= 0.0 and c.z[0] == pytest.approx(3.0) and c.z[1] + c.z[2] == pytest.approx(3.0)


def test_infinite_h_drops_the_row_and_a_multiplier_on_it_is_caught():
    P, q = 2 * np.eye(2), np.zeros(2)
    G, h = np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([np.inf, 1.0])
    assert certify(P, q, G, h, x=[0.0, 0.0], tol=TOL).ok
    c = certify(P, q, G, h, x=[0.0, 0.0], z=[1e-3, 0.0], tol=TOL)
    assert not c.ok  # stationarity (the multiplier has nothing to balance) and complementarity
    assert c.complementarity > TOL


def test_sparse_input_equals_dense():
    rng = np.random.default_rng(7)
    P, q, G, h = random_qp(rng)
    x, _ = exact_qp(P, q, G, h)
    d = certify(P, q, G, h, x=x, tol=TOL)
    s = certify(sp.csc_matrix(P), q, sp.csr_matrix(G), h, x=x, tol=TOL)
    assert d == s


def test_reference_problems_certified():
    for ref in reference_problems():
        if ref.status is not Status.OPTIMAL:
            continue
        c = certify_problem(ref.problem, np.array(ref.x), tol=1e-9)
        assert c.ok, (ref.name, c.reason)


def test_certify_problem_reads_the_fields():
    prob = QPProblem(2 * np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [-1.0], lb=[-5, -5], ub=[5, 5])
    c = certify_problem(prob, [-0.5, -0.5], tol=TOL)
    assert isinstance(c, Certificate) and c.ok and c.active == (0,)
    assert not certify_problem(prob, [0.0, 0.0], tol=TOL).ok


def test_bad_input_is_refused():
    P, q = np.eye(2), np.zeros(2)
    with pytest.raises(InvalidInputError):
        certify(P, q, x=[0.0, 0.0], tol=0.0)
    with pytest.raises(InvalidInputError):
        certify(P, q, x=[math.nan, 0.0], tol=1e-6)
    with pytest.raises(InvalidInputError):
        certify(P, q, G=[[1.0, 0.0]], x=[0.0, 0.0], tol=1e-6)
    with pytest.raises(ShapeError):
        certify(P, q, x=[0.0, 0.0, 0.0], tol=1e-6)
    with pytest.raises(ShapeError):
        certify(P, q, [[1.0, 0.0]], [1.0], x=[0.0, 0.0], z=[1.0, 2.0], tol=1e-6)


def test_wrong_sign_on_a_corner_is_named_a_dual_sign_failure():
    # min |x|^2 s.t. x0 <= 1, x1 <= 1: optimum 0; the corner (1, 1) balances only with z = -2
    P, q = 2 * np.eye(2), np.zeros(2)
    G, h = np.eye(2), np.ones(2)
    c = certify(P, q, G, h, x=[1.0, 1.0], tol=TOL)
    assert not c.ok and c.recovered and c.stationarity < TOL
    assert c.dual_sign == pytest.approx(1.0) and "dual sign" in c.reason
    assert c.z == pytest.approx((-2.0, -2.0))
    # a corner that does bind: min |x - (3, 3)|^2, z = (4, 4)
    c = certify(P, -6.0 * np.ones(2), G, h, x=[1.0, 1.0], tol=TOL)
    assert c.ok and c.z == pytest.approx((4.0, 4.0)) and c.active == (0, 1)
    # a redundant third row through the corner: LS is underdetermined, NNLS finds z >= 0
    G3, h3 = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), np.array([1.0, 1.0, 2.0])
    c = certify(P, -6.0 * np.ones(2), G3, h3, x=[1.0, 1.0], tol=TOL)
    assert c.ok, c.reason
    assert min(c.z) >= 0.0


@pytest.mark.parametrize("seed", range(30))
def test_one_row_fast_path_equals_the_general_routine(seed):
    from hcbf_qp.certificate import _certify_lists, _certify_row

    rng = np.random.default_rng(300 + seed)
    k = int(rng.integers(1, 4))
    M = rng.normal(size=(k, k))
    P = (M @ M.T + 0.1 * np.eye(k)) * 10.0 ** rng.uniform(-6, 6)
    q = rng.normal(size=k) * float(np.abs(P).max()) * rng.integers(0, 2)
    a = rng.normal(size=k) * rng.integers(0, 2, size=k) * 10.0 ** rng.uniform(-3, 3)
    b = float(rng.normal()) * 10.0 ** rng.uniform(-3, 3)
    feasible = a.any() or b >= 0
    x, z = exact_qp(P, q, a.reshape(1, -1), np.array([b])) if feasible else (np.zeros(k), np.zeros(1))
    for xa in (x, x + rng.normal(size=k) * 1e-6, x * 0.9, -x):
        for za in (None, float(z[0]), -1.0, 0.0):
            fast = _certify_row(P.tolist(), q.tolist(), xa.tolist(), a.tolist(), b, za, 1e-7)
            Pd = np.diag(np.diag(P))  # the diagonal shortcut, on the diagonal part of P
            diag = _certify_row(Pd.tolist(), q.tolist(), xa.tolist(), a.tolist(), b, za, 1e-7,
                                float(np.abs(Pd).max()), np.diag(P).tolist())
            assert diag == _certify_row(Pd.tolist(), q.tolist(), xa.tolist(), a.tolist(), b, za, 1e-7)
            full = _certify_lists(P.tolist(), q.tolist(), xa.tolist(), [a.tolist()], [b], [], [],
                                  [-np.inf] * k, [np.inf] * k, None if za is None else [za], None,
                                  None if za is None else [0.0] * k, 1e-7)
            assert fast == full


@pytest.mark.parametrize("seed", range(40))
def test_two_input_residuals_equal_the_loop_bit_for_bit(seed):
    # _residuals2 (the shield's closed form and fused steps read it without a Certificate) against
    # the general routine on the same diagonal problem: every residual, the scale and the slack
    from hcbf_qp.certificate import _certify_lists, _residuals2

    rng = np.random.default_rng(900 + seed)
    pd = np.abs(rng.normal(size=2)) * 10.0 ** rng.uniform(-6, 6) + 1e-9
    q = (rng.normal(size=2) * pd.max() * rng.integers(0, 2)).tolist()
    a = (rng.normal(size=2) * rng.integers(0, 2, size=2) * 10.0 ** rng.uniform(-3, 3)).tolist()
    b = float(rng.normal()) * 10.0 ** rng.uniform(-3, 3) * rng.integers(0, 2)
    P = np.diag(pd)
    feasible = any(a) or b >= 0
    x, z = exact_qp(P, np.array(q), np.array([a]), np.array([b])) if feasible else (np.zeros(2), np.zeros(1))
    for xa in (x, x + rng.normal(size=2) * 1e-6, x * 0.9, -x, np.array([0.0, -0.0])):
        for za in (float(z[0]), -1.0, 0.0, -0.0, 1e300):
            primal, stat, dual, comp, scale, s = _residuals2(q, xa.tolist(), a, b, za, float(pd.max()),
                                                             pd.tolist())
            full = _certify_lists(P.tolist(), q, xa.tolist(), [a], [b], [], [], None, None, [za], None, None,
                                  1e-7)
            got = (primal, stat, dual, comp, scale)
            want = (full.primal, full.stationarity, full.dual_sign, full.complementarity, full.scale)
            assert [math.copysign(1.0, v) for v in got] == [math.copysign(1.0, v) for v in want]
            assert got == want
            assert ((-1e-7 <= s <= 1e-7) == (full.active == (0,)))
            if not any(q):  # q = None: the zero linear term, the same bits
                assert _residuals2(None, xa.tolist(), a, b, za, float(pd.max()), pd.tolist()) == (*got, s)


def test_two_sided_rows_have_signed_multipliers():
    # min |x - (3, -3)|^2 s.t. -1 <= x0 + 0 x1 <= 1 and -1 <= x1 <= 1 (as rows): x = (1, -1), z = (4, -4)
    P, q = 2 * np.eye(2), np.array([-6.0, 6.0])
    G, h, hl = np.eye(2), np.ones(2), -np.ones(2)
    c = certify(P, q, G, h, hl=hl, x=[1.0, -1.0], tol=TOL)
    assert c.ok and c.z == pytest.approx((4.0, -4.0)) and c.active == (0, 1)
    assert certify(P, q, G, h, hl=hl, x=[1.0, -1.0], z=[4.0, -4.0], tol=TOL).ok
    c = certify(P, q, G, h, hl=hl, x=[1.0, -1.0], z=[4.0, 4.0], tol=TOL)  # pushes at the wrong side
    assert not c.ok
    c = certify(P, q, G, h, hl=hl, x=[1.0, -1.2], tol=TOL)  # below the lower side
    assert not c.ok and "row 3" in c.reason  # row r + 1: row 1's lower side
    # a lower side of -inf is no row; the upper side still binds
    assert certify(P, q, G, h, hl=[-np.inf, -1.0], x=[1.0, -1.0], tol=TOL).ok
    with pytest.raises(InvalidInputError):
        certify(P, q, G, h, hl=[2.0, -1.0], x=[1.0, -1.0], tol=TOL)


def test_one_row_as_a_vector_and_scalar_h():
    P, q = 2 * np.eye(2), np.zeros(2)
    c = certify(P, q, np.array([1.0, 1.0]), -1.0, x=[-0.5, -0.5], tol=TOL)
    assert c.ok and c.z == pytest.approx((1.0,)) and c.active == (0,)
    c = certify(P, q, [1.0, 1.0], [-1.0], x=[-0.5, -0.4], tol=TOL)
    assert not c.ok and "row 0" in c.reason
    c = certify(P, q, A=[1.0, -1.0], b=0.0, x=[0.0, 0.0], tol=TOL)  # one equality as a vector
    assert c.ok and c.y == pytest.approx((0.0,))
    with pytest.raises(ShapeError):
        certify(P, q, np.ones((1, 1, 2)), [1.0], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, [[1.0, 0.0, 0.0]], [1.0], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, [[1.0, 0.0]], [1.0, 2.0], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, A=[[1.0, 0.0]], b=[1.0, 2.0], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, lb=[0.0], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(np.eye(3), q, x=[0.0, 0.0], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, x=[[0.0, 0.0]], tol=TOL)
    with pytest.raises(ShapeError):
        certify(P, q, x=["a", 0.0], tol=TOL)
    with pytest.raises(InvalidInputError):
        certify(P, q, x=[np.inf, 0.0], tol=TOL)
    with pytest.raises(InvalidInputError):
        certify(P, q, x=[0.0, 0.0], tol=np.inf)
    with pytest.raises(InvalidInputError):
        certify(P, q, A=[[1.0, 0.0]], x=[0.0, 0.0], tol=TOL)
    with pytest.raises(InvalidInputError):
        certify(P, [np.nan, 0.0], x=[0.0, 0.0], tol=TOL)
    # empty G (no rows) is no rows
    assert certify(P, q, np.zeros((0, 2)), np.zeros(0), x=[0.0, 0.0], tol=TOL).ok


# ---------------------------------------------------------------------------
# residuals by hand: each formula of the module docstring, exact values
# ---------------------------------------------------------------------------


def _residuals(c):
    return c.primal, c.stationarity, c.dual_sign, c.complementarity


def test_row_residuals_by_hand():
    # P = 2I, x = (1, -1): Px = (2, -2). Row 0: 2*1 - 1 = 1 > 0, scale max(2, 1) = 2 -> 0.5.
    # Row 1: -1 - 5 = -6, slack 6 / max(1, 5) = 1.2. z = (-0.5, 0.25): S = max(2, 0, 1, 0.25, 2) = 2;
    # res = (2 - 1, -2 + 0.25) -> 1.75 / 2 = 0.875 at x1; dual 0.5 * 2 / 2 = 0.5 at row 0;
    # complementarity 0.25 * 1 / 2 * 1.2 = 0.15 at row 1.
    c = certify(2 * np.eye(2), [0.0, 0.0], [[2.0, 0.0], [0.0, 1.0]], [1.0, 5.0], x=[1.0, -1.0],
                z=[-0.5, 0.25], tol=1e-3)
    assert _residuals(c) == pytest.approx((0.5, 0.875, 0.5, 0.15), rel=1e-12)
    assert c.scale == 2.0 and not c.ok
    assert "primal feasibility 0.5 at row 0" in c.reason and "stationarity 0.875 at x1" in c.reason
    assert "dual sign 0.5 at row 0" in c.reason and "complementarity 0.15 at row 1" in c.reason
    assert "(recovered" not in c.reason and "tolerance 0.001" in c.reason
    # |h| > |G| and h < 0: G = (1, 0), h = -4, x0 = -3: (-3 + 4) / 4 = 0.25
    c = certify(2 * np.eye(2), [0.0, 0.0], [[1.0, 0.0]], [-4.0], x=[-3.0, 0.0], z=[0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.25, rel=1e-12)
    # the gradient scale takes |q|: q = (10, 0), x = 0: S = max(0, 10, 2) = 10, stationarity 1
    c = certify(2 * np.eye(2), [10.0, 0.0], x=[0.0, 0.0], tol=1e-3)
    assert c.scale == 10.0 and c.stationarity == pytest.approx(1.0) and "at x0" in c.reason
    # and |Px| when it is largest: x = (0, 30): S = 60, res = 60 -> 1 at x1
    c = certify(2 * np.eye(2), [1.0, 0.0], x=[0.0, 30.0], tol=1e-3)
    assert c.scale == 60.0 and c.stationarity == pytest.approx(1.0) and "at x1" in c.reason
    # a zero row with h = 0 holds (scale 1), and is active
    c = certify(2 * np.eye(2), [0.0, 0.0], [[0.0, 0.0]], [0.0], x=[0.0, 0.0], tol=1e-9)
    assert c.ok and c.active == (0,)


def test_equality_residuals_by_hand():
    # A = (1, 1), b = 4, x = (1, 1): |2 - 4| / max(1, 4) = 0.5; y = 2: S = max(2, 2, 2) = 2,
    # res = (2 + 2, 2 + 2): 2.0
    c = certify(2 * np.eye(2), [0.0, 0.0], A=[[1.0, 1.0]], b=[4.0], x=[1.0, 1.0], y=[2.0], tol=1e-3)
    assert _residuals(c) == pytest.approx((0.5, 2.0, 0.0, 0.0), rel=1e-12)
    assert "at equality 0" in c.reason
    # |b| < |A|: A = (4, 0), b = 1, x = (0.5, 0): |2 - 1| / 4 = 0.25
    c = certify(2 * np.eye(2), [0.0, 0.0], A=[[4.0, 0.0]], b=[1.0], x=[0.5, 0.0], y=[0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.25, rel=1e-12)
    # a zero equality row with b = 0 holds
    assert certify(2 * np.eye(2), [0.0, 0.0], A=[[0.0, 0.0]], b=[0.0], x=[0.0, 0.0], tol=1e-9).ok


def test_bound_residuals_by_hand():
    P, q = 2 * np.eye(2), [0.0, 0.0]
    lb, ub = [-5.0, -0.5], [5.0, 0.25]
    # x = (-5.5, 0.5): lower 0 by 0.5 / 5 = 0.1; upper 1 by 0.25 / 1 = 0.25 (the worst)
    c = certify(P, q, lb=lb, ub=ub, x=[-5.5, 0.5], z_box=[0.0, 0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.25, rel=1e-12) and "upper bound of x1" in c.reason
    c = certify(P, q, lb=lb, ub=ub, x=[-5.6, 0.3], z_box=[0.0, 0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.12, rel=1e-12) and "lower bound of x0" in c.reason
    # bounds beyond +-1 on the other side: lb = 2, x = 1.5: 0.25; ub = -2, x = -1.5: 0.25
    c = certify(P, q, lb=[2.0, -np.inf], ub=[np.inf, -2.0], x=[1.5, -1.9], z_box=[0.0, 0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.25, rel=1e-12) and "lower bound of x0" in c.reason
    c = certify(P, q, lb=[2.0, -np.inf], ub=[np.inf, -2.0], x=[2.1, -1.5], z_box=[0.0, 0.0], tol=1e-3)
    assert c.primal == pytest.approx(0.25, rel=1e-12) and "upper bound of x1" in c.reason
    # multipliers on slack bounds: x = (-4, 0): lower slack 1/5 = 0.2, upper slack 0.25 / 1;
    # z_box = (-1, 3): Px = (-8, 0), S = max(8, 3, 2) = 8; res = (-9, 3) -> 1.125 at x0;
    # complementarity max(1/8 * 0.2, 3/8 * 0.25) = 0.09375 at the upper bound of x1
    c = certify(P, q, lb=lb, ub=ub, x=[-4.0, 0.0], z_box=[-1.0, 3.0], tol=1e-3)
    assert _residuals(c) == pytest.approx((0.0, 1.125, 0.0, 0.09375), rel=1e-12)
    assert c.scale == 8.0 and "complementarity 0.0938 at upper bound of x1" in c.reason
    c = certify(P, q, lb=lb, ub=ub, x=[-4.0, 0.0], z_box=[-3.0, 0.5], tol=1e-3)  # the lower one worse
    assert c.complementarity == pytest.approx(3 / 8 * 0.2, rel=1e-12) and "lower bound of x0" in c.reason
    # a multiplier against a side without a bound: |z| / S, S = max(0, 0.5, 2) = 2
    for zb, side in ((0.5, "upper"), (-0.5, "lower")):
        c = certify(P, q, lb=[-np.inf, -1.0], ub=[np.inf, 1.0], x=[0.0, 0.0], z_box=[zb, 0.0], tol=1e-3)
        assert c.dual_sign == pytest.approx(0.25) and f"{side} bound of x0 (none)" in c.reason
    # active bounds, exactly on and within tol, not when violated
    c = certify(P, q, lb=[-1.0, -1.0], ub=[1.0, 1.0], x=[1.0, -1.0 - 1e-12], z_box=[-2.0, 2.0], tol=1e-9)
    assert c.active_upper == (0,) and c.active_lower == (1,)
    c = certify(P, q, lb=[-1.0, -1.0], ub=[1.0, 1.0], x=[1.0, -1.1], z_box=[-2.0, 2.0], tol=1e-9)
    assert c.active_lower == ()


def test_near_active_threshold_for_recovery():
    # min |x - (2, 0)|^2, x0 <= 1; tol 1e-6: default active_tol = min(1e-2, max(1e-3, 1e-5)) = 1e-3
    P, q, G, h = 2 * np.eye(2), [-4.0, 0.0], [[1.0, 0.0]], [1.0]
    c = certify(P, q, G, h, x=[1.0 - 5e-4, 0.0], tol=1e-6)  # slack 5e-4: near-active, z = 2.001
    assert c.z == pytest.approx((2.001,)) and c.scale == 4.0
    assert c.stationarity == pytest.approx(0.0, abs=1e-15)
    assert c.complementarity == pytest.approx(2.001 / 4 * 5e-4, rel=1e-9)
    c = certify(P, q, G, h, x=[1.0 - 5e-3, 0.0], tol=1e-6)  # slack 5e-3: not near-active, z = 0
    assert c.z == (0.0,) and c.stationarity == pytest.approx(2.01 / 4, rel=1e-12)
    c = certify(P, q, G, h, x=[1.0 - 5e-3, 0.0], tol=1e-6, active_tol=1e-2)
    assert c.z == pytest.approx((2.01,)) and c.complementarity == pytest.approx(2.01 / 4 * 5e-3, rel=1e-9)
    # a loose tolerance caps the threshold at 1e-2
    c = certify(P, q, G, h, x=[1.0 - 2e-2, 0.0], tol=0.5)
    assert c.z == (0.0,)
    c = certify(P, q, G, h, x=[1.0 - 5e-3, 0.0], tol=0.5)
    assert c.z != (0.0,)
    # bounds near-active the same way
    c = certify(P, q, lb=[-5.0, -5.0], ub=[1.0, 5.0], x=[1.0 - 5e-4, 0.0], tol=1e-6)
    assert c.z_box == pytest.approx((2.001, 0.0))
    c = certify(P, [4.0, 0.0], lb=[-1.0, -5.0], ub=[5.0, 5.0], x=[-1.0 + 5e-4, 0.0], tol=1e-6)
    assert c.z_box == pytest.approx((-2.001, 0.0))


def test_nnls_recovery_with_free_equality_multipliers():
    # min |x - (1, 1)|^2 s.t. x0 + x1 = 0, x0 <= 0, -x1 <= 0: x = 0 with y = 2, z = 0. The
    # least-squares multipliers (y, z) = (4/3, 2/3, -2/3) have a wrong sign; NNLS (y split in
    # two) finds the valid ones.
    P, q = 2 * np.eye(2), [-2.0, -2.0]
    G, h, A, b = [[1.0, 0.0], [0.0, -1.0]], [0.0, 0.0], [[1.0, 1.0]], [0.0]
    c = certify(P, q, G, h, A, b, x=[0.0, 0.0], tol=1e-9)
    assert c.ok, c.reason
    assert c.y == pytest.approx((2.0,), abs=1e-9) and c.z == pytest.approx((0.0, 0.0), abs=1e-9)
    # q = (-2, 6): along the feasible direction (-1, 1) the gradient rises (g.d = 8): optimal
    c = certify(P, [-2.0, 6.0], G, h, A, b, x=[0.0, 0.0], tol=1e-9)
    assert c.ok and min(c.z) >= 0.0
    # q = (2, -2): g.d = -4, x = 0 is not optimal (x = (-t, t) improves)
    c = certify(P, [2.0, -2.0], G, h, A, b, x=[0.0, 0.0], tol=1e-9)
    assert not c.ok and c.recovered


# ---------------------------------------------------------------------------
# what the mutation run (tools/mutate.py --modules hcbf_qp.certificate) found untested
# ---------------------------------------------------------------------------


def test_a_number_stands_for_a_vector_and_a_vector_for_one_row():
    # min (x - 1)^2 as P = [2], q = -2 given as a vector and a number; x a number
    assert certify([2.0], -2.0, x=1.0, tol=TOL).ok
    c = certify([2.0], -2.0, [1.0], 0.5, x=0.5, tol=TOL)  # x <= 0.5: z = 1
    assert c.ok and c.z == pytest.approx((1.0,)) and c.active == (0,)
    c = certify([2.0], -2.0, x=0.5, tol=TOL)
    assert not c.ok and "stationarity" in c.reason


def test_a_missing_partner_is_named():
    P, q = 2 * np.eye(2), np.zeros(2)
    for kw, missing in (({"G": [[1.0, 0.0]]}, "h"), ({"h": [1.0]}, "G"), ({"A": [[1.0, 0.0]]}, "b"),
                        ({"b": [1.0]}, "A")):
        with pytest.raises(InvalidInputError) as err:
            certify(P, q, x=[0.0, 0.0], tol=TOL, **kw)
        assert err.value.argument == missing


def test_a_two_sided_row_with_equal_sides_and_small_multipliers_of_either_sign():
    # min |x - t|^2 s.t. 0 <= x0 <= 0, -1 <= x1 <= 1: x = (0, t1), z0 = 2 t0 (either sign, |z0| < 1)
    P = 2 * np.eye(2)
    G, h, hl = np.eye(2), np.array([0.0, 1.0]), np.array([0.0, -1.0])
    for t0 in (0.3, -0.3):
        q = -2.0 * np.array([t0, -0.2])
        x = [0.0, -0.2]
        c = certify(P, q, G, h, hl=hl, x=x, tol=TOL)
        assert c.ok, c.reason
        assert c.z == pytest.approx((2 * t0, 0.0), abs=1e-12) and c.active == (0,)
        assert certify(P, q, G, h, hl=hl, x=x, z=[2 * t0, 0.0], tol=TOL).ok
        c = certify(P, q, G, h, hl=hl, x=x, z=[-2 * t0, 0.0], tol=TOL)  # the wrong side's sign
        assert not c.ok


def test_bound_scale_is_max_one_abs_bound_on_either_side_of_zero():
    P, q = 2 * np.eye(1), [0.0]
    for lo, x, want in ((0.0, 0.3, 0.0), (0.5, 0.7, 0.0), (0.5, 0.4, 0.1), (1.5, 1.2, 0.2), (-0.5, -0.6, 0.1),
                        (-1.5, -1.8, 0.2), (0.0, -2e-9, 2e-9)):
        c = certify(P, q, lb=[lo], x=[x], z_box=[2.0 * x], tol=1e-3)
        assert c.primal == pytest.approx(want, rel=1e-9, abs=1e-15), (lo, x)
        c = certify(P, q, ub=[-lo], x=[-x], z_box=[-2.0 * x], tol=1e-3)
        assert c.primal == pytest.approx(want, rel=1e-9, abs=1e-15), (-lo, -x)


def test_a_multiplier_of_exactly_one_counts():
    # min 1/2 x^2 s.t. x = -1: y = 1 exactly
    assert certify([[1.0]], [0.0], A=[[1.0]], b=[-1.0], x=[-1.0], y=[1.0], tol=TOL).ok
    assert not certify([[1.0]], [0.0], A=[[1.0]], b=[-1.0], x=[-1.0], y=[0.0], tol=TOL).ok
    from hcbf_qp.certificate import _certify_row

    # min |x|^2 s.t. x0 <= -0.5: z = 1 exactly (the one-row routine)
    P, q, a = [[2.0, 0.0], [0.0, 2.0]], [0.0, 0.0], [1.0, 0.0]
    assert _certify_row(P, q, [-0.5, 0.0], a, -0.5, 1.0, TOL).ok
    assert not _certify_row(P, q, [-0.5, 0.0], a, -0.5, 0.0, TOL).ok
    c = _certify_row(P, q, [-1.0, 0.0], a, -0.5, 1.0, TOL)  # z = 1 on a slack row
    assert not c.ok and c.complementarity > 0.1 and "complementarity" in c.reason


@pytest.mark.parametrize("seed", range(12))
def test_rows_scaled_with_their_multipliers_leave_every_residual(seed):
    # c_j (G_j, h_j) with z_j / c_j, and the same for equalities: the same problem, the same residuals
    rng = np.random.default_rng(700 + seed)
    k, r, e = 3, 4, 1
    P, q, G, h = random_qp(rng, k, r)
    A = rng.normal(size=(e, k))
    b = A @ rng.normal(size=k)
    x = rng.normal(size=k)
    z = np.abs(rng.normal(size=r)) * rng.integers(0, 2, size=r)
    y = rng.normal(size=e)
    lb, ub = -np.abs(rng.normal(size=k)) - 1.0, np.abs(rng.normal(size=k)) + 1.0
    zb = rng.normal(size=k)
    cg = 10.0 ** rng.uniform(-3, 3, size=r)
    ce = 10.0 ** rng.uniform(-3, 3, size=e)
    base = certify(P, q, G, h, A, b, lb, ub, x=x, z=z, y=y, z_box=zb, tol=1e-3)
    scaled = certify(P, q, G * cg[:, None], h * cg, A * ce[:, None], b * ce, lb, ub, x=x, z=z / cg, y=y / ce,
                     z_box=zb, tol=1e-3)
    assert _residuals(scaled) == pytest.approx(_residuals(base), rel=1e-9, abs=1e-15)
    assert scaled.scale == pytest.approx(base.scale, rel=1e-12) and scaled.ok == base.ok


def test_active_bounds_with_only_one_side_given():
    P = 2 * np.eye(2)
    c = certify(P, [-4.0, 0.0], ub=[1.0, np.inf], x=[1.0, 0.0], tol=TOL)
    assert c.ok and c.active_upper == (0,) and c.active_lower == ()
    c = certify(P, [4.0, 0.0], lb=[-1.0, -np.inf], x=[-1.0, 0.0], tol=TOL)
    assert c.ok and c.active_lower == (0,) and c.active_upper == ()


def test_complementarity_names_the_side_of_a_small_bound_multiplier():
    c = certify(2 * np.eye(2), [0.0, 0.0], lb=[-1.0, -1.0], ub=[1.0, 1.0], x=[0.0, 0.0], z_box=[0.5, 0.0],
                tol=1e-3)
    assert "complementarity" in c.reason and "at upper bound of x0" in c.reason


@pytest.mark.parametrize("one_row", [False, True])
def test_sign_only_failures_and_negligible_wrong_signs(one_row):
    """A recovered one-row fit whose only defect is its sign is a dual-sign failure (with the
    multiplier scale max(S0, |lam| |a|)); a fit that is not stationary keeps lam = 0; a negligible
    wrong-sign multiplier (0 already stationary) is reported as 0."""
    from hcbf_qp.certificate import _certify_row

    def run(P, q, x, a, b, tol=TOL):
        if one_row:
            return _certify_row(P.tolist(), list(q), list(x), list(a), b, None, tol)
        return certify(P, q, [a], [b], x=x, tol=tol)

    P, a = 2 * np.eye(2), [1.0, 0.0]
    # x0 <= 1 at x = (1, 0) with g = (4, 0): lam = -4 > S0 = 2; a gradient residual 3e-9 in x1 is
    # within tol * max(S0, |lam| |a|) = 4e-9 (not within tol * S0 = 2e-9)
    c = run(P, [2.0, 0.0], [1.0, 1.5e-9], a, 1.0)
    assert not c.ok and "dual sign" in c.reason and "stationarity" not in c.reason
    assert c.z == pytest.approx((-4.0,)) and c.scale == 4.0
    # not stationary with the negative fit either: stationarity, lam = 0
    c = run(P, [2.0, 0.0], [1.0, 0.5], a, 1.0)
    assert not c.ok and "stationarity" in c.reason and "dual sign" not in c.reason and c.z == (0.0,)
    # a positive lam < 1 on a non-stationary answer is kept
    c = run(P, [-2.4, -1.0], [1.0, 0.3], a, 1.0)  # target (1.2, 0.5): g = (-0.4, -0.4), lam = 0.4
    assert not c.ok and c.z == pytest.approx((0.4,))
    # g = (1e-8, 0) against S0 = 2e3: 0 is stationary (1e-8 <= tol S0); the fit -1e-8 is reported as 0
    P3 = 2e3 * np.eye(2)
    eps = 5e-12
    c = run(P3, [-2e3 * (1.0 - eps), 0.0], [1.0, 0.0], a, 1.0)
    assert c.ok and c.z == (0.0,)


def test_one_row_routines_default_recovery_threshold():
    from hcbf_qp.certificate import _certify_row

    # as test_near_active_threshold_for_recovery, through the one-row routine
    P, q, a = [[2.0, 0.0], [0.0, 2.0]], [-4.0, 0.0], [1.0, 0.0]
    assert _certify_row(P, q, [1.0 - 5e-4, 0.0], a, 1.0, None, 1e-6).z == pytest.approx((2.001,))
    assert _certify_row(P, q, [1.0 - 5e-3, 0.0], a, 1.0, None, 1e-6).z == (0.0,)  # sqrt(tol) = 1e-3
    assert _certify_row(P, q, [1.0 - 1.5e-2, 0.0], a, 1.0, None, 0.5).z == (0.0,)  # capped at 1e-2
    assert _certify_row(P, q, [1.0 - 5e-3, 0.0], a, 1.0, None, 0.5).z != (0.0,)
    c = certify(np.array(P), q, [a], [1.0], x=[1.0 - 1.5e-2, 0.0], tol=0.5)
    assert c.z == (0.0,)


@pytest.mark.parametrize("seed", range(20))
def test_two_input_fast_path_gives_the_general_certificate(seed):
    # _certify_row with k = 2, z, pdiag and pmax takes the unrolled path; accepted or not, the
    # Certificate is the general routine's (active set included)
    from hcbf_qp.certificate import _certify_row

    rng = np.random.default_rng(1300 + seed)
    pd = np.abs(rng.normal(size=2)) + 0.1
    P = np.diag(pd)
    q = rng.normal(size=2)
    a = rng.normal(size=2)
    b = float(rng.normal())
    x, z = exact_qp(P, q, a.reshape(1, -1), np.array([b]))
    zs = float(z[0])
    cases = [(x, zs), (x + np.array([1e-4, 0.0]) * np.sign(a[0]), zs), (x, zs + 1e-3)]
    for xa, za in cases:
        fast = _certify_row(P.tolist(), q.tolist(), xa.tolist(), a.tolist(), b, za, 1e-9, float(pd.max()),
                            pd.tolist())
        slow = _certify_row(P.tolist(), q.tolist(), xa.tolist(), a.tolist(), b, za, 1e-9)
        assert fast == slow
    ok = _certify_row(P.tolist(), q.tolist(), x.tolist(), a.tolist(), b, float(z[0]), 1e-9, float(pd.max()),
                      pd.tolist())
    assert ok.ok and ok.active == ((0,) if z[0] > 0 else ok.active)
    # primal infeasible by 1e-6 only, stationary with its multiplier, no other defect: refused
    P2, q2, a2 = [[2.0, 0.0], [0.0, 2.0]], [-2.0, 0.0], [1.0, 0.0]
    fast = _certify_row(P2, q2, [1e-6, 0.0], a2, 0.0, 2.0 - 2e-6, 1e-9, 2.0, [2.0, 2.0])
    assert not fast.ok and "primal" in fast.reason and fast.stationarity == 0.0
    assert fast == _certify_row(P2, q2, [1e-6, 0.0], a2, 0.0, 2.0 - 2e-6, 1e-9)


def test_nnls_recovery_with_a_negative_equality_multiplier():
    # the mirror of test_nnls_recovery_with_free_equality_multipliers: min |x + (1, 1)|^2 s.t.
    # x0 + x1 = 0, -x0 <= 0, x1 <= 0: x = 0 with y = -2 (the free multiplier negative), z = 0
    P, q = 2 * np.eye(2), [2.0, 2.0]
    G, h, A, b = [[-1.0, 0.0], [0.0, 1.0]], [0.0, 0.0], [[1.0, 1.0]], [0.0]
    c = certify(P, q, G, h, A, b, x=[0.0, 0.0], tol=1e-9)
    assert c.ok, c.reason
    assert c.y == pytest.approx((-2.0,), abs=1e-9) and c.z == pytest.approx((0.0, 0.0), abs=1e-9)


def test_two_input_fast_path_refuses_each_defect_alone():
    # through the unrolled path (k = 2, z, pdiag, pmax given), each residual failing alone is refused,
    # and the Certificate is the general routine's
    from hcbf_qp.certificate import _certify_row

    P, q, a = [[2.0, 0.0], [0.0, 2.0]], [-2.0, 0.0], [1.0, 0.0]  # min |x - (1, 0)|^2, x0 <= b
    cases = {
        "stationarity": ([0.0, 0.0], 0.0, 2.0 + 1e-3),  # active row, multiplier off
        "dual sign": ([0.0, 0.0], 0.0, -1.0),  # q' = -2 + ... : see below
        "complementarity": ([0.5, 0.0], 1.0, 1.0),  # interior, g = (-1, 0) = -z a with z = 1 on a slack row
    }
    for part, (x, b, z) in cases.items():
        qq = [2.0, 0.0] if part == "dual sign" else q  # target (-1, 0) with x0 <= 0: g = (2, 0), z = -2 fits
        zz = -2.0 if part == "dual sign" else z
        fast = _certify_row(P, qq, x, a, b, zz, 1e-9, 2.0, [2.0, 2.0])
        assert not fast.ok and part in fast.reason, (part, fast.reason)
        assert fast == _certify_row(P, qq, x, a, b, zz, 1e-9)


def test_the_sign_only_floor_is_the_gradient_scale_not_one():
    from hcbf_qp.certificate import _certify_row

    # P = 0.2 I: S0 = 0.2. g = (5e-10, 0) on the active row x0 <= 1: 0 is not stationary within
    # tol * S0 = 2e-10, the fit lam = -5e-10 is: a dual-sign failure (a floor of 1 would call lam = 0
    # stationary enough and report stationarity instead)
    P = [[0.2, 0.0], [0.0, 0.2]]
    q = [-0.2 + 5e-10, 0.0]
    c = _certify_row(P, q, [1.0, 0.0], [1.0, 0.0], 1.0, None, 1e-9)
    assert not c.ok and "dual sign" in c.reason and "stationarity" not in c.reason
    assert c.z == pytest.approx((-5e-10,), rel=1e-6) and c.dual_sign == pytest.approx(2.5e-9, rel=1e-6)

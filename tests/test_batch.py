"""The batched shield against the single-step Shield and an independent exact enumeration."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import batch, batch_active_set
from hcbf_qp.barrier import ZeroingBarrier
from hcbf_qp.batch import BatchShield, solve_batch
from hcbf_qp.dynamics import single_integrator
from hcbf_qp.errors import InvalidInputError, NonFiniteInputError, ShapeError
from hcbf_qp.qp import Status
from hcbf_qp.shield import Shield

LIM = ([-1.0, -1.0], [1.0, 1.0])


def exact(A, b, lo=None, hi=None, d=None, W=None):
    """Independent: every active set of size <= m by its full KKT system, the best KKT point.

    Returns u_b, or None when no KKT point exists (infeasible)."""
    r, m = A.shape
    W = np.eye(m) if W is None else W
    d = np.zeros(m) if d is None else d
    G = [A[j] for j in range(r)]
    h = list(b)
    if lo is not None:
        for k in range(m):
            e = np.zeros(m)
            e[k] = 1.0
            if np.isfinite(lo[k]):
                G.append(-e)
                h.append(-lo[k])
            if np.isfinite(hi[k]):
                G.append(e)
                h.append(hi[k])
    G = np.array(G)
    h = np.array(h)
    best = None
    for size in range(0, m + 1):
        for S in itertools.combinations(range(len(h)), size):
            S = list(S)
            k = len(S)
            KKT = np.zeros((m + k, m + k))
            KKT[:m, :m] = 2 * W
            KKT[:m, m:] = G[S].T
            KKT[m:, :m] = G[S]
            rhs = np.concatenate([2 * W @ d, h[S]])
            if k and np.linalg.matrix_rank(G[S]) < k:
                continue
            sol = np.linalg.solve(KKT, rhs)
            u, lam = sol[:m], sol[m:]
            scale = max(1.0, np.abs(h).max(), np.abs(G).max())
            if (lam >= -1e-9 * scale).all() and (G @ u <= h + 1e-9 * scale).all():
                f = (u - d) @ W @ (u - d)
                if best is None or f < best[0] - 1e-12:
                    best = (f, u)
    return None if best is None else best[1]


def feasible(rng, N, r, m=2, box=1.0):
    """Rows with a known feasible applied input inside the box (so every state is feasible)."""
    A = rng.normal(size=(N, r, m))
    uc = rng.normal(size=(N, m))
    u0 = rng.uniform(-box, box, size=(N, m))
    b = np.einsum("nrk,nk->nr", A, u0 - uc) + rng.exponential(0.5, size=(N, r))
    return A, b, uc


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_matches_independent_enumeration_with_box(r):
    rng = np.random.default_rng(r)
    A, b, uc = feasible(rng, 300, r)
    sol = solve_batch(A, b, u_c=uc, input_limits=LIM)
    assert (sol.code == batch.STATUSES.index(Status.OPTIMAL)).all()
    assert sol.batched.mean() > 0.9  # the vectorised path, not the fallback, answered
    lo, hi = np.array(LIM[0]), np.array(LIM[1])
    for n in range(len(A)):
        ref = exact(A[n], b[n], lo - uc[n], hi - uc[n])
        assert np.abs(sol.u_b[n] - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())


@pytest.mark.parametrize("skip", ["stage15", "stage2"])
def test_each_stage_alone_is_exact(monkeypatch, skip):
    """With stage 1.5 refusing everything, stage 2 answers; with stage 2 refusing too, the Shield does."""

    def refuse(f):
        def g(*args):
            u, cert, resid = f(*args)
            return u, np.zeros_like(cert), resid

        return g

    monkeypatch.setattr(batch_active_set, "_stage15", refuse(batch_active_set._stage15))
    if skip == "stage2":
        monkeypatch.setattr(batch_active_set, "_stage2", refuse(batch_active_set._stage2))
    rng = np.random.default_rng(21)
    A, b, uc = feasible(rng, 150, 3)
    sol = solve_batch(A, b, u_c=uc, input_limits=LIM)
    two = sol.active_rows.sum(axis=1) == 2
    assert two.any()
    if skip == "stage2":
        assert not sol.batched[two].any()  # the single-step shield answered those
    else:
        assert sol.batched.all()
    assert sol.ok.all()
    lo, hi = np.array(LIM[0]), np.array(LIM[1])
    tol = 1e-9 if skip == "stage15" else 1e-6  # casadi_daqp's stated tolerance for the fallback
    for n in range(len(A)):
        ref = exact(A[n], b[n], lo - uc[n], hi - uc[n])
        assert np.abs(sol.u_b[n] - ref).max() <= tol * max(1.0, np.abs(ref).max())


def test_every_active_set_size_occurs_and_active_flags_are_right():
    rng = np.random.default_rng(7)
    A, b, uc = feasible(rng, 2000, 4)
    sol = solve_batch(A, b, u_c=uc, input_limits=LIM)
    counts = np.bincount(sol.active_rows.sum(axis=1), minlength=3)
    assert counts[0] > 0 and counts[1] > 0 and counts[2] > 0
    # an active flag means equality; an inactive row holds strictly
    K = sol.active_rows.shape[1]
    assert K == 4 + 4 and sol.constraint_names[4:] == ("u_min[0]", "u_max[0]", "u_min[1]", "u_max[1]")
    res = np.einsum("nrk,nk->nr", A, sol.u_b) - b
    sc = np.maximum(np.abs(A).max(axis=2), np.abs(b))
    assert (np.abs(res[sol.active_rows[:, :4]] / sc[sol.active_rows[:, :4]]) <= 1e-11).all()
    assert (res[~sol.active_rows[:, :4]] < 0).all()


def test_one_row_is_the_shields_closed_form_bit_for_bit():
    rng = np.random.default_rng(1)
    N = 500
    A = rng.normal(size=(N, 2))
    b = rng.normal(size=N)
    sol = solve_batch(A, b)
    sh = Shield(batch._RawRows(1, 2), backend="closed_form")
    for n in range(N):
        s = sh.step([0.0], [0.0, 0.0], {"A": A[n][None, :], "b": b[n : n + 1]}, {})
        assert np.array_equal(s.u_b, sol.u_b[n])
        assert bool(sol.active_rows[n, 0]) == (s.active_rows == ("row",))
    assert sol.batched.all()


def test_weighted_reference_objective_matches_enumeration():
    rng = np.random.default_rng(3)
    A, b, uc = feasible(rng, 200, 3)
    uref = rng.normal(size=uc.shape)
    W = np.array([[2.0, 0.5], [0.5, 1.0]])
    sol = solve_batch(A, b, u_c=uc, input_limits=LIM, weight=W, u_ref=uref)
    lo, hi = np.array(LIM[0]), np.array(LIM[1])
    for n in range(len(A)):
        ref = exact(A[n], b[n], lo - uc[n], hi - uc[n], d=uref[n] - uc[n], W=W)
        assert np.abs(sol.u_b[n] - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())
    # one row, no limits, a diagonal weight: the closed form with W
    sol1 = solve_batch(A[:, 0, :], b[:, 0], u_c=uc, weight=[3.0, 0.5], u_ref=uref)
    for n in range(len(A)):
        ref = exact(A[n, :1], b[n, :1], d=uref[n] - uc[n], W=np.diag([3.0, 0.5]))
        assert np.abs(sol1.u_b[n] - ref).max() <= 1e-10 * max(1.0, np.abs(ref).max())


def test_adversarial_states():
    """Zero rows, infeasible boxes and row pairs, duplicate rows, a degenerate vertex, extreme scales."""
    A = np.zeros((8, 3, 2))
    b = np.zeros((8, 3))
    # 0: a zero row with b >= 0 (always holds) and a plain active row
    A[0] = [[0, 0], [1, 0], [0, 1]]
    b[0] = [1.0, -0.5, 2.0]
    # 1: a zero row with b < 0: infeasible
    A[1] = [[0, 0], [1, 0], [0, 1]]
    b[1] = [-1.0, 1.0, 1.0]
    # 2: a row that no input in the box satisfies (u_0 <= -2 with u_0 >= -1)
    A[2] = [[1, 0], [0, 1], [0, 1]]
    b[2] = [-2.0, 1.0, 1.0]
    # 3: two rows conflicting inside the box (u_0 + u_1 <= -0.5 and -(u_0 + u_1) <= -0.5)
    A[3] = [[1, 1], [-1, -1], [0, 1]]
    b[3] = [-0.5, -0.5, 1.0]
    # 4: the same row three times (ties)
    A[4] = [[1, 1], [1, 1], [1, 1]]
    b[4] = [-1.0, -1.0, -1.0]
    # 5: a degenerate vertex: three rows through (-0.5, -0.5)
    A[5] = [[1, 0], [0, 1], [1, 1]]
    b[5] = [-0.5, -0.5, -1.0]
    # 6: rows at scale 1e8 and 1e-8 (equilibrated: the same geometry)
    A[6] = [[1e8, 0], [0, 1e-8], [0, 0]]
    b[6] = [-0.25e8, -0.5e-8, 0.0]
    # 7: an equality by two opposite rows (u_0 = 0.3)
    A[7] = [[1, 0], [-1, 0], [0, 0]]
    b[7] = [0.3, -0.3, 1.0]
    sol = solve_batch(A, b, input_limits=LIM)
    st = sol.status
    assert st[0] is Status.OPTIMAL and np.allclose(sol.u_b[0], [-0.5, 0.0], atol=1e-15)
    assert st[1] is Status.INFEASIBLE and st[2] is Status.INFEASIBLE and st[3] is Status.INFEASIBLE
    assert not sol.ok[1:4].any() and (sol.u_b[1:4] == 0).all() and all(n in sol.messages for n in (1, 2, 3))
    assert np.allclose(sol.u_b[4], [-0.5, -0.5], atol=1e-15)
    assert np.allclose(sol.u_b[5], [-0.5, -0.5], atol=1e-15)
    assert np.allclose(sol.u_b[6], [-0.25, -0.5], atol=1e-14)
    assert np.allclose(sol.u_b[7], [0.3, 0.0], atol=1e-15)
    assert sol.ok[[0, 4, 5, 6, 7]].all()
    assert np.isfinite(sol.u_b).all()


def test_three_active_constraints_fall_back_to_the_shield():
    """m = 3 with the optimum at a corner of the box: three active constraints, answered by the shield."""
    A = np.array([[[1.0, 1.0, 1.0]], [[0.0, 0.0, 1.0]]])
    b = np.array([[-10.0], [5.0]])
    lim = ([-1.0] * 3, [1.0] * 3)
    sol = solve_batch(A, b, input_limits=lim)
    assert sol.batched.all()  # state 0 certified infeasible by the batch, state 1 optimal
    assert sol.status[0] is Status.INFEASIBLE  # sum >= -3 within the box
    b2 = np.array([[-3.0], [5.0]])  # now exactly the corner (-1, -1, -1)
    sol2 = solve_batch(A, b2, input_limits=lim)
    assert sol2.status[0] in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)
    assert np.allclose(sol2.u_b[0], [-1, -1, -1], atol=1e-6)
    names = {nm for nm, a in zip(sol2.constraint_names, sol2.active_rows[0]) if a}
    assert {"row", "u_min[0]", "u_min[1]", "u_min[2]"} <= names
    # three rows u_k <= -1: the optimum (-1, -1, -1) has three active constraints, which no
    # candidate of at most two reaches: the certificate refuses, the single step answers
    sol3 = solve_batch(np.eye(3)[None], -np.ones((1, 3)), backend="casadi_daqp")
    assert not sol3.batched[0] and sol3.status[0] is Status.OPTIMAL
    assert np.allclose(sol3.u_b[0], [-1.0, -1.0, -1.0], atol=1e-9) and sol3.active_rows[0].all()


def test_certificate_rejects_a_wrong_answer():
    rng = np.random.default_rng(5)
    A, b, uc = feasible(rng, 64, 2)
    prob = batch._Problem(A, b, uc, (np.array(LIM[0]), np.array(LIM[1])), np.eye(2), None, ("r0", "r1"))
    good_u, good_cert, _, _ = prob.solve(1e-11)
    assert good_cert.all()
    # the same enumeration with its selection sabotaged: the empty set everywhere
    G = np.zeros((7, 2, 64))
    h = np.zeros((7, 64))
    sc = np.maximum(np.abs(A).max(axis=2), np.abs(b))
    G[:2] = (A / sc[:, :, None]).transpose(1, 2, 0)
    h[:2] = (b / sc).T
    for j, (k, sign) in enumerate([(0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0)], start=2):
        G[j, k] = sign
        h[j] = 1.0 - sign * uc[:, k]  # sign * u_b[k] <= sign * (sign * 1 - u_c[k])
    K = 6
    idx = np.full(64, K)
    zero = np.zeros(64)
    d = np.zeros((2, 64))
    _, cert, _ = batch._certify(G, h, d, np.eye(2), G, idx, idx, zero, zero, 1e-11)
    needs = np.abs(good_u).max(axis=1) > 1e-9  # states whose answer is not u_b = 0
    assert needs.any() and not cert[needs].any() and cert[~needs].all()
    # a right active set with a wrong multiplier is refused too
    n = int(np.flatnonzero(needs)[0])
    _, cert1, _ = batch._certify(G[:, :, n : n + 1], h[:, n : n + 1], d[:, :1], np.eye(2), G[:, :, n : n + 1],
                                 np.array([0]), np.array([K]), np.array([-0.1]), np.array([0.0]), 1e-11)
    assert not cert1[0]


def _zeroing_shield(**kw):
    zb = ZeroingBarrier.from_function(
        lambda x, c: 1.0 - ca.sumsqr(x - c), single_integrator(2), {"c": 2},
        constant=("c",), gamma=2.0, name="disk",
    )
    return Shield(zb, **kw)


def test_batch_shield_matches_single_steps():
    rng = np.random.default_rng(11)
    sh = _zeroing_shield(input_limits=LIM, backend="casadi_daqp")
    N = 400
    X = rng.uniform(-0.9, 0.9, size=(N, 2)) * 0.7
    UC = rng.normal(size=(N, 2)) * 2.0
    C = rng.normal(size=(N, 2)) * 0.05
    bs = BatchShield(sh)
    sol = bs.step(X, UC, {"c": C}, {})
    n_ok = 0
    for n in range(N):
        try:
            s = sh.step(X[n], UC[n], {"c": C[n]}, {})
        except Exception:
            assert not sol.ok[n]
            continue
        assert sol.status[n] is s.status
        assert np.abs(sol.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * max(1.0, np.abs(s.u_b).max())
        names = tuple(nm for nm, a in zip(sol.constraint_names, sol.active_rows[n]) if a)
        assert set(names) == set(s.active_rows)
        n_ok += 1
    assert n_ok > N // 2
    assert sol.batched.mean() > 0.9


def test_batch_shield_closed_form_and_shared_params():
    sh = _zeroing_shield(backend="closed_form")
    rng = np.random.default_rng(2)
    X = rng.uniform(-0.5, 0.5, size=(300, 2))
    UC = rng.normal(size=(300, 2)) * 3
    sol = BatchShield(sh).step(X, UC, {"c": [0.1, 0.0]}, {})
    for n in range(300):
        s = sh.step(X[n], UC[n], {"c": [0.1, 0.0]}, {})
        assert np.array_equal(s.u_b, sol.u_b[n])


def test_bad_input_is_refused_before_work():
    with pytest.raises(ShapeError):
        solve_batch(np.zeros((3, 2)), np.zeros(4))
    with pytest.raises(NonFiniteInputError):
        solve_batch(np.full((3, 2), np.nan), np.zeros(3))
    with pytest.raises(ShapeError):
        solve_batch("rows", np.zeros(3))
    with pytest.raises(InvalidInputError):
        solve_batch(np.ones((3, 2)), np.zeros(3), weight=[1.0, -1.0])
    with pytest.raises(InvalidInputError):
        solve_batch(np.ones((3, 2)), np.zeros(3), input_limits=([1.0, 1.0], [0.0, 0.0]))
    with pytest.raises(InvalidInputError):
        solve_batch(np.ones((3, 2)), np.zeros(3), tolerance=-1.0)
    with pytest.raises(ShapeError):
        BatchShield("a shield")
    bs = BatchShield(_zeroing_shield())
    with pytest.raises(ShapeError):
        bs.step(np.zeros((4, 3)), np.zeros((4, 2)), {"c": [0.0, 0.0]}, {})
    with pytest.raises(InvalidInputError):
        bs.step(np.zeros((4, 2)), np.zeros((4, 2)), {"c": [0.0, 0.0]}, {}, u_ref=np.zeros((4, 2)))


@pytest.mark.parametrize("r", [1, 3])
def test_inputs_are_left_untouched(r):
    rng = np.random.default_rng(9)
    A, b, uc = feasible(rng, 50, r)
    b = np.ascontiguousarray(b)
    copies = (A.copy(), b.copy(), uc.copy())
    solve_batch(A, b, u_c=uc, input_limits=LIM)
    solve_batch(A[:, 0, :], b[:, 0], u_c=uc)
    assert all(np.array_equal(x, y) for x, y in zip((A, b, uc), copies))

"""Slack columns in the equilibrated rows' units (docs/slack-units.md, issue 12).

A row ``a u_b - sigma <= b`` with scale ``c = row_scale(a, b)`` reaches every backend as
``(a/c) u_b - sigma' <= b/c`` with ``sigma = c sigma'`` and the penalty carried over (l2
``rho c^2``, l1 ``rho c`` and ``L1_REG rho c^2``): the same problem in other variables. Checked
here: the QP the shield builds is that problem (the same minimiser as the old one, enumerated
independently), the cross-check reproducers that ran OSQP to its iteration limit now pass on
every backend, the relaxed answers equal those of the code before the change (captured as a
fixture), the slack is reported in the row's own units (hand-derived, on every route), and the
certificate still refuses a wrong answer on a relaxed QP (injected).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics, solvers
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.crosscheck import crosscheck
from hcbf_qp.formulation import make_formulation, random_contexts
from hcbf_qp.qp import Status
from hcbf_qp.shield import Shield, verdict
from hcbf_qp.shield.assemble import L1_REG, row_scale, slack_penalty

AVAILABLE = solvers.available_backends()
DATA = Path(__file__).parent / "data" / "slack_units_relaxed.json"

# the cases of `hcbf-qp crosscheck <f> --cases 120 --seed 1` that failed before (SolverError
# (max_iter) on osqp / osqp_native: the relaxed QP's slack in its row's own units); obstacle's
# case 0 (relaxed, solved before too) keeps its batch at two states (the batch_shield route
# raises on a batch of one: ShapeError, alpha of shape (1,))
REPRODUCERS = {"input_limited": (7, 64, 82), "zeroing_sampled": (40, 82), "obstacle": (46, 0)}


def _disc() -> SymbolicBarrier:
    return SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x), dynamics.single_integrator(2),
                           {"x_h": 2, "alpha": 1}, name="disc")


# x = (3, 0), x_h = 0, alpha = 1, u_c = 0, no rates: h = -8, L_g h = -2 (x - x_h) = (-6, 0), so the
# row a u_b <= b is a = (6, 0), b = gamma h = -80 (gamma = 10): c = row_scale = 80, far from 1
X, UC = [3.0, 0.0], [0.0, 0.0]
PARAMS, RATES = {"x_h": [0.0, 0.0], "alpha": 1.0}, {"x_h": [0.0, 0.0], "alpha": 0.0}
A_ROW, B_ROW = (6.0, 0.0), -80.0


def _exact(P, q, G, h, lb, ub):
    """Brute-force KKT enumeration of min 1/2 x'Px + q'x, G x <= h, lb <= x <= ub."""
    k = P.shape[0]
    rows = [(G[j], h[j]) for j in range(G.shape[0])]
    for i in range(k):
        e = np.eye(k)[i]
        if np.isfinite(ub[i]):
            rows.append((e, ub[i]))
        if np.isfinite(lb[i]):
            rows.append((-e, -lb[i]))
    Am = np.array([r[0] for r in rows])
    bm = np.array([r[1] for r in rows])
    best = None
    for size in range(0, min(k, len(rows)) + 1):
        for S in itertools.combinations(range(len(rows)), size):
            AS = Am[list(S)]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            try:
                sol = np.linalg.solve(M, np.concatenate([-q, bm[list(S)]]))
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(Am @ x <= bm + 1e-9 * np.maximum(1.0, np.abs(bm))) and np.all(lam >= -1e-9):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0] - 1e-12 * (1 + abs(val)):
                    best = (val, x)
    assert best is not None
    return best[1]


def test_slack_penalty_is_the_same_penalty_in_sigma_prime():
    rng = np.random.default_rng(0)
    for _ in range(200):
        rho, c, sp = 10 ** rng.uniform(-2, 6), 10 ** rng.uniform(-6, 6), float(rng.uniform(0, 3))
        s = c * sp
        p2, q2 = slack_penalty(rho, c, "l2")
        assert q2 == 0.0 and math.isclose(0.5 * p2 * sp * sp, rho * s * s, rel_tol=1e-13)
        p1, q1 = slack_penalty(rho, c, "l1")
        assert math.isclose(0.5 * p1 * sp * sp + q1 * sp, rho * (s + L1_REG * s * s), rel_tol=1e-13)
    assert slack_penalty(3.0, 1.0, "l1") == (2.0 * L1_REG * 3.0, 3.0)


@pytest.mark.parametrize("kind", ["l2", "l1"])
def test_built_qp_has_the_slack_in_the_equilibrated_row_and_the_old_minimiser(kind):
    """build(): column -1, the penalty at the row's scale; its minimiser (enumerated) is the old
    form's (column -1/c, penalty in the row's own units) with sigma = c sigma'."""
    rho = 7.0
    sh = Shield([ZeroingBarrier(_disc(), 10.0)], backend=AVAILABLE[1] if AVAILABLE[0] == "closed_form" else
                AVAILABLE[0], soft={"disc": rho}, slack_kind=kind, input_limits=([-0.5, -0.5], [0.5, 0.5]))
    prob = sh.build(X, UC, PARAMS, RATES)
    c = row_scale(A_ROW, B_ROW)
    assert c == 80.0
    np.testing.assert_allclose(prob.G[0], [6.0 / 80.0, 0.0, -1.0], rtol=1e-15)
    assert prob.h[0] == -1.0
    p, q = slack_penalty(rho, c, kind)
    assert prob.P[2, 2] == p and prob.q[2] == q
    new = _exact(prob.P, prob.q, prob.G, prob.h, prob.lb, prob.ub)
    P_old, q_old, G_old = prob.P.copy(), prob.q.copy(), prob.G.copy()
    P_old[2, 2], q_old[2] = slack_penalty(rho, 1.0, kind)
    G_old[0, 2] = -1.0 / c
    old = _exact(P_old, q_old, G_old, prob.h, prob.lb, prob.ub)
    np.testing.assert_allclose(new[:2], old[:2], rtol=1e-12, atol=1e-14)
    assert math.isclose(c * new[2], old[2], rel_tol=1e-12)
    assert old[2] > 1.0  # the slack is active, and c sigma' differs from sigma' by 80


SOFT_ROUTES = [b for b in ("casadi_daqp", "daqp_native", "osqp_native", "daqp", "quadprog", "osqp",
                           "clarabel") if b in AVAILABLE]


@pytest.mark.parametrize("backend", SOFT_ROUTES)
@pytest.mark.parametrize("fused", [True, False])
def test_soft_l2_slack_reported_in_the_rows_own_units(backend, fused):
    """min |u_b|^2 + rho sigma^2, a u_b - sigma <= b < 0, no limits: by hand
    u_b = rho b a / (1 + rho |a|^2), sigma = -b / (1 + rho |a|^2); on the fused route and the general."""
    rho = 0.5
    sh = Shield([ZeroingBarrier(_disc(), 10.0)], backend=backend, soft={"disc": rho})
    if not fused:
        sh._fused = None
    elif sh._fused is None:
        pytest.skip(f"{backend}: no fused route")
    sol = sh.step(X, UC, PARAMS, RATES)
    (row,) = sol.rows
    np.testing.assert_allclose(row.a, A_ROW, rtol=1e-14, atol=1e-14)
    assert math.isclose(row.b, B_ROW, rel_tol=1e-14)
    n2 = 36.0
    sigma = 80.0 / (1.0 + rho * n2)  # 4.210526...
    u_b = [rho * B_ROW * 6.0 / (1.0 + rho * n2), 0.0]
    tol = 100 * sh.tolerance
    assert sol.status is Status.OPTIMAL, sol.message
    assert (sol.message == "fused") is fused
    assert abs(sol.slack["disc"] - sigma) <= tol * sigma, (sol.slack, sigma)
    np.testing.assert_allclose(sol.u_b, u_b, atol=tol * 3.0)
    assert math.isclose(sol.slack_penalty, rho * sol.slack["disc"] ** 2, rel_tol=1e-14)


RELAX_ROUTES = [b for b in ("daqp_native", "casadi_daqp", "osqp_native", "daqp", "quadprog", "osqp", "piqp",
                            "clarabel") if b in AVAILABLE]


@pytest.mark.parametrize("backend", RELAX_ROUTES)
def test_relaxed_slack_reported_in_the_rows_own_units(backend):
    """The row cannot be met in |u_i| <= 1/2: the exact l1 penalty (rho = 1e4) puts u_b at the box's
    vertex that minimises a.u_b, (-1/2, 0), and sigma = a.u_b - b = -3 + 80 = 77 (sigma' = 77/80)."""
    rho = 1e4
    sh = Shield([ZeroingBarrier(_disc(), 10.0)], backend=backend, input_limits=([-0.5, -0.5], [0.5, 0.5]),
                infeasible="relax", relax_weight=rho)
    sol = sh.step(X, UC, PARAMS, RATES)
    tol = 100 * sh._relax_kernel.backend.tolerance
    assert sol.status is Status.RELAXED, sol.message
    np.testing.assert_allclose(sol.u_b, [-0.5, 0.0], atol=tol)
    assert abs(sol.slack["disc"] - 77.0) <= tol * 77.0, sol.slack
    s = sol.slack["disc"]
    assert math.isclose(sol.slack_penalty, rho * (s + L1_REG * s * s), rel_tol=1e-14)
    assert "disc by 77" in sol.message
    kern = sh._relax_kernel
    assert kern.slack_scales == [80.0] and kern.G[0, 2] == -1.0  # what the backend solved
    assert abs(kern.P[2, 2] - 2.0 * L1_REG * rho * 6400.0) <= 1e-9 and kern.q[2] == rho * 80.0


@pytest.mark.parametrize("name", sorted(REPRODUCERS))
def test_the_crosscheck_reproducers_pass_on_every_backend(name):
    """The relaxed QPs OSQP ran to its iteration limit on (seed 1) are solved by every backend,
    to the exact relaxed answer; each was ``SolverError (max_iter)`` before."""
    form = make_formulation(name)
    ctxs = random_contexts(form, 120, 1)
    report = crosscheck([ctxs[i] for i in REPRODUCERS[name]], formulation=form)
    bad = {r.name: r.status for r in report.routes if r.failures}
    assert not bad, bad
    assert report.ok
    for route in report.routes:
        assert route.status == ["relaxed"] * len(REPRODUCERS[name]), (route.name, route.status)


def _relaxed_steps(name, backend):
    form = make_formulation(name)
    ctxs = random_contexts(form, 120, 1)
    sh = form.shield(backend)
    want = json.loads(DATA.read_text())["relaxed"][name]
    for i, w in want.items():
        ctx = ctxs[int(i)][1]
        p, r = form.params(ctx)
        yield sh, ctx, sh.step(ctx.x_a, ctx.u_c, p, r, u_h=ctx.u_h), w


@pytest.mark.parametrize("backend", [b for b in ("daqp_native", "osqp_native", "casadi_daqp")
                                     if b in AVAILABLE])
@pytest.mark.parametrize("name", sorted(REPRODUCERS))
def test_relaxed_answers_equal_the_old_ones(name, backend):
    """Every relaxed case of seed 1 (85 in all): u_b, the slack and its penalty as daqp_native gave
    them before the change (the fixture), to the backend's tolerance (DAQP: to rounding)."""
    n = 0
    for sh, _ctx, sol, w in _relaxed_steps(name, backend):
        tol = 1e-12 if backend == "daqp_native" else 100 * sh._relax_kernel.backend.tolerance
        assert sol.status is Status.RELAXED, sol.message
        scale = max(1.0, float(np.abs(w["u_b"]).max()))
        assert np.abs(sol.u_b - w["u_b"]).max() <= tol * scale, (sol.u_b, w["u_b"])
        assert sol.slack.keys() == w["slack"].keys()
        for k, v in w["slack"].items():
            assert abs(sol.slack[k] - v) <= tol * max(1.0, v), (k, sol.slack[k], v)
        assert abs(sol.slack_penalty - w["penalty"]) <= tol * max(1.0, w["penalty"])
        n += 1
    assert n == {"input_limited": 35, "zeroing_sampled": 16, "obstacle": 34}[name]


def test_certificate_refuses_a_wrong_answer_on_a_relaxed_qp():
    """On the relaxed QPs of input_limited (seed 1), the certificate accepts the solver's answer and
    refuses it with u_b moved by 1e-5 relative (1000 times daqp's 1e-8; the slack follows u_b so
    that the row holds), and refuses the right answer with its slack in the wrong units (sigma
    where sigma' = sigma / c belongs: the mapping this change introduced)."""
    n = 0
    rng = np.random.default_rng(1)
    for sh, ctx, sol, _w in _relaxed_steps("input_limited", "daqp_native"):
        kern = sh._relax_kernel
        rv = [(list(r.a), r.b) for r in sol.rows]
        lim = sh.limits
        ul = list(ctx.u_c)
        lo, hi = lim.lower, lim.upper
        lb, ub = np.array(lo) - ul, np.array(hi) - ul
        tol = sh._relax_tol

        def x_of(u, units=True):
            x = list(u)
            for col, j in enumerate(kern.slack_rows):
                a, b = rv[j]
                s = max(0.0, float(np.dot(a, u) - b))
                x.append(s / kern.slack_scales[col] if units else s)
            return x

        assert verdict.kernel_certificate(kern, x_of(sol.u_b), rv, lo, hi, ul, tol).ok
        scale = max(1.0, float(np.abs(sol.u_b).max()))
        for _ in range(4):
            d = rng.normal(size=sh.m)
            u = np.clip(sol.u_b + 1e-5 * scale * d / np.abs(d).max(), lb, ub)
            if np.abs(u - sol.u_b).max() < 1e-6 * scale:
                continue  # clipped back onto the answer
            cert = verdict.kernel_certificate(kern, x_of(u), rv, lo, hi, ul, tol)
            assert not cert.ok, (u, sol.u_b)
            n += 1
        if any(c != 1.0 for c in kern.slack_scales):
            assert not verdict.kernel_certificate(kern, x_of(sol.u_b, units=False), rv, lo, hi, ul, tol).ok
    assert n >= 60, n


@pytest.mark.skipif("osqp_native" not in AVAILABLE, reason="needs osqp")
@pytest.mark.parametrize("kind", ["soft_l2", "soft_l1_two_rows"])
def test_osqp_fused_soft_rows_after_a_far_row(kind):
    """The slacks' Hessian entries move with the rows' scales (c^2): a first step whose row is far
    (c ~ 1e8) must not fix OSQP's objective scale for the steps after it (a scale taken from it,
    1e-19, sent most of them to the general path); the answers are the general path's."""
    from test_fused_rows import make

    sh, ref, argf = make(kind, "osqp_native")
    args = argf(np.random.default_rng(3), 120)
    x, u, p, r = args[0]
    sh.step(x, u, {**p, "alpha": 1e4}, r)  # far inside the disc: b ~ 1e8
    fused = 0
    for a in args:
        s1, s2 = sh.step(*a), ref.step(*a)
        fused += s1.message == "fused"
        if s1.status is Status.OPTIMAL and s2.status is Status.OPTIMAL:
            tol = 100 * sh.tolerance * max(1.0, float(np.abs(s2.u_b).max()))
            assert np.abs(s1.u_b - s2.u_b).max() <= tol
            for k, v in s2.slack.items():
                assert abs(s1.slack[k] - v) <= 100 * sh.tolerance * max(1.0, v)
    assert fused >= 115, (fused, sh._fused.fallbacks)


@pytest.mark.skipif("osqp_native" not in AVAILABLE or "daqp_native" not in AVAILABLE,
                    reason="needs osqp, daqp")
def test_osqp_kernel_keeps_its_workspace_when_a_soft_rows_scale_moves(monkeypatch):
    """A soft row's penalty ``rho c^2`` moves with its row's scale ``c``, so the objective's power-of-two
    scale moves from step to step; the OSQP kernel (the general path) rescales ``q`` and ``P`` in place
    instead of setting OSQP up again (a set-up per step made the step ~7 x slower), with the same answers."""
    from hcbf_qp.solvers import osqp_native

    built = []

    class Counting(osqp_native._Workspace):  # type: ignore[misc, name-defined]
        def __init__(self, *a, **kw):
            built.append(1)
            super().__init__(*a, **kw)

    monkeypatch.setattr(osqp_native, "_Workspace", Counting)
    rho = 0.5
    sh = Shield([ZeroingBarrier(_disc(), 10.0)], backend="osqp_native", soft={"disc": rho})
    ref = Shield([ZeroingBarrier(_disc(), 10.0)], backend="daqp_native", soft={"disc": rho})
    sh._fused = None
    ref._fused = None
    scales = set()
    for d in (3.0, 1.5, 7.0, 1.1, 20.0, 2.5, 0.9, 4.0):  # row scales c = gamma (d^2 - 1) + ..., far apart
        x = [d, 0.3]
        sol, want = sh.step(x, UC, PARAMS, RATES), ref.step(x, UC, PARAMS, RATES)
        assert sol.status is Status.OPTIMAL and want.status is Status.OPTIMAL, (sol.message, want.message)
        scale = max(1.0, max(map(abs, want.u_b)))
        np.testing.assert_allclose(sol.u_b, want.u_b, atol=100 * sh.tolerance * scale)
        scales.add(sh._kernel._sigma)
    assert len(scales) > 1, "the states should move the objective's scale"
    assert len(built) == 1, f"{len(built)} OSQP set-ups for one structure"

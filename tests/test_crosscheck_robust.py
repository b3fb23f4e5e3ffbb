"""The leftovers of issue 12's cross-checks, each on its reproducer (seed 0), with the cause tested
where it lives: the certificate's multiplier refit (obstacle, RegionLaw + Zeroing) and PIQP's
rows of large right-hand side (per_axis)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import solvers
from hcbf_qp.crosscheck import crosscheck, random_cases
from hcbf_qp.formulation import make_formulation, random_contexts
from hcbf_qp.qp import QPProblem, Status

LOOSE = [b for b in ("osqp_native", "piqp", "proxqp", "clarabel", "osqp") if solvers.is_available(b)]


@pytest.fixture
def first_fit_only(monkeypatch):
    """The certificate as it was before the refit (hcbf_qp.multipliers)."""
    import hcbf_qp.multipliers as mult

    monkeypatch.setattr(mult, "refit_by_slack", lambda *a, **k: None)


def _obstacle_run(routes):
    form = make_formulation("obstacle")
    ctxs = random_contexts(form, 120, 0)
    return crosscheck(ctxs, [f"shield:{b}" for b in routes], formulation=form)


def test_obstacle_loose_backends_agree_with_the_relax_policy():
    """`hcbf-qp crosscheck obstacle --cases 120`: case 68 is infeasible by 2.4e-3 and relaxed; the
    loose backends' relaxed answers (u_b within 1e-9 of DAQP's) used to be refused by the
    certificate (complementarity 1.2e-3 at the slack's bound) and reported optimal_inaccurate."""
    rep = _obstacle_run(["daqp_native", *LOOSE])
    assert rep.ok, rep.table()
    for r in rep.routes:
        assert r.status[68] == "relaxed", (r.name, r.status[68])
        assert r.failures == 0


def test_obstacle_loose_backends_failed_with_the_first_fit(first_fit_only):
    rep = _obstacle_run(["daqp_native", LOOSE[0]])
    loose = rep.routes[1]
    assert not rep.ok and loose.failed[68]
    assert "optimal_inaccurate" in loose.status[68]


def _region_and_zeroing():
    from hcbf_qp import dynamics
    from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
    from hcbf_qp.region import circle

    law = circle().law(K=1.0, C=1.0, alpha_max=2.0)
    disc = SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x), dynamics.single_integrator(2),
                           {"x_h": 2, "alpha": 1}, name="zeroing")
    return [law, ZeroingBarrier(disc, 1.0)]


def _states(n):
    return [(list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
             {"x_h": list(c.xh_dot), "alpha": c.alpha_dot}) for c in random_cases(1000, seed=0)[:n]]


def _statuses(backend, states):
    from hcbf_qp.errors import InfeasibleError
    from hcbf_qp.shield import Shield

    sh = Shield(_region_and_zeroing(), backend=backend, shared=("x_h", "alpha"))
    out = []
    for a in states:
        try:
            s = sh.step(*a)
        except InfeasibleError:
            out.append(("infeasible", None))
            continue
        out.append((s.status.value, s.u_b))
    return out


def test_region_and_zeroing_general_path_certifies_what_the_fused_route_does():
    """RegionLaw + Zeroing (benchmarks/_shield_problems.py): the two rows share their normal; on
    the general path 39 of 1000 steps were optimal_inaccurate (4 of these 100: 2, 29, 32, 95)."""
    states = _states(100)
    fused = _statuses("casadi_daqp", states)
    for be in ("daqp_native", "quadprog"):
        got = _statuses(be, states)
        for i, ((sf, uf), (sg, ug)) in enumerate(zip(fused, got)):
            assert sg == sf, (be, i, sg, sf)
            if uf is not None:
                assert np.abs(ug - uf).max() <= 1e-9 * max(1.0, np.abs(uf).max()), (be, i)


def test_region_and_zeroing_general_path_was_inaccurate_with_the_first_fit(first_fit_only):
    got = _statuses("quadprog", _states(100))  # recovered multipliers (qpsolvers gives none here)
    assert [i for i, (s, _) in enumerate(got) if s == "optimal_inaccurate"] == [2, 29, 32, 95]


# -- PIQP and rows of a large right-hand side (per_axis) ------------------------------------------


def test_per_axis_piqp_solves_case_12():
    """`hcbf-qp crosscheck per_axis`: case 12 has rows -1.8e-7 u0 <= 1 and -6.5e-4 u1 <= 1 (x* = 0);
    PIQP ran to its iteration limit (SolverError) on them as `prepare` normalised them."""
    from hcbf_qp.solvers.prepare import prepare

    form = make_formulation("per_axis")
    ctxs = random_contexts(form, 60, 0)
    ctx = ctxs[12][1]
    qp = form.shield("piqp").build(ctx.x_a, ctx.u_c, *form.params(ctx))
    assert qp.G[0, 1] == qp.G[1, 0] == 0.0 and qp.h.tolist() == [1.0, 1.0]
    assert qp.G[0, 0] == pytest.approx(-1.757e-7, rel=1e-3)
    assert qp.G[1, 1] == pytest.approx(-6.476e-4, rel=1e-3)
    prepared = prepare(qp).problem  # the rows PIQP got
    assert prepared.h[0] == 2.0**22 and prepared.G[0, 0] == pytest.approx(-0.737, rel=1e-3)
    rep = crosscheck(ctxs, ["shield:daqp_native", "shield:piqp"], formulation=form)
    assert rep.ok, rep.table()
    assert rep.routes[1].status[12] == "ok"


@pytest.mark.skipif(not solvers.is_available("piqp"), reason="piqp not installed")
def test_piqp_rows_with_a_large_rhs():
    be = solvers.get_backend("piqp")
    P = 2.0 * np.eye(2)
    # both rows inactive, x* = 0: the row at 2e6 alone made PIQP stop at MAX_ITER
    sol = be.solve(QPProblem(P, np.zeros(2), np.eye(2), np.array([2e6, 1000.0])))
    assert sol.status is Status.OPTIMAL and np.abs(sol.x).max() <= 1e-9
    assert np.abs(sol.z).max() <= 1e-9
    # an active row of large rhs: min |x|^2, 3 x0 <= -3000 -> x = (-1000, 0), 2 x + 3 z = 0 -> z = 2000/3
    sol = be.solve(QPProblem(P, np.zeros(2), np.array([[3.0, 0.0], [0.0, 1.0]]), np.array([-3000.0, 5e6])))
    assert sol.status is Status.OPTIMAL
    assert sol.x == pytest.approx([-1000.0, 0.0], abs=1e-6)
    assert sol.z == pytest.approx([2000.0 / 3.0, 0.0], rel=1e-6, abs=1e-9)


@pytest.mark.skipif(not solvers.is_available("piqp"), reason="piqp not installed")
def test_piqp_without_the_equilibration_fails(monkeypatch):
    """The cause, shown: the same problem handed to PIQP as `prepare` leaves it stops at MAX_ITER."""
    from hcbf_qp.solvers import piqp_

    monkeypatch.setattr(piqp_, "rhs_equilibrated", lambda problem: None)
    sol = solvers.get_backend("piqp").solve(QPProblem(2.0 * np.eye(2), np.zeros(2), np.eye(2),
                                                      np.array([2e6, 1000.0])))
    assert sol.status is Status.MAX_ITER


def test_piqp_equilibration_leaves_other_rows():
    from hcbf_qp.solvers.piqp_ import rhs_equilibrated

    prob = QPProblem(2.0 * np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]),
                     np.array([3e6, 10.0, np.inf]))
    scaled, s = rhs_equilibrated(prob)
    assert s.tolist() == [2.0**-22, 1.0, 1.0]  # nearest power of two to 1/3e6; |h| <= 16 |a| kept
    assert scaled.h[0] == 3e6 * 2.0**-22 and scaled.G[0, 0] == 2.0**-22
    small = QPProblem(2.0 * np.eye(2), np.zeros(2), np.eye(2), np.array([1.0, -16.0]))
    assert rhs_equilibrated(small) is None


def test_a_raised_solver_failure_names_its_status(monkeypatch):
    """A backend that fails is reported with its status in the cross-check, never just a class name."""
    from hcbf_qp.solvers import base
    from hcbf_qp.solvers.quadprog_ import QuadprogBackend

    def fail(self, problem, x0):
        return base.failure(self, Status.MAX_ITER, "injected")

    monkeypatch.setattr(QuadprogBackend, "_solve", fail)
    form = make_formulation("per_axis")
    rep = crosscheck(random_contexts(form, 3, 0), ["shield:daqp_native", "shield:quadprog"], formulation=form)
    bad = rep.routes[1]
    assert not rep.ok
    assert bad.status == ["SolverError (max_iter)"] * 3, bad.status
    assert "case 0: SolverError (max_iter)" in rep.table()


# -- an infeasible step: every backend against the exact answer of the relaxed QP ----------------


def test_relaxed_steps_are_held_to_the_exact_relaxed_answer(monkeypatch):
    """Where the step's QP is infeasible the reference was the first backend's answer, so the first
    backend was never checked there (error 0 by construction). Now the relaxed QP the policy solved
    is solved exactly too: a first backend 1e-5 off on relaxed steps is caught."""
    from hcbf_qp.shield import policies

    form = make_formulation("obstacle")
    ctxs = random_contexts(form, 30, 0)
    good = crosscheck(ctxs, ["shield:daqp_native", "shield:quadprog"], formulation=form)
    assert good.ok, good.table()
    relaxed = [i for i, s in enumerate(good.routes[0].status) if s == "relaxed"]
    assert len(relaxed) >= 5
    assert 0.0 < good.routes[0].max_abs_error < 1e-9  # compared now: not 0 by construction

    real = policies.relax

    def off(sh, *a, **kw):
        sol = real(sh, *a, **kw)
        if sh.backend_name == "daqp_native":
            sol.u_b[0] += 1e-5
        return sol

    monkeypatch.setattr(policies, "relax", off)
    bad = crosscheck(ctxs, ["shield:daqp_native", "shield:quadprog"], formulation=form)
    first = bad.routes[0]
    assert not first.within_tolerance and first.max_abs_error == pytest.approx(1e-5, rel=1e-3)
    assert bad.routes[1].within_tolerance  # the second backend agrees with the exact answer


# -- HiGHS and a far row (found by the full suite: tests/test_shield.py hung) ---------------------


@pytest.mark.skipif(not solvers.is_available("highs"), reason="highs not installed")
def test_highs_gets_far_rows_screened():
    """The paper's row next to the centre (a = (4.2e-5, -3.6e-3), b = 1.2e10): HiGHS never returned
    on it (more than a minute); screened, the step is the closed form's u_b = 0."""
    from hcbf_qp.region import circle
    from hcbf_qp.shield import Shield
    from hcbf_qp.solvers.highs_ import HighsBackend
    from hcbf_qp.solvers.prepare import prepare

    assert HighsBackend.screen_far_rows
    x = [-0.9593469604257858, -0.47389492259088367]
    uc = [-4.589299215818214, -0.22665513071391502]
    p = {"x_h": [-0.9593677211408128, -0.4720997546111151], "alpha": 0.9414800531506948}
    r = {"x_h": [-1.0783240867993023, 0.009267074961494258], "alpha": 0.6591600673599167}
    sh = Shield(circle().law(K=1.0, C=1.0, alpha_max=2.0), backend="highs")
    qp = sh.build(x, uc, p, r)
    assert qp.h[0] == 1.0 and abs(qp.G).max() < 1e-12  # the shield's equilibrated row: far
    assert prepare(qp, screen=True).far.tolist() == [0]
    sol = sh.step(x, uc, p, r)
    ref = Shield(circle().law(K=1.0, C=1.0, alpha_max=2.0), backend="closed_form").step(x, uc, p, r)
    assert sol.status is Status.OPTIMAL and np.abs(sol.u_b - ref.u_b).max() <= 1e-12

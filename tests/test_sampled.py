"""Sampled-data safety (issue 14): the ball projection, the discrete-time CBF, the margin, the metrics.

Every property is checked on the exact next sample of the single integrator held over the step
(:math:`x_{k+1} = x_k + \\Delta t u`, the centre and radius moved along their held rates), the motion
both simulators integrate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcbf_qp.discrete import BallShield, project_ball, project_two_balls
from hcbf_qp.errors import OutOfRangeError, UnknownNameError
from hcbf_qp.formulation import Context, make_formulation
from hcbf_qp.qp import Status
from hcbf_qp.sampled import SampledMargin, circle_zeroing_bound
from hcbf_qp.sim.metrics import CHATTER_CUTOFF, chatter

DT = 0.002


# ---------------------------------------------------------------------------
# the exact projection
# ---------------------------------------------------------------------------


def test_projection_onto_a_ball_by_hand():
    assert project_ball([3.0, 4.0], [0.0, 0.0], 1.0) == pytest.approx([0.6, 0.8], abs=1e-15)
    assert project_ball([0.1, 0.2], [0.0, 0.0], 1.0) == [0.1, 0.2]
    # two balls: (5, 0) onto |u - (3, 0)| <= 1 and |u| <= 2 -> the only common point (2, 0)
    got = project_two_balls([5.0, 0.0], [3.0, 0.0], 1.0, [0.0, 0.0], 2.0)
    assert got == pytest.approx([2.0, 0.0], abs=1e-12)
    # both active, by hand: unit circles at (0, 0) and (1, 0) meet at (1/2, +-sqrt(3)/2)
    got = project_two_balls([0.5, 3.0], [0.0, 0.0], 1.0, [1.0, 0.0], 1.0)
    assert got == pytest.approx([0.5, math.sqrt(3) / 2], abs=1e-14)
    assert project_two_balls([0.0, 0.0], [3.0, 0.0], 0.5, [0.0, 0.0], 1.0) is None  # disjoint


def _kkt_ok(p, c1, r1, c2, r2, u, tol=1e-9):
    """Feasible, and -(u - p) in the cone of the active constraints' outward normals."""
    u, p, c1, c2 = map(np.asarray, (u, p, c1, c2))
    s = max(1.0, r1, r2, float(np.abs(p).max()))
    d1, d2 = np.linalg.norm(u - c1), np.linalg.norm(u - c2)
    if d1 > r1 + tol * s or d2 > r2 + tol * s:
        return False
    g = p - u
    normals = [v for v, d, r in ((u - c1, d1, r1), (u - c2, d2, r2)) if d >= r - 1e-7 * s]
    if not normals:
        return np.linalg.norm(g) <= tol * s
    N = np.array(normals).T
    lam, *_ = np.linalg.lstsq(N, g, rcond=None)
    return bool(np.all(lam >= -1e-9) and np.linalg.norm(N @ lam - g) <= 1e-7 * s)


def test_two_ball_projection_is_optimal_and_matches_the_socp():
    rng = np.random.default_rng(3)
    closed = BallShield(lambda x, u, p, r: (p["c"], p["R"]), m=2, n=2, speed_limit=2.0)
    socp = BallShield(lambda x, u, p, r: (p["c"], p["R"]), m=2, n=2, speed_limit=2.0, backend="clarabel_socp")
    both = 0
    for _ in range(400):
        c = rng.normal(size=2) * 2.0
        R = float(abs(rng.normal()) * 2.0)
        p = rng.normal(size=2) * 3.0
        got = project_two_balls(p.tolist(), c.tolist(), R, [0.0, 0.0], 2.0)
        if got is None:
            assert np.linalg.norm(c) > R + 2.0
            continue
        assert _kkt_ok(p, c, R, [0, 0], 2.0, got), (p, c, R, got)
        a = closed.step([0.0, 0.0], p.tolist(), {"c": c.tolist(), "R": R})
        b = socp.step([0.0, 0.0], p.tolist(), {"c": c.tolist(), "R": R})
        assert a.status is Status.OPTIMAL  # exact; the SOCP may say AlmostSolved on a thin lens
        assert b.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)
        tol = socp.tolerance * (1.0 if b.status is Status.OPTIMAL else 10.0)
        assert np.abs(a.u_b - b.u_b).max() <= tol * max(1.0, float(np.abs(a.u_b).max()))
        both += len(a.active_rows) == 2
    assert both > 20  # the two-active case (the sphere intersection) was exercised


def test_an_unreachable_ball_gives_the_best_reachable_input_and_says_so():
    sh = BallShield(lambda x, u, p, r: ([10.0, 0.0], 1.0), m=2, n=2, speed_limit=2.0)
    sol = sh.step([0.0, 0.0], [0.0, 1.0])
    assert sol.status is Status.RELAXED and sol.slack["decay"] == pytest.approx(7.0)
    np.testing.assert_allclose(sol.u_b + np.array([0.0, 1.0]), [2.0, 0.0], atol=1e-15)  # full speed towards c


# ---------------------------------------------------------------------------
# the discrete-time CBF: one step from inside stays inside
# ---------------------------------------------------------------------------

V = 2.0


@st.composite
def region_step(draw):
    """A region, a vehicle inside, rates within the sampled contraction limit, any nominal input."""
    f = st.floats(-1.0, 1.0)
    x_h = np.array([draw(st.floats(-5, 5)), draw(st.floats(-5, 5))])
    alpha = draw(st.floats(1e-4, 1.0))
    ang = draw(st.floats(0, 2 * math.pi))
    depth = draw(st.one_of(st.just(1.0), st.floats(0.0, 1.0)))  # on the boundary, or inside
    x_a = x_h + depth * alpha * np.array([math.cos(ang), math.sin(ang)])
    v_h = np.array([draw(f), draw(f)]) * draw(st.floats(0.0, 1.3))
    lim = max(0.0, V - float(np.linalg.norm(v_h)))  # -alpha' <= max(0, v - |v_h|)
    a_dot = min(draw(st.floats(-lim, 2.0)), (1.0 - alpha) / DT)  # the radius stays within alpha_max = 1
    u_c = np.array([draw(st.floats(-4, 4)), draw(st.floats(-4, 4))])
    return Context(x_a=x_a.tolist(), x_h=x_h.tolist(), xh_dot=v_h.tolist(), alpha=alpha, alpha_dot=a_dot,
                   u_c=u_c.tolist())


def _next_excursion(ctx, u, alpha_max=1.0):
    xa1 = np.asarray(ctx.x_a) + DT * np.asarray(u)
    xh1 = np.asarray(ctx.x_h) + DT * np.asarray(ctx.xh_dot)
    a1 = min(max(ctx.alpha + DT * ctx.alpha_dot, 0.0), alpha_max)
    return float(np.linalg.norm(xa1 - xh1)) - a1, a1


DC = make_formulation("discrete_circle")
DC_SHIELD = DC.shield()


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(region_step())
def test_discrete_circle_keeps_the_next_sample_inside(ctx):
    sol = DC.step(DC_SHIELD, ctx)
    u = np.asarray(ctx.u_c) + sol.u_b
    assert np.linalg.norm(u) <= V * (1 + 1e-12)  # within the vehicle's speed: nothing re-saturates it
    exc, _ = _next_excursion(ctx, u)
    assert exc <= 1e-12
    if sol.status is Status.OPTIMAL:  # the decay condition itself: h_{k+1} >= (1 - gamma dt) h_k
        h0 = ctx.alpha - float(np.linalg.norm(np.subtract(ctx.x_a, ctx.x_h)))
        assert -exc >= (1 - DC.options["gamma"] * DT) * h0 - 1e-11


def test_the_continuous_law_leaks_where_the_discrete_one_does_not():
    """Near the boundary, contracting within the limit: the paper's law (saturated) leaks ~ one step."""
    form = make_formulation("circle")
    sh = form.shield()
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(1500):
        al = float(rng.uniform(0.05, 1.0))
        ang = float(rng.uniform(0, 2 * math.pi))
        d = al * (1 - 10 ** float(rng.uniform(-6, -1)))
        vh = rng.normal(size=2) * 0.7
        a_dot = -max(0.0, V - float(np.linalg.norm(vh))) * float(rng.uniform(0.5, 1.0))
        ctx = Context(x_a=[d * math.cos(ang), d * math.sin(ang)], x_h=[0.0, 0.0], xh_dot=vh.tolist(),
                      alpha=al, alpha_dot=a_dot, u_c=(1.5 * rng.normal(size=2)).tolist())
        u = np.asarray(ctx.u_c) + form.step(sh, ctx).u_b
        u *= min(1.0, V / np.linalg.norm(u))  # the loop's saturation
        worst = max(worst, _next_excursion(ctx, u)[0])
        u2 = np.asarray(ctx.u_c) + DC.step(DC_SHIELD, ctx).u_b
        assert _next_excursion(ctx, u2)[0] <= 1e-12
    assert worst > 1e-3  # the check can fail: the continuous row lets these samples out by mm


def test_discrete_circle_options_and_backends():
    with pytest.raises(OutOfRangeError, match="gamma"):
        make_formulation("discrete_circle", gamma=600.0)
    with pytest.raises(UnknownNameError, match="clarabel_socp"):
        DC.shield("osqp")
    assert DC.backends() == ("closed_form", "clarabel_socp") and DC.boundary_gain == 1.0
    socp = DC.shield("clarabel_socp")
    rng = np.random.default_rng(0)
    for _ in range(50):
        ctx = Context(x_a=rng.normal(size=2).tolist(), x_h=rng.normal(size=2).tolist(),
                      xh_dot=(0.5 * rng.normal(size=2)).tolist(), alpha=float(rng.uniform(0.5, 1.0)),
                      alpha_dot=float(rng.uniform(-0.5, 0.5)), u_c=rng.normal(size=2).tolist())
        a, b = DC.step(DC_SHIELD, ctx), DC.step(socp, ctx)
        assert a.status is b.status
        assert np.abs(a.u_b - b.u_b).max() <= socp.tolerance * max(1.0, float(np.abs(a.u_b).max()))


# ---------------------------------------------------------------------------
# the no-overshoot outside branch
# ---------------------------------------------------------------------------


def test_no_overshoot_lands_on_x_h_instead_of_crossing_it():
    form = make_formulation("circle_no_overshoot")
    sh = form.shield()
    paper_form = make_formulation("circle")
    psh = paper_form.shield()
    # manual mode: alpha = 0, the vehicle 1 mm from the centre, the F-AC pulling across
    ctx = Context(x_a=[0.001, 0.0], x_h=[0.0, 0.0], xh_dot=[0.2, 0.0], alpha=0.0, alpha_dot=0.0,
                  u_c=[1.5, 0.5])
    u_p = np.asarray(ctx.u_c) + paper_form.step(psh, ctx).u_b
    u_p *= min(1.0, V / np.linalg.norm(u_p))
    e1 = np.asarray(ctx.x_a) + DT * u_p - (np.asarray(ctx.x_h) + DT * np.asarray(ctx.xh_dot))
    assert e1[0] < -1e-4  # the paper's step crosses x_h (the chatter)
    u = np.asarray(ctx.u_c) + form.step(sh, ctx).u_b
    e2 = np.asarray(ctx.x_a) + DT * u - (np.asarray(ctx.x_h) + DT * np.asarray(ctx.xh_dot))
    assert np.linalg.norm(e2) <= 1e-12  # lands on the next x_h
    # inside: the paper's law exactly, wherever its step stays inside
    ctx2 = Context(x_a=[0.1, 0.0], x_h=[0.0, 0.0], xh_dot=[0.0, 0.0], alpha=0.5, alpha_dot=0.0,
                   u_c=[1.0, 0.0])
    np.testing.assert_allclose(form.step(sh, ctx2).u_b, paper_form.step(psh, ctx2).u_b, atol=1e-12)


# ---------------------------------------------------------------------------
# the sampled-data margin
# ---------------------------------------------------------------------------


ZS = make_formulation("zeroing_sampled")
ZS_SHIELD = ZS.shield("casadi_daqp")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(region_step())
def test_the_margin_keeps_the_next_sample_inside(ctx):
    sol = ZS.step(ZS_SHIELD, ctx)
    u = np.asarray(ctx.u_c) + sol.u_b
    if sol.status is not Status.OPTIMAL:
        return  # the tightened row is out of reach within the limits: the guarantee does not apply
    assert np.linalg.norm(u) <= 2.0 * (1 + 1e-9)  # the box keeps |u| within what the margin covers
    exc, _ = _next_excursion(ctx, u)
    scale = 1e-7 * max(1.0, ctx.alpha)  # the QP's tolerance on a row in m^2/s, times dt
    assert exc <= scale


def test_the_general_estimate_bounds_the_rigorous_one_on_the_zeroing_row():
    row = make_formulation("zeroing").sources[0]
    est = SampledMargin(row, dt=DT, input_bound=2.0)
    exact = SampledMargin(row, dt=DT, input_bound=2.0, bound=circle_zeroing_bound(2.0, gamma=1.0, dt=DT))
    rng = np.random.default_rng(1)
    for _ in range(100):
        x_h = rng.normal(size=2)
        al = float(rng.uniform(0.05, 1.0))
        x = x_h + al * float(rng.uniform(0.5, 1.0)) * rng.normal(size=2) / math.sqrt(2)
        p = {"x_h": x_h.tolist(), "alpha": al}
        r = {"x_h": (0.5 * rng.normal(size=2)).tolist(), "alpha": float(rng.normal())}
        uc = rng.normal(size=2).tolist()
        ne, nx = est.margin(x.tolist(), uc, p, r)[0], exact.margin(x.tolist(), uc, p, r)[0]
        assert 0.0 < ne and 0.0 < nx
        # the first-order estimate is within a factor of a few of the rigorous bound, never far below
        assert ne >= 0.5 * nx
        (a0, b0), = row.row_values(x.tolist(), uc, p, r)
        (a1, b1), = est.row_values(x.tolist(), uc, p, r)
        assert a1 == a0 and b1 == pytest.approx(b0 - ne, rel=1e-12, abs=1e-15)


def test_margin_bad_input_is_a_typed_error():
    row = make_formulation("zeroing").sources[0]
    with pytest.raises(OutOfRangeError):
        SampledMargin(row, dt=0.0, input_bound=2.0)
    with pytest.raises(UnknownNameError, match="rate_bounds"):
        SampledMargin(row, dt=DT, input_bound=2.0, rate_bounds={"obstacle": 1.0})


# ---------------------------------------------------------------------------
# the metrics
# ---------------------------------------------------------------------------


def test_chatter_of_a_square_wave_and_of_a_slow_sine():
    N = 2000
    sq = np.where(np.arange(N) % 2 == 0, 1.5, -1.5)[:, None]  # +-1.5 m/s at 500 Hz switching
    tv, hf = chatter(sq, DT)
    assert tv == pytest.approx(3.0 * (N - 1) / (N * DT), rel=1e-12)  # 1500 m/s^2 by hand
    assert hf == pytest.approx(2.25, rel=0.05)  # its whole mean square sits at 250 Hz > 50 Hz
    t = np.arange(N) * DT
    sine = np.column_stack([np.sin(2 * math.pi * t), np.cos(2 * math.pi * t)])  # 1 Hz, |u| = 1
    tv2, hf2 = chatter(sine, DT)
    assert tv2 == pytest.approx(2 * math.pi, rel=1e-3)  # |du/dt| = 2 pi
    assert hf2 < 1e-6 and CHATTER_CUTOFF == 50.0


def test_small_cohort_zero_exits_and_less_chatter():
    from hcbf_qp.compare import compare

    res = compare(["discrete_circle", "circle_no_overshoot"], operators=1, include_paper=True)
    s = {r.name: r.summary() for r in res.results}
    assert s["paper"]["exits_deep"] >= 1  # the check can fail: the paper's law leaks at 2 ms
    for n in ("discrete_circle", "circle_no_overshoot"):
        assert s[n]["exits_deep"] == 0 and s[n]["raised"] == []
        assert s[n]["chatter_tv"] * 10 <= s["paper"]["chatter_tv"]
    assert s["paper"]["effort_applied"] <= s["paper"]["effort"] + 1e-9
    assert "exits>1nm" in res.table()


def test_a_sampled_formulation_refuses_a_loop_at_another_period():
    from hcbf_qp.errors import InvalidInputError
    from hcbf_qp.sim.controllers import Proposed
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import ScriptedOperator

    with pytest.raises(InvalidInputError, match="discrete_circle"):
        simulate(ScriptedOperator(), Proposed("discrete_circle", "auto"), dt=0.004, t_max=0.1)
    own = Proposed("discrete_circle", "auto", options={"dt": 0.001})  # its own period: accepted
    log = simulate(ScriptedOperator(), own, dt=0.001, t_max=0.1)
    assert len(log) == 101
    with pytest.raises(InvalidInputError, match="discrete_circle"):  # and that one only
        simulate(ScriptedOperator(), Proposed("discrete_circle", "auto", options={"dt": 0.001}), t_max=0.1)


def test_the_deprecated_seam_still_refuses_another_period_and_warns():
    """``FormulationLaw`` (``hcbf_qp.sim.region_law``, deprecated) behaves as ``Proposed(name, backend)``."""
    from hcbf_qp.errors import HcbfDeprecationWarning, InvalidInputError
    from hcbf_qp.sim.controllers import Proposed
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import ScriptedOperator
    from hcbf_qp.sim.region_law import FormulationLaw

    msg = r"FormulationLaw is deprecated.*Proposed\(formulation, backend\)"
    with pytest.warns(HcbfDeprecationWarning, match=msg):
        law = FormulationLaw("discrete_circle", "auto")
    with pytest.warns(HcbfDeprecationWarning, match="passing a region-law object to Proposed is deprecated"):
        ctrl = Proposed(law)
    with pytest.raises(InvalidInputError, match="discrete_circle"):
        simulate(ScriptedOperator(), ctrl, dt=0.004, t_max=0.1)
    with pytest.warns(HcbfDeprecationWarning):
        law1 = FormulationLaw("discrete_circle", "auto", dt=0.001)  # its own period: accepted
    # an operator who moves the region and closes the gripper: the law acts on about 40 % of the steps
    def op():
        return ScriptedOperator(phi_h=lambda t: (0.3 * math.sin(3 * t), 0.3),
                                gripper=lambda t: max(0.2, 1 - t))

    with pytest.warns(HcbfDeprecationWarning):
        old = simulate(op(), Proposed(law1), dt=0.001, t_max=1.0)
    new = simulate(op(), Proposed("discrete_circle", "auto", options={"dt": 0.001}), dt=0.001, t_max=1.0)
    assert len(old) == len(new) == 1001
    assert 100 < new.intervenes.sum() < 1000 and np.abs(new.u_b).max() > 0.1
    for name in ("x_a", "x_h", "u_b", "u_a", "beta", "intervenes"):  # the same steps, bit for bit
        np.testing.assert_array_equal(getattr(old, name), getattr(new, name))


def test_the_readme_and_docs_figures_are_the_benchmarks():
    """The README's sampled-data table is the one benchmarks/sampled_data.py wrote (from its JSON)."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("sampled_data_bench", root / "benchmarks/sampled_data.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    doc = json.loads((root / "docs" / "sampled-data.json").read_text())
    rows = mod.summary_rows(doc)
    readme = (root / "README.md").read_text()
    md = (root / "docs" / "sampled-data.md").read_text()
    for line in rows:
        assert line in readme and line in md, line
    assert "\n".join(mod.render(doc)) == md  # the Markdown is the JSON rendered, untouched
    # the claims of the README and the issue: no deep exit for the discrete-time CBF, 10x less chatter
    assert doc["pilot"]["discrete_circle"]["exits_deep"] == 0
    assert doc["stress"]["discrete_circle"]["exits_deep"] == 0
    assert doc["config"]["operators"] >= 32 and doc["config"]["episodes"] >= 32
    assert doc["pilot"]["discrete_circle"]["chatter_tv_B"] * 10 <= doc["pilot"]["paper"]["chatter_tv_B"]

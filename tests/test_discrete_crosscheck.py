"""The discrete_circle cross-check is deterministic in its verdict: the SOCP's answers are certified.

It used to fail about 1 % of random cases: on a large ball barely reaching the speed disk
(R >> v) Clarabel ends ``AlmostSolved`` short of its 1e-10 settings, the ball shield reported
that as ``optimal_inaccurate``, and the cross-check (which requires every backend's status to
be the reference's) failed the case although the answer was within 6e-6 of the exact one. Now
the ball shield certifies the SOCP's answer (:func:`hcbf_qp.discrete.check_projection`) and
``OPTIMAL`` means the certificate accepted it; a wrong answer is still refused (injected below).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcbf_qp.crosscheck import crosscheck
from hcbf_qp.discrete import BallShield, check_projection, project_two_balls
from hcbf_qp.formulation import make_formulation, random_contexts
from hcbf_qp.qp import Status

DC = make_formulation("discrete_circle")


@pytest.mark.parametrize("seed", [0, 1])
def test_discrete_circle_crosscheck_passes_on_thousands_of_random_cases(seed):
    """2 x 2,000 cases (the figure in hcbf_qp.discrete's docstring): every answer certified, within 1e-9."""
    ctxs = random_contexts(DC, 2000, seed)
    # the regime that made it flaky is in these cases: Clarabel itself says AlmostSolved on some
    socp = DC.shield("clarabel_socp")
    raw = []
    for _, ctx in ctxs:
        p, r = DC.params(ctx)
        c, R = DC.ball(ctx.x_a, ctx.u_c, p, r)
        if R >= max(0.0, math.hypot(*c) - DC.options["speed_limit"]):  # not relaxed: the SOCP runs
            raw.append(socp._solve_socp(list(ctx.u_c), c, R)[1])
    assert Status.OPTIMAL_INACCURATE in raw and len(raw) > 1000
    rep = crosscheck(ctxs, formulation=DC)
    assert rep.ok, rep.table()
    ref, socp_route = rep.routes
    assert ref.name == "shield:closed_form" and socp_route.name == "shield:clarabel_socp"
    assert socp_route.status == ref.status  # one status per case, the same as the exact reduction
    assert socp_route.failures == 0 and socp_route.max_rel_error <= 1e-9


def _random_projection(rng):
    c = rng.normal(size=2) * 3.0
    R = float(abs(rng.normal()) * 3.0)
    p = rng.normal(size=2) * 3.0
    return p, c, R


def test_check_projection_accepts_the_exact_projection_and_refuses_wrong_ones():
    rng = np.random.default_rng(5)
    seen = {"ball": 0, "both": 0, "none": 0}
    checked = 0
    while checked < 400:
        p, c, R = _random_projection(rng)
        u = project_two_balls(p.tolist(), c.tolist(), R, [0.0, 0.0], 2.0)
        if u is None:
            continue
        checked += 1
        balls = [(c, R), ([0.0, 0.0], 2.0)]
        assert check_projection(p, u, balls, 1e-10) == "", (p, c, R, u)
        ua = np.asarray(u)
        act = (abs(np.linalg.norm(ua - c) - R) < 1e-9) + 2 * (abs(np.linalg.norm(ua) - 2.0) < 1e-9)
        seen["none" if act == 0 else "both" if act == 3 else "ball"] += 1
        S = max(1.0, float(np.linalg.norm(p)), float(np.linalg.norm(ua)))
        if act:  # moved along the boundary of an active ball (tangent): feasible, not stationary
            n = (ua - c) if act & 1 else ua
            t = np.array([-n[1], n[0]]) / np.linalg.norm(n)
            for sgn in (1.0, -1.0):
                moved = ua + sgn * 1e-3 * S * t
                moved = c + (moved - c) * (R / np.linalg.norm(moved - c)) if act & 1 else moved * (
                    2.0 / np.linalg.norm(moved))
                why = check_projection(p, moved, balls, 1e-5)
                assert why, (p, c, R, u)
        # pushed outward through an active ball, or any way at all when nothing is active
        away = (ua - c) / np.linalg.norm(ua - c) if act & 1 else (ua / 2.0 if act else rng.normal(size=2))
        out = ua + 1e-3 * S * away
        assert check_projection(p, out, balls, 1e-5) != ""
    assert min(seen.values()) > 10, seen  # every active set exercised


def test_check_projection_conditions_by_hand():
    # one ball of radius 1 at the origin, p = (3, 0): the projection is (1, 0) with mu = 2
    balls = [([0.0, 0.0], 1.0)]
    assert check_projection([3.0, 0.0], [1.0, 0.0], balls, 1e-12) == ""
    assert check_projection([3.0, 0.0], [1.0 + 1e-6, 0.0], balls, 1e-9).startswith("infeasible")
    assert check_projection([3.0, 0.0], [0.5, 0.0], balls, 1e-9).startswith("not stationary")
    # p inside the ball: the answer is p itself, and the multiplier may not be negative
    assert check_projection([0.5, 0.0], [0.5, 0.0], balls, 1e-12) == ""
    assert check_projection([0.5, 0.0], [1.0, 0.0], balls, 1e-9).startswith("not stationary")
    # a ball of radius 0 is a point: its centre is the answer whatever p
    assert check_projection([3.0, 4.0], [1.0, 1.0], [([1.0, 1.0], 0.0)], 1e-12) == ""
    # a ball of infinite radius constrains nothing
    assert check_projection([3.0, 4.0], [3.0, 4.0], [([0.0, 0.0], math.inf)], 1e-12) == ""


def test_an_uncertified_socp_answer_is_optimal_inaccurate_and_says_why(monkeypatch):
    ball = BallShield(lambda x, u, p, r: (p["c"], p["R"]), m=2, n=2, speed_limit=2.0, backend="clarabel_socp")
    args = ([0.0, 0.0], [3.0, 0.0], {"c": [0.0, 0.0], "R": 1.0})
    good = ball.step(*args)
    assert good.status is Status.OPTIMAL and good.message == ""
    np.testing.assert_allclose(good.u_b, [-2.0, 0.0], atol=1e-5)
    real = ball._solve_socp

    def off(uc, c, R):
        u, st = real(uc, c, R)
        return [u[0] - 1e-3, u[1] + 1e-3], st  # a wrong answer the solver calls Solved

    monkeypatch.setattr(ball, "_solve_socp", off)
    bad = ball.step(*args)
    assert bad.status is Status.OPTIMAL_INACCURATE
    assert bad.message.startswith("clarabel_socp (OPTIMAL): the answer is not certified: ")


def test_a_nearly_right_socp_answer_is_refined_to_the_exact_projection(monkeypatch):
    """An interior-point answer 1e-6 off (within the stated 1e-5) is polished to rounding, and certified."""
    ball = BallShield(lambda x, u, p, r: (p["c"], p["R"]), m=2, n=2, speed_limit=2.0, backend="clarabel_socp")
    rng = np.random.default_rng(8)
    real = ball._solve_socp
    monkeypatch.setattr(ball, "_solve_socp",
                        lambda uc, c, R: ([v + 1e-6 for v in real(uc, c, R)[0]], Status.OPTIMAL))
    done = 0
    while done < 100:
        p, c, R = _random_projection(rng)
        exact = project_two_balls(p.tolist(), c.tolist(), R, [0.0, 0.0], 2.0)
        if exact is None or np.abs(np.subtract(exact, p)).max() == 0.0:
            continue
        done += 1
        sol = ball.step([0.0, 0.0], p.tolist(), {"c": c.tolist(), "R": R})
        assert sol.status is Status.OPTIMAL, sol.message
        np.testing.assert_allclose(p + sol.u_b, exact, rtol=0, atol=1e-12 * max(1.0, np.abs(p).max()))

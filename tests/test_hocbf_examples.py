"""The double-integrator and unicycle examples: every step against an independent solution."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _kkt import kkt_solve

from hcbf_qp.examples import double_integrator as di
from hcbf_qp.examples import unicycle as uni


@pytest.fixture(scope="module")
def di_trace():
    return di.run()


def di_row_by_hand(x, uc, t):
    """The order-2 row of the moving, breathing disc, by hand (a u_b <= b)."""
    o = di.obstacle_at(t)
    k1, k2 = di.GAINS
    p, v = x[:2], x[2:]
    e, ed = p - o["c"], v - o["c_dot"]
    r, rd, rdd = o["r"], o["r_dot"], o["r_ddot"]
    h = e @ e - r * r
    hd = 2 * e @ ed - 2 * r * rd
    psi1 = hd + k1 * h
    # psi1' = 2|ed|^2 + 2 e.(u - c'') - 2 r'^2 - 2 r r'' + k1 h'
    drift = 2 * ed @ ed - 2 * e @ o["c_ddot"] - 2 * rd * rd - 2 * r * rdd + k1 * hd
    a = -2 * e
    b = drift + 2 * e @ uc + k2 * psi1
    return a, b


def test_di_rows_and_answers_by_hand(di_trace):
    n_active = 0
    for st in di_trace.steps:
        a, b = di_row_by_hand(st.x, st.u_c, st.t)
        ((ra, rb),) = st.rows
        assert ra == pytest.approx(a.tolist(), rel=1e-12, abs=1e-12)
        assert rb == pytest.approx(b, rel=1e-10, abs=1e-10)
        lo, hi = -di.U_MAX - st.u_c, di.U_MAX - st.u_c
        G = np.vstack([a, np.eye(2), -np.eye(2)])
        hvec = np.concatenate([[b], hi, -lo])
        z, active = kkt_solve(2 * np.eye(2), np.zeros(2), G, hvec)
        assert st.status == "OPTIMAL"
        assert st.u_b == pytest.approx(z, abs=1e-7 * (1 + np.abs(z).max()))
        n_active += 0 in active
    assert n_active > 50  # the obstacle is in the way for a good part of the run


def test_di_closed_loop_is_safe_and_the_shield_is_needed(di_trace):
    assert di_trace.h["obstacle"].min() > 0.0
    assert di_trace.h_fine["obstacle"].min() > 0.0  # between samples too (RK4 substeps)
    assert np.linalg.norm(di_trace.x[-1, :2] - di.GOAL) < 0.05
    free = di.run(shielded=False)
    assert free.h["obstacle"].min() < -0.1  # without it the vehicle hits the obstacle


def uni_rows_by_hand(x, uc, t):
    o = uni.obstacles_at(t)
    px, py, psi = x
    L = uni.LOOKAHEAD
    q = np.array([px + L * math.cos(psi), py + L * math.sin(psi)])
    dq_du = np.array(
        [[math.cos(psi), -L * math.sin(psi)], [math.sin(psi), L * math.cos(psi)]]
    )  # d q'/d[v, w]
    rows = []
    for i in (1, 2):
        c, cd = np.array(o[f"c{i}"]), np.array(o[f"c{i}_rate"])
        r = uni.R_OBS[i - 1] + L
        h = (q - c) @ (q - c) - r * r
        Lg = 2 * (q - c) @ dq_du
        rows.append((-Lg, Lg @ uc - 2 * (q - c) @ cd + uni.GAMMA * h))
    return rows


@pytest.fixture(scope="module")
def uni_trace():
    return uni.run()


def test_unicycle_rows_and_answers_by_hand(uni_trace):
    lo, hi = np.array(uni.LIMITS[0]), np.array(uni.LIMITS[1])
    n_two = 0
    for st in uni_trace.steps:
        rows = uni_rows_by_hand(st.x, st.u_c, st.t)
        for (ra, rb), (a, b) in zip(st.rows, rows):
            assert ra == pytest.approx(a.tolist(), rel=1e-12, abs=1e-12)
            assert rb == pytest.approx(b, rel=1e-11, abs=1e-11)
        G = np.vstack([rows[0][0], rows[1][0], np.eye(2), -np.eye(2)])
        hvec = np.concatenate([[rows[0][1], rows[1][1]], hi - st.u_c, -(lo - st.u_c)])
        z, active = kkt_solve(2 * np.eye(2), np.zeros(2), G, hvec)
        assert st.u_b == pytest.approx(z, abs=1e-7 * (1 + np.abs(z).max()))
        n_two += (0 in active) + (1 in active) >= 1
    assert n_two > 50


def test_unicycle_closed_loop(uni_trace):
    for v in uni_trace.h.values():
        assert v.min() > 0.0
    assert np.linalg.norm(uni_trace.x[-1, :2] - uni.GOAL) < 0.1


def test_unicycle_lie_derivatives_match_finite_differences():
    """State-dependent g(x): L_f h + L_g h u + dh/dt against central differences along the motion."""
    sys, bars, _ = uni.build()
    b = bars[0]
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(size=3)
        u = rng.normal(size=2)
        c, cd = rng.normal(size=2), rng.normal(size=2)
        ev = b.evaluate(x, {"c1": c}, {"c1": cd})
        xd = sys.xdot(x, u)
        eps = 1e-6
        fd = (b.value(x + eps * xd, {"c1": c + eps * cd}) - b.value(x - eps * xd, {"c1": c - eps * cd})) / (
            2 * eps
        )
        assert fd == pytest.approx(ev.B_dot(u), rel=1e-8, abs=1e-9)

"""The planar ROV model and the paper's region on it through a high-order construction."""

from __future__ import annotations

import numpy as np
import pytest
from _kkt import kkt_solve

from hcbf_qp.barrier import ZeroingBarrier
from hcbf_qp.errors import InvalidInputError, RelativeDegreeError, ShapeError
from hcbf_qp.examples import rov
from hcbf_qp.region import circle
from hcbf_qp.vehicles import BLUEROV2_HEAVY as P
from hcbf_qp.vehicles import RovParameters, rov_2d

MX, MY = 13.5 + 6.36, 13.5 + 7.12


def test_model_by_hand():
    sys = rov_2d()
    x = [1.0, -2.0, 0.4, -0.3]
    tau = [50.0, -20.0]
    xd = sys.xdot(x, tau)
    assert xd.tolist() == pytest.approx(
        [0.4, -0.3, (-13.7 * 0.4 - 141.0 * 0.4 * 0.4 + 50.0) / MX, (-0.0 * -0.3 + 217.0 * 0.09 - 20.0) / MY],
        rel=1e-14,
    )
    # the top speed is where full thrust balances the drag
    v = P.top_speed(0)
    assert 13.7 * v + 141.0 * v * v == pytest.approx(113.0, rel=1e-12)
    assert P.input_limits() == ((-113.0, -113.0), (113.0, 113.0))
    with pytest.raises(ShapeError):
        rov_2d("bluerov")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError):
        rov_2d(RovParameters(-1.0, (0, 0), (0, 0), (0, 0), (1, 1)))


def test_lie_derivatives_match_finite_differences():
    """L_f and L_g of the region's l on the ROV, against central differences of the model."""
    sys = rov_2d()
    h = rov.build("zeroing")[1]
    x = np.array([0.3, -0.2, 0.25, -0.4])
    p = {"x_h": [0.1, 0.05], "alpha": 0.8}
    ev = h.evaluate(x, p, {"x_h": [0.0, 0.0], "alpha": 0.0})
    eps = 1e-6
    for u in ([0.0, 0.0], [30.0, -10.0]):
        xd = sys.xdot(x, u)
        fd = (h.value(x + eps * xd, p) - h.value(x - eps * xd, p)) / (2 * eps)
        assert fd == pytest.approx(ev.LfB + ev.LgB @ np.array(u), rel=1e-8, abs=1e-10)
    assert ev.LgB.tolist() == [0.0, 0.0]  # relative degree 2: the thrust is not in h'


def test_first_order_rows_are_refused_on_the_rov():
    with pytest.raises(RelativeDegreeError, match="relative degree 2"):
        ZeroingBarrier(rov.build("zeroing")[1])
    B = circle(rov_2d(), position=(0, 1)).as_barrier()
    with pytest.raises(RelativeDegreeError, match="HighOrderBarrier"):
        ZeroingBarrier(B)


def zeroing_row_by_hand(x, uc, o):
    k1, k2 = rov.POLES
    p, v = x[:2], x[2:]
    e, ed = p - np.array(o["x_h"]), v - np.array(o["x_h_dot"])
    al, ald, aldd = o["alpha"], o["alpha_dot"], o["alpha_ddot"]
    h = al * al - e @ e
    hd = 2 * al * ald - 2 * e @ ed
    psi1 = hd + k1 * h
    drag = np.array([(-13.7 * v[0] - 141.0 * abs(v[0]) * v[0]) / MX, (-217.0 * abs(v[1]) * v[1]) / MY])
    drift = 2 * ald * ald + 2 * al * aldd - 2 * ed @ ed - 2 * e @ (drag - np.array(o["x_h_ddot"])) + k1 * hd
    gcol = -2 * e / np.array([MX, MY])  # d psi1'/d tau
    return -gcol, drift + gcol @ uc + k2 * psi1


@pytest.fixture(scope="module")
def pilot():
    return rov.run("zeroing", "pilot", margin=rov.MARGIN)


def test_pilot_steps_against_an_independent_solution(pilot):
    lo, hi = np.array(P.input_limits()[0]), np.array(P.input_limits()[1])
    n_active = 0
    for st in pilot.steps[::5]:
        o = rov.region_at("pilot", st.t)
        a, b = zeroing_row_by_hand(st.x, st.u_c, o)
        b -= rov.POLES[0] * rov.POLES[1] * rov.MARGIN  # h carries the margin: k2 k1 (-margin) in b
        ((ra, rb),) = st.rows
        assert ra == pytest.approx(a.tolist(), rel=1e-12, abs=1e-15)
        assert rb == pytest.approx(b, rel=1e-10, abs=1e-10)
        G = np.vstack([a, np.eye(2), -np.eye(2)])
        z, active = kkt_solve(2 * np.eye(2), np.zeros(2), G, np.concatenate([[b], hi - st.u_c, st.u_c - lo]))
        assert st.u_b == pytest.approx(z, abs=1e-7 * (1 + np.abs(z).max()))
        n_active += 0 in active
    assert n_active > 20


@pytest.mark.parametrize("episode", list(rov.EPISODES))
def test_region_is_invariant_in_closed_loop(episode, pilot):
    """Inside the pilot's region at every sample and RK4 substep; without the shield, far outside."""
    tr = pilot if episode == "pilot" else rov.run("zeroing", episode, margin=rov.MARGIN)
    assert tr.h["l"].min() >= 0.0 and tr.h_fine["l"].min() >= 0.0
    assert np.abs(tr.u).max() <= 113.0 + 1e-6  # the thrust limits hold
    assert {s.status for s in tr.steps} == {"OPTIMAL"}
    g = rov.run("growth", episode)  # the paper's barrier (eq. 6) with Definition 1 at order 1
    assert g.h_fine["l"].min() > 0.0
    free = rov.run("zeroing", episode, shielded=False)
    assert free.h_fine["l"].min() < -0.5


def test_sampled_data_gap_shrinks_with_the_period():
    """Without the margin the continuous-time guarantee is only violated by the hold, O(dt)."""
    v1 = rov.run("zeroing", "pilot", dt=0.02, duration=27.0).h_fine["l"].min()
    v2 = rov.run("zeroing", "pilot", dt=0.01, duration=27.0).h_fine["l"].min()
    assert -0.003 < v2 < 0.0 and v1 < 0.0  # docs/beyond.md: "between 0 and -0.003 m^2" at 0.01 s
    assert v2 / v1 == pytest.approx(0.5, abs=0.1)  # first order in dt


def test_growth_chain_on_the_papers_barrier_by_finite_differences():
    """psi_1 = K B + C - B' for eq. 6 on the ROV with a moving, resizing region; the row's psi_1'."""
    rv, B, hb, _ = rov.build("growth")
    K, C, k2 = rov.GROWTH
    x = np.array([0.3, -0.1, 0.2, 0.15])
    p = {"x_h": [0.05, 0.02], "x_h_dot": [0.1, -0.05], "alpha": 0.9, "alpha_dot": -0.04}
    r = {"x_h_dot": [0.02, 0.03], "alpha_dot": 0.01}
    u = np.array([20.0, -15.0])
    row = hb.row(x, [0.0, 0.0], p, r)
    xd = rv.xdot(x, u)
    eps = 1e-6

    def at(s):
        pp = {
            "x_h": (np.array(p["x_h"]) + s * np.array(p["x_h_dot"])).tolist(),
            "x_h_dot": (np.array(p["x_h_dot"]) + s * np.array(r["x_h_dot"])).tolist(),
            "alpha": p["alpha"] + s * p["alpha_dot"],
            "alpha_dot": p["alpha_dot"] + s * r["alpha_dot"],
        }
        return hb.psi_values(x + s * xd, pp, r)

    d = (at(eps) - at(-eps)) / (2 * eps)
    psi = row.info["psi"]
    assert psi[0] == pytest.approx(B.value(x, {"x_h": p["x_h"], "alpha": p["alpha"]}), rel=1e-14)
    assert psi[1] == pytest.approx(K * psi[0] + C - d[0], rel=1e-7)
    # psi_1' along the motion = drift + L_g psi_1 u, with a = -L_g psi_1, b = drift + k2 psi_1 (u_c = 0)
    assert d[1] == pytest.approx(row.b - k2 * psi[1] - float(row.a @ u), rel=1e-6)


@pytest.mark.parametrize("episode", list(rov.EPISODES))
def test_the_same_region_law_on_the_double_integrator(episode):
    """The pilot scenario and the stress episodes on a 2-D double integrator (zeroing form)."""
    tr = rov.run("zeroing", episode, vehicle="double_integrator", margin=rov.MARGIN)
    assert tr.h["l"].min() >= 0.0 and tr.h_fine["l"].min() >= 0.0
    assert np.abs(tr.u).max() <= rov.DI_ACCEL + 1e-9
    assert {s.status for s in tr.steps} == {"OPTIMAL"}
    assert rov.run("zeroing", episode, vehicle="double_integrator", shielded=False).h_fine["l"].min() < -0.5

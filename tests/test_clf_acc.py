"""CLF rows and the CLF-CBF-QP: the CBF-CLF-Helper adaptive cruise control demo, re-solved independently."""

from __future__ import annotations

import numpy as np
import pytest
from _kkt import kkt_solve

from hcbf_qp import dynamics
from hcbf_qp.barrier import SymbolicBarrier
from hcbf_qp.clf import LyapunovRow
from hcbf_qp.errors import RelativeDegreeError, ShapeError
from hcbf_qp.examples import acc
from hcbf_qp.vehicles import ACC_PARAMETERS as P

M, G = P.m, P.g


def hand_terms(x):
    """V, LfV, LgV, h, Lfh, Lgh of the demo, by hand."""
    _, v, z = x
    Fr = P.f0 + P.f1 * v + P.f2 * v * v
    V = (v - P.vd) ** 2
    LfV = 2 * (v - P.vd) * (-Fr / M)
    LgV = 2 * (v - P.vd) / M
    dh_dv = -P.T_h + (P.v0 - v) / (P.cd * G)
    h = z - P.T_h * v - 0.5 * (P.v0 - v) ** 2 / (P.cd * G)
    Lfh = dh_dv * (-Fr / M) + (P.v0 - v)
    Lgh = dh_dv / M
    return V, LfV, LgV, h, Lfh, Lgh


def helper_qp(x):
    """CBF-CLF-Helper's ctrlCbfClfQp at x (u_ref = 0, free-signed slack), by KKT enumeration."""
    V, LfV, LgV, h, Lfh, Lgh = hand_terms(x)
    umin, umax = P.input_limits()
    A = [[LgV, -1.0], [-Lgh, 0.0], [1.0, 0.0], [-1.0, 0.0]]
    b = [-LfV - acc.CLF_RATE * V, Lfh + acc.CBF_RATE * h, umax, -umin]
    H = np.diag([2.0 / M**2, acc.SLACK_P])
    z, active = kkt_solve(H, np.zeros(2), A, b)
    return z, active


@pytest.fixture(scope="module")
def trace():
    return acc.run()


def test_rows_match_hand_derivatives(trace):
    for st in trace.steps[::50]:
        V, LfV, LgV, h, Lfh, Lgh = hand_terms(st.x)
        (a_clf, b_clf), (a_cbf, b_cbf) = st.rows
        assert st.row_names == ("clf", "cbf")
        assert a_clf[0] == pytest.approx(LgV, rel=1e-12, abs=1e-15)
        assert b_clf == pytest.approx(-LfV - acc.CLF_RATE * V, rel=1e-12, abs=1e-9)
        assert a_cbf[0] == pytest.approx(-Lgh, rel=1e-12)
        assert b_cbf == pytest.approx(Lfh + acc.CBF_RATE * h, rel=1e-12, abs=1e-9)


def test_every_step_matches_the_helpers_qp(trace):
    """Each step's u and slack against the helper's own QP, solved exactly by KKT enumeration."""
    umax = P.input_limits()[1]
    n_cbf_active = n_bound_active = 0
    for st in trace.steps:
        z, active = helper_qp(st.x)
        assert st.status == "OPTIMAL"
        # u ~ 1e3 N; the backend's tolerance 1e-9 is on rows equilibrated to O(1)
        assert st.u_b[0] == pytest.approx(z[0], abs=1e-6 * umax)
        assert st.slack["clf"] == pytest.approx(max(z[1], 0.0), abs=1e-5 * (1 + abs(z[1])))
        n_cbf_active += 1 in active
        n_bound_active += (2 in active) or (3 in active)
    # the demo exercises every regime: the CBF takes over, full throttle/brake saturates
    assert n_cbf_active > 100 and n_bound_active >= 5


def test_closed_loop_reproduces_the_demo(trace):
    hs = trace.h["cbf"]
    assert hs.min() >= -1e-6  # safe throughout (sampled data: to rounding of the hold)
    v = trace.x[:, 1]
    assert v.max() > 22.0  # accelerates toward v_d = 24 first (the CLF)
    assert v[-1] == pytest.approx(P.v0, abs=0.05)  # then follows the lead car
    # the gap settles where h = 0 at v = v0: z = T_h v0
    assert trace.x[-1, 2] == pytest.approx(P.T_h * P.v0, rel=5e-3)
    assert trace.u.max() == pytest.approx(P.input_limits()[1], rel=1e-9)  # saturates at 0.3 m g


def test_injected_wrong_answer_is_caught():
    """The independent check can fail: a perturbed u is not the helper's optimum."""
    x = np.array([0.0, 20.0, 100.0])
    z, _ = helper_qp(x)
    shield = acc.build()[3]
    sol = shield.step(x.tolist(), [0.0], {}, {})
    assert sol.u_b[0] == pytest.approx(z[0], abs=1e-3)
    assert not (sol.u_b[0] + 1.0 == pytest.approx(z[0], abs=1e-3))


def test_lyapunov_row_identities():
    """Equality in the CLF row gives V' = -lambda V exactly (finite-difference check of V')."""
    car = acc.build()[0]
    V = SymbolicBarrier(lambda x: (x[1] - P.vd) ** 2, car, name="V")
    row = LyapunovRow(V, 3.0).row([0.0, 18.0, 50.0], [100.0])
    ub = row.b / row.a[0]  # a u_b = b
    u = 100.0 + ub
    x = np.array([0.0, 18.0, 50.0])
    eps = 1e-6
    Vdot = (V.value(x + eps * car.xdot(x, [u])) - V.value(x - eps * car.xdot(x, [u]))) / (2 * eps)
    assert Vdot == pytest.approx(-3.0 * V.value(x), rel=1e-7)
    assert LyapunovRow(V, 3.0).row_values([0.0, 18.0, 50.0], [100.0], {}, {}) == [(row.a.tolist(), row.b)]


def test_lyapunov_refuses_relative_degree_two():
    di = dynamics.double_integrator(1)
    V = SymbolicBarrier(lambda x: x[0] ** 2, di, name="V")
    with pytest.raises(RelativeDegreeError, match="relative degree 2"):
        LyapunovRow(V)
    with pytest.raises(ShapeError):
        LyapunovRow("not a barrier")  # type: ignore[arg-type]


def test_clf_with_time_varying_target():
    """A moving set point: dV/dt enters the row (rates required)."""
    di = dynamics.single_integrator(1)
    V = SymbolicBarrier(lambda x, r: (x[0] - r) ** 2, di, {"r": 1}, name="V")
    L = LyapunovRow(V, 2.0)
    row = L.row([1.0], [0.0], {"r": 0.5}, {"r": 0.25})
    # V = 0.25, LgV = 1, dV/dt = -2 (x - r) r' = -0.25
    assert row.a.tolist() == [1.0]
    assert row.b == pytest.approx(-(0.0 + 0.0 - 0.25 + 2.0 * 0.25), abs=1e-15)
    assert L.rate_names == ("r",)

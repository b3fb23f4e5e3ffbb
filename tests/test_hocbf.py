"""High-order CBFs: relative degree detection, the chain, the rows, and the first-order refusal."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics
from hcbf_qp.barrier import GrowthBarrier, SymbolicBarrier, ZeroingBarrier
from hcbf_qp.classk import Linear, Power, Rational
from hcbf_qp.errors import BarrierDefinitionError, InvalidInputError, RelativeDegreeError, UnknownNameError
from hcbf_qp.hocbf import HighOrderBarrier, derivative_name
from hcbf_qp.reldeg import identically_zero, relative_degree
from hcbf_qp.vehicles import rov_2d


def obstacle(sys, d=2):
    return SymbolicBarrier(lambda x, c, r: ca.sumsqr(x[:d] - c) - r**2, sys, {"c": d, "r": 1}, name="obs")


# -- the refusal of a first-order row ------------------------------------------------------


def test_first_order_rows_refuse_relative_degree_two():
    h = obstacle(dynamics.double_integrator(2))
    with pytest.raises(RelativeDegreeError) as ei:
        ZeroingBarrier(h, 1.0)
    msg = str(ei.value)
    assert "relative degree 2" in msg and "HighOrderBarrier" in msg and "structural" in msg
    with pytest.raises(RelativeDegreeError, match="relative degree 2"):
        GrowthBarrier(h, 1.0, 1.0)
    with pytest.raises(RelativeDegreeError, match="relative degree 2"):
        ZeroingBarrier(obstacle(rov_2d()), 1.0)
    # a velocity barrier on the same system is fine (relative degree 1)
    v = SymbolicBarrier(lambda x: 1.0 - ca.sumsqr(x[2:]), dynamics.double_integrator(2), name="speed")
    ZeroingBarrier(v, 1.0)
    # the unicycle's L_g h vanishes only where the heading is perpendicular: accepted
    ZeroingBarrier(obstacle(dynamics.unicycle()), 1.0)


def test_numerical_guard_catches_an_unsimplified_identity():
    """L_g h = v-coefficient cosh^2 - sinh^2 - 1: not simplified away, zero at every probe."""
    di = dynamics.double_integrator(1)
    h = SymbolicBarrier(lambda x: x[0] + x[1] * (ca.cosh(x[0]) ** 2 - ca.sinh(x[0]) ** 2 - 1.0), di, name="h")
    with pytest.raises(RelativeDegreeError, match="numerical"):
        ZeroingBarrier(h)
    r, how, _ = relative_degree(h.expr, di.x, di.f_sym, di.g_sym, [])
    assert (r, how) == (2, "numerical")
    # without the relative scale the probe sees rounding, not zero: the scale is what decides
    lg = ca.jacobian(h.expr, di.x) @ di.g_sym
    assert identically_zero(lg, [di.x]) == ""


def test_tiny_units_are_not_mistaken_for_zero():
    """A barrier in nano-units has a tiny but real L_g h: relative degree 1 (the probe is relative)."""
    si = dynamics.single_integrator(1)
    h = SymbolicBarrier(lambda x: 1e-12 * (1.0 - x[0] ** 2), si, name="tiny")
    ZeroingBarrier(h)


# -- the chain -------------------------------------------------------------------------------


P = {"c": [0.0, 0.0], "c_dot": [0.3, 0.0], "r": 1.0, "r_dot": 0.1}
R = {"c_dot": [0.0, 0.1], "r_dot": -0.05}
X = [2.0, 0.0, -1.0, 0.5]
UC = [0.1, 0.2]


def test_order_two_row_by_hand():
    hb = HighOrderBarrier(obstacle(dynamics.double_integrator(2)), [1.0, 2.0])
    assert hb.order == 2 and hb.detected_by == "structural"
    assert hb.parameters == {"c": 2, "c_dot": 2, "r": 1, "r_dot": 1}
    assert hb.rate_names == ("c_dot", "r_dot")
    row = hb.row(X, UC, P, R)
    # h = |p-c|^2 - r^2 = 3; h' = 2(p-c).(v-c') - 2 r r' = -5.4; psi1 = h' + h = -2.4
    # psi1' = 2|v-c'|^2 + 2(p-c).(u-c'') - 2 r'^2 - 2 r r'' + h'
    drift = 2 * 1.94 - 2 * (2 * 0.0 + 0 * 0.1) - 2 * 0.01 + 2 * 0.05 - 5.4
    assert row.info["psi"].tolist() == pytest.approx([3.0, -2.4], rel=1e-14)
    assert row.a.tolist() == [-4.0, -0.0]
    assert row.b == pytest.approx(drift + 4.0 * 0.1 + 2.0 * -2.4, rel=1e-14)
    assert hb.rows(X, UC, P, R)[0].b == row.b


def _fd_psi(hb, x, xdot, p, pdot, s):
    """psi at (x + s xdot, p + s pdot): a first-order step along the motion."""
    xx = np.array(x) + s * np.array(xdot)
    pp = {
        k: np.atleast_1d(np.array(v, float)) + s * np.atleast_1d(np.array(pdot[k], float))
        for k, v in p.items()
    }
    return hb.psi_values(
        xx, {k: v.tolist() for k, v in pp.items()}, {k: [0.0] * hb.parameters[k] for k in hb.rate_names}
    )


@pytest.mark.parametrize(
    "kappas", [[1.0, 2.0], [Rational(2.0, 0.5), Power(3.0, 0.5)], [Power(1.0, 2.0), Linear(0.7)]]
)
def test_chain_is_the_time_derivative(kappas):
    """psi_1 - kappa_1(psi_0) = d psi_0/dt, and on the row psi_1' = -kappa_2(psi_1) (finite differences)."""
    sys = dynamics.double_integrator(2)
    hb = HighOrderBarrier(obstacle(sys), kappas)
    row = hb.row(X, UC, P, R)
    ub = row.b * row.a / float(row.a @ row.a)
    u = np.array(UC) + ub
    xdot = sys.xdot(X, u)
    pdot = {"c": P["c_dot"], "c_dot": R["c_dot"], "r": P["r_dot"], "r_dot": R["r_dot"]}
    eps = 1e-6
    d = (_fd_psi(hb, X, xdot, P, pdot, eps) - _fd_psi(hb, X, xdot, P, pdot, -eps)) / (2 * eps)
    psi = row.info["psi"]
    k1, k2 = hb.class_ks
    assert d[0] == pytest.approx(psi[1] - k1(psi[0]), rel=1e-7)
    assert d[1] == pytest.approx(-k2(psi[1]), rel=1e-6, abs=1e-8)


def test_order_one_equals_the_first_order_rows():
    si = dynamics.single_integrator(2)
    h = SymbolicBarrier(lambda x, c, r: r**2 - ca.sumsqr(x - c), si, {"c": 2, "r": 1}, name="disc")
    p, r = {"c": [0.1, 0.2], "r": 1.3}, {"c": [0.3, -0.2], "r": 0.05}
    for kappa in (2.0, Rational(2.0, 0.3)):
        hb = HighOrderBarrier(h, kappa)
        assert hb.order == 1 and hb.rate_names == ("c", "r") and hb.parameters == h.parameters
        a, b = (
            hb.row([0.5, -0.4], [0.2, 0.1], p, r),
            ZeroingBarrier(h, kappa).row([0.5, -0.4], [0.2, 0.1], p, r),
        )
        assert a.a.tolist() == pytest.approx(b.a.tolist(), rel=1e-12)
        assert a.b == pytest.approx(b.b, rel=1e-12)
    B = SymbolicBarrier(lambda x, c, r: ca.sumsqr(x - c) / r, si, {"c": 2, "r": 1}, name="B")
    g, gb = HighOrderBarrier(B, growth=(0.5, 0.2)), GrowthBarrier(B, 0.5, 0.2)
    a, b = g.row([0.5, -0.4], [0.2, 0.1], p, r), gb.row([0.5, -0.4], [0.2, 0.1], p, r)
    assert a.a.tolist() == pytest.approx(b.a.tolist(), rel=1e-12) and a.b == pytest.approx(b.b, rel=1e-12)


def test_growth_order_two_by_hand():
    """psi_1 = K B + C - B' on a 1-D double integrator, B = (p - c)^2, constant c."""
    di = dynamics.double_integrator(1)
    B = SymbolicBarrier(lambda x, c: (x[0] - c) ** 2, di, {"c": 1}, constant=["c"], name="B")
    hb = HighOrderBarrier(B, 3.0, growth=(0.5, 0.2))
    assert hb.order == 2 and hb.rate_names == ()
    row = hb.row([1.5, 0.4], [0.3], {"c": 0.5}, {})
    # B = 1, B' = 2 (p-c) v = 0.8, psi1 = 0.5 + 0.2 - 0.8 = -0.1
    # psi1' = 0.5 B' - 2 v^2 - 2 (p - c) u ;  row: psi1' + 3 psi1 >= 0
    assert row.info["psi"].tolist() == pytest.approx([1.0, -0.1], rel=1e-14)
    assert row.a.tolist() == pytest.approx([2.0], rel=1e-15)
    assert row.b == pytest.approx(0.5 * 0.8 - 2 * 0.16 - 2 * 1.0 * 0.3 + 3 * -0.1, rel=1e-13)


def test_order_three_and_derivative_names():
    tri = dynamics.from_callables(
        lambda x: [x[1], x[2], 0.0], lambda x: [[0.0], [0.0], [1.0]], 3, 1, name="tri"
    )
    h = SymbolicBarrier(lambda x, c: x[0] - c, tri, {"c": 1}, name="wall")
    hb = HighOrderBarrier.from_poles(h, [1.0, 2.0, 3.0])
    assert hb.order == 3
    assert list(hb.parameters) == ["c", "c_dot", "c_ddot"] and hb.rate_names == ("c_ddot",)
    assert [derivative_name("c", k) for k in range(5)] == ["c", "c_dot", "c_ddot", "c_d3", "c_d4"]
    # (d/dt + 1)(d/dt + 2)(d/dt + 3) h >= 0: b = h''' drift + 11 h'' + 6 ... by hand
    x, c = [2.0, 0.5, -0.25], {"c": 1.0, "c_dot": 0.1, "c_ddot": 0.2}
    row = hb.row(x, [0.0], c, {"c_ddot": -0.3})
    e0, e1, e2 = 2.0 - 1.0, 0.5 - 0.1, -0.25 - 0.2  # h, h', h'' (drift)
    e3 = 0.0 + 0.3  # h''' without the input: -c'''
    assert row.b == pytest.approx(e3 + 6 * e2 + 11 * e1 + 6 * e0, rel=1e-13)
    assert row.a.tolist() == [-1.0]
    with pytest.raises(BarrierDefinitionError, match="detected relative degree 3"):
        HighOrderBarrier(h, 1.0, order=2)


def test_refusals():
    sys = dynamics.double_integrator(2)
    with pytest.raises(BarrierDefinitionError, match="smooth"):
        HighOrderBarrier(obstacle(sys), [Power(1.0, 0.5), 1.0])
    HighOrderBarrier(obstacle(sys), [1.0, Power(1.0, 0.5)])  # the last order is never differentiated
    with pytest.raises(BarrierDefinitionError, match="2 class-K"):
        HighOrderBarrier(obstacle(sys), [1.0, 2.0, 3.0])
    clash = SymbolicBarrier(
        lambda x, c, c_ddot: ca.sumsqr(x[:2] - c) - c_ddot,
        sys,
        {"c": 2, "c_ddot": 1},
        constant=["c_ddot"],
        name="b",
    )
    with pytest.raises(BarrierDefinitionError, match="c_ddot"):
        HighOrderBarrier(clash)
    drift_only = dynamics.from_callables(lambda x: [x[1], 0.0], lambda x: [[0.0], [0.0]], 2, 1, name="none")
    h = SymbolicBarrier(lambda x: x[0], drift_only, name="h")
    with pytest.raises(BarrierDefinitionError, match="vanishes identically up to order 2"):
        HighOrderBarrier(h)
    hb = HighOrderBarrier(obstacle(sys), 1.0)
    with pytest.raises(InvalidInputError, match="c_dot"):
        hb.row(X, UC, {"c": [0, 0], "r": 1.0}, R)
    with pytest.raises(UnknownNameError):
        hb.row(X, UC, P, {"c": [0, 0], "r": 0.0})


def test_rov_relative_degree_and_row():
    rov = rov_2d()
    hb = HighOrderBarrier(obstacle(rov), [2.0, 2.0])
    assert hb.order == 2
    row = hb.row(
        [1.5, 0.2, 0.3, -0.1],
        [10.0, 0.0],
        {"c": [0.0, 0.0], "c_dot": [0.0, 0.0], "r": 1.0, "r_dot": 0.0},
        {"c_dot": [0.0, 0.0], "r_dot": 0.0},
    )
    Mx, My = 13.5 + 6.36, 13.5 + 7.12
    assert row.a.tolist() == pytest.approx([-2 * 1.5 / Mx, -2 * 0.2 / My], rel=1e-14)


def test_rate_name_clash_is_a_clear_error():
    """A parameter named like another one's rate was a raw CasADi RuntimeError."""
    sys = dynamics.double_integrator(2)
    with pytest.raises(BarrierDefinitionError, match="c_dot"):
        SymbolicBarrier(lambda x, c, c_dot: ca.sumsqr(x[:2] - c) - c_dot, sys, {"c": 2, "c_dot": 1}, name="b")


def test_fast_path_is_the_validated_row_bit_for_bit():
    hb = HighOrderBarrier(obstacle(dynamics.double_integrator(2)), [Rational(2.0, 0.5), Power(1.0, 0.5)])
    row = hb.row(X, UC, P, R)
    assert hb.row_values(X, UC, P, R) == [(row.a.tolist(), row.b)]
    # anything unusual takes the validating path and its typed error
    with pytest.raises(InvalidInputError):
        hb.row_values(X, UC, {**P, "r": float("nan")}, R)
    with pytest.raises(InvalidInputError):
        hb.row_values(X, UC, {k: v for k, v in P.items() if k != "r"}, R)
    ints = {**P, "r": 1}  # an int is not a float: the validating path accepts it
    assert hb.row_values(X, UC, ints, R) == [(row.a.tolist(), row.b)]


def test_order_arguments_are_validated():
    h = obstacle(dynamics.double_integrator(2))
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(InvalidInputError):
            HighOrderBarrier(h, order=bad)
        with pytest.raises(InvalidInputError):
            HighOrderBarrier(h, max_order=bad)
    with pytest.raises(BarrierDefinitionError, match="up to order 1"):
        HighOrderBarrier(h, max_order=1)
    with pytest.raises(InvalidInputError):
        HighOrderBarrier(h, growth=(1.0,))
    with pytest.raises(InvalidInputError):
        HighOrderBarrier(h, growth=(1.0, -1.0))
    with pytest.raises(InvalidInputError):
        HighOrderBarrier("h")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError):
        HighOrderBarrier.from_poles(h, 2.0)  # type: ignore[arg-type]


def test_terms_finite_but_overflowing_together_raise_a_typed_error():
    """Every chain output finite but their sum beyond float64: NumericalRangeError, not StopIteration
    (the search for the non-finite term found none), on the row and on the fast row values."""
    from hcbf_qp.errors import NumericalRangeError

    hb = HighOrderBarrier(obstacle(dynamics.double_integrator(2)), [1.0, 2.0])
    real = hb._ev

    class Huge:  # the compiled chain, its outputs replaced by finite values near float64's limit
        z = np.zeros_like(real.z)
        out = np.full_like(real.out, 1.5e308)

        def run(self) -> None:
            pass

    hb._ev = Huge()
    with pytest.raises(NumericalRangeError, match="sum beyond float64"):
        hb.row(X, UC, P, R)
    with pytest.raises(NumericalRangeError, match="sum beyond float64"):
        hb.row_values(X, UC, P, R)

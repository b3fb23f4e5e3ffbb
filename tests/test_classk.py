"""Class-K functions as objects, and their use in first-order rows."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.classk import Custom, Linear, Power, Rational, as_class_k
from hcbf_qp.errors import BarrierDefinitionError, InvalidInputError


def disc():
    return SymbolicBarrier(
        lambda x, c, r: r**2 - ca.sumsqr(x - c), dynamics.single_integrator(2), {"c": 2, "r": 1}, name="disc"
    )


ARGS = ([0.3, -0.2], [0.4, 0.1], {"c": [0.0, 0.1], "r": 1.0}, {"c": [0.2, -0.1], "r": -0.05})


def test_values_by_hand():
    assert Linear(2.0)(-1.5) == -3.0
    assert Power(2.0, 3.0)(-2.0) == pytest.approx(-16.0, rel=1e-15)
    assert Power(1.0, 0.5)(4.0) == pytest.approx(2.0, rel=1e-15)
    assert Rational(3.0, 2.0)(2.0) == pytest.approx(3.0 * 2.0 / 2.0, rel=1e-15)
    assert Rational(3.0, 2.0)(-1e12) == pytest.approx(-6.0, rel=1e-9)  # bounded by gain * scale
    k = Custom(lambda e: ca.atan(e) + e, name="atan_plus")
    assert k(1.0) == pytest.approx(np.arctan(1.0) + 1.0, rel=1e-15)
    hm = ca.MX.sym("h")
    good = Custom(ca.Function("k", [hm], [hm**3 + 2 * hm]), name="cubic")  # an MX-built Function
    assert good(0.5) == pytest.approx(0.125 + 1.0, rel=1e-15) and good.sx(ca.SX(2.0)).is_constant()
    F = ca.Function("k", [hm], [hm * 0 + 1])  # constant 1: kappa(0) != 0
    with pytest.raises(BarrierDefinitionError):
        Custom(F)
    with pytest.raises(BarrierDefinitionError, match="kappa\\(0\\) = 0"):
        Custom(lambda e: e + 1.0)
    with pytest.raises(BarrierDefinitionError, match="strictly increasing"):
        Custom(lambda e: -e)
    with pytest.raises(BarrierDefinitionError, match="strictly increasing"):
        Custom(lambda e: e**2)
    with pytest.raises(InvalidInputError):
        Power(1.0, 0.0)
    with pytest.raises(InvalidInputError):
        as_class_k("gamma", "fast")
    with pytest.raises(InvalidInputError):
        as_class_k("gamma", -1.0)
    assert not Power(1.0, 0.5).smooth and Power(1.0, 2.0).smooth


def test_linear_keeps_first_order_numbers_bit_for_bit():
    """The default (a float gain) and Linear(gain) give the same row, bit for bit."""
    h = disc()
    a1 = ZeroingBarrier(h, 2.5).row(*ARGS)
    a2 = ZeroingBarrier(h, Linear(2.5)).row(*ARGS)
    assert a1.b == a2.b and a1.a.tolist() == a2.a.tolist()
    # and the float path is the documented formula
    ev = h.evaluate(ARGS[0], ARGS[2], ARGS[3])
    b = ev.LfB + float(ev.LgB @ np.array(ARGS[1])) + ev.dB_dt + 2.5 * ev.B
    assert a1.b == pytest.approx(b, rel=1e-15)
    z = ZeroingBarrier(h, Linear(2.5))
    assert z.row_values(ARGS[0], ARGS[1], ARGS[2], ARGS[3]) == [(a1.a.tolist(), a1.b)]


@pytest.mark.parametrize(
    "kappa", [Power(2.0, 0.5), Power(1.5, 3.0), Rational(4.0, 0.1), Custom(lambda e: ca.sinh(e))]
)
def test_row_equality_gives_hdot_equal_minus_kappa(kappa):
    """On the row's boundary, h' = -kappa(h) (finite differences along the motion)."""
    h = disc()
    z = ZeroingBarrier(h, kappa)
    x, uc, p, r = ARGS
    row = z.row(x, uc, p, r)
    ub = row.b * row.a / float(row.a @ row.a)  # a u_b = b
    u = np.array(uc) + ub
    eps = 1e-6

    def hval(s):
        c = np.array(p["c"]) + s * np.array(r["c"])
        return h.value(np.array(x) + s * u, {"c": c, "r": p["r"] + s * r["r"]})

    hdot = (hval(eps) - hval(-eps)) / (2 * eps)
    hv = h.value(x, p)
    assert hdot == pytest.approx(-kappa(hv), rel=1e-7, abs=1e-9)
    assert row.info["kappa"] == kappa(hv)
    assert z.row_values(x, uc, p, r) == [(row.a.tolist(), row.b)]
    # an injected wrong kappa is caught by the same check
    assert not hdot == pytest.approx(-kappa(hv) * 1.01, rel=1e-7, abs=1e-9)

"""Control-affine systems: the ready-made ones by hand, user ones, validation, compile once."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics
from hcbf_qp.dynamics import ControlAffine
from hcbf_qp.errors import BarrierDefinitionError, NonFiniteInputError, NumericalRangeError, ShapeError


@pytest.mark.parametrize("n", [1, 2, 3])
def test_single_integrator(n):
    sys = dynamics.single_integrator(n)
    assert (sys.n, sys.m) == (n, n) and sys.name == f"single_integrator_{n}"
    x = np.arange(n, dtype=float) + 0.5
    np.testing.assert_array_equal(sys.f(x), np.zeros(n))
    np.testing.assert_array_equal(sys.g(x), np.eye(n))
    u = -np.arange(n, dtype=float)
    np.testing.assert_array_equal(sys.xdot(x, u), u)


def test_double_integrator():
    sys = dynamics.double_integrator(2)
    assert (sys.n, sys.m) == (4, 2)
    x = np.array([1.0, 2.0, 3.0, -4.0])
    np.testing.assert_array_equal(sys.f(x), [3.0, -4.0, 0.0, 0.0])
    np.testing.assert_array_equal(sys.g(x), [[0, 0], [0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(sys.xdot(x, [0.5, 0.25]), [3.0, -4.0, 0.5, 0.25])


def test_unicycle():
    sys = dynamics.unicycle()
    psi = 0.7
    x = [1.0, -1.0, psi]
    np.testing.assert_allclose(sys.g(x), [[math.cos(psi), 0], [math.sin(psi), 0], [0, 1]], rtol=1e-15)
    np.testing.assert_array_equal(sys.f(x), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        sys.xdot(x, [2.0, 0.3]), [2 * math.cos(psi), 2 * math.sin(psi), 0.3], rtol=1e-15
    )


def test_from_callables_symbolic_and_numeric_pieces():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    sys = dynamics.from_callables(
        lambda x: ca.mtimes(A, x), lambda x: [[0.0], [1.0 + x[0] ** 2]], 2, 1, name="osc"
    )
    x = np.array([0.3, -1.2])
    np.testing.assert_allclose(sys.f(x), A @ x, rtol=1e-15)
    np.testing.assert_allclose(sys.g(x), [[0.0], [1.09]], rtol=1e-15)
    np.testing.assert_allclose(sys.xdot(x, [2.0]), A @ x + [0.0, 2.18], rtol=1e-15)
    # a numpy object array of SX elements and a row vector are accepted as well
    sys2 = ControlAffine.from_callables(
        lambda x: np.array([x[1], -x[0]]), lambda x: np.array([[1.0, 0.0], [0.0, 1.0]]), 2, 2
    )
    np.testing.assert_array_equal(sys2.f([1.0, 2.0]), [2.0, -1.0])
    sys3 = ControlAffine(ca.SX.sym("z", 2), ca.SX.zeros(1, 2), ca.SX.eye(2), name="row_f")
    assert sys3.f_sym.shape == (2, 1)
    assert repr(sys3) == "ControlAffine(name='row_f', n=2, m=2)"


def test_symbolic_parts_are_exposed_for_barriers():
    sys = dynamics.unicycle()
    assert sys.f_sym.shape == (3, 1) and sys.g_sym.shape == (3, 2)
    assert ca.depends_on(sys.g_sym, sys.x)
    assert sys.function.n_in() == 1 and sys.function.name() == "unicycle_fg"


def test_definition_errors_name_what_is_wrong():
    mass = ca.SX.sym("mass")
    with pytest.raises(
        BarrierDefinitionError, match=r"f=.*expected an expression in the state x only \(free symbols mass\)"
    ):
        dynamics.from_callables(lambda x: [x[1] / mass, 0], lambda x: np.eye(2), 2, 2)
    with pytest.raises(BarrierDefinitionError, match=r"f=.*shape \(2, 1\) \(got \(3, 1\)\)"):
        dynamics.from_callables(lambda x: [x[1], 0, 1], lambda x: np.eye(2), 2, 2)
    with pytest.raises(BarrierDefinitionError, match=r"g=.*shape \(2, 2\) \(got \(3, 2\)\)"):
        dynamics.from_callables(lambda x: [0, 0], lambda x: np.eye(3)[:, :2], 2, 2)
    with pytest.raises(BarrierDefinitionError, match=r"it raised RuntimeError") as info:
        dynamics.from_callables(lambda x: x[5], lambda x: np.eye(2), 2, 2)
    assert info.value.__cause__ is not None
    with pytest.raises(BarrierDefinitionError, match=r"got casadi.MX"):
        dynamics.from_callables(lambda x: ca.MX.sym("a", 2), lambda x: np.eye(2), 2, 2)
    with pytest.raises(BarrierDefinitionError, match=r"m=0: expected a dimension"):
        dynamics.from_callables(lambda x: [0, 0], lambda x: np.eye(2), 2, 0)
    with pytest.raises(BarrierDefinitionError, match=r"n=2.0: expected a dimension"):
        dynamics.from_callables(lambda x: [0, 0], lambda x: np.eye(2), 2.0, 2)
    with pytest.raises(BarrierDefinitionError, match=r"f='zero': expected a callable"):
        dynamics.from_callables("zero", lambda x: np.eye(2), 2, 2)
    with pytest.raises(BarrierDefinitionError, match=r"x=.*purely symbolic"):
        ControlAffine(ca.SX.sym("x", 2) * 2, [0, 0], np.eye(2))
    with pytest.raises(BarrierDefinitionError, match=r"n distinct symbols"):
        ControlAffine(ca.vertcat(mass, mass), [0, 0], np.eye(2))
    with pytest.raises(BarrierDefinitionError, match=r"name='a b'"):
        ControlAffine(ca.SX.sym("x", 2), [0, 0], np.eye(2), name="a b")
    with pytest.raises(BarrierDefinitionError, match=r"d=0"):
        dynamics.double_integrator(0)


def test_evaluation_errors():
    sys = dynamics.single_integrator(2)
    with pytest.raises(ShapeError, match=r"x=\[1, 2, 3\]: expected a real vector of length 2"):
        sys.f([1, 2, 3])
    with pytest.raises(NonFiniteInputError, match=r"x="):
        sys.g([math.nan, 0.0])
    with pytest.raises(ShapeError, match=r"u="):
        sys.xdot([0.0, 0.0], [1.0])
    sing = dynamics.from_callables(lambda x: [1 / x[0], 0], lambda x: np.eye(2), 2, 2, name="sing")
    with pytest.raises(NumericalRangeError, match=r"system 'sing'"):
        sing.f([0.0, 1.0])


def test_compile_once(monkeypatch):
    sys = dynamics.unicycle()

    def forbidden(*a, **k):
        raise AssertionError("a CasADi Function was built during evaluation")

    monkeypatch.setattr(ca.Function, "buffer", forbidden)
    monkeypatch.setattr(ca, "Function", forbidden)
    monkeypatch.setattr(ca.SX, "sym", forbidden)
    for _ in range(3):
        sys.f([0.0, 0.0, 0.1])
        sys.g([0.0, 0.0, 0.1])
        sys.xdot([0.0, 0.0, 0.1], [1.0, 1.0])

"""Issue 16's ergonomics: a bare SymbolicBarrier in a shield, scalar inputs for m = 1, name clashes."""

from __future__ import annotations

import casadi as ca
import pytest

from hcbf_qp import dynamics
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.errors import HcbfWarning, InvalidInputError
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.rows import as_row_source, check_parameter_names, scalar_input

SI = dynamics.single_integrator(2)
DI = dynamics.double_integrator(2)


def disc(sys, name, param="c"):
    return SymbolicBarrier(lambda x, **p: ca.sumsqr(x[:2] - p[param]) - 0.25, sys, {param: 2}, name=name)


def test_bare_barrier_becomes_the_row_its_relative_degree_calls_for():
    with pytest.warns(HcbfWarning, match=r"built ZeroingBarrier\('o', gamma=1.0\)"):
        r = as_row_source(disc(SI, "o"))
    assert isinstance(r, ZeroingBarrier) and r.gamma == 1.0
    with pytest.warns(HcbfWarning, match="HighOrderBarrier.*relative degree 2.*c_dot"):
        r2 = as_row_source(disc(DI, "o2"))
    assert isinstance(r2, HighOrderBarrier) and r2.order == 2
    z = ZeroingBarrier(disc(SI, "o3"), 2.0)
    assert as_row_source(z) is z  # a row source passes unchanged, silently


def test_parameter_collisions():
    a, b = ZeroingBarrier(disc(SI, "a")), ZeroingBarrier(disc(SI, "b"))
    with pytest.raises(InvalidInputError, match=r"'a' and 'b' both name a parameter 'c'.*shared=\('c',\)"):
        check_parameter_names([a, b])
    assert check_parameter_names([a, b], shared=("c",)) == ("c",)
    assert check_parameter_names([a, b], shared="all") == ("c",)
    c = ZeroingBarrier(disc(SI, "c", param="c2"))
    assert check_parameter_names([a, c]) == ()
    with pytest.raises(InvalidInputError, match="a parameter of the sources"):
        check_parameter_names([a, c], shared=("x_h",))
    with pytest.raises(InvalidInputError):
        check_parameter_names([a, c], shared="c")


def test_scalar_inputs():
    assert scalar_input("u_c", 3, 1) == [3.0]
    assert scalar_input("u_c", 3.5, 2) == 3.5  # left for the shield's own validation
    with pytest.raises(InvalidInputError):
        scalar_input("u_c", True, 1)


# -- in the shield ---------------------------------------------------------------------------


def test_shield_takes_a_bare_barrier():
    from hcbf_qp.shield import Shield

    b = disc(SI, "bare")
    with pytest.warns(HcbfWarning, match="ZeroingBarrier"):
        sh = Shield(b)
    ref = Shield(ZeroingBarrier(b, 1.0))
    args = ([0.3, 0.2], [-1.0, 0.5], {"c": [0.0, 0.0]}, {"c": [0.1, 0.0]})
    assert sh.step(*args).u_b.tolist() == ref.step(*args).u_b.tolist()
    with pytest.warns(HcbfWarning, match="HighOrderBarrier"):
        sh2 = Shield([disc(DI, "bare2")], input_limits=(-5.0, 5.0))
    assert sh2.sources[0].order == 2


def test_shield_refuses_a_silent_parameter_collision():
    from hcbf_qp.shield import Shield

    a, b = ZeroingBarrier(disc(SI, "a")), ZeroingBarrier(disc(SI, "b"))
    with pytest.raises(InvalidInputError, match="'a' and 'b' both name a parameter 'c'"):
        Shield([a, b])
    sh = Shield([a, b], shared=("c",))  # the same quantity on purpose
    sol = sh.step([0.3, 0.2], [-1.0, 0.5], {"c": [0.0, 0.0]}, {"c": [0.0, 0.0]})
    assert sol.status.name == "OPTIMAL"


def test_shield_scalar_inputs_for_one_input():
    from hcbf_qp.examples import acc
    from hcbf_qp.shield import Shield

    shield = acc.build()[3]
    x = [0.0, 20.0, 100.0]
    assert shield.step(x, 0.0, {}, {}).u_b.tolist() == shield.step(x, [0.0], {}, {}).u_b.tolist()
    si1 = dynamics.single_integrator(1)
    wall = ZeroingBarrier(SymbolicBarrier(lambda x: 1.0 - x[0], si1, name="wall"))
    ref = Shield(wall, objective="reference", input_limits=(-1.0, 1.0))
    assert ref.step([0.5], 0.0, u_ref=3.0).u_a.tolist() == ref.step([0.5], [0.0], u_ref=[3.0]).u_a.tolist()
    with pytest.raises(InvalidInputError):
        ref.step([0.5], True)

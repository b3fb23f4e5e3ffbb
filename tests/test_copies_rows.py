"""deepcopy and pickle of the symbolic rows rebuild them from their recipe (issue 16 leftovers).

Before: ``copy.deepcopy`` of a ZeroingBarrier, HighOrderBarrier or LyapunovRow raised
``TypeError: cannot pickle 'SwigPyObject'`` and ``pickle.dumps`` CasADi's untyped "Cannot pickle
SX objects". Now each rebuilds from the arguments that built it (nothing compiled is copied),
gives the same rows bit for bit, shares no buffer with the original, and what cannot be pickled
raises CopyError saying why.
"""

from __future__ import annotations

import copy
import pickle

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics
from hcbf_qp.barrier import GrowthBarrier, SymbolicBarrier, ZeroingBarrier
from hcbf_qp.classk import Custom, Linear, Power, Rational
from hcbf_qp.clf import LyapunovRow
from hcbf_qp.errors import CopyError
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield

SI = dynamics.single_integrator(2)
DI = dynamics.double_integrator(2)


def disc(x, c, r):
    """A disc of radius r around a moving c (module level: picklable)."""
    return r**2 - ca.sumsqr(x[:2] - c)


def grow(x, c):
    return 1.0 + ca.sumsqr(x - c)


def lyap(x, goal):
    return ca.sumsqr(x - goal)


def kappa(e):
    return 2.0 * e + e**3


def _sources():
    bar = SymbolicBarrier(disc, SI, {"c": 2, "r": 1}, constant=("r",), name="disc")
    bar_di = SymbolicBarrier(disc, DI, {"c": 2, "r": 1}, constant=("r",), name="disc_di")
    return {
        "zeroing": ZeroingBarrier(bar, 2.5, name="z"),
        "zeroing_power": ZeroingBarrier(bar, Power(1.5, 3.0)),
        "growth": GrowthBarrier(SymbolicBarrier(grow, SI, {"c": 2}, name="g"), 1.5, 0.5),
        "hocbf": HighOrderBarrier(bar_di, [Linear(2.0), Rational(3.0, 2.0)]),
        "hocbf_custom": HighOrderBarrier(bar_di, Custom(kappa, name="cubic")),
        "hocbf_region": HighOrderBarrier(
            circle(DI, position=(0, 1), name="reg").as_barrier(), 2.0, growth=(1.0, 0.5)
        ),
        "clf": LyapunovRow(SymbolicBarrier(lyap, SI, {"goal": 2}, constant=("goal",), name="V"), 0.7),
    }


def _args(src, rng):
    """A random state, nominal input and the source's parameters and rates (floats)."""
    n = src.barrier.n if hasattr(src, "barrier") else src.clf.n
    x = rng.normal(size=n).tolist()
    u_c = rng.normal(size=src.m).tolist()
    dims = dict(src.parameters)
    params = {
        k: (float(rng.uniform(0.5, 2.0)) if d == 1 else rng.normal(size=d).tolist()) for k, d in dims.items()
    }
    rate_dims = {k: dims.get(k, 1) for k in src.rate_names}
    rates = {
        k: (float(rng.normal()) if d == 1 else rng.normal(size=d).tolist()) for k, d in rate_dims.items()
    }
    return x, u_c, params, rates


SOURCES = _sources()


@pytest.mark.parametrize("key", sorted(SOURCES))
def test_copy_and_pickle_rebuild_the_same_rows(key):
    src = SOURCES[key]
    rng = np.random.default_rng(16)
    cases = [_args(src, rng) for _ in range(20)]
    ref = [(src.row(*a).a.tolist(), src.row(*a).b, src.row_values(*a)) for a in cases]
    for other in (copy.deepcopy(src), pickle.loads(pickle.dumps(src))):
        assert type(other) is type(src) and other is not src and other.name == src.name
        assert dict(other.parameters) == dict(src.parameters) and tuple(other.rate_names) == tuple(
            src.rate_names
        )
        inner, inner0 = (other.clf, src.clf) if key == "clf" else (other.barrier, src.barrier)
        assert inner is not inner0 and inner.step_function is not inner0.step_function  # rebuilt
        for a, (ra, rb, rv) in zip(cases, ref):
            row = other.row(*a)
            assert row.a.tolist() == ra and row.b == rb and other.row_values(*a) == rv  # bit for bit
    # the copies' buffers are their own: the original still answers as before
    for a, (_, _, rv) in zip(cases, ref):
        assert src.row_values(*a) == rv


def test_the_gains_survive_the_copy():
    z = pickle.loads(pickle.dumps(SOURCES["zeroing"]))
    assert z.gamma == 2.5 and z.name == "z"
    g = copy.deepcopy(SOURCES["growth"])
    assert (g.K, g.C) == (1.5, 0.5)
    h = pickle.loads(pickle.dumps(SOURCES["hocbf_region"]))
    assert h.order == 2 and h.growth == (1.0, 0.5)
    c = copy.deepcopy(SOURCES["clf"])
    assert c.rate == 0.7


def test_a_shield_of_these_rows_pickles():
    z, clf = SOURCES["zeroing"], SOURCES["clf"]
    sh = Shield([z, clf], soft={"V": 10.0}, backend="clarabel")
    args = ([0.2, 0.1], [1.0, 0.0], {"c": [0.0, 0.0], "r": 1.0, "goal": [1.0, 1.0]}, {"c": [0.1, 0.0]})
    ref = sh.step(*args)
    for other in (copy.deepcopy(sh), pickle.loads(pickle.dumps(sh))):
        got = other.step(*args)
        assert got.u_b.tolist() == ref.u_b.tolist() and got.status is ref.status


def test_a_lambda_barrier_copies_but_refuses_to_pickle_with_a_typed_error():
    bar = SymbolicBarrier(lambda x, r: r**2 - ca.sumsqr(x), SI, {"r": 1}, constant=("r",), name="lam")
    rows = {
        "ZeroingBarrier": ZeroingBarrier(bar, 1.0),
        "GrowthBarrier": GrowthBarrier(
            SymbolicBarrier(lambda x: 1.0 + ca.sumsqr(x), SI, name="lg"), 1.0, 1.0
        ),
        "LyapunovRow": LyapunovRow(SymbolicBarrier(lambda x: ca.sumsqr(x), SI, name="lv"), 1.0),
        "HighOrderBarrier": HighOrderBarrier(
            SymbolicBarrier(lambda x: 1.0 - ca.sumsqr(x[:2]), DI, name="lh")
        ),
        "SymbolicBarrier": bar,
    }
    for src in rows.values():
        other = copy.deepcopy(src)  # deepcopy keeps functions, as it does everywhere
        assert other is not src
        inner = (
            src if isinstance(src, SymbolicBarrier) else getattr(src, "barrier", getattr(src, "clf", None))
        )
        # the message names the barrier whose function is the culprit, and the fix
        with pytest.raises(
            CopyError,
            match=rf"^SymbolicBarrier '{inner.name}' cannot be pickled: .*lambda.*"
            r"define the function at module level",
        ):
            pickle.dumps(src)


def test_an_object_without_a_recipe_raises_copy_error():
    class Shifted(SymbolicBarrier):
        def __init__(self, shift):
            super().__init__(lambda x: shift - ca.sumsqr(x), SI, name="shifted")

    bar = Shifted(1.0)
    with pytest.raises(CopyError, match=r"Shifted 'shifted' has no recipe"):
        copy.deepcopy(bar)
    with pytest.raises(CopyError, match=r"has no recipe"):
        pickle.dumps(ZeroingBarrier(bar))
    with pytest.raises(CopyError, match=r"has no recipe"):
        copy.deepcopy(ZeroingBarrier(bar))

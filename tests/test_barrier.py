"""Symbolic barriers: every derivative against finite differences, rates, rows, batch, errors."""

from __future__ import annotations

import math
import zlib

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics, paper, region
from hcbf_qp.barrier import (
    BATCH_MODES,
    ConstraintRow,
    GrowthBarrier,
    RowSource,
    SymbolicBarrier,
    ZeroingBarrier,
    guard,
)
from hcbf_qp.errors import (
    BarrierDefinitionError,
    InvalidInputError,
    NonFiniteInputError,
    NotACBFError,
    NumericalRangeError,
    ShapeError,
    UnknownNameError,
)

SI2 = dynamics.single_integrator(2)
UNI = dynamics.unicycle()
DI2 = dynamics.double_integrator(2)

CIRCLE_B = region.circle(SI2).as_barrier()


def _ellipse(x, x_h, alpha, axes, phi):
    """A rotated ellipse as a zeroing barrier: alpha^2 - |diag(1/axes) R(phi)^T (x - x_h)|^2."""
    d = x - x_h
    u = ca.cos(phi) * d[0] + ca.sin(phi) * d[1]
    v = -ca.sin(phi) * d[0] + ca.cos(phi) * d[1]
    return alpha**2 - (u / axes[0]) ** 2 - (v / axes[1]) ** 2


ELLIPSE_H = SymbolicBarrier(
    _ellipse, SI2, {"x_h": 2, "alpha": 1, "axes": 2, "phi": 1}, constant=("axes",), name="ellipse"
)


def _lookahead(x, x_o, R):
    """User-defined: keep a look-ahead point of a unicycle off a moving obstacle x_o."""
    p = x[:2] + 0.4 * ca.vertcat(ca.cos(x[2]), ca.sin(x[2]))
    return ca.sumsqr(p - x_o) - R**2


OBSTACLE_H = SymbolicBarrier(_lookahead, UNI, {"x_o": 2, "R": 1}, constant=["R"], name="obstacle")


def _di(x, x_h, alpha):
    """Double integrator, a relative-degree-one combination: alpha^2 - |e|^2 - 2 e.v."""
    e = x[:2] - x_h
    return alpha**2 - ca.sumsqr(e) - 2.0 * 0.5 * ca.dot(e, x[2:])


DI_H = SymbolicBarrier(_di, DI2, {"x_h": 2, "alpha": 1}, name="di")


def _random_point(name, rng, where):
    if name == "circle":
        x_h = rng.uniform(-3, 3, 2)
        alpha = rng.uniform(0.5, 2.0)
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        rad = alpha * (rng.uniform(0.05, 0.9) if where == "inside" else rng.uniform(1.1, 3.0))
        x = x_h + rad * d
        return (
            CIRCLE_B,
            SI2,
            x,
            {"x_h": x_h, "alpha": alpha},
            {"x_h": rng.normal(size=2), "alpha": rng.normal()},
        )
    if name == "ellipse":
        x_h = rng.uniform(-3, 3, 2)
        x = x_h + rng.normal(size=2) * (0.3 if where == "inside" else 3.0)
        p = {
            "x_h": x_h,
            "alpha": rng.uniform(0.5, 2),
            "axes": rng.uniform(0.5, 2, 2),
            "phi": rng.uniform(0, 6),
        }
        return ELLIPSE_H, SI2, x, p, {"x_h": rng.normal(size=2), "alpha": rng.normal(), "phi": rng.normal()}
    if name == "obstacle":
        x = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-3, 3)]
        p = {"x_o": x[:2] + rng.normal(size=2) * (0.5 if where == "inside" else 3), "R": rng.uniform(0.2, 1)}
        return OBSTACLE_H, UNI, x, p, {"x_o": rng.normal(size=2)}
    x = rng.normal(size=4)
    p = {"x_h": x[:2] + rng.normal(size=2) * (0.3 if where == "inside" else 3), "alpha": rng.uniform(0.5, 2)}
    return DI_H, DI2, x, p, {"x_h": rng.normal(size=2), "alpha": rng.normal()}


def _shift(params, rates, eps):
    out = {}
    for k, v in params.items():
        out[k] = np.asarray(v, dtype=float) + (eps * np.asarray(rates[k], dtype=float) if k in rates else 0.0)
    return out


BARRIERS = ["circle", "ellipse", "obstacle", "double_integrator"]


@pytest.mark.parametrize("name", BARRIERS)
@pytest.mark.parametrize("where", ["inside", "outside"])
def test_every_derivative_against_finite_differences(name, where):
    rng = np.random.default_rng(zlib.crc32((name + where).encode()))
    h = 1e-6
    for _ in range(25):
        bar, sys, x, params, rates = _random_point(name, rng, where)
        ev = bar.evaluate(x, params, rates)
        B = lambda xx, pp=params: bar.value(xx, pp)  # noqa: E731
        scale = max(1.0, abs(ev.B), float(np.abs(ev.dB_dx).max()))
        tol = dict(rel_tol=1e-6, abs_tol=1e-7 * scale)
        for k in range(sys.n):
            e = np.eye(sys.n)[k]
            assert math.isclose(ev.dB_dx[k], (B(x + h * e) - B(x - h * e)) / (2 * h), **tol)
        f = sys.f(x)
        G = sys.g(x)
        assert math.isclose(ev.LfB, (B(x + h * f) - B(x - h * f)) / (2 * h), **tol)
        for j in range(sys.m):
            fd = (B(x + h * G[:, j]) - B(x - h * G[:, j])) / (2 * h)
            assert math.isclose(ev.LgB[j], fd, **tol)
        for pname, dim in bar.parameters.items():
            for k in range(dim):
                e = np.zeros(dim)
                e[k] = h
                pp = {**params, pname: np.atleast_1d(params[pname]) + e}
                pm = {**params, pname: np.atleast_1d(params[pname]) - e}
                assert math.isclose(ev.dB_dp[pname][k], (B(x, pp) - B(x, pm)) / (2 * h), **tol)
        fd_t = (B(x, _shift(params, rates, h)) - B(x, _shift(params, rates, -h))) / (2 * h)
        assert math.isclose(ev.dB_dt, fd_t, **tol)
        # dB/dt is the sum over the varying parameters only
        want = sum(float(np.atleast_1d(ev.dB_dp[k]) @ np.atleast_1d(rates[k])) for k in bar.varying)
        assert math.isclose(ev.dB_dt, want, rel_tol=1e-12, abs_tol=1e-12 * scale)


def test_lie_derivatives_match_the_compiled_functions_and_the_fast_path():
    rng = np.random.default_rng(2)
    for name in BARRIERS:
        bar, sys, x, params, rates = _random_point(name, rng, "inside")
        ev = bar.evaluate(x, params, rates)
        args = [x] + [params[k] for k in bar.parameters]
        assert float(bar.functions["B"](*args)) == ev.B
        np.testing.assert_array_equal(bar.functions["dB_dx"](*args).full().ravel(), ev.dB_dx)
        np.testing.assert_array_equal(bar.functions["LgB"](*args).full().ravel(), ev.LgB)
        assert float(bar.functions["LfB"](*args)) == ev.LfB
        for k in bar.parameters:
            np.testing.assert_array_equal(bar.functions[f"dB_d{k}"](*args).full().ravel(), ev.dB_dp[k])
        assert float(bar.functions["dB_dt"](*args, *[rates[k] for k in bar.varying])) == ev.dB_dt
        # LgB = dB/dx g, LfB = dB/dx f
        np.testing.assert_allclose(ev.LgB, ev.dB_dx @ sys.g(x), rtol=1e-14, atol=1e-14)
        fast = bar.fast()
        fast.x[:] = x
        for k in bar.parameters:
            fast.params[k][:] = params[k]
        for k in bar.varying:
            fast.rates[k][:] = rates[k]
        fast()
        assert fast.B == ev.B and fast.LfB == ev.LfB and fast.dB_dt == ev.dB_dt
        np.testing.assert_array_equal(fast.LgB, ev.LgB)
        np.testing.assert_array_equal(fast.dB_dx, ev.dB_dx)
        u = rng.normal(size=sys.m)
        assert math.isclose(ev.B_dot(u), ev.LfB + ev.LgB @ u + ev.dB_dt, rel_tol=1e-14, abs_tol=1e-14)


def test_rates_are_required_for_time_varying_parameters_and_refused_for_constants():
    p = {"x_h": [0.0, 0.0], "alpha": 1.0, "axes": [1.0, 2.0], "phi": 0.3}
    with pytest.raises(InvalidInputError, match=r"missing 'phi' \(declare it constant if it does not vary\)"):
        ELLIPSE_H.evaluate([0.1, 0.2], p, {"x_h": [0.0, 0.0], "alpha": 0.0})
    with pytest.raises(InvalidInputError, match=r"'axes' is declared constant"):
        ELLIPSE_H.evaluate([0.1, 0.2], p, {"x_h": [0, 0], "alpha": 0.0, "phi": 0.0, "axes": [0, 0]})
    with pytest.raises(UnknownNameError, match=r"rates='bogus'"):
        ELLIPSE_H.evaluate([0.1, 0.2], p, {"x_h": [0, 0], "alpha": 0.0, "phi": 0.0, "bogus": 1.0})
    with pytest.raises(InvalidInputError, match=r"missing 'x_h', 'alpha', 'phi'"):
        ELLIPSE_H.evaluate([0.1, 0.2], p)
    assert ELLIPSE_H.varying == ("x_h", "alpha", "phi") and ELLIPSE_H.constant == frozenset({"axes"})
    # value() needs no rates; dB/dt ignores the constant
    assert (
        ELLIPSE_H.value([0.1, 0.2], p)
        == ELLIPSE_H.evaluate([0.1, 0.2], p, {"x_h": [0, 0], "alpha": 0.0, "phi": 0.0}).B
    )
    with pytest.raises(InvalidInputError, match=r"'axes' is declared constant"):
        ELLIPSE_H.batch(np.zeros((3, 2)), p, {"x_h": [0, 0], "alpha": 0.0, "phi": 0.0, "axes": [0, 0]})


def test_parameter_value_validation():
    p = {"x_h": [0.0, 0.0], "alpha": 1.0}
    r = {"x_h": [0.0, 0.0], "alpha": 0.0}
    with pytest.raises(ShapeError, match=r"params\['x_h'\]=\[0.0\]: expected a real vector of length 2"):
        CIRCLE_B.evaluate([0.1, 0.2], {**p, "x_h": [0.0]}, r)
    with pytest.raises(NonFiniteInputError, match=r"rates\['alpha'\]=nan"):
        CIRCLE_B.evaluate([0.1, 0.2], p, {**r, "alpha": math.nan})
    with pytest.raises(UnknownNameError, match=r"params='radius'"):
        CIRCLE_B.evaluate([0.1, 0.2], {**p, "radius": 1.0}, r)
    with pytest.raises(InvalidInputError, match=r"missing 'alpha'"):
        CIRCLE_B.evaluate([0.1, 0.2], {"x_h": [0.0, 0.0]}, r)
    with pytest.raises(ShapeError, match=r"x=.*length 2"):
        CIRCLE_B.evaluate([0.1, 0.2, 0.3], p, r)
    with pytest.raises(ShapeError, match=r"params=.*mapping"):
        CIRCLE_B.evaluate([0.1, 0.2], [1.0, 2.0], r)
    # a length-1 vector is as good as a float for a scalar parameter
    assert CIRCLE_B.value([0.1, 0.2], {**p, "alpha": [1.0]}) == CIRCLE_B.value([0.1, 0.2], p)


def test_definition_errors_name_what_is_wrong():
    wind = ca.SX.sym("wind")
    with pytest.raises(BarrierDefinitionError, match=r"free symbols wind"):
        SymbolicBarrier(lambda x, x_h: ca.sumsqr(x - x_h) * wind, SI2, {"x_h": 2})
    with pytest.raises(BarrierDefinitionError, match=r"shape \(1, 1\).*got \(2, 1\)"):
        SymbolicBarrier(lambda x: x * 2, SI2)
    with pytest.raises(BarrierDefinitionError, match=r"depends on the state x"):
        SymbolicBarrier(lambda x, alpha: alpha**2, SI2, {"alpha": 1})
    with pytest.raises(BarrierDefinitionError, match=r"it raised TypeError") as info:
        SymbolicBarrier(lambda x: ca.sumsqr(x), SI2, {"alpha": 1})
    assert isinstance(info.value.__cause__, TypeError)
    with pytest.raises(BarrierDefinitionError, match=r"parameter name other than t, u, x"):
        SymbolicBarrier(lambda x, **k: ca.sumsqr(x), SI2, {"x": 2})
    with pytest.raises(BarrierDefinitionError, match=r"params\['alpha'\]=0: expected a dimension"):
        SymbolicBarrier(lambda x, alpha: ca.sumsqr(x), SI2, {"alpha": 0})
    with pytest.raises(BarrierDefinitionError, match=r"params\['alpha'\]=True"):
        SymbolicBarrier(lambda x, alpha: ca.sumsqr(x), SI2, {"alpha": True})
    with pytest.raises(UnknownNameError, match=r"constant='R'"):
        SymbolicBarrier(lambda x, alpha: ca.sumsqr(x), SI2, {"alpha": 1}, constant=("R",))
    with pytest.raises(BarrierDefinitionError, match=r"params=.*mapping"):
        SymbolicBarrier(lambda x: ca.sumsqr(x), SI2, ["alpha"])
    with pytest.raises(BarrierDefinitionError, match=r"name='my barrier'"):
        SymbolicBarrier(lambda x: ca.sumsqr(x), SI2, name="my barrier")
    with pytest.raises(BarrierDefinitionError, match=r"got casadi.MX"):
        SymbolicBarrier(lambda x: ca.MX.sym("y"), SI2)
    with pytest.raises(ShapeError, match=r"dynamics="):
        SymbolicBarrier(lambda x: ca.sumsqr(x), "si")


# ---------------------------------------------------------------------------
# piecewise barriers and if_else
# ---------------------------------------------------------------------------


def test_if_else_untaken_branch_does_not_leak_into_values_or_gradients():
    # the inside branch is singular (sqrt of a negative, log of a negative, 0/0) where not taken
    def B(x, alpha):
        s = ca.sumsqr(x)
        l = alpha**2 - s
        return ca.if_else(l > 0, -ca.log(l) * s + ca.sqrt(l) + s**3 / l**2, s)

    bar = SymbolicBarrier(B, SI2, {"alpha": 1}, name="singular")
    for x in ([1.0, 0.0], [2.0, 0.0], [0.0, 1.0 + 1e-15], [0.0, 0.0]):
        ev = bar.evaluate(x, {"alpha": 1.0}, {"alpha": 0.5})
        assert np.isfinite(np.r_[ev.B, ev.dB_dx, ev.LfB, ev.LgB, ev.dB_dp["alpha"], ev.dB_dt]).all()
        if x != [0.0, 0.0]:
            assert ev.B == pytest.approx(sum(v * v for v in x))
    bb = bar.batch(np.array([[1.0, 0.0], [2.0, 0.0], [0.3, 0.0]]), {"alpha": 1.0}, {"alpha": 0.5})
    assert np.isfinite(bb.packed).all()


def test_arithmetic_masking_leaks_and_is_reported_guard_fixes_it():
    def masked(x, alpha):
        s = ca.sumsqr(x)
        l = alpha**2 - s
        c = l > 0
        return c * s**3 / l**2 + (1 - c) * s  # 0 * inf at l = 0: NaN

    bar = SymbolicBarrier(masked, SI2, {"alpha": 1}, name="masked")
    with pytest.raises(NumericalRangeError, match=r"barrier 'masked'.*hcbf_qp.barrier.guard"):
        bar.evaluate([1.0, 0.0], {"alpha": 1.0}, {"alpha": 0.0})
    with pytest.raises(NumericalRangeError, match=r"at state 1"):
        bar.batch(np.array([[0.2, 0.0], [1.0, 0.0]]), {"alpha": 1.0}, {"alpha": 0.0})

    def guarded(x, alpha):
        s = ca.sumsqr(x)
        l = alpha**2 - s
        c = l > 0
        return c * s**3 / guard(c, l, 1.0) ** 2 + (1 - c) * s

    ok = SymbolicBarrier(guarded, SI2, {"alpha": 1}, name="guarded")
    ev = ok.evaluate([1.0, 0.0], {"alpha": 1.0}, {"alpha": 0.0})
    assert ev.B == 1.0 and np.isfinite(ev.dB_dx).all()


# ---------------------------------------------------------------------------
# batch
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", BARRIERS)
def test_batch_equals_scalar(name):
    rng = np.random.default_rng(40 + len(name))
    pts = [_random_point(name, rng, where) for where in ("inside", "outside") * 1100]
    bar = pts[0][0]
    X = np.array([p[2] for p in pts])
    P = {k: np.array([np.atleast_1d(p[3][k]) for p in pts]) for k in bar.parameters}
    R = {k: np.array([np.atleast_1d(p[4][k]) for p in pts]) for k in bar.varying}
    ref = [bar.evaluate(p[2], p[3], p[4]) for p in pts]
    for mode in ("auto", "serial"):
        bb = bar.batch(X, P, R, mode=mode)
        assert len(bb) == len(pts)
        np.testing.assert_array_equal(bb.B, [e.B for e in ref])
        np.testing.assert_array_equal(bb.dB_dx, [e.dB_dx for e in ref])
        np.testing.assert_array_equal(bb.LfB, [e.LfB for e in ref])
        np.testing.assert_array_equal(bb.LgB, [e.LgB for e in ref])
        np.testing.assert_array_equal(bb.dB_dt, [e.dB_dt for e in ref])
        for k in bar.parameters:
            np.testing.assert_array_equal(bb.dB_dp[k], [e.dB_dp[k] for e in ref])
    # shared parameters (one vector for all states), N not a multiple of the chunk, N = 1, N = 0
    p0, r0 = pts[0][3], pts[0][4]
    for N in (0, 1, 5, 2048, 2049):
        bb = bar.batch(X[:N], p0, r0)
        want = [bar.evaluate(x, p0, r0).B for x in X[:N]]
        np.testing.assert_array_equal(bb.B, want)
        assert bb.packed.shape == (N, bar.packed_width)


def test_batch_out_argument_and_validation():
    X = np.random.default_rng(0).normal(size=(3000, 2))
    p = {"x_h": [0.0, 0.0], "alpha": 1.0}
    r = {"x_h": [0.1, 0.0], "alpha": -0.2}
    out = np.empty((3000, CIRCLE_B.packed_width))
    bb = CIRCLE_B.batch(X, p, r, out=out)
    assert bb.packed is out
    np.testing.assert_array_equal(bb.B, CIRCLE_B.batch(X, p, r).B)
    with pytest.raises(ShapeError, match=r"out=.*C-contiguous float64 array of shape \(3000, 10\)"):
        CIRCLE_B.batch(X, p, r, out=np.empty((3000, 9)))
    with pytest.raises(ShapeError, match=r"out="):
        CIRCLE_B.batch(X, p, r, out=np.empty((10, 3000)).T)
    with pytest.raises(UnknownNameError, match=r"mode='thread'"):
        CIRCLE_B.batch(X, p, r, mode="thread")
    with pytest.raises(ShapeError, match=r"params\['x_h'\]=.*shape \(3000, 2\) or \(2,\)"):
        CIRCLE_B.batch(X, {**p, "x_h": [0.0, 0.0, 0.0]}, r)
    with pytest.raises(ShapeError, match=r"x=.*shape \(N, 2\)"):
        CIRCLE_B.batch(X[:, :1], p, r)
    with pytest.raises(NonFiniteInputError, match=r"x="):
        CIRCLE_B.batch(np.full((4, 2), np.nan), p, r)
    assert set(BATCH_MODES) == {"auto", "jit", "serial"}
    # alpha given per state as (N,) works like (N, 1)
    bb2 = CIRCLE_B.batch(X, {**p, "alpha": np.ones(3000)}, {**r, "alpha": np.full(3000, -0.2)})
    np.testing.assert_array_equal(bb2.packed, out)


# ---------------------------------------------------------------------------
# rows
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ellipse", "obstacle", "double_integrator"])
def test_zeroing_row_identity(name):
    """On the row's boundary, h' = -gamma h along the closed loop (finite differences)."""
    rng = np.random.default_rng(50 + len(name))
    n_checked = 0
    for _ in range(40):
        bar, sys, x, params, rates = _random_point(name, rng, "inside")
        zb = ZeroingBarrier(bar, gamma=2.5)
        assert isinstance(zb, RowSource) and zb.parameters == bar.parameters
        u_c = rng.normal(size=sys.m)
        (row,) = zb.rows(x, u_c, params, rates)
        ev = bar.evaluate(x, params, rates)
        np.testing.assert_array_equal(row.a, -ev.LgB)
        assert math.isclose(
            row.b, ev.LfB + ev.LgB @ u_c + ev.dB_dt + 2.5 * ev.B, rel_tol=1e-12, abs_tol=1e-12
        )
        aa = float(row.a @ row.a)
        if aa < 1e-6:
            continue
        u_b = row.b * row.a / aa  # a.u_b = b: the condition holds with equality
        assert abs(row.residual(u_b)) <= 1e-12 * (abs(row.b) + 1)
        xdot = sys.xdot(x, u_c + u_b)
        h = 1e-6
        fd = (
            bar.value(x + h * xdot, _shift(params, rates, h))
            - bar.value(x - h * xdot, _shift(params, rates, -h))
        ) / (2 * h)
        assert math.isclose(fd, -2.5 * ev.B, rel_tol=1e-6, abs_tol=1e-6)
        # and the min-norm correction satisfies the row
        u_min = row.min_norm()
        assert row.residual(u_min) <= 1e-12 * (abs(row.b) + 1)
        n_checked += 1
    assert n_checked > 20


def test_growth_row_reproduces_the_human_assist_law():
    """Definition 1 row: its one-row min-norm QP is eq. 3 (paper.human_assist_law)."""
    rng = np.random.default_rng(60)
    gb = GrowthBarrier(CIRCLE_B, K=1.5, C=0.5)
    actives = 0
    for _ in range(300):
        _, _, x, params, rates = _random_point("circle", rng, "inside")
        u_c = rng.normal(size=2) * 3
        (row,) = gb.rows(x, u_c, params, rates)
        ev = CIRCLE_B.evaluate(x, params, rates)
        ref = paper.human_assist_law(LfB=ev.LfB, LgB=ev.LgB, dB_dt=ev.dB_dt, B=ev.B, u_h=u_c, K=1.5, C=0.5)
        assert (row.b < 0) == ref.intervenes
        u = row.min_norm()
        np.testing.assert_allclose(u, ref.u, rtol=1e-13, atol=1e-13 * (np.abs(ref.u).max() + 1e-300))
        assert math.isclose(row.info["I"], ref.I, rel_tol=1e-15) and row.info["Q"] == ref.Q
        actives += ref.intervenes
    assert 10 < actives < 290


def test_constraint_row_min_norm_and_errors():
    row = ConstraintRow(np.array([0.0, 0.0]), -1.0, "r", 0.0, {})
    with pytest.raises(NotACBFError, match=r"row 'r'"):
        row.min_norm()
    row = ConstraintRow(np.array([3.0, 4.0]), -5.0, "r", 0.0, {})
    np.testing.assert_allclose(row.min_norm(), [-0.6, -0.8], rtol=1e-15)
    assert row.residual([-0.6, -0.8]) == pytest.approx(0.0, abs=1e-15)
    tiny = ConstraintRow(np.array([1e-200, 0.0]), -1e-200, "t", 0.0, {})
    np.testing.assert_allclose(tiny.min_norm(), [-1.0, 0.0], rtol=1e-15)  # rescaled: no underflow
    assert not ConstraintRow(np.array([1.0]), 0.0, "z", 0.0, {}).min_norm().any()
    with pytest.raises(ShapeError, match=r"u_b="):
        row.residual([1.0])


def test_row_sources_validate():
    with pytest.raises(ShapeError, match=r"barrier="):
        ZeroingBarrier("h")
    with pytest.raises(InvalidInputError, match=r"gamma=0.0"):
        ZeroingBarrier(CIRCLE_B, gamma=0.0)
    with pytest.raises(InvalidInputError, match=r"C=-1"):
        GrowthBarrier(CIRCLE_B, K=1.0, C=-1)
    zb = ZeroingBarrier.from_function(lambda x, x_h: 1.0 - ca.sumsqr(x - x_h), SI2, {"x_h": 2}, gamma=1.0)
    with pytest.raises(ShapeError, match=r"u_c="):
        zb.row([0.0, 0.0], [1.0], {"x_h": [0.0, 0.0]}, {"x_h": [0.0, 0.0]})
    assert zb.name == "h" and zb.m == 2


# ---------------------------------------------------------------------------
# compile once
# ---------------------------------------------------------------------------


def test_nothing_is_compiled_per_step(monkeypatch):
    zb = ZeroingBarrier(ELLIPSE_H, gamma=1.0)
    gb = GrowthBarrier(CIRCLE_B, K=1.0, C=1.0)
    pe = {"x_h": [0.0, 0.0], "alpha": 1.0, "axes": [1.0, 2.0], "phi": 0.3}
    re = {"x_h": [0.1, 0.0], "alpha": 0.0, "phi": 0.1}
    pc = {"x_h": [0.0, 0.0], "alpha": 1.0}
    rc = {"x_h": [0.1, 0.0], "alpha": -0.1}
    X = np.random.default_rng(0).normal(size=(5000, 2)) * 0.3
    for mode in ("auto", "serial"):  # the batch Functions are built on first use, once
        CIRCLE_B.batch(X[:3], pc, rc, mode=mode)
    fast = CIRCLE_B.fast()

    def forbidden(*a, **k):
        raise AssertionError("a CasADi graph or Function was built during evaluation")

    monkeypatch.setattr(ca.Function, "map", forbidden)
    monkeypatch.setattr(ca.Function, "buffer", forbidden)
    monkeypatch.setattr(ca.SX, "sym", forbidden)
    monkeypatch.setattr(ca.MX, "sym", forbidden)
    for name in ("Function", "jacobian", "gradient", "substitute", "vertcat", "if_else"):
        monkeypatch.setattr(ca, name, forbidden)
    for _ in range(3):
        ELLIPSE_H.evaluate([0.2, 0.1], pe, re)
        ELLIPSE_H.value([0.2, 0.1], pe)
        zb.row([0.2, 0.1], [1.0, 0.0], pe, re)
        gb.row([0.2, 0.1], [1.0, 0.0], pc, rc)
        fast()
        for mode in ("auto", "serial"):
            CIRCLE_B.batch(X, pc, rc, mode=mode)
        UNI.xdot([0.0, 0.0, 0.3], [1.0, 0.2])


def test_batch_without_a_c_compiler_falls_back_or_raises(monkeypatch):
    from hcbf_qp import barrier_batch as barrier_mod  # where the batch is compiled (issue 15 split)
    from hcbf_qp.errors import CompilerNotAvailableError

    good = barrier_mod._jit_options

    def broken():
        opts = good()
        opts["jit_options"] = {**opts["jit_options"], "compiler": "/nonexistent/cc"}
        return opts

    monkeypatch.setattr(barrier_mod, "_jit_options", broken)
    bar = SymbolicBarrier(lambda x, alpha: alpha**2 - ca.sumsqr(x), SI2, {"alpha": 1}, name="nocc")
    X = np.random.default_rng(0).normal(size=(10, 2))
    bb = bar.batch(X, {"alpha": 1.0}, {"alpha": 0.0})
    assert bar.batch_info["auto"] == "serial" and "jit_error" in bar.batch_info
    np.testing.assert_array_equal(bb.B, [bar.value(x, {"alpha": 1.0}) for x in X])
    with pytest.raises(CompilerNotAvailableError, match="needs a working C compiler: put gcc on PATH"):
        bar.batch(X, {"alpha": 1.0}, {"alpha": 0.0}, mode="jit")


def test_barrier_without_parameters():
    bar = SymbolicBarrier(lambda x: 1.0 - ca.sumsqr(x), SI2, name="unit")
    X = np.random.default_rng(3).normal(size=(2100, 2))
    bb = bar.batch(X)
    np.testing.assert_array_equal(bb.B, [bar.value(x) for x in X])
    assert not bb.dB_dt.any() and bb.dB_dp == {}
    ev = bar.evaluate([0.1, 0.2])
    assert ev.dB_dt == 0.0 and ev.LgB.tolist() == [-0.2, -0.4]


def test_growth_barrier_refuses_a_negative_B():
    from hcbf_qp.errors import NotACBFError

    neg = SymbolicBarrier(lambda x, c: ca.sumsqr(x) - c, SI2, {"c": 1}, constant=("c",), name="neg")
    gb = GrowthBarrier(neg, K=1.0, C=1.0)
    assert gb.row([2.0, 0.0], [0.0, 0.0], {"c": 1.0}, {}).b == pytest.approx(1.0 * 3.0 + 1.0)
    with pytest.raises(NotACBFError, match="non-negative B"):
        gb.row([0.1, 0.0], [0.0, 0.0], {"c": 1.0}, {})


def test_row_values_fast_path_equals_the_validated_rows():
    from hcbf_qp.errors import NonFiniteInputError

    zb = ZeroingBarrier.from_function(
        lambda x, p_o, r: ca.sumsqr(x - p_o) - r**2, SI2, {"p_o": 2, "r": 1}, constant=("r",), gamma=3.0,
        name="obs",
    )
    gb = GrowthBarrier(
        SymbolicBarrier(lambda x, c: ca.sumsqr(x - c), SI2, {"c": 2}, name="grow"), K=1.5, C=0.5
    )
    rng = np.random.default_rng(8)
    for _ in range(200):
        x, uc, po, v = (rng.normal(size=2).tolist() for _ in range(4))
        ((a, b),) = zb.row_values(x, uc, {"p_o": po, "r": 0.3}, {"p_o": v})
        row = zb.row(x, uc, {"p_o": po, "r": 0.3}, {"p_o": v})
        assert a == row.a.tolist() and b == row.b
        ((a, b),) = gb.row_values(x, uc, {"c": po}, {"c": v})
        row = gb.row(x, uc, {"c": po}, {"c": v})
        assert a == row.a.tolist() and b == row.b
    # anything unusual takes the validating path and its typed error
    with pytest.raises(NonFiniteInputError, match="p_o"):
        zb.row_values([0.0, 0.0], [0.0, 0.0], {"p_o": [1.0, math.nan], "r": 0.3}, {"p_o": [0.0, 0.0]})
    with pytest.raises(ShapeError, match="p_o"):
        zb.row_values([0.0, 0.0], [0.0, 0.0], {"p_o": [True, 0.0], "r": 0.3}, {"p_o": [0.0, 0.0]})
    with pytest.raises(ShapeError, match="p_o"):  # a wrong length never shifts the packing
        zb.row_values([0.0, 0.0], [0.0, 0.0], {"p_o": [1.0, 0.0, 0.3], "r": []}, {"p_o": [0.0, 0.0]})
    with pytest.raises(UnknownNameError, match="q"):
        zb.row_values([0.0, 0.0], [0.0, 0.0], {"p_o": [1.0, 0.0], "r": 0.3, "q": 1.0}, {"p_o": [0.0, 0.0]})

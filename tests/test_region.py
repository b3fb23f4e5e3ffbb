"""The region transform against the paper's reference law, and the law's identities.

Tolerance used against :func:`hcbf_qp.paper.proposed_law` ("1e-12 relative"): ``s``,
``l``, ``D``, ``q`` and ``w`` are computed by the same operations and must agree bit
for bit; only the summation order of ``i`` differs, so ``i`` must agree to 1e-12 of the
magnitude of its terms (``scale_i``, the sum of their absolute values), ``j`` and
``u_b`` to 1e-12 of the magnitudes entering them, and the active flag may differ only
where ``|i - q|`` is itself within that tolerance.
"""

from __future__ import annotations

import math
import zlib

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hcbf_qp import dynamics, paper, region
from hcbf_qp.barrier import ConstraintRow, RowSource
from hcbf_qp.errors import (
    BarrierDefinitionError,
    InvalidInputError,
    NotACBFError,
    NumericalRangeError,
    OutOfRangeError,
    ShapeError,
    UnknownNameError,
)

TOL = 1e-12

CIRCLE = region.circle()
UNI_CIRCLE = region.circle(dynamics.unicycle(), position=(0, 1), name="uni_circle")
LINEAR = dynamics.from_callables(
    lambda x: [0.3 * x[0] - 0.2 * x[1], 0.1 * x[0] + 0.5 * x[1]],
    lambda x: [[1.0, 0.5], [-0.2, 2.0]],
    2,
    2,
    name="linear",
)
LIN_CIRCLE = region.circle(LINEAR, name="lin_circle")
CIRCLE3 = region.circle(dynamics.single_integrator(3), name="sphere")


def _ellipse_s(x_a, x_h, axes, phi):
    d = x_a - x_h
    c, s = ca.cos(phi), ca.sin(phi)
    u = c * d[0] + s * d[1]
    v = -s * d[0] + c * d[1]
    return (u / axes[0]) ** 2 + (v / axes[1]) ** 2


ELLIPSE = region.Region(
    _ellipse_s, dynamics.single_integrator(2), theta={"axes": 2, "phi": 1}, name="ellipse"
)
ELLIPSE_CONST = region.Region(
    _ellipse_s, dynamics.single_integrator(2), theta={"axes": 2, "phi": 1}, constant=("axes",), name="ell_c"
)


# ---------------------------------------------------------------------------
# comparison helpers
# ---------------------------------------------------------------------------


def _scale_i(case, G=None, F=None):
    """Sum of |terms| of i for the circle: |e|.(|xh_dot| + |f|) and |w_k u_c,k| (times 2)."""
    e = np.asarray(case["x_h"]) - np.asarray(case["x_a"])
    xhd = np.abs(np.asarray(case["xh_dot"]))
    f = np.zeros_like(e) if F is None else np.abs(F)
    Gm = np.eye(e.size) if G is None else G
    w = -2.0 * (Gm.T @ e)
    return 2.0 * float(np.abs(e) @ (xhd + f)) + float(np.abs(w) @ np.abs(np.asarray(case["u_c"]))) + 1e-300


def assert_matches_paper(r, p, scale_i, tol=TOL):
    assert r.s == p.s and r.l == p.l and r.scale == p.scale and r.q == p.q
    np.testing.assert_array_equal(r.w, p.w)
    assert abs(r.i - p.i) <= tol * scale_i, (r.i, p.i, scale_i)
    ww = float(r.w @ r.w)
    assert abs(r.j - p.j) <= tol * (scale_i + ww)
    if r.intervenes != p.intervenes:
        # a tie within I's rounding: either side is a correct answer, and outside the as-printed
        # switch jumps by J / |w| there (paper-notes, ambiguity 2), so u_b is not compared
        assert abs(p.i - p.q) <= 4 * tol * (scale_i + ww), (r, p)
        assert np.isfinite(r.u_b).all() and (r.intervenes or not r.u_b.any())
        return
    nw = math.sqrt(ww)
    mag = (scale_i + abs(p.q) + abs(p.j)) / nw if nw > 0 else 0.0
    err = float(np.max(np.abs(r.u_b - p.u_b)))
    assert err <= tol * (float(np.max(np.abs(p.u_b))) + mag), (err, r, p)
    assert np.isfinite(r.u_b).all()


_S_LO, _S_HI = 1e-290, 1e290


def _regular(case):
    """The paper's float64 range for the scaled law (its extended-decimal path is taken outside)."""
    e = [h - a for h, a in zip(case["x_h"], case["x_a"])]
    s = sum(v * v for v in e)
    zero = not any(e)
    return (_S_LO < s < _S_HI or zero) and (_S_LO < 4.0 * s < _S_HI or zero)


def run_both(reg, case, opts, **paper_kw):
    """Run the transform and the paper on one case; check that failures agree.

    Returns ``(r, p)``, or ``(None, None)`` when both raised the same error.
    """
    gains, state = _split(case)
    law = reg.law(**gains, **opts)
    try:
        p = paper.proposed_law(**case, **opts, **paper_kw)
    except (NotACBFError, NumericalRangeError) as exc:
        with pytest.raises(type(exc)):
            law.step(**state)
        return None, None
    if not _regular(case):  # the paper used 50-digit decimals: the transform refuses
        with pytest.raises(NumericalRangeError, match=r"rescale the units"):
            law.step(**state)
        return None, None
    return law.step(**state), p


def _case(rng, *, where="any", n=2):
    alpha_max = float(rng.uniform(0.2, 10.0))
    alpha = float(alpha_max * rng.uniform(0.0, 1.0))
    x_h = rng.uniform(-20, 20, n)
    d = rng.normal(size=n)
    d /= np.linalg.norm(d)
    if where == "near":
        rho = 10.0 ** rng.uniform(-12, -3) * rng.choice([-1.0, 1.0])
        dist = alpha * math.sqrt(1.0 - rho)
    elif where == "inside":
        dist = alpha * rng.uniform(0, 0.999)
    elif where == "outside":
        dist = alpha * rng.uniform(1.001, 5.0) + rng.uniform(0, 2)
    else:
        dist = abs(rng.normal()) * 2 * alpha_max
    x_a = x_h + dist * d
    return dict(
        x_a=x_a,
        x_h=x_h,
        alpha=alpha,
        alpha_dot=float(rng.normal() * 2),
        xh_dot=rng.normal(size=n),
        u_c=rng.normal(size=n) * 2,
        K=float(rng.uniform(0.01, 10)),
        C=float(rng.uniform(0.01, 10)),
        alpha_max=alpha_max,
    )


def _split(case):
    gains = {k: case[k] for k in ("K", "C", "alpha_max")}
    state = {k: v for k, v in case.items() if k not in gains}
    return gains, state


# ---------------------------------------------------------------------------
# the law against paper.proposed_law
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["any", "inside", "outside", "near"])
@pytest.mark.parametrize(
    "opts",
    [
        {},
        {"activation": "offset"},
        {"sign_of_zero": -1},
        {"use_J": False},
        {"activation": "offset", "use_J": False, "sign_of_zero": -1},
    ],
)
def test_circle_law_equals_paper_seeded_sweep(where, opts):
    rng = np.random.default_rng(zlib.crc32(repr((where, sorted(opts.items()))).encode()))
    n_active = 0
    for _ in range(400):
        case = _case(rng, where=where)
        r, p = run_both(CIRCLE, case, opts)
        assert_matches_paper(r, p, _scale_i(case))
        n_active += p.intervenes
    assert n_active > 0  # outside with "offset" the law is always active (i + j >= 0 > q)


finite = st.floats(-50, 50, allow_nan=False)


@st.composite
def law_cases(draw):
    alpha_max = draw(st.floats(0.05, 20.0))
    alpha = alpha_max * draw(st.floats(1e-3, 1.0))
    x_h = [draw(finite), draw(finite)]
    phi = draw(st.floats(0, 2 * math.pi))
    kind = draw(
        st.sampled_from(["inside", "outside", "near", "near", "near", "centre", "boundary", "alpha0"])
    )
    if kind == "inside":
        dist = alpha * draw(st.floats(0.0, 0.9999))
    elif kind == "outside":
        dist = alpha * draw(st.floats(1.0001, 10.0)) + draw(st.floats(0.0, 5.0))
    elif kind == "near":  # |l| / alpha^2 from 1e-2 down to 1e-12, both sides
        rho = draw(st.floats(-12, -2))
        dist = alpha * math.sqrt(1.0 - draw(st.sampled_from([-1.0, 1.0])) * 10.0**rho)
    elif kind == "alpha0":
        alpha = 0.0
        dist = draw(st.sampled_from([0.0, 1.0]))
    else:
        dist = 0.0
    x_a = [x_h[0] + dist * math.cos(phi), x_h[1] + dist * math.sin(phi)]
    if kind == "boundary":  # exactly on the circle: alpha is the realised distance, l = 0
        x_a = [x_h[0] + alpha, x_h[1]]
        alpha = x_a[0] - x_h[0]
        alpha_max = max(alpha_max, alpha)
    return dict(
        x_a=x_a,
        x_h=x_h,
        alpha=alpha,
        alpha_dot=draw(st.floats(-5, 5)),
        xh_dot=[draw(st.floats(-5, 5)), draw(st.floats(-5, 5))],
        u_c=[draw(st.floats(-5, 5)), draw(st.floats(-5, 5))],
        K=draw(st.floats(1e-3, 50)),
        C=draw(st.floats(1e-3, 50)),
        alpha_max=alpha_max,
    )


OPTS = st.fixed_dictionaries(
    {
        "activation": st.sampled_from(paper.ACTIVATIONS),
        "sign_of_zero": st.sampled_from([0, -1]),
        "use_J": st.booleans(),
    }
)


@settings(max_examples=2500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=law_cases(), opts=OPTS)
@example(  # I = 1e-81 against Q = 0 outside: the switch is a tie within I's rounding
    case={"x_a": [-0.4161468365471424, 0.9092974268256817], "x_h": [0.0, 0.0], "alpha": 0.0,
          "alpha_dot": 0.0, "xh_dot": [0.0, 1.0], "u_c": [-1.1842395101202084e-81, 1.0], "K": 1.0,
          "C": 1.0, "alpha_max": 1.0},
    opts={"activation": "as_printed", "sign_of_zero": 0, "use_J": True},
)
@example(  # on the boundary (l = 0) with sign(0) = -1: i + j cancels to 1e-4 of each
    case={"x_a": [0.015195334250919498, 0.0], "x_h": [0.0, 0.0], "alpha": 0.015195334250919498,
          "alpha_dot": 0.0, "xh_dot": [3.0, 0.0], "u_c": [0.0, 0.0], "K": 1.0, "C": 0.0078125,
          "alpha_max": 3.8900055682353916},
    opts={"activation": "offset", "sign_of_zero": -1, "use_J": True},
)
def test_circle_law_equals_paper_hypothesis(case, opts):
    r, p = run_both(CIRCLE, case, opts)
    if r is None:
        return
    assert_matches_paper(r, p, _scale_i(case))
    row = CIRCLE.law(**_split(case)[0], **opts).row_from(r)
    u_qp = row.min_norm()
    # the row's b = (q - i) - j and the law's (i + j) - q round differently: where they cancel
    # (outside, j ~ -i), each is off by a few eps of |i| + |j| + |q|, over |w| in u_b
    cancel = 8 * np.finfo(float).eps * (abs(r.i) + abs(r.j) + abs(r.q)) / (np.linalg.norm(r.w) + 1e-300)
    assert np.max(np.abs(u_qp - r.u_b)) <= 1e-13 * (np.max(np.abs(r.u_b)) + 1e-300) + cancel or (
        not r.intervenes and not u_qp.any()
    )


def test_outside_the_float_range_raises_where_the_paper_uses_decimals():
    g = {"K": 1.0, "C": 1.0, "alpha_max": 4.0}
    for dx in (1e-146, 1e-150, 1e-160, 1e-170):  # s < 1e-290, subnormal, or underflowed to 0
        case = dict(
            x_h=[0.0, 0.0],
            x_a=[dx, 0.0],
            alpha=math.nextafter(dx, 1.0),
            alpha_dot=-1.0,
            xh_dot=[0.0, 1.0],
            u_c=[1.0, 0.0],
        )
        p = paper.proposed_law(**case, **g)
        assert np.isfinite(p.u_b).all()
        with pytest.raises(NumericalRangeError, match=r"rescale the units"):
            CIRCLE.law(**g).step(**case)


def test_special_states_equal_paper():
    g = {"K": 1.3, "C": 0.7, "alpha_max": 4.0}
    cases = []
    for xh_dot in ([0.0, 0.0], [0.4, -0.3]):
        for alpha_dot in (0.0, -1.5, 2.0):  # still, shrinking, growing
            base = dict(x_h=[1.0, -2.0], alpha=2.0, alpha_dot=alpha_dot, xh_dot=xh_dot, u_c=[0.3, 0.1])
            cases.append({**base, "x_a": [1.0, -2.0]})  # x_a = x_h: u_b = 0, not 0/0
            cases.append({**base, "x_a": [3.0, -2.0]})  # exactly on the boundary, l = 0
            cases.append({**base, "x_a": [1.0 + math.nextafter(2.0, 0.0), -2.0]})  # l ~ 1e-15
            cases.append({**base, "x_a": [1.0 + math.nextafter(2.0, 3.0), -2.0]})  # l ~ -1e-15
            cases.append({**base, "x_a": [1.0 + 2.0 * math.sqrt(1 - 1e-12), -2.0]})  # l = 4e-12 rel
            cases.append({**base, "alpha": 0.0, "x_a": [1.0, -2.0]})  # alpha = 0, on the centre
            cases.append({**base, "alpha": 0.0, "x_a": [1.5, -2.0]})
    # D underflows (r = s/l ~ 1e-308): q = inf, certainly inactive
    big = {"K": 1.0, "C": 1.0, "alpha_max": 1e10}
    cases.append(
        dict(x_h=[0.0, 0.0], x_a=[1e-144, 0.0], alpha=1e10, alpha_dot=1.0, xh_dot=[1.0, 0.0], u_c=[0.0, 1.0])
    )
    # extreme scale: l ~ 1e-216, where B ~ 1/l^2 leaves float64 but the scaled law does not
    a = 1e-100
    cases.append(
        dict(
            x_h=[0.0, 0.0],
            x_a=[a, 0.0],
            alpha=math.nextafter(a, 1.0),
            alpha_dot=-1e-100,
            xh_dot=[0.0, 1e-100],
            u_c=[1e-100, 0.0],
        )
    )
    for case in cases:
        for opts in ({}, {"sign_of_zero": -1}, {"activation": "offset"}, {"use_J": False}):
            gg = big if case["alpha"] == 1e10 else g
            r, p = run_both(CIRCLE, {**case, **gg}, opts)
            assert_matches_paper(r, p, _scale_i(case))
            for name in ("B", "I", "Q", "J", "dB_dalpha", "LgB_norm2"):
                assert getattr(r, name) == getattr(p, name) or math.isclose(
                    getattr(r, name), getattr(p, name), rel_tol=1e-12
                ), name
            assert not np.isnan(r.LgB).any()


@pytest.mark.parametrize("reg,sys", [(UNI_CIRCLE, dynamics.unicycle()), (LIN_CIRCLE, LINEAR)])
def test_general_dynamics_equal_paper_with_f_and_g(reg, sys):
    rng = np.random.default_rng(7)
    for where in ("any", "inside", "outside", "near"):
        for _ in range(150):
            case = _case(rng, where=where)
            gains, state = _split(case)
            if sys.n == 3:
                xa = np.r_[state["x_a"], rng.uniform(-3, 3)]
            else:
                xa = state["x_a"]
            F = sys.f(xa)[:2] if sys.n == 3 else sys.f(xa)
            G = sys.g(xa)[:2] if sys.n == 3 else sys.g(xa)
            r = reg.law(**gains).step(**{**state, "x_a": xa})
            p = paper.proposed_law(**case, f=F, g=G)
            # w is summed by CasADi, the paper sums rows in order: compare to rounding
            np.testing.assert_allclose(r.w, p.w, rtol=1e-14, atol=1e-14 * np.abs(p.w).max())
            assert r.s == p.s and r.l == p.l and r.q == p.q
            scale = _scale_i(case, G=G, F=F) + float(np.abs(p.w) @ np.abs(p.w))
            assert abs(r.i - p.i) <= TOL * scale
            if r.intervenes == p.intervenes:
                ww = float(p.w @ p.w)
                mag = (scale + abs(p.q) + abs(p.j)) / math.sqrt(ww) if ww else 0.0
                assert np.max(np.abs(r.u_b - p.u_b)) <= TOL * (np.max(np.abs(p.u_b)) + mag)
            else:
                assert abs(p.i - p.q) <= 4 * TOL * scale


def test_sphere_equals_paper():
    rng = np.random.default_rng(3)
    for where in ("inside", "outside", "near"):
        for _ in range(100):
            case = _case(rng, where=where, n=3)
            r, p = run_both(CIRCLE3, case, {})
            assert_matches_paper(r, p, _scale_i(case))


# ---------------------------------------------------------------------------
# the barrier against paper.barrier
# ---------------------------------------------------------------------------


def test_region_barrier_equals_paper_barrier():
    rng = np.random.default_rng(11)
    for where in ("any", "inside", "outside", "near"):
        for _ in range(200):
            c = _case(rng, where=where)
            r = CIRCLE.barrier(c["x_a"], c["x_h"], c["alpha"])
            p = paper.barrier(c["x_a"], c["x_h"], c["alpha"])
            assert (r.B, r.dB_dalpha, r.dB_ds, r.l, r.s, r.inside) == (
                p.B,
                p.dB_dalpha,
                p.dB_ds,
                p.l,
                p.s,
                p.inside,
            )
            np.testing.assert_array_equal(r.dB_dx_a, p.dB_dx_a)
            np.testing.assert_array_equal(r.dB_dx_h, p.dB_dx_h)


def test_symbolic_region_barrier_equals_paper_barrier():
    bar = CIRCLE.as_barrier()
    assert CIRCLE.as_barrier() is bar  # built once
    rng = np.random.default_rng(12)
    for where in ("any", "inside", "outside", "near"):
        for _ in range(200):
            c = _case(rng, where=where)
            p = paper.barrier(c["x_a"], c["x_h"], c["alpha"])
            ev = bar.evaluate(
                c["x_a"],
                {"x_h": c["x_h"], "alpha": c["alpha"]},
                {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]},
            )
            assert math.isclose(ev.B, p.B, rel_tol=TOL, abs_tol=1e-300)
            sc = np.abs(p.dB_dx_a).max() + 1e-300
            np.testing.assert_allclose(ev.dB_dx, p.dB_dx_a, rtol=TOL, atol=TOL * sc)
            np.testing.assert_allclose(ev.dB_dp["x_h"], p.dB_dx_h, rtol=TOL, atol=TOL * sc)
            assert math.isclose(ev.dB_dp["alpha"][0], p.dB_dalpha, rel_tol=TOL, abs_tol=1e-300)
            np.testing.assert_allclose(ev.LgB, p.dB_dx_a, rtol=TOL, atol=TOL * sc)
            want_dt = p.dB_dx_h @ c["xh_dot"] + p.dB_dalpha * c["alpha_dot"]
            scale_dt = np.abs(p.dB_dx_h) @ np.abs(c["xh_dot"]) + abs(p.dB_dalpha * c["alpha_dot"])
            assert abs(ev.dB_dt - want_dt) <= 1e-12 * scale_dt + 1e-300


def test_piecewise_barrier_no_nan_at_and_near_boundary():
    bar = CIRCLE.as_barrier()
    alpha = 1.5
    for x in (
        [1.5, 0.0],  # l = 0 exactly: the outside branch (B = s), the inside one is 0/0 there
        [math.nextafter(1.5, 0.0), 0.0],
        [math.nextafter(1.5, 2.0), 0.0],
        [1.5 * math.sqrt(1 - 1e-12), 0.0],
        [1.5 * math.sqrt(1 + 1e-12), 0.0],
        [0.0, 0.0],  # the centre: s = 0
    ):
        ev = bar.evaluate(x, {"x_h": [0.0, 0.0], "alpha": alpha}, {"x_h": [0.1, -0.2], "alpha": -0.3})
        p = paper.barrier(x, [0.0, 0.0], alpha)
        arr = np.r_[ev.B, ev.dB_dx, ev.LfB, ev.LgB, ev.dB_dp["x_h"], ev.dB_dp["alpha"], ev.dB_dt]
        assert np.isfinite(arr).all()
        assert math.isclose(ev.B, p.B, rel_tol=TOL)
        np.testing.assert_allclose(ev.dB_dx, p.dB_dx_a, rtol=1e-12, atol=1e-300)
    # alpha = 0 at the centre: l = 0, outside branch, everything 0
    ev = bar.evaluate([0.0, 0.0], {"x_h": [0.0, 0.0], "alpha": 0.0}, {"x_h": [1.0, 0.0], "alpha": 1.0})
    assert ev.B == 0.0 and not np.isnan(ev.dB_dx).any()
    # batch at the same states: no NaN either
    X = np.array([[1.5, 0.0], [math.nextafter(1.5, 0.0), 0.0], [0.0, 0.0], [3.0, 0.0]])
    bb = bar.batch(X, {"x_h": [0.0, 0.0], "alpha": alpha}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    assert np.isfinite(bb.packed).all()


def test_piecewise_barrier_overflow_raises_not_nan():
    bar = CIRCLE.as_barrier()
    x = [math.nextafter(1.0, 0.0), 0.0]  # l = 2.2e-16 relative: B ~ 1e32, finite
    ev = bar.evaluate(x, {"x_h": [0.0, 0.0], "alpha": 1.0}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    assert np.isfinite(ev.B)
    big = 1e140  # s = 1e280, l ~ 1e265, r ~ 2e15: B = s r^2 ~ 5e310 overflows
    x = [big, 0.0]
    al = math.nextafter(big, 1e300)
    with pytest.raises(NumericalRangeError, match=r"of barrier 'circle_B'.*NaN or inf"):
        bar.evaluate(x, {"x_h": [0.0, 0.0], "alpha": al}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    with pytest.raises(NumericalRangeError, match=r"at state 1"):
        bar.batch(np.array([[0.0, 0.0], x]), {"x_h": [0.0, 0.0], "alpha": al}, {"x_h": [0, 0], "alpha": 0})
    # the region transform itself saturates like the paper (inf, never NaN), and the law is finite
    r = CIRCLE.barrier(x, [0.0, 0.0], al)
    p = paper.barrier(x, [0.0, 0.0], al)
    assert r.B == p.B and not np.isnan(r.dB_dx_a).any()
    np.testing.assert_array_equal(r.dB_dx_a, p.dB_dx_a)
    for u_c in ([1.0, 0.0], [1e125, 0.0]):  # inactive, then active
        case = dict(
            x_a=x,
            x_h=[0.0, 0.0],
            alpha=al,
            alpha_dot=0.0,
            xh_dot=[0.0, 0.0],
            u_c=u_c,
            K=1.0,
            C=1.0,
            alpha_max=1e141,
        )
        res, p = run_both(CIRCLE, case, {})
        assert res.B == math.inf and np.isfinite(res.u_b).all()
        assert_matches_paper(res, p, _scale_i(case))
    assert res.intervenes


# ---------------------------------------------------------------------------
# identities of the law (the paper's proof), for the circle and a moving, rotating ellipse
# ---------------------------------------------------------------------------


def _B_dot(reg, sys, res, st, theta=None, theta_dot=None):
    """B' from the region's unscaled gradients and the closed loop, and its magnitude."""
    bv = reg.barrier(st["x_a"], st["x_h"], st["alpha"], theta)
    xdot = sys.xdot(st["x_a"], res.u_a)
    terms = [bv.dB_dx_a * xdot, bv.dB_dx_h * np.asarray(st["xh_dot"]), [bv.dB_dalpha * st["alpha_dot"]]]
    for k, v in (theta_dot or {}).items():
        terms.append(bv.dB_dtheta[k] * np.atleast_1d(v))
    flat = np.concatenate([np.ravel(t) for t in terms])
    return float(np.sum(flat)), float(np.sum(np.abs(flat))), bv


def _ellipse_case(rng, where):
    c = _case(rng, where="any")
    axes = rng.uniform(0.5, 2.0, 2)
    phi = float(rng.uniform(0, 2 * math.pi))
    th = {"axes": axes, "phi": phi}
    thd = {"axes": rng.normal(size=2) * 0.3, "phi": float(rng.normal())}
    # place x_a at a chosen level of s
    d = rng.normal(size=2)
    cph, sph = math.cos(phi), math.sin(phi)
    R = np.array([[cph, -sph], [sph, cph]])
    d = R @ (axes * d / np.linalg.norm(d))  # s(x_h + d) = 1
    lvl = {"inside": rng.uniform(0, 0.95), "outside": rng.uniform(1.05, 3.0)}[where]
    c["x_a"] = c["x_h"] + c["alpha"] * math.sqrt(lvl) * d
    return c, th, thd


@pytest.mark.parametrize("which", ["circle", "ellipse"])
def test_cbf_identities(which):
    rng = np.random.default_rng(21)
    counts = {"active_in": 0, "active_out": 0, "inactive": 0}
    for k in range(1200):
        where = "inside" if k % 2 else "outside"
        if which == "circle":
            c = _case(rng, where=where)
            reg, sys, th, thd = CIRCLE, dynamics.single_integrator(2), None, None
        else:
            c, th, thd = _ellipse_case(rng, where)
            reg, sys = ELLIPSE, dynamics.single_integrator(2)
        if c["alpha"] < 1e-3:
            continue
        gains, st_ = _split(c)
        law = reg.law(**gains, use_J=bool(k % 3))
        res = law.step(**st_, theta=th, theta_dot=thd)
        Bd, mag, bv = _B_dot(reg, sys, res, st_, th, thd)
        bound = math.copysign(1.0, res.l) * (c["alpha"] / c["alpha_max"]) * (c["K"] * bv.B + c["C"])
        tol = 1e-9 * (mag + abs(bound))
        if res.intervenes and res.inside:
            assert abs(Bd - (c["alpha"] / c["alpha_max"]) * (c["K"] * bv.B + c["C"])) <= tol
            counts["active_in"] += 1
        elif res.intervenes:
            assert Bd < 0.0
            counts["active_out"] += 1
        else:
            assert Bd <= bound + tol
            counts["inactive"] += 1
    assert min(counts.values()) > 20, counts


def test_ellipse_law_matches_finite_difference_of_B_along_the_motion():
    """B' along x_a' = f + g u_a, x_h', alpha', theta' (central differences) equals the law's target."""
    rng = np.random.default_rng(5)
    sys = dynamics.single_integrator(2)
    checked = 0
    for _ in range(200):
        c, th, thd = _ellipse_case(rng, "inside")
        if c["alpha"] < 0.2:
            continue
        gains, st_ = _split(c)
        res = ELLIPSE.law(**gains).step(**st_, theta=th, theta_dot=thd)
        if not res.intervenes or res.l < 0.05 * c["alpha"] ** 2:
            continue
        xdot = sys.xdot(st_["x_a"], res.u_a)

        def B_at(eps):
            return ELLIPSE.barrier(
                st_["x_a"] + eps * xdot,
                st_["x_h"] + eps * st_["xh_dot"],
                st_["alpha"] + eps * st_["alpha_dot"],
                {"axes": th["axes"] + eps * thd["axes"], "phi": th["phi"] + eps * thd["phi"]},
            ).B

        h = 1e-6
        fd = (B_at(h) - B_at(-h)) / (2 * h)
        want = (c["alpha"] / c["alpha_max"]) * (c["K"] * res.B + c["C"])
        assert math.isclose(fd, want, rel_tol=1e-5, abs_tol=1e-7)
        checked += 1
    assert checked > 20


def test_ellipse_gradients_finite_differences():
    rng = np.random.default_rng(9)
    for where in ("inside", "outside"):
        for _ in range(30):
            c, th, _ = _ellipse_case(rng, where)
            if c["alpha"] < 0.2:
                continue
            bv = ELLIPSE.barrier(c["x_a"], c["x_h"], c["alpha"], th)
            if 0 < bv.l < 0.05 * c["alpha"] ** 2:
                continue
            h = 1e-6

            def B(xa=c["x_a"], xh=c["x_h"], al=c["alpha"], axes=th["axes"], phi=th["phi"]):
                return ELLIPSE.barrier(xa, xh, al, {"axes": axes, "phi": phi}).B

            for k in range(2):
                e = np.eye(2)[k]
                fd = (B(xa=c["x_a"] + h * e) - B(xa=c["x_a"] - h * e)) / (2 * h)
                assert math.isclose(bv.dB_dx_a[k], fd, rel_tol=1e-6, abs_tol=1e-8)
                fd = (B(xh=c["x_h"] + h * e) - B(xh=c["x_h"] - h * e)) / (2 * h)
                assert math.isclose(bv.dB_dx_h[k], fd, rel_tol=1e-6, abs_tol=1e-8)
                fd = (B(axes=th["axes"] + h * e) - B(axes=th["axes"] - h * e)) / (2 * h)
                assert math.isclose(bv.dB_dtheta["axes"][k], fd, rel_tol=1e-6, abs_tol=1e-8)
            fd = (B(phi=th["phi"] + h) - B(phi=th["phi"] - h)) / (2 * h)
            assert math.isclose(bv.dB_dtheta["phi"][0], fd, rel_tol=1e-6, abs_tol=1e-8)
            fd = (B(al=c["alpha"] + h) - B(al=c["alpha"] - h)) / (2 * h)
            assert math.isclose(bv.dB_dalpha, fd, rel_tol=1e-6, abs_tol=1e-8)


def test_ellipse_symbolic_barrier_equals_region_barrier():
    bar = ELLIPSE.as_barrier()
    rng = np.random.default_rng(4)
    for where in ("inside", "outside"):
        for _ in range(50):
            c, th, thd = _ellipse_case(rng, where)
            bv = ELLIPSE.barrier(c["x_a"], c["x_h"], c["alpha"], th)
            ev = bar.evaluate(
                c["x_a"],
                {"x_h": c["x_h"], "alpha": c["alpha"], **th},
                {"x_h": c["xh_dot"], "alpha": c["alpha_dot"], **thd},
            )
            assert math.isclose(ev.B, bv.B, rel_tol=1e-12, abs_tol=1e-300)
            sc = np.abs(bv.dB_dx_a).max() + 1e-300
            np.testing.assert_allclose(ev.dB_dx, bv.dB_dx_a, rtol=1e-11, atol=1e-12 * sc)
            np.testing.assert_allclose(ev.dB_dp["phi"], bv.dB_dtheta["phi"], rtol=1e-11, atol=1e-12 * sc)


def test_constant_theta_takes_no_rate_and_law_uses_only_varying_rates():
    c, th, thd = _ellipse_case(np.random.default_rng(1), "inside")
    gains, st_ = _split(c)
    r1 = ELLIPSE_CONST.law(**gains).step(**st_, theta=th, theta_dot={"phi": thd["phi"]})
    r2 = ELLIPSE.law(**gains).step(**st_, theta=th, theta_dot={"axes": [0.0, 0.0], "phi": thd["phi"]})
    assert math.isclose(r1.i, r2.i, rel_tol=1e-15, abs_tol=1e-300)
    with pytest.raises(InvalidInputError, match=r"'axes' is declared constant"):
        ELLIPSE_CONST.law(**gains).step(**st_, theta=th, theta_dot=thd)
    with pytest.raises(InvalidInputError, match=r"missing 'phi'"):
        ELLIPSE.law(**gains).step(**st_, theta=th, theta_dot={"axes": [0.0, 0.0]})
    with pytest.raises(InvalidInputError, match=r"missing 'axes'"):
        ELLIPSE.law(**gains).step(**st_, theta={"phi": 0.1}, theta_dot=thd)
    with pytest.raises(UnknownNameError, match=r"theta_dot='bogus'"):
        ELLIPSE.law(**gains).step(**st_, theta=th, theta_dot={**thd, "bogus": 1.0})


# ---------------------------------------------------------------------------
# the QP row
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("opts", [{}, {"activation": "offset"}, {"use_J": False}, {"sign_of_zero": -1}])
def test_row_reproduces_eq9_through_the_min_norm_qp(opts):
    rng = np.random.default_rng(31)
    seen = set()
    for where in ("any", "inside", "outside", "near"):
        for _ in range(300):
            c = _case(rng, where=where)
            gains, st_ = _split(c)
            law = CIRCLE.law(**gains, **opts)
            res = law.step(**st_)
            row = law.row_from(res)
            assert isinstance(row, ConstraintRow) and np.isfinite(row.a).all() and math.isfinite(row.b)
            assert (row.b < 0) == res.intervenes
            u = row.min_norm()
            assert (
                np.max(np.abs(u - res.u_b)) <= 1e-13 * np.max(np.abs(res.u_b))
                if res.intervenes
                else not u.any()
            )
            assert row.residual(res.u_b) <= 1e-12 * (abs(row.b) + 1)
            # the row is the unscaled eq. 9 row divided by D > 0
            if res.q != math.inf:
                np.testing.assert_allclose(row.a * res.scale, res.LgB, rtol=1e-15)
                Jterm = res.J if res.intervenes else 0.0
                unscaled_b = res.Q - res.I - Jterm
                assert math.isclose(row.b * res.scale, unscaled_b, rel_tol=1e-9, abs_tol=1e-9 * abs(res.I))
            seen.add((res.intervenes, res.inside))
    assert len(seen) >= 3


def test_row_at_the_centre_is_unscaled_and_finite():
    law = CIRCLE.law(K=1.0, C=2.0, alpha_max=4.0)
    res = law.step(
        x_a=[1.0, 1.0], x_h=[1.0, 1.0], alpha=2.0, alpha_dot=-1.0, xh_dot=[3.0, 0.0], u_c=[1.0, 0.0]
    )
    assert res.q == math.inf and not res.intervenes
    row = law.row_from(res)
    assert row.info["scale"] == 1.0
    np.testing.assert_array_equal(row.a, [0.0, 0.0])
    assert row.b == pytest.approx(0.5 * 2.0) and not row.min_norm().any()


def test_rows_interface():
    law = ELLIPSE.law(K=1.0, C=1.0, alpha_max=3.0)
    assert isinstance(law, RowSource)
    assert law.parameters == {"x_h": 2, "alpha": 1, "axes": 2, "phi": 1}
    th = {"axes": [1.0, 0.5], "phi": 0.3}
    thd = {"axes": [0.0, 0.1], "phi": -0.2}
    kw = dict(x_a=[0.2, 0.1], x_h=[0.0, 0.0], alpha=1.0, alpha_dot=-0.5, xh_dot=[0.3, 0.0], u_c=[1.0, 0.0])
    (row,) = law.rows(
        kw["x_a"],
        kw["u_c"],
        {"x_h": kw["x_h"], "alpha": kw["alpha"], **th},
        {"x_h": kw["xh_dot"], "alpha": kw["alpha_dot"], **thd},
    )
    ref = law.row(**kw, theta=th, theta_dot=thd)
    np.testing.assert_array_equal(row.a, ref.a)
    assert row.b == ref.b and row.name == "ellipse"
    with pytest.raises(InvalidInputError, match=r"missing 'alpha'"):
        law.rows(kw["x_a"], kw["u_c"], {"x_h": kw["x_h"], **th}, {"x_h": kw["xh_dot"], "alpha": 0.0, **thd})


def test_numpy_scalars_take_the_fast_path(monkeypatch):
    # a boundary gain or an array element gives np.float64; it must not fall to the validating path
    # (a silent 4x slowdown found in the notebooks) and must give the same row bit for bit
    law = CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0)
    x, u_c = [0.0, 0.0], [1.0, 0.5]
    p, r = {"x_h": [0.3, 0.1], "alpha": 0.5}, {"x_h": [0.0, 0.0], "alpha": -0.05}
    ref = law.row_values(x, u_c, p, r)

    def validating(*args, **kwargs):
        raise AssertionError("the validating path was taken")

    monkeypatch.setattr(law, "rows", validating)
    p64 = {"x_h": np.array([0.3, 0.1]), "alpha": np.float64(0.5)}
    r64 = {"x_h": [0.0, 0.0], "alpha": np.float64(-0.05)}
    assert law.row_values(x, u_c, p64, r64) == ref
    assert law.row_values(x, u_c, p, {"x_h": [0.0, 0.0], "alpha": np.float64(-0.05)}) == ref


# ---------------------------------------------------------------------------
# errors, NotACBF, compile once
# ---------------------------------------------------------------------------


def test_law_refuses_a_region_of_relative_degree_two():
    """Issue 16: L_g s = 0 identically (a position on a double integrator) is refused at construction."""
    from hcbf_qp.errors import RelativeDegreeError
    from hcbf_qp.hocbf import HighOrderBarrier
    from hcbf_qp.region import RegionLaw

    di = dynamics.double_integrator(2)
    reg = region.circle(di, position=(0, 1), name="di_circle")
    msg = (r"region='di_circle'.*L_g s = 0 \(so L_g B = 0\) identically \(structural\) on system "
           r"'double_integrator_2': relative degree 2.*HighOrderBarrier\(region.as_barrier\(\), class_k, "
           r"growth=\(K, C\)\) \(order 2\)")
    with pytest.raises(RelativeDegreeError, match=msg):
        reg.law(K=1.0, C=1.0, alpha_max=2.0)
    with pytest.raises(RelativeDegreeError, match=msg):  # the class itself, and again (cached verdict)
        RegionLaw(reg, K=1.0, C=1.0, alpha_max=2.0)
    assert reg._relative_degree == (2, "structural")
    # a shaped region (theta) on the same system: refused too
    ell = region.Region(
        lambda x_a, x_h, axes: ((x_a[0] - x_h[0]) / axes[0]) ** 2 + ((x_a[1] - x_h[1]) / axes[1]) ** 2,
        di, center_dim=2, theta={"axes": 2}, constant=("axes",), name="di_ellipse",
    )
    with pytest.raises(RelativeDegreeError, match=r"di_ellipse.*relative degree 2"):
        ell.law(K=1.0, C=1.0, alpha_max=2.0)
    # the region's barrier under the other first-order rows: refused the same way
    from hcbf_qp.barrier import GrowthBarrier, ZeroingBarrier

    for row in (lambda bar: GrowthBarrier(bar, 1.0, 1.0), lambda bar: ZeroingBarrier(bar, 1.0)):
        with pytest.raises(RelativeDegreeError, match=r"di_circle_B.*relative degree 2.*HighOrderBarrier"):
            row(reg.as_barrier())
    # the fix the message names builds, with the order it names
    hb = HighOrderBarrier(reg.as_barrier(), 1.0, growth=(1.0, 1.0))
    assert hb.order == 2


def test_law_refuses_a_numerical_identity_and_accepts_a_pointwise_zero():
    from hcbf_qp.errors import RelativeDegreeError

    di = dynamics.double_integrator(2)
    # the velocity enters s only through cosh^2 - sinh^2 - 1 = 0, which simplify leaves alone
    reg = region.Region(
        lambda x_a, x_h: (ca.sumsqr(x_h - x_a[:2])
                          + (ca.cosh(x_a[2]) ** 2 - ca.sinh(x_a[2]) ** 2 - 1.0) * x_a[3]),
        di, center_dim=2, name="hidden_zero",
    )
    with pytest.raises(RelativeDegreeError,
                       match=r"hidden_zero.*identically \(numerical\).*relative degree 2"):
        reg.law(K=1.0, C=1.0, alpha_max=2.0)
    # L_g s of the unicycle's circle is zero at some states (heading across the radius), not
    # identically: the law is built and acts through the speed input
    law = UNI_CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0)
    assert UNI_CIRCLE._relative_degree == (1, "structural")
    res = law.step(x_a=[0.95, 0.0, 0.0], x_h=[0.0, 0.0], alpha=1.0, alpha_dot=0.0, xh_dot=[0, 0],
                   u_c=[1.0, 0.0])
    assert res.intervenes and res.u_b[0] < 0.0 and res.u_b[1] == 0.0
    CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0)
    assert CIRCLE._relative_degree == (1, "structural")


def test_law_input_validation():
    law = CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0)
    kw = dict(x_a=[0.0, 0.0], x_h=[0.5, 0.0], alpha=1.0, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[0.0, 0.0])
    with pytest.raises(OutOfRangeError, match=r"alpha=3.0: expected alpha <= alpha_max = 2.0"):
        law.step(**{**kw, "alpha": 3.0})
    with pytest.raises(OutOfRangeError, match=r"alpha=-1.0: expected a value >= 0"):
        law.step(**{**kw, "alpha": -1.0})
    with pytest.raises(ShapeError, match=r"x_h=\[0.5\]: expected a real vector of length 2"):
        law.step(**{**kw, "x_h": [0.5]})
    with pytest.raises(InvalidInputError, match=r"u_c=.*finite"):
        law.step(**{**kw, "u_c": [math.nan, 0.0]})
    with pytest.raises(OutOfRangeError, match=r"K=0.0"):
        CIRCLE.law(K=0.0, C=1.0, alpha_max=2.0)
    with pytest.raises(UnknownNameError, match=r"activation='bogus'"):
        CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0, activation="bogus")
    with pytest.raises(OutOfRangeError, match=r"sign_of_zero=True"):
        CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0, sign_of_zero=True)
    with pytest.raises(ShapeError, match=r"use_J=1"):
        CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0, use_J=1)


def test_region_definition_errors():
    si = dynamics.single_integrator(2)
    other = ca.SX.sym("wind")
    with pytest.raises(BarrierDefinitionError, match=r"depends on the state x_a"):
        region.Region(lambda x_a, x_h: ca.sumsqr(x_h), si)
    with pytest.raises(BarrierDefinitionError, match=r"free symbols wind"):
        region.Region(lambda x_a, x_h: ca.sumsqr(x_h - x_a) * other, si)
    with pytest.raises(BarrierDefinitionError, match=r"parameter name other than"):
        region.Region(lambda x_a, x_h, alpha: ca.sumsqr(x_h - x_a), si, theta={"alpha": 1})
    with pytest.raises(BarrierDefinitionError, match=r"shape \(1, 1\)"):
        region.Region(lambda x_a, x_h: x_h - x_a, si)
    with pytest.raises(BarrierDefinitionError, match=r"it raised TypeError"):
        region.Region(lambda x_a, x_h: ca.sumsqr(x_h - x_a), si, theta={"R": 1})
    with pytest.raises(UnknownNameError, match=r"constant='R'"):
        region.Region(lambda x_a, x_h: ca.sumsqr(x_h - x_a), si, constant=("R",))
    with pytest.raises(BarrierDefinitionError, match=r"position=\(0, 5\)"):
        region.circle(si, position=(0, 5))
    with pytest.raises(ShapeError, match=r"dynamics="):
        region.circle("single")


def test_compile_once(monkeypatch):
    law = ELLIPSE.law(K=1.0, C=1.0, alpha_max=3.0)
    th = {"axes": [1.0, 0.5], "phi": 0.3}
    thd = {"axes": [0.0, 0.1], "phi": -0.2}
    kw = dict(x_a=[0.2, 0.1], x_h=[0.0, 0.0], alpha=1.0, alpha_dot=-0.5, xh_dot=[0.3, 0.0], u_c=[1.0, 0.0])

    def forbidden(*a, **k):
        raise AssertionError("a CasADi graph or Function was built during evaluation")

    for name in ("Function", "jacobian", "gradient", "substitute"):
        monkeypatch.setattr(ca, name, forbidden)
    monkeypatch.setattr(ca.SX, "sym", forbidden)
    for _ in range(3):
        law.step(**kw, theta=th, theta_dot=thd)
        law.row(**kw, theta=th, theta_dot=thd)
        ELLIPSE.barrier(kw["x_a"], kw["x_h"], kw["alpha"], th)
        CIRCLE.law(K=1.0, C=1.0, alpha_max=2.0).step(**{**kw, "alpha": 1.0})

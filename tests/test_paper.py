"""The reference laws of hcbf_qp.paper against hand-derived values, finite differences,
an independent high-precision evaluation, the CBF identities and a closed loop."""

from __future__ import annotations

import math
import warnings

import mpmath
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hcbf_qp import paper
from hcbf_qp.errors import (
    HcbfError,
    InvalidInputError,
    NonFiniteInputError,
    NotACBFError,
    OutOfRangeError,
    ShapeError,
    UnknownNameError,
)

BASE = dict(
    x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=2.0, alpha_dot=0.0, xh_dot=[0.0, 0.0],
    u_c=[-1.0, 0.0], K=1.0, C=1.0, alpha_max=4.0,
)


def law(**kw):
    args = dict(BASE)
    args.update(kw)
    return paper.proposed_law(**args)


# ---------------------------------------------------------------------------
# worked examples (docs/paper-notes.md, derived by hand)
# ---------------------------------------------------------------------------


def test_worked_example_inside_active():
    # e = (1, 0), s = 1, l = 3, B = 1/9, dB/ds = s^2 (3l + 2s)/l^3 = 11/27
    r = law()
    assert r.inside and r.intervenes
    assert r.B == pytest.approx(1 / 9, rel=1e-15)
    assert r.LgB.tolist() == pytest.approx([-22 / 27, 0.0], rel=1e-15)
    assert r.I == pytest.approx(22 / 27, rel=1e-15)
    # Q = (alpha/alpha_max)(K B + C) = 1/2 * 10/9 = 5/9
    assert r.Q == pytest.approx(15 / 27, rel=1e-15)
    assert r.J == 0.0
    # u_b = -(I - Q)/|LgB|^2 LgB^T = (7/22, 0)
    assert r.u_b.tolist() == pytest.approx([7 / 22, 0.0], rel=1e-15)
    assert r.u_a.tolist() == pytest.approx([-15 / 22, 0.0], rel=1e-15)
    bv = paper.barrier([0.0, 0.0], [1.0, 0.0], 2.0)
    assert bv.dB_dalpha == pytest.approx(-8 / 27, rel=1e-15)
    assert bv.dB_dx_h.tolist() == pytest.approx([22 / 27, 0.0], rel=1e-15)


def test_worked_example_outside_active():
    # e = (3, 4), s = 25, alpha = 3 -> l = -16, B = s = 25, LgB = -2e = (-6, -8), |LgB|^2 = 100
    # I = LgB u_c + 2e x_h' = (6, 8).(x_h' - u_c) = (6, 8).(4.5, 6) = 75
    # Q = -(1/2)(25 + 3) = -14;  J = sqrt(75^2 + 100^2) = 125
    r = paper.proposed_law(
        x_a=[0.0, 0.0], x_h=[3.0, 4.0], alpha=3.0, alpha_dot=0.7, xh_dot=[1.0, 2.0],
        u_c=[-3.5, -4.0], K=1.0, C=3.0, alpha_max=6.0,
    )
    assert not r.inside and r.intervenes
    assert (r.B, r.I, r.Q, r.J) == pytest.approx((25.0, 75.0, -14.0, 125.0), rel=1e-15)
    assert r.u_b.tolist() == pytest.approx([12.84, 17.12], rel=1e-14)  # 214/100 * (6, 8)
    # B' = I + LgB u_b = 75 - 214 = -139 = Q - J < 0
    bdot = r.I + float(r.LgB @ r.u_b)
    assert bdot == pytest.approx(-139.0, rel=1e-14)


def test_worked_example_inside_inactive():
    r = law(u_c=[1.0, 0.0])  # F-AC moves toward x_h: I = -22/27 < Q
    assert r.inside and not r.intervenes
    assert r.u_b.tolist() == [0.0, 0.0]
    assert r.I == pytest.approx(-22 / 27, rel=1e-15)


def test_human_assist_worked_example():
    # I = LfB + LgB u_h + dB/dt = 0.5 + (2, 0).(1, 3) + 0.5 = 3;  Q = K B + C = 2*0.5 + 1 = 2
    r = paper.human_assist_law(LfB=0.5, LgB=[2.0, 0.0], dB_dt=0.5, B=0.5, u_h=[1.0, 3.0], K=2.0, C=1.0)
    assert r.intervenes and (r.I, r.Q) == (3.0, 2.0)
    assert r.u.tolist() == [-0.5, 0.0]  # -(3 - 2)/4 * (2, 0)
    # active: B' = I + LgB u = Q
    assert 3.0 + 2.0 * r.u[0] == 2.0
    r = paper.human_assist_law(LfB=0.0, LgB=[2.0, 0.0], dB_dt=0.0, B=0.5, u_h=[0.5, 3.0], K=2.0, C=1.0)
    assert not r.intervenes and r.u.tolist() == [0.0, 0.0]


def test_human_assist_not_a_cbf():
    with pytest.raises(NotACBFError, match="L_g B = 0"):
        paper.human_assist_law(LfB=5.0, LgB=[0.0, 0.0], dB_dt=0.0, B=0.5, u_h=[1.0, 1.0], K=1.0, C=1.0)


def test_rank_deficient_g_not_a_cbf():
    # g has a zero column space along e: L_g B = 0 while I > Q (the vehicle drifts outwards)
    with pytest.raises(NotACBFError, match="not a CBF"):
        paper.proposed_law(
            x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[5.0, 0.0],
            u_c=[0.0], K=1.0, C=0.1, alpha_max=2.0, g=[[0.0], [1.0]],
        )


# ---------------------------------------------------------------------------
# an independent high-precision evaluation of the printed equations
# ---------------------------------------------------------------------------


def mp_law(x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f=None, g=None, dps=800):
    """Eqs. 6-10 as printed (unscaled), in mpmath from the same float inputs."""
    with mpmath.workdps(dps):
        mpf = mpmath.mpf
        n = len(x_a)
        xa = [mpf(v) for v in x_a]
        xh = [mpf(v) for v in x_h]
        e = [h - a for h, a in zip(xh, xa)]
        s = sum(ek * ek for ek in e)
        al = mpf(alpha)
        l = al * al - s
        G = [[mpf(1) if r == c else mpf(0) for c in range(n)] for r in range(n)] if g is None else [
            [mpf(v) for v in row] for row in g
        ]
        m = len(G[0])
        fv = [mpf(0)] * n if f is None else [mpf(v) for v in f]
        if l > 0:
            B = s**3 / l**2
            dBds = 3 * s**2 / l**2 + 2 * s**3 / l**3
            dBda = -4 * al * s**3 / l**3
        else:
            B = s
            dBds = mpf(1)
            dBda = mpf(0)
        dBdxa = [-2 * dBds * ek for ek in e]
        dBdxh = [2 * dBds * ek for ek in e]
        LfB = sum(d * fk for d, fk in zip(dBdxa, fv))
        LgB = [sum(dBdxa[r] * G[r][c] for r in range(n)) for c in range(m)]
        I = LfB + sum(lg * mpf(u) for lg, u in zip(LgB, u_c)) + sum(d * mpf(v) for d, v in zip(dBdxh, xh_dot))
        sg = mpmath.sign(l)
        Q = sg * (al / mpf(alpha_max)) * (mpf(K) * B + mpf(C)) - dBda * mpf(alpha_dot)
        nrm2 = sum(v * v for v in LgB)
        J = max(mpf(0), -sg * mpmath.sqrt(I**2 + nrm2**2))
        if I > Q:
            ub = [-(I + J - Q) / nrm2 * v for v in LgB]
        else:
            ub = [mpf(0)] * m
        return [float(v) for v in ub], bool(I > Q), B


@pytest.mark.parametrize("rel_l", [1e-2, 1e-6, 1e-10, 1e-14])
@pytest.mark.parametrize("alpha_dot", [-0.8, 0.0, 0.5])
def test_near_boundary_matches_high_precision(rel_l, alpha_dot):
    rng = np.random.default_rng(int(rel_l * 1e16) % 2**32 + int(alpha_dot * 10))
    for _ in range(20):
        alpha = float(rng.uniform(0.3, 1.5))
        ang = rng.uniform(0, 2 * np.pi)
        rad = alpha * math.sqrt(1.0 - rel_l)
        x_h = [float(rng.normal()), float(rng.normal())]
        x_a = [x_h[0] - rad * math.cos(ang), x_h[1] - rad * math.sin(ang)]
        kw = dict(
            x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=alpha_dot, xh_dot=rng.normal(size=2).tolist(),
            u_c=rng.normal(size=2).tolist(), K=1.0, C=1.0, alpha_max=2.0,
        )
        r = paper.proposed_law(**kw)
        assert r.l > 0  # the construction puts the vehicle just inside
        ref, active, _ = mp_law(**kw)
        assert r.intervenes == active
        scale = max(1.0, float(np.max(np.abs(ref))))
        assert np.max(np.abs(r.u_b - ref)) <= 1e-12 * scale


@pytest.mark.parametrize("l_abs", [1e-20, 1e-60, 1e-100, 1e-150, 1e-200])
def test_tiny_l_reaches_finite_limit_without_warnings(l_abs):
    # geometry scaled down so that l = alpha^2 - s can be as small as 1e-200 in float64
    rng = np.random.default_rng(7)
    for _ in range(10):
        s_target = l_abs * 1e6
        alpha = math.sqrt(s_target + l_abs)
        ang = rng.uniform(0, 2 * np.pi)
        rad = math.sqrt(s_target)
        x_a = [-rad * math.cos(ang), -rad * math.sin(ang)]
        kw = dict(
            x_a=x_a, x_h=[0.0, 0.0], alpha=alpha, alpha_dot=float(rng.normal()) * 1e-3 * alpha,
            xh_dot=(rng.normal(size=2) * alpha).tolist(), u_c=(rng.normal(size=2) * alpha).tolist(),
            K=1.0, C=1.0, alpha_max=1.0,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with np.errstate(all="raise"):
                r = paper.proposed_law(**kw)
                _ = (r.B, r.I, r.Q, r.J, r.LgB, r.LgB_norm2, r.dB_dalpha, r.u_a)
        assert r.l > 0
        ref, active, B = mp_law(**kw)
        assert r.intervenes == active
        assert np.all(np.isfinite(r.u_b))
        for v in (r.B, r.I, r.Q, r.J):
            assert not math.isnan(v)
        scale = max(float(np.max(np.abs(ref))), alpha)
        assert np.max(np.abs(r.u_b - ref)) <= 1e-12 * scale
        if float(B) > 1.7e308:
            assert r.B == math.inf  # saturates, never NaN


def test_boundary_limit_value():
    # As l -> 0+, u_a's radial speed toward x_h tends to e_hat.x_h' - alpha' (the boundary follows).
    alpha, ad = 1.0, -0.6
    xhd = [0.4, -0.3]
    for rel_l in (1e-8, 1e-12, 1e-15):
        rad = alpha * math.sqrt(1 - rel_l)
        r = paper.proposed_law(
            x_a=[-rad, 0.0], x_h=[0.0, 0.0], alpha=alpha, alpha_dot=ad, xh_dot=xhd,
            u_c=[-1.0, 0.5], K=1.0, C=1.0, alpha_max=1.0,
        )
        radial = r.u_a[0]  # e_hat = (1, 0)
        assert radial == pytest.approx(xhd[0] - ad, abs=1e-6)


def test_at_centre_law_is_zero():
    for alpha in (0.0, 0.5):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = law(x_a=[0.3, -0.2], x_h=[0.3, -0.2], alpha=alpha, alpha_dot=-1.0, u_c=[5.0, -3.0])
        assert not r.intervenes
        assert r.u_b.tolist() == [0.0, 0.0]
        assert r.LgB.tolist() == [0.0, 0.0]
        assert math.isfinite(r.Q) and math.isfinite(r.I)


# ---------------------------------------------------------------------------
# finite-difference checks of every gradient
# ---------------------------------------------------------------------------


def _fd_grad(fun, x, h):
    x = np.asarray(x, dtype=float)
    g = np.zeros_like(x)
    for k in range(x.size):
        d = np.zeros_like(x)
        d[k] = h
        g[k] = (fun(x + d) - fun(x - d)) / (2 * h)
    return g


@pytest.mark.parametrize("where", ["inside", "outside"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_barrier_gradients_finite_differences(where, n):
    rng = np.random.default_rng(11 + n)
    for _ in range(50):
        x_h = rng.normal(size=n)
        direction = rng.normal(size=n)
        direction /= np.linalg.norm(direction)
        alpha = rng.uniform(0.5, 2.0)
        frac = rng.uniform(0.1, 0.85) if where == "inside" else rng.uniform(1.2, 3.0)
        x_a = x_h - frac * alpha * direction
        bv = paper.barrier(x_a, x_h, alpha)
        assert bv.inside == (where == "inside")
        h = 1e-6
        def B_of_xa(v):
            return paper.barrier(v, x_h, alpha).B
        def B_of_xh(v):
            return paper.barrier(x_a, v, alpha).B
        def B_of_alpha(v):
            return paper.barrier(x_a, x_h, float(v[0])).B
        np.testing.assert_allclose(bv.dB_dx_a, _fd_grad(B_of_xa, x_a, h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(bv.dB_dx_h, _fd_grad(B_of_xh, x_h, h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(bv.dB_dalpha, _fd_grad(B_of_alpha, [alpha], h)[0], rtol=1e-6, atol=1e-8)
        sfd = _fd_grad(lambda v: paper.barrier(x_h - np.sqrt(v[0]) * direction, x_h, alpha).B,
                       [bv.s], h * 1e-2)[0]
        assert bv.dB_ds == pytest.approx(sfd, rel=1e-5)


def test_law_gradients_match_barrier():
    """LgB, the x_h term and the alpha term of the law equal the barrier's gradients (f, g general)."""
    rng = np.random.default_rng(5)
    for _ in range(100):
        n, m = 3, 2
        x_h = rng.normal(size=n)
        x_a = x_h + rng.normal(size=n) * 0.4
        alpha = float(rng.uniform(0.2, 1.5))
        g = rng.normal(size=(n, m))
        f = rng.normal(size=n)
        u_c, xhd, ad = rng.normal(size=m), rng.normal(size=n), float(rng.normal())
        r = paper.proposed_law(x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=ad, xh_dot=xhd, u_c=u_c,
                               K=1.0, C=1.0, alpha_max=2.0, f=f, g=g)
        bv = paper.barrier(x_a, x_h, alpha)
        np.testing.assert_allclose(r.LgB, bv.dB_dx_a @ g, rtol=1e-12, atol=1e-300)
        I_ref = bv.dB_dx_a @ f + bv.dB_dx_a @ g @ u_c + bv.dB_dx_h @ xhd
        assert r.I == pytest.approx(I_ref, rel=1e-10, abs=1e-12 * (abs(bv.B) + 1))
        sg = np.sign(bv.l)
        Q_ref = sg * alpha / 2.0 * (bv.B + 1.0) - bv.dB_dalpha * ad
        assert r.Q == pytest.approx(Q_ref, rel=1e-10, abs=1e-12 * (abs(bv.B) + 1))
        ub_ref, active, _ = mp_law(x_a, x_h, alpha, ad, xhd, u_c, 1.0, 1.0, 2.0, f=f, g=g, dps=60)
        assert r.intervenes == active
        np.testing.assert_allclose(r.u_b, ub_ref, rtol=1e-11, atol=1e-12 * (1 + np.abs(ub_ref).max()))


# ---------------------------------------------------------------------------
# the identities of the law (hypothesis)
# ---------------------------------------------------------------------------

finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
vec2 = st.tuples(finite, finite).map(list)


@st.composite
def law_cases(draw):
    alpha_max = draw(st.floats(0.3, 3.0))
    alpha = draw(st.floats(0.0, 1.0)) * alpha_max
    x_h = draw(vec2)
    ang = draw(st.floats(0, 2 * math.pi))
    frac = draw(st.one_of(st.floats(0.0, 0.999), st.floats(1.001, 4.0), st.floats(0.99, 1.01)))
    rad = frac * max(alpha, 0.05)
    x_a = [x_h[0] - rad * math.cos(ang), x_h[1] - rad * math.sin(ang)]
    return dict(
        x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=draw(finite), xh_dot=draw(vec2), u_c=draw(vec2),
        K=draw(st.floats(0.01, 10.0)), C=draw(st.floats(0.01, 10.0)), alpha_max=alpha_max,
    )


def bdot(r, kw):
    """B' along the flow, eq. 11, from the barrier's gradients (independent of the law's internals)."""
    bv = paper.barrier(kw["x_a"], kw["x_h"], kw["alpha"])
    return (bv.dB_dx_a @ (np.asarray(kw["u_c"]) + r.u_b) + bv.dB_dx_h @ np.asarray(kw["xh_dot"])
            + bv.dB_dalpha * kw["alpha_dot"]), bv


@settings(max_examples=3000)
@given(law_cases())
def test_identities(kw):
    r = paper.proposed_law(**kw)
    assert np.all(np.isfinite(r.u_b))
    Bd, bv = bdot(r, kw)
    a = kw["alpha"] / kw["alpha_max"]
    target = np.sign(bv.l) * a * (kw["K"] * bv.B + kw["C"])
    # the scale of the terms that cancel in B', for the rounding tolerance
    scale = (abs(bv.B) + 1.0) * (1 + a * kw["K"]) + np.abs(bv.dB_dx_a).sum() * (
        np.abs(kw["u_c"]).sum() + np.abs(r.u_b).sum() + np.abs(kw["xh_dot"]).sum()
    ) + abs(bv.dB_dalpha * kw["alpha_dot"])
    tol = 1e-11 * scale
    if not r.intervenes:
        assert r.u_b.tolist() == [0.0, 0.0]
        assert Bd <= target + tol
    elif r.inside:
        assert Bd == pytest.approx(target, abs=tol)
    elif r.l < 0.0:
        # eq. 13: B' = -(alpha/alpha_max)(K B + C) - J < 0 (both terms may underflow to 0)
        assert r.Q - r.J < 0.0 or (abs(r.Q) < 1e-300 and r.J < 1e-300)
        assert Bd == pytest.approx(r.Q - r.J, abs=tol)
        assert Bd < tol
    else:  # exactly on the boundary, sign(0) = 0: Q = J = 0 and the law holds B' = 0
        assert Bd == pytest.approx(0.0, abs=tol)


@settings(max_examples=1000)
@given(law_cases())
def test_result_quantities_consistent(kw):
    r = paper.proposed_law(**kw)
    assert r.intervenes == (r.i > r.q)
    # the reported unscaled values are the scaled ones times dB/ds
    if math.isfinite(r.scale) and r.scale > 0 and math.isfinite(r.q):
        assert r.I == pytest.approx(r.scale * r.i, rel=1e-15)
        assert r.Q == pytest.approx(r.scale * r.q, rel=1e-15)
    if not r.inside:
        assert r.J >= 0.0 and r.scale == 1.0
    else:
        assert r.J == 0.0


@settings(max_examples=500)
@given(law_cases())
def test_switches(kw):
    base = paper.proposed_law(**kw)
    off = paper.proposed_law(**kw, activation="offset")
    noj = paper.proposed_law(**kw, use_J=False)
    if base.inside:  # the switches only matter outside
        np.testing.assert_array_equal(base.u_b, off.u_b)
        np.testing.assert_array_equal(base.u_b, noj.u_b)
    else:
        assert off.intervenes >= base.intervenes  # offset switches on whenever as-printed does
        if base.intervenes:
            np.testing.assert_array_equal(base.u_b, off.u_b)
        if noj.intervenes:  # without J, active outside: B' = Q exactly (the human-assist shape)
            Bd, _ = bdot(noj, kw)
            assert Bd == pytest.approx(noj.Q, abs=1e-9 * (abs(noj.Q) + abs(noj.I) + 1))


def test_sign_of_zero_switch_at_boundary():
    # exactly on the boundary (l = 0): sign(0) = 0 holds the vehicle; -1 treats it as outside
    kw = dict(x_a=[0.0, 0.0], x_h=[0.6, 0.8], alpha=1.0, alpha_dot=0.0, xh_dot=[0.0, 0.0],
              u_c=[-1.0, 0.0], K=1.0, C=1.0, alpha_max=1.0)
    r0 = paper.proposed_law(**kw)
    assert r0.l == 0.0 and r0.Q == 0.0 and r0.J == 0.0 and r0.intervenes
    # B' = I - (I - 0) = 0: the radial velocity vanishes
    assert float(np.dot(r0.u_a, [0.6, 0.8])) == pytest.approx(0.0, abs=1e-15)
    r1 = paper.proposed_law(**kw, sign_of_zero=-1)
    assert r1.Q == pytest.approx(-2.0) and r1.J > 0
    assert float(np.dot(r1.u_a, [0.6, 0.8])) > 0  # converging to x_h
    with pytest.raises(OutOfRangeError, match="sign_of_zero"):
        paper.proposed_law(**kw, sign_of_zero=1)


# ---------------------------------------------------------------------------
# batched equals scalar
# ---------------------------------------------------------------------------


def _random_batch(rng, N, n=2, m=None, with_fg=False):
    x_h = rng.normal(size=(N, n))
    alpha = rng.uniform(0.0, 1.5, size=N)
    dirs = rng.normal(size=(N, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    frac = np.concatenate([rng.uniform(0, 2, N - N // 4), 1 - 10.0 ** rng.uniform(-15, -2, N // 4)])
    x_a = x_h - (frac * np.maximum(alpha, 0.01))[:, None] * dirs
    x_a[::17] = x_h[::17]  # some at the centre
    kw = dict(x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=rng.normal(size=N), xh_dot=rng.normal(size=(N, n)),
              u_c=rng.normal(size=(N, m or n)), K=rng.uniform(0.1, 5, N), C=rng.uniform(0.1, 5, N),
              alpha_max=1.5)
    if with_fg:
        kw["f"] = rng.normal(size=(N, n))
        kw["g"] = rng.normal(size=(N, n, m or n))
    return kw


@pytest.mark.parametrize("variant", ["2d", "3d", "fg", "offset", "noJ", "sign-1"])
def test_batch_equals_scalar_bitwise(variant):
    rng = np.random.default_rng(3)
    N = 3000
    extra = {}
    if variant == "3d":
        kw = _random_batch(rng, N, n=3)
    elif variant == "fg":
        kw = _random_batch(rng, N, n=3, m=2, with_fg=True)
    else:
        kw = _random_batch(rng, N)
        extra = {"offset": dict(activation="offset"), "noJ": dict(use_J=False),
                 "sign-1": dict(sign_of_zero=-1)}.get(variant, {})
    b = paper.proposed_law_batch(**kw, **extra)
    for k in range(N):
        one = {key: (v[k] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == N else v)
               for key, v in kw.items()}
        r = paper.proposed_law(**one, **extra)
        assert np.array_equal(r.u_b, b.u_b[k]), k
        assert r.intervenes == b.intervenes[k]
        for name in ("s", "l", "scale", "i", "q", "j"):
            assert getattr(r, name) == getattr(b, name)[k] or (
                math.isnan(getattr(r, name)) and math.isnan(getattr(b, name)[k])
            ), (k, name)
        for name in ("B", "I", "Q", "J"):
            assert getattr(r, name) == pytest.approx(getattr(b, name)[k], rel=1e-15, abs=0), (k, name)
        np.testing.assert_array_equal(r.u_a, b.u_a[k])


def test_batch_barrier_equals_scalar():
    rng = np.random.default_rng(4)
    kw = _random_batch(rng, 500)
    bb = paper.barrier_batch(kw["x_a"], kw["x_h"], kw["alpha"])
    for k in range(500):
        bv = paper.barrier(kw["x_a"][k], kw["x_h"][k], kw["alpha"][k])
        assert bv.B == bb.B[k] and bv.l == bb.l[k] and bv.dB_dalpha == bb.dB_dalpha[k]
        np.testing.assert_array_equal(bv.dB_dx_a, bb.dB_dx_a[k])
        np.testing.assert_array_equal(bv.dB_dx_h, bb.dB_dx_h[k])


def test_fast_path_equals_general_path():
    """Float lists take the 2-D fast path; int lists and numpy scalars the validating one."""
    rng = np.random.default_rng(9)
    kw = _random_batch(rng, 400)
    for k in range(400):
        one = {key: (v[k] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == 400 else v)
               for key, v in kw.items()}
        fast = paper.proposed_law(**{key: (v.tolist() if isinstance(v, np.ndarray) else float(v))
                                     for key, v in one.items()})
        general = paper.proposed_law(**{key: (np.float64(v) if np.ndim(v) == 0 else v)
                                        for key, v in one.items()}, f=[0.0, 0.0])
        np.testing.assert_array_equal(fast.u_b, general.u_b)
        assert (fast.i, fast.q, fast.j, fast.scale) == (general.i, general.q, general.j, general.scale)


# ---------------------------------------------------------------------------
# closed loop
# ---------------------------------------------------------------------------

DT = 0.002  # the paper's control step (s)
# The sampled-data margin, stated in docs/paper-notes.md and measured with
# benchmarks/closed_loop_margin.py (40 seeded episodes): a vehicle that starts inside leaves
# the region by less than one control step of travel, dt (|u_a| + |x_h'| + |beta'|) (worst
# measured: 0.98 of it, 7.5 mm), and by at most 0.1 mm while beta >= 1 cm (worst measured
# 9.7e-5 m). The excursions come from regions smaller than one step of motion.
MARGIN_STEPS = 1.0
MARGIN_WIDE = 2e-4  # m, while beta >= 1 cm


def _episode(seed, steps=4000, v_max=2.0, rule="derived"):
    """Random F-AC input, joystick motion and gripper commands every 0.5 s; 8 s at 2 ms."""
    rng = np.random.default_rng(seed)
    x_h = rng.normal(size=2)
    alpha_max = 1.0
    alpha_cmd = 0.8
    beta = 0.8
    x_a = x_h + rng.uniform(0, 0.7) * beta * np.array([1.0, 0.0])
    rows = []
    u_c = xhd = None
    for k in range(steps):
        if k % 250 == 0:
            u_c = rng.uniform(-2, 2, size=2)
            xhd = rng.uniform(-1, 1, size=2)
            alpha_cmd = float(rng.choice([0.0, 0.05, 0.3, 0.8, 1.0]))
        beta_dot = paper.limited_beta_rate(alpha_cmd, beta, 0.05, x_a, x_h, xhd, v_max=v_max, rule=rule)
        r = paper.proposed_law(x_a=x_a.tolist(), x_h=x_h.tolist(), alpha=beta, alpha_dot=beta_dot,
                               xh_dot=xhd.tolist(), u_c=u_c.tolist(), K=1.0, C=1.0, alpha_max=alpha_max)
        was_inside = r.inside
        travel = DT * (float(np.linalg.norm(r.u_a)) + float(np.linalg.norm(xhd)) + abs(beta_dot))
        x_a = x_a + DT * r.u_a
        x_h = x_h + DT * xhd
        beta = min(alpha_max, max(0.0, beta + DT * beta_dot))
        if was_inside and beta > 0:
            rows.append((float(np.linalg.norm(x_h - x_a)) - beta, beta, travel))
    return np.array(rows)


def test_closed_loop_stays_inside_within_margin():
    data = np.concatenate([_episode(seed) for seed in range(12)])
    excursion, beta, travel = data.T
    assert len(data) > 10_000
    assert np.all(excursion < MARGIN_STEPS * travel)
    assert excursion[beta >= 0.01].max() <= MARGIN_WIDE
    # the region did shrink to (near) zero in these episodes, so the test exercised that case
    assert beta.min() < 1e-3


# ---------------------------------------------------------------------------
# simulation-side pieces
# ---------------------------------------------------------------------------


def test_beta_rate():
    assert paper.beta_rate(0.2, 1.0, 0.1) == pytest.approx(-8.0)
    with pytest.raises(OutOfRangeError, match="eps"):
        paper.beta_rate(0.2, 1.0, 0.0)


def test_contraction_limit_derived_geometry():
    # centre moving straight away from the vehicle at 0.5 m/s: only 1.5 m/s of contraction is safe
    assert paper.contraction_limit([0, 0], [1, 0], [0.5, 0]) == pytest.approx(1.5)
    # moving toward the vehicle: 2.5 m/s; sideways: 2 m/s
    assert paper.contraction_limit([0, 0], [1, 0], [-0.5, 0]) == pytest.approx(2.5)
    assert paper.contraction_limit([0, 0], [1, 0], [0, 0.5]) == pytest.approx(2.0)
    # at the centre the worst direction is assumed
    assert paper.contraction_limit([1, 1], [1, 1], [0.3, 0.4]) == pytest.approx(1.5)


def test_contraction_limit_as_printed_depends_on_origin():
    x_a, x_h, xhd = np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.5, 0.0])
    shift = np.array([-5.0, 0.0])
    printed = [paper.contraction_limit(x_a + d, x_h + d, xhd, rule="as_printed") for d in (0 * shift, shift)]
    derived = [paper.contraction_limit(x_a + d, x_h + d, xhd) for d in (0 * shift, shift)]
    assert printed == pytest.approx([2.5, 1.5])  # the same geometry, two answers
    assert derived == pytest.approx([1.5, 1.5])


def _speed_limited_episode(rule):
    """Centre runs away from a speed-limited vehicle while the gripper closes fast."""
    x_a, x_h = np.array([0.0, 0.0]), np.array([0.5, 0.0])
    xhd = np.array([1.0, 0.0])
    beta, v_max = 0.6, 2.0
    worst = -np.inf
    for _ in range(300):
        beta_dot = paper.limited_beta_rate(0.0, beta, 0.02, x_a, x_h, xhd, v_max=v_max, rule=rule)
        r = paper.proposed_law(x_a=x_a.tolist(), x_h=x_h.tolist(), alpha=beta, alpha_dot=beta_dot,
                               xh_dot=xhd.tolist(), u_c=[0.0, 0.0], K=1.0, C=1.0, alpha_max=1.0)
        u = r.u_a
        sp = float(np.linalg.norm(u))
        if sp > v_max:
            u = u * (v_max / sp)
        x_a = x_a + DT * u
        x_h = x_h + DT * xhd
        beta = max(0.0, beta + DT * beta_dot)
        if beta > 1e-3:
            worst = max(worst, float(np.linalg.norm(x_h - x_a)) - beta)
    return worst


def test_as_printed_limit_lets_a_speed_limited_vehicle_out():
    # derived: the contraction never outruns a 2 m/s vehicle, it stays within one step of travel
    assert _speed_limited_episode("derived") <= 2.0 * 2.0 * DT
    # as printed: the origin-dependent condition allows 2 + |x_h'| = 3 m/s here; the vehicle falls out
    assert _speed_limited_episode("as_printed") > 0.05


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kw", "err", "msg"),
    [
        (dict(alpha=-0.1), OutOfRangeError, r"alpha=-0\.1: expected a value >= 0"),
        (dict(alpha=5.0), OutOfRangeError, r"alpha=5\.0: expected alpha <= alpha_max = 4\.0"),
        (dict(alpha_max=0.0, alpha=0.0), OutOfRangeError, r"alpha_max=0\.0: expected a value > 0"),
        (dict(K=0.0), OutOfRangeError, r"K=0\.0: expected a value > 0"),
        (dict(K=-1.0), OutOfRangeError, r"K=-1\.0"),
        (dict(C=0.0), OutOfRangeError, r"C=0\.0: expected a value > 0"),
        (dict(alpha=math.nan), NonFiniteInputError, r"alpha=nan: expected a finite real number"),
        (dict(alpha_dot=math.inf), NonFiniteInputError, r"alpha_dot=inf"),
        (dict(x_a=[math.nan, 0.0]), NonFiniteInputError, r"x_a=\[nan, 0\.0\]: expected finite"),
        (dict(x_h=np.array([0.0, math.inf])), NonFiniteInputError, r"x_h=.*expected finite"),
        (dict(u_c=[0.0, -math.inf]), NonFiniteInputError, r"u_c="),
        (dict(xh_dot=[0.0, math.nan]), NonFiniteInputError, r"xh_dot="),
        (dict(x_h=[1.0, 0.0, 0.0]), ShapeError, r"x_h=.*expected a real vector of length 2"),
        (dict(u_c=[1.0]), ShapeError, r"u_c=.*length 2"),
        (dict(x_a=np.zeros((2, 1))), ShapeError, r"x_a=.*1-D real vector"),
        (dict(x_a=[True, False]), ShapeError, r"x_a="),
        (dict(x_a=[True, 0.0]), ShapeError, r"x_a=\[True, 0\.0\]: expected a 1-D real vector \(a bool"),
        (dict(x_a="ab"), ShapeError, r"x_a='ab'"),
        (dict(alpha=True), ShapeError, r"alpha=True: expected a real number, not a bool"),
        (dict(alpha="1"), ShapeError, r"alpha='1'"),
        (dict(K=[1.0]), ShapeError, r"K=\[1\.0\]"),
        (dict(x_a=np.array([1 + 1j, 0])), ShapeError, r"x_a="),
        (dict(activation="sometimes"), UnknownNameError, r"activation='sometimes': expected one of"),
        (dict(g=np.eye(3)), ShapeError, r"g=.*expected a real array of shape \(2, m\) \(got shape"),
        (dict(f=[0.0]), ShapeError, r"f=.*length 2"),
    ],
)
def test_bad_input_is_typed_and_named(kw, err, msg):
    with pytest.raises(err, match=msg) as info:
        law(**kw)
    assert isinstance(info.value, InvalidInputError)
    assert isinstance(info.value, ValueError) and isinstance(info.value, HcbfError)


def test_bad_input_batch():
    rng = np.random.default_rng(0)
    kw = _random_batch(rng, 10)
    kw["x_a"][3, 1] = math.nan
    with pytest.raises(NonFiniteInputError, match="x_a"):
        paper.proposed_law_batch(**kw)
    kw = _random_batch(rng, 10)
    with pytest.raises(ShapeError, match="x_h"):
        paper.proposed_law_batch(**{**kw, "x_h": np.zeros((9, 2))})
    with pytest.raises(OutOfRangeError, match=r"alpha.*state"):
        paper.proposed_law_batch(**{**kw, "alpha": np.full(10, 2.0)})
    with pytest.raises(OutOfRangeError, match="K"):
        paper.proposed_law_batch(**{**kw, "K": -np.ones(10)})


def test_huge_coordinates_raise_not_nan():
    from hcbf_qp.errors import NumericalRangeError

    with pytest.raises(NumericalRangeError, match="not representable"):
        law(x_a=[1e200, 0.0], x_h=[-1e200, 0.0])


def test_limited_beta_rate_fast_path_equals_general():
    rng = np.random.default_rng(21)
    for _ in range(500):
        x_a, x_h, xhd = (rng.normal(size=2) for _ in range(3))
        if rng.random() < 0.1:
            x_h = x_a.copy()
        alpha, beta, eps = float(rng.uniform(0, 1)), float(rng.uniform(0, 1)), float(rng.uniform(0.01, 0.2))
        fast = paper.limited_beta_rate(alpha, beta, eps, x_a.tolist(), x_h.tolist(), xhd.tolist(), v_max=2.0)
        general = paper.limited_beta_rate(np.float64(alpha), beta, eps, x_a, x_h, xhd, v_max=2)
        assert fast == general
        c = max(paper.contraction_limit(x_a, x_h, xhd), 0.0)
        assert fast == max(paper.beta_rate(alpha, beta, eps), -c)
    with pytest.raises(NonFiniteInputError, match="x_a"):
        paper.limited_beta_rate(0.5, 0.5, 0.1, [math.nan, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(OutOfRangeError, match="eps"):
        paper.limited_beta_rate(0.5, 0.5, 0.0, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


# ---------------------------------------------------------------------------
# extreme magnitudes (issue 10, item 7): the law's true value, exactly, or a typed error
# ---------------------------------------------------------------------------


def mp_terms(x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, dps=50):
    """Eqs. 6-10 as printed (2-D single integrator) in mpmath, unbounded exponent: an
    independent reference for the unscaled B, I, Q, J and u_b (returned as mpf / floats)."""
    with mpmath.workdps(dps):
        mpf = mpmath.mpf
        e = [mpf(h) - mpf(a) for h, a in zip(x_h, x_a)]
        s = sum(ek * ek for ek in e)
        al = mpf(alpha)
        l = al * al - s
        if l > 0:
            B, dBds, dBda = s**3 / l**2, 3 * s**2 / l**2 + 2 * s**3 / l**3, -4 * al * s**3 / l**3
        else:
            B, dBds, dBda = s, mpf(1), mpf(0)
        LgB = [-2 * dBds * ek for ek in e]  # g = I
        I = sum(lg * mpf(u) for lg, u in zip(LgB, u_c))
        I += sum(2 * dBds * ek * mpf(v) for ek, v in zip(e, xh_dot))
        sg = mpmath.sign(l)
        Q = sg * (al / mpf(alpha_max)) * (mpf(K) * B + mpf(C)) - dBda * mpf(alpha_dot)
        nrm2 = sum(v * v for v in LgB)
        J = max(mpf(0), -sg * mpmath.sqrt(I**2 + nrm2**2))
        ub = [-(I + J - Q) / nrm2 * v for v in LgB] if I > Q else [mpf(0), mpf(0)]
        return dict(B=B, I=I, Q=Q, J=J, l=l, active=bool(I > Q), u_b=[float(v) for v in ub])


def _close(got, ref, rel=1e-12):
    ref = float(ref)  # rounds correctly, to 0 or inf beyond float64
    return got == ref or abs(got - ref) <= rel * abs(ref)


EXTREMES = [
    # issue 10's reproducers: alpha^2 overflows (l = inf, r = s/l underflows to 0); Q is 1
    dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1e300, alpha_max=1e300, u_c=[-1.0, 0.0]),
    # s underflows, D underflows: Q = alpha / alpha_max (K B + C) = 1e-100
    dict(x_a=[0.0, 0.0], x_h=[1e-200, 0.0], alpha=1e-100, alpha_max=1.0, u_c=[-1.0, 0.0]),
    # l overflows yet the law must act: I = D i = 6e60 > Q (a float-only shortcut says inactive)
    dict(x_a=[0.0, 0.0], x_h=[1e100, 0.0], alpha=1e160, alpha_max=1e160, xh_dot=[1e200, 0.0], u_c=[0.0, 0.0]),
    # r = s/l = 1e-160 (D subnormal) with a large rate
    dict(x_a=[0.0, 0.0], x_h=[1e-30, 0.0], alpha=1e50, alpha_max=1e50, xh_dot=[1e290, 0.0], u_c=[0.0, 0.0]),
    # alpha / alpha_max underflows to 0 at a tie I = 0: Q = -2e-330 < I, so the law acts (u_b = 2e)
    dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1e-320, alpha_max=1e10, u_c=[0.0, 0.0]),
    # at the centre, alpha^2 = 1e-400 underflows to l = 0: still inside, Q = alpha/alpha_max C
    dict(x_a=[0.0, 0.0], x_h=[0.0, 0.0], alpha=1e-200, alpha_max=1.0, u_c=[0.0, 0.0]),
    # outside, (w.w)^2 underflows: J = |L_g B|^2 = 4e-198 dominates Q = -1e-200 in u_b
    dict(x_a=[0.0, 0.0], x_h=[1e-99, 0.0], alpha=1e-100, alpha_max=1e100, u_c=[0.0, 0.0]),
]


@pytest.mark.parametrize("case", range(len(EXTREMES)))
def test_extreme_magnitudes_match_high_precision(case):
    kw = {**dict(alpha_dot=0.0, xh_dot=[0.0, 0.0], K=1.0, C=1.0), **EXTREMES[case]}
    ref = mp_terms(**kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = paper.proposed_law(**kw)
        general = paper.proposed_law(**{**kw, "K": 1, "C": 1})  # int gains: the validating path
        batch = {k: (np.array([v]) if isinstance(v, list) and k == "x_a" else v) for k, v in kw.items()}
        b = paper.proposed_law_batch(**batch)
    assert r.intervenes == ref["active"] == bool(b.intervenes[0]) == general.intervenes
    scale = max(1.0, max(abs(v) for v in ref["u_b"]))
    assert np.max(np.abs(r.u_b - ref["u_b"])) <= 1e-12 * scale
    for got, want in zip(r.u_b, ref["u_b"]):  # relative too: these corrections may be tiny
        assert _close(got, want), (got, want)
    assert r.inside == (mp_terms(**kw)["l"] > 0)
    np.testing.assert_array_equal(b.u_b[0], r.u_b)
    np.testing.assert_array_equal(general.u_b, r.u_b)
    for name in ("B", "I", "Q", "J"):
        got = getattr(r, name)
        assert not math.isnan(got)
        assert _close(got, ref[name]), (name, got, ref[name])
        assert getattr(b, name)[0] == got, name  # the batch reports the same exact values
    for name in ("s", "l", "scale", "i", "q", "j"):
        assert getattr(b, name)[0] == getattr(r, name), name


def test_issue_reproducers_exact_values():
    """The three numbers of issue 10 item 7, by hand."""
    r = law(alpha=1e300, alpha_max=1e300)
    assert not r.intervenes and r.u_b.tolist() == [0.0, 0.0] and r.Q == 1.0  # a (K B + C), B ~ 1e-1200
    b = paper.proposed_law_batch(**{**BASE, "x_a": np.zeros((1, 2)), "alpha": 1e300, "alpha_max": 1e300})
    assert not math.isnan(b.q[0]) and b.Q[0] == 1.0 and not b.intervenes[0]
    r = law(x_h=[1e-200, 0.0], alpha=1e-100, alpha_max=1.0)
    assert r.Q == pytest.approx(1e-100, rel=1e-15)
    b = paper.proposed_law_batch(**{**BASE, "x_a": np.zeros((1, 2)), "x_h": [1e-200, 0.0], "alpha": 1e-100,
                                    "alpha_max": 1.0})
    assert b.Q[0] == pytest.approx(1e-100, rel=1e-15)


def test_extreme_rows_in_a_batch_equal_the_scalar_law():
    """Extended-range states mixed into an ordinary batch: each row equals the scalar law."""
    rng = np.random.default_rng(10)
    kw = _random_batch(rng, 96)
    for k, ex in enumerate(EXTREMES):
        j = 5 + 11 * k
        kw["x_a"][j], kw["x_h"][j] = ex["x_a"], ex["x_h"]
        kw["u_c"][j] = ex["u_c"]
        kw["xh_dot"][j] = ex.get("xh_dot", [0.0, 0.0])
        kw["alpha"][j] = ex["alpha"]
    kw["alpha_max"] = np.full(96, 1.5)
    for k, ex in enumerate(EXTREMES):
        kw["alpha_max"][5 + 11 * k] = ex["alpha_max"]
    b = paper.proposed_law_batch(**kw)
    for k in range(96):
        one = {key: (v[k] if isinstance(v, np.ndarray) and v.ndim >= 1 else v) for key, v in kw.items()}
        r = paper.proposed_law(**one)
        np.testing.assert_array_equal(r.u_b, b.u_b[k])
        assert r.intervenes == b.intervenes[k]
        for name in ("Q", "I", "B", "J"):
            assert getattr(r, name) == pytest.approx(getattr(b, name)[k], rel=1e-15, abs=0), (k, name)


def test_closed_form_shield_refuses_overflowing_radius_with_a_typed_error():
    from hcbf_qp.errors import NumericalRangeError
    from hcbf_qp.region import circle
    from hcbf_qp.shield import Shield

    sh = Shield(circle().law(K=1.0, C=1.0, alpha_max=1e300), backend="closed_form")
    with pytest.raises(NumericalRangeError, match="rescale"):  # was ZeroDivisionError
        sh.step([0.0, 0.0], [-1.0, 0.0], {"x_h": [1.0, 0.0], "alpha": 1e300},
                {"x_h": [0.0, 0.0], "alpha": 0.0})


# ---------------------------------------------------------------------------
# validation gaps (issue 10, item 9)
# ---------------------------------------------------------------------------


def test_beta_rate_overflow_is_typed():
    from hcbf_qp.errors import NumericalRangeError

    with pytest.raises(NumericalRangeError, match="eps"):
        paper.beta_rate(1, 0.5, 1e-320)  # was inf
    with pytest.raises(NumericalRangeError, match="eps"):
        paper.limited_beta_rate(1.0, 0.5, 1e-320, [0.0, 0.0], [1.0, 0.0], [0.0, 0.0])
    assert paper.beta_rate(1, 0.5, 1e-300) == pytest.approx(5e299, rel=1e-15)


def test_human_assist_tiny_but_nonzero_LgB_is_solved():
    # I = 1e-200 * 1e201 = 10 > Q = 2;  u = -(I - Q) / |LgB|^2 LgB = -8e200 e_1 (was "L_g B = 0")
    r = paper.human_assist_law(LfB=0.0, LgB=[1e-200, 0.0], dB_dt=0.0, B=1.0, u_h=[1e201, 0.0], K=1.0, C=1.0)
    assert r.intervenes and r.u[0] == pytest.approx(-8e200, rel=1e-15) and r.u[1] == 0.0
    assert r.I + 1e-200 * r.u[0] == pytest.approx(r.Q, rel=1e-14)  # B' = Q: the CBF condition is tight
    with pytest.raises(NotACBFError):
        paper.human_assist_law(LfB=5.0, LgB=[0.0, -0.0], dB_dt=0.0, B=0.5, u_h=[1.0, 1.0], K=1.0, C=1.0)


def _log_uniform(lo, hi):
    return st.floats(lo, hi).map(lambda e: 10.0**e)


@st.composite
def extreme_law_args(draw):
    alpha_max = draw(_log_uniform(-150, 300))
    alpha = alpha_max * draw(st.sampled_from([1.0, 0.5, 1e-3, 1e-100, 1e-200]))
    scale = alpha * draw(_log_uniform(-170, 3))  # the distance |x_h - x_a| relative to alpha
    ang = draw(st.floats(0, 6.283))
    v = draw(_log_uniform(-200, 200))
    return dict(
        x_a=[0.0, 0.0], x_h=[scale * math.cos(ang), scale * math.sin(ang)], alpha=alpha,
        alpha_dot=draw(st.floats(-1, 1)) * alpha, alpha_max=alpha_max,
        xh_dot=[v * draw(st.floats(-1, 1)), v * draw(st.floats(-1, 1))],
        u_c=[v * draw(st.floats(-1, 1)), v * draw(st.floats(-1, 1))],
        K=draw(_log_uniform(-3, 3)), C=draw(_log_uniform(-3, 3)),
    )


@settings(max_examples=400, deadline=None)
@given(extreme_law_args())
def test_extreme_magnitudes_against_mpmath(kw):
    """Any magnitude: the exact answer (mpmath, 50 digits) or a typed error, never NaN."""
    from hcbf_qp.errors import NumericalRangeError

    try:
        r = paper.proposed_law(**kw)
    except NumericalRangeError:
        return  # a value the law needs is not representable (e.g. u_b itself)
    ref = mp_terms(**kw)
    # the sign of l and the switch I > Q at a tie within float64's rounding of the inputs' sums
    # (not of their magnitudes) are decided by that rounding, as everywhere else
    s_ref = sum(mpmath.mpf(h) ** 2 for h in kw["x_h"])
    assume(abs(mpmath.mpf(kw["alpha"]) ** 2 - s_ref) > 1e-13 * s_ref)
    assume(abs(ref["I"] - ref["Q"]) > 1e-12 * (abs(ref["I"]) + abs(ref["Q"])) or ref["I"] == ref["Q"])
    batch = paper.proposed_law_batch(**{**kw, "x_a": np.zeros((1, 2))})
    np.testing.assert_array_equal(batch.u_b[0], r.u_b)
    assert r.intervenes == ref["active"] == bool(batch.intervenes[0])
    scale = max(1.0, max(abs(v) for v in ref["u_b"]))
    assert np.max(np.abs(r.u_b - ref["u_b"])) <= 1e-12 * scale
    for name in ("B", "I", "Q", "J"):
        got = getattr(r, name)
        assert not math.isnan(got)
        assert getattr(batch, name)[0] == got or getattr(batch, name)[0] == pytest.approx(got, rel=1e-15)
        ref_v = float(ref[name])
        if abs(ref_v) > 1e-290 and math.isfinite(ref_v):  # away from float64's edges
            # B, I, Q, J carry 1/l^k: float64's l = alpha^2 - s has relative error eps (s + a^2)/|l|
            l_ref = mpmath.mpf(kw["alpha"]) ** 2 - s_ref
            cond = float((s_ref + mpmath.mpf(kw["alpha"]) ** 2) / abs(l_ref))
            assert _close(got, ref_v, rel=1e-12 + 32 * 2.2e-16 * cond), (name, got, ref_v)

"""Property tests over every route and every formulation (issue 7): for any finite valid input the
output is finite (or a typed error says why not), routes agree to their tolerances, and the law's
identities hold. CI runs thousands of cases here; ``-m nightly`` (or HYPOTHESIS_PROFILE=nightly)
runs the heavy sweeps.

Counted across the suite, CI draws well over 10 000 hypothesis cases (test_paper: 4 500,
test_region: 2 500, this file: about 5 000, test_shield, test_solvers, test_qp: about 1 000).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hcbf_qp import paper
from hcbf_qp.errors import HcbfError
from hcbf_qp.formulation import Context, builtin_formulations, make_formulation
from hcbf_qp.qp import Status
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield

FORMS = builtin_formulations()

# magnitudes from the sub-millimetre to the absurd: finite either way
mag = st.one_of(
    st.floats(-10.0, 10.0),
    st.floats(-1e-6, 1e-6),
    st.floats(-1e8, 1e8),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e150, -1e150, 1e300]),
).filter(math.isfinite)


@st.composite
def adversarial_law_args(draw):
    alpha_max = draw(st.floats(1e-6, 1e6))
    alpha = draw(st.floats(0.0, 1.0)) * alpha_max
    return dict(
        x_a=[draw(mag), draw(mag)], x_h=[draw(mag), draw(mag)], alpha=alpha, alpha_dot=draw(mag),
        xh_dot=[draw(mag), draw(mag)], u_c=[draw(mag), draw(mag)],
        K=draw(st.floats(1e-6, 1e6)), C=draw(st.floats(1e-6, 1e6)), alpha_max=alpha_max,
    )


def _finite_or_typed(fn, *args, **kw):
    """Run ``fn``: a finite result, or one of our typed errors; never NaN, a warning or another error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            try:
                return fn(*args, **kw), None
            except HcbfError as exc:
                return None, exc


@settings(max_examples=3000, deadline=None)
@given(adversarial_law_args())
def test_reference_law_never_returns_nan(kw):
    r, err = _finite_or_typed(paper.proposed_law, **kw)
    if err is None:
        assert np.all(np.isfinite(r.u_b))
        for v in (r.s, r.l, r.i, r.q, r.j):
            assert not math.isnan(v)
        for v in (r.B, r.I, r.Q, r.J):  # unscaled values may saturate to inf, never NaN
            assert not math.isnan(v)


@settings(max_examples=1000, deadline=None)
@given(adversarial_law_args())
def test_batched_law_never_returns_nan_and_equals_scalar(kw):
    r1, e1 = _finite_or_typed(paper.proposed_law, **kw)
    batch = {k: (np.array([v]) if isinstance(v, list) else v) for k, v in kw.items()}
    rb, eb = _finite_or_typed(paper.proposed_law_batch, **batch)
    assert (e1 is None) == (eb is None), (e1, eb)
    if e1 is None:
        np.testing.assert_array_equal(rb.u_b[0], r1.u_b)
        assert bool(rb.intervenes[0]) == r1.intervenes


SHIELD = Shield(circle().law(K=1.0, C=1.0, alpha_max=1.0), backend="closed_form")


@settings(max_examples=1000, deadline=None)
@given(adversarial_law_args())
def test_shield_agrees_with_the_closed_form_or_says_why(kw):
    kw = {**kw, "K": 1.0, "C": 1.0, "alpha_max": 1.0, "alpha": min(kw["alpha"], 1.0)}
    ref, err = _finite_or_typed(paper.proposed_law, **kw)
    sol, serr = _finite_or_typed(
        SHIELD.step, kw["x_a"], kw["u_c"], {"x_h": kw["x_h"], "alpha": kw["alpha"]},
        {"x_h": kw["xh_dot"], "alpha": kw["alpha_dot"]},
    )
    if serr is not None:  # the shield is float64 only: it may refuse what the reference's
        assert isinstance(serr, HcbfError)  # extended-range path still evaluates
        return
    assert np.all(np.isfinite(sol.u_b)) and sol.status is Status.OPTIMAL
    if err is None:
        # the symbolic row sums w.u_c and ds/dx_h.x_h' as separate terms (the reference subtracts
        # the velocities first), so its rounding scales with the inputs' magnitudes, not with u_b
        scale = max(1.0, float(np.abs(ref.u_b).max()), *map(abs, kw["u_c"]), *map(abs, kw["xh_dot"]))
        err_ub = np.abs(sol.u_b - ref.u_b).max()
        # Outside, the as-printed activation (I > Q) jumps by J / |w| at I = Q (paper-notes,
        # ambiguity 2). Within I's rounding of a tie either side is a correct answer: the row
        # rounds w.u_c and 2 e.x_h' separately, the reference e.(x_h' - u_c).
        e = np.subtract(kw["x_h"], kw["x_a"])
        if ref.l < 0 and err_ub > 1e-9 * scale:
            w_norm = 2.0 * math.hypot(*e)
            speeds = math.hypot(*kw["u_c"]) + math.hypot(*kw["xh_dot"])
            i_round = 8 * np.finfo(float).eps * w_norm * speeds  # inf where that overflows: any side
        if ref.l < 0 and err_ub > 1e-9 * scale and abs(ref.I - ref.Q) <= i_round:
            w = -2.0 * e
            flipped = np.zeros(2) if ref.intervenes else -((ref.I + ref.J) - ref.Q) / (w @ w) * w
            err_ub = np.abs(sol.u_b - flipped).max()
        assert err_ub <= 1e-9 * scale


# ---------------------------------------------------------------------------
# every formulation, every kind of backend path
# ---------------------------------------------------------------------------

_SHIELDS: dict[tuple[str, str], object] = {}


def _shield(name, backend):
    key = (name, backend)
    if key not in _SHIELDS:
        form = make_formulation(name)
        _SHIELDS[key] = (form, form.shield(backend))
    return _SHIELDS[key]


def _backends(name):
    form = make_formulation(name)
    picks = [form.default_backend()]
    for b in ("casadi_daqp", "daqp_native", "clarabel"):
        if b in form.backends() and b not in picks:
            picks.append(b)
    return picks


CASES = [(f, b) for f in FORMS for b in _backends(f)]


@st.composite
def contexts(draw, name):
    form = make_formulation(name)
    n = form.n
    vec = st.lists(st.floats(-3.0, 3.0), min_size=n, max_size=n)
    alpha = draw(st.floats(0.0, 1.0)) * form.alpha_max
    x_h = draw(vec)
    where = draw(st.sampled_from(["centre", "random", "boundary"]))
    if where == "centre":
        x_a = list(x_h)
    elif where == "boundary":
        d = np.array(draw(vec)) + 1e-3
        d = d / np.linalg.norm(d) * alpha * (1 + draw(st.floats(-1e-6, 1e-6)))
        x_a = (np.array(x_h) - d).tolist()
    else:
        x_a = draw(vec)
    ctx = Context(x_a=x_a, x_h=x_h, xh_dot=draw(vec), alpha=alpha, alpha_dot=draw(st.floats(-3.0, 3.0)),
                  u_c=draw(vec), u_h=draw(vec), t=0.0)
    for f in form.fields_needed:
        if f in ("path_angle", "path_rate"):
            setattr(ctx, f, draw(st.floats(-3.0, 3.0)))
        elif f == "obstacle":
            ctx.obstacle = (np.array(x_a) + np.array(draw(vec)) + 0.9).tolist()
        elif f == "obstacle_velocity":
            ctx.obstacle_velocity = draw(vec)
        elif f == "obstacle_radius":
            ctx.obstacle_radius = draw(st.floats(0.1, 0.5))
        elif f == "alpha_axes":
            ctx.alpha_axes = [draw(st.floats(0.05, 1.0)) * form.alpha_max for _ in range(n)]
        elif f == "alpha_axes_dot":
            ctx.alpha_axes_dot = draw(vec)
    return ctx


@pytest.mark.parametrize(("name", "backend"), CASES, ids=[f"{a}-{b}" for a, b in CASES])
def test_every_formulation_gives_a_finite_answer_or_a_typed_error(name, backend):
    form, sh = _shield(name, backend)

    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(contexts(name))
    def run(ctx):
        sol, err = _finite_or_typed(form.step, sh, ctx)
        if err is not None:
            return  # a typed error that says why (an infeasible step under "raise", ...)
        assert np.all(np.isfinite(sol.u_b))
        assert sol.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.RELAXED, Status.FALLBACK)

    run()


@pytest.mark.parametrize("name", FORMS)
def test_backends_of_a_formulation_agree(name):
    """The same contexts through every path a formulation has: answers within tolerance."""
    form = make_formulation(name)
    picks = _backends(name)
    if len(picks) < 2:
        pytest.skip(f"{name}: one backend only")
    shields = {b: _shield(name, b)[1] for b in picks}
    tol = max(s.tolerance for s in shields.values())
    from hcbf_qp.formulation import random_contexts

    agree = inaccurate = 0
    for _, ctx in random_contexts(form, 60, 11):
        sols = {}
        for b, sh in shields.items():
            try:
                sols[b] = form.step(sh, ctx)
            except HcbfError as exc:
                sols[b] = exc
        ok = {b: s for b, s in sols.items() if not isinstance(s, Exception) and s.status is Status.OPTIMAL}
        if len(ok) == len(sols):
            ref = next(iter(ok.values())).u_b
            for s in ok.values():
                assert np.abs(s.u_b - ref).max() <= 100 * tol * max(1.0, np.abs(ref).max())
            agree += 1
        else:  # the same verdict from every backend (infeasible, relaxed, ...)
            kinds = {type(s).__name__ if isinstance(s, Exception) else s.status for s in sols.values()}
            if Status.OPTIMAL_INACCURATE in kinds and len(kinds) == 2:
                # One route's answer the certificate rejected (an honest OPTIMAL_INACCURATE, its
                # reason given) beside another verdict: the answers must still agree, and the
                # rejection must name what failed. (casadi_daqp on zeroing_sampled's relaxed QP
                # lands 1.5e-8 beyond an input bound where its check allows 1e-8.)
                answers = [s for s in sols.values() if not isinstance(s, Exception)]
                assert len(answers) == len(sols), (name, sols)
                ref = answers[0].u_b
                for s in answers:
                    assert np.abs(s.u_b - ref).max() <= 100 * tol * max(1.0, np.abs(ref).max()), (name, sols)
                    if s.status is Status.OPTIMAL_INACCURATE:
                        assert "claimed optimal but is not" in s.message, s.message
                inaccurate += 1
            else:
                assert len(kinds) == 1, (name, sols)
    assert agree > 20
    assert inaccurate <= 3, f"{name}: {inaccurate} of 60 contexts inaccurate on some route"


# ---------------------------------------------------------------------------
# nightly sweeps
# ---------------------------------------------------------------------------


@pytest.mark.nightly
@settings(max_examples=50_000, deadline=None)
@given(adversarial_law_args())
def test_nightly_reference_law_never_returns_nan(kw):
    test_reference_law_never_returns_nan.hypothesis.inner_test(kw)


@pytest.mark.nightly
def test_nightly_crosscheck_every_route_on_many_cases():
    from hcbf_qp.crosscheck import available_routes, crosscheck, random_cases

    routes = [r for r in available_routes() if r != "shield:casadi_qpoases"]
    report = crosscheck(random_cases(20_000, seed=7), routes)
    assert report.ok, report.table()

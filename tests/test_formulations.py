"""The formulations library: reductions to the paper's law, derivatives, backends, policies, loading.

Tolerances: a reduction that runs the same operations as the circle in another order (a rotation
by an angle, a p-norm with p = 2, a third zero component) must agree with it to 1e-12 relative
to ``max(1, |u_b|)``; the circle itself agrees with :func:`hcbf_qp.paper.proposed_law` to that
(only the summation order of ``I`` differs); QP backends to 100 times their stated tolerance.
"""

from __future__ import annotations

import math
import textwrap

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import formulation as F
from hcbf_qp import paper
from hcbf_qp.errors import InfeasibleError, InvalidInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.formulation import Context, make_formulation
from hcbf_qp.qp import Status

TOL = 1e-12
BUILTINS = F.builtin_formulations()
EXPECTED = {
    "circle",
    "circle_no_j",
    "ellipse",
    "superellipse",
    "per_axis",
    "sphere3d",
    "input_limited",
    "obstacle",
    "zeroing",
}


def close(a, b, tol=TOL):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return float(np.abs(a - b).max()) <= tol * max(1.0, float(np.abs(b).max()))


def contexts(count, seed, dim=2):
    """Random contexts of the circle (inside, outside, near the boundary) in 2-D or 3-D."""
    return [
        c for _, c in F.random_contexts(make_formulation("circle" if dim == 2 else "sphere3d"), count, seed)
    ]


def paper_u_b(ctx, K=2.0, C=1.0, alpha_max=1.0, **kw):
    return paper.proposed_law(
        x_a=list(ctx.x_a),
        x_h=list(ctx.x_h),
        alpha=ctx.alpha,
        alpha_dot=ctx.alpha_dot,
        xh_dot=list(ctx.xh_dot),
        u_c=list(ctx.u_c),
        K=K,
        C=C,
        alpha_max=alpha_max,
        **kw,
    )


# ---------------------------------------------------------------------------
# the library: every formulation loads and documents itself
# ---------------------------------------------------------------------------


def test_every_required_formulation_is_built_in_and_documented():
    assert EXPECTED <= set(BUILTINS)
    for name in BUILTINS:
        cls = F.load_formulation(name)
        assert cls.name == name
        mod = __import__(cls.__module__, fromlist=["_"])
        doc = mod.__doc__
        assert ":math:" in doc or ".. math::" in doc, name
        assert "Parameters" in doc and "When it helps" in doc, name
        form = cls()
        assert form.description and form.row_count >= 1 and form.backends()
        assert set(form.needs) <= set(F.CONTEXT_GROUPS)
        assert form.supports("closed_form") == (
            form.row_count == 1
            and name not in ("input_limited",)
            and not form.shield_options().get("input_limits")
        )


def test_unknown_names_and_options_list_what_exists():
    with pytest.raises(UnknownNameError, match=r"formulation='hexagon'.*'circle'.*'ellipse'.*my_shape\.py"):
        F.load_formulation("hexagon")
    with pytest.raises(UnknownNameError, match=r"options='radius'.*K, C, alpha_max, axes, rotate"):
        make_formulation("ellipse", radius=2.0)
    with pytest.raises(
        UnknownNameError, match=r"backend='closed_form'.*'casadi_daqp'.*not one unconstrained row"
    ):
        make_formulation("per_axis").shield("closed_form")
    with pytest.raises(OutOfRangeError, match=r"p=1\.5"):
        make_formulation("superellipse", p=1.5)
    with pytest.raises(OutOfRangeError, match="lower < 0 < upper"):
        make_formulation("input_limited", lower=(0.5, -1.0))
    with pytest.raises(OutOfRangeError, match="K=0"):
        make_formulation("circle", K=0)


# ---------------------------------------------------------------------------
# reductions
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["closed_form", "casadi_daqp"])
def test_circle_is_the_papers_law(backend):
    form = make_formulation("circle")
    sh = form.shield(backend)
    tol = TOL if backend == "closed_form" else 100 * sh.tolerance
    active = 0
    for ctx in contexts(300, 1):
        ref = paper_u_b(ctx)
        sol = form.step(sh, ctx)
        assert sol.status is Status.OPTIMAL
        assert close(sol.u_b, ref.u_b, tol), (ctx, sol.u_b, ref.u_b)
        active += ref.intervenes
    assert 50 < active < 250


def test_circle_without_j_is_the_papers_law_without_j():
    form = make_formulation("circle_no_j")
    sh = form.shield()
    differs = 0
    for ctx in contexts(300, 2):
        sol = form.step(sh, ctx)
        assert close(sol.u_b, paper_u_b(ctx, use_J=False).u_b)
        differs += not close(sol.u_b, paper_u_b(ctx).u_b)
    assert differs > 20  # outside, J changes the answer


def test_ellipse_with_equal_radii_is_the_circle_whatever_its_angle():
    circ = make_formulation("circle")
    ell = make_formulation("ellipse", axes=(1.0, 1.0), rotate=True)
    sc, se = circ.shield(), ell.shield()
    rng = np.random.default_rng(3)
    for ctx in contexts(300, 3):
        ctx.path_angle = float(rng.uniform(-4, 4))
        ctx.path_rate = float(rng.normal())
        assert close(ell.step(se, ctx).u_b, circ.step(sc, ctx).u_b)


def test_superellipse_with_p_2_is_the_circle_and_the_ellipse():
    circ, sup = make_formulation("circle"), make_formulation("superellipse", p=2.0)
    sc, ss = circ.shield(), sup.shield()
    for ctx in contexts(300, 5):
        assert close(sup.step(ss, ctx).u_b, circ.step(sc, ctx).u_b)
    ell = make_formulation("ellipse", axes=(1.4, 0.6), rotate=True)
    sup2 = make_formulation("superellipse", p=2.0, axes=(1.4, 0.6), rotate=True)
    se, s2 = ell.shield(), sup2.shield()
    for _, ctx in F.random_contexts(ell, 300, 6):
        assert close(sup2.step(s2, ctx).u_b, ell.step(se, ctx).u_b, 1e-9)


def test_superellipse_tends_to_the_box():
    big = make_formulation("superellipse", p=64.0)
    box = make_formulation("per_axis")
    pts = np.random.default_rng(7).uniform(-1.5, 1.5, size=(400, 2))
    inside_box = box.excursion(pts, np.zeros_like(pts), np.ones(400)) <= 0
    inside_sup = big.excursion(pts, np.zeros_like(pts), np.ones(400)) <= 0
    assert np.all(inside_sup <= inside_box)  # the rounded box lies inside the box
    corner = np.abs(pts).min(axis=1) < 0.9  # away from the corners the two agree
    assert np.mean(inside_sup[corner] == inside_box[corner]) > 0.97


def test_sphere_restricted_to_a_plane_is_the_circle():
    circ, sph = make_formulation("circle"), make_formulation("sphere3d")
    sc, ss = circ.shield(), sph.shield()
    for ctx in contexts(300, 8):
        c3 = Context(
            x_a=[*ctx.x_a, 0.7],
            x_h=[*ctx.x_h, 0.7],
            xh_dot=[*ctx.xh_dot, 0.0],
            alpha=ctx.alpha,
            alpha_dot=ctx.alpha_dot,
            u_c=[*ctx.u_c, 0.0],
        )
        u3 = sph.step(ss, c3).u_b
        assert u3[2] == 0.0 and close(u3[:2], circ.step(sc, ctx).u_b)
    # and out of the plane it is the 3-D paper's law
    for ctx in contexts(100, 9, dim=3):
        assert close(sph.step(ss, ctx).u_b, paper_u_b(ctx).u_b)


def test_per_axis_with_one_axis_unbounded_is_the_1d_law():
    form = make_formulation("per_axis", axes=(1.0, None))
    assert form.row_count == 1 and form.default_backend() == "closed_form"
    sh = form.shield()
    for ctx in contexts(300, 10):
        u = form.step(sh, ctx).u_b
        ref = paper.proposed_law(
            x_a=[ctx.x_a[0]],
            x_h=[ctx.x_h[0]],
            alpha=ctx.alpha,
            alpha_dot=ctx.alpha_dot,
            xh_dot=[ctx.xh_dot[0]],
            u_c=[ctx.u_c[0]],
            K=2.0,
            C=1.0,
            alpha_max=1.0,
        )
        assert u[1] == 0.0 and close(u[:1], ref.u_b)


def test_per_axis_rows_separate_for_the_single_integrator():
    """With g = I the two rows are orthogonal: the QP is the two 1-D laws side by side."""
    form = make_formulation("per_axis", axes=(1.0, 0.6))
    sh = form.shield("casadi_daqp")
    for ctx in contexts(200, 11):
        u = form.step(sh, ctx).u_b
        for k, a in enumerate((1.0, 0.6)):
            ref = paper.proposed_law(
                x_a=[ctx.x_a[k]],
                x_h=[ctx.x_h[k]],
                alpha=a * ctx.alpha,
                alpha_dot=a * ctx.alpha_dot,
                xh_dot=[ctx.xh_dot[k]],
                u_c=[ctx.u_c[k]],
                K=2.0,
                C=1.0,
                alpha_max=a,
            )
            assert abs(u[k] - ref.u_b[0]) <= 100 * sh.tolerance * max(1.0, abs(ref.u_b[0]))


def test_zeroing_row_is_the_textbook_cbf():
    # x = 0, x_h = (1, 0), alpha = 2: h = 4 - 1 = 3; u_c = (-3, 0) drives away: h' = 2 e.u = -6 < -gamma h
    form = make_formulation("zeroing", gamma=1.0, alpha_max=2.0)
    sh = form.shield()
    ctx = Context(
        x_a=[0.0, 0.0], x_h=[1.0, 0.0], xh_dot=[0.0, 0.0], alpha=2.0, alpha_dot=0.0, u_c=[-5.0, 0.0]
    )
    sol = form.step(sh, ctx)
    u = np.array(ctx.u_c) + sol.u_b
    h_dot = 2.0 * (np.array(ctx.x_h) - np.array(ctx.x_a)) @ u
    assert h_dot == pytest.approx(-1.0 * 3.0) and sol.u_b[1] == 0.0  # h' = -gamma h exactly


# ---------------------------------------------------------------------------
# derivatives and backends, every formulation
# ---------------------------------------------------------------------------

VARIANTS = [(name, {}) for name in sorted(EXPECTED)] + [
    ("ellipse", {"driven": True}),
    ("ellipse", {"rotate": False, "angle": 0.4, "axes": (2.0, 0.3)}),
    ("superellipse", {"p": 8.0, "axes": (1.5, 0.7), "rotate": True}),
    ("per_axis", {"driven": True, "axes": (1.0, 1.0)}),
    ("obstacle", {"input_limits": None}),
]


@pytest.mark.parametrize(
    ("name", "opts"), VARIANTS, ids=[f"{n}-{'-'.join(o) or 'default'}" for n, o in VARIANTS]
)
def test_finite_differences_of_every_derivative(name, opts):
    form = make_formulation(name, **opts)
    checks = F.check_derivatives(form, F.random_contexts(form, 45, 21))
    kinds = {c.quantity.split(": ", 1)[1] for c in checks}
    assert "B' along the motion" in kinds
    assert any(k.startswith("dB/dx_a") or k == "dh/dx" for k in kinds)
    for c in checks:
        assert c.ok, c


def test_the_finite_difference_check_catches_a_wrong_rate():
    from hcbf_qp.formulations.ellipse import Ellipse

    class Wrong(Ellipse):
        name = "wrong"

        def params(self, ctx):
            p, r = super().params(ctx)
            r["phi"] = -r["phi"]  # the rotation rate with the wrong sign
            return p, r

    checks = {c.quantity: c for c in F.check_derivatives(Wrong(), F.random_contexts(Wrong(), 30, 2))}
    assert not checks["wrong: B' along the motion"].ok
    assert checks["wrong: dB/dphi"].ok  # the gradient itself is right: only the mapping is wrong


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_installed_backend_gives_the_same_answer(name):
    form = make_formulation(name)
    res = F.check_backends(form, F.random_contexts(form, 24, 31))
    assert {r.backend for r in res} == set(form.backends())
    for r in res:  # proxqp too (it used to stop at MAX_ITER on the relax policy's exact-penalty QP)
        assert r.ok, (r.backend, r.max_rel_error, r.failures[:2])
        assert r.cases >= 8


def test_crosscheck_formulation_report():
    chk = F.crosscheck_formulation("ellipse", cases=12, backends=["closed_form", "casadi_daqp"])
    assert chk.ok and "verdict: ok" in chk.table()
    doc = chk.to_json()
    assert doc["formulation"] == "ellipse" and {b["backend"] for b in doc["backends"]} == {
        "closed_form",
        "casadi_daqp",
    }


# ---------------------------------------------------------------------------
# limits, priorities and the infeasibility policies: documented, never silent
# ---------------------------------------------------------------------------


def _demanding():
    """Outside the region, the law pulls hard: more than the limits allow."""
    return Context(
        x_a=[0.0, 0.0],
        x_h=[1.5, 0.0],
        xh_dot=[1.0, 0.0],
        alpha=0.5,
        alpha_dot=0.0,
        u_c=[0.0, 0.0],
        u_h=[5.0, -3.0],
    )


def test_input_limited_policies():
    lim_lo, lim_hi = (-1.2, -1.6), (2.0, 1.6)
    relax = make_formulation("input_limited")
    sol = relax.step(relax.shield(), _demanding())
    assert sol.status is Status.RELAXED and sol.backend_status is Status.INFEASIBLE
    assert sol.slack["region"] > 0 and np.all(sol.u_a <= np.array(lim_hi) + 1e-9)
    assert sol.u_a[0] == pytest.approx(2.0)  # as much as the vehicle can, toward the centre
    human = make_formulation("input_limited", infeasible="human")
    assert human.needs == ("u_h",)
    sol = human.step(human.shield(), _demanding())
    assert sol.status is Status.FALLBACK and sol.policy == "human"
    np.testing.assert_allclose(sol.u_a, [2.0, -1.6])  # u_h clipped to the limits
    strict = make_formulation("input_limited", infeasible="raise")
    with pytest.raises(InfeasibleError) as info:
        strict.step(strict.shield(), _demanding())
    assert "region" in info.value.rows and "u_max[0]" in info.value.rows
    # inside and feasible: the limits are just there
    ok = relax.step(
        relax.shield(),
        Context(x_a=[0.0, 0.0], x_h=[0.1, 0.0], xh_dot=[0.0, 0.0], alpha=0.8, alpha_dot=0.0, u_c=[-2.5, 0.0]),
    )
    assert ok.status is Status.OPTIMAL and ok.u_a[0] == pytest.approx(-1.2)
    assert lim_lo == relax.options["lower"]


def _obstacle_ctx(**kw):
    base = dict(
        x_a=[0.0, 0.0],
        x_h=[0.0, 0.0],
        xh_dot=[0.0, 0.0],
        alpha=0.8,
        alpha_dot=0.0,
        u_c=[0.0, 0.0],
        obstacle=[0.9, 0.0],
        obstacle_velocity=[-1.5, 0.0],
        obstacle_radius=0.5,
        u_h=[0.3, 0.4],
    )
    base.update(kw)
    return Context(**base)


def test_obstacle_row_is_hard_and_the_region_gives_way():
    form = make_formulation("obstacle", gamma=2.0)
    sh = form.shield()
    # the obstacle (safety radius 0.85 m) comes at 1.5 m/s; the vehicle sits 1 cm inside a 0.1 m region
    # whose centre is on the obstacle's side: escaping leaves the region. The region row is relaxed, the
    # obstacle row holds
    sol = form.step(sh, _obstacle_ctx(alpha=0.1, x_h=[0.09, 0.0]))
    assert sol.status is Status.RELAXED and sol.slack["region"] > 0 and "obstacle" not in sol.slack
    rows = {r.name: r for r in sol.rows}
    assert np.dot(rows["obstacle"].a, sol.u_b) <= rows["obstacle"].b + 1e-9
    # with no conflict both hold: OPTIMAL
    calm = form.step(sh, _obstacle_ctx(obstacle=[3.0, 0.0], obstacle_velocity=[0.0, 0.0]))
    assert calm.status is Status.OPTIMAL


def test_obstacle_against_the_input_limits_is_reported_by_the_documented_policy():
    # the obstacle 2 cm from contact closing at 3 m/s; the vehicle backs away at 0.05 m/s at most
    lim = ((-0.05, -0.05), (2.0, 2.0))
    ctx = _obstacle_ctx(obstacle=[0.87, 0.0], obstacle_velocity=[-3.0, 0.0], x_h=[0.5, 0.0])
    relax = make_formulation("obstacle", input_limits=lim)
    with pytest.raises(InfeasibleError, match="hard rows conflict") as info:
        relax.step(relax.shield(), ctx)
    assert "obstacle" in info.value.rows and "u_min[0]" in info.value.rows
    human = make_formulation("obstacle", input_limits=lim, infeasible="human")
    sol = human.step(human.shield(), ctx)
    assert sol.status is Status.FALLBACK and "obstacle" in sol.infeasible_rows
    np.testing.assert_allclose(sol.u_a, [0.3, 0.4])
    raise_ = make_formulation("obstacle", input_limits=lim, infeasible="raise")
    with pytest.raises(InfeasibleError):
        raise_.step(raise_.shield(), ctx)


def test_a_missing_context_field_is_an_error_not_a_zero():
    form = make_formulation("ellipse")
    ctx = contexts(1, 0)[0]
    with pytest.raises(InvalidInputError, match="path_angle, path_rate"):
        form.step(form.shield(), ctx)
    ob = make_formulation("obstacle")
    with pytest.raises(InvalidInputError, match="obstacle"):
        ob.step(ob.shield(), ctx)


# ---------------------------------------------------------------------------
# loading a user's formulation: file, module, entry point
# ---------------------------------------------------------------------------

USER_FILE = '''
"""A user's shape: a circle seen through a diagonal scaling (an ellipse along the axes)."""
import casadi as ca
from hcbf_qp.formulations.ellipse import Ellipse


class Stretched(Ellipse):
    """Stretched along x twice as much as the default ellipse."""

    name = "stretched"

    def shape(self, x_a, x_h, axes, phi):
        e = x_a - x_h
        return (e[0] / (2 * axes[0])) ** 2 + (e[1] / axes[1]) ** 2


FORMULATION = Stretched
'''


def test_load_from_a_file_a_module_and_an_entry_point(tmp_path, monkeypatch):
    path = tmp_path / "my_shape.py"
    path.write_text(textwrap.dedent(USER_FILE))
    cls = F.load_formulation(str(path))
    assert cls.name == "stretched" and F.load_formulation(f"{path}:Stretched") is cls
    form = cls(rotate=False, axes=(0.5, 1.0))
    ref = make_formulation("circle")
    for ctx in contexts(50, 12):  # 2 * 0.5 = 1: the circle again
        assert close(form.step(form.shield(), ctx).u_b, ref.step(ref.shield(), ctx).u_b)
    assert F.load_formulation("hcbf_qp.formulations.ellipse:Ellipse").name == "ellipse"
    assert F.load_formulation("hcbf_qp.formulations.zeroing").name == "zeroing"

    class EP:
        name = "from_a_package"

        def load(self):
            return cls

    import hcbf_qp.formulation.loader as loader

    monkeypatch.setattr(loader, "_entry_points", lambda: {"from_a_package": EP()})
    assert F.load_formulation("from_a_package") is cls
    assert "from_a_package" in F.available_formulations()
    bad = tmp_path / "nothing.py"
    bad.write_text("x = 1\n")
    with pytest.raises(InvalidInputError, match="FORMULATION"):
        F.load_formulation(str(bad))
    with pytest.raises(InvalidInputError, match="an existing Python file"):
        F.load_formulation(str(tmp_path / "missing.py"))


def test_renamed_sources_keep_their_own_radius():
    form = make_formulation("per_axis", axes=(1.0, 0.5))
    assert set().union(*(src.parameters for src in form.sources)) == {"x_h", "alpha_x", "alpha_y"}
    assert [src.name for src in form.shield("casadi_daqp").sources] == ["axis_x", "axis_y"]
    p, r = form.params(contexts(1, 0)[0])
    assert p["alpha_y"] == pytest.approx(0.5 * p["alpha_x"]) and set(r) == {"x_h", "alpha_x", "alpha_y"}


def test_superellipse_excursion_is_the_euclidean_distance():
    # outside an ellipse of radii 2 and 1: the distance from (3, 0) is 1, from (0, 2) is 1, from a far
    # diagonal point about |p| - radius along the normal
    d = F.superellipse_excursion([3.0, 0.0, 0.0], [0.0, 2.0, -1.5], 1.0, (2.0, 1.0), 2.0)
    np.testing.assert_allclose(d, [1.0, 1.0, 0.5], atol=1e-9)
    # brute force on random points for p = 6
    rng = np.random.default_rng(1)
    pts = rng.uniform(-3, 3, size=(60, 2))
    ax, p = (1.3, 0.8), 6.0
    exc = F.superellipse_excursion(pts[:, 0], pts[:, 1], 1.0, ax, p)
    phi = np.linspace(0, 2 * math.pi, 200001)
    from hcbf_qp.formulations import superellipse

    assert F.superellipse_excursion is superellipse.superellipse_excursion  # the old name still works
    r = superellipse._superellipse_polar(phi, ax[0], ax[1], p)
    bx, by = r * np.cos(phi), r * np.sin(phi)
    for (x, y), e in zip(pts, exc):
        if e > 0:
            assert e == pytest.approx(np.sqrt((bx - x) ** 2 + (by - y) ** 2).min(), abs=1e-7)


def test_compile_once_no_casadi_graph_per_step(monkeypatch):
    forms = [make_formulation(n) for n in ("ellipse", "per_axis", "obstacle", "zeroing")]
    shields = [f.shield() for f in forms]
    cases = {f.name: F.random_contexts(f, 20, 3) for f in forms}

    def run_all():
        for f, s in zip(forms, shields):
            for _, ctx in cases[f.name]:
                try:
                    f.step(s, ctx)
                except InfeasibleError:  # a random obstacle against the limits: reported, fine here
                    pass

    run_all()  # the shield builds its relax workspace once, at the first infeasible step (shield.py)

    def forbidden(*a, **k):
        raise AssertionError("built inside the control loop")

    monkeypatch.setattr(ca.Function, "buffer", forbidden)
    monkeypatch.setattr(ca.SX, "sym", forbidden)
    monkeypatch.setattr(ca.MX, "sym", forbidden)
    for name in ("Function", "conic", "qpsol"):
        monkeypatch.setattr(ca, name, forbidden)
    run_all()


def test_fast_zeroing_row_equals_the_validated_row_bit_for_bit():
    form = make_formulation("obstacle")
    fast = form.sources[1]
    assert isinstance(fast, F.FastZeroing)
    for _, ctx in F.random_contexts(form, 200, 5):
        p, r = form.params(ctx)
        ps = {k: p[k] for k in fast.parameters}
        rs = {k: r[k] for k in fast.rate_names}
        ((a, b),) = fast.row_values(list(ctx.x_a), list(ctx.u_c), ps, rs)
        row = fast.rows(ctx.x_a, ctx.u_c, ps, rs)[0]
        assert a == row.a.tolist() and b == row.b
    # anything unusual takes the validating path and its typed error
    with pytest.raises(InvalidInputError, match="p_o"):
        fast.row_values(
            [0.0, 0.0], [0.0, 0.0], {"p_o": [1.0, float("nan")], "r_safe": 0.8}, {"p_o": [0.0, 0.0]}
        )


USER_CIRCLE_COPY = '''
"""A copy of formulations/circle.py with the expression changed: an ellipse of radii 2a, a."""
from hcbf_qp.formulations.circle import Circle
from hcbf_qp.region import Region


class Wide(Circle):
    """Twice as wide as high."""

    name = "wide"

    def barriers(self):
        s = lambda x_a, x_h: (x_a[0] - x_h[0]) ** 2 / 4 + (x_a[1] - x_h[1]) ** 2  # noqa: E731
        return [self.region_law(Region(s, self.dynamics, name="wide"), **self.options)]

    @property
    def boundary_gain(self):
        return 2.0


FORMULATION = Wide
'''


def test_a_copied_file_gets_the_generic_excursion_of_its_own_shape(tmp_path):
    path = tmp_path / "wide.py"
    path.write_text(USER_CIRCLE_COPY)
    wide = F.make_formulation(str(path))
    ell = make_formulation("ellipse", axes=(2.0, 1.0), rotate=False)
    rng = np.random.default_rng(4)
    xa, xh, al = rng.normal(size=(2000, 2)), rng.normal(size=(2000, 2)), rng.uniform(0.1, 1, 2000)
    gen, exact = wide.excursion(xa, xh, al), ell.excursion(xa, xh, al)
    assert np.all(np.sign(gen) == np.sign(exact))  # inside/outside exactly
    on_axis = np.column_stack([xh[:, 0] + 3 * al, xh[:, 1]])  # along the long axis: exact
    np.testing.assert_allclose(wide.excursion(on_axis, xh, al), al, rtol=1e-12)
    for _, ctx in F.random_contexts(wide, 60, 1):  # and the law is the ellipse's
        assert close(wide.step(wide.shield(), ctx).u_b, ell.step(ell.shield(), ctx).u_b, 1e-9)

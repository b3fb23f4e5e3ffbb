"""Issue 10's reproducers as regression tests: the policy on a degenerate row, scale-free
verdicts, the certificate on every route (answers injected), ownership of a Solution's data,
copies and pickles, input validation, and the relax policy's weight in a problem's own units."""

from __future__ import annotations

import copy
import math
import pickle

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics, paper, region, solvers
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.certificate import certify_problem
from hcbf_qp.errors import CopyError, InfeasibleError, ShapeError
from hcbf_qp.qp import Status
from hcbf_qp.shield import InputLimits, Shield

K, C, AMAX = 1.0, 1.0, 2.0
LAW = region.circle().law(K=K, C=C, alpha_max=AMAX)
AVAILABLE = solvers.available_backends()
QP_BACKENDS = [b for b in AVAILABLE if b != "closed_form"]
# the paper's worked example: inside, active (docs/paper-notes.md)
CASE = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])


def run(sh, c=CASE, **kw):
    return sh.step(c["x_a"], c["u_c"], {"x_h": c["x_h"], "alpha": c["alpha"]},
                   {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]}, **kw)


def exact(c=CASE):
    return np.asarray(paper.proposed_law(**c, K=K, C=C, alpha_max=AMAX).u_b)


# ---------------------------------------------------------------------------
# item 1: the policy acts on a degenerate row 0 . u <= b < 0, on every backend
# ---------------------------------------------------------------------------

SI = dynamics.single_integrator(2)
DEG = ZeroingBarrier(SymbolicBarrier(lambda x: x[0] ** 2 - 1.0, SI, name="deg"))
LIM = InputLimits.symmetric(2.0, 2)


@pytest.mark.parametrize("backend", ["auto", *[b for b in ("casadi_daqp", "daqp_native", "osqp_native")
                                                if b in AVAILABLE]])
def test_degenerate_row_meets_every_policy(backend):
    args = ([0.0, 0.0], [0.0, 0.0])
    with pytest.raises(InfeasibleError) as err:
        Shield(DEG, input_limits=LIM, infeasible="raise", backend=backend).step(*args, u_h=[0.1, 0.2])
    assert err.value.rows == ("deg",)
    sol = Shield(DEG, input_limits=LIM, infeasible="relax", backend=backend).step(*args)
    assert sol.status is Status.RELAXED and sol.policy == "relax"
    assert sol.slack["deg"] == pytest.approx(1.0, rel=1e-4)  # h = -1: the row 0 <= -1 relaxed by 1
    sol = Shield(DEG, input_limits=LIM, infeasible="human", backend=backend).step(*args, u_h=[0.1, 0.2])
    assert sol.status is Status.FALLBACK and sol.u_a.tolist() == [0.1, 0.2]
    assert sol.infeasible_rows == ("deg",)
    # without limits too (the kernel path without bounds), and never "active" while violated
    sol = Shield(DEG, infeasible="human", backend="daqp_native" if backend == "auto" else backend).step(
        *args, u_h=[0.1, 0.2])
    assert sol.status is Status.FALLBACK and "deg" not in sol.active_rows


# ---------------------------------------------------------------------------
# item 2: a scalar weight on the objective changes neither the answer nor the verdict
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("backend", [b for b in ("osqp_native", "clarabel", "quadprog", "daqp_native",
                                                 "casadi_daqp", "daqp") if b in AVAILABLE])
@pytest.mark.parametrize("weight", [1e-8, 1e-4, 1.0, 1e4, 1e8, 1e12])
def test_scalar_weight_moves_nothing(backend, weight):
    u_exact = exact()
    for limits in (None, InputLimits.symmetric(5.0, 2)):
        sh = Shield(LAW, backend=backend, weight=weight, input_limits=limits)
        sol = run(sh)  # never an InfeasibleError on this feasible problem
        ref = run(Shield(LAW, backend=backend, input_limits=limits))
        assert sol.status is ref.status
        tol = 10 * sh.tolerance * max(1.0, float(np.abs(u_exact).max()))
        if sol.status is Status.OPTIMAL:  # an OPTIMAL answer is right, at every weight
            assert np.abs(sol.u_b - u_exact).max() <= tol, (sol.u_b, u_exact)


# ---------------------------------------------------------------------------
# item 3: the certificate on every route, by injected answers
# ---------------------------------------------------------------------------


def _inject(sh, x):
    """Make the shield's kernel return ``x`` claimed OPTIMAL."""
    sh._fused = None
    sh._kernel.solve_raw = lambda: (Status.OPTIMAL, list(x), "injected", 0.0)
    return sh


@pytest.mark.parametrize("limits", [None, InputLimits.symmetric(5.0, 2)])
def test_kernel_route_rejects_injected_wrong_answers(limits):
    backend = QP_BACKENDS[0]
    u = exact()
    assert run(_inject(Shield(LAW, backend=backend, input_limits=limits), u)).status is Status.OPTIMAL
    wrong = {
        "feasible but suboptimal": u * 1.5,  # deeper inside the row: feasible, not minimal
        "infeasible": u * 0.5,
        "along the row": u + np.array([-u[1], u[0]]) * 0.1,  # on the row, off the optimum
    }
    for what, x in wrong.items():
        sol = run(_inject(Shield(LAW, backend=backend, input_limits=limits), x))
        assert sol.status is Status.OPTIMAL_INACCURATE, what
        assert "claimed optimal but is not" in sol.message, what


def test_kernel_route_rejects_an_answer_pushed_onto_a_limit():
    # an inactive case (u_b = 0 is optimal); the injected answer sits on u_max[0] for no reason
    c = dict(CASE, x_a=[0.9, 0.0], u_c=[0.5, 0.0])
    assert np.allclose(exact(c), 0.0)
    lim = InputLimits.make([-1.0, -1.0], [1.0, 1.0], 2)
    sh = _inject(Shield(LAW, backend=QP_BACKENDS[0], input_limits=lim), [0.5, 0.0])
    sol = run(sh, c)
    assert sol.status is Status.OPTIMAL_INACCURATE and "u_max[0]" in sol.active_rows


def test_relaxed_route_rejects_an_injected_wrong_answer():
    sh = Shield(DEG, input_limits=LIM, infeasible="relax", backend=QP_BACKENDS[0])
    kern = sh._relax_kernel
    true = kern.solve_raw
    kern.solve_raw = lambda: (Status.OPTIMAL, [0.3, 0.0, 1.0], "injected", 0.0)  # u_b moved for nothing
    sol = sh.step([0.0, 0.0], [0.0, 0.0])
    assert sol.status is Status.OPTIMAL_INACCURATE and "stationarity" in sol.message
    kern.solve_raw = true
    assert sh.step([0.0, 0.0], [0.0, 0.0]).status is Status.RELAXED


def test_closed_form_route_is_certified(monkeypatch):
    from hcbf_qp.shield import verdict

    sh = Shield(LAW, backend="closed_form")
    assert run(sh).status is Status.OPTIMAL
    real = verdict.closed_form

    def wrong_sign(sh_, ub, lam, *rest):
        return real(sh_, ub, -lam, *rest)

    monkeypatch.setattr(verdict, "closed_form", wrong_sign)
    sol = run(sh)
    assert sol.status is Status.OPTIMAL_INACCURATE and "dual sign" in sol.message


@pytest.mark.skipif("casadi_daqp" not in AVAILABLE, reason="the fused route needs casadi_daqp")
@pytest.mark.parametrize("limits", [None, InputLimits.symmetric(5.0, 2)])
def test_fused_route_is_certified(limits, monkeypatch):
    sh = Shield(LAW, backend="casadi_daqp", input_limits=limits)
    assert sh._fused is not None
    good = run(sh)
    assert good.status is Status.OPTIMAL and good.message == "fused"
    assert np.abs(good.u_b).max() > 0.1  # an active row: moving x moves it off the optimum
    real = ca.conic

    def lying_conic(name, plugin, spec, opts):
        """The conic's answer moved off the optimum inside the compiled graph (multipliers kept)."""
        qp = real(name, plugin, spec, opts)
        names_in = qp.name_in()
        ins = [ca.MX.sym(nm, qp.sparsity_in(nm)) for nm in names_in]
        out = qp.call(dict(zip(names_in, ins)))
        out["x"] = out["x"] * 1.5
        return ca.Function(name, ins, [out[nm] for nm in qp.name_out()], names_in, qp.name_out())

    monkeypatch.setattr(ca, "conic", lying_conic)
    sh._fused = sh._make_fused()  # the general path's workspace keeps the real conic
    monkeypatch.undo()
    sol = run(sh)
    # the certificate refuses it; the general path solves the step again (never OPTIMAL on the lie)
    assert sol.message != "fused" and sol.status is Status.OPTIMAL
    np.testing.assert_allclose(sol.u_b, good.u_b, atol=1e-9)


def test_build_problem_certifies_every_backend_answer():
    sh = Shield(LAW, backend=QP_BACKENDS[0], input_limits=InputLimits.symmetric(5.0, 2))
    prob = sh.build(CASE["x_a"], CASE["u_c"], {"x_h": CASE["x_h"], "alpha": CASE["alpha"]},
                    {"x_h": CASE["xh_dot"], "alpha": CASE["alpha_dot"]})
    assert certify_problem(prob, exact(), tol=1e-9).ok
    assert not certify_problem(prob, exact() * 1.5, tol=1e-9).ok


# ---------------------------------------------------------------------------
# item 5: a Solution owns its data
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["closed_form", *QP_BACKENDS[:2]])
@pytest.mark.parametrize("container", [list, np.array])
def test_solution_does_not_alias_the_callers_input(backend, container):
    lim = None if backend == "closed_form" else InputLimits.symmetric(5.0, 2)
    sh = Shield(LAW, backend=backend, input_limits=lim)
    uc = container([-1.0, 0.0])
    x = container([0.0, 0.0])
    s = sh.step(x, uc, {"x_h": [1.0, 0.0], "alpha": 1.5}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    u0 = s.u_a.copy()
    prob0 = s.problem
    uc[0] = 100.0
    x[0] = 50.0
    assert s.u_a.tolist() == u0.tolist()
    if lim is not None:
        assert s.problem.lb.tolist() == prob0.lb.tolist() and s.problem.ub.tolist() == prob0.ub.tolist()


# ---------------------------------------------------------------------------
# item 6: deepcopy and pickle rebuild from the recipe
# ---------------------------------------------------------------------------

ARGS = ([0.3, 0.1], [1.0, 0.5], {"x_h": [0.0, 0.0], "alpha": 0.5}, {"x_h": [0.0, 0.0], "alpha": 0.0})


@pytest.mark.parametrize("backend", ["closed_form", *QP_BACKENDS[:2]])
def test_shield_deepcopy_and_pickle(backend):
    lim = None if backend == "closed_form" else InputLimits.symmetric(1.5, 2)
    sh = Shield(LAW, backend=backend, input_limits=lim, infeasible="relax", name="s1")
    ref = sh.step(*ARGS)
    for other in (copy.deepcopy(sh), pickle.loads(pickle.dumps(sh))):
        assert other is not sh and other._lock is not sh._lock
        got = other.step(*ARGS)
        assert got.u_b.tolist() == ref.u_b.tolist() and got.status is ref.status
        assert other.name == "s1" and other.infeasible == "relax" and other.backend_name == sh.backend_name
    assert sh.step(*ARGS).u_b.tolist() == ref.u_b.tolist()  # the original still works


def test_region_and_law_deepcopy_and_pickle():
    reg = region.circle()
    law = reg.law(K=2.0, C=0.5, alpha_max=3.0, activation="offset")
    kw = dict(x_a=[0.3, 0.1], x_h=[0.0, 0.0], alpha=0.5, alpha_dot=0.1, xh_dot=[0.0, 0.0], u_c=[1.0, 0.5])
    ref = law.step(**kw)
    for other in (copy.deepcopy(law), pickle.loads(pickle.dumps(law))):
        assert (other.K, other.C, other.alpha_max, other.activation) == (2.0, 0.5, 3.0, "offset")
        assert other.step(**kw).u_b.tolist() == ref.u_b.tolist()
    for r2 in (copy.deepcopy(reg), pickle.loads(pickle.dumps(reg))):
        assert r2.law(K=2.0, C=0.5, alpha_max=3.0, activation="offset").step(**kw).u_b.tolist() == \
            ref.u_b.tolist()


def test_lambda_region_copies_but_refuses_to_pickle_with_a_typed_error():
    reg = region.Region(lambda x_a, x_h: (x_h[0] - x_a[0]) ** 2 + 4 * (x_h[1] - x_a[1]) ** 2, SI, name="ell")
    law = reg.law(K=1.0, C=1.0, alpha_max=2.0)
    kw = dict(x_a=[0.3, 0.1], x_h=[0.0, 0.0], alpha=0.9, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[1.0, 0.5])
    assert copy.deepcopy(law).step(**kw).u_b.tolist() == law.step(**kw).u_b.tolist()
    with pytest.raises(CopyError, match="module level"):
        pickle.dumps(law)
    with pytest.raises(CopyError):
        pickle.dumps(Shield(law))


class _NoRecipe:
    """A row source of the user's that holds a compiled CasADi Function and has no recipe."""

    name = "nr"
    m = 2
    rate_names = ()

    def __init__(self):
        self.parameters = {}
        x = ca.SX.sym("x", 2)
        self.buffer = ca.Function("nr", [x], [x[0]]).buffer()  # SWIG handles: cannot be copied or pickled

    def rows(self, x, u_c, params=None, rates=None):
        return DEG.rows(x, u_c, params, rates)


def test_source_without_a_recipe_raises_a_typed_error():
    sh = Shield(_NoRecipe())
    with pytest.raises(CopyError, match="row source"):
        copy.deepcopy(sh)
    with pytest.raises(CopyError):
        pickle.dumps(sh)
    # a ZeroingBarrier has a recipe since issue 16: a lambda barrier copies, and refuses to pickle
    sh = Shield(DEG)
    args = ([2.0, 0.0], [0.0, 0.0])
    assert copy.deepcopy(sh).step(*args).u_b.tolist() == sh.step(*args).u_b.tolist()
    with pytest.raises(CopyError, match="module level"):
        pickle.dumps(sh)


# ---------------------------------------------------------------------------
# item 9 (the shield's part): InputLimits and hard
# ---------------------------------------------------------------------------


BAD_LIMITS = [True, [True, 1.0], np.array([True, False]), np.array([1.0, 2.0], dtype=object), 1j, [1.0, 2j],
              np.array([1 + 0j, 2]), "1.0", [None, 1.0], {"a": 1}]


@pytest.mark.parametrize("bad", BAD_LIMITS)
def test_input_limits_refuse_bools_objects_and_complex(bad):
    with pytest.raises(ShapeError):
        InputLimits.make(-1.0, bad, 2)
    with pytest.raises(ShapeError):
        Shield(LAW, input_limits=(bad, 1.0))


def test_input_limits_accept_ints_and_numpy_reals():
    lim = InputLimits.make(np.array([-1, -2]), [np.float32(1.0), 3], 2)
    assert lim == ((-1.0, -2.0), (1.0, 3.0)) and all(type(v) is float for v in lim.lower + lim.upper)


def test_hard_as_a_bare_string_is_refused():
    with pytest.raises(ShapeError, match="list or tuple"):
        Shield([LAW, DEG], hard="circle", infeasible="relax")
    with pytest.raises(ShapeError):
        Shield([LAW, DEG], hard=[1], infeasible="relax")
    sh = Shield([LAW, DEG], hard=["circle"], infeasible="relax", m=2)
    assert sh.hard == ("circle",)


# ---------------------------------------------------------------------------
# issue 16 (the shield's part): the relax weight in the problem's own units
# ---------------------------------------------------------------------------


class _ACC:
    """Adaptive cruise control, one row: h = gap - T v >= 0 with input the force u (N).

    State (gap, v, v_lead); v' = u / M. The row h' + gamma h >= 0 on the correction u_b:
    (T / M) u_b <= v_lead - v + gamma h - (T / M) u_c.
    """

    name = "acc"
    m = 1
    n = 3
    parameters: dict[str, int] = {}  # noqa: RUF012
    M, T, GAMMA = 1650.0, 1.8, 1.0

    def row_values(self, x, u_c, params, rates):
        gap, v, vl = x
        hh = gap - self.T * v
        a = self.T / self.M
        return [([a], vl - v + self.GAMMA * hh - a * u_c[0])]

    def rows(self, x, u_c, params=None, rates=None):
        from hcbf_qp.barrier import ConstraintRow

        ((a, b),) = self.row_values(x, u_c, params, rates)
        return (ConstraintRow(np.array(a), b, self.name, 0.0, {}),)


@pytest.mark.parametrize("backend", QP_BACKENDS[:3])
def test_relax_weight_scales_with_the_problem_acc(backend):
    acc = _ACC()
    brake = 0.3 * acc.M * 9.81  # 4,856 N
    lim = InputLimits.make(-brake, brake, 1)
    x = [30.0, 20.0, 10.0]  # closing at 10 m/s, 6 m inside the time gap: needs u <= -14,667 N
    (((a,), b),) = acc.row_values(x, [0.0], {}, {})
    assert b / a < -brake  # infeasible within the limits
    sol = Shield(acc, input_limits=lim, infeasible="relax", backend=backend).step(x, [0.0])
    assert sol.status is Status.RELAXED
    assert sol.u_a[0] == pytest.approx(-brake, rel=1e-6)  # brakes with all it has
    assert sol.slack["acc"] == pytest.approx(a * (-brake) - b, rel=1e-5)  # the least violation
    # a fixed 1e4 per unit of violation (the former default) gives up on the row: a few newtons
    weak = Shield(acc, input_limits=lim, infeasible="relax", backend=backend, relax_weight=1e4).step(x, [0.0])
    assert abs(weak.u_a[0]) < 0.01 * brake


def test_relax_weight_default_is_scale_free():
    # the same problem with the force in N, daN and kN: the same braking (in its units). (With
    # the force in mN, inputs of 5e6, the backends themselves fail: the certificate says so.)
    acc = _ACC()
    brake = 0.3 * acc.M * 9.81
    x = [30.0, 20.0, 10.0]
    out = []
    for unit in (1.0, 1e1, 1e3):
        class Scaled(_ACC):
            def row_values(self, x, u_c, params, rates, unit=unit):
                ((a, b),) = _ACC.row_values(self, x, [u_c[0] * unit], params, rates)
                return [([a[0] * unit], b)]

        lim = InputLimits.make(-brake / unit, brake / unit, 1)
        sol = Shield(Scaled(), input_limits=lim, infeasible="relax", backend=QP_BACKENDS[0]).step(x, [0.0])
        out.append(sol.u_a[0] * unit)
    assert out == pytest.approx([-brake] * 3, rel=1e-6)
    assert math.isfinite(out[0])


@pytest.mark.parametrize("limits", [None, InputLimits.symmetric(5.0, 2)])
def test_fused_and_closed_form_solutions_report_the_rows_and_no_slack(limits):
    routes = [Shield(LAW, backend="closed_form")] if limits is None else []
    if "casadi_daqp" in AVAILABLE:
        routes.append(Shield(LAW, backend="casadi_daqp", input_limits=limits))
    general = Shield(LAW, backend=QP_BACKENDS[0], input_limits=limits)
    general._fused = None
    ref = run(general)
    for sh in routes:
        sol = run(sh)
        assert sol.slack == {} and sol.slack_penalty == 0.0
        if sh.backend_name == "closed_form":
            assert sol.solve_time == 0.0 and sol.backend_status is Status.OPTIMAL
        (row,) = sol.rows
        (want,) = ref.rows
        assert row.name == want.name and row.a == pytest.approx(want.a, rel=1e-12) and row.b == pytest.approx(
            want.b, rel=1e-12)

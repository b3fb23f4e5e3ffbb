"""The general QP layer: equalities, infinite rows, sparse input, shapes, preparation, verdicts.

Regression tests of issue 17 (findings 1-4) and of issue 10 items 8 and 9 (backend part);
each reproducer failed before the change that fixed it.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.sparse as spa

from hcbf_qp.errors import InvalidInputError, SolverNotAvailableError, UnsupportedProblemError
from hcbf_qp.qp import QPProblem, Status, diagnose_infeasibility
from hcbf_qp.solvers import available_backends, get_backend
from hcbf_qp.solvers.base import Backend, failure, finish, result
from hcbf_qp.solvers.prepare import FAR_RATIO, prepare

BACKENDS = available_backends()
GENERAL = [n for n in BACKENDS if n != "closed_form"]
_INF = math.inf


def _solve(name, p, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return get_backend(name, **kw).solve(p)


# -- issue 17, finding 1: PIQP outside its stated tolerance ---------------------------------

FIVE = QPProblem(
    [[1, 1, 0, 0, 0], [1, 3, 0, -1, 0], [0, 0, 3, 0, 0], [0, -1, 0, 3, -1], [0, 0, 0, -1, 1]],
    -np.ones(5), -np.eye(5), -2 * np.ones(5),
)
"""x >= 2 with x* = (2, 2, 2, 2, 3): x4's bound weakly active (multiplier 0)."""


@pytest.mark.parametrize("name", GENERAL)
def test_five_variable_weakly_active_problem_is_exact(name):
    sol = _solve(name, FIVE)
    assert sol.status is Status.OPTIMAL, sol.message
    # was 3.8e-6 (PIQP) and 1.3e-5 (Clarabel), reported OPTIMAL
    assert np.abs(sol.x - [2, 2, 2, 2, 3]).max() <= get_backend(name).tolerance
    assert np.abs(sol.x - [2, 2, 2, 2, 3]).max() <= 1e-9


# -- finding 2: PIQP MAX_ITER with one far-inactive row -------------------------------------


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("h", [1e6, 1e11])
def test_far_inactive_row_is_solved(name, h):
    sol = _solve(name, QPProblem(np.eye(2), [0, 0], G=[[1, 0]], h=[h]))
    assert sol.status is Status.OPTIMAL, sol.message  # PIQP: MAX_ITER before
    assert np.abs(sol.x).max() <= 1e-12
    assert sol.z is not None and sol.z.shape == (1,) and abs(sol.z[0]) <= 1e-12


def test_far_row_screening_is_checked_at_the_answer():
    """A 'far' row that does bind is restored: the screened answer violates it, so solve again."""
    # the length scale is 1 (x* of the unconstrained problem would be 1e9 away); a row at 1e5
    # counts as far, yet binds: min (x - 1e9)^2 s.t. x <= 1e5
    p = QPProblem([[1.0]], [-1e9], [[1.0]], [1e5])
    pr = prepare(p, screen=True)
    sol = _solve("piqp", p)
    assert sol.status is Status.OPTIMAL and abs(sol.x[0] - 1e5) <= 1e-6 * 1e5
    assert abs(sol.z[0] - (1e9 - 1e5)) <= 1e-6 * 1e9
    assert pr.far is None or sol.extras.get("far_rows_rechecked")
    # a row truly far is screened: FAR_RATIO times the scale away
    p2 = QPProblem(np.eye(2), [1.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], [2 * FAR_RATIO, 0.5])
    pr2 = prepare(p2, screen=True)
    assert pr2.far is not None and pr2.far.tolist() == [0] and pr2.problem.r == 1


# -- finding 3: Clarabel's false verdicts, checked for every backend in one place -------------


@pytest.mark.parametrize("name", GENERAL)
def test_clarabel_false_infeasible_reproducer(name):
    p = QPProblem(np.eye(2), [0, 0], G=[[1, 0], [1, 1], [-1, -1]], h=[1e11, 1, -1])
    assert diagnose_infeasibility(p) == ()
    sol = _solve(name, p)
    assert sol.status is Status.OPTIMAL, sol.message  # Clarabel: INFEASIBLE before
    assert np.abs(sol.x - 0.5).max() <= get_backend(name).tolerance


CLARABEL_DUAL_INF = QPProblem(
    [[2.58246381, 1.59109001, 0.21462452], [1.59109001, 1.40723828, 0.53091914],
     [0.21462452, 0.53091914, 0.65712521]],
    [0.02842224, 0.54671299, -0.73645409],
    [[-0.48211931, 0.59884621, 0.03972211], [-0.29245675, -0.78190846, -0.25719224],
     [0.00814218, -0.27560291, 1.29406381]],
    [1.00672432e+00, 1.00000000e+12, 1.00000000e+08],
)
"""P positive definite, yet Clarabel said DualInfeasible (one of 471 in 3000 random problems
with rows at 1e6..1e13)."""


@pytest.mark.parametrize("name", GENERAL)
def test_clarabel_false_dual_infeasible_reproducer(name):
    ref = _solve("quadprog", CLARABEL_DUAL_INF)
    assert ref.status is Status.OPTIMAL
    sol = _solve(name, CLARABEL_DUAL_INF)
    assert sol.status is Status.OPTIMAL, sol.message
    assert np.abs(sol.x - ref.x).max() <= get_backend(name).tolerance * max(1.0, np.abs(ref.x).max())


class _Liar(Backend):
    """A backend that says what it is told (to prove the verdict checks can fail)."""

    name = "liar"
    kind = "active-set"
    tolerance = 1e-9
    description = "test double"

    def __init__(self, status: Status, x=None) -> None:
        super().__init__()
        self.said, self.x = status, x

    def _solve(self, problem, x0):
        if self.x is None:
            return failure(self, self.said, f"liar says {self.said.value}")
        return result(self, problem, self.said, self.x)


def test_false_infeasible_is_refuted_for_any_backend():
    p = QPProblem(np.eye(2), [0, 0], G=[[1.0, 1.0]], h=[1.0])
    sol = _Liar(Status.INFEASIBLE).solve(p)
    assert sol.status is Status.NUMERICAL_ERROR and sol.extras["refuted"] == "infeasible"
    assert "phase-one LP" in sol.message and sol.x is None
    # a true claim stands
    bad = QPProblem(np.eye(2), [0, 0], G=[[1.0, 1.0], [-1.0, -1.0]], h=[-1.0, -1.0])
    assert _Liar(Status.INFEASIBLE).solve(bad).status is Status.INFEASIBLE


def test_false_unbounded_is_refuted_for_any_backend():
    definite = QPProblem(np.eye(2), [1.0, 0.0])
    sol = _Liar(Status.DUAL_INFEASIBLE).solve(definite)
    assert sol.status is Status.NUMERICAL_ERROR and "positive definite" in sol.message
    # semidefinite but bounded: the null direction e1 is stopped by the bound
    semi = QPProblem([[1.0, 0.0], [0.0, 0.0]], [0.0, -1.0], ub=[_INF, 3.0])
    sol = _Liar(Status.DUAL_INFEASIBLE).solve(semi)
    assert sol.status is Status.NUMERICAL_ERROR and "no direction of descent" in sol.message
    # truly unbounded: the claim stands
    free = QPProblem([[1.0, 0.0], [0.0, 0.0]], [0.0, -1.0])
    assert _Liar(Status.DUAL_INFEASIBLE).solve(free).status is Status.DUAL_INFEASIBLE


def test_undecided_failure_on_an_infeasible_problem_gets_the_proven_verdict():
    bad = QPProblem(np.eye(2), [0, 0], A=[[1.0, 1.0], [2.0, 2.0]], b=[1.0, 3.0])
    sol = _Liar(Status.MAX_ITER).solve(bad)
    assert sol.status is Status.INFEASIBLE and sol.extras["confirmed"] == "infeasible"
    unb = QPProblem([[1.0, 0.0], [0.0, 0.0]], [0.0, -1.0], [[1.0, 0.0]], [1.0])
    assert _Liar(Status.NUMERICAL_ERROR).solve(unb).status is Status.DUAL_INFEASIBLE
    ok = QPProblem(np.eye(2), [0, 0], G=[[1.0, 1.0]], h=[1.0])
    assert _Liar(Status.MAX_ITER).solve(ok).status is Status.MAX_ITER  # feasible: stays undecided


def test_an_infeasible_optimum_is_not_returned():
    bad = QPProblem(np.eye(2), [0, 0], A=[[1.0, 1.0], [2.0, 2.0]], b=[1.0, 3.0])
    sol = _Liar(Status.OPTIMAL, np.array([0.5, 0.5])).solve(bad)
    assert sol.status is Status.INFEASIBLE and sol.x is None


# -- finding 4: equalities, infinite rows, sparse input, shapes ------------------------------

EQ = QPProblem(np.diag([2.0, 4.0, 2.0]), [-2.0, 0.0, 0.0], [[0.0, 0.0, 1.0]], [10.0], lb=[-5, -5, -5],
               A=[[1.0, 1.0, 1.0]], b=[1.0])
"""min x0^2 - 2 x0 + 2 x1^2 + x2^2 s.t. x0 + x1 + x2 = b (b = 1 here). By hand: stationarity
2 x0 - 2 + y = 0, 4 x1 + y = 0, 2 x2 + y = 0 gives x = (1 - y/2, -y/4, -y/2), and the equality
1 - 5 y / 4 = b; the row x2 <= 10 and the bounds -5 stay inactive."""


def _eq_exact():
    # b = 1: y = 0
    return np.array([1.0, 0.0, 0.0]), np.array([0.0])


@pytest.mark.parametrize("name", GENERAL)
def test_equality_rows_through_every_backend(name):
    x, _ = _eq_exact()
    sol = _solve(name, EQ)
    assert sol.status is Status.OPTIMAL, sol.message
    assert np.abs(sol.x - x).max() <= get_backend(name).tolerance
    # a binding equality: x0 + x1 + x2 = 4 -> y = -(4 - 1) / (5/4) = -12/5
    p = QPProblem(EQ.P, EQ.q, EQ.G, EQ.h, EQ.lb, A=EQ.A, b=[4.0])
    yv = -12.0 / 5.0
    xe = np.array([1 - yv / 2, -yv / 4, -yv / 2])
    sol = _solve(name, p)
    assert sol.status is Status.OPTIMAL, sol.message
    assert np.abs(sol.x - xe).max() <= get_backend(name).tolerance * 4
    assert sol.y is not None and abs(sol.y[0] - yv) <= max(1e-6, 100 * get_backend(name).tolerance)


def test_equalities_are_native_on_active_set_backends():
    """DAQP gets sense 5 rows (not two inequalities), quadprog meq, CasADi lba = uba."""
    from hcbf_qp.solvers.daqp_ import DAQP_EQUALITY, daqp_data

    _, _, A, bu, bl, sense = daqp_data(EQ)
    assert A.shape == (2, 3) and sense.tolist() == [0, 0, 0, 0, DAQP_EQUALITY]
    assert bu[-1] == bl[-1] == 1.0
    b = get_backend("daqp_native")
    b.solve(EQ)
    assert b._ws.A.shape == (2, 3) and b._ws.sense[-1] == DAQP_EQUALITY
    if "casadi_daqp" in BACKENDS:
        c = get_backend("casadi_daqp")
        c.solve(EQ)
        assert c._ws.lba[-1] == c._ws.uba[-1] == 1.0 and c._ws.lba.shape == (2,)


def test_closed_form_refuses_equalities():
    with pytest.raises(UnsupportedProblemError, match="equality"):
        get_backend("closed_form").solve(QPProblem(np.eye(2), [0, 0], A=[[1, 1]], b=[1]))


def test_problem_with_equalities_is_described_and_diagnosed():
    p = QPProblem(np.eye(2), [0, 0], G=[[1, 1]], h=[0], A=[[1, 1]], b=[1], eq_names=["total"])
    assert p.me == 1 and p.structure.me == 1 and "total : 1 x0 + 1 x1 = 1" in p.describe()
    assert p.residuals([0.5, 0.5]) == pytest.approx(1.0)  # row violated by 1
    assert p.residuals([0.0, 0.0]) == pytest.approx(1.0)  # equality violated by 1
    assert diagnose_infeasibility(p) == ("row0", "total")
    assert p.active_constraints([0.0, 0.0]) == ("row0", "total")
    assert p.to_qpsolvers().A.shape == (1, 2)


@pytest.mark.parametrize("name", BACKENDS)
def test_infinite_rows_are_dropped_and_get_zero_multipliers(name):
    p = QPProblem(np.eye(2), [-2.0, 0.0], [[1.0, 0.0], [5.0, 1.0], [0.0, 1.0]], [1.0, _INF, _INF],
                  lb=[-_INF, -_INF], ub=[_INF, _INF])
    sol = _solve(name, p)
    assert sol.status is Status.OPTIMAL, sol.message
    assert np.abs(sol.x - [1.0, 0.0]).max() <= get_backend(name).tolerance
    assert sol.z is not None and sol.z.shape == (3,)
    assert abs(sol.z[0] - 1.0) <= max(1e-9, 100 * get_backend(name).tolerance)
    assert sol.z[1] == 0.0 and sol.z[2] == 0.0
    assert p.active_constraints(sol.x) == ("row0",)
    pr = prepare(p)
    assert pr.problem.r == 1 and pr.rows.tolist() == [0]


def test_h_minus_inf_refused_and_lb_ub_infinite_accepted():
    from hcbf_qp.errors import OutOfRangeError

    with pytest.raises(OutOfRangeError, match="h="):
        QPProblem(np.eye(1), [0], [[1.0]], [-_INF])
    p = QPProblem(np.eye(2), [1.0, -1.0], lb=[-_INF, -_INF], ub=[_INF, _INF])
    assert not p.has_finite_bounds
    for name in BACKENDS:
        sol = _solve(name, p)
        assert sol.status is Status.OPTIMAL and np.abs(sol.x - [-1.0, 1.0]).max() <= 1e-9


SPARSE_P = spa.csc_matrix(np.diag([2.0, 2.0, 2.0]))
SPARSE_G = spa.csr_matrix([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@pytest.mark.parametrize("name", BACKENDS)
def test_sparse_input_and_column_vectors(name):
    p = QPProblem(SPARSE_P, np.array([[-2.0], [0.0], [4.0]]), SPARSE_G, np.array([[0.5], [1.0]]),
                  lb=np.full((3, 1), -10.0), ub=np.full((3, 1), 10.0))
    assert p.sparse_input and p.q.shape == (3,) and p.h.shape == (2,) and p.lb.shape == (3,)
    be = get_backend(name)
    if not be.supports(p):
        pytest.skip(f"{name}: finite bounds")
    sol = _solve(name, p)
    assert sol.status is Status.OPTIMAL, sol.message
    # x0 = 1 capped at 0.5; x2 = -2 capped by -x2 <= 1 -> x2 >= -1
    assert np.abs(sol.x - [0.5, 0.0, -1.0]).max() <= be.tolerance


def test_sparse_kept_sparse_for_sparse_backends():
    from hcbf_qp.solvers.clarabel_ import ClarabelBackend
    from hcbf_qp.solvers.daqp_ import DaqpBackend

    p = QPProblem(SPARSE_P, [0, 0, 0], SPARSE_G, [1, 1], A=spa.csr_matrix([[1.0, 1.0, 1.0]]), b=[1.0])
    assert spa.issparse(ClarabelBackend().prepare(p).P) and spa.issparse(ClarabelBackend().prepare(p).A)
    assert not spa.issparse(DaqpBackend().prepare(p).P)
    assert not spa.issparse(ClarabelBackend().prepare(QPProblem(np.eye(2), [0, 0], [[1, 1]], [1])).P)


def test_warm_start_column_vector():
    sol = get_backend("osqp").solve(QPProblem(np.eye(2), [1, 1]), warm_start=np.zeros((2, 1)))
    assert sol.status is Status.OPTIMAL


# -- row and objective scaling inside backend.solve --------------------------------------------


@pytest.mark.parametrize("weight", [1e-8, 1e8])
@pytest.mark.parametrize("name", GENERAL)
def test_objective_weight_does_not_move_the_answer(name, weight):
    """Issue 10 item 2 at the backend level: a scalar weight leaves x* and scales the duals."""
    p0 = QPProblem(np.diag([1.0, 0.5]), [-1.0, -1.0], [[1.0, 1.0], [2.0, -1.0]], [1.0, 0.5],
                   lb=[-1.0, -1.0], ub=[1.0, 1.0])
    ref = _solve("quadprog", p0)
    p = QPProblem(p0.P * weight, p0.q * weight, p0.G, p0.h, p0.lb, p0.ub)
    sol = _solve(name, p)
    assert sol.status is Status.OPTIMAL, sol.message  # osqp_native was 23 % off at 1e-8
    assert np.abs(sol.x - ref.x).max() <= get_backend(name).tolerance
    assert np.abs(sol.z / weight - ref.z).max() <= max(1e-6, 100 * get_backend(name).tolerance)


def test_prepare_scales_by_powers_of_two_and_maps_back_exactly():
    p = QPProblem(np.eye(2) * 1e-6, [1e-6, 0.0], [[1e5, 0.0], [0.0, 3.0]], [1e5, 2.0])
    pr = prepare(p)
    assert pr.changed and math.frexp(pr.sigma)[0] == 0.5
    assert pr.row_scale is not None and pr.row_scale[1] == 1.0 and math.frexp(pr.row_scale[0])[0] == 0.5
    np.testing.assert_array_equal(pr.problem.G[0] / pr.row_scale[0], p.G[0])  # exact
    z, _, _ = pr.unmap(np.array([1.0, 1.0]), None, None)
    assert z.tolist() == [pr.row_scale[0] / pr.sigma, 1.0 / pr.sigma]
    assert prepare(QPProblem(np.eye(2), [1.0, 0.0], [[1.0, 0.5]], [1.0])).changed is False


# -- issue 10 item 8: osqp_native MAX_ITER on an ordinary relaxed step ----------------------


RELAXED = QPProblem(
    np.diag([2.0, 2.0, 0.02]), [0.0, 0.0, 1e4], [[0.19082493, -0.13373363, -0.06588815]], [-1.0],
    lb=[-1.53299266, -0.50276409, 0.0], ub=[1.46700734, 2.49723591, _INF],
)
"""The relaxed QP of the issue's shield step (slack x2 with l1 penalty 1e4)."""


@pytest.mark.parametrize("name", ["osqp_native", "osqp"])
def test_osqp_solves_the_relaxed_step_qp(name):
    ref = _solve("daqp_native", RELAXED)
    sol = _solve(name, RELAXED)
    assert sol.status is Status.OPTIMAL, sol.message  # MAX_ITER (20000 iterations) before
    assert np.abs(sol.x - ref.x).max() <= 1e-6 * max(1.0, np.abs(ref.x).max())
    assert sol.iterations < 20000


def test_osqp_native_relaxed_shield_step():
    from hcbf_qp import region
    from hcbf_qp.shield import InputLimits, Shield

    law = region.circle().law(K=1.0, C=1.0, alpha_max=2.0)
    args = ([0.7852856998801061, -0.5145271594807843], [0.03299265548804131, -0.9972359091458436],
            {"x_h": [-0.6628117243543556, 0.5003262584935471], "alpha": 0.34232912951313377},
            {"x_h": [0.1, 0.0], "alpha": -0.1})
    out = {}
    for be in ("osqp_native", "daqp_native"):
        sh = Shield(law, backend=be, input_limits=InputLimits.symmetric(1.5, 2), infeasible="relax")
        out[be] = sh.step(*args)  # osqp_native raised SolverError (MAX_ITER) before
    assert out["osqp_native"].status is Status.RELAXED
    assert np.abs(out["osqp_native"].u_b - out["daqp_native"].u_b).max() <= 1e-6


# -- issue 10 item 9 (backend part): options refused when built; broken backends -------------


@pytest.mark.parametrize("name", ["osqp_native", "osqp"])
def test_bad_option_value_refused_when_built(name):
    with pytest.raises(InvalidInputError, match="max_iter"):
        get_backend(name, max_iter=-5)
    get_backend(name, max_iter=50)  # a legal value is fine


@pytest.mark.parametrize("name, options", [("piqp", {"eps_abs": -1.0}), ("clarabel", {"max_iter": -1}),
                                           ("daqp_native", {"iter_limit": -3})])
def test_bad_option_values_of_other_backends(name, options):
    if name not in BACKENDS:
        pytest.skip(f"{name} not installed")
    try:
        b = get_backend(name, **options)
    except (InvalidInputError, OverflowError, TypeError) as exc:
        assert isinstance(exc, InvalidInputError), exc
        return
    # accepted by the solver: then it must still answer a problem honestly
    sol = b.solve(QPProblem(np.eye(2), [1.0, 1.0], [[1.0, 1.0]], [-1.0]))
    assert sol.status is not Status.SOLVER_ERROR


def test_shield_refuses_bad_backend_options_at_construction():
    from hcbf_qp import region
    from hcbf_qp.shield import InputLimits, Shield

    law = region.circle().law(K=1.0, C=1.0, alpha_max=2.0)
    with pytest.raises(InvalidInputError, match="max_iter"):
        Shield(law, backend="osqp_native", input_limits=InputLimits.symmetric(1.5, 2),
               backend_options={"max_iter": -5})


def test_installed_but_broken_backend_is_a_typed_error(monkeypatch):
    import importlib

    real = importlib.import_module

    def broken(name, package=None):
        if name == "osqp":
            raise OSError("libosqp.so: cannot open shared object file: No such file or directory")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", broken)
    with pytest.raises(SolverNotAvailableError) as info:
        get_backend("osqp_native")
    msg = str(info.value)
    assert "osqp_native" in msg and "libosqp.so" in msg and "OSError" in msg
    assert info.value.backend == "osqp_native" and isinstance(info.value, ImportError)
    assert isinstance(info.value.__cause__, OSError)


def test_finish_never_raises_on_a_raw_failure():
    b = get_backend("daqp_native")
    p = QPProblem(np.eye(2), [0, 0])
    out = finish(b, p, failure(b, Status.SOLVER_ERROR, "x"))
    assert out.status is Status.SOLVER_ERROR and out.x is None

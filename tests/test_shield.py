"""The CBF-QP shield: the paper's law through every backend, limits, slack, policies, faults."""

from __future__ import annotations

import itertools
import math
import zlib

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hcbf_qp import dynamics, paper, region, solvers
from hcbf_qp.barrier import ZeroingBarrier
from hcbf_qp.errors import (
    InfeasibleError,
    InvalidInputError,
    NonFiniteInputError,
    ShapeError,
    SolverError,
    SolverNotAvailableError,
    UnknownNameError,
    UnsupportedProblemError,
)
from hcbf_qp.qp import Status
from hcbf_qp.shield import InputLimits, Shield

K, C, AMAX = 1.0, 1.0, 2.0
LAW = region.circle().law(K=K, C=C, alpha_max=AMAX)
QP_BACKENDS = [b for b in solvers.available_backends() if b != "closed_form"]
ALL_BACKENDS = ["closed_form", *QP_BACKENDS]
SHIELDS = {b: Shield(LAW, backend=b) for b in ALL_BACKENDS}


def exact_qp(P, q, A, b):
    """Brute-force KKT enumeration of min 1/2 x'Px + q'x s.t. A x <= b (small problems)."""
    k = P.shape[0]
    best = None
    for size in range(0, min(k, A.shape[0]) + 1):
        for S in itertools.combinations(range(A.shape[0]), size):
            S = list(S)
            AS = A[S]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            rhs = np.concatenate([-q, b[S]])
            try:
                sol = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(A @ x <= b + 1e-9) and np.all(lam >= -1e-9):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0] - 1e-12:
                    best = (val, x)
    return None if best is None else best[1]


def case(rng, where="any"):
    alpha = float(rng.uniform(0.2, 1.5))
    x_h = rng.normal(size=2)
    ang = rng.uniform(0, 2 * np.pi)
    frac = {
        "inside": rng.uniform(0, 0.95),
        "outside": rng.uniform(1.05, 3),
        "boundary": 1 - 10.0 ** rng.uniform(-12, -3),
        "any": rng.uniform(0, 2),
    }[where]
    x_a = x_h - frac * alpha * np.array([math.cos(ang), math.sin(ang)])
    return dict(
        x_a=x_a.tolist(),
        x_h=x_h.tolist(),
        alpha=alpha,
        alpha_dot=float(rng.normal()),
        xh_dot=rng.normal(size=2).tolist(),
        u_c=(2 * rng.normal(size=2)).tolist(),
    )


def step(shield, c, **kw):
    return shield.step(
        c["x_a"],
        c["u_c"],
        {"x_h": c["x_h"], "alpha": c["alpha"]},
        {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]},
        **kw,
    )


def reference(c):
    return paper.proposed_law(**c, K=K, C=C, alpha_max=AMAX)


# ---------------------------------------------------------------------------
# the paper's one-row problem through every backend
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ALL_BACKENDS)
@pytest.mark.parametrize("where", ["inside", "outside", "boundary"])
def test_every_backend_reproduces_the_paper_law(backend, where):
    sh = SHIELDS[backend]
    rng = np.random.default_rng(zlib.crc32(f"{backend}:{where}".encode()))  # the same cases in every process
    tol = sh.tolerance
    for _ in range(40):
        c = case(rng, where)
        ref = reference(c)
        sol = step(sh, c)
        assert sol.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE), sol
        scale = max(1.0, float(np.abs(ref.u_b).max()))
        err = float(np.abs(sol.u_b - ref.u_b).max())
        assert err <= 100 * tol * scale, (backend, c, sol.u_b, ref.u_b)
        if backend == "closed_form":
            assert err <= 1e-12 * scale
            assert (sol.active_rows == ("circle",)) == ref.intervenes
        np.testing.assert_allclose(sol.u_a, np.array(c["u_c"]) + sol.u_b)


@settings(max_examples=300)
@given(st.integers(0, 2**32 - 1))
def test_closed_form_shield_equals_paper_law(seed):
    c = case(np.random.default_rng(seed))
    ref = reference(c)
    sol = step(SHIELDS["closed_form"], c)
    assert np.abs(sol.u_b - ref.u_b).max() <= 1e-12 * max(1.0, float(np.abs(ref.u_b).max()))


def test_build_is_inspectable_and_solvable_without_the_shield():
    rng = np.random.default_rng(1)
    sh = Shield(LAW, backend="casadi_daqp" if "casadi_daqp" in QP_BACKENDS else QP_BACKENDS[0])
    c = case(rng, "inside")
    prob = sh.build(
        c["x_a"],
        c["u_c"],
        {"x_h": c["x_h"], "alpha": c["alpha"]},
        {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]},
    )
    text = str(prob)
    assert "circle" in text and "u_b0" in text
    assert prob.row_names == ("circle",) and prob.k == 2 and prob.r == 1
    # the built problem solved by an independent backend gives the step's answer
    sol = solvers.get_backend("closed_form").solve(prob)
    np.testing.assert_allclose(sol.x, step(sh, c).u_b, atol=1e-8)
    np.testing.assert_allclose(sol.x, reference(c).u_b, atol=1e-8)
    # and the Solution keeps its own problem
    assert step(sh, c).problem.row_names == ("circle",)


def test_solution_fields():
    c = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
    sol = step(SHIELDS["closed_form"], c)
    assert sol.status is Status.OPTIMAL and sol.backend == "closed_form"
    assert sol.active_rows == ("circle",) and sol.slack == {} and sol.slack_penalty == 0.0
    assert sol.rows[0].name == "circle" and sol.total_time > 0
    assert sol.policy == "" and sol.infeasible_rows == ()
    assert "OPTIMAL" in repr(sol)


# ---------------------------------------------------------------------------
# input limits, weights, reference objective: against a brute-force exact QP
# ---------------------------------------------------------------------------

LIMITS = InputLimits.make([-1.5, -0.5], [0.8, 2.0], 2)


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_input_limits_against_exact_qp(backend):
    sh = Shield(LAW, backend=backend, input_limits=LIMITS, infeasible="relax")
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        c = case(rng)
        c["u_c"] = rng.uniform(-0.4, 0.4, size=2).tolist()  # inside the limits
        prob = sh.build(
            c["x_a"],
            c["u_c"],
            {"x_h": c["x_h"], "alpha": c["alpha"]},
            {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]},
        )
        A = np.vstack([prob.G, np.eye(2), -np.eye(2)])
        b = np.concatenate([prob.h, prob.ub, -prob.lb])
        x = exact_qp(np.array(prob.P), np.array(prob.q), A, b)
        sol = step(sh, c)
        if x is None:
            assert sol.status is Status.RELAXED
            continue
        checked += 1
        assert sol.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)
        assert np.abs(sol.u_b - x).max() <= 100 * sh.tolerance * max(1, np.abs(x).max())
        u = sol.u_a
        assert np.all(u >= np.array(LIMITS.lower) - 1e-6) and np.all(u <= np.array(LIMITS.upper) + 1e-6)
    assert checked > 20


@pytest.mark.parametrize("backend", ["closed_form", *QP_BACKENDS[:3]])
def test_weighted_reference_objective(backend):
    W = np.array([[2.0, 0.3], [0.3, 0.5]])
    sh = Shield(LAW, backend=backend, objective="reference", weight=W)
    rng = np.random.default_rng(3)
    for _ in range(30):
        c = case(rng)
        u_ref = rng.normal(size=2)
        prob = sh.build(
            c["x_a"],
            c["u_c"],
            {"x_h": c["x_h"], "alpha": c["alpha"]},
            {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]},
            u_ref=u_ref,
        )
        np.testing.assert_allclose(prob.P, 2 * W)
        np.testing.assert_allclose(prob.q, 2 * W @ (np.array(c["u_c"]) - u_ref))
        x = exact_qp(np.array(prob.P), np.array(prob.q), prob.G, prob.h)
        sol = step(sh, c, u_ref=u_ref)
        assert np.abs(sol.u_b - x).max() <= max(1e-10, 100 * sh.tolerance) * max(1, np.abs(x).max())
    with pytest.raises(InvalidInputError, match="u_ref"):
        step(sh, case(rng))


def test_diagonal_weight_closed_form_matches_qp():
    rng = np.random.default_rng(4)
    a = Shield(LAW, backend="closed_form", weight=[3.0, 0.5])
    b = Shield(LAW, backend=QP_BACKENDS[0], weight=[3.0, 0.5])
    for _ in range(30):
        c = case(rng)
        assert np.abs(step(a, c).u_b - step(b, c).u_b).max() <= 100 * b.tolerance * 10


# ---------------------------------------------------------------------------
# several barriers, soft rows, policies
# ---------------------------------------------------------------------------

SI2 = dynamics.single_integrator(2)


def obstacle(radius=0.5):
    """Keep out of a disc around a moving obstacle p_o: h = |x - p_o|^2 - r^2 >= 0."""
    return ZeroingBarrier.from_function(
        lambda x, p_o: ca.sumsqr(x - p_o) - radius**2, SI2, {"p_o": 2}, gamma=5.0, name="obstacle"
    )


OBST = obstacle()


def two_row_step(sh, x, u_c, x_h, p_o, po_dot=(0.0, 0.0), **kw):
    return sh.step(
        x,
        u_c,
        {"x_h": x_h, "alpha": 1.0, "p_o": p_o},
        {"x_h": [0.0, 0.0], "alpha": 0.0, "p_o": list(po_dot)},
        **kw,
    )


@pytest.mark.parametrize("backend", QP_BACKENDS)
def test_two_barriers_against_exact_qp(backend):
    sh = Shield([LAW, OBST], backend=backend)
    assert sh.row_names == ("circle", "obstacle")
    rng = np.random.default_rng(11)
    for _ in range(25):
        x = rng.normal(size=2)
        x_h = x + rng.normal(size=2) * 0.5
        p_o = x + rng.normal(size=2)
        if np.linalg.norm(p_o - x) < 0.6:
            continue
        u_c = rng.normal(size=2) * 2
        prob = sh.build(
            x,
            u_c,
            {"x_h": x_h, "alpha": 1.0, "p_o": p_o},
            {"x_h": [0.0, 0.0], "alpha": 0.0, "p_o": [0.0, 0.0]},
        )
        xs = exact_qp(np.array(prob.P), np.array(prob.q), prob.G, prob.h)
        sol = two_row_step(sh, x, u_c, x_h, p_o)
        assert np.abs(sol.u_b - xs).max() <= 100 * sh.tolerance * max(1, np.abs(xs).max())
        # active rows are those holding with equality at the exact answer
        exact_active = {nm for nm, g, hh in zip(prob.row_names, prob.G, prob.h) if g @ xs - hh > -1e-7}
        weak = {nm for nm in exact_active if abs(prob.G[0] @ xs) < 1e-9}
        assert exact_active <= set(sol.active_rows) | weak


def infeasible_setup(**kw):
    # F-AC drives at 3 m/s toward an obstacle 2 cm from contact that comes at 2 m/s; the vehicle
    # can reverse at only 0.05 m/s: h' >= -gamma h needs u_0 <= -1.9 m/s, the limits allow -0.05.
    lim = InputLimits.make([-0.05, -0.05], [3.0, 3.0], 2)
    return Shield([LAW, OBST], backend=QP_BACKENDS[0], input_limits=lim, **kw)


def infeasible_args():
    return dict(x=[0.0, 0.0], u_c=[3.0, 0.0], x_h=[0.0, 0.0], p_o=[0.52, 0.0], po_dot=(-2.0, 0.0))


def _perturbed_relax(sh, delta):
    """Make the relax workspace return its true answer moved by ``delta``, still claimed OPTIMAL."""
    kern = sh._relax_kernel
    true_solve = kern.solve_raw

    def lying():
        status, x, msg, t = true_solve()
        return status, [v + (delta[i] if i < len(delta) else 0.0) for i, v in enumerate(x)], msg, t

    kern.solve_raw = lying
    return sh


@pytest.mark.parametrize("policy", ["accept", "raise", "human"])
def test_inaccurate_relaxed_answer_keeps_its_verdict(policy):
    # regression: a relaxed answer the optimality check rejects was reported RELAXED, its reason
    # overwritten and on_inaccurate skipped. Moving u_1 off the optimum (0 there: nothing pushes it)
    # keeps every row and bound satisfied but breaks stationarity.
    sh = _perturbed_relax(
        infeasible_setup(infeasible="relax", hard=("circle",), on_inaccurate=policy), [0.0, 1e-3]
    )
    if policy == "raise":
        with pytest.raises(SolverError, match="inaccurate") as info:
            two_row_step(sh, **infeasible_args())
        assert info.value.status is Status.OPTIMAL_INACCURATE
        return
    sol = two_row_step(sh, **infeasible_args(), u_h=[0.0, 0.0])
    if policy == "human":
        assert sol.status is Status.FALLBACK and sol.backend_status is Status.OPTIMAL_INACCURATE
        return
    assert sol.status is Status.OPTIMAL_INACCURATE
    assert "relaxed: obstacle" in sol.message and "claimed optimal but is not" in sol.message
    # the unperturbed workspace gives the RELAXED answer on the same step
    assert two_row_step(infeasible_setup(infeasible="relax", hard=("circle",)), **infeasible_args()).status \
        is Status.RELAXED


def test_infeasible_raise_names_the_conflict():
    sh = infeasible_setup()
    with pytest.raises(InfeasibleError) as info:
        two_row_step(sh, **infeasible_args())
    err = info.value
    assert err.status is Status.INFEASIBLE
    assert "obstacle" in err.rows and "u_min[0]" in err.rows
    assert "obstacle" in str(err) and "u_min[0]" in str(err)


def test_infeasible_relax_keeps_hard_rows_and_limits():
    sh = infeasible_setup(infeasible="relax", hard=("circle",))
    sol = two_row_step(sh, **infeasible_args())
    assert sol.status is Status.RELAXED and sol.policy == "relax"
    assert sol.backend_status is Status.INFEASIBLE
    assert sol.slack["obstacle"] > 0 and "circle" not in sol.slack  # a hard row carries no slack
    # guarantee: limits hold, hard rows hold, the relaxed row is violated by exactly its slack
    u = sol.u_a
    assert np.all(u >= -0.05 - 1e-6) and np.all(u <= 3.0 + 1e-6)
    rows = {r.name: r for r in sol.rows}
    assert np.dot(rows["circle"].a, sol.u_b) <= rows["circle"].b + 1e-6
    viol = np.dot(rows["obstacle"].a, sol.u_b) - rows["obstacle"].b
    assert viol == pytest.approx(sol.slack["obstacle"], abs=1e-5)
    assert sol.infeasible_rows and "obstacle" in sol.infeasible_rows
    sig = sol.slack["obstacle"]
    rho = sh._relax_kernel.slack_weights[list(sh._relax_kernel.slack_rows).index(1)]  # the derived weight
    assert sol.slack_penalty == pytest.approx(rho * (sig + 1e-6 * sig**2), rel=1e-9)
    fixed = infeasible_setup(infeasible="relax", hard=("circle",), relax_weight=1e4)
    sol = two_row_step(fixed, **infeasible_args())
    sig = sol.slack["obstacle"]
    assert sol.slack_penalty == pytest.approx(1e4 * (sig + 1e-6 * sig**2), rel=1e-9)


def test_infeasible_relax_with_only_hard_conflict_raises():
    sh = infeasible_setup(infeasible="relax", hard=("obstacle",))
    with pytest.raises(InfeasibleError, match="hard"):
        two_row_step(sh, **infeasible_args())


def test_infeasible_human_fallback_clips_to_limits():
    sh = infeasible_setup(infeasible="human")
    sol = two_row_step(sh, **infeasible_args(), u_h=[5.0, -1.0])
    assert sol.status is Status.FALLBACK and sol.policy == "human"
    np.testing.assert_allclose(sol.u_a, [3.0, -0.05])  # clipped to the limits: the only guarantee
    assert "obstacle" in sol.infeasible_rows
    with pytest.raises(InvalidInputError, match="u_h"):
        two_row_step(sh, **infeasible_args())


def test_soft_row_slack_and_penalty():
    # the circle row made soft: with a small weight the law is traded against effort
    c = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
    hard = step(SHIELDS[QP_BACKENDS[0]], c)
    soft = step(Shield(LAW, backend=QP_BACKENDS[0], soft={"circle": 1e-3}), c)
    assert soft.slack["circle"] > 0
    assert np.linalg.norm(soft.u_b) < np.linalg.norm(hard.u_b)
    assert soft.slack_penalty == pytest.approx(1e-3 * soft.slack["circle"] ** 2, rel=1e-6)
    # an exact (l1) penalty above the multiplier enforces the row: slack 0, the hard answer
    exact = step(Shield(LAW, backend=QP_BACKENDS[0], soft={"circle": 1e4}, slack_kind="l1"), c)
    assert exact.slack["circle"] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(exact.u_b, hard.u_b, atol=1e-5)


# ---------------------------------------------------------------------------
# solver faults: reported with their status, never swallowed
# ---------------------------------------------------------------------------


def _faulty(sh, result):
    sh._fused = None  # the general path's kernel is the one made faulty (a native shield is fused too)
    sh._kernel.solve_raw = lambda: result
    return sh


@pytest.mark.parametrize("status", [Status.MAX_ITER, Status.NUMERICAL_ERROR, Status.SOLVER_ERROR])
def test_backend_failure_raises_with_status(status):
    sh = _faulty(Shield(LAW, backend=QP_BACKENDS[0]), (status, None, "injected", 0.0))
    c = case(np.random.default_rng(0))
    with pytest.raises(SolverError) as info:
        step(sh, c)
    assert info.value.status is status and "injected" in str(info.value)


def test_backend_failure_human_policy():
    sh = _faulty(
        Shield(LAW, backend=QP_BACKENDS[0], on_failure="human"), (Status.MAX_ITER, None, "injected", 0.0)
    )
    c = case(np.random.default_rng(0))
    sol = step(sh, c, u_h=[0.1, 0.2])
    assert sol.status is Status.FALLBACK and sol.backend_status is Status.MAX_ITER
    np.testing.assert_allclose(sol.u_a, [0.1, 0.2])


def test_wrong_answer_is_reported_inaccurate():
    c = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
    sh = _faulty(Shield(LAW, backend=QP_BACKENDS[0]), (Status.OPTIMAL, [0.0, 0.0], "lies", 0.0))
    sol = step(sh, c)
    assert sol.status is Status.OPTIMAL_INACCURATE and "primal feasibility" in sol.message


# ---------------------------------------------------------------------------
# validation and compile-once
# ---------------------------------------------------------------------------


def test_construction_errors():
    with pytest.raises(UnsupportedProblemError, match="closed form"):
        Shield([LAW, OBST], backend="closed_form")
    with pytest.raises(UnsupportedProblemError, match="closed form"):
        Shield(LAW, backend="closed_form", input_limits=LIMITS)
    with pytest.raises(UnknownNameError, match="backend"):
        Shield(LAW, backend="cplex_magic")
    with pytest.raises(UnknownNameError, match="soft"):
        Shield(LAW, soft={"nope": 1.0})
    with pytest.raises(UnknownNameError, match="infeasible"):
        Shield(LAW, infeasible="ignore")
    with pytest.raises(InvalidInputError, match="weight"):
        Shield(LAW, weight=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(InvalidInputError, match="distinct names"):
        Shield([LAW, LAW])
    with pytest.raises(ShapeError, match="input_limits"):
        Shield(LAW, input_limits=3.0)


def test_missing_backend_install_hint(monkeypatch):
    monkeypatch.setattr(solvers, "is_available", lambda name: False)
    with pytest.raises(SolverNotAvailableError, match="pip install"):
        solvers.get_backend("daqp_native")


@pytest.mark.parametrize("backend", ["closed_form", QP_BACKENDS[0]])
def test_step_errors_are_typed(backend):
    sh = SHIELDS[backend]
    p = {"x_h": [1.0, 0.0], "alpha": 1.0}
    r = {"x_h": [0.0, 0.0], "alpha": 0.0}
    with pytest.raises(NonFiniteInputError, match="x"):
        sh.step([math.nan, 0.0], [0.0, 0.0], p, r)
    with pytest.raises(ShapeError, match="u_c"):
        sh.step([0.0, 0.0], [0.0, 0.0, 0.0], p, r)
    with pytest.raises(NonFiniteInputError, match="x_h"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [math.inf, 0.0], "alpha": 1.0}, r)
    with pytest.raises(InvalidInputError, match="alpha"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [1.0, 0.0]}, r)
    with pytest.raises(InvalidInputError, match="alpha"):
        sh.step([0.0, 0.0], [0.0, 0.0], p, {"x_h": [0.0, 0.0]})  # a rate is never silently dropped
    with pytest.raises(InvalidInputError, match="alpha"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [1.0, 0.0], "alpha": 9.0}, r)  # above alpha_max
    with pytest.raises(ShapeError, match="x_h"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [1.0, 0.0, 0.0], "alpha": 1.0}, r)


def test_multi_source_params_are_checked():
    sh = Shield([LAW, OBST], backend=QP_BACKENDS[0])
    with pytest.raises(UnknownNameError, match="p_x"):
        sh.step(
            [0.0, 0.0],
            [0.0, 0.0],
            {"x_h": [1.0, 0.0], "alpha": 1.0, "p_x": [2.0, 0.0]},
            {"x_h": [0.0, 0.0], "alpha": 0.0, "p_o": [0.0, 0.0]},
        )
    with pytest.raises(InvalidInputError, match="p_o"):
        sh.step(
            [0.0, 0.0],
            [0.0, 0.0],
            {"x_h": [1.0, 0.0], "alpha": 1.0, "p_o": [2.0, 0.0]},
            {"x_h": [0.0, 0.0], "alpha": 0.0},
        )


@pytest.mark.parametrize("backend", ["closed_form", *[b for b in QP_BACKENDS if b.startswith("casadi")]])
def test_no_casadi_graph_or_workspace_built_per_step(backend, monkeypatch):
    sh = Shield(LAW, backend=backend)
    c = case(np.random.default_rng(0))
    step(sh, c)  # anything lazy is built now

    def forbidden(*a, **k):
        raise AssertionError("built inside the control loop")

    monkeypatch.setattr(ca.Function, "buffer", forbidden)
    monkeypatch.setattr(ca.SX, "sym", forbidden)
    monkeypatch.setattr(ca.MX, "sym", forbidden)
    for name in ("Function", "conic", "qpsol", "nlpsol"):
        monkeypatch.setattr(ca, name, forbidden)
    rng = np.random.default_rng(1)
    for _ in range(50):
        step(sh, case(rng))


# ---------------------------------------------------------------------------
# the fused step (one compiled Function: region row + QP + check)
# ---------------------------------------------------------------------------

CONIC = [b for b in QP_BACKENDS if b.startswith("casadi_")]


@pytest.mark.parametrize("backend", CONIC)
@pytest.mark.parametrize("config", ["plain", "limits", "reference"])
def test_fused_step_equals_the_general_path(backend, config):
    kw = {"plain": {}, "limits": {"input_limits": LIMITS},
          "reference": {"objective": "reference", "weight": [2.0, 0.5]}}[config]
    fused = Shield(LAW, backend=backend, infeasible="relax", **kw)
    general = Shield(LAW, backend=backend, infeasible="relax", **kw)
    general._fused = None
    assert fused._fused is not None
    rng = np.random.default_rng(17)
    for _ in range(60):
        c = case(rng)
        if config == "limits":
            c["u_c"] = rng.uniform(-0.4, 0.4, size=2).tolist()
        extra = {"u_ref": rng.normal(size=2).tolist()} if config == "reference" else {}
        a, b = step(fused, c, **extra), step(general, c, **extra)
        if b.status is Status.RELAXED:  # infeasible with the limits: the fused path hands over
            assert a.status is Status.RELAXED
            continue
        if backend == "casadi_qpoases" and Status.OPTIMAL_INACCURATE in (a.status, b.status):
            continue  # qpOASES' hot start: flagged, never passed off as optimal
        assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
        assert np.abs(a.u_b - b.u_b).max() <= 100 * fused.tolerance * max(1.0, np.abs(b.u_b).max())
        assert set(a.active_rows) == set(b.active_rows) or np.abs(b.u_b).max() < 1e-9
        assert a.rows[0].b == pytest.approx(b.rows[0].b, rel=1e-12, abs=1e-12)


def test_fused_step_hands_unusual_input_to_the_validating_path():
    sh = Shield(LAW, backend="casadi_daqp") if "casadi_daqp" in CONIC else None
    if sh is None:
        pytest.skip("casadi_daqp not available")
    r = {"x_h": [0.0, 0.0], "alpha": 0.0}
    with pytest.raises(NonFiniteInputError, match="x_h"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [math.nan, 0.0], "alpha": 1.0}, r)
    with pytest.raises(ShapeError, match="x_h"):
        sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [True, 0.0], "alpha": 1.0}, r)
    # an int radius is fine (validated path), the same answer as the float one
    a = sh.step([0.0, 0.0], [-1.0, 0.0], {"x_h": [1.0, 0.0], "alpha": 1}, r)
    b = sh.step([0.0, 0.0], [-1.0, 0.0], {"x_h": [1.0, 0.0], "alpha": 1.0}, r)
    np.testing.assert_allclose(a.u_b, b.u_b, atol=1e-12)


def test_no_solver_banner_or_print(capfd):
    for backend in CONIC:
        sh = Shield(LAW, backend=backend)
        c = case(np.random.default_rng(2))
        step(sh, c)
        with pytest.raises(NonFiniteInputError):  # NaN never reaches (and never makes print) a solver
            sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [math.nan, 0.0], "alpha": 1.0},
                    {"x_h": [0.0, 0.0], "alpha": 0.0})
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_fast_paths_never_shift_a_wrong_length_or_accept_bools():
    # a 2-D shape parameter: a 3-vector x_h with a 1-vector axes has the right total length
    import casadi as _ca

    def s(x_a, x_h, axes):
        d = x_a - x_h
        return (d[0] / axes[0]) ** 2 + (d[1] / axes[1]) ** 2

    reg = region.Region(s, dynamics.single_integrator(2), theta={"axes": 2}, constant=("axes",))
    law = reg.law(K=1.0, C=1.0, alpha_max=2.0)
    del _ca
    for backend in ["closed_form", *CONIC]:
        sh = Shield(law, backend=backend)
        r = {"x_h": [0.0, 0.0], "alpha": 0.0}
        with pytest.raises(ShapeError, match="x_h"):
            sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": [0.0, 0.0, 1.0], "alpha": 1.0, "axes": [2.0]}, r)
        with pytest.raises(ShapeError, match="x_h"):
            sh.step([0.0, 0.0], [0.0, 0.0], {"x_h": (True, 0.0), "alpha": 1.0, "axes": [2.0, 1.0]}, r)
        ok = sh.step([0.0, 0.0], [1.0, 0.0], {"x_h": [0.5, 0.0], "alpha": 1.0, "axes": [2.0, 1.0]}, r)
        assert ok.status is Status.OPTIMAL


def test_fused_path_takes_numpy_scalars():
    if not CONIC:
        pytest.skip("no CasADi conic backend")
    sh = Shield(LAW, backend=CONIC[0])
    assert sh._fused is not None
    p, r = {"x_h": [0.3, 0.1], "alpha": 0.5}, {"x_h": [0.0, 0.0], "alpha": -0.05}
    ref = sh._fused([0.0, 0.0], [1.0, 0.5], p, r, None)
    got = sh._fused([0.0, 0.0], [1.0, 0.5], {"x_h": np.array([0.3, 0.1]), "alpha": np.float64(0.5)},
                    {"x_h": [0.0, 0.0], "alpha": np.float64(-0.05)}, None)
    assert ref is not None and got == ref  # compiled path taken, same answer bit for bit


def test_fused_path_reports_its_time():
    if not CONIC:
        pytest.skip("no CasADi conic backend")
    sh = Shield(LAW, backend=CONIC[0])
    sol = step(sh, case(np.random.default_rng(3)))
    assert 0 < sol.solve_time <= sol.total_time


def test_inaccurate_answer_policies():
    c = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=1.5, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
    lie = (Status.OPTIMAL, [0.0, 0.0], "lies", 0.0)
    accept = _faulty(Shield(LAW, backend=QP_BACKENDS[0]), lie)
    assert step(accept, c).status is Status.OPTIMAL_INACCURATE
    strict = _faulty(Shield(LAW, backend=QP_BACKENDS[0], on_inaccurate="raise"), lie)
    with pytest.raises(SolverError, match="inaccurate") as info:
        step(strict, c)
    assert info.value.status is Status.OPTIMAL_INACCURATE
    human = _faulty(Shield(LAW, backend=QP_BACKENDS[0], on_inaccurate="human"), lie)
    sol = step(human, c, u_h=[0.2, 0.1])
    assert sol.status is Status.FALLBACK and sol.backend_status is Status.OPTIMAL_INACCURATE
    np.testing.assert_allclose(sol.u_a, [0.2, 0.1])
    with pytest.raises(UnknownNameError, match="on_inaccurate"):
        Shield(LAW, on_inaccurate="ignore")


def test_auto_prefers_the_fastest_general_backend():
    from hcbf_qp.shield import AUTO_PREFERENCE

    sh = Shield([LAW, OBST], backend="auto")
    expected = next(b for b in AUTO_PREFERENCE if b in solvers.available_backends())
    assert sh.backend_name == expected
    assert Shield(LAW).backend_name == "closed_form"

"""Every installed QP backend on the shared reference problems, the registry, the rules.

Parametrised over every backend of the registry; a backend that is not installed is
skipped with the reason and the install command (visible with ``-ra``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hcbf_qp import paper
from hcbf_qp import solvers as registry
from hcbf_qp.errors import (
    NonFiniteInputError,
    ShapeError,
    SolverNotAvailableError,
    UnknownNameError,
    UnsupportedProblemError,
)
from hcbf_qp.qp import QPProblem, QPSolution, Status
from hcbf_qp.solvers import REGISTRY, BackendSpec, available_backends, backend_info, get_backend
from hcbf_qp.solvers._qpsolvers import QpsolversBackend
from hcbf_qp.solvers.base import KINDS
from hcbf_qp.solvers.closed_form import ClosedFormBackend
from hcbf_qp.solvers.reference import get_reference, reference_problems

ALL = [s.name for s in REGISTRY]
PERSISTENT = [s.name for s in REGISTRY if s.persistent]
REFS = reference_problems()

_CACHE: dict[str, object] = {}


def backend_for(name: str):
    """A shared instance per backend (persistent ones also see every other test's data)."""
    if not registry.is_available(name):
        spec = next(s for s in REGISTRY if s.name == name)
        pytest.skip(f"backend {name!r} not installed: {spec.install}")
    if name not in _CACHE:
        _CACHE[name] = get_backend(name)
    return _CACHE[name]


def fresh(name: str):
    if not registry.is_available(name):
        spec = next(s for s in REGISTRY if s.name == name)
        pytest.skip(f"backend {name!r} not installed: {spec.install}")
    return get_backend(name)


def x_tol(backend, ref=None, x_ref=None) -> float:
    """Stated tolerance, x100 on badly scaled problems, relative to max(1, |x*|)."""
    t = backend.tolerance * (100.0 if ref is not None and ref.badly_scaled else 1.0)
    ref_x = x_ref if x_ref is not None else (ref.x if ref is not None else None)
    return t * max(1.0, float(np.max(np.abs(ref_x)))) if ref_x is not None else t


def check_invariants(sol: QPSolution, problem: QPProblem, backend) -> None:
    assert isinstance(sol, QPSolution)
    assert sol.backend == backend.name
    assert isinstance(sol.status, Status) and not sol.status.set_by_shield
    assert sol.found == (sol.x is not None) == sol.status.has_x
    if sol.found:
        assert sol.x.shape == (problem.k,) and np.isfinite(sol.x).all()
        assert math.isfinite(sol.objective) and math.isfinite(sol.primal_residual)
        assert sol.objective == pytest.approx(problem.objective(sol.x), rel=1e-12, abs=1e-12)
        assert sol.primal_residual == pytest.approx(problem.residuals(sol.x), abs=1e-15)
    for dual in (sol.z, sol.z_box):
        if dual is not None:
            assert np.isfinite(dual).all()
    assert sol.setup_time >= 0.0 and sol.solve_time >= 0.0


def check_kkt(sol: QPSolution, problem: QPProblem, tol: float) -> None:
    """Stationarity, dual feasibility and complementarity with the returned duals."""
    x = sol.x
    grad = problem.P @ x + problem.q
    scale = max(1.0, float(np.abs(problem.q).max()), float(np.abs(problem.P @ x).max()))
    if problem.r:
        assert sol.z is not None and sol.z.shape == (problem.r,)
        z = sol.z
        grad = grad + problem.G.T @ z
        scale = max(scale, float(np.abs(problem.G).max() * np.abs(z).max()))
        slack = problem.h - problem.G @ x
        assert (z >= -tol * scale).all()
        assert (np.abs(z * slack) <= tol * scale * max(1.0, float(np.abs(problem.h).max()))).all()
    if problem.has_finite_bounds:
        assert sol.z_box is not None and sol.z_box.shape == (problem.k,)
        zb = sol.z_box
        grad = grad + zb
        scale = max(scale, float(np.abs(zb).max()))
        lb = problem.lb if problem.lb is not None else np.full(problem.k, -np.inf)
        ub = problem.ub if problem.ub is not None else np.full(problem.k, np.inf)
        at_lb = np.abs(x - lb) <= 1e-6 * np.maximum(1.0, np.abs(lb))
        at_ub = np.abs(x - ub) <= 1e-6 * np.maximum(1.0, np.abs(ub))
        assert (zb[~at_lb] >= -tol * scale).all()  # negative only at an active lower bound
        assert (zb[~at_ub] <= tol * scale).all()  # positive only at an active upper bound
    assert np.abs(grad).max() <= tol * scale, f"stationarity residual {np.abs(grad).max():.3g}"


# --------------------------------------------------------------------------- registry


def test_registry_is_data_in_preference_order():
    names = [s.name for s in REGISTRY]
    assert len(set(names)) == len(names)
    assert names[0] == "closed_form"
    assert all(s.kind in KINDS for s in REGISTRY)
    assert set(available_backends()) <= set(names)
    assert list(available_backends()) == [n for n in names if n in available_backends()]
    assert "closed_form" in available_backends()


def test_backend_info_lists_every_backend():
    info = backend_info()
    assert [d["name"] for d in info] == ALL
    for d in info:
        assert set(d) >= {"available", "kind", "tolerance", "persistent", "install", "module", "class"}
        assert d["available"] == (d["name"] in available_backends())
        assert d["install"].startswith("pip install")


@pytest.mark.parametrize("name", ALL)
def test_registry_matches_backend_class(name):
    b = backend_for(name)
    spec = next(s for s in REGISTRY if s.name == name)
    assert (b.name, b.tolerance, b.persistent, b.kind, b.requires_definite) == (
        spec.name, spec.tolerance, spec.persistent, spec.kind, spec.requires_definite
    )
    assert b.description and type(b).__name__ == spec.cls


def test_unknown_backend_lists_known_ones():
    with pytest.raises(UnknownNameError) as info:
        get_backend("gurobi")
    msg = str(info.value)
    assert msg.startswith("name='gurobi': expected a backend name: one of closed_form, daqp_native,")
    assert all(n in msg for n in ALL)
    assert isinstance(info.value, ValueError)


def test_missing_backend_gives_install_command(monkeypatch):
    spec = next(s for s in REGISTRY if s.name == "daqp")
    fake = BackendSpec(**{**spec.__dict__, "requires": ("qpsolvers", "hcbf_definitely_not_installed_xyz")})
    monkeypatch.setitem(registry._BY_NAME, "daqp", fake)
    assert not registry.is_available("daqp")
    with pytest.raises(SolverNotAvailableError) as info:
        get_backend("daqp")
    expected = 'backend \'daqp\' is not installed: install it with `pip install "hcbf-qp[daqp]"`'
    assert str(info.value) == expected
    assert info.value.install == 'pip install "hcbf-qp[daqp]"'
    assert isinstance(info.value, ImportError)


def test_missing_casadi_plugin_is_unavailable(monkeypatch):
    spec = next(s for s in REGISTRY if s.name == "casadi_daqp")
    fake = BackendSpec(**{**spec.__dict__, "casadi_plugin": "no_such_plugin_xyz"})
    monkeypatch.setitem(registry._BY_NAME, "casadi_daqp", fake)
    assert not registry.is_available("casadi_daqp")
    with pytest.raises(SolverNotAvailableError, match="casadi"):
        get_backend("casadi_daqp")


def test_availability_imports_no_native_library_and_nothing_prints():
    """In a fresh interpreter: the registry imports no solver; HiGHS/qpOASES print nothing."""
    code = r"""
import json, sys
import hcbf_qp.solvers as s
names = s.available_backends()
native = [m for m in ("osqp", "daqp", "clarabel", "highspy", "proxsuite", "piqp", "quadprog",
                      "casadi", "qpsolvers") if m in sys.modules]
from hcbf_qp.qp import QPProblem
bad = QPProblem([[1.0, 0.0], [0.0, 1.0]], [0.0, 0.0], [[1.0, 1.0]], [-1.0], lb=[0.0, 0.0])
good = QPProblem([[1.0, 0.0], [0.0, 1.0]], [1.0, 0.0], [[1.0, 1.0]], [-1.0])
statuses = {}
for n in names:
    b = s.get_backend(n)
    statuses[n] = [b.solve(p).status.value for p in (good, bad) if b.supports(p)]
sys.stderr.write("RESULT" + json.dumps({"native": native, "statuses": statuses}) + "\n")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stderr.split("RESULT")[-1])
    assert result["native"] == []
    assert out.stdout == "", f"something printed on stdout: {out.stdout!r}"
    for name, st_ in result["statuses"].items():
        assert st_[0] == "optimal", name
        if len(st_) > 1:
            assert st_[1] == "infeasible", name


# --------------------------------------------------------------------------- options


@pytest.mark.parametrize("name", ALL)
def test_unknown_option_is_refused(name):
    backend_for(name)  # skip if missing
    with pytest.raises(UnknownNameError, match="not_an_option"):
        get_backend(name, not_an_option=1)


def test_options_override_defaults():
    if not registry.is_available("osqp"):
        pytest.skip("osqp missing")
    b = get_backend("osqp", eps_abs=1e-5)
    assert b.options["eps_abs"] == 1e-5 and b.options["polishing"] is True


# --------------------------------------------------------------------------- reference problems


@pytest.mark.parametrize("ref", REFS, ids=lambda r: r.name)
@pytest.mark.parametrize("name", ALL)
def test_reference_problem(name, ref):
    b = backend_for(name)
    p = ref.problem
    if not b.supports(p):
        with pytest.raises(UnsupportedProblemError):
            b.solve(p)
        return
    sol = b.solve(p)
    check_invariants(sol, p, b)
    assert sol.status is ref.status, f"{sol.status} ({sol.message})"
    if ref.status is Status.OPTIMAL:
        err = float(np.abs(sol.x - np.array(ref.x)).max())
        assert err <= x_tol(b, ref), f"max abs error {err:.3g} > {x_tol(b, ref):.3g}"
        assert sol.primal_residual <= 10 * b.tolerance * (100 if ref.badly_scaled else 1) * max(
            1.0, float(np.abs(p.G).max()) if p.r else 1.0
        )
    else:
        assert sol.x is None and sol.z is None and sol.objective is None


@pytest.mark.parametrize("ref", [r for r in REFS if r.status is Status.OPTIMAL], ids=lambda r: r.name)
@pytest.mark.parametrize("name", ALL)
def test_duals_satisfy_kkt(name, ref):
    b = backend_for(name)
    p = ref.problem
    if not b.supports(p):
        pytest.skip(f"{name} does not handle {ref.name}")
    sol = b.solve(p)
    assert sol.found
    if (p.r and sol.z is None) or (p.has_finite_bounds and sol.z_box is None):
        pytest.skip(f"{name} gives no duals")
    tol = 1e3 * b.tolerance * (100 if ref.badly_scaled else 1)
    check_kkt(sol, p, tol)
    if ref.z is not None:
        np.testing.assert_allclose(sol.z, ref.z, atol=tol * max(1.0, max(map(abs, ref.z))))
    if ref.z_box is not None:
        np.testing.assert_allclose(sol.z_box, ref.z_box, atol=tol * max(1.0, max(map(abs, ref.z_box))))


@pytest.mark.parametrize("name", ALL)
def test_backends_print_nothing(name, capfd):
    b = fresh(name)
    for ref in REFS:
        if b.supports(ref.problem):
            b.solve(ref.problem)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


@pytest.mark.parametrize("name", ALL)
def test_warm_start_gives_the_same_answer(name):
    b = backend_for(name)
    for ref in REFS:
        p = ref.problem
        if ref.status is not Status.OPTIMAL or not b.supports(p):
            continue
        for guess in (np.zeros(p.k), np.array(ref.x) + 0.3, np.full(p.k, -5.0)):
            sol = b.solve(p, warm_start=guess)
            assert sol.status is Status.OPTIMAL, (ref.name, sol.message)
            assert np.abs(sol.x - np.array(ref.x)).max() <= x_tol(b, ref)


@pytest.mark.parametrize("name", ALL)
def test_bad_warm_start_and_bad_problem_raise(name):
    b = backend_for(name)
    p = get_reference("min_norm_active").problem
    with pytest.raises(ShapeError, match=r"^warm_start=.*shape \(2,\)"):
        b.solve(p, warm_start=[1.0, 2.0, 3.0])
    with pytest.raises(NonFiniteInputError, match=r"^warm_start="):
        b.solve(p, warm_start=[np.nan, 0.0])
    with pytest.raises(ShapeError, match=r"^problem=.*QPProblem"):
        b.solve("not a problem")  # type: ignore[arg-type]


def test_closed_form_refuses_outside_its_class():
    b = ClosedFormBackend()
    with pytest.raises(UnsupportedProblemError, match=r"at most one row.*\(2 rows\)"):
        b.solve(get_reference("two_rows_corner").problem)
    with pytest.raises(UnsupportedProblemError, match=r"finite bounds lb\[x0\], lb\[x1\], ub\[x0\]"):
        b.solve(get_reference("box_active").problem)
    with pytest.raises(UnsupportedProblemError, match=r"P positive definite"):
        b.solve(get_reference("psd_singular").problem)


def test_closed_form_three_variables():
    b = ClosedFormBackend()
    P = np.diag([1.0, 2.0, 4.0])
    p = QPProblem(P, [0.0, 0.0, 0.0], [[1.0, 1.0, 1.0]], [-7.0])
    # x = -(b) P^-1 a / (a P^-1 a) with a P^-1 a = 1 + 0.5 + 0.25 = 1.75 -> x = -4 (1, 0.5, 0.25)
    sol = b.solve(p)
    np.testing.assert_allclose(sol.x, [-4.0, -2.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(sol.z, [4.0], atol=1e-12)


def test_closed_form_overflow_is_numerical_error():
    b = ClosedFormBackend()
    sol = b.solve(QPProblem([[0.5, 0.0], [0.0, 0.5]], [1e308, 0.0]))
    assert sol.status is Status.NUMERICAL_ERROR and sol.x is None


@given(
    st.floats(-10, 10), st.floats(-3, 3), st.floats(-3, 3), st.floats(-10, 10), st.floats(0.1, 10),
    st.floats(-2, 2), st.floats(-2, 2), st.floats(0.1, 5), st.floats(0.1, 5),
)
def test_closed_form_is_the_papers_human_assist_law(LfB, g0, g1, dB_dt, B, uh0, uh1, K, C):
    """eq. 3 as a QP: min 1/2 |u|^2 s.t. LgB u <= Q - I (Q = K B + C, I = LfB + LgB u_h + dB/dt)."""
    if abs(g0) + abs(g1) < 1e-3:
        return
    law = paper.human_assist_law(LfB=LfB, LgB=[g0, g1], dB_dt=dB_dt, B=B, u_h=[uh0, uh1], K=K, C=C)
    I = LfB + g0 * uh0 + g1 * uh1 + dB_dt
    Q = K * B + C
    sol = ClosedFormBackend().solve(QPProblem(np.eye(2), [0.0, 0.0], [[g0, g1]], [Q - I]))
    assert sol.status is Status.OPTIMAL
    np.testing.assert_allclose(sol.x, law.u, atol=1e-12 * max(1.0, float(np.abs(law.u).max())))
    assert (sol.z[0] > 0) == law.intervenes or abs(I - Q) < 1e-12


# --------------------------------------------------------------------------- agreement (hypothesis)

_random_qp = st.tuples(
    st.floats(0.5, 5.0), st.floats(0.5, 5.0), st.floats(0.0, math.pi),  # eigenvalues, rotation
    st.floats(-5, 5), st.floats(-5, 5),  # q
    st.floats(-3, 3), st.floats(-3, 3), st.floats(-5, 5),  # a, b
)


def _make(l1, l2, th, q0, q1, a0, a1, b):
    c, s = math.cos(th), math.sin(th)
    R = np.array([[c, -s], [s, c]])
    P = R @ np.diag([l1, l2]) @ R.T
    return QPProblem(0.5 * (P + P.T), [q0, q1], [[a0, a1]], [b], row_names=("cbf",))


KNOWN_FAILURES = {"highs": "kSolveError"}
"""Documented quirks (docs/solvers.md): HiGHS 1.16's QP solver stops with kSolveError
when the origin violates the row by a tiny amount (h / max|a| between about -1e-4 and
-1e-9), and on tiny coefficients returns wrong answers as kOptimal, which the backend's
KKT check reports as OPTIMAL_INACCURATE. Both are allowed here for HiGHS only, the first
only in that band; never a wrong OPTIMAL."""


@given(_random_qp)
def test_every_backend_agrees_with_closed_form(params):
    """Random well-conditioned 2-variable, 1-row QPs (cond(P) <= 10): all backends agree."""
    l1, l2, th, q0, q1, a0, a1, b = params
    if abs(a0) + abs(a1) < 0.1:
        a0 = 0.1
    p = _make(l1, l2, th, q0, q1, a0, a1, b)
    exact = ClosedFormBackend().solve(p)
    assert exact.status is Status.OPTIMAL
    h_scaled = float(p.h[0] / np.abs(p.G[0]).max())
    for name in available_backends():
        bk = _CACHE.get(name) or _CACHE.setdefault(name, get_backend(name))
        sol = bk.solve(p)
        if name in KNOWN_FAILURES and sol.message == KNOWN_FAILURES[name] and -1e-3 < h_scaled < 0:
            assert sol.status is Status.SOLVER_ERROR and sol.x is None
            continue
        if name in KNOWN_FAILURES and sol.status is Status.OPTIMAL_INACCURATE and "KKT" in sol.message:
            continue
        assert sol.status is Status.OPTIMAL, (name, sol.message)
        err = float(np.abs(sol.x - exact.x).max())
        assert err <= x_tol(bk, x_ref=exact.x), f"{name}: error {err:.3g}"


# --------------------------------------------------------------------------- persistent workspaces


def _stream(n, seed, bounds=False):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        l1, l2 = rng.uniform(0.5, 3.0, 2)
        P = np.diag([l1, l2])
        lb = ub = None
        if bounds:
            lb, ub = -rng.uniform(0.5, 2.0, 2), rng.uniform(0.5, 2.0, 2)
        h = rng.uniform(0.0, 2.0, 1) if bounds else rng.uniform(-2, 2, 1)  # x = 0 feasible with bounds
        out.append(QPProblem(P, rng.uniform(-3, 3, 2), rng.uniform(-2, 2, (1, 2)), h, lb=lb, ub=ub))
    return out


@pytest.mark.parametrize("name", PERSISTENT)
def test_persistent_same_answers_with_changing_data(name):
    b = fresh(name)
    problems = _stream(60, seed=3)
    first = None
    for i, p in enumerate(problems):
        sol = b.solve(p)
        exact = ClosedFormBackend().solve(p)
        assert sol.status is Status.OPTIMAL, sol.message
        assert np.abs(sol.x - exact.x).max() <= x_tol(b, x_ref=exact.x)
        assert sol.extras["resetup"] == (i == 0)
        if first is None:
            first = (sol, sol.x.copy())
    assert b.setups == 1
    sol0, x0 = first
    np.testing.assert_array_equal(sol0.x, x0)  # earlier results are not overwritten by later calls


@pytest.mark.parametrize("name", PERSISTENT)
def test_persistent_resetup_on_structure_change(name):
    b = fresh(name)
    one_row = get_reference("min_norm_active")
    two_rows = get_reference("two_rows_corner")
    seq = [one_row, get_reference("weighted_one_row"), two_rows, one_row, one_row]
    setups = []
    for ref in seq:
        sol = b.solve(ref.problem)
        assert sol.status is Status.OPTIMAL
        assert np.abs(sol.x - np.array(ref.x)).max() <= x_tol(b, ref)
        setups.append(sol.extras["setups"])
    assert setups == [1, 1, 2, 3, 3]


@pytest.mark.parametrize("name", PERSISTENT)
def test_persistent_recovers_after_failures(name):
    """Feasible, infeasible, feasible (same structure): the workspace is not poisoned."""
    b = fresh(name)
    feasible = QPProblem(np.eye(2), [1.0, 0.0], [[1.0, 1.0]], [-1.0], lb=[-5, -5], ub=[5, 5])
    infeasible = QPProblem(np.eye(2), [1.0, 0.0], [[1.0, 1.0]], [-1.0], lb=[0, 0], ub=[5, 5])
    zero_row = QPProblem(np.eye(2), [1.0, 0.0], [[0.0, 0.0]], [-1.0], lb=[-5, -5], ub=[5, 5])
    exact = get_backend("closed_form").solve(QPProblem(np.eye(2), [1.0, 0.0], [[1.0, 1.0]], [-1.0]))
    sequence = [(feasible, Status.OPTIMAL), (infeasible, Status.INFEASIBLE), (feasible, Status.OPTIMAL),
                (zero_row, Status.INFEASIBLE), (feasible, Status.OPTIMAL)]
    for p, expected in sequence:
        sol = b.solve(p)
        assert sol.status is expected, (sol.status, sol.message)
        if expected is Status.OPTIMAL:
            assert np.abs(sol.x - exact.x).max() <= x_tol(b, x_ref=exact.x)


@pytest.mark.parametrize("name", PERSISTENT)
def test_persistent_with_bounds_and_changing_P(name):
    b = fresh(name)
    ref = fresh("quadprog") if registry.is_available("quadprog") else fresh("daqp")
    for p in _stream(30, seed=5, bounds=True):
        sol, exact = b.solve(p), ref.solve(p)
        assert sol.status is exact.status is Status.OPTIMAL
        assert np.abs(sol.x - exact.x).max() <= x_tol(b, x_ref=exact.x)


# --------------------------------------------------------------------------- failures never escape


class _FakeDaqpModel:
    def __init__(self, mode):
        self.mode = mode

    def update(self, **kwargs):
        return 0

    def solve(self):
        if self.mode == "raise":
            raise RuntimeError("injected failure")
        return np.full(2, np.nan), np.nan, 1, {"lam": np.zeros(3), "iterations": 1}


def _inject(b, monkeypatch, mode):
    """Make backend ``b``'s native call raise or return NaN."""
    if isinstance(b, QpsolversBackend):
        import qpsolvers

        real = qpsolvers.solve_problem

        def fake(problem, solver, **kwargs):
            if mode == "raise":
                raise RuntimeError("injected failure")
            sol = real(problem, solver, **kwargs)
            sol.x = np.full(problem.q.shape, np.nan)
            return sol

        monkeypatch.setattr(qpsolvers, "solve_problem", fake)
    elif b.name == "osqp_native":
        from hcbf_qp.solvers import osqp_native

        def run(self):
            if mode == "raise":
                raise RuntimeError("injected failure")
            return 1, 1, 1, np.full(2, np.nan), np.zeros(1)

        monkeypatch.setattr(osqp_native._Workspace, "run", run)
    elif b.name == "daqp_native":
        b._ws.model = _FakeDaqpModel(mode)
    elif b.name.startswith("casadi_"):
        ws = b._ws

        def trigger():
            if mode == "raise":
                raise ValueError("injected failure")
            ws.x[:] = np.nan

        ws.trigger = trigger
    else:
        pytest.skip(f"{b.name} calls no external solver")


@pytest.mark.parametrize("mode", ["raise", "nan"])
@pytest.mark.parametrize("name", ALL)
def test_backend_failure_becomes_a_status(name, mode, monkeypatch):
    b = fresh(name)
    p = get_reference("min_norm_active").problem
    assert b.solve(p).status is Status.OPTIMAL  # builds the workspace of persistent backends
    _inject(b, monkeypatch, mode)
    sol = b.solve(p)
    check_invariants(sol, p, b)
    assert sol.x is None and not sol.found
    if mode == "raise":
        assert sol.status is Status.SOLVER_ERROR
        assert "injected failure" in sol.message
    else:
        assert sol.status is Status.NUMERICAL_ERROR
        assert "non-finite" in sol.message


# --------------------------------------------------------------------------- backend specific


def test_proxqp_ignores_warm_start_with_box_rows():
    b = backend_for("proxqp")
    for name in ("box_active", "row_and_box"):
        ref = get_reference(name)
        sol = b.solve(ref.problem, warm_start=np.array([5.0, -5.0]))
        assert sol.status is Status.OPTIMAL
        assert np.abs(sol.x - np.array(ref.x)).max() <= b.tolerance


def test_finish_judges_injected_answers_with_the_certificate():
    """finish() downgrades a wrong OPTIMAL whatever the backend said (answers injected)."""
    from hcbf_qp.solvers.base import failure, finish, result

    ref = get_reference("row_and_box")
    p, x = ref.problem, np.array(ref.x)
    z, zb = np.array(ref.z), np.array(ref.z_box)
    b = get_backend("daqp_native")

    def judge(xi, zi=None, zbi=None, polishing=False):
        return finish(b, p, result(b, p, Status.OPTIMAL, xi, z=zi, z_box=zbi), polishing=polishing)

    assert judge(x, z, zb).status is Status.OPTIMAL
    wrong = (
        (x, np.array([0.0]), zb, "stationarity"),  # wrong row multiplier
        (x, z, -zb, "sign"),  # wrong sign at the bound
        (x + np.array([-0.3, -0.3]), None, None, ""),  # feasible, suboptimal (multipliers recovered)
        (x + 10.0, None, None, "primal"),  # infeasible
    )
    for xi, zi, zbi, part in wrong:
        bad = judge(xi, zi, zbi)
        assert bad.status is Status.OPTIMAL_INACCURATE and "certificate fails" in bad.message, bad.message
        assert part in bad.message
        # with polishing on, the rescue either finds the exact optimum and multipliers or leaves
        # the downgrade: never an OPTIMAL that is not the optimum
        out = judge(xi, zi, zbi, polishing=True)
        if out.status is Status.OPTIMAL:
            assert out.extras.get("polished") and np.abs(out.x - x).max() <= 1e-12
            assert np.abs(out.z - z).max() <= 1e-12 and np.abs(out.z_box - zb).max() <= 1e-12
        else:
            assert out.status is Status.OPTIMAL_INACCURATE
    # failures pass through with their status, no x
    f = finish(b, p, failure(b, Status.TIME_LIMIT, "injected"))
    assert f.status is Status.TIME_LIMIT and f.x is None


def test_proxqp_false_infeasibility_is_refuted():
    """A feasible problem (x = 0 is feasible) that ProxQP alone calls primal infeasible."""
    b = backend_for("proxqp")
    p = QPProblem([[0.9687234192617353, 0.0], [0.0, 0.6206357192895546]],
                  [-3.144752983296859, 4.471600798640431], [[1.2557941276650353, 0.279766655291124]],
                  [1.2265894310528052], lb=[-1.5475709245227556, -1.3905573515745433],
                  ub=[1.2880105003337163, 1.0420606437272504])
    exact = backend_for("daqp_native").solve(p) if registry.is_available("daqp_native") else None
    sol = b.solve(p)
    assert sol.status is Status.OPTIMAL, sol.message
    assert sol.extras["false_infeasibility"] is True
    if exact is not None:
        assert np.abs(sol.x - exact.x).max() <= b.tolerance


def test_clarabel_solves_unconstrained_itself():
    b = backend_for("clarabel")
    sol = b.solve(get_reference("unconstrained").problem)
    assert sol.extras["native_status"] == "Solved"  # not qpsolvers' LSQR shortcut
    assert sol.z is None


def test_quadprog_and_highs_need_definite_P():
    for name in ("quadprog", "highs", "casadi_daqp"):
        if registry.is_available(name):
            with pytest.raises(UnsupportedProblemError, match="P positive definite"):
                get_backend(name).solve(get_reference("psd_singular").problem)


def test_daqp_recovers_exit_flag_on_failure():
    b = backend_for("daqp")
    assert b.solve(get_reference("unbounded").problem).extras["native_status"] == -3
    assert b.solve(get_reference("infeasible_row_vs_ub").problem).extras["native_status"] == -1


def test_osqp_native_fast_and_public_paths_agree():
    if not registry.is_available("osqp_native"):
        pytest.skip("osqp missing")
    fast, public = get_backend("osqp_native"), get_backend("osqp_native", fast_path=False)
    for p in _stream(20, seed=9, bounds=True):
        a, c = fast.solve(p), public.solve(p)
        assert a.extras["fast_path"] and not c.extras["fast_path"]
        assert np.abs(a.x - c.x).max() <= 1e-9


@pytest.mark.skipif("casadi_qpoases" not in available_backends(), reason="qpOASES plugin not installed")
def test_qpoases_hot_start_never_passes_a_wrong_answer_as_optimal():
    """CasADi hot-starts qpOASES; on this sequence it returns feasible, non-optimal points (after a
    row whose multiplier goes stale): every such answer must be flagged, never OPTIMAL."""
    from hcbf_qp.crosscheck import random_cases
    from hcbf_qp.region import circle
    from hcbf_qp.shield import Shield
    from hcbf_qp.solvers.base import finish
    from hcbf_qp.solvers.prepare import prepare

    sh = Shield(circle().law(K=1.0, C=1.0, alpha_max=2.0), backend="closed_form")
    be = get_backend("casadi_qpoases")
    exact = get_backend("closed_form")
    wrong = flagged = rescued = 0
    for c in random_cases(1000, seed=0):
        prob = sh.build(list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
                        {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
        ref = exact.solve(prob).x
        scale = 1e-6 * max(1.0, np.abs(ref).max())
        prep = prepare(prob, screen=False)
        raw = finish(be, prob, be._solve(prep.problem, None), prep, polishing=False)  # the bare answer
        if raw.x is not None and np.abs(raw.x - ref).max() > scale:
            wrong += 1
            assert raw.status is not Status.OPTIMAL, (c, raw.x, ref)
            flagged += 1
            sol = finish(be, prob, be._solve(prep.problem, None), prep)  # with the rescue polish
            if sol.status is Status.OPTIMAL:
                assert np.abs(sol.x - ref).max() <= scale and sol.extras.get("polished")
                rescued += 1
    assert wrong == flagged
    if wrong == 0:
        pytest.skip("qpOASES no longer shows its hot-start error on this sequence (update docs/solvers.md)")


@pytest.mark.skipif("piqp" not in available_backends(), reason="piqp not installed")
def test_piqp_prints_nothing_on_huge_rows(capfd):
    from hcbf_qp.qp import QPProblem

    p = QPProblem(2 * np.eye(2), np.zeros(2), np.array([[1e30, 2e30]]), np.array([5e31]))
    sol = get_backend("piqp").solve(p)
    assert sol.status is Status.OPTIMAL and np.abs(sol.x).max() < 1e-9
    out, err = capfd.readouterr()
    assert out == "" and err == ""

"""QPProblem, QPSolution, Status and diagnose_infeasibility: solver-independent properties."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import qpsolvers
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import linprog

from hcbf_qp.errors import (
    InvalidInputError,
    NonFiniteInputError,
    OutOfRangeError,
    ShapeError,
    UnknownNameError,
)
from hcbf_qp.qp import QPProblem, QPSolution, QPStructure, Status, diagnose_infeasibility
from hcbf_qp.solvers.reference import REFERENCE_NAMES, get_reference, reference_problems

I2 = np.eye(2)


# --------------------------------------------------------------------------- Status


def test_status_values_are_lowercase_strings():
    assert {s.value for s in Status} == {
        "optimal", "optimal_inaccurate", "infeasible", "dual_infeasible", "max_iter", "time_limit",
        "numerical_error", "solver_error", "not_solved", "relaxed", "fallback",
    }
    assert Status("infeasible") is Status.INFEASIBLE


def test_status_has_x_and_shield_values():
    with_x = {s for s in Status if s.has_x}
    assert with_x == {Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.RELAXED, Status.FALLBACK}
    assert {s for s in Status if s.set_by_shield} == {Status.RELAXED, Status.FALLBACK}


# --------------------------------------------------------------------------- QPProblem: building


def test_problem_stores_read_only_float_copies():
    P = np.array([[2.0, 0.0], [0.0, 2.0]])
    G = [[1, 1]]
    p = QPProblem(P, [-2, -2], G, [1], lb=[-1, -np.inf], ub=[1, np.inf])
    P[0, 0] = 99.0  # the caller's array is not shared
    assert p.P[0, 0] == 2.0
    for arr in (p.P, p.q, p.G, p.h, p.lb, p.ub):
        assert arr.dtype == np.float64
        assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        p.q[0] = 1.0
    assert (p.k, p.r) == (2, 1)


def test_problem_is_frozen():
    p = QPProblem(I2, [0, 0])
    with pytest.raises(AttributeError):
        p.q = np.zeros(2)  # type: ignore[misc]


def test_default_names_and_one_dimensional_row():
    p = QPProblem(I2, [0, 0], [3.0, 4.0], -5.0)
    assert p.G.shape == (1, 2) and p.h.shape == (1,)
    assert p.row_names == ("row0",)
    assert p.var_names == ("x0", "x1")


def test_zero_rows_mean_no_rows():
    p = QPProblem(I2, [0, 0], np.zeros((0, 2)), np.zeros(0))
    assert p.G is None and p.h is None and p.r == 0


def test_slight_asymmetry_is_symmetrised():
    p = QPProblem([[2.0, 1.0 + 1e-12], [1.0, 2.0]], [0, 0])
    assert p.P[0, 1] == p.P[1, 0]
    assert p.P[0, 1] == pytest.approx(1.0 + 0.5e-12, abs=1e-15)


def test_semidefinite_P_accepted():
    p = QPProblem([[1.0, 1.0], [1.0, 1.0]], [0, 0])
    assert p.k == 2


def test_structure_signature():
    p = QPProblem(I2, [0, 0], [[1, 1]], [1], lb=[0, -np.inf])
    assert p.structure == QPStructure(2, 1, (True, False), ())
    assert p.structure.has_bounds and p.has_finite_bounds
    q = QPProblem(I2, [1, 1], [[2, 3]], [4], lb=[5, -np.inf])
    assert q.structure == p.structure  # numbers differ, structure does not
    free = QPProblem(I2, [0, 0], lb=[-np.inf, -np.inf])
    assert not free.has_finite_bounds and free.bound_names == ()


@pytest.mark.parametrize(
    ("kwargs", "error", "pattern"),
    [
        ({"P": [[np.nan, 0], [0, 1]], "q": [0, 0]}, NonFiniteInputError, r"^P=.*expected finite real"),
        ({"P": I2, "q": [0, np.inf]}, NonFiniteInputError, r"^q=.*expected finite"),
        ({"P": np.eye(3), "q": [0, 0]}, ShapeError, r"^P=.*shape \(2, 2\).*got shape \(3, 3\)"),
        ({"P": I2, "q": []}, ShapeError, r"^q=.*non-empty"),
        ({"P": I2, "q": [[0, 0]]}, ShapeError, r"^q=.*shape \(k,\)"),
        ({"P": I2, "q": ["a", "b"]}, ShapeError, r"^q=.*got dtype"),
        ({"P": I2, "q": [True, False]}, ShapeError, r"^q=.*got dtype bool"),
        ({"P": [[1, 2], [0, 1]], "q": [0, 0]}, InvalidInputError, r"^P=.*symmetric.*max \|P - P\^T\| = 2"),
        ({"P": [[1, 0], [0, -1]], "q": [0, 0]}, InvalidInputError, r"^P=.*semidefinite.*eigenvalue -1"),
        ({"P": [[1, 2], [2, 1]], "q": [0, 0]}, InvalidInputError, r"positive semidefinite.*eigenvalue -1"),
        ({"P": np.diag([1.0, 2.0, -3.0]), "q": [0, 0, 0]}, InvalidInputError, r"eigenvalue -3"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]]}, InvalidInputError, r"^h=None: expected an array since G"),
        ({"P": I2, "q": [0, 0], "h": [1]}, InvalidInputError, r"^G=None: expected an array since h"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1, 1]], "h": [1]}, ShapeError, r"^G=.*shape \(r, 2\)"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]], "h": [1, 2]}, ShapeError, r"^h=.*\(1,\).*got shape \(2,\)"),
        ({"P": I2, "q": [0, 0], "G": [[1, np.nan]], "h": [1]}, NonFiniteInputError, r"^G="),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]], "h": [np.nan]}, NonFiniteInputError, r"^h="),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]], "h": [-np.inf]}, OutOfRangeError, r"^h=.*entries > -inf"),
        ({"P": I2, "q": [0, 0], "A": [[1, 1]]}, InvalidInputError, r"^b=.*since A is given"),
        ({"P": I2, "q": [0, 0], "b": [1]}, InvalidInputError, r"^A=.*since b is given"),
        ({"P": I2, "q": [0, 0], "A": [[1, 1]], "b": [np.inf]}, NonFiniteInputError, r"^b="),
        ({"P": I2, "q": [0, 0], "A": [[1, np.nan]], "b": [1]}, NonFiniteInputError, r"^A="),
        ({"P": I2, "q": [0, 0], "A": [[1, 1, 1]], "b": [1]}, ShapeError, r"^A=.*shape \(r, 2\)"),
        ({"P": I2, "q": [0, 0], "A": [[1, 1]], "b": [1, 2]}, ShapeError, r"^b=.*shape \(1,\)"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]], "h": [1], "A": [[1, 1]], "b": [1], "row_names": ["c"],
          "eq_names": ["c"]}, InvalidInputError, r"^eq_names=.*distinct from row_names"),
        ({"P": I2, "q": [[0, 0]]}, ShapeError, r"^q="),
        ({"P": I2, "q": [0, 0], "lb": [0, np.nan]}, NonFiniteInputError, r"^lb=.*without NaN"),
        ({"P": I2, "q": [0, 0], "lb": [0, np.inf]}, OutOfRangeError, r"^lb=.*entries < \+inf"),
        ({"P": I2, "q": [0, 0], "ub": [-np.inf, 0]}, OutOfRangeError, r"^ub=.*entries > -inf"),
        ({"P": I2, "q": [0, 0], "lb": [0, 2], "ub": [1, 1]}, OutOfRangeError,
         r"^lb=.*lb <= ub entrywise \(lb\[x1\] = 2 > ub\[x1\] = 1\)"),
        ({"P": I2, "q": [0, 0], "lb": [0, 0, 0]}, ShapeError, r"^lb=.*shape \(2,\)"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1]], "h": [1], "row_names": ("a", "b")}, ShapeError,
         r"^row_names=.*1 non-empty str.*got 2"),
        ({"P": I2, "q": [0, 0], "G": [[1, 1], [1, 0]], "h": [1, 1], "row_names": ("a", "a")},
         InvalidInputError, r"^row_names=.*distinct names \(repeated: a\)"),
        ({"P": I2, "q": [0, 0], "var_names": "xy"}, ShapeError, r"^var_names=.*sequence of 2 str"),
        ({"P": I2, "q": [0, 0], "var_names": ("x", "")}, ShapeError, r"^var_names=.*non-empty"),
    ],
)
def test_problem_validation_errors(kwargs, error, pattern):
    with pytest.raises(error, match=pattern) as info:
        QPProblem(**kwargs)
    assert isinstance(info.value, ValueError)  # every input error is also a ValueError


def test_validation_error_carries_argument():
    with pytest.raises(InvalidInputError) as info:
        QPProblem(I2, [0, 0], lb=[1, 0], ub=[0, 0])
    assert info.value.argument == "lb"


# --------------------------------------------------------------------------- QPProblem: evaluation


def test_objective_residuals_row_values():
    p = QPProblem([[2.0, 0.5], [0.5, 1.0]], [-1, 2], [[1, 1], [1, -1]], [1, 0], lb=[-1, -1], ub=[1, 1])
    x = np.array([0.5, -0.25])
    assert p.objective(x) == pytest.approx(0.5 * (2 * 0.25 + 2 * 0.5 * 0.5 * -0.25 + 0.0625) - 0.5 - 0.5)
    np.testing.assert_allclose(p.row_values(x), [0.25 - 1, 0.75])
    assert p.residuals(x) == pytest.approx(0.75)  # row 2: x0 - x1 = 0.75 > 0
    assert p.residuals([0.0, 0.0]) == 0.0
    assert p.residuals([2.0, 0.0]) == pytest.approx(2.0)  # x0 - x1 = 2 worst, x0 - ub = 1
    assert p.residuals([-3.0, -3.0]) == pytest.approx(2.0)  # lb by 2


def test_objective_three_variables_matches_formula():
    rng = np.random.default_rng(1)
    M = rng.normal(size=(3, 3))
    P = M @ M.T
    q = rng.normal(size=3)
    x = rng.normal(size=3)
    p = QPProblem(P, q)
    assert p.objective(x) == pytest.approx(0.5 * x @ P @ x + q @ x, rel=1e-12)


def test_evaluation_validates_x():
    p = QPProblem(I2, [0, 0])
    with pytest.raises(ShapeError, match=r"^x=.*shape \(2,\)"):
        p.residuals([1.0])
    with pytest.raises(NonFiniteInputError, match=r"^x="):
        p.objective([np.nan, 0.0])


@pytest.mark.parametrize("name", REFERENCE_NAMES)
def test_reference_answers_are_feasible_and_active_as_stated(name):
    ref = get_reference(name)
    if ref.x is None:
        return
    p = ref.problem
    assert p.residuals(ref.x) <= 1e-12
    assert set(p.active_constraints(ref.x)) == set(ref.active)


@pytest.mark.parametrize("name", REFERENCE_NAMES)
def test_reference_answers_satisfy_kkt(name):
    """The stated x* and duals satisfy P x + q + G'z + z_box = 0 (where duals are unique)."""
    ref = get_reference(name)
    if ref.x is None or (ref.problem.r and ref.z is None):
        return
    p = ref.problem
    x = np.array(ref.x)
    grad = p.P @ x + p.q
    if p.r:
        grad = grad + p.G.T @ np.array(ref.z)
    if ref.z_box is not None:
        grad = grad + np.array(ref.z_box)
    np.testing.assert_allclose(grad, 0.0, atol=1e-12)


def test_active_constraints_names():
    ref = get_reference("row_and_box")
    assert ref.problem.active_constraints(ref.x) == ("cbf", "ub[x0]")


# --------------------------------------------------------------------------- printing


def test_describe_prints_objective_rows_bounds():
    p = QPProblem([[2, 0], [0, 2]], [-2, 0.5], [[1, -2], [0, 3]], [1, -0.5], lb=[-1, -np.inf], ub=[1, 2],
                  row_names=("barrier", "u_limit"), var_names=("u0", "u1"))
    text = p.describe()
    assert str(p) == text
    assert text.splitlines()[0] == "QPProblem: 2 variables (u0, u1), 2 rows, 3 finite bounds"
    assert "P[u0] = [2, 0]   q[u0] = -2" in text
    assert "P[u1] = [0, 2]   q[u1] = 0.5" in text
    assert re.search(r"barrier\s+: 1 u0 - 2 u1 <= 1", text)
    assert re.search(r"u_limit\s+: 3 u1 <= -0.5", text)
    assert "-1 <= u0 <= 1" in text
    assert "u1 <= 2" in text
    assert "barrier" in repr(p) and "ub[u1]" in repr(p)


def test_describe_free_and_fixed_variables_and_zero_row():
    p = QPProblem(I2, [0, 0], [[0, 0]], [-1], lb=[3, -np.inf], ub=[3, np.inf])
    text = p.describe()
    assert "x0 = 3" in text
    assert "x1 free" in text
    assert "row0 : 0 <= -1" in text
    assert "1 row, 2 finite bounds" in text


# --------------------------------------------------------------------------- conversion


def test_to_qpsolvers_gives_writable_copies():
    p = QPProblem(I2, [1, 2], [[1, 1]], [3], lb=[0, -np.inf], ub=[np.inf, np.inf])
    qp = p.to_qpsolvers()
    assert isinstance(qp, qpsolvers.Problem)
    np.testing.assert_array_equal(qp.P, p.P)
    np.testing.assert_array_equal(qp.G, p.G)
    np.testing.assert_array_equal(qp.lb, p.lb)
    assert qp.ub is None  # all entries infinite
    assert qp.P.flags.writeable and not np.shares_memory(qp.P, p.P)
    solution = qpsolvers.solve_problem(qp, "quadprog") if "quadprog" in qpsolvers.available_solvers else None
    if solution is not None:
        np.testing.assert_allclose(solution.x, [0.0, -2.0], atol=1e-12)


# --------------------------------------------------------------------------- QPSolution


def test_solution_defaults():
    s = QPSolution(False, None, Status.NOT_SOLVED, "none")
    assert s.extras == {} and s.z is None and s.iterations is None and s.setup_time == 0.0


# --------------------------------------------------------------------------- diagnose_infeasibility


def _feasible(A, b):
    if len(b) == 0:
        return True
    res = linprog(np.zeros(A.shape[1]), A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method="highs")
    return res.status != 2


def _system(p):
    """Rows and finite bounds as A x <= b with names (independent of the library's own)."""
    A, b, names = [], [], []
    if p.r:
        A += list(p.G)
        b += list(p.h)
        names += list(p.row_names)
    for j, v in enumerate(p.var_names):
        if p.lb is not None and math.isfinite(p.lb[j]):
            A.append(-np.eye(p.k)[j])
            b.append(-p.lb[j])
            names.append(f"lb[{v}]")
    for j, v in enumerate(p.var_names):
        if p.ub is not None and math.isfinite(p.ub[j]):
            A.append(np.eye(p.k)[j])
            b.append(p.ub[j])
            names.append(f"ub[{v}]")
    return np.array(A).reshape(-1, p.k), np.array(b), names


def _assert_irreducible_conflict(p, conflict):
    A, b, names = _system(p)
    idx = [names.index(n) for n in conflict]
    assert not _feasible(A[idx], b[idx]), "the named constraints must conflict"
    for i in idx:
        rest = [j for j in idx if j != i]
        assert _feasible(A[rest], b[rest]), f"dropping {names[i]} must remove the conflict"


@pytest.mark.parametrize("ref", [r for r in reference_problems() if r.status is Status.INFEASIBLE],
                         ids=lambda r: r.name)
def test_diagnose_names_the_known_conflict(ref):
    assert diagnose_infeasibility(ref.problem) == ref.conflict


@pytest.mark.parametrize("ref", [r for r in reference_problems() if r.status is not Status.INFEASIBLE],
                         ids=lambda r: r.name)
def test_diagnose_feasible_problems_give_nothing(ref):
    assert diagnose_infeasibility(ref.problem) == ()


def test_diagnose_badly_scaled_conflict():
    p = QPProblem(I2, [0, 0], [[1e-4, 1e-4], [-1e4, 0.0], [0.0, 1e4]], [-1e-4, 0.0, 5e4],
                  row_names=("tiny", "huge", "loose"))
    # tiny: x0 + x1 <= -1, huge: x0 >= 0, loose: x1 <= 5 -> feasible (x0 = 0, x1 = -1)
    assert diagnose_infeasibility(p) == ()
    p2 = QPProblem(I2, [0, 0], [[1e-4, 1e-4], [-1e4, 0.0], [0.0, -1e4]], [-1e-4, 0.0, 0.0],
                   row_names=("tiny", "huge_x0", "huge_x1"))
    assert diagnose_infeasibility(p2) == ("tiny", "huge_x0", "huge_x1")


def test_diagnose_reports_one_irreducible_conflict_among_several():
    # x0 >= 5 vs x0 <= 1 (rows), and x0 + x1 <= -1 vs x >= 0: two independent conflicts
    p = QPProblem(I2, [0, 0], [[1, 1], [-1, 0], [1, 0]], [-1, -5, 1], lb=[0, 0],
                  row_names=("sum", "x0_ge_5", "x0_le_1"))
    conflict = diagnose_infeasibility(p)
    assert conflict
    _assert_irreducible_conflict(p, conflict)


def test_diagnose_rejects_non_problem():
    with pytest.raises(ShapeError, match=r"^problem="):
        diagnose_infeasibility("not a problem")  # type: ignore[arg-type]


@given(
    st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3), st.integers(-4, 4)), min_size=1, max_size=5),
    st.lists(st.one_of(st.none(), st.integers(-2, 2)), min_size=4, max_size=4),
)
def test_diagnose_property_irreducible(rows, bounds):
    """On random small systems: () iff feasible, otherwise an irreducible conflict."""
    G = np.array([[a, b] for a, b, _ in rows], dtype=float)
    h = np.array([c for _, _, c in rows], dtype=float)
    lb = np.array([-np.inf if v is None else v for v in bounds[:2]], dtype=float)
    ub = np.array([np.inf if v is None else v for v in bounds[2:]], dtype=float)
    ub = np.maximum(ub, lb)
    p = QPProblem(I2, [0, 0], G, h, lb=lb, ub=ub)
    conflict = diagnose_infeasibility(p)
    A, b, _ = _system(p)
    if _feasible(A, b):
        assert conflict == ()
    else:
        _assert_irreducible_conflict(p, conflict)


def test_reference_names_listed_in_order():
    from hcbf_qp.solvers.reference import REFERENCE_NAMES as names

    assert tuple(r.name for r in reference_problems()) == names


def test_reference_lookup_unknown_name():
    with pytest.raises(UnknownNameError, match=r"^name='nope': expected one of unconstrained, "):
        get_reference("nope")


def test_active_constraints_tolerance_is_validated():
    import numpy as np

    from hcbf_qp.errors import OutOfRangeError
    from hcbf_qp.qp import QPProblem

    p = QPProblem(np.eye(2), np.zeros(2), np.array([[1.0, 0.0]]), np.array([0.0]), row_names=("r",))
    assert p.active_constraints([0.0, 0.0]) == ("r",)
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(OutOfRangeError, match="tol"):
            p.active_constraints([0.0, 0.0], tol=bad)

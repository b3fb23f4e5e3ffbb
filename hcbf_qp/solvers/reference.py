r"""Reference QPs with known analytic answers, shared by the tests of every backend.

Each :class:`ReferenceProblem` carries the exact minimiser :math:`x^*` (derived by hand
from the KKT conditions, noted in its ``derivation``), the names of the rows and bounds
active at :math:`x^*`, the expected :class:`~hcbf_qp.qp.Status`, the unique duals where
they are unique, and for infeasible problems the conflicting rows/bounds (an
irreducible infeasible subsystem, the answer :func:`~hcbf_qp.qp.diagnose_infeasibility`
must give).

The set covers: unconstrained; the paper's one-row min-norm problem (eq. 3 as a QP),
active and inactive; a weighted one-row problem; box-only active; a row and a box that
bind together; two rows active at a corner; redundant and degenerate rows; badly scaled
rows (:math:`10^{-4}` vs :math:`10^{4}`); a semidefinite ``P``; an unbounded problem;
three infeasible ones (a row against bounds, a zero row with :math:`h < 0`, a row against
an upper bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import UnknownNameError
from ..qp import QPProblem, Status

__all__ = ["REFERENCE_NAMES", "ReferenceProblem", "get_reference", "reference_problems"]

_INF = math.inf


@dataclass(frozen=True)
class ReferenceProblem:
    """A QP with its known answer.

    Attributes
    ----------
    name : str
        Short identifier (used as test id).
    problem : QPProblem
        The problem.
    status : Status
        Expected status: ``OPTIMAL``, ``INFEASIBLE`` or ``DUAL_INFEASIBLE``.
    x : tuple of float or None
        Exact minimiser (None unless optimal).
    active : tuple of str
        Rows and bounds active at ``x`` (strictly or weakly).
    z, z_box : tuple of float or None
        Exact duals where they are unique (qpsolvers sign convention), else None.
    conflict : tuple of str
        For infeasible problems: the rows/bounds in conflict (irreducible).
    badly_scaled : bool
        Rows of very different magnitudes: backends are held to ``100 * tolerance``.
    derivation : str
        How the answer was obtained by hand.
    """

    name: str
    problem: QPProblem
    status: Status
    x: tuple[float, ...] | None
    active: tuple[str, ...] = ()
    z: tuple[float, ...] | None = None
    z_box: tuple[float, ...] | None = None
    conflict: tuple[str, ...] = ()
    badly_scaled: bool = False
    derivation: str = ""


def _build() -> tuple[ReferenceProblem, ...]:
    I2 = [[1.0, 0.0], [0.0, 1.0]]
    return (
        ReferenceProblem(
            "unconstrained",
            QPProblem([[2.0, 0.5], [0.5, 1.0]], [-1.0, 2.0]),
            Status.OPTIMAL,
            (8.0 / 7.0, -18.0 / 7.0),
            derivation="x = -P^{-1} q, P^{-1} = [[1, -0.5], [-0.5, 2]] / 1.75",
        ),
        ReferenceProblem(
            "min_norm_active",
            QPProblem(I2, [0.0, 0.0], [[3.0, 4.0]], [-5.0], row_names=("cbf",), var_names=("u0", "u1")),
            Status.OPTIMAL,
            (-0.6, -0.8),
            active=("cbf",),
            z=(0.2,),
            derivation="paper eq. 3: u = b a / (a.a) with a = LgB = (3, 4), b = Q - I = -5; "
            "z = -b / (a.a) = 0.2",
        ),
        ReferenceProblem(
            "min_norm_inactive",
            QPProblem(I2, [0.0, 0.0], [[3.0, 4.0]], [5.0], row_names=("cbf",), var_names=("u0", "u1")),
            Status.OPTIMAL,
            (0.0, 0.0),
            z=(0.0,),
            derivation="paper eq. 3 with I <= Q: u = 0, row slack 5",
        ),
        ReferenceProblem(
            "weighted_one_row",
            QPProblem([[2.0, 0.0], [0.0, 0.5]], [-1.0, 1.0], [[1.0, 1.0]], [-2.0], row_names=("cbf",)),
            Status.OPTIMAL,
            (0.4, -2.4),
            active=("cbf",),
            z=(0.2,),
            derivation="x0 = -P^{-1}q = (0.5, -2) violates a.x0 = -1.5 > -2; "
            "x = x0 - P^{-1}a (a.x0 - b) / (a P^{-1} a) = x0 - (0.5, 2) * 0.5 / 2.5; z = 0.2",
        ),
        ReferenceProblem(
            "box_active",
            QPProblem(I2, [-2.0, 0.5], lb=[-1.0, -1.0], ub=[1.0, 1.0]),
            Status.OPTIMAL,
            (1.0, -0.5),
            active=("ub[x0]",),
            z_box=(1.0, 0.0),
            derivation="separable: clip(-q, lb, ub) = (1, -0.5); z_box = -(x + q) = (1, 0)",
        ),
        ReferenceProblem(
            "row_and_box",
            QPProblem(I2, [-2.0, -2.0], [[1.0, 2.0]], [2.0], ub=[1.0, _INF], row_names=("cbf",)),
            Status.OPTIMAL,
            (1.0, 0.5),
            active=("cbf", "ub[x0]"),
            z=(0.75,),
            z_box=(0.25, 0.0),
            derivation="projection of (2, 2) on the row alone is (1.2, 0.4), past ub[x0] = 1; "
            "with x0 = 1 the row gives x1 = 0.5; KKT: x1 - 2 + 2 z = 0 -> z = 0.75, "
            "x0 - 2 + z + z_box0 = 0 -> z_box0 = 0.25",
        ),
        ReferenceProblem(
            "two_rows_corner",
            QPProblem(I2, [-2.0, -1.0], [[1.0, 1.0], [1.0, -1.0]], [1.0, 0.0], row_names=("sum", "diff")),
            Status.OPTIMAL,
            (0.5, 0.5),
            active=("sum", "diff"),
            z=(1.0, 0.5),
            derivation="corner x0 + x1 = 1, x0 = x1; KKT: z1 + z2 = 1.5, z1 - z2 = 0.5",
        ),
        ReferenceProblem(
            "redundant_rows",
            QPProblem(
                I2, [-2.0, -2.0], [[1.0, 1.0], [1.0, 1.0], [2.0, 2.0], [1.0, -1.0], [0.0, 0.0]],
                [1.0, 1.0, 2.0, 0.0, 1.0], row_names=("r1", "r1_copy", "r1_doubled", "weak", "zero"),
            ),
            Status.OPTIMAL,
            (0.5, 0.5),
            active=("r1", "r1_copy", "r1_doubled", "weak"),
            derivation="three copies of x0 + x1 <= 1, projection of (2, 2) gives (0.5, 0.5); "
            "'weak' x0 - x1 <= 0 passes through x* with a zero multiplier (degenerate); "
            "'zero' is 0 <= 1; duals not unique (z1 + z2 + 2 z3 = 1.5)",
        ),
        ReferenceProblem(
            "badly_scaled",
            QPProblem(
                I2, [-2.0, -1.0], [[1e-4, 1e-4], [1e4, -1e4]], [1e-4, 0.0], row_names=("tiny", "huge")
            ),
            Status.OPTIMAL,
            (0.5, 0.5),
            active=("tiny", "huge"),
            z=(1e4, 0.5e-4),
            badly_scaled=True,
            derivation="two_rows_corner with its rows scaled by 1e-4 and 1e4 (duals scale inversely)",
        ),
        ReferenceProblem(
            "psd_singular",
            QPProblem([[1.0, 0.0], [0.0, 0.0]], [-1.0, -1.0], ub=[_INF, 2.0]),
            Status.OPTIMAL,
            (1.0, 2.0),
            active=("ub[x1]",),
            z_box=(0.0, 1.0),
            derivation="P = diag(1, 0): x0 = 1 from the curvature, x1 pushed to its bound 2 by "
            "the linear term; z_box1 = -q1 = 1",
        ),
        ReferenceProblem(
            "unbounded",
            QPProblem([[1.0, 0.0], [0.0, 0.0]], [0.0, -1.0], [[1.0, 0.0]], [1.0]),
            Status.DUAL_INFEASIBLE,
            None,
            derivation="P = diag(1, 0), q = (0, -1): the objective -> -inf as x1 -> +inf",
        ),
        ReferenceProblem(
            "infeasible_row_vs_bounds",
            QPProblem(I2, [0.0, 0.0], [[1.0, 1.0]], [-1.0], lb=[0.0, 0.0], ub=[1.0, 1.0], row_names=("cbf",)),
            Status.INFEASIBLE,
            None,
            conflict=("cbf", "lb[x0]", "lb[x1]"),
            derivation="x0 + x1 <= -1 against x >= 0; dropping any of the three makes it feasible; "
            "the upper bounds take no part",
        ),
        ReferenceProblem(
            "infeasible_zero_row",
            QPProblem(I2, [0.0, 0.0], [[0.0, 0.0]], [-1.0], row_names=("cbf",)),
            Status.INFEASIBLE,
            None,
            conflict=("cbf",),
            derivation="0 <= -1 (the paper's L_g B = 0 with I > Q)",
        ),
        ReferenceProblem(
            "infeasible_row_vs_ub",
            QPProblem(I2, [0.0, 0.0], [[-1.0, 0.0], [0.0, 1.0]], [-2.0, 5.0], ub=[1.0, 1.0],
                      row_names=("x0_ge_2", "loose")),
            Status.INFEASIBLE,
            None,
            conflict=("x0_ge_2", "ub[x0]"),
            derivation="-x0 <= -2 against x0 <= 1",
        ),
    )


_CACHE: tuple[ReferenceProblem, ...] | None = None


def reference_problems() -> tuple[ReferenceProblem, ...]:
    """All reference problems (built once)."""
    global _CACHE
    if _CACHE is None:
        _CACHE = _build()
    return _CACHE


REFERENCE_NAMES: tuple[str, ...] = (
    "unconstrained", "min_norm_active", "min_norm_inactive", "weighted_one_row", "box_active",
    "row_and_box", "two_rows_corner", "redundant_rows", "badly_scaled", "psd_singular", "unbounded",
    "infeasible_row_vs_bounds", "infeasible_zero_row", "infeasible_row_vs_ub",
)
"""Names of the reference problems, in order."""


def get_reference(name: str) -> ReferenceProblem:
    """The reference problem called ``name`` (see :data:`REFERENCE_NAMES`)."""
    for ref in reference_problems():
        if ref.name == name:
            return ref
    raise UnknownNameError("name", name, "one of " + ", ".join(REFERENCE_NAMES))

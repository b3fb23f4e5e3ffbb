r"""Which rows and bounds of an infeasible QP conflict: an irreducible infeasible subsystem.

:func:`diagnose_infeasibility` names them for a :class:`~hcbf_qp.qp.QPProblem` (Farkas'
alternative and a deletion filter, with HiGHS LPs through scipy); the shield's policies and the
backends that must confirm an infeasibility claim call it on the failure path, never per step.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ShapeError
from .qp import QPProblem

__all__ = ["diagnose_infeasibility"]


def _constraint_system(problem: QPProblem) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Stack rows and finite bounds as ``A x <= b`` with one name per row."""
    _, _, G, h, lb, ub = problem._w
    k = problem.k
    blocks: list[np.ndarray] = []
    rhs: list[np.ndarray] = []
    names: list[str] = []
    if G is not None and h is not None:
        keep = np.flatnonzero(h < math.inf)
        blocks.append(G[keep])
        rhs.append(h[keep])
        names += [problem.row_names[i] for i in keep]
    A, b = problem._e
    if A is not None and b is not None:
        blocks += [A, -A]
        rhs += [b, -b]
        names += list(problem.eq_names) * 2
    eye = np.eye(k)
    for bound, sign, tag in ((lb, -1.0, "lb"), (ub, 1.0, "ub")):
        if bound is None:
            continue
        idx = np.flatnonzero(np.isfinite(bound))
        if idx.size:
            blocks.append(sign * eye[idx])
            rhs.append(sign * bound[idx])
            names += [f"{tag}[{problem.var_names[i]}]" for i in idx]
    if not blocks:
        return np.zeros((0, k)), np.zeros(0), ()
    return np.vstack(blocks), np.concatenate(rhs), tuple(names)


def _feasible(A: np.ndarray, b: np.ndarray) -> bool:
    """Whether ``A x <= b`` has a solution (HiGHS LP through scipy, tolerance 1e-7)."""
    from scipy.optimize import linprog

    if A.shape[0] == 0:
        return True
    k = A.shape[1]
    res = linprog(np.zeros(k), A_ub=A, b_ub=b, bounds=[(None, None)] * k, method="highs")
    return bool(res.status != 2)


def diagnose_infeasibility(problem: QPProblem) -> tuple[str, ...]:
    r"""Name the rows and bounds of an infeasible problem that conflict.

    Returns an *irreducible* infeasible subsystem (IIS): a set of rows and finite
    bounds that cannot all hold, while removing any one of them leaves the others
    satisfiable. An empty tuple means the constraints are feasible (to the LP's
    feasibility tolerance, 1e-7 on rows scaled to unit max-norm).

    Parameters
    ----------
    problem : QPProblem

    Returns
    -------
    tuple of str
        Row names, equality names and bound names (``lb[<var>]``, ``ub[<var>]``), rows
        first, in the problem's order. (An equality enters as its two inequalities; its
        name is given once.)

    Notes
    -----
    Stack the rows and finite bounds as :math:`A x \le b`, each row scaled to unit
    max-norm. By Farkas' lemma the system is infeasible iff the *alternative*
    polyhedron

    .. math::

        \{\, y \ge 0 : A^\top y = 0,\ b^\top y = -1 \,\}

    is non-empty, and the supports of its vertices are exactly the IISs of
    :math:`A x \le b` (Gleeson & Ryan, ORSA J. Computing 2(1), 1990). One LP
    (:math:`\min \mathbf 1^\top y` over that polyhedron, dual simplex so that the
    answer is a vertex) gives a candidate; a deletion filter over the candidate
    (drop a member if the rest is still infeasible, one feasibility LP per member)
    makes the answer irreducible despite rounding. When several conflicts exist, one
    of them is reported. Cost: a few small LPs (milliseconds); meant for the failure
    path, not every control step.
    """
    from scipy.optimize import linprog

    if not isinstance(problem, QPProblem):
        raise ShapeError("problem", problem, "a QPProblem")
    A, b, names = _constraint_system(problem)
    m = A.shape[0]
    if m == 0:
        return ()
    # scale every row to unit max-norm (zero rows by |b|) so 1e-4 and 1e4 rows weigh alike
    scale = np.abs(A).max(axis=1)
    scale = np.where(scale > 0.0, scale, np.maximum(np.abs(b), 1.0))
    A = A / scale[:, None]
    b = b / scale
    if _feasible(A, b):
        return ()
    A_eq = np.vstack([A.T, b[None, :]])
    b_eq = np.concatenate([np.zeros(A.shape[1]), [-1.0]])
    res = linprog(np.ones(m), A_eq=A_eq, b_eq=b_eq, bounds=[(0.0, None)] * m, method="highs-ds")
    candidate: list[int]
    if res.status == 0 and res.x is not None:
        y = res.x
        candidate = [i for i in range(m) if y[i] > 1e-9 * max(1.0, float(y.max()))]
        if _feasible(A[candidate], b[candidate]):  # rounding: fall back to all constraints
            candidate = list(range(m))
    else:
        candidate = list(range(m))
    keep = list(candidate)
    for i in candidate:
        trial = [j for j in keep if j != i]
        if not _feasible(A[trial], b[trial]):
            keep = trial
    return tuple(dict.fromkeys(names[i] for i in sorted(keep)))

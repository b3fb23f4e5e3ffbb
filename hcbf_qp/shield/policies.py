r"""What a shield does when the QP has no certified answer: the policies, each one function.

``infeasible`` (:func:`on_infeasible`: ``"raise"``, ``"relax"``, ``"human"``), backend failure
(:func:`on_failure`: ``"raise"``, ``"human"``) and an answer the certificate rejects
(:func:`on_inaccurate`: ``"accept"``, ``"raise"``, ``"human"``). Each receives the shield and
the step's data and returns the :class:`~hcbf_qp.shield.Solution` or raises; none is ever
skipped (a degenerate row ``0 . u_b <= b < 0`` is infeasible whatever a backend claims).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import as_float_list
from ..errors import InfeasibleError, InvalidInputError, SolverError
from ..qp import QPProblem, Status
from . import verdict
from .assemble import load, relax_weights, set_weights
from .solution import Solution

__all__ = ["human", "on_failure", "on_inaccurate", "on_infeasible", "relax"]

Rows = list[tuple[list[float], float]]


def on_infeasible(
    sh: Any, rv: Rows, ul: list[float], uref: list[float] | None, u_h: Any, status: Status, message: str,
    solve_time: float,
) -> Solution:
    """The ``infeasible`` policy: raise (naming the conflict), relax, or apply the human's input.

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    u_h : array_like or None
        The human's input (the ``"human"`` policies apply it).
    status : Status
        What the backend reported.
    message : str
        The backend's message (the reason, in the Solution's message).
    solve_time : float
        Seconds in the backend.
    """
    policy = sh.infeasible
    if policy == "relax":
        return relax(sh, rv, ul, uref, u_h, message)
    if policy == "human":
        return human(sh, rv, ul, uref, u_h, status, f"infeasible ({message}): the human input applied",
                     solve_time)
    rows = _conflict(sh, rv, ul, uref)
    raise InfeasibleError(
        f"{sh.name}: the QP is infeasible ({message}); conflicting: {', '.join(rows) or '(none found)'}",
        rows=rows, status=Status.INFEASIBLE, backend=sh.backend_name,
    )


def _conflict(sh: Any, rv: Rows, ul: list[float], uref: list[float] | None) -> tuple[str, ...]:
    """The rows and bounds in conflict at this step (:func:`hcbf_qp.qp.diagnose_infeasibility`)."""
    return sh._diagnose(sh._assemble(sh._named(rv), ul, uref))


def relax(sh: Any, rv: Rows, ul: list[float], uref: list[float] | None, u_h: Any, message: str) -> Solution:
    """Solve the relaxed QP (a slack on every non-hard row); RELAXED, or the certificate's verdict.

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    u_h : array_like or None
        The human's input (the ``"human"`` policies apply it).
    message : str
        The backend's message (the reason, in the Solution's message).
    """
    if not sh._relax_idx:
        rows = _conflict(sh, rv, ul, uref)
        raise InfeasibleError(
            f"{sh.name}: infeasible and every row is hard; conflicting: {', '.join(rows)}",
            rows=rows, status=Status.INFEASIBLE, backend=sh.backend_name,
        )
    kern = sh._relax_kernel  # built with the shield (never inside the control loop)
    if sh.relax_weight is None:  # the default: from the step's own scale
        idx = kern.slack_rows
        derived = relax_weights(sh._layout, rv, idx, ul, uref)
        set_weights(kern, sh._layout, [sh.soft.get(sh.row_names[j], w) for j, w in zip(idx, derived)])
    load(kern, sh._layout, rv, ul, uref)
    res = kern.solve_raw()
    if res[1] is not None:
        lim = sh.limits
        lo, hi = (None, None) if lim is None else (lim.lower, lim.upper)
        cert = verdict.kernel_certificate(kern, res[1], rv, lo, hi, ul, sh._relax_tol)
        if not cert.ok and _rounding_only(cert):
            # the exact penalty's weight (q ~ 1e5 beside P ~ 1) leaves an active-set answer about
            # 1e-8 off its active bounds (casadi_daqp on zeroing_sampled, issue 12): solved again
            # exactly on its active set (as Backend.solve polishes), kept only if it certifies;
            # an answer wrong in any other way keeps its verdict
            res, cert = _polished(sh, kern, res, cert, rv, lo, hi, ul)
        sol = verdict.kernel(sh, kern, res, cert, rv, ul, uref, "relax", kern.backend.name)
        relaxed = f"infeasible ({message}); relaxed: " + ", ".join(
            f"{k} by {v:.3g}" for k, v in sol.slack.items() if v > 0
        )
        # keep the certificate's verdict: an inaccurate relaxed answer stays OPTIMAL_INACCURATE
        # (and meets ``on_inaccurate``), its reason appended
        sol._replace(message=f"{relaxed}; {sol.message}" if sol.message else relaxed,
                     backend_status=Status.INFEASIBLE)
        return sol
    if res[0] is not Status.INFEASIBLE:  # the relaxed QP itself failed: a solver failure
        return on_failure(sh, rv, ul, uref, u_h, res[0], f"relaxed QP: {res[2]}", res[3])
    rows = _conflict(sh, rv, ul, uref)
    raise InfeasibleError(
        f"{sh.name}: infeasible even with every non-hard row relaxed; the hard rows conflict "
        f"with the input limits: {', '.join(rows)}",
        rows=rows, status=res[0], backend=kern.backend.name,
    )


def _rounding_only(cert: Any) -> bool:
    """Whether the certificate refused only a primal violation of rounding size (<= 1000 tol)."""
    t = cert.tol
    return (cert.stationarity <= t and cert.dual_sign <= t and cert.complementarity <= t
            and cert.primal <= 1e3 * t)


def _polished(
    sh: Any, kern: Any, res: Any, cert: Any, rv: Rows, lo: Any, hi: Any, ul: list[float],
) -> tuple[Any, Any]:
    """The relaxed answer polished on its active set when that one certifies, else unchanged."""
    from ..solvers.verdict import polish

    prob = kern.problem()
    sc = max(float(np.abs(prob.P).max()), float(np.abs(prob.q).max()))
    if sc > 1.0:  # the objective at unit scale (the minimiser unchanged): the KKT solve of the
        # active set is then exact to rounding of x, not of the penalty's gradient (rho c ~ 1e6:
        # a slack 3e-10 off its row, zeroing_sampled's stress scenario on casadi_daqp)
        prob = QPProblem._trusted(prob.P / sc, prob.q / sc, prob.G, prob.h, prob.lb, prob.ub)
    try:
        got = polish(prob, np.array(res[1]), None, None, None)
    except Exception:  # pragma: no cover - a singular KKT system: keep the solver's answer
        return res, cert
    if got is None:
        return res, cert
    x2 = got[0].tolist()
    cert2 = verdict.kernel_certificate(kern, x2, rv, lo, hi, ul, sh._relax_tol)
    if not cert2.ok:
        return res, cert
    return (res[0], x2, f"{res[2]}; polished on its active set", res[3]), cert2


def human(
    sh: Any, rv: Rows, ul: list[float], uref: list[float] | None, u_h: Any, status: Status, message: str,
    solve_time: float,
) -> Solution:
    """Apply the human's input ``u_h`` clipped to the limits (status FALLBACK).

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    u_h : array_like or None
        The human's input (the ``"human"`` policies apply it).
    status : Status
        What the backend reported.
    message : str
        The backend's message (the reason, in the Solution's message).
    solve_time : float
        Seconds in the backend.
    """
    if u_h is None:
        raise InvalidInputError("u_h", None, "the human's input: the 'human' policy applies it")
    uh = as_float_list("u_h", u_h, sh.m)
    if sh.limits is not None:
        uh = [min(max(v, lo), hi) for v, lo, hi in zip(uh, sh.limits.lower, sh.limits.upper)]
    ubv = [v - c for v, c in zip(uh, ul)]
    return Solution(np.array(ubv), Status.FALLBACK, (), {}, 0.0, "policy:human", status, solve_time, rv,
                    "human", message, sh, ul, uref)


def on_failure(
    sh: Any, rv: Rows, ul: list[float], uref: list[float] | None, u_h: Any, status: Status, message: str,
    solve_time: float,
) -> Solution:
    """The ``on_failure`` policy for a backend failure other than infeasibility.

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    u_h : array_like or None
        The human's input (the ``"human"`` policies apply it).
    status : Status
        What the backend reported.
    message : str
        The backend's message (the reason, in the Solution's message).
    solve_time : float
        Seconds in the backend.
    """
    if sh.on_failure == "human":
        return human(sh, rv, ul, uref, u_h, status, f"backend failed ({status.name}: {message})", solve_time)
    raise SolverError(
        f"{sh.name}: backend {sh.backend_name!r} failed: {status.name} ({message})",
        status=status,
        backend=sh.backend_name,
    )


def on_inaccurate(sh: Any, sol: Solution, ul: list[float], uref: list[float] | None, u_h: Any) -> Solution:
    """The ``on_inaccurate`` policy for an answer the certificate rejected (not called for "accept").

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    sol : Solution
        The answer the certificate rejected.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    u_h : array_like or None
        The human's input (the ``"human"`` policies apply it).
    """
    if sh.on_inaccurate == "raise":
        raise SolverError(
            f"{sh.name}: backend {sh.backend_name!r} returned an inaccurate answer: {sol.message}",
            status=Status.OPTIMAL_INACCURATE, backend=sh.backend_name,
        )
    return human(sh, sol._d[4], ul, uref, u_h, Status.OPTIMAL_INACCURATE,
                 f"inaccurate answer ({sol.message}): the human input applied", sol.solve_time)

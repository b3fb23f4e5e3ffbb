r"""The certificate applied to a shield step: a backend's (or the closed form's) answer -> Solution.

Every route ends here: the closed form (:func:`closed_form`), a kernel's answer on the plain or
the relaxed QP (:func:`kernel`), and the fused compiled step (:func:`fused`). Each hands the
answer, in the units of the step's own rows, to :mod:`hcbf_qp.certificate` (primal
feasibility, stationarity, dual sign, complementarity, each relative to the problem's scale,
held to ten times the backend's stated tolerance); an answer it rejects is reported
``OPTIMAL_INACCURATE`` with the certificate's reason, never ``OPTIMAL``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..certificate import Certificate, _certify_lists, _certify_row
from ..qp import Status
from .assemble import L1_REG
from .solution import Solution

__all__ = ["closed_form", "fused", "kernel", "kernel_certificate", "status_of"]

_INF = math.inf
_OPTIMAL = Status.OPTIMAL
_INACCURATE = Status.OPTIMAL_INACCURATE


def status_of(cert: Certificate, message: str) -> tuple[Status, str]:
    """``OPTIMAL`` and the message, or ``OPTIMAL_INACCURATE`` and the certificate's reason added.

    Parameters
    ----------
    cert : Certificate
        The certificate of ``x``.
    message : str
        The backend's message (the reason, in the Solution's message).
    """
    if cert.ok:
        return _OPTIMAL, message
    return _INACCURATE, (f"{message}; " if message else "") + f"claimed optimal but is not: {cert.reason}"


def kernel_certificate(
    kern: Any, x: list[float], rv: list[tuple[list[float], float]], lower: Any, upper: Any, ul: list[float],
    tol: float,
) -> Certificate:
    """The certificate of a kernel's ``x`` on the step's QP, rows in their own units.

    Parameters
    ----------
    kern : QPKernel
        The kernel solved (its ``P_list``, ``q_list``, ``slack_rows``).
    x : list of float
        Its answer ``(u_b, sigma)``.
    rv : list of (a, b)
        The step's rows as the barriers gave them.
    lower, upper : sequence of float or None
        The input limits (None: none).
    ul : list of float
        The nominal input.
    tol : float
        The certificate's tolerance.
    """
    slack_rows = kern.slack_rows
    if len(rv) == 1 and not slack_rows and lower is None:
        a, b = rv[0]
        return _certify_row(kern.P_list, kern.q_list, x, a, b, None, tol)
    k = len(x)
    m = k - len(slack_rows)
    G = [list(a) + [0.0] * (k - m) for a, _ in rv]
    for col, j in enumerate(slack_rows):
        G[j][m + col] = -1.0
    h = [b for _, b in rv]
    lb: list[float] | None = None
    ub: list[float] | None = None
    if lower is not None or slack_rows:
        lb = [-_INF] * m + [0.0] * (k - m)
        ub = [_INF] * k
        if lower is not None:
            for i in range(m):
                lb[i] = lower[i] - ul[i]
                ub[i] = upper[i] - ul[i]
    return _certify_lists(kern.P_list, kern.q_list, x, G, h, [], [], lb, ub, None, None, None, tol)


def kernel(
    sh: Any, kern: Any, res: Any, cert: Certificate, rv: list[tuple[list[float], float]], ul: list[float],
    uref: list[float] | None, policy: str, backend: str,
) -> Solution:
    """The Solution of a kernel's answer ``res = (status, x, message, solve_time)`` and its certificate.

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    kern : QPKernel
        The workspace to fill (or that was solved).
    res : tuple
        The kernel's ``(status, x, message, solve_time)``.
    cert : Certificate
        The certificate of ``x``.
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    policy : str
        ``""`` or ``"relax"``: the policy whose QP was solved.
    backend : str
        The backend's name (for the Solution).
    """
    backend_status, x, message, solve_time = res
    m = sh.m
    names = sh.row_names
    status, message = status_of(cert, message)
    active = [names[j] for j in cert.active]
    active += [f"u_min[{i}]" for i in cert.active_lower if i < m]
    active += [f"u_max[{i}]" for i in cert.active_upper if i < m]
    slack: dict[str, float] = {}
    penalty = 0.0
    for col, j in enumerate(kern.slack_rows):
        sj = max(x[m + col], 0.0)
        slack[names[j]] = sj
        rho = kern.slack_weights[col]
        penalty += rho * sj * sj if kern.slack_kind == "l2" else rho * (sj + L1_REG * sj * sj)
    if policy == "relax" and status is _OPTIMAL:  # an inaccurate verdict is kept
        status = Status.RELAXED
    return Solution(np.array(x[:m]), status, tuple(active), slack, penalty, backend, backend_status,
                    solve_time, rv, policy, message, sh, ul, uref)


def closed_form(
    sh: Any, ub: list[float], lam: float, rv: list[tuple[list[float], float]], ul: list[float],
    q: list[float], uref: list[float] | None,
) -> Solution:
    r"""The Solution of the closed form's ``u_b`` and multiplier ``lam``, certified like any other.

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    ub : list of float
        The closed form's correction :math:`u_b`.
    lam : float
        Its multiplier :math:`\lambda \ge 0`.
    rv : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    q : list of float
        The objective's linear term :math:`-2Wd`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    """
    a, b = rv[0]
    cert = _certify_row(sh._P_list, q, ub, a, b, lam, sh._tol, sh._pmax, sh._pdiag)
    status, message = status_of(cert, "")
    active: tuple[str, ...] = sh._row0 if cert.active else ()
    return Solution(np.array(ub), status, active, {}, 0.0, "closed_form", _OPTIMAL, 0.0, rv, "", message, sh,
                    ul, uref)


def fused(sh: Any, o: tuple[float, ...], ul: list[float], uref: list[float] | None) -> Solution:
    """The Solution of a fused step's outputs (x, multipliers, the equilibrated and the own row).

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    o : tuple of float
        The fused Function's outputs (:attr:`hcbf_qp.fused.FusedRegionQP.layout`).
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    """
    f = sh._fused
    m = f.m
    x = list(o[:m])
    lam = o[m]
    ah = list(o[2 * m + 1 : 3 * m + 1])
    bh = o[3 * m + 1]
    q = sh._q0 if uref is None else [2.0 * sum(w * (c - r) for w, c, r in zip(row, ul, uref))
                                     for row in sh._layout.Wnl]
    lim = sh.limits
    if lim is None:
        cert = _certify_row(sh._Pn_list, q, x, ah, bh, lam, sh._tol, sh._pmax_n, sh._pdiag_n)
    else:
        lb = [lo - c for lo, c in zip(lim.lower, ul)]
        ubd = [hi - c for hi, c in zip(lim.upper, ul)]
        cert = _certify_lists(sh._Pn_list, q, x, [ah], [bh], [], [], lb, ubd, [lam], None,
                              list(o[m + 1 : 2 * m + 1]), sh._tol)
    status, message = status_of(cert, "fused")
    if lim is None:
        active: tuple[str, ...] = sh._row0 if cert.active else ()
    else:
        act = list(sh._row0) if cert.active else []
        act += [f"u_min[{i}]" for i in cert.active_lower]
        act += [f"u_max[{i}]" for i in cert.active_upper]
        active = tuple(act)
    ka = 3 * m + 2
    return Solution(np.array(x), status, active, {}, 0.0, sh.backend_name, _OPTIMAL, f.last_time,
                    [(list(o[ka : ka + m]), o[ka + m])], "", message, sh, ul, uref)

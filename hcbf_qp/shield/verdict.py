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

from ..certificate import Certificate, _certify_lists, _certify_row, _residuals2
from ..certificate_graph import OUT as _CERT_OUT
from ..certificate_graph import CompiledCertificate
from ..qp import Status
from .assemble import L1_REG, row_scale, row_units
from .solution import Solution

__all__ = ["closed_form", "fused", "fused_native", "fused_rows", "fused_rows_certificate", "kernel",
           "kernel_certificate", "status_of"]

_INF = math.inf
_array = np.array
_OPTIMAL = Status.OPTIMAL
_INACCURATE = Status.OPTIMAL_INACCURATE
_N_CERT = len(_CERT_OUT)
_CODE = _CERT_OUT.index("code")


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
    r"""The certificate of a kernel's ``x`` on the step's QP, rows and slacks in their own units.

    The kernel solved its slacks in the equilibrated rows' units, :math:`\sigma' = \sigma / c`
    (:mod:`~hcbf_qp.shield.assemble`); the certificate judges the same answer on the same
    problem in the rows' own units (``kern.P_list``, ``kern.q_list``, rows ``rv`` with slack
    columns ``-1``): :math:`\sigma = c\sigma'` (:func:`~hcbf_qp.shield.assemble.row_units`), a
    slack bound's multiplier :math:`z_\sigma = z_{\sigma'} / c`, a row's :math:`z_j / c_j` as
    before. A problem and its rescaled copy have the same optimum, and the residuals are those
    of the problem the user wrote.

    Parameters
    ----------
    kern : QPKernel
        The kernel solved (its ``P_list``, ``q_list``, ``slack_rows``, ``slack_scales``).
    x : list of float
        Its answer ``(u_b, sigma')`` (slacks in the equilibrated rows' units).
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
        z = getattr(kern, "z_rows", None)  # the solver's multiplier on the equilibrated row
        if z is not None:  # in the row's own units: z / row_scale; kept only if it certifies
            cert = _certify_row(kern.P_list, kern.q_list, x, a, b, z[0] / row_scale(a, b), tol,
                                kern.cert_pmax, kern.cert_pdiag)
            if cert.ok:
                return cert
        return _certify_row(kern.P_list, kern.q_list, x, a, b, None, tol)
    if len(rv) == 1 and not slack_rows:  # one row in the limits: without bound multipliers, the row's
        z = getattr(kern, "z_rows", None)
        zb = getattr(kern, "z_box", None)
        if z is not None and zb is not None and not any(zb):
            a, b = rv[0]
            lb1 = [lo - c for lo, c in zip(lower, ul)]
            ub1 = [hi - c for hi, c in zip(upper, ul)]
            got = _row_box_certificate(kern.P_list, kern.q_list, x, a, b, z[0] / row_scale(a, b), tol,
                                       kern.cert_pmax, kern.cert_pdiag, lb1, ub1)
            if got is not None:
                return got
    k = len(x)
    m = k - len(slack_rows)
    x = row_units(kern, x)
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
    z = getattr(kern, "z_rows", None)
    zb = getattr(kern, "z_box", None)
    if z is not None and len(z) == len(rv) and (lb is None or zb is not None):
        # the solver's multipliers (on the equilibrated rows: z / row_scale in the rows' own units),
        # certified by the compiled certificate; kept only if it accepts (else recovered below)
        if type(lower) is list or type(upper) is list:  # the cache's key: hashable limits
            lower, upper = tuple(lower), tuple(upper)
        cache = getattr(kern, "_compiled_certificates", None)
        cc = None if cache is None else cache.get((len(rv), lower, upper))
        if cc is None:
            cc = _compiled(kern, len(rv), lower, upper, lb, ub)
        zo = [zj / row_scale(a, b) for zj, (a, b) in zip(z, rv)]
        if slack_rows and zb is not None:  # a slack bound's multiplier in the row's own units
            zb = list(zb)
            for col, c in enumerate(kern.slack_scales):
                zb[m + col] /= c
        o = cc.raw(x, zo, zb if lb is not None else None, G, h, kern.q_list, lb, ub, tol, kern.P_list)
        if o[0] == 1.0:
            return cc.certificate(o, zo, zb if lb is not None else None, tol)
    return _certify_lists(kern.P_list, kern.q_list, x, G, h, [], [], lb, ub, None, None, None, tol)


def _compiled(
    kern: Any, r: int, lower: Any, upper: Any, lb: list[float] | None, ub: list[float] | None
) -> CompiledCertificate:
    """The kernel's :class:`~hcbf_qp.certificate_graph.CompiledCertificate` of ``r`` rows in limits.

    Built from the limits ``lower``, ``upper`` (their finite bounds and the slack columns' lower
    bounds: ``lb``, ``ub``) once, and kept on the kernel by ``(r, lower, upper)``.
    """
    cache = getattr(kern, "_compiled_certificates", None)
    if cache is None:
        cache = kern._compiled_certificates = {}
    k = len(kern.P_list)
    lo_pat = (False,) * k if lb is None else tuple(v > -_INF for v in lb)
    up_pat = (False,) * k if ub is None else tuple(v < _INF for v in ub)
    cc = cache[(r, lower, upper)] = CompiledCertificate(kern.P_list, r, lo_pat, up_pat, lb is not None)
    return cc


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
    for col, (j, c) in enumerate(zip(kern.slack_rows, kern.slack_scales)):
        sj = max(c * x[m + col], 0.0)  # sigma = c sigma': the row's own units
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
    pdiag = sh._pdiag
    if pdiag is not None and len(ub) == 2:  # the certificate's residuals, without its record
        tol = sh._tol
        primal, stat, dual, comp, _, s = _residuals2(None if uref is None else q, ub, a, b, lam, sh._pmax,
                                                     pdiag)
        if primal <= tol and stat <= tol and dual <= tol and comp <= tol:  # _certify_row's verdict
            return Solution(_array(ub), _OPTIMAL, sh._row0 if -tol <= s <= tol else (), {}, 0.0,
                            "closed_form", _OPTIMAL, 0.0, rv, "", "", sh, ul, uref)
    cert = _certify_row(sh._P_list, q, ub, a, b, lam, sh._tol, sh._pmax, pdiag)
    if cert.ok:
        status, message = _OPTIMAL, ""
    else:
        status, message = status_of(cert, "")
    return Solution(_array(ub), status, sh._row0 if cert.active else (), {}, 0.0, "closed_form", _OPTIMAL,
                    0.0, rv, "", message, sh, ul, uref)


def fused(sh: Any, o: tuple[float, ...], ul: list[float], uref: list[float] | None) -> Solution | None:
    """The Solution of a fused step's outputs (x, multipliers, the equilibrated and the own row), or None.

    None when the certificate refuses the answer: the conic runs without ``error_on_fail``, so
    a failed solve is known by its answer alone, and the shield's general path solves the step
    again and reports it (status, policy).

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
    x = o[:m]
    lam = o[m]
    ah = o[2 * m + 1 : 3 * m + 1]
    bh = o[3 * m + 1]
    q = sh._q0 if uref is None else [2.0 * sum(w * (c - r) for w, c, r in zip(row, ul, uref))
                                     for row in sh._layout.Wnl]
    lim = sh.limits
    if lim is None:
        ka = 3 * m + 2
        pdiag = sh._pdiag_n
        if pdiag is not None and m == 2:  # the certificate's residuals, without its record
            tol = sh._tol
            primal, stat, dual, comp, _, s = _residuals2(None if uref is None else q, x, ah, bh, lam,
                                                         sh._pmax_n, pdiag)
            if primal <= tol and stat <= tol and dual <= tol and comp <= tol:  # _certify_row's verdict
                return Solution(_array(x), _OPTIMAL, sh._row0 if -tol <= s <= tol else (), {}, 0.0,
                                sh.backend_name, _OPTIMAL, f.last_time, [(list(o[ka : ka + m]), o[ka + m])],
                                "", "fused", sh, ul, uref)
        cert = _certify_row(sh._Pn_list, q, x, ah, bh, lam, sh._tol, sh._pmax_n, pdiag)
        if not cert.ok:  # a failed or inaccurate solve (no error_on_fail): the general path
            return None
        return Solution(_array(x), _OPTIMAL, sh._row0 if cert.active else (), {}, 0.0, sh.backend_name,
                        _OPTIMAL, f.last_time, [(list(o[ka : ka + m]), o[ka + m])], "", "fused", sh, ul, uref)
    lb = [lo - c for lo, c in zip(lim.lower, ul)]
    ubd = [hi - c for hi, c in zip(lim.upper, ul)]
    cert = _certify_lists(sh._Pn_list, q, list(x), [list(ah)], [bh], [], [], lb, ubd, [lam], None,
                          list(o[m + 1 : 2 * m + 1]), sh._tol)
    if not cert.ok:
        return None
    status, message = _OPTIMAL, "fused"
    act = list(sh._row0) if cert.active else []
    act += [f"u_min[{i}]" for i in cert.active_lower]
    act += [f"u_max[{i}]" for i in cert.active_upper]
    ka = 3 * m + 2
    return Solution(_array(x), status, tuple(act), {}, 0.0, sh.backend_name, _OPTIMAL, f.last_time,
                    [(list(o[ka : ka + m]), o[ka + m])], "", message, sh, ul, uref)


def fused_rows(sh: Any, o: tuple[float, ...], ul: list[float], uref: list[float] | None) -> Solution | None:
    """The Solution of a :class:`~hcbf_qp.fused_rows.FusedRowsQP` step, certified, or None.

    The certificate judged the conic's ``x`` and multipliers on the equilibrated rows it solved
    (slack columns and input limits included), at ten times the backend's tolerance, inside the
    compiled call (:mod:`hcbf_qp.certificate_graph`: the verdict of
    :func:`~hcbf_qp.certificate._certify_lists`, which :func:`fused_rows_certificate` computes
    for the tests); here its verdict and active set are read. An answer it did not accept
    returns None (counted in ``fallbacks["uncertified"]``): the conic runs without
    ``error_on_fail``, so a failed solve is known only by its answer, and the shield's general
    path solves the step again and reports it (status, policy).

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    o : tuple of float
        The fused step's outputs it read (:attr:`hcbf_qp.fused_rows.FusedRowsQP.layout`, the first
        ``n_read``).
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    """
    f = sh._fused
    if o[1] != 1.0:  # the certificate in the graph refused the answer
        f.fallbacks["uncertified"] += 1
        return None
    m = f.m
    if f.one_row:  # one hard row, no limits, no slack
        o_a = 3 + m  # x (m), then the row
        return Solution(_array(o[3:o_a]), _OPTIMAL, f.active(o), {}, 0.0, sh.backend_name,
                        _OPTIMAL, f.last_time, [(list(o[o_a : o_a + m]), o[o_a + m])], "", "fused", sh, ul,
                        uref)
    rv = []
    for s0, s1, bj in f.rows_at:
        rv.append((list(o[s0:s1]), o[bj]))
    slack: dict[str, float] = {}
    penalty = 0.0
    if f.k > m:
        names = sh.row_names
        l2 = sh.slack_kind == "l2"
        for col, j in enumerate(f.soft_idx):
            sj = max(o[3 + m + col], 0.0)
            slack[names[j]] = sj
            rho = f.slack_weights[col]
            penalty += rho * sj * sj if l2 else rho * (sj + L1_REG * sj * sj)
    return Solution(_array(o[3 : 3 + m]), _OPTIMAL, f.active(o), slack, penalty, sh.backend_name,
                    _OPTIMAL, f.last_time, rv, "", "fused", sh, ul, uref)


def fused_native(sh: Any, o: tuple[float, ...], ul: list[float], uref: list[float] | None) -> Solution | None:
    """The Solution of a :class:`~hcbf_qp.fused_native.FusedNativeQP` step, certified, or None.

    One hard row without limits (``f.one_row``): the outputs have the layout
    :attr:`~hcbf_qp.fused_native.FusedNativeQP.layout` (``x``, ``lam_a``, ``lam_x``, the
    equilibrated rows, the own rows, the flag) and are certified here by the one-row certificate.
    Any other shape: the step has already run its compiled certificate
    (:attr:`~hcbf_qp.fused_native.FusedNativeQP.certificate`, the verdict of
    :func:`~hcbf_qp.certificate._certify_lists` to the bit, on buffers the rows Function and the
    solver wrote), and ``o`` is its head (:data:`hcbf_qp.certificate_graph.OUT`) followed by the
    rows as the sources gave them; here its verdict and active-set code are read, as
    :func:`fused_rows` reads the in-graph certificate.

    The certificate judges the conic's ``x`` and multipliers on the equilibrated rows it solved
    (slack columns and input limits included), at ten times the backend's tolerance, as
    :func:`kernel` does on the general path. An answer it does not accept returns None (counted
    in ``fallbacks["uncertified"]``): the conic runs without ``error_on_fail``, so a failed
    solve is known only by its answer, and the shield's general path solves the step again and
    reports it (status, policy).

    Parameters
    ----------
    sh : Shield
        The shield of the step (its options, workspaces and names).
    o : tuple of float
        The step's outputs (above).
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    """
    f = sh._fused
    m, k, r = f.m, f.k, f.r
    if f.one_row:  # one hard row, no limits: the one-row certificate
        x = o[:k]
        tol = sh._tol
        o_lam, o_ah, o_bh, o_a, o_b = f.one_row
        rv = [(list(o[o_a:o_b]), o[o_b])]
        ah = o[o_ah:o_bh]
        bh0 = o[o_bh]
        pdiag = sh._pdiag_n
        if uref is None:
            q = f.q_const
        else:
            q = [2.0 * sum(w * (c - rf) for w, c, rf in zip(row, ul, uref)) for row in sh._layout.Wnl]
        if pdiag is not None and m == 2:
            primal, stat, dual, comp, _, s = _residuals2(None if uref is None else q, x, ah, bh0, o[o_lam],
                                                         sh._pmax_n, pdiag)
            if primal <= tol and stat <= tol and dual <= tol and comp <= tol:  # _certify_row's verdict
                return Solution(_array(x), _OPTIMAL, sh._row0 if -tol <= s <= tol else (), {}, 0.0,
                                sh.backend_name, _OPTIMAL, f.last_time, rv, "", "fused", sh, ul, uref)
        cert = _certify_row(sh._Pn_list, q, x, ah, bh0, o[o_lam], tol, sh._pmax_n, pdiag)
        if not cert.ok:
            f.fallbacks["uncertified"] += 1
            return None
        return Solution(_array(x), _OPTIMAL, sh._row0 if cert.active else (), {}, 0.0, sh.backend_name,
                        _OPTIMAL, f.last_time, rv, "", "fused", sh, ul, uref)
    if o[0] != 1.0:  # the compiled certificate refused the solver's answer
        f.fallbacks["uncertified"] += 1
        return None
    at = _N_CERT  # the rows as the sources gave them follow the certificate's head
    ob = at + r * m
    rv = [(list(o[at + j * m : at + (j + 1) * m]), o[ob + j]) for j in range(r)]
    active = f.active_names(o[_CODE]) if f._code_exact else f.active()
    slack: dict[str, float] = {}
    penalty = 0.0
    if k > m:
        names = sh.row_names
        l2 = sh.slack_kind == "l2"
        xs = f._cert_xs.tolist()  # the solver's sigma' (equilibrated rows' units): sigma = c sigma'
        for col, (j, c) in enumerate(zip(f.soft_idx, f._soft_sc.tolist())):
            sj = max(c * xs[col], 0.0)
            slack[names[j]] = sj
            rho = f.slack_weights[col]
            penalty += rho * sj * sj if l2 else rho * (sj + L1_REG * sj * sj)
    return Solution(f._cert_x[:m].copy(), _OPTIMAL, active, slack, penalty, sh.backend_name, _OPTIMAL,
                    f.last_time, rv, "", "fused", sh, ul, uref)


def fused_rows_certificate(
    sh: Any, o: tuple[float, ...], ul: list[float], uref: list[float] | None
) -> Certificate:
    """What :func:`~hcbf_qp.certificate._certify_lists` says of a fused step's answer (the reference).

    The general routine on the equilibrated rows, slack columns, bounds and multipliers of a
    :class:`~hcbf_qp.fused_rows.FusedRowsQP` output, as the fused route certified them before
    the certificate moved into the graph; the graph's verdict is tested against it.

    Parameters
    ----------
    sh : Shield
        The shield of the step.
    o : tuple of float
        Every output of the fused Function (:meth:`hcbf_qp.fused_rows.FusedRowsQP.output`).
    ul : list of float
        The nominal input.
    uref : list of float or None
        The reference input, else None.
    """
    f = sh._fused
    m, k, r = f.m, f.k, f.r
    L = f.layout
    x = o[L["x"]]
    lam = o[L["lam_a"]]
    ah = o[L["a_hat"]]
    bh = o[L["b_hat"]]
    if uref is None:
        q = f.q_const
    else:
        q = [2.0 * sum(w * (c - rf) for w, c, rf in zip(row, ul, uref)) for row in sh._layout.Wnl]
        q += f.q_const[m:]
    lim = sh.limits
    G = [list(ah[j * m : (j + 1) * m]) + [0.0] * (k - m) for j in range(r)]
    inv = o[L["inv_scale"]]
    for col, j in enumerate(f.soft_idx):
        G[j][m + col] = -inv[j]
    lb: list[float] | None = None
    ub: list[float] | None = None
    lam_x: list[float] | None = None
    if lim is not None or k > m:
        lb = [-_INF] * m + [0.0] * (k - m)
        ub = [_INF] * k
        if lim is not None:
            for i in range(m):
                lb[i] = lim.lower[i] - ul[i]
                ub[i] = lim.upper[i] - ul[i]
        lam_x = list(o[L["lam_x"]])
    return _certify_lists(f.P_list, q, list(x), G, list(bh), [], [], lb, ub, list(lam), None, lam_x, sh._tol)


def _row_box_certificate(
    P: list[list[float]], q: list[float], x: Any, a: Any, b: float, z: float, tol: float, pmax: float,
    pdiag: list[float] | None, lb: list[float], ub: list[float],
) -> Certificate | None:
    """:func:`~hcbf_qp.certificate._certify_lists` of one row and bounds, every bound multiplier 0.

    With no bound multiplier the general routine adds to the one-row certificate
    (:func:`~hcbf_qp.certificate._certify_row`, the same arithmetic in the same order) only the
    bounds' relative slacks in its primal residual: stationarity, its scale, the dual signs and
    complementarity are the row's. So this is the general routine's certificate (every field
    but the unused reason) when it accepts; None when it does not (the caller then runs
    :func:`_certify_lists`, which words the reason). Tested field by field against it in
    ``tests/test_fused_rows.py``.
    """
    cert = _certify_row(P, q, x, a, b, z, tol, pmax, pdiag)
    if not cert.ok:
        return None
    primal = cert.primal
    alo: list[int] = []
    aup: list[int] = []
    for i, v in enumerate(x):
        lo = lb[i]
        if lo > -_INF:
            s = (v - lo) / (lo if lo > 1.0 else (-lo if lo < -1.0 else 1.0))
            if -s > primal:
                primal = -s
            if -tol <= s <= tol:
                alo.append(i)
        hi = ub[i]
        if hi < _INF:
            s = (hi - v) / (hi if hi > 1.0 else (-hi if hi < -1.0 else 1.0))
            if -s > primal:
                primal = -s
            if -tol <= s <= tol:
                aup.append(i)
    if primal > tol:
        return None
    return tuple.__new__(Certificate, (
        True, primal, cert.stationarity, cert.dual_sign, cert.complementarity, tol, cert.scale, "",
        (z,), (), (0.0,) * len(x), False, cert.active, tuple(alo), tuple(aup),
    ))


def _row_in_box(
    sh: Any, q: list[float], x: Any, a: Any, b: float, z: float, lim: Any, ul: list[float], tol: float,
) -> tuple[tuple[str, ...]] | None:
    """:func:`_row_box_certificate` of a fused step: ``(active names,)`` or None."""
    lb = [lo - c for lo, c in zip(lim.lower, ul)]
    ub = [hi - c for hi, c in zip(lim.upper, ul)]
    cert = _row_box_certificate(sh._Pn_list, q, x, a, b, z, tol, sh._pmax_n, sh._pdiag_n, lb, ub)
    if cert is None:
        return None
    act = list(sh._row0) if cert.active else []
    act += [f"u_min[{i}]" for i in cert.active_lower]
    act += [f"u_max[{i}]" for i in cert.active_upper]
    return (tuple(act),)

r"""Rows, limits and slacks into a QP: the shield's problem, built once and filled in place.

The step's QP in :math:`(u_b, \sigma)` (see :mod:`hcbf_qp.shield`) has constant structure: the
objective :math:`P = \mathrm{diag}(2W, \ldots)`, the slack columns and the bounds' pattern are
written once into a :class:`~hcbf_qp.solvers.kernel.QPKernel` (:func:`make_kernel`); per step
only the rows, the bounds :math:`u_{min} - u_c`, :math:`u_{max} - u_c` and, for the reference
objective, :math:`q = 2W(u_c - u_{ref})` change (:func:`load`). :func:`assemble` builds the same
numbers as a validated :class:`~hcbf_qp.qp.QPProblem` (printable; :meth:`Shield.build`).

Rows are equilibrated before a backend sees them: row :math:`j` is divided by
:math:`c_j = \max(\max|a_j|, |b_j|)` (:func:`row_scale`), so that far-inactive rows do not
stall interior-point solvers, and its slack column is in the equilibrated row's units
(docs/slack-units.md). A soft row :math:`a_j u_b - \sigma_j \le b_j` (:math:`\sigma_j \ge 0`, in
the row's own units, what :attr:`Solution.slack` reports) reaches the backend as

.. math::

    \frac{a_j}{c_j} u_b - \sigma_j' \le \frac{b_j}{c_j},\qquad \sigma_j = c_j \sigma_j',

with the penalty carried over so that the problem is the same one in other variables (the same
:math:`u_b`, the same :math:`\sigma_j`): l2 :math:`\rho\sigma^2 = (\rho c^2)\sigma'^2`, l1
:math:`\rho(\sigma + 10^{-6}\sigma^2) = (\rho c)\sigma' + (10^{-6}\rho c^2)\sigma'^2`. Before,
the column was :math:`-1/c_j` and :math:`\sigma` stayed in the row's own units: a slack of 200
beside :math:`u_b \approx 2` under a weight of :math:`10^4`, which OSQP did not solve in 20,000
iterations (``hcbf-qp crosscheck input_limited --cases 120 --seed 1``, cases 7, 64, 82); the
same problems in :math:`\sigma'` take it about a hundred. The slack's penalty entries of ``P``
and ``q`` therefore change with the row's scale at every step (:func:`load`);
:func:`row_units` maps a backend's answer back to :math:`\sigma`, on which the certificate
judges it (the problem in the rows' own units, as before).
"""

from __future__ import annotations

import math
import struct
from typing import Any, NamedTuple

import numpy as np

from ..qp import QPProblem
from .limits import InputLimits

__all__ = ["L1_REG", "Layout", "assemble", "floats_fast", "load", "make_kernel", "relax_weights",
           "row_scale", "row_units", "slack_penalty", "zero_row"]

L1_REG = 1e-6
"""The quadratic regularisation of an l1 slack: :math:`\\rho(\\sigma + 10^{-6}\\sigma^2)`, P definite."""
RELAX_MARGIN = 100.0
"""How many times the largest objective gradient of the problem's scale a unit of violation costs
under the ``"relax"`` policy's default weight (:func:`relax_weights`)."""

_INF = math.inf
_isfinite = math.isfinite
_F64 = np.dtype(np.float64)


class Layout(NamedTuple):
    """What a shield's QP is made of, fixed when the shield is built.

    Attributes
    ----------
    m : int
        Input dimension.
    r : int
        Number of rows.
    W : ndarray, shape (m, m)
        The objective weight (SPD).
    Wl : list of list of float
        ``W`` as lists (the per-step arithmetic).
    w_max : float
        The largest eigenvalue of ``W``: the objective's scale.
    row_names : tuple of str
        One name per row.
    limits : InputLimits or None
        The input limits.
    Wn, Wnl : ndarray and its lists
        ``W / w_max``: the normalised weight the backends see (the minimiser and the verdict do
        not change; the backend's tolerances then mean the same at every scale of ``W``).
    """

    m: int
    r: int
    W: np.ndarray
    Wl: list[list[float]]
    w_max: float
    row_names: tuple[str, ...]
    limits: InputLimits | None
    Wn: np.ndarray
    Wnl: list[list[float]]


def row_scale(a: Any, b: float) -> float:
    """``max(max|a|, |b|)``, 1 for a zero row: the equilibration factor of a row.

    Rows are divided by it before a QP backend sees them, which leaves the feasible set
    unchanged and keeps far-inactive rows (huge ``b`` at small ``a``, e.g. near the region's
    centre) from stalling interior-point solvers.

    Parameters
    ----------
    a : sequence of float
        The row's coefficients.
    b : float
        The row's right-hand side.

    """
    sc = b if b > 0.0 else -b
    for ak in a:
        if ak > sc:
            sc = ak
        elif -ak > sc:
            sc = -ak
    return sc if sc > 0.0 else 1.0


def zero_row(rows: list[tuple[list[float], float]]) -> int | None:
    """The index of a row ``0 . u_b <= b`` with ``b < 0`` (infeasible whatever ``u_b``), else None.

    Parameters
    ----------
    rows : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    """
    for j, (a, b) in enumerate(rows):
        if b < 0.0:
            for ak in a:
                if ak != 0.0:
                    break
            else:
                return j
    return None


def floats_fast(v: Any) -> list[float] | None:
    """A new list of the finite floats of a 1-D float64 array or a list/tuple of floats, else None.

    Always a copy: a :class:`~hcbf_qp.shield.Solution` keeps it, so that the caller may reuse
    their list. None sends the value to the validating path.

    Parameters
    ----------
    v : Any
        The value given for a vector.

    """
    t = type(v)
    if t is list and len(v) == 2:
        a, b = v
        if type(a) is float and type(b) is float and _isfinite(a + b):
            return [a, b]
        return None
    if t is np.ndarray:
        if v.dtype is not _F64 or v.ndim != 1:
            return None
        out = v.tolist()
    elif t is list or t is tuple:
        for e in v:
            if type(e) is not float:
                return None
        out = list(v)
    else:
        return None
    if not out or not _isfinite(sum(out)):
        return None
    return out


def make_kernel(
    backend: Any, lay: Layout, slack_rows: tuple[int, ...], weights: dict[str, float], kind: str
) -> Any:
    """A kernel for ``u_b`` plus one slack per row index in ``slack_rows``, constant data written.

    Parameters
    ----------
    backend : Backend
        The QP backend.
    lay : Layout
        The shield's layout.
    slack_rows : tuple of int
        Rows that carry a slack (in this order after ``u_b``).
    weights : dict of str to float
        Penalty weight of each slacked row, by name.
    kind : {"l2", "l1"}
        The penalty shape.
    """
    from ..solvers.kernel import make_kernel as _make

    m = lay.m
    ns = len(slack_rows)
    kern = _make(backend, m + ns, lay.r)
    kern.P[:] = 0.0
    kern.P[:m, :m] = 2.0 * lay.Wn  # normalised: the objective divided by w_max
    kern.q[:] = 0.0
    kern.G[:] = 0.0
    for col, j in enumerate(slack_rows):
        kern.G[j, m + col] = -1.0  # the slack in the equilibrated row's units (module notes)
        kern.lb[m + col] = 0.0
        kern.ub[m + col] = _INF
    kern.lb[:m] = -_INF
    kern.ub[:m] = _INF
    kern.slack_rows = slack_rows  # type: ignore[attr-defined]
    kern.slack_kind = kind  # type: ignore[attr-defined]
    kern.slack_scales = [1.0] * ns  # type: ignore[attr-defined]  # the rows' scales c (load)
    set_weights(kern, lay, [weights[lay.row_names[j]] for j in slack_rows])
    # the one-row certificate's shortcut (no slack: P = 2 W / w_max): max|P| and a diagonal P
    kern.cert_pmax = float(np.abs(2.0 * lay.Wn).max())  # type: ignore[attr-defined]
    diag = bool(np.all(lay.Wn == np.diag(np.diag(lay.Wn))))
    kern.cert_pdiag = (2.0 * np.diag(lay.Wn)).tolist() if diag else None  # type: ignore[attr-defined]
    kern.row_pack = None  # type: ignore[attr-defined]
    G = kern.G
    if lay.r == 1 and ns == 0 and G.base is not None and G[0].flags["C_CONTIGUOUS"] and m == G.shape[1]:
        kern.row_mv = memoryview(G[0])  # type: ignore[attr-defined]
        kern.row_pack = struct.Struct(f"{m}d").pack_into  # type: ignore[attr-defined]
    return kern


def set_weights(kern: Any, lay: Layout, weights: list[float]) -> None:
    r"""Set the slacks' penalty weights of a kernel (the certificate's ``P_list``, ``q_list`` with them).

    Divided by ``lay.w_max`` like the rest of the objective; ``kern.slack_weights`` keeps the
    weights themselves (the penalty reported in :attr:`Solution.slack_penalty`). ``P_list`` and
    ``q_list`` hold the objective in the rows' own units (slack :math:`\sigma`), on which the
    certificate judges an answer; the kernel's own ``P`` and ``q`` get the same penalty in the
    equilibrated rows' units (:math:`\sigma' = \sigma / c`, :func:`slack_penalty`) from
    :func:`load`, which knows the step's row scales :math:`c`.
    """
    m = lay.m
    kern.slack_weights = list(weights)
    kern.slack_rn = [rho / lay.w_max for rho in weights]
    Pl = kern.P.tolist()
    ql = kern.q.tolist()
    for col, rn in enumerate(kern.slack_rn):
        p, q = slack_penalty(rn, 1.0, kern.slack_kind)
        Pl[m + col][m + col] = p
        ql[m + col] = q
    kern.P_list = Pl  # for the certificate (the rows' own units)
    kern.q_list = ql  # updated by load (reference objective)
    _write_penalty(kern, m)


def slack_penalty(rho: float, c: float, kind: str) -> tuple[float, float]:
    r"""The entries ``(P_ss, q_s)`` of a slack's penalty in the units of its row divided by ``c``.

    For :math:`\sigma = c\,\sigma'`:

    * l2: :math:`\rho\sigma^2 = \tfrac12 (2\rho c^2)\,\sigma'^2`: ``(2 rho c^2, 0)``;
    * l1: :math:`\rho(\sigma + \epsilon\sigma^2) = (\rho c)\,\sigma' + \tfrac12 (2\epsilon\rho
      c^2)\,\sigma'^2` with :math:`\epsilon` = :data:`L1_REG`: ``(2 eps rho c^2, rho c)``.

    ``c = 1`` gives the penalty in the row's own units.

    Parameters
    ----------
    rho : float
        The penalty weight (per unit of :math:`\sigma`, the row's own units).
    c : float
        The row's scale (:func:`row_scale`).
    kind : {"l2", "l1"}
        The penalty shape.
    """
    if kind == "l2":
        return 2.0 * rho * c * c, 0.0
    return 2.0 * L1_REG * rho * c * c, rho * c


def _write_penalty(kern: Any, m: int) -> None:
    """The kernel's slack entries of ``P`` and ``q`` at its current row scales ``kern.slack_scales``."""
    P, q = kern.P, kern.q
    kind = kern.slack_kind
    for col, (rn, c) in enumerate(zip(kern.slack_rn, kern.slack_scales)):
        p, qs = slack_penalty(rn, c, kind)
        P[m + col, m + col] = p
        q[m + col] = qs


def row_units(kern: Any, x: list[float]) -> list[float]:
    r"""A kernel's answer with each slack :math:`\sigma'` in its row's own units, :math:`c\sigma'`.

    ``x`` itself when the kernel has no slack.

    Parameters
    ----------
    kern : QPKernel
        The kernel that was loaded (its ``slack_scales``) and solved.
    x : list of float
        Its answer ``(u_b, sigma')``.
    """
    if not kern.slack_rows:
        return x
    m = len(x) - len(kern.slack_rows)
    out = list(x)
    for col, c in enumerate(kern.slack_scales):
        out[m + col] = c * x[m + col]
    return out


def relax_weights(
    lay: Layout, rows: list[tuple[list[float], float]], idx: tuple[int, ...], ul: list[float],
    uref: list[float] | None,
) -> list[float]:
    r"""The ``"relax"`` policy's default weight of each slacked row, from the step's own scale.

    .. math::

        \rho_j = 100 \cdot 2\lambda_{max}(W)\,\sqrt{m}\,R / \|a_j\|_2,\qquad
        R = \max(E_{box}, E_{rows}) + \|u_{ref} - u_c\|_\infty

    with :math:`E_{box}` the largest finite :math:`|u_{lim} - u_c|` over the limits and
    :math:`E_{rows} = \max_j |b_j| / \|a_j\|_2`: the correction an input of the problem's own
    scale needs. A row's multiplier is at most the objective's gradient over the row's norm,
    :math:`2\lambda_{max}(W)\|u_b - d\|/\|a_j\|`, so one unit of violation (in the row's units)
    costs a hundred times more than any change of ``u`` within that scale could save: the
    relaxed answer meets the limits before it gives up on a row (with input in newtons and a
    row in m/s^2 the weight is about :math:`10^{10}`, where a fixed :math:`10^4` let a car
    brake by 5 N instead of 4.9 kN).

    Parameters
    ----------
    lay : Layout
        The shield's layout.
    rows : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    idx : tuple of int
        The slacked rows, in the kernel's order.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.

    """
    m = lay.m
    e_box = 0.0
    if lay.limits is not None:
        for lo, hi, c in zip(lay.limits.lower, lay.limits.upper, ul):
            if lo > -_INF and abs(lo - c) > e_box:
                e_box = abs(lo - c)
            if hi < _INF and abs(hi - c) > e_box:
                e_box = abs(hi - c)
    norms = []
    e_rows = 0.0
    for a, b in rows:
        n2 = math.sqrt(sum(ak * ak for ak in a))
        norms.append(n2)
        if n2 > 0.0 and abs(b) / n2 > e_rows:
            e_rows = abs(b) / n2
    d = 0.0 if uref is None else max(abs(r - c) for r, c in zip(uref, ul))
    R = max(e_box, e_rows) + d
    if not R > 0.0 or not _isfinite(R):
        R = 1.0
    top = RELAX_MARGIN * 2.0 * lay.w_max * math.sqrt(m) * R
    out = []
    for j in idx:
        n2 = norms[j]
        rho = top / n2 if n2 > 0.0 else top
        out.append(rho if _isfinite(rho) and rho > 0.0 else top)
    return out


def load(kern: Any, lay: Layout, rows: list[tuple[list[float], float]], ul: list[float],
         uref: list[float] | None) -> None:
    """Write the step's numbers (rows equilibrated, bounds, reference) into a kernel's arrays.

    The slacks' penalty entries of ``P`` and ``q`` are written at the rows' scales (module
    notes), kept in ``kern.slack_scales`` for :func:`row_units`.

    Parameters
    ----------
    kern : QPKernel
        The workspace to fill (or that was solved).
    lay : Layout
        The shield's layout.
    rows : list of (list of float, float)
        The step's rows ``(a, b)`` as the barriers gave them.
    ul : list of float
        The nominal input :math:`u_c`.
    uref : list of float or None
        The reference input (``objective="reference"``), else None.
    """
    m = lay.m
    if kern.row_pack is not None:  # one row, contiguous in the conic's buffer
        a, b = rows[0]
        sc = row_scale(a, b)
        kern.row_pack(kern.row_mv, 0, *[ak / sc for ak in a])
        kern.h[0] = b / sc
    else:
        G = kern.G
        h = kern.h
        for j, (a, b) in enumerate(rows):
            sc = row_scale(a, b)
            G[j, :m] = [ak / sc for ak in a]
            h[j] = b / sc
        slack_rows = kern.slack_rows
        if slack_rows:  # the slack in the equilibrated row's units: its penalty at the row's scale
            kern.slack_scales = [row_scale(*rows[j]) for j in slack_rows]
            _write_penalty(kern, m)
    if uref is not None:
        d = [c - r for c, r in zip(ul, uref)]
        Wl = lay.Wnl
        for i in range(m):
            acc = 0.0
            for wik, dk in zip(Wl[i], d):
                acc += wik * dk
            kern.q[i] = 2.0 * acc
            kern.q_list[i] = 2.0 * acc
    if lay.limits is not None:
        lo, hi = lay.limits
        kern.lb[:m] = [a - c for a, c in zip(lo, ul)]
        kern.ub[:m] = [a - c for a, c in zip(hi, ul)]


def assemble(
    lay: Layout,
    rows: Any,
    ul: list[float],
    uref: list[float] | None,
    slack_rows: tuple[int, ...],
    weights: dict[str, float],
    kind: str,
) -> QPProblem:
    r"""The step's QP as a validated :class:`~hcbf_qp.qp.QPProblem` (rows equilibrated).

    A slack variable ``slack[<row>]`` is in its equilibrated row's units: the row's own
    :math:`\sigma` is ``row_scale(a, b)`` times it (module notes).

    Parameters
    ----------
    lay : Layout
        The shield's layout.
    rows : sequence of RowValue or (a, b)
        The step's rows, in the shield's order.
    ul : list of float
        The nominal input.
    uref : list of float or None
        The reference input (``objective="reference"``).
    slack_rows, weights, kind
        As in :func:`make_kernel`.
    """
    m = lay.m
    k = m + len(slack_rows)
    P = np.zeros((k, k))
    P[:m, :m] = 2.0 * lay.W
    q = np.zeros(k)
    if uref is not None:
        q[:m] = 2.0 * lay.W @ (np.array(ul) - np.array(uref))
    G = np.zeros((lay.r, k))
    h = np.zeros(lay.r)
    scales = []
    for j, row in enumerate(rows):
        a, b = (row.a, row.b) if hasattr(row, "a") else row
        sc = row_scale(a, b)
        scales.append(sc)
        G[j, :m] = [ak / sc for ak in a]
        h[j] = b / sc
    lb = np.full(k, -_INF)
    ub = np.full(k, _INF)
    for col, j in enumerate(slack_rows):  # the slack in the equilibrated row's units (module notes)
        P[m + col, m + col], q[m + col] = slack_penalty(weights[lay.row_names[j]], scales[j], kind)
        G[j, m + col] = -1.0
        lb[m + col] = 0.0
    if lay.limits is not None:
        lb[:m] = np.array(lay.limits.lower) - np.array(ul)
        ub[:m] = np.array(lay.limits.upper) - np.array(ul)
    var = tuple(f"u_b{i}" for i in range(m)) + tuple(f"slack[{lay.row_names[j]}]" for j in slack_rows)
    return QPProblem(P, q, G, h, lb, ub, row_names=lay.row_names, var_names=var)

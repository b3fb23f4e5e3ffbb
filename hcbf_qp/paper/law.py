r"""The paper's scalar laws.

The barrier (eqs. 6-7), the proposed law (eqs. 8-10) with its unrolled
2-D fast path and its validating general path, and the original human-assist law (eqs. 3-4).

The scaled form these use is described in :mod:`hcbf_qp.paper`; where float64 cannot carry it
the law hands over to the 50-digit path of :mod:`hcbf_qp.paper.extended`.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from .._validate import as_array, as_float, as_float_list, check_choice
from ..errors import NotACBFError, NumericalRangeError, OutOfRangeError, ShapeError
from .extended import _law_extended
from .ranges import (
    _INF,
    _J_LO,
    _R_LO,
    _S_HI,
    _S_LO,
    _TINY,
    _WW_HI,
    _WW_LO,
    _barrier_scalars,
    _check_sign_of_zero,
    _isfinite,
    _not_a_cbf,
    _smul,
    _sqrt,
)
from .results import BarrierValue, HumanAssistResult, LawResult

__all__ = ["ACTIVATIONS", "barrier", "human_assist_law", "proposed_law"]

Activation = Literal["as_printed", "offset"]
ACTIVATIONS: tuple[str, ...] = ("as_printed", "offset")
"""``"as_printed"``: eq. 9 switches on ``I > Q`` (default). ``"offset"``:
switch on ``I + J > Q``, the condition under which the offset ``I + J - Q``
is positive (differs only outside the region)."""


def barrier(x_a: Any, x_h: Any, alpha: Any) -> BarrierValue:
    r"""Evaluate the paper's barrier (eqs. 6-7) and its gradients.

    Parameters
    ----------
    x_a : array_like, shape (n,)
        Vehicle position (m).
    x_h : array_like, shape (n,)
        Human desired point, the region's centre (m).
    alpha : float
        Region radius (m), ``>= 0``.

    Returns
    -------
    BarrierValue

    Notes
    -----
    With :math:`D = dB/ds`:

    .. math::

        D = \frac{s^2(3l + 2s)}{l^3} = r^2(3 + 2r),\ r = s/l \quad (l > 0),\qquad
        D = 1 \quad (l \le 0),

    :math:`\partial B/\partial x_a = -2De^\top`,
    :math:`\partial B/\partial x_h = 2De^\top`,
    :math:`\partial B/\partial\alpha = -4\alpha s^3/l^3` inside and 0 outside.
    The boundary ``l = 0`` takes the outside branch, as eq. 6 prints.
    """
    xa = as_float_list("x_a", x_a)
    xh = as_float_list("x_h", x_h, len(xa))
    a = as_float("alpha", alpha, nonnegative=True)
    e = [h - v for h, v in zip(xh, xa)]
    s = 0.0
    for ek in e:
        s += ek * ek
    if not _isfinite(s):
        raise NumericalRangeError("s = |x_h - x_a|^2", "the coordinates are too large")
    l = a * a - s
    B, D, dBda, _ = _barrier_scalars(s, l, a)
    g = np.array([_smul(2.0 * D, ek) for ek in e])
    return BarrierValue(
        B=B, dB_dx_a=-g, dB_dx_h=g, dB_dalpha=dBda, dB_ds=D, l=l, s=s, inside=l > 0.0
    )


def _scaled_terms(
    s: float,
    l: float,
    i: float,
    ww: float,
    alpha: float,
    alpha_dot: float,
    a: float,
    K: float,
    C: float,
    sign_of_zero: float,
    use_J: bool,
) -> tuple[float, float, float]:
    """Return ``(D, q, j)`` of the scaled law (see the module docstring).

    ``j = inf`` (or NaN) tells the caller to take the extended-range path: ``J`` overflowed, or
    (inside) ``D`` would leave the normal float64 range, or ``alpha / alpha_max`` underflowed.
    """
    if alpha > 0.0 and a < _TINY:
        return 1.0, 0.0, _INF
    if l > 0.0:
        if s == 0.0:
            return 0.0, _INF, 0.0
        r = s / l
        if r < _R_LO:  # also l = inf (alpha^2 overflowed): r = 0
            return 1.0, 0.0, _INF
        t = 1.0 / (3.0 / r + 2.0)
        D = r * r * (3.0 + 2.0 * r)
        q = a * (K * (l * t) + C / D) + 4.0 * alpha * alpha_dot * t
        return D, q, 0.0
    if s == 0.0 and alpha > 0.0:  # at the centre, alpha^2 underflowed to l = 0: inside in truth
        return 1.0, 0.0, _INF
    sg = -1.0 if l < 0.0 else sign_of_zero
    q = -(a * (K * s + C)) if sg < 0.0 else 0.0  # sign(0) = 0 on the boundary unless told -1
    if use_J and sg < 0.0:
        j = _sqrt(i * i + ww * ww)  # may overflow to inf: the caller takes the extended path
        if j < _J_LO:  # i^2 + w.w^2 underflowed: the extended path too
            j = _INF
    else:
        j = 0.0
    return 1.0, q, j


def _w_from_g(G: list[list[float]], e: tuple[float, ...], m: int) -> list[float]:
    """``w = -2 g^T e`` summed in row order (the batched form uses the same order)."""
    w = []
    for k in range(m):
        acc = G[0][k] * e[0]
        for jrow in range(1, len(e)):
            acc += G[jrow][k] * e[jrow]
        w.append(-2.0 * acc)
    return w


def _correction(w: list[float], ww: float, c_num: float) -> list[float]:
    """Return ``-c_num * w / ww`` with rescaling when ``ww`` is subnormal or huge."""
    if _WW_LO < ww < _WW_HI:
        c = -c_num / ww
        return [c * wk for wk in w]
    m = 0.0
    for wk in w:
        m = max(m, abs(wk))
    wn = [wk / m for wk in w]
    wwn = 0.0
    for wk in wn:
        wwn += wk * wk
    c = (-c_num / wwn) / m
    return [c * wk for wk in wn]


_F64 = np.dtype(np.float64)
_ndarray = np.ndarray


def proposed_law(
    *,
    x_a: Any,
    x_h: Any,
    alpha: Any,
    alpha_dot: Any,
    xh_dot: Any,
    u_c: Any,
    K: Any,
    C: Any,
    alpha_max: Any,
    f: Any = None,
    g: Any = None,
    activation: Activation = "as_printed",
    sign_of_zero: float = 0.0,
    use_J: bool = True,
) -> LawResult:
    r"""The human-centred CBF law of eqs. 8-10.

    Parameters
    ----------
    x_a : array_like, shape (n,)
        Vehicle state (m).
    x_h : array_like, shape (n,)
        Region centre, the human's desired point (m).
    alpha : float
        Region radius (m), ``0 <= alpha <= alpha_max``. In the paper's
        simulation this is the filtered radius :math:`\beta`.
    alpha_dot : float
        :math:`\dot\alpha` (m/s).
    xh_dot : array_like, shape (n,)
        :math:`\dot x_h` (m/s).
    u_c : array_like, shape (m,)
        F-AC input (m/s for the single integrator).
    K, C : float
        Gains of Definition 1, both ``> 0`` (K in 1/s, C in m^2/s).
    alpha_max : float
        Largest radius (m), ``> 0``.
    f : array_like, shape (n,), optional
        The value :math:`f(x_a)`; default 0.
    g : array_like, shape (n, m), optional
        The value :math:`g(x_a)`; default the identity (``m = n``).
    activation : {"as_printed", "offset"}
        Switch condition of eq. 9: ``I > Q`` as printed (default), or
        ``I + J > Q``. See ``docs/paper-notes.md``, ambiguity 2.
    sign_of_zero : {0, -1}
        :math:`\mathrm{sign}(0)` in eqs. 8 and 10; 0 (default) is the standard
        convention, -1 treats the boundary as outside in Q and J too (B always
        does, eq. 6). Ambiguity 3.
    use_J : bool
        Include the Sontag-type term J (eq. 10); ``False`` gives the law
        without it, for comparison.

    Returns
    -------
    LawResult

    Raises
    ------
    InvalidInputError
        NaN/inf, wrong shapes, ``alpha < 0``, ``alpha > alpha_max``,
        ``alpha_max <= 0``, ``K <= 0`` or ``C <= 0``.
    NotACBFError
        ``I > Q`` while :math:`L_g B = 0` (possible only with a rank-deficient
        ``g``): no input can satisfy the CBF condition.
    NumericalRangeError
        Finite inputs so large that an intermediate leaves float64.

    Examples
    --------
    The worked example of ``docs/paper-notes.md`` (inside, active):

    >>> r = proposed_law(x_a=[0, 0], x_h=[1, 0], alpha=2, alpha_dot=0, xh_dot=[0, 0],
    ...                  u_c=[-1, 0], K=1, C=1, alpha_max=4)
    >>> r.intervenes, round(r.u_b[0] * 22, 12), round(r.I * 27, 12), round(r.Q * 27, 12)
    (True, 7.0, 22.0, 15.0)
    """
    # Fast path: the paper's 2-D single integrator, float inputs (float64 arrays or
    # lists/tuples of floats). Anything else takes the general, fully validating path,
    # which performs the same arithmetic in the same order.
    if f is None and g is None and use_J is True and activation == "as_printed" and sign_of_zero == 0.0:
        try:
            t_ = type(x_a)
            if t_ is _ndarray and x_a.dtype is _F64:
                a0, a1 = x_a.tolist()
            elif t_ is list or t_ is tuple:
                a0, a1 = x_a
                if type(a0) is not float or type(a1) is not float:
                    raise TypeError
            else:
                raise TypeError
            t_ = type(x_h)
            if t_ is _ndarray and x_h.dtype is _F64:
                h0, h1 = x_h.tolist()
            elif t_ is list or t_ is tuple:
                h0, h1 = x_h
                if type(h0) is not float or type(h1) is not float:
                    raise TypeError
            else:
                raise TypeError
            t_ = type(xh_dot)
            if t_ is _ndarray and xh_dot.dtype is _F64:
                v0, v1 = xh_dot.tolist()
            elif t_ is list or t_ is tuple:
                v0, v1 = xh_dot
                if type(v0) is not float or type(v1) is not float:
                    raise TypeError
            else:
                raise TypeError
            t_ = type(u_c)
            if t_ is _ndarray and u_c.dtype is _F64:
                c0, c1 = u_c.tolist()
            elif t_ is list or t_ is tuple:
                c0, c1 = u_c
                if type(c0) is not float or type(c1) is not float:
                    raise TypeError
            else:
                raise TypeError
            fast = (
                type(alpha) is float and type(alpha_dot) is float and type(K) is float
                and type(C) is float and type(alpha_max) is float
                and _isfinite(alpha_dot + K + C + alpha_max)
                and 0.0 <= alpha <= alpha_max and alpha_max > 0.0 and K > 0.0 and C > 0.0
            )
            if fast:  # (nested lists from a (2, 1) array raise TypeError here)
                e0 = h0 - a0
                e1 = h1 - a1
                s = e0 * e0 + e1 * e1
                i = 2.0 * (e0 * (v0 - c0) + e1 * (v1 - c1))  # = 2 e.xh_dot + w.u_c
                # NaN/inf in a vector input propagates into s or i: the validating path then
                # names the argument. Underflow/overflow threats take the extended-range path.
                fast = (_S_LO < s < _S_HI or (e0 == 0.0 and e1 == 0.0)) and _isfinite(i)
        except (TypeError, ValueError):
            fast = False
        if fast:
            w0 = -2.0 * e0
            w1 = -2.0 * e1
            ww = 4.0 * s  # = w.w exactly (scaling by 4 commutes with rounding)
            l = alpha * alpha - s
            a = alpha / alpha_max
            if alpha > 0.0 and a < _TINY:  # alpha / alpha_max underflowed: exact path
                return _law_general(
                    x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g, activation,
                    sign_of_zero, use_J,
                )
            if l > 0.0:
                j = 0.0
                if s == 0.0:
                    D = 0.0
                    q = _INF
                else:
                    r = s / l
                    if r < _R_LO:  # D leaves float64's normal range (or l = inf): exact path
                        return _law_general(
                            x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g,
                            activation, sign_of_zero, use_J,
                        )
                    t = 1.0 / (3.0 / r + 2.0)
                    D = r * r * (3.0 + 2.0 * r)
                    q = a * (K * (l * t) + C / D) + 4.0 * alpha * alpha_dot * t
            elif l < 0.0:
                D = 1.0
                q = -(a * (K * s + C))
                j = _sqrt(i * i + ww * ww)
                if not _J_LO <= j < _INF:  # i^2 + w.w^2 overflowed or underflowed: exact path
                    return _law_general(
                        x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g, activation,
                        sign_of_zero, use_J,
                    )
            else:
                if s == 0.0 and alpha > 0.0:  # at the centre with alpha^2 underflowed: inside
                    return _law_general(
                        x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g, activation,
                        sign_of_zero, use_J,
                    )
                D = 1.0
                q = 0.0  # sign(0) = 0 on the boundary
                j = 0.0
            p = ((w0, w1), (c0, c1), alpha, alpha_dot, a, K, C)
            if i > q:
                if ww == 0.0:
                    raise _not_a_cbf(x_a)
                c = -((i + j) - q) / ww
                u0 = c * w0
                u1 = c * w1
                if not (_isfinite(u0) and _isfinite(u1)):
                    return _law_general(
                        x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g, activation,
                        sign_of_zero, use_J,
                    )
                return LawResult(np.array((u0, u1)), True, s, l, D, i, q, j, p)
            return LawResult(np.zeros(2), False, s, l, D, i, q, j, p)
    return _law_general(
        x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max, f, g, activation, sign_of_zero, use_J
    )


def _law_general(
    x_a: Any,
    x_h: Any,
    alpha: Any,
    alpha_dot: Any,
    xh_dot: Any,
    u_c: Any,
    K: Any,
    C: Any,
    alpha_max: Any,
    f: Any,
    g: Any,
    activation: Any,
    sign_of_zero: Any,
    use_J: bool,
) -> LawResult:
    """Any n, m, f, g and switches; validates every argument."""
    xa = as_float_list("x_a", x_a)
    n = len(xa)
    xh = as_float_list("x_h", x_h, n)
    xhd = as_float_list("xh_dot", xh_dot, n)
    al = as_float("alpha", alpha, nonnegative=True)
    ad = as_float("alpha_dot", alpha_dot)
    Kf = as_float("K", K, positive=True)
    Cf = as_float("C", C, positive=True)
    am = as_float("alpha_max", alpha_max, positive=True)
    if al > am:
        raise OutOfRangeError("alpha", alpha, f"alpha <= alpha_max = {am!r}")
    check_choice("activation", activation, ACTIVATIONS)
    sz = _check_sign_of_zero(sign_of_zero)
    if not isinstance(use_J, (bool, np.bool_)):
        raise ShapeError("use_J", use_J, "a bool")
    fv = None if f is None else as_float_list("f", f, n)
    if g is None:
        Gl = None
        uc = as_float_list("u_c", u_c, n)
    else:
        G = as_array("g", g, (n, "m"))
        if G.shape[1] == 0:
            raise ShapeError("g", g, f"shape ({n}, m) with m >= 1")
        Gl = G.tolist()
        uc = as_float_list("u_c", u_c, G.shape[1])
    return _law_floats(xa, xh, xhd, uc, fv, Gl, al, ad, Kf, Cf, am, sz, bool(use_J), activation == "offset")




def _law_floats(
    xa: list[float],
    xh: list[float],
    xhd: list[float],
    uc: list[float],
    fv: list[float] | None,
    Gl: list[list[float]] | None,
    al: float,
    ad: float,
    K: float,
    C: float,
    am: float,
    sz: float,
    use_J: bool,
    offset: bool,
) -> LawResult:
    """The law on validated floats, in the order of the 2-D fast path and the batch."""
    e = tuple(h - v for h, v in zip(xh, xa))
    s = e[0] * e[0]
    for ek in e[1:]:
        s += ek * ek
    l = al * al - s
    d = xhd if fv is None else [vk - fk for vk, fk in zip(xhd, fv)]
    if Gl is None:
        # g = I: w = -2e, so i = 2 e.(xh_dot - f - u_c) and w.w = 4 s (as the fast path)
        w = [-2.0 * ek for ek in e]
        d = [dk - ck for dk, ck in zip(d, uc)]
        acc = e[0] * d[0]
        for ek, dk in zip(e[1:], d[1:]):
            acc += ek * dk
        i = 2.0 * acc
        ww = 4.0 * s
    else:
        w = _w_from_g(Gl, e, len(uc))
        # i = 2 e.(xh_dot - f) + w.u_c
        acc = e[0] * d[0]
        for ek, dk in zip(e[1:], d[1:]):
            acc += ek * dk
        i = 2.0 * acc
        ww = 0.0
        for k, (wk, uk) in enumerate(zip(w, uc)):
            i += wk * uk
            ww = wk * wk if k == 0 else ww + wk * wk
    e_zero = not any(e)
    w_zero = not any(w)
    regular = (
        (_S_LO < s < _S_HI or e_zero) and (_S_LO < ww < _S_HI or w_zero) and _isfinite(i)
    )
    if regular:
        a = al / am
        D, q, j = _scaled_terms(s, l, i, ww, al, ad, a, K, C, sz, use_J)
        regular = _isfinite(j)
    if not regular:
        return _law_extended(xa, xh, xhd, uc, fv, Gl, al, ad, K, C, am, sz, use_J, offset)
    active = (i + j > q) if offset else (i > q)
    p = (tuple(w), tuple(uc), al, ad, a, K, C)
    if active:
        if ww == 0.0:
            raise _not_a_cbf(xa)
        c = -((i + j) - q) / ww
        ub = [c * wk for wk in w]
        for v in ub:
            if not _isfinite(v):
                return _law_extended(xa, xh, xhd, uc, fv, Gl, al, ad, K, C, am, sz, use_J, offset)
        return LawResult(np.array(ub), True, s, l, D, i, q, j, p)
    return LawResult(np.zeros(len(uc)), False, s, l, D, i, q, j, p)


def human_assist_law(
    *, LfB: Any, LgB: Any, dB_dt: Any, B: Any, u_h: Any, K: Any, C: Any
) -> HumanAssistResult:
    r"""The original human-assist law of Nakamura et al. (eqs. 3-4).

    .. math::

        I = L_f B + L_g B\,u_h + \partial B/\partial t,\qquad Q = K B + C,

    .. math::

        u = -\frac{I - Q}{L_g B\,L_g B^\top} L_g B^\top \ (I > Q),\qquad
        u = 0 \ (I \le Q).

    Parameters
    ----------
    LfB : float
        :math:`L_f B` at the state.
    LgB : array_like, shape (m,)
        :math:`L_g B` (a row, given as a 1-D array).
    dB_dt : float
        :math:`\partial B/\partial t`.
    B : float
        Barrier value, ``>= 0`` (Definition 1: B is non-negative).
    u_h : array_like, shape (m,)
        Human input.
    K, C : float
        Gains, both ``> 0``.

    Raises
    ------
    NotACBFError
        ``I > Q`` with ``L_g B = 0``.
    """
    lfb = as_float("LfB", LfB)
    lgb = as_float_list("LgB", LgB)
    dbdt = as_float("dB_dt", dB_dt)
    b = as_float("B", B, nonnegative=True)
    uh = as_float_list("u_h", u_h, len(lgb))
    Kf = as_float("K", K, positive=True)
    Cf = as_float("C", C, positive=True)
    I = lfb + dbdt
    ww = 0.0
    for gk, uk in zip(lgb, uh):
        I += gk * uk
        ww += gk * gk
    Q = Kf * b + Cf
    if not (_isfinite(I) and _isfinite(Q) and _isfinite(ww)):
        raise NumericalRangeError("I or Q (eq. 4)", "the inputs are too large")
    if I > Q:
        if not any(lgb):  # (ww may underflow to 0 for a tiny, non-zero L_g B: rescaled below)
            raise NotACBFError("the law must act (I > Q) but L_g B = 0: the barrier is not a CBF here")
        u = _correction(lgb, ww, I - Q)
        if not all(_isfinite(v) for v in u):
            raise NumericalRangeError("u", "L_g B is too close to zero for this I - Q")
        return HumanAssistResult(np.array(u), I, Q, True)
    return HumanAssistResult(np.zeros(len(lgb)), I, Q, False)

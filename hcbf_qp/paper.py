r"""The paper's laws, exactly: the reference implementation of hcbf-qp.

Sato & Wada, *Human-Centered Cooperative Control Coupling Autonomous and Haptic
Shared Control via Control Barrier Function*, IFAC 2025 (arXiv 2511.19869).
Plain numpy and Python floats; no CasADi. Every other route of the package
(symbolic barriers, QP backends) is checked against this module.

Notation (SI units: positions in m, velocities in m/s, radii in m)
-------------------------------------------------------------------
Vehicle :math:`\dot x_a = f(x_a) + g(x_a)(u_c + u_b)`, desired point
:math:`x_h`, region radius :math:`\alpha`, and

.. math::

    e = x_h - x_a,\qquad s = e^\top e,\qquad l = \alpha^2 - s \quad\text{(eq. 7)}

.. math::

    B = \begin{cases} s^3 / l^2 & l > 0 \text{ (inside)}\\ s & l \le 0 \text{ (outside)}
        \end{cases}\quad\text{(eq. 6)}

.. math::

    I &= L_f B + L_g B\,u_c + \tfrac{\partial B}{\partial x_h}\dot x_h,\\
    Q &= \operatorname{sign}(l)\,\tfrac{\alpha}{\alpha_{max}}(K B + C)
         - \tfrac{\partial B}{\partial \alpha}\dot\alpha \quad\text{(eq. 8)}\\
    J &= \max\bigl(0, -\operatorname{sign}(l)\sqrt{I^2 + \|L_g B\|^4}\bigr)
         \quad\text{(eq. 10)}\\
    u_b &= \begin{cases} -\dfrac{I + J - Q}{L_g B\, L_g B^\top} L_g B^\top & I > Q\\
           0 & I \le Q\end{cases}\quad\text{(eq. 9)}

The scaled form
---------------
Inside, :math:`dB/ds = D = r^2(3 + 2r)` with :math:`r = s/l`, and every term of
:math:`I` and :math:`Q` carries the factor :math:`D`, which grows like
:math:`1/l^3` as the vehicle nears the boundary (and :math:`B` like
:math:`1/l^2`). This module therefore computes the *scaled* quantities

.. math::

    w = -2 g^\top e = L_g B^\top / D,\qquad
    i = I / D = 2 e^\top(\dot x_h - f) + w^\top u_c,

.. math::

    q = Q / D = \tfrac{\alpha}{\alpha_{max}}\bigl(K\, l\, t + C / D\bigr)
        + 4 \alpha \dot\alpha\, t,\qquad t = \frac{r}{3 + 2r} \in (0, \tfrac12]

(outside :math:`D = 1`), decides activity by :math:`i > q` (equivalent to
:math:`I > Q` because :math:`D > 0`) and forms
:math:`u_b = -(i + j - q)\, w / (w^\top w)`, in which :math:`D` cancels. As
:math:`l \to 0^+`, :math:`t \to 1/2` and :math:`q \to 2\alpha\dot\alpha`
(plus a vanishing term): ``u_b`` reaches its finite limit without overflow however
small ``l`` is. (With float64 positions, ``l`` cannot come closer to 0 than about
``2.2e-16 alpha^2`` by rounding, so ``l ~ 1e-200`` needs radii near 1e-100 m; at metre
scale the printed formulas evaluated naively still agree with the scaled form to about
4e-16 because ``D`` stays below about 1e48 there. The scaled form is what keeps every
scale exact and the reported ``B, I, Q`` from overflowing into NaN.) The unscaled ``B``,
``I``, ``Q``, ``J`` and ``L_g B`` are reported as properties; where they exceed float64 (for example
``B`` at ``l = 1e-200``) they saturate to ``inf`` with the correct sign, never
NaN.

Where float64 cannot carry the scaled form (``s`` or ``w.w`` outside :data:`SCALED_RANGE`,
``alpha^2`` overflowing so that ``l = inf``, the ratio ``r = s/l`` below 1e-150 so that ``D``
would leave the normal range, ``alpha / alpha_max`` or ``J`` underflowing, ``alpha^2``
underflowing at the centre), the law takes a 50-digit decimal path with an unbounded exponent:
the activity and ``u_b`` are then exact, and the reported ``B, I, Q, J, LgB, dB_dalpha`` of such a
state are its exact values rounded to float64 (``Q = 1`` at ``alpha = 1e300``, ``1e-100`` at
``x_h = 1e-200, alpha = 1e-100``), while ``l`` saturates to ``inf`` and ``scale`` may underflow to
0. Only a result that is itself not representable raises :class:`NumericalRangeError`.

Choices where the paper is ambiguous are listed in ``docs/paper-notes.md``;
the ones that change results have switches here (``activation``,
``sign_of_zero``, ``use_J``, and ``rule`` of :func:`contraction_limit`).
"""

from __future__ import annotations

import decimal
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Literal

import numpy as np

from ._validate import as_array, as_float, as_float_list, check_choice
from .errors import NotACBFError, NumericalRangeError, OutOfRangeError, ShapeError

__all__ = [
    "ACTIVATIONS",
    "CONTRACTION_RULES",
    "SCALED_RANGE",
    "BarrierBatch",
    "BarrierValue",
    "HumanAssistResult",
    "LawBatchResult",
    "LawResult",
    "barrier",
    "barrier_batch",
    "beta_rate",
    "contraction_limit",
    "human_assist_law",
    "limited_beta_rate",
    "proposed_law",
    "proposed_law_batch",
]

Activation = Literal["as_printed", "offset"]
ACTIVATIONS: tuple[str, ...] = ("as_printed", "offset")
"""``"as_printed"``: eq. 9 switches on ``I > Q`` (default). ``"offset"``:
switch on ``I + J > Q``, the condition under which the offset ``I + J - Q``
is positive (differs only outside the region)."""

ContractionRule = Literal["derived", "as_printed"]
CONTRACTION_RULES: tuple[str, ...] = ("derived", "as_printed")

_sqrt = math.sqrt
_isfinite = math.isfinite
_INF = math.inf
# Below/above these, w.w is rescaled before use so subnormal or huge values
# keep full precision (never reached in physical use).
_WW_LO = 1e-280
_WW_HI = 1e280
SCALED_RANGE: tuple[float, float] = (1e-290, 1e290)
"""Open interval in which the scaled quantities ``s`` and ``w.w`` are computed in float64;
outside it (for the circle ``|x_h - x_a|`` below 1e-145 m or above 1e145 m) the law takes the
extended-range decimal path."""
_S_LO, _S_HI = SCALED_RANGE
# Inside, below this ratio r = s/l the scale D = r^2 (3 + 2r) would leave the normal float64
# range (or r itself underflow to 0, e.g. alpha^2 overflowing to l = inf): the law then takes
# the extended-range path, which also decides activity exactly (I = D i need not be negligible
# against Q there). Likewise when alpha / alpha_max underflows with alpha > 0.
_R_LO = 1e-150
_TINY = 2.2250738585072014e-308  # smallest normal float64
_J_LO = 1.5e-154  # below it, J = sqrt(i^2 + (w.w)^2) lost digits to underflow: extended path


def _sign(l: float, sign_of_zero: float) -> float:
    return 1.0 if l > 0.0 else (-1.0 if l < 0.0 else sign_of_zero)


def _smul(a: float, b: float) -> float:
    """``a * b`` with ``0 * inf = 0`` (saturating product for reporting)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _check_sign_of_zero(value: Any) -> float:
    if value in (0, -1) and not isinstance(value, bool):
        return float(value)
    raise OutOfRangeError(
        "sign_of_zero", value, "0 (sign(0) = 0, the standard convention) or -1 (boundary as outside)"
    )


# ---------------------------------------------------------------------------
# the barrier, eqs. 6-7
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BarrierValue:
    r"""Value and gradients of the paper's barrier at one state.

    Attributes
    ----------
    B : float
        Eq. 6 (``inf`` where it exceeds float64, i.e. ``s^3/l^2 > 1.8e308``).
    dB_dx_a, dB_dx_h : ndarray, shape (n,)
        :math:`\partial B/\partial x_a = -2 D e^\top` and
        :math:`\partial B/\partial x_h = 2 D e^\top` (saturating).
    dB_dalpha : float
        :math:`\partial B/\partial\alpha = -4\alpha s^3/l^3` inside, 0 outside.
    dB_ds : float
        :math:`D = dB/ds`: :math:`s^2(3l + 2s)/l^3` inside, 1 outside.
    l : float
        Eq. 7, :math:`\alpha^2 - s` (m^2).
    s : float
        :math:`\|x_h - x_a\|^2` (m^2).
    inside : bool
        ``l > 0``.
    """

    B: float
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: float
    dB_ds: float
    l: float
    s: float
    inside: bool


def _barrier_scalars(s: float, l: float, alpha: float) -> tuple[float, float, float, float]:
    """Return ``(B, D, dB_dalpha, r)`` for given ``s``, ``l``, ``alpha`` (saturating)."""
    if l > 0.0:
        if s == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        r = s / l
        rr = r * r
        D = rr * (3.0 + 2.0 * r)
        B = s * rr
        dBda = -4.0 * alpha * (rr * r) if alpha != 0.0 else 0.0
        return B, D, dBda, r
    return s, 1.0, 0.0, 0.0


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


# ---------------------------------------------------------------------------
# the proposed law, eqs. 8-10
# ---------------------------------------------------------------------------


class LawResult:
    r"""Result of :func:`proposed_law` at one state.

    Parameters
    ----------
    u_b, active, s, l, scale, i, q, j
        Stored as the attributes of the same names (below).
    p : tuple
        Internal: ``(w, u_c, alpha, alpha_dot, alpha / alpha_max, K, C)`` at the state (``w``
        and ``u_c`` as tuples of floats), from which the derived properties are computed.
        Results are built by :func:`proposed_law`; the constructor is not public API.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The CBF correction (eq. 9), m/s for the paper's single integrator.
    active : bool
        Whether the law intervenes (``I > Q`` as printed).
    inside : bool
        ``l > 0``.
    s, l : float
        :math:`\|e\|^2` and :math:`\alpha^2 - s` (m^2).
    scale : float
        :math:`D = dB/ds` (1 outside; ``inf`` or ``0`` when it leaves float64).
    i, q, j : float
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` when
        :math:`D` underflows to 0: the law is then certainly inactive).

    Notes
    -----
    Derived properties: ``u_a`` (:math:`u_c + u_b`), ``w`` (:math:`L_gB^\top/D = -2g^\top e`), and
    the unscaled ``B``, ``I``, ``Q``, ``J``, ``LgB``, ``LgB_norm2``,
    ``dB_dalpha``, which saturate to ``±inf`` where they leave float64, never NaN.
    """

    __slots__ = ("_p", "active", "i", "j", "l", "q", "s", "scale", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        active: bool,
        s: float,
        l: float,
        scale: float,
        i: float,
        q: float,
        j: float,
        p: tuple[Any, ...],
    ) -> None:
        self.u_b = u_b
        self.active = active
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._p = p  # (w, u_c, alpha, alpha_dot, alpha/alpha_max, K, C)

    @property
    def inside(self) -> bool:
        """``l > 0``: the vehicle is inside the region."""
        return self.l > 0.0

    @property
    def u_a(self) -> np.ndarray:
        """The applied input :math:`u_c + u_b`."""
        return np.asarray(self._p[1], dtype=np.float64) + self.u_b

    @property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = -2 g^\top e`."""
        return np.array(self._p[0], dtype=np.float64)

    @property
    def B(self) -> float:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return _barrier_scalars(self.s, self.l, self._p[2])[0]

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        r"""Eq. 8, :math:`L_fB + L_gB\,u_c + \partial B/\partial x_h\,\dot x_h`."""
        return _smul(self.scale, self.i)

    @property
    def Q(self) -> float:
        r"""Eq. 8, :math:`\mathrm{sign}(l)\frac{\alpha}{\alpha_{max}}(KB + C) - B_\alpha\dot\alpha`."""
        if self.q == _INF:  # D underflowed: evaluate unscaled (every term tiny but C)
            _, _, alpha, alpha_dot, a, K, C = self._p
            B, _, dBda, _ = _barrier_scalars(self.s, self.l, alpha)
            return a * (K * B + C) - _smul(dBda, alpha_dot)
        return _smul(self.scale, self.q)

    @property
    def J(self) -> float:
        """Eq. 10 (zero inside)."""
        return _smul(self.scale, self.j)

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D\,w^\top` (the row as a 1-D array)."""
        return np.array([_smul(self.scale, wk) for wk in self._p[0]])

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        ww = 0.0
        for wk in self._p[0]:
            ww += wk * wk
        return _smul(_smul(self.scale, self.scale), ww)

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return _barrier_scalars(self.s, self.l, self._p[2])[2]

    def __repr__(self) -> str:
        return (
            f"LawResult(u_b={self.u_b!r}, active={self.active}, inside={self.inside}, "
            f"l={self.l!r}, B={self.B!r}, I={self.I!r}, Q={self.Q!r}, J={self.J!r})"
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


def _not_a_cbf(x_a: Any) -> NotACBFError:
    return NotACBFError(
        "the law must act (I > Q) but L_g B = 0: no input changes B' at this state "
        f"(x_a={x_a!r}, g^T e = 0); the barrier is not a CBF here"
    )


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
    >>> r.active, round(r.u_b[0] * 22, 12), round(r.I * 27, 12), round(r.Q * 27, 12)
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


def _keep_sign(x: decimal.Decimal) -> float:
    """``float(x)``, but a non-zero value below the float range keeps its sign (as +-5e-324)."""
    v = float(x)
    if v == 0.0 and x != 0:
        return math.copysign(5e-324, float(decimal.Decimal(1).copy_sign(x)))
    return v


def _law_extended(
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
    """The scaled law in 50-digit decimal arithmetic with an unbounded exponent range.

    Taken only where float64 would underflow or overflow in an intermediate
    (``|x_h - x_a|`` below about 1e-145 m or above 1e145 m, or huge rates): the
    same formulas, exact to far below float64 rounding, so that such inputs still
    get the law's true value (or a :class:`NumericalRangeError` when that value
    itself is not representable), never a NaN or a spurious zero.
    """
    with decimal.localcontext() as ctx:
        ctx.prec = 50
        ctx.Emax = 10**8
        ctx.Emin = -(10**8)
        ctx.traps[decimal.InvalidOperation] = True
        ctx.traps[decimal.DivisionByZero] = True
        Dec = decimal.Decimal
        zero, one, two = Dec(0), Dec(1), Dec(2)
        r = zero
        e = [Dec(h) - Dec(v) for h, v in zip(xh, xa)]
        s = sum((ek * ek for ek in e), zero)
        A = Dec(al)
        l = A * A - s
        dv = [Dec(v) for v in xhd]
        if fv is not None:
            dv = [dk - Dec(fk) for dk, fk in zip(dv, fv)]
        ucd = [Dec(v) for v in uc]
        if Gl is None:
            w = [-two * ek for ek in e]
        else:
            w = [-two * sum((Dec(Gl[r][k]) * e[r] for r in range(len(e))), zero) for k in range(len(uc))]
        i = two * sum((ek * dk for ek, dk in zip(e, dv)), zero) + sum(
            (wk * uk for wk, uk in zip(w, ucd)), zero
        )
        ww = sum((wk * wk for wk in w), zero)
        a = A / Dec(am)
        Kd, Cd = Dec(K), Dec(C)
        if l > 0 and s > 0:
            r = s / l
            t = r / (3 + two * r)
            D = r * r * (3 + two * r)
            q = a * (Kd * (l * t) + Cd / D) + 4 * A * Dec(ad) * t
            j = zero
        elif l > 0:  # s = 0: at the centre, D = 0, certainly inactive
            D, q, j = zero, None, zero
        else:
            D = one
            sg = Dec(-1) if l < 0 else Dec(sz)
            q = sg * (a * (Kd * s + Cd))
            j = max(zero, -sg * (i * i + ww * ww).sqrt()) if use_J else zero
        if q is None:
            active = False
        else:
            active = (i + j > q) if offset else (i > q)
        p = (tuple(float(wk) for wk in w), tuple(uc), al, ad, float(a), K, C)
        qf = math.inf if q is None else float(q)
        if qf == 0.0 and q != 0:
            qf = _keep_sign(q)  # type: ignore[arg-type]
        # l saturates to +-inf where alpha^2 leaves float64 (the law's answer may still be
        # representable); D may underflow to 0, then q = inf as in the float path
        fields = (_keep_sign(s), _keep_sign(l), float(D), float(i), qf, float(j))
        if (
            not all(_isfinite(v) for v in (fields[0], fields[2], fields[3]))
            or math.isnan(qf)
            or not _isfinite(fields[5])
        ):
            raise NumericalRangeError("I, Q or J (eq. 8-10)", "the inputs are too large for float64")
        if fields[2] == 0.0 and l > 0 and s > 0:
            fields = (*fields[:4], math.inf, *fields[5:])  # as the float path: D underflowed
        # the unscaled quantities, exactly (saturating to +-inf, never NaN)
        if l > 0 and s > 0:
            B = s * r * r
            dBda = -4 * A * r * r * r
            Qd = D * q  # type: ignore[operator]
        elif l > 0:
            B = dBda = zero
            Qd = a * Cd
        else:
            B, dBda, Qd = s, zero, q  # type: ignore[assignment]
        exact = (  # float() of a Decimal rounds correctly, to +-inf or +-0 beyond float64
            float(B), float(D * i), float(Qd), float(D * j), float(dBda),
            tuple(float(D * wk) for wk in w), float(D * D * ww),
        )
        if active:
            if ww == 0:
                raise _not_a_cbf(xa)
            c = -((i + j) - q) / ww  # type: ignore[operator]
            ub = [float(c * wk) for wk in w]
            if not all(_isfinite(v) for v in ub):
                raise NumericalRangeError("u_b", "the correction exceeds float64")
            return _ExactLawResult(np.array(ub), True, *fields, p, exact)
        return _ExactLawResult(np.zeros(len(uc)), False, *fields, p, exact)


class _ExactLawResult(LawResult):
    """A :class:`LawResult` of the extended-range path, with its unscaled quantities stored.

    They were computed exactly (50 digits, unbounded exponent), not derived from the float
    fields (whose scale ``D`` may have underflowed to 0 or ``l`` saturated to ``inf``).
    """

    __slots__ = ("_exact",)

    def __init__(
        self,
        u_b: np.ndarray,
        active: bool,
        s: float,
        l: float,
        scale: float,
        i: float,
        q: float,
        j: float,
        p: tuple[Any, ...],
        exact: tuple[Any, ...],
    ) -> None:
        super().__init__(u_b, active, s, l, scale, i, q, j, p)
        self._exact = exact  # (B, I, Q, J, dB_dalpha, LgB, LgB_norm2)

    @property
    def B(self) -> float:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return float(self._exact[0])

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        """Eq. 8, :math:`I`."""
        return float(self._exact[1])

    @property
    def Q(self) -> float:
        """Eq. 8, :math:`Q`."""
        return float(self._exact[2])

    @property
    def J(self) -> float:
        """Eq. 10."""
        return float(self._exact[3])

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return float(self._exact[4])

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B`."""
        return np.array(self._exact[5], dtype=np.float64)

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        return float(self._exact[6])


# ---------------------------------------------------------------------------
# the original human-assist law, eqs. 3-4
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class HumanAssistResult:
    """Result of :func:`human_assist_law`.

    Attributes
    ----------
    u : ndarray, shape (m,)
        The assist input of eq. 3.
    I, Q : float
        Eq. 4.
    active : bool
        ``I > Q``.
    """

    u: np.ndarray
    I: float
    Q: float
    active: bool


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


# ---------------------------------------------------------------------------
# batched forms (leading axis N)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BarrierBatch:
    r""":func:`barrier_batch` result: the fields of :class:`BarrierValue` as arrays over N.

    Attributes
    ----------
    B : ndarray, shape (N,)
        Eq. 6 per state (``inf`` where it exceeds float64).
    dB_dx_a, dB_dx_h : ndarray, shape (N, n)
        :math:`\partial B/\partial x_a = -2 D e^\top` and
        :math:`\partial B/\partial x_h = 2 D e^\top` per state (saturating).
    dB_dalpha : ndarray, shape (N,)
        :math:`\partial B/\partial\alpha = -4\alpha s^3/l^3` inside, 0 outside.
    dB_ds : ndarray, shape (N,)
        :math:`D = dB/ds` (1 outside, 0 at :math:`x_a = x_h`).
    l : ndarray, shape (N,)
        Eq. 7, :math:`\alpha^2 - s` (m^2).
    s : ndarray, shape (N,)
        :math:`\|x_h - x_a\|^2` (m^2).
    inside : ndarray of bool, shape (N,)
        ``l > 0``.
    """

    B: np.ndarray
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: np.ndarray
    dB_ds: np.ndarray
    l: np.ndarray
    s: np.ndarray
    inside: np.ndarray


def _batch_vec(name: str, value: Any, N: int | None, n: int | None) -> np.ndarray:
    arr = as_array(name, value, (None, None) if np.ndim(value) == 2 else (None,))
    if arr.ndim == 1:  # one vector for all N
        if n is not None and arr.shape[0] != n:
            raise ShapeError(name, value, f"shape (N, {n}) or ({n},)", f"got shape {arr.shape}")
        return arr[None, :]
    if (N is not None and arr.shape[0] not in (N,)) or (n is not None and arr.shape[1] != n):
        raise ShapeError(
            name, value, f"shape ({N if N is not None else 'N'}, {n if n is not None else 'n'})",
            f"got shape {arr.shape}",
        )
    return arr


def _batch_scalar(name: str, value: Any, N: int, **kw: bool) -> np.ndarray:
    if np.ndim(value) == 0:
        return np.full(N, as_float(name, value, **kw))
    arr = as_array(name, value, (N,))
    if kw.get("positive") and not (arr > 0).all():
        raise OutOfRangeError(name, arr[~(arr > 0)][0], "values > 0")
    if kw.get("nonnegative") and not (arr >= 0).all():
        raise OutOfRangeError(name, arr[~(arr >= 0)][0], "values >= 0")
    return arr


def _e_s(x_a: np.ndarray, x_h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = x_h - x_a
    n = e.shape[1]
    with np.errstate(over="ignore"):
        s = e[:, 0] * e[:, 0]
        for k in range(1, n):
            s = s + e[:, k] * e[:, k]
    if not np.isfinite(s).all():
        raise NumericalRangeError("s = |x_h - x_a|^2", "the coordinates are too large")
    return e, s


def _smul_arr(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        out = a * b
    return np.where((a == 0.0) | (b == 0.0), 0.0, out)


def _barrier_arrays(
    s: np.ndarray, l: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vector form of :func:`_barrier_scalars`: ``(B, D, dB_dalpha)``."""
    ins = (l > 0.0) & (s > 0.0)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        r = np.where(ins, s / np.where(ins, l, 1.0), 0.0)
        rr = r * r
        D = np.where(ins, rr * (3.0 + 2.0 * r), np.where(l > 0.0, 0.0, 1.0))
        B = np.where(ins, s * rr, np.where(l > 0.0, 0.0, s))
        dBda = np.where(ins & (alpha != 0.0), -4.0 * alpha * (rr * r), 0.0)
    return B, D, dBda


def barrier_batch(x_a: Any, x_h: Any, alpha: Any) -> BarrierBatch:
    """Batched :func:`barrier` over N states (leading axis), vectorised numpy.

    Parameters
    ----------
    x_a : array_like, shape (N, n)
        Vehicle positions (m).
    x_h : array_like, shape (N, n) or (n,)
        Region centres (m); one centre broadcasts over N.
    alpha : float or array_like, shape (N,)
        Radii (m), ``>= 0``.
    """
    xa = as_array("x_a", x_a, (None, None))
    N, n = xa.shape
    xh = _batch_vec("x_h", x_h, N, n)
    al = _batch_scalar("alpha", alpha, N, nonnegative=True)
    e, s = _e_s(xa, xh)
    l = al * al - s
    B, D, dBda = _barrier_arrays(s, l, al)
    grad = _smul_arr(2.0 * D[:, None], e)
    return BarrierBatch(B=B, dB_dx_a=-grad, dB_dx_h=grad, dB_dalpha=dBda, dB_ds=D, l=l, s=s, inside=l > 0.0)


class LawBatchResult:
    r""":func:`proposed_law_batch` result: :class:`LawResult`'s fields as arrays over N.

    Eager attributes: ``u_b`` (N, m), ``active``, ``s``, ``l``, ``scale``,
    ``i``, ``q``, ``j`` (N,). Derived on access (cached): ``inside``, ``u_a``,
    ``w``, and the unscaled ``B``, ``I``, ``Q``, ``J``, ``LgB``,
    ``dB_dalpha``, which saturate to ``±inf`` where they leave float64.

    Results are built by :func:`proposed_law_batch` (also in place, with its ``out=``); the
    constructor is not public API.

    Parameters
    ----------
    u_b, active, s, l, scale, i, q, j : ndarray
        Stored as the attributes of the same names (below).
    w : ndarray, shape (N, m), or callable
        Internal: :math:`w = L_g B^\top / D = -2 g^\top e` per state, or a callable without
        arguments that computes it on first access of :attr:`w` (``g = I``: ``w = -2e``).
    u_c : ndarray, shape (N, m)
        Internal: the F-AC inputs, broadcast over N (for ``u_a``).
    alpha : ndarray, shape (N,)
        Internal: the radii (m), for the unscaled ``B``, ``Q`` and ``dB_dalpha``.
    alpha_dot, alpha_max, K, C : float or ndarray, shape (N,)
        Internal: :math:`\dot\alpha` (m/s), the largest radius (m) and the gains of
        Definition 1, for the unscaled ``Q``.

    Attributes
    ----------
    u_b : ndarray, shape (N, m)
        The CBF corrections (eq. 9).
    active : ndarray of bool, shape (N,)
        Whether the law intervenes at each state.
    s, l : ndarray, shape (N,)
        :math:`\|e\|^2` and :math:`\alpha^2 - s` (m^2).
    scale : ndarray, shape (N,)
        :math:`D = dB/ds` (1 outside; ``inf`` or ``0`` where it leaves float64).
    i, q, j : ndarray, shape (N,)
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` where :math:`D`
        underflows to 0).
    """

    def __init__(
        self,
        u_b: np.ndarray,
        active: np.ndarray,
        s: np.ndarray,
        l: np.ndarray,
        scale: np.ndarray,
        i: np.ndarray,
        q: np.ndarray,
        j: np.ndarray,
        w: Any,
        u_c: np.ndarray,
        alpha: np.ndarray,
        alpha_dot: Any,
        alpha_max: Any,
        K: Any,
        C: Any,
    ) -> None:
        self.u_b = u_b
        self.active = active
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._w = w  # ndarray, or a callable producing it (g = I: w = -2e)
        self._p = (u_c, alpha, alpha_dot, alpha_max, K, C)

    _exact_rows: list[tuple[int, Any]] = []  # noqa: RUF012 - states of the extended path

    def __len__(self) -> int:
        return int(self.s.shape[0])

    def _patch(self, arr: np.ndarray, name: str) -> np.ndarray:
        """``arr`` with the states of the extended-range path replaced by their exact values."""
        if self._exact_rows:
            arr = np.array(arr, dtype=np.float64)
            for k, r1 in self._exact_rows:
                arr[k] = getattr(r1, name)
        return arr

    @cached_property
    def inside(self) -> np.ndarray:
        """``l > 0``."""
        return self.l > 0.0

    @cached_property
    def u_a(self) -> np.ndarray:
        r"""Applied inputs :math:`u_c + u_b`, shape (N, m)."""
        return self._p[0] + self.u_b

    @cached_property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = -2 g^\top e`, shape (N, m)."""
        return self._w() if callable(self._w) else self._w

    @cached_property
    def _barrier(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        B, D, dBda = _barrier_arrays(self.s, self.l, self._p[1])
        return self._patch(B, "B"), D, self._patch(dBda, "dB_dalpha")

    @property
    def B(self) -> np.ndarray:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return self._barrier[0]

    @property
    def dB_dalpha(self) -> np.ndarray:
        r""":math:`\partial B/\partial\alpha`."""
        return self._barrier[2]

    @cached_property
    def I(self) -> np.ndarray:  # noqa: E743 - the paper's name
        """Eq. 8, unscaled."""
        return self._patch(_smul_arr(self.scale, self.i), "I")

    @cached_property
    def Q(self) -> np.ndarray:
        """Eq. 8, unscaled (evaluated directly where the scale underflowed)."""
        _, alpha, alpha_dot, alpha_max, K, C = self._p
        B, _, dBda = self._barrier
        under = self.q == np.inf
        with np.errstate(over="ignore", invalid="ignore"):
            direct = (alpha / alpha_max) * (K * B + C) - _smul_arr(dBda, np.broadcast_to(alpha_dot, B.shape))
        return self._patch(
            np.where(under, direct, _smul_arr(self.scale, np.where(under, 0.0, self.q))), "Q"
        )

    @cached_property
    def J(self) -> np.ndarray:
        """Eq. 10, unscaled (zero inside)."""
        return self._patch(_smul_arr(self.scale, self.j), "J")

    @cached_property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D w^\top`, shape (N, m)."""
        return self._patch(_smul_arr(self.scale[:, None], self.w), "LgB")


_CHUNK = 8192


def _law_kernel(
    s: np.ndarray,
    i: np.ndarray,
    ww: np.ndarray,
    w_cols: list[np.ndarray],
    regular: np.ndarray,
    al: np.ndarray,
    ad: Any,
    am: Any,
    K: Any,
    C: Any,
    boundary_outside: bool,
    use_J: bool,
    offset: bool,
    out: tuple[np.ndarray, ...],
    tmp: list[np.ndarray],
    base: int,
) -> np.ndarray:
    """The scaled law on one chunk, writing ``u_b, active, l, D, q, j`` into ``out``.

    The same operations, in the same order, as the scalar form (in-place ufuncs on
    preallocated scratch arrays ``tmp``). Returns the mask of rows that need the
    scalar extended-range path (``regular`` false, or an overflow in J or u_b);
    the caller overwrites their outputs.
    """
    ub_o, act_o, l_o, D_o, q_o, j_o = out
    t1, t2, t3, t4, t5 = tmp[:5]
    b1, b2, b3 = tmp[5], tmp[6], tmp[7]
    with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
        np.multiply(al, al, out=t1)
        np.subtract(t1, s, out=l_o)  # l = alpha^2 - s
        a = np.divide(al, am, out=t2)  # a = alpha / alpha_max
        ins = np.greater(l_o, 0.0, out=b1)
        r = np.divide(s, l_o, out=t3)  # r = s / l
        # as the scalar form: D off float64's normal range (r < _R_LO, also l = inf) or
        # alpha / alpha_max underflowed -> the extended path (s = 0 at the centre is regular)
        np.less(r, _R_LO, out=b3)
        b3 &= ins
        b3 &= s > 0.0
        b3 |= (a < _TINY) & (al > 0.0)
        b3 |= (l_o == 0.0) & (s == 0.0) & (al > 0.0)  # alpha^2 underflowed at the centre
        t = np.divide(3.0, r, out=t4)
        np.add(t, 2.0, out=t)
        np.divide(1.0, t, out=t)  # t = 1 / (3/r + 2)
        np.multiply(r, 2.0, out=t5)
        np.add(t5, 3.0, out=t5)
        np.multiply(r, r, out=t1)
        np.multiply(t1, t5, out=D_o)  # D = r r (3 + 2r)
        np.multiply(l_o, t, out=t1)
        np.multiply(t1, K, out=t1)
        np.divide(C, D_o, out=t5)
        np.add(t1, t5, out=t1)
        np.multiply(a, t1, out=t1)  # a (K (l t) + C / D)
        np.multiply(al, 4.0, out=t5)
        np.multiply(t5, ad, out=t5)
        np.multiply(t5, t, out=t5)
        np.add(t1, t5, out=t1)  # q inside
        neg = np.less_equal(l_o, 0.0, out=b2) if boundary_outside else np.less(l_o, 0.0, out=b2)
        np.multiply(s, K, out=t5)
        np.add(t5, C, out=t5)
        np.multiply(a, t5, out=t5)  # a (K s + C)
        q_o.fill(0.0)  # sign(0) = 0 on the boundary
        np.negative(t5, out=q_o, where=neg)
        np.copyto(q_o, t1, where=ins)
        j_o.fill(0.0)
        if use_J:
            np.multiply(i, i, out=t3)
            np.multiply(ww, ww, out=t5)
            np.add(t3, t5, out=t3)
            np.sqrt(t3, out=j_o, where=neg)
            b3 |= neg & (j_o < _J_LO)  # as the scalar form: J underflowed -> the extended path
        np.add(i, j_o, out=t3)  # i + j
        if offset:
            np.greater(t3, q_o, out=act_o)
        else:
            np.greater(i, q_o, out=act_o)
        np.subtract(t3, q_o, out=t3)  # (i + j) - q
        np.negative(t3, out=t3)
        np.divide(t3, ww, out=t3)  # c = -((i + j) - q) / w.w
        np.logical_not(act_o, out=b2)
        t3[b2] = 0.0
        for k, wk in enumerate(w_cols):
            np.multiply(t3, wk, out=ub_o[:, k])
        ok = np.isfinite(t3, out=b2)
        for k in range(len(w_cols)):
            ok &= np.isfinite(ub_o[:, k])
        ok &= np.isfinite(j_o)
    np.logical_not(ins, out=b1)
    D_o[b1] = 1.0
    ok &= regular
    np.logical_not(b3, out=b3)
    ok &= b3
    irregular = ~ok
    bad = act_o & (ww == 0.0) & ok
    if bad.any():
        k = int(np.argmax(bad))
        raise NotACBFError(
            f"state {base + k}: the law must act (I > Q) but L_g B = 0; the barrier is not a CBF here"
        )
    return irregular


def proposed_law_batch(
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
    out: LawBatchResult | None = None,
) -> LawBatchResult:
    r"""Batched :func:`proposed_law` over N states, vectorised numpy.

    Same parameters as :func:`proposed_law` with a leading axis N: ``x_a``
    (N, n); ``x_h``, ``xh_dot``, ``f`` (N, n) or (n,); ``u_c`` (N, m) or
    (m,); ``g`` (N, n, m) or (n, m); ``alpha``, ``alpha_dot``, ``K``, ``C``,
    ``alpha_max`` scalars or (N,). The arithmetic is the scalar form's, in the
    same order, so every state's result equals :func:`proposed_law`'s bit for
    bit. Work is done in cache-sized chunks of 8192 states.

    Parameters
    ----------
    x_a : array_like, shape (N, n)
        Vehicle states (m), one row per state, ``n >= 1``.
    x_h : array_like, shape (N, n) or (n,)
        Region centres (m); one centre is shared by all N states.
    alpha : float or array_like, shape (N,)
        Region radii (m), ``0 <= alpha <= alpha_max`` state by state.
    alpha_dot : float or array_like, shape (N,)
        :math:`\dot\alpha` (m/s).
    xh_dot : array_like, shape (N, n) or (n,)
        :math:`\dot x_h` (m/s).
    u_c : array_like, shape (N, m) or (m,)
        F-AC inputs (m/s for the single integrator).
    K, C : float or array_like, shape (N,)
        Gains of Definition 1, all ``> 0`` (K in 1/s, C in m^2/s).
    alpha_max : float or array_like, shape (N,)
        Largest radius (m), ``> 0``.
    f : array_like, shape (N, n) or (n,), optional
        The values :math:`f(x_a)`; default 0.
    g : array_like, shape (N, n, m) or (n, m), optional
        The values :math:`g(x_a)`; default the identity (``m = n``).
    activation : {"as_printed", "offset"}
        Switch condition of eq. 9, as in :func:`proposed_law` (default ``"as_printed"``).
    sign_of_zero : {0, -1}
        :math:`\mathrm{sign}(0)` in eqs. 8 and 10, as in :func:`proposed_law` (default 0).
    use_J : bool
        Include the term J (eq. 10), as in :func:`proposed_law` (default True).
    out : LawBatchResult, optional
        A previous result with the same N and m whose arrays are overwritten
        (like numpy's ``out=``), saving the allocation of about 65 bytes per
        state; it is returned. Arrays taken from it before stay aliased.

    Returns
    -------
    LawBatchResult

    Raises
    ------
    InvalidInputError
        As :func:`proposed_law`, for any state (the message names the argument and, for a
        radius above ``alpha_max``, the state); also an ``out`` of the wrong N or m.
    NotACBFError
        A state where the law must act but :math:`L_g B = 0` (the message gives its index).
    NumericalRangeError
        As :func:`proposed_law`.
    """
    xa = as_array("x_a", x_a, (None, None))
    N, n = xa.shape
    if n == 0:
        raise ShapeError("x_a", x_a, "shape (N, n) with n >= 1")
    xh = _batch_vec("x_h", x_h, N, n)
    xhd = _batch_vec("xh_dot", xh_dot, N, n)
    al = _batch_scalar("alpha", alpha, N, nonnegative=True)
    ad = _batch_param("alpha_dot", alpha_dot, N)
    Kf = _batch_param("K", K, N, positive=True)
    Cf = _batch_param("C", C, N, positive=True)
    am = _batch_param("alpha_max", alpha_max, N, positive=True)
    over = al > am
    if over.any():
        k = int(np.argmax(over))
        amk = am if np.ndim(am) == 0 else am[k]
        raise OutOfRangeError("alpha", al[k], f"alpha <= alpha_max = {amk!r} (state {k})")
    check_choice("activation", activation, ACTIVATIONS)
    sz = _check_sign_of_zero(sign_of_zero)
    if not isinstance(use_J, (bool, np.bool_)):
        raise ShapeError("use_J", use_J, "a bool")
    fv = None if f is None else _batch_vec("f", f, N, n)
    G = None
    if g is None:
        m = n
        uc = _batch_vec("u_c", u_c, N, n)
    else:
        G = as_array("g", g, (None, n, "m") if np.ndim(g) == 3 else (n, "m"))
        if G.ndim == 3 and G.shape[0] != N:
            raise ShapeError("g", g, f"shape ({N}, {n}, m) or ({n}, m)", f"got shape {G.shape}")
        m = G.shape[-1]
        if m == 0:
            raise ShapeError("g", g, f"shape ({n}, m) with m >= 1")
        uc = _batch_vec("u_c", u_c, N, m)

    if out is not None:
        if not isinstance(out, LawBatchResult) or out.u_b.shape != (N, m):
            raise ShapeError("out", out, f"a LawBatchResult of a previous call with N={N}, m={m}")
        ub, active, s, l, D, i, q, j = out.u_b, out.active, out.s, out.l, out.scale, out.i, out.q, out.j
    else:
        ub = np.empty((N, m))
        active = np.empty(N, dtype=bool)
        s, l, D, i, q, j = (np.empty(N) for _ in range(6))
    w_all = None if G is None else np.empty((N, m))
    c_max = min(N, _CHUNK)
    tmp = [np.empty(c_max) for _ in range(5)] + [np.empty(c_max, dtype=bool) for _ in range(3)]
    e_cols = [np.empty(c_max) for _ in range(n)]
    d_cols = [np.empty(c_max) for _ in range(n)]
    w_cols_g = None if G is None else [np.empty(c_max) for _ in range(m)]
    cww_g = np.empty(c_max)
    t_a = np.empty(c_max)

    def rows(arr: Any, k0: int, k1: int) -> Any:
        return arr[k0:k1] if np.ndim(arr) >= 1 and np.shape(arr)[0] == N and N > 1 else arr

    offset = activation == "offset"
    exact_rows: list[tuple[int, _ExactLawResult]] = []
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        for k0 in range(0, N, _CHUNK):
            k1 = min(N, k0 + _CHUNK)
            c = k1 - k0
            xh_c, xa_c, xhd_c, uc_c = rows(xh, k0, k1), xa[k0:k1], rows(xhd, k0, k1), rows(uc, k0, k1)
            f_c = None if fv is None else rows(fv, k0, k1)
            cs = s[k0:k1]
            ci = i[k0:k1]
            ta = t_a[:c]
            e = [col[:c] for col in e_cols]
            d = [col[:c] for col in d_cols]
            for k in range(n):
                np.subtract(xh_c[:, k], xa_c[:, k], out=e[k])
                if f_c is None:
                    np.copyto(d[k], np.broadcast_to(xhd_c[:, k], (c,)))
                else:
                    np.subtract(xhd_c[:, k], f_c[:, k], out=d[k])
            np.multiply(e[0], e[0], out=cs)
            for k in range(1, n):
                np.multiply(e[k], e[k], out=ta)
                np.add(cs, ta, out=cs)
            if G is None:
                # g = I: w = -2e, i = 2 e.(xh_dot - f - u_c), w.w = 4 s (as the scalar form)
                for k in range(n):
                    np.subtract(d[k], uc_c[:, k], out=d[k])
                np.multiply(e[0], d[0], out=ci)
                for k in range(1, n):
                    np.multiply(e[k], d[k], out=ta)
                    np.add(ci, ta, out=ci)
                np.multiply(ci, 2.0, out=ci)
                cww = np.multiply(cs, 4.0, out=cww_g[:c])
                w_cols = [np.multiply(ek, -2.0, out=dk) for ek, dk in zip(e, d)]  # reuse d
                regular = (cs > _S_LO) & (cs < _S_HI / 4.0)
                zero = cs == 0.0
                if zero.any():  # exactly at the centre is regular; an underflowed s is not
                    exact = zero.copy()
                    for ek in e:
                        exact &= ek == 0.0
                    regular |= exact
            else:
                Gc = G if G.ndim == 2 else G[k0:k1]
                w_cols = [col[:c] for col in w_cols_g]  # type: ignore[union-attr]
                for kk in range(m):
                    np.multiply(Gc[..., 0, kk], e[0], out=w_cols[kk])
                    for k in range(1, n):
                        np.multiply(Gc[..., k, kk], e[k], out=ta)
                        np.add(w_cols[kk], ta, out=w_cols[kk])
                    np.multiply(w_cols[kk], -2.0, out=w_cols[kk])
                    w_all[k0:k1, kk] = w_cols[kk]  # type: ignore[index]
                np.multiply(e[0], d[0], out=ci)
                for k in range(1, n):
                    np.multiply(e[k], d[k], out=ta)
                    np.add(ci, ta, out=ci)
                np.multiply(ci, 2.0, out=ci)
                ucb = np.broadcast_to(uc_c, (c, m))
                cww = cww_g[:c]
                np.multiply(w_cols[0], w_cols[0], out=cww)
                np.multiply(w_cols[0], ucb[:, 0], out=ta)
                np.add(ci, ta, out=ci)
                for k in range(1, m):
                    np.multiply(w_cols[k], ucb[:, k], out=ta)
                    np.add(ci, ta, out=ci)
                    np.multiply(w_cols[k], w_cols[k], out=ta)
                    np.add(cww, ta, out=cww)
                e_zero = e[0] == 0.0
                for ek in e[1:]:
                    e_zero &= ek == 0.0
                w_zero = w_cols[0] == 0.0
                for wk in w_cols[1:]:
                    w_zero &= wk == 0.0
                regular = (((cs > _S_LO) & (cs < _S_HI)) | e_zero) & (
                    ((cww > _S_LO) & (cww < _S_HI)) | w_zero
                )
            regular &= np.isfinite(ci)
            irregular = _law_kernel(
                cs, ci, cww, w_cols, regular, al[k0:k1], rows(ad, k0, k1), rows(am, k0, k1),
                rows(Kf, k0, k1), rows(Cf, k0, k1), sz == -1.0, bool(use_J), offset,
                (ub[k0:k1], active[k0:k1], l[k0:k1], D[k0:k1], q[k0:k1], j[k0:k1]),
                [arr[:c] for arr in tmp], k0,
            )
            for kk in (np.flatnonzero(irregular) + k0).tolist():  # rare: the scalar extended path
                r1 = _law_floats(
                    xa[kk].tolist(), _row(xh, kk), _row(xhd, kk), _row(uc, kk),
                    None if fv is None else _row(fv, kk),
                    None if G is None else (G if G.ndim == 2 else G[kk]).tolist(),
                    float(al[kk]), float(_row(ad, kk)), float(_row(Kf, kk)), float(_row(Cf, kk)),
                    float(_row(am, kk)), sz, bool(use_J), offset,
                )
                ub[kk] = r1.u_b
                active[kk] = r1.active
                s[kk], l[kk], D[kk], i[kk], q[kk], j[kk] = r1.s, r1.l, r1.scale, r1.i, r1.q, r1.j
                if w_all is not None:
                    w_all[kk] = r1._p[0]
                if isinstance(r1, _ExactLawResult):
                    exact_rows.append((kk, r1))

    if G is None:
        def w_lazy() -> np.ndarray:
            return -2.0 * (xh - xa)
        w_arg: Any = w_lazy
    else:
        w_arg = w_all
    args = (ub, active, s, l, D, i, q, j, w_arg, np.broadcast_to(uc, (N, m)), al, ad, am, Kf, Cf)
    if out is not None:
        out.__dict__.clear()  # drop cached derived properties
        out.__init__(*args)  # type: ignore[misc]
        res = out
    else:
        res = LawBatchResult(*args)
    if exact_rows:
        res._exact_rows = exact_rows
    return res


def _row(arr: Any, k: int) -> Any:
    """Row ``k`` of a per-state array (as a list for vectors), or the shared value."""
    if isinstance(arr, np.ndarray) and arr.ndim >= 1:
        row = arr[k] if arr.shape[0] > 1 or k == 0 else arr[0]
        return row.tolist() if row.ndim else float(row)
    return arr


def _batch_param(name: str, value: Any, N: int, **kw: bool) -> Any:
    """A per-state parameter: a Python float if scalar (cheap broadcasting), else (N,)."""
    if np.ndim(value) == 0:
        return as_float(name, value, **kw)
    return _batch_scalar(name, value, N, **kw)


# ---------------------------------------------------------------------------
# simulation-side pieces (Section 3.1)
# ---------------------------------------------------------------------------


def beta_rate(alpha: Any, beta: Any, eps: Any) -> float:
    r"""Low-pass radius rate :math:`\dot\beta = (\alpha - \beta)/\epsilon` (m/s).

    Parameters
    ----------
    alpha : float
        Radius commanded by the gripper (m), ``>= 0``.
    beta : float
        Filtered radius (m), ``>= 0``.
    eps : float
        Filter time constant (s), ``> 0``.

    Raises
    ------
    NumericalRangeError
        The rate exceeds float64 (``eps`` tiny against ``alpha - beta``).
    """
    a = as_float("alpha", alpha, nonnegative=True)
    b = as_float("beta", beta, nonnegative=True)
    ep = as_float("eps", eps, positive=True)
    rate = (a - b) / ep
    if not _isfinite(rate):
        raise NumericalRangeError(
            "beta_dot = (alpha - beta) / eps", f"eps = {ep!r} is too small for alpha - beta = {a - b!r}"
        )
    return rate


def contraction_limit(
    x_a: Any, x_h: Any, xh_dot: Any, *, v_max: Any = 2.0, rule: ContractionRule = "derived"
) -> float:
    r"""Largest admissible contraction speed :math:`-\dot\beta` of the region (m/s).

    Parameters
    ----------
    x_a, x_h, xh_dot : array_like, shape (n,)
        Vehicle position, region centre (m) and centre velocity (m/s).
    v_max : float
        The vehicle's top speed (m/s), ``> 0``; the paper's 2 m/s.
    rule : {"derived", "as_printed"}
        ``"as_printed"`` is the paper's formula,
        :math:`2 + |\dot x_h|` if :math:`(x_h - x_a)^\top x_h > 0`, else
        :math:`2 - |\dot x_h|`, with ``2`` read as ``v_max``. Its condition
        depends on where the origin is (ambiguity 4). ``"derived"`` (default)
        is the geometric limit: the nearest boundary point closes on the
        vehicle at :math:`-\dot\beta + \hat e^\top\dot x_h` with
        :math:`\hat e = (x_h - x_a)/\|x_h - x_a\|`, which a vehicle of top
        speed :math:`v_{max}` can match while
        :math:`-\dot\beta \le v_{max} - \hat e^\top \dot x_h`. At
        :math:`x_a = x_h` the worst direction is taken:
        :math:`v_{max} - \|\dot x_h\|`.

    Returns
    -------
    float
        The limit; negative when the centre outruns the vehicle (then the
        region must grow for the vehicle to keep up).
    """
    check_choice("rule", rule, CONTRACTION_RULES)
    xa = as_float_list("x_a", x_a)
    n = len(xa)
    xh = as_float_list("x_h", x_h, n)
    xhd = as_float_list("xh_dot", xh_dot, n)
    vm = as_float("v_max", v_max, positive=True)
    e = [h - v for h, v in zip(xh, xa)]
    speed = math.hypot(*xhd)
    if rule == "as_printed":
        cond = 0.0
        for ek, hk in zip(e, xh):
            cond += ek * hk
        return vm + speed if cond > 0.0 else vm - speed
    ne = math.hypot(*e)
    if ne == 0.0:
        return vm - speed
    proj = 0.0
    for ek, vk in zip(e, xhd):
        proj += (ek / ne) * vk
    return vm - proj


def limited_beta_rate(
    alpha: Any,
    beta: Any,
    eps: Any,
    x_a: Any,
    x_h: Any,
    xh_dot: Any,
    *,
    v_max: Any = 2.0,
    rule: ContractionRule = "derived",
    allow_growth: bool = False,
) -> float:
    r"""The filtered radius rate with the contraction limit applied (m/s).

    :math:`\dot\beta = \max\bigl((\alpha - \beta)/\epsilon,\ -c\bigr)` with
    :math:`c =` :func:`contraction_limit`. With ``allow_growth=False``
    (default) a negative limit is clipped to 0: the limit only ever slows a
    contraction, it never inflates the region against the operator. With
    ``allow_growth=True`` a negative limit forces the region to grow at
    :math:`|c|`, which keeps the vehicle inside even when the centre outruns it.

    Parameters
    ----------
    alpha, beta, eps, x_a, x_h, xh_dot, v_max, rule
        As in :func:`beta_rate` and :func:`contraction_limit`.
    allow_growth : bool
        See above.
    """
    # Fast path (the simulator's control loop): floats, 2-D lists/tuples, the derived rule.
    if rule == "derived" and allow_growth is False:
        try:
            a0, a1 = x_a
            h0, h1 = x_h
            v0, v1 = xh_dot
            fast = (
                type(alpha) is float and type(beta) is float and type(eps) is float
                and type(v_max) is float and type(a0) is float and type(a1) is float
                and type(h0) is float and type(h1) is float and type(v0) is float and type(v1) is float
                and alpha >= 0.0 and beta >= 0.0 and eps > 0.0 and v_max > 0.0
                and _isfinite(alpha + beta + eps + v_max + a0 + a1 + h0 + h1 + v0 + v1)
            )
        except (TypeError, ValueError):
            fast = False
        if fast:
            rate = (alpha - beta) / eps
            if not _isfinite(rate):
                return max(beta_rate(alpha, beta, eps), 0.0)  # raises NumericalRangeError
            e0 = h0 - a0
            e1 = h1 - a1
            ne = math.hypot(e0, e1)
            if ne == 0.0:
                c = v_max - math.hypot(v0, v1)
            else:
                proj = (e0 / ne) * v0
                proj += (e1 / ne) * v1
                c = v_max - proj
            return max(rate, -max(c, 0.0))
    rate = beta_rate(alpha, beta, eps)
    c = contraction_limit(x_a, x_h, xh_dot, v_max=v_max, rule=rule)
    if not allow_growth:
        c = max(c, 0.0)
    return max(rate, -c)

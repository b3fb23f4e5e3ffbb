r"""The paper's construction as a transform of any region function.

Sato & Wada build their barrier from the squared distance to the region centre.
The construction works for any *region function* :math:`s(x_a, x_h, \theta)`
with :math:`s \ge 0` and the region :math:`\{s < \alpha^2\}` (circle:
:math:`s = \|x_h - x_a\|^2`; an ellipse, a superellipse, a sphere, ... with
shape parameters :math:`\theta` such as axes or a rotation angle). With
:math:`l = \alpha^2 - s` (eq. 7),

.. math::

    B = \begin{cases} s^3 / l^2 & l > 0 \text{ (inside)}\\ s & l \le 0 \text{ (outside)}
        \end{cases}\quad\text{(eq. 6)}

and the law of eqs. 8-10 follows by the chain rule through :math:`s`:
:math:`\partial B/\partial(x_a, x_h, \theta) = D\,\partial s/\partial(x_a, x_h, \theta)` with

.. math::

    D = \frac{dB}{ds} = r^2(3 + 2r),\quad r = \frac{s}{l}\ \ (l > 0),\qquad D = 1\ \ (l \le 0),

while :math:`\alpha` enters only through :math:`l`:
:math:`\partial B/\partial\alpha = -4\alpha r^3` inside, 0 outside.

The scaled form (as :mod:`hcbf_qp.paper`)
------------------------------------------
Every term of :math:`I` and :math:`Q` carries :math:`D`, which grows like
:math:`1/l^3` at the boundary. The law is therefore evaluated on the scaled
quantities (divide by :math:`D > 0`):

.. math::

    w &= \Bigl(\frac{\partial s}{\partial x_a} g\Bigr)^\top = L_g B^\top / D,\\
    i &= I / D = \frac{\partial s}{\partial x_a} f + w^\top u_c
         + \frac{\partial s}{\partial x_h}\dot x_h + \frac{\partial s}{\partial\theta}\dot\theta,\\
    q &= Q / D = \frac{\alpha}{\alpha_{max}}\Bigl(K\,l\,t + \frac{C}{D}\Bigr) + 4\alpha\dot\alpha\,t,
         \quad t = \frac{r}{3 + 2r}\ \text{(inside)},\qquad
    q = \operatorname{sign}(l)\frac{\alpha}{\alpha_{max}}(K s + C)\ \text{(outside)},\\
    j &= J = \max\bigl(0, -\operatorname{sign}(l)\sqrt{i^2 + (w^\top w)^2}\bigr)\ \text{(outside, } D = 1),\\
    u_b &= -\frac{i + j - q}{w^\top w}\,w \quad (i > q),\qquad u_b = 0 \quad (i \le q).

The shape rate :math:`\dot\theta` joins :math:`\dot x_h` in :math:`i` (it is part
of :math:`\partial B/\partial t` exactly like the centre's motion). The symbolic
parts (:math:`s`, :math:`w`, :math:`i`, the gradients of :math:`s`) are one
CasADi Function compiled at construction and evaluated through bound buffers;
the scalar post-processing (:math:`l, r, t, D, q, j, u_b`) is done in Python
floats with the same operations, in the same order, as
:func:`hcbf_qp.paper.proposed_law`. For the circle this reproduces
:func:`~hcbf_qp.paper.proposed_law` to rounding (only the summation order of
:math:`i` differs), down to :math:`l` of the smallest float. The scaled
quantities must themselves fit float64 (:math:`s` and :math:`w^\top w` within
``[1e-290, 1e290]`` or zero, i.e. for the circle
:math:`10^{-145} < \|x_h - x_a\| < 10^{145}` m); outside that range, where the
paper's closed form falls back to extended-precision decimals, the transform
raises :class:`~hcbf_qp.errors.NumericalRangeError` rather than return a
rounded-away answer.

The law as a QP row
-------------------
:meth:`RegionLaw.row` returns the scaled row

.. math::

    w^\top u_b \le b,\qquad b = q - i - j\,[\text{active}],

with ``[active]`` the law's switch (:math:`i > q` as printed, or
:math:`i + j > q` with ``activation="offset"``). It is the unscaled eq. 9 row
:math:`L_g B\,u_b \le Q - I - J[\cdot]` divided by :math:`D > 0`, which leaves
the feasible set unchanged. The one-row min-norm QP
:math:`\min\|u_b\|^2` s.t. :math:`w^\top u_b \le b` has the solution
:math:`u_b = (b / w^\top w)\,w` if :math:`b < 0`, else 0, and

* active (:math:`i > q`, so :math:`b = q - i - j < 0` since :math:`j \ge 0`):
  :math:`u_b = -(i + j - q)\,w / w^\top w`, eq. 9;
* inactive (:math:`i \le q`): :math:`b = q - i \ge 0`, so :math:`u_b = 0`, eq. 9.

(With ``"offset"``: active iff :math:`b = q - i - j < 0`; inactive means
:math:`i + j \le q`, hence :math:`b = q - i \ge j \ge 0`.) So the QP with this
single row reproduces the law exactly; ``use_J=False`` drops :math:`J` from both.
Where :math:`D` is 0 (at :math:`x_a = x_h`) or underflows, the row is returned
unscaled, :math:`a = L_g B`, :math:`b = Q - I`, both finite.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ._recipe import check_picklable, deepcopy_recipe, rebuild
from ._validate import as_float, as_float_list, check_choice
from .barrier import (
    ConstraintRow,
    SymbolicBarrier,
    _as_mapping,
    _check_keys,
    _missing,
    _param_spec,
    _vals,
    guard,
)
from .dynamics import (
    ControlAffine,
    _as_sx,
    _as_system,
    _Buffered,
    _call_user,
    _check_dim,
    _check_name,
    _check_symbols,
)
from .errors import (
    BarrierDefinitionError,
    InvalidInputError,
    NotACBFError,
    NumericalRangeError,
    OutOfRangeError,
    ShapeError,
    UnknownNameError,
)
from .paper import ACTIVATIONS, SCALED_RANGE

__all__ = [
    "Region",
    "RegionBarrierValue",
    "RegionLaw",
    "RegionLawResult",
    "circle",
]

_sqrt = math.sqrt
_isfinite = math.isfinite
_F64 = np.float64
_INF = math.inf
# The scaled law is evaluated in float64 where s and w.w lie in this range (as hcbf_qp.paper;
# for the circle |x_h - x_a| between about 1e-145 m and 1e145 m). Outside it the paper falls
# back to extended-precision decimals for its closed form; a general region function is only
# available in float64, so the transform raises NumericalRangeError there instead.
_S_LO, _S_HI = SCALED_RANGE
_RESERVED = frozenset({"x", "x_a", "x_h", "alpha", "u", "u_c", "t"})


def _smul(a: float, b: float) -> float:
    """``a * b`` with ``0 * inf = 0`` (saturating product for reporting)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _barrier_scalars(s: float, l: float, alpha: float) -> tuple[float, float, float]:
    """``(B, D, dB/dalpha)`` from ``s``, ``l``, ``alpha`` (as the paper's, saturating)."""
    if l > 0.0:
        if s == 0.0:
            return 0.0, 0.0, 0.0
        r = s / l
        rr = r * r
        D = rr * (3.0 + 2.0 * r)
        B = s * rr
        dBda = -4.0 * alpha * (rr * r) if alpha != 0.0 else 0.0
        return B, D, dBda
    return s, 1.0, 0.0


def _floats(v: Any) -> list[float]:
    """A parameter value as a list of floats for the bound buffer (fast; numpy validates length)."""
    t = type(v)
    if t is float:
        return [v]
    if t is _F64:
        return [float(v)]
    if t is list:
        for e in v:
            if type(e) is not float:
                raise TypeError
        return v
    if t is np.ndarray and v.dtype.kind == "f":
        return v.ravel().tolist()
    if t is tuple:
        for e in v:
            if type(e) is not float:
                raise TypeError
        return list(v)
    raise TypeError  # anything else: the validating path


def _check_sign_of_zero(value: Any) -> float:
    if value in (0, -1) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    raise OutOfRangeError(
        "sign_of_zero", value, "0 (sign(0) = 0, the standard convention) or -1 (boundary as outside)"
    )


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RegionBarrierValue:
    r"""The transformed barrier and its gradients at one state (cf. :class:`hcbf_qp.paper.BarrierValue`).

    Attributes
    ----------
    B : float
        Eq. 6 (``inf`` where it exceeds float64).
    dB_dx_a : ndarray, shape (n,)
        :math:`D\,\partial s/\partial x_a` (saturating: ``0 * inf = 0``).
    dB_dx_h : ndarray, shape (n_h,)
        :math:`D\,\partial s/\partial x_h`.
    dB_dalpha : float
        :math:`-4\alpha r^3` inside, 0 outside.
    dB_dtheta : dict of str to ndarray
        :math:`D\,\partial s/\partial\theta_k`.
    dB_ds : float
        :math:`D`.
    l, s : float
        :math:`\alpha^2 - s` and :math:`s`.
    inside : bool
        ``l > 0``.
    """

    B: float
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: float
    dB_dtheta: dict[str, np.ndarray]
    dB_ds: float
    l: float
    s: float
    inside: bool


class RegionLawResult:
    r"""Result of :meth:`RegionLaw.step` (the fields of :class:`hcbf_qp.paper.LawResult`).

    Parameters
    ----------
    u_b, active, s, l, scale, i, q, j
        Stored as the attributes of the same names (below).
    w, u_c : list of float
        Stored as given; the attributes ``w`` and ``u_c`` return them as new arrays.
    p : tuple of float
        Internal: ``(alpha, alpha_dot, alpha / alpha_max, K, C)`` at the state, from which the
        unscaled properties are computed. Results are built by :meth:`RegionLaw.step`; the
        constructor is not public API.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The correction of eq. 9.
    active : bool
        Whether the law intervenes.
    s, l : float
        Region function and :math:`\alpha^2 - s`.
    scale : float
        :math:`D` (1 outside; 0 at :math:`s = 0` or when it underflows).
    i, q, j : float
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` where
        :math:`D` is 0: the law is then certainly inactive).
    w : ndarray, shape (m,)
        :math:`L_g B^\top / D`.
    u_c : ndarray, shape (m,)
        The F-AC input.

    Derived properties ``inside``, ``u_a`` and the unscaled ``B``, ``I``,
    ``Q``, ``J``, ``LgB``, ``LgB_norm2``, ``dB_dalpha`` saturate to ``±inf``
    where they leave float64, never NaN.
    """

    __slots__ = ("_p", "_uc", "_w", "active", "i", "j", "l", "q", "s", "scale", "u_b")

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
        w: list[float],
        u_c: list[float],
        p: tuple[float, float, float, float, float],
    ) -> None:
        self.u_b = u_b
        self.active = active
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._w = w
        self._uc = u_c
        self._p = p  # (alpha, alpha_dot, alpha/alpha_max, K, C)

    @property
    def inside(self) -> bool:
        """``l > 0``."""
        return self.l > 0.0

    @property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = (\partial s/\partial x_a\, g)^\top`."""
        return np.array(self._w)

    @property
    def u_c(self) -> np.ndarray:
        """The F-AC input."""
        return np.array(self._uc)

    @property
    def u_a(self) -> np.ndarray:
        """The applied input :math:`u_c + u_b`."""
        return np.array(self._uc) + self.u_b

    @property
    def B(self) -> float:
        """Eq. 6."""
        return _barrier_scalars(self.s, self.l, self._p[0])[0]

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return _barrier_scalars(self.s, self.l, self._p[0])[2]

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        """Eq. 8 (unscaled)."""
        return _smul(self.scale, self.i)

    @property
    def Q(self) -> float:
        """Eq. 8 (unscaled; evaluated directly where the scale is 0)."""
        if self.q == _INF:
            alpha, alpha_dot, a, K, C = self._p
            B, _, dBda = _barrier_scalars(self.s, self.l, alpha)
            return a * (K * B + C) - _smul(dBda, alpha_dot)
        return _smul(self.scale, self.q)

    @property
    def J(self) -> float:
        """Eq. 10 (zero inside)."""
        return _smul(self.scale, self.j)

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D\,w^\top` (a row, as a 1-D array)."""
        return np.array([_smul(self.scale, wk) for wk in self._w])

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        ww = 0.0
        for wk in self._w:
            ww += wk * wk
        return _smul(_smul(self.scale, self.scale), ww)

    def __repr__(self) -> str:
        return (
            f"RegionLawResult(u_b={self.u_b!r}, active={self.active}, inside={self.inside}, "
            f"l={self.l!r}, B={self.B!r}, I={self.I!r}, Q={self.Q!r}, J={self.J!r})"
        )


# ---------------------------------------------------------------------------
# the region
# ---------------------------------------------------------------------------


class Region:
    r"""A region function :math:`s(x_a, x_h, \theta)` and the paper's barrier built on it.

    Parameters
    ----------
    s : callable
        ``s(x_a, x_h, **theta) -> casadi.SX`` (a scalar, :math:`\ge 0`,
        :math:`< \alpha^2` inside). ``x_a`` is the system's state symbol,
        ``x_h`` an ``SX`` of length ``center_dim``, each shape parameter an
        ``SX`` of its dimension (scalar for dimension 1).
    dynamics : ControlAffine
        The vehicle :math:`\dot x_a = f(x_a) + g(x_a)(u_c + u_b)`.
    center_dim : int, optional
        Dimension of :math:`x_h`; default the state dimension n.
    theta : mapping of str to int, optional
        Shape parameters and dimensions (e.g. ``{"axes": 2, "phi": 1}``);
        names other than ``x_a``, ``x_h``, ``alpha``, ``u_c``, ``x``, ``u``, ``t``.
    constant : iterable of str
        Shape parameters that do not vary (no rate). ``x_h`` and ``alpha``
        are always time-varying.
    name : str

    Attributes
    ----------
    name : str
    dynamics : ControlAffine
    n, m, center_dim : int
    theta : dict of str to int
    constant : frozenset of str
    varying_theta : tuple of str
    s_expr : casadi.SX
        :math:`s`; ``symbols`` maps ``"x_a"``, ``"x_h"`` and the shape
        parameters to their symbols.
    function : casadi.Function
        The packed Function ``[x_a, x_h, theta, x_h', theta'(varying), u_c] ->
        [s, i, w, L_f s, ds/dx_a, ds/dx_h, ds/dtheta]``, compiled once.

    Raises
    ------
    BarrierDefinitionError
        ``s`` fails on the symbols, is not a scalar, uses other symbols, or
        does not depend on ``x_a``; bad names or dimensions.
    """

    def __init__(
        self,
        s: Callable[..., Any],
        dynamics: ControlAffine,
        *,
        center_dim: int | None = None,
        theta: Mapping[str, int] | None = None,
        constant: Iterable[str] = (),
        name: str = "region",
    ) -> None:
        sys = _as_system("dynamics", dynamics)
        self.name = _check_name("name", name)
        constant = tuple(constant) if not isinstance(constant, str) else constant
        self._recipe: tuple[Any, tuple[Any, ...], dict[str, Any]] = (
            Region, (s, dynamics),
            {"center_dim": center_dim, "theta": theta, "constant": constant, "name": name},
        )
        self.dynamics = sys
        self.n = sys.n
        self.m = sys.m
        self.center_dim = sys.n if center_dim is None else _check_dim("center_dim", center_dim)
        spec, const = _param_spec(theta, constant, _RESERVED)
        self.theta = dict(spec)
        self.constant = const
        self.varying_theta = tuple(k for k in spec if k not in const)
        x = sys.x
        xh = ca.SX.sym("x_h", self.center_dim)
        th = {k: ca.SX.sym(k, d) for k, d in spec.items()}
        s_expr = _as_sx("s", _call_user("s", s, x, xh, **th), 1, 1)
        _check_symbols(
            "s",
            s,
            [s_expr],
            [x, xh, *th.values()],
            "x_a, x_h and the shape parameters "
            + (", ".join(spec) or "(none)")
            + " (use the symbols passed in)",
        )
        if not ca.depends_on(s_expr, x):
            raise BarrierDefinitionError("s", s, "a region function that depends on the state x_a")
        self.s_expr = s_expr
        self.symbols = {"x_a": x, "x_h": xh, **th}
        # compile once: s, the scaled i, w and the gradients of s
        m, h = self.m, self.center_dim
        xhd = ca.SX.sym("x_h_dot", h)
        thd = {k: ca.SX.sym(f"{k}_dot", spec[k]) for k in self.varying_theta}
        uc = ca.SX.sym("u_c", m)
        ds_dx = ca.densify(ca.jacobian(s_expr, x))
        Lfs = ca.densify(ds_dx @ sys.f_sym)
        w = ca.densify((ds_dx @ sys.g_sym).T)
        ds_dxh = ca.densify(ca.jacobian(s_expr, xh))
        grads = {k: ca.densify(ca.jacobian(s_expr, v)) for k, v in th.items()}
        i = Lfs + ca.dot(w, uc) + ds_dxh @ xhd
        for k, r in thd.items():
            i = i + grads[k] @ r
        ds_dth = ca.horzcat(*grads.values()) if grads else ca.SX(1, 0)
        z = ca.vertcat(x, xh, *th.values(), xhd, *thd.values(), uc)
        out = ca.densify(ca.vertcat(s_expr, i, w, Lfs, ds_dx.T, ds_dxh.T, ds_dth.T))
        self.function = ca.Function(f"{self.name}_terms", [z], [out], ["z"], ["terms"])
        self._ev = _Buffered(self.function)
        self._nz = int(z.shape[0])
        self._nth = sum(spec.values())
        self._barrier: SymbolicBarrier | None = None

    # -- argument packing ---------------------------------------------------

    def _theta_vals(self, theta: Any, theta_dot: Any, need_rates: bool) -> tuple[list[float], list[float]]:
        spec = self.theta
        if not spec and not theta and not theta_dot:  # the circle: nothing to check
            return [], []
        tm = _as_mapping("theta", theta)
        if len(tm) != len(spec) or any(k not in tm for k in spec):
            _check_keys("theta", tm, spec, f"the shape parameters of region {self.name!r}")
            expected = f"a value for every shape parameter of region {self.name!r}: " + ", ".join(spec)
            _missing("theta", tm, spec, expected)
        tv: list[float] = []
        for k, d in spec.items():
            tv += _vals(f"theta[{k!r}]", tm[k], d)
        rm = _as_mapping("theta_dot", theta_dot)
        rv: list[float] = []
        for k in rm:
            if k in self.constant:
                raise InvalidInputError(
                    "theta_dot",
                    k,
                    "rates only of the time-varying shape parameters: "
                    + (", ".join(self.varying_theta) or "(none)"),
                    f"{k!r} is declared constant",
                )
            if k not in spec:
                raise UnknownNameError(
                    "theta_dot",
                    k,
                    "one of the time-varying shape parameters: "
                    + (", ".join(self.varying_theta) or "(none)"),
                )
        if need_rates:
            _missing(
                "theta_dot",
                rm,
                self.varying_theta,
                f"a rate for every time-varying shape parameter of region {self.name!r}: "
                + ", ".join(self.varying_theta),
                " (declare it constant if it does not vary)",
            )
            for k in self.varying_theta:
                rv += _vals(f"theta_dot[{k!r}]", rm[k], spec[k])
        else:
            rv = [0.0] * sum(spec[k] for k in self.varying_theta)
        return tv, rv

    def _terms(self, vals: list[float]) -> list[float]:
        ev = self._ev
        ev.z[:] = vals
        ev.run()
        o: list[float] = ev.out.tolist()
        return o

    # -- the barrier ----------------------------------------------------------

    def barrier(
        self, x_a: Any, x_h: Any, alpha: Any, theta: Mapping[str, Any] | None = None
    ) -> RegionBarrierValue:
        r"""Eq. 6 on this region and its gradients (cf. :func:`hcbf_qp.paper.barrier`).

        Parameters
        ----------
        x_a : array_like, shape (n,)
        x_h : array_like, shape (center_dim,)
        alpha : float
            ``>= 0``.
        theta : mapping, optional
            Values of the shape parameters.

        Returns
        -------
        RegionBarrierValue
        """
        xa = as_float_list("x_a", x_a, self.n)
        xh = as_float_list("x_h", x_h, self.center_dim)
        al = as_float("alpha", alpha, nonnegative=True)
        tv, rv = self._theta_vals(theta, None, False)
        o = self._terms(xa + xh + tv + [0.0] * self.center_dim + rv + [0.0] * self.m)
        s = o[0]
        if not _isfinite(s):
            raise NumericalRangeError(f"s of region {self.name!r}", "not finite at this state")
        l = al * al - s
        B, D, dBda = _barrier_scalars(s, l, al)
        k = 3 + self.m
        gx = o[k : k + self.n]
        k += self.n
        gh = o[k : k + self.center_dim]
        k += self.center_dim
        gth = {}
        for name, d in self.theta.items():
            gth[name] = np.array([_smul(D, v) for v in o[k : k + d]])
            k += d
        for v in gx + gh:
            if not _isfinite(v):
                raise NumericalRangeError(f"ds/dx of region {self.name!r}", "not finite at this state")
        return RegionBarrierValue(
            B=B,
            dB_dx_a=np.array([_smul(D, v) for v in gx]),
            dB_dx_h=np.array([_smul(D, v) for v in gh]),
            dB_dalpha=dBda,
            dB_dtheta=gth,
            dB_ds=D,
            l=l,
            s=s,
            inside=l > 0.0,
        )

    def as_barrier(self, name: str | None = None) -> SymbolicBarrier:
        r"""The piecewise eq. 6 as a :class:`~hcbf_qp.barrier.SymbolicBarrier` (built once, cached).

        Parameters ``x_h``, ``alpha`` and the shape parameters (constant ones
        stay constant). The inside branch divides by
        :func:`~hcbf_qp.barrier.guard` ``(l > 0, l, 1)``, so it is finite where
        it is not taken:

        .. math::

            r = s / \operatorname{guard}(l > 0, l, 1),\qquad
            B = \operatorname{if\_else}(l > 0,\ s\,r^2,\ s).

        Parameters
        ----------
        name : str, optional
            Name of the barrier (an identifier). Default ``"<region name>_B"``: that barrier
            is compiled on the first call and returned by every later one; a barrier with an
            explicit name is compiled anew on each call and not cached.

        Returns
        -------
        SymbolicBarrier
        """
        if self._barrier is not None and name is None:
            return self._barrier
        old = [self.symbols["x_h"], *(self.symbols[k] for k in self.theta)]

        def fn(x: Any, x_h: Any, alpha: Any, **th: Any) -> Any:
            s = ca.substitute([self.s_expr], old, [x_h, *(th[k] for k in self.theta)])[0]
            l = alpha * alpha - s
            r = s / guard(l > 0, l, 1.0)
            return ca.if_else(l > 0, s * (r * r), s)

        params = {"x_h": self.center_dim, "alpha": 1, **self.theta}
        bar = SymbolicBarrier(
            fn, self.dynamics, params, constant=self.constant, name=name or f"{self.name}_B"
        )
        if name is None:
            self._barrier = bar
        return bar

    def law(
        self,
        *,
        K: Any,
        C: Any,
        alpha_max: Any,
        activation: str = "as_printed",
        sign_of_zero: float = 0.0,
        use_J: bool = True,
    ) -> RegionLaw:
        r"""The law of eqs. 8-10 on this region (cheap: nothing is compiled). See :class:`RegionLaw`.

        Parameters
        ----------
        K, C : float
            Gains of Definition 1, both ``> 0`` (K in 1/s; C in units of :math:`s` per
            second, m^2/s for the circle).
        alpha_max : float
            Largest radius (m for the circle), ``> 0``.
        activation : {"as_printed", "offset"}
            Switch of eq. 9: ``i > q`` (default) or ``i + j > q``
            (:data:`hcbf_qp.paper.ACTIVATIONS`).
        sign_of_zero : {0, -1}
            :math:`\mathrm{sign}(0)` in eqs. 8 and 10; 0 (default) or -1 (the boundary counts
            as outside).
        use_J : bool
            Include :math:`J` (eq. 10), in the law and in its row (default True).

        Returns
        -------
        RegionLaw

        Raises
        ------
        InvalidInputError
            A gain or ``alpha_max`` not finite and ``> 0``, an unknown ``activation``, a
            ``sign_of_zero`` other than 0 or -1, a ``use_J`` that is not a bool.
        """
        return RegionLaw(
            self, K=K, C=C, alpha_max=alpha_max, activation=activation, sign_of_zero=sign_of_zero, use_J=use_J
        )

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the recipe that built the region (see :mod:`hcbf_qp._recipe`)."""
        check_picklable(f"Region {self.name!r}", self._recipe)
        return (rebuild, self._recipe)

    def __deepcopy__(self, memo: dict[int, Any]) -> Region:
        out: Region = deepcopy_recipe(f"Region {self.name!r}", self._recipe, memo)
        return out

    def __repr__(self) -> str:
        return (
            f"Region(name={self.name!r}, n={self.n}, m={self.m}, center_dim={self.center_dim}, "
            f"theta={self.theta!r}, constant={sorted(self.constant)!r})"
        )


class RegionLaw:
    r"""The human-centred law (eqs. 8-10) on a :class:`Region`, in the scaled form.

    Parameters
    ----------
    region : Region
    K, C : float
        Gains of Definition 1, both ``> 0``.
    alpha_max : float
        Largest radius, ``> 0``.
    activation : {"as_printed", "offset"}
        Switch of eq. 9: ``i > q`` (default) or ``i + j > q``
        (:data:`hcbf_qp.paper.ACTIVATIONS`).
    sign_of_zero : {0, -1}
        :math:`\mathrm{sign}(0)` in eqs. 8 and 10.
    use_J : bool
        Include :math:`J` (eq. 10), in the law and in its row.

    Notes
    -----
    The identities of the paper's proof hold with
    :math:`\dot B = \frac{\partial B}{\partial x_a}\dot x_a + \frac{\partial B}{\partial x_h}\dot x_h
    + \frac{\partial B}{\partial\theta}\dot\theta + \frac{\partial B}{\partial\alpha}\dot\alpha`:
    active inside, :math:`\dot B = (\alpha/\alpha_{max})(K B + C)`; active outside,
    :math:`\dot B < 0`; inactive,
    :math:`\dot B \le \mathrm{sign}(l)(\alpha/\alpha_{max})(K B + C)`.
    """

    def __init__(
        self,
        region: Region,
        *,
        K: Any,
        C: Any,
        alpha_max: Any,
        activation: str = "as_printed",
        sign_of_zero: float = 0.0,
        use_J: bool = True,
    ) -> None:
        if not isinstance(region, Region):
            raise ShapeError("region", region, "a hcbf_qp.region.Region")
        self.region = region
        self.K = as_float("K", K, positive=True)
        self.C = as_float("C", C, positive=True)
        self.alpha_max = as_float("alpha_max", alpha_max, positive=True)
        self.activation = check_choice("activation", activation, ACTIVATIONS)
        self.sign_of_zero = _check_sign_of_zero(sign_of_zero)
        if not isinstance(use_J, (bool, np.bool_)):
            raise ShapeError("use_J", use_J, "a bool")
        self.use_J = bool(use_J)
        self._recipe: tuple[Any, tuple[Any, ...], dict[str, Any]] = (RegionLaw, (region,), {
            "K": self.K, "C": self.C, "alpha_max": self.alpha_max, "activation": self.activation,
            "sign_of_zero": self.sign_of_zero, "use_J": self.use_J,
        })
        self.name = region.name
        self.m = region.m
        self.n_rows = 1
        self._theta_names = tuple(region.theta)
        self._theta_rates = region.varying_theta
        self._n_params = 2 + len(self._theta_names)
        self._n_rates = 2 + len(self._theta_rates)
        self._n_xh_end = region.n + region.center_dim
        self._theta_dims = tuple((k, region.theta[k]) for k in self._theta_names)
        self._theta_rate_dims = tuple((k, region.theta[k]) for k in self._theta_rates)
        ev = region._ev  # the region's compiled terms, bound to numpy buffers
        self._z_mv = memoryview(ev.z)  # type: ignore[arg-type]
        self._out_mv = memoryview(ev.out)  # type: ignore[arg-type]
        self._pack = struct.Struct(f"{ev.z.shape[0]}d").pack_into
        self._unpack = struct.Struct(f"{ev.out.shape[0]}d").unpack_from
        self._run = ev.run

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the recipe (the region and the gains); nothing compiled is copied."""
        check_picklable(f"RegionLaw {self.name!r}", self._recipe)
        return (rebuild, self._recipe)

    def __deepcopy__(self, memo: dict[int, Any]) -> RegionLaw:
        out: RegionLaw = deepcopy_recipe(f"RegionLaw {self.name!r}", self._recipe, memo)
        return out

    @property
    def parameters(self) -> Mapping[str, int]:
        """``x_h``, ``alpha`` and the shape parameters (name -> dimension), for :meth:`rows`."""
        return {"x_h": self.region.center_dim, "alpha": 1, **self.region.theta}

    @property
    def rate_names(self) -> tuple[str, ...]:
        """The parameters whose rates :meth:`rows` needs: ``x_h``, ``alpha``, the varying shape ones."""
        return ("x_h", "alpha", *self.region.varying_theta)

    def step(
        self,
        *,
        x_a: Any,
        x_h: Any,
        alpha: Any,
        alpha_dot: Any,
        xh_dot: Any,
        u_c: Any,
        theta: Mapping[str, Any] | None = None,
        theta_dot: Mapping[str, Any] | None = None,
    ) -> RegionLawResult:
        r"""Evaluate the law at one state (cf. :func:`hcbf_qp.paper.proposed_law`).

        Parameters
        ----------
        x_a : array_like, shape (n,)
            Vehicle state.
        x_h : array_like, shape (center_dim,)
            Region centre.
        alpha : float
            Radius, ``0 <= alpha <= alpha_max``.
        alpha_dot : float
            :math:`\dot\alpha`.
        xh_dot : array_like, shape (center_dim,)
            :math:`\dot x_h`.
        u_c : array_like, shape (m,)
            F-AC input.
        theta, theta_dot : mapping, optional
            Shape parameters and the rates of the time-varying ones.

        Returns
        -------
        RegionLawResult

        Raises
        ------
        InvalidInputError
            NaN/inf, wrong shapes, missing or unknown names, ``alpha`` out of range.
        NotACBFError
            The law must act but :math:`w = 0` (e.g. :math:`L_g s = 0`).
        NumericalRangeError
            Finite inputs whose intermediates leave float64.
        """
        reg = self.region
        xa = as_float_list("x_a", x_a, reg.n)
        xh = as_float_list("x_h", x_h, reg.center_dim)
        al = as_float("alpha", alpha, nonnegative=True)
        ad = as_float("alpha_dot", alpha_dot)
        xhd = as_float_list("xh_dot", xh_dot, reg.center_dim)
        uc = as_float_list("u_c", u_c, reg.m)
        if al > self.alpha_max:
            raise OutOfRangeError("alpha", alpha, f"alpha <= alpha_max = {self.alpha_max!r}")
        tv, rv = reg._theta_vals(theta, theta_dot, True)
        o = reg._terms(xa + xh + tv + xhd + rv + uc)
        return self._law(o, al, ad, uc)

    def _scaled(
        self, o: Sequence[float], alpha: float, alpha_dot: float
    ) -> tuple[float, float, float, float, float, float, Sequence[float], float, bool]:
        """The scaled law's scalars ``(s, l, D, i, q, j, w, w.w, active)`` from the packed terms.

        The paper's operations, in its order (:func:`hcbf_qp.paper.proposed_law`).
        """
        m = self.m
        s = o[0]
        i = o[1]
        w = o[2 : 2 + m]
        ww = w[0] * w[0]
        for wk in w[1:]:
            ww += wk * wk
        w_zero = not any(w)
        if not (
            (_S_LO < s < _S_HI or s == 0.0) and (_S_LO < ww < _S_HI or w_zero) and _isfinite(i)
        ):
            raise NumericalRangeError(
                f"s, w.w or I / (dB/ds) of region {self.name!r}",
                f"s = {s!r}, w.w = {ww!r}, i = {i!r}: the scaled law needs s and w.w within "
                f"[{_S_LO}, {_S_HI}] (or zero); rescale the units",
            )
        l = alpha * alpha - s
        a = alpha / self.alpha_max
        K = self.K
        C = self.C
        if l > 0.0:
            j = 0.0
            if s == 0.0:
                D = 0.0
                q = _INF
            else:
                if l == _INF:  # alpha^2 overflowed (issue 10): was a ZeroDivisionError below
                    raise NumericalRangeError(
                        f"l = alpha^2 - s of region {self.name!r}", f"alpha = {alpha!r}; rescale the units"
                    )
                r = s / l
                t = 1.0 / (3.0 / r + 2.0) if r > 0.0 else 0.0
                D = r * r * (3.0 + 2.0 * r)
                q = _INF if D == 0.0 else a * (K * (l * t) + C / D) + 4.0 * alpha * alpha_dot * t
        else:
            D = 1.0
            sg = -1.0 if l < 0.0 else self.sign_of_zero
            q = -(a * (K * s + C)) if sg < 0.0 else 0.0  # sign(0) = 0 unless told -1
            if self.use_J and sg < 0.0:
                j = _sqrt(i * i + ww * ww)
                if not _isfinite(j):
                    raise NumericalRangeError("J (eq. 10)", "I or L_g B is too large")
            else:
                j = 0.0
        active = (i > q) if self.activation == "as_printed" else (i + j > q)
        if active and ww == 0.0:
            raise NotACBFError(
                f"region {self.name!r}: the law must act (I > Q) but L_g B = 0: no input changes B' "
                "at this state; the barrier is not a CBF here"
            )
        return s, l, D, i, q, j, w, ww, active

    def _law(self, o: list[float], alpha: float, alpha_dot: float, uc: list[float]) -> RegionLawResult:
        """The scalar post-processing of the scaled form (the paper's operations and order)."""
        s, l, D, i, q, j, w, ww, active = self._scaled(o, alpha, alpha_dot)
        p = (alpha, alpha_dot, alpha / self.alpha_max, self.K, self.C)
        if active:
            c = -((i + j) - q) / ww
            ub = [c * wk for wk in w]
            for v in ub:
                if not _isfinite(v):
                    raise NumericalRangeError("u_b", "L_g B is too close to zero for this I - Q")
            return RegionLawResult(np.array(ub), True, s, l, D, i, q, j, list(w), uc, p)
        return RegionLawResult(np.zeros(self.m), False, s, l, D, i, q, j, list(w), uc, p)

    def row_values(
        self,
        x: list[float],
        u_c: list[float],
        params: Mapping[str, Any],
        rates: Mapping[str, Any],
    ) -> list[tuple[list[float], float]]:
        r"""The row as ``[(a, b)]`` with plain floats: the shield's per-step path.

        Same row as :meth:`rows`. ``x`` and ``u_c`` must be lists of floats (the
        shield validates them); the parameters are packed straight into the
        compiled Function's bound buffer, and anything unusual (a missing or
        extra name, a wrong length, a non-float, NaN, a value out of range, a
        scaled quantity outside float64) falls back to the validating
        :meth:`rows`, which raises the typed error naming the argument.

        Parameters
        ----------
        x : list of float, length n
            The vehicle state :math:`x_a`, already validated by the caller.
        u_c : list of float, length m
            The F-AC input, already validated by the caller.
        params : mapping of str to float or sequence of float
            ``x_h`` (length ``center_dim``), ``alpha`` (a float, ``0 <= alpha <= alpha_max``)
            and every shape parameter.
        rates : mapping of str to float or sequence of float
            ``x_h`` (:math:`\dot x_h`), ``alpha`` (:math:`\dot\alpha`, a float) and every
            time-varying shape parameter's rate.

        Returns
        -------
        list of (list of float, float)
            One pair ``(a, b)``: scaled, ``a = w`` and ``b = q - i - j [active]``; unscaled,
            ``a = L_g B`` and ``b = Q - I``, where the scale :math:`D` is 0.
        """
        try:
            if len(params) != self._n_params or len(rates) != self._n_rates:
                raise KeyError
            alpha = params["alpha"]
            alpha_dot = rates["alpha"]
            if type(alpha) is _F64:  # a numpy scalar (an array element, a numpy gain) stays fast
                alpha = float(alpha)
            if type(alpha_dot) is _F64:
                alpha_dot = float(alpha_dot)
            if type(alpha) is not float or type(alpha_dot) is not float or not (
                0.0 <= alpha <= self.alpha_max and _isfinite(alpha_dot)
            ):
                raise TypeError
            vals = x + _floats(params["x_h"])
            if len(vals) != self._n_xh_end:
                raise ValueError  # a wrong length must not shift the packing: the validating path
            for k, dim in self._theta_dims:
                v = _floats(params[k])
                if len(v) != dim:
                    raise ValueError
                vals += v
            v = _floats(rates["x_h"])
            if len(v) != self.region.center_dim:
                raise ValueError
            vals += v
            for k, dim in self._theta_rate_dims:
                v = _floats(rates[k])
                if len(v) != dim:
                    raise ValueError
                vals += v
            vals += u_c
            self._pack(self._z_mv, 0, *vals)  # struct.error on a wrong count
            self._run()
            o = self._unpack(self._out_mv)
            s, l, D, i, q, j, w, _, active = self._scaled(o, alpha, alpha_dot)
        except (KeyError, TypeError, ValueError, NumericalRangeError, struct.error):
            row = self.rows(x, u_c, params, rates)[0]
            return [(row.a.tolist(), row.b)]
        if q == _INF:  # D = 0: the unscaled row, a = L_g B = D w, b = Q - I
            B, _, dBda = _barrier_scalars(s, l, alpha)
            Q = (alpha / self.alpha_max) * (self.K * B + self.C) - _smul(dBda, alpha_dot)
            return [([_smul(D, wk) for wk in w], Q - _smul(D, i))]
        return [(list(w), (q - i) - (j if active else 0.0))]

    # -- the QP row -----------------------------------------------------------

    def row_from(self, res: RegionLawResult) -> ConstraintRow:
        r"""The QP row of a computed law result (see the module docstring).

        Scaled: ``a = w``, ``b = q - i - j [active]``. Where the scale
        :math:`D` is 0 (``q = inf``): unscaled, ``a = L_g B``, ``b = Q - I``.
        ``info["scale"]`` is the factor the unscaled row was divided by.

        Parameters
        ----------
        res : RegionLawResult
            A result of :meth:`step` of this law (not checked: a result of another law gives
            that law's row under this law's name).

        Returns
        -------
        ConstraintRow
            ``value`` is :math:`B`; ``info`` holds ``B``, ``s``, ``l``, ``scale``, ``i``,
            ``q``, ``j``, ``active``, ``inside`` and ``u_b``.
        """
        if res.q == _INF:
            a = res.LgB
            b = res.Q - res.I
            scale = 1.0
        else:
            a = res.w
            b = (res.q - res.i) - (res.j if res.active else 0.0)
            scale = res.scale
        info = {
            "B": res.B,
            "s": res.s,
            "l": res.l,
            "scale": scale,
            "i": res.i,
            "q": res.q,
            "j": res.j,
            "active": res.active,
            "inside": res.inside,
            "u_b": res.u_b,
        }
        return ConstraintRow(a, b, self.name, res.B, info)

    def row(
        self,
        *,
        x_a: Any,
        x_h: Any,
        alpha: Any,
        alpha_dot: Any,
        xh_dot: Any,
        u_c: Any,
        theta: Mapping[str, Any] | None = None,
        theta_dot: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The QP row at one state: :meth:`row_from` of :meth:`step`.

        The same keyword-only arguments as :meth:`step` (units as the region's: m and m/s
        for the paper's circle on the single integrator).

        Parameters
        ----------
        x_a : array_like, shape (n,)
            Vehicle state (m).
        x_h : array_like, shape (center_dim,)
            Region centre (m).
        alpha : float
            Radius (m), ``0 <= alpha <= alpha_max``.
        alpha_dot : float
            :math:`\dot\alpha` (m/s).
        xh_dot : array_like, shape (center_dim,)
            :math:`\dot x_h` (m/s).
        u_c : array_like, shape (m,)
            F-AC input (m/s).
        theta, theta_dot : mapping, optional
            Shape parameters and the rates of the time-varying ones.

        Returns
        -------
        ConstraintRow

        Raises
        ------
        InvalidInputError, NotACBFError, NumericalRangeError
            As :meth:`step`.
        """
        return self.row_from(
            self.step(
                x_a=x_a,
                x_h=x_h,
                alpha=alpha,
                alpha_dot=alpha_dot,
                xh_dot=xh_dot,
                u_c=u_c,
                theta=theta,
                theta_dot=theta_dot,
            )
        )

    def rows(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> tuple[ConstraintRow, ...]:
        r"""The :class:`~hcbf_qp.barrier.RowSource` interface.

        ``params`` holds ``x_h``, ``alpha`` and the shape parameters; ``rates``
        holds ``x_h``, ``alpha`` and the time-varying shape parameters.

        Parameters
        ----------
        x : array_like, shape (n,)
            Vehicle state :math:`x_a`.
        u_c : array_like, shape (m,)
            F-AC input.
        params : mapping of str to array_like
            ``x_h`` (shape (center_dim,)), ``alpha`` (``0 <= alpha <= alpha_max``) and every
            shape parameter by name (:attr:`parameters`).
        rates : mapping of str to array_like
            ``x_h`` (:math:`\dot x_h`), ``alpha`` (:math:`\dot\alpha`) and every
            time-varying shape parameter's rate (:attr:`rate_names`).

        Returns
        -------
        tuple of ConstraintRow
            The one row of :meth:`row`.

        Raises
        ------
        InvalidInputError
            A missing ``x_h`` or ``alpha`` in either mapping, or as :meth:`step`.
        NotACBFError, NumericalRangeError
            As :meth:`step`.
        """
        pm = dict(_as_mapping("params", params))
        rm = dict(_as_mapping("rates", rates))
        for key, mp, what in (
            ("x_h", pm, "params"),
            ("alpha", pm, "params"),
            ("x_h", rm, "rates"),
            ("alpha", rm, "rates"),
        ):
            if key not in mp:
                raise InvalidInputError(
                    what, sorted(mp), f"a value for {key!r} (and the shape parameters)", f"missing {key!r}"
                )
        x_h = pm.pop("x_h")
        alpha = pm.pop("alpha")
        xh_dot = rm.pop("x_h")
        alpha_dot = rm.pop("alpha")
        return (
            self.row(
                x_a=x,
                x_h=x_h,
                alpha=alpha,
                alpha_dot=alpha_dot,
                xh_dot=xh_dot,
                u_c=u_c,
                theta=pm,
                theta_dot=rm,
            ),
        )

    def __repr__(self) -> str:
        return (
            f"RegionLaw(region={self.region.name!r}, K={self.K!r}, C={self.C!r}, "
            f"alpha_max={self.alpha_max!r}, "
            f"activation={self.activation!r}, sign_of_zero={self.sign_of_zero!r}, use_J={self.use_J})"
        )


def circle(
    dynamics: ControlAffine | None = None,
    *,
    position: Sequence[int] | None = None,
    name: str = "circle",
) -> Region:
    r"""The paper's circle, :math:`s = \|x_h - x_a[\mathrm{position}]\|^2`.

    Parameters
    ----------
    dynamics : ControlAffine, optional
        Default :func:`~hcbf_qp.dynamics.single_integrator` ``(2)``, the pilot study.
    position : sequence of int, optional
        Indices of the state that form the position compared with
        :math:`x_h` (default all of it; e.g. ``(0, 1)`` for the unicycle or
        the 2-D double integrator).
    name : str

    Examples
    --------
    The worked example of ``docs/paper-notes.md`` (inside, active):

    >>> law = circle().law(K=1.0, C=1.0, alpha_max=4.0)
    >>> r = law.step(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=2.0, alpha_dot=0.0,
    ...              xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
    >>> r.active, round(float(r.u_b[0]) * 22, 12)
    (True, 7.0)
    """
    if dynamics is None:
        from .dynamics import single_integrator

        dynamics = single_integrator(2)
    sys = _as_system("dynamics", dynamics)
    if position is None:
        idx = list(range(sys.n))
    else:
        try:
            idx = [int(k) for k in position]
        except (TypeError, ValueError) as exc:
            raise BarrierDefinitionError("position", position, "a sequence of state indices") from exc
        if not idx or len(set(idx)) != len(idx) or any(k < 0 or k >= sys.n for k in idx):
            raise BarrierDefinitionError("position", position, f"distinct state indices in 0..{sys.n - 1}")
    d = len(idx)

    def s(x_a: Any, x_h: Any) -> Any:
        return ca.sumsqr(x_h - x_a[idx])

    reg = Region(s, sys, center_dim=d, name=name)
    reg._recipe = (circle, (dynamics,), {"position": position, "name": name})  # picklable: no local s
    return reg

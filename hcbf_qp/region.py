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

The law of eqs. 8-10 on a region, in the scaled form, and its QP row are
:class:`~hcbf_qp.region_law.RegionLaw` (:mod:`hcbf_qp.region_law`); what the region and its law
return is in :mod:`hcbf_qp.region_result`. Every name is still importable from here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ._params import _as_mapping, _check_keys, _floats, _missing, _param_spec, _vals
from ._recipe import check_picklable, deepcopy_recipe, rebuild
from ._validate import as_float, as_float_list
from .barrier import SymbolicBarrier, guard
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
    NumericalRangeError,
    UnknownNameError,
)
from .region_law import _S_HI, _S_LO, RegionLaw, _check_sign_of_zero
from .region_result import RegionBarrierValue, RegionLawResult, _barrier_scalars, _smul

__all__ = [
    "Region",
    "RegionBarrierValue",
    "RegionLaw",
    "RegionLawResult",
    "circle",
]

# Re-exported for the modules that imported them from here before the split (issue 15).
_REEXPORTED = (_S_HI, _S_LO, _check_sign_of_zero, _floats)

_isfinite = math.isfinite
_RESERVED = frozenset({"x", "x_a", "x_h", "alpha", "u", "u_c", "t"})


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
        self._relative_degree: tuple[int, str] | None = None  # decided by the first RegionLaw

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
        bar._recipe = (_region_barrier, (self, name), {})  # fn is a closure: rebuild through the region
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
        RelativeDegreeError
            :math:`L_g s` vanishes identically on this system (relative degree > 1, e.g. a
            position on a double integrator): the message names the relative degree and the fix,
            :class:`~hcbf_qp.hocbf.HighOrderBarrier` on :meth:`as_barrier` with ``growth=(K, C)``.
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


def _region_barrier(region: Region, name: str | None) -> SymbolicBarrier:
    """``region.as_barrier(name)``: the recipe of a region's barrier (copies and pickles)."""
    return region.as_barrier(name)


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
    >>> r.intervenes, round(float(r.u_b[0]) * 22, 12)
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

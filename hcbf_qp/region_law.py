r"""The human-centred law (eqs. 8-10) on any :class:`~hcbf_qp.region.Region`, and its QP row.

:class:`RegionLaw` evaluates the paper's law on the barrier of eq. 6 built on a region
function :math:`s` (:mod:`hcbf_qp.region`), in the scaled form of :mod:`hcbf_qp.paper`, and
gives it to a shield as one row. Re-exported by :mod:`hcbf_qp.region`.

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
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ._params import _as_mapping, _floats
from ._recipe import check_picklable, deepcopy_recipe, rebuild
from ._validate import as_float, as_float_list, check_choice
from .constraint_row import ConstraintRow, RowInfo
from .errors import (
    InvalidInputError,
    NotACBFError,
    NumericalRangeError,
    OutOfRangeError,
    RelativeDegreeError,
    ShapeError,
)
from .paper import ACTIVATIONS, SCALED_RANGE
from .region_result import RegionLawResult, _barrier_scalars, _smul

if TYPE_CHECKING:
    from .region import Region

__all__ = ["RegionLaw"]

_sqrt = math.sqrt
_isfinite = math.isfinite
_F64 = np.float64
_INF = math.inf
# The scaled law is evaluated in float64 where s and w.w lie in this range (as hcbf_qp.paper;
# for the circle |x_h - x_a| between about 1e-145 m and 1e145 m). Outside it the paper falls
# back to extended-precision decimals for its closed form; a general region function is only
# available in float64, so the transform raises NumericalRangeError there instead.
_S_LO, _S_HI = SCALED_RANGE


def _check_first_order_region(region: Region) -> None:
    r"""Refuse the law's first-order row on a region whose :math:`L_g s` vanishes identically.

    :math:`L_g B = D\,L_g s` with :math:`D = dB/ds \ge 0` (zero only at :math:`s = 0`), so
    :math:`L_g B \equiv 0` exactly when :math:`L_g s \equiv 0`: then the input does not enter
    :math:`\dot B` (relative degree > 1, e.g. the circle on a position of a double integrator),
    and the law of eqs. 8-10 applies no correction far from the boundary and cannot act near it.
    Decided once per region (cached on it) by :func:`hcbf_qp.reldeg.relative_degree`, at
    construction only (issue 16).

    Raises
    ------
    RelativeDegreeError
        Naming the relative degree and the fix, a
        :class:`~hcbf_qp.hocbf.HighOrderBarrier` with ``growth=(K, C)`` on
        :meth:`Region.as_barrier`.
    """
    r = region._relative_degree
    if r is None:
        from .reldeg import relative_degree

        sys = region.dynamics
        syms = [v for k, v in region.symbols.items() if k != "x_a"]
        r = relative_degree(region.s_expr, sys.x, sys.f_sym, sys.g_sym, syms)[:2]
        region._relative_degree = r
    if r[0] != 1:
        deg = f"relative degree {r[0]}" if r[0] else f"no input in its first {region.n} derivatives"
        raise RelativeDegreeError(
            "region",
            region.name,
            "a region function whose L_g s is not identically zero for the law's first-order row",
            f"L_g s = 0 (so L_g B = 0) identically ({r[1]}) on system {region.dynamics.name!r}: {deg}; "
            "the law of eqs. 8-10 (RegionLaw, Region.law) would never correct anything. Use "
            "hcbf_qp.hocbf.HighOrderBarrier(region.as_barrier(), class_k, growth=(K, C))"
            + (f" (order {r[0]})" if r[0] else ""),
        )


def _check_sign_of_zero(value: Any) -> float:
    if value in (0, -1) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    raise OutOfRangeError(
        "sign_of_zero", value, "0 (sign(0) = 0, the standard convention) or -1 (boundary as outside)"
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

    Raises
    ------
    RelativeDegreeError
        :math:`L_g s` vanishes identically on the region's system (relative degree > 1): the
        law would never correct anything; use :class:`~hcbf_qp.hocbf.HighOrderBarrier` on
        :meth:`Region.as_barrier` with ``growth=(K, C)``.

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
        from .region import Region

        if not isinstance(region, Region):
            raise ShapeError("region", region, "a hcbf_qp.region.Region")
        _check_first_order_region(region)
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
            xh = params["x_h"]
            xhd = rates["x_h"]
            cd = self.region.center_dim
            if (  # no shape parameters, lists of floats of the right lengths (the circle): packed as is
                not self._theta_dims and not self._theta_rate_dims and type(xh) is list and type(xhd) is list
                and len(xh) == cd and len(xhd) == cd and len(x) + cd == self._n_xh_end
            ):
                for v in xh:
                    if type(v) is not float:
                        raise TypeError
                for v in xhd:
                    if type(v) is not float:
                        raise TypeError
                self._pack(self._z_mv, 0, *x, *xh, *xhd, *u_c)  # struct.error on a wrong count
            else:
                vals = x + _floats(xh)
                if len(vals) != self._n_xh_end:
                    raise ValueError  # a wrong length must not shift the packing: the validating path
                for k, dim in self._theta_dims:
                    v = _floats(params[k])
                    if len(v) != dim:
                        raise ValueError
                    vals += v
                v = _floats(xhd)
                if len(v) != cd:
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
            ``q``, ``j``, ``intervenes``, ``inside`` and ``u_b`` (a :class:`RowInfo`; its
            deprecated ``active``, ``intervenes`` under the old name, warns when read).
        """
        if res.q == _INF:
            a = res.LgB
            b = res.Q - res.I
            scale = 1.0
        else:
            a = res.w
            b = (res.q - res.i) - (res.j if res.intervenes else 0.0)
            scale = res.scale
        info = RowInfo({
            "B": res.B,
            "s": res.s,
            "l": res.l,
            "scale": scale,
            "i": res.i,
            "q": res.q,
            "j": res.j,
            "active": res.intervenes,  # the key of before the rename (issue 15): warns when read
            "intervenes": res.intervenes,
            "inside": res.inside,
            "u_b": res.u_b,
        })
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

r"""High-order control barrier functions (Xiao & Belta's HOCBF; exponential CBFs).

A position barrier on a vehicle with mass has relative degree 2: the input (a force) does not
enter :math:`\dot h`, so a first-order row has :math:`a = 0` (refused with
:class:`~hcbf_qp.errors.RelativeDegreeError`). The high-order construction
(Xiao & Belta, "Control barrier functions for systems with high relative degree", CDC 2019;
with linear class-K functions it is the exponential CBF of Nguyen & Sreenath, ACC 2016) builds
a chain of auxiliary barriers

.. math::

    \psi_0 = h,\qquad \psi_i = \dot\psi_{i-1} + \kappa_i(\psi_{i-1})\quad (i = 1, \dots, r-1),

each without the input (the relative degree :math:`r` is the first order at which
:math:`L_g` of the chain does not vanish identically, detected symbolically by
:func:`hcbf_qp.reldeg.relative_degree`), and asks of the last one the affine row

.. math::

    \dot\psi_{r-1} + \kappa_r(\psi_{r-1}) \ge 0
    \iff -L_g\psi_{r-1}\,u_b \le L_f\psi_{r-1} + L_g\psi_{r-1}\,u_c
        + \frac{\partial\psi_{r-1}}{\partial t} + \kappa_r(\psi_{r-1}).

If :math:`\psi_i(x_0) \ge 0` for every :math:`i < r` initially and the row holds, every
:math:`\psi_i`, and :math:`h` in particular, stays non-negative (forward invariance of the
intersection of the sets :math:`\{\psi_i \ge 0\}`).

Time-varying parameters
-----------------------
A moving, resizing region makes :math:`h` depend on parameters :math:`p(t)` (the centre, the
radius). Each time derivative then brings one more derivative of :math:`p`:

.. math::

    \dot e = \frac{\partial e}{\partial x}(f + g u)
        + \sum_k\sum_{j} \frac{\partial e}{\partial p_k^{(j)}}\,p_k^{(j+1)},

so :math:`\psi_i` depends on :math:`p, \dot p, \dots, p^{(i)}` and the row on :math:`p^{(r)}`.
For every time-varying parameter ``p`` of the barrier the high-order barrier therefore takes
the derivatives up to order :math:`r-1` as *parameters*, named ``p_dot``, ``p_ddot``,
``p_d3``, ... (the rate of ``p`` is the value of ``p_dot``, never asked twice), and the
derivative of order :math:`r` as the *rate* of the highest one: for :math:`r = 2` and a
region centre ``x_h``, ``params`` has ``x_h`` and ``x_h_dot`` (its velocity) and ``rates`` has
``x_h_dot`` (its acceleration). For :math:`r = 1` this is :class:`~hcbf_qp.barrier.ZeroingBarrier`'s
interface, and the row equals it (the tests check it to rounding).

The paper's growth condition
----------------------------
Definition 1 of Sato & Wada asks :math:`\dot B \le K B + C` of a non-negative barrier that
grows toward the boundary. With ``growth=(K, C)`` the first auxiliary barrier is
:math:`\psi_1 = K B + C - \dot B` (:math:`\ge 0` is Definition 1's condition) and the chain
continues as above; :math:`r = 1` is :class:`~hcbf_qp.barrier.GrowthBarrier`'s row.

Everything symbolic (the chain, its Lie derivatives, the class-K expressions) is compiled into
one CasADi Function at construction and evaluated per step through bound buffers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ._params import _as_mapping, _check_keys, _float_vals, _missing, _vals
from ._recipe import FromRecipe
from ._validate import as_float, as_float_list
from .barrier import SymbolicBarrier
from .classk import ClassK, Linear, as_class_k
from .constraint_row import ConstraintRow, _OneRow
from .dynamics import _Buffered, _check_dim, _check_name
from .errors import (
    BarrierDefinitionError,
    NumericalRangeError,
    ShapeError,
    UnknownNameError,
)
from .reldeg import identically_zero, relative_degree

__all__ = ["HighOrderBarrier", "derivative_name"]

_isfinite = math.isfinite


def derivative_name(name: str, order: int) -> str:
    """The parameter name of the ``order``-th time derivative of parameter ``name``.

    ``p`` (0), ``p_dot`` (1), ``p_ddot`` (2), ``p_d3``, ``p_d4``, ...

    Parameters
    ----------
    name : str
        The barrier's parameter.
    order : int
        ``>= 0``.
    """
    if order == 0:
        return name
    if order == 1:
        return f"{name}_dot"
    if order == 2:
        return f"{name}_ddot"
    return f"{name}_d{order}"


class HighOrderBarrier(FromRecipe, _OneRow):
    r"""The high-order CBF row of a :class:`~hcbf_qp.barrier.SymbolicBarrier` (module docstring).

    Parameters
    ----------
    barrier : SymbolicBarrier
        :math:`h(x, p)` (or, with ``growth``, the paper's :math:`B`).
    class_k : float, ClassK or sequence of them
        :math:`\kappa_1, \dots, \kappa_r`: one for every order (a sequence of length :math:`r`)
        or one for all. A number is a :class:`~hcbf_qp.classk.Linear` gain (1/s). The inner
        ones (:math:`i < r`) are differentiated and must be ``smooth``. With ``growth`` the
        first order is Definition 1's and takes no class-K: give :math:`r - 1` of them (or one).
    growth : (float, float), optional
        ``(K, C)``, both ``> 0``: the chain starts from :math:`\psi_1 = K B + C - \dot B`.
    order : int, optional
        The relative degree you expect; checked against the detected one (a mismatch raises).
    max_order : int, optional
        Largest relative degree searched for; default the state dimension.
    name : str, optional
        Row name; default the barrier's name.

    Attributes
    ----------
    order : int
        The relative degree :math:`r` (detected).
    detected_by : str
        ``"structural"`` or ``"numerical"``: how the vanishing of the lower orders was decided.
    parameters : dict of str to int
        The barrier's parameters and the derivatives of the time-varying ones up to
        :math:`r - 1` (name -> dimension).
    rate_names : tuple of str
        The highest derivative parameter of each time-varying one (its rate is
        :math:`p^{(r)}`).
    class_ks : tuple of ClassK
        :math:`\kappa_i` per order (with ``growth``, ``None`` first).
    psi : list of casadi.SX
        The chain :math:`\psi_0, \dots, \psi_{r-1}` (symbolic); ``symbols`` maps the names of
        :attr:`parameters` and ``"x"`` to their symbols, ``rate_symbols`` the rate names.
    function : casadi.Function
        Packed ``[x, params, rates] -> [psi_0..psi_{r-1}, L_f psi, d psi/dt, L_g psi (m),
        kappa_r(psi_{r-1})]``, compiled once.

    Raises
    ------
    BarrierDefinitionError
        No input in the first ``max_order`` derivatives; an ``order`` other than the detected
        one; a derivative name taken by an existing parameter; a class-K that is not smooth at
        an inner order; a wrong number of class-K functions.
    """

    def __init__(
        self,
        barrier: SymbolicBarrier,
        class_k: Any = 1.0,
        *,
        growth: tuple[float, float] | None = None,
        order: int | None = None,
        max_order: int | None = None,
        name: str | None = None,
    ) -> None:
        if not isinstance(barrier, SymbolicBarrier):
            raise ShapeError("barrier", barrier, "a hcbf_qp.barrier.SymbolicBarrier")
        self._recipe = (HighOrderBarrier, (barrier, class_k), {
            "growth": growth, "order": order, "max_order": max_order, "name": name})
        self.barrier = barrier
        self.name = barrier.name if name is None else _check_name("name", name)
        self.m = barrier.m
        self.n = barrier.n
        if growth is None:
            self.growth: tuple[float, float] | None = None
        else:
            try:
                K, C = growth
            except (TypeError, ValueError) as exc:
                raise ShapeError("growth", growth, "a pair (K, C)") from exc
            self.growth = (
                as_float("growth[0] (K)", K, positive=True),
                as_float("growth[1] (C)", C, positive=True),
            )
        sys = barrier.dynamics
        x = sys.x
        base = {k: v for k, v in barrier.symbols.items() if k != "x"}
        varying = barrier.varying
        top = sys.n if max_order is None else _check_dim("max_order", max_order)
        if order is not None:
            _check_dim("order", order)
        # derivative symbols p^(j), created on demand by the time derivative
        chain_syms: dict[str, list[Any]] = {k: [base[k]] for k in varying}
        inputs: list[Any] = list(base.values())  # grows with the derivative symbols

        def sym(k: str, j: int) -> Any:
            lst = chain_syms[k]
            while len(lst) <= j:
                nm = derivative_name(k, len(lst))
                if nm in barrier.parameters:
                    raise BarrierDefinitionError(
                        "barrier",
                        barrier.name,
                        f"no parameter named {nm!r} (the high-order chain names the derivatives of {k!r} so)",
                        "rename the parameter",
                    )
                s = ca.SX.sym(nm, barrier.parameters[k])
                lst.append(s)
                inputs.append(s)
            return lst[j]

        def dt(e: Any) -> Any:
            acc = ca.SX(0)
            for k in varying:
                j = 0
                while j < len(chain_syms[k]):
                    s = chain_syms[k][j]
                    if ca.depends_on(e, s):
                        acc = acc + ca.jacobian(e, s) @ sym(k, j + 1)
                    j += 1
            return acc

        r, how, _ = relative_degree(
            barrier.expr, x, sys.f_sym, sys.g_sym, inputs, time_derivative=dt, max_order=top
        )
        if r == 0:
            raise BarrierDefinitionError(
                "barrier",
                barrier.name,
                f"a barrier whose input enters one of its first {top} time derivatives",
                f"L_g of the chain vanishes identically up to order {top} on system {sys.name!r}",
            )
        if order is not None and int(order) != r:
            raise BarrierDefinitionError(
                "order",
                order,
                f"the detected relative degree {r}",
                f"L_g vanishes identically up to order {r - 1} and not at order {r}",
            )
        self.order = r
        self.detected_by = how
        # class-K per order
        n_k = r - 1 if self.growth is not None else r
        if isinstance(class_k, (list, tuple)):
            ks = [as_class_k(f"class_k[{i}]", v) for i, v in enumerate(class_k)]
            if len(ks) != n_k:
                raise BarrierDefinitionError(
                    "class_k",
                    class_k,
                    f"{n_k} class-K function(s) (relative degree {r}"
                    + (", growth form" if self.growth else "")
                    + ") or one for all",
                    f"got {len(ks)}",
                )
        else:
            ks = [as_class_k("class_k", class_k)] * n_k
        for i, kap in enumerate(ks[:-1]):
            if not kap.smooth:
                raise BarrierDefinitionError(
                    "class_k",
                    kap,
                    "smooth class-K functions at the inner orders (they are differentiated)",
                    f"order {i + 1 + (self.growth is not None)} of {r} is {kap.name}",
                )
        self.class_ks: tuple[ClassK | None, ...] = ((None,) if self.growth is not None else ()) + tuple(ks)
        # the chain
        psi = [ca.SX(barrier.expr)]

        def drift(e: Any) -> tuple[Any, Any, Any]:
            J = ca.jacobian(e, x)
            return ca.densify(J @ sys.f_sym), ca.densify(dt(e)), ca.densify(J @ sys.g_sym)

        for i in range(1, r):
            lf, tdot, lg = drift(psi[-1])
            scale = ca.norm_2(ca.jacobian(psi[-1], x).T) * ca.norm_fro(sys.g_sym)
            if not identically_zero(lg, [x, *inputs], scale):  # pragma: no cover - r says so
                raise BarrierDefinitionError(
                    "barrier", barrier.name, "a chain without the input below order r"
                )
            if i == 1 and self.growth is not None:
                Kg, Cg = self.growth
                psi.append(Kg * psi[0] + Cg - (lf + tdot))
            else:
                ki = ks[i - 1 - (self.growth is not None)]
                psi.append(lf + tdot + ki.sx(psi[-1]))
        lf, tdot, lg = drift(psi[-1])
        self.psi = psi
        # parameters and rates
        params: dict[str, int] = {}
        syms: dict[str, Any] = {}
        for k, d in barrier.parameters.items():
            params[k] = d
            syms[k] = base[k]
            if k in chain_syms:
                for j in range(1, r):
                    nm = derivative_name(k, j)
                    params[nm] = d
                    syms[nm] = sym(k, j)
        rates: dict[str, Any] = {}
        for k in varying:
            rates[derivative_name(k, r - 1)] = sym(k, r)
        self.parameters = params
        self.symbols = {"x": x, **syms}
        self.rate_symbols = rates
        self.rate_names = tuple(rates)
        self._pdims = tuple(params.items())
        self._rdims = tuple((k, params[k]) for k in rates)
        # the last class-K: in Python for a linear one (the first-order numbers), else symbolic
        last = self.class_ks[-1]
        if last is None or isinstance(last, Linear):  # growth at order 1, or linear: in Python
            kap_out = ca.SX(0)
        else:
            kap_out = last.sx(psi[-1])
        self._last_gain = last.gain if isinstance(last, Linear) else None
        z = ca.vertcat(x, *syms.values(), *rates.values())
        out = ca.densify(ca.vertcat(*psi, lf, tdot, lg.T, kap_out))
        free = ca.Function("hcbf_hocbf_probe", [z], [out], {"allow_free": True})
        if free.has_free():  # pragma: no cover - every symbol is an input by construction
            raise BarrierDefinitionError("barrier", barrier.name, "a closed chain", str(free.free_sx()))
        self.function = ca.Function(f"{self.name}_hocbf", [z], [out], ["z"], ["packed"])
        self._ev = _Buffered(self.function)
        self._nz = int(z.shape[0])
        self._o_lf = r
        self._o_lg = slice(r + 2, r + 2 + self.m)

    # -- evaluation ----------------------------------------------------------

    @classmethod
    def from_poles(
        cls, barrier: SymbolicBarrier, poles: Sequence[float], *, name: str | None = None
    ) -> HighOrderBarrier:
        r"""The exponential CBF of Nguyen & Sreenath (2016) with the given real poles.

        :math:`\psi_i = (\tfrac{d}{dt} + p_i)\psi_{i-1}`: the chain of linear class-K functions
        with gains :math:`p_1, \dots, p_r > 0`, so that :math:`h^{(r)} + \dots \ge 0` has the
        characteristic roots :math:`-p_i` (all in the left half-plane).

        Parameters
        ----------
        barrier : SymbolicBarrier
            :math:`h`.
        poles : sequence of float
            :math:`p_1, \dots, p_r`, each ``> 0`` (1/s), one per order of the relative degree.
        name : str, optional
            Row name.

        Returns
        -------
        HighOrderBarrier
        """
        if isinstance(poles, (str, bytes)) or not isinstance(poles, Iterable):
            raise ShapeError("poles", poles, "a sequence of positive floats, one per order")
        ks = [Linear(as_float(f"poles[{i}]", p, positive=True)) for i, p in enumerate(poles)]
        return cls(barrier, ks, name=name)

    def _pack(self, x: Any, params: Any, rates: Any) -> list[float]:
        vals = as_float_list("x", x, self.n)
        pm = _as_mapping("params", params)
        if len(pm) != len(self._pdims) or any(k not in pm for k, _ in self._pdims):
            _check_keys("params", pm, self.parameters, f"the parameters of high-order barrier {self.name!r}")
            _missing(
                "params",
                pm,
                self.parameters,
                f"a value for every parameter of high-order barrier {self.name!r}: "
                + ", ".join(self.parameters),
                " (the derivatives of a time-varying parameter are parameters; see hcbf_qp.hocbf)",
            )
        for k, d in self._pdims:
            vals += _vals(f"params[{k!r}]", pm[k], d)
        rm = _as_mapping("rates", rates)
        if len(rm) != len(self._rdims) or any(k not in rm for k, _ in self._rdims):
            for k in rm:
                if k not in self.rate_symbols:
                    raise UnknownNameError(
                        "rates",
                        k,
                        "one of the rates of high-order barrier "
                        f"{self.name!r} (the order-{self.order} derivatives, named for the highest "
                        "derivative parameter): " + (", ".join(self.rate_names) or "(none)"),
                    )
            _missing(
                "rates",
                rm,
                self.rate_names,
                f"a rate for every highest derivative parameter of {self.name!r}: "
                + ", ".join(self.rate_names),
            )
        for k, d in self._rdims:
            vals += _vals(f"rates[{k!r}]", rm[k], d)
        return vals

    def _run(self, vals: list[float]) -> list[float]:
        ev = self._ev
        ev.z[:] = vals
        ev.run()
        o: list[float] = ev.out.tolist()
        if not _isfinite(sum(o)):
            bad = next((i for i, v in enumerate(o) if not _isfinite(v)), None)
            if bad is None:  # every term finite, together beyond float64 (their sum overflows)
                raise NumericalRangeError(
                    f"the terms of high-order barrier {self.name!r}",
                    "each finite, their sum beyond float64 at this state",
                )
            r = self.order
            what = (
                f"psi_{bad}"
                if bad < r
                else (
                    "L_f psi"
                    if bad == r
                    else "d psi/dt"
                    if bad == r + 1
                    else "L_g psi"
                    if bad < r + 2 + self.m
                    else "kappa_r"
                )
            )
            raise NumericalRangeError(
                f"{what} of high-order barrier {self.name!r}", "NaN or inf at this state"
            )
        return o

    def psi_values(
        self, x: Any, params: Mapping[str, Any] | None = None, rates: Mapping[str, Any] | None = None
    ) -> np.ndarray:
        r"""The chain :math:`\psi_0, \dots, \psi_{r-1}` at a state (for monitoring and initial checks).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        params, rates : mapping of str to array_like, optional
            As :meth:`row` (rates are needed by the packed Function but do not change
            :math:`\psi`).

        Returns
        -------
        ndarray, shape (r,)
        """
        o = self._run(self._pack(x, params, rates))
        return np.array(o[: self.order])

    def _b(self, o: list[float], uc: list[float]) -> tuple[list[float], float, float]:
        r = self.order
        lg = o[self._o_lg]
        psi = o[r - 1]
        if self.growth is not None and r == 1:
            Kg, Cg = self.growth
            # GrowthBarrier's row: L_g B u_b <= K B + C - I, written as -(-L_g B) u_b <= ...
            I = o[r] + o[r + 1]
            for gk, uk in zip(lg, uc):
                I += gk * uk
            return [v for v in lg], (Kg * psi + Cg) - I, psi
        kap = self._last_gain * psi if self._last_gain is not None else o[-1]
        acc = 0.0
        for gk, uk in zip(lg, uc):
            acc += gk * uk
        return [-v for v in lg], o[r] + acc + o[r + 1] + kap, psi

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``a . u_b <= b`` at ``x`` for the nominal input ``u_c`` (module docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every name of :attr:`parameters` (the barrier's, and the derivatives of
            its time-varying ones up to order :math:`r - 1`).
        rates : mapping of str to array_like, optional
            For every name of :attr:`rate_names`, its rate (the order-:math:`r` derivative of
            the underlying parameter).

        Returns
        -------
        ConstraintRow
            :math:`a = -L_g\psi_{r-1}`,
            :math:`b = L_f\psi_{r-1} + L_g\psi_{r-1} u_c + \partial_t\psi_{r-1} + \kappa_r(\psi_{r-1})`
            (with ``growth`` and :math:`r = 1`, GrowthBarrier's row); ``value`` is :math:`h`;
            ``info`` holds ``psi`` (the chain), ``LfB``, ``LgB``, ``dB_dt``, ``order``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        NumericalRangeError
            A term is not finite at this state.
        """
        o = self._run(self._pack(x, params, rates))
        uc = as_float_list("u_c", u_c, self.m)
        a, b, _ = self._b(o, uc)
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        r = self.order
        return ConstraintRow(
            np.array(a),
            b,
            self.name,
            o[0],
            {
                "psi": np.array(o[:r]),
                "LfB": o[r],
                "dB_dt": o[r + 1],
                "LgB": np.array(o[self._o_lg]),
                "order": r,
            },
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path, the numbers of :meth:`row`.

        Plain floats are packed straight into the bound buffers; anything unusual (a missing or
        extra name, a wrong length, a non-float, a non-finite result) takes the validating
        :meth:`row`, which raises the typed error.

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input (the shield validates them).
        params, rates : mapping of str to float or list of float
            As :meth:`row`.
        """
        try:
            if len(params) != len(self._pdims) or len(rates) != len(self._rdims) or len(x) != self.n:
                raise KeyError
            vals = list(x)
            for k, d in self._pdims:
                vals += _float_vals(params[k], d)
            for k, d in self._rdims:
                vals += _float_vals(rates[k], d)
            ev = self._ev
            ev.z[:] = vals
            ev.run()
            o: list[float] = ev.out.tolist()
            a, b, _ = self._b(o, u_c)
            if not _isfinite(sum(o) + b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [(a, b)]

    def __repr__(self) -> str:
        return (
            f"HighOrderBarrier(name={self.name!r}, order={self.order}, "
            f"class_k={[k.name if k else 'growth' for k in self.class_ks]!r}, barrier={self.barrier!r})"
        )

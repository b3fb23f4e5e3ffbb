r"""First-order barrier rows: the zeroing CBF and the growth condition of Definition 1.

From a compiled :class:`~hcbf_qp.barrier.SymbolicBarrier` :math:`h` (or :math:`B`) on
:math:`\dot x = f(x) + g(x)u` with :math:`u = u_c + u_b`:

* :class:`ZeroingBarrier`: :math:`\dot h \ge -\kappa(h)`, the row
  :math:`-L_g h\,u_b \le L_f h + L_g h\,u_c + \partial h/\partial t + \kappa(h)`;
* :class:`GrowthBarrier`: :math:`\dot B \le K B + C` (the paper's eqs. 2-4), the row
  :math:`L_g B\,u_b \le Q - I`.

Both are first-order: they need the input in :math:`\dot h`, and refuse a barrier whose
:math:`L_g h` vanishes identically (:func:`_check_first_order`, decided once per barrier by
:func:`hcbf_qp.reldeg.relative_degree`), naming its relative degree and
:class:`~hcbf_qp.hocbf.HighOrderBarrier` as the fix. Each has a validating ``row`` and a float
fast path ``row_values`` (bit for bit the same row). Re-exported by :mod:`hcbf_qp.barrier`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ._params import _float_vals
from ._recipe import FromRecipe
from ._validate import as_float, as_float_list
from .classk import Linear, as_class_k
from .constraint_row import ConstraintRow, _OneRow
from .dynamics import ControlAffine, _check_name
from .errors import NotACBFError, NumericalRangeError, RelativeDegreeError, ShapeError

if TYPE_CHECKING:
    from .barrier import SymbolicBarrier

__all__ = ["GrowthBarrier", "ZeroingBarrier"]

_isfinite = math.isfinite


class _FastRow:
    """Float fast path shared by the zeroing and growth rows: pack, trigger, read.

    Anything unusual (a missing or extra name, a wrong length, a non-float, a non-finite
    result) raises ``KeyError``/``TypeError``/``ValueError`` for the caller to take the
    validating path, which raises the typed error.
    """

    __slots__ = ("_ev", "_o_lf", "_o_lg", "_pdims", "_rdims")

    def __init__(self, barrier: SymbolicBarrier) -> None:
        self._ev = barrier.fast()
        self._pdims = tuple(barrier.parameters.items())
        self._rdims = tuple((k, barrier.parameters[k]) for k in barrier.varying)
        n, m = barrier.n, barrier.m
        self._o_lf = 1 + n
        self._o_lg = slice(2 + n, 2 + n + m)

    def terms(self, x: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]) -> list[float]:
        if len(params) != len(self._pdims) or len(rates) != len(self._rdims):
            raise KeyError
        vals = list(x)
        for k, d in self._pdims:
            vals += _float_vals(params[k], d)
        for k, d in self._rdims:
            vals += _float_vals(rates[k], d)
        ev = self._ev
        ev.z[:] = vals  # ValueError on a wrong state length
        ev()
        o: list[float] = ev.out.tolist()
        if not _isfinite(sum(o)):
            raise ValueError
        return o


def _dot(a: list[float], b: list[float]) -> float:
    acc = 0.0
    for ak, bk in zip(a, b):
        acc += ak * bk
    return acc


_RELATIVE_DEGREE: weakref.WeakKeyDictionary[Any, tuple[int, str]] = weakref.WeakKeyDictionary()


def _check_first_order(barrier: Any, row: str) -> None:
    """Refuse a first-order row on a barrier whose ``L_g B`` vanishes identically (issue 16).

    Decided once per barrier (cached on it) by :func:`hcbf_qp.reldeg.relative_degree`.
    """
    from .barrier import SymbolicBarrier

    if not isinstance(barrier, SymbolicBarrier):
        return
    r = _RELATIVE_DEGREE.get(barrier)
    if r is None:
        from .reldeg import relative_degree

        sys = barrier.dynamics
        syms = [v for k, v in barrier.symbols.items() if k != "x"]
        r = relative_degree(barrier.expr, sys.x, sys.f_sym, sys.g_sym, syms)[:2]
        _RELATIVE_DEGREE[barrier] = r
    if r[0] != 1:
        deg = f"relative degree {r[0]}" if r[0] else f"no input in its first {barrier.n} derivatives"
        raise RelativeDegreeError(
            "barrier",
            barrier.name,
            "a barrier whose L_g B is not identically zero for a first-order row",
            f"L_g B = 0 identically ({r[1]}) on system {barrier.dynamics.name!r}: {deg}; "
            f"a {row} would never correct anything. Use hcbf_qp.hocbf.HighOrderBarrier(barrier)"
            + (f" (order {r[0]})" if r[0] else ""),
        )


class _BarrierRows(FromRecipe, _OneRow):
    """What the zeroing and growth rows share: the compiled barrier, its name, its parameters."""

    barrier: SymbolicBarrier
    name: str
    m: int

    def _bind(self, barrier: SymbolicBarrier, name: str | None) -> None:
        from .barrier import SymbolicBarrier

        if not isinstance(barrier, SymbolicBarrier):
            raise ShapeError("barrier", barrier, "a hcbf_qp.barrier.SymbolicBarrier")
        _check_first_order(barrier, type(self).__name__)
        self.barrier = barrier
        self.name = barrier.name if name is None else _check_name("name", name)
        self.m = barrier.m
        self._fast = _FastRow(barrier)

    @property
    def parameters(self) -> Mapping[str, int]:
        """The barrier's parameters (name -> dimension)."""
        return self.barrier.parameters

    @property
    def rate_names(self) -> tuple[str, ...]:
        """The time-varying parameters, whose rates :meth:`rows` needs."""
        return tuple(self.barrier.varying)


class ZeroingBarrier(_BarrierRows):
    r"""A zeroing barrier :math:`h(x, p) \ge 0` with the condition :math:`\dot h \ge -\gamma h`.

    With :math:`u = u_c + u_b`,
    :math:`\dot h = L_f h + L_g h\,(u_c + u_b) + \frac{\partial h}{\partial p}\dot p`, so the
    condition is the row

    .. math::

        -L_g h\; u_b \;\le\; L_f h + L_g h\, u_c + \frac{\partial h}{\partial p}\dot p + \gamma h,

    i.e. ``a = -L_g h`` and ``b`` the right-hand side. Equality in the row
    gives :math:`\dot h = -\gamma h` exactly.

    Parameters
    ----------
    barrier : SymbolicBarrier
        The compiled :math:`h`.
    gamma : float or hcbf_qp.classk.ClassK
        Class-K gain :math:`\gamma > 0` (1/s) of :math:`\kappa(h) = \gamma h`, or any
        :class:`~hcbf_qp.classk.ClassK` (the row then has :math:`\kappa(h)` in place of
        :math:`\gamma h`; a :class:`~hcbf_qp.classk.Linear` gives the same numbers as its gain).
    name : str, optional
        Row name; default the barrier's name.

    Raises
    ------
    RelativeDegreeError
        :math:`L_g h` vanishes identically (relative degree > 1): use
        :class:`hcbf_qp.hocbf.HighOrderBarrier`.
    """

    def __init__(self, barrier: SymbolicBarrier, gamma: Any = 1.0, *, name: str | None = None) -> None:
        self._bind(barrier, name)
        self._recipe = (ZeroingBarrier, (barrier, gamma), {"name": name})
        self.class_k = as_class_k("gamma", gamma)
        self.gamma: float | None = self.class_k.gain if isinstance(self.class_k, Linear) else None

    @classmethod
    def from_function(
        cls,
        fn: Callable[..., Any],
        dynamics: ControlAffine,
        params: Mapping[str, int] | None = None,
        *,
        constant: Iterable[str] = (),
        gamma: float = 1.0,
        name: str = "h",
    ) -> ZeroingBarrier:
        """Build the :class:`SymbolicBarrier` of ``fn`` and wrap it (see :class:`SymbolicBarrier`)."""
        from .barrier import SymbolicBarrier

        return cls(SymbolicBarrier(fn, dynamics, params, constant=constant, name=name), gamma)

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``a . u_b <= b`` at ``x`` for the nominal input ``u_c`` (see the class docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every parameter of the barrier (a float or a length-1 vector for
            dimension 1); may be omitted only when the barrier has none.
        rates : mapping of str to array_like, optional
            :math:`\dot p_k` for every time-varying parameter, and only those (constant
            ones take no rate); may be omitted only when none varies.

        Returns
        -------
        ConstraintRow
            :math:`a = -L_g h`, :math:`b = L_f h + L_g h\,u_c + \partial h/\partial t + \gamma h`;
            ``value`` is :math:`h`; ``info`` holds ``h``, ``LfB``, ``LgB``, ``dB_dt``, ``gamma``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        NumericalRangeError
            A derivative or ``b`` is not finite at this state.
        """
        bar = self.barrier
        o = bar._run(bar._pack(x, params, rates, True))
        uc = as_float_list("u_c", u_c, self.m)
        L = bar._layout
        lg = o[L.o_lg]
        h = o[0]
        lf = o[L.o_dx.stop]
        dt = o[-1]
        kh = self.gamma * h if self.gamma is not None else self.class_k(h)
        b = lf + _dot(lg, uc) + dt + kh
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        return ConstraintRow(
            np.array([-v for v in lg]),
            b,
            self.name,
            h,
            {"h": h, "LfB": lf, "LgB": np.array(lg), "dB_dt": dt, "gamma": self.gamma, "kappa": kh},
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path.

        The same row as :meth:`rows`, bit for bit; the parameters are packed straight into the
        barrier's bound buffers, and anything unusual takes the validating :meth:`rows`.

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input (the shield validates them).
        params, rates : mapping of str to float or list of float
            As :meth:`rows`.
        """
        try:
            o = self._fast.terms(x, params, rates)
            lg = o[self._fast._o_lg]
            kh = self.gamma * o[0] if self.gamma is not None else self.class_k(o[0])
            b = o[self._fast._o_lf] + _dot(lg, u_c) + o[-1] + kh
            if not _isfinite(b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [([-v for v in lg], b)]

    def __repr__(self) -> str:
        k = self.gamma if self.gamma is not None else self.class_k
        return f"ZeroingBarrier(name={self.name!r}, gamma={k!r}, barrier={self.barrier!r})"


class GrowthBarrier(_BarrierRows):
    r"""The condition of Definition 1 (eqs. 2-4): :math:`\dot B \le K B + C`.

    For a non-negative barrier that grows toward the boundary (the paper's
    time-varying CBF), with :math:`I = L_f B + L_g B\,u_c + \partial B/\partial t`
    and :math:`Q = K B + C` (eq. 4), the row is

    .. math::

        L_g B\; u_b \;\le\; Q - I,

    whose one-row min-norm solution is the human-assist law, eq. 3
    (:func:`hcbf_qp.paper.human_assist_law` with ``u_h = u_c``).

    Parameters
    ----------
    barrier : SymbolicBarrier
    K, C : float
        Gains of Definition 1, both ``> 0``.
    name : str, optional
        Row name; default the barrier's name.

    Raises
    ------
    RelativeDegreeError
        :math:`L_g B` vanishes identically (relative degree > 1): use
        :class:`hcbf_qp.hocbf.HighOrderBarrier` with ``growth=(K, C)``.
    """

    def __init__(self, barrier: SymbolicBarrier, K: float, C: float, *, name: str | None = None) -> None:
        self._bind(barrier, name)
        self._recipe = (GrowthBarrier, (barrier, K, C), {"name": name})
        self.K = as_float("K", K, positive=True)
        self.C = as_float("C", C, positive=True)

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``L_g B u_b <= Q - I`` (see the class docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every parameter of the barrier (a float or a length-1 vector for
            dimension 1); may be omitted only when the barrier has none.
        rates : mapping of str to array_like, optional
            :math:`\dot p_k` for every time-varying parameter, and only those (constant
            ones take no rate); may be omitted only when none varies.

        Returns
        -------
        ConstraintRow
            :math:`a = L_g B`, :math:`b = Q - I`; ``value`` is :math:`B`; ``info`` holds ``B``,
            ``I``, ``Q``, ``LfB``, ``LgB``, ``dB_dt``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        NumericalRangeError
            A derivative or ``b`` is not finite at this state.
        """
        bar = self.barrier
        o = bar._run(bar._pack(x, params, rates, True))
        uc = as_float_list("u_c", u_c, self.m)
        L = bar._layout
        lg = o[L.o_lg]
        B = o[0]
        if B < 0.0:
            raise NotACBFError(
                f"row {self.name!r}: B = {B!r} < 0 at this state; Definition 1 needs a non-negative B"
            )
        I = o[L.o_dx.stop] + o[-1]  # the order of paper.human_assist_law
        for gk, uk in zip(lg, uc):
            I += gk * uk
        Q = self.K * B + self.C
        b = Q - I
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        return ConstraintRow(
            np.array(lg),
            b,
            self.name,
            B,
            {"B": B, "I": I, "Q": Q, "LfB": o[L.o_dx.stop], "LgB": np.array(lg), "dB_dt": o[-1]},
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path.

        The same row as :meth:`rows`, bit for bit (:class:`ZeroingBarrier.row_values`).

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input (the shield validates them).
        params, rates : mapping of str to float or list of float
            As :meth:`rows`.
        """
        try:
            o = self._fast.terms(x, params, rates)
            lg = o[self._fast._o_lg]
            B = o[0]
            if B < 0.0:
                raise ValueError  # the validating path raises NotACBFError
            I = o[self._fast._o_lf] + o[-1]
            for gk, uk in zip(lg, u_c):
                I += gk * uk
            b = (self.K * B + self.C) - I
            if not _isfinite(b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [(list(lg), b)]

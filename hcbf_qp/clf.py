r"""Control Lyapunov functions as shield rows: the CLF-CBF-QP.

A CLF :math:`V(x, p) \ge 0` asks :math:`\dot V \le -\kappa(V)`: with
:math:`u = u_c + u_b` and a slack :math:`\delta \ge 0` that lets safety win when the two
conflict,

.. math::

    L_g V\,u_b - \delta \le -\bigl(L_f V + L_g V\,u_c + \partial V/\partial t + \kappa(V)\bigr),

i.e. a :class:`~hcbf_qp.barrier.ConstraintRow` ``a = L_g V``, ``b = -(...)`` that the shield
softens: pass ``soft={clf.name: weight}`` to :class:`~hcbf_qp.shield.Shield` (the barrier rows
stay hard), and the shield's QP is the CLF-CBF-QP of Ames et al. (2014)

.. math::

    \min_{u_b,\,\delta}\ \|u_b - d\|_W^2 + \rho\,\delta^2\quad\text{s.t. the CLF row, the barrier
    rows, the input limits}.

(CBF-CLF-Helper, ``ctrlCbfClfQp``, writes :math:`\tfrac12 u^\top H u + \tfrac12 p\,\delta^2`
with a free-signed slack; at the optimum the slack is non-negative, so the problems are the
same with :math:`W = H/2`, :math:`\rho = p/2`.) :mod:`hcbf_qp.examples.acc` reproduces its
adaptive-cruise-control demo.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._recipe import FromRecipe
from ._validate import as_float_list
from .barrier import SymbolicBarrier
from .classk import Linear, as_class_k
from .constraint_row import ConstraintRow, _OneRow
from .dynamics import _check_name
from .errors import NumericalRangeError, RelativeDegreeError, ShapeError
from .first_order import _dot, _FastRow

__all__ = ["LyapunovRow"]

_isfinite = math.isfinite


class LyapunovRow(FromRecipe, _OneRow):
    r"""The CLF row :math:`\dot V \le -\kappa(V) + \delta` of a barrier object :math:`V`.

    Parameters
    ----------
    clf : SymbolicBarrier
        :math:`V(x, p)` (a non-negative function, zero at the goal).
    rate : float or ClassK
        :math:`\kappa` (a number is a linear rate :math:`\lambda > 0`, 1/s).
    name : str, optional
        Row name; default the CLF's name. Soften it in the shield with ``soft={name: weight}``.

    Raises
    ------
    RelativeDegreeError
        :math:`L_g V` vanishes identically: the input cannot decrease :math:`V` directly (use a
        CLF of relative degree one, e.g. on the velocity error).
    """

    def __init__(self, clf: SymbolicBarrier, rate: Any = 1.0, *, name: str | None = None) -> None:
        if not isinstance(clf, SymbolicBarrier):
            raise ShapeError("clf", clf, "a hcbf_qp.barrier.SymbolicBarrier")
        from .first_order import _check_first_order

        try:
            _check_first_order(clf, "LyapunovRow")
        except RelativeDegreeError as exc:
            raise RelativeDegreeError(
                "clf", clf.name, "a CLF whose L_g V is not identically zero", exc.args[0]
            ) from exc
        self._recipe = (LyapunovRow, (clf, rate), {"name": name})
        self.clf = clf
        self.name = clf.name if name is None else _check_name("name", name)
        self.m = clf.m
        self.n = clf.n
        self.class_k = as_class_k("rate", rate)
        self.rate: float | None = self.class_k.gain if isinstance(self.class_k, Linear) else None
        self._fast = _FastRow(clf)

    @property
    def parameters(self) -> Mapping[str, int]:
        """The CLF's parameters (name -> dimension)."""
        return self.clf.parameters

    @property
    def rate_names(self) -> tuple[str, ...]:
        """The CLF's time-varying parameters, whose rates :meth:`rows` needs."""
        return tuple(self.clf.varying)

    def _row(self, o: list[float], lg: list[float], lf: float, uc: list[float]) -> tuple[list[float], float]:
        V = o[0]
        kv = self.rate * V if self.rate is not None else self.class_k(V)
        b = -(lf + _dot(lg, uc) + o[-1] + kv)
        return list(lg), b

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``L_g V u_b <= -(L_f V + L_g V u_c + dV/dt + kappa(V))`` at ``x``.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal input (``0`` for a plain CLF-CBF-QP on :math:`u`).
        params : mapping of str to array_like, optional
            A value for every parameter of the CLF.
        rates : mapping of str to array_like, optional
            The rates of its time-varying parameters.

        Returns
        -------
        ConstraintRow
            ``value`` is :math:`V`; ``info`` holds ``V``, ``LfV``, ``LgV``, ``dV_dt``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument.
        NumericalRangeError
            A term is not finite at this state.
        """
        bar = self.clf
        o = bar._run(bar._pack(x, params, rates, True))
        uc = as_float_list("u_c", u_c, self.m)
        L = bar._layout
        lg = o[L.o_lg]
        lf = o[L.o_dx.stop]
        a, b = self._row(o, lg, lf, uc)
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        return ConstraintRow(
            np.array(a), b, self.name, o[0], {"V": o[0], "LfV": lf, "LgV": np.array(lg), "dV_dt": o[-1]}
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path, the numbers of :meth:`row`.

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input.
        params, rates : mapping of str to float or list of float
            As :meth:`row`.
        """
        try:
            o = self._fast.terms(x, params, rates)
            a, b = self._row(o, o[self._fast._o_lg], o[self._fast._o_lf], u_c)
            if not _isfinite(b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [(a, b)]

    def __repr__(self) -> str:
        k = self.rate if self.rate is not None else self.class_k
        return f"LyapunovRow(name={self.name!r}, rate={k!r}, clf={self.clf!r})"


r"""Extended class-K functions as first-class objects, for first- and high-order barrier rows.

A (extended) class-:math:`\mathcal K` function :math:`\kappa:\mathbb R\to\mathbb R` is
continuous, strictly increasing and :math:`\kappa(0) = 0`. A zeroing barrier row asks
:math:`\dot h \ge -\kappa(h)`; a high-order barrier (:mod:`hcbf_qp.hocbf`) uses one per order,

.. math::

    \psi_0 = h,\qquad \psi_i = \dot\psi_{i-1} + \kappa_i(\psi_{i-1}),\qquad
    \text{row: } \dot\psi_{r-1} + \kappa_r(\psi_{r-1}) \ge 0 .

Every object here has both forms, built once:

* ``kappa.sx(e)``: the CasADi expression :math:`\kappa(e)` (differentiated symbolically by the
  high-order chain);
* ``kappa(h)``: the float value, for the per-step row (a Python multiplication for
  :class:`Linear`, so the first-order rows keep their numbers bit for bit; a compiled CasADi
  Function through bound buffers otherwise).

Shapes
------
:class:`Linear` ``gain``
    :math:`\kappa(h) = \gamma h` (the default; an exponential CBF chain of Nguyen & Sreenath 2016
    is a chain of linear ones, see :meth:`hcbf_qp.hocbf.HighOrderBarrier.from_poles`).
:class:`Power` ``gain, exponent``
    :math:`\kappa(h) = \gamma\,\mathrm{sign}(h)\,|h|^p`, :math:`p > 0` (:math:`p < 1` gives
    finite-time convergence to the boundary; it is not differentiable at 0, so a high-order
    chain accepts it only as the last order, where it is never differentiated).
:class:`Rational` ``gain, scale``
    :math:`\kappa(h) = \gamma h / (1 + |h|/c)`: slope :math:`\gamma` at 0, bounded by
    :math:`\gamma c` (a far-inside state asks for no more than :math:`\gamma c` of decrease);
    :math:`C^1`.
:class:`Custom` ``fn``
    The user's CasADi ``Function`` (one scalar in, one scalar out) or Python callable over a
    scalar ``SX``; checked at construction: :math:`\kappa(0) = 0` and strictly increasing on a
    probe grid over :math:`[-100, 100]`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ._recipe import FromRecipe
from ._validate import as_float
from .dynamics import _Buffered, _check_name
from .errors import BarrierDefinitionError, NumericalRangeError, ShapeError

__all__ = ["ClassK", "Custom", "Linear", "Power", "Rational", "as_class_k"]


def _own_recipe(obj: Any, cls: type, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    """The recipe of ``cls(*args, **kwargs)``, or None for a subclass (its own constructor)."""
    return (cls, args, kwargs) if type(obj) is cls else None


class ClassK(FromRecipe):
    r"""Base of the extended class-:math:`\mathcal K` functions (see the module docstring).

    Subclasses define :meth:`sx`; the float evaluation is compiled from it once.

    Attributes
    ----------
    name : str
        A short description for messages and diagnostics.
    smooth : bool
        True when :math:`\kappa` is differentiable everywhere (required for the inner orders of a
        high-order chain, whose :math:`\kappa_i(\psi_{i-1})` is differentiated in time).
    """

    name: str = "class_k"
    smooth: bool = True

    def sx(self, e: Any) -> Any:
        r"""The CasADi expression :math:`\kappa(e)`.

        Parameters
        ----------
        e : casadi.SX
            A scalar expression.

        Returns
        -------
        casadi.SX
        """
        raise NotImplementedError

    def _compile(self) -> None:
        h = ca.SX.sym("h")
        self.function = ca.Function(f"kappa_{type(self).__name__.lower()}", [h], [self.sx(h)])
        self._ev = _Buffered(self.function)

    def __call__(self, h: float) -> float:
        r""":math:`\kappa(h)` for a float ``h``.

        Parameters
        ----------
        h : float
            The barrier value (finite).

        Returns
        -------
        float

        Raises
        ------
        NumericalRangeError
            :math:`\kappa(h)` is not finite.
        """
        ev = self._ev
        ev.z[0] = h
        ev.run()
        out = float(ev.out[0])
        if not np.isfinite(out):
            raise NumericalRangeError(f"{self.name}({h!r})", "not finite")
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


class Linear(ClassK):
    r""":math:`\kappa(h) = \gamma h`.

    Parameters
    ----------
    gain : float
        :math:`\gamma > 0` (1/s for a first-order row).
    """

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = as_float("gain", gain, positive=True)
        self._recipe = _own_recipe(self, Linear, (self.gain,), {})
        self.name = f"linear(gain={self.gain!r})"
        self.smooth = True
        self._compile()

    def sx(self, e: Any) -> Any:
        r""":math:`\gamma e`.

        Parameters
        ----------
        e : casadi.SX
            A scalar expression.
        """
        return self.gain * e

    def __call__(self, h: float) -> float:
        r""":math:`\gamma h` (a Python multiplication: the first-order rows' numbers, bit for bit).

        Parameters
        ----------
        h : float
            The barrier value.
        """
        return self.gain * h


class Power(ClassK):
    r""":math:`\kappa(h) = \gamma\,\mathrm{sign}(h)\,|h|^p`.

    Parameters
    ----------
    gain : float
        :math:`\gamma > 0`.
    exponent : float
        :math:`p > 0`; :math:`p \ge 1` is differentiable (``smooth``), :math:`p < 1` is not at 0.
    """

    def __init__(self, gain: float = 1.0, exponent: float = 1.0) -> None:
        self.gain = as_float("gain", gain, positive=True)
        self.exponent = as_float("exponent", exponent, positive=True)
        self._recipe = _own_recipe(self, Power, (self.gain, self.exponent), {})
        self.name = f"power(gain={self.gain!r}, exponent={self.exponent!r})"
        self.smooth = self.exponent >= 1.0
        self._compile()

    def sx(self, e: Any) -> Any:
        r""":math:`\gamma\,\mathrm{sign}(e)|e|^p`.

        Parameters
        ----------
        e : casadi.SX
            A scalar expression.
        """
        return self.gain * ca.sign(e) * ca.fabs(e) ** self.exponent


class Rational(ClassK):
    r""":math:`\kappa(h) = \gamma h / (1 + |h|/c)`: slope :math:`\gamma` at 0, bounded by :math:`\gamma c`.

    Parameters
    ----------
    gain : float
        :math:`\gamma > 0`.
    scale : float
        :math:`c > 0`, in the units of :math:`h`.
    """

    def __init__(self, gain: float = 1.0, scale: float = 1.0) -> None:
        self.gain = as_float("gain", gain, positive=True)
        self.scale = as_float("scale", scale, positive=True)
        self._recipe = _own_recipe(self, Rational, (self.gain, self.scale), {})
        self.name = f"rational(gain={self.gain!r}, scale={self.scale!r})"
        self.smooth = True
        self._compile()

    def sx(self, e: Any) -> Any:
        r""":math:`\gamma e / (1 + |e|/c)`.

        Parameters
        ----------
        e : casadi.SX
            A scalar expression.
        """
        return self.gain * e / (1.0 + ca.fabs(e) / self.scale)


_PROBE = np.concatenate([-np.logspace(2, -6, 40), [0.0], np.logspace(-6, 2, 40)])


class Custom(ClassK):
    r"""The user's own :math:`\kappa`, a CasADi ``Function`` or a callable over a scalar ``SX``.

    Parameters
    ----------
    fn : casadi.Function or callable
        One scalar input, one scalar output (a ``Function`` is called on SX symbols, so an
        SX- or MX-built one both work); a callable ``fn(e) -> casadi.SX``.
    name : str
        For messages.
    smooth : bool
        Whether :math:`\kappa` is differentiable (the user's statement; needed for inner orders).

    Raises
    ------
    BarrierDefinitionError
        ``fn`` fails on a scalar symbol, is not scalar, uses other symbols, has
        :math:`\kappa(0) \ne 0`, or is not strictly increasing on the probe grid.
    """

    def __init__(self, fn: Callable[[Any], Any] | Any, *, name: str = "custom", smooth: bool = True) -> None:
        self.name = _check_name("name", name)
        if not isinstance(smooth, (bool, np.bool_)):
            raise ShapeError("smooth", smooth, "a bool")
        self.smooth = bool(smooth)
        self._recipe = _own_recipe(self, Custom, (fn,), {"name": name, "smooth": self.smooth})
        if isinstance(fn, ca.Function):
            if fn.n_in() != 1 or fn.n_out() != 1 or fn.nnz_in(0) != 1 or fn.nnz_out(0) != 1:
                raise BarrierDefinitionError(
                    "fn", fn, "a casadi.Function with one scalar input and one scalar output"
                )
            self._user: Any = fn
        elif callable(fn):
            self._user = fn
        else:
            raise BarrierDefinitionError("fn", fn, "a casadi.Function or a callable over a scalar casadi.SX")
        h = ca.SX.sym("h")
        try:
            e = ca.SX(self._user(h))
        except Exception as exc:  # the user's code: report what failed, chained
            raise BarrierDefinitionError(
                "fn",
                fn,
                "a function callable on a scalar casadi.SX",
                f"it raised {type(exc).__name__}: {exc}",
            ) from exc
        if e.shape != (1, 1):
            raise BarrierDefinitionError("fn", fn, "a scalar result", f"got shape {e.shape}")
        probe = ca.Function("kappa_probe", [h], [e], {"allow_free": True})
        if probe.has_free():
            raise BarrierDefinitionError(
                "fn", fn, "an expression in its argument only", "it has free symbols"
            )
        self._expr_h = h
        self._expr = e
        self._compile()
        vals = np.array([float(self.function(v)) for v in _PROBE])
        if not np.isfinite(vals).all():
            raise BarrierDefinitionError(
                "fn", fn, "a finite kappa on [-100, 100]", "NaN or inf on the probe grid"
            )
        if vals[40] != 0.0:
            raise BarrierDefinitionError("fn", fn, "kappa(0) = 0", f"kappa(0) = {vals[40]!r}")
        if not (np.diff(vals) > 0).all():
            k = int(np.argmin(np.diff(vals) > 0))
            raise BarrierDefinitionError(
                "fn",
                fn,
                "a strictly increasing kappa",
                f"kappa({_PROBE[k]!r}) = {vals[k]!r} >= kappa({_PROBE[k + 1]!r}) = {vals[k + 1]!r}",
            )

    def sx(self, e: Any) -> Any:
        r"""The user's :math:`\kappa(e)`.

        Parameters
        ----------
        e : casadi.SX
            A scalar expression.
        """
        return ca.substitute(self._expr, self._expr_h, e)


def as_class_k(argument: str, value: Any) -> ClassK:
    r"""``value`` as a :class:`ClassK`: a positive number is a :class:`Linear` gain.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message.
    value : float or ClassK
        A gain :math:`\gamma > 0` or a class-K object.

    Returns
    -------
    ClassK

    Raises
    ------
    InvalidInputError
        Anything else (a non-positive or non-finite gain, another type).
    """
    if isinstance(value, ClassK):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ShapeError(
            argument, value, "a positive gain or a hcbf_qp.classk.ClassK (Linear, Power, Rational, Custom)"
        )
    return Linear(as_float(argument, value, positive=True))

r"""Input limits :math:`u_{min} \le u_c + u_b \le u_{max}`, validated once when a shield is built."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..errors import NonFiniteInputError, OutOfRangeError, ShapeError

__all__ = ["InputLimits"]

_INF = math.inf


class InputLimits(NamedTuple):
    r"""Per-axis limits on the applied input :math:`u_{min} \le u_c + u_b \le u_{max}`.

    Attributes
    ----------
    lower, upper : tuple of float
        May be ``-inf`` / ``+inf`` (no limit on that side), asymmetric, ``lower <= upper``.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @classmethod
    def make(cls, lower: Any, upper: Any, m: int) -> InputLimits:
        """Validated limits for ``m`` inputs (scalars broadcast).

        Parameters
        ----------
        lower, upper : float or array_like, shape (m,), or None
            Real numbers (not bools, not complex, not objects); None for no limit.
        m : int
            The input dimension.

        Raises
        ------
        ShapeError
            A value that is not a real scalar or a real vector of length ``m``.
        NonFiniteInputError
            NaN.
        OutOfRangeError
            ``lower > upper`` on an axis, ``lower = +inf`` or ``upper = -inf``.
        """
        lo = _bound_vector("input_limits.lower", lower, m, -_INF)
        hi = _bound_vector("input_limits.upper", upper, m, _INF)
        for k, (a, b) in enumerate(zip(lo, hi)):
            if not a <= b:
                raise OutOfRangeError(
                    "input_limits", (lower, upper), f"lower <= upper on every axis (axis {k})"
                )
            if a == _INF or b == -_INF:
                raise OutOfRangeError("input_limits", (lower, upper), "lower < +inf and upper > -inf")
        return cls(tuple(lo), tuple(hi))

    @classmethod
    def symmetric(cls, bound: Any, m: int) -> InputLimits:
        """``-bound <= u <= bound`` on every axis (``bound`` > 0, scalar or per axis).

        Parameters
        ----------
        bound : float or array_like, shape (m,)
            Positive real numbers.
        m : int
            The input dimension.
        """
        hi = _bound_vector("bound", bound, m, _INF)
        if any(not v > 0 for v in hi):
            raise OutOfRangeError("bound", bound, "values > 0")
        return cls.make([-v for v in hi], hi, m)


def _bound_vector(name: str, value: Any, m: int, default: float) -> list[float]:
    """A real scalar (broadcast) or a length-``m`` real vector as floats; typed errors otherwise.

    Bools (``True`` is not a limit of 1), complex numbers, strings and object arrays are refused
    before any conversion, so nothing is coerced silently.
    """
    if value is None:
        return [default] * m
    expect = f"a real scalar or a vector of length {m} (int or float, no bool)"
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ShapeError(name, value, expect)
    if isinstance(value, (list, tuple)):
        for v in value:
            if isinstance(v, (bool, np.bool_, str, bytes)) or not isinstance(v, (int, float, np.integer,
                                                                                  np.floating)):
                raise ShapeError(name, value, expect, f"got an entry {v!r} of type {type(v).__name__}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, value, expect) from exc
    if raw.dtype.kind not in "iuf":
        raise ShapeError(name, value, expect, f"got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise ShapeError(name, value, expect, f"got shape {arr.shape}")
    if np.isnan(arr).any():
        raise NonFiniteInputError(name, value, "no NaN (use +/-inf for no limit)")
    out: list[float] = arr.tolist()
    return out

"""Input validation shared by every public function.

Each helper either returns a clean value (Python ``float``, ``list`` of floats,
or a float64 ``ndarray``) or raises a subclass of
:class:`~hcbf_qp.errors.InvalidInputError` that names the argument, shows the
value and says what was expected. They are written for speed: the scalar law
calls them on every control step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import NonFiniteInputError, OutOfRangeError, ShapeError, UnknownNameError

__all__ = [
    "as_array",
    "as_float",
    "as_float_list",
    "as_matrix",
    "check_choice",
]

_isfinite = math.isfinite
_REAL_KINDS = "fiu"


def as_float(
    name: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> float:
    """Return ``value`` as a finite Python float.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : Any
        A real number (Python or numpy scalar, or a 0-d array). ``bool`` is
        refused: ``True`` is not a radius.
    positive, nonnegative : bool
        Require ``value > 0`` or ``value >= 0``.
    """
    tv = type(value)
    if tv is float:
        x = value
    elif tv is int or isinstance(value, (np.floating, np.integer)):
        x = float(value)
    elif isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        x = float(value)
    elif isinstance(value, bool) or isinstance(value, np.bool_):
        raise ShapeError(name, value, "a real number, not a bool")
    elif isinstance(value, (int, float)):  # subclasses
        x = float(value)
    else:
        raise ShapeError(name, value, "a real scalar (float)")
    if not _isfinite(x):
        raise NonFiniteInputError(name, value, "a finite real number")
    if positive and not x > 0.0:
        raise OutOfRangeError(name, value, "a value > 0")
    if nonnegative and not x >= 0.0:
        raise OutOfRangeError(name, value, "a value >= 0")
    return x


def as_float_list(name: str, value: Any, n: int | None = None) -> list[float]:
    """Return a 1-D real vector as a list of finite Python floats.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : Any
        A 1-D numpy array or a list/tuple of real numbers.
    n : int, optional
        Required length.
    """
    tv = type(value)
    if tv is np.ndarray:
        if value.ndim != 1 or value.dtype.kind not in _REAL_KINDS:
            raise ShapeError(
                name, value, _vec_expect(n), f"got shape {value.shape}, dtype {value.dtype}"
            )
        out = value.tolist()
    elif tv is list or tv is tuple:
        out = list(value)
        for v in out:
            t = type(v)
            if t is not float and t is not int:
                if isinstance(v, (bool, np.bool_)):
                    raise ShapeError(name, value, _vec_expect(n), "a bool is not a number here")
                return as_float_list(name, _to_array(name, value, n), n)
    elif isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes)):
        return as_float_list(name, _to_array(name, value, n), n)
    else:
        raise ShapeError(name, value, _vec_expect(n))
    if n is not None and len(out) != n:
        raise ShapeError(name, value, _vec_expect(n), f"got length {len(out)}")
    if not out:
        raise ShapeError(name, value, "a non-empty vector")
    for v in out:
        if not _isfinite(v):
            raise NonFiniteInputError(name, value, "finite real entries (no NaN or inf)")
    return [float(v) for v in out] if tv is not np.ndarray or value.dtype.kind != "f" else out


def _vec_expect(n: int | None) -> str:
    return f"a real vector of length {n}" if n is not None else "a 1-D real vector"


def _to_array(name: str, value: Any, n: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged lists etc.
        raise ShapeError(name, value, _vec_expect(n)) from exc
    if arr.dtype.kind not in _REAL_KINDS or arr.ndim != 1:
        raise ShapeError(name, value, _vec_expect(n), f"got shape {arr.shape}, dtype {arr.dtype}")
    return arr.astype(np.float64)


def as_array(
    name: str,
    value: Any,
    shape: tuple[int | str | None, ...],
) -> np.ndarray:
    """Return ``value`` as a finite float64 array of the given shape.

    ``None`` or a string (the axis' name in messages, e.g. ``"m"``) in ``shape``
    accepts any length on that axis.
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, value, f"a real array of shape {_fmt_shape(shape)}") from exc
    if arr.dtype.kind not in _REAL_KINDS:
        raise ShapeError(
            name, value, f"a real array of shape {_fmt_shape(shape)}", f"got dtype {arr.dtype}"
        )
    if arr.ndim != len(shape) or any(
        isinstance(want, int) and got != want for got, want in zip(arr.shape, shape)
    ):
        raise ShapeError(
            name, value, f"a real array of shape {_fmt_shape(shape)}", f"got shape {arr.shape}"
        )
    arr = np.asarray(arr, dtype=np.float64)
    if not _all_finite(arr):
        raise NonFiniteInputError(name, value, "finite real entries (no NaN or inf)")
    return arr


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every entry is finite; the sum test avoids a temporary for large arrays.

    NaN or inf in any entry makes the sum non-finite; a non-finite sum of finite
    entries (overflow) falls back to the element-wise test.
    """
    if arr.size < 64:
        return bool(np.isfinite(arr).all())
    with np.errstate(over="ignore", invalid="ignore"):
        total = arr.sum()
    return bool(np.isfinite(total)) or bool(np.isfinite(arr).all())


def as_matrix(name: str, value: Any, rows: int, cols: int | str | None = None) -> np.ndarray:
    """Return a finite float64 matrix with ``rows`` rows (and ``cols`` columns)."""
    return as_array(name, value, (rows, cols))


def check_choice(name: str, value: Any, choices: Sequence[Any]) -> Any:
    """Return ``value`` if it is one of ``choices``, else raise ``UnknownNameError``."""
    if value in choices:
        return value
    raise UnknownNameError(name, value, "one of " + ", ".join(repr(c) for c in choices))


def _fmt_shape(shape: tuple[int | str | None, ...]) -> str:
    inner = ", ".join("N" if s is None else str(s) for s in shape)
    return "(" + inner + (",)" if len(shape) == 1 else ")")

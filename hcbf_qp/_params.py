"""Parameter bookkeeping shared by the symbolic layer: names, dimensions, values.

A barrier's parameters (and a region's shape parameters) are named vectors of fixed dimension;
the helpers here validate their declaration (:func:`_param_spec`), turn a given value into
floats for a bound buffer (:func:`_vals` validating, :func:`_float_vals` / :func:`_floats` the
fast paths that raise ``TypeError``/``ValueError`` for the caller to take the validating one),
or into an (N, dim) array for a batch (:func:`_batch_values`), and name what is missing or
unknown (:func:`_missing`, :func:`_check_keys`). Moved out of :mod:`hcbf_qp.barrier` and
:mod:`hcbf_qp.region` (issue 15); both still re-export every name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ._validate import as_array, as_float, as_float_list
from .dynamics import _check_dim, _check_name
from .errors import BarrierDefinitionError, InvalidInputError, ShapeError, UnknownNameError

__all__: list[str] = []

_RESERVED = frozenset({"x", "u", "t"})
_F64 = np.float64


def _param_spec(
    params: Any, constant: Any, reserved: frozenset[str] = _RESERVED
) -> tuple[dict[str, int], frozenset[str]]:
    """Validate ``params`` (name -> dim) and ``constant`` (names)."""
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise BarrierDefinitionError(
            "params", params, "a mapping name -> dimension, e.g. {'x_h': 2, 'alpha': 1}"
        )
    spec: dict[str, int] = {}
    for k, v in params.items():
        _check_name("params", k)
        if k in reserved:
            raise BarrierDefinitionError(
                "params", k, "a parameter name other than " + ", ".join(sorted(reserved))
            )
        spec[k] = _check_dim(f"params[{k!r}]", v)
    if isinstance(constant, str):
        constant = (constant,)
    try:
        const = frozenset(constant)
    except TypeError as exc:
        raise BarrierDefinitionError("constant", constant, "an iterable of parameter names") from exc
    for k in const:
        if k not in spec:
            raise UnknownNameError(
                "constant", k, "one of the parameters " + (", ".join(map(repr, spec)) or "(none)")
            )
    return spec, const


def _vals(argument: str, value: Any, dim: int) -> list[float]:
    """A parameter value (or rate) as a list of ``dim`` floats."""
    t = type(value)
    if dim == 1 and (t is float or t is int or isinstance(value, (np.floating, np.integer))):
        return [as_float(argument, value)]
    if dim == 1 and isinstance(value, np.ndarray) and value.ndim == 0:
        return [as_float(argument, value)]
    return as_float_list(argument, value, dim)


def _check_keys(argument: str, given: Mapping[str, Any], allowed: Mapping[str, int], what: str) -> None:
    for k in given:
        if k not in allowed:
            raise UnknownNameError(
                argument, k, f"one of {what}: " + (", ".join(map(repr, allowed)) or "(none)")
            )


def _missing(argument: str, given: Mapping[str, Any], required: Iterable[str], expected: str,
             hint: str = "") -> None:
    """Raise :class:`InvalidInputError` naming the keys of ``required`` absent from ``given``."""
    missing = [k for k in required if k not in given]
    if missing:
        found = "missing " + ", ".join(map(repr, missing)) + hint
        raise InvalidInputError(argument, sorted(given), expected, found)


def _as_mapping(argument: str, value: Any) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ShapeError(argument, value, "a mapping name -> value")
    return value


def _batch_values(argument: str, value: Any, N: int, dim: int) -> np.ndarray:
    """A batch parameter as an (N, dim) or (1, dim) float64 array."""
    nd = np.ndim(value)
    if nd == 0:
        if dim != 1:
            raise ShapeError(argument, value, f"shape (N, {dim}) or ({dim},)")
        return np.array([[as_float(argument, value)]])
    if nd == 1:
        arr = as_array(argument, value, (None,))
        if dim == 1 and arr.shape[0] == N:
            return arr[:, None]
        if arr.shape[0] != dim:
            raise ShapeError(argument, value, f"shape ({N}, {dim}) or ({dim},)", f"got {arr.shape}")
        return arr[None, :]
    return as_array(argument, value, (N, dim))


# ---------------------------------------------------------------------------


def _float_vals(v: Any, dim: int) -> list[float]:
    """A parameter value of dimension ``dim`` as plain floats; TypeError/ValueError otherwise."""
    t = type(v)
    if t is float:
        if dim != 1:
            raise ValueError
        return [v]
    if t is list or t is tuple:
        if len(v) != dim:
            raise ValueError
        for e in v:
            if type(e) is not float:
                raise TypeError
        return list(v)
    if t is np.ndarray and v.dtype.kind == "f" and v.size == dim:
        return v.ravel().tolist()
    raise TypeError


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

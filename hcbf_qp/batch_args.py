"""The batched shield's argument checks: arrays, limits, weight, tolerance (before any work).

Each raises the typed error of :mod:`hcbf_qp.errors` naming the argument. Used by
:mod:`hcbf_qp.batch`, which re-exports them under their old names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InvalidInputError, NonFiniteInputError, ShapeError

__all__: list[str] = []


def _real(name: str, value: Any, shape: tuple[int | None, ...], expected: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(name, value, expected) from exc
    if arr.ndim != len(shape) or any(s is not None and s != k for s, k in zip(shape, arr.shape)):
        raise ShapeError(name, value, expected, f"got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).sum())
        raise NonFiniteInputError(name, value, "finite values", f"{bad} not finite")
    return arr


def _limits(input_limits: Any, m: int) -> tuple[np.ndarray, np.ndarray] | None:
    from .shield import InputLimits

    if input_limits is None:
        return None
    if isinstance(input_limits, InputLimits):
        lim = InputLimits.make(input_limits.lower, input_limits.upper, m)
    else:
        try:
            lo, hi = input_limits
        except (TypeError, ValueError) as exc:
            raise ShapeError("input_limits", input_limits, "an InputLimits or a pair (lower, upper)") from exc
        lim = InputLimits.make(lo, hi, m)
    lo_a, hi_a = np.array(lim.lower), np.array(lim.upper)
    if np.all(np.isinf(lo_a)) and np.all(np.isinf(hi_a)):
        return None
    return lo_a, hi_a


def _weight(weight: Any, m: int) -> np.ndarray:
    if weight is None:
        return np.eye(m)
    W = np.asarray(weight, dtype=float)
    if W.ndim == 0:
        W = np.full(m, float(W))
    if W.ndim == 1:
        if W.shape != (m,) or not np.all(W > 0) or not np.isfinite(W).all():
            raise InvalidInputError(
                "weight", weight, f"a positive scalar, {m} positive values or an SPD matrix"
            )
        return np.diag(W)
    if W.shape != (m, m) or not np.isfinite(W).all() or not np.allclose(W, W.T):
        raise InvalidInputError("weight", weight, f"a symmetric positive definite ({m}, {m}) matrix")
    try:
        np.linalg.cholesky(W)
    except np.linalg.LinAlgError as exc:
        raise InvalidInputError("weight", weight, "a positive definite matrix") from exc
    return W


def _tolerance(tolerance: Any) -> float:
    from ._validate import as_float

    return 10.0 * as_float("tolerance", tolerance, positive=True)

r"""The rows of a shield's row sources at N states, for :class:`~hcbf_qp.batch.BatchShield`.

:func:`source_rows` gives one source's rows at every state as arrays ``A (N, c, m)``,
``b (N, c)``:

* :class:`~hcbf_qp.barrier.ZeroingBarrier` and :class:`~hcbf_qp.barrier.GrowthBarrier`: from
  :meth:`SymbolicBarrier.batch <hcbf_qp.barrier.SymbolicBarrier.batch>` (one mapped CasADi
  call per chunk);
* :class:`~hcbf_qp.region_law.RegionLaw`: from :func:`hcbf_qp.region_law_batch.row_arrays`
  (the region's terms mapped over the states, the scaled law in numpy arrays, each row the
  per-state ``row_values`` bit for bit; the states of its special branches by ``row_values``);
* any other source: its ``row_values`` (or ``rows``) state by state.

A parameter value is per state (``(N, dim)``, or ``(N,)`` for dimension 1) or shared by every
state (``(dim,)`` or a float): :func:`per_state_value` is the rule.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["per_state_value", "source_rows"]


def per_state_value(value: Any, n: int, N: int, dim: int) -> Any:
    """State n's value of a batched parameter (``(N, dim)``, ``(N,)`` for dim 1) or the shared one."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N and N != 1):
        row = arr[n]
        return float(row) if row.ndim == 0 else row.tolist()
    if arr.ndim == 0:
        return float(arr)
    return arr.tolist()


class _Shared:
    """A parameter value shared by every state (what :func:`per_state_value` returns for any n)."""

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value


def per_state_all(value: Any, N: int, dim: int) -> list[Any] | _Shared:
    """``[per_state_value(value, n, N, dim) for n in range(N)]`` in one conversion, or the shared value."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N and N != 1):
        if arr.shape[0] != N:
            return [per_state_value(value, n, N, dim) for n in range(N)]  # its own error, as before
        return arr.tolist()  # rows as lists, or floats for a (N,) array: as _per_state's
    return _Shared(float(arr) if arr.ndim == 0 else arr.tolist())


def source_rows(
    src: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any], *,
    mode: str = "auto",
) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``src`` at the N states: ``(A (N, c, m), b (N, c))``, c its ``n_rows``.

    Parameters
    ----------
    src : row source
        One of a shield's sources.
    X : ndarray, shape (N, n)
        The states (finite).
    UC : ndarray, shape (N, m)
        The nominal inputs (finite).
    p, rt : mapping of str to array_like
        The source's parameters and rates, each per state or shared
        (:func:`per_state_value`).
    mode : {"auto", "jit", "serial"}
        How the mapped CasADi Functions run (``BatchShield``'s ``mode``).

    Returns
    -------
    A : ndarray, shape (N, c, m)
    b : ndarray, shape (N, c)
    """
    from .barrier import GrowthBarrier, ZeroingBarrier
    from .region_law import RegionLaw

    N, m = UC.shape
    if isinstance(src, (ZeroingBarrier, GrowthBarrier)):
        ev = src.barrier.batch(X, p, rt, mode=mode)  # type: ignore[arg-type]
        lg = ev.LgB
        dot = np.zeros(N)
        for k in range(m):
            dot += lg[:, k] * UC[:, k]
        if isinstance(src, ZeroingBarrier):
            bz = ev.LfB + dot + ev.dB_dt + src.gamma * ev.B
            return -lg[:, None, :], bz[:, None]
        if (ev.B < 0.0).any():
            from .errors import NotACBFError

            k = int(np.flatnonzero(ev.B < 0.0)[0])
            raise NotACBFError(
                f"row {src.name!r}: B < 0 at state {k}; Definition 1 needs a non-negative B"
            )
        Ival = ev.LfB + ev.dB_dt
        for k in range(m):
            Ival = Ival + lg[:, k] * UC[:, k]
        bg = (src.K * ev.B + src.C) - Ival
        return lg[:, None, :].copy(), bg[:, None]
    if type(src) is RegionLaw:
        return _region_rows(src, X, UC, p, rt, mode)
    c = int(getattr(src, "n_rows", 1))
    A = np.empty((N, c, m))
    b = np.empty((N, c))
    dims = dict(src.parameters)
    rdims = {k: dims.get(k, 1) for k in (getattr(src, "rate_names", None) or dims)}
    fast = getattr(src, "row_values", None)
    # each value split per state once (a list of N, or the shared value): the same values as
    # _per_state(v, n, ...) gives, without converting per state
    pcols = {k: per_state_all(v, N, dims.get(k, 1)) for k, v in p.items()}
    rcols = {k: per_state_all(v, N, rdims.get(k, 1)) for k, v in rt.items()}
    xs, us = X.tolist(), UC.tolist()
    for n in range(N):
        pn = {k: (v[n] if isinstance(v, list) else v.value) for k, v in pcols.items()}
        rn = {k: (v[n] if isinstance(v, list) else v.value) for k, v in rcols.items()}
        xl, ul = xs[n], us[n]
        vals = fast(xl, ul, pn, rn) if fast is not None else [
            (row.a.tolist(), float(row.b)) for row in src.rows(xl, ul, pn, rn)
        ]
        for j, (a, bj) in enumerate(vals):
            A[n, j] = a
            b[n, j] = bj
    return A, b


def _region_rows(
    law: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any], mode: str
) -> tuple[np.ndarray, np.ndarray]:
    """A :class:`~hcbf_qp.region_law.RegionLaw`'s row at the N states, in arrays."""
    from .region_law_batch import row_arrays

    N = X.shape[0]
    dims = dict(law.parameters)

    def per_state(n: int) -> Any:
        pn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in p.items()}
        rn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in rt.items()}
        return law.row_values(X[n].tolist(), UC[n].tolist(), pn, rn)

    A, b, _ = row_arrays(law, X, UC, p, rt, per_state=per_state, mode=mode)
    return A[:, None, :], b[:, None]

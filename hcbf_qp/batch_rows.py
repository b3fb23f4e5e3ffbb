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
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N):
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
    if arr.ndim == 2 or (arr.ndim == 1 and dim == 1 and arr.shape[0] == N):
        if arr.shape[0] != N:
            return [per_state_value(value, n, N, dim) for n in range(N)]  # its own error, as before
        return arr.tolist()  # rows as lists, or floats for a (N,) array: as _per_state's
    return _Shared(float(arr) if arr.ndim == 0 else arr.tolist())


def _state_fn(src: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any]) -> Any:
    """``per_state(n) -> src.row_values(...)`` of state n's values (or ``rows``), as the shield reads them."""
    N = X.shape[0]
    dims = dict(src.parameters)
    fast = getattr(src, "row_values", None)

    def per_state(n: int) -> Any:
        pn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in p.items()}
        rn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in rt.items()}
        xl, ul = X[n].tolist(), UC[n].tolist()
        if fast is not None:
            return fast(xl, ul, pn, rn)
        return [(row.a.tolist(), float(row.b)) for row in src.rows(xl, ul, pn, rn)]

    return per_state


def _cache(obj: Any) -> dict[str, Any]:
    """The batched rows' maps kept on a source (or class-K) object, by mode."""
    got: dict[str, Any] = obj.__dict__.setdefault("_batch_rows", {})
    return got


def _kappa(class_k: Any, h: np.ndarray, mode: str) -> np.ndarray:
    r""":math:`\kappa(h)` at every state: the class-K's own Function mapped (its float call's)."""
    from .batch_map import mapped

    fm = mapped(_cache(class_k), class_k.function, mode, f"kappa_{type(class_k).__name__.lower()}")
    out = np.empty((h.shape[0], 1))
    fm(np.ascontiguousarray(h, dtype=float).reshape(-1, 1), out)
    return out[:, 0]


def _udot(lg: np.ndarray, UC: np.ndarray) -> np.ndarray:
    """``0.0 + lg_0 uc_0 + lg_1 uc_1 + ...`` per state, in that order (``first_order._dot``)."""
    acc = np.zeros(UC.shape[0])
    for k in range(UC.shape[1]):
        acc += lg[:, k] * UC[:, k]
    return acc


def _hocbf_rows(
    src: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any], mode: str
) -> tuple[np.ndarray, np.ndarray]:
    r"""A :class:`~hcbf_qp.hocbf.HighOrderBarrier`'s row at N states (``row_values``, in arrays).

    Its packed Function (the chain, :math:`L_f\psi_{r-1}`, :math:`\partial_t\psi_{r-1}`,
    :math:`L_g\psi_{r-1}`, :math:`\kappa_r`) mapped over the states, then ``HighOrderBarrier._b``
    element by element; a state whose outputs or ``b`` are not finite, and every state when a
    value has a shape the batch does not vectorise, by ``row_values`` (its typed error).
    """
    from .batch_map import mapped
    from .region_law_batch import _column, _NotVectorised

    N, m = UC.shape
    per_state = _state_fn(src, X, UC, p, rt)
    try:
        if len(p) != len(src._pdims) or len(rt) != len(src._rdims):
            raise _NotVectorised
        cols = [_column(p[k], N, d) for k, d in src._pdims] + [_column(rt[k], N, d) for k, d in src._rdims]
    except (KeyError, _NotVectorised):
        return _loop(per_state, N, 1, m)
    Z = np.empty((N, src._nz))
    Z[:, : src.n] = X
    col = src.n
    for arr in cols:
        d = arr.shape[1]
        Z[:, col : col + d] = arr
        col += d
    fm = mapped(_cache(src), src.function, mode, f"{src.name}_hocbf")
    O = fm(Z, np.empty((N, fm.n_out)))
    r = src.order
    lg = O[:, src._o_lg]
    psi = O[:, r - 1]
    with np.errstate(over="ignore", invalid="ignore"):
        if src.growth is not None and r == 1:
            Kg, Cg = src.growth
            I = O[:, r] + O[:, r + 1]
            for k in range(m):
                I += lg[:, k] * UC[:, k]
            A = lg.copy()
            b = (Kg * psi + Cg) - I
        else:
            kap = src._last_gain * psi if src._last_gain is not None else O[:, -1]
            A = -lg
            b = O[:, r] + _udot(lg, UC) + O[:, r + 1] + kap
        tot = O[:, 0].copy()  # sum(o), left to right (``row_values``)
        for k in range(1, O.shape[1]):
            tot += O[:, k]
        bad = ~np.isfinite(tot + b)
    for n in np.flatnonzero(bad).tolist():
        (a_n, b_n), = per_state(n)
        A[n] = a_n
        b[n] = b_n
    return A[:, None, :], b[:, None]


def _loop(per_state: Any, N: int, c: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Every state's rows by ``per_state(n)``."""
    A = np.empty((N, c, m))
    b = np.empty((N, c))
    for n in range(N):
        for j, (a, bj) in enumerate(per_state(n)):
            A[n, j] = a
            b[n, j] = bj
    return A, b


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
    from .clf import LyapunovRow
    from .fused_rows import _unwrap
    from .hocbf import HighOrderBarrier
    from .region_law import RegionLaw

    N, m = UC.shape
    inner, to = _unwrap(src)
    if inner is not src:  # Renamed: the source's rows under its own names (Renamed.row_values)
        back = {v: k for k, v in to.items()}
        return source_rows(inner, X, UC, {back.get(k, k): v for k, v in p.items()},
                           {back.get(k, k): v for k, v in rt.items()}, mode=mode)
    t = type(src)
    if t is ZeroingBarrier or t is GrowthBarrier or t is LyapunovRow:
        bar = src.clf if t is LyapunovRow else src.barrier
        ev = bar.batch(X, p, rt, mode=mode)  # type: ignore[arg-type]
        lg = ev.LgB
        if t is ZeroingBarrier or t is LyapunovRow:
            gain = src.gamma if t is ZeroingBarrier else src.rate
            k_h = gain * ev.B if gain is not None else _kappa(src.class_k, ev.B, mode)
            tot = ev.LfB + _udot(lg, UC) + ev.dB_dt + k_h
            if t is ZeroingBarrier:
                return -lg[:, None, :], tot[:, None]
            return lg[:, None, :].copy(), (-tot)[:, None]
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
    if t is HighOrderBarrier:
        return _hocbf_rows(src, X, UC, p, rt, mode)
    if t is RegionLaw:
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

    A, b, _ = row_arrays(law, X, UC, p, rt, per_state=_state_fn(law, X, UC, p, rt), mode=mode)
    return A[:, None, :], b[:, None]

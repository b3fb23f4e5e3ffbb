r"""Batch evaluation of a :class:`~hcbf_qp.barrier.SymbolicBarrier` over N states.

The barrier's packed step Function is mapped over chunks of 2048 states with
``casadi.Function.map`` and, by default, JIT-compiled with the system C compiler (``"auto"``
falls back to CasADi's virtual machine, ``"serial"``, when no compiler works). The states are
bound in place, per-state parameters copied into a bound chunk buffer, and a reduced sum output
of the map flags a non-finite value at no extra cost. The compiled map is shared; each thread
binds its own buffers (:mod:`hcbf_qp.batch_map`), so concurrent batches need no lock.
:meth:`SymbolicBarrier.batch` calls ``_batch`` here; :data:`BATCH_MODES` is re-exported by
:mod:`hcbf_qp.barrier`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Literal

import casadi as ca
import numpy as np

from ._params import _as_mapping, _batch_values, _check_keys
from ._validate import as_array, check_choice
from .barrier_eval import BarrierBatch
from .batch_map import BUILD_LOCK
from .dynamics import _bind_arg, _bind_res, _jit_options
from .errors import CompilerNotAvailableError, InvalidInputError, ShapeError

if TYPE_CHECKING:
    from .barrier import SymbolicBarrier

__all__ = ["BATCH_MODES"]

BatchMode = Literal["auto", "jit", "serial"]
BATCH_MODES: tuple[str, ...] = ("auto", "jit", "serial")
"""Batch evaluation modes: ``"jit"`` compiles the mapped Function to C (the
default through ``"auto"``, which falls back to ``"serial"`` when no C compiler
works); ``"serial"`` runs CasADi's virtual machine. CasADi's ``"thread"`` map
was slower than serial on the 2-core development machine and ``"openmp"`` is
not compiled into the pip wheel (see ``benchmarks/bench_barrier.py``)."""

_CHUNK = 2048
_isfinite = math.isfinite


class _BarrierMap:
    """A barrier's mapped step Function for one mode; every thread has its own bound buffers.

    ``function`` is built once (compiled to C for ``"jit"``); :meth:`buffers` gives this
    thread's ``(buffer, trigger, Z, Xpad, flag)`` (:mod:`hcbf_qp.batch_map`: a shared
    ``FunctionBuffer`` would let two threads bind each other's arrays).
    """

    def __init__(self, function: Any, n: int, nz: int) -> None:
        self.function = function
        self._n, self._nz = n, nz
        self._local = threading.local()

    def buffers(self) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray]:
        """The calling thread's buffer, trigger, parameter chunk ``Z``, padded states and flag."""
        got: tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray] | None = getattr(self._local, "b", None)
        if got is None:
            Z = np.zeros((_CHUNK, self._nz - self._n))
            Xpad = np.zeros((_CHUNK, self._n))
            flag = np.zeros(1)
            buf, trigger = self.function.buffer()
            _bind_arg(buf, 1, Z)
            _bind_res(buf, 1, flag)
            got = (buf, trigger, Z, Xpad, flag)
            self._local.b = got
        return got


def _batch_function(bar: SymbolicBarrier, mode: str) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray]:
    """The mapped Function for ``mode`` (built on first use, then cached), bound to this thread's buffers.

    Returns ``(buffer, trigger, Z, Xpad, flag)``. Input 0 (the states) is
    bound per chunk straight to the caller's array (``Xpad`` for the last,
    partial chunk); input 1 is ``Z`` (chunk, nz - n), the parameters and
    rates. Output 1, bound to ``flag`` (1,), is the sum of every output of
    the chunk (a ``reduce_out`` of the map): finite iff they all are,
    barring an overflow of the sum, which the caller then resolves. The
    Function is shared; the buffers are this thread's (``_BarrierMap``).
    """
    return _barrier_map(bar, mode).buffers()


def _barrier_map(bar: SymbolicBarrier, mode: str) -> _BarrierMap:
    """The barrier's :class:`_BarrierMap` for ``mode``, built once (under ``BUILD_LOCK``)."""
    got = bar._batch.get(mode)
    if got is not None:
        return got  # type: ignore[no-any-return]
    with BUILD_LOCK:
        if mode in bar._batch:
            return bar._batch[mode]  # type: ignore[no-any-return]
        if mode == "auto":
            try:
                got = _barrier_map(bar, "jit")
                bar.batch_info["auto"] = "jit"
            except CompilerNotAvailableError as exc:  # no working C compiler: CasADi's VM
                got = _barrier_map(bar, "serial")
                bar.batch_info["auto"] = "serial"
                bar.batch_info["jit_error"] = str(exc.__cause__)
            bar._batch["auto"] = got
            return got
        n, nz = bar.n, bar._layout.nz
        xs = ca.SX.sym("x", n)
        zs = ca.SX.sym("z", nz - n)
        packed = bar.step_function(ca.vertcat(xs, zs))
        F = ca.Function(f"{bar.name}_point", [xs, zs], [packed, ca.sum1(packed)])
        fmap = F.map(f"{bar.name}_map", "serial", _CHUNK, [], [1])
        if mode == "jit":
            Xs = ca.MX.sym("X", n, _CHUNK)
            Zs = ca.MX.sym("Z", nz - n, _CHUNK)
            outs: Any = fmap(Xs, Zs)
            try:
                fm = ca.Function(f"{bar.name}_batch", [Xs, Zs], list(outs), _jit_options())
            except RuntimeError as exc:  # no working C compiler
                raise CompilerNotAvailableError(
                    "batch evaluation with mode='jit'", "put gcc on PATH (or set $CC), or use mode='serial'"
                ) from exc
        else:
            fm = fmap
        got = _BarrierMap(fm, n, nz)
        bar._batch[mode] = got
        return got


def _batch(
    bar: SymbolicBarrier,
    x: Any,
    params: Mapping[str, Any] | None = None,
    rates: Mapping[str, Any] | None = None,
    *,
    mode: BatchMode = "auto",
    out: np.ndarray | None = None,
) -> BarrierBatch:
    """:meth:`SymbolicBarrier.batch` (documented there)."""
    check_choice("mode", mode, BATCH_MODES)
    L = bar._layout
    X = as_array("x", x, (None, bar.n))
    N = X.shape[0]
    pm = _as_mapping("params", params)
    rm = _as_mapping("rates", rates)
    _check_keys("params", pm, bar.parameters, f"the parameters of barrier {bar.name!r}")
    cols: list[tuple[slice, np.ndarray]] = [(slice(0, bar.n), X)]
    for k, d in bar.parameters.items():
        if k not in pm:
            raise InvalidInputError(
                "params",
                sorted(pm),
                "a value for every parameter: " + ", ".join(bar.parameters),
                f"missing {k!r}",
            )
        cols.append((L.p_in[k], _batch_values(f"params[{k!r}]", pm[k], N, d)))
    if len(rm) != len(bar.varying) or any(k not in rm for k in bar.varying):
        bar._rate_error(rm)
    for k in bar.varying:
        cols.append((L.r_in[k], _batch_values(f"rates[{k!r}]", rm[k], N, bar.parameters[k])))
    if out is None:
        res = np.empty((N, L.nout))
    else:
        res = out
        if (
            not isinstance(out, np.ndarray)
            or out.shape != (N, L.nout)
            or out.dtype != np.float64
            or not out.flags.c_contiguous
            or not out.flags.writeable
        ):
            raise ShapeError(
                "out", out, f"a writeable C-contiguous float64 array of shape ({N}, {L.nout})"
            )
    buf, trigger, Z, Xpad, flag = _batch_function(bar, mode)
    n = bar.n
    if not X.flags.c_contiguous:
        X = np.ascontiguousarray(X)
    varying_cols = []
    for sl, arr in cols[1:]:
        zsl = slice(sl.start - n, sl.stop - n)
        if arr.shape[0] == N and N > 1:
            varying_cols.append((zsl, arr))
        else:
            Z[:, zsl] = arr  # shared by every state: written once
    tail = None
    bad = False
    for k0 in range(0, N, _CHUNK):
        k1 = min(N, k0 + _CHUNK)
        r = k1 - k0
        for zsl, arr in varying_cols:
            Z[:r, zsl] = arr[k0:k1]
        if r == _CHUNK:
            _bind_arg(buf, 0, X[k0:k1])
            _bind_res(buf, 0, res[k0:k1])
            trigger()
        else:  # pad with copies of the last state (finite, discarded)
            Xpad[:r] = X[k0:k1]
            Xpad[r:] = X[k1 - 1]
            for zsl, _ in varying_cols:
                Z[r:, zsl] = Z[r - 1, zsl]
            if tail is None:
                tail = np.empty((_CHUNK, L.nout))
            _bind_arg(buf, 0, Xpad)
            _bind_res(buf, 0, tail)
            trigger()
            res[k0:k1] = tail[:r]
        if not _isfinite(flag[0]):
            bad = True
    if bad:
        bar._check_finite(res)
    return BarrierBatch(
        B=res[:, 0],
        dB_dx=res[:, L.o_dx],
        LfB=res[:, L.o_dx.stop],
        LgB=res[:, L.o_lg],
        dB_dp={k: res[:, sl] for k, sl in L.p_out.items()},
        dB_dt=res[:, -1],
        packed=res,
    )

r"""A point Function mapped over chunks of states: compiled once, its buffers per thread.

The batched rows (:mod:`hcbf_qp.batch_rows`, :mod:`hcbf_qp.region_law_batch`) evaluate a
row source's own compiled CasADi Function (one packed input ``z``, one packed output ``o``)
at N states: :class:`Mapped` maps it over :data:`CHUNK` states with ``casadi.Function.map``
(``"serial"``: on CasADi's virtual machine, the same instructions as the per-state call;
``"jit"``: the mapped graph compiled to C with the system compiler, the same IEEE
operations), and runs it chunk by chunk on the caller's arrays (bound in place; the last,
partial chunk padded with copies of its last state, which are discarded).

Threads
-------
A ``FunctionBuffer`` (``Function.buffer()``) checks out its own memory of the Function (its
work arrays) and holds the pointers bound to it, so two threads that share one buffer can
bind each other's arrays between a bind and a trigger. :class:`Mapped` gives every thread its
own buffer and padding arrays (a ``threading.local``), made on the thread's first call; the
mapped Function itself (the compiled code) is shared, built once. No lock is held while
evaluating: concurrent batches on different threads run independently, and
:data:`BUILD_LOCK` is held only while a Function is built (so that two threads asking for the
same compiled map at once compile it once).
"""

from __future__ import annotations

import threading
from typing import Any

import casadi as ca
import numpy as np

from .dynamics import _bind_arg, _bind_res, _jit_options
from .errors import CompilerNotAvailableError

__all__ = ["BUILD_LOCK", "CHUNK", "MAP_MODES", "Mapped", "mapped"]

CHUNK = 2048
"""States per call of a mapped Function."""

MAP_MODES: tuple[str, ...] = ("jit", "serial")
"""How a :class:`Mapped` runs: compiled to C (``"jit"``) or on CasADi's virtual machine."""

BUILD_LOCK = threading.RLock()
"""Held while a mapped Function is built (never while one is evaluated)."""


class Mapped:
    """``point`` (one packed input, one packed output) mapped over :data:`CHUNK` states.

    Parameters
    ----------
    point : casadi.Function
        The per-state Function: input 0 of ``nnz_in(0)`` entries, output 0 of ``nnz_out(0)``.
    mode : {"jit", "serial"}
        Compiled to C, or CasADi's virtual machine.
    name : str
        The mapped Function's name.

    Attributes
    ----------
    mode : str
    n_in, n_out : int
        Entries of the point's input and output per state.
    function : casadi.Function
        The mapped Function: ``(n_in, CHUNK) -> (n_out, CHUNK)``.

    Raises
    ------
    CompilerNotAvailableError
        ``mode="jit"`` and the C compiler does not work.
    """

    def __init__(self, point: Any, mode: str, name: str) -> None:
        self.mode = mode
        self.n_in = int(point.nnz_in(0))
        self.n_out = int(point.nnz_out(0))
        fmap = point.map(f"{name}_map", "serial", CHUNK, [], [])
        if mode == "jit":
            Zs = ca.MX.sym("Z", self.n_in, CHUNK)
            try:
                fm = ca.Function(f"{name}_batch", [Zs], [fmap(Zs)], _jit_options())
            except RuntimeError as exc:  # no working C compiler
                raise CompilerNotAvailableError(
                    f"batch evaluation of {name!r} with mode='jit'",
                    "put gcc on PATH (or set $CC), or use mode='serial'",
                ) from exc
        else:
            fm = fmap
        self.function = fm
        self._local = threading.local()

    def _buffers(self) -> tuple[Any, Any, np.ndarray, np.ndarray]:
        """The calling thread's ``(buffer, trigger, Zpad, Opad)``, made on its first call."""
        got: tuple[Any, Any, np.ndarray, np.ndarray] | None = getattr(self._local, "b", None)
        if got is None:
            buf, trigger = self.function.buffer()
            got = (buf, trigger, np.zeros((CHUNK, self.n_in)), np.zeros((CHUNK, self.n_out)))
            self._local.b = got
        return got

    def __call__(self, Z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Write the point's output at every row of ``Z`` into ``out``; returns ``out``.

        Parameters
        ----------
        Z : ndarray, shape (N, n_in)
            C-contiguous float64: the packed inputs, one state per row.
        out : ndarray, shape (N, n_out)
            C-contiguous float64, written.
        """
        N = Z.shape[0]
        buf, trigger, Zp, Op = self._buffers()
        full = N - N % CHUNK
        for k0 in range(0, full, CHUNK):
            _bind_arg(buf, 0, Z[k0 : k0 + CHUNK])
            _bind_res(buf, 0, out[k0 : k0 + CHUNK])
            trigger()
        if full < N:
            r = N - full
            Zp[:r] = Z[full:]
            Zp[r:] = Z[N - 1]
            _bind_arg(buf, 0, Zp)
            _bind_res(buf, 0, Op)
            trigger()
            out[full:] = Op[:r]
        return out


def mapped(cache: dict[str, Any], point: Any, mode: str, name: str) -> Mapped:
    """The :class:`Mapped` of ``point`` for ``mode`` in ``cache``, built on first use.

    ``"auto"``: compiled to C, or CasADi's virtual machine for good when no C compiler works.

    Parameters
    ----------
    cache : dict
        Where the maps of one point Function are kept (by mode).
    point : casadi.Function
        The per-state Function.
    mode : {"auto", "jit", "serial"}
        As :class:`Mapped`; ``"auto"`` as above.
    name : str
        The mapped Function's name.
    """
    got = cache.get(mode)
    if got is not None:
        return got  # type: ignore[no-any-return]
    with BUILD_LOCK:
        got = cache.get(mode)
        if got is None:
            if mode == "auto":
                try:
                    got = mapped(cache, point, "jit", name)
                except CompilerNotAvailableError:
                    got = mapped(cache, point, "serial", name)
            else:
                got = Mapped(point, mode, name)
            cache[mode] = got
    return got  # type: ignore[no-any-return]

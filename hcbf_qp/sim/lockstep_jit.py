"""numba for the lockstep kernel: imported once, configured once, and the decorators its functions use.

Importing this module imports numba (when installed; the ``fast`` extra) with Intel's SVML switched
off and numba's workqueue threading layer chosen unless ``NUMBA_THREADING_LAYER`` is set (why:
the comments below and docs/lockstep.md). :func:`_jit` compiles a function with ``cache=True``
(in-process where no cache folder is writable) or returns it unchanged without numba;
:func:`_jit_parallel` the same with ``parallel=True``. Used by :mod:`~hcbf_qp.sim.lockstep_kernel`
and its parts (``lockstep_kernel_path``, ``lockstep_kernel_metrics``, ``lockstep_kernel_noise``).
"""

from __future__ import annotations

import os
from typing import Any

# Intel's SVML (vectorised transcendental functions, used by numba when icc_rt is installed) is
# not bit-equal to the C library: switch it off before numba reads its configuration (the loops
# here are not vectorised anyway; environment() reports what numba uses).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")

try:  # numba is optional (the "fast" extra); without it the lockstep engine runs on numpy
    import numba
    from numba import njit as _njit

    _prange: Any = numba.prange
    HAVE_NUMBA = True
    if not os.environ.get("NUMBA_THREADING_LAYER"):
        # numba's workqueue, not OpenMP or TBB: on a busy machine (more runnable threads than
        # cores) GNU OpenMP's parallel regions wait for descheduled team threads and run 2-3
        # times slower than on one thread, while the workqueue keeps the one-thread speed (see
        # docs/lockstep.md); it is not thread-safe, so lockstep_threads.launch holds a lock.
        numba.config.THREADING_LAYER = "workqueue"  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - exercised where numba is not installed
    numba = None  # type: ignore[assignment]
    _prange = range
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "numba"]


def _jit(fn: Any, parallel: bool = False) -> Any:
    """``numba.njit(cache=True)`` (``cache=False`` where no cache folder is writable); ``fn`` sans numba.

    ``parallel=True``: a ``prange`` loop in ``fn`` runs on numba's threads
    (:mod:`~hcbf_qp.sim.lockstep_threads` sets how many for a call and guards the threading layer).
    """
    if not HAVE_NUMBA:
        return fn
    try:
        return _njit(cache=True, nogil=True, parallel=parallel)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return _njit(cache=False, nogil=True, parallel=parallel)(fn)


def _jit_parallel(fn: Any) -> Any:
    """:func:`_jit` with ``parallel=True`` (the runs of a ``prange`` loop shared among numba's threads)."""
    return _jit(fn, parallel=True)

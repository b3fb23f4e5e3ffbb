r"""How many threads the compiled lockstep kernel uses, and calling it safely from any thread.

:func:`hcbf_qp.sim.lockstep_kernel.advance` and
:func:`hcbf_qp.sim.lockstep_kernel_metrics.accumulate` are ``numba.njit(parallel=True)``: their
loop over the runs of a cohort (``numba.prange``) is shared among numba's threads. Runs are
independent (each reads and writes its own rows), so the results do not depend on the number of
threads, bit for bit (tested).

* The number: ``threads`` of :func:`~hcbf_qp.sim.reproduce.run_cohort` /
  :func:`~hcbf_qp.sim.reproduce.reproduce` / ``hcbf-qp reproduce --threads``; by default
  (:func:`default_threads`) the environment variable ``HCBF_QP_THREADS`` if set, else the cores
  this process may run on (``os.sched_getaffinity``), at most numba's pool
  (``numba.config.NUMBA_NUM_THREADS``). :func:`using` sets it with ``numba.set_num_threads`` for
  one cohort and restores it (numba keeps the number per calling thread).
* The threading layer: numba's own choice (``NUMBA_THREADING_LAYER``, default: TBB if the
  ``tbb`` wheel is installed, else OpenMP if the system has GNU OpenMP, ``libgomp``, else its
  ``workqueue``). The workqueue is not thread-safe: two Python threads launching parallel
  functions at once abort the process ("Concurrent access has been detected"), whatever the
  number of threads. :func:`launch` therefore holds a lock around each launch until numba says
  which layer it picked (its first parallel launch), and for good when it is the workqueue
  (concurrent cohorts in threads of one process then take turns in the kernel; TBB and OpenMP run
  them together). Processes are independent (pytest-xdist, Dask's worker processes). GNU
  OpenMP is not safe in a child forked after the parent used it (numba's documentation):
  ``run_cohort``'s worker processes (``jobs > 1``) run the per-operator engine, not the kernel.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import InvalidInputError, OutOfRangeError

__all__ = ["ENV", "check_threads", "default_threads", "launch", "threading_layer", "using"]

ENV = "HCBF_QP_THREADS"
"""The environment variable that sets the default number of threads (the test suite sets 1)."""

_LOCK = threading.Lock()
_LAYER: list[str] = []  # numba's threading layer, once a parallel function has run


def _pool() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def default_threads() -> int:
    """The default number of kernel threads: ``HCBF_QP_THREADS``, else this process's cores, in numba's pool.

    Returns
    -------
    int
        ``HCBF_QP_THREADS`` when set (checked as ``threads`` is), else
        ``min(len(os.sched_getaffinity(0)), numba.config.NUMBA_NUM_THREADS)``.

    Raises
    ------
    InvalidInputError
        ``HCBF_QP_THREADS`` is set to something other than an integer in ``[1, NUMBA_NUM_THREADS]``.
    """
    env = os.environ.get(ENV)
    if env is not None and env.strip():
        try:
            n = int(env)
        except ValueError:
            raise InvalidInputError(ENV, env, "an integer >= 1 (the lockstep kernel's threads)") from None
        out = check_threads(n, argument=ENV)
        assert out is not None
        return out
    return max(1, min(_cores(), _pool()))


def check_threads(threads: Any, argument: str = "threads", pool: bool = True) -> int | None:
    """``threads`` checked: ``None`` gives :func:`default_threads`; else an integer in ``[1, pool]``.

    Parameters
    ----------
    threads : int or None
        The number asked for.
    argument : str
        The name the error gives.
    pool : bool
        ``False``: only check that ``threads`` is ``None`` or an integer ``>= 1`` and return it as
        it is (numba is not imported; for callers that may not run the kernel).

    Returns
    -------
    int or None
        The number of threads (``None`` only with ``pool=False``).

    Raises
    ------
    OutOfRangeError
        Not an integer, below 1, or above numba's pool (``numba.config.NUMBA_NUM_THREADS``, by
        default the machine's cores; set ``NUMBA_NUM_THREADS`` before numba is imported for more).
    """
    if threads is None:
        return default_threads() if pool else None
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise OutOfRangeError(argument, threads, "an integer >= 1, or None (the cores this process may use)")
    if not pool:
        return threads
    top = _pool()
    if threads > top:
        raise OutOfRangeError(
            argument, threads, f"at most {top}",
            "numba's thread pool (NUMBA_NUM_THREADS, by default the machine's cores) has that many threads",
        )
    return threads


def threading_layer() -> str | None:
    """The threading layer numba picked (``"tbb"``, ``"omp"``, ``"workqueue"``); ``None`` before a launch.

    Returns
    -------
    str or None
    """
    return _LAYER[0] if _LAYER else None


def launch(fn: Any, *args: Any) -> Any:
    """``fn(*args)``, a parallel numba function, serialised where numba's threading layer is not thread-safe.

    Parameters
    ----------
    fn : callable
        A ``numba.njit(parallel=True)`` function.
    *args
        Its arguments.

    Returns
    -------
    Any
        What ``fn`` returns.
    """
    if _LAYER and _LAYER[0] != "workqueue":
        return fn(*args)
    with _LOCK:
        out = fn(*args)
        if not _LAYER:
            import numba

            _LAYER.append(str(numba.threading_layer()))
        return out


@contextmanager
def using(threads: int) -> Iterator[None]:
    """The numba thread count of this thread set to ``threads`` inside the block, restored after it.

    Parameters
    ----------
    threads : int
        Checked by :func:`check_threads` beforehand.
    """
    import numba

    prev = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(prev)

r"""Fixed-structure QPs solved in place: the control-loop path of the shield.

A :class:`QPKernel` holds the data of one QP structure (``k`` variables, ``r`` rows)
in preallocated, writable numpy arrays ``P, q, G, h, lb, ub`` (``±inf`` where a bound is
absent). The caller writes the numbers that change, calls :meth:`QPKernel.solve`, and
reads a :class:`KernelResult`; nothing is validated or rebuilt per call. This is how
:class:`hcbf_qp.shield.Shield` reaches a few microseconds per control step.

* :class:`ConicKernel` (``casadi_daqp``, ``casadi_qpoases``): the arrays *are* the input
  buffers of the backend's CasADi conic, bound once with ``Function.buffer()``; a solve is
  one trigger (about 1.1 us for 2 variables and 1 row).
* :class:`ProblemKernel` (every other backend): the arrays are copied into a validated
  :class:`~hcbf_qp.qp.QPProblem` and solved with :meth:`Backend.solve`; persistent
  backends (``daqp_native``, ``osqp_native``) keep their workspace across calls.

The kernel reports the backend's status; checking the returned ``x`` against the rows
(and downgrading a claimed optimum that violates them) is the caller's job, done by the
shield with the rows it wrote.
"""

from __future__ import annotations

import sys
import time
from typing import NamedTuple

import numpy as np

from ..qp import QPProblem, Status
from .base import DISCARD, Backend, exception_message

__all__ = ["ConicKernel", "KernelResult", "ProblemKernel", "QPKernel", "make_kernel"]

_perf = time.perf_counter
_OPTIMAL = Status.OPTIMAL
_INF = float("inf")


class KernelResult(NamedTuple):
    """Outcome of :meth:`QPKernel.solve`.

    Attributes
    ----------
    status : Status
        The backend's verdict mapped onto our enum.
    x : list of float or None
        The solution when ``status.has_x`` (a fresh list), else None.
    message : str
        The backend's message (native status).
    solve_time : float
        Seconds spent in the backend.
    """

    status: Status
    x: list[float] | None
    message: str
    solve_time: float


class QPKernel:
    """Preallocated data of one QP structure and a backend that solves it in place.

    Attributes
    ----------
    backend : Backend
    k, r : int
        Variables and rows.
    P : ndarray, shape (k, k)
        Symmetric positive (semi)definite; write both triangles.
    q : ndarray, shape (k,)
    G : ndarray, shape (r, k)
    h : ndarray, shape (r,)
    lb, ub : ndarray, shape (k,)
        ``-inf`` / ``+inf`` where absent.
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def __init__(self, backend: Backend, k: int, r: int) -> None:
        self.backend = backend
        self.k = k
        self.r = r

    def solve(self) -> KernelResult:
        """Solve the QP held in the arrays."""
        return KernelResult(*self.solve_raw())

    def solve_raw(self) -> tuple[Status, list[float] | None, str, float]:  # pragma: no cover - abstract
        """:meth:`solve` as a plain tuple ``(status, x, message, solve_time)`` (the shield's path)."""
        raise NotImplementedError

    def problem(self, row_names: tuple[str, ...] = (), var_names: tuple[str, ...] = ()) -> QPProblem:
        """A validated :class:`QPProblem` with the current numbers (for inspection and diagnosis).

        Parameters
        ----------
        row_names : sequence of str, optional
            One distinct name per row (default ``row0, row1, ...``).
        var_names : sequence of str, optional
            One distinct name per variable (default ``x0, x1, ...``).

        Returns
        -------
        QPProblem
            On copies of the arrays; the bounds are passed as they are (``±inf`` where absent).

        Raises
        ------
        InvalidInputError
            The numbers written are not a valid QP (see :class:`QPProblem`), or bad names.
        """
        return QPProblem(
            np.array(self.P),
            np.array(self.q),
            np.array(self.G) if self.r else None,
            np.array(self.h) if self.r else None,
            np.array(self.lb),
            np.array(self.ub),
            row_names=row_names,
            var_names=var_names,
        )


class ProblemKernel(QPKernel):
    """Any backend: the arrays are copied into a :class:`QPProblem` at each solve.

    Parameters
    ----------
    backend : Backend
        The backend that solves the QP; persistent ones keep their workspace across calls.
    k : int
        Number of variables, ``>= 1``.
    r : int
        Number of rows of ``G``, ``>= 0``.

    Notes
    -----
    The arrays start as zeros, with ``lb = -inf`` and ``ub = +inf``. Nothing is validated per
    solve: the caller writes a symmetric positive (semi)definite ``P``, finite numbers and
    ``lb <= ub``.
    """

    def __init__(self, backend: Backend, k: int, r: int) -> None:
        super().__init__(backend, k, r)
        self.P = np.zeros((k, k))
        self.q = np.zeros(k)
        self.G = np.zeros((r, k))
        self.h = np.zeros(r)
        self.lb = np.full(k, -np.inf)
        self.ub = np.full(k, np.inf)

    def solve_raw(self) -> tuple[Status, list[float] | None, str, float]:
        """Build the problem (trusted: the caller wrote valid data) and call the backend.

        Persistent backends keep their own workspace across calls. Bounds whose entries
        are all infinite are left out. The backend prepares the problem and checks its
        failure verdicts as in :meth:`Backend.solve`, but an ``OPTIMAL`` is not certified (nor
        polished) here: the caller certifies ``x`` with the rows it wrote (the shield does).
        """
        t0 = _perf()
        try:
            lb, ub = self.lb, self.ub
            lbs, ubs = lb.tolist(), ub.tolist()
            problem = QPProblem._trusted(
                self.P, self.q, self.G if self.r else None, self.h if self.r else None,
                lb if any(v > -_INF for v in lbs) else None, ub if any(v < _INF for v in ubs) else None,
            )
        except Exception as exc:  # pragma: no cover - data the caller wrote is not a valid QP
            return Status.NUMERICAL_ERROR, None, exception_message(exc), _perf() - t0
        sol = self.backend._run(problem, None, False)  # the shield certifies x with its own rows
        x = sol.x.tolist() if sol.x is not None and sol.status.has_x else None
        return sol.status, x, sol.message, sol.solve_time


class ConicKernel(QPKernel):
    """A CasADi conic backend whose input buffers are the kernel's arrays.

    Parameters
    ----------
    backend : Backend
        A CasADi conic backend (``casadi_daqp``, ``casadi_qpoases``); its plugin and
        options build the conic Function bound here.
    k : int
        Number of variables, ``>= 1``.
    r : int
        Number of rows of ``G``, ``>= 0``.

    Notes
    -----
    ``P``, ``q``, ``G``, ``h``, ``lb``, ``ub`` are views of the conic's bound input buffers
    (``G`` a transposed view of CasADi's column-major ``A``); ``lb = -inf`` and ``ub = +inf``
    initially. A solve is one trigger; a success is reported ``OPTIMAL`` without a check, so
    the caller checks ``x`` (as :class:`~hcbf_qp.shield.Shield` does).
    """

    def __init__(self, backend: Backend, k: int, r: int) -> None:
        super().__init__(backend, k, r)
        from .casadi_conic import _Workspace

        ws = _Workspace(backend.plugin, k, r, backend.options, backend.quiet_setup)  # type: ignore[attr-defined]
        self._ws = ws
        self.P = ws.h.reshape(k, k)  # symmetric: row- and column-major agree
        self.q = ws.g
        self.G = ws.a.reshape(k, r).T  # CasADi stores A column-major: a writable (r, k) view
        self.h = ws.uba
        self.lb = ws.lbx
        self.ub = ws.ubx
        self.lb[:] = -np.inf
        self.ub[:] = np.inf
        self._trigger = ws.trigger
        self._x = ws.x
        self._quiet = bool(getattr(backend, "quiet_calls", False))

    def solve_raw(self) -> tuple[Status, list[float] | None, str, float]:
        """One trigger of the bound conic; a failure maps CasADi's statistics onto Status."""
        t0 = _perf()
        try:
            if self._quiet:
                saved = sys.stdout
                sys.stdout = DISCARD  # type: ignore[assignment]
                try:
                    self._trigger()
                finally:
                    sys.stdout = saved
            else:
                self._trigger()
        except RuntimeError:  # error_on_fail: the solver did not succeed
            t1 = _perf()
            try:
                native, status = self.backend._native(self._ws)  # type: ignore[attr-defined]
            except Exception as exc:  # pragma: no cover - statistics unreadable
                return Status.SOLVER_ERROR, None, exception_message(exc), t1 - t0
            if status.has_x:
                status = Status.SOLVER_ERROR  # a failure flagged by CasADi is not an optimum
            return status, None, str(native), t1 - t0
        except Exception as exc:  # pragma: no cover - anything else the plugin may raise
            return Status.SOLVER_ERROR, None, exception_message(exc), _perf() - t0
        t1 = _perf()
        return _OPTIMAL, self._x.tolist(), "success", t1 - t0


def make_kernel(backend: Backend, k: int, r: int) -> QPKernel:
    """The fastest kernel for ``backend`` and the structure ``(k, r)``.

    Parameters
    ----------
    backend : Backend
        The backend that solves the QP.
    k : int
        Number of variables, ``>= 1``.
    r : int
        Number of rows of ``G``, ``>= 0``.

    Returns
    -------
    QPKernel
        A :class:`ConicKernel` for a CasADi conic backend, else a :class:`ProblemKernel`.
    """
    from .casadi_conic import _CasadiConicBackend

    if isinstance(backend, _CasadiConicBackend):
        return ConicKernel(backend, k, r)
    return ProblemKernel(backend, k, r)

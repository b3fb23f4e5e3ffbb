r"""Fixed-structure QPs solved in place: the control-loop path of the shield.

A :class:`QPKernel` holds the data of one QP structure (``k`` variables, ``r`` rows)
in preallocated, writable numpy arrays ``P, q, G, h, lb, ub`` (``±inf`` where a bound is
absent). The caller writes the numbers that change, calls :meth:`QPKernel.solve`, and
reads a :class:`KernelResult`; nothing is validated or rebuilt per call. This is how
:class:`hcbf_qp.shield.Shield` reaches a few microseconds per control step.

* :class:`ConicKernel` (``casadi_daqp``, ``casadi_qpoases``): the arrays *are* the input
  buffers of the backend's CasADi conic, bound once with ``Function.buffer()``; a solve is
  one trigger (about 1.1 us for 2 variables and 1 row).
* :class:`DaqpKernel` (``daqp_native``) and :class:`OsqpKernel` (``osqp_native``): the arrays
  are written straight into a persistent solver workspace of the fixed structure (DAQP's
  ``Model.update``, OSQP's compiled ``update_data_vec``/``update_data_mat``), with no
  :class:`~hcbf_qp.qp.QPProblem` built per call; a solve the solver does not report optimal is
  solved again through :class:`ProblemKernel` (the backend's own ``prepare`` and failure
  verdicts: infeasibility confirmed by its LP, statuses mapped as before), so that only the
  optimal answers take the short route, and the caller certifies every one of them.
  A shield whose row sources :mod:`hcbf_qp.fused_rows` can compile takes
  :class:`hcbf_qp.fused_native.FusedNativeQP` on its fast path instead (its rows computed into
  the solver's own buffers); these kernels are its general path.
* :class:`ProblemKernel` (every other backend): the arrays are copied into a validated
  :class:`~hcbf_qp.qp.QPProblem` and solved with :meth:`Backend.solve`; persistent
  backends keep their workspace across calls.

The kernel reports the backend's status; checking the returned ``x`` against the rows
(and downgrading a claimed optimum that violates them) is the caller's job, done by the
shield with the rows it wrote.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, NamedTuple

import numpy as np

from ..qp import QPProblem, Status
from .base import DISCARD, Backend, exception_message
from .prepare import _pow2

__all__ = ["ConicKernel", "DaqpKernel", "KernelResult", "OsqpKernel", "ProblemKernel", "QPKernel",
           "make_kernel"]

_perf = time.perf_counter
_OPTIMAL = Status.OPTIMAL
_INF = float("inf")
_isfinite = math.isfinite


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
        self._lam_a = ws.lam_a[:r]
        self._lam_x = ws.lam_x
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

    @property
    def z_rows(self) -> list[float]:
        """Multipliers of the rows at the last answer (CasADi's ``lam_a``, the certificate's sign)."""
        return self._lam_a.tolist()

    @property
    def z_box(self) -> list[float]:
        """Multipliers of the bounds at the last answer (CasADi's ``lam_x``)."""
        return self._lam_x.tolist()


class _DirectKernel(QPKernel):
    """A persistent native workspace written from the kernel's arrays (module notes).

    A :class:`ProblemKernel` on the same arrays solves what the short route does not finish.
    """

    def __init__(self, backend: Backend, k: int, r: int) -> None:
        super().__init__(backend, k, r)
        slow = ProblemKernel(backend, k, r)
        self._slow = slow
        self.P, self.q, self.G, self.h, self.lb, self.ub = slow.P, slow.q, slow.G, slow.h, slow.lb, slow.ub
        self._ws: Any = None
        self._P_bytes = b""
        self.direct_solves = 0
        """Solves finished on the short route."""
        self.slow_solves = 0
        """Solves handed to :class:`ProblemKernel` (the workspace refused the data, or the solver
        did not report an optimum)."""
        self.z_rows: list[float] | None = None
        """Multipliers of the rows at the last short-route answer (None after a slow one); the
        shield's one-row certificate starts from them (and recovers its own if they fail)."""
        self.z_box: list[float] | None = None
        """Multipliers of the bounds at the last short-route answer (DAQP's; None otherwise)."""

    def _problem(self) -> QPProblem:
        lb, ub = self.lb, self.ub
        has_lb = any(v > -_INF for v in lb.tolist())
        has_ub = any(v < _INF for v in ub.tolist())
        return QPProblem._trusted(
            self.P, self.q, self.G if self.r else None, self.h if self.r else None,
            lb if has_lb else None, ub if has_ub else None,
        )

    def _slow_solve(self, t0: float) -> tuple[Status, list[float] | None, str, float]:
        self._ws = None  # set up afresh next time
        self.slow_solves += 1
        res = self._slow.solve_raw()
        return res[0], res[1], res[2], res[3] + (_perf() - t0)

    def _finish(self, x: Any, message: str, t0: float) -> tuple[Status, list[float] | None, str, float]:
        xl: list[float] = x.tolist()
        if not _isfinite(sum(xl)):
            return self._slow_solve(t0)
        self.direct_solves += 1
        return _OPTIMAL, xl, message, _perf() - t0


class DaqpKernel(_DirectKernel):
    """``daqp_native``: a ``daqp.Model`` of the structure ``(k, r)`` updated in place.

    Parameters
    ----------
    backend : Backend
        A :class:`~hcbf_qp.solvers.daqp_native.DaqpNativeBackend`.
    k : int
        Number of variables, ``>= 1``.
    r : int
        Number of rows of ``G``, ``>= 0``.

    Notes
    -----
    The arrays are laid out as DAQP takes them: ``ub`` and ``h`` are views of one upper-bound
    vector (``k`` simple bounds, then the rows), ``lb`` of the lower one (``-inf`` below the rows);
    DAQP reads ``+/-inf`` as no bound. The model is set up at the first solve (the arrays hold
    the problem then) and updated in place after; DAQP starts from the previous active set. Exit
    flags 1 and 2 with a finite ``x`` are returned ``OPTIMAL`` (for the caller to certify), the
    row multipliers in :attr:`z_rows`; any other outcome is solved again through
    :class:`ProblemKernel` and its status returned.
    """

    def __init__(self, backend: Backend, k: int, r: int) -> None:
        super().__init__(backend, k, r)
        self._bu = np.full(k + r, _INF)
        self._bl = np.full(k + r, -_INF)
        self._sense = np.zeros(k + r, dtype=np.intc)
        self.ub = self._bu[:k]
        self.h = self._bu[k:]
        self.lb = self._bl[:k]
        slow = self._slow
        slow.ub, slow.h, slow.lb = self.ub, self.h, self.lb

    def solve_raw(self) -> tuple[Status, list[float] | None, str, float]:
        """Hand the arrays to the model and solve; the slow route for anything but an optimum."""
        t0 = _perf()
        model = self._ws
        try:
            if model is None:
                import daqp

                model = daqp.Model()
                opts = self.backend.options
                if opts:
                    model.settings = dict(opts)
                self._P_bytes = self.P.tobytes()
                flag = int(model.setup(self.P.copy(), self.q, self.G, self._bu, self._bl, self._sense)[0])
                self._ws = model
            else:
                H = None
                pb = self.P.tobytes()
                if pb != self._P_bytes:
                    H = self.P.copy()
                    self._P_bytes = pb
                flag = int(model.update(H=H, f=self.q, A=self.G if self.r else None, bupper=self._bu,
                                        blower=self._bl))
            if flag < 0:
                self.z_rows = self.z_box = None
                return self._slow_solve(t0)
            x, _, exitflag, info = model.solve()
        except Exception:  # the slow route reports it (a backend failure never escapes)
            self.z_rows = self.z_box = None
            return self._slow_solve(t0)
        if exitflag != 1 and exitflag != 2:
            self.z_rows = self.z_box = None
            return self._slow_solve(t0)
        lam = info["lam"]
        self.z_rows = lam[self.k :].tolist() if lam is not None else None
        self.z_box = lam[: self.k].tolist() if lam is not None else None
        return self._finish(x, f"exit flag {exitflag}", t0)


class OsqpKernel(_DirectKernel):
    """``osqp_native``: an OSQP workspace of the structure ``(k, r, bounds)`` updated in place.

    Parameters
    ----------
    backend : Backend
        An :class:`~hcbf_qp.solvers.osqp_native.OsqpNativeBackend`.
    k : int
        Number of variables, ``>= 1``.
    r : int
        Number of rows of ``G``, ``>= 0``.

    Notes
    -----
    Set up at the first solve; which bounds are finite fixes the structure (a change sets it up
    again). The objective is scaled by the power of two of
    :func:`~hcbf_qp.solvers.prepare.prepare` (OSQP stalls on an l1 slack's ``q = 1e4`` beside
    ``P = 2`` otherwise); the minimiser does not change. Status ``solved`` with a finite ``x``
    is returned ``OPTIMAL`` (for the caller to certify); any other outcome is solved again
    through :class:`ProblemKernel` and its status returned. OSQP's compiled solver object is
    used when the installed osqp has it (``OsqpNativeBackend(fast_path=...)``), else the
    public ``update``.
    """

    def solve_raw(self) -> tuple[Status, list[float] | None, str, float]:
        """Write the arrays into the workspace, solve; the slow route for anything but an optimum.

        Per call: which bounds are finite (the structure) and the objective's scale from ``max|q|``
        (``max|P|`` is kept until ``P`` changes); ``q`` and ``P`` reach OSQP only when they (or the
        scale) changed, the rows and bounds every call, through views made at setup. A new
        structure sets OSQP up again; a new scale only rewrites ``q`` and ``P``'s values.
        """
        t0 = _perf()
        ws = self._ws
        saved = sys.stdout
        sys.stdout = DISCARD  # type: ignore[assignment]  # OSQP's polishing note
        try:
            lbs, ubs = self.lb.tolist(), self.ub.tolist()
            bounds = any(v > -_INF for v in lbs) or any(v < _INF for v in ubs)
            pb = self.P.tobytes()
            if pb != self._P_bytes or ws is None:
                Pl = self.P.tolist()
                self._mp = max(abs(v) for row in Pl for v in row)
            mp = self._mp
            ql = self.q.tolist()
            mq = max(abs(v) for v in ql) if ql else 0.0
            sigma = _pow2(mp if mp > mq else mq)
            if sigma < 1.0 and mp > 0.0:  # as prepare: never push P towards underflow
                sigma = max(sigma, math.ldexp(1.0, -30 - math.frexp(mp)[1]))
            if ws is None or ws.key[3] != bounds:
                from .osqp_native import _Workspace

                ws = None
                self._ws = None
                prob = self._problem()
                if sigma != 1.0:
                    prob = QPProblem._trusted(prob.P * sigma, prob.q * sigma, prob.G, prob.h, prob.lb,
                                              prob.ub)
                ws = _Workspace(prob, self.backend.options, bool(getattr(self.backend, "fast_path", True)))
                self._ws = ws
                self._sigma = sigma
                self._P_bytes = pb
                self._q_list = ql
                r = self.r
                self._views = (ws.u[:r], ws.Ax_view[:, :r], ws.l[r:], ws.u[r:])
            else:
                u_rows, ax_rows, l_box, u_box = self._views
                inf = ws.inf
                if self.r:
                    np.minimum(self.h, inf, out=u_rows)
                    ax_rows[...] = self.G.T
                if bounds:
                    np.maximum(self.lb, -inf, out=l_box)
                    np.minimum(self.ub, inf, out=u_box)
                # a new objective scale (a soft row's penalty moves with its row's scale, issue 12)
                # rescales q and P in place: a set-up costs ~0.5 ms, an update ~2 us
                rescale = sigma != self._sigma
                self._sigma = sigma
                q = None
                if ql != self._q_list or rescale:
                    self._q_list = ql
                    if sigma == 1.0:
                        ws.q[:] = ql
                    else:
                        np.multiply(self.q, sigma, out=ws.q)
                    q = ws.q
                Px = None
                if pb != self._P_bytes or rescale:
                    ws.Px[:] = self.P[ws.P_rows, ws.P_cols] * sigma
                    Px = ws.Px
                    self._P_bytes = pb
                raw = ws.raw
                if raw is not None:
                    Ax = ws.Ax if self.r else None
                    if (raw.update_data_vec(q=q, l=ws.l if bounds else None, u=ws.u)
                            or raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)):
                        raise RuntimeError("OSQP refused the data")  # the slow route reports it
                else:
                    kwargs: dict[str, Any] = {"l": ws.l, "u": ws.u}
                    if q is not None:
                        kwargs["q"] = q
                    if Px is not None:
                        kwargs["Px"] = Px
                    if self.r:
                        kwargs["Ax"] = ws.Ax
                    ws.solver.update(**kwargs)
            status_val, _, _, x, y = ws.run()
        except Exception:  # the slow route reports it (a backend failure never escapes)
            self.z_rows = None
            return self._slow_solve(t0)
        finally:
            sys.stdout = saved
        if status_val != self._solved:
            self.z_rows = None
            return self._slow_solve(t0)
        # OSQP's y of a row l <= G x <= u is >= 0 at its upper side: the certificate's sign;
        # divided by the objective's scale, the multiplier of the kernel's own problem
        r = self.r
        if r:
            s = self._sigma
            self.z_rows = (y[:r] if s == 1.0 else y[:r] / s).tolist()
        else:
            self.z_rows = None
        return self._finish(x, "OSQP_SOLVED", t0)

    _mp = 0.0
    _q_list: list[float] | None = None
    _views: tuple[Any, ...] = ()
    _sigma = 1.0

    @property
    def _solved(self) -> int:
        v = self.__dict__.get("_solved_val")
        if v is None:
            from .osqp_ import osqp_status_names

            names = osqp_status_names()
            v = next(code for code, name in names.items() if name == "OSQP_SOLVED")
            self.__dict__["_solved_val"] = v
        return int(v)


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
        A :class:`ConicKernel` for a CasADi conic backend, :class:`DaqpKernel` for
        ``daqp_native``, :class:`OsqpKernel` for ``osqp_native``, else a :class:`ProblemKernel`.
    """
    from .casadi_conic import _CasadiConicBackend
    from .daqp_native import DaqpNativeBackend
    from .osqp_native import OsqpNativeBackend

    if isinstance(backend, _CasadiConicBackend):
        return ConicKernel(backend, k, r)
    if type(backend) is DaqpNativeBackend:
        return DaqpKernel(backend, k, r)
    if type(backend) is OsqpNativeBackend:
        return OsqpKernel(backend, k, r)
    return ProblemKernel(backend, k, r)

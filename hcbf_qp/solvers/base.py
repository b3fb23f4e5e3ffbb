r"""The contract every QP backend fulfils, and the one place where its answers are judged.

A backend is a class with four class attributes (:attr:`Backend.name`,
:attr:`Backend.tolerance`, :attr:`Backend.persistent`, :attr:`Backend.description`), a
``STATUS_MAP`` from its native status onto :class:`~hcbf_qp.qp.Status`, and one method,
:meth:`Backend._solve`, that calls the solver on a prepared problem. The public
:meth:`Backend.solve` is the same for every backend:

1. check the problem and the warm start (typed errors, before any work);
2. :func:`~hcbf_qp.solvers.prepare.prepare` it: rows with ``h = +inf`` and far rows
   dropped, rows and objective normalised by powers of two;
3. ``_solve`` the prepared problem (the backend's own code, returning the raw answer
   through :func:`result`); when far rows were dropped and the answer violates one,
   solve again with every finite row;
4. :func:`finish`: map the multipliers back to the original problem, and judge the verdict.

The rules of :func:`finish` (tested for every backend):

* a backend never raises for a solver-side failure: it returns a
  :class:`~hcbf_qp.qp.QPSolution` with ``found=False`` and the mapped status (an
  exception inside the solver becomes ``SOLVER_ERROR`` with the message; NaN or inf in
  ``x`` becomes ``NUMERICAL_ERROR`` with ``x=None``);
* it raises only for invalid input (typed errors of :mod:`hcbf_qp.errors`) and for a
  problem outside its class (:class:`~hcbf_qp.errors.UnsupportedProblemError`);
* ``x`` is returned only with a status that carries one (:attr:`Status.has_x`), and is
  always finite;
* an answer of an interior-point backend is first *polished*
  (:func:`~hcbf_qp.solvers.verdict.polish`: the KKT system solved on the guessed active
  set), kept when its certificate residuals are smaller (PIQP was 3.8e-6 off on a
  5-variable problem with a weakly active bound, and passed the certificate at ten times
  its tolerance); any other backend's answer is polished only when it fails the
  certificate (DAQP's multipliers on a semidefinite ``P`` carry its proximal
  regularisation, ~1e-6), and kept if it then passes;
* ``OPTIMAL`` stays ``OPTIMAL`` only when the certificate
  (:func:`hcbf_qp.certificate.certify`: primal feasibility, stationarity, dual sign and
  complementarity, each relative to the problem's own scale) accepts the answer at ten
  times the backend's stated tolerance; otherwise it becomes ``OPTIMAL_INACCURATE`` and the
  message gives the certificate's reason (``INFEASIBLE`` when a zero row ``0 x <= h < 0``
  is violated). A polished ``OPTIMAL_INACCURATE`` that the certificate accepts becomes
  ``OPTIMAL``;
* ``INFEASIBLE`` is checked with a phase-one LP and ``DUAL_INFEASIBLE`` with ``P``'s
  definiteness and an LP over its null space (:mod:`~hcbf_qp.solvers.verdict`); a refuted
  verdict becomes ``NUMERICAL_ERROR`` with the reason in the message and
  ``extras["refuted"]`` naming the false verdict;
* ``MAX_ITER``, ``NUMERICAL_ERROR`` and ``SOLVER_ERROR`` (no verdict), and a claimed optimum that is not even
  primal feasible, become ``INFEASIBLE`` (``DUAL_INFEASIBLE``) when the same LPs prove it,
  with ``extras["confirmed"]`` and the proof in the message (DAQP reports inconsistent
  equalities as exit flag -6, ProxQP runs to its iteration limit on some infeasible and
  unbounded problems, qpsolvers' DAQP and HiGHS returned an ``x`` for inconsistent
  equalities).
"""

from __future__ import annotations

import abc
import contextlib
import math
import os
import sys
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import numpy as np

from ..certificate import Certificate, _certify_lists
from ..errors import InvalidInputError, ShapeError, UnknownNameError, UnsupportedProblemError
from ..qp import _HAS_X, QPProblem, QPSolution, Status
from .prepare import Prepared, prepare
from .verdict import confirm_infeasible, confirm_unbounded, polish, refute_infeasible, refute_unbounded

__all__ = [
    "DISCARD", "KINDS", "Backend", "failure", "finish", "quiet_stdout", "result",
]

KINDS: tuple[str, ...] = ("exact", "active-set", "interior-point", "augmented-Lagrangian", "ADMM")
"""Algorithm families of the backends."""

_POLISHED_KINDS = frozenset({"interior-point"})
"""Kinds whose every answer is polished before the certificate (others: only to rescue one
the certificate refuses)."""

_UNDECIDED = frozenset({Status.MAX_ITER, Status.NUMERICAL_ERROR, Status.SOLVER_ERROR})
"""Failures without a verdict: checked for a proven infeasibility or unboundedness."""

_isfinite = math.isfinite
_F64 = np.dtype(np.float64)


class Backend(abc.ABC):
    """Abstract QP backend: ``solve(problem, *, warm_start=None) -> QPSolution``.

    Parameters
    ----------
    **options
        Backend settings, merged over the backend's ``DEFAULT_OPTIONS``. Names are
        checked against :meth:`option_names` (a misspelled key raises
        :class:`~hcbf_qp.errors.UnknownNameError` instead of being ignored);
        :func:`~hcbf_qp.solvers.get_backend` also checks the values, by one solve of a
        one-variable problem when any option is given (a value the solver refuses raises
        :class:`~hcbf_qp.errors.InvalidInputError` there, not at the first step).
    """

    name: ClassVar[str]
    """Registry name of the backend."""
    tolerance: ClassVar[float]
    """Stated accuracy of ``x``: max abs error against the exact answer, verified by the
    tests on every reference problem and on the battery of ``tests/test_qp_battery.py``."""
    persistent: ClassVar[bool] = False
    """Whether the backend keeps a solver workspace between calls."""
    description: ClassVar[str]
    """One line: algorithm and when to use it."""
    kind: ClassVar[str]
    """One of :data:`KINDS`."""
    requires_definite: ClassVar[bool] = False
    """Whether ``P`` must be positive definite (otherwise PSD is enough)."""
    supports_equalities: ClassVar[bool] = True
    """Whether ``A x = b`` rows are accepted (all but the closed form)."""
    screen_far_rows: ClassVar[bool] = False
    """Whether far rows are dropped before the solve (:mod:`~hcbf_qp.solvers.prepare`): for
    interior-point backends, which struggle with them; the others keep them (a persistent
    workspace would be set up again each time the set of far rows changed)."""
    STATUS_MAP: ClassVar[Mapping[Any, Status]] = {}
    """Native status (name or code) -> :class:`~hcbf_qp.qp.Status`."""
    DEFAULT_OPTIONS: ClassVar[Mapping[str, Any]] = {}
    """Settings passed to the solver unless overridden."""

    def __init__(self, **options: Any) -> None:
        known = self.option_names()
        if known is not None:
            for key in options:
                if key not in known:
                    raise UnknownNameError(
                        "options", key, f"a {self.name} setting: one of " + ", ".join(sorted(known))
                    )
        self.options: dict[str, Any] = {**self.DEFAULT_OPTIONS, **options}

    def _probe_options(self, options: Mapping[str, Any]) -> None:
        """Solve ``min x^2 - 2x, x <= 0.5`` once; a SOLVER_ERROR means the options are bad.

        Called by :func:`~hcbf_qp.solvers.get_backend` (the way backends are built) when
        options were given; the workspace of a persistent backend is dropped afterwards.
        """
        if not options:
            return
        probe = QPProblem([[2.0]], [-2.0], [[1.0]], [0.5], lb=[-1.0], ub=[1.0])
        sol = self.solve(probe)
        reset = getattr(self, "reset", None)
        if callable(reset):
            reset()
        if sol.status is Status.SOLVER_ERROR:
            raise InvalidInputError(
                "options", dict(options), f"settings {self.name!r} accepts",
                f"the solver refused them: {sol.message[:300]}",
            )

    @classmethod
    def option_names(cls) -> frozenset[str] | None:
        """Accepted option names (``None``: no check is possible)."""
        return frozenset(cls.DEFAULT_OPTIONS)

    # -- problem class -------------------------------------------------------------

    def check(self, problem: QPProblem) -> None:
        """Raise unless ``problem`` is a :class:`QPProblem` this backend handles.

        Parameters
        ----------
        problem : QPProblem
            The problem to check.

        Raises
        ------
        ShapeError
            ``problem`` is not a :class:`QPProblem`.
        UnsupportedProblemError
            The problem is outside the backend's class (e.g. ``P`` singular for a
            backend that needs it definite).
        """
        if type(problem) is not QPProblem and not isinstance(problem, QPProblem):
            raise ShapeError("problem", problem, "a hcbf_qp.qp.QPProblem")
        if self.requires_definite and not _is_definite(problem):
            raise UnsupportedProblemError(
                "problem", problem, f"P positive definite for backend {self.name!r}",
                "P is only semidefinite; use a backend that accepts semidefinite P "
                "(osqp, clarabel, piqp, proxqp, daqp_native)",
            )
        if problem._me and not self.supports_equalities:
            raise UnsupportedProblemError(
                "problem", problem, f"no equality rows for backend {self.name!r}",
                f"{problem._me} equality row(s); use any other backend",
            )

    def supports(self, problem: QPProblem) -> bool:
        """Whether :meth:`solve` accepts ``problem`` (see :meth:`check`).

        Parameters
        ----------
        problem : QPProblem
            The problem to check.

        Returns
        -------
        bool
            False when :meth:`check` raises :class:`~hcbf_qp.errors.UnsupportedProblemError`.

        Raises
        ------
        ShapeError
            ``problem`` is not a :class:`QPProblem` (that is an error, not a "no").
        """
        try:
            self.check(problem)
        except UnsupportedProblemError:
            return False
        return True

    def solve(self, problem: QPProblem, *, warm_start: Any = None) -> QPSolution:
        """Solve ``problem`` (prepared, solved, judged: see the module notes).

        Parameters
        ----------
        problem : QPProblem
            The problem.
        warm_start : array_like, shape (k,), optional
            Primal guess. Ignored by backends that cannot use one (said in their docs).

        Returns
        -------
        QPSolution
            Never raises for a solver-side failure: see the status.

        Raises
        ------
        ShapeError
            ``problem`` is not a :class:`QPProblem`, or a bad ``warm_start``.
        UnsupportedProblemError
            The problem is outside the backend's class.
        """
        self.check(problem)
        return self._run(problem, warm_start_vector(problem, warm_start), True, checked=True)

    def _run(
        self, problem: QPProblem, x0: np.ndarray | None, certify: bool, checked: bool = False
    ) -> QPSolution:
        """:meth:`solve` after the warm start is validated; ``certify`` as in :func:`finish`."""
        if not checked:
            self.check(problem)
        prep = prepare(problem, screen=self.screen_far_rows)
        raw = self._solve(prep.problem, x0)
        if prep.far is not None and not (
            raw.status is Status.INFEASIBLE or (raw.found and raw.x is not None and prep.far_rows_hold(raw.x))
        ):
            first = raw
            prep = prepare(problem, screen=False)
            raw = self._solve(prep.problem, x0)
            raw.setup_time += first.setup_time
            raw.solve_time += first.solve_time
            raw.extras["far_rows_rechecked"] = True
        return finish(self, problem, raw, prep, polishing=certify, certify=certify)

    def polish_wanted(self, raw: QPSolution) -> bool:
        """Whether ``raw`` is polished before the certificate (interior-point backends).

        Parameters
        ----------
        raw : QPSolution
            The backend's raw answer.

        Returns
        -------
        bool
            Other backends' answers are polished only when the certificate refuses them.
        """
        return self.kind in _POLISHED_KINDS

    @abc.abstractmethod
    def _solve(self, problem: QPProblem, x0: np.ndarray | None) -> QPSolution:
        """Call the solver on the prepared ``problem``; return :func:`result` or :func:`failure`.

        Parameters
        ----------
        problem : QPProblem
            The prepared problem (finite rows only, normalised).
        x0 : ndarray or None
            The validated warm start.
        """

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, tolerance={self.tolerance:g})"


def _is_definite(problem: QPProblem) -> bool:
    """Whether ``P`` is positive definite (pivots > 1e-12 max(1, max|P|))."""
    P = problem.P
    k = problem.k
    if k == 1:
        a = P[0, 0].item()
        return a > 1e-12 * max(1.0, abs(a))
    if k == 2:
        (a, b), (_, c) = P.tolist()
        scale = max(1.0, abs(a), abs(b), abs(c))
        return a > 1e-12 * scale and a * c - b * b > 1e-12 * scale * a
    cached = problem.__dict__.get("_definite")
    if cached is not None:
        return bool(cached)
    scale = max(1.0, float(np.abs(P).max()))
    try:
        L = np.linalg.cholesky(P)
        ok = bool(np.diag(L).min() ** 2 > 1e-12 * scale)
    except np.linalg.LinAlgError:
        ok = False
    problem.__dict__["_definite"] = ok
    return ok


def warm_start_vector(problem: QPProblem, warm_start: Any) -> np.ndarray | None:
    """Validate a warm start: ``None`` or a finite float64 vector of shape (k,) or (k, 1)."""
    if warm_start is None:
        return None
    k = problem.k
    try:
        arr = np.array(warm_start, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError("warm_start", warm_start, f"a real vector of shape ({k},)") from exc
    if arr.shape == (k, 1):
        arr = arr.reshape(-1)
    if arr.shape != (k,):
        raise ShapeError("warm_start", warm_start, f"a real vector of shape ({k},)", f"got shape {arr.shape}")
    if not np.isfinite(arr).all():
        from ..errors import NonFiniteInputError

        raise NonFiniteInputError("warm_start", warm_start, "finite real entries (no NaN or inf)")
    return arr


def _finite_or_none(v: Any) -> np.ndarray | None:
    if v is None:
        return None
    arr = v if type(v) is np.ndarray and v.dtype is _F64 else np.asarray(v, dtype=np.float64)
    arr = arr.reshape(-1)
    if arr.size and not all(map(_isfinite, arr.tolist())):
        return None
    return arr


def result(
    backend: Backend,
    problem: QPProblem,
    status: Status,
    x: Any,
    *,
    z: Any = None,
    z_box: Any = None,
    y: Any = None,
    iterations: int | None = None,
    setup_time: float = 0.0,
    solve_time: float = 0.0,
    message: str = "",
    extras: dict[str, Any] | None = None,
) -> QPSolution:
    """The raw answer of a backend's :meth:`Backend._solve` (judged later by :func:`finish`).

    ``x`` and the duals are kept as given (``x`` only with a status that carries one);
    ``found`` says whether an ``x`` came back.
    """
    keep = status in _HAS_X and x is not None
    return QPSolution(
        keep, x if keep else None, status, backend.name, None, z if keep else None, z_box if keep else None,
        iterations, setup_time, solve_time, None, message, {} if extras is None else extras,
        y if keep else None,
    )


def _join(message: str, more: str) -> str:
    return f"{message}; {more}" if message else more


def finish(
    backend: Backend,
    problem: QPProblem,
    raw: QPSolution,
    prep: Prepared | None = None,
    *,
    polishing: bool = True,
    certify: bool = True,
) -> QPSolution:
    """Judge a backend's raw answer to (the prepared form of) ``problem`` (module notes).

    Parameters
    ----------
    backend : Backend
        The backend that answered (its tolerance and kind are used).
    problem : QPProblem
        The caller's problem: every test is made on it.
    raw : QPSolution
        The backend's answer to ``prep.problem`` (from :func:`result` or :func:`failure`).
    prep : Prepared, optional
        How ``problem`` was prepared (default: unchanged).
    polishing : bool
        Polish answers (module notes); ``False`` judges the raw answer alone (for tests that
        inject answers).
    certify : bool
        Judge an ``OPTIMAL`` with the certificate; ``False`` only for a caller that certifies
        the answer itself with the same rows (the shield's kernel path, :mod:`.kernel`).

    Returns
    -------
    QPSolution
        ``x`` finite or None; multipliers of ``problem``; status judged.
    """
    if prep is None:
        prep = Prepared(problem, problem)
    name = backend.name
    status, message, extras = raw.status, raw.message, raw.extras
    it, st, so = raw.iterations, raw.setup_time, raw.solve_time
    if prep.changed:
        extras["prepared"] = prep.describe()
    if status not in _HAS_X:
        reason = None
        if status is Status.INFEASIBLE:
            reason = (_zero_row_conflict(problem) is None and refute_infeasible(problem)) or None
        elif status is Status.DUAL_INFEASIBLE:
            reason = refute_unbounded(problem)
        elif status in _UNDECIDED:
            proof = confirm_infeasible(problem)
            verdict = Status.INFEASIBLE
            if proof is None and not _is_definite(problem):
                proof, verdict = confirm_unbounded(problem), Status.DUAL_INFEASIBLE
            if proof:
                extras["confirmed"] = verdict.value
                return QPSolution(False, None, verdict, name, None, None, None, it, st, so, None,
                                  _join(message, f"{status.value}, but {proof}"), extras)
        if reason:
            extras["refuted"] = status.value
            message = _join(message, f"claimed {status.value} but refuted: {reason}")
            status = Status.NUMERICAL_ERROR
        return QPSolution(False, None, status, name, None, None, None, it, st, so, None, message, extras)
    x = raw.x
    if x is None:
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, it, st, so, None,
                          _join(message, "backend returned no x"), extras)
    if type(x) is np.ndarray and x.dtype is _F64 and x.ndim == 1:
        xv = x
    else:
        xv = np.asarray(x, dtype=np.float64).reshape(-1)
    if xv.shape[0] != problem.k:
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, it, st, so, None,
                          f"backend returned x of shape {xv.shape}, expected ({problem.k},)", extras)
    obj, res = problem._evaluate(xv)
    if res != res:  # NaN: x (or the objective) not finite
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, it, st, so, None,
                          _join(message, "backend returned non-finite x"), extras)
    zs, zbs, ys = _finite_or_none(raw.z), _finite_or_none(raw.z_box), _finite_or_none(raw.y)
    polished = False
    if polishing and backend.polish_wanted(raw):
        pp = prep.problem
        cand = polish(pp, xv, zs, zbs, ys)
        if cand is not None:
            tol = 10.0 * backend.tolerance
            before = _residual_of(pp, (xv, zs, zbs, ys), tol)
            after = _residual_of(pp, cand, tol)
            if not after > before:
                xv, zs, zbs, ys = cand
                obj, res = problem._evaluate(xv)
                polished = res == res
                extras["polished"] = True
    zv, zbv, yv = prep.unmap(zs, zbs, ys)
    if certify and (status is Status.OPTIMAL or (polished and status is Status.OPTIMAL_INACCURATE)):
        claimed = status
        status, why = _certify(backend, problem, xv, res, zv, zbv, yv)
        big = res > 10.0 * backend.tolerance * max(1.0, float(np.abs(xv).max()))
        if status is Status.OPTIMAL_INACCURATE and big:
            proof = confirm_infeasible(problem)
            if proof:
                extras["confirmed"] = Status.INFEASIBLE.value
                why = f"claimed optimal with a residual of {res:.3g}, but {proof}"
                return QPSolution(False, None, Status.INFEASIBLE, name, None, None, None, it, st, so, None,
                                  _join(message, why), extras)
        if polishing and status is Status.OPTIMAL_INACCURATE and not polished:  # rescue: polish, re-certify
            cand = polish(prep.problem, xv, zs, zbs, ys)
            if cand is not None:
                xp = cand[0]
                objp, resp = problem._evaluate(xp)
                if resp == resp:
                    zp, zbp, yp = prep.unmap(*cand[1:3], cand[3])
                    status_p, _ = _certify(backend, problem, xp, resp, zp, zbp, yp)
                    if status_p is Status.OPTIMAL:
                        xv, zv, zbv, yv, obj, res = xp, zp, zbp, yp, objp, resp
                        status, why = status_p, "polished on the active set and certified"
                        extras["polished"] = True
        if status is Status.INFEASIBLE:
            return QPSolution(False, None, Status.INFEASIBLE, name, None, None, None, it, st, so, None,
                              _join(message, why), extras)
        if status is Status.OPTIMAL and claimed is Status.OPTIMAL_INACCURATE:
            message = _join(message, "polished on the active set and certified")
        elif why and (claimed is Status.OPTIMAL or status is Status.OPTIMAL):
            message = _join(message, why)
        elif claimed is Status.OPTIMAL_INACCURATE:
            status = claimed
    return QPSolution(True, xv, status, name, obj, zv, zbv, it, st, so, res, message, extras, yv)


def _cert(problem: QPProblem, x: np.ndarray, z: Any, z_box: Any, y: Any, tol: float) -> Certificate:
    """:func:`hcbf_qp.certificate.certify` on a validated problem (its trusted list entry point)."""
    P, q, G, h, lb, ub = problem._w
    A, b = problem._e
    return _certify_lists(
        P.tolist(), q.tolist(), x.tolist(),
        [] if G is None else G.tolist(), [] if h is None else h.tolist(),
        [] if A is None else A.tolist(), [] if b is None else b.tolist(),
        None if lb is None else lb.tolist(), None if ub is None else ub.tolist(),
        None if z is None else np.asarray(z, dtype=np.float64).tolist(),
        None if y is None else np.asarray(y, dtype=np.float64).tolist(),
        None if z_box is None else np.asarray(z_box, dtype=np.float64).tolist(),
        tol,
    )


def _certify(
    backend: Backend, problem: QPProblem, x: np.ndarray, res: float,
    z: np.ndarray | None, z_box: np.ndarray | None, y: np.ndarray | None,
) -> tuple[Status, str]:
    """``(OPTIMAL, "")`` when the certificate accepts ``x``, else the downgrade and why.

    The certificate (:func:`hcbf_qp.certificate.certify`) is held to ten times the backend's
    stated tolerance; missing multipliers are recovered by it. A claimed optimum violating a
    zero row ``0 x <= h < 0`` is INFEASIBLE.
    """
    cert = _cert(problem, x, z, z_box, y, 10.0 * backend.tolerance)
    if cert.ok:
        return Status.OPTIMAL, ""
    if res > 0.0:
        zero = _zero_row_conflict(problem)
        if zero is not None:
            return Status.INFEASIBLE, f"backend claimed optimal but row {zero!r} is 0 <= h < 0"
    return Status.OPTIMAL_INACCURATE, f"claimed optimal but the certificate fails: {cert.reason}"


def _residual_of(problem: QPProblem, cand: tuple[Any, ...], tol: float) -> float:
    """The largest of the certificate's four residuals for ``(x, z, z_box, y)``."""
    x, z, z_box, y = cand
    c = _cert(problem, x, z, z_box, y, tol)
    return max(c.primal, c.stationarity, c.dual_sign, c.complementarity)


def _zero_row_conflict(problem: QPProblem) -> str | None:
    """Name of a row ``0 x <= h`` with ``h < 0`` (infeasible whatever x), if any."""
    G, h = problem.G, problem.h
    if G is None or h is None:
        return None
    bad = np.flatnonzero(~G.any(axis=1) & (h < 0.0))
    return problem.row_names[int(bad[0])] if bad.size else None


def failure(
    backend: Backend,
    status: Status,
    message: str,
    *,
    setup_time: float = 0.0,
    solve_time: float = 0.0,
    extras: dict[str, Any] | None = None,
) -> QPSolution:
    """A :class:`QPSolution` without ``x`` (status must not carry one)."""
    return QPSolution(
        False, None, status, backend.name, setup_time=setup_time, solve_time=solve_time,
        message=message, extras={} if extras is None else extras,
    )


def exception_message(exc: BaseException) -> str:
    """``"<ExceptionType>: <message>"`` for a SOLVER_ERROR solution."""
    return f"{type(exc).__name__}: {exc}"


class _Discard:
    """A write-only text sink that drops everything (stands in for ``sys.stdout``)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        return None


DISCARD = _Discard()
"""Replaces ``sys.stdout`` around calls of libraries that print through Python
(OSQP's polishing message, CasADi's relay of qpOASES messages)."""


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence standard output, C level (descriptor 1) and Python level (``sys.stdout``).

    Used once per workspace for native libraries that print banners (qpOASES at
    construction, HiGHS at its first use in a process). It redirects the process-wide
    descriptor, so output of other threads during the block is lost too; it is never
    used inside a per-step solve.
    """
    try:
        sys.stdout.flush()
    except (AttributeError, OSError, ValueError):
        pass
    _flush_c_stdout()
    saved = os.dup(1)
    saved_py = sys.stdout
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
            sys.stdout = DISCARD  # type: ignore[assignment]
            try:
                yield
            finally:
                sys.stdout = saved_py
                _flush_c_stdout()
                os.dup2(saved, 1)
    finally:
        os.close(saved)


def _flush_c_stdout() -> None:
    """``fflush(NULL)`` so C buffers are emptied while the descriptor is silenced."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - platform without libc symbols
        pass

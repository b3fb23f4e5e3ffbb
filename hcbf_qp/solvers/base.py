r"""The contract every QP backend fulfils, and the helpers that enforce it.

A backend is a class with four class attributes (:attr:`Backend.name`,
:attr:`Backend.tolerance`, :attr:`Backend.persistent`, :attr:`Backend.description`), a
``STATUS_MAP`` from its native status onto :class:`~hcbf_qp.qp.Status`, and one method,
:meth:`Backend.solve`, with one signature for all backends.

The rules (enforced by :func:`finish` and :func:`failure`, tested for every backend):

* a backend never raises for a solver-side failure: it returns a
  :class:`~hcbf_qp.qp.QPSolution` with ``found=False`` and the mapped status (an
  exception inside the solver becomes ``SOLVER_ERROR`` with the message; NaN or inf in
  ``x`` becomes ``NUMERICAL_ERROR`` with ``x=None``);
* it raises only for invalid input (typed errors of :mod:`hcbf_qp.errors`) and for a
  problem outside its class (:class:`~hcbf_qp.errors.UnsupportedProblemError`);
* ``x`` is returned only with a status that carries one (:attr:`Status.has_x`), and is
  always finite;
* a backend that claims ``OPTIMAL`` but whose ``x`` violates a row or bound by more than
  :math:`10\,\text{tolerance}\,\max(1, \max|G|)` is downgraded to ``OPTIMAL_INACCURATE``
  (message says so), or to ``INFEASIBLE`` when a zero row ``0 x <= h < 0`` is present
  (CasADi's DAQP plugin was seen returning success on such a problem).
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

from ..errors import ShapeError, UnknownNameError, UnsupportedProblemError
from ..qp import _HAS_X, QPProblem, QPSolution, Status

__all__ = ["DISCARD", "KINDS", "Backend", "failure", "finish", "kkt_violation", "quiet_stdout"]

KINDS: tuple[str, ...] = ("exact", "active-set", "interior-point", "augmented-Lagrangian", "ADMM")
"""Algorithm families of the backends."""

_isfinite = math.isfinite
_F64 = np.dtype(np.float64)


class Backend(abc.ABC):
    """Abstract QP backend: ``solve(problem, *, warm_start=None) -> QPSolution``.

    Parameters
    ----------
    **options
        Backend settings, merged over the backend's ``DEFAULT_OPTIONS``. Names are
        checked against :meth:`option_names` (a misspelled key raises
        :class:`~hcbf_qp.errors.UnknownNameError` instead of being ignored).
    """

    name: ClassVar[str]
    """Registry name of the backend."""
    tolerance: ClassVar[float]
    """Stated accuracy of ``x``: max abs error against the exact answer on well-scaled
    problems, verified by the tests on every reference problem."""
    persistent: ClassVar[bool] = False
    """Whether the backend keeps a solver workspace between calls."""
    description: ClassVar[str]
    """One line: algorithm and when to use it."""
    kind: ClassVar[str]
    """One of :data:`KINDS`."""
    requires_definite: ClassVar[bool] = False
    """Whether ``P`` must be positive definite (otherwise PSD is enough)."""
    verify_kkt: ClassVar[bool] = False
    """Check every ``OPTIMAL`` answer against the KKT conditions with the returned duals
    (:func:`kkt_violation`) and downgrade it to ``OPTIMAL_INACCURATE`` when they fail:
    for backends seen returning wrong answers as optimal (HiGHS)."""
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
                "(osqp, clarabel, piqp, proxqp, highs)",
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

    @abc.abstractmethod
    def solve(self, problem: QPProblem, *, warm_start: Any = None) -> QPSolution:
        """Solve ``problem``.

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
    """Validate a warm start: ``None`` or a finite float64 vector of shape (k,)."""
    if warm_start is None:
        return None
    k = problem.k
    try:
        arr = np.array(warm_start, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError("warm_start", warm_start, f"a real vector of shape ({k},)") from exc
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
    if arr.size and not all(map(_isfinite, arr.ravel().tolist())):
        return None
    return arr


def finish(
    backend: Backend,
    problem: QPProblem,
    status: Status,
    x: Any,
    *,
    z: Any = None,
    z_box: Any = None,
    iterations: int | None = None,
    setup_time: float = 0.0,
    solve_time: float = 0.0,
    message: str = "",
    extras: dict[str, Any] | None = None,
) -> QPSolution:
    """Build the :class:`QPSolution` of a completed backend call, enforcing the rules.

    ``x`` (and the duals) are kept only when ``status.has_x``; a non-finite ``x`` (or an
    objective beyond float64) turns the status into ``NUMERICAL_ERROR``; an ``OPTIMAL``
    whose residual exceeds ten times the stated tolerance (scaled by ``max(1, max|G|)``)
    becomes ``OPTIMAL_INACCURATE``. Non-finite duals are dropped (None).
    """
    if extras is None:
        extras = {}
    name = backend.name
    if status not in _HAS_X:
        return QPSolution(False, None, status, name, None, None, None, iterations, setup_time, solve_time,
                          None, message, extras)
    if x is None:
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, iterations, setup_time,
                          solve_time, None, f"{message}: backend returned no x".lstrip(": "), extras)
    if type(x) is np.ndarray and x.dtype is _F64 and x.ndim == 1:
        xv = x
    else:
        xv = np.asarray(x, dtype=np.float64).reshape(-1)
    if xv.shape[0] != problem.k:
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, iterations, setup_time,
                          solve_time, None,
                          f"backend returned x of shape {xv.shape}, expected ({problem.k},)", extras)
    obj, res = problem._evaluate(xv)
    if res != res:  # NaN: x (or the objective) not finite
        return QPSolution(False, None, Status.NUMERICAL_ERROR, name, None, None, None, iterations, setup_time,
                          solve_time, None,
                          (f"{message}; " if message else "") + "backend returned non-finite x", extras)
    limit = 10.0 * backend.tolerance
    if res > limit and status is Status.OPTIMAL:
        G = problem.G
        zero = _zero_row_conflict(problem)
        if zero is not None:
            return QPSolution(False, None, Status.INFEASIBLE, name, None, None, None, iterations, setup_time,
                              solve_time, None,
                              (f"{message}; " if message else "")
                              + f"backend claimed optimal but row {zero!r} is 0 <= h < 0", extras)
        scale = 1.0 if G is None else max(1.0, float(np.abs(G).max()))
        if res > limit * scale:
            status = Status.OPTIMAL_INACCURATE
            message = (f"{message}; " if message else "") + (
                f"claimed optimal but violates a constraint by {res:.3g} "
                f"> 10 * tolerance * max(1, max|G|) = {limit * scale:.3g}"
            )
    zv, zbv = _finite_or_none(z), _finite_or_none(z_box)
    if backend.verify_kkt and status is Status.OPTIMAL:
        viol = kkt_violation(problem, xv, zv, zbv)
        if not viol <= 10.0 * backend.tolerance:
            status = Status.OPTIMAL_INACCURATE
            message = (f"{message}; " if message else "") + (
                f"claimed optimal but the KKT conditions fail by {viol:.3g} (relative)"
            )
    return QPSolution(True, xv, status, name, obj, zv, zbv, iterations, setup_time, solve_time, res, message,
                      extras)


def kkt_violation(problem: QPProblem, x: np.ndarray, z: np.ndarray | None, z_box: np.ndarray | None) -> float:
    r"""Relative violation of stationarity and dual feasibility at ``(x, z, z_box)``.

    .. math::

        \frac{\max\bigl(\|P x + q + G^\top z + z_{box}\|_\infty,\ \max(0, -z)\bigr)}
              {\max(1, \|q\|_\infty, \|P x\|_\infty, \max|G|\,\|z\|_\infty, \|z_{box}\|_\infty)}

    plus complementarity of the rows, :math:`\max_i |z_i (G x - h)_i|` (a multiplier on an
    inactive row: an optimum of some other problem), and the sign rule of ``z_box`` (negative
    only at an active lower bound, positive only at an active upper bound, to 1e-9). NaN when
    duals needed for the test are missing.
    """
    P, q, G, h, lb, ub = problem._w
    Px = P @ x
    g = Px + q
    scale = max(1.0, float(np.abs(q).max()), float(np.abs(Px).max()))
    worst = 0.0
    if G is not None:
        if z is None:
            return math.nan
        g = g + G.T @ z
        scale = max(scale, float(np.abs(G).max() * np.abs(z).max()))
        worst = max(worst, float(-z.min()))
        worst = max(worst, float(np.abs(z * (G @ x - h)).max()))
    if problem.has_finite_bounds:
        if z_box is None:
            return math.nan
        g = g + z_box
        scale = max(scale, float(np.abs(z_box).max()))
        lo = np.full(problem.k, -np.inf) if lb is None else lb
        hi = np.full(problem.k, np.inf) if ub is None else ub
        tol = 1e-9 * np.maximum(1.0, np.abs(x))
        worst = max(worst, float(np.max(np.where(x - lo > tol, -z_box, 0.0), initial=0.0)))
        worst = max(worst, float(np.max(np.where(hi - x > tol, z_box, 0.0), initial=0.0)))
    return max(worst, float(np.abs(g).max())) / scale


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

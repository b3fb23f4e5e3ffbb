r"""The CBF-QP shield: barriers, limits and slack as one QP solved every control step.

A :class:`Shield` is built once from barrier row sources (anything with the
:class:`~hcbf_qp.barrier.RowSource` interface: :class:`~hcbf_qp.region.RegionLaw`,
:class:`~hcbf_qp.barrier.ZeroingBarrier`, :class:`~hcbf_qp.barrier.GrowthBarrier`, your
own) and options; :meth:`Shield.step` is called once per control step with the state, the
parameters and their rates and the nominal input :math:`u_c`, and returns a
:class:`Solution`. The decision variable is the correction :math:`u_b` (applied input
:math:`u = u_c + u_b`), with one slack :math:`\sigma_j \ge 0` per softened row:

.. math::

    \min_{u_b,\,\sigma}\ \|u_b - d\|_W^2 + \sum_j \rho_j\,\phi(\sigma_j)
    \quad\text{s.t.}\quad a_j u_b - \sigma_j \le b_j,\quad
    u_{min} - u_c \le u_b \le u_{max} - u_c,\quad \sigma \ge 0

with :math:`d = 0` for the paper's objective ``"min_norm"`` (:math:`\min\|u_b\|^2`,
:math:`W = I` by default) and :math:`d = u_{ref} - u_c` for ``"reference"`` (closeness of the
applied input to a reference); :math:`\phi(\sigma) = \sigma^2` (``slack_kind="l2"``) or
:math:`\sigma + 10^{-6}\sigma^2` (``"l1"``, exact once :math:`\rho` exceeds the row's
multiplier). Rows come from each source's ``rows`` (or the faster ``row_values``); the
paper's law as a row is :meth:`~hcbf_qp.region.RegionLaw.rows`, whose one-row min-norm
solution *is* eq. 9.

Before a QP backend sees them, rows are equilibrated (each divided by
:math:`\max(\max|a_j|, |b_j|)`, slack columns included so that slacks stay in their row's
units): the feasible set is unchanged and far-inactive rows (a huge :math:`b` at a small
:math:`a`, as near the region's centre) no longer stall interior-point solvers.

Building and solving are separate: :meth:`Shield.build` returns the
:class:`~hcbf_qp.qp.QPProblem` of a step (printable, testable without a solver); the
control-loop path writes the same numbers into a preallocated
:class:`~hcbf_qp.solvers.kernel.QPKernel` instead of building objects.

Backends
--------
``"closed_form"`` (exact, one row, no limits, no slack), any name of
:func:`hcbf_qp.solvers.available_backends`, or ``"auto"``: the closed form where the problem
allows it, else the fastest installed general backend (:data:`AUTO_PREFERENCE`:
``casadi_daqp``, ``daqp_native``, ``osqp_native``, then the registry's order). An answer
whose rows or bounds are violated, or that is not optimal (stationarity with its multipliers,
their signs, complementarity), by more than ten times the backend's stated tolerance (rows
equilibrated) is reported ``OPTIMAL_INACCURATE``, never silently accepted as ``OPTIMAL``.

Infeasibility policies (``infeasible=``), and what each still guarantees
-------------------------------------------------------------------------
``"raise"`` (default)
    :class:`~hcbf_qp.errors.InfeasibleError` naming an irreducible set of conflicting rows
    and bounds (:func:`~hcbf_qp.qp.diagnose_infeasibility`). Nothing is applied.
``"relax"``
    Solve again with a slack on every row not listed in ``hard`` (exact l1 penalty
    ``relax_weight`` per unit of violation, in each row's own units). Guarantees, to the
    backend's tolerance (the optimality check verifies them): the input limits and the hard
    rows hold; each relaxed row is violated by its reported slack, and the weighted total
    violation is minimal (for ``relax_weight`` above the rows' multipliers). Status
    ``RELAXED``; an answer the check rejects keeps ``OPTIMAL_INACCURATE`` (and its reason
    appended to the message) and meets ``on_inaccurate``. If even that is infeasible (the
    hard rows conflict with the limits), :class:`~hcbf_qp.errors.InfeasibleError`.
``"human"``
    Apply the human's input ``u_h`` (given to :meth:`Shield.step`), clipped to the input
    limits. Guarantees: the input limits hold; no barrier row is enforced. Status
    ``FALLBACK``; :attr:`Solution.infeasible_rows` names the conflict.

An answer the backend or the shield's check calls inaccurate is returned with status
``OPTIMAL_INACCURATE`` and its reason in :attr:`Solution.message` (``on_inaccurate="accept"``,
default), or raises, or is replaced by the human's input (``"raise"``, ``"human"``).
A backend failure that is not infeasibility (``MAX_ITER``, ``NUMERICAL_ERROR``,
``SOLVER_ERROR``, ...) follows ``on_failure``: ``"raise"`` (default,
:class:`~hcbf_qp.errors.SolverError` carrying the status) or ``"human"`` (as above, status
``FALLBACK``, the backend's status in :attr:`Solution.backend_status`).
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Mapping, Sequence
from typing import Any, Literal, NamedTuple

import numpy as np

from ._validate import as_array, as_float, as_float_list, check_choice
from .errors import (
    InfeasibleError,
    InvalidInputError,
    NonFiniteInputError,
    OutOfRangeError,
    ShapeError,
    SolverError,
    UnknownNameError,
    UnsupportedProblemError,
)
from .qp import QPProblem, Status, diagnose_infeasibility

__all__ = [
    "AUTO_PREFERENCE",
    "OBJECTIVES",
    "POLICIES",
    "InputLimits",
    "RowValue",
    "Shield",
    "Solution",
]

Objective = Literal["min_norm", "reference"]
Policy = Literal["raise", "relax", "human"]
OBJECTIVES: tuple[str, ...] = ("min_norm", "reference")
POLICIES: tuple[str, ...] = ("raise", "relax", "human")
FAILURE_POLICIES: tuple[str, ...] = ("raise", "human")
INACCURATE_POLICIES: tuple[str, ...] = ("accept", "raise", "human")
SLACK_KINDS: tuple[str, ...] = ("l2", "l1")

_perf = time.perf_counter
_isfinite = math.isfinite
_INF = math.inf
_INACCURATE = Status.OPTIMAL_INACCURATE
_L1_REG = 1e-6  # the quadratic regularisation of an l1 slack (keeps P definite)
_F64 = np.dtype(np.float64)


# ---------------------------------------------------------------------------
# small value types
# ---------------------------------------------------------------------------


class InputLimits(NamedTuple):
    r"""Per-axis limits on the applied input :math:`u_{min} \le u_c + u_b \le u_{max}`.

    Attributes
    ----------
    lower, upper : tuple of float
        May be ``-inf`` / ``+inf`` (no limit on that side), asymmetric, ``lower <= upper``.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]

    @classmethod
    def make(cls, lower: Any, upper: Any, m: int) -> InputLimits:
        """Validated limits for ``m`` inputs (scalars broadcast)."""
        lo = _bound_vector("input_limits.lower", lower, m, -_INF)
        hi = _bound_vector("input_limits.upper", upper, m, _INF)
        for k, (a, b) in enumerate(zip(lo, hi)):
            if not a <= b:
                raise OutOfRangeError(
                    "input_limits", (lower, upper), f"lower <= upper on every axis (axis {k})"
                )
            if a == _INF or b == -_INF:
                raise OutOfRangeError("input_limits", (lower, upper), "lower < +inf and upper > -inf")
        return cls(tuple(lo), tuple(hi))

    @classmethod
    def symmetric(cls, bound: Any, m: int) -> InputLimits:
        """``-bound <= u <= bound`` on every axis (``bound`` > 0, scalar or per axis)."""
        hi = _bound_vector("bound", bound, m, _INF)
        if any(not v > 0 for v in hi):
            raise OutOfRangeError("bound", bound, "values > 0")
        return cls.make([-v for v in hi], hi, m)


def _bound_vector(name: str, value: Any, m: int, default: float) -> list[float]:
    if value is None:
        return [default] * m
    arr = np.asarray(value, dtype=float) if not isinstance(value, (str, bytes)) else None
    if arr is None or arr.dtype.kind != "f":
        raise ShapeError(name, value, f"a real scalar or a vector of length {m}")
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise ShapeError(name, value, f"a real scalar or a vector of length {m}", f"got shape {arr.shape}")
    if np.isnan(arr).any():
        raise NonFiniteInputError(name, value, "no NaN (use +/-inf for no limit)")
    return arr.tolist()


class RowValue(NamedTuple):
    """One constraint row ``a . u_b <= b`` of a step (as evaluated from its barrier)."""

    name: str
    a: tuple[float, ...]
    b: float


class Solution:
    r"""The outcome of one :meth:`Shield.step`.

    Parameters
    ----------
    u_b, status, active, backend
        Stored as the attributes of the same names (below).
    slack, slack_penalty, backend_status, solve_time, policy, message
        Returned by the properties of the same names (below).
    rows : list of (list of float, float)
        The step's rows ``(a, b)`` in the shield's row order, as the barriers gave them (not
        equilibrated); the property ``rows`` names them.
    shield : Shield
        Internal: the shield of the step (row names, and the QP for ``problem`` and
        ``infeasible_rows``).
    u_c : list of float
        Internal: the nominal input of the step (for ``u`` and ``problem``).
    u_ref : list of float or None
        Internal: the reference input (``objective="reference"``), else None.
    infeasible : tuple of str or None
        Internal: the conflicting rows and bounds if already known; None (default) has
        ``infeasible_rows`` diagnose them on first access after an infeasible backend
        status.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The correction.
    status : Status
        ``OPTIMAL`` / ``OPTIMAL_INACCURATE`` (from the backend), ``RELAXED`` or
        ``FALLBACK`` (set by a policy).
    active : tuple of str
        Rows (and bounds, as ``u_min[k]`` / ``u_max[k]``) holding with equality.
    backend : str
        The backend that produced ``u_b`` (``"policy:human"`` for a fallback).
    total_time : float
        Seconds for the whole step (barrier evaluation, QP, this object).

    Properties: ``u`` (the applied input :math:`u_c + u_b`), ``slack`` (dict: the slack
    of every softened or relaxed row, in its row's units), ``slack_penalty`` (the penalty
    term's value :math:`\sum_j \rho_j\phi(\sigma_j)`), ``backend_status`` (what the
    backend reported; differs from ``status`` after a policy acted), ``solve_time``
    (seconds in the backend; 0 for the closed form), ``rows`` (tuple of
    :class:`RowValue`), ``policy`` (``""``, ``"relax"`` or ``"human"``: the policy that
    acted), ``message`` (the backend's message or the policy's reason), ``problem`` (the
    step's :class:`~hcbf_qp.qp.QPProblem`), ``infeasible_rows`` (after an infeasibility
    policy: the conflicting rows and bounds).

    Notes
    -----
    Solutions are built by :meth:`Shield.step`; the constructor is not public API.
    """

    __slots__ = ("_d", "_infeasible", "active", "backend", "status", "total_time", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        status: Status,
        active: tuple[str, ...],
        slack: dict[str, float],
        slack_penalty: float,
        backend: str,
        backend_status: Status,
        solve_time: float,
        rows: list[tuple[list[float], float]],
        policy: str,
        message: str,
        shield: Shield,
        u_c: list[float],
        u_ref: list[float] | None,
        infeasible: tuple[str, ...] | None = None,
    ) -> None:
        self.u_b = u_b
        self.status = status
        self.active = active
        self.backend = backend
        self.total_time = 0.0
        self._d = (
            slack,
            slack_penalty,
            backend_status,
            solve_time,
            rows,
            policy,
            message,
            shield,
            u_c,
            u_ref,
        )
        self._infeasible = infeasible

    @property
    def slack(self) -> dict[str, float]:
        """Slack of every softened or relaxed row (0 where the row holds)."""
        return self._d[0]

    @property
    def slack_penalty(self) -> float:
        r"""The penalty term's value :math:`\sum_j \rho_j\phi(\sigma_j)`."""
        return self._d[1]

    @property
    def backend_status(self) -> Status:
        """What the backend reported (differs from ``status`` after a policy acted)."""
        return self._d[2]

    @property
    def solve_time(self) -> float:
        """Seconds in the backend (0 for the closed form's arithmetic)."""
        return self._d[3]

    @property
    def policy(self) -> str:
        """``""``, ``"relax"`` or ``"human"``: the policy that acted."""
        return self._d[5]

    @property
    def message(self) -> str:
        """The backend's message, or the policy's reason."""
        return self._d[6]

    @property
    def u(self) -> np.ndarray:
        """The applied input :math:`u_c + u_b`."""
        return np.array(self._d[8]) + self.u_b

    @property
    def rows(self) -> tuple[RowValue, ...]:
        """The rows of the step, named (a tuple of :class:`RowValue`)."""
        return tuple(RowValue(nm, tuple(a), b) for nm, (a, b) in zip(self._d[7].row_names, self._d[4]))

    @property
    def problem(self) -> QPProblem:
        """The :class:`~hcbf_qp.qp.QPProblem` of this step (without the relax policy's slacks)."""
        return self._d[7]._assemble(self.rows, self._d[8], self._d[9])

    @property
    def infeasible_rows(self) -> tuple[str, ...]:
        """The conflicting rows and bounds when a policy replaced an infeasible QP, else ()."""
        if self._infeasible is None:
            if self.backend_status is not Status.INFEASIBLE:
                return ()
            self._infeasible = self._d[7]._diagnose(self.problem)
        return self._infeasible

    def _replace(self, *, message: str | None = None, backend_status: Status | None = None) -> None:
        d = list(self._d)
        if message is not None:
            d[6] = message
        if backend_status is not None:
            d[2] = backend_status
        self._d = tuple(d)  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Solution(u_b={self.u_b!r}, status={self.status.name}, active={self.active!r}, "
            f"backend={self.backend!r}, slack={self.slack!r}, policy={self.policy!r})"
        )


# ---------------------------------------------------------------------------
# the shield
# ---------------------------------------------------------------------------


def _rate_names(source: Any) -> tuple[str, ...]:
    names = getattr(source, "rate_names", None)
    if names is not None:
        return tuple(names)
    return tuple(source.parameters)


def _state_dim(source: Any) -> int | None:
    for obj in (source, getattr(source, "region", None), getattr(source, "barrier", None)):
        n = getattr(obj, "n", None)
        if isinstance(n, int):
            return n
    return None


class Shield:
    r"""A CBF-QP safety filter built once from barriers, limits, slack and a backend.

    Parameters
    ----------
    barriers : RowSource or sequence of RowSource
        The row sources (distinct names). Each gives ``n_rows`` rows (default 1); a
        source with several rows names them ``name[k]``.
    m : int, optional
        Input dimension; default the sources' common ``m``.
    objective : {"min_norm", "reference"}
        :math:`\min\|u_b\|_W^2` (the paper's), or :math:`\min\|u_c + u_b - u_{ref}\|_W^2`
        with ``u_ref`` given to :meth:`step`.
    weight : float or array_like, optional
        :math:`W`: a positive scalar, a positive vector (diagonal) or an SPD (m, m)
        matrix; default the identity.
    input_limits : InputLimits or (lower, upper), optional
        Limits on the applied input (asymmetric, per axis, ``±inf`` allowed).
    soft : mapping of str to float, optional
        Rows that always carry a slack, with their penalty weights :math:`\rho > 0`.
    hard : sequence of str
        Rows the ``"relax"`` policy never relaxes (e.g. obstacle avoidance).
    slack_kind : {"l2", "l1"}
        The penalty shape of ``soft`` rows.
    relax_weight : float
        :math:`\rho` of the ``"relax"`` policy's slacks (exact l1 penalty), default 1e4.
    backend : str
        ``"auto"``, ``"closed_form"`` or a registry name (:mod:`hcbf_qp.solvers`).
    backend_options : mapping, optional
        Options for the backend (checked by it).
    infeasible : {"raise", "relax", "human"}
        The infeasibility policy (module docstring).
    on_failure : {"raise", "human"}
        The policy for other backend failures.
    on_inaccurate : {"accept", "raise", "human"}
        What to do with an answer reported ``OPTIMAL_INACCURATE`` (by the backend, or by the
        shield's feasibility/optimality check): return it with that status (default; the
        caller sees the status), raise :class:`~hcbf_qp.errors.SolverError`, or apply the
        human's input (status ``FALLBACK``).
    name : str
        For messages.

    Raises
    ------
    InvalidInputError
        Inconsistent sources, unknown row names in ``soft`` / ``hard``, bad weights.
    UnsupportedProblemError
        ``backend="closed_form"`` with more than one row, input limits or slack.
    SolverNotAvailableError
        The backend is not installed (the message has the install command).
    """

    def __init__(
        self,
        barriers: Any,
        *,
        m: int | None = None,
        objective: Objective = "min_norm",
        weight: Any = None,
        input_limits: Any = None,
        soft: Mapping[str, float] | None = None,
        hard: Sequence[str] = (),
        slack_kind: str = "l2",
        relax_weight: float = 1e4,
        backend: str = "auto",
        backend_options: Mapping[str, Any] | None = None,
        infeasible: Policy = "raise",
        on_failure: str = "raise",
        on_inaccurate: str = "accept",
        name: str = "shield",
    ) -> None:
        sources = (barriers,) if hasattr(barriers, "rows") else tuple(barriers)
        if not sources:
            raise InvalidInputError("barriers", barriers, "at least one row source")
        for src in sources:
            if not (hasattr(src, "rows") and hasattr(src, "name") and hasattr(src, "m")):
                raise ShapeError("barriers", src, "row sources with name, m and rows(x, u_c, params, rates)")
        names = [src.name for src in sources]
        if len(set(names)) != len(names):
            raise InvalidInputError("barriers", names, "row sources with distinct names")
        ms = {int(src.m) for src in sources}
        if m is None:
            if len(ms) != 1:
                raise InvalidInputError(
                    "barriers", names, "row sources with one input dimension m", f"got {ms}"
                )
            m = ms.pop()
        elif ms != {m}:
            raise InvalidInputError("m", m, f"the sources' input dimension {sorted(ms)}")
        self.name = name
        self.sources = sources
        self.m = m
        ns = {n for n in (_state_dim(s) for s in sources) if n is not None}
        self.n = ns.pop() if len(ns) == 1 else None
        self.objective = check_choice("objective", objective, OBJECTIVES)
        self.infeasible = check_choice("infeasible", infeasible, POLICIES)
        self.on_failure = check_choice("on_failure", on_failure, FAILURE_POLICIES)
        self.on_inaccurate = check_choice("on_inaccurate", on_inaccurate, INACCURATE_POLICIES)
        self.slack_kind = check_choice("slack_kind", slack_kind, SLACK_KINDS)
        self.relax_weight = as_float("relax_weight", relax_weight, positive=True)

        # rows and their names
        row_names: list[str] = []
        self._counts: list[int] = []
        for src in sources:
            c = int(getattr(src, "n_rows", 1))
            self._counts.append(c)
            row_names += [src.name] if c == 1 else [f"{src.name}[{k}]" for k in range(c)]
        self.row_names = tuple(row_names)
        self.r = len(row_names)
        soft = dict(soft or {})
        for key, rho in soft.items():
            if key not in self.row_names:
                raise UnknownNameError("soft", key, "a row name: " + ", ".join(self.row_names))
            soft[key] = as_float(f"soft[{key!r}]", rho, positive=True)
        self.soft = soft
        hard_t = tuple(hard)
        for key in hard_t:
            if key not in self.row_names:
                raise UnknownNameError("hard", key, "a row name: " + ", ".join(self.row_names))
        self.hard = hard_t

        # parameters: every source's names, and which source takes which
        self._param_names = tuple(dict.fromkeys(k for s in sources for k in s.parameters))
        self._rate_names = tuple(dict.fromkeys(k for s in sources for k in _rate_names(s)))
        self._src_params = [tuple(s.parameters) for s in sources]
        self._src_rates = [_rate_names(s) for s in sources]

        # objective weight W (m x m), its inverse, and P = 2 W
        self.W = self._weight(weight)
        self._Winv = np.linalg.inv(self.W)
        self._W_diag = bool(np.all(self.W == np.diag(np.diag(self.W))))
        self._W_identity = bool(np.array_equal(self.W, np.eye(m)))
        self._fast_rows = getattr(sources[0], "row_values", None) if len(sources) == 1 else None
        self._Wl = self.W.tolist()
        self._Winvl = self._Winv.tolist()

        # input limits
        if input_limits is None:
            self.limits = None
        elif isinstance(input_limits, InputLimits):
            self.limits = InputLimits.make(input_limits.lower, input_limits.upper, m)
        else:
            try:
                lo, hi = input_limits
            except (TypeError, ValueError) as exc:
                raise ShapeError(
                    "input_limits", input_limits, "an InputLimits or a pair (lower, upper)"
                ) from exc
            self.limits = InputLimits.make(lo, hi, m)
        if (
            self.limits is not None
            and all(v == -_INF for v in self.limits.lower)
            and all(v == _INF for v in self.limits.upper)
        ):
            self.limits = None

        # backend
        from . import solvers

        self._soft_idx = [self.row_names.index(k) for k in soft]
        closed_ok = self.r == 1 and self.limits is None and not soft
        if backend == "auto":
            backend = "closed_form" if closed_ok else _fastest_general()
        if not isinstance(backend, str):
            raise ShapeError("backend", backend, "a backend name (str)")
        if backend == "closed_form":
            if not closed_ok:
                raise UnsupportedProblemError(
                    "backend",
                    backend,
                    "a shield with one row, no input limits and no slack for the closed form "
                    f"(this one has {self.r} rows, limits {self.limits is not None}, slack {bool(soft)}); "
                    "use backend='auto' or a QP backend",
                )
            self._closed = True
            self.backend_name = "closed_form"
            self._backend = None
            self.tolerance = 1e-12
        else:
            self._closed = False
            self._backend = solvers.get_backend(backend, **dict(backend_options or {}))
            self.backend_name = self._backend.name
            self.tolerance = float(self._backend.tolerance)
            self._kernel = self._make_kernel(tuple(self._soft_idx), dict(soft), self.slack_kind)
        self._row0 = (self.row_names[0],)
        self._min_norm = self.objective == "min_norm"
        self._fused = self._make_fused()
        self._relax_idx: tuple[int, ...] = tuple(j for j, nm in enumerate(self.row_names) if nm not in hard_t)
        self._relax_kernel: Any = None
        if self.infeasible == "relax" and self._relax_idx:
            self._relax_kernel = self._build_relax_kernel()

    # -- construction helpers -------------------------------------------------

    def _make_fused(self) -> Any:
        """The one-Function step for a RegionLaw row on a CasADi conic, where it applies."""
        from .region import RegionLaw
        from .solvers.casadi_conic import _CasadiConicBackend

        if (
            self._closed
            or len(self.sources) != 1
            or not isinstance(self.sources[0], RegionLaw)
            or not isinstance(self._backend, _CasadiConicBackend)
            or self.soft
        ):
            return None
        from .fused import FusedRegionQP

        limits = None if self.limits is None else (self.limits.lower, self.limits.upper)
        be = self._backend
        return FusedRegionQP(
            self.sources[0], be.plugin, dict(be.options), self.W, limits, self.objective == "reference",
            self.tolerance, quiet_setup=be.quiet_setup, quiet_calls=be.quiet_calls,
        )

    def _weight(self, weight: Any) -> np.ndarray:
        m = self.m
        if weight is None:
            return np.eye(m)
        if np.ndim(weight) == 0:
            return np.eye(m) * as_float("weight", weight, positive=True)
        if np.ndim(weight) == 1:
            w = as_array("weight", weight, (m,))
            if not (w > 0).all():
                raise OutOfRangeError("weight", weight, "positive diagonal entries")
            return np.diag(w)
        W = as_array("weight", weight, (m, m))
        if not np.allclose(W, W.T, rtol=1e-12, atol=1e-12):
            raise InvalidInputError("weight", weight, "a symmetric matrix")
        if np.linalg.eigvalsh(W)[0] <= 0:
            raise InvalidInputError("weight", weight, "a positive definite matrix")
        return 0.5 * (W + W.T)

    def _build_relax_kernel(self) -> Any:
        """The ``"relax"`` policy's workspace: a slack on every non-hard row, exact l1 penalty."""
        if self._backend is None:  # the closed form: the relaxed problem needs a QP backend
            from . import solvers

            self._backend = solvers.get_backend(_fastest_general())
        idx = tuple(sorted(set(self._relax_idx) | set(self._soft_idx)))
        weights = {self.row_names[j]: self.soft.get(self.row_names[j], self.relax_weight) for j in idx}
        return self._make_kernel(idx, weights, "l1")

    def _make_kernel(self, slack_rows: tuple[int, ...], weights: dict[str, float], kind: str) -> Any:
        """A kernel for ``u_b`` plus one slack per row index in ``slack_rows``, constant data written."""
        from .solvers.kernel import make_kernel

        m = self.m
        ns = len(slack_rows)
        kern = make_kernel(self._backend, m + ns, self.r)  # type: ignore[arg-type]
        kern.P[:] = 0.0
        kern.P[:m, :m] = 2.0 * self.W
        kern.q[:] = 0.0
        kern.G[:] = 0.0
        for col, j in enumerate(slack_rows):
            rho = weights[self.row_names[j]]
            if kind == "l2":
                kern.P[m + col, m + col] = 2.0 * rho
            else:
                kern.P[m + col, m + col] = 2.0 * _L1_REG * rho
                kern.q[m + col] = rho
            kern.G[j, m + col] = -1.0
            kern.lb[m + col] = 0.0
            kern.ub[m + col] = _INF
        kern.lb[:m] = -_INF
        kern.ub[:m] = _INF
        kern.P_list = kern.P.tolist()  # type: ignore[attr-defined]  # constant: for the optimality check
        kern.q_list = kern.q.tolist()  # type: ignore[attr-defined]  # updated by _load (reference objective)
        kern.row_pack = None  # type: ignore[attr-defined]
        G = kern.G
        if self.r == 1 and ns == 0 and G.base is not None and G[0].flags["C_CONTIGUOUS"] and m == G.shape[1]:
            kern.row_mv = memoryview(G[0])  # type: ignore[attr-defined]
            kern.row_pack = struct.Struct(f"{m}d").pack_into  # type: ignore[attr-defined]
        kern.slack_rows = slack_rows  # type: ignore[attr-defined]
        kern.slack_weights = [weights[self.row_names[j]] for j in slack_rows]  # type: ignore[attr-defined]
        kern.slack_kind = kind  # type: ignore[attr-defined]
        return kern

    # -- per step -----------------------------------------------------------

    def _vectors(self, x: Any, u_c: Any) -> tuple[list[float], list[float]]:
        xl = _flist(x)
        if xl is None or (self.n is not None and len(xl) != self.n):
            xl = as_float_list("x", x, self.n)
        ul = _flist(u_c)
        if ul is None or len(ul) != self.m:
            ul = as_float_list("u_c", u_c, self.m)
        return xl, ul

    def _split(
        self, name: str, given: Any, names: tuple[str, ...], per_source: list[tuple[str, ...]]
    ) -> list[Any]:
        """One mapping per source (the user's own when there is a single source)."""
        if given is None:
            given = {}
        if not isinstance(given, Mapping):
            raise ShapeError(name, given, "a mapping of parameter names to values")
        if len(self.sources) == 1:
            return [given]
        if len(given) != len(names) or any(k not in given for k in names):
            for k in given:
                if k not in names:
                    raise UnknownNameError(name, k, "one of " + ", ".join(names))
            missing = [k for k in names if k not in given]
            raise InvalidInputError(
                name,
                sorted(given),
                "a value for every name: " + ", ".join(names),
                "missing " + ", ".join(map(repr, missing)),
            )
        return [{k: given[k] for k in keys} for keys in per_source]

    def _rows(
        self, xl: list[float], ul: list[float], params: Any, rates: Any
    ) -> list[tuple[list[float], float]]:
        ps = self._split("params", params, self._param_names, self._src_params)
        rs = self._split("rates", rates, self._rate_names, self._src_rates)
        out: list[tuple[list[float], float]] = []
        for src, p, r, c in zip(self.sources, ps, rs, self._counts):
            fast = getattr(src, "row_values", None)
            if fast is not None:
                vals = fast(xl, ul, p, r)
            else:
                vals = [(row.a.tolist(), float(row.b)) for row in src.rows(xl, ul, p, r)]
            if len(vals) != c:
                raise InvalidInputError(
                    "barriers", src, f"{c} row(s) from {src.name!r} (its n_rows)", f"got {len(vals)}"
                )
            out += vals
        return out

    def build(
        self, x: Any, u_c: Any, params: Any = None, rates: Any = None, *, u_ref: Any = None
    ) -> QPProblem:
        r"""The QP of one step as a validated :class:`~hcbf_qp.qp.QPProblem` (no solver involved).

        Variables ``u_b0 .. u_b{m-1}`` then ``slack[<row>]`` for the soft rows; rows named
        after their barriers.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal (F-AC) input.
        params : mapping of str to array_like
            Every source's parameters by name, as in :meth:`step`.
        rates : mapping of str to array_like
            Their rates (every time-varying parameter), as in :meth:`step`.
        u_ref : array_like, shape (m,), optional
            The reference input: required with ``objective="reference"``, refused with
            ``"min_norm"``.

        Returns
        -------
        QPProblem
            Rows equilibrated as in :meth:`step` (each divided by
            :math:`\max(\max|a_j|, |b_j|)`), the input limits as bounds on :math:`u_b`;
            without the ``"relax"`` policy's slacks.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        """
        xl, ul = self._vectors(x, u_c)
        rows = self._rows(xl, ul, params, rates)
        rv = tuple(RowValue(nm, tuple(a), b) for nm, (a, b) in zip(self.row_names, rows))
        return self._assemble(rv, ul, self._u_ref(u_ref))

    def _u_ref(self, u_ref: Any) -> list[float] | None:
        if self.objective == "reference":
            if u_ref is None:
                raise InvalidInputError("u_ref", None, "the reference input (objective='reference')")
            return as_float_list("u_ref", u_ref, self.m)
        if u_ref is not None:
            raise InvalidInputError("u_ref", u_ref, "None (objective='min_norm' takes no reference)")
        return None

    def _assemble(
        self,
        rows: tuple[RowValue, ...],
        ul: list[float],
        uref: list[float] | None,
        slack_rows: tuple[int, ...] | None = None,
        weights: dict[str, float] | None = None,
        kind: str | None = None,
    ) -> QPProblem:
        m = self.m
        slack_rows = tuple(self._soft_idx) if slack_rows is None else slack_rows
        weights = self.soft if weights is None else weights
        kind = self.slack_kind if kind is None else kind
        k = m + len(slack_rows)
        P = np.zeros((k, k))
        P[:m, :m] = 2.0 * self.W
        q = np.zeros(k)
        if uref is not None:
            q[:m] = 2.0 * self.W @ (np.array(ul) - np.array(uref))
        G = np.zeros((self.r, k))
        h = np.zeros(self.r)
        scales = [_row_scale(row.a, row.b) for row in rows]
        for j, row in enumerate(rows):
            G[j, :m] = [ak / scales[j] for ak in row.a]
            h[j] = row.b / scales[j]
        lb = np.full(k, -_INF)
        ub = np.full(k, _INF)
        for col, j in enumerate(slack_rows):
            rho = weights[self.row_names[j]]
            if kind == "l2":
                P[m + col, m + col] = 2.0 * rho
            else:
                P[m + col, m + col] = 2.0 * _L1_REG * rho
                q[m + col] = rho
            G[j, m + col] = -1.0 / scales[j]
            lb[m + col] = 0.0
        if self.limits is not None:
            lb[:m] = np.array(self.limits.lower) - np.array(ul)
            ub[:m] = np.array(self.limits.upper) - np.array(ul)
        var = tuple(f"u_b{i}" for i in range(m)) + tuple(f"slack[{self.row_names[j]}]" for j in slack_rows)
        return QPProblem(P, q, G, h, lb, ub, row_names=self.row_names, var_names=var)

    def _diagnose(self, problem: QPProblem) -> tuple[str, ...]:
        names = diagnose_infeasibility(problem)
        out = []
        for nm in names:
            if nm.startswith("lb[u_b") and nm.endswith("]"):
                out.append(f"u_min[{nm[6:-1]}]")
            elif nm.startswith("ub[u_b") and nm.endswith("]"):
                out.append(f"u_max[{nm[6:-1]}]")
            else:
                out.append(nm)
        return tuple(out)

    def step(
        self,
        x: Any,
        u_c: Any,
        params: Any = None,
        rates: Any = None,
        *,
        u_ref: Any = None,
        u_h: Any = None,
    ) -> Solution:
        r"""Filter the nominal input at one control step.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal (F-AC) input.
        params : mapping of str to array_like
            Every source's parameters by name (e.g. ``x_h``, ``alpha``, shape parameters,
            an obstacle's position).
        rates : mapping of str to array_like
            Their rates (every time-varying parameter, e.g. ``x_h`` -> :math:`\dot x_h`,
            ``alpha`` -> :math:`\dot\alpha`). Never dropped: a missing rate is an error.
        u_ref : array_like, shape (m,), optional
            The reference input (``objective="reference"`` only).
        u_h : array_like, shape (m,), optional
            The human's input, applied by the ``"human"`` policies.

        Returns
        -------
        Solution
        """
        t0 = _perf()
        xl = _flist(x)
        if xl is None or (self.n is not None and len(xl) != self.n):
            xl = as_float_list("x", x, self.n)
        ul = _flist(u_c)
        if ul is None or len(ul) != self.m:
            ul = as_float_list("u_c", u_c, self.m)
        if u_ref is None and self._min_norm:
            uref = None
        else:
            uref = self._u_ref(u_ref)
        fused = self._fused
        if fused is not None and type(params) is dict and type(rates) is dict:
            res = fused(xl, ul, params, rates, uref)
            if res is not None:
                sol = self._accept_fused(res, ul, uref)
                if sol.status is _INACCURATE and self.on_inaccurate != "accept":
                    sol = self._inaccurate(sol, ul, uref, u_h)
                sol.total_time = _perf() - t0
                return sol
        fast = self._fast_rows
        if fast is not None and type(params) is dict and type(rates) is dict:
            rows = fast(xl, ul, params, rates)
            if len(rows) != 1:
                rows = self._rows(xl, ul, params, rates)
        else:
            rows = self._rows(xl, ul, params, rates)
        if self._closed:
            sol = self._closed_form(rows, ul, uref, u_h)
        else:
            sol = self._qp(rows, ul, uref, u_h)
            if sol.status is _INACCURATE and self.on_inaccurate != "accept":
                sol = self._inaccurate(sol, ul, uref, u_h)
        sol.total_time = _perf() - t0
        return sol

    def _inaccurate(self, sol: Solution, ul: list[float], uref: list[float] | None, u_h: Any) -> Solution:
        """The ``on_inaccurate`` policy for an answer the optimality check flagged."""
        if self.on_inaccurate == "raise":
            raise SolverError(
                f"{self.name}: backend {self.backend_name!r} returned an inaccurate answer: {sol.message}",
                status=Status.OPTIMAL_INACCURATE, backend=self.backend_name,
            )
        return self._human(sol._d[4], ul, uref, u_h, Status.OPTIMAL_INACCURATE,
                           f"inaccurate answer ({sol.message}): the human input applied", sol.solve_time)

    # -- the two solve paths -------------------------------------------------

    def _named(self, rows: list[tuple[list[float], float]]) -> tuple[RowValue, ...]:
        return tuple(RowValue(nm, tuple(a), b) for nm, (a, b) in zip(self.row_names, rows))

    def _closed_form(
        self, rows: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None, u_h: Any
    ) -> Solution:
        r"""Exact one-row solution.

        .. math::

            u_b = d - \frac{\max(0, a d - b)}{a W^{-1} a^\top} W^{-1} a^\top
        """
        a, b = rows[0]
        m = self.m
        if uref is None and self._W_identity:  # the paper's min ||u_b||^2: u_b = (b / a.a) a if b < 0
            if not b < 0.0:
                return Solution(
                    np.zeros(m),
                    Status.OPTIMAL,
                    (self.row_names[0],) if b == 0.0 else (),
                    {},
                    0.0,
                    "closed_form",
                    Status.OPTIMAL,
                    0.0,
                    rows,
                    "",
                    "",
                    self,
                    ul,
                    uref,
                )
            aa = 0.0
            for ak in a:
                aa += ak * ak
            if aa > 0.0:
                c = b / aa
                ub = [c * ak for ak in a]
                ok = True
                for v in ub:
                    if not _isfinite(v):
                        ok = False
                if ok:
                    return Solution(
                        np.array(ub),
                        Status.OPTIMAL,
                        (self.row_names[0],),
                        {},
                        0.0,
                        "closed_form",
                        Status.OPTIMAL,
                        0.0,
                        rows,
                        "",
                        "",
                        self,
                        ul,
                        uref,
                    )
        d = [0.0] * m if uref is None else [r - c for r, c in zip(uref, ul)]
        if self._W_diag:
            Wi = self._Winvl
            wa = [Wi[k][k] * a[k] for k in range(m)]
        else:
            wa = [sum(wik * ak for wik, ak in zip(row, a)) for row in self._Winvl]
        awa = 0.0
        ad = 0.0
        for ak, wak, dk in zip(a, wa, d):
            awa += ak * wak
            ad += ak * dk
        viol = ad - b
        rv = rows
        if viol <= 0.0:
            ub = d
            active: tuple[str, ...] = (self.row_names[0],) if viol == 0.0 else ()
        elif awa == 0.0:  # a = 0 and b < a.d: no correction satisfies the row
            return self._policy_infeasible(rv, ul, uref, u_h, Status.INFEASIBLE, "a = 0 with b < 0", 0.0)
        else:
            c = viol / awa
            ub = [dk - c * wak for dk, wak in zip(d, wa)]
            active = (self.row_names[0],)
        for v in ub:
            if not _isfinite(v):
                return self._failure(
                    rv,
                    ul,
                    uref,
                    u_h,
                    Status.NUMERICAL_ERROR,
                    "the closed form overflowed (a too close to zero)",
                    0.0,
                )
        return Solution(
            np.array(ub),
            Status.OPTIMAL,
            active,
            {},
            0.0,
            "closed_form",
            Status.OPTIMAL,
            0.0,
            rv,
            "",
            "",
            self,
            ul,
            uref,
        )

    def _qp(
        self, rows: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None, u_h: Any
    ) -> Solution:
        kern = self._kernel
        self._load(kern, rows, ul, uref)
        res = kern.solve_raw()
        if res[1] is not None:
            return self._accept(kern, res, rows, ul, uref, "", self.backend_name)
        status, _, message, solve_time = res
        if status is Status.INFEASIBLE:
            return self._policy_infeasible(rows, ul, uref, u_h, status, message, solve_time)
        return self._failure(rows, ul, uref, u_h, status, message, solve_time)

    def _load(
        self, kern: Any, rows: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None
    ) -> None:
        """Write the step's numbers into a kernel's arrays."""
        m = self.m
        if kern.row_pack is not None:  # one row, contiguous in the conic's buffer
            a, b = rows[0]
            sc = _row_scale(a, b)
            kern.row_pack(kern.row_mv, 0, *[ak / sc for ak in a])
            kern.h[0] = b / sc
        else:
            G = kern.G
            h = kern.h
            for j, (a, b) in enumerate(rows):
                sc = _row_scale(a, b)
                G[j, :m] = [ak / sc for ak in a]
                h[j] = b / sc
            for col, j in enumerate(kern.slack_rows):  # the slack stays in its row's own units
                a, b = rows[j]
                G[j, m + col] = -1.0 / _row_scale(a, b)
        if uref is not None:
            d = [c - r for c, r in zip(ul, uref)]
            Wl = self._Wl
            for i in range(m):
                acc = 0.0
                for wik, dk in zip(Wl[i], d):
                    acc += wik * dk
                kern.q[i] = 2.0 * acc
                kern.q_list[i] = 2.0 * acc
        if self.limits is not None:
            lo, hi = self.limits
            kern.lb[:m] = [a - c for a, c in zip(lo, ul)]
            kern.ub[:m] = [a - c for a, c in zip(hi, ul)]

    def _accept(
        self,
        kern: Any,
        res: Any,
        rv: list[tuple[list[float], float]],
        ul: list[float],
        uref: list[float] | None,
        policy: str,
        backend: str,
    ) -> Solution:
        """Check the backend's x against the rows and bounds; build the Solution.

        ``res`` is a kernel's ``(status, x, message, solve_time)``.
        """
        status, x, message, solve_time = res
        m = self.m
        k = len(x)
        ubv = x[:m]
        slack_rows = kern.slack_rows
        tol = 10.0 * kern.backend.tolerance
        names = self.row_names
        if self.r == 1 and not slack_rows and self.limits is None:  # the paper's one-row QP
            a, b = rv[0]
            sc = _row_scale(a, b)
            acc = -b
            aa = 0.0
            ga = 0.0
            gscale = 1.0
            g = []
            for Prow, qi in zip(kern.P_list, kern.q_list):
                gi = qi
                for pij, xj in zip(Prow, x):
                    gi += pij * xj
                g.append(gi)
                if abs(gi) + abs(qi) > gscale:
                    gscale = abs(gi) + abs(qi)
            for ak, uk, gk in zip(a, ubv, g):
                acc += ak * uk
                aa += ak * ak
                ga += ak * gk
            viol = acc / sc
            if viol >= -tol and aa > 0.0:  # active: g + lam a = 0 with lam >= 0
                lam = -ga / aa
                kkt = max(abs(gk + lam * ak) for gk, ak in zip(g, a))
                lam_ok = lam * sc >= -tol * gscale
                active: list[str] = [names[0]]
            else:
                kkt = max(abs(gk) for gk in g)
                lam_ok = True
                active = []
            backend_status = status
            if viol > tol:
                status = Status.OPTIMAL_INACCURATE
                message = (f"{message}; " if message else "") + (
                    f"claimed optimal but violates a row or bound by {viol:.3g} > 10 * tolerance"
                )
            elif kkt > tol * gscale or not lam_ok:
                status = Status.OPTIMAL_INACCURATE
                message = (f"{message}; " if message else "") + (
                    f"claimed optimal but is not: stationarity residual {kkt / gscale:.3g} (relative) "
                    "against 10 * tolerance"
                )
            if policy == "relax" and status is Status.OPTIMAL:  # an inaccurate verdict is kept
                status = Status.RELAXED
            return Solution(np.array(ubv), status, tuple(active), {}, 0.0, backend, backend_status,
                            solve_time, rv, policy, message, self, ul, uref)
        worst = 0.0
        active = []
        normals: list[list[float]] = []  # outward normals (in x) of the active constraints
        sig = [0.0] * self.r
        for col, j in enumerate(slack_rows):
            sig[j] = max(x[m + col], 0.0)
        for j, (a, b) in enumerate(rv):
            acc = -b - sig[j]
            for ak, uk in zip(a, ubv):
                acc += ak * uk
            sc = _row_scale(a, b)
            viol = acc / sc
            if viol > worst:
                worst = viol
            if viol >= -tol:
                active.append(names[j])
                nrm = [ak / sc for ak in a] + [0.0] * (k - m)
                for col, jj in enumerate(slack_rows):
                    if jj == j:
                        nrm[m + col] = -1.0 / sc
                normals.append(nrm)
        slack: dict[str, float] = {}
        penalty = 0.0
        for col, j in enumerate(slack_rows):
            sj = sig[j]
            slack[names[j]] = sj
            rho = kern.slack_weights[col]
            penalty += rho * sj * sj if kern.slack_kind == "l2" else rho * (sj + _L1_REG * sj * sj)
            if x[m + col] <= tol:  # sigma >= 0 active
                nrm = [0.0] * k
                nrm[m + col] = -1.0
                normals.append(nrm)
        if self.limits is not None:
            for i, (lo, hi, c) in enumerate(zip(self.limits.lower, self.limits.upper, ul)):
                u = c + ubv[i]
                if lo > -_INF:
                    worst = max(worst, (lo - u) / max(1.0, abs(lo)))
                    if u - lo <= tol * max(1.0, abs(lo)):
                        active.append(f"u_min[{i}]")
                        nrm = [0.0] * k
                        nrm[i] = -1.0
                        normals.append(nrm)
                if hi < _INF:
                    worst = max(worst, (u - hi) / max(1.0, abs(hi)))
                    if hi - u <= tol * max(1.0, abs(hi)):
                        active.append(f"u_max[{i}]")
                        nrm = [0.0] * k
                        nrm[i] = 1.0
                        normals.append(nrm)
        # optimality, not only feasibility: P x + q + sum_j lambda_j n_j = 0 with lambda >= 0
        g = []
        gscale = 1.0
        for Prow, qi in zip(kern.P_list, kern.q_list):
            acc = qi
            for pij, xj in zip(Prow, x):
                acc += pij * xj
            g.append(acc)
            ai = abs(acc) + abs(qi)
            if ai > gscale:
                gscale = ai
        kkt, lam_min = _stationarity(g, normals)
        kkt_bad = kkt > tol * gscale or lam_min < -tol * gscale
        backend_status = status
        if not worst <= tol:
            status = Status.OPTIMAL_INACCURATE
            message = (f"{message}; " if message else "") + (
                f"claimed optimal but violates a row or bound by {worst:.3g} > 10 * tolerance"
            )
        elif kkt_bad:
            status = Status.OPTIMAL_INACCURATE
            message = (f"{message}; " if message else "") + (
                f"claimed optimal but is not: stationarity residual {kkt / gscale:.3g}, "
                f"smallest multiplier {lam_min / gscale:.3g} (relative) against 10 * tolerance"
            )
        if policy == "relax" and status is Status.OPTIMAL:  # an inaccurate verdict is kept
            status = Status.RELAXED
        return Solution(
            np.array(ubv),
            status,
            tuple(active),
            slack,
            penalty,
            backend,
            backend_status,
            solve_time,
            rv,
            policy,
            message,
            self,
            ul,
            uref,
        )

    def _accept_fused(self, o: tuple[float, ...], ul: list[float], uref: list[float] | None) -> Solution:
        """The Solution of a fused step; its optimality check ran in the compiled graph."""
        m, lo0, up0, ka = self._fused.layout
        if o[m] == 1.0 and o[m + 1] == 1.0:
            status = Status.OPTIMAL
            message = "fused"
        else:
            status = Status.OPTIMAL_INACCURATE
            message = (
                f"fused; claimed optimal but is not: row violation {o[ka - 4]:.3g}; relative to the "
                f"gradient: stationarity residual {o[ka - 3]:.3g}, multiplier {o[ka - 2]:.3g}, "
                f"complementarity {o[ka - 1]:.3g}; against 10 * tolerance"
            )
        if self.limits is None:
            active: tuple[str, ...] = self._row0 if o[m + 2] == 1.0 else ()
        else:
            act = list(self._row0) if o[m + 2] == 1.0 else []
            act += [f"u_min[{k}]" for k in range(m) if o[lo0 + k] == 1.0]
            act += [f"u_max[{k}]" for k in range(m) if o[up0 + k] == 1.0]
            active = tuple(act)
        return Solution(np.array(o[:m]), status, active, {}, 0.0, self.backend_name, Status.OPTIMAL,
                        self._fused.last_time, [(list(o[ka : ka + m]), o[ka + m])], "", message, self, ul,
                        uref)

    def _policy_infeasible(
        self,
        rv: list[tuple[list[float], float]],
        ul: list[float],
        uref: list[float] | None,
        u_h: Any,
        status: Status,
        message: str,
        solve_time: float,
    ) -> Solution:
        policy = self.infeasible
        if policy == "relax":
            return self._relax(rv, ul, uref, message)
        if policy == "human":
            return self._human(
                rv, ul, uref, u_h, status, f"infeasible ({message}): the human input applied", solve_time
            )
        rows = self._diagnose(self._assemble(self._named(rv), ul, uref))
        raise InfeasibleError(
            f"{self.name}: the QP is infeasible ({message}); "
            f"conflicting: {', '.join(rows) or '(none found)'}",
            rows=rows,
            status=Status.INFEASIBLE,
            backend=self.backend_name,
        )

    def _relax(
        self, rv: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None, message: str
    ) -> Solution:
        if not self._relax_idx:
            rows = self._diagnose(self._assemble(self._named(rv), ul, uref))
            raise InfeasibleError(
                f"{self.name}: infeasible and every row is hard; conflicting: {', '.join(rows)}",
                rows=rows,
                status=Status.INFEASIBLE,
                backend=self.backend_name,
            )
        kern = self._relax_kernel  # built with the shield (never inside the control loop)
        self._load(kern, rv, ul, uref)
        res = kern.solve_raw()
        if res[1] is not None:
            sol = self._accept(kern, res, rv, ul, uref, "relax", kern.backend.name)
            relaxed = f"infeasible ({message}); relaxed: " + ", ".join(
                f"{k} by {v:.3g}" for k, v in sol.slack.items() if v > 0
            )
            # keep the optimality check's verdict: an inaccurate relaxed answer stays
            # OPTIMAL_INACCURATE (and meets ``on_inaccurate``), its reason appended
            sol._replace(
                message=f"{relaxed}; {sol.message}" if sol.message else relaxed,
                backend_status=Status.INFEASIBLE,
            )
            return sol
        if res[0] is not Status.INFEASIBLE:  # the relaxed QP itself failed: a solver failure
            return self._failure(rv, ul, uref, None, res[0], f"relaxed QP: {res[2]}", res[3])
        rows = self._diagnose(self._assemble(self._named(rv), ul, uref))
        raise InfeasibleError(
            f"{self.name}: infeasible even with every non-hard row relaxed; the hard rows conflict "
            f"with the input limits: {', '.join(rows)}",
            rows=rows,
            status=res[0],
            backend=kern.backend.name,
        )

    def _human(
        self,
        rv: list[tuple[list[float], float]],
        ul: list[float],
        uref: list[float] | None,
        u_h: Any,
        status: Status,
        message: str,
        solve_time: float,
    ) -> Solution:
        if u_h is None:
            raise InvalidInputError("u_h", None, "the human's input: the 'human' policy applies it")
        uh = as_float_list("u_h", u_h, self.m)
        if self.limits is not None:
            uh = [min(max(v, lo), hi) for v, lo, hi in zip(uh, self.limits.lower, self.limits.upper)]
        ubv = [v - c for v, c in zip(uh, ul)]
        return Solution(
            np.array(ubv),
            Status.FALLBACK,
            (),
            {},
            0.0,
            "policy:human",
            status,
            solve_time,
            rv,
            "human",
            message,
            self,
            ul,
            uref,
        )

    def _failure(
        self,
        rv: list[tuple[list[float], float]],
        ul: list[float],
        uref: list[float] | None,
        u_h: Any,
        status: Status,
        message: str,
        solve_time: float,
    ) -> Solution:
        if self.on_failure == "human":
            return self._human(
                rv, ul, uref, u_h, status, f"backend failed ({status.name}: {message})", solve_time
            )
        raise SolverError(
            f"{self.name}: backend {self.backend_name!r} failed: {status.name} ({message})",
            status=status,
            backend=self.backend_name,
        )

    def __repr__(self) -> str:
        return (
            f"Shield(rows={self.row_names!r}, m={self.m}, objective={self.objective!r}, "
            f"backend={self.backend_name!r}, limits={self.limits is not None}, soft={sorted(self.soft)!r}, "
            f"infeasible={self.infeasible!r})"
        )


def _stationarity(g: list[float], normals: list[list[float]]) -> tuple[float, float]:
    """``(max |g + N^T lam|, min lam)`` for the least-squares multipliers of the active normals."""
    if not normals:
        return max(abs(v) for v in g), 0.0
    if len(normals) == 1:
        n = normals[0]
        nn = 0.0
        gn = 0.0
        for nk, gk in zip(n, g):
            nn += nk * nk
            gn += nk * gk
        lam = -gn / nn if nn > 0.0 else 0.0
        return max(abs(gk + lam * nk) for gk, nk in zip(g, n)), lam
    N = np.array(normals)
    lam, *_ = np.linalg.lstsq(N.T, -np.array(g), rcond=None)
    r = np.array(g) + N.T @ lam
    return float(np.abs(r).max()), float(lam.min())


def _row_scale(a: Any, b: float) -> float:
    """``max(max|a|, |b|)``, 1 for a zero row: the equilibration factor of a row.

    Rows are divided by it before a QP backend sees them, which leaves the feasible set
    unchanged and keeps far-inactive rows (huge ``b`` at small ``a``, e.g. near the region's
    centre) from stalling interior-point solvers.
    """
    sc = b if b > 0.0 else -b
    for ak in a:
        if ak > sc:
            sc = ak
        elif -ak > sc:
            sc = -ak
    return sc if sc > 0.0 else 1.0


def _flist(v: Any) -> list[float] | None:
    """A 1-D float64 array or a list/tuple of finite floats as a list, else None (slow path)."""
    t = type(v)
    if t is list and len(v) == 2:
        a, b = v
        if type(a) is float and type(b) is float and _isfinite(a + b):
            return v
        return None
    if t is np.ndarray:
        if v.dtype is not _F64 or v.ndim != 1:
            return None
        out = v.tolist()
    elif t is list or t is tuple:
        for e in v:
            if type(e) is not float:
                return None
        out = list(v) if t is tuple else v
    else:
        return None
    if not out or not _isfinite(sum(out)):
        return None
    return out


AUTO_PREFERENCE: tuple[str, ...] = ("casadi_daqp", "daqp_native", "osqp_native")
"""The shield's own order for ``backend="auto"`` when the closed form does not apply: the
fused/conic path of ``casadi_daqp`` is the fastest step measured (``benchmarks/bench_shield.py``),
then the persistent native workspaces; after these, the registry's order."""


def _fastest_general() -> str:
    """The fastest installed backend for a general shield QP (see :data:`AUTO_PREFERENCE`)."""
    from . import solvers

    avail = solvers.available_backends()
    for name in AUTO_PREFERENCE:
        if name in avail:
            return name
    for name in avail:
        if name != "closed_form":
            return name
    raise SolverError(
        "no QP backend is installed (osqp and clarabel are core dependencies)"
    )  # pragma: no cover

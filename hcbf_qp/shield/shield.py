r"""The :class:`Shield` facade: built once from row sources and options, stepped per control step.

The parts it composes, each a module of its own: :mod:`~hcbf_qp.shield.limits` (validated input
limits), :mod:`~hcbf_qp.shield.assemble` (rows, limits and slacks into the QP, kernels filled
in place), the backends (:mod:`hcbf_qp.solvers`) or the closed form, the compiled fused step
(:mod:`hcbf_qp.fused`), :mod:`~hcbf_qp.shield.verdict` (every answer through
:mod:`hcbf_qp.certificate`), :mod:`~hcbf_qp.shield.policies` (raise / relax / human) and
:mod:`~hcbf_qp.shield.solution`. The maths and the policies' guarantees are in
:mod:`hcbf_qp.shield`.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from .._recipe import check_picklable
from .._validate import as_array, as_float, as_float_list, check_choice
from ..errors import (
    CopyError,
    InvalidInputError,
    OutOfRangeError,
    ShapeError,
    SolverError,
    UnknownNameError,
    UnsupportedProblemError,
)
from ..qp import QPProblem, Status, diagnose_infeasibility
from ..rows import as_row_source, check_parameter_names, scalar_input
from . import policies, verdict
from .assemble import Layout, assemble, floats_fast, load, make_kernel, zero_row
from .limits import InputLimits
from .solution import RowValue, Solution

__all__ = ["AUTO_PREFERENCE", "FAILURE_POLICIES", "INACCURATE_POLICIES", "OBJECTIVES", "POLICIES",
           "SLACK_KINDS", "Shield"]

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
        source with several rows names them ``name[k]``. A bare
        :class:`~hcbf_qp.barrier.SymbolicBarrier` is wrapped in the row its relative degree
        calls for, with a warning saying which (:func:`hcbf_qp.rows.as_row_source`).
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
        Rows the ``"relax"`` policy never relaxes (e.g. obstacle avoidance); a list or tuple
        of row names (a bare string is refused, not read letter by letter).
    slack_kind : {"l2", "l1"}
        The penalty shape of ``soft`` rows.
    relax_weight : float, optional
        :math:`\rho` of the ``"relax"`` policy's slacks (exact l1 penalty, per unit of
        violation in each row's own units). Default: derived at each relaxed step from the
        problem's own scale (:func:`~hcbf_qp.shield.assemble.relax_weights`: a hundred times
        the largest multiplier an input of the problem's scale could need), so that it holds
        whatever the units (newtons or m/s).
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
    shared : sequence of str or "all"
        Parameter names that several sources may declare, one value reaching all of them (e.g.
        the region's centre seen by two rows); any other name declared twice is refused
        (:func:`hcbf_qp.rows.check_parameter_names`). ``"all"`` shares every name.

    Raises
    ------
    InvalidInputError
        Inconsistent sources, unknown row names in ``soft`` / ``hard``, bad weights, a parameter
        name declared by two sources and not ``shared``.
    UnsupportedProblemError
        ``backend="closed_form"`` with more than one row, input limits or slack.
    SolverNotAvailableError
        The backend is not installed (the message has the install command).

    Notes
    -----
    **Threads.** A shield is safe to call from several threads: :meth:`step` and :meth:`build`
    hold the shield's own lock (a ``threading.RLock``) while they use its workspaces (the
    sources' bound buffers, the kernels, the fused Function), so concurrent answers equal
    sequential ones. Calls on one shield are serialised; for parallel throughput build one
    shield per thread (they share nothing but the row sources, so give each its own sources
    too: a source shared by two shields stepped at once is not protected). The lock's cost is
    part of the step time ``benchmarks/bench_shield.py`` reports.

    **Copies.** ``copy.deepcopy`` and ``pickle`` rebuild the shield from what built it (the
    constructor's arguments; the compiled workspaces are never copied). Its row sources must
    support the same: :class:`~hcbf_qp.region.Region` and :class:`~hcbf_qp.region.RegionLaw`
    do (pickling needs a region function defined at module level, or a built-in region); a
    source that does not raises :class:`~hcbf_qp.errors.CopyError`.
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
        relax_weight: float | None = None,
        backend: str = "auto",
        backend_options: Mapping[str, Any] | None = None,
        infeasible: Policy = "raise",
        on_failure: str = "raise",
        on_inaccurate: str = "accept",
        name: str = "shield",
        shared: Any = (),
    ) -> None:
        self._recipe = (barriers, dict(shared=shared,
            m=m, objective=objective, weight=weight, input_limits=input_limits, soft=soft, hard=hard,
            slack_kind=slack_kind, relax_weight=relax_weight, backend=backend,
            backend_options=backend_options,
            infeasible=infeasible, on_failure=on_failure, on_inaccurate=on_inaccurate, name=name,
        ))
        self._lock = threading.RLock()
        # bound once: an explicit acquire/release costs about half a `with` block per step
        self._acquire = self._lock.acquire
        self._release = self._lock.release
        from ..barrier import SymbolicBarrier

        if hasattr(barriers, "rows") or isinstance(barriers, SymbolicBarrier):
            barriers = (barriers,)
        sources = tuple(as_row_source(s) for s in barriers)  # issue 16: a bare barrier, wrapped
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
        self.relax_weight = None if relax_weight is None else as_float("relax_weight", relax_weight,
                                                                         positive=True)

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
        if isinstance(hard, (str, bytes)) or not isinstance(hard, (Sequence, set, frozenset)):
            raise ShapeError("hard", hard, "a list or tuple of row names, e.g. ['circle']",
                             "a string is one name, not a sequence of names" if isinstance(hard, str) else "")
        hard_t = tuple(hard)
        for key in hard_t:
            if not isinstance(key, str):
                raise ShapeError("hard", hard, "row names (str)", f"got {key!r}")
            if key not in self.row_names:
                raise UnknownNameError("hard", key, "a row name: " + ", ".join(self.row_names))
        self.hard = hard_t

        # parameters: every source's names, and which source takes which
        self.shared = check_parameter_names(sources, shared)  # issue 16: no silent collision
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
        self._P_list = (2.0 * self.W).tolist()  # the objective's Hessian, for the certificate
        self._q0 = [0.0] * m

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

        w_max = float(np.linalg.eigvalsh(self.W)[-1])
        Wn = self.W / w_max
        self._layout = Layout(m, self.r, self.W, self._Wl, w_max, self.row_names, self.limits, Wn,
                              Wn.tolist())
        self._Pn_list = (2.0 * Wn).tolist()  # the Hessian the backends see (normalised)
        self._pmax = float(np.abs(2.0 * self.W).max())  # max|P|, for the certificate's scale
        self._pmax_n = float(np.abs(2.0 * Wn).max())
        self._pdiag = (2.0 * np.diag(self.W)).tolist() if self._W_diag else None  # diagonal P: a shortcut
        self._pdiag_n = (2.0 * np.diag(Wn)).tolist() if self._W_diag else None

        # backend
        from .. import solvers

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
            self._kernel = make_kernel(self._backend, self._layout, tuple(self._soft_idx), dict(soft),
                                       self.slack_kind)
        self._tol = 10.0 * self.tolerance
        self._row0 = (self.row_names[0],)
        self._min_norm = self.objective == "min_norm"
        self._fused = self._make_fused()
        self._relax_idx: tuple[int, ...] = tuple(j for j, nm in enumerate(self.row_names) if nm not in hard_t)
        self._relax_kernel: Any = None
        self._relax_tol = self._tol
        if self.infeasible == "relax" and self._relax_idx:
            self._relax_kernel = self._build_relax_kernel()
            self._relax_tol = 10.0 * float(self._relax_kernel.backend.tolerance)

    # -- construction helpers -------------------------------------------------

    def _make_fused(self) -> Any:
        """The compiled step, where it applies (else None: the general path).

        On ``daqp_native`` / ``osqp_native``: :class:`~hcbf_qp.fused_native.FusedNativeQP` (the rows
        compiled into the native workspace's buffers). On a CasADi conic: a lone RegionLaw row
        without input limits: :class:`~hcbf_qp.fused.FusedRegionQP`; every other shield whose
        sources are all :func:`~hcbf_qp.fused_rows.fusable` (a RegionLaw in limits too: its
        certificate is computed in the graph): :class:`~hcbf_qp.fused_rows.FusedRowsQP`.
        ``self._fused_verdict`` is the matching certificate step of :mod:`~hcbf_qp.shield.verdict`.
        """
        from ..region import RegionLaw
        from ..solvers.casadi_conic import _CasadiConicBackend

        self._fused_verdict: Any = verdict.fused
        self.fused_error = ""
        """Why a shield on a CasADi conic or native DAQP/OSQP backend has no fused step (empty when it
        has one)."""
        if self._closed:
            return None
        if not isinstance(self._backend, _CasadiConicBackend):  # daqp_native, osqp_native: rows compiled
            from ..fused_native import NATIVE_BACKENDS, FusedNativeQP, native_fusable

            if self.backend_name not in NATIVE_BACKENDS:
                return None
            self.fused_error = native_fusable(self)
            if self.fused_error:
                return None
            self._fused_verdict = verdict.fused_native  # its compiled certificate's verdict read
            return FusedNativeQP(self)
        if len(self.sources) == 1 and isinstance(self.sources[0], RegionLaw) and not self.soft \
                and self.limits is None:
            from ..fused import FusedRegionQP

            limits = None if self.limits is None else (self.limits.lower, self.limits.upper)
            be = self._backend
            return FusedRegionQP(
                self.sources[0], be.plugin, dict(be.options), self._layout.Wn, limits,
                self.objective == "reference",
                quiet_setup=be.quiet_setup, quiet_calls=be.quiet_calls,
            )
        from ..fused_rows import FusedRowsQP, fusable

        if not fusable(self.sources):
            self.fused_error = "a row source of a kind the fused step does not compile"
            return None
        if self.n is None:
            self.fused_error = "the row sources do not agree on the state dimension"
            return None
        try:
            fr = FusedRowsQP(self)
        except (RuntimeError, ValueError, NotImplementedError, TypeError) as exc:  # the general path
            self.fused_error = f"{type(exc).__name__}: {exc}"
            return None
        self._fused_verdict = verdict.fused_rows
        return fr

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
            from .. import solvers

            self._backend = solvers.get_backend(_fastest_general())
        idx = tuple(sorted(set(self._relax_idx) | set(self._soft_idx)))
        rho = 1.0 if self.relax_weight is None else self.relax_weight  # None: written per step
        weights = {self.row_names[j]: self.soft.get(self.row_names[j], rho) for j in idx}
        return make_kernel(self._backend, self._layout, idx, weights, "l1")

    # -- per step -----------------------------------------------------------

    def _vectors(self, x: Any, u_c: Any) -> tuple[list[float], list[float]]:
        xl = floats_fast(x)
        if xl is None or (self.n is not None and len(xl) != self.n):
            xl = as_float_list("x", x, self.n)
        ul = floats_fast(u_c)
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
        if self.m == 1:  # issue 16: plain numbers for a one-input system
            u_c, u_ref = scalar_input("u_c", u_c, 1), scalar_input("u_ref", u_ref, 1)
        with self._lock:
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
        rows: Any,
        ul: list[float],
        uref: list[float] | None,
        slack_rows: tuple[int, ...] | None = None,
        weights: dict[str, float] | None = None,
        kind: str | None = None,
    ) -> QPProblem:
        return assemble(
            self._layout, rows, ul, uref, tuple(self._soft_idx) if slack_rows is None else slack_rows,
            self.soft if weights is None else weights, self.slack_kind if kind is None else kind,
        )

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
            Its own copies of the inputs (the caller may reuse their lists).
        """
        t0 = _perf()
        self._acquire()  # the lock, without a `with` block (the step's fixed cost is a budget, issue #10)
        try:
            if self.m == 1:  # issue 16: plain numbers for a one-input system
                u_c, u_ref, u_h = (scalar_input("u_c", u_c, 1), scalar_input("u_ref", u_ref, 1),
                                   scalar_input("u_h", u_h, 1))
            xl = floats_fast(x)
            if xl is None or (self.n is not None and len(xl) != self.n):
                xl = as_float_list("x", x, self.n)
            ul = floats_fast(u_c)
            if ul is None or len(ul) != self.m:
                ul = as_float_list("u_c", u_c, self.m)
            if u_ref is None and self._min_norm:
                uref = None
            else:
                uref = self._u_ref(u_ref)
            plain = type(params) is dict and type(rates) is dict
            fused = self._fused
            sol = None
            if fused is not None and plain:
                res = fused(xl, ul, params, rates, uref)
                if res is not None:
                    sol = self._fused_verdict(self, res, ul, uref)
            if sol is None:
                fast = self._fast_rows
                if fast is not None and plain:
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
                sol = policies.on_inaccurate(self, sol, ul, uref, u_h)
        finally:
            self._release()
        sol.total_time = _perf() - t0
        return sol

    # -- the two solve paths -------------------------------------------------

    def _named(self, rows: list[tuple[list[float], float]]) -> tuple[RowValue, ...]:
        return tuple(RowValue(nm, tuple(a), b) for nm, (a, b) in zip(self.row_names, rows))

    def _closed_form(
        self, rows: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None, u_h: Any
    ) -> Solution:
        r"""Exact one-row solution, certified like a backend's answer.

        .. math::

            u_b = d - \frac{\max(0, a d - b)}{a W^{-1} a^\top} W^{-1} a^\top,\qquad
            \lambda = \frac{2\max(0, a d - b)}{a W^{-1} a^\top}
        """
        a, b = rows[0]
        m = self.m
        if uref is None and self._W_identity:  # the paper's min ||u_b||^2: u_b = (b / a.a) a if b < 0
            if not b < 0.0:
                return verdict.closed_form(self, [0.0] * m, 0.0, rows, ul, self._q0, uref)
            aa = 0.0
            for ak in a:
                aa += ak * ak
            if aa > 0.0:
                c = b / aa
                ub = [c * ak for ak in a]
                if _isfinite(c) and _isfinite(sum(ub)):  # no inf/NaN (a huge finite sum: the loop below)
                    return verdict.closed_form(self, ub, -2.0 * c, rows, ul, self._q0, uref)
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
        if viol <= 0.0:
            ub = d
            lam = 0.0
        elif awa == 0.0:  # a = 0 and b < a.d: no correction satisfies the row
            return policies.on_infeasible(self, rows, ul, uref, u_h, Status.INFEASIBLE, "a = 0 with b < 0",
                                          0.0)
        else:
            c = viol / awa
            ub = [dk - c * wak for dk, wak in zip(d, wa)]
            lam = 2.0 * c
        for v in ub:
            if not _isfinite(v) or not _isfinite(lam):
                return policies.on_failure(self, rows, ul, uref, u_h, Status.NUMERICAL_ERROR,
                                           "the closed form overflowed (a too close to zero)", 0.0)
        q = self._q0 if uref is None else [-2.0 * sum(w * dk for w, dk in zip(row, d)) for row in self._Wl]
        return verdict.closed_form(self, ub, lam, rows, ul, q, uref)

    def _qp(
        self, rows: list[tuple[list[float], float]], ul: list[float], uref: list[float] | None, u_h: Any
    ) -> Solution:
        kern = self._kernel
        load(kern, self._layout, rows, ul, uref)
        res = kern.solve_raw()
        status, x, message, solve_time = res
        if x is not None:
            lim = self.limits
            cert = verdict.kernel_certificate(kern, x, rows, None if lim is None else lim.lower,
                                              None if lim is None else lim.upper, ul, self._tol)
            if not cert.ok and cert.primal > cert.tol:
                j = zero_row(rows)
                if j is not None:  # 0 . u_b <= b < 0: infeasible whatever the backend claimed
                    return policies.on_infeasible(
                        self, rows, ul, uref, u_h, Status.INFEASIBLE,
                        f"row {self.row_names[j]!r} is 0 . u_b <= {rows[j][1]:.3g} < 0 "
                        f"(L_g h = 0); the backend claimed {status.name}", solve_time)
            return verdict.kernel(self, kern, res, cert, rows, ul, uref, "", self.backend_name)
        if status is Status.INFEASIBLE:
            return policies.on_infeasible(self, rows, ul, uref, u_h, status, message, solve_time)
        return policies.on_failure(self, rows, ul, uref, u_h, status, message, solve_time)

    # -- copies -----------------------------------------------------------------

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the recipe (the constructor's arguments), never the compiled workspaces."""
        barriers, kwargs = self._recipe
        check_picklable(f"Shield {self.name!r}", (barriers, kwargs))
        return (_rebuild, (type(self), barriers, kwargs))

    def __deepcopy__(self, memo: dict[int, Any]) -> Shield:
        barriers, kwargs = self._recipe
        try:
            barriers, kwargs = copy.deepcopy((barriers, kwargs), memo)
        except CopyError:
            raise
        except Exception as exc:
            raise CopyError(
                f"Shield {self.name!r}: a row source cannot be copied ({type(exc).__name__}: {exc}); "
                "build a new Shield from fresh sources instead"
            ) from exc
        return type(self)(barriers, **kwargs)

    def __repr__(self) -> str:
        return (
            f"Shield(rows={self.row_names!r}, m={self.m}, objective={self.objective!r}, "
            f"backend={self.backend_name!r}, limits={self.limits is not None}, soft={sorted(self.soft)!r}, "
            f"infeasible={self.infeasible!r})"
        )


def _rebuild(cls: Any, barriers: Any, kwargs: dict[str, Any]) -> Any:
    return cls(barriers, **kwargs)


AUTO_PREFERENCE: tuple[str, ...] = ("casadi_daqp", "daqp_native", "osqp_native")
"""The shield's own order for ``backend="auto"`` when the closed form does not apply: the
fused/conic path of ``casadi_daqp`` is the fastest step measured (``benchmarks/bench_shield.py``),
then the persistent native workspaces; after these, the registry's order."""


def _fastest_general() -> str:
    """The fastest installed backend for a general shield QP (see :data:`AUTO_PREFERENCE`)."""
    from .. import solvers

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

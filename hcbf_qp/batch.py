r"""The batched shield: the CBF-QP of N states at once, each certified like a single step.

For every state :math:`n` the same QP as :meth:`hcbf_qp.shield.Shield.step`,

.. math::

    \min_{u_b}\ \|u_b - d_n\|_W^2 \quad\text{s.t.}\quad a_{nj} u_b \le b_{nj}\ (j < r),\qquad
    u_{min} - u_{c,n} \le u_b \le u_{max} - u_{c,n},

with :math:`d_n = 0` (``"min_norm"``) or :math:`d_n = u_{ref,n} - u_{c,n}` (``"reference"``),
is solved in numpy over all states together. A shield's ``soft`` rows carry a slack
:math:`\sigma_j \ge 0` each, :math:`a_{nj} u_b - \sigma_j \le b_{nj}`, with the shield's penalty
(``l2`` or ``l1``): the QP in :math:`(u_b, \sigma)` (:meth:`BatchShield._problem`), its slacks in
:attr:`BatchSolution.slack`.

Method
------
*One row, no limits* (the paper's law): the closed form, :mod:`hcbf_qp.batch_closed_form`.
*Otherwise*: a vectorised enumeration of the active sets of at most two constraints, each
answer checked by the shield's KKT certificate in arrays, :mod:`hcbf_qp.batch_active_set`. A
state the certificate does not accept is solved by the single-step
:class:`~hcbf_qp.shield.Shield` (its backend, its certificate, its status). The rows of a
shield's sources come in arrays (:mod:`hcbf_qp.batch_rows`; a ``RegionLaw``'s from
:mod:`hcbf_qp.region_law_batch`), and the answers in a :class:`BatchSolution`
(:mod:`hcbf_qp.batch_result`). Every name of those modules that was defined here before is
still importable from here.

Statuses
--------
One :class:`~hcbf_qp.qp.Status` per state: ``OPTIMAL`` (certified here, or by the single
step), or the single step's verdict (``OPTIMAL_INACCURATE``, ``RELAXED``, ``FALLBACK``); a
state whose single step raised :class:`~hcbf_qp.errors.InfeasibleError` or
:class:`~hcbf_qp.errors.SolverError` is reported ``INFEASIBLE`` (or the error's status) with
``u_b = 0`` and the message in :attr:`BatchSolution.messages`: check
:attr:`BatchSolution.ok` before applying ``u_b``. Where the single step would raise
(``infeasible="raise"``), a state with a row that no input within the limits satisfies is
reported ``INFEASIBLE`` by the batch itself, without the single step.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .batch_active_set import (
    _CHUNK2,
    _PAIR_DET,
    _certify,
    _finish,
    _pairs,
    _Problem,
    _stage1,
    _stage2,
    _stage15,
)
from .batch_args import _limits, _real, _tolerance, _weight
from .batch_closed_form import _CHUNK, _closed_form
from .batch_result import _CODE, _OPTIMAL, STATUSES, BatchSolution
from .batch_rows import _Shared, per_state_all, per_state_value, source_rows
from .errors import InvalidInputError, NonFiniteInputError, ShapeError, SolverError
from .qp import Status

__all__ = ["STATUSES", "BatchShield", "BatchSolution", "solve_batch"]

# Defined here before the split into batch_* modules (issue 12): still importable from here.
_per_state = per_state_value
_per_state_all = per_state_all
_REEXPORTED = (
    _CHUNK, _CHUNK2, _CODE, _OPTIMAL, _PAIR_DET, _Shared, _certify, _closed_form, _pairs, _stage1,
    _stage15, _stage2, NonFiniteInputError, SolverError, Status,
)


# ---------------------------------------------------------------------------
# raw arrays
# ---------------------------------------------------------------------------


class _RawRows:
    """A row source whose rows are its parameters (the single-step fallback of raw arrays)."""

    n = None

    def __init__(self, r: int, m: int) -> None:
        self.name = "row"
        self.m = m
        self.n_rows = r
        self.parameters = {"A": r * m, "b": r}
        self.rate_names: tuple[str, ...] = ()

    def row_values(
        self, x: Any, u_c: Any, params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        A, b = params["A"], params["b"]
        return [(A[j].tolist(), float(b[j])) for j in range(self.n_rows)]

    def rows(self, x: Any, u_c: Any, params: Mapping[str, Any], rates: Mapping[str, Any]) -> list[Any]:
        raise NotImplementedError  # pragma: no cover - the shield calls row_values


def solve_batch(
    A: Any,
    b: Any,
    *,
    u_c: Any = None,
    input_limits: Any = None,
    weight: Any = None,
    u_ref: Any = None,
    tolerance: float = 1e-12,
    backend: str = "auto",
) -> BatchSolution:
    r"""Solve the shield's QP for N states given as raw rows.

    Parameters
    ----------
    A : array_like, shape (N, r, m) or (N, m)
        Row normals :math:`a_{nj}` of the rows :math:`a_{nj} u_b \le b_{nj}` (``(N, m)``: one row).
    b : array_like, shape (N, r) or (N,)
        Right-hand sides.
    u_c : array_like, shape (N, m), optional
        Nominal inputs (for the limits and the reference objective); default 0.
    input_limits : InputLimits or (lower, upper), optional
        Limits on the applied input :math:`u_c + u_b`, shared by every state (as the shield's).
    weight : float, array_like (m,) or (m, m), optional
        :math:`W` (default the identity).
    u_ref : array_like, shape (N, m), optional
        Reference inputs: the objective :math:`\|u_c + u_b - u_{ref}\|_W^2` (default
        :math:`\|u_b\|_W^2`).
    tolerance : float
        The stated tolerance of the vectorised path; its certificate accepts at ``10 *
        tolerance`` (the shield's rule). Default 1e-12, the closed form's.
    backend : str
        The single-step shield's backend for the states the certificate refuses.

    Returns
    -------
    BatchSolution

    Raises
    ------
    InvalidInputError
        Shapes, non-finite values, bad limits or weight (before any work).
    """
    Aa = np.asarray(A, dtype=float) if not isinstance(A, (str, bytes)) else None
    if Aa is None or Aa.ndim not in (2, 3):
        raise ShapeError("A", A, "an array of shape (N, r, m) or (N, m)")
    if Aa.ndim == 2:
        Aa = Aa[:, None, :]
    N, r, m = Aa.shape
    if N == 0 or r == 0 or m == 0:
        raise ShapeError("A", A, "at least one state, one row and one input", f"got shape {Aa.shape}")
    Aa = _real("A", Aa, (N, r, m), "finite values of shape (N, r, m)")
    bb = np.asarray(b, dtype=float)
    if bb.ndim == 1 and r == 1:
        bb = bb[:, None]
    bb = _real("b", bb, (N, r), f"shape ({N}, {r}) (or ({N},) for one row)")
    uc = np.zeros((N, m)) if u_c is None else _real("u_c", u_c, (N, m), f"shape ({N}, {m})")
    W = _weight(weight, m)
    lim = _limits(input_limits, m)
    d = None if u_ref is None else _real("u_ref", u_ref, (N, m), f"shape ({N}, {m})") - uc
    tol = _tolerance(tolerance)
    prob = _Problem(Aa, bb, uc, lim, W, d, ("row",) if r == 1 else tuple(f"row[{j}]" for j in range(r)))
    shield: Any = None

    def single(n: int) -> Any:
        nonlocal shield
        if shield is None:
            from .shield import Shield

            shield = Shield(
                _RawRows(r, m),
                weight=W,
                input_limits=None if lim is None else (lim[0], lim[1]),
                objective="min_norm" if d is None else "reference",
                backend=backend,
            )
        params = {"A": Aa[n], "b": bb[n]}
        uref = None if u_ref is None else (d[n] + uc[n]).tolist()  # type: ignore[index]
        return shield.step([0.0], uc[n].tolist(), params, {}, u_ref=uref)

    return _finish(prob, tol, single, True)


# ---------------------------------------------------------------------------
# a shield's row sources
# ---------------------------------------------------------------------------


class BatchShield:
    r"""A :class:`~hcbf_qp.shield.Shield` applied to N states at once.

    Parameters
    ----------
    shield : Shield
        The single-step shield: its rows, weight, limits, objective and tolerance define the
        batch's QP and certificate, and it answers the states the batch's certificate refuses.
        ``soft`` rows get the shield's slacks (:meth:`_problem`).
    mode : {"auto", "jit", "serial"}
        How the mapped CasADi Functions of the rows are run: ``"jit"`` compiled to C,
        ``"serial"`` on CasADi's virtual machine (nothing compiled), ``"auto"`` (default) as
        :meth:`SymbolicBarrier.batch <hcbf_qp.barrier.SymbolicBarrier.batch>` for barrier rows
        (compiled on the first call) and :data:`hcbf_qp.region_law_batch.ROW_MODES` for a
        ``RegionLaw``'s (compiled once its region has served a million states). Every mode
        gives the same rows.

    Notes
    -----
    Every built-in row kind is evaluated for all states at once
    (:func:`hcbf_qp.batch_rows.source_rows`), each row the per-state ``row_values`` row bit for
    bit: :class:`~hcbf_qp.barrier.ZeroingBarrier`, :class:`~hcbf_qp.barrier.GrowthBarrier` and
    :class:`~hcbf_qp.clf.LyapunovRow` from :meth:`~hcbf_qp.barrier.SymbolicBarrier.batch` (one
    mapped CasADi call; a non-linear class-K through its own Function, mapped);
    :class:`~hcbf_qp.hocbf.HighOrderBarrier` from its packed chain Function, mapped; a
    :class:`~hcbf_qp.region.RegionLaw` from :func:`hcbf_qp.region_law_batch.row_arrays`; any of
    them under :class:`~hcbf_qp.formulation.sources.Renamed` parameters. Other sources (a
    :class:`~hcbf_qp.sampled.SampledMargin`, a user's own) are evaluated state by state with
    their ``row_values``. The mapped Functions are built once (cached on the source) and run
    through per-thread buffers (:mod:`hcbf_qp.batch_map`): BatchShields on different threads
    need no lock, even when they share their sources.
    """

    def __init__(self, shield: Any, *, mode: str = "auto") -> None:
        from ._validate import check_choice
        from .region_law_batch import ROW_MODES
        from .shield import Shield

        if not isinstance(shield, Shield):
            raise ShapeError("shield", shield, "a hcbf_qp.shield.Shield")
        self.shield = shield
        self.mode = check_choice("mode", mode, ROW_MODES)
        lim = shield.limits
        self._limits = None if lim is None else (np.array(lim.lower), np.array(lim.upper))
        self._tol = 10.0 * max(shield.tolerance, 1e-12)

    def _source_rows(
        self, src: Any, X: np.ndarray, UC: np.ndarray, p: Mapping[str, Any], rt: Mapping[str, Any]
    ) -> tuple[np.ndarray, np.ndarray]:
        """One source's rows at the N states (:func:`hcbf_qp.batch_rows.source_rows`)."""
        return source_rows(src, X, UC, p, rt, mode=self.mode)

    def step(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
        *,
        u_ref: Any = None,
    ) -> BatchSolution:
        r"""Filter N nominal inputs.

        Parameters
        ----------
        x : array_like, shape (N, n)
            The states.
        u_c : array_like, shape (N, m)
            The nominal inputs.
        params : mapping of str to array_like
            As :meth:`Shield.step`, each value per state (shape (N, dim), or (N,) for
            dimension 1) or shared (shape (dim,) or a float).
        rates : mapping of str to array_like
            Their rates, the same shapes.
        u_ref : array_like, shape (N, m), optional
            The reference inputs (``objective="reference"`` only).

        Returns
        -------
        BatchSolution
            Row names as the shield's, then the limits' ``u_min[k]`` / ``u_max[k]``.
        """
        sh = self.shield
        X = np.asarray(x, dtype=float)
        if X.ndim != 2 or (sh.n is not None and X.shape[1] != sh.n) or X.shape[0] == 0:
            raise ShapeError("x", x, f"an array of shape (N, {sh.n})")
        N = X.shape[0]
        X = _real("x", X, (N, None), f"shape ({N}, n)")
        UC = _real("u_c", u_c, (N, sh.m), f"shape ({N}, {sh.m})")
        if sh.objective == "reference":
            if u_ref is None:
                raise InvalidInputError("u_ref", None, "the reference inputs (objective='reference')")
            UR = _real("u_ref", u_ref, (N, sh.m), f"shape ({N}, {sh.m})")
            d = UR - UC
        else:
            if u_ref is not None:
                raise InvalidInputError("u_ref", u_ref, "None (objective='min_norm' takes no reference)")
            UR = None
            d = None
        ps = sh._split("params", params, sh._param_names, sh._src_params)
        rs = sh._split("rates", rates, sh._rate_names, sh._src_rates)
        blocks = [self._source_rows(src, X, UC, p, r) for src, p, r in zip(sh.sources, ps, rs)]
        A = np.concatenate([blk[0] for blk in blocks], axis=1)
        b = np.concatenate([blk[1] for blk in blocks], axis=1)
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            from .errors import NumericalRangeError

            raise NumericalRangeError("the batch's rows", "a row is not finite")
        prob = self._problem(A, b, UC, d)
        pm = params or {}
        rm = rates or {}
        pdims = {k: v for s in sh.sources for k, v in dict(s.parameters).items()}

        def single(n: int) -> Any:
            pn = {k: per_state_value(v, n, N, pdims.get(k, 1)) for k, v in pm.items()}
            rn = {k: per_state_value(v, n, N, pdims.get(k, 1)) for k, v in rm.items()}
            ur = None if UR is None else UR[n].tolist()
            return sh.step(X[n].tolist(), UC[n].tolist(), pn, rn, u_ref=ur)

        return _finish(prob, self._tol, single, self.shield.infeasible == "raise")

    def _problem(self, A: np.ndarray, b: np.ndarray, UC: np.ndarray, d: np.ndarray | None) -> _Problem:
        r"""The batch's QP; with soft rows, in :math:`(u_b, \sigma)` as the shield's.

        Soft row :math:`j` reads :math:`a_j u_b - \sigma_j \le b_j`, :math:`\sigma_j \ge 0` (the
        slack in the row's own units), and the objective gains :math:`\rho_j \sigma_j^2`
        (``slack_kind="l2"``) or :math:`\rho_j(\sigma_j + \epsilon\sigma_j^2)` (``"l1"``,
        :math:`\epsilon` = :data:`~hcbf_qp.shield.assemble.L1_REG`), i.e.
        :math:`\epsilon\rho_j(\sigma_j - d_j)^2` up to a constant with
        :math:`d_j = -1/(2\epsilon)`: the same minimiser as the shield's QP (whose objective is
        this one divided by :math:`w_{max}`).
        """
        sh = self.shield
        idx = tuple(sh._soft_idx)
        if not idx:
            return _Problem(A, b, UC, self._limits, sh.W, d, sh.row_names)
        from .shield.assemble import L1_REG

        N, r, m = A.shape
        ns = len(idx)
        k = m + ns
        A2 = np.zeros((N, r, k))
        A2[:, :, :m] = A
        for col, j in enumerate(idx):
            A2[:, j, m + col] = -1.0
        UC2 = np.zeros((N, k))
        UC2[:, :m] = UC
        l1 = sh.slack_kind == "l1"
        lo = np.full(k, -np.inf)
        hi = np.full(k, np.inf)
        if self._limits is not None:
            lo[:m], hi[:m] = self._limits
        if l1:
            lo[m:] = 0.0
        # an l2 slack needs no bound: every dual-feasible candidate has sigma_j = mu_j / (rho_j s_j)
        # >= 0 exactly (mu_j >= 0), so sigma >= 0 holds with a zero multiplier, and the batch's
        # answer is the shield's optimum (fewer constraints: fewer active sets to try)
        lims = None if self._limits is None and not l1 else (lo, hi)
        W2 = np.zeros((k, k))
        W2[:m, :m] = sh.W
        names = tuple(sh.row_names[j] for j in idx)
        for col, nm in enumerate(names):
            W2[m + col, m + col] = L1_REG * sh.soft[nm] if l1 else sh.soft[nm]
        d2 = None
        if d is not None or l1:
            d2 = np.zeros((N, k))
            if d is not None:
                d2[:, :m] = d
            if l1:
                d2[:, m:] = -0.5 / L1_REG
        return _Problem(A2, b, UC2, lims, W2, d2, sh.row_names, n_u=m, slack_names=names)

    def __repr__(self) -> str:
        return f"BatchShield({self.shield!r}, mode={self.mode!r})"

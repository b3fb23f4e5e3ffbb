r"""The checks of a formulation: derivatives by finite differences, backends by the exact answer.

Finite differences of every derivative its rows use, and every
backend's answer against the exact QP answer (the machinery of the cross-check,
:mod:`hcbf_qp.crosscheck`).
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import HcbfDeprecationWarning, HcbfError, InvalidInputError
from ..qp import Status
from .base import Context, Formulation
from .contexts import random_contexts
from .loader import make_formulation
from .sources import Renamed

__all__ = [
    "BackendCheck",
    "BackendRun",
    "DerivativeCheck",
    "FormulationCheck",
    "check_backends",
    "check_derivatives",
    "crosscheck_formulation",
    "run_backends",
]


def _source_values(
    form: Formulation, src: Any, p: Mapping[str, Any], r: Mapping[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The values and rates of one row source from ``form.params(ctx)``, or the shield's message.

    A name the source needs and ``params(ctx)`` did not return raises the same
    :class:`~hcbf_qp.errors.InvalidInputError` as :meth:`Shield.step` would (never a raw
    ``KeyError``).
    """
    from ..barrier import _missing

    rate_names = tuple(getattr(src, "rate_names", None) or src.parameters)
    if not isinstance(p, Mapping) or not isinstance(r, Mapping):
        raise InvalidInputError(
            "params(ctx)", (p, r), f"formulation {form.name!r} to return (params, rates) as two mappings"
        )
    _missing("params", p, src.parameters,
             f"a value for every parameter of {src.name!r} from formulation {form.name!r}'s params(ctx): "
             + ", ".join(src.parameters))
    _missing("rates", r, rate_names,
             f"a rate for every time-varying parameter of {src.name!r} from formulation "
             f"{form.name!r}'s params(ctx): " + ", ".join(rate_names),
             " (declare it constant if it does not vary)")
    return {k: p[k] for k in src.parameters}, {k: r[k] for k in rate_names}


def _barrier_value(source: Any, x: list[float], params: Mapping[str, Any]) -> float:
    """The barrier value (B or h) of one row source at ``x`` for ``params`` (its own names)."""
    from ..barrier import GrowthBarrier, ZeroingBarrier
    from ..region import RegionLaw
    from ..sampled import SampledMargin

    if isinstance(source, Renamed):
        return _barrier_value(source.source, x, source._back(params))
    if isinstance(source, SampledMargin):  # the margin moves the row, not the barrier
        return _barrier_value(source.source, x, params)
    if isinstance(source, RegionLaw):
        reg = source.region
        theta = {k: params[k] for k in reg.theta}
        return reg.barrier(x, params["x_h"], params["alpha"], theta).B
    if isinstance(source, (ZeroingBarrier, GrowthBarrier)):
        return source.barrier.value(x, {k: params[k] for k in source.parameters})
    raise InvalidInputError(
        "source", source, "a RegionLaw, ZeroingBarrier, GrowthBarrier, or a Renamed or SampledMargin of one"
    )



def _inner(source: Any) -> Any:
    """The row source under a :class:`Renamed` and a :class:`~hcbf_qp.sampled.SampledMargin`."""
    from ..sampled import SampledMargin

    inner = source.source if isinstance(source, Renamed) else source
    return inner.source if isinstance(inner, SampledMargin) else inner


def _motion_source(source: Any) -> Any:
    """The source whose row predicts the barrier's rate (None: not predicted).

    A sampled margin's own source (the margin moves ``b`` by its ``nu``); None for a renamed
    margin.
    """
    from ..sampled import SampledMargin

    if isinstance(source, SampledMargin):
        return source.source
    if isinstance(source, Renamed) and isinstance(source.source, SampledMargin):
        return None
    return source


def _predicted_rate(source: Any, row: Any, u_b: np.ndarray, params: Mapping[str, Any]) -> float | None:
    r"""The barrier's rate implied by its row for the correction ``u_b``; None where not defined.

    RegionLaw (scaled row):
    :math:`\dot B = \mathrm{sign}(l)(\alpha/\alpha_{max})(KB + C) + D(a u_b - b - j[\cdot])`;
    zeroing: :math:`\dot h = b - \gamma h - a u_b`; growth: :math:`\dot B = Q - b + a u_b`.
    """
    from ..barrier import GrowthBarrier, ZeroingBarrier
    from ..region import RegionLaw

    src = _inner(source)
    au = float(np.dot(row.a, u_b))
    info = row.info
    if isinstance(src, RegionLaw):
        if info["q"] == math.inf or info["l"] == 0.0:
            return None
        alpha = float(params["alpha"])
        sg = 1.0 if info["l"] > 0 else -1.0
        jact = info["j"] if info["intervenes"] else 0.0
        return sg * (alpha / src.alpha_max) * (src.K * info["B"] + src.C) + info["scale"] * (
            au - row.b - jact
        )
    if isinstance(src, ZeroingBarrier):
        return row.b - info["kappa"] - au  # kappa(h): gamma h for a linear class-K (issue 16)
    if isinstance(src, GrowthBarrier):
        return info["Q"] - row.b + au
    return None


@dataclass
class DerivativeCheck:
    """Finite-difference check of one quantity: the largest relative error over the cases.

    Attributes
    ----------
    quantity : str
        ``"<row>: <derivative>"``.
    cases : int
        Cases checked.
    max_rel_error : float
        The largest relative error.
    tolerance : float
    unresolved : int
        Cases (components) where no difference step resolved the function (flat to rounding
        or not smooth there: :func:`_difference`), so nothing was compared; not in ``cases``.
    """

    quantity: str
    cases: int
    max_rel_error: float
    tolerance: float
    unresolved: int = 0

    @property
    def ok(self) -> bool:
        """Within tolerance (and at least one case checked)."""
        return self.cases > 0 and self.max_rel_error <= self.tolerance


@dataclass
class BackendCheck:
    r"""One backend against the exact QP answer (of the relaxed QP where relaxed).

    Attributes
    ----------
    backend : str
    tolerance : float
        The backend's stated tolerance.
    cases : int
        Cases compared.
    max_rel_error : float
        Largest :math:`\|u_b - u_b^*\|_\infty / \max(1, \|u_b^*\|_\infty)`.
    statuses : dict of str to int
        Steps per status.
    failures : list of str
        What went wrong, case by case.
    """

    backend: str
    tolerance: float
    cases: int
    max_rel_error: float
    statuses: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No failure and within 100 times the stated tolerance (the shield's own check is 10x)."""
        return not self.failures and self.max_rel_error <= 100.0 * self.tolerance


@dataclass
class FormulationCheck:
    """Outcome of :func:`crosscheck_formulation`.

    Attributes
    ----------
    formulation : str
    derivatives : list of DerivativeCheck
    backends : list of BackendCheck
    """

    formulation: str
    derivatives: list[DerivativeCheck]
    backends: list[BackendCheck]

    @property
    def ok(self) -> bool:
        """Every derivative and backend check passed."""
        return all(d.ok for d in self.derivatives) and all(b.ok for b in self.backends)

    def table(self) -> str:
        """Plain-text report."""
        lines = [
            f"cross-check of formulation {self.formulation!r}",
            "",
            "finite differences (central, relative error):",
        ]
        for d in self.derivatives:
            lines.append(
                f"  {d.quantity:<34} {d.cases:5d} cases  max {d.max_rel_error:9.2e}  tol {d.tolerance:7.1e}  "
                + ("ok" if d.ok else "FAILED")
            )
        lines += ["", "backends (relative error of u_b against the exact QP answer):"]
        for b in self.backends:
            st = ", ".join(f"{k} {v}" for k, v in sorted(b.statuses.items()))
            lines.append(
                f"  {b.backend:<16} {b.cases:5d} cases  max {b.max_rel_error:9.2e}  tol {b.tolerance:7.1e}  "
                f"[{st}]  " + ("ok" if b.ok else "FAILED")
            )
            for msg in b.failures[:3]:
                lines.append(f"      {msg}")
        lines += ["", "verdict: " + ("ok" if self.ok else "FAILED")]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "formulation": self.formulation,
            "ok": self.ok,
            "derivatives": [dict(vars(d), ok=d.ok) for d in self.derivatives],
            "backends": [dict(vars(b), ok=b.ok) for b in self.backends],
        }


DIFF_STEPS = 6
r"""Step sizes a difference may try, each a tenth of the last (from ``h`` down to ``1e-5 h``)."""

_SPREAD = 0.1
"""A difference is resolved when its two stencils agree to this fraction of the tolerance."""


def _difference(
    f: Callable[[float], float], v0: float, step: float, scale: float, tol: float, tries: int = DIFF_STEPS
) -> float | None:
    r"""The derivative of ``f`` at ``v0`` by central differences with their own error control, or None.

    At each step :math:`t` (``step``, then a tenth of it, ... ``tries`` sizes) the central
    differences of steps :math:`t` and :math:`2t`,

    .. math::

        D_t = \frac{f(v_0 + t) - f(v_0 - t)}{2t},\qquad
        R = \frac{4 D_t - D_{2t}}{3} \quad (\text{Richardson: error } O(t^4)),

    are accepted when they agree, :math:`|D_t - D_{2t}| \le 0.1\,tol\,\max(|R|, scale)`: their
    difference is three times the :math:`t^2` term of :math:`D_t`'s error (and carries the
    rounding noise of both), so :math:`R` is then within a tenth of the tolerance of the
    derivative. A function that varies on a scale :math:`\ell` below the step (the paper's
    :math:`B \sim \|x_a - x_h\|^6` next to the centre: :math:`D_t` is off by
    :math:`3.3 (t/\|x_a - x_h\|)^2` relative) gets a smaller step; where no step of the
    sequence resolves it (flat to rounding, or not smooth there) the answer is None and the
    caller counts the case as *unresolved* instead of comparing. The steps are the ones the
    floating-point points really differ by, :math:`(v_0 + t) - v_0` and
    :math:`v_0 - (v_0 - t)`.

    Parameters
    ----------
    f : callable
        ``f(v)``: the function of the one variable.
    v0 : float
        Where the derivative is taken.
    step : float
        The first (largest) step.
    scale : float
        The floor of the agreement test (a derivative's size below which it counts as 0).
    tol : float
        The check's relative tolerance.
    tries : int
        Step sizes tried.

    Returns
    -------
    float or None
    """
    t = step
    for _ in range(tries):
        p1, m1, p2, m2 = v0 + t, v0 - t, v0 + 2.0 * t, v0 - 2.0 * t
        d1 = (f(p1) - f(m1)) / (p1 - m1)
        d2 = (f(p2) - f(m2)) / (p2 - m2)
        r = (4.0 * d1 - d2) / 3.0
        if math.isfinite(r) and abs(d1 - d2) <= _SPREAD * tol * max(abs(r), scale):
            return r
        t *= 0.1
    return None


def check_derivatives(
    form: Formulation, contexts: Iterable[tuple[str, Context]], *, h: float = 1e-6, tolerance: float = 1e-5
) -> list[DerivativeCheck]:
    r"""Central finite differences of every derivative a formulation's rows use.

    Per row source and case:

    * ``<row>: dB/dx, dB/dp`` -- the compiled gradients (:meth:`hcbf_qp.region.Region.barrier`
      for the paper's construction: :math:`\partial B/\partial x_a`, :math:`\partial B/\partial x_h`,
      :math:`\partial B/\partial\alpha`, :math:`\partial B/\partial\theta`;
      :meth:`~hcbf_qp.barrier.SymbolicBarrier.evaluate` for zeroing rows) against differences of
      the barrier value;
    * ``<row>: B' along the motion`` -- the rate the row implies for a random correction
      :math:`u_b` (:func:`_predicted_rate`) against the difference of the barrier along
      :meth:`Context.advanced` with :math:`\dot x_a = f + g(u_c + u_b)` and the formulation's
      own ``params``: this checks the context-to-rates mapping too.

    Each difference controls its own error (:func:`_difference`: a Richardson pair of central
    differences, the step cut by ten until the pair agrees), so it is sound where the function
    varies on a scale below the first step, as every region's :math:`B \sim s^3` next to its
    centre does. A difference no step resolves is not compared; the case is counted in
    :attr:`DerivativeCheck.unresolved`.

    Cases within 5 % of the boundary (:math:`|l| < 0.05\alpha^2`: B jumps at the boundary and
    varies like :math:`1/l^2` inside it) and at the centre itself (:math:`s = 0`: B and every
    derivative are 0) are skipped for the differences, and the motion's difference where a step
    of it would take the radius below 0.

    Parameters
    ----------
    form : Formulation
    contexts : iterable of (str, Context)
        From :func:`random_contexts`.
    h : float
        First difference step (relative to ``max(1, |value|)``; s for the motion).
    tolerance : float
        The largest relative error accepted.

    Returns
    -------
    list of DerivativeCheck
        One per row and quantity, in the rows' order.
    """
    from ..barrier import GrowthBarrier, ZeroingBarrier
    from ..region import RegionLaw

    srcs = form.sources
    errs: dict[str, list[float]] = {}
    unresolved: dict[str, int] = {}
    rng = np.random.default_rng(12345)

    def rel(a: float, b: float, scale: float) -> float:
        # relative to the larger value, floored at 1e-3 of the case's gradient scale (components
        # that vanish, e.g. d|u|^p/du at u = 0, are compared with the gradient's size)
        return abs(a - b) / max(abs(a), abs(b), scale, 1e-300)

    def compare(
        q: str, f: Callable[[float], float], v0: float, step: float, exact: float, scale: float
    ) -> None:
        fd = _difference(f, v0, step, scale, tolerance)
        errs.setdefault(q, [])
        if fd is None:
            unresolved[q] = unresolved.get(q, 0) + 1
        else:
            errs[q].append(rel(fd, exact, scale))

    def along(fn: Callable[[Any], float], base: Any, k: int) -> Callable[[float], float]:
        vals = [float(v) for v in np.atleast_1d(np.asarray(base, dtype=float))]
        scalar = not isinstance(base, (list, tuple, np.ndarray))

        def f(v: float) -> float:
            if scalar:
                return fn(v)
            w = list(vals)
            w[k] = v
            return fn(w)

        return f

    for _, ctx in contexts:
        p, r = form.params(ctx)
        x = [float(v) for v in ctx.x_a]
        for src in srcs:
            inner = _inner(src)
            ps, rs = _source_values(form, src, p, r)
            own_p = src._back(ps) if isinstance(src, Renamed) else ps
            if isinstance(inner, RegionLaw):
                reg = inner.region
                theta = {k: own_p[k] for k in reg.theta}
                bv = reg.barrier(x, own_p["x_h"], own_p["alpha"], theta)
                if abs(bv.l) < 0.05 * float(own_p["alpha"]) ** 2 + 1e-4 or bv.s == 0.0:
                    continue  # B jumps at the boundary and varies like 1/l^2 next to it; 0 at the centre
                scale = 1e-3 * (float(np.abs(bv.dB_dx_a).max()) + abs(bv.B))

                def B(
                    xa: Any = None,
                    xh: Any = None,
                    al: Any = None,
                    th: Any = None,
                    _reg: Any = reg,
                    _p: Any = own_p,
                    _x: Any = x,
                    _t: Any = theta,
                ) -> float:
                    return float(_reg.barrier(
                        _x if xa is None else xa,
                        _p["x_h"] if xh is None else xh,
                        _p["alpha"] if al is None else al,
                        _t if th is None else th,
                    ).B)

                for k in range(len(x)):
                    compare(f"{src.name}: dB/dx_a", along(lambda v: B(xa=v), x, k), x[k],
                            h * max(1.0, abs(x[k])), float(bv.dB_dx_a[k]), scale)
                xh0 = [float(v) for v in own_p["x_h"]]
                for k in range(len(xh0)):
                    compare(f"{src.name}: dB/dx_h", along(lambda v: B(xh=v), xh0, k), xh0[k],
                            h * max(1.0, abs(xh0[k])), float(bv.dB_dx_h[k]), scale)
                al = float(own_p["alpha"])
                if al > 4 * h:
                    compare(f"{src.name}: dB/dalpha", lambda v: B(al=v), al, h, float(bv.dB_dalpha), scale)
                for name, dim in reg.theta.items():
                    val = np.atleast_1d(np.asarray(theta[name], dtype=float))

                    def Bth(v: Any, _name: str = name, _dim: int = dim, _theta: Any = theta) -> float:
                        th = dict(_theta)
                        th[_name] = v if _dim > 1 else float(np.atleast_1d(v)[0])
                        return B(th=th)

                    for k in range(dim):
                        compare(f"{src.name}: dB/d{name}", along(Bth, val.tolist(), k), float(val[k]),
                                h * max(1.0, abs(val[k])), float(bv.dB_dtheta[name][k]), scale)
            elif isinstance(inner, (ZeroingBarrier, GrowthBarrier)):
                bar = inner.barrier
                own_r = src._back(rs) if isinstance(src, Renamed) else rs
                ev = bar.evaluate(x, own_p, {k: own_r[k] for k in bar.varying})
                scale = 1e-3 * (float(np.abs(ev.dB_dx).max()) + abs(ev.B))
                def hx(v: Any, _b: Any = bar, _p: Any = own_p) -> float:
                    return float(_b.value(v, _p))

                for k in range(len(x)):
                    compare(f"{src.name}: dh/dx", along(hx, x, k), x[k], h * max(1.0, abs(x[k])),
                            float(ev.dB_dx[k]), scale)
                for name, dim in bar.parameters.items():
                    val = np.atleast_1d(np.asarray(own_p[name], dtype=float))

                    def hp(v: Any, _name: str = name, _dim: int = dim, _b: Any = bar, _p: Any = own_p,
                           _x: Any = x) -> float:
                        pp = dict(_p)
                        pp[_name] = v if _dim > 1 else float(np.atleast_1d(v)[0])
                        return float(_b.value(_x, pp))

                    for k in range(dim):
                        compare(f"{src.name}: dh/d{name}", along(hp, val.tolist(), k), float(val[k]),
                                h * max(1.0, abs(val[k])), float(ev.dB_dp[name][k]), scale)
            else:
                continue
            # B' along the motion for a random correction
            u_b = rng.normal(size=src.m)
            msrc = _motion_source(src)
            if msrc is None:
                continue
            rows = msrc.rows(x, list(ctx.u_c), ps, rs)
            pred = _predicted_rate(src, rows[0], u_b, own_p)
            if pred is None or ctx.alpha < 2 * h * abs(ctx.alpha_dot):
                continue  # (a difference step would take the radius below 0)
            u = np.asarray(ctx.u_c, dtype=float) + u_b
            xdot = form.dynamics.xdot(x, u).tolist()

            def moved(t: float, _src: Any = src, _ctx: Any = ctx, _xdot: Any = xdot) -> float:
                c2 = _ctx.advanced(t, _xdot)
                p2, _ = form.params(c2)
                return _barrier_value(_src, [float(v) for v in c2.x_a], {k: p2[k] for k in _src.parameters})

            B0 = _barrier_value(src, x, ps)
            compare(f"{src.name}: B' along the motion", moved, 0.0, h, pred, 1e-3 * (abs(B0) + 1e-6))
    order = [s.name for s in srcs]
    keys = sorted(errs, key=lambda q: order.index(q.split(":", 1)[0]) if q.split(":", 1)[0] in order else 0)
    return [DerivativeCheck(q, len(errs[q]), float(max(errs[q], default=0.0)), tolerance,
                            unresolved.get(q, 0)) for q in keys]


def _exact_qp(problem: Any) -> np.ndarray | None:
    """Exact solution of a tiny QP by enumerating active sets (None when infeasible)."""
    P = np.asarray(problem.P)
    q = np.asarray(problem.q)
    k = P.shape[0]
    A = [np.asarray(problem.G)] if problem.r else []
    b = [np.asarray(problem.h)] if problem.r else []
    lb = np.asarray(problem.lb)
    ub = np.asarray(problem.ub)
    eye = np.eye(k)
    for i in range(k):
        if ub[i] < math.inf:
            A.append(eye[i : i + 1])
            b.append(ub[i : i + 1])
        if lb[i] > -math.inf:
            A.append(-eye[i : i + 1])
            b.append(-lb[i : i + 1])
    Am = np.vstack(A) if A else np.zeros((0, k))
    bm = np.concatenate(b) if b else np.zeros(0)
    best: tuple[float, np.ndarray] | None = None
    scale = 1.0 + float(np.abs(bm).max()) if bm.size else 1.0
    for size in range(0, min(k, Am.shape[0]) + 1):
        for S in itertools.combinations(range(Am.shape[0]), size):
            idx = list(S)
            AS = Am[idx]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            rhs = np.concatenate([-q, bm[idx]])
            try:
                sol = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(Am @ x <= bm + 1e-10 * scale) and np.all(lam >= -1e-10 * scale):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0] - 1e-14 * (1 + abs(val)):
                    best = (val, x)
    return None if best is None else best[1]


def _relaxed_exact(shield: Any, m: int) -> np.ndarray | None:
    """The exact ``u_b`` of the relaxed QP the ``relax`` policy just solved, or None.

    The shield's relax kernel holds the last relaxed QP (slack columns, their weights, the
    limits); :func:`_exact_qp` solves it by enumeration, so every backend's relaxed answer is
    held to the exact answer of the same problem, as a feasible step's is.
    """
    if getattr(shield, "infeasible", None) != "relax":
        return None
    kern = getattr(shield, "_relax_kernel", None)
    if kern is None:
        return None
    x = _exact_qp(kern.problem())
    return None if x is None else x[:m]


def check_backends(
    form: Formulation, contexts: Iterable[tuple[str, Context]], backends: Sequence[str] | None = None
) -> list[BackendCheck]:
    r"""Every backend's ``u_b`` against the exact QP answer, case by case.

    The exact answer enumerates the active sets of the step's built QP
    (:meth:`~hcbf_qp.shield.Shield.build`). Where the QP is infeasible every backend must report
    the first backend's policy outcome (status), and ``u_b`` is compared with the exact answer of
    the relaxed QP the ``relax`` policy solved (the same enumeration on the shield's relax
    kernel: like with like, the first backend included), or, where no relaxed QP was solved
    (another policy), with the first backend's. Each backend must stay within 100 times its stated
    tolerance, relative to :math:`\max(1, \|u_b\|_\infty)`.

    Parameters
    ----------
    form : Formulation
    contexts : iterable of (str, Context)
        From :func:`random_contexts`.
    backends : sequence of str, optional
        Default every installed backend that supports the formulation.

    Returns
    -------
    list of BackendCheck
    """
    return [run.check for run in run_backends(form, contexts, backends)]


@dataclass
class BackendRun:
    r"""One backend's answers case by case (what :func:`check_backends` and the cross-check report).

    Attributes
    ----------
    check : BackendCheck
        The summary :func:`check_backends` returns.
    u_b : list of (list of float or None)
        Per case, the backend's correction, or None where it raised or its status differed from
        the first backend's where the QP is infeasible.
    status : list of str
        Per case, ``"ok"`` (optimal), the status the step reported, the error it raised, or the
        disagreement with the first backend.
    times : ndarray
        Seconds per :meth:`~hcbf_qp.shield.Shield.step` (NaN where it raised).
    abs_errors : list of (float or None)
        Per case, :math:`\|u_b - u_b^*\|_\infty` against the exact answer (or the first backend's);
        None where not compared.
    failed : list of bool
        Per case, whether it is one of ``check.failures`` (a raise where the QP has an exact
        answer, or a disagreement with the first backend where it has none).
    """

    check: BackendCheck
    u_b: list[list[float] | None]
    status: list[str]
    times: np.ndarray
    abs_errors: list[float | None]
    failed: list[bool]


def run_backends(
    form: Formulation, contexts: Iterable[tuple[str, Context]], backends: Sequence[str] | None = None
) -> list[BackendRun]:
    """Step every backend's shield on every case and compare with the exact QP answer.

    The comparison of :func:`check_backends` (which returns the summaries), with each case's
    answer, status and step time kept.

    Parameters
    ----------
    form : Formulation
    contexts : iterable of (str, Context)
        From :func:`random_contexts`.
    backends : sequence of str, optional
        Default every installed backend that supports the formulation.

    Returns
    -------
    list of BackendRun
        One per backend, in the given order.
    """
    names = list(form.backends() if backends is None else backends)
    shields = {b: form.shield(b) for b in names}
    cases = list(contexts)
    results = {b: BackendCheck(b, float(shields[b].tolerance), 0, 0.0) for b in names}
    per: dict[str, tuple[list[Any], list[str], list[float], list[float | None], list[bool]]] = {
        b: ([], [], [], [], []) for b in names
    }
    clock = time.perf_counter
    for _, ctx in cases:
        p, r = form.params(ctx)
        sh0 = shields[names[0]]  # not a QP (a ball shield: no build()): the first backend is the reference
        exact = _exact_qp(sh0.build(ctx.x_a, ctx.u_c, p, r)) if hasattr(sh0, "build") else None
        ref: np.ndarray | None = None if exact is None else exact[: form.dynamics.m]
        ref_status: str | None = None
        for b in names:
            res = results[b]
            us, sts, ts, errs, bad = per[b]
            nfail = len(res.failures)
            t0 = clock()
            try:
                sol = shields[b].step(ctx.x_a, ctx.u_c, p, r, u_h=ctx.u_h)
            except HcbfError as exc:
                ts.append(math.nan)
                us.append(None)
                errs.append(None)
                st = type(exc).__name__
                status = getattr(exc, "status", None)  # shown with the error: "SolverError (max_iter)"
                sts.append(f"{st} ({status.value})" if isinstance(status, Status) else st)
                res.statuses[st] = res.statuses.get(st, 0) + 1
                if exact is not None:
                    res.failures.append(f"{type(exc).__name__}: {exc}")
                elif ref_status is None:
                    ref_status = st
                elif st != ref_status:
                    res.failures.append(f"raised {st}, the first backend gave {ref_status}")
                bad.append(len(res.failures) > nfail)
                continue
            ts.append(clock() - t0)
            st = sol.status.value
            res.statuses[st] = res.statuses.get(st, 0) + 1
            if exact is None:
                if ref is None:
                    ref_status = st
                    ref = _relaxed_exact(shields[b], form.dynamics.m)
                if ref is None:  # no relaxed QP to solve exactly: the first backend's answer
                    ref = sol.u_b
                    us.append(sol.u_b.tolist())
                    sts.append("ok" if st == "optimal" else st)
                    errs.append(0.0)
                    bad.append(False)
                    continue
                if st != ref_status:
                    res.failures.append(f"status {st}, the first backend gave {ref_status}")
                    us.append(None)
                    sts.append(f"status {st}, the first backend gave {ref_status}")
                    errs.append(None)
                    bad.append(True)
                    continue
            res.cases += 1
            assert ref is not None
            d = float(np.abs(sol.u_b - ref).max())
            err = d / max(1.0, float(np.abs(ref).max()))
            res.max_rel_error = max(res.max_rel_error, err)
            us.append(sol.u_b.tolist())
            sts.append("ok" if st == "optimal" else st)
            errs.append(d)
            bad.append(False)
    return [
        BackendRun(results[b], per[b][0], per[b][1], np.array(per[b][2]), per[b][3], per[b][4]) for b in names
    ]


def crosscheck_formulation(
    spec: Any, *, cases: int = 60, seed: int = 0, backends: Sequence[str] | None = None, **kwargs: Any
) -> FormulationCheck:
    """Deprecated alias: finite differences of every derivative and every backend's answer.

    .. deprecated:: 0.2
        Use :func:`hcbf_qp.crosscheck.crosscheck` with ``formulation=spec`` (the same checks, the
        closed form as the reference for the circle, one JSON contract); this returns the old
        :class:`FormulationCheck` for a release.

    Parameters
    ----------
    spec : str, Formulation subclass or Formulation
        As :func:`load_formulation`; ``kwargs`` (gains and options) build it.
    cases : int
        Random contexts (:func:`random_contexts`).
    seed : int
    backends : sequence of str, optional
        Default every installed backend that supports the formulation.
    """
    warnings.warn(
        "crosscheck_formulation is deprecated: use hcbf_qp.crosscheck.crosscheck(cases, formulation=spec) "
        "(or `hcbf-qp crosscheck FORMULATION`), the one cross-check of every formulation",
        HcbfDeprecationWarning,
        stacklevel=2,
    )
    form = make_formulation(spec, **kwargs)
    ctxs = random_contexts(form, cases, seed)
    return FormulationCheck(form.name, check_derivatives(form, ctxs), check_backends(form, ctxs, backends))

r"""The cross-check: every route to the paper's law against its closed form.

On a list of cases (random ones inside, outside and near the boundary, or a user's JSON file),
each *route* computes the correction :math:`u_b` of eqs. 8-10:

* ``closed_form`` -- :func:`hcbf_qp.paper.proposed_law`, the reference (its own error is 0);
* ``batched`` -- :func:`hcbf_qp.paper.proposed_law_batch` over all the cases at once;
* ``symbolic`` -- the paper's construction on the CasADi circle
  (:func:`hcbf_qp.region.circle` ``().law(...).step``);
* ``batch_shield`` -- the batched shield (:class:`hcbf_qp.batch.BatchShield` of the
  closed-form circle shield) over all the cases of one gain set at once, each answer certified
  as a single step's (its one-row path is the shield's closed form to the bit);
* ``shield:<backend>`` -- the one-row CBF-QP shield (:class:`hcbf_qp.shield.Shield`) through
  each installed backend (``closed_form`` and every QP backend of :mod:`hcbf_qp.solvers`).

For every route the report gives the largest absolute error of :math:`u_b` against the closed
form, the largest relative error

.. math::

    e_{rel} = \frac{\|u_b - u_b^{ref}\|_\infty}{\max(1, \|u_b^{ref}\|_\infty)}

(the metric in which each backend states its tolerance), the median and 99th percentile of the
time per case, and the failures with their status. A route whose relative error exceeds its
stated tolerance is *reported* (``within_tolerance`` false, and the command exits 1), never
hidden.

A case file is a UTF-8 JSON list of objects with the keys ``x_a, x_h, alpha, alpha_dot, xh_dot,
u_c, K, C, alpha_max`` (vectors as lists of length 2: the paper's planar single integrator, the
one every route implements). Anything else (not UTF-8, not JSON, nested deeper than
:data:`~hcbf_qp.crosscheck_cases.MAX_DEPTH`, an integer of more than
:data:`~hcbf_qp.crosscheck_cases.MAX_INT_DIGITS` digits, a wrong key, length or value) is a
:class:`~hcbf_qp.errors.CaseFileError` naming the entry and the key, raised before any route runs.

Routes known to be inaccurate (:data:`OPT_IN_ROUTES`: qpOASES' hot starts through CasADi) are
left out of the default set and listed in the report as such; name them in ``routes`` to run
them.

Any formulation
---------------
The same check runs on any formulation (``crosscheck(cases, formulation=spec)``, ``hcbf-qp crosscheck
my_shape.py``): a built-in name, a file or ``module:attribute``, loaded by
:func:`hcbf_qp.formulation.load_formulation`. The paper's closed form is the reference where it applies,
the circle (the default, above); for any other formulation the cases are
:class:`~hcbf_qp.formulation.Context` objects (:func:`hcbf_qp.formulation.random_contexts`, or a JSON
file of contexts, :func:`~hcbf_qp.crosscheck_cases.load_contexts`), the routes are ``shield:<backend>``
for every installed backend that supports it and ``batch_shield`` (its default shield batched over every
case, where that shield is a QP shield without soft rows or the ``human`` policy; otherwise the report
says why not), and the reference (``exact_qp``) is the exact answer of each step's built QP by
enumeration of its active sets (where the QP is infeasible the policy decides: every route must then
report the first one's status, and its ``u_b`` is held to the exact answer of the relaxed QP the
``relax`` policy solved, or, where none was, to the first route's:
:func:`hcbf_qp.formulation.run_backends`). A route's tolerance there is 100 times the backend's
stated one (the shield's own certificate allows 10 times). Every report, the circle's too, also
carries finite differences of every derivative the formulation's rows use
(:func:`hcbf_qp.formulation.check_derivatives`, each difference controlling its own error), and its
verdict requires them within their tolerance: one JSON contract (:meth:`CrosscheckReport.to_json`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import paper
from .crosscheck_cases import (  # the cases live in their own module; re-exported here
    CASE_DIM,
    CASE_KEYS,
    CONTEXT_KEYS,
    MAX_DEPTH,
    MAX_INT_DIGITS,
    Case,
    load_cases,
    load_contexts,
    random_cases,
)
from .errors import CaseFileError, HcbfError, InvalidInputError, UnknownNameError

__all__ = [
    "CASE_DIM",
    "CASE_KEYS",
    "CONTEXT_KEYS",
    "FD_CENTRE",
    "FD_RANGE",
    "MAX_DEPTH",
    "MAX_INT_DIGITS",
    "OPT_IN_ROUTES",
    "Case",
    "CrosscheckReport",
    "RouteResult",
    "available_routes",
    "crosscheck",
    "default_routes",
    "load_cases",
    "load_contexts",
    "random_cases",
]


OPT_IN_ROUTES: dict[str, str] = {
    "shield:casadi_qpoases": (
        "qpOASES through CasADi hot-starts every call from the previous QP and returns feasible "
        "but non-optimal points on some sequences (docs/solvers.md, quirks)"
    ),
}
"""Routes known to fall outside their stated tolerance: run only when named, with the reason."""

FD_RANGE: tuple[float, float] = (1e-4, 1e4)
"""Scales (m, m/s, and the gains) at which the circle's cases also get finite differences: a case
with a magnitude above the upper end, a radius below the lower one (but not 0) or gains outside
it is checked by every route, not by differences of step 1e-6 (the report counts the cases)."""

FD_CENTRE = 0.0
r"""Retired (0: no case is left out for being near the centre); kept importable for a release.

It was the relative distance :math:`\|x_a - x_h\|_\infty / \max(1, \|x_a\|_\infty)` (1e-2) below
which a circle case got no finite differences, for there :math:`B = s^3/l^2` vanishes like
:math:`\|x_a - x_h\|^6` and a central difference of the fixed step :math:`10^{-6}\max(1, |x|)` is
off by about :math:`3.3 (h/\|x_a - x_h\|)^2` relative. The differences now control their own
error (:func:`hcbf_qp.formulation.checks._difference`: the step is cut until a Richardson pair
agrees), which resolves the centre of every formulation; a case no step resolves is counted as
unresolved, never compared."""

SYMBOLIC_TOLERANCE = 1e-12
"""Stated tolerance of the symbolic route and of the closed-form shield (relative, see above)."""




@dataclass
class RouteResult:
    """One route's outcome over every case.

    Attributes
    ----------
    name : str
        The route (``closed_form``, ``batched``, ``symbolic``, ``batch_shield`` or
        ``shield:<backend>``).
    tolerance : float
        Its stated relative tolerance (0 for the closed form and the batch, which must match
        it bit for bit).
    u_b : list of (list of float or None)
        Per case, the route's correction (m/s), or None where it gave no answer.
    status : list of str
        Per case, ``"ok"``, the status the route reported (e.g. ``"optimal_inaccurate"``),
        or the error that stopped it.
    times : ndarray
        Seconds per case, in case order (NaN where the route gave no answer; for the batch,
        the batch time divided evenly). Shields and laws are built before the timing starts.
    max_abs_error, max_rel_error : float
        Largest absolute and relative (module docstring) error of ``u_b`` against the reference
        over the answered cases.
    failed : list of bool, optional
        Per case, whether giving no answer there is a failure. ``None`` (the circle): every case
        without an answer is one. A formulation's route sets it: where the QP is infeasible and
        the policy raises on every route alike, no answer is the agreed outcome.
    """

    name: str
    tolerance: float
    u_b: list[list[float] | None]
    status: list[str]
    times: np.ndarray = field(repr=False)
    max_abs_error: float = 0.0
    max_rel_error: float = 0.0
    failed: list[bool] | None = None

    @property
    def failures(self) -> int:
        """Cases where the route failed (gave no answer, unless that was the agreed outcome)."""
        if self.failed is not None:
            return sum(self.failed)
        return sum(1 for u in self.u_b if u is None)

    @property
    def flagged(self) -> int:
        """Cases answered but flagged by the route itself (e.g. ``optimal_inaccurate``)."""
        return sum(1 for u, s in zip(self.u_b, self.status) if u is not None and s != "ok")

    @property
    def within_tolerance(self) -> bool:
        """No failure and the largest relative error within the stated tolerance."""
        return self.failures == 0 and self.max_rel_error <= self.tolerance

    def to_json(self) -> dict[str, Any]:
        """The route as plain JSON types (u_b in input order, null where it failed)."""
        t = self.times * 1e6
        return {
            "name": self.name,
            "tolerance": self.tolerance,
            "within_tolerance": self.within_tolerance,
            "max_abs_error": self.max_abs_error,
            "max_rel_error": self.max_rel_error,
            "median_time_us": float(np.nanmedian(t)) if np.isfinite(t).any() else None,
            "p99_time_us": float(np.nanpercentile(t, 99)) if np.isfinite(t).any() else None,
            "failures": self.failures,
            "flagged": self.flagged,
            "u_b": self.u_b,
            "status": self.status,
        }


@dataclass
class CrosscheckReport:
    """All routes on the same cases against one reference, and the finite differences.

    Attributes
    ----------
    cases : list of Case or list of Context
        The cases (the circle's :class:`Case`, another formulation's contexts), in the order of
        every route's ``u_b`` and ``status``.
    routes : list of RouteResult
        One per route (the circle: ``closed_form`` first).
    left_out : dict of str to str
        Installed routes of :data:`OPT_IN_ROUTES` not run (the default set leaves them out), with
        the reason.
    formulation : str
        The formulation's name (``"circle"``: the paper's, against its closed form).
    reference : str
        ``"closed_form"`` (the circle) or ``"exact_qp"`` (the exact answer of each step's QP).
    derivatives : list of DerivativeCheck
        Finite differences of every derivative the formulation's rows use
        (:func:`hcbf_qp.formulation.check_derivatives`).
    backends : list of BackendCheck or None
        Another formulation: the summaries of :func:`hcbf_qp.formulation.check_backends`.
    """

    cases: list[Any]
    routes: list[RouteResult]
    left_out: dict[str, str] = field(default_factory=dict)
    formulation: str = "circle"
    reference: str = "closed_form"
    derivatives: list[Any] = field(default_factory=list)
    backends: list[Any] | None = None

    def table(self) -> str:
        """A plain-text table, one line per route, then the finite differences."""
        head = (f"{'route':<22} {'tolerance':>9} {'max abs err':>11} {'max rel err':>11} "
                f"{'median us':>9} {'p99 us':>8} {'failures':>8} {'flagged':>7}  verdict")
        against = ("the closed form" if self.reference == "closed_form"
                   else "the exact QP answer (active sets; infeasible: the relaxed QP's, or where no "
                        "relaxed QP was solved the first route's)")
        lines = [f"cross-check of formulation {self.formulation!r}: {len(self.cases)} cases against "
                 f"{against} (relative error: |du_b|_inf / max(1, |u_b|_inf))", head, "-" * len(head)]
        for r in self.routes:
            t = r.times * 1e6
            ok = np.isfinite(t).any()
            med = f"{np.nanmedian(t):9.2f}" if ok else f"{'-':>9}"
            p99 = f"{np.nanpercentile(t, 99):8.2f}" if ok else f"{'-':>8}"
            verdict = "ok" if r.within_tolerance else "OUTSIDE TOLERANCE" if r.failures == 0 else "FAILURES"
            lines.append(f"{r.name:<22} {r.tolerance:9.1e} {r.max_abs_error:11.2e} {r.max_rel_error:11.2e} "
                         f"{med} {p99} {r.failures:8d} {r.flagged:7d}  {verdict}")
            for label, pick in (("failed", lambda u: u is None), ("flagged", lambda u: u is not None)):
                cases = [(i, s) for i, (u, s) in enumerate(zip(r.u_b, r.status)) if pick(u) and s != "ok"]
                if cases:
                    shown = ", ".join(f"case {i}: {s}" for i, s in cases[:5])
                    more = f" (+{len(cases) - 5} more)" if len(cases) > 5 else ""
                    lines.append(f"{'':<22}   {label}: {shown}{more}")
        for name, why in self.left_out.items():
            if name == "batch_shield":  # not an opt-in route: it cannot run on this shield
                lines.append(f"{name:<22} not run: {why}")
                continue
            lines.append(f"{name:<22} not run: known to be inaccurate ({why}); "
                         f"opt in with --routes {name}")
        if self.derivatives:
            lines += ["", "finite differences of every derivative (central, relative error):"]
            for d in self.derivatives:
                lines.append(
                    f"  {d.quantity:<34} {d.cases:5d} cases  max {d.max_rel_error:9.2e}  "
                    f"tol {d.tolerance:7.1e}  " + ("ok" if d.ok else "FAILED")
                    + (f"  ({d.unresolved} unresolved: no step resolves the function there)"
                       if d.unresolved else "")
                )
        lines += ["", "verdict: " + ("ok" if self.ok else "FAILED")]
        return "\n".join(lines)

    @property
    def ok(self) -> bool:
        """Every route within its tolerance and every finite-difference check passed."""
        return all(r.within_tolerance for r in self.routes) and all(d.ok for d in self.derivatives)

    def to_json(self) -> dict[str, Any]:
        """The report as plain JSON types (one contract for every formulation).

        ``formulation``, ``cases``, ``reference`` (``"closed_form"`` or ``"exact_qp"``),
        ``relative_error``, ``routes`` (each :meth:`RouteResult.to_json`), ``left_out``,
        ``derivatives`` (quantity, cases, max_rel_error, tolerance, unresolved, ok) and ``ok``; a formulation
        other than the circle adds ``backends``, the summaries of
        :func:`hcbf_qp.formulation.check_backends` (the fields ``compare-formulations
        --crosscheck`` wrote).
        """
        out: dict[str, Any] = {
            "formulation": self.formulation,
            "cases": len(self.cases),
            "reference": self.reference,
            "relative_error": "max_k |u_b - u_b_ref|_inf / max(1, |u_b_ref|_inf)",
            "routes": [r.to_json() for r in self.routes],
            "left_out": [{"name": k, "reason": v} for k, v in self.left_out.items()],
            "derivatives": [dict(vars(d), ok=d.ok) for d in self.derivatives],
            "ok": self.ok,
        }
        if self.backends is not None:
            out["backends"] = [dict(vars(b), ok=b.ok) for b in self.backends]
        return out


def available_routes() -> tuple[str, ...]:
    """Every route that can run here (``shield:<backend>`` for each installed backend)."""
    from . import solvers

    return ("closed_form", "batched", "symbolic", "batch_shield",
            *(f"shield:{b}" for b in solvers.available_backends()))


def default_routes() -> tuple[str, ...]:
    """The routes run when none are named: :func:`available_routes` without :data:`OPT_IN_ROUTES`."""
    return tuple(r for r in available_routes() if r not in OPT_IN_ROUTES)


def _runner(name: str) -> tuple[Any, float]:
    """A per-case function ``case -> u_b list`` (raising on failure) and its stated tolerance."""
    if name == "closed_form":
        return (lambda c: paper.proposed_law(**c.kwargs()).u_b.tolist()), 0.0
    if name == "symbolic":
        from .region import circle

        reg = circle()
        laws: dict[tuple[float, float, float], Any] = {}

        def prepare_laws(cases: Sequence[Case]) -> None:
            for c in cases:
                key = (c.K, c.C, c.alpha_max)
                if key not in laws:
                    laws[key] = reg.law(K=c.K, C=c.C, alpha_max=c.alpha_max)

        def symbolic(c: Case) -> list[float]:
            law = laws[(c.K, c.C, c.alpha_max)]
            return law.step(x_a=list(c.x_a), x_h=list(c.x_h), alpha=c.alpha, alpha_dot=c.alpha_dot,
                            xh_dot=list(c.xh_dot), u_c=list(c.u_c)).u_b.tolist()

        symbolic.prepare = prepare_laws  # type: ignore[attr-defined]
        return symbolic, SYMBOLIC_TOLERANCE
    if name.startswith("shield:"):
        from . import solvers
        from .region import circle
        from .shield import Shield

        backend = name.split(":", 1)[1]
        tol = SYMBOLIC_TOLERANCE if backend == "closed_form" else float(
            solvers.get_backend(backend).tolerance
        )
        reg = circle()
        shields: dict[tuple[float, float, float], Any] = {}

        def prepare_shields(cases: Sequence[Case]) -> None:
            for c in cases:  # one shield (and one solver workspace) per gain set, built before timing
                key = (c.K, c.C, c.alpha_max)
                if key not in shields:
                    shields[key] = Shield(reg.law(K=c.K, C=c.C, alpha_max=c.alpha_max), backend=backend)

        def shielded(c: Case) -> tuple[list[float], str]:
            sh = shields[(c.K, c.C, c.alpha_max)]
            sol = sh.step(list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
                          {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
            return sol.u_b.tolist(), sol.status.value

        shielded.prepare = prepare_shields  # type: ignore[attr-defined]
        return shielded, tol
    raise UnknownNameError("route", name, "one of " + ", ".join(available_routes()))


def _batched(cases: Sequence[Case]) -> tuple[list[list[float] | None], list[str], np.ndarray]:
    dims = {len(c.x_a) for c in cases}
    if len(dims) != 1:  # the batch needs one dimension: run it per dimension group
        u: list[list[float] | None] = [None] * len(cases)
        st = [""] * len(cases)
        tt = np.zeros(len(cases))
        for d in sorted(dims):
            idx = [i for i, c in enumerate(cases) if len(c.x_a) == d]
            uu, ss, ts = _batched([cases[i] for i in idx])
            for j, i in enumerate(idx):
                u[i], st[i], tt[i] = uu[j], ss[j], ts[j]
        return u, st, tt
    kw: dict[str, Any] = {k: np.array([getattr(c, k) for c in cases]) for k in CASE_KEYS}
    t0 = time.perf_counter()
    try:
        res = paper.proposed_law_batch(**kw)
    except HcbfError as exc:
        return [None] * len(cases), [type(exc).__name__] * len(cases), np.full(len(cases), math.nan)
    dt = (time.perf_counter() - t0) / len(cases)
    return res.u_b.tolist(), ["ok"] * len(cases), np.full(len(cases), dt)


def _batch_shield(cases: Sequence[Case]) -> tuple[list[list[float] | None], list[str], np.ndarray]:
    """The ``batch_shield`` route: one :class:`~hcbf_qp.batch.BatchShield` call per gain set.

    Shields are built before the timing starts; a case's time is its group's time divided evenly.
    """
    from .batch import BatchShield
    from .region import circle
    from .shield import Shield

    groups: dict[tuple[float, float, float], list[int]] = {}
    for i, c in enumerate(cases):
        groups.setdefault((c.K, c.C, c.alpha_max), []).append(i)
    reg = circle()
    shields = {key: BatchShield(Shield(reg.law(K=key[0], C=key[1], alpha_max=key[2]), backend="closed_form"))
               for key in groups}
    u: list[list[float] | None] = [None] * len(cases)
    st = [""] * len(cases)
    tt = np.full(len(cases), math.nan)
    for key, idx in groups.items():
        sub = [cases[i] for i in idx]
        x = np.array([c.x_a for c in sub])
        uc = np.array([c.u_c for c in sub])
        params = {"x_h": np.array([c.x_h for c in sub]), "alpha": np.array([c.alpha for c in sub])}
        rates = {"x_h": np.array([c.xh_dot for c in sub]), "alpha": np.array([c.alpha_dot for c in sub])}
        t0 = time.perf_counter()
        try:
            sol = shields[key].step(x, uc, params, rates)
        except HcbfError as exc:
            for i in idx:
                st[i] = getattr(getattr(exc, "status", None), "value", None) or type(exc).__name__
            continue
        dt = (time.perf_counter() - t0) / len(idx)
        ok = sol.ok
        for j, i in enumerate(idx):
            status = sol.status[j].value
            st[i] = "ok" if status == "optimal" else status
            if ok[j]:
                u[i] = sol.u_b[j].tolist()
                tt[i] = dt
    return u, st, tt


def crosscheck(
    cases: Iterable[Any],
    routes: Sequence[str] | None = None,
    *,
    formulation: Any = None,
    progress: bool = False,
) -> CrosscheckReport:
    """Run every route on every case and compare with the reference; check every derivative.

    Parameters
    ----------
    cases : iterable of Case, or of Context / (str, Context) for a formulation
        The circle: from :func:`random_cases` or :func:`load_cases`. Another formulation: from
        :func:`hcbf_qp.formulation.random_contexts` or :func:`~hcbf_qp.crosscheck_cases.load_contexts`.
    routes : sequence of str, optional
        Route names. The circle: :func:`available_routes`, default :func:`default_routes` (all
        but the known-inaccurate :data:`OPT_IN_ROUTES`, which the report lists as left out);
        ``closed_form`` always runs (it is the reference). Another formulation:
        ``shield:<backend>`` for backends that support it, default all of them but
        :data:`OPT_IN_ROUTES`.
    formulation : str, Formulation subclass or Formulation, optional
        ``None`` or ``"circle"``: the paper's circle against its closed form (each case its own
        ``K, C, alpha_max``). Anything else: that formulation (a built-in name, ``my_shape.py``,
        ``module:attribute``, a class or a built instance, as
        :func:`hcbf_qp.formulation.make_formulation`) against the exact QP answer.
    progress : bool
        Show a progress bar (tqdm, on stderr; the circle's routes).

    Returns
    -------
    CrosscheckReport
    """
    if formulation is not None and not (isinstance(formulation, str) and formulation == "circle"):
        return _crosscheck_formulation(cases, routes, formulation)
    cases = list(cases)
    if not cases:
        raise InvalidInputError("cases", cases, "at least one case")
    for i, c in enumerate(cases):
        if not isinstance(c, Case):
            raise InvalidInputError(f"cases[{i}]", c, "a Case (random_cases, load_cases) for the circle")
    names = list(default_routes() if routes is None else routes)
    left_out = {r: OPT_IN_ROUTES[r] for r in available_routes() if r in OPT_IN_ROUTES and r not in names}
    for nm in names:
        if nm not in ("closed_form", "batched", "symbolic", "batch_shield") and not nm.startswith("shield:"):
            raise UnknownNameError("routes", nm, "one of " + ", ".join(available_routes()))
    if "closed_form" in names:
        names.remove("closed_form")
    names.insert(0, "closed_form")
    runners = {nm: _runner(nm) for nm in names if nm not in ("batched", "batch_shield")}  # unknown ones fail

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(names) * len(cases), desc="cross-check", unit="case", leave=False)
    results: list[RouteResult] = []
    ref: list[list[float]] = []
    clock = time.perf_counter
    for nm in names:
        if nm in ("batched", "batch_shield"):
            u, st, tt = _batched(cases) if nm == "batched" else _batch_shield(cases)
            tol = 0.0 if nm == "batched" else SYMBOLIC_TOLERANCE
            if bar is not None:
                bar.update(len(cases))
        else:
            fn, tol = runners[nm]
            prepare = getattr(fn, "prepare", None)
            if prepare is not None:
                prepare(cases)
            u, st = [], []
            tl = []
            for c in cases:
                t0 = clock()
                try:
                    v = fn(c)
                    t1 = clock()
                    status_text = "ok"
                    if isinstance(v, tuple):  # a shield: (u_b, its status)
                        v, status_text = v
                        status_text = "ok" if status_text == "optimal" else status_text
                    u.append(v)
                    st.append(status_text)
                    tl.append(t1 - t0)
                except HcbfError as exc:
                    tl.append(math.nan)  # times stay aligned with the cases
                    u.append(None)
                    status = getattr(exc, "status", None)
                    st.append(getattr(status, "value", None) or type(exc).__name__)
                if bar is not None:
                    bar.update(1)
            tt = np.array(tl)
        if nm == "closed_form":
            if any(v is None for v in u):
                bad = next(i for i, v in enumerate(u) if v is None)
                raise CaseFileError(f"cases[{bad}]", cases[bad], "a case the closed form can evaluate",
                                    st[bad])
            ref = u  # type: ignore[assignment]
        abs_e = rel_e = 0.0
        for v, r in zip(u, ref):
            if v is None:
                continue
            d = max(abs(a - b) for a, b in zip(v, r))
            abs_e = max(abs_e, d)
            rel_e = max(rel_e, d / max(1.0, max(abs(b) for b in r)))
        results.append(RouteResult(nm, tol, u, st, tt, abs_e, rel_e))
    if bar is not None:
        bar.close()
    return CrosscheckReport(cases, results, left_out, derivatives=_circle_derivatives(cases))


def _circle_derivatives(cases: Sequence[Case]) -> list[Any]:
    """Finite differences of the circle formulation's derivatives at the cases (per gain set)."""
    from .formulation import Context, check_derivatives, make_formulation

    groups: dict[tuple[float, float, float], list[tuple[str, Any]]] = {}
    for c in cases:
        mags = [abs(v) for v in (*c.x_a, *c.x_h, *c.xh_dot, *c.u_c, c.alpha_dot, c.alpha)]
        if max(mags) > FD_RANGE[1] or 0.0 < c.alpha < FD_RANGE[0] or not all(
            FD_RANGE[0] <= v <= FD_RANGE[1] for v in (c.K, c.C, c.alpha_max)
        ):
            continue  # a difference step of 1e-6 is meaningless (or overflows) at such scales
        ctx = Context(x_a=list(c.x_a), x_h=list(c.x_h), xh_dot=list(c.xh_dot), alpha=c.alpha,
                      alpha_dot=c.alpha_dot, u_c=list(c.u_c))
        groups.setdefault((c.K, c.C, c.alpha_max), []).append(("case", ctx))
    merged: dict[str, Any] = {}
    for (K, C, am), ctxs in groups.items():
        form = make_formulation("circle", K=K, C=C, alpha_max=am)
        for d in check_derivatives(form, ctxs):
            m = merged.get(d.quantity)
            if m is None:
                merged[d.quantity] = d
            else:
                m.cases += d.cases
                m.max_rel_error = max(m.max_rel_error, d.max_rel_error)
                m.unresolved += d.unresolved
    return list(merged.values())


def _batch_refusal(form: Any) -> str:
    """Why the ``batch_shield`` route cannot run on ``form``'s default shield (``""``: it can)."""
    from .shield import Shield

    sh = form.shield()
    if not isinstance(sh, Shield):
        return f"its shield is a {type(sh).__name__}, not a QP shield"
    if sh.soft:
        return "its shield has soft rows"
    if sh.infeasible == "human":
        return "its infeasibility policy needs u_h, which the batch does not take"
    return ""


def _formulation_batch(form: Any, ctxs: Sequence[tuple[str, Any]], first: Any) -> RouteResult:
    """The ``batch_shield`` route of a formulation: its default shield batched over every case.

    Against the exact QP answer where the QP is feasible; where it is not, the policy decides and
    the batch must agree with the first single-step route (as :func:`hcbf_qp.formulation.run_backends`).
    """
    from .batch import BatchShield
    from .formulation.checks import _exact_qp

    sh = form.shield()
    m = form.dynamics.m
    pr = [form.params(ctx) for _, ctx in ctxs]
    X = np.array([ctx.x_a for _, ctx in ctxs], dtype=float)
    UC = np.array([ctx.u_c for _, ctx in ctxs], dtype=float)
    P = {k: np.array([p[k] for p, _ in pr], dtype=float) for k in pr[0][0]}
    R = {k: np.array([r[k] for _, r in pr], dtype=float) for k in pr[0][1]}
    n = len(ctxs)
    batch = BatchShield(sh)
    t0 = time.perf_counter()
    sol = batch.step(X, UC, P, R)
    dt = (time.perf_counter() - t0) / n
    ok = sol.ok
    u: list[list[float] | None] = []
    st: list[str] = []
    failed: list[bool] = []
    abs_e = rel_e = 0.0
    for i, (_, ctx) in enumerate(ctxs):
        status = sol.status[i].value
        exact = _exact_qp(sh.build(ctx.x_a, ctx.u_c, *pr[i]))
        ref = None if exact is None else exact[:m]
        if ref is None and first is not None:  # infeasible: agree with the first route
            ref_status = first.status[i]
            agree = ("ok" if status == "optimal" else status) == ref_status or (
                not ok[i] and first.u_b[i] is None)
            ref = None if first.u_b[i] is None else np.asarray(first.u_b[i])
            if not agree:
                u.append(None)
                st.append(f"status {status}, the first route gave {ref_status}")
                failed.append(True)
                continue
        st.append("ok" if status == "optimal" else status)
        if not ok[i]:
            u.append(None)
            failed.append(exact is not None)
            continue
        ub = sol.u_b[i]
        u.append(ub.tolist())
        failed.append(False)
        if ref is not None:
            d = float(np.abs(ub - ref).max())
            abs_e = max(abs_e, d)
            rel_e = max(rel_e, d / max(1.0, float(np.abs(ref).max())))
    times = np.where(ok, dt, math.nan)
    return RouteResult("batch_shield", 100.0 * float(sh.tolerance), u, st, times, abs_e, rel_e, failed)


def _crosscheck_formulation(
    cases: Iterable[Any], routes: Sequence[str] | None, spec: Any
) -> CrosscheckReport:
    """Every backend's shield of one formulation against the exact QP answer, and its derivatives."""
    from .formulation import Context, Formulation, check_derivatives, make_formulation, run_backends

    form = spec if isinstance(spec, Formulation) else make_formulation(spec)
    ctxs: list[tuple[str, Any]] = []
    for i, c in enumerate(cases):
        ctx = c[1] if isinstance(c, tuple) and len(c) == 2 else c
        if not isinstance(ctx, Context):
            raise InvalidInputError(
                f"cases[{i}]", c, f"a Context (or (str, Context)) for formulation {form.name!r}"
            )
        form.check_context(ctx)
        ctxs.append(("case", ctx) if ctx is c else (str(c[0]), ctx))
    if not ctxs:
        raise InvalidInputError("cases", ctxs, "at least one case")
    supported = [f"shield:{b}" for b in form.backends()]
    batch_why = _batch_refusal(form)
    if not batch_why:
        supported.append("batch_shield")
    names = list(r for r in supported if r not in OPT_IN_ROUTES) if routes is None else list(routes)
    for nm in names:
        if nm not in supported:
            raise UnknownNameError(
                "routes", nm, f"a route of formulation {form.name!r}: " + ", ".join(supported)
            )
    if not names:
        raise InvalidInputError("routes", routes, "at least one route")
    left_out = {r: OPT_IN_ROUTES[r] for r in supported if r in OPT_IN_ROUTES and r not in names}
    if batch_why:
        left_out["batch_shield"] = batch_why
    derivatives = check_derivatives(form, ctxs)  # first: its messages name the formulation's params
    shield_names = [nm for nm in names if nm != "batch_shield"]
    runs = run_backends(form, ctxs, [nm.split(":", 1)[1] for nm in shield_names]) if shield_names else []
    results = []
    for nm, run in zip(shield_names, runs):
        abs_e = max((e for e in run.abs_errors if e is not None), default=0.0)
        results.append(RouteResult(nm, 100.0 * run.check.tolerance, run.u_b, run.status, run.times, abs_e,
                                   run.check.max_rel_error, run.failed))
    if "batch_shield" in names:
        results.insert(names.index("batch_shield"), _formulation_batch(form, ctxs, runs[0] if runs else None))
    return CrosscheckReport(
        [c for _, c in ctxs], results, left_out, formulation=form.name, reference="exact_qp",
        derivatives=derivatives, backends=[run.check for run in runs],
    )

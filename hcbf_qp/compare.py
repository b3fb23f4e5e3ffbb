r"""Every formulation on the same scenario with the same seeds: the comparison table.

Two scenarios:

``"pilot"`` (default)
    The simulated pilot experiment (:mod:`hcbf_qp.sim`, ``docs/simulation.md``): a cohort of
    simulated operators (:func:`~hcbf_qp.sim.operator_params.sample_operators`, the same as
    ``hcbf-qp reproduce``'s for a seed) drives the whole task under the proposed controller with
    each formulation as its region law (:class:`~hcbf_qp.sim.region_law.FormulationLaw`), plus
    the paper's closed form (:class:`~hcbf_qp.sim.region_law.CircleClosedForm`) as the
    reference row ``paper``. Each operator's noise is the same for every formulation.
``"stress"``
    A randomised adversarial episode for each seed (:func:`stress_episode`): the F-AC tracks a
    smooth reference, the centre :math:`x_h` runs away from the vehicle, the gripper commands
    jump among fully closed and open, the path tangent turns, an obstacle pursues the
    vehicle. The vehicle is the paper's single integrator without saturation (a formulation's
    own input limits excepted). Every formulation sees the same random inputs (3-D ones are
    drawn and the first n components used).

Columns (per formulation, over its runs):

* **exits** -- region exits of a vehicle that started inside: episodes outside the region
  while :math:`\alpha > 0` (pilot; the metrics of :mod:`hcbf_qp.sim.metrics`) or transitions
  from inside to outside while :math:`\beta > 0` (stress); **deepest** the largest excursion
  (mm) while :math:`\alpha > 0` (pilot) / :math:`\beta > 0` (stress), and, second figure,
  while :math:`\beta > 0` (pilot) / while the region's smallest feature (its smallest radius of
  curvature, :meth:`~hcbf_qp.formulation.Formulation.feature_size`; the circle's radius) is at
  least 1 cm (stress);
* **effort** -- :math:`\int\|u_b\|^2 dt` (m^2/s, mean per run);
* **RMSE** -- tracking error (m, mean per run): to the path (pilot), to the reference (stress);
* **time** -- task time (s, pilot) / the worst exit relative to one step of relative motion
  (stress, ``margin``: :math:`\max\,\mathrm{exc}_{k+1}/\delta_k`, :math:`\delta_k` =
  :math:`\Delta t(\|u_a\| + \|\dot x_h\| + \kappa|\dot\beta| + \kappa\beta|\dot\psi| +
  \sum|\dot\alpha_k|)`);
* **collisions** with the obstacle;
* **infeasible** -- steps whose status is not ``OPTIMAL``, by status (``RELAXED``,
  ``FALLBACK``, ``OPTIMAL_INACCURATE``) and runs ended by a raised error (``raised``);
* **solve** -- median and 99th percentile of ``Solution.total_time`` (us) over every step
  (for ``paper``: the time of :func:`hcbf_qp.paper.proposed_law`);
* **sampled-data columns** (issue 14): **exits>1nm** the exits deeper than
  :data:`hcbf_qp.sim.metrics.EXIT_TOLERANCE` (1e-9 m; pilot: episodes while :math:`\alpha > 0`,
  stress: transitions while :math:`\beta > 0`); **chatter** the total variation of the applied
  input :math:`u_a` per second (m/s^2) and its power above 50 Hz ((m/s)^2), in Area B (pilot,
  where the operator takes over) or over the episode (stress), mean per run
  (:func:`hcbf_qp.sim.metrics.chatter`); **applied effort** :math:`\int\|u_a - u_c\|^2 dt`
  (m^2/s, mean per run), the correction after the top-speed saturation, beside ``effort`` on the
  law's :math:`u_b`.

Nothing here is a wall-clock assertion; times are reported, not judged.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ._validate import as_float, check_choice
from .errors import HcbfError, OutOfRangeError, ShapeError, UnknownNameError
from .formulation import (
    Context,
    Formulation,
    available_formulations,
    builtin_formulations,
    limited_rate,
    make_formulation,
)

__all__ = [
    "SCENARIOS",
    "Comparison",
    "FormulationResult",
    "RunRecord",
    "StressConfig",
    "check_backend_name",
    "compare",
    "default_formulations",
    "stress_episode",
]

SCENARIOS: tuple[str, ...] = ("pilot", "stress")
PAPER = "paper"
EXIT_TOLERANCE = 1e-9
"""Depth (m) beyond which an exit counts in the ``exits>1nm`` column (as :mod:`hcbf_qp.sim.metrics`)."""
"""Name of the reference row: the paper's closed form (:func:`hcbf_qp.paper.proposed_law`)."""


def check_backend_name(backend: Any) -> str:
    """``backend`` if it is ``"auto"`` or a known backend name, else a typed error listing them.

    Whether a known backend is installed and suits each formulation is decided per formulation
    (one that cannot use it is reported as not run); a name that is no backend at all is the
    caller's error, raised before anything runs.

    Parameters
    ----------
    backend : str
        ``"auto"`` or a name of :data:`hcbf_qp.solvers.REGISTRY`.

    Raises
    ------
    UnknownNameError
        Not ``"auto"`` and not a known backend (the message lists the known ones).
    """
    from .solvers import REGISTRY

    if not isinstance(backend, str):
        raise ShapeError("backend", backend, "a backend name (str)")
    known = ["auto", *(s.name for s in REGISTRY)]
    if backend not in known:
        raise UnknownNameError("backend", backend, "one of " + ", ".join(map(repr, known)))
    return backend


def default_formulations() -> tuple[str, ...]:
    """The built-in formulations, the paper's circle first."""
    names = list(builtin_formulations())
    names.sort(key=lambda n: (n != "circle", n))
    return tuple(names)


# ---------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------


@dataclass
class RunRecord:
    r"""One run (an operator of the pilot cohort, or one stress episode) of one formulation.

    Lengths in m, times in s, effort in m^2/s; ``None`` where a quantity does not apply.

    Attributes
    ----------
    run : int
        Operator index (pilot) or episode index (stress).
    steps : int
        Control steps run.
    finished : bool
        The task finished (pilot) / the episode ran to its end (stress).
    exits : int
        Region exits (see the module docstring).
    deepest, deepest_any : float
        The two deepest-excursion figures (m).
    effort : float
        :math:`\int\|u_b\|^2 dt` (m^2/s).
    rmse : float
        Tracking error (m).
    task_time : float or None
        Task time (s, pilot).
    margin : float or None
        Worst exit over one step of relative motion (stress).
    collisions : int
        Contact episodes with the obstacle.
    clearance : float or None
        Smallest distance to the obstacle minus both radii (m).
    statuses : dict of str to int
        Steps per shield status.
    error, error_time : str or None, float or None
        The error that ended the run and when (s).
    times : ndarray
        Every step's solve time (s).
    areas : dict of str to dict
        Pilot: per area (``"A"``, ``"B"``, ``"C"``, ``"all"``) its ``rmse`` (m) and ``time``
        (s), for the paired differences; empty for stress episodes.
    exits_deep : int
        Exits deeper than 1e-9 m (see the module docstring).
    chatter_tv, chatter_hf : float
        Chatter of :math:`u_a` in Area B (pilot) or the episode (stress): m/s^2, (m/s)^2.
    effort_applied : float
        :math:`\int\|u_a - u_c\|^2 dt` (m^2/s).
    """

    run: int
    steps: int = 0
    finished: bool = False
    exits: int = 0
    deepest: float = 0.0
    deepest_any: float = 0.0
    effort: float = 0.0
    rmse: float = 0.0
    task_time: float | None = None
    margin: float | None = None
    collisions: int = 0
    clearance: float | None = None
    statuses: dict[str, int] = field(default_factory=dict)
    error: str | None = None
    error_time: float | None = None
    times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    areas: dict[str, dict[str, float]] = field(default_factory=dict)
    exits_deep: int = 0
    chatter_tv: float = 0.0
    chatter_hf: float = 0.0
    effort_applied: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (times left out: the row has their statistics)."""
        d = asdict(self)
        d.pop("times")
        return d


@dataclass
class FormulationResult:
    """Every run of one formulation, and its summary.

    Attributes
    ----------
    name : str
    backend : str
    rows : int
        Constraint rows of its shield.
    description : str
    runs : list of RunRecord
    error : str or None
        Why the formulation was not run (e.g. a backend it does not support).
    """

    name: str
    backend: str
    rows: int
    description: str
    runs: list[RunRecord]
    error: str | None = None

    @property
    def ok_runs(self) -> list[RunRecord]:
        """Runs that were not ended by an error."""
        return [r for r in self.runs if r.error is None]

    def summary(self) -> dict[str, Any]:
        """The table's numbers (JSON-ready)."""
        runs = self.runs
        ok = self.ok_runs
        t = np.concatenate([r.times for r in runs]) if runs else np.zeros(0)
        st: dict[str, int] = {}
        for r in runs:
            for k, v in r.statuses.items():
                st[k] = st.get(k, 0) + v

        def mean(vals: list[float]) -> float | None:
            return float(np.mean(vals)) if vals else None

        margins = [r.margin for r in ok if r.margin is not None]
        clear = [r.clearance for r in runs if r.clearance is not None]
        return {
            "formulation": self.name,
            "backend": self.backend,
            "rows": self.rows,
            "runs": len(runs),
            "finished": sum(r.finished for r in runs),
            "exits": int(sum(r.exits for r in runs)),
            "deepest_m": float(max((r.deepest for r in runs), default=0.0)),
            "deepest_any_m": float(max((r.deepest_any for r in runs), default=0.0)),
            "effort": mean([r.effort for r in ok]),
            "rmse_m": mean([r.rmse for r in ok]),
            "task_time_s": mean([r.task_time for r in ok if r.task_time is not None]),
            "margin": float(max(margins)) if margins else None,
            "collisions": int(sum(r.collisions for r in runs)),
            "min_clearance_m": float(min(clear)) if clear else None,
            "steps": int(sum(r.steps for r in runs)),
            "statuses": st,
            "not_optimal": {k: v for k, v in st.items() if k != "optimal"},
            "raised": [
                {"run": r.run, "error": r.error, "t": r.error_time} for r in runs if r.error is not None
            ],
            "solve_median_us": float(np.median(t) * 1e6) if t.size else None,
            "solve_p99_us": float(np.percentile(t, 99) * 1e6) if t.size else None,
            "error": self.error,
            "exits_deep": int(sum(r.exits_deep for r in runs)),
            "chatter_tv": mean([r.chatter_tv for r in ok]),
            "chatter_hf": mean([r.chatter_hf for r in ok]),
            "effort_applied": mean([r.effort_applied for r in ok]),
        }


@dataclass
class Comparison:
    """Outcome of :func:`compare`.

    Attributes
    ----------
    scenario : str
    seed : int
    runs : int
        Runs per formulation (operators or episodes).
    results : list of FormulationResult
    config : dict
        What was run (JSON-ready).
    """

    scenario: str
    seed: int
    runs: int
    results: list[FormulationResult]
    config: dict[str, Any]

    def nothing_ran(self) -> bool:
        """No formulation (the paper's reference row aside) has a run that did not raise."""
        return not any(r.ok_runs for r in self.results if r.name != PAPER)

    def reference(self) -> str | None:
        """The row the others are compared against: ``circle`` if run, else ``paper``, else None."""
        names = [r.name for r in self.results if r.error is None and r.runs]
        for cand in ("circle", PAPER):
            if cand in names:
                return cand
        return None

    def differences(self) -> dict[str, dict[str, dict[str, Any]]]:
        r"""Paired differences formulation - reference (:meth:`reference`) per metric and area.

        Pilot: ``rmse`` and ``time`` per area (A, B, C, all), paired by operator; stress:
        ``rmse`` and ``effort`` over the episode (area ``"all"``), paired by episode. Runs
        ended by an error in either row are left out of that pair. Each value is
        :meth:`hcbf_qp.stats.PairedDifference.to_dict` (mean, 95 % bootstrap interval, Wilcoxon
        and paired t p-values, effect sizes, caveats).

        Returns
        -------
        dict
            ``{formulation: {metric: {area: statistics}}}``; empty without a reference.
        """
        from .stats import paired_difference

        ref_name = self.reference()
        if ref_name is None:
            return {}
        ref = next(r for r in self.results if r.name == ref_name)
        pilot = self.scenario == "pilot"
        metrics = ("rmse", "time") if pilot else ("rmse", "effort")
        areas = ("A", "B", "C", "all") if pilot else ("all",)

        def value(rec: RunRecord, metric: str, area: str) -> float | None:
            if pilot:
                return rec.areas.get(area, {}).get(metric)
            return float(getattr(rec, metric))

        out: dict[str, dict[str, dict[str, Any]]] = {}
        ref_runs = {r.run: r for r in ref.runs if r.error is None}
        for res in self.results:
            if res.name == ref_name or res.error is not None:
                continue
            pairs = [(r, ref_runs[r.run]) for r in res.runs if r.error is None and r.run in ref_runs]
            if not pairs:
                continue
            out[res.name] = {}
            for metric in metrics:
                out[res.name][metric] = {}
                for area in areas:
                    va = [value(x, metric, area) for x, _ in pairs]
                    vb = [value(y, metric, area) for _, y in pairs]
                    a = [v for v in va if v is not None]
                    b = [v for v in vb if v is not None]
                    if len(a) != len(va) or len(b) != len(vb):
                        continue
                    d = paired_difference(a, b, label=f"{metric} {area}: {res.name} - {ref_name}", seed=0)
                    out[res.name][metric][area] = d.to_dict()
        return out

    def table(self) -> str:
        """The plain-text table."""
        pilot = self.scenario == "pilot"
        what = f"{self.runs} operator(s)" if pilot else f"{self.runs} episode(s)"
        head = [
            f"compare-formulations: scenario {self.scenario!r}, {what}, seed {self.seed}"
            + (f", backend {self.config.get('backend')!r}" if self.config.get("backend") != "auto" else ""),
            "",
        ]
        cols = [
            ("formulation", "<"),
            ("backend", "<"),
            ("rows", ">"),
            ("exits", ">"),
            ("deepest [mm]", ">"),
            ("effort [m2/s]", ">"),
            ("RMSE [m]", ">"),
            ("time [s]" if pilot else "margin", ">"),
            ("collisions", ">"),
            ("infeasible / handled", "<"),
            ("solve med/p99 [us]", ">"),
            ("exits>1nm", ">"),
            ("chatter TV/HF" + (" (B)" if pilot else ""), ">"),
            ("applied effort", ">"),
        ]
        rows = []
        for res in self.results:
            s = res.summary()
            if res.error is not None:
                rows.append(
                    [
                        res.name,
                        res.backend or "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "not run: " + res.error,
                        "-",
                        "-",
                        "-",
                        "-",
                    ]
                )
                continue
            handled = ", ".join(f"{v} {k.upper()}" for k, v in sorted(s["not_optimal"].items()))
            if s["raised"]:
                first = s["raised"][0]
                raised = f"{len(s['raised'])} run(s) raised ({first['error']}"
                raised += f" at t = {first['t']:.2f} s)" if first["t"] is not None else ")"
                handled = (handled + "; " if handled else "") + raised
            deep = f"{1e3 * s['deepest_m']:.2f} / {1e3 * s['deepest_any_m']:.2f}"
            eff = "-" if s["effort"] is None else _num(s["effort"])
            rmse = "-" if s["rmse_m"] is None else f"{s['rmse_m']:.3f}"
            if pilot:
                t3 = "-" if s["task_time_s"] is None else f"{s['task_time_s']:.2f}"
            else:
                t3 = "-" if s["margin"] is None else f"{s['margin']:.2f}"
            med = (
                "-"
                if s["solve_median_us"] is None
                else f"{s['solve_median_us']:.1f} / {s['solve_p99_us']:.1f}"
            )
            rows.append(
                [
                    res.name,
                    res.backend,
                    str(res.rows),
                    str(s["exits"]),
                    deep,
                    eff,
                    rmse,
                    t3,
                    str(s["collisions"]),
                    handled or "0",
                    med,
                    str(s["exits_deep"]),
                    "-" if s["chatter_tv"] is None else f"{_num(s['chatter_tv'])} / {_num(s['chatter_hf'])}",
                    "-" if s["effort_applied"] is None else _num(s["effort_applied"]),
                ]
            )
        widths = [max(len(c[0]), *(len(r[j]) for r in rows)) for j, c in enumerate(cols)]

        def fmt(cells: Sequence[str]) -> str:
            out = []
            for (_, al), w, c in zip(cols, widths, cells):
                out.append(c.ljust(w) if al == "<" else c.rjust(w))
            return "  ".join(out).rstrip()

        lines = [*head, fmt([c[0] for c in cols]), "-" * len(fmt([c[0] for c in cols]))]
        lines += [fmt(r) for r in rows]
        lines.append("")
        if pilot:
            lines.append(
                "exits: episodes outside the region while alpha > 0, summed over the operators; deepest: "
                "while alpha > 0 / while beta > 0; effort, RMSE (to the path) and time: mean per run"
            )
        else:
            lines.append(
                "exits: inside-to-outside transitions while beta > 0, summed; deepest: while beta > 0 / "
                "while the region's smallest radius of curvature >= 1 cm; margin: the worst exit over one "
                "step of relative motion; RMSE to the reference"
            )
        lines.append(
            "infeasible / handled: steps not OPTIMAL by status, and runs ended by a raised error; solve: "
            "Solution.total_time over every step"
        )
        lines.append(
            "exits>1nm: exits deeper than 1e-9 m; chatter: total variation of u_a per second [m/s2] / its "
            "power above 50 Hz [(m/s)2]" + (" in Area B" if pilot else "")
            + ", mean per run; applied effort: int |u_a - u_c|^2 dt [m2/s] (after saturation), mean per run"
        )
        diffs = self.differences()
        if diffs:
            lines.append("")
            lines.append(
                f"Paired differences formulation - {self.reference()} per "
                + ("operator" if pilot else "episode")
                + ": mean [95 % bootstrap CI] (Wilcoxon p, paired t p, rank-biserial r, d_z); * significant "
                "at 5 % (Wilcoxon)"
            )
            for name, per in diffs.items():
                for metric, by_area in per.items():
                    for area, d in by_area.items():
                        lines.append(f"  {name:14s} {metric:6s} {area:3s} {_diff_line(d)}")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types: the configuration, every formulation's summary and runs."""
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "runs": self.runs,
            "config": self.config,
            "reference": self.reference(),
            "differences": self.differences(),
            "formulations": [
                {
                    "name": r.name,
                    "backend": r.backend,
                    "rows": r.rows,
                    "description": r.description,
                    "summary": r.summary(),
                    "runs": [x.to_dict() for x in r.runs],
                }
                for r in self.results
            ],
        }


def _diff_line(d: dict[str, Any]) -> str:
    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:+.3g}"

    def p(v: float | None) -> str:
        return "-" if v is None else f"{v:.3g}"

    star = "*" if d["wilcoxon_p"] is not None and d["wilcoxon_p"] < 0.05 else " "
    ci = "-" if d["ci_low"] is None else f"[{f(d['ci_low'])}, {f(d['ci_high'])}]"
    return (
        f"{f(d['mean'])} {ci}{star} (n = {d['n']}, p = {p(d['wilcoxon_p'])}, t p = {p(d['ttest_p'])}, "
        f"r = {p(d['rank_biserial'])}, d_z = {p(d['cohen_dz'])})"
    )


def _num(v: float) -> str:
    if v == 0.0:
        return "0"
    if abs(v) >= 1e4 or abs(v) < 1e-3:
        return f"{v:.2e}"
    return f"{v:.3f}"


# ---------------------------------------------------------------------------
# the pilot scenario
# ---------------------------------------------------------------------------


class _TimedPaper:
    """The paper's closed form (:class:`~hcbf_qp.sim.region_law.CircleClosedForm`) with its call timed."""

    formulation = PAPER
    backend = "closed_form"

    def __init__(self, **params: Any) -> None:
        from .sim.region_law import CircleClosedForm

        self._law = CircleClosedForm(**params)
        self.alpha_max = self._law.alpha_max
        self.times: list[float] = []
        self.statuses: dict[str, int] = {}

    def reset(self, dt: float) -> None:
        self.times = []
        self.statuses = {}

    def __call__(self, *args: Any) -> tuple[tuple[float, ...], bool]:
        t0 = time.perf_counter()
        out = self._law(*args)
        self.times.append(time.perf_counter() - t0)
        return out

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        return self._law.excursion(x_a, x_h, alpha)


def _pilot_run(job: tuple[Any, ...]) -> RunRecord:
    spec, backend, options, i, op, noise_seed, vehicle = job
    from .sim.controllers import Proposed
    from .sim.loop import simulate
    from .sim.metrics import compute_metrics
    from .sim.operator import SimulatedOperator
    from .sim.region_law import FormulationLaw
    from .sim.scenario import default_scenario

    plant = None
    if vehicle != "single_integrator":  # issue 16: the vehicle's plant, controller and task
        from .sim.vehicle import pilot_controller, pilot_scenario

        ctrl: Any = pilot_controller(vehicle, formulation=spec, backend=backend)
        law, plant, sc = ctrl.law, ctrl.plant, pilot_scenario(vehicle)
    elif spec == PAPER:
        law = _TimedPaper(**options)
    else:
        law = FormulationLaw(spec, backend, **options)
    if plant is None:
        ctrl, sc = Proposed(law), default_scenario()
    rec = RunRecord(run=i)
    try:
        log = simulate(SimulatedOperator(op), ctrl, scenario=sc, seed=noise_seed, plant=plant)
    except HcbfError as exc:
        rec.error = f"{type(exc).__name__}: {exc}"
        n = len(law.times)
        rec.error_time = n * 0.002
        rec.steps = n
        rec.times = np.asarray(law.times)
        rec.statuses = dict(law.statuses) if law.statuses else {}
        return rec
    metrics = compute_metrics(log, law)
    per_area = metrics.areas
    rec.areas = {a: {"rmse": float(v.rmse), "time": float(v.time)} for a, v in per_area.items()}
    m = per_area["all"]
    rec.steps = len(log)
    rec.finished = bool(log.finished)
    rec.exits = int(m.exits or 0)
    rec.deepest = float(m.max_excursion or 0.0)
    rec.deepest_any = float(m.max_excursion_any or 0.0)
    rec.effort = float(m.effort)
    rec.rmse = float(m.rmse)
    rec.task_time = float(m.time)
    rec.collisions = int(m.collisions)
    if log.t_trigger is not None:
        sc = log.scenario
        d = np.hypot(log.x_a[:, 0] - sc.obstacle.track_x, log.x_a[:, 1] - log.obstacle_y)
        rec.clearance = float((d - sc.obstacle.radius - sc.vehicle_radius)[log.t >= log.t_trigger].min())
    rec.times = np.asarray(law.times)
    rec.statuses = dict(law.statuses) if law.statuses else {"optimal": len(log)}
    rec.exits_deep = int(m.exits_deep or 0)
    rec.effort_applied = float(m.effort_applied)
    mb = metrics.areas.get("B")
    if mb is not None:
        rec.chatter_tv, rec.chatter_hf = float(mb.chatter_tv), float(mb.chatter_hf)
    return rec


# ---------------------------------------------------------------------------
# the stress scenario
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StressConfig:
    """The randomised adversarial episode (SI units).

    Attributes
    ----------
    duration : float
        Episode length (s).
    dt : float
        Control step (s), the paper's 2 ms.
    v_max : float
        The vehicle's speed the contraction limit counts on (m/s); a formulation's
        ``guaranteed_speed`` may lower it.
    eps : float
        Radius filter time constant (s).
    fac_speed : float
        Largest F-AC speed (m/s).
    human_speed : float
        Largest speed of the region centre (m/s): the adversarial operator.
    switch : float
        Interval between new operator commands (s).
    obstacle_speed, obstacle_radius, vehicle_radius : float
        The pursuing obstacle (m/s, m; faster than the centre, slower than the vehicle) and the
        vehicle's body radius for collisions (m).
    """

    duration: float = 6.0
    dt: float = 0.002
    v_max: float = 2.0
    eps: float = 0.05
    fac_speed: float = 1.5
    human_speed: float = 1.0
    switch: float = 0.5
    obstacle_speed: float = 1.2
    obstacle_radius: float = 0.4
    vehicle_radius: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "duration",
            "dt",
            "v_max",
            "eps",
            "fac_speed",
            "human_speed",
            "switch",
            "obstacle_speed",
        ):
            as_float(name, getattr(self, name), positive=True)
        for name in ("obstacle_radius", "vehicle_radius"):
            as_float(name, getattr(self, name), nonnegative=True)
        if self.human_speed >= self.v_max:
            raise OutOfRangeError("human_speed", self.human_speed, f"a speed below v_max = {self.v_max}")


@dataclass
class StressLog:
    """Time series of one stress episode (N steps; N + 1 states)."""

    t: np.ndarray
    x_a: np.ndarray
    x_h: np.ndarray
    ref: np.ndarray
    beta: np.ndarray
    u_b: np.ndarray
    travel: np.ndarray
    excursion: np.ndarray
    feature: np.ndarray
    obstacle: np.ndarray
    statuses: list[str]
    times: np.ndarray
    error: str | None = None
    u_a: np.ndarray | None = None


def _stress_inputs(seed: int, cfg: StressConfig, N: int) -> dict[str, Any]:
    """Every random input of an episode, drawn in 3-D in a fixed order (shared by every formulation)."""
    rng = np.random.default_rng(seed)
    dt = cfg.dt
    t = np.arange(N + 1) * dt
    head = rng.uniform(-math.pi, math.pi)
    d0 = np.array([math.cos(head), math.sin(head), 0.0])
    r0 = rng.normal(size=3)
    amps = rng.normal(size=(2, 3))
    om = rng.uniform(0.4, 1.2, size=2)
    ph = rng.uniform(0, 2 * math.pi, size=2)
    amps *= (0.2 / om)[:, None] / np.linalg.norm(amps, axis=1)[:, None]  # |d/dt| <= 0.2 m/s each
    ref = r0 + 0.8 * t[:, None] * d0
    refd = np.tile(0.8 * d0, (N + 1, 1))
    refdd = np.zeros((N + 1, 3))
    for j in range(2):
        ref += amps[j] * np.sin(om[j] * t + ph[j])[:, None]
        refd += amps[j] * om[j] * np.cos(om[j] * t + ph[j])[:, None]
        refdd -= amps[j] * om[j] ** 2 * np.sin(om[j] * t + ph[j])[:, None]
    psi = np.unwrap(np.arctan2(refd[:, 1], refd[:, 0]))
    psi_dot = (refd[:, 0] * refdd[:, 1] - refd[:, 1] * refdd[:, 0]) / (refd[:, 0] ** 2 + refd[:, 1] ** 2)
    n_sw = math.ceil(cfg.duration / cfg.switch) + 1
    modes = rng.choice(3, size=n_sw, p=[0.5, 0.35, 0.15])  # flee, random, still
    rand_v = rng.normal(size=(n_sw, 3))
    rand_v *= (cfg.human_speed * rng.uniform(0.3, 1.0, size=n_sw) / np.linalg.norm(rand_v, axis=1))[:, None]
    levels = np.array([0.0, 0.05, 0.3, 0.8, 1.0])
    alpha_cmd = levels[rng.integers(0, levels.size, size=(n_sw, 3))]
    alpha_cmd[0] = 0.8
    side = rng.normal(size=3)
    side[2] = 0.0
    p_o0 = r0 + 3.0 * side / np.linalg.norm(side)  # the pursuer starts 3 m from the vehicle
    return {
        "t": t,
        "ref": ref,
        "refd": refd,
        "psi": psi,
        "psi_dot": psi_dot,
        "modes": modes,
        "rand_v": rand_v,
        "alpha_cmd": alpha_cmd,
        "p_o0": p_o0,
        "flee_dir": rng.normal(size=(n_sw, 3)),
    }


def stress_episode(
    form: Formulation, shield: Any, seed: int, config: StressConfig | None = None
) -> StressLog:
    r"""Run one randomised adversarial episode with a formulation's shield.

    Per step (2 ms): the F-AC :math:`u_c = \dot r + 2(r - x_a)` (clipped to ``fac_speed``)
    tracks a smooth reference :math:`r(t)` (0.8 m/s drift plus two sinusoids); every
    ``switch`` seconds the operator picks a mode, *flee* (the centre runs straight away from the
    vehicle at ``human_speed``), *random* (a constant random velocity) or *still*, and a
    gripper command among :math:`\{0, 0.05, 0.3, 0.8, 1\}\alpha_{max}`; the filtered radius
    follows with the shape-aware contraction limit (:func:`hcbf_qp.formulation.limited_rate`
    with the formulation's ``boundary_gain`` and ``guaranteed_speed``); the path tangent is the
    reference's heading; an obstacle, starting 3 m away, pursues the vehicle at
    ``obstacle_speed`` (its velocity, held over the step, is the context's exact rate). The
    vehicle integrates :math:`x_a \mathrel{+}= \Delta t\,(u_c + u_b)`.

    Parameters
    ----------
    form : Formulation
    shield : Shield
        The formulation's shield (built once, reused over episodes).
    seed : int
        Seed of the episode's random inputs.
    config : StressConfig, optional

    Returns
    -------
    StressLog
        An error raised by the shield ends the episode and is kept in ``error``.
    """
    cfg = config if config is not None else StressConfig()
    n = form.n
    N = round(cfg.duration / cfg.dt)
    dt = cfg.dt
    inp = _stress_inputs(seed, cfg, N)
    am = form.alpha_max
    gain = form.boundary_gain
    if gain is not None:
        gain = float(gain)  # a numpy float would keep every step's arithmetic in numpy scalars
    kap = 1.0 if gain is None else gain
    v_lim = float(form.guaranteed_speed(cfg.v_max))
    needs = form.needs
    driven = "alpha_axes" in needs
    sw = max(1, round(cfg.switch / dt))
    ref = inp["ref"][:, :n]
    refd = inp["refd"][:, :n]
    p_o = np.zeros((N + 1, n))
    p_o[0] = inp["p_o0"][:n]
    x_a = ref[0].copy()
    x_h = ref[0].copy()
    beta = 0.8 * am
    betas = [0.8 * am] * n
    X_a = np.zeros((N + 1, n))
    X_h = np.zeros((N + 1, n))
    B = np.zeros(N + 1)
    U_b = np.zeros((N, n))
    U_a = np.zeros((N, n))
    travel = np.zeros(N)
    axes_log = np.zeros((N + 1, n))
    X_a[0], X_h[0], B[0] = x_a, x_h, beta
    axes_log[0] = betas
    statuses: list[str] = []
    times: list[float] = []
    error = None
    ctx = Context(x_a=[], x_h=[], xh_dot=[], alpha=0.0, alpha_dot=0.0, u_c=[], u_h=[])
    steps = N
    for k in range(N):
        j = k // sw
        mode = int(inp["modes"][j])
        if mode == 0:
            e = x_h - x_a
            ne = float(np.linalg.norm(e))
            dirv = e / ne if ne > 1e-9 else inp["flee_dir"][j, :n] / np.linalg.norm(inp["flee_dir"][j, :n])
            u_h = cfg.human_speed * dirv
        elif mode == 1:
            u_h = inp["rand_v"][j, :n].copy()
        else:
            u_h = np.zeros(n)
        u_c = refd[k] + 2.0 * (ref[k] - x_a)
        sp = float(np.linalg.norm(u_c))
        if sp > cfg.fac_speed:
            u_c *= cfg.fac_speed / sp
        xa_l, xh_l, uh_l = x_a.tolist(), x_h.tolist(), u_h.tolist()
        a_cmd = float(inp["alpha_cmd"][j, 0]) * am
        bdot = limited_rate(a_cmd, beta, cfg.eps, xa_l, xh_l, uh_l, v_max=v_lim, gain=gain)
        ctx.x_a, ctx.x_h, ctx.xh_dot, ctx.u_c, ctx.u_h = xa_l, xh_l, uh_l, u_c.tolist(), uh_l
        ctx.alpha, ctx.alpha_dot, ctx.t = beta, bdot, k * dt
        ax_dot = [0.0] * n
        if driven:
            for q in range(n):  # each radius: a share 1/sqrt(n) of the conservative limit
                ax_dot[q] = limited_rate(
                    float(inp["alpha_cmd"][j, q]) * am, betas[q], cfg.eps, xa_l, xh_l, uh_l, v_max=v_lim,
                    gain=math.sqrt(n) * kap,
                )
            ctx.alpha_axes, ctx.alpha_axes_dot = list(betas), ax_dot
        if "path" in needs:
            ctx.path_angle = float(inp["psi"][k])
            ctx.path_rate = float(inp["psi_dot"][k])
        eo = x_a - p_o[k]
        neo = float(np.linalg.norm(eo))
        v_o = cfg.obstacle_speed * eo / neo if neo > 1e-9 else np.zeros(n)  # the pursuer's velocity
        if "obstacle" in needs:
            ctx.obstacle = p_o[k].tolist()
            ctx.obstacle_velocity = v_o.tolist()
            ctx.obstacle_radius = cfg.obstacle_radius
        try:
            sol = form.step(shield, ctx)
        except HcbfError as exc:
            error = f"{type(exc).__name__}: {exc}"
            steps = k
            break
        statuses.append(sol.status.value)
        times.append(sol.total_time)
        u_b = sol.u_b
        u_a = u_c + u_b
        U_b[k] = u_b
        U_a[k] = u_a
        travel[k] = dt * (
            float(np.linalg.norm(u_a))
            + float(np.linalg.norm(u_h))
            + kap * abs(bdot)
            + (kap * beta * abs(float(inp["psi_dot"][k])) if "path" in needs else 0.0)
            + (sum(abs(v) for v in ax_dot) if driven else 0.0)
        )
        x_a = x_a + dt * u_a
        x_h = x_h + dt * u_h
        p_o[k + 1] = p_o[k] + dt * v_o
        beta = min(am, max(0.0, beta + dt * bdot))
        if driven:
            betas = [min(am, max(0.0, b + dt * d)) for b, d in zip(betas, ax_dot)]
        X_a[k + 1], X_h[k + 1], B[k + 1] = x_a, x_h, beta
        axes_log[k + 1] = betas
    M = steps + 1
    fields: dict[str, np.ndarray] = {}
    if "path" in needs:
        fields["path_angle"] = inp["psi"][:M]
        fields["path_rate"] = inp["psi_dot"][:M]
    if driven:
        fields["alpha_axes"] = axes_log[:M]
    if "obstacle" in needs:
        fields["obstacle"] = p_o[:M]
    excur = np.asarray(form.excursion(X_a[:M], X_h[:M], B[:M], **fields), dtype=float)
    feat = np.asarray(form.feature_size(B[:M], **fields), dtype=float)
    if driven:  # the region's size is the larger driven radius
        B[:M] = axes_log[:M].max(axis=1)
    return StressLog(
        t=inp["t"][:M],
        x_a=X_a[:M],
        x_h=X_h[:M],
        ref=ref[:M],
        beta=B[:M],
        u_b=U_b[:steps],
        travel=travel[:steps],
        excursion=excur,
        feature=feat,
        obstacle=p_o[:M],
        statuses=statuses,
        times=np.asarray(times),
        error=error,
        u_a=U_a[:steps],
    )


def _episodes_of(mask: np.ndarray) -> int:
    if mask.size == 0:
        return 0
    m = mask.astype(np.int8)
    return int(m[0] + np.count_nonzero(np.diff(m) == 1))


def stress_record(log: StressLog, run: int, cfg: StressConfig) -> RunRecord:
    """The comparison's numbers for one stress episode."""
    exc, beta, trav = log.excursion, log.beta, log.travel
    steps = len(log.statuses)
    rec = RunRecord(run=run, steps=steps, finished=log.error is None)
    if steps:
        pos = beta[1:] > 0.0
        out_now = exc[1:] > 0.0
        was_in = exc[:-1] <= 0.0
        trans = out_now & was_in & pos
        rec.exits = int(np.count_nonzero(trans))
        rec.deepest = float(max(0.0, exc[1:][pos].max())) if pos.any() else 0.0
        wide = log.feature[1:] >= 0.01
        rec.deepest_any = float(max(0.0, exc[1:][wide].max())) if wide.any() else 0.0
        ratio = np.where(trans, exc[1:] / np.maximum(trav, 1e-300), 0.0)
        rec.margin = float(ratio.max()) if ratio.size else 0.0
        rec.effort = float(np.sum(log.u_b**2) * cfg.dt)
        rec.rmse = float(np.sqrt(np.mean(np.sum((log.x_a - log.ref) ** 2, axis=1))))
        d = np.sqrt(np.sum((log.x_a - log.obstacle) ** 2, axis=1)) - cfg.obstacle_radius - cfg.vehicle_radius
        rec.collisions = _episodes_of(d < 0.0)
        rec.clearance = float(d.min())
        deep = (exc[1:] > EXIT_TOLERANCE) & (exc[:-1] <= EXIT_TOLERANCE) & pos
        rec.exits_deep = int(np.count_nonzero(deep))
        if log.u_a is not None:
            from .sim.metrics import chatter

            rec.chatter_tv, rec.chatter_hf = chatter(log.u_a, cfg.dt)
            u_c = log.u_a - log.u_b
            rec.effort_applied = float(np.sum((log.u_a - u_c) ** 2) * cfg.dt)
    st: dict[str, int] = {}
    for s in log.statuses:
        st[s] = st.get(s, 0) + 1
    rec.statuses = st
    rec.times = log.times
    if log.error is not None:
        rec.error = log.error
        rec.error_time = steps * cfg.dt
    return rec


def _stress_run(job: tuple[Any, ...]) -> RunRecord:
    spec, backend, options, i, seed, cfg, vehicle = job
    if vehicle != "single_integrator":  # issue 16: the ROV's episode (sim/vehicle_stress), its units
        from .sim.vehicle_rov import RovRegionLaw
        from .sim.vehicle_stress import rov_stress_episode

        rec = stress_record(rov_stress_episode(RovRegionLaw(spec, backend), seed), i, cfg)  # type: ignore[arg-type]
        rec.collisions, rec.clearance = 0, None  # no obstacle in the ROV's episode
        return rec
    form = make_formulation(spec, **options)
    shield = form.shield(backend)
    return stress_record(stress_episode(form, shield, seed, cfg), i, cfg)


# ---------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------


def compare(
    formulations: Sequence[Any] | None = None,
    *,
    scenario: str = "pilot",
    backend: str = "auto",
    operators: int = 2,
    episodes: int = 4,
    seed: int = 0,
    include_paper: bool = True,
    options: dict[str, dict[str, Any]] | None = None,
    stress: StressConfig | None = None,
    jobs: int = 1,
    progress: bool = False,
    vehicle: str = "single_integrator",
) -> Comparison:
    """Run every formulation on the same scenario with the same seeds.

    Parameters
    ----------
    formulations : sequence, optional
        Names, file paths, ``module:attribute`` strings or Formulation subclasses
        (:func:`hcbf_qp.formulation.load_formulation`); default every built-in.
    scenario : {"pilot", "stress"}
        See the module docstring.
    backend : str
        ``"auto"`` (each formulation's default: the closed form where it applies) or one backend
        for all (a formulation it cannot solve is reported as not run).
    operators : int
        Pilot cohort size (operators ``0 .. operators - 1`` of the seed's cohort).
    episodes : int
        Stress episodes (seeds ``seed .. seed + episodes - 1``).
    seed : int
    include_paper : bool
        Add the paper's closed form as the first row (pilot only; in the stress scenario the
        ``circle`` row is it, through the shield's closed form).
    options : dict of str to dict, optional
        Per formulation name: its gains and options.
    stress : StressConfig, optional
    jobs : int
        Worker processes (results do not depend on it, times do).
    progress : bool
        A tqdm bar on stderr.
    vehicle : str
        ``"single_integrator"`` (default) or ``"rov"``: the ROV's constructions
        (:data:`hcbf_qp.sim.vehicle_rov.ROV_FORMULATIONS`, the default there) on its plant, in the
        pilot task or its stress episode (:mod:`hcbf_qp.sim.vehicle_stress`); no ``paper`` row;
        effort in N^2 s.
    """
    check_choice("scenario", scenario, SCENARIOS)
    from .sim.vehicle import check_pilot_options, check_vehicle, default_backend

    if check_vehicle(vehicle) != "single_integrator" and formulations is None:
        from .sim.vehicle_rov import ROV_FORMULATIONS

        formulations = ROV_FORMULATIONS
    check_backend_name(backend)
    for name, v in (("operators", operators), ("episodes", episodes), ("jobs", jobs)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise OutOfRangeError(name, v, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OutOfRangeError("seed", seed, "an integer >= 0")
    specs = list(default_formulations() if formulations is None else formulations)
    opts = dict(options or {})
    cfg = stress if stress is not None else StressConfig()
    results: list[FormulationResult] = []
    jobs_list: list[tuple[int, Any, tuple[Any, ...]]] = []
    if scenario == "pilot":
        from .sim.operator_params import operator_streams, sample_operators

        ops = sample_operators(operators, seed)
        streams = operator_streams(operators, seed)
        n_runs = operators
    else:
        n_runs = episodes
    si = vehicle == "single_integrator"
    entries: list[Any] = ([PAPER] if include_paper and scenario == "pilot" and si else []) + specs
    for spec in entries:
        key = spec if isinstance(spec, str) else getattr(spec, "name", repr(spec))
        o = dict(opts.get(key, {}))
        if not si:  # issue 16: a construction of the vehicle's (sim/vehicle_rov)
            be = default_backend(vehicle) if backend == "auto" else backend
            try:
                check_pilot_options(vehicle, spec, be)
            except HcbfError as exc:
                err = f"{type(exc).__name__}: {exc}"
                results.append(FormulationResult(str(key), be, 0, "", [], error=err))
                continue
            res = FormulationResult(str(spec), be, 1, f"the region's high-order row on the {vehicle}", [])
        elif spec == PAPER:
            res = FormulationResult(
                PAPER, "closed_form", 1, "the paper's closed form (paper.proposed_law)", []
            )
            be = "closed_form"
        else:
            form = make_formulation(spec, **o)  # an unknown name or option is the caller's error
            try:
                be = form.default_backend() if backend == "auto" else backend
                if be not in form.backends():
                    raise OutOfRangeError(
                        "backend", be, "one of " + ", ".join(form.backends()) + f" for {form.name!r}"
                    )
                if scenario == "pilot" and "alpha_axes" in form.needs:
                    raise OutOfRangeError(
                        "formulation", form.name, "one the pilot's single gripper can drive"
                    )
            except HcbfError as exc:
                results.append(
                    FormulationResult(
                        str(key),
                        "" if backend == "auto" else backend,
                        0,
                        "",
                        [],
                        error=f"{type(exc).__name__}: {exc}",
                    )
                )
                continue
            res = FormulationResult(
                form.name,
                be,
                form.row_count,
                form.description,
                [],
            )
        results.append(res)
        idx = len(results) - 1
        for i in range(n_runs):
            if scenario == "pilot":
                job: tuple[Any, ...] = (spec, be, o, i, ops[i], streams[i][1], vehicle)
            else:
                job = (spec, be, o, i, seed + i, cfg, vehicle)
            jobs_list.append((idx, scenario, job))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs_list), desc=f"compare ({scenario})", unit="run", file=sys.stderr)
    fn = _pilot_run if scenario == "pilot" else _stress_run
    try:
        if jobs == 1:
            recs = []
            for _, _, job in jobs_list:
                recs.append(fn(job))
                if bar is not None:
                    bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as ex:
                recs = []
                for r in ex.map(fn, [j for _, _, j in jobs_list]):
                    recs.append(r)
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    for (idx, _, _), rec in zip(jobs_list, recs):
        results[idx].runs.append(rec)
    config = {
        "scenario": scenario,
        "backend": backend,
        "operators": operators if scenario == "pilot" else None,
        "episodes": episodes if scenario == "stress" else None,
        "seed": seed,
        "stress": asdict(cfg) if scenario == "stress" and si else None,
        "options": opts,
        "formulations": [str(s) if isinstance(s, str) else getattr(s, "name", repr(s)) for s in specs],
        "available": list(available_formulations()),
    } | ({} if si else {"vehicle": vehicle})
    return Comparison(scenario, seed, n_runs, results, config)

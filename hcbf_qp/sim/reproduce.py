"""The main job: the simulated pilot experiment of Sato & Wada (IFAC 2025), Table 1 and Figs. 4-6.

A seeded cohort of simulated operators (default 4, as in the paper) each performs the task
with three controllers: the proposed method with the chosen contraction-limit rule (the
Table 1 runs), simple HSC, and the proposed method with the other rule (for the
region-exit comparison). Every run of one operator uses the same noise (a paired
comparison). The result is Table 1 with the paper's values beside it, per-operator and
cohort metrics (JSON, CSV) and the figures of the representative operator (operator 0).

Reproducible bit for bit for a seed: no wall-clock value enters the JSON or CSV, the
operators and their noise come from ``numpy.random.SeedSequence(seed)``, and parallel
runs (``jobs > 1``) are independent and collected in a fixed order.
"""

from __future__ import annotations

import csv
import json
import sys
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Any

from .. import paper
from .._validate import as_float, check_choice
from ..errors import InvalidInputError, OutOfRangeError
from .controllers import SATURATIONS, Proposed, SimpleHSC
from .loop import SimLog, simulate
from .metrics import RunMetrics, cohort_summary, compute_metrics
from .operator import SimulatedOperator
from .operator_params import OperatorParams, operator_streams, sample_operators
from .scenario import default_scenario
from .vehicle import check_pilot_options, check_vehicle, pilot_run

if TYPE_CHECKING:
    from ..stats import PairedDifference

__all__ = [
    "ENGINES",
    "EXIT_MARGIN",
    "OUTPUT_FILES",
    "PAPER_TABLE1",
    "CohortConfig",
    "CohortResult",
    "format_table1",
    "reproduce",
    "run_cohort",
    "write_results",
]

PAPER_TABLE1: dict[str, dict[str, dict[str, float]]] = {
    "rmse": {
        "A": {"proposed": 0.103, "simple_hsc": 0.149},
        "B": {"proposed": 0.398, "simple_hsc": 0.154},
        "C": {"proposed": 0.079, "simple_hsc": 0.161},
        "all": {"proposed": 0.180, "simple_hsc": 0.159},
    },
    "time": {
        "A": {"proposed": 19.634, "simple_hsc": 22.582},
        "B": {"proposed": 7.658, "simple_hsc": 7.682},
        "C": {"proposed": 24.042, "simple_hsc": 26.870},
        "all": {"proposed": 51.333, "simple_hsc": 57.134},
    },
}
"""The paper's Table 1 (4 operators): RMSE (m) and required time (s)."""

EXIT_MARGIN = 0.005
"""Sampled-data margin (m): one 2 ms control step of relative motion between the vehicle
(up to 2 m/s) and the region's centre (0.5 m/s), 2 ms x 2.5 m/s. Under the derived
contraction limit the vehicle is never further than this outside the region (measured
figures in ``docs/simulation.md``)."""

_AREAS = ("A", "B", "C", "all")

ENGINES: tuple[str, ...] = ("auto", "lockstep", "lockstep_numpy", "sequential")
"""How :func:`run_cohort` runs the cohort: ``"lockstep"`` all runs together
(:mod:`hcbf_qp.sim.lockstep`) on the compiled kernel (:mod:`hcbf_qp.sim.lockstep_kernel`, when numba
is installed: the ``fast`` extra) or else in numpy arrays, ``"lockstep_numpy"`` in numpy arrays
whatever is installed, ``"sequential"`` run after run (:func:`~hcbf_qp.sim.loop.simulate`, the
reference), ``"auto"`` the kernel whenever numba is installed (it is the fastest from one run on),
else numpy lockstep for cohorts of at least :data:`LOCKSTEP_MIN_RUNS` runs per job and sequential
below. All give the same logs bit for bit and the same metrics (sums over a run to about 1e-13
relative)."""

LOCKSTEP_MIN_RUNS = 150
"""Runs per worker process from which ``engine="auto"`` runs a cohort in numpy lockstep when numba
is not installed (below it the per-operator loop is the faster; ``benchmarks/bench_cohort.py``
measures both)."""


@dataclass(frozen=True)
class CohortConfig:
    """What to run.

    Attributes
    ----------
    operators : int
        Cohort size (>= 1); the paper had 4.
    seed : int
        Cohort seed (>= 0).
    formulation, backend : str
        The proposed controller's formulation and backend (:class:`~hcbf_qp.sim.controllers.Proposed`).
    rate_limit : {"derived", "as_printed"}
        Contraction-limit rule of the Table 1 runs; the other rule is run too.
    law_params : dict
        The formulation's parameters (e.g. ``K``, ``C``, ``alpha_max``, its options).
    eps : float
        Radius filter time constant (s).
    saturation : {"priority", "scale"}
        Top-speed handling of the proposed controller.
    origin : (float, float)
        Start of the path (m); moves the whole task. Only the as-printed contraction
        limit depends on it.
    vehicle : str
        ``"single_integrator"`` (default: the paper's vehicle, exactly as before) or ``"rov"``
        (:mod:`hcbf_qp.sim.vehicle_rov`: ``formulation`` one of its constructions,
        ``backend`` a QP backend).
    """

    operators: int = 4
    seed: int = 0
    formulation: str = "circle"
    backend: str = "closed_form"
    rate_limit: str = "derived"
    law_params: dict[str, Any] = field(default_factory=dict)
    eps: float = 0.1
    saturation: str = "priority"
    origin: tuple[float, float] = (0.0, 0.0)
    vehicle: str = "single_integrator"

    def __post_init__(self) -> None:
        if isinstance(self.operators, bool) or not isinstance(self.operators, int) or self.operators < 1:
            raise OutOfRangeError("operators", self.operators, "an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise OutOfRangeError("seed", self.seed, "an integer >= 0")
        check_choice("rate_limit", self.rate_limit, paper.CONTRACTION_RULES)
        check_choice("saturation", self.saturation, SATURATIONS)
        as_float("eps", self.eps, positive=True)
        if check_vehicle(self.vehicle) != "single_integrator":  # issue 16: a vehicle with dynamics
            check_pilot_options(self.vehicle, self.formulation, self.backend)
            if self.law_params:
                raise InvalidInputError("law_params", self.law_params, f"none on the {self.vehicle!r}")
            if self.saturation != "priority":  # the thrust limits are the ROV's saturation
                raise InvalidInputError("saturation", self.saturation, f"the default on the {self.vehicle!r}")
        else:
            Proposed(self.formulation, self.backend, options=self.law_params)  # fail early, by name
        default_scenario(origin=self.origin)

    @property
    def other_rule(self) -> str:
        """The contraction-limit rule that is not ``rate_limit``."""
        return "as_printed" if self.rate_limit == "derived" else "derived"

    @property
    def run_keys(self) -> tuple[str, str, str]:
        """Names of the three runs per operator."""
        return ("proposed", "simple_hsc", f"proposed_{self.other_rule}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "operators": self.operators,
            "seed": self.seed,
            "formulation": self.formulation,
            "backend": self.backend,
            "rate_limit": self.rate_limit,
            "law_params": dict(self.law_params),
            "eps": self.eps,
            "saturation": self.saturation,
            "origin": list(self.origin),
            "dt": 0.002,
            "dt_stick": 0.001,
        } | ({} if self.vehicle == "single_integrator" else {"vehicle": self.vehicle})


@dataclass
class CohortResult:
    """Outcome of :func:`run_cohort`.

    Attributes
    ----------
    config : CohortConfig
    operators : list of OperatorParams
    runs : dict of str to list of RunMetrics
        Per run key (``config.run_keys``), one entry per operator.
    logs : dict of str to SimLog
        The representative operator's (operator 0) runs, for the figures.
    engine : {"lockstep", "lockstep_numpy", "sequential"}
        The engine that ran the cohort (:data:`ENGINES`; ``"lockstep"`` the compiled kernel);
        not part of :meth:`to_dict`.
    """

    config: CohortConfig
    operators: list[OperatorParams]
    runs: dict[str, list[RunMetrics]]
    logs: dict[str, SimLog]
    engine: str = "sequential"
    _differences: tuple[Any, Any] | None = field(default=None, init=False, repr=False, compare=False)

    def cohort(self) -> dict[str, Any]:
        """Cohort statistics per run key, area and metric."""
        return {k: cohort_summary(v) for k, v in self.runs.items()}

    def differences(self) -> dict[str, dict[str, PairedDifference]]:
        """Paired differences proposed - simple HSC per metric (``rmse``, ``time``) and area.

        Each operator is a pair (same operator, same noise under both controllers); the mean
        with a 95 % bootstrap interval (seed 0), the Wilcoxon signed-rank and paired t
        p-values and the effect sizes of :func:`hcbf_qp.stats.paired_difference`.
        """
        p, h = self.runs["proposed"], self.runs["simple_hsc"]
        values = {
            (metric, area): (tuple(getattr(r.areas[area], metric) for r in p),
                             tuple(getattr(r.areas[area], metric) for r in h))
            for metric in ("rmse", "time") for area in _AREAS
        }
        # the bootstrap is the costly part (a second at 1,000 operators): computed once per set of
        # values (the table, the checks and the JSON all ask), again if a run's metrics change
        if self._differences is not None and self._differences[0] == values:
            return {m: dict(v) for m, v in self._differences[1].items()}
        pd = _paired_difference()  # scipy.stats: imported when the statistics run
        out = {
            metric: {
                area: pd(
                    list(values[metric, area][0]),
                    list(values[metric, area][1]),
                    label=f"{metric} {area}: proposed - simple_hsc",
                    seed=0,
                )
                for area in _AREAS
            }
            for metric in ("rmse", "time")
        }
        self._differences = (values, out)
        return {m: dict(v) for m, v in out.items()}

    def checks(self) -> dict[str, Any]:
        """The paper's qualitative findings, checked on this cohort (mean and per operator).

        Each finding also says whether the paired difference is significant (two-sided
        Wilcoxon signed-rank test at 5 %, ``significant``; the paired t-test's answer in
        ``significant_t``) and carries the difference's statistics (``difference``).
        """
        p, h = self.runs["proposed"], self.runs["simple_hsc"]
        n = len(p)
        diffs = self.differences()

        def compare(area: str, metric: str, want_lower: bool) -> dict[str, Any]:
            pv = [getattr(r.areas[area], metric) for r in p]
            hv = [getattr(r.areas[area], metric) for r in h]
            better = [(a < b) if want_lower else (a > b) for a, b in zip(pv, hv)]
            mp, mh = sum(pv) / n, sum(hv) / n
            d = diffs[metric][area]
            return {
                "holds_for_mean": bool(mp < mh if want_lower else mp > mh),
                "operators": int(sum(better)),
                "of": n,
                "proposed_mean": mp,
                "simple_hsc_mean": mh,
                "significant": d.significant(0.05),
                "significant_t": d.significant(0.05, test="t"),
                "wilcoxon_p": d.wilcoxon_p,
                "difference": d.to_dict(),
            }

        out: dict[str, Any] = {
            "rmse_A_proposed_lower": compare("A", "rmse", True),
            "rmse_B_proposed_higher": compare("B", "rmse", False),
            "rmse_C_proposed_lower": compare("C", "rmse", True),
            "time_total_proposed_shorter": compare("all", "time", True),
        }
        for key in ("proposed", self.config.run_keys[2]):
            rule = self.config.rate_limit if key == "proposed" else self.config.other_rule
            al = [r.areas["all"] for r in self.runs[key]]
            out[f"region_exits_{rule}"] = {
                "max_excursion": max(m.max_excursion or 0.0 for m in al),
                "max_excursion_any": max(m.max_excursion_any or 0.0 for m in al),
                "exits_total": int(sum(m.exits or 0 for m in al)),
                "operators_with_exits_beyond_margin": int(
                    sum(max(m.max_excursion or 0.0, m.max_excursion_any or 0.0) > EXIT_MARGIN for m in al)
                ),
                "margin": EXIT_MARGIN,
            }
        out["collisions"] = {k: int(sum(r.areas["all"].collisions for r in v)) for k, v in self.runs.items()}
        out["unfinished"] = {k: int(sum(not r.finished for r in v)) for k, v in self.runs.items()}
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (no wall-clock values: identical for identical configs)."""
        return {
            "config": self.config.to_dict(),
            "paper_table1": PAPER_TABLE1,
            "operators": [dict(op.to_dict(), id=i) for i, op in enumerate(self.operators)],
            "runs": {
                k: [dict(r.to_dict(), operator=i) for i, r in enumerate(v)] for k, v in self.runs.items()
            },
            "cohort": self.cohort(),
            "checks": self.checks(),
            "differences": {m: {a: d.to_dict() for a, d in v.items()} for m, v in self.differences().items()},
        }


def _paired_difference() -> Any:
    """:func:`hcbf_qp.stats.paired_difference`, imported on first use (or what replaced it here)."""
    g = globals()
    if "paired_difference" not in g:
        from ..stats import paired_difference

        g["paired_difference"] = paired_difference
    return g["paired_difference"]


def __getattr__(name: str) -> Any:
    """``paired_difference``, ``PairedDifference`` of :mod:`hcbf_qp.stats`, imported when first asked for."""
    if name in ("paired_difference", "PairedDifference"):
        from .. import stats

        return getattr(stats, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _make_controller(cfg: CohortConfig, key: str) -> Proposed | SimpleHSC:
    if key == "simple_hsc":
        return SimpleHSC()
    rule = cfg.rate_limit if key == "proposed" else cfg.other_rule
    return Proposed(
        cfg.formulation, cfg.backend, options=cfg.law_params, eps=cfg.eps, rate_limit=rule,
        saturation=cfg.saturation,
    )


def _run_job(job: tuple[CohortConfig, int, str, OperatorParams, Any]) -> tuple[RunMetrics, SimLog | None]:
    cfg, i, key, op, noise_seed = job
    if cfg.vehicle != "single_integrator":  # issue 16: the plant, F-AC and controllers of sim/vehicle_rov
        rule = cfg.rate_limit if key == "proposed" else cfg.other_rule
        name = "simple_hsc" if key == "simple_hsc" else "proposed"
        log, law = pilot_run(
            cfg.vehicle, name, SimulatedOperator(op), noise_seed,
            formulation=cfg.formulation, backend=cfg.backend, rate_limit=rule, eps=cfg.eps, origin=cfg.origin,
        )
        log.meta.update(operator=i, run=key)
        return compute_metrics(log, law), (log if i == 0 and key in ("proposed", "simple_hsc") else None)
    ctrl = _make_controller(cfg, key)
    log = simulate(SimulatedOperator(op), ctrl, scenario=default_scenario(origin=cfg.origin), seed=noise_seed)
    log.meta.update(operator=i, run=key)
    m = compute_metrics(log, ctrl if isinstance(ctrl, Proposed) else None)
    return m, (log if i == 0 and key in ("proposed", "simple_hsc") else None)


def run_cohort(
    config: CohortConfig | None = None,
    *,
    jobs: int = 1,
    progress: bool = False,
    operators: Sequence[OperatorParams] | None = None,
    engine: str = "auto",
    threads: int | None = None,
) -> CohortResult:
    """Run every operator of the cohort with every controller.

    Parameters
    ----------
    config : CohortConfig, optional
        Default ``CohortConfig()`` (4 operators, seed 0, circle / closed form, derived).
    jobs : int
        Worker processes (1: in this process). Results do not depend on it.
    progress : bool
        Show a tqdm progress bar on stderr.
    operators : sequence of OperatorParams, optional
        Run these operators instead of drawing ``config.operators`` of them (for parameter
        sweeps: e.g. ``dataclasses.replace(op, K_tight=4.0)``); operator ``i`` keeps the
        noise stream of index ``i`` of ``config.seed``, so a sweep compares like with like.
    engine : {"auto", "lockstep", "lockstep_numpy", "sequential"}
        See :data:`ENGINES`. A configuration lockstep does not run (a formulation other than the
        circle, a backend other than the closed form, another vehicle) runs sequentially
        whatever is asked; the engine used is ``CohortResult.engine``.
    threads : int, optional
        Threads of the compiled lockstep kernel (:mod:`hcbf_qp.sim.lockstep_threads`; default
        ``HCBF_QP_THREADS``, else the cores this process may use); the other engines run on one
        (``jobs`` sets their processes). Results do not depend on it.
    """
    from .lockstep_threads import check_threads

    cfg = config if config is not None else CohortConfig()
    check_choice("engine", engine, ENGINES)
    check_threads(threads, pool=False)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise OutOfRangeError("jobs", jobs, "an integer >= 1")
    if operators is None:
        ops = sample_operators(cfg.operators, cfg.seed)
    else:
        ops = list(operators)
        if not ops or not all(isinstance(o, OperatorParams) for o in ops):
            raise InvalidInputError("operators", operators, "a non-empty sequence of OperatorParams")
        cfg = replace(cfg, operators=len(ops))
    streams = operator_streams(cfg.operators, cfg.seed)
    work = [(cfg, i, key, ops[i], streams[i][1]) for i in range(cfg.operators) for key in cfg.run_keys]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(work), desc="simulated runs", unit="run", file=sys.stderr)
    results: list[tuple[RunMetrics, SimLog | None]] = []

    def collect(it: Iterable[tuple[RunMetrics, SimLog | None]]) -> None:
        for res in it:
            results.append(res)
            if bar is not None:
                bar.update(1)

    from .lockstep import kernel_available

    fast = kernel_available()
    if engine == "auto":
        big = len(work) >= LOCKSTEP_MIN_RUNS * jobs
        want = "lockstep" if fast else ("lockstep_numpy" if big else "sequential")
    elif engine == "lockstep" and not fast:
        want = "lockstep_numpy"
    else:
        want = engine
    use = want != "sequential" and _lockstep_ok(cfg, ops[0])
    ran = want if use else "sequential"
    try:
        if use:
            results.extend(_run_lockstep(work, bar, kernel=want == "lockstep", threads=threads))
        elif jobs == 1:
            collect(_run_job(w) for w in work)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as ex:
                collect(ex.map(_run_job, work))
    finally:
        if bar is not None:
            bar.close()
    runs: dict[str, list[RunMetrics]] = {k: [] for k in cfg.run_keys}
    logs: dict[str, SimLog] = {}
    for (_, _, key, _, _), (m, log) in zip(work, results):
        runs[key].append(m)
        if log is not None:
            logs[key] = log
    return CohortResult(
        config=cfg, operators=ops, runs=runs, logs=logs, engine=ran
    )


def _lockstep_ok(cfg: CohortConfig, op: OperatorParams) -> bool:
    """Whether the lockstep engine runs this configuration (the closed-form circle, single integrator)."""
    from .lockstep import unsupported

    vehicle = getattr(cfg, "vehicle", None)  # an option other branches may add
    if vehicle not in (None, "", "single_integrator"):
        return False
    return all(unsupported(SimulatedOperator(op), _make_controller(cfg, key)) is None for key in cfg.run_keys)


def _run_lockstep(
    work: list[Any], bar: Any, *, kernel: bool, threads: int | None = None
) -> list[tuple[RunMetrics, SimLog | None]]:
    """The work list of :func:`run_cohort` in lockstep: the same metrics and logs as :func:`_run_job`."""
    from .lockstep import simulate_lockstep

    cfg = work[0][0]
    n = cfg.operators
    ops: list[Any] = [None] * n
    seeds: list[Any] = [None] * n
    runs = []
    keep = []
    for r, (_, i, key, op, noise_seed) in enumerate(work):
        ops[i] = SimulatedOperator(op)
        seeds[i] = noise_seed
        runs.append((i, _make_controller(cfg, key)))
        if i == 0 and key in ("proposed", "simple_hsc"):
            keep.append(r)
    res = simulate_lockstep(
        ops, seeds, runs, scenario=default_scenario(origin=cfg.origin), keep_logs=keep,
        on_finish=None if bar is None else bar.update, kernel=kernel, threads=threads,
    )
    out: list[tuple[RunMetrics, SimLog | None]] = []
    for r, (_, i, key, _, _) in enumerate(work):
        log = res.logs.get(r)
        if log is not None:
            log.meta.update(operator=i, run=key)
        out.append((res.metrics[r], log))
    return out


def _pm(stats: dict[str, Any], digits: int) -> str:
    return f"{stats['mean']:.{digits}f} ± {stats['sd']:.{digits}f}"


def format_table1(result: CohortResult) -> str:
    """Table 1 (RMSE and required time per area, proposed vs simple HSC) with the paper's values.

    Parameters
    ----------
    result : CohortResult
        A cohort of :func:`run_cohort`.

    Returns
    -------
    str
        The table (mean ± sd over the operators, the paper's value in brackets), then the
        qualitative checks, the region exits under both contraction-limit rules, the
        collisions and any unfinished runs.
    """
    co = result.cohort()
    cfg = result.config
    head = (
        f"Table 1 — {cfg.operators} simulated operators (seed {cfg.seed}), mean ± sd; "
        f"[paper, 4 operators]; rate limit {cfg.rate_limit!r}, {cfg.formulation}/{cfg.backend}"
    ) + ("" if cfg.vehicle == "single_integrator" else f"; vehicle {cfg.vehicle}")
    cols = ("RMSE [m] Proposed", "RMSE [m] Simple HSC", "Time [s] Proposed", "Time [s] Simple HSC")
    rows = []
    for area in _AREAS:
        cells = []
        for metric, digits in (("rmse", 3), ("time", 2)):
            for key in ("proposed", "simple_hsc"):
                cells.append(
                    f"{_pm(co[key][area][metric], digits)} [{PAPER_TABLE1[metric][area][key]:.{digits}f}]"
                )
        rows.append(("All areas" if area == "all" else f"Area {area}", cells))
    w0 = max(len(r[0]) for r in rows)
    widths = [max(len(c), max(len(r[1][j]) for r in rows)) for j, c in enumerate(cols)]
    lines = [head, "", " " * w0 + " | " + " | ".join(c.ljust(w) for c, w in zip(cols, widths))]
    lines.append("-" * len(lines[-1]))
    for name, cells in rows:
        lines.append(name.ljust(w0) + " | " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)))
    ch = result.checks()
    lines.append("")
    for key, label in (
        ("rmse_A_proposed_lower", "RMSE A: proposed < simple HSC"),
        ("rmse_B_proposed_higher", "RMSE B: proposed > simple HSC"),
        ("rmse_C_proposed_lower", "RMSE C: proposed < simple HSC"),
        ("time_total_proposed_shorter", "total time: proposed < simple HSC"),
    ):
        c = ch[key]
        wp = c["wilcoxon_p"]
        sig = "significant" if c["significant"] else "not significant"
        lines.append(
            f"{label:36s} mean: {'yes' if c['holds_for_mean'] else 'NO'}; "
            f"operators: {c['operators']}/{c['of']}; "
            f"{sig} (Wilcoxon p = {'-' if wp is None else f'{wp:.3g}'}; "
            f"paired t: {'significant' if c['significant_t'] else 'not significant'}, 5 %)"
        )
    for rule in ("derived", "as_printed"):
        c = ch[f"region_exits_{rule}"]
        lines.append(
            f"region exits, {rule:10s} limit: deepest {1000 * c['max_excursion']:.2f} mm while alpha > 0 "
            f"({c['exits_total']} episodes), {1000 * c['max_excursion_any']:.2f} mm while beta > 0; "
            f"{c['operators_with_exits_beyond_margin']} operators beyond {1000 * EXIT_MARGIN:.0f} mm"
        )
    lines.append("collisions: " + ", ".join(f"{k} {v}" for k, v in ch["collisions"].items()))
    lines.append("")
    lines.append(
        f"Paired differences proposed - simple HSC over {cfg.operators} operator(s): "
        "mean [95 % bootstrap CI] (Wilcoxon signed-rank p, paired t p, rank-biserial r, Cohen's d_z)"
    )
    diffs = result.differences()
    for metric, unit, digits in (("rmse", "m", 3), ("time", "s", 2)):
        for area in _AREAS:
            d = diffs[metric][area]
            name = "all areas" if area == "all" else f"Area {area}"
            lines.append(f"  {metric} [{unit}] {name:9s} {d.summary(digits)}")
    notes = sorted({c for m in diffs.values() for d in m.values() for c in d.caveats if "cannot fall" in c})
    for c in notes:
        lines.append(f"  note: {c}")
    if any(ch["unfinished"].values()):
        lines.append("UNFINISHED runs: " + ", ".join(f"{k} {v}" for k, v in ch["unfinished"].items()))
    return "\n".join(lines)


_CSV_FIELDS = (
    "operator",
    "run",
    "controller",
    "rate_limit",
    "area",
    "finished",
    "rmse",
    "time",
    "samples",
    "collisions",
    "contact_time",
    "effort",
    "exits",
    "exit_time",
    "max_excursion",
    "max_excursion_any",
    "active_fraction",
)


OUTPUT_FILES: tuple[str, ...] = (
    "metrics.json",
    "metrics.csv",
    "table1.txt",
    "fig4_trajectories.png",
    "fig5_region.png",
    "fig6_inputs.png",
)
"""The files a run writes into its output folder (as one set: an earlier run's are replaced)."""


def write_results(
    result: CohortResult, out_dir: str | FilePath, *, figures: bool = True, figure_processes: bool = False
) -> list[FilePath]:
    """Write ``metrics.json``, ``metrics.csv``, ``table1.txt`` and (optionally) the figures to ``out_dir``.

    The files are written as one set (:class:`hcbf_qp.atomic.OutputSet`): into a staging folder
    first, then moved in together, so an interrupt or an error while writing leaves the previous
    run's set as it was, and a run without figures removes an earlier run's figures instead of
    leaving them beside its new metrics.

    Parameters
    ----------
    result : CohortResult
        What :func:`run_cohort` returned.
    out_dir : str or pathlib.Path
        The output folder (created if needed).
    figures : bool
        Also write Figs. 4-6 (default True).
    figure_processes : bool
        Draw the figures in forked child processes, one per figure, while this process computes
        the statistics and writes the JSON (Linux only; elsewhere in this process): the same
        files byte for byte, an error in a child raised here. Faster where a core is idle, slower
        where none is (more processes, each loading the fonts); default False.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of :data:`OUTPUT_FILES`.

    Raises
    ------
    InvalidInputError
        ``out_dir`` names a file, lies under one, or cannot be created or written.
    """
    from ..atomic import OutputSet

    out = OutputSet(out_dir, replaces=OUTPUT_FILES)
    painter: _FigureProcess | None = None
    try:
        if figures and result.logs:
            painter = _FigureProcess.start(result, out) if figure_processes else None
        doc = json.dumps(result.to_dict(), indent=2, sort_keys=True, allow_nan=False) + "\n"
        out.path("metrics.json").write_text(doc, encoding="utf-8")
        cfg = result.config
        with out.path("metrics.csv").open("w", newline="", encoding="utf-8") as fh:
            wr = csv.DictWriter(fh, fieldnames=_CSV_FIELDS)
            wr.writeheader()
            for key, runs in result.runs.items():
                rule = ("" if key == "simple_hsc"
                        else cfg.rate_limit if key == "proposed" else cfg.other_rule)
                for i, r in enumerate(runs):
                    for area, m in r.areas.items():
                        row = {
                            "operator": i,
                            "run": key,
                            "controller": r.controller,
                            "rate_limit": rule,
                            "area": area,
                            "finished": r.finished,
                        }
                        row.update(
                            {f: ("" if getattr(m, f) is None else getattr(m, f)) for f in _CSV_FIELDS[6:]}
                        )
                        wr.writerow(row)
        out.path("table1.txt").write_text(format_table1(result) + "\n", encoding="utf-8")
        if painter is not None:
            painter.finish()
            painter = None
        elif figures and result.logs:
            _write_figures(result, out)
    except BaseException:  # KeyboardInterrupt too: the previous set stays as it was
        if painter is not None:
            painter.stop()
        out.discard()
        raise
    written = {p.name: p for p in out.commit()}
    return [written[name] for name in OUTPUT_FILES if name in written]


def _figure_makers(result: CohortResult) -> list[tuple[str, Any]]:
    """``(file name, function drawing it)`` of Figs. 4-6 of the representative operator."""
    from .. import plots

    logs = result.logs
    t = "representative operator (operator 0)"
    makers: list[tuple[str, Any]] = [
        (
            "fig4_trajectories.png",
            lambda: plots.plot_trajectories(
                {k: logs[k] for k in ("simple_hsc", "proposed") if k in logs}, f"Trajectories, {t}"
            ),
        )
    ]
    if "proposed" in logs:
        makers.append(
            ("fig5_region.png", lambda: plots.plot_region(logs["proposed"], f"Proposed method, {t}"))
        )
        makers.append(
            (
                "fig6_inputs.png",
                lambda: plots.plot_inputs(logs["proposed"], f"Inputs under the proposed method, {t}"),
            )
        )
    return makers


def _write_figures(result: CohortResult, out: Any, only: Sequence[str] | None = None) -> None:
    """Figs. 4-6 of the representative operator (or those named in ``only``) into the staging folder ``out``.

    The figures are :class:`matplotlib.figure.Figure` s that no pyplot manages (:mod:`hcbf_qp.plots`):
    nothing to close, and :mod:`matplotlib.pyplot` (half a second to import) is not needed.
    """
    from .. import plots

    for name, make in _figure_makers(result):
        if only is None or name in only:
            plots.save_figure(make(), out.path(name))


class _FigureProcess:
    """:func:`_write_figures` in forked children, one per figure: the same matplotlib, the same bytes."""

    def __init__(self, children: list[tuple[Any, Any]]) -> None:
        self.children = children

    @classmethod
    def start(cls, result: CohortResult, out: Any) -> _FigureProcess | None:
        """The children drawing into ``out``'s staging folder, or ``None`` where forking is not used."""
        import multiprocessing as mp

        if not sys.platform.startswith("linux"):  # fork: the figures need this process's state
            return None
        from .. import plots  # noqa: F401 - matplotlib imported once, here: the children inherit it

        ctx = mp.get_context("fork")
        children = []
        try:
            for name, _ in _figure_makers(result):
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(
                    target=_figure_child, args=(result, out, name, send), name=f"hcbf-qp {name}", daemon=True
                )
                proc.start()
                send.close()
                children.append((proc, recv))
        except BaseException:
            cls(children).stop()
            raise
        return cls(children)

    def finish(self) -> None:
        """Wait for the figures; raise the first error a child raised."""
        errors = []
        for proc, conn in self.children:
            try:
                err = conn.recv()
            except EOFError:
                err = RuntimeError(f"{proc.name} ended without a word (exit code {proc.exitcode})")
            finally:
                conn.close()
                proc.join()
            if err is not None:
                errors.append(err)
        self.children = []
        if errors:
            raise errors[0]

    def stop(self) -> None:
        """End the children (an error or an interrupt here)."""
        for proc, conn in self.children:
            proc.kill()
            proc.join()
            conn.close()
        self.children = []


def _figure_child(result: CohortResult, out: Any, name: str, conn: Any) -> None:
    err: BaseException | None = None
    try:
        _write_figures(result, out, only=(name,))
    except BaseException as e:  # handed to the parent, raised there
        err = e
    if err is not None:
        import pickle

        try:  # an exception that does not come back whole from pickle travels as its text
            pickle.loads(pickle.dumps(err))
        except Exception:
            err = RuntimeError(f"drawing {name} failed: {type(err).__name__}: {err}")
    conn.send(err)
    conn.close()


def reproduce(
    config: CohortConfig | None = None,
    out_dir: str | FilePath = "results",
    *,
    jobs: int = 1,
    progress: bool = False,
    figures: bool = True,
    engine: str = "auto",
    threads: int | None = None,
    figure_processes: bool = False,
) -> tuple[CohortResult, list[FilePath]]:
    """Run the cohort and write its results; return the result and the files written.

    Parameters
    ----------
    config : CohortConfig, optional
        What to run; default ``CohortConfig()`` (4 operators, seed 0, circle / closed
        form, derived contraction limit).
    out_dir : str or pathlib.Path
        Output folder (created if needed); default ``"results"``.
    jobs : int
        Worker processes, ``>= 1`` (1: in this process). Results do not depend on it.
    progress : bool
        Show a tqdm progress bar on stderr.
    figures : bool
        Also write Figs. 4-6 of the representative operator as PNG (default True).
    engine : {"auto", "lockstep", "lockstep_numpy", "sequential"}
        How to run the cohort (:data:`ENGINES`); the results do not depend on it.
    threads : int, optional
        Threads of the compiled lockstep kernel (see :func:`run_cohort`); the results do not
        depend on it.
    figure_processes : bool
        Draw the figures in forked processes beside the statistics (:func:`write_results`;
        Linux); default False. The files do not depend on it.

    Returns
    -------
    CohortResult
        As :func:`run_cohort`.
    list of pathlib.Path
        ``metrics.json``, ``metrics.csv``, ``table1.txt`` and the figures, as written.

    Raises
    ------
    InvalidInputError
        ``out_dir`` names a file, lies under one, or cannot be created or written: raised
        before the cohort runs.
    """
    from ..atomic import check_writable_dir

    check_writable_dir(out_dir, what="out_dir")  # at once: never lose a run to a bad folder
    check_choice("engine", engine, ENGINES)
    res = run_cohort(config, jobs=jobs, progress=progress, engine=engine, threads=threads)
    return res, write_results(res, out_dir, figures=figures, figure_processes=figure_processes)

r"""Analysis of recorded trials: Table 1, paired comparisons across participants, Figs. 4-6, loop timing.

Every measured trial (practice trials and incomplete trials are listed, not used) is read
with :func:`~hcbf_qp.experiment.trial.load_trial` and measured with the simulator's own
:func:`~hcbf_qp.sim.metrics.compute_metrics`, the code that makes the simulated Table 1:
per area (A, B, C, all) the RMSE of the vehicle to the path and the required time.

* **Table 1**: per participant and condition the mean over that participant's trials; per
  condition the mean and sd over participants.
* **Paired comparisons** across participants, for every pair of conditions (the first
  condition of the data against each other, and every other pair), every area and both
  metrics: with :math:`d_i` the difference of participant :math:`i`'s means (first minus
  second condition) over the :math:`n` participants who ran both, the mean difference
  :math:`\bar d` with its 95 % confidence interval (a seeded BCa bootstrap), the paired
  t-test (``scipy.stats.ttest_rel``) and the Wilcoxon signed-rank test (exact for small
  :math:`n`, ties included), with effect sizes: all from
  :func:`hcbf_qp.stats.paired_difference`. **Small n**: with :math:`n` participants the smallest two-sided
  Wilcoxon p-value is :math:`2/2^n` (0.125 for the paper's four), so the signed-rank test cannot
  reach 0.05 below six participants; the t-test's interval assumes roughly normal differences,
  which four values cannot check. Read the intervals, not the stars: every comparison reports
  ``n`` and this caveat when :math:`n < 6`.
* **Figs. 4-6** of one participant (:mod:`hcbf_qp.plots`): trajectories under each condition
  (the participant's first measured trial of each), and under the first region condition the
  region over time and the inputs.
* **Loop timing**: per trial and pooled, the control period's median, 99th percentile and
  worst, and the share of late steps (over 1.5 periods).

The statistics are :mod:`hcbf_qp.stats`'s (on ``scipy.stats``), the same as ``hcbf-qp
reproduce`` reports for simulated cohorts.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import OutputSet, atomic_path, write_json
from ..errors import InvalidInputError
from ..sim.metrics import compute_metrics
from .protocol import parse_condition
from .trial import TrialRecord, load_trial, timing_summary

__all__ = ["AREAS", "METRICS", "Analysis", "analyze", "format_report", "paired_comparison", "write_figures"]

AREAS = ("A", "B", "C", "all")
METRICS = ("rmse", "time")
SMALL_N = 6
SMALL_N_CAVEAT = (
    "n < 6: the Wilcoxon signed-rank test cannot reach p < 0.05 (its smallest two-sided p is 2/2^n) and the "
    "t-test's normality cannot be checked; read the confidence interval"
)


def paired_comparison(a: Any, b: Any, label: str = "") -> dict[str, Any]:
    r"""Mean difference ``a - b`` with its 95 % CI, paired t and Wilcoxon signed-rank (:mod:`hcbf_qp.stats`).

    Parameters
    ----------
    a, b : array_like (n,)
        Paired values (one per participant), same length, finite.
    label : str
        What is compared (kept in the result).

    Returns
    -------
    dict
        Every field of :class:`hcbf_qp.stats.PairedDifference` (``mean``, ``ci_low``,
        ``ci_high``: the seeded BCa bootstrap interval, ``ttest_p``, ``wilcoxon_p``, effect sizes,
        ``caveats``, ...) and, for the report, ``mean_diff``, ``ci95``, ``p_t``, ``p_wilcoxon``
        and ``caveat`` (the small-n caveat when ``n < 6``, else ``""``).

    Raises
    ------
    InvalidInputError
        Different lengths, no pair, or a non-finite value.
    """
    from dataclasses import asdict

    from ..stats import paired_difference

    r = paired_difference(a, b, label=label, confidence=0.95)
    out = asdict(r)
    out["caveats"] = list(r.caveats)
    out.update(
        mean_diff=r.mean,
        ci95=[r.ci_low, r.ci_high],
        p_t=r.ttest_p,
        p_wilcoxon=r.wilcoxon_p,
        caveat=SMALL_N_CAVEAT if r.n < SMALL_N else "",
    )
    return out


@dataclass
class Analysis:
    """The analysis of a data folder.

    Attributes
    ----------
    conditions : list of str
        In order of first appearance (session order of the first participant).
    participants : list of str
    table : dict
        ``table[condition][participant][area][metric]`` -> mean over that participant's trials.
    summary : dict
        ``summary[condition][area][metric]`` -> ``{"mean", "sd", "n"}`` over participants.
    comparisons : list of dict
        One per (first, second, area, metric): :func:`paired_comparison` plus the names.
    timing : dict
        ``pooled`` and ``per_trial`` loop-timing summaries.
    trials : list of dict
        Every file seen: participant, condition, practice, outcome, used.
    records : dict
        ``records[(condition, participant)]``: the used trials (:class:`TrialRecord`).
    """

    conditions: list[str]
    participants: list[str]
    table: dict[str, dict[str, dict[str, dict[str, float]]]]
    summary: dict[str, dict[str, dict[str, dict[str, float]]]]
    comparisons: list[dict[str, Any]]
    timing: dict[str, Any]
    trials: list[dict[str, Any]] = field(default_factory=list)
    records: dict[tuple[str, str], list[TrialRecord]] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (without the records)."""
        return {
            "conditions": self.conditions,
            "participants": self.participants,
            "table1_per_participant": self.table,
            "table1": self.summary,
            "paired_comparisons": self.comparisons,
            "loop_timing": self.timing,
            "trials": self.trials,
        }


def _region_law(rec: TrialRecord) -> Any:
    """The trial's controller, whose ``excursion`` the metrics count exits with.

    A region that depends on the task's context (turned with the path tangent) is measured with
    the context of the trial itself: the trial's inputs are replayed through the controller
    (:func:`~hcbf_qp.sim.loop.replay`, bit for bit the recorded run), which records it.
    """
    cfg = rec.meta.get("condition_config") or {}
    if cfg.get("controller") != "proposed":
        return None
    ctrl = parse_condition(str(rec.meta["condition"]), rate_limit=cfg.get("rate_limit", "derived")).make()
    if getattr(ctrl, "history", None):
        from ..sim.loop import replay

        replay(rec.log, ctrl)
    return ctrl


def analyze(folder: str | Path, *, include_unfinished: bool = False) -> Analysis:
    """Analyse every trial file under ``folder`` (``participant-*/trial-*.npz``).

    Parameters
    ----------
    folder : str or Path
        The bench's data folder.
    include_unfinished : bool
        Also use measured trials that reached the time cap before the end of the task
        (default: only finished trials make Table 1, as in the paper).

    Raises
    ------
    InvalidInputError
        No folder, or no complete measured trial in it.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InvalidInputError("DIR", str(root), "the bench's data folder")
    files = sorted(root.glob("participant-*/trial-*.npz"))
    seen: list[dict[str, Any]] = []
    recs: dict[tuple[str, str], list[TrialRecord]] = {}
    conditions: list[str] = []
    participants: list[str] = []
    periods: list[np.ndarray] = []
    per_trial: list[dict[str, Any]] = []
    dt = 0.002
    for f in files:
        rec = load_trial(f)
        ok = ("finished", "time_cap") if include_unfinished else ("finished",)
        used = rec.meta.get("outcome") in ok and not rec.meta.get("practice", False)
        seen.append(
            {
                "file": str(f.relative_to(root)),
                "participant": rec.participant,
                "condition": rec.condition,
                "practice": bool(rec.meta.get("practice")),
                "outcome": rec.meta.get("outcome"),
                "used": used,
            }
        )
        if rec.periods.size and rec.meta.get("realtime", True):
            periods.append(rec.periods)
            dt = rec.log.dt
            per_trial.append({"file": str(f.relative_to(root)), **timing_summary(rec.periods, rec.log.dt)})
        if not used:
            continue
        recs.setdefault((rec.condition, rec.participant), []).append(rec)
        if rec.condition not in conditions:
            conditions.append(rec.condition)
        if rec.participant not in participants:
            participants.append(rec.participant)
    if not recs:
        raise InvalidInputError(
            "DIR",
            str(root),
            "a folder with at least one finished measured trial",
            f"{len(files)} trial file(s) found, none finished and measured "
            "(--include-unfinished also uses trials stopped by the time cap)",
        )
    table: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for (cond, pid), rs in recs.items():
        mets = [compute_metrics(r.log, _region_law(r)) for r in rs]
        table.setdefault(cond, {})[pid] = {
            area: {m: float(np.mean([getattr(x.areas[area], m) for x in mets])) for m in METRICS}
            for area in AREAS
        }
    summary: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for cond in conditions:
        summary[cond] = {}
        for area in AREAS:
            summary[cond][area] = {}
            for m in METRICS:
                v = np.array([table[cond][p][area][m] for p in table[cond]])
                summary[cond][area][m] = {
                    "mean": float(v.mean()),
                    "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                    "n": int(v.size),
                }
    comparisons: list[dict[str, Any]] = []
    for c1, c2 in itertools.combinations(conditions, 2):
        both = [p for p in participants if p in table[c1] and p in table[c2]]
        if len(both) < 2:
            continue
        for area in AREAS:
            for m in METRICS:
                a = [table[c1][p][area][m] for p in both]
                b = [table[c2][p][area][m] for p in both]
                comparisons.append(
                    {
                        "first": c1,
                        "second": c2,
                        "area": area,
                        "metric": m,
                        "participants": both,
                        **paired_comparison(a, b, label=f"{m} {area}: {c1} - {c2}"),
                    }
                )
    pooled = timing_summary(np.concatenate(periods), dt) if periods else timing_summary(np.empty(0), dt)
    return Analysis(
        conditions,
        participants,
        table,
        summary,
        comparisons,
        {"pooled": pooled, "per_trial": per_trial},
        seen,
        recs,
    )


def _fmt(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def format_report(an: Analysis) -> str:
    """Table 1, the paired comparisons and the loop timing as text.

    Parameters
    ----------
    an : Analysis
    """
    lines = [f"Table 1 ({len(an.participants)} participant(s); mean +/- sd over participants)", ""]
    head = f"{'area':6s}" + "".join(f" | RMSE {c} [m] | time {c} [s]" for c in an.conditions)
    lines.append(head)
    for area in AREAS:
        row = f"{area:6s}"
        for cond in an.conditions:
            r, t = an.summary[cond][area]["rmse"], an.summary[cond][area]["time"]
            row += f" | {r['mean']:.3f} +/- {r['sd']:.3f} | {t['mean']:.2f} +/- {t['sd']:.2f}"
        lines.append(row)
    if an.comparisons:
        lines += ["", "Paired comparisons across participants (first - second; 95 % CI; paired t; Wilcoxon)"]
        for c in an.comparisons:
            lo, hi = c["ci95"]
            lines.append(
                f"{c['first']} - {c['second']}, {c['area']}, {c['metric']}: n={c['n']} "
                f"diff {c['mean_diff']:+.3f} [{_fmt(lo)}, {_fmt(hi)}]  p_t={_fmt(c['p_t'])}  "
                f"p_W={_fmt(c['p_wilcoxon'])}"
            )
        if any(c["caveat"] for c in an.comparisons):
            lines.append(f"caveat: {SMALL_N_CAVEAT}")
    else:
        lines += ["", "No paired comparison: fewer than two participants ran two conditions."]
    p = an.timing["pooled"]
    lines += [
        "",
        f"Control loop ({p['steps']} periods): median {p['median_ms']:.3f} ms, p99 {p['p99_ms']:.3f} ms, "
        f"worst {p['worst_ms']:.3f} ms, late (> 1.5 periods) {p['late']}",
    ]
    unused = [t for t in an.trials if not t["used"]]
    if unused:
        lines.append(
            f"not used: {len(unused)} file(s) (practice or incomplete): "
            + ", ".join(f"{t['file']} ({'practice' if t['practice'] else t['outcome']})" for t in unused)
        )
    return "\n".join(lines)


def write_figures(an: Analysis, participant: str, folder: str | Path) -> list[Path]:
    """Figs. 4-6 of one participant into ``folder``, written as one set.

    Parameters
    ----------
    an : Analysis
    participant : str
    folder : str or Path

    Raises
    ------
    InvalidInputError
        Unknown participant.
    """
    from .. import plots

    if participant not in an.participants:
        raise InvalidInputError("participant", participant, f"one of {an.participants}")
    logs = {c: an.records[(c, participant)][0].log for c in an.conditions if (c, participant) in an.records}
    figs = [
        ("fig4_trajectories.png", plots.plot_trajectories(logs, f"Trajectories, participant {participant}"))
    ]
    region = [c for c in logs if logs[c].controller == "proposed"]
    if region:
        c = region[0]
        figs.append(("fig5_region.png", plots.plot_region(logs[c], f"{c}, participant {participant}")))
        figs.append(
            ("fig6_inputs.png", plots.plot_inputs(logs[c], f"Inputs, {c}, participant {participant}"))
        )
    with OutputSet(folder, replaces=("fig4_trajectories.png", "fig5_region.png", "fig6_inputs.png")) as out:
        for name, fig in figs:
            with atomic_path(out.path(name)) as tmp:
                fig.savefig(tmp, dpi=130, format="png")
    return [Path(folder) / n for n, _ in figs]


def write_json_report(an: Analysis, path: str | Path) -> Path:
    """Write :meth:`Analysis.to_dict` as strict JSON, atomically.

    Parameters
    ----------
    an : Analysis
    path : str or Path
    """
    return write_json(path, an.to_dict())

r"""Calibrate the operator model on the baseline, then predict the proposed method (held out).

Tuning the simulated operator until the *proposed* method's row matches the paper would prove
nothing. Instead :func:`calibrate` fits named operator-model parameters, each within its
literature range (:data:`LITERATURE_RANGES`), to a **target table of the baseline only** (by
default the paper's simple-HSC column of Table 1: RMSE and required time in Areas A, B, C and
overall), and only then runs the proposed method with the fitted model, on cohorts it was not
fitted on, as a **held-out prediction**.

Method (a sampling design, not a local optimiser: the objective is a noisy cohort mean and the
ranges are wide, so a space-filling design is more robust than a gradient or simplex method on
common random numbers):

1. **Design**: ``samples`` points of a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`,
   ``seed=design_seed``) over the ranges; each point runs a cohort of ``operators`` simulated
   operators (cohort seed ``seed``) under the baseline alone, through the sweep engine
   (:func:`~hcbf_qp.sweep.run.run_sweep`: Dask, resumable).
2. **Objective**: the mean squared relative error over the target cells,
   :math:`L = \frac{1}{m}\sum_c (\bar y_c - y^*_c)^2 / y^{*2}_c`, :math:`\bar y_c` the cohort
   mean of cell :math:`c` (a metric in an area).
3. **Refinement** (``refine > 0``): a second Latin hypercube of ``refine`` points in the box
   of a quarter of each range's width centred on the best point (clipped to the range); the
   best point of both designs is the fit.
4. **Held-out prediction**: the fitted model with both conditions (proposed and baseline) on
   ``holdout_seeds`` cohort seeds (none of them the fitting seed), ``operators`` each. Reported:
   per cell the mean and the standard deviation over those seeds of the cohort means, beside
   the paper's values, and for each of Table 1's comparisons (proposed against simple HSC, per
   metric and area) whether the predicted sign is the paper's, in how many seeds, and whether
   the pooled paired difference is significant (:mod:`hcbf_qp.stats`).

Whatever comes out is the result: the report states it, it is not tuned further.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..errors import InvalidInputError, OutOfRangeError, UnknownNameError
from .run import run_sweep
from .spec import SweepSpec

__all__ = [
    "DEFAULT_PARAMETERS",
    "LITERATURE_RANGES",
    "Calibration",
    "calibrate",
    "load_target",
    "paper_target",
]

LITERATURE_RANGES: dict[str, tuple[float, float]] = {
    "joystick.K_L": (0.5, 3.0),
    "joystick.tau_max": (0.3, 0.8),
    "joystick.J_s": (1e-3, 5e-3),
    "joystick.b_s": (0.01, 0.05),
    "joystick.tau_c": (0.0, 0.05),
    "nominal.J_a": (0.007, 0.015),
    "nominal.K_rel": (1.0, 4.0),
    "nominal.K_tight": (4.0, 20.0),
    "nominal.zeta": (0.3, 0.6),
    "nominal.tau_v": (0.12, 0.3),
    "nominal.T_N": (0.08, 0.2),
    "nominal.T_p": (0.5, 1.2),
    "nominal.remnant_deg": (0.2, 1.5),
    "nominal.T_theta": (0.08, 0.2),
    "nominal.F_hold": (3.0, 8.0),
    "nominal.r_off": (0.005, 0.02),
    "nominal.k1": (0.05, 0.2),
    "nominal.k_sdn": (1.0, 5.0),
    "nominal.speed_frac_C": (0.6, 0.8),
}
"""Literature ranges of the operator-model parameters (``docs/sweeps.md`` cites them; they are
those of the pilot simulation's design, ``docs/simulation.md``): the joystick's
(``joystick.*``, one device for every operator) and the nominal values (modes of the
per-operator draws, ``nominal.*``) of the arm, perception and grip parameters."""

DEFAULT_PARAMETERS: tuple[str, ...] = (
    "joystick.K_L",
    "nominal.K_rel",
    "nominal.K_tight",
    "nominal.T_p",
    "nominal.remnant_deg",
    "nominal.speed_frac_C",
)
"""Parameters fitted by default: the haptic guidance stiffness and the relaxed and tight arm
stiffness (who holds authority over the stick), the preview time and the remnant (how the
operator tracks), and the operator's own pace in Area C."""

_AREAS = ("A", "B", "C", "all")
_METRICS = ("rmse", "time")


def paper_target() -> dict[str, dict[str, float]]:
    """The paper's simple-HSC column of Table 1: ``{metric: {area: value}}`` (m, s)."""
    from ..sim.reproduce import PAPER_TABLE1

    return {m: {a: PAPER_TABLE1[m][a]["simple_hsc"] for a in _AREAS} for m in _METRICS}


def _check_target(target: Mapping[str, Mapping[str, float]]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    if not isinstance(target, Mapping) or not target:
        raise InvalidInputError("target", target, "{metric: {area: value}} with metrics rmse/time")
    for m, by_area in target.items():
        if m not in _METRICS:
            raise UnknownNameError("target", m, f"a metric among {', '.join(_METRICS)}")
        if not isinstance(by_area, Mapping) or not by_area:
            raise InvalidInputError(f"target.{m}", by_area, "{area: value}")
        out[m] = {}
        for a, v in by_area.items():
            if a not in _AREAS:
                raise UnknownNameError(f"target.{m}", a, f"an area among {', '.join(_AREAS)}")
            fv = float(v)
            if not np.isfinite(fv) or fv <= 0:
                raise OutOfRangeError(f"target.{m}.{a}", v, "a finite value > 0")
            out[m][a] = fv
    return out


@dataclass
class Calibration:
    """Outcome of :func:`calibrate` (JSON-ready through :meth:`to_dict`).

    Attributes
    ----------
    parameters : dict of str to (float, float)
        The fitted parameters and their ranges.
    target : dict
        ``{metric: {area: value}}`` of the baseline.
    baseline : str
        The condition fitted (``"simple_hsc"``).
    best : dict of str to float
        The fitted values.
    best_loss : float
        The objective at the fit.
    fitted_row : dict
        The baseline's cohort means at the fit (fitting seed).
    design : list of dict
        Every design point: its values and loss (both stages).
    holdout : dict
        Per condition, metric and area: ``mean``, ``sd`` over the held-out seeds of the cohort
        means, ``per_seed``, and ``paper`` (the paper's value).
    signs : list of dict
        Table 1's comparisons: metric, area, the paper's sign and the predicted one, seeds
        agreeing, the pooled paired difference (mean, Wilcoxon p, significant).
    config : dict
        What was run (operators, seeds, samples, refine, design seed).
    """

    parameters: dict[str, tuple[float, float]]
    target: dict[str, dict[str, float]]
    baseline: str
    best: dict[str, float]
    best_loss: float
    fitted_row: dict[str, dict[str, float]]
    design: list[dict[str, Any]] = field(default_factory=list)
    holdout: dict[str, Any] = field(default_factory=dict)
    signs: list[dict[str, Any]] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "parameters": {k: list(v) for k, v in self.parameters.items()},
            "target": self.target,
            "baseline": self.baseline,
            "best": self.best,
            "best_loss": self.best_loss,
            "fitted_row": self.fitted_row,
            "design": self.design,
            "holdout": self.holdout,
            "signs": self.signs,
            "config": self.config,
        }

    def report(self) -> str:
        """The calibration as Markdown: the fit, the held-out Table 1 and the signs."""
        from ..sim.reproduce import PAPER_TABLE1

        c = self.config
        lines = [
            f"Fitted on the {self.baseline} row only ({c['operators']} operators, cohort seed {c['seed']}; "
            f"Latin hypercube of {c['samples']} points + {c['refine']} refined); objective "
            f"(mean squared relative error) {self.best_loss:.4f}.",
            "",
            "| parameter | range | fitted |",
            "|---|---|---|",
        ]
        edge = []
        for k, (lo, hi) in self.parameters.items():
            v = self.best[k]
            at = abs(v - lo) <= 0.02 * (hi - lo) or abs(hi - v) <= 0.02 * (hi - lo)
            if at:
                edge.append(k)
            lines.append(
                f"| `{k}` | [{lo:g}, {hi:g}] | {v:.4g}{' (at the edge of its range)' if at else ''} |"
            )
        lines += ["", f"The fitted {self.baseline} row (cohort seed {c['seed']}) against the target:", ""]
        lines += ["| | " + " | ".join(f"{m} {a}" for m in self.target for a in self.target[m]) + " |"]
        lines += ["|---|" + "---|" * sum(len(v) for v in self.target.values())]
        lines += [
            "| target | "
            + " | ".join(f"{v:.4g}" for m in self.target for v in self.target[m].values())
            + " |"
        ]
        lines += [
            "| fitted | "
            + " | ".join(f"{self.fitted_row[m][a]:.4g}" for m in self.target for a in self.target[m])
            + " |"
        ]
        if edge:
            lines += [
                "",
                "At the edge of its range: "
                + ", ".join(f"`{k}`" for k in edge)
                + " (the fit sits at a bound: the target may lie beyond what the range allows).",
            ]
        hs = c["holdout_seeds"]
        lines += [
            "",
            f"Held-out prediction: cohort means over {len(hs)} cohort seeds ({', '.join(map(str, hs))}) of "
            f"{c['operators']} operators, mean ± sd over the seeds [paper]:",
            "",
            "| | RMSE proposed [m] | RMSE simple HSC [m] | time proposed [s] | time simple HSC [s] |",
            "|---|---|---|---|---|",
        ]
        for a in _AREAS:
            cells = []
            for m, dg in (("rmse", 3), ("time", 2)):
                for cond in ("proposed", "simple_hsc"):
                    h = self.holdout[cond][m][a]
                    cells.append(f"{h['mean']:.{dg}f} ± {h['sd']:.{dg}f} [{PAPER_TABLE1[m][a][cond]:.{dg}f}]")
            lines.append(f"| {'All' if a == 'all' else 'Area ' + a} | " + " | ".join(cells) + " |")
        lines += ["", "Table 1's signs (proposed against simple HSC):", ""]
        for s in self.signs:
            verdict = "predicted" if s["predicted"] else "NOT predicted"
            sig = "significant" if s["significant"] else "not significant"
            lines.append(
                f"* {s['metric']} {s['area']}: paper {s['paper_sign']}, model {s['model_sign']} "
                f"({s['seeds_agreeing']}/{s['seeds']} seeds) -> {verdict}; pooled difference "
                f"{s['mean']:+.4g} over {s['n']} operators, Wilcoxon p = {_p(s['wilcoxon_p'])} ({sig})"
            )
        yes = [f"{s['metric']} {s['area']}" for s in self.signs if s["predicted"]]
        no = [f"{s['metric']} {s['area']}" for s in self.signs if not s["predicted"]]
        lines += [
            "",
            f"Predicted: {', '.join(yes) if yes else 'none'}. "
            f"Not predicted: {', '.join(no) if no else 'none'}.",
        ]
        return "\n".join(lines)


def _p(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def _cohort_means(results: Any, condition: str) -> dict[int, dict[str, dict[str, float]]]:
    """Per point index, the condition's cohort mean per metric and area."""
    df = results.to_pandas() if hasattr(results, "to_pandas") else results
    df = df[(df["condition"] == condition) & df["error"].isna()]
    out: dict[int, dict[str, dict[str, float]]] = {}
    for (pt, area), g in df.groupby(["point", "area"], sort=True):
        for m in _METRICS:
            out.setdefault(int(pt), {}).setdefault(m, {})[str(area)] = float(g[m].mean())
    return out


def _loss(row: Mapping[str, Mapping[str, float]], target: Mapping[str, Mapping[str, float]]) -> float:
    errs = [((row[m][a] - v) / v) ** 2 for m, by in target.items() for a, v in by.items()]
    return float(np.mean(errs))


def calibrate(
    out: str | os.PathLike[str],
    *,
    parameters: Sequence[str] = DEFAULT_PARAMETERS,
    target: Mapping[str, Mapping[str, float]] | None = None,
    samples: int = 24,
    refine: int = 12,
    operators: int = 8,
    seed: int = 0,
    holdout_seeds: Sequence[int] = (1, 2, 3, 4),
    design_seed: int = 0,
    fixed: Mapping[str, Any] | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> Calibration:
    """Fit ``parameters`` on the baseline's ``target``; predict the proposed method on held-out seeds.

    Parameters
    ----------
    out : str or path-like
        Output folder: the sweeps (``fit``, ``refine``, ``holdout``, resumable) and
        ``calibration.json`` / ``calibration.md``.
    parameters : sequence of str
        Names in :data:`LITERATURE_RANGES` (default :data:`DEFAULT_PARAMETERS`).
    target : mapping, optional
        ``{metric: {area: value}}`` of the baseline (metrics ``rmse``, ``time``; areas A, B,
        C, all); default :func:`paper_target`.
    samples : int
        Points of the first Latin hypercube (>= 2).
    refine : int
        Points of the refinement (0: none).
    operators : int
        Cohort size of every point (>= 1).
    seed : int
        Cohort seed of the fit.
    holdout_seeds : sequence of int
        Cohort seeds of the held-out prediction (none equal to ``seed``).
    design_seed : int
        Seed of the designs.
    fixed : mapping, optional
        Further fixed sweep parameters (e.g. ``{"scenario.t_max": 40.0}``).
    scheduler : str, optional
        As :func:`~hcbf_qp.sweep.run.run_sweep`.
    workers : int, optional
        As :func:`~hcbf_qp.sweep.run.run_sweep`.
    progress : bool
        Progress bars on stderr.

    Returns
    -------
    Calibration

    Raises
    ------
    InvalidInputError
        An unknown parameter, a bad target, sizes or seeds (before any work).
    """
    params = list(parameters)
    if not params:
        raise InvalidInputError("parameters", params, "at least one parameter")
    for p in params:
        if p not in LITERATURE_RANGES:
            raise UnknownNameError("parameters", p, f"one of {', '.join(LITERATURE_RANGES)}")
    if len(set(params)) != len(params):
        raise InvalidInputError("parameters", params, "each parameter once")
    tgt = _check_target(target if target is not None else paper_target())
    for name, v, least in (("samples", samples, 2), ("refine", refine, 0), ("operators", operators, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < least:
            raise OutOfRangeError(name, v, f"an integer >= {least}")
    hs = [int(s) for s in holdout_seeds]
    if not hs or seed in hs or len(set(hs)) != len(hs) or min(hs) < 0:
        raise InvalidInputError(
            "holdout_seeds", list(holdout_seeds), f"distinct seeds >= 0, none equal to seed {seed}"
        )
    fx = dict(fixed or {})
    o = atomic.check_writable_dir(out, what="out")
    ranges = {p: LITERATURE_RANGES[p] for p in params}
    base = {"operators": operators, "conditions": ["simple_hsc"], "baseline": "simple_hsc"}

    def stage(name: str, box: Mapping[str, tuple[float, float]], n: int, dseed: int) -> list[dict[str, Any]]:
        spec = SweepSpec.from_dict(
            dict(
                base,
                name=f"calibrate-{name}",
                design="lhs",
                samples=n,
                design_seed=dseed,
                fixed=dict(fx, seed=seed),
                axes={k: {"low": lo, "high": hi} for k, (lo, hi) in box.items()},
            )
        )
        run = run_sweep(spec, o / name, scheduler=scheduler, workers=workers, progress=progress)
        means = _cohort_means(run.results, "simple_hsc")
        rows = []
        for pt in run.points:
            if pt.index not in means:
                continue
            row = means[pt.index]
            rows.append(
                {
                    "stage": name,
                    "values": {k: float(pt.values[k]) for k in params},
                    "loss": _loss(row, tgt),
                    "row": row,
                }
            )
        return rows

    design = stage("fit", ranges, samples, design_seed)
    if not design:
        raise InvalidInputError(
            "parameters", params, "a design with at least one point that ran", "every point raised"
        )
    best = min(design, key=lambda r: r["loss"])
    if refine:
        box: dict[str, tuple[float, float]] = {}
        for k, (lo, hi) in ranges.items():
            w = 0.125 * (hi - lo)
            c = best["values"][k]
            a, b = max(lo, c - w), min(hi, c + w)
            box[k] = (a, b) if b > a else (lo, hi)
        design += stage("refine", box, refine, design_seed + 1)
        best = min(design, key=lambda r: r["loss"])

    # --- held-out prediction: both conditions, fitted model, fresh cohorts
    ho_spec = SweepSpec.from_dict(
        {
            "name": "calibrate-holdout",
            "operators": operators,
            "conditions": ["proposed", "simple_hsc"],
            "baseline": "simple_hsc",
            "seeds": hs,
            "fixed": dict(fx, **best["values"]),
        }
    )
    ho = run_sweep(ho_spec, o / "holdout", scheduler=scheduler, workers=workers, progress=progress)
    from ..sim.reproduce import PAPER_TABLE1
    from ..stats import paired_difference

    holdout: dict[str, Any] = {}
    for cond in ("proposed", "simple_hsc"):
        per = _cohort_means(ho.results, cond)
        holdout[cond] = {}
        for m in _METRICS:
            holdout[cond][m] = {}
            for a in _AREAS:
                vals = [per[i][m][a] for i in sorted(per)]
                holdout[cond][m][a] = {
                    "mean": float(np.mean(vals)),
                    "sd": float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0,
                    "per_seed": vals,
                    "paper": PAPER_TABLE1[m][a][cond],
                }
    df = ho.results.to_pandas()
    signs = []
    for m in _METRICS:
        for a in _AREAS:
            pp, ph = PAPER_TABLE1[m][a]["proposed"], PAPER_TABLE1[m][a]["simple_hsc"]
            paper_sign = "proposed < simple HSC" if pp < ph else "proposed > simple HSC"
            prop = holdout["proposed"][m][a]["per_seed"]
            hsc = holdout["simple_hsc"][m][a]["per_seed"]
            agree = sum((x < y) == (pp < ph) for x, y in zip(prop, hsc))
            model_lower = holdout["proposed"][m][a]["mean"] < holdout["simple_hsc"][m][a]["mean"]
            sub = df[(df["area"] == a) & df["error"].isna()].sort_values(["point", "operator"])
            x = sub[sub["condition"] == "proposed"][m].to_numpy(dtype=float)
            y = sub[sub["condition"] == "simple_hsc"][m].to_numpy(dtype=float)
            d = paired_difference(x, y, label=f"{m} {a}", seed=0)
            signs.append(
                {
                    "metric": m,
                    "area": a,
                    "paper_sign": paper_sign,
                    "model_sign": "proposed < simple HSC" if model_lower else "proposed > simple HSC",
                    "predicted": bool(model_lower == (pp < ph)),
                    "seeds_agreeing": int(agree),
                    "seeds": len(prop),
                    "n": d.n,
                    "mean": d.mean,
                    "ci": [d.ci_low, d.ci_high],
                    "wilcoxon_p": d.wilcoxon_p,
                    "significant": d.significant(0.05),
                }
            )
    cal = Calibration(
        parameters=ranges,
        target=tgt,
        baseline="simple_hsc",
        best=dict(best["values"]),
        best_loss=float(best["loss"]),
        fitted_row=best["row"],
        design=[{k: v for k, v in r.items() if k != "row"} for r in design],
        holdout=holdout,
        signs=signs,
        config={
            "operators": operators,
            "seed": seed,
            "holdout_seeds": hs,
            "samples": samples,
            "refine": refine,
            "design_seed": design_seed,
            "fixed": fx,
        },
    )
    atomic.write_json(o / "calibration.json", cal.to_dict())
    atomic.write_text(o / "calibration.md", cal.report() + "\n")
    return cal


def load_target(path: str | os.PathLike[str]) -> dict[str, dict[str, float]]:
    """A target table from a JSON file ``{metric: {area: value}}`` (checked).

    Parameters
    ----------
    path : str or path-like
        The JSON file.
    """
    from ..errors import CaseFileError

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CaseFileError("target", str(path), "a JSON file {metric: {area: value}}", str(exc)) from exc
    return _check_target(doc)

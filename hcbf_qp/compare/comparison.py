"""The outcome of a comparison: every formulation's runs, the reference row, paired differences.

:class:`Comparison` is what :func:`hcbf_qp.compare.compare` returns. It picks the reference row
(:meth:`Comparison.reference`), computes the paired differences against it with
:func:`hcbf_qp.stats.paired_difference` (:meth:`Comparison.differences`), and renders itself as
plain JSON (:meth:`Comparison.to_json`) or as the plain-text table of
:func:`hcbf_qp.compare.table.format_table` (:meth:`Comparison.table`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .records import PAPER, FormulationResult, RunRecord
from .table import format_table

__all__ = ["Comparison"]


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

    def problems(self) -> list[str]:
        """What ``hcbf-qp compare-formulations --strict`` exits 1 for, one line each.

        A formulation that was not run, a run ended by a raised error, and (stress) an exit
        deeper than one step of relative motion (``margin > 1``: the sampled-data bound broken).

        Returns
        -------
        list of str
            Empty when there is nothing to report.
        """
        out = []
        for r in self.results:
            s = r.summary()
            if r.error is not None:
                out.append(f"{r.name}: not run ({r.error})")
            for e in s["raised"]:
                out.append(f"{r.name}: run {e['run']} raised ({e['error']})")
            if self.scenario == "stress" and s["margin"] is not None and s["margin"] > 1.0:
                out.append(f"{r.name}: an exit of {s['margin']:.2f} steps of relative motion (margin > 1)")
        return out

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
        from ..stats import paired_difference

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
        """The plain-text table (:func:`hcbf_qp.compare.table.format_table`)."""
        return format_table(self)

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

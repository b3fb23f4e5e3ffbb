"""The comparison as a plain-text table: columns, alignment, footnotes, paired differences.

:func:`format_table` renders a :class:`~hcbf_qp.compare.comparison.Comparison` exactly as
``hcbf-qp compare-formulations`` prints it (``tests/test_compare_golden.py`` holds it to the
output recorded before the module was split).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .comparison import Comparison

__all__ = ["format_table"]


def format_table(comparison: Comparison) -> str:
    """The plain-text table of a comparison, as ``hcbf-qp compare-formulations`` prints it.

    Parameters
    ----------
    comparison : Comparison
        The outcome of :func:`hcbf_qp.compare.compare`.

    Returns
    -------
    str
        A heading, one row per formulation (a formulation that was not run says why), the
        footnotes and, with a reference row, the paired differences; no trailing newline.
    """
    pilot = comparison.scenario == "pilot"
    what = f"{comparison.runs} operator(s)" if pilot else f"{comparison.runs} episode(s)"
    backend = comparison.config.get("backend")
    head = [
        f"compare-formulations: scenario {comparison.scenario!r}, {what}, seed {comparison.seed}"
        + (f", backend {backend!r}" if backend != "auto" else ""),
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
    for res in comparison.results:
        s = res.summary()
        if res.error is not None:
            not_run = "not run: " + res.error
            rows.append([res.name, res.backend or "-", *["-"] * 7, not_run, *["-"] * 4])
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
    diffs = comparison.differences()
    if diffs:
        lines.append("")
        lines.append(
            f"Paired differences formulation - {comparison.reference()} per "
            + ("operator" if pilot else "episode")
            + ": mean [95 % bootstrap CI] (Wilcoxon p, paired t p, rank-biserial r, d_z); * significant "
            "at 5 % (Wilcoxon)"
        )
        for name, per in diffs.items():
            for metric, by_area in per.items():
                for area, d in by_area.items():
                    lines.append(f"  {name:14s} {metric:6s} {area:3s} {_diff_line(d)}")
    return "\n".join(lines)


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

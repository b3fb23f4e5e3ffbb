"""Sampled-data safety at the paper's 2 ms step (issue 14): exits, chatter and Table 1 per formulation.

Runs the pilot cohort (default 32 operators, seed 0) under the proposed controller with the paper's
closed form and with each sampled-data formulation, and the stress scenario (default 32 episodes),
and writes ``docs/sampled-data.md`` (tables only; the prose around them is in
``docs/paper-notes.md``) and ``docs/sampled-data.json``::

    python benchmarks/sampled_data.py                    # 32 operators, 32 episodes, 2 workers
    python benchmarks/sampled_data.py --operators 4 --episodes 8 --out /tmp/sd.md

Per formulation and area: RMSE and required time (mean +- sd over operators, as Table 1), exits
deeper than 1e-9 m while alpha > 0, the deepest excursion, chatter of u_a (total variation per
second, power above 50 Hz) and effort on u_b and on the applied correction u_a - u_c.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from hcbf_qp.atomic import OutputSet, write_text
from hcbf_qp.compare import compare
from hcbf_qp.sim.controllers import Proposed
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.operator import SimulatedOperator
from hcbf_qp.sim.operator_params import operator_streams, sample_operators
from hcbf_qp.sim.scenario import default_scenario

PILOT = ("paper", "discrete_circle", "circle_no_overshoot", "zeroing", "zeroing_sampled")
STRESS = ("circle", "discrete_circle", "circle_no_overshoot", "zeroing", "zeroing_sampled")
AREAS = ("A", "B", "C", "all")


def _job(args: tuple[str, int, Any, Any]) -> dict[str, Any]:
    name, i, op, seed = args
    ctrl = Proposed() if name == "paper" else Proposed(name, "auto")  # the paper: the circle's fast step
    log = simulate(SimulatedOperator(op), ctrl, scenario=default_scenario(), seed=seed)
    m = compute_metrics(log, ctrl)
    st = ctrl.statuses
    return {"name": name, "operator": i, "areas": {k: vars(v) for k, v in m.areas.items()}, "statuses": st,
            "finished": bool(log.finished)}


def _ms(vals: list[float], fmt: str = "{:.3f}") -> str:
    a = np.asarray(vals, dtype=float)
    sd = float(np.std(a, ddof=1)) if a.size > 1 else 0.0
    return f"{fmt.format(float(a.mean()))} ± {fmt.format(sd)}"


def _num(v: float) -> str:
    if v == 0.0:
        return "0"
    return f"{v:.3g}" if abs(v) >= 1e-3 else f"{v:.2e}"


def summary_rows(doc: dict[str, Any]) -> list[str]:
    """The README's summary table (header included), from the JSON this script writes."""
    out = [
        "| formulation | exits > 1e-9 m, pilot / stress | deepest [mm], pilot / stress "
        "| Area B chatter [m/s^2] | RMSE all [m] | time all [s] |",
        "|---|---|---|---|---|---|",
    ]
    stress_name = {"paper": "circle"}
    for n in PILOT:
        s = doc["pilot"][n]
        st = doc["stress"][stress_name.get(n, n)]
        al = [r["areas"]["all"] for r in doc["pilot_runs"] if r["name"] == n]
        out.append(
            f"| `{n}` | {s['exits_deep']} / {st['exits_deep']} "
            f"| {s['deepest_mm']:.2f} / {1e3 * st['deepest_m']:.2f} "
            f"| {_num(s['chatter_tv_B'])} | {np.mean([x['rmse'] for x in al]):.3f} "
            f"| {np.mean([x['time'] for x in al]):.2f} |"
        )
    return out


def render(doc: dict[str, Any]) -> list[str]:
    """The Markdown of ``docs/sampled-data.md`` from the JSON this script writes."""
    a = doc["config"]
    runs = doc["pilot_runs"]
    summary = doc["pilot"]
    by: dict[str, list[dict[str, Any]]] = {n: [r for r in runs if r["name"] == n] for n in PILOT}
    lines = [
        "# Sampled-data safety at 2 ms: measured",
        "",
        "Written by `python benchmarks/sampled_data.py "
        f"--operators {a['operators']} --episodes {a['episodes']} --seed {a['seed']}` "
        f"({doc['wall_s']:.0f} s on {a['jobs']} workers, a shared machine); the reasoning is in "
        "[paper-notes.md](paper-notes.md#sampled-data-safety-at-the-2-ms-step). Do not edit by hand.",
        "",
        "## Summary (in the README)",
        "",
        "The paper's law is the `paper` row (its closed form; the stress scenario runs it as `circle`).",
        "",
        *summary_rows(doc),
        "",
        f"## Pilot, {a['operators']} operators (proposed controller, derived contraction limit)",
        "",
        "Exits: episodes deeper than 1e-9 m outside the region while alpha > 0, summed over the operators "
        "(in brackets: any depth > 0); deepest: the largest excursion while alpha > 0 (mm); chatter: total "
        "variation of u_a per second (m/s^2) and its power above 50 Hz ((m/s)^2) in Area B, mean over the "
        "operators; effort: int |u_b|^2 dt and int |u_a - u_c|^2 dt (applied, after saturation), "
        "m^2/s, mean.",
        "",
        "| formulation | exits > 1e-9 m [any] | deepest [mm] | chatter B TV [m/s^2] "
        "| chatter B > 50 Hz [(m/s)^2] | effort u_b | effort applied | steps not OPTIMAL |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n in PILOT:
        s = summary[n]
        lines.append(
            f"| `{n}` | {s['exits_deep']} [{s['exits_any']}] | {s['deepest_mm']:.3f} "
            f"| {_num(s['chatter_tv_B'])} | {_num(s['chatter_hf_B'])} | {_num(s['effort'])} "
            f"| {_num(s['effort_applied'])} | {s['not_optimal']} |"
        )
    ref = summary["paper"]["chatter_tv_B"]
    lines += ["", "Chatter of u_a in Area B against the paper's law (total variation per second):", ""]
    for n in PILOT[1:]:
        r = ref / max(summary[n]["chatter_tv_B"], 1e-300)
        lines.append(f"* `{n}`: {r:.0f} times lower" if r >= 1 else f"* `{n}`: {1 / r:.1f} times higher")
    lines += ["", "### Table 1 per formulation (mean ± sd over the operators)", ""]
    lines.append("| formulation | area | RMSE [m] | time [s] |")
    lines.append("|---|---|---|---|")
    for n in PILOT:
        for ar in AREAS:
            xs = [r["areas"][ar] for r in by[n]]
            lines.append(
                f"| `{n}` | {ar} | {_ms([x['rmse'] for x in xs])} "
                f"| {_ms([x['time'] for x in xs], '{:.2f}')} |"
            )
    lines += [
        "",
        f"## Stress scenario, {a['episodes']} episodes",
        "",
        "Exits: inside-to-outside transitions deeper than 1e-9 m while beta > 0 (any depth > 0 in "
        "brackets); deepest while beta > 0 (mm); chatter over the episode.",
        "",
        "| formulation | exits > 1e-9 m [any] | deepest [mm] | chatter TV [m/s^2] | effort u_b "
        "| steps not OPTIMAL | raised |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in STRESS:
        s = doc["stress"][name]
        nopt = sum(s["not_optimal"].values())
        lines.append(
            f"| `{name}` | {s['exits_deep']} [{s['exits']}] | {1e3 * s['deepest_m']:.3f} | "
            f"{_num(s['chatter_tv'] or 0.0)} | {_num(s['effort'] or 0.0)} | {nopt} | {len(s['raised'])} |"
        )
    pilot_s = doc.get("pilot_s")
    head = f"Pilot part {pilot_s:.0f} s, total " if pilot_s else "Total "
    lines += ["", head + f"{doc['wall_s']:.0f} s.", ""]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--operators", type=int, default=32)
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "sampled-data.md"))
    p.add_argument("--render", action="store_true", help="only rewrite the Markdown from the existing JSON")
    a = p.parse_args(argv)
    out = Path(a.out)
    if a.render:
        doc = json.loads(out.with_suffix(".json").read_text())
    else:
        doc = run(a)
    lines = render(doc)
    with OutputSet(out.parent) as outs:
        write_text(outs.path(out.name), "\n".join(lines))
        if not a.render:
            text = json.dumps(doc, indent=1, default=float) + "\n"
            write_text(outs.path(out.with_suffix(".json").name), text)
    print("\n".join(lines))
    print(f"wrote {out}", file=sys.stderr)
    return 0


def run(a: argparse.Namespace) -> dict[str, Any]:
    """Run the cohort and the stress episodes; the JSON document."""
    t0 = time.perf_counter()
    ops = sample_operators(a.operators, a.seed)
    streams = operator_streams(a.operators, a.seed)
    work = [(name, i, ops[i], streams[i][1]) for name in PILOT for i in range(a.operators)]
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        runs = list(ex.map(_job, work))
    t_pilot = time.perf_counter() - t0
    stress = compare(list(STRESS), scenario="stress", episodes=a.episodes, seed=a.seed, jobs=a.jobs)
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {}
    for n in PILOT:
        rs = [r for r in runs if r["name"] == n]
        al = [r["areas"]["all"] for r in rs]
        B = [r["areas"]["B"] for r in rs]
        summary[n] = {
            "exits_deep": int(sum(x["exits_deep"] for x in al)),
            "exits_any": int(sum(x["exits"] for x in al)),
            "deepest_mm": 1e3 * max(x["max_excursion"] for x in al),
            "chatter_tv_B": float(np.mean([x["chatter_tv"] for x in B])),
            "chatter_hf_B": float(np.mean([x["chatter_hf"] for x in B])),
            "effort": float(np.mean([x["effort"] for x in al])),
            "effort_applied": float(np.mean([x["effort_applied"] for x in al])),
            "not_optimal": int(sum(v for r in rs for k, v in r["statuses"].items() if k != "optimal")),
            "finished": int(sum(r["finished"] for r in rs)),
        }
    cfg = {k: getattr(a, k) for k in ("operators", "episodes", "seed", "jobs")}
    return {"config": cfg, "pilot": summary, "pilot_runs": runs,
            "stress": {r.name: r.summary() for r in stress.results}, "pilot_s": t_pilot, "wall_s": wall}


if __name__ == "__main__":
    sys.exit(main())

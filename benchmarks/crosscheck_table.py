"""Every built-in formulation's cross-check on seeds 0 and 1 (120 cases), as a markdown table.

    python benchmarks/crosscheck_table.py                      # print the table (~2 min)
    python benchmarks/crosscheck_table.py --write-doc after    # into docs/slack-units.md
    PYTHONPATH=<a checkout of 7be1746> python benchmarks/crosscheck_table.py --write-doc before

The same checks as ``hcbf-qp crosscheck <f> --cases 120 --seed <s>`` (every default route against
the exact QP answer, or the exact relaxed answer where the step is infeasible): per formulation
and seed the verdict, the relaxed cases, the routes that failed (and on which cases), and the
worst error of any route as a multiple of its tolerance. ``--write-doc before|after`` writes the
table between the ``slack_units:<label>`` markers of docs/slack-units.md (the ``before`` table
was run on the tree before the slack moved into the equilibrated rows' units, commit 7be1746,
with this script copied there).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

FORMULATIONS = ("circle", "circle_no_j", "circle_no_overshoot", "discrete_circle", "ellipse", "input_limited",
                "obstacle", "per_axis", "sphere3d", "superellipse", "zeroing", "zeroing_sampled")
DOC = Path(__file__).resolve().parent.parent / "docs" / "slack-units.md"


def row(name: str, seed: int, cases: int) -> str:
    from hcbf_qp.crosscheck import crosscheck
    from hcbf_qp.formulation import make_formulation, random_contexts

    form = make_formulation(name)
    report = crosscheck(random_contexts(form, cases, seed), formulation=form)
    relaxed = max((r.status.count("relaxed") for r in report.routes), default=0)
    failed = []
    worst = 0.0
    for r in report.routes:
        bad = [i for i, s in enumerate(r.status) if s not in ("ok", "relaxed")]
        if r.failures or not r.within_tolerance:
            shown = ", ".join(map(str, bad[:4])) + (" ..." if len(bad) > 4 else "")
            failed.append(f"{r.name.removeprefix('shield:')} ({shown})" if bad else r.name)
        if r.tolerance > 0.0:
            worst = max(worst, r.max_rel_error / r.tolerance)
    verdict = "ok" if report.ok else "**FAILED**"
    return f"| {name} | {seed} | {relaxed} | {verdict} | {'; '.join(failed) or '-'} | {worst:.2g} |"


def table(cases: int) -> str:
    lines = ["| formulation | seed | relaxed cases | verdict | failed routes (cases) "
             "| worst error / tolerance |", "|---|---|---|---|---|---|"]
    for seed in (0, 1):
        for name in FORMULATIONS:
            lines.append(row(name, seed, cases))
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=120, help="random cases per formulation and seed")
    ap.add_argument("--write-doc", choices=("before", "after"), help="write into docs/slack-units.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    text = table(args.cases)
    print(text)
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    if args.write_doc:
        from hcbf_qp.atomic import write_text

        mark = f"slack_units:{args.write_doc}"
        begin, end = f"<!-- {mark}:begin -->", f"<!-- {mark}:end -->"
        doc = DOC.read_text()
        i, j = doc.find(begin), doc.find(end)
        if i < 0 or j < i:
            raise SystemExit(f"{DOC} has no {begin} ... {end} block")
        cmd = f"python benchmarks/crosscheck_table.py --write-doc {args.write_doc}"
        write_text(DOC, doc[:i] + f"{begin}\n<!-- written by `{cmd}` -->\n{text}\n" + doc[j:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

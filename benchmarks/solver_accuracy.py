"""Derive each backend's stated tolerance from the battery and the random sweep; write the table.

Runs every installed backend on

* the battery of exact-answer QPs (``hcbf_qp.solvers.battery``, default and heavy sets:
  2 to 500 variables, equalities, infinite rows and bounds, weakly active and degenerate
  constraints, scaled rows and objectives, infeasible and unbounded problems),
* the reference problems (``hcbf_qp.solvers.reference``),
* the random shield-like sweep of ``benchmarks/solver_sweep.py`` (``--sweep`` problems),

and reports, per backend: how many feasible problems came back OPTIMAL, the worst error of
an OPTIMAL ``x`` against the exact answer (``max |x - x*| / max(1, |x*|)``), the worst
multiplier error where the multipliers are unique, the verdicts on the infeasible and
unbounded problems (and how many came back with an ``x``: must be 0), and the tolerance the
data support: the smallest power of ten at least ten times the worst error (never below
1e-12). The stated tolerance (``Backend.tolerance``) must be at least that; the table says
where it is.

    python benchmarks/solver_accuracy.py                    # prints the table
    python benchmarks/solver_accuracy.py --write            # also writes it into docs/solvers.md
    python benchmarks/solver_accuracy.py --sweep 300        # a shorter random sweep

The table goes between the markers ``<!-- accuracy-table:start -->`` and
``<!-- accuracy-table:end -->`` of ``docs/solvers.md`` (atomically, with
``hcbf_qp.atomic.write_text``); ``tests/test_qp_battery.py`` checks that every stated
tolerance in it equals the backend's and that the battery holds.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from hcbf_qp import solvers
from hcbf_qp.atomic import write_text
from hcbf_qp.qp import Status
from hcbf_qp.solvers.battery import battery
from hcbf_qp.solvers.reference import reference_problems

sys.path.insert(0, str(Path(__file__).resolve().parent))
from solver_sweep import random_problem

DOC = Path(__file__).resolve().parent.parent / "docs" / "solvers.md"
START, END = "<!-- accuracy-table:start -->", "<!-- accuracy-table:end -->"


def rel(a: np.ndarray, b: np.ndarray) -> float:
    """``max |a - b| / max(1, max |b|)``."""
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max())))


def derived(worst: float) -> float:
    """The smallest power of ten >= 10 * worst, at least 1e-12."""
    if not worst > 0.0:
        return 1e-12
    return max(1e-12, 10.0 ** math.ceil(math.log10(10.0 * worst)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweep", type=int, default=1000, help="random sweep problems (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backends", nargs="*", default=None)
    ap.add_argument("--write", action="store_true", help="write the table into docs/solvers.md")
    args = ap.parse_args()
    t0 = time.perf_counter()
    bat = battery(heavy=True)
    cases = []  # (name, problem, status, x, z)
    for bp in bat:
        cases.append((bp.name, bp.problem, bp.status, bp.x, bp.z))
    for ref in reference_problems():
        x = None if ref.x is None else np.array(ref.x)
        z = None if ref.z is None else np.array(ref.z)
        cases.append((f"reference_{ref.name}", ref.problem, ref.status, x, z))
    rng = np.random.default_rng(args.seed)
    n = 0
    while n < args.sweep:
        c = random_problem(rng)
        if c is not None:
            cases.append((f"sweep_{n}", c[0], Status.OPTIMAL, c[1], None))
            n += 1
    feasible = sum(c[2] is Status.OPTIMAL for c in cases)
    print(f"{len(cases)} problems ({feasible} with an optimum; battery {len(bat)}, sweep {args.sweep}), "
          f"Python {platform.python_version()}\n")
    names = args.backends or list(solvers.available_backends())
    lines = [
        "| backend | stated tolerance | OPTIMAL / feasible | worst x error | worst z error "
        "| infeasible: verdicts | unbounded: verdicts | x on infeasible or unbounded | supported by data |",
        "|---|---:|---:|---:|---:|---|---|---:|---:|",
    ]
    for name in names:
        be = solvers.get_backend(name)
        worst = worst_z = 0.0
        opt = tot = wrong = 0
        other: Counter[str] = Counter()
        verdict_inf: Counter[str] = Counter()
        verdict_unb: Counter[str] = Counter()
        for _, p, status, x, z in cases:
            if not be.supports(p):
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = be.solve(p)
            if status is Status.OPTIMAL:
                tot += 1
                if sol.status is Status.OPTIMAL:
                    opt += 1
                    worst = max(worst, rel(sol.x, x))
                    if z is not None and sol.z is not None:
                        worst_z = max(worst_z, rel(sol.z, z))
                else:
                    other[sol.status.name] += 1
            else:
                if sol.x is not None:
                    wrong += 1
                (verdict_inf if status is Status.INFEASIBLE else verdict_unb)[sol.status.name] += 1
        fmt = lambda c: ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "-"  # noqa: E731
        d = derived(worst)
        flag = "" if be.tolerance >= d else " (**stated too small**)"
        miss = f" ({fmt(other)})" if other else ""
        lines.append(
            f"| `{name}` | {be.tolerance:g} | {opt} / {tot}{miss} | {worst:.1e} | {worst_z:.1e} "
            f"| {fmt(verdict_inf)} | {fmt(verdict_unb)} | {wrong} | {d:g}{flag} |"
        )
    table = "\n".join(lines)
    note = (f"\n\nWritten by `python benchmarks/solver_accuracy.py --write` ({len(cases)} problems: the "
            f"battery with its heavy sweep, {len(bat)}; the reference problems; {args.sweep} random "
            f"shield-like problems, seed {args.seed}).")
    print(table)
    print(f"\n{time.perf_counter() - t0:.0f} s")
    if args.write:
        text = DOC.read_text(encoding="utf-8")
        i, j = text.index(START), text.index(END)
        write_text(DOC, text[: i + len(START)] + "\n" + table + note + "\n" + text[j:])
        print(f"written to {DOC}")


if __name__ == "__main__":
    main()

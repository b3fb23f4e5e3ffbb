"""Speed of a simulated cohort: the lockstep engine against the per-operator (sequential) loop.

    python benchmarks/bench_cohort.py                  # ~15-30 min; writes docs/speed-cohort.md
    python benchmarks/bench_cohort.py --readme         # also rewrites the README's cohort block
    python benchmarks/bench_cohort.py --big 1000       # adds one cohort of 1,000 operators (lockstep)
    python benchmarks/bench_cohort.py --quick          # 2 and 16 operators, no file written

Each case is the whole ``reproduce`` job (every operator under the three conditions, the metrics,
Table 1, the JSON, CSV and figures written to a temporary folder) in this process, on one core
(``jobs=1``, numpy on one thread). The cases are interleaved over ``--repeats`` repeats: the
4-operator cohort in lockstep (the baseline), the 4-operator cohort sequentially, and the
``--operators`` cohort (default 256) in lockstep. Each figure is the median over the repeats with
the min-max spread, as CPU seconds of this process (``time.process_time``: other load on the
machine slows the wall clock, not the figure) and as wall seconds, with its ratio to the baseline
of the same repeat. The optional ``--big`` cohort runs once, after the repeats (its ratio is to the
median baseline). The 4-operator cohort's Table 1 (the table, the checks, the exits and collisions,
before the paired differences) is checked to be the same from both engines. (The paired
differences' bootstrap intervals are not compared: with 4 operators their bias correction counts
resampled means that equal the observed mean up to rounding, so a change in the 13th digit of an
input can move an interval; docs/lockstep.md.)
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hcbf_qp import atomic
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, reproduce

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- bench_cohort:start -->", "<!-- bench_cohort:end -->"


def job(n: int, engine: str) -> tuple[float, float, str]:
    """``(CPU s, wall s, Table 1)`` of ``reproduce`` with ``n`` operators on ``engine``."""
    with tempfile.TemporaryDirectory() as tmp:
        c0, w0 = time.process_time(), time.perf_counter()
        res, _ = reproduce(CohortConfig(operators=n, seed=0), tmp, engine=engine)
        c1, w1 = time.process_time(), time.perf_counter()
    assert res.engine == engine, (res.engine, engine)
    return c1 - c0, w1 - w0, format_table1(res)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", type=int, default=256, help="the large cohort (default 256)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--big", type=int, default=0, help="also one lockstep cohort of this many operators")
    ap.add_argument("--quick", action="store_true", help="2 and 16 operators, 2 repeats; writes nothing")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's block between the markers")
    args = ap.parse_args()
    small = 2 if args.quick else 4
    large = 16 if args.quick else args.operators
    reps = 2 if args.quick else args.repeats
    cases = [
        (f"{small} operators, lockstep (baseline)", small, "lockstep"),
        (f"{small} operators, sequential", small, "sequential"),
        (f"{large} operators, lockstep", large, "lockstep"),
    ]
    cpu: dict[str, list[float]] = {c[0]: [] for c in cases}
    wall: dict[str, list[float]] = {c[0]: [] for c in cases}
    rc: dict[str, list[float]] = {c[0]: [] for c in cases}
    rw: dict[str, list[float]] = {c[0]: [] for c in cases}
    for rep in range(reps):
        tables = {}
        base = (0.0, 0.0)
        for name, n, engine in cases:
            c, w, tab = job(n, engine)
            tables[(n, engine)] = tab
            if engine == "lockstep" and n == small:
                base = (c, w)
            cpu[name].append(c)
            wall[name].append(w)
            rc[name].append(c / base[0])
            rw[name].append(w / base[1])
            print(f"repeat {rep + 1}/{reps}: {name}: {c:.1f} s CPU, {w:.1f} s wall", flush=True)
        ta, tb = (tables[(small, e)].split("Paired differences")[0] for e in ("lockstep", "sequential"))
        assert ta == tb, "Table 1 differs between engines"
    extra = []
    if args.big:
        c, w, _ = job(args.big, "lockstep")
        bc, bw = float(np.median(cpu[cases[0][0]])), float(np.median(wall[cases[0][0]]))
        extra.append((f"{args.big} operators, lockstep (once)", c, w, c / bc, w / bw))
        print(f"{args.big} operators, lockstep: {c:.1f} s CPU, {w:.1f} s wall", flush=True)

    def fmt(v: list[float]) -> str:
        a = np.array(v)
        return f"{np.median(a):.1f} s ({a.min():.1f}-{a.max():.1f})"

    def fr(v: list[float]) -> str:
        a = np.array(v)
        return f"{np.median(a):.2f} ({a.min():.2f}-{a.max():.2f})"

    lines = [
        "| `reproduce` job, one core | runs | CPU time: median (min-max) | ratio to the baseline (CPU) "
        "| wall time | ratio (wall) |",
        "|---|---|---|---|---|---|",
    ]
    for name, n, _ in cases:
        lines.append(f"| {name} | {3 * n} | {fmt(cpu[name])} | {fr(rc[name])} | {fmt(wall[name])} | "
                     f"{fr(rw[name])} |")
    for name, c, w, qc, qw in extra:
        n = int(name.split()[0])
        lines.append(f"| {name} | {3 * n} | {c:.1f} s | {qc:.2f} | {w:.1f} s | {qw:.2f} |")
    head = (f"`python benchmarks/bench_cohort.py{' --big ' + str(args.big) if args.big else ''}`: "
            f"{reps} interleaved repeats, Python {platform.python_version()}, numpy {np.__version__}, "
            f"{os.cpu_count()} cores shared (load average {os.getloadavg()[0]:.1f} at the end). "
            f"Table 1 of the {small}-operator cohort (before its paired differences) is the same from both "
            "engines.")
    table = head + "\n\n" + "\n".join(lines) + "\n"
    print(table)
    if not args.quick:
        atomic.write_text(ROOT / "docs" / "speed-cohort.md", "# Cohort speed (written by "
                          "`benchmarks/bench_cohort.py`)\n\n" + table)
        if args.readme:
            readme = ROOT / "README.md"
            text = readme.read_text()
            a, b_ = text.index(START), text.index(END)
            atomic.write_text(readme, text[: a + len(START)] + "\n" + table + text[b_:])


if __name__ == "__main__":
    main()

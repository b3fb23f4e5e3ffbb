"""Per-call speed of every installed QP backend on the paper's 2-variable, 1-row QP.

    python benchmarks/bench_solvers.py                 # ~1 min
    python benchmarks/bench_solvers.py --quick         # ~10 s
    python benchmarks/bench_solvers.py --backends daqp_native casadi_daqp closed_form

The QP is the paper's law as a QP (eq. 9): minimise 1/2 |u_b|^2 subject to
w . u_b <= q - i - j, with w, i, q, j the scaled terms of ``paper.proposed_law`` along a
trajectory (the vehicle circling the desired point across the region boundary, the
radius breathing), so the data change on every call, smoothly, as in a control loop.
About half the steps have the row active.

Columns
-------
solve: ``backend.solve(problem)`` on a pre-built QPProblem, perf_counter_ns around each
call; median and 99th percentile in microseconds (the timer's own cost, printed in the
header, is included).

build+solve: ``QPProblem(P, q, G, h)`` from raw arrays plus ``backend.solve``: what a
caller pays end to end.

bare qpsolvers (qpsolvers-based backends only), measured interleaved with ours in the
same run, with the same options:
  * bare solve: ``qpsolvers.solve_problem(problem, solver, **options)`` on a pre-built
    ``qpsolvers.Problem``; solve ratio = median(solve) / median(bare solve);
  * bare build+solve: ``qpsolvers.Problem(P, q, G, h)`` plus the call; e2e ratio =
    median(build+solve) / median(bare build+solve). Target <= 1.3.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings

import numpy as np

from hcbf_qp import paper
from hcbf_qp.qp import QPProblem
from hcbf_qp.solvers import available_backends, get_backend
from hcbf_qp.solvers._qpsolvers import QpsolversBackend
from hcbf_qp.solvers.base import DISCARD

SLOW = {"highs", "osqp", "clarabel"}


def paper_data(n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Raw (P, q, G, h) of the paper's QP along a trajectory."""
    out = []
    x_h = np.array([0.3, -0.2])
    for k in range(n):
        t = 0.01 * k
        alpha = 0.6 + 0.2 * math.sin(0.7 * t)
        radius = alpha * (0.6 + 0.6 * (0.5 + 0.5 * math.sin(1.3 * t)))  # in and out of the region
        x_a = x_h + radius * np.array([math.cos(2.1 * t), math.sin(2.1 * t)])
        law = paper.proposed_law(
            x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=0.14 * math.cos(0.7 * t),
            xh_dot=np.array([0.2 * math.cos(t), 0.1]), u_c=np.array([0.8 * math.cos(0.5 * t), 0.5]),
            K=1.0, C=0.1, alpha_max=1.0,
        )
        w = law.w
        if float(w @ w) == 0.0:
            continue
        out.append((np.eye(2), np.zeros(2), w.reshape(1, 2), np.array([law.q - law.i - law.j])))
    return out


def timer_overhead(n: int = 20000) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


def time_solve(backend, problems, calls: int, qps=None) -> tuple[np.ndarray, np.ndarray | None]:
    """``backend.solve`` on pre-built problems, and (interleaved) the bare call on ``qps``."""
    import qpsolvers

    clock = time.perf_counter_ns
    ts = np.empty(calls, dtype=np.int64)
    bare = np.empty(calls, dtype=np.int64) if qps is not None else None
    m = len(problems)
    solve = backend.solve
    solver = getattr(backend, "solver", None)
    options = dict(getattr(backend, "options", {}))
    solve_problem = qpsolvers.solve_problem
    for k in range(calls):
        p = problems[k % m]
        t0 = clock()
        solve(p)
        ts[k] = clock() - t0
        if bare is not None:
            qp = qps[k % m]
            t0 = clock()
            solve_problem(qp, solver, **options)
            bare[k] = clock() - t0
    return ts, bare


def time_end_to_end(backend, data, calls: int, bare: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """build+solve, and (interleaved) the bare qpsolvers call with the same options."""
    import qpsolvers

    clock = time.perf_counter_ns
    ours = np.empty(calls, dtype=np.int64)
    theirs = np.empty(calls, dtype=np.int64) if bare else None
    m = len(data)
    solve = backend.solve
    solver = getattr(backend, "solver", None)
    options = dict(getattr(backend, "options", {}))
    Problem = qpsolvers.Problem
    solve_problem = qpsolvers.solve_problem
    for k in range(calls):
        P, q, G, h = data[k % m]
        t0 = clock()
        solve(QPProblem(P, q, G, h))
        ours[k] = clock() - t0
        if theirs is not None:
            t0 = clock()
            solve_problem(Problem(P, q, G, h), solver, **options)
            theirs[k] = clock() - t0
    return ours, theirs


def us(ts: np.ndarray, pct: float) -> float:
    return float(np.percentile(ts, pct)) / 1e3


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="calls per backend (default 5000)")
    parser.add_argument("--slow-calls", type=int, default=1000, help="calls for highs/osqp/clarabel")
    parser.add_argument("--backends", nargs="*", default=None, help="subset (default: all installed)")
    parser.add_argument("--quick", action="store_true", help="1000 calls, 200 for the slow backends")
    args = parser.parse_args(argv)
    if args.quick:
        args.calls, args.slow_calls = 1000, 200
    names = args.backends or list(available_backends())
    import qpsolvers

    data = paper_data(2000)
    problems = [QPProblem(P, q, G, h) for P, q, G, h in data]
    qps = [qpsolvers.Problem(P, q, G, h) for P, q, G, h in data]
    overhead = timer_overhead()
    active = sum(1 for p in problems if get_backend("closed_form").solve(p).message == "row active")
    rows = []
    saved = sys.stdout
    for name in names:
        backend = get_backend(name)
        calls = args.slow_calls if name in SLOW else args.calls
        bare = isinstance(backend, QpsolversBackend)
        sys.stdout = DISCARD  # bare OSQP prints its polishing message
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                time_solve(backend, problems, min(200, calls), qps if bare else None)  # warm-up
                solve_ts, bare_solve = time_solve(backend, problems, calls, qps if bare else None)
                e2e, theirs = time_end_to_end(backend, data, calls, bare)
        finally:
            sys.stdout = saved
        rows.append((name, backend.kind, calls, solve_ts, bare_solve, e2e, theirs))
    print(f"# QP backends on the paper's 2-variable 1-row QP ({len(problems)} states, "
          f"{100 * active / len(problems):.0f} % with the row active)")
    print()
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} cores; perf_counter_ns timer overhead {overhead:.0f} ns per call (included)")
    cli = " ".join(argv if argv is not None else sys.argv[1:])
    print(f"command: python benchmarks/bench_solvers.py {cli}")
    print()
    print("| backend | kind | calls | solve median (us) | solve p99 (us) | bare solve median (us) "
          "| solve ratio | build+solve median (us) | bare build+solve median (us) | e2e ratio |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, kind, calls, solve_ts, bare_solve, e2e, theirs in rows:
        if theirs is not None and bare_solve is not None:
            r_solve = np.median(solve_ts) / np.median(bare_solve)
            r_e2e = np.median(e2e) / np.median(theirs)
            cols = (f"{us(bare_solve, 50):.1f}", f"{r_solve:.2f}", f"{us(e2e, 50):.1f}",
                    f"{us(theirs, 50):.1f}", f"{r_e2e:.2f}")
        else:
            cols = ("-", "-", f"{us(e2e, 50):.1f}", "-", "-")
        print(f"| {name} | {kind} | {calls} | {us(solve_ts, 50):.1f} | {us(solve_ts, 99):.1f} | "
              + " | ".join(cols) + " |")


if __name__ == "__main__":
    main()

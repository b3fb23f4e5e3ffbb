"""End-to-end speed of the CBF-QP shield on the paper's one-row problem, per backend.

    python benchmarks/bench_shield.py             # ~1 min
    python benchmarks/bench_shield.py --quick     # ~15 s
    python benchmarks/bench_shield.py --backends closed_form casadi_daqp

One control step = ``Shield.step(x, u_c, params, rates)``: the barrier evaluation (the CasADi
circle through bound buffers), the QP (written into the backend's preallocated kernel and solved
in place), the optimality check and the ``Solution``. The states come from a pool of 1000 cases
(inside, outside, near the boundary) cycled through, so the data change on every call.
perf_counter_ns around each call; the timer's cost is printed and included.

For the qpsolvers-based backends, each step is paired with a bare ``qpsolvers.solve_problem``
on the same (pre-built, equilibrated) problem with the same options, interleaved in the same
run: ``ratio`` = median(step) / median(bare solve), the whole shield against the backend's own
solve through qpsolvers.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings

import numpy as np

from hcbf_qp import solvers
from hcbf_qp.crosscheck import random_cases
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield
from hcbf_qp.solvers._qpsolvers import QpsolversBackend
from hcbf_qp.solvers.base import DISCARD


def timer_overhead(n: int = 20000) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--backends", nargs="*", default=None)
    args = ap.parse_args()
    names = args.backends or list(solvers.available_backends())
    cases = random_cases(1000, seed=0)
    args_list = [
        (list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
         {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
        for c in cases
    ]
    law = circle().law(K=1.0, C=1.0, alpha_max=2.0)
    clock = time.perf_counter_ns
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"timer overhead (included): {timer_overhead():.0f} ns; paper's one-row problem, 2 inputs\n")
    print("| backend | step median (us) | step p99 (us) | bare qpsolvers solve median (us) | ratio | steps |")
    print("|---|---|---|---|---|---|")
    for name in names:
        sh = Shield(law, backend=name)
        be = sh._backend
        fast_backend = name in ("closed_form", "casadi_daqp", "casadi_qpoases")
        reps = (3 if args.quick else 20) if fast_backend else (1 if args.quick else 3)
        bare = isinstance(be, QpsolversBackend)
        if bare:
            import qpsolvers

            probs = [sh.build(*a).to_qpsolvers() for a in args_list]
            opts = dict(be.options)
        for a in args_list[:50]:
            sh.step(*a)  # warm up
        ts, tb = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(reps):
                for k, a in enumerate(args_list):
                    t0 = clock()
                    sh.step(*a)
                    ts.append(clock() - t0)
                    if bare:
                        saved = sys.stdout
                        sys.stdout = DISCARD  # OSQP's polishing note goes to Python's stdout
                        try:
                            t0 = clock()
                            qpsolvers.solve_problem(probs[k], be.solver, **opts)
                            tb.append(clock() - t0)
                        finally:
                            sys.stdout = saved
        t = np.array(ts) / 1e3
        line = f"| {name} | {np.median(t):.2f} | {np.percentile(t, 99):.2f} | "
        if bare:
            b = np.array(tb) / 1e3
            line += f"{np.median(b):.2f} | {np.median(t) / np.median(b):.2f} |"
        else:
            line += "- | - |"
        print(line + f" {t.size} |")


if __name__ == "__main__":
    main()

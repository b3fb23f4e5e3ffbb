"""Wall time of one simulated operator x one controller x the whole task.

Run: ``python benchmarks/bench_sim.py [--repeats 5] [--backends casadi_daqp ...]``. Reports the
median over repeats of ``simulate`` (noise generation included; metrics and figures excluded),
the simulated task time, and the cost per 2 ms control step, for each controller (the proposed
one with the closed-form law, and through the shield with each QP backend given), plus the time
scaled to a 60 s task (the budget: at most 1 s on a 2-core machine with the closed form).
"""

from __future__ import annotations

import argparse
import statistics
import time

from hcbf_qp.sim.controllers import Automation, Proposed, SimpleHSC
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.operator import SimulatedOperator
from hcbf_qp.sim.operator_params import operator_streams, sample_operators


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--backends", nargs="*", default=["casadi_daqp"],
                    help="QP backends for the proposed controller through the shield (default casadi_daqp)")
    args = ap.parse_args()
    op = sample_operators(1, 0)[0]
    seed = operator_streams(1, 0)[0][1]
    simulate(SimulatedOperator(op), Proposed(), seed=seed, t_max=2.0)  # warm-up (imports, caches)
    head = ("controller", "median wall [s]", "task [s]", "us/step", "per 60 s task [s]")
    print(f"{head[0]:22s} {head[1]:>16s} {head[2]:>9s} {head[3]:>8s} {head[4]:>18s}")
    runs = [("proposed", Proposed)]
    for b in args.backends:
        runs.append((f"proposed/{b}", lambda b=b: Proposed("circle", b)))
    runs += [("simple_hsc", SimpleHSC), ("automation", Automation)]
    for name, make in runs:
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            log = simulate(SimulatedOperator(op), make(), seed=seed)
            walls.append(time.perf_counter() - t0)
        w = statistics.median(walls)
        task = float(log.t[-1])
        per_step = w / len(log) * 1e6
        print(f"{name:22s} {w:16.3f} {task:9.2f} {per_step:8.1f} {per_step * 30000 / 1e6:18.3f}")


if __name__ == "__main__":
    main()

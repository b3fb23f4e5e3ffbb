"""Wall time of one simulated operator x one controller x the whole task.

Run: ``python benchmarks/bench_sim.py [--repeats 5] [--backends casadi_daqp ...]``. Reports the
median over repeats of ``simulate`` (noise generation included; metrics and figures excluded),
the simulated task time, and the cost per 2 ms control step, for each controller (the proposed
one with the closed-form law, and through the shield with each QP backend given), plus the time
scaled to a 60 s task (the budget: at most 1 s on a 2-core machine with the closed form). The
last column is the median CPU time of the process (``time.process_time``) scaled the same way: the
figure ``docs/make_speed_table.py`` puts in the README (the shared machine's load stretches the
wall clock, much less the CPU time).
``--rov`` adds the BlueROV2 Heavy's runs (``hcbf_qp.sim.vehicle_rov``: its proposed controller
through the high-order shield, and simple HSC) on its time-scaled task, with the cost per step as
a ratio to the single integrator's proposed closed-form run measured in the same run.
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
    ap.add_argument("--rov", action="store_true", help="also the ROV's runs (issue 16)")
    args = ap.parse_args()
    op = sample_operators(1, 0)[0]
    seed = operator_streams(1, 0)[0][1]
    simulate(SimulatedOperator(op), Proposed(), seed=seed, t_max=2.0)  # warm-up (imports, caches)
    head = ("controller", "median wall [s]", "task [s]", "us/step", "per 60 s task [s]", "CPU per 60 s [s]")
    print(f"{head[0]:22s} {head[1]:>16s} {head[2]:>9s} {head[3]:>8s} {head[4]:>18s} {head[5]:>17s}")
    runs = [("proposed", Proposed)]
    for b in args.backends:
        runs.append((f"proposed/{b}", lambda b=b: Proposed("circle", b)))
    runs += [("simple_hsc", SimpleHSC), ("automation", Automation)]
    if args.rov:
        from hcbf_qp.sim.vehicle import pilot_controller

        runs += [("rov proposed/" + b, lambda b=b: pilot_controller("rov", backend=b)) for b in args.backends]
        runs += [("rov simple_hsc", lambda: pilot_controller("rov", "simple_hsc"))]
    base = None
    for name, make in runs:
        walls, cpus = [], []
        for _ in range(args.repeats):
            rov = name.startswith("rov")
            c0 = time.process_time()
            t0 = time.perf_counter()  # the controller's construction is timed, as before issue 16
            ctrl = make()
            sc = {}
            if rov:
                from hcbf_qp.sim.vehicle_rov import rov_scenario

                sc = {"scenario": rov_scenario(), "plant": ctrl.plant}
            log = simulate(SimulatedOperator(op), ctrl, seed=seed, **sc)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        w = statistics.median(walls)
        task = float(log.t[-1])
        per_step = w / len(log) * 1e6
        base = per_step if base is None else base
        ratio = f"  ({per_step / base:.1f}x proposed's step)" if rov else ""
        cpu60 = statistics.median(cpus) / len(log) * 30000
        print(f"{name:22s} {w:16.3f} {task:9.2f} {per_step:8.1f} {per_step * 30000 / 1e6:18.3f} "
              f"{cpu60:17.3f}{ratio}")


if __name__ == "__main__":
    main()

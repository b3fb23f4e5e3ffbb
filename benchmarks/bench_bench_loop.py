"""The bench's 2 ms control loop: its period with the window open, against a bare timer loop.

Run: ``python benchmarks/bench_bench_loop.py [--seconds 10] [--repeats 3]``. Headless (SDL's
dummy video driver, software renderer): the scripted operator drives a virtual joystick, the
proposed controller runs, the window draws at 60 Hz. Each repeat runs, back to back,

* the **baseline**: a loop with the same scheduler (:func:`hcbf_qp.experiment.bench.wait_until`)
  and no work, on the main thread; it measures what the machine's timer and scheduler give;
* the **bench**: :func:`hcbf_qp.experiment.bench.run_trial`, the control loop on its own thread
  (SDL read, the shared control step, the HSC torque, the modelled device) and the window.

Printed: median, 99th percentile and worst period (ms), late steps (> 3 ms), per run, and the
bench's p99 as a ratio to the baseline's of the same repeat; the bench's CPU use in real time
(both threads, as a share of one core); and the CPU cost of one control step without waiting or
drawing (``realtime=False``, no window): what the loop costs, whatever else the machine runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

from hcbf_qp.experiment.bench import BenchConfig, ScriptedDriver, run_trial, wait_until
from hcbf_qp.experiment.devices import JoystickInput, init_sdl
from hcbf_qp.experiment.protocol import Protocol, parse_condition, plan_session
from hcbf_qp.experiment.trial import timing_summary
from hcbf_qp.experiment.window import BenchWindow
from hcbf_qp.sim.operator import SimulatedOperator
from hcbf_qp.sim.scenario import default_scenario


def baseline(seconds: float, dt: float = 0.002) -> np.ndarray:
    n = round(seconds / dt)
    clock = time.perf_counter
    t_next = clock()
    last = t_next
    per = []
    for k in range(n + 1):
        wait_until(t_next)
        now = clock()
        if k:
            per.append(now - last)
        last = now
        t_next += dt
    return np.array(per)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each run (s)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    s = init_sdl(headless=True)
    proto = Protocol((parse_condition("proposed"),), trials=1, practice=0, t_max=args.seconds)
    cfg = BenchConfig(out=Path("."), participant="BENCH", protocol=proto, input="scripted", headless=True)
    drv = ScriptedDriver(lambda: SimulatedOperator(cfg.operator), cfg.joystick, cfg.mapping)
    inp = JoystickInput(cfg.mapping, cfg.joystick, drv.index)
    win = BenchWindow(default_scenario())
    _, plan = plan_session(proto, 0)
    run_trial(
        plan[0],
        BenchConfig(
            **{
                **vars(cfg),
                "realtime": False,
                "protocol": Protocol(proto.conditions, trials=1, practice=0, t_max=1.0),
            }
        ),
        inp,
        win,
        drv,
    )  # warm-up
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    print(
        f"{'run':10s} {'median ms':>10s} {'p99 ms':>8s} {'worst ms':>9s} {'late %':>7s} "
        f"{'p99 / baseline':>15s}"
    )
    ratios = []
    cpu_share: list[float] = []
    for r in range(args.repeats):
        b = timing_summary(baseline(args.seconds), 0.002)
        c0, w0 = time.process_time(), time.perf_counter()
        rec = run_trial(plan[0], cfg, inp, win, drv)
        cpu_share.append((time.process_time() - c0) / (time.perf_counter() - w0))
        t = rec.meta["timing"]
        b_late = 100.0 * b["late"] / b["steps"]
        ratios.append(t["p99_ms"] / b["p99_ms"])
        print(f"base {r:<5d} {b['median_ms']:10.3f} {b['p99_ms']:8.3f} {b['worst_ms']:9.3f} {b_late:7.2f}")
        late = 100.0 * t["late"] / t["steps"]
        print(
            f"bench {r:<4d} {t['median_ms']:10.3f} {t['p99_ms']:8.3f} {t['worst_ms']:9.3f} {late:7.2f} "
            f"{ratios[-1]:15.2f}"
        )
    print(
        f"p99 ratio bench / baseline: median {statistics.median(ratios):.2f} "
        f"(min {min(ratios):.2f}, max {max(ratios):.2f})"
    )
    fast = BenchConfig(**{**vars(cfg), "realtime": False})
    print(
        f"CPU in real time (control loop + drawing, both threads): {100 * min(cpu_share):.0f}-"
        f"{100 * max(cpu_share):.0f} % of one core"
    )
    t0 = time.perf_counter()
    c0 = time.process_time()
    rec = run_trial(plan[0], fast, inp, None, drv)
    cpu = time.process_time() - c0
    wall = time.perf_counter() - t0
    n = len(rec.log)
    print(
        f"one control step without waiting or drawing: {1e6 * cpu / n:.0f} us of CPU, "
        f"{1e6 * wall / n:.0f} us wall ({n} steps in {wall:.2f} s)"
    )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    win.close()
    inp.close()
    drv.close()
    s.SDL_Quit()


if __name__ == "__main__":
    main()

"""A long closed-loop run of the shield: one simulated hour at 1 kHz, random operator, changing region.

    python benchmarks/long_run.py                       # 60 simulated minutes at 1 kHz (~1 min wall)
    python benchmarks/long_run.py --minutes 5 --backend casadi_daqp

The vehicle (f = 0, g = I) is driven by a random F-AC input (Ornstein-Uhlenbeck, |u| ~ 1 m/s), the
region centre by a random joystick (OU, ~0.5 m/s), the gripper command jumps every 0.5-4 s among
radii 0..1 m, and beta follows it through the paper's low-pass filter (eps = 0.05 s) with the
derived contraction limit (v_max = 2 m/s). Every step goes through ``Shield.step`` with the chosen
backend (default the fastest for the paper's one-row problem, the closed form).

Printed per simulated minute: steps, NaN or non-finite outputs (must be 0), solver statuses other
than OPTIMAL, the deepest excursion beyond the boundary for a vehicle that was inside while
beta >= 1 cm (the stated margin is 0.1 mm at 2 ms; at 1 ms it is smaller), the deepest at any beta
(bounded by one step of travel), the resident memory (and with ``--trace`` the traced Python heap).
A flat memory column and no growth of the excursions over the hour are the point.
"""

from __future__ import annotations

import argparse
import math
import resource
import time
import tracemalloc

import numpy as np

from hcbf_qp import paper
from hcbf_qp.qp import Status
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield


def rss_mb() -> float:
    """Current resident set size (MB) from /proc, falling back to the peak from getrusage."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * resource.getpagesize() / 2**20
    except OSError:  # pragma: no cover - not Linux
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(minutes: float, rate: float, backend: str, seed: int, report, trace: bool = False) -> dict:
    """The closed loop; ``report(row)`` is called once per simulated minute.

    ``trace`` also records the traced Python heap (tracemalloc; slows the loop several times).
    """
    dt = 1.0 / rate
    rng = np.random.default_rng(seed)
    law = circle().law(K=1.0, C=1.0, alpha_max=1.0)
    shield = Shield(law, backend=backend)
    x_a = [0.0, 0.0]
    x_h = [0.3, 0.0]
    beta = 0.8
    alpha_cmd = 0.8
    uc = [0.0, 0.0]
    vh = [0.0, 0.0]
    next_switch = 1.0
    theta_ou = 1.0  # 1/s, OU mean reversion
    sig_c, sig_h = 1.0, 0.5
    a_ou = math.exp(-theta_ou * dt)
    b_c = sig_c * math.sqrt(1 - a_ou * a_ou)
    b_h = sig_h * math.sqrt(1 - a_ou * a_ou)
    steps_per_min = round(60.0 * rate)
    total = round(minutes * steps_per_min)
    chunk = 1000
    noise = rng.standard_normal((chunk, 4)).tolist()
    rows = []
    window = dict(nan=0, not_optimal=0, worst_wide=-math.inf, worst_any=-math.inf, steps=0)
    if trace:
        tracemalloc.start()
    t_wall = time.perf_counter()
    t = 0.0
    for k in range(total):
        j = k % chunk
        if j == 0 and k:
            noise = rng.standard_normal((chunk, 4)).tolist()
        n0, n1, n2, n3 = noise[j]
        uc = [a_ou * uc[0] + b_c * n0, a_ou * uc[1] + b_c * n1]
        vh = [a_ou * vh[0] + b_h * n2, a_ou * vh[1] + b_h * n3]
        if t >= next_switch:
            alpha_cmd = float(rng.choice([0.0, 0.02, 0.1, 0.4, 0.8, 1.0]))
            next_switch = t + float(rng.uniform(0.5, 4.0))
        bdot = paper.limited_beta_rate(alpha_cmd, beta, 0.05, x_a, x_h, vh, v_max=2.0)
        sol = shield.step(x_a, uc, {"x_h": x_h, "alpha": beta}, {"x_h": vh, "alpha": bdot})
        ub = sol.u_b.tolist()
        if not (math.isfinite(ub[0]) and math.isfinite(ub[1])):
            window["nan"] += 1
        if sol.status is not Status.OPTIMAL:
            window["not_optimal"] += 1
        ex, ey = x_h[0] - x_a[0], x_h[1] - x_a[1]
        inside = ex * ex + ey * ey < beta * beta
        x_a = [x_a[0] + dt * (uc[0] + ub[0]), x_a[1] + dt * (uc[1] + ub[1])]
        x_h = [x_h[0] + dt * vh[0], x_h[1] + dt * vh[1]]
        beta = min(1.0, max(0.0, beta + dt * bdot))
        t += dt
        if inside and beta > 0.0:
            exc = math.hypot(x_h[0] - x_a[0], x_h[1] - x_a[1]) - beta
            if exc > window["worst_any"]:
                window["worst_any"] = exc
            if beta >= 0.01 and exc > window["worst_wide"]:
                window["worst_wide"] = exc
        window["steps"] += 1
        if (k + 1) % steps_per_min == 0 or k + 1 == total:
            cur = tracemalloc.get_traced_memory()[0] if trace else 0
            row = dict(minute=(k + 1) / steps_per_min, **window, rss_mb=rss_mb(), heap_mb=cur / 2**20,
                       wall_s=time.perf_counter() - t_wall, x_a=list(x_a))
            rows.append(row)
            report(row)
            window = dict(nan=0, not_optimal=0, worst_wide=-math.inf, worst_any=-math.inf, steps=0)
    if trace:
        tracemalloc.stop()
    return {"rows": rows, "wall_s": time.perf_counter() - t_wall, "steps": total}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate (Hz), default 1 kHz")
    ap.add_argument("--backend", default="closed_form")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trace", action="store_true", help="also trace the Python heap (slow)")
    args = ap.parse_args()
    print(f"{args.minutes:g} simulated minutes at {args.rate:g} Hz, backend {args.backend}, seed {args.seed}")
    print("| minute | steps | NaN | not OPTIMAL | deepest exit, beta >= 1 cm (m) | deepest exit (m) "
          "| RSS (MB) | heap (MB) |")
    print("|---|---|---|---|---|---|---|---|")

    def report(r: dict) -> None:
        print(f"| {r['minute']:.0f} | {r['steps']} | {r['nan']} | {r['not_optimal']} | "
              f"{max(r['worst_wide'], 0.0):.2e} | {max(r['worst_any'], 0.0):.2e} | "
              f"{r['rss_mb']:.1f} | {r['heap_mb']:.2f} |", flush=True)

    c0 = time.process_time()
    out = run(args.minutes, args.rate, args.backend, args.seed, report, trace=args.trace)
    cpu = time.process_time() - c0
    rows = out["rows"]
    print(f"\n{out['steps']:,} steps in {out['wall_s']:.1f} s wall "
          f"({out['wall_s'] / out['steps'] * 1e6:.1f} us per step, loop included); CPU {cpu:.1f} s "
          f"({cpu / out['steps'] * 1e6:.1f} us per step)")
    print(f"NaN: {sum(r['nan'] for r in rows)}; not OPTIMAL: {sum(r['not_optimal'] for r in rows)}")
    print(f"deepest exit with beta >= 1 cm: {max(r['worst_wide'] for r in rows):.2e} m; "
          f"RSS first/last minute: {rows[0]['rss_mb']:.1f} / {rows[-1]['rss_mb']:.1f} MB; "
          f"heap first/last: {rows[0]['heap_mb']:.2f} / {rows[-1]['heap_mb']:.2f} MB")


if __name__ == "__main__":
    main()

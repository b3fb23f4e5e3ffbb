"""Per-step cost of the high-order rows, as a ratio to the first-order row measured in the same run.

    python benchmarks/bench_hocbf.py            # 5 repeats of 20,000 calls each
    python benchmarks/bench_hocbf.py --quick

Rows (the shield's per-step path, ``row_values``): a ZeroingBarrier on a moving disc on the
single integrator (the baseline), the HighOrderBarrier of the same disc at order 1, and the
order-2 HighOrderBarrier of the paper's region on the BlueROV2 model (``examples.rov``,
zeroing form), plus a whole ROV shield step. Figures: median time per call over the repeats,
the run-to-run spread (min-max of the repeats' medians, as a percentage of the median), and
the ratio to the baseline.
"""

from __future__ import annotations

import argparse
import platform
import time

import casadi as ca
import numpy as np

from hcbf_qp import dynamics
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.examples import rov
from hcbf_qp.hocbf import HighOrderBarrier


def _time(fn, n: int, repeats: int) -> tuple[float, float]:
    meds = []
    for _ in range(repeats):
        fn()
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        meds.append((time.perf_counter() - t0) / n)
    med = float(np.median(meds))
    return med, (max(meds) - min(meds)) / med


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 repeats of 2,000 calls")
    args = ap.parse_args()
    n, rep = (2000, 2) if args.quick else (20000, 5)
    si = dynamics.single_integrator(2)
    disc = SymbolicBarrier(lambda x, c, r: r**2 - ca.sumsqr(x - c), si, {"c": 2, "r": 1}, name="disc")
    z, h1 = ZeroingBarrier(disc, 2.0), HighOrderBarrier(disc, 2.0)
    x, uc = [0.3, -0.2], [0.4, 0.1]
    p, r = {"c": [0.0, 0.1], "r": 1.0}, {"c": [0.2, -0.1], "r": -0.05}
    _, _, hb, shield = rov.build("zeroing")
    o = rov.region_at("pilot", 1.0)
    xr, ucr = [0.1, 0.0, 0.2, 0.0], [100.0, 50.0]
    pr = {"x_h": o["x_h"], "x_h_dot": o["x_h_dot"], "alpha": o["alpha"], "alpha_dot": o["alpha_dot"]}
    rr = {"x_h_dot": o["x_h_ddot"], "alpha_dot": o["alpha_ddot"]}
    cases = [
        ("ZeroingBarrier.row_values (baseline)", lambda: z.row_values(x, uc, p, r)),
        ("HighOrderBarrier order 1 .row_values", lambda: h1.row_values(x, uc, p, r)),
        ("HighOrderBarrier order 2, ROV region", lambda: hb.row_values(xr, ucr, pr, rr)),
        ("ROV shield step (row + QP + check)", lambda: shield.step(xr, ucr, pr, rr)),
    ]
    print(f"python {platform.python_version()}, {platform.machine()}, {n} calls x {rep} repeats")
    base = None
    for name, fn in cases:
        t, spread = _time(fn, n, rep)
        base = t if base is None else base
        print(f"  {name:40s} {t * 1e6:8.2f} us  spread {spread * 100:5.1f} %  ratio {t / base:5.2f}")


if __name__ == "__main__":
    main()

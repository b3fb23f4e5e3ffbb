"""Per-step cost of the symbolic layer against another checkout (issue 15's split and renames).

    python benchmarks/bench_split.py --baseline /path/to/other/checkout [--rounds 5] [--n 20000]

Runs the same four loops in alternating subprocesses, this tree and the baseline (A B A B ...),
each importing its own ``hcbf_qp``: ``paper.proposed_law`` (the reference law), ``RegionLaw.step``
and ``RegionLaw.row_values`` on the circle, ``ZeroingBarrier.row_values`` on a disc, and a
closed-form ``Shield.step`` of the circle with its ``Solution`` read through the names both trees
have (``u_b``, ``status``). Prints the median per call of each loop per round, the median over
rounds for each tree and their ratio (this tree / baseline) with the range of the per-round
ratios: the shared 2-core machine varies by 30 % and more, so only a ratio measured in the same
run means anything.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import casadi as ca
import numpy as np
from hcbf_qp import dynamics, paper
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield

N = int(sys.argv[1])
law = circle().law(K=1.0, C=1.0, alpha_max=2.0)
sh = Shield(law, backend="closed_form")
zb = ZeroingBarrier(SymbolicBarrier(lambda x, c: 1.0 - ca.sumsqr(x - c), dynamics.single_integrator(2),
                                    {"c": 2}, name="disc"), 2.0)
rng = np.random.default_rng(0)
xs = (rng.normal(size=(256, 2)) * 0.8).tolist()
uc = [1.0, 0.5]
p = {"x_h": [0.0, 0.0], "alpha": 1.0}
r = {"x_h": [0.1, 0.0], "alpha": -0.05}


def timed(fn):
    clock = time.perf_counter_ns
    out = []
    for k in range(N):
        x = xs[k & 255]
        t0 = clock()
        fn(x)
        out.append(clock() - t0)
    return float(np.median(out)) * 1e-3


res = {
    "proposed_law": timed(lambda x: paper.proposed_law(
        x_a=x, x_h=[0.0, 0.0], alpha=1.0, alpha_dot=-0.05, xh_dot=[0.1, 0.0], u_c=uc, K=1.0, C=1.0,
        alpha_max=2.0)),
    "RegionLaw.step": timed(lambda x: law.step(x_a=x, x_h=[0.0, 0.0], alpha=1.0, alpha_dot=-0.05,
                                               xh_dot=[0.1, 0.0], u_c=uc)),
    "RegionLaw.row_values": timed(lambda x: law.row_values(x, uc, p, r)),
    "ZeroingBarrier.row_values": timed(
        lambda x: zb.row_values(x, uc, {"c": [0.0, 0.0]}, {"c": [0.1, 0.0]})),
    "Shield.step (closed form)": timed(lambda x: (lambda s: (s.u_b, s.status))(sh.step(x, uc, p, r))),
}
print(json.dumps(res))
"""


def _run(tree: Path, n: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", CHILD, str(n)], env=env, cwd=str(tree), check=True,
                         capture_output=True, text=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def main() -> None:
    """Parse the arguments, run the rounds, print the table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", required=True, type=Path, help="another checkout of hcbf-qp (e.g. main)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--n", type=int, default=20000, help="calls per loop and round")
    a = ap.parse_args()
    rounds: list[tuple[dict[str, float], dict[str, float]]] = []
    for k in range(a.rounds):
        mine = _run(HERE, a.n)
        base = _run(a.baseline.resolve(), a.n)
        rounds.append((mine, base))
        print(f"round {k + 1}: " + ", ".join(f"{key} {mine[key]:.2f}/{base[key]:.2f} us" for key in mine))
    print(f"\n| loop ({a.rounds} rounds x {a.n} calls) | this tree (us) | baseline (us) | ratio "
          "| per-round ratios |")
    print("|---|---|---|---|---|")
    for key in rounds[0][0]:
        m = statistics.median(r[0][key] for r in rounds)
        b = statistics.median(r[1][key] for r in rounds)
        rs = [r[0][key] / r[1][key] for r in rounds]
        print(f"| {key} | {m:.2f} | {b:.2f} | {m / b:.2f} | {min(rs):.2f}-{max(rs):.2f} |")


if __name__ == "__main__":
    main()

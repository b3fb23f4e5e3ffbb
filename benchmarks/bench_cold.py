"""Cold start: ``import hcbf_qp``, build a shield, take its first step, in fresh interpreters.

    python benchmarks/bench_cold.py              # 7 fresh processes per case (~30 s)
    python benchmarks/bench_cold.py --readme     # also rewrites the README's cold-start rows

Each case runs in a new ``python -c`` process (nothing cached in memory; the OS file cache is
warm after the first run, as on a developer's machine) and reports, from inside it, the CPU
time (``time.process_time``: the shared machine's load inflates the wall clock, not this)
of ``import hcbf_qp`` plus the imports the case needs, of building the row source and the
:class:`~hcbf_qp.shield.Shield`, and of the first ``step``. The baseline is the closed-form
shield of the paper's circle in the same run. Median over processes, with the min-max spread.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from hcbf_qp import atomic

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- bench_cold:start -->", "<!-- bench_cold:end -->"

CIRCLE = """
import time, json
t0 = time.process_time()
import hcbf_qp
from hcbf_qp import region, shield
t1 = time.process_time()
law = region.circle().law(K=1.0, C=1.0, alpha_max=4.0)
sh = shield.Shield(law, backend={backend!r}{limits})
t2 = time.process_time()
s = sh.step([0.0, 0.0], [-1.0, 0.0], {{"x_h": [1.0, 0.0], "alpha": 2.0}}, {{"x_h": [0.0, 0.0], "alpha": 0.0}})
t3 = time.process_time()
assert s.status.name == "OPTIMAL"
print(json.dumps([t1 - t0, t2 - t1, t3 - t2]))
"""

SIM = """
import time, json
t0 = time.process_time()
import hcbf_qp.sim
t1 = time.process_time()
print(json.dumps([t1 - t0, 0.0, 0.0]))
"""

BOX = ", input_limits=([-1, -1], [1, 1])"
CASES = {
    "circle, closed form": CIRCLE.format(backend="closed_form", limits=""),
    "circle, casadi_daqp (fused), box limits": CIRCLE.format(backend="casadi_daqp", limits=BOX),
    "circle, daqp_native, box limits": CIRCLE.format(backend="daqp_native", limits=BOX),
    "circle, osqp_native, box limits": CIRCLE.format(backend="osqp_native", limits=BOX),
    "import hcbf_qp.sim (no shield)": SIM,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="fresh processes per case")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's rows between the markers")
    args = ap.parse_args()
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="0")
    res: dict[str, list[list[float]]] = {k: [] for k in CASES}
    for _ in range(args.runs):  # interleaved
        for name, code in CASES.items():
            cmd = [sys.executable, "-c", code]
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            res[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    base = np.array([sum(r) for r in res["circle, closed form"]])
    lines = [
        "| cold start (fresh process) | import | build | first step | total: median (min-max) "
        "| ratio to closed form |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in res.items():
        a = np.array(rows)
        tot = a.sum(axis=1)
        q = tot / base
        lines.append(
            f"| {name} | {np.median(a[:, 0]) * 1e3:.0f} ms | {np.median(a[:, 1]) * 1e3:.0f} ms | "
            f"{np.median(a[:, 2]) * 1e3:.1f} ms | {np.median(tot) * 1e3:.0f} ms "
            f"({tot.min() * 1e3:.0f}-{tot.max() * 1e3:.0f}) | {np.median(q):.2f} |"
        )
    head = (f"`python benchmarks/bench_cold.py`: {args.runs} fresh processes per case, interleaved; "
            f"CPU time inside each process (load average {os.getloadavg()[0]:.1f} at the end).")
    table = head + "\n\n" + "\n".join(lines) + "\n"
    print(table)
    title = "# Cold start (written by `benchmarks/bench_cold.py`)\n\n"
    atomic.write_text(ROOT / "docs" / "speed-cold.md", title + table)
    if args.readme:
        readme = ROOT / "README.md"
        text = readme.read_text()
        a_, b_ = text.index(START), text.index(END)
        atomic.write_text(readme, text[: a_ + len(START)] + "\n" + table + text[b_:])


if __name__ == "__main__":
    main()

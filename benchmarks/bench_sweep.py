"""Sweep throughput: points per second in one process, on a LocalCluster of 1 and of 2 workers,
and an estimate for a 1,000-point sweep of 32-operator cohorts on a 64-core cluster.

Run: ``python benchmarks/bench_sweep.py [--points 4] [--operators 2] [--repeats 2] [--json OUT]``.

Each point is a cohort of ``--operators`` simulated operators on the full pilot task under the
proposed method and simple HSC (2 runs per operator). Throughput is points over the wall time
of :func:`hcbf_qp.sweep.run_sweep` into a fresh folder, cluster start-up included (reported
separately too); the in-process run (``scheduler="inline"``, no Dask) is the baseline measured
in the same invocation, so the ratio is what Dask adds or gains on this machine. The estimate
takes the median cost of one simulated run (one operator x one condition, from the point
records' own timings in the in-process run; its CPU time, which the other load on a shared
machine inflates far less than its wall time), times 32 operators x 2 conditions per point x
1,000 points, over 64 cores: perfect scaling, one single-threaded worker per core, scheduler
overhead (a few ms per task) and start-up ignored. It is an estimate, not a measurement.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from hcbf_qp.sweep import SweepSpec, run_sweep


def _spec(points: int, operators: int) -> SweepSpec:
    return SweepSpec.from_dict(
        {
            "name": "bench",
            "operators": operators,
            "conditions": ["proposed", "simple_hsc"],
            "seeds": list(range(points)),
        }
    )


def _cluster_startup(workers: int) -> float:
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        ) as cl,
        Client(cl) as c,
    ):
        c.wait_for_workers(workers)
        dt = time.perf_counter() - t0
    return dt


def measure(points: int = 4, operators: int = 2, repeats: int = 2) -> dict:
    import os

    spec = _spec(points, operators)
    load0 = os.getloadavg()[0]
    out: dict = {"points": points, "operators": operators, "conditions": 2, "repeats": repeats, "modes": {}}
    run_costs: list[float] = []
    run_cpu: list[float] = []
    for mode, kw in (
        ("inline", {"scheduler": "inline"}),
        ("local_1", {"workers": 1}),
        ("local_2", {"workers": 2}),
    ):
        walls = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                res = run_sweep(spec, Path(tmp) / "o", progress=False, **kw)
                walls.append(time.perf_counter() - t0)
                assert res.complete and not res.errors, res.summary()
                if mode == "inline":
                    for key in res.computed:
                        rec = json.loads((Path(tmp) / "o" / "points" / f"{key}.json").read_text())
                        run_costs.append(rec["elapsed"] / (operators * 2))
                        run_cpu.append(rec["cpu"] / (operators * 2))
        out["modes"][mode] = {
            "wall_s": walls,
            "points_per_s": [points / w for w in walls],
            "median_points_per_s": points / statistics.median(walls),
        }
        print(
            f"{mode:8s} wall {', '.join(f'{w:.2f}' for w in walls)} s -> "
            f"{out['modes'][mode]['median_points_per_s']:.3f} points/s",
            file=sys.stderr,
        )
    out["load_average"] = [load0, os.getloadavg()[0]]
    out["cpus"] = os.cpu_count()
    out["startup_s"] = {f"local_{n}": _cluster_startup(n) for n in (1, 2)}
    base = out["modes"]["inline"]["median_points_per_s"]
    for m in out["modes"].values():
        m["ratio_to_inline"] = m["median_points_per_s"] / base
    run_cost = statistics.median(run_costs)
    cpu_cost = statistics.median(run_cpu)
    out["run_cpu_s"] = cpu_cost
    per_point = cpu_cost * 32 * 2
    total = 1000 * per_point / 64
    out["run_cost_s"] = run_cost
    out["run_cost_spread_s"] = [min(run_costs), max(run_costs)]
    out["estimate"] = {
        "points": 1000,
        "operators": 32,
        "cores": 64,
        "per_point_s": per_point,
        "total_s": total,
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=4)
    ap.add_argument("--operators", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None, metavar="OUT", help="write the figures as JSON")
    args = ap.parse_args()
    r = measure(args.points, args.operators, args.repeats)
    for mode, m in r["modes"].items():
        print(
            f"{mode:8s} {m['median_points_per_s']:.3f} points/s (x{m['ratio_to_inline']:.2f} of in-process; "
            f"runs {', '.join(f'{v:.3f}' for v in m['points_per_s'])})"
        )
    print(
        f"LocalCluster start-up: 1 worker {r['startup_s']['local_1']:.1f} s, "
        f"2 workers {r['startup_s']['local_2']:.1f} s"
    )
    e = r["estimate"]
    print(
        f"one simulated run (operator x condition, full task): median {r['run_cost_s']:.2f} s "
        f"(range {r['run_cost_spread_s'][0]:.2f}-{r['run_cost_spread_s'][1]:.2f} s), "
        f"CPU {r['run_cpu_s']:.2f} s"
    )
    print(
        f"estimate: {e['points']} points x {e['operators']} operators x 2 conditions on {e['cores']} cores "
        f"= {e['per_point_s']:.0f} s per point x {e['points']} / {e['cores']} = {e['total_s'] / 60:.0f} min"
    )
    if args.json:
        from hcbf_qp import atomic

        atomic.write_json(args.json, r)


if __name__ == "__main__":
    main()

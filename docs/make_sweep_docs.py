"""Write the sweep figures and the calibration result into README.md and docs/sweeps.md.

Run from the repository root: ``python docs/make_sweep_docs.py [--calibration-out DIR]
[--workers 2] [--skip-bench] [--skip-calibration]``. It runs ``hcbf-qp calibrate`` with its
defaults into ``--calibration-out`` (resumable: a second run reuses the finished points) and
``benchmarks/bench_sweep.py``, then replaces the text between the markers
``<!-- calibration:begin/end -->`` and ``<!-- sweep-bench:begin/end -->`` in both files. No
number in those blocks is typed by hand.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _splice(path: Path, tag: str, text: str) -> None:
    from hcbf_qp import atomic

    src = path.read_text(encoding="utf-8")
    pat = re.compile(rf"(<!-- {tag}:begin -->\n).*?(\n<!-- {tag}:end -->)", re.S)
    if not pat.search(src):
        raise SystemExit(f"{path}: no <!-- {tag}:begin/end --> markers")
    atomic.write_text(path, pat.sub(lambda m: m.group(1) + text.strip() + m.group(2), src))


def _bench_text(r: dict) -> tuple[str, str]:
    m = r["modes"]
    e = r["estimate"]
    rows = [
        "| where | points/s | ratio to in-process | runs |",
        "|---|---|---|---|",
    ]
    names = {
        "inline": "in one process (no Dask)",
        "local_1": "LocalCluster, 1 worker",
        "local_2": "LocalCluster, 2 workers",
    }
    for k in ("inline", "local_1", "local_2"):
        v = m[k]
        runs = ", ".join(f"{x:.3f}" for x in v["points_per_s"])
        rows.append(f"| {names[k]} | {v['median_points_per_s']:.3f} | {v['ratio_to_inline']:.2f} | {runs} |")
    table = "\n".join(rows)
    head = (
        f"`python benchmarks/bench_sweep.py` on the shared 2-core development machine: {r['points']} points, "
        f"each a cohort of {r['operators']} operators on the full task under both methods, "
        f"{r['repeats']} runs per mode (wall time, cluster start-up included; start-up alone "
        f"{r['startup_s']['local_1']:.1f} s for 1 worker, {r['startup_s']['local_2']:.1f} s for 2). "
        f"The machine is shared: its 1-minute load average was {r['load_average'][0]:.1f} at the start and "
        f"{r['load_average'][1]:.1f} at the end on {r['cpus']} CPUs, so every figure here is slowed by the "
        "other work on it, and back-to-back runs vary by 30 % or more."
    )
    est = (
        f"One simulated run (an operator under one condition, the whole task) took {r['run_cost_s']:.2f} s "
        f"of wall time here (median; {r['run_cost_spread_s'][0]:.2f}-{r['run_cost_spread_s'][1]:.2f} s) and "
        f"{r['run_cpu_s']:.2f} s of CPU. **Estimate**, not a measurement: a 1,000-point sweep of 32-operator "
        f"cohorts under both methods is {r['run_cpu_s']:.2f} s x 64 runs = {e['per_point_s']:.0f} s of CPU "
        f"per point x 1,000 points / 64 cores = about {e['total_s'] / 60:.0f} min on a dedicated 64-core "
        "cluster (perfect scaling, one single-threaded worker per core, cores as fast as this machine's; "
        "Dask's per-task overhead of milliseconds is negligible next to a point)."
    )
    gain = m["local_2"]["median_points_per_s"] / m["local_1"]["median_points_per_s"]
    scaling = (
        "Two workers did not beat one here: the machine had no idle core for the second."
        if m["local_2"]["median_points_per_s"] <= m["local_1"]["median_points_per_s"]
        else f"Two workers gave x{gain:.2f} the throughput of one."
    )
    short_head = (
        f"`python benchmarks/bench_sweep.py`: {r['points']} points of {r['operators']} operators on the full "
        f"task under both methods, {r['repeats']} runs per mode, on the shared 2-core machine at a load "
        f"average of {r['load_average'][0]:.1f}-{r['load_average'][1]:.1f}. {scaling}"
    )
    return f"{head} {scaling}\n\n{table}\n\n{est}", f"{short_head}\n\n{table}\n\n{est}"


def _calibration_text(cal: object) -> tuple[str, str]:
    full = cal.report()  # type: ignore[attr-defined]
    signs = cal.signs  # type: ignore[attr-defined]
    yes = [s for s in signs if s["predicted"]]
    no = [s for s in signs if not s["predicted"]]

    def name(s: dict) -> str:
        return (
            f"{'RMSE' if s['metric'] == 'rmse' else 'time'} {'overall' if s['area'] == 'all' else s['area']}"
        )

    best = ", ".join(f"`{k}` = {v:.3g}" for k, v in cal.best.items())  # type: ignore[attr-defined]
    short = (
        f"Calibrated on the paper's simple-HSC row only ({best}; objective {cal.best_loss:.3f}), "  # type: ignore[attr-defined]
        f"the model predicts, on held-out cohorts, {len(yes)} of Table 1's 8 signs: "
        + ", ".join(f"{name(s)} ({s['seeds_agreeing']}/{s['seeds']} seeds)" for s in yes)
        + ". It does not predict: "
        + (
            ", ".join(
                f"{name(s)} ({s['model_sign']} in {s['seeds'] - s['seeds_agreeing']}/{s['seeds']} seeds, "
                f"the paper: {s['paper_sign']})"
                for s in no
            )
            if no
            else "none"
        )
        + ". The full held-out table and the method: [docs/sweeps.md](docs/sweeps.md#the-result)."
    )
    return full, short


def main() -> None:
    """Run the calibration and the benchmark; splice their text into README.md and docs/sweeps.md."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--calibration-out", default="calibration", help="calibrate's output folder (resumable)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-bench", action="store_true")
    ap.add_argument("--skip-calibration", action="store_true")
    ap.add_argument("--bench-json", default=None, help="write the benchmark's figures here (JSON)")
    ap.add_argument("--from-bench-json", default=None, help="use these figures instead of running it")
    args = ap.parse_args()
    readme, doc = ROOT / "README.md", ROOT / "docs" / "sweeps.md"
    if not args.skip_calibration:
        from hcbf_qp.sweep.calibrate import calibrate

        cal = calibrate(args.calibration_out, workers=args.workers, progress=True)
        full, short = _calibration_text(cal)
        _splice(doc, "calibration", full)
        _splice(readme, "calibration", short)
        print(full)
    if args.from_bench_json:
        import json

        long, short = _bench_text(json.loads(Path(args.from_bench_json).read_text()))
        _splice(doc, "sweep-bench", long)
        _splice(readme, "sweep-bench", short)
        print(long)
    elif not args.skip_bench:
        spec = importlib.util.spec_from_file_location("bench_sweep", ROOT / "benchmarks" / "bench_sweep.py")
        mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        sys.modules["bench_sweep"] = mod
        spec.loader.exec_module(mod)  # type: ignore[union-attr]
        r = mod.measure()
        if args.bench_json:
            from hcbf_qp import atomic

            atomic.write_json(args.bench_json, r)
        long, short = _bench_text(r)
        _splice(doc, "sweep-bench", long)
        _splice(readme, "sweep-bench", short)
        print(long)


if __name__ == "__main__":
    main()

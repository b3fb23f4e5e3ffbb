"""Speed of the reference law (hcbf_qp.paper): scalar per call, batched states per second.

    python benchmarks/bench_paper.py            # full run (~20 s)
    python benchmarks/bench_paper.py --quick

Per-call times are perf_counter_ns around single calls (the timer's own cost is reported and
included); states vary from call to call (inside, outside, active, inactive), taken from a
pre-generated pool, with the inputs as numpy float64 arrays (the common control-loop case) and
as lists of floats. The batched law runs on one core (numpy, no threads).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from hcbf_qp import paper


def _cases(rng: np.random.Generator, n: int) -> list[dict]:
    out = []
    for _ in range(n):
        alpha = float(rng.uniform(0.2, 1.0))
        x_h = rng.normal(size=2)
        x_a = x_h + rng.normal(size=2) * alpha * rng.choice([0.5, 1.5])
        out.append(dict(x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=float(rng.normal()),
                        xh_dot=rng.normal(size=2), u_c=rng.normal(size=2), K=1.0, C=1.0, alpha_max=1.0))
    return out


def _noop(*, x_a, x_h, alpha, alpha_dot, xh_dot, u_c, K, C, alpha_max):
    return None


def _per_call(cases: list[dict], repeats: int, law=paper.proposed_law) -> np.ndarray:
    """Nanoseconds per call: a perf_counter_ns pair around each single call."""
    clock = time.perf_counter_ns
    args = [tuple(c[k] for k in ("x_a", "x_h", "alpha", "alpha_dot", "xh_dot", "u_c", "K", "C", "alpha_max"))
            for c in cases]
    ts: list[int] = []
    append = ts.append
    for _ in range(repeats):
        for xa, xh, al, ad, xhd, uc, K, C, am in args:
            t0 = clock()
            law(x_a=xa, x_h=xh, alpha=al, alpha_dot=ad, xh_dot=xhd, u_c=uc, K=K, C=C, alpha_max=am)
            append(clock() - t0)
    return np.array(ts)


def _timer_overhead(n: int) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    reps = 20 if args.quick else 200
    cases = _cases(rng, 1000)
    as_lists = [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in c.items()} for c in cases]
    _per_call(cases, 2)  # warm up
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"timer overhead: {_timer_overhead(100_000):.0f} ns")
    harness = _per_call(cases, reps, law=_noop) / 1e3
    print(f"harness (timer + a keyword call of a no-op with the same signature): median "
          f"{np.median(harness):.2f} us, p99 {np.percentile(harness, 99):.2f} us; included below\n")
    print("| scalar law, 2-D, states cycling over 1000 cases | median (us) | p99 (us) | calls |")
    print("|---|---|---|---|")
    for name, pool in (("numpy float64 inputs", cases), ("list-of-float inputs", as_lists)):
        ts = _per_call(pool, reps) / 1e3
        print(f"| {name} | {np.median(ts):.2f} | {np.percentile(ts, 99):.2f} | {ts.size} |")

    print("\n| batched law, 2-D, one core | states/s (median of runs) | N |")
    print("|---|---|---|")
    for N in ((100_000,) if args.quick else (100_000, 1_000_000)):
        x_h = rng.normal(size=(N, 2))
        alpha = rng.uniform(0.2, 1.0, size=N)
        x_a = x_h + rng.normal(size=(N, 2)) * alpha[:, None]
        kw = dict(x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=rng.normal(size=N), xh_dot=rng.normal(size=(N, 2)),
                  u_c=rng.normal(size=(N, 2)), K=1.0, C=1.0, alpha_max=1.0)
        runs = 5 if args.quick else 15
        for label, reuse in (("fresh result arrays", False), ("out= previous result", True)):
            r = paper.proposed_law_batch(**kw)
            ts = []
            for _ in range(runs):
                t0 = time.perf_counter()
                r = paper.proposed_law_batch(**kw, out=r if reuse else None)
                ts.append(time.perf_counter() - t0)
            print(f"| {label} | {N / np.median(ts) / 1e6:.1f} M | {N:,} |")
        bt = []
        for _ in range(runs):
            t0 = time.perf_counter()
            paper.barrier_batch(x_a, x_h, alpha)
            bt.append(time.perf_counter() - t0)
        print(f"| barrier + gradients (barrier_batch) | {N / np.median(bt) / 1e6:.1f} M | {N:,} |")


if __name__ == "__main__":
    main()

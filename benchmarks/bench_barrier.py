"""Speed of the symbolic barriers (hcbf_qp.barrier, hcbf_qp.region): per step and batched.

    python benchmarks/bench_barrier.py            # full run (~30 s)
    python benchmarks/bench_barrier.py --quick

Per-call times are perf_counter_ns pairs around single calls (the timer's own cost is
reported and included), states cycling over a pre-generated pool of 1000 (inside, outside,
active, inactive). The barrier is the paper's circle as a symbolic piecewise barrier,
``region.circle().as_barrier()``: one compiled Function giving B, dB/dx (2), L_f B, L_g B (2),
dB/dx_h (2), dB/dalpha and dB/dt. Batch throughput counts states per second for all of
those outputs; "kernel" rows time the mapped Function alone on one in-cache chunk of 2048
states, the other rows the whole ``batch`` call on N states.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from hcbf_qp import paper, region
from hcbf_qp.dynamics import _jit_options

CHUNK = 2048


def _timer_overhead(n: int) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


def _per_call(fns: list[Callable[[], object]], repeats: int) -> np.ndarray:
    """Microseconds per call of each closure (cycled), one perf_counter_ns pair per call."""
    clock = time.perf_counter_ns
    ts: list[int] = []
    append = ts.append
    for _ in range(repeats):
        for fn in fns:
            t0 = clock()
            fn()
            append(clock() - t0)
    return np.array(ts) / 1e3


def _row(label: str, ts: np.ndarray) -> str:
    return f"| {label} | {np.median(ts):.2f} | {np.percentile(ts, 99):.2f} | {ts.size} |"


def _cases(rng: np.random.Generator, n: int) -> list[dict]:
    out = []
    for _ in range(n):
        alpha = float(rng.uniform(0.2, 1.0))
        x_h = rng.normal(size=2)
        x_a = x_h + rng.normal(size=2) * alpha * rng.choice([0.5, 1.5])
        out.append(
            dict(
                x_a=x_a,
                x_h=x_h,
                alpha=alpha,
                alpha_dot=float(rng.normal()),
                xh_dot=rng.normal(size=2),
                u_c=rng.normal(size=2),
            )
        )
    return out


def _kernel_rate(fm: ca.Function, nz: int, nout: int, reps: int) -> float:
    """States/s of a mapped Function over one in-cache chunk (inputs x (2) and the rest)."""
    rng = np.random.default_rng(1)
    X = rng.normal(size=(CHUNK, 2))
    Z = np.tile([0.0, 0.0, 1.0, 0.1, 0.0, -0.2], (CHUNK, 1))[:, : nz - 2].copy()
    O = np.empty((CHUNK, nout))
    flag = np.empty(1)
    buf, trig = fm.buffer()
    buf.set_arg(0, memoryview(X))
    buf.set_arg(1, memoryview(Z))
    buf.set_res(0, memoryview(O))
    if fm.n_out() > 1:
        buf.set_res(1, memoryview(flag))
    trig()
    t0 = time.perf_counter()
    for _ in range(reps):
        trig()
    return CHUNK * reps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller batches")
    args = ap.parse_args()
    reps = 20 if args.quick else 200
    rng = np.random.default_rng(0)
    cases = _cases(rng, 1000)
    circle = region.circle()
    bar = circle.as_barrier()
    law = circle.law(K=1.0, C=1.0, alpha_max=1.0)

    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}, casadi {ca.__version__}"
    )
    print(f"timer overhead: {_timer_overhead(100_000):.0f} ns (included below)\n")

    # -- per step: the compiled barrier -------------------------------------------------
    fast = bar.fast()
    zs = [np.r_[c["x_a"], c["x_h"], c["alpha"], c["xh_dot"], c["alpha_dot"]] for c in cases]
    F = bar.step_function
    fB = bar.functions["B"]

    def fast_full(z: np.ndarray) -> Callable[[], object]:
        def run() -> object:
            fast.z[:] = z
            fast()
            return fast.out.tolist()

        return run

    def ordinary(z: np.ndarray) -> Callable[[], object]:
        return lambda: F(z)

    def ordinary_multi(c: dict) -> Callable[[], object]:
        return lambda: fB(c["x_a"], c["x_h"], c["alpha"])

    def validated(c: dict) -> Callable[[], object]:
        p = {"x_h": c["x_h"], "alpha": c["alpha"]}
        r = {"x_h": c["xh_dot"], "alpha": c["alpha_dot"]}
        return lambda: bar.evaluate(c["x_a"], p, r)

    print("| per step, circle barrier B + all derivatives | median (us) | p99 (us) | calls |")
    print("|---|---|---|---|")
    for label, fns in (
        ("fast path: `FastEvaluator()` (bound buffers, trigger only)", [fast] * len(cases)),
        ("fast path: write z, trigger, read `out.tolist()`", [fast_full(z) for z in zs]),
        ("ordinary CasADi call of the same Function, `F(z)` (numpy in, DM out)", [ordinary(z) for z in zs]),
        (
            "ordinary CasADi call, B only, 3 arguments `F_B(x, x_h, alpha)`",
            [ordinary_multi(c) for c in cases],
        ),
        ("validated `SymbolicBarrier.evaluate(x, params, rates)`", [validated(c) for c in cases]),
    ):
        _per_call(fns[:50], 2)
        print(_row(label, _per_call(fns, reps)))

    # -- per step: the region law against the paper ---------------------------------------
    def region_step(c: dict) -> Callable[[], object]:
        return lambda: law.step(**c)

    def region_row(c: dict) -> Callable[[], object]:
        return lambda: law.row(**c)

    def paper_step(c: dict) -> Callable[[], object]:
        return lambda: paper.proposed_law(**c, K=1.0, C=1.0, alpha_max=1.0)

    print(
        "\n| per step, the law of eqs. 8-10 on the circle (numpy float64 inputs) "
        "| median (us) | p99 (us) | calls |"
    )
    print("|---|---|---|---|")
    for label, make in (
        ("`paper.proposed_law` (hand-written reference, 2-D fast path)", paper_step),
        ("`region.circle().law(...).step` (compiled s, w, i + scalar scaled form)", region_step),
        ("`RegionLaw.row` (step + the QP row)", region_row),
    ):
        fns = [make(c) for c in cases]
        _per_call(fns[:50], 2)
        print(_row(label, _per_call(fns, reps)))

    # -- batch --------------------------------------------------------------------------
    N = 200_000 if args.quick else 1_000_000
    runs = 3 if args.quick else 7
    X = rng.normal(size=(N, 2))
    shared_p = {"x_h": [0.1, -0.2], "alpha": 1.0}
    shared_r = {"x_h": [0.3, 0.0], "alpha": -0.2}
    per_p = {"x_h": rng.normal(size=(N, 2)) * 0.1, "alpha": rng.uniform(0.5, 1.5, N)}
    per_r = {"x_h": rng.normal(size=(N, 2)), "alpha": rng.normal(size=N)}
    nz = 2 + 3 + 3
    nout = bar.packed_width

    print(f"\n| batch, circle barrier B + all derivatives | states/s (median of {runs}) | N |")
    print("|---|---|---|")
    xs = ca.SX.sym("x", 2)
    zsym = ca.SX.sym("z", nz - 2)
    packed = F(ca.vertcat(xs, zsym))  # one expression graph (two calls would duplicate it)
    point = ca.Function("point", [xs, zsym], [packed])
    point_flag = ca.Function("point_flag", [xs, zsym], [packed, ca.sum1(packed)])
    kreps = 50 if args.quick else 300
    Xs, Zs = ca.MX.sym("X", 2, CHUNK), ca.MX.sym("Z", nz - 2, CHUNK)
    kernels = {
        "kernel: CasADi VM, `map(serial)`": point.map(CHUNK, "serial"),
        f"kernel: CasADi VM, `map(thread, {os.cpu_count()})`": point.map(
            CHUNK, "thread", os.cpu_count() or 1
        ),
        "kernel: JIT point Function, `map(serial)`": ca.Function(
            "pj", [xs, zsym], [F(ca.vertcat(xs, zsym))], _jit_options()
        ).map(CHUNK, "serial"),
        "kernel: JIT of the whole `map(serial)` (the library's `jit` mode, with flag)": ca.Function(
            "mj", [Xs, Zs], list(point_flag.map("m", "serial", CHUNK, [], [1])(Xs, Zs)), _jit_options()
        ),
    }
    for label, fm in kernels.items():
        rate = np.median([_kernel_rate(fm, nz, nout, kreps) for _ in range(3)])
        print(f"| {label} | {rate / 1e6:.1f} M | {CHUNK} (in cache) |")
    print(
        "| kernel: `map(openmp)` | not available: the pip wheel of CasADi is built without OpenMP "
        "and falls back to serial | |"
    )

    def timed(fn: Callable[[], object]) -> float:
        fn()
        ts = []
        for _ in range(runs):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return N / float(np.median(ts))

    out = np.empty((N, nout))
    for label, fn in (
        (
            "`batch(mode='jit')`, shared parameters, `out=` reused",
            lambda: bar.batch(X, shared_p, shared_r, mode="jit", out=out),
        ),
        (
            "`batch(mode='jit')`, shared parameters, fresh result",
            lambda: bar.batch(X, shared_p, shared_r, mode="jit"),
        ),
        (
            "`batch(mode='jit')`, per-state parameters and rates, `out=` reused",
            lambda: bar.batch(X, per_p, per_r, mode="jit", out=out),
        ),
        (
            "`batch(mode='serial')` (CasADi VM), shared parameters, `out=` reused",
            lambda: bar.batch(X, shared_p, shared_r, mode="serial", out=out),
        ),
        (
            "numpy reference `paper.barrier_batch` (B, dB/dx_a, dB/dx_h, dB/dalpha), fresh",
            lambda: paper.barrier_batch(X, shared_p["x_h"], 1.0),
        ),
    ):
        print(f"| {label} | {timed(fn) / 1e6:.1f} M | {N:,} |")
    print(f"\nbatch backend chosen by mode='auto': {bar.batch_info.get('auto', 'not used')}")


if __name__ == "__main__":
    main()

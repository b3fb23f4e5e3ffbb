"""Speed of a simulated cohort: the issue's 256-vs-4 wall-time target, the kernel's threads, the engines.

    python benchmarks/bench_cohort.py --repeats 2 --rounds 3 --big 1000 --readme  # the docs and README
    python benchmarks/bench_cohort.py --numpy-large          # adds the large cohort on numpy lockstep (~70 s)
    python benchmarks/bench_cohort.py --quick                # 2 and 16 operators, no file written

1. **The issue's measurement** (``--rounds``, default 3): ``hcbf-qp reproduce --operators 4 --out DIR
   --no-progress`` and the same with ``--operators 256`` as fresh processes (imports, loading the
   cached kernel, the cohort, Table 1, the JSON, CSV and figures: what a user waits for), interleaved,
   the default engine and thread count; the wall time of each (median, min-max), its CPU time (user +
   system of the child) and the ratio 256 / 4 of each round (the target: at most 3).
2. **In this process** (``--repeats``, default 3, interleaved): the whole ``reproduce`` job for the
   4-operator cohort on the default engine (the baseline), sequentially (the per-operator reference
   loop) and on numpy lockstep, and the ``--operators`` cohort (default 256) on the kernel with its
   default threads and with ``threads=1``; CPU seconds (``time.process_time``, every thread of the
   process) and wall seconds with their ratio to the baseline of the same repeat, the time inside
   ``run_cohort`` per control step of the cohort (its longest run) and per run-step, and the wall
   time inside the compiled step (``lockstep_kernel.advance``) per run-step. The kernel is compiled
   (or loaded from numba's cache) before the first repeat. The optional ``--big`` cohort runs once,
   after the repeats, on one thread (the issue's "1,000 operators under three conditions in under a
   minute on one core").
3. **Compiling the kernel**: a fresh process running a 1-operator cohort with an empty numba cache
   folder (``NUMBA_CACHE_DIR``; the cold compile a fresh machine pays once) and again with that folder
   filled (the cached load every later process pays).

The 4-operator cohort's Table 1 (before its paired differences) is checked to be the same from every
engine and thread count.
"""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # numpy's BLAS on one thread: the kernel's threads are measured
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from hcbf_qp import atomic
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, reproduce

# the fresh processes run as a user starts them (without this process's BLAS settings)
_USER_ENV = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
rp = importlib.import_module("hcbf_qp.sim.reproduce")  # the module (hcbf_qp.sim.reproduce is also a function)

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- bench_cohort:start -->", "<!-- bench_cohort:end -->"

_SIM: list[float] = []
_run_cohort = rp.run_cohort


def _timed_run_cohort(*a: object, **k: object) -> object:
    c0 = time.process_time()
    try:
        return _run_cohort(*a, **k)  # type: ignore[arg-type]
    finally:
        _SIM.append(time.process_time() - c0)


rp.run_cohort = _timed_run_cohort  # reproduce() calls the module's run_cohort: time the simulation part

_KERNEL: list[float] = [0.0]


def _timing_advance() -> None:
    """Wrap ``lockstep_kernel.advance`` (the driver looks it up per call) to add up its wall time."""
    from hcbf_qp.sim import lockstep_kernel as lk

    adv = lk.advance

    def timed(*a: object) -> object:
        t0 = time.perf_counter()
        try:
            return adv(*a)
        finally:
            _KERNEL[0] += time.perf_counter() - t0

    lk.advance = timed


def _hcbf_qp() -> list[str]:
    exe = Path(sys.executable).with_name("hcbf-qp")
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from hcbf_qp.cli import main; main()"]


def fresh(n: int, out: str) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of ``hcbf-qp reproduce --operators n`` as a new process."""
    cmd = [*_hcbf_qp(), "reproduce", "--operators", str(n), "--out", out, "--no-progress"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_USER_ENV)
    w1 = time.perf_counter()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return w1 - w0, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


_COMPILE = """
import time
w0, c0 = time.perf_counter(), time.process_time()
from hcbf_qp.sim.reproduce import CohortConfig, run_cohort
w1, c1 = time.perf_counter(), time.process_time()
run_cohort(CohortConfig(operators=1))
print(w1 - w0, c1 - c0, time.perf_counter() - w1, time.process_time() - c1)
"""


def compile_times() -> list[tuple[float, float, float, float]]:
    """(import wall, import CPU, cohort wall, cohort CPU) with an empty numba cache folder, then filled."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(_USER_ENV, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", _COMPILE], check=True, capture_output=True, text=True,
                               env=env)
            a, b, c, d = (float(x) for x in r.stdout.split())
            out.append((a, b, c, d))
    return out


def job(n: int, engine: str, threads: int | None = None) -> dict[str, object]:
    """CPU, wall, run_cohort CPU, kernel wall (s), steps, run-steps, runs, Table 1, engine of reproduce."""
    _SIM.clear()
    _KERNEL[0] = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        c0, w0 = time.process_time(), time.perf_counter()
        res, _ = reproduce(CohortConfig(operators=n, seed=0), tmp, engine=engine, threads=threads)
        c1, w1 = time.process_time(), time.perf_counter()
    samples = [m.areas["all"].samples for runs in res.runs.values() for m in runs]
    return {"cpu": c1 - c0, "wall": w1 - w0, "sim": _SIM[-1], "kernel": _KERNEL[0], "steps": max(samples),
            "run_steps": sum(samples), "runs": 3 * n, "table": format_table1(res), "engine": res.engine}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", type=int, default=256, help="the large cohort (default 256)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the fresh-process pair (default 3)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved in-process repeats (default 3)")
    ap.add_argument("--big", type=int, default=0, help="also one cohort of this many operators (one thread)")
    ap.add_argument("--numpy-large", action="store_true", help="also the large cohort on numpy lockstep")
    ap.add_argument("--quick", action="store_true", help="2 and 16 operators, 2 repeats; writes nothing")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's block between the markers")
    args = ap.parse_args()
    small = 2 if args.quick else 4
    large = 16 if args.quick else args.operators
    reps = 2 if args.quick else args.repeats
    rounds = 1 if args.quick else args.rounds
    from hcbf_qp.sim.lockstep import kernel_available

    kern = kernel_available()
    auto = "lockstep" if kern else "lockstep_numpy"
    nthreads = 1
    layer = "none"
    if kern:
        from hcbf_qp.sim import lockstep_threads

        nthreads = lockstep_threads.default_threads()
    # 3. the cold compile and the cached load (fresh processes, their own numba cache folder)
    comp = compile_times() if kern and not args.quick else []
    # 1. the issue's measurement: fresh processes, interleaved
    fr: dict[int, list[tuple[float, float]]] = {small: [], large: []}
    with tempfile.TemporaryDirectory() as tmp:
        fresh(small, tmp)  # the cache warm (compiled above, or by the first use in this tree)
        for rnd in range(rounds):
            for n in (small, large):
                fr[n].append(fresh(n, tmp))
                w, c = fr[n][-1]
                print(f"round {rnd + 1}/{rounds}: reproduce --operators {n}: {w:.2f} s wall, {c:.2f} s CPU",
                      flush=True)
    # 2. in this process
    cases: list[tuple[str, int, str, int | None]] = [
        (f"{small} operators, auto ({'kernel' if kern else 'numpy lockstep'}, {nthreads} threads; baseline)",
         small, "auto", None),
        (f"{small} operators, sequential (the per-operator loop)", small, "sequential", None),
        (f"{small} operators, numpy lockstep", small, "lockstep_numpy", None),
        (f"{large} operators, auto ({nthreads} threads)", large, "auto", None),
    ]
    if kern and nthreads > 1:
        cases.append((f"{large} operators, auto (1 thread)", large, "auto", 1))
    warm = time.process_time()
    job(1, "auto")  # compile the kernel (or load it from numba's cache), import everything
    warm = time.process_time() - warm
    if kern:
        _timing_advance()
        layer = str(lockstep_threads.threading_layer())
    res: dict[str, list[dict[str, object]]] = {c[0]: [] for c in cases}
    ratios: dict[str, list[tuple[float, float]]] = {c[0]: [] for c in cases}
    for rep in range(reps):
        tables = {}
        base = (1.0, 1.0)
        for name, n, engine, th in cases:
            r = job(n, engine, th)
            tables[(n, engine, th)] = r["table"]
            if engine == "auto" and n == small:
                base = (float(r["cpu"]), float(r["wall"]))  # type: ignore[arg-type]
                assert r["engine"] == auto, r["engine"]
            res[name].append(r)
            ratios[name].append((float(r["cpu"]) / base[0], float(r["wall"]) / base[1]))  # type: ignore[arg-type]
            print(f"repeat {rep + 1}/{reps}: {name}: {r['cpu']:.2f} s CPU, {r['wall']:.2f} s wall "
                  f"({r['engine']})", flush=True)
        heads = {k: str(v).split("Paired differences")[0] for k, v in tables.items() if k[0] == small}
        assert len(set(heads.values())) == 1, "Table 1 differs between engines"
        big_heads = {str(v).split("Paired differences")[0] for k, v in tables.items() if k[0] == large}
        assert len(big_heads) == 1, "Table 1 of the large cohort differs between thread counts"
    extra: list[tuple[str, dict[str, object]]] = []
    if args.numpy_large:
        extra.append((f"{large} operators, numpy lockstep (once)", job(large, "lockstep_numpy")))
    if args.big:
        big = job(args.big, "auto", 1 if kern else None)
        extra.append((f"{args.big} operators, auto (1 thread, once)", big))
    for name, r in extra:
        print(f"{name}: {r['cpu']:.2f} s CPU, {r['wall']:.2f} s wall, run_cohort {r['sim']:.2f} s",
              flush=True)

    def fmt(v: list[float], unit: str = " s", d: int = 2) -> str:
        a = np.array(v)
        return f"{np.median(a):.{d}f}{unit} ({a.min():.{d}f}-{a.max():.{d}f})"

    w_s = [w for w, _ in fr[small]]
    w_l = [w for w, _ in fr[large]]
    rat = [b / a for a, b in zip(w_s, w_l)]
    issue = [
        "| fresh process | wall time: median (min-max) | CPU time (user + system) "
        f"| ratio {large} / {small} (wall), per round |",
        "|---|---|---|---|",
        f"| `hcbf-qp reproduce --operators {small} --out DIR --no-progress` | {fmt(w_s)} | "
        f"{fmt([c for _, c in fr[small]])} | 1 |",
        f"| `hcbf-qp reproduce --operators {large} --out DIR --no-progress` | {fmt(w_l)} | "
        f"{fmt([c for _, c in fr[large]])} | {fmt(rat, '')}: " + ", ".join(f"{x:.2f}" for x in rat) + " |",
    ]
    lines = [
        "| `reproduce` job in this process | runs | CPU time: median (min-max) | ratio to the baseline (CPU) "
        "| wall time | ratio (wall) | `run_cohort` CPU per cohort step | per run-step "
        "| kernel wall per run-step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def per_step(r: dict[str, object]) -> tuple[float, float, float]:
        ps = float(r["sim"]) / int(r["steps"])  # type: ignore[call-overload]
        return (ps * 1e3, ps / int(r["runs"]) * 1e6,  # type: ignore[call-overload]
                float(r["kernel"]) / int(r["run_steps"]) * 1e9)  # type: ignore[arg-type, call-overload]

    def kcell(v: list[float]) -> str:
        return fmt(v, " ns", 0) if max(v) > 0 else "-"

    for name, _, _, _ in cases:
        rr = res[name]
        cpu = [float(r["cpu"]) for r in rr]  # type: ignore[arg-type]
        wall = [float(r["wall"]) for r in rr]  # type: ignore[arg-type]
        pst = [per_step(r) for r in rr]
        lines.append(
            f"| {name} | {rr[0]['runs']} | {fmt(cpu)} | {fmt([q[0] for q in ratios[name]], '')} | "
            f"{fmt(wall)} | "
            f"{fmt([q[1] for q in ratios[name]], '')} | {fmt([p[0] for p in pst], ' ms', 3)} | "
            f"{fmt([p[1] for p in pst], ' us', 3)} | {kcell([p[2] for p in pst])} |"
        )
    bc = float(np.median([float(r["cpu"]) for r in res[cases[0][0]]]))  # type: ignore[arg-type]
    bw = float(np.median([float(r["wall"]) for r in res[cases[0][0]]]))  # type: ignore[arg-type]
    for name, r in extra:
        p0, p1, p2 = per_step(r)
        lines.append(f"| {name} | {r['runs']} | {float(r['cpu']):.2f} s | {float(r['cpu']) / bc:.2f} | "  # type: ignore[arg-type]
                     f"{float(r['wall']):.2f} s | {float(r['wall']) / bw:.2f} | {p0:.3f} ms | {p1:.3f} us | "  # type: ignore[arg-type]
                     + (f"{p2:.0f} ns |" if p2 > 0 else "- |"))
    try:
        import numba

        nb = f", numba {numba.__version__} (threading layer {layer})"
    except ImportError:
        nb = ", numba not installed"
    opts = ((f"--repeats {reps}", True), (f"--rounds {rounds}", True), (f"--big {args.big}", args.big),
            ("--numpy-large", args.numpy_large), ("--readme", args.readme))
    flags = "".join(f" {f}" for f, on in opts if on)
    comp_txt = ""
    if comp:
        (_, _, cw, cc), (_, _, lw, lc) = comp
        comp_txt = (" Compiling the kernel in a fresh process with an empty numba cache (a 1-operator "
                    f"cohort, imports excluded): {cw:.1f} s wall, {cc:.1f} s CPU; the next process loading "
                    f"it from the cache: {lw:.1f} s wall, {lc:.1f} s CPU.")
    head = (f"`python benchmarks/bench_cohort.py{flags}`: Python {platform.python_version()}, numpy "
            f"{np.__version__}{nb}, {os.cpu_count()} cores shared ({len(os.sched_getaffinity(0))} usable, "
            f"load average {os.getloadavg()[0]:.1f} at the end); the kernel's default {nthreads} threads."
            f"{comp_txt}\n\nThe issue's target, `--operators {large}` at most 3 times the wall time of "
            f"`--operators {small}`: {rounds} interleaved rounds of fresh processes (imports, the cached "
            "kernel, the cohort, Table 1, the files and figures):\n\n" + "\n".join(issue) + "\n\n"
            f"In this process ({reps} interleaved repeats; compiling or loading the kernel before the first "
            f"took {warm:.1f} s CPU with a 1-operator job; CPU time counts every thread). Table 1 of the "
            f"{small}-operator cohort (before its paired differences) is the same from every engine, that of "
            f"the {large}-operator cohort from every thread count:")
    table = head + "\n\n" + "\n".join(lines) + "\n"
    print(table)
    if not args.quick:
        atomic.write_text(ROOT / "docs" / "speed-cohort.md", "# Cohort speed (written by "
                          "`benchmarks/bench_cohort.py`)\n\n" + table)
        if args.readme:
            readme = ROOT / "README.md"
            text = readme.read_text()
            a, b_ = text.index(START), text.index(END)
            atomic.write_text(readme, text[: a + len(START)] + "\n" + table + text[b_:])


if __name__ == "__main__":
    main()

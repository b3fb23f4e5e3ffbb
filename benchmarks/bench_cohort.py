"""Speed of a simulated cohort: the compiled lockstep kernel against numpy lockstep and the per-operator loop.

    python benchmarks/bench_cohort.py --repeats 2 --readme  # docs/speed-cohort.md and the README block
    python benchmarks/bench_cohort.py --big 1000             # adds one cohort of 1,000 operators (kernel)
    python benchmarks/bench_cohort.py --numpy-large          # adds the large cohort on numpy lockstep (~70 s)
    python benchmarks/bench_cohort.py --quick                # 2 and 16 operators, no file written

Each case is the whole ``reproduce`` job (every operator under the three conditions, the metrics,
Table 1, the JSON, CSV and figures written to a temporary folder) in this process, on one core
(``jobs=1``, numpy and numba on one thread). The cases are interleaved over ``--repeats`` repeats:
the 4-operator cohort on the default engine (``auto``: the compiled kernel when numba is installed;
the baseline), the same cohort sequentially (the per-operator reference loop) and on numpy lockstep,
and the ``--operators`` cohort (default 256) on the default engine. Each figure is the median over
the repeats with the min-max spread, as CPU seconds of this process (``time.process_time``: other
load on the machine slows the wall clock more than the CPU figure) and as wall seconds, with its
ratio to the baseline of the same repeat; the ratio of the large cohort to the baseline is the
issue's target (at most 3 in wall time). The time inside ``run_cohort`` (the simulation and the
metrics, without Table 1 and the files) is reported too, per control step of the cohort (its
longest run) and per run-step. The kernel is compiled (or loaded from numba's cache) before the
first repeat. The optional ``--big`` cohort runs once, after the repeats. The 4-operator cohort's
Table 1 (before its paired differences) is checked to be the same from every engine.
"""

from __future__ import annotations

import argparse
import importlib
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from hcbf_qp import atomic
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, reproduce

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


def job(n: int, engine: str) -> dict[str, object]:
    """CPU s, wall s, run_cohort's CPU s, steps, runs, Table 1 and the engine of ``reproduce``."""
    _SIM.clear()
    with tempfile.TemporaryDirectory() as tmp:
        c0, w0 = time.process_time(), time.perf_counter()
        res, _ = reproduce(CohortConfig(operators=n, seed=0), tmp, engine=engine)
        c1, w1 = time.process_time(), time.perf_counter()
    steps = max(m.areas["all"].samples for runs in res.runs.values() for m in runs)
    return {"cpu": c1 - c0, "wall": w1 - w0, "sim": _SIM[-1], "steps": steps, "runs": 3 * n,
            "table": format_table1(res), "engine": res.engine}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", type=int, default=256, help="the large cohort (default 256)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--big", type=int, default=0, help="also one cohort of this many operators (auto)")
    ap.add_argument("--numpy-large", action="store_true", help="also the large cohort on numpy lockstep")
    ap.add_argument("--quick", action="store_true", help="2 and 16 operators, 2 repeats; writes nothing")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's block between the markers")
    args = ap.parse_args()
    small = 2 if args.quick else 4
    large = 16 if args.quick else args.operators
    reps = 2 if args.quick else args.repeats
    from hcbf_qp.sim.lockstep import kernel_available

    kern = kernel_available()
    auto = "lockstep" if kern else "lockstep_numpy"
    cases = [
        (f"{small} operators, auto ({'kernel' if kern else 'numpy lockstep'}; baseline)", small, "auto"),
        (f"{small} operators, sequential (the per-operator loop)", small, "sequential"),
        (f"{small} operators, numpy lockstep", small, "lockstep_numpy"),
        (f"{large} operators, auto", large, "auto"),
    ]
    warm = time.process_time()
    job(1, "auto")  # compile the kernel (or load it from numba's cache), import everything
    warm = time.process_time() - warm
    res: dict[str, list[dict[str, object]]] = {c[0]: [] for c in cases}
    ratios: dict[str, list[tuple[float, float]]] = {c[0]: [] for c in cases}
    for rep in range(reps):
        tables = {}
        base = (1.0, 1.0)
        for name, n, engine in cases:
            r = job(n, engine)
            tables[(n, engine)] = r["table"]
            if engine == "auto" and n == small:
                base = (float(r["cpu"]), float(r["wall"]))  # type: ignore[arg-type]
                assert r["engine"] == auto, r["engine"]
            res[name].append(r)
            ratios[name].append((float(r["cpu"]) / base[0], float(r["wall"]) / base[1]))  # type: ignore[arg-type]
            print(f"repeat {rep + 1}/{reps}: {name}: {r['cpu']:.2f} s CPU, {r['wall']:.2f} s wall "
                  f"({r['engine']})", flush=True)
        heads = {k: str(v).split("Paired differences")[0] for k, v in tables.items() if k[0] == small}
        assert len(set(heads.values())) == 1, "Table 1 differs between engines"
    extra: list[tuple[str, dict[str, object]]] = []
    if args.numpy_large:
        extra.append((f"{large} operators, numpy lockstep (once)", job(large, "lockstep_numpy")))
    if args.big:
        extra.append((f"{args.big} operators, auto (once)", job(args.big, "auto")))
    for name, r in extra:
        print(f"{name}: {r['cpu']:.2f} s CPU, {r['wall']:.2f} s wall, run_cohort {r['sim']:.2f} s",
              flush=True)

    def fmt(v: list[float], unit: str = " s", d: int = 2) -> str:
        a = np.array(v)
        return f"{np.median(a):.{d}f}{unit} ({a.min():.{d}f}-{a.max():.{d}f})"

    lines = [
        "| `reproduce` job, one core | runs | CPU time: median (min-max) | ratio to the baseline (CPU) "
        "| wall time | ratio (wall) | `run_cohort` CPU per cohort step | per run-step |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def per_step(r: dict[str, object]) -> tuple[float, float]:
        ps = float(r["sim"]) / int(r["steps"])  # type: ignore[call-overload]
        return ps * 1e3, ps / int(r["runs"]) * 1e6  # type: ignore[call-overload]

    for name, _, _ in cases:
        rr = res[name]
        cpu = [float(r["cpu"]) for r in rr]  # type: ignore[arg-type]
        wall = [float(r["wall"]) for r in rr]  # type: ignore[arg-type]
        pst = [per_step(r) for r in rr]
        lines.append(
            f"| {name} | {rr[0]['runs']} | {fmt(cpu)} | {fmt([q[0] for q in ratios[name]], '')} | "
            f"{fmt(wall)} | "
            f"{fmt([q[1] for q in ratios[name]], '')} | {fmt([p[0] for p in pst], ' ms', 3)} | "
            f"{fmt([p[1] for p in pst], ' us', 3)} |"
        )
    bc = float(np.median([float(r["cpu"]) for r in res[cases[0][0]]]))  # type: ignore[arg-type]
    bw = float(np.median([float(r["wall"]) for r in res[cases[0][0]]]))  # type: ignore[arg-type]
    for name, r in extra:
        p0, p1 = per_step(r)
        lines.append(f"| {name} | {r['runs']} | {float(r['cpu']):.2f} s | {float(r['cpu']) / bc:.2f} | "  # type: ignore[arg-type]
                     f"{float(r['wall']):.2f} s | {float(r['wall']) / bw:.2f} | {p0:.3f} ms | {p1:.3f} us |")  # type: ignore[arg-type]
    try:
        import numba

        nb = f", numba {numba.__version__}"
    except ImportError:
        nb = ", numba not installed"
    opts = ((f"--repeats {reps}", True), (f"--big {args.big}", args.big), ("--numpy-large", args.numpy_large),
            ("--readme", args.readme))
    flags = "".join(f" {f}" for f, on in opts if on)
    head = (f"`python benchmarks/bench_cohort.py{flags}`: {reps} interleaved repeats, Python "
            f"{platform.python_version()}, numpy {np.__version__}{nb}, {os.cpu_count()} cores shared (load "
            f"average {os.getloadavg()[0]:.1f} at the end); compiling or loading the kernel before the first "
            f"repeat took {warm:.1f} s CPU (with a 1-operator job). Table 1 of the {small}-operator cohort "
            "(before its paired differences) is the same from every engine. The ratio of the large cohort to "
            "the baseline is the 256-vs-4 target.")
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

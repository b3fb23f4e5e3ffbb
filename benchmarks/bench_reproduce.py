"""What grows with the cohort around the kernel, and the fixed costs of ``hcbf-qp reproduce``.

Two parts, each against a baseline measured in the same run:

* **noise** (in this process): the kernel engine's noise for a cohort of ``--operators`` over the
  full 150 s task: the set-up (placing every operator's five generators) and ``--chunks`` chunks
  of 2,048 steps (``NoiseBank.next``), numpy's own sampler (the baseline: the draws and
  discards before this change) against the compiled sampler
  (:mod:`hcbf_qp.sim.lockstep_kernel_noise`), interleaved; both must give the same bytes.
* **jobs** (fresh processes): the import, the cohort and ``write_results`` of the 4- and the
  ``--big``-operator job, and the whole ``hcbf-qp reproduce`` command's wall time, for this tree
  and for a baseline tree (``--baseline REV``: ``git archive REV`` unpacked into a temporary
  folder, run on the same interpreter), interleaved round by round. Each tree's numba kernel is
  compiled or loaded by a warm-up job first (not timed).

CPU times are this process's (noise) or the child's (jobs: ``getrusage`` of the children); the
machine is shared, so the spread (min-max over ``--repeats``) is printed with every median.

    python benchmarks/bench_reproduce.py --repeats 3 --baseline main --write docs/speed-reproduce.md
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

_PHASES = r"""
import importlib, json, sys, time
t0 = time.perf_counter(); c0 = time.process_time()
from hcbf_qp import cli  # noqa: F401 - what the command imports first
R = importlib.import_module("hcbf_qp.sim.reproduce")
t1 = time.perf_counter(); c1 = time.process_time()
res = R.run_cohort(R.CohortConfig(operators=int(sys.argv[1])))
t2 = time.perf_counter(); c2 = time.process_time()
R.write_results(res, sys.argv[2])  # as the command does
t3 = time.perf_counter(); c3 = time.process_time()
print(json.dumps({"import": [t1 - t0, c1 - c0], "cohort": [t2 - t1, c2 - c1], "write": [t3 - t2, c3 - c2]}))
"""

_CLI = "import sys; from hcbf_qp.cli import main; sys.exit(main(sys.argv[1:]))"


def _med(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f} ({min(xs):.2f}-{max(xs):.2f})"


def bench_noise(n: int, chunks: int, repeats: int) -> dict[str, list[float]]:
    from hcbf_qp.sim import lockstep_kernel_noise as lkn
    from hcbf_qp.sim.lockstep_noise import NoiseBank, NoiseStream
    from hcbf_qp.sim.operator_params import operator_streams, sample_operators

    ops = sample_operators(n, 0)
    seeds = [b for _, b in operator_streams(n, 0)]
    N = 75001  # the default task: 150 s at 2 ms

    def run(fast: bool) -> tuple[float, float, float, float, str]:
        assert lkn.ziggurat_checked()
        lkn._CHECKED[:] = [fast]  # False: numpy's own sampler, as before the compiled one
        try:
            w0, c0 = time.perf_counter(), time.process_time()
            bank = NoiseBank([NoiseStream(p, s, N, 0.002, 0.001) for p, s in zip(ops, seeds)], compiled=lkn)
            w1, c1 = time.perf_counter(), time.process_time()
            h = hashlib.sha256()
            wc = cc = 0.0
            for _ in range(chunks):
                a, b = time.perf_counter(), time.process_time()
                out = bank.next(2048)
                wc += time.perf_counter() - a
                cc += time.process_time() - b
                for x in out:
                    h.update(x.tobytes())
        finally:
            lkn._CHECKED[:] = [True]
        return w1 - w0, c1 - c0, wc, cc, h.hexdigest()

    run(True)  # compile or load the sampler
    res: dict[str, list[float]] = {k: [] for k in ("setup_old", "setup_new", "chunks_old", "chunks_new")}
    for _ in range(repeats):
        old = run(False)
        new = run(True)
        if old[4] != new[4]:
            raise SystemExit("the compiled sampler's noise differs from numpy's")
        res["setup_old"].append(old[1])
        res["setup_new"].append(new[1])
        res["chunks_old"].append(old[3])
        res["chunks_new"].append(new[3])
    return res


def _child(tree: Path, args: list[str], cwd: str) -> tuple[float, float, str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, *args], env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{tree}: {' '.join(args[:3])} failed:\n{p.stderr[-3000:]}")
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, p.stdout


def bench_jobs(
    trees: dict[str, Path], big: int, repeats: int, work: str
) -> dict[str, dict[str, list[float]]]:
    res: dict[str, dict[str, list[float]]] = {}
    for name, tree in trees.items():  # warm-up: numba compiles or loads each tree's kernel
        _child(tree, ["-c", _CLI, "reproduce", "--operators", "1", "--out", f"{work}/warm-{name}",
                      "--no-progress"], work)
    for _ in range(repeats):
        for n in (4, big):
            for name, tree in trees.items():
                out = f"{work}/{name}-{n}"
                w, c, _ = _child(tree, ["-c", _CLI, "reproduce", "--operators", str(n), "--out", out,
                                        "--no-progress"], work)
                d = res.setdefault(f"{name} {n}", {})
                d.setdefault("cli_wall", []).append(w)
                d.setdefault("cli_cpu", []).append(c)
                _, _, txt = _child(tree, ["-c", _PHASES, str(n), out + "-phases"], work)
                for k, (pw, pc) in json.loads(txt.strip().splitlines()[-1]).items():
                    d.setdefault(k + "_wall", []).append(pw)
                    d.setdefault(k + "_cpu", []).append(pc)
    for n in (4, big):  # the outputs of both trees: the same bytes
        names = list(trees)
        a, b = (Path(f"{work}/{names[0]}-{n}"), Path(f"{work}/{names[-1]}-{n}"))
        diff = [f.name for f in sorted(a.iterdir()) if f.read_bytes() != (b / f.name).read_bytes()]
        res[f"same {n}"] = {"differ": diff}  # type: ignore[dict-item]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", type=int, default=256, help="cohort of the noise part (default 256)")
    ap.add_argument("--chunks", type=int, default=16, help="noise chunks of 2,048 steps (default 16)")
    ap.add_argument("--big", type=int, default=256, help="the large job's operators (default 256)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--baseline", default=None, metavar="REV", help="git revision of the baseline tree")
    ap.add_argument("--no-jobs", action="store_true", help="the noise part only")
    ap.add_argument("--write", default=None, metavar="FILE", help="write the tables to this markdown file")
    a = ap.parse_args(argv)
    lines: list[str] = []
    cmd = "python benchmarks/bench_reproduce.py " + " ".join(sys.argv[1:] if argv is None else argv)
    noise = bench_noise(a.operators, a.chunks, a.repeats)
    lines += [
        f"Noise of {a.operators} operators (150 s task), CPU s, median (min-max) of {a.repeats}, "
        "interleaved; the same bytes from both samplers (checked):",
        "",
        "| | numpy's sampler (before) | compiled sampler (after) | ratio (after / before) |",
        "|---|---|---|---|",
    ]
    parts = (("setup", "set-up: placing the streams"), ("chunks", f"{a.chunks} chunks of 2,048 steps"))
    for k, label in parts:
        o, n = noise[k + "_old"], noise[k + "_new"]
        ratio = statistics.median(n) / statistics.median(o)
        lines.append(f"| {label} | {_med(o)} | {_med(n)} | {ratio:.2f} |")
    if not a.no_jobs:
        with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as work:
            trees = {"this": ROOT}
            if a.baseline:
                base = Path(work) / "baseline"
                base.mkdir()
                arch = subprocess.run(
                    ["git", "-C", str(ROOT), "archive", a.baseline], capture_output=True, check=True
                )
                subprocess.run(["tar", "-x", "-C", str(base)], input=arch.stdout, check=True)
                rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", a.baseline],
                                     capture_output=True, text=True, check=True).stdout.strip()
                trees = {f"baseline {a.baseline} ({rev})": base, "this": ROOT}
            jobs = bench_jobs(trees, a.big, a.repeats, work)
        lines += [
            "",
            f"Fresh processes, wall s (CPU s), median (min-max) of {a.repeats} interleaved rounds; "
            "`reproduce` is the whole command, the phases are the same job run through the API:",
            "",
            "| tree, operators | `reproduce` wall | `reproduce` CPU | import | cohort | `write_results` |",
            "|---|---|---|---|---|---|",
        ]
        for key, d in jobs.items():
            if key.startswith("same"):
                continue
            lines.append(
                f"| {key} | {_med(d['cli_wall'])} | {_med(d['cli_cpu'])} | {_med(d['import_wall'])} "
                f"| {_med(d['cohort_wall'])} | {_med(d['write_wall'])} |"
            )
        for name in [k.rsplit(" ", 1)[0] for k in jobs if k.endswith(" 4") and not k.startswith("same")]:
            w4 = statistics.median(jobs[f"{name} 4"]["cli_wall"])
            wb = statistics.median(jobs[f"{name} {a.big}"]["cli_wall"])
            lines.append("")
            lines.append(f"{name}: `--operators {a.big}` / `--operators 4` wall = {wb / w4:.2f}")
        for n in (4, a.big):
            differ = jobs[f"same {n}"]["differ"]
            lines.append("")
            same = "the same bytes in both trees" if not differ else "DIFFER: " + ", ".join(map(str, differ))
            lines.append(f"outputs of the {n}-operator job: {same}")
    load = os.getloadavg()
    head = (
        f"`{cmd}`: Python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores shared (load average {load[0]:.1f} at the end)."
    )
    text = "\n".join([head, "", *lines]) + "\n"
    print(text)
    if a.write:
        from hcbf_qp.atomic import write_text

        p = Path(a.write)
        doc = p.read_text(encoding="utf-8") if p.exists() else ""
        begin, end = "<!-- bench-reproduce:begin -->", "<!-- bench-reproduce:end -->"
        block = f"{begin}\n{text}{end}"
        if begin in doc:
            doc = doc[: doc.index(begin)] + block + doc[doc.index(end) + len(end):]
        else:
            doc = doc + block + "\n"
        write_text(p, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

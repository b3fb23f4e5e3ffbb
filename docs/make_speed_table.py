"""Measure and write the README's top speed table (between ``<!-- speed:top:begin/end -->``).

    python docs/make_speed_table.py --write          # 5 interleaved rounds (~1 min), README + JSON
    python docs/make_speed_table.py --check          # the README block is what the JSON renders to
    python docs/make_speed_table.py --quick          # a smoke run (a few seconds), printed only
    python docs/make_speed_table.py --write --from-json   # re-render the stored figures (no run)

Every row of the table is the quantity its benchmark (the ``command`` column) measures, on the
same workload, measured here in several interleaved rounds: each round measures every row and
its baseline one after the other (the order rotated from round to round), so a change of the
shared machine's load hits a row and its baseline alike. A row's figure is the median of the
rounds' figures, its spread the rounds' range, its ratio the row's time over its baseline's time
*of the same round* (median and range over the rounds). Which baseline each row has, and why, is
in ``docs/speed.md``.

Clocks: per-call rows are the median of ``perf_counter_ns`` pairs around single calls (the
timer's cost included) over a pool of states cycled through, so a call the scheduler preempts is
an outlier, not the median; batch and whole-run rows are the CPU time of this process
(``time.process_time``; one thread), which the load of other processes does not stretch as it
stretches the wall clock.

``--write`` stores the rounds' raw figures in ``docs/speed-top.json`` and the table rendered from
them in README.md; ``--check`` renders the table from the JSON again and compares it with the
README's block byte for byte (``tests/test_readme_speed.py`` runs it, and a ``--quick`` run),
so neither the commands, the columns nor the figures can drift from what this script writes.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
README = ROOT / "README.md"
JSON = ROOT / "docs" / "speed-top.json"
BEGIN = "<!-- speed:top:begin -->"
END = "<!-- speed:top:end -->"
WRITTEN_BY = (
    "<!-- written by `python docs/make_speed_table.py --write` from docs/speed-top.json; "
    "`--check` compares -->"
)
HEADER = (
    "| what | command | median | spread (rounds' range) | ratio to the baseline: median (range) "
    "| baseline, measured in the same round |"
)
SEPARATOR = "|---|---|---|---|---|---|"


@dataclass(frozen=True)
class Row:
    """One row of the table: what it measures, how it is shown, and its baseline."""

    key: str  # the measurement shown
    what: str  # first cell (without the link)
    doc: str  # the detailed doc the first cell links to
    command: str  # the benchmark measuring the same quantity in detail
    kind: str  # "call" (us per call), "rate" (states/s), "run" (s per run), "hour" (s per hour)
    base: str  # the baseline's measurement key, "" for a baseline row
    baseline: str  # the last cell


ROWS: tuple[Row, ...] = (
    Row("law", "reference law, one 2-D state (numpy inputs)", "docs/speed.md#the-reference-law",
        "python benchmarks/bench_paper.py", "call", "law_symbolic",
        "the same law by the symbolic route, `region.circle().law(...).step`, per call"),
    Row("law_batch", "reference law, batched, one core (fresh result arrays)",
        "docs/speed.md#the-reference-law",
        "python benchmarks/bench_paper.py", "rate", "projection_batch",
        "a plain numpy min-norm projection onto one given half-plane per state, same N"),
    Row("barrier_step", "symbolic barrier + gradients, per step (bound buffers: write z, trigger, read)",
        "docs/speed.md#the-symbolic-barrier", "python benchmarks/bench_barrier.py", "call", "barrier_call",
        "the same CasADi Function called the ordinary way, `F(z)`"),
    Row("barrier_batch", "symbolic barrier + gradients, batch (`mode='jit'`, fresh result)",
        "docs/speed.md#the-symbolic-barrier", "python benchmarks/bench_barrier.py", "rate", "barrier_numpy",
        "the numpy reference `paper.barrier_batch` (B and its gradients), same N"),
    Row("shield_cf", "shield step, paper's row, closed form (row + solve + certificate + Solution)",
        "docs/speed-shield.md", "python benchmarks/bench_shield.py --backends closed_form", "call", "law",
        "the reference law `paper.proposed_law`, per call (first row)"),
    Row("shield_daqp", "shield step, paper's row, QP fast path (`casadi_daqp`, fused, certified)",
        "docs/speed-shield.md", "python benchmarks/bench_shield.py --backends casadi_daqp", "call",
        "shield_cf", "the shield's closed-form step of the same problem and states"),
    Row("task_cf", "one 60 s pilot task, closed form (30 000 steps of 2 ms)", "docs/simulation.md#speed",
        "python benchmarks/bench_sim.py", "run", "",
        "(this row is the baseline of the next)"),
    Row("task_daqp", "one 60 s pilot task, through the shield on `casadi_daqp`", "docs/simulation.md#speed",
        "python benchmarks/bench_sim.py", "run", "task_cf",
        "the same task with the closed form (previous row), per step"),
    Row("hour", "one simulated hour at 1 kHz, shield (closed form) in closed loop",
        "docs/speed.md#the-long-run", "python benchmarks/long_run.py", "hour", "shield_cf",
        "the shield's closed-form step (fifth row), per step"),
)


@dataclass(frozen=True)
class Sizes:
    """The workload of one round."""

    calls: int  # states of the per-call pool
    passes: int  # passes over the pool per round
    batch: int  # states of a batch row
    batch_runs: int  # timed calls per batch row and round (their median)
    task_t_max: float | None  # the pilot task's length (s), None: the whole task
    long_minutes: float  # simulated minutes of the long run per round


FULL = Sizes(calls=1000, passes=5, batch=200_000, batch_runs=5, task_t_max=None, long_minutes=1.0)
QUICK = Sizes(calls=200, passes=1, batch=20_000, batch_runs=2, task_t_max=1.0, long_minutes=0.02)


def _bench(name: str) -> Any:
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    return __import__(name)


def _cpu(fn: Callable[[], object], runs: int) -> float:
    """Median CPU seconds of ``runs`` calls of ``fn``."""
    ts = []
    for _ in range(runs):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return float(statistics.median(ts))


class Workloads:
    """Every measurement of the table, built once; :meth:`measure` runs one of them once."""

    def __init__(self, sizes: Sizes) -> None:
        from hcbf_qp import paper, region
        from hcbf_qp.crosscheck import random_cases
        from hcbf_qp.shield import Shield
        from hcbf_qp.sim.operator_params import operator_streams, sample_operators

        bp, bb = _bench("bench_paper"), _bench("bench_barrier")
        self.sizes = s = sizes
        self.paper = paper
        rng = np.random.default_rng(0)
        # bench_paper's and bench_barrier's pools (the same generator: the same states)
        self.law_cases = bp._cases(rng, s.calls)
        self._bp = bp
        self.region_law = region.circle().law(K=1.0, C=1.0, alpha_max=1.0)
        bar = region.circle().as_barrier()
        self.fast = bar.fast()
        self.bar_F = bar.step_function
        bcases = bb._cases(np.random.default_rng(0), s.calls)
        self.zs = [np.r_[c["x_a"], c["x_h"], c["alpha"], c["xh_dot"], c["alpha_dot"]] for c in bcases]
        self._bb = bb
        self.bar = bar
        N = s.batch
        x_h = rng.normal(size=(N, 2))
        alpha = rng.uniform(0.2, 1.0, size=N)
        x_a = x_h + rng.normal(size=(N, 2)) * alpha[:, None]
        self.batch_kw = dict(x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=rng.normal(size=N),
                             xh_dot=rng.normal(size=(N, 2)), u_c=rng.normal(size=(N, 2)), K=1.0, C=1.0,
                             alpha_max=1.0)
        self.proj = (rng.normal(size=(N, 2)), rng.normal(size=N), rng.normal(size=(N, 2)))  # a, b, u_c
        self.bar_X = rng.normal(size=(N, 2))
        # bench_shield's states and law (its per-backend table)
        self.shield_args = [
            (list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
             {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
            for c in random_cases(s.calls, seed=0)
        ]
        law = region.circle().law(K=1.0, C=1.0, alpha_max=2.0)
        self.shields = {be: Shield(law, backend=be) for be in ("closed_form", "casadi_daqp")}
        # bench_sim's operator
        self.op = sample_operators(1, 0)[0]
        self.op_seed = operator_streams(1, 0)[0][1]
        self._long = _bench("long_run")
        self.long_notes: list[dict[str, Any]] = []
        self.stretch: list[float] = []  # wall over CPU time of each whole run (the load's stretch)

    # -- one measurement each: seconds per unit (call, state, 2 ms step, 1 ms step) -------------

    def _law(self) -> float:
        ns = self._bp._per_call(self.law_cases, self.sizes.passes)
        return float(np.median(ns)) * 1e-9

    def _law_symbolic(self) -> float:
        """The symbolic route of the same law through a harness of the same shape as bench_paper's."""
        step = self.region_law.step
        clock = time.perf_counter_ns
        args = [tuple(c[k] for k in ("x_a", "x_h", "alpha", "alpha_dot", "xh_dot", "u_c"))
                for c in self.law_cases]
        ts: list[int] = []
        append = ts.append
        for _ in range(self.sizes.passes):
            for xa, xh, al, ad, xhd, uc in args:
                t0 = clock()
                step(x_a=xa, x_h=xh, alpha=al, alpha_dot=ad, xh_dot=xhd, u_c=uc)
                append(clock() - t0)
        return float(np.median(ts)) * 1e-9

    def _law_batch(self) -> float:
        kw = self.batch_kw
        return _cpu(lambda: self.paper.proposed_law_batch(**kw), self.sizes.batch_runs) / self.sizes.batch

    def _projection_batch(self) -> float:
        a, b, uc = self.proj

        def project() -> np.ndarray:
            viol = np.maximum(np.einsum("ij,ij->i", a, uc) - b, 0.0)
            return a * (-viol / np.einsum("ij,ij->i", a, a))[:, None]

        return _cpu(project, self.sizes.batch_runs) / self.sizes.batch

    def _barrier_step(self) -> float:
        fast = self.fast

        def make(z: np.ndarray) -> Callable[[], object]:
            def run() -> object:
                fast.z[:] = z
                fast()
                return fast.out.tolist()

            return run

        return self._calls([make(z) for z in self.zs])

    def _barrier_call(self) -> float:
        F = self.bar_F
        return self._calls([(lambda z=z: F(z)) for z in self.zs])

    def _calls(self, fns: list[Callable[[], object]]) -> float:
        return float(np.median(self._bb._per_call(fns, self.sizes.passes))) * 1e-6

    def _barrier_batch(self) -> float:
        X, bar = self.bar_X, self.bar
        p, r = {"x_h": [0.1, -0.2], "alpha": 1.0}, {"x_h": [0.3, 0.0], "alpha": -0.2}
        return _cpu(lambda: bar.batch(X, p, r, mode="jit"), self.sizes.batch_runs) / self.sizes.batch

    def _barrier_numpy(self) -> float:
        X, paper = self.bar_X, self.paper
        runs = self.sizes.batch_runs
        return _cpu(lambda: paper.barrier_batch(X, [0.1, -0.2], 1.0), runs) / self.sizes.batch

    def _shield(self, backend: str) -> float:
        sh = self.shields[backend]
        clock = time.perf_counter_ns
        ts: list[int] = []
        append = ts.append
        step = sh.step
        for _ in range(self.sizes.passes):
            for a in self.shield_args:
                t0 = clock()
                step(*a)
                append(clock() - t0)
        return float(np.median(ts)) * 1e-9

    def _task(self, backend: str | None) -> float:
        """CPU seconds per 2 ms step of bench_sim's run (the controller's construction included)."""
        from hcbf_qp.sim.controllers import Proposed
        from hcbf_qp.sim.loop import simulate
        from hcbf_qp.sim.operator import SimulatedOperator

        kw = {} if self.sizes.task_t_max is None else {"t_max": self.sizes.task_t_max}
        t0, w0 = time.process_time(), time.perf_counter()
        ctrl = Proposed() if backend is None else Proposed("circle", backend)
        log = simulate(SimulatedOperator(self.op), ctrl, seed=self.op_seed, **kw)
        cpu = time.process_time() - t0
        self.stretch.append((time.perf_counter() - w0) / cpu)
        return cpu / len(log)

    def _hour(self) -> float:
        """CPU seconds per 1 ms step of long_run's closed loop (closed form), a short piece of it."""
        t0, w0 = time.process_time(), time.perf_counter()
        out = self._long.run(self.sizes.long_minutes, 1000.0, "closed_form", len(self.long_notes),
                             lambda row: None)
        dt = time.process_time() - t0
        self.stretch.append((time.perf_counter() - w0) / dt)
        rows = out["rows"]
        self.long_notes.append({
            "steps": out["steps"], "nan": sum(r["nan"] for r in rows),
            "not_optimal": sum(r["not_optimal"] for r in rows),
            "rss_mb": [rows[0]["rss_mb"], rows[-1]["rss_mb"]],
        })
        return dt / out["steps"]

    def measurements(self) -> dict[str, Callable[[], float]]:
        """Every measurement key (a row's or a baseline's) and the function taking it once."""
        return {
            "law": self._law, "law_symbolic": self._law_symbolic,
            "law_batch": self._law_batch, "projection_batch": self._projection_batch,
            "barrier_step": self._barrier_step, "barrier_call": self._barrier_call,
            "barrier_batch": self._barrier_batch, "barrier_numpy": self._barrier_numpy,
            "shield_cf": lambda: self._shield("closed_form"),
            "shield_daqp": lambda: self._shield("casadi_daqp"),
            "task_cf": lambda: self._task(None), "task_daqp": lambda: self._task("casadi_daqp"),
            "hour": self._hour,
        }


def _groups() -> list[list[str]]:
    """Measurements taken back to back (a row with its baseline); the rounds rotate their order."""
    return [["law", "law_symbolic"], ["law_batch", "projection_batch"], ["barrier_step", "barrier_call"],
            ["barrier_batch", "barrier_numpy"], ["shield_cf", "shield_daqp"], ["task_cf", "task_daqp"],
            ["hour"]]


def _machine() -> dict[str, Any]:
    import casadi

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for ln in fh:
                if ln.startswith("model name"):
                    model = ln.split(":", 1)[1].strip()
                    break
    except OSError:  # pragma: no cover - not Linux
        pass
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "casadi": casadi.__version__}


def measure(
    rounds: int, quick: bool = False, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run ``rounds`` interleaved rounds; the JSON document :func:`render` formats."""
    sizes = QUICK if quick else FULL
    load0 = os.getloadavg()[0]
    started = _dt.datetime.now(_dt.timezone.utc)
    w = Workloads(sizes)
    fns = w.measurements()
    warm = Workloads(QUICK) if not quick else w
    for f in warm.measurements().values():  # imports, caches, first constructions
        f()
    for k, f in fns.items():  # this workload's own objects (the barrier's JIT compile, lazy set-ups)
        if k not in ("task_cf", "task_daqp", "hour"):
            f()
    w.long_notes.clear()
    w.stretch.clear()
    groups = _groups()
    raw: dict[str, list[float]] = {k: [] for k in fns}
    for r in range(rounds):
        order = groups[r % len(groups):] + groups[: r % len(groups)]
        for g in order:
            for k in g:
                raw[k].append(fns[k]())
        if progress is not None:
            progress(f"round {r + 1}/{rounds} done")
    long = w.long_notes
    return {
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "rounds": rounds,
        "quick": quick,
        "sizes": sizes.__dict__,
        "machine": _machine(),
        "load_average": [round(load0, 1), round(os.getloadavg()[0], 1)],
        "seconds": raw,
        "wall_over_cpu": [round(x, 3) for x in w.stretch],
        "long_run": {
            "minutes": sizes.long_minutes * rounds,
            "steps": sum(n["steps"] for n in long),
            "nan": sum(n["nan"] for n in long),
            "not_optimal": sum(n["not_optimal"] for n in long),
            "rss_mb": [long[0]["rss_mb"][0], long[-1]["rss_mb"][1]],
        },
    }


# -- rendering ------------------------------------------------------------------------------


def _value(kind: str, sec: float) -> tuple[float, str]:
    """The shown figure of a measurement (seconds per unit) and its unit."""
    if kind == "call":
        return sec * 1e6, "us"
    if kind == "rate":
        return 1.0 / sec / 1e6, "M states/s"
    if kind == "run":
        return sec * 30_000, "s"
    return sec * 3_600_000, "s"


def _num(v: float) -> str:
    if v >= 100:
        return f"{v:.0f}"
    if v >= 10:
        return f"{v:.1f}"
    return f"{v:.2f}"


def _ratio(v: float) -> str:
    return f"{v:.3f}" if v < 0.1 else f"{v:.2f}"


def render(doc: dict[str, Any]) -> str:
    """The README block (markers included) for a document of :func:`measure`."""
    sec = doc["seconds"]
    lines = [BEGIN, WRITTEN_BY, HEADER, SEPARATOR]
    for row in ROWS:
        vals = [_value(row.kind, s)[0] for s in sec[row.key]]
        unit = _value(row.kind, 1.0)[1]
        med = statistics.median(vals)
        cells = [f"[{row.what}]({row.doc})", f"`{row.command}`", f"{_num(med)} {unit}",
                 f"{_num(min(vals))}-{_num(max(vals))} {unit}"]
        if row.base:
            ratios = [a / b for a, b in zip(sec[row.key], sec[row.base])]
            cells.append(f"{_ratio(statistics.median(ratios))} ({_ratio(min(ratios))}-{_ratio(max(ratios))})")
        else:
            cells.append("1 (baseline)")
        cells.append(row.baseline)
        lines.append("| " + " | ".join(cells) + " |")
    m, lr, sz = doc["machine"], doc["long_run"], doc["sizes"]
    busy = " (above the core count: other work competed for the cores)" if max(
        doc["load_average"]) > (m["cores"] or 1) else ""
    lines += [
        "",
        f"Written by `python docs/make_speed_table.py --write` on {doc['date']}: {doc['rounds']} interleaved "
        f"rounds{' (--quick)' if doc['quick'] else ''} on a shared virtual machine, {m['cpu']}, {m['cores']} "
        f"cores, Python {m['python']}, numpy {m['numpy']}, casadi {m['casadi']}; load average "
        f"{doc['load_average'][0]} at the start, {doc['load_average'][1]} at the end"
        f"{busy}. Each row's command measures the same quantity in more detail (its own p99, "
        "other variants).",
        "Per-call rows: median of `perf_counter_ns` pairs around single calls (timer included), "
        f"{sz['calls']} states cycled through {sz['passes']} pass(es) per round; batch rows: "
        f"{sz['batch']:,} states, "
        f"the median of {sz['batch_runs']} calls' CPU time; pilot tasks: the CPU time of bench_sim's run "
        "(construction included) per 2 ms step, times 30 000; the hour: CPU time per 1 ms step of "
        f"`long_run.py`'s loop over {sz['long_minutes']:g} simulated minute(s) per round, times 3 600 000. "
        "Median: of the rounds' figures; spread: their range; ratio: the row's time per call, state or "
        "step over its baseline's in the same round (below 1: faster than the baseline), median and "
        "range over the rounds. The slower shield step sits "
        f"{2e-3 / max(statistics.median(sec['shield_cf']), statistics.median(sec['shield_daqp'])):.0f} "
        "times inside the paper's 2 ms control period. The whole runs' wall time was "
        f"{statistics.median(doc['wall_over_cpu']):.2f} times their CPU time (median; "
        f"{min(doc['wall_over_cpu']):.2f}-{max(doc['wall_over_cpu']):.2f}): the load's stretch.",
        f"Long run, {lr['minutes']:g} simulated minutes over the rounds ({lr['steps']:,} steps): "
        f"{lr['nan']} NaN, {lr['not_optimal']} steps not OPTIMAL; resident memory of this process (every "
        f"workload loaded) {lr['rss_mb'][0]:.1f} MB after the first round's piece, {lr['rss_mb'][1]:.1f} MB "
        "after the last; the whole hour with its per-minute memory: "
        "`python benchmarks/long_run.py`.",
        END,
    ]
    return "\n".join(lines)


# -- the README -------------------------------------------------------------------------------

_BLOCK = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)


def readme_block(text: str) -> str | None:
    """The block of the top speed table in ``text`` (markers included), or ``None``."""
    m = _BLOCK.search(text)
    return None if m is None else m.group(0)


def check(readme_text: str, doc: dict[str, Any]) -> list[str]:
    """What differs between the README's block and the block ``doc`` renders to (``[]``: nothing).

    Reported row by row (the commands, columns and figures), so a drift says where it is.
    """
    got = readme_block(readme_text)
    if got is None:
        return [f"no {BEGIN} ... {END} block"]
    want = render(doc)
    if got == want:
        return []
    problems = []
    g, w = got.splitlines(), want.splitlines()
    if len(g) != len(w):
        problems.append(f"the block has {len(g)} lines, the script writes {len(w)}")
    for i, (a, b) in enumerate(zip(g, w)):
        if a != b:
            problems.append(f"line {i + 1}: README has {a!r}, the script writes {b!r}")
    return problems or ["the block differs from what the script writes"]


def write(doc: dict[str, Any], readme: Path, json_path: Path) -> None:
    """Store ``doc`` and replace the README's block by its rendering (each file atomically)."""
    from hcbf_qp.atomic import write_json, write_text

    text = readme.read_text(encoding="utf-8")
    if readme_block(text) is None:
        raise SystemExit(f"{readme}: no {BEGIN} ... {END} block")
    for v in doc["seconds"].values():
        if not all(math.isfinite(x) and x > 0 for x in v):
            raise SystemExit(f"a measurement is not a positive finite time: {v}")
    write_json(json_path, doc)
    write_text(readme, _BLOCK.sub(lambda _m: render(doc), text, count=1))


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring); 1 when ``--check`` finds a difference."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds (default 5, --quick 2)")
    ap.add_argument("--quick", action="store_true", help="a small workload (a smoke run)")
    ap.add_argument("--write", action="store_true", help="write the JSON and the README block")
    ap.add_argument("--check", action="store_true", help="compare the README block with the JSON's rendering")
    ap.add_argument("--from-json", action="store_true",
                    help="with --write: render the figures stored in --json instead of measuring")
    ap.add_argument("--readme", type=Path, default=README, help="the README to write or check")
    ap.add_argument("--json", type=Path, default=JSON, help="the figures' JSON to write or read")
    args = ap.parse_args(argv)
    if args.check:
        import json

        doc = json.loads(args.json.read_text(encoding="utf-8"))
        problems = check(args.readme.read_text(encoding="utf-8"), doc)
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    rounds = args.rounds if args.rounds is not None else (2 if args.quick else 5)
    if rounds < 1:
        raise SystemExit("--rounds must be >= 1")
    if args.write:
        from hcbf_qp.atomic import check_writable_file

        check_writable_file(args.readme, what="--readme")
        check_writable_file(args.json, what="--json")
        if readme_block(args.readme.read_text(encoding="utf-8")) is None:
            raise SystemExit(f"{args.readme}: no {BEGIN} ... {END} block")
    if args.from_json:
        import json

        if not args.write:
            raise SystemExit("--from-json goes with --write")
        doc = json.loads(args.json.read_text(encoding="utf-8"))
    else:
        doc = measure(rounds, quick=args.quick, progress=lambda s: print(s, file=sys.stderr, flush=True))
    print(render(doc))
    if args.write:
        write(doc, args.readme, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

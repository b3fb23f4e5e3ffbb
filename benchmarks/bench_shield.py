"""End-to-end speed of the CBF-QP shield on the paper's one-row problem, per backend.

    python benchmarks/bench_shield.py             # ~1 min
    python benchmarks/bench_shield.py --quick     # ~15 s
    python benchmarks/bench_shield.py --backends closed_form casadi_daqp
    python benchmarks/bench_shield.py --kinds --repeat 3 [--write-readme]   # every row kind, ~1 min
    python benchmarks/bench_shield.py --breakdown [--write-readme]   # where each kind's step goes
    python benchmarks/bench_shield.py --native --repeat 3 [--write-readme]   # daqp/osqp_native vs casadi_daqp
    python benchmarks/bench_shield.py --native-profile [--write-readme]   # where a native step goes

``--native``: per row-source kind, ``daqp_native`` and ``osqp_native`` (their compiled rows,
:mod:`hcbf_qp.fused_native`, and their general path: rows in Python and the kernel, what every
native step was before) against ``casadi_daqp``'s fused step, interleaved in the same rounds;
``ratio`` = median step / median ``casadi_daqp`` step of that round, the median over rounds and
the rounds' range. ``--write-readme`` writes it between the ``bench_shield:native`` markers.

``--kinds``: one shield per row-source kind (RegionLaw, ZeroingBarrier, GrowthBarrier,
HighOrderBarrier, input limits, a soft row, several rows; :mod:`_shield_problems`) on each of
``casadi_daqp``, ``daqp_native``, ``osqp_native``, and the closed-form step of the same kind's
one-row problem (its first row source alone) as the baseline. Every configuration is stepped
over the same states, interleaved (configuration after configuration, ``--repeat`` rounds),
on the states every configuration solves OPTIMAL (the few others, infeasible or inaccurate, are left out and
counted); ``ratio`` = median step / median closed-form step of that round, reported as the
median over rounds with the rounds' range (the spread). ``--write-readme`` writes the table
into README.md between the ``bench_shield:kinds`` markers.

One control step = ``Shield.step(x, u_c, params, rates)``: the barrier evaluation (the CasADi
circle through bound buffers), the QP (written into the backend's preallocated kernel and solved
in place), the optimality check and the ``Solution``. The states come from a pool of 1000 cases
(inside, outside, near the boundary) cycled through, so the data change on every call.
perf_counter_ns around each call; the timer's cost is printed and included.

For the qpsolvers-based backends, each step is paired with a bare ``qpsolvers.solve_problem``
on the same (pre-built, equilibrated) problem with the same options, interleaved in the same
run: ``ratio`` = median(step) / median(bare solve), the whole shield against the backend's own
solve through qpsolvers.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings

import numpy as np

from hcbf_qp import solvers
from hcbf_qp.crosscheck import random_cases
from hcbf_qp.errors import HcbfError as HcbfErrorAlias
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield
from hcbf_qp.solvers._qpsolvers import QpsolversBackend
from hcbf_qp.solvers.base import DISCARD


def timer_overhead(n: int = 20000) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


KIND_BACKENDS = ("casadi_daqp", "daqp_native", "osqp_native")
README_BEGIN = "<!-- bench_shield:kinds:begin -->"
README_END = "<!-- bench_shield:kinds:end -->"


def _route(sol: object) -> str:
    msg = getattr(sol, "message", "")
    return "fused" if msg.startswith("fused") else "general"


def kinds_table(rounds: int, n: int, quick: bool) -> str:
    """The row-kind table (see the module docstring), as markdown."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    clock = time.perf_counter_ns
    configs = []  # (label, backend, shield, args)
    for label, kw, src, args in kinds():
        shields = {"closed_form": Shield(src[:1], backend="closed_form")}
        for be in KIND_BACKENDS:
            shields[be] = Shield(src, backend=be, **kw)
        ok = []
        for a in args[:n]:
            try:
                if all(sh.step(*a).status.name == "OPTIMAL" for sh in shields.values()):
                    ok.append(a)
            except HcbfErrorAlias:
                pass
        routes = {be: _route(shields[be].step(*ok[0])) for be in KIND_BACKENDS}
        configs.append((label, shields, ok, routes, len(args[:n]) - len(ok)))
    reps = 1 if quick else 3
    meds: dict[tuple[str, str], list[float]] = {}
    p99: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for label, shields, ok, _, _ in configs:
            for be, sh in shields.items():
                ts = []
                for _ in range(reps):
                    for a in ok:
                        t0 = clock()
                        sh.step(*a)
                        ts.append(clock() - t0)
                t = np.array(ts) / 1e3
                meds.setdefault((label, be), []).append(float(np.median(t)))
                p99.setdefault((label, be), []).append(float(np.percentile(t, 99)))
    lines = [
        "| row sources | closed form, its one row (us) | " + " | ".join(
            f"`{be}` (us, x closed form)" for be in KIND_BACKENDS) + " |",
        "|---|---|" + "---|" * len(KIND_BACKENDS),
    ]
    for label, _, _ok, routes, dropped in configs:
        base = meds[(label, "closed_form")]
        cells = [f"{np.median(base):.1f} ({min(base):.1f}-{max(base):.1f})"]
        for be in KIND_BACKENDS:
            tm = meds[(label, be)]
            ratios = [t / b for t, b in zip(tm, base)]
            cells.append(f"{np.median(tm):.1f}: **{np.median(ratios):.2f} x** ({min(ratios):.2f}-"
                         f"{max(ratios):.2f}){' fused' if routes[be] == 'fused' else ''}")
        note = f" ({dropped} states not OPTIMAL on every route left out)" if dropped else ""
        lines.append(f"| {label}{note} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Medians per step over each kind's states x {reps} passes (of the first {n} states of "
                 f"its pool, those every route solves OPTIMAL), {rounds} interleaved rounds:"
                 " the median of the rounds' medians, in brackets the rounds' range; ratios to the "
                 "closed-form step of the same round. `fused`: the step ran as one compiled Function.")
    return "\n".join(lines)


def breakdown_table(n: int) -> str:
    """Where a step's time goes (perf_counter around each phase, medians in us), as markdown.

    Fused steps (``casadi_daqp``): the compiled call (pack, trigger, unpack), the trigger alone
    and the verdict (certificate and Solution). Kernel steps (``daqp_native``, ``osqp_native``):
    the rows, writing them into the kernel, the solve, the certificate, the verdict.
    """
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    from hcbf_qp.shield import verdict
    from hcbf_qp.shield.assemble import load

    pc = time.perf_counter_ns
    out = ["| row sources | backend | step | phases (us, medians) |", "|---|---|---|---|"]
    for label, kw, src, args in kinds():
        for be in KIND_BACKENDS:
            sh = Shield(src, backend=be, **kw)
            ph: dict[str, list[int]] = {}
            for _ in range(3):
                for a in args[:n]:
                    x, u, p, r = a
                    f = sh._fused
                    if f is not None:
                        t0 = pc()
                        o = f(x, u, p, r, None)
                        t1 = pc()
                        if o is None:
                            continue
                        if sh._fused_verdict(sh, o, u, None) is None:
                            continue
                        t2 = pc()
                        f._run()
                        t3 = pc()
                        vals = {"compiled call": t1 - t0, "of it the trigger": t3 - t2, "verdict": t2 - t1}
                    else:
                        kern, lay = sh._kernel, sh._layout
                        try:
                            t0 = pc()
                            rows = sh._rows(x, u, p, r)
                            t1 = pc()
                            load(kern, lay, rows, u, None)
                            t2 = pc()
                            res = kern.solve_raw()
                            t3 = pc()
                        except HcbfErrorAlias:
                            continue
                        if res[1] is None:
                            continue
                        lim = sh.limits
                        lo, hi = (None, None) if lim is None else (lim.lower, lim.upper)
                        cert = verdict.kernel_certificate(kern, res[1], rows, lo, hi, u, sh._tol)
                        t4 = pc()
                        verdict.kernel(sh, kern, res, cert, rows, u, None, "", sh.backend_name)
                        t5 = pc()
                        vals = {"rows": t1 - t0, "load": t2 - t1, "solve": t3 - t2, "certificate": t4 - t3,
                                "verdict": t5 - t4}
                    t6 = pc()
                    try:
                        sh.step(*a)
                    except HcbfErrorAlias:
                        continue
                    vals["step"] = pc() - t6
                    for k, v in vals.items():
                        ph.setdefault(k, []).append(v)
            step = np.median(ph.pop("step")) / 1e3
            cells = ", ".join(f"{k} {np.median(v) / 1e3:.1f}" for k, v in ph.items())
            out.append(f"| {label} | `{be}` | {step:.1f} | {cells} |")
    return "\n".join(out)


NATIVE_BACKENDS = ("daqp_native", "osqp_native")
NATIVE_BEGIN = "<!-- bench_shield:native:begin -->"
NATIVE_END = "<!-- bench_shield:native:end -->"


def native_table(rounds: int, n: int, quick: bool, kinds_wanted: int | None = None) -> str:
    """daqp_native / osqp_native against casadi_daqp per row kind, as markdown (see the docstring)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    clock = time.perf_counter_ns
    configs = []
    for label, kw, src, args in kinds()[:kinds_wanted]:
        shields = {"casadi_daqp": Shield(src, backend="casadi_daqp", **kw)}
        for be in NATIVE_BACKENDS:
            shields[be] = Shield(src, backend=be, **kw)
            general = Shield(src, backend=be, **kw)
            general._fused = None  # rows in Python and the kernel: the native step before fused_native
            shields[be + ":general"] = general
        ok = []
        active = 0
        for a in args[:n]:
            try:
                sols = [sh.step(*a) for sh in shields.values()]
            except HcbfErrorAlias:
                continue
            if all(sol.status.name == "OPTIMAL" for sol in sols):
                ok.append(a)
                active += bool(sols[0].active_rows)
        for sh in shields.values():
            f = sh._fused
            if f is not None and hasattr(f, "fallbacks"):
                f.fallbacks.clear()
        configs.append((label, shields, ok, len(args[:n]) - len(ok), active / max(1, len(ok))))
    reps = 1 if quick else 3
    meds: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for label, shields, ok, _, _ in configs:
            for be, sh in shields.items():
                ts = []
                for _ in range(reps):
                    for a in ok:
                        t0 = clock()
                        sh.step(*a)
                        ts.append(clock() - t0)
                meds.setdefault((label, be), []).append(float(np.median(ts)) / 1e3)
    cols = [f"`{be}`{' general path' if be.endswith(':general') else ''}".replace(":general", "")
            for be in ("daqp_native", "daqp_native:general", "osqp_native", "osqp_native:general")]
    head = " | ".join(f"{c} (us, x casadi_daqp)" for c in cols)
    lines = [f"| row sources | `casadi_daqp` fused (us) | {head} |", "|---|---|" + "---|" * len(cols)]
    for label, shields, ok, dropped, active in configs:
        base = meds[(label, "casadi_daqp")]
        cells = [f"{np.median(base):.1f} ({min(base):.1f}-{max(base):.1f})"]
        for be in ("daqp_native", "daqp_native:general", "osqp_native", "osqp_native:general"):
            tm = meds[(label, be)]
            ratios = [t / b for t, b in zip(tm, base)]
            f = shields[be]._fused
            fb = sum(f.fallbacks.values()) if f is not None and hasattr(f, "fallbacks") else 0
            note = f", {fb} of {rounds * reps * len(ok)} steps on the general path" if fb else ""
            cells.append(f"{np.median(tm):.1f}: **{np.median(ratios):.2f} x** ({min(ratios):.2f}-"
                         f"{max(ratios):.2f}){note}")
        drop = f", {dropped} states not OPTIMAL on every route left out" if dropped else ""
        lines.append(f"| {label} (a row active at {100 * active:.0f} % of the states{drop}) | "
                     + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Medians per step over each kind's states x {reps} passes (of the first {n} states of its "
                 f"pool, those every route solves OPTIMAL), {rounds} interleaved rounds: the median of the "
                 "rounds' medians, in brackets the rounds' range; ratios to `casadi_daqp`'s fused step of "
                 "the same round. `general path`: the same backend with the compiled rows switched off "
                 "(rows in Python, the kernel, the certificate), which is how every native step ran before "
                 f"`hcbf_qp.fused_native`. Python {platform.python_version()}, {os.cpu_count()} cores shared"
                 f" (load average {os.getloadavg()[0]:.1f} at the end).")
    return "\n".join(lines)


def native_profile(n: int) -> str:
    """Where a daqp_native / osqp_native step goes, fused and on its general path (us, medians).

    Fused: the compiled call (parameters checked and packed, the rows' trigger, the solver's
    update, solve and reading, and where the shape needs it the compiled certificate, the outputs
    unpacked), of it the packing, the rows' trigger, the solver and the certificate alone (each
    timed again on the same data), the verdict (certificate or its reading, and the Solution), the
    whole step. General path (rows in Python and the kernel, as every native step ran before
    ``hcbf_qp.fused_native``): the rows, writing them into the kernel, its solve, the
    certificate, the verdict, the step. Medians of phases do not add up to the median of a
    step whose solve time is bimodal (an inactive row stops at OSQP's first check, an active one
    later), so each row also gives the median of the step's remainder (the call less the
    phases, per step).
    """
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    from hcbf_qp.fused_rows import FusedRowsQP
    from hcbf_qp.shield import verdict
    from hcbf_qp.shield.assemble import load

    _values = FusedRowsQP._values  # the parameter packing both fused steps use

    pc = time.perf_counter_ns
    out = ["| row sources | backend | route | step (us) | phases (us, medians) |", "|---|---|---|---|---|"]
    all_kinds = kinds()
    for label, kw, src, args in [all_kinds[i] for i in (0, 1, 4, 6)]:
        for be in NATIVE_BACKENDS:
            fused = Shield(src, backend=be, **kw)
            general = Shield(src, backend=be, **kw)
            general._fused = None
            f = fused._fused
            solve = f._daqp if f.solver == "daqp" else f._osqp
            cert = f._cert_run if f.certificate is not None else None
            ph: dict[str, dict[str, list[int]]] = {"fused": {}, "general path": {}}
            saved = sys.stdout
            sys.stdout = DISCARD  # OSQP's polishing note on the general path
            try:
                for _ in range(3):
                    for a in args[:n]:
                        x, u, p, r = a
                        try:
                            t0 = pc()
                            o = f(x, u, p, r, None)
                            t1 = pc()
                            if o is None or fused._fused_verdict(fused, o, u, None) is None:
                                continue
                            t2 = pc()
                            vals = x + u
                            _values(f, vals, p, f._pspec)
                            _values(f, vals, r, f._rspec)
                            f._pack(f._zin_mv, 0, *vals)
                            t3 = pc()
                            f._run()
                            t4 = pc()
                            solve()
                            t5 = pc()
                            if cert is not None:
                                cert()
                            t6 = pc()
                            fused.step(*a)
                            t7 = pc()
                        except HcbfErrorAlias:
                            continue
                        phases = [("compiled call", t1 - t0), ("of it the parameters packed", t3 - t2),
                                  ("the rows' trigger", t4 - t3),
                                  ("the solver's update, solve and reading", t5 - t4)]
                        if cert is not None:
                            phases.append(("the compiled certificate", t6 - t5))
                        phases.append(("the rest of the call", (t1 - t0) - (t6 - t2)))
                        phases += [("verdict", t2 - t1), ("step", t7 - t6)]
                        for k, v in phases:
                            ph["fused"].setdefault(k, []).append(v)
                for _ in range(3):  # the general path in its own loop: interleaved, it evicts the
                    for a in args[:n]:  # fused step's data from the caches (a slower fused step)
                        x, u, p, r = a
                        kern, lay = general._kernel, general._layout
                        lim = general.limits
                        lo, hi = (None, None) if lim is None else (lim.lower, lim.upper)
                        try:
                            t0 = pc()
                            rows = general._rows(x, u, p, r)
                            t1 = pc()
                            load(kern, lay, rows, u, None)
                            t2 = pc()
                            res = kern.solve_raw()
                            t3 = pc()
                            if res[1] is None:
                                continue
                            c = verdict.kernel_certificate(kern, res[1], rows, lo, hi, u, general._tol)
                            t4 = pc()
                            verdict.kernel(general, kern, res, c, rows, u, None, "", general.backend_name)
                            t5 = pc()
                            general.step(*a)
                            t6 = pc()
                        except HcbfErrorAlias:
                            continue
                        for k, v in (("rows", t1 - t0), ("load", t2 - t1), ("solve", t3 - t2),
                                     ("certificate", t4 - t3), ("verdict", t5 - t4), ("step", t6 - t5)):
                            ph["general path"].setdefault(k, []).append(v)
            finally:
                sys.stdout = saved
            for route, d in ph.items():
                if not d:
                    continue
                step = np.median(d.pop("step")) / 1e3
                cells = ", ".join(f"{k} {np.median(v) / 1e3:.1f}" for k, v in d.items())
                out.append(f"| {label} | `{be}` | {route} | {step:.1f} | {cells} |")
    out.append("")
    out.append(f"The first {n} states of each pool x 3 passes; perf_counter_ns around each phase (the "
               "machine is shared: read the phases against each other). Python "
               f"{platform.python_version()}, load average {os.getloadavg()[0]:.1f} at the end.")
    return "\n".join(out)


def write_block(path: str, begin: str, end: str, cmd: str, table: str) -> None:
    from hcbf_qp.atomic import write_text

    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise SystemExit(f"{path} has no {begin} ... {end} block")
    write_text(path, text[:i] + f"{begin}\n<!-- written by `{cmd}` -->\n{table}\n" + text[j:])


def write_readme(table: str) -> None:
    from hcbf_qp.atomic import write_text

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    i, j = text.find(README_BEGIN), text.find(README_END)
    if i < 0 or j < i:
        raise SystemExit(f"README.md has no {README_BEGIN} ... {README_END} block")
    cmd = "python benchmarks/bench_shield.py --kinds --repeat 3 --write-readme"
    block = f"{README_BEGIN}\n<!-- written by `{cmd}` -->\n{table}\n"
    write_text(path, text[:i] + block + text[j:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--backends", nargs="*", default=None)
    ap.add_argument("--kinds", action="store_true", help="every row-source kind (see above)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds of --kinds")
    ap.add_argument("--states", type=int, default=1000, help="states per kind of --kinds")
    ap.add_argument("--write-readme", action="store_true", help="write the --kinds table into README.md")
    ap.add_argument("--native", action="store_true",
                    help="daqp_native and osqp_native against casadi_daqp per row kind (see above)")
    ap.add_argument("--native-profile", action="store_true",
                    help="where a native step goes, fused and general (--write-readme: docs/speed-native.md)")
    ap.add_argument("--breakdown", action="store_true",
                    help="where each kind's step goes (with --write-readme: into docs/speed-shield.md)")
    args = ap.parse_args()
    if args.breakdown:
        table = breakdown_table(min(args.states, 400))
        print(table)
        if args.write_readme:
            root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
            write_block(os.path.join(root, "docs", "speed-shield.md"),
                        "<!-- bench_shield:breakdown:begin -->", "<!-- bench_shield:breakdown:end -->",
                        "python benchmarks/bench_shield.py --breakdown --write-readme", table)
        return
    if args.native_profile:
        table = native_profile(min(args.states, 400))
        print(table)
        if args.write_readme:
            root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
            write_block(os.path.join(root, "docs", "speed-native.md"),
                        "<!-- bench_shield:native-profile:begin -->",
                        "<!-- bench_shield:native-profile:end -->",
                        "python benchmarks/bench_shield.py --native-profile --write-readme", table)
        return
    if args.native:
        table = native_table(args.repeat, args.states, args.quick)
        print(table)
        if args.write_readme:
            root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
            write_block(os.path.join(root, "README.md"), NATIVE_BEGIN, NATIVE_END,
                        "python benchmarks/bench_shield.py --native --repeat 3 --write-readme", table)
        return
    if args.kinds:
        print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
        table = kinds_table(args.repeat, args.states, args.quick)
        print(table)
        if args.write_readme:
            write_readme(table)
        return
    names = args.backends or list(solvers.available_backends())
    cases = random_cases(1000, seed=0)
    args_list = [
        (list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
         {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
        for c in cases
    ]
    law = circle().law(K=1.0, C=1.0, alpha_max=2.0)
    clock = time.perf_counter_ns
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"timer overhead (included): {timer_overhead():.0f} ns; paper's one-row problem, 2 inputs\n")
    print("| backend | step median (us) | step p99 (us) | bare qpsolvers solve median (us) | ratio | steps |")
    print("|---|---|---|---|---|---|")
    for name in names:
        sh = Shield(law, backend=name)
        be = sh._backend
        fast_backend = name in ("closed_form", "casadi_daqp", "casadi_qpoases")
        reps = (3 if args.quick else 20) if fast_backend else (1 if args.quick else 3)
        bare = isinstance(be, QpsolversBackend)
        if bare:
            import qpsolvers

            probs = [sh.build(*a).to_qpsolvers() for a in args_list]
            opts = dict(be.options)
        for a in args_list[:50]:
            sh.step(*a)  # warm up
        ts, tb = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(reps):
                for k, a in enumerate(args_list):
                    t0 = clock()
                    sh.step(*a)
                    ts.append(clock() - t0)
                    if bare:
                        saved = sys.stdout
                        sys.stdout = DISCARD  # OSQP's polishing note goes to Python's stdout
                        try:
                            t0 = clock()
                            qpsolvers.solve_problem(probs[k], be.solver, **opts)
                            tb.append(clock() - t0)
                        finally:
                            sys.stdout = saved
        t = np.array(ts) / 1e3
        line = f"| {name} | {np.median(t):.2f} | {np.percentile(t, 99):.2f} | "
        if bare:
            b = np.array(tb) / 1e3
            line += f"{np.median(b):.2f} | {np.median(t) / np.median(b):.2f} |"
        else:
            line += "- | - |"
        print(line + f" {t.size} |")


if __name__ == "__main__":
    main()

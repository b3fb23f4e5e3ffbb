"""Per-call speed of every installed QP backend on the paper's 2-variable, 1-row QP.

    python benchmarks/bench_solvers.py                 # ~1 min
    python benchmarks/bench_solvers.py --quick         # ~10 s
    python benchmarks/bench_solvers.py --backends daqp_native casadi_daqp closed_form
    python benchmarks/bench_solvers.py --osqp-anatomy [--write-docs]   # where osqp_native's solve goes

``--osqp-anatomy``: OSQP's own cost on the shield's one-row QP (``P = 2I``), through the compiled
solver object ``osqp_native`` uses, in two streams: the random states of ``bench_shield.py`` and
the smooth trajectory below (a control loop, where a warm start could help). The row as the
shield equilibrates it (``max(|a|, |b|) = 1``) or scaled to unit curvature (``|a| = 1``, what
``hcbf_qp.fused_native`` gives OSQP). Per setting: update + solve + reading the answer, the
iterations, and how many answers the shield's certificate accepts at ``osqp_native``'s
tolerance (ten times 1e-6, on the equilibrated row, the multiplier scaled back) and how many are
exact (1e-12 relative to the closed form); then the cost of each part (the updates, an ADMM
iteration, reading the solution). Then the shields of ``bench_shield.py --native`` with limits,
a soft row or two rows, per setting of their compiled route: the whole step against
``casadi_daqp``'s in the same round, the iterations, the steps certified on the compiled route and
the answers exact (1e-12 relative to ``casadi_daqp``'s). ``--write-docs`` writes both into
docs/speed-native.md.

The QP is the paper's law as a QP (eq. 9): minimise 1/2 |u_b|^2 subject to
w . u_b <= q - i - j, with w, i, q, j the scaled terms of ``paper.proposed_law`` along a
trajectory (the vehicle circling the desired point across the region boundary, the
radius breathing), so the data change on every call, smoothly, as in a control loop.
About half the steps have the row active.

Columns
-------
solve: ``backend.solve(problem)`` on a pre-built QPProblem, perf_counter_ns around each
call; median and 99th percentile in microseconds (the timer's own cost, printed in the
header, is included).

build+solve: ``QPProblem(P, q, G, h)`` from raw arrays plus ``backend.solve``: what a
caller pays end to end.

bare qpsolvers (qpsolvers-based backends only), measured interleaved with ours in the
same run, with the same options:
  * bare solve: ``qpsolvers.solve_problem(problem, solver, **options)`` on a pre-built
    ``qpsolvers.Problem``; solve ratio = median(solve) / median(bare solve);
  * bare build+solve: ``qpsolvers.Problem(P, q, G, h)`` plus the call; e2e ratio =
    median(build+solve) / median(bare build+solve). Target <= 1.3.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings

import numpy as np

from hcbf_qp import paper
from hcbf_qp.fused_native import ONE_ROW_OSQP_SETTINGS
from hcbf_qp.qp import QPProblem
from hcbf_qp.solvers import available_backends, get_backend
from hcbf_qp.solvers._qpsolvers import QpsolversBackend
from hcbf_qp.solvers.base import DISCARD

SLOW = {"highs", "osqp", "clarabel"}


def paper_data(n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Raw (P, q, G, h) of the paper's QP along a trajectory."""
    out = []
    x_h = np.array([0.3, -0.2])
    for k in range(n):
        t = 0.01 * k
        alpha = 0.6 + 0.2 * math.sin(0.7 * t)
        radius = alpha * (0.6 + 0.6 * (0.5 + 0.5 * math.sin(1.3 * t)))  # in and out of the region
        x_a = x_h + radius * np.array([math.cos(2.1 * t), math.sin(2.1 * t)])
        law = paper.proposed_law(
            x_a=x_a, x_h=x_h, alpha=alpha, alpha_dot=0.14 * math.cos(0.7 * t),
            xh_dot=np.array([0.2 * math.cos(t), 0.1]), u_c=np.array([0.8 * math.cos(0.5 * t), 0.5]),
            K=1.0, C=0.1, alpha_max=1.0,
        )
        w = law.w
        if float(w @ w) == 0.0:
            continue
        out.append((np.eye(2), np.zeros(2), w.reshape(1, 2), np.array([law.q - law.i - law.j])))
    return out


def timer_overhead(n: int = 20000) -> float:
    clock = time.perf_counter_ns
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        t0 = clock()
        ts[k] = clock() - t0
    return float(np.median(ts))


def time_solve(backend, problems, calls: int, qps=None) -> tuple[np.ndarray, np.ndarray | None]:
    """``backend.solve`` on pre-built problems, and (interleaved) the bare call on ``qps``."""
    import qpsolvers

    clock = time.perf_counter_ns
    ts = np.empty(calls, dtype=np.int64)
    bare = np.empty(calls, dtype=np.int64) if qps is not None else None
    m = len(problems)
    solve = backend.solve
    solver = getattr(backend, "solver", None)
    options = dict(getattr(backend, "options", {}))
    solve_problem = qpsolvers.solve_problem
    for k in range(calls):
        p = problems[k % m]
        t0 = clock()
        solve(p)
        ts[k] = clock() - t0
        if bare is not None:
            qp = qps[k % m]
            t0 = clock()
            solve_problem(qp, solver, **options)
            bare[k] = clock() - t0
    return ts, bare


def time_end_to_end(backend, data, calls: int, bare: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """build+solve, and (interleaved) the bare qpsolvers call with the same options."""
    import qpsolvers

    clock = time.perf_counter_ns
    ours = np.empty(calls, dtype=np.int64)
    theirs = np.empty(calls, dtype=np.int64) if bare else None
    m = len(data)
    solve = backend.solve
    solver = getattr(backend, "solver", None)
    options = dict(getattr(backend, "options", {}))
    Problem = qpsolvers.Problem
    solve_problem = qpsolvers.solve_problem
    for k in range(calls):
        P, q, G, h = data[k % m]
        t0 = clock()
        solve(QPProblem(P, q, G, h))
        ours[k] = clock() - t0
        if theirs is not None:
            t0 = clock()
            solve_problem(Problem(P, q, G, h), solver, **options)
            theirs[k] = clock() - t0
    return ours, theirs


def us(ts: np.ndarray, pct: float) -> float:
    return float(np.percentile(ts, pct)) / 1e3


_OSQP_BASE = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000, "verbose": False}
_COLD = {"warm_starting": False, "adaptive_rho_interval": 25}
_MAIN_HARD = {"scaling": 0, "eps_abs": 1e-6, "eps_rel": 1e-6, "check_termination": 5}
_ONE = dict(ONE_ROW_OSQP_SETTINGS)
_FIXED = {"scaling": 0, "rho": 2.0, "adaptive_rho": 0, "eps_abs": 1e-6, "eps_rel": 1e-6,
          "check_termination": 5}
OSQP_SETTINGS: tuple[tuple[str, bool, dict], ...] = (
    ("osqp_native's own (its general path): Ruiz scaling, rho 0.1 adapted every 25 iterations, eps 1e-9, "
     "checks every 25, polished", False, _COLD),
    ("before: the compiled route of hard rows: no scaling, eps 1e-6, checks every 5", False,
     {**_COLD, **_MAIN_HARD}),
    ("the same, the row at unit curvature", True, {**_COLD, **_MAIN_HARD}),
    ("unit row, rho 2 fixed (over-relaxation 1.6)", True, {**_COLD, **_FIXED}),
    ("unit row, rho 2 fixed, alpha 1", True, {**_COLD, **_FIXED, "alpha": 1.0}),
    ("unit row, rho 2, alpha 1, unpolished", True, {**_COLD, **_FIXED, "alpha": 1.0, "polishing": False}),
    ("unit row, rho 2, alpha 1, sigma 1e-12, unpolished", True,
     {**_COLD, **_FIXED, "alpha": 1.0, "polishing": False, "sigma": 1e-12}),
    ("**now**: the same, checks every iteration (`ONE_ROW_OSQP_SETTINGS`)", True, {**_COLD, **_ONE}),
    ("now, polished", True, {**_COLD, **_ONE, "polishing": True}),
    ("now, checks every 5 iterations", True, {**_COLD, **_ONE, "check_termination": 5}),
    ("now, rho 1.8", True, {**_COLD, **_ONE, "rho": 1.8}),
    ("now, rho 2.2", True, {**_COLD, **_ONE, "rho": 2.2}),
    ("now, rho adapted every 25 iterations", True, {**_COLD, **_ONE, "adaptive_rho": 1}),
    ("now, warm start from the previous answer", True, {**_COLD, **_ONE, "warm_starting": True}),
    ("now, the row as equilibrated (not at unit curvature)", False, {**_COLD, **_ONE}),
)
"""``--osqp-anatomy``'s one-row settings: ``(label, row at unit curvature, settings)``, each on top of
eps 1e-9, polishing, checks every 25 iterations, OSQP's Ruiz scaling, unless it says otherwise."""


def _shield_rows(n: int) -> tuple[list[tuple[np.ndarray, float]], list[tuple[np.ndarray, float]]]:
    """The equilibrated rows (g, h) of the random-state pool and of the smooth trajectory."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    from hcbf_qp.shield import Shield
    from hcbf_qp.shield.assemble import row_scale

    _, kw, src, args = kinds()[0]
    sh = Shield(src, backend="daqp_native", **kw)
    pool = []
    for a in args[:n]:
        p = sh.build(*a)
        pool.append((np.array(p.G[0]), float(p.h[0])))
    traj = []
    for _P, _q, G, h in paper_data(n):
        sc = row_scale(G[0].tolist(), float(h[0]))
        traj.append((G[0] / sc, float(h[0]) / sc))
    return pool, traj


def _dense_row(g: np.ndarray):
    """The row as a CSC matrix with both entries stored (a zero too), so any later row fits."""
    import scipy.sparse as spa

    return spa.csc_matrix((np.array(g, dtype=float), np.array([0, 0]), np.array([0, 1, 2])), shape=(1, 2))


def _osqp_stream(rows, settings: dict, reps: int, unit: bool):
    """update + solve + read per call (ns), iterations, certified and exact shares.

    ``unit``: OSQP gets the row divided by ``|a|`` (unit curvature for ``P = 2I``), and its
    multiplier is divided by ``|a|`` back before the certificate, which judges the equilibrated
    row, as :mod:`hcbf_qp.fused_native` does.
    """
    import osqp
    import scipy.sparse as spa

    from hcbf_qp.certificate import _certify_row

    P = spa.csc_matrix(np.triu(2.0 * np.eye(2)))
    data = []
    for g, h in rows:
        nrm = float(np.linalg.norm(g)) if unit else 1.0
        nrm = nrm if nrm > 0.0 else 1.0
        data.append((g, h, g / nrm, h / nrm, nrm))
    solver = osqp.OSQP()
    solver.setup(P=P, q=np.zeros(2), A=_dense_row(data[0][2]), l=np.array([-1e30]),
                 u=np.array([data[0][3]]), **{**_OSQP_BASE, **settings})
    raw = solver._solver
    info, sol = raw.info, raw.solution
    u = np.zeros(1)
    ax = np.zeros(2)
    clock = time.perf_counter_ns
    ts, its = [], []
    cert = exact = 0
    Pl = [[2.0, 0.0], [0.0, 2.0]]
    saved = sys.stdout
    sys.stdout = DISCARD  # OSQP's polishing note
    try:
        for _ in range(reps):
            for g, h, go, ho, nrm in data:
                ax[:] = go
                u[0] = ho
                t0 = clock()
                raw.update_data_vec(None, None, u)
                raw.update_data_mat(None, None, ax, None)
                raw.solve()
                status = info.status_val
                x, y = sol.x, sol.y
                ts.append(clock() - t0)
                its.append(info.iter)
                xl = x.tolist()
                lam = float(y[0]) / nrm
                if status == 1 and _certify_row(Pl, [0.0, 0.0], xl, g.tolist(), h, lam, 1e-5).ok:
                    cert += 1
                xe = g * (h / float(g @ g)) if h < 0 else np.zeros(2)
                exact += bool(np.abs(x - xe).max() <= 1e-12 * max(1.0, float(np.abs(xe).max())))
    finally:
        sys.stdout = saved
    n = len(ts)
    return np.array(ts), np.array(its), cert / n, exact / n


def _osqp_parts(rows, reps: int) -> list[tuple[str, float]]:
    """Median cost (us) of each part of one solve of the compiled route's one row (its settings)."""
    import osqp
    import scipy.sparse as spa

    unit = []
    for g, h in rows:
        nrm = float(np.linalg.norm(g))
        nrm = nrm if nrm > 0.0 else 1.0
        unit.append((g / nrm, h / nrm))

    def setup(**extra):
        s = osqp.OSQP()
        g0, h0 = unit[0]
        s.setup(P=spa.csc_matrix(np.triu(2.0 * np.eye(2))), q=np.zeros(2), A=_dense_row(g0),
                l=np.array([-1e30]), u=np.array([h0]), **{**_OSQP_BASE, **_COLD, **_ONE, **extra})
        return s._solver

    clock = time.perf_counter_ns
    raw = setup()
    info, sol = raw.info, raw.solution
    u = np.zeros(1)
    ax = np.zeros(2)
    parts: dict[str, list[int]] = {}
    saved = sys.stdout
    sys.stdout = DISCARD
    try:
        for _ in range(reps):
            for g, h in unit:
                ax[:] = g
                u[0] = h
                t0 = clock()
                raw.update_data_vec(q=None, l=None, u=u)
                t1 = clock()
                raw.update_data_vec(None, None, u)
                t2 = clock()
                raw.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
                t3 = clock()
                raw.update_data_mat(None, None, ax, None)
                t4 = clock()
                raw.solve()
                t5 = clock()
                _ = raw.info.status_val
                _ = (raw.solution.x, raw.solution.y)
                t6 = clock()
                _ = info.status_val
                _ = (sol.x, sol.y)
                t7 = clock()
                for k, v in (("update_data_vec (u), keywords", t1 - t0),
                             ("update_data_vec (u), positional", t2 - t1),
                             ("update_data_mat (A: refactor), keywords", t3 - t2),
                             ("update_data_mat (A: refactor), positional", t4 - t3),
                             ("solve (1 or 2 iterations, unpolished)", t5 - t4),
                             ("reading status, x and y through `raw.info` / `raw.solution`", t6 - t5),
                             ("the same through the wrappers kept from the set-up", t7 - t6)):
                    parts.setdefault(k, []).append(v)
        # an ADMM iteration: solves of exactly N iterations (no termination check, no polishing)
        per_n = {}
        for n_it in (25, 100):
            r = setup(max_iter=n_it, check_termination=0)
            ts = []
            for g, h in unit:
                ax[:] = g
                u[0] = h
                r.update_data_vec(None, None, u)
                r.update_data_mat(None, None, ax, None)
                t0 = clock()
                r.solve()
                ts.append(clock() - t0)
            per_n[n_it] = float(np.median(ts))
    finally:
        sys.stdout = saved
    out = [(k, float(np.median(v)) / 1e3) for k, v in parts.items()]
    slope = (per_n[100] - per_n[25]) / 75
    out.append(("one ADMM iteration (slope of 25 -> 100 fixed iterations)", slope / 1e3))
    out.append(("a solve's fixed part (25 iterations less 25 x the slope)", (per_n[25] - 25 * slope) / 1e3))
    return out


def osqp_anatomy(n: int, reps: int) -> str:
    """The --osqp-anatomy tables (see the module docstring), as markdown."""
    pool, traj = _shield_rows(n)
    lines = ["| OSQP settings (one row) | stream | update + solve + read, median (p90) us | iterations "
             "median (max) | certified | exact to 1e-12 |", "|---|---|---|---|---|---|"]
    got: dict[tuple[str, str], list] = {}
    for _ in range(reps):  # interleaved: every setting once per round
        for label, unit, st in OSQP_SETTINGS:
            for sname, rows in (("random states", pool), ("trajectory", traj)):
                got.setdefault((label, sname), []).append(_osqp_stream(rows, st, 1, unit))
    for label, _unit, _st in OSQP_SETTINGS:
        for sname in ("random states", "trajectory"):
            runs = got[(label, sname)]
            ts = np.concatenate([r[0] for r in runs])
            its = np.concatenate([r[1] for r in runs])
            c = float(np.mean([r[2] for r in runs]))
            e = float(np.mean([r[3] for r in runs]))
            t50, t90 = np.median(ts) / 1e3, np.percentile(ts, 90) / 1e3
            lines.append(f"| {label} | {sname} | {t50:.1f} ({t90:.1f}) | {np.median(its):.0f} ({its.max()}) "
                         f"| {100 * c:.1f} % | {100 * e:.1f} % |")
    lines += ["", "| part of one solve (the compiled route's one row, random states) | median us |",
              "|---|---|"]
    for k, v in _osqp_parts(pool, reps):
        lines.append(f"| {k} | {v:.2f} |")
    lines += ["", *osqp_kinds(min(n, 500), reps)]
    import osqp

    lines.append("")
    lines.append(f"One row: {n} states per stream x {reps} interleaved rounds. Shields: the first "
                 f"{min(n, 500)} states of each kind's pool that `casadi_daqp` solves OPTIMAL, x 2 passes x "
                 f"{reps} rounds, medians; `exact`: to 1e-12 relative to `casadi_daqp`'s answer. osqp "
                 f"{osqp.__version__}, Python {platform.python_version()}, {os.cpu_count()} cores shared "
                 f"(load average {os.getloadavg()[0]:.1f} at the end).")
    return "\n".join(lines)


KIND_VARIANTS: tuple[tuple[str, str], ...] = (
    ("backend", "osqp_native's own settings (Ruiz scaling, rho 0.1 adapted, eps 1e-9, polished)"),
    ("unit_polished", "every row and bound at unit curvature (1/2), rho 2 (adapted every 50 iterations), "
     "alpha 1.6, checks every 5, polished"),
    ("unit", "the same, unpolished"),
    ("now", "**now**: the rows' curvature shared (1/(2r) each), the bounds' 1/8, unpolished"),
    ("now_fixed", "now, rho never adapted"),
    ("now_alpha1", "now, alpha 1 (1.6 for the l2-soft kind)"),
    ("now_polished", "now, polished"),
)
"""``--osqp-anatomy``'s settings of the shields' compiled route (``hcbf_qp.fused_native``)."""


def _kind_shield(src, kw, variant: str):
    """An osqp_native shield whose compiled route has ``variant``'s settings."""
    import hcbf_qp.fused_native as fn
    from hcbf_qp.shield import Shield

    dicts = (fn.HARD_ROW_OSQP_SETTINGS, fn.SOFT_ROW_OSQP_SETTINGS)
    saved = [dict(d) for d in dicts]
    knobs = (fn.BOUND_SCALE, fn.SHARE_ROW_CURVATURE)
    try:
        if variant == "backend":
            for d in dicts:
                d.clear()
        elif variant in ("unit", "unit_polished"):
            fn.BOUND_SCALE, fn.SHARE_ROW_CURVATURE = 1.0, False
            for d in dicts:
                d.update(alpha=1.6, polishing=variant == "unit_polished")
        elif variant == "now_fixed":
            for d in dicts:
                d["adaptive_rho"] = 0
        elif variant == "now_alpha1":
            fn.HARD_ROW_OSQP_SETTINGS["alpha"] = 1.0
            fn.SOFT_ROW_OSQP_SETTINGS["alpha"] = 1.6
        elif variant == "now_polished":
            for d in dicts:
                d["polishing"] = True
        return Shield(src, backend="osqp_native", **kw)
    finally:
        for d, sv in zip(dicts, saved):
            d.clear()
            d.update(sv)
        fn.BOUND_SCALE, fn.SHARE_ROW_CURVATURE = knobs


def osqp_kinds(n: int, reps: int) -> list[str]:
    """The shields' table of --osqp-anatomy (see the module docstring), as markdown lines."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from _shield_problems import kinds

    from hcbf_qp.errors import HcbfError
    from hcbf_qp.shield import Shield

    clock = time.perf_counter_ns
    table = []
    cases = kinds()[4:]
    label, kw, src, args = cases[2]  # two rows in limits, the first soft (l1): the tests' l1 kind
    cases.append((f"{label}, the first soft (l1)", {**kw, "soft": {src[0].name: 30.0}, "slack_kind": "l1"},
                  src, args))
    for label, kw, src, args in cases:
        base = Shield(src, backend="casadi_daqp", **kw)
        ok = []
        for a in args[:n]:
            try:
                sol = base.step(*a)
            except HcbfError:
                continue
            if sol.status.name == "OPTIMAL":
                ok.append((a, sol.u_b))
        shields = {v: _kind_shield(src, kw, v) for v, _ in KIND_VARIANTS}
        stats = {}
        saved = sys.stdout
        sys.stdout = DISCARD
        try:
            for v, sh in shields.items():
                f = sh._fused
                its, fused, exact = [], 0, 0
                for a, want in ok:
                    try:
                        sol = sh.step(*a)
                    except HcbfError:
                        continue
                    its.append(f._info.iter)
                    fused += sol.message == "fused"
                    exact += bool(np.abs(sol.u_b - want).max() <= 1e-12 * max(1.0, float(np.abs(want).max())))
                stats[v] = (np.array(its), fused / len(ok), exact / len(ok))
            meds: dict[str, list[float]] = {}
            for _ in range(reps):
                for v, sh in (("casadi_daqp", base), *shields.items()):
                    ts = []
                    for _ in range(2):
                        for a, _want in ok:
                            t0 = clock()
                            try:
                                sh.step(*a)
                            except HcbfError:
                                pass
                            ts.append(clock() - t0)
                    meds.setdefault(v, []).append(float(np.median(ts)) / 1e3)
        finally:
            sys.stdout = saved
        table.append((label, ok, stats, meds))
    out = ["| shield | compiled route's OSQP settings | step, median us (x casadi_daqp) | iterations median "
           "(max) | on the compiled route | exact to 1e-12 |", "|---|---|---|---|---|---|"]
    for label, _ok, stats, meds in table:
        b = meds["casadi_daqp"]
        for v, desc in KIND_VARIANTS:
            its, fused, exact = stats[v]
            ratios = [t / x for t, x in zip(meds[v], b)]
            out.append(f"| {label} | {desc} | {np.median(meds[v]):.1f} ({np.median(ratios):.2f} x) | "
                       f"{np.median(its):.0f} ({its.max()}) | {100 * fused:.1f} % | {100 * exact:.1f} % |")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="calls per backend (default 5000)")
    parser.add_argument("--slow-calls", type=int, default=1000, help="calls for highs/osqp/clarabel")
    parser.add_argument("--backends", nargs="*", default=None, help="subset (default: all installed)")
    parser.add_argument("--quick", action="store_true", help="1000 calls, 200 for the slow backends")
    parser.add_argument("--osqp-anatomy", action="store_true", help="where osqp_native's solve goes (above)")
    parser.add_argument("--write-docs", action="store_true",
                        help="write --osqp-anatomy into docs/speed-native.md")
    args = parser.parse_args(argv)
    if args.osqp_anatomy:
        table = osqp_anatomy(300 if args.quick else 1000, 1 if args.quick else 3)
        print(table)
        if args.write_docs:
            from hcbf_qp.atomic import write_text

            path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs",
                                "speed-native.md")
            begin, end = "<!-- bench_solvers:osqp:begin -->", "<!-- bench_solvers:osqp:end -->"
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
            i, j = text.find(begin), text.find(end)
            if i < 0 or j < i:
                raise SystemExit(f"{path} has no {begin} ... {end} block")
            cmd = "python benchmarks/bench_solvers.py --osqp-anatomy --write-docs"
            write_text(path, text[:i] + f"{begin}\n<!-- written by `{cmd}` -->\n{table}\n" + text[j:])
        return
    if args.quick:
        args.calls, args.slow_calls = 1000, 200
    names = args.backends or list(available_backends())
    import qpsolvers

    data = paper_data(2000)
    problems = [QPProblem(P, q, G, h) for P, q, G, h in data]
    qps = [qpsolvers.Problem(P, q, G, h) for P, q, G, h in data]
    overhead = timer_overhead()
    active = sum(1 for p in problems if get_backend("closed_form").solve(p).message == "row active")
    rows = []
    saved = sys.stdout
    for name in names:
        backend = get_backend(name)
        calls = args.slow_calls if name in SLOW else args.calls
        bare = isinstance(backend, QpsolversBackend)
        sys.stdout = DISCARD  # bare OSQP prints its polishing message
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                time_solve(backend, problems, min(200, calls), qps if bare else None)  # warm-up
                solve_ts, bare_solve = time_solve(backend, problems, calls, qps if bare else None)
                e2e, theirs = time_end_to_end(backend, data, calls, bare)
        finally:
            sys.stdout = saved
        rows.append((name, backend.kind, calls, solve_ts, bare_solve, e2e, theirs))
    print(f"# QP backends on the paper's 2-variable 1-row QP ({len(problems)} states, "
          f"{100 * active / len(problems):.0f} % with the row active)")
    print()
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"{os.cpu_count()} cores; perf_counter_ns timer overhead {overhead:.0f} ns per call (included)")
    cli = " ".join(argv if argv is not None else sys.argv[1:])
    print(f"command: python benchmarks/bench_solvers.py {cli}")
    print()
    print("| backend | kind | calls | solve median (us) | solve p99 (us) | bare solve median (us) "
          "| solve ratio | build+solve median (us) | bare build+solve median (us) | e2e ratio |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, kind, calls, solve_ts, bare_solve, e2e, theirs in rows:
        if theirs is not None and bare_solve is not None:
            r_solve = np.median(solve_ts) / np.median(bare_solve)
            r_e2e = np.median(e2e) / np.median(theirs)
            cols = (f"{us(bare_solve, 50):.1f}", f"{r_solve:.2f}", f"{us(e2e, 50):.1f}",
                    f"{us(theirs, 50):.1f}", f"{r_e2e:.2f}")
        else:
            cols = ("-", "-", f"{us(e2e, 50):.1f}", "-", "-")
        print(f"| {name} | {kind} | {calls} | {us(solve_ts, 50):.1f} | {us(solve_ts, 99):.1f} | "
              + " | ".join(cols) + " |")


if __name__ == "__main__":
    main()

"""Per-call speed of every installed QP backend on the paper's 2-variable, 1-row QP.

    python benchmarks/bench_solvers.py                 # ~1 min
    python benchmarks/bench_solvers.py --quick         # ~10 s
    python benchmarks/bench_solvers.py --backends daqp_native casadi_daqp closed_form
    python benchmarks/bench_solvers.py --osqp-anatomy [--write-docs]   # where osqp_native's solve goes

``--osqp-anatomy``: OSQP's own cost on the shield's one-row QP (``P = 2I``, the row equilibrated),
through the compiled solver object ``osqp_native`` uses, in two streams: the random states of
``bench_shield.py`` and the smooth trajectory below (a control loop, where the warm start helps).
Per setting: update + solve + reading the answer, the iterations, and how many answers the
shield's certificate accepts at ``osqp_native``'s tolerance (ten times 1e-6) and how many are
exact (1e-12 relative to the closed form); then the cost of each part (the updates, an ADMM
iteration, polishing, reading the solution). ``--write-docs`` writes it into docs/speed-native.md.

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
from hcbf_qp.fused_native import HARD_ROW_OSQP_SETTINGS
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
_HARD = dict(HARD_ROW_OSQP_SETTINGS)
OSQP_SETTINGS: tuple[tuple[str, dict], ...] = (
    ("before: OSQP's own (warm start, rho adapted on a timed interval)",
     {"warm_starting": True, "adaptive_rho_interval": 0}),
    ("warm start, rho adapted every 25 iterations", {"warm_starting": True, "adaptive_rho_interval": 25}),
    ("**osqp_native now**: cold start, rho every 25 iterations", _COLD),
    ("cold, + scaling 1 (one Ruiz pass instead of 10)", {**_COLD, "scaling": 1}),
    ("cold, + check termination every iteration", {**_COLD, "check_termination": 1}),
    ("cold, + check termination every 10", {**_COLD, "check_termination": 10}),
    ("cold, no polishing", {**_COLD, "polishing": False}),
    ("cold, eps 1e-6", {**_COLD, "eps_abs": 1e-6, "eps_rel": 1e-6}),
    ("cold, eps 1e-4", {**_COLD, "eps_abs": 1e-4, "eps_rel": 1e-4}),
    ("cold, no scaling", {**_COLD, "scaling": 0}),
    ("**the compiled route, hard rows**: cold, no scaling, eps 1e-6, check every 5", {**_COLD, **_HARD}),
    ("the compiled route, with one refinement step of the polish instead of 3",
     {**_COLD, **_HARD, "polish_refine_iter": 1}),
)
"""``--osqp-anatomy``'s settings: each on top of eps 1e-9, polishing, checks every 25 iterations,
scaling 10 (OSQP's) unless it says otherwise."""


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


def _osqp_stream(rows, settings: dict, reps: int):
    """update + solve + read per call (ns), iterations, certified and exact shares."""
    import osqp
    import scipy.sparse as spa

    from hcbf_qp.certificate import _certify_row

    P = spa.csc_matrix(np.triu(2.0 * np.eye(2)))
    g0, h0 = rows[0]
    solver = osqp.OSQP()
    solver.setup(P=P, q=np.zeros(2), A=_dense_row(g0), l=np.array([-1e30]),
                 u=np.array([h0]), **{**_OSQP_BASE, **settings})
    raw = solver._solver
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
            for g, h in rows:
                ax[:] = g
                u[0] = h
                t0 = clock()
                raw.update_data_vec(q=None, l=None, u=u)
                raw.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
                raw.solve()
                info = raw.info
                status = info.status_val
                sol = raw.solution
                x, y = sol.x, sol.y
                ts.append(clock() - t0)
                its.append(info.iter)
                xl = x.tolist()
                if status == 1 and _certify_row(Pl, [0.0, 0.0], xl, g.tolist(), h, float(y[0]), 1e-5).ok:
                    cert += 1
                xe = g * (h / float(g @ g)) if h < 0 else np.zeros(2)
                exact += bool(np.abs(x - xe).max() <= 1e-12 * max(1.0, float(np.abs(xe).max())))
    finally:
        sys.stdout = saved
    n = len(ts)
    return np.array(ts), np.array(its), cert / n, exact / n


def _osqp_parts(rows, reps: int) -> list[tuple[str, float]]:
    """Median cost (us) of each part of one osqp_native solve, default settings."""
    import osqp
    import scipy.sparse as spa

    from hcbf_qp.solvers.osqp_native import DEFAULT_OPTIONS

    def setup(**extra):
        s = osqp.OSQP()
        g0, h0 = rows[0]
        s.setup(P=spa.csc_matrix(np.triu(2.0 * np.eye(2))), q=np.zeros(2), A=_dense_row(g0),
                l=np.array([-1e30]), u=np.array([h0]), **{**DEFAULT_OPTIONS, **extra})
        return s._solver

    clock = time.perf_counter_ns
    raw = setup()
    u = np.zeros(1)
    ax = np.zeros(2)
    parts: dict[str, list[int]] = {}
    saved = sys.stdout
    sys.stdout = DISCARD
    try:
        for _ in range(reps):
            for g, h in rows:
                ax[:] = g
                u[0] = h
                t0 = clock()
                raw.update_data_vec(q=None, l=None, u=u)
                t1 = clock()
                raw.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
                t2 = clock()
                raw.solve()
                t3 = clock()
                info = raw.info
                _ = info.status_val
                sol = raw.solution
                _ = (sol.x, sol.y)
                t4 = clock()
                for k, v in (("update_data_vec (u)", t1 - t0),
                             ("update_data_mat (A: rescale, refactor)", t2 - t1),
                             ("solve (ADMM and polishing)", t3 - t2), ("reading status, x and y", t4 - t3)):
                    parts.setdefault(k, []).append(v)
        # an ADMM iteration: solves of exactly N iterations (no termination check, no polishing)
        per_n = {}
        for n_it in (25, 100):
            r = setup(max_iter=n_it, check_termination=0, polishing=False, warm_starting=False)
            ts = []
            for g, h in rows:
                ax[:] = g
                u[0] = h
                r.update_data_vec(q=None, l=None, u=u)
                r.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
                t0 = clock()
                r.solve()
                ts.append(clock() - t0)
            per_n[n_it] = float(np.median(ts))
    finally:
        sys.stdout = saved
    out = [(k, float(np.median(v)) / 1e3) for k, v in parts.items()]
    slope = (per_n[100] - per_n[25]) / 75
    out.append(("one ADMM iteration (slope of 25 -> 100 fixed iterations)", slope / 1e3))
    out.append(("a solve's fixed part (25 iterations less 25 x the slope)",
                (per_n[25] - 25 * slope) / 1e3))
    return out


def osqp_anatomy(n: int, reps: int) -> str:
    """The --osqp-anatomy tables (see the module docstring), as markdown."""
    pool, traj = _shield_rows(n)
    lines = ["| OSQP settings | stream | update + solve + read, median (p90) us | iterations median (max) "
             "| certified | exact to 1e-12 |", "|---|---|---|---|---|---|"]
    got: dict[tuple[str, str], list] = {}
    for _ in range(reps):  # interleaved: every setting once per round
        for label, st in OSQP_SETTINGS:
            for sname, rows in (("random states", pool), ("trajectory", traj)):
                got.setdefault((label, sname), []).append(_osqp_stream(rows, st, 1))
    for label, _st in OSQP_SETTINGS:
        for sname in ("random states", "trajectory"):
            runs = got[(label, sname)]
            ts = np.concatenate([r[0] for r in runs])
            its = np.concatenate([r[1] for r in runs])
            c = float(np.mean([r[2] for r in runs]))
            e = float(np.mean([r[3] for r in runs]))
            t50, t90 = np.median(ts) / 1e3, np.percentile(ts, 90) / 1e3
            lines.append(f"| {label} | {sname} | {t50:.1f} ({t90:.1f}) | {np.median(its):.0f} ({its.max()}) "
                         f"| {100 * c:.1f} % | {100 * e:.1f} % |")
    lines += ["", "| part of one solve (osqp_native's settings, random states) | median us |", "|---|---|"]
    for k, v in _osqp_parts(pool, reps):
        lines.append(f"| {k} | {v:.2f} |")
    import osqp

    lines.append("")
    lines.append(f"{n} states per stream x {reps} interleaved rounds; osqp {osqp.__version__}, Python "
                 f"{platform.python_version()}, {os.cpu_count()} cores shared (load average "
                 f"{os.getloadavg()[0]:.1f} at the end).")
    return "\n".join(lines)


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

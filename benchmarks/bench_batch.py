"""Speed of the batched shield (hcbf_qp.batch) against the single-step shield, one core.

    python benchmarks/bench_batch.py                 # ~1 min; writes docs/speed-batch.md
    python benchmarks/bench_batch.py --quick         # smaller, no file written
    python benchmarks/bench_batch.py --readme        # also rewrites the README's batch rows

The shield-level rows time :class:`hcbf_qp.batch.BatchShield` on real row sources: a zeroing
barrier (its rows from one mapped CasADi call, :meth:`SymbolicBarrier.batch`) and the paper's
circle as a ``RegionLaw`` (its rows from the region's mapped terms and the scaled law in numpy
arrays, :mod:`hcbf_qp.region_law_batch`; the terms compiled to C, and on CasADi's VM as before
the compile), alone and with box limits (the active-set path), against ``Shield.step`` per
state on the same circle.

Every case is timed ``--repeats`` times, interleaved with the baseline: the closed form of
the same one-row problem, batched (``solve_batch`` of one row without limits, the fastest
path) and stepped (``Shield.step`` per state, closed form). Each figure is the median over
repeats with the min-max spread, and its ratio to the batched closed form of the same
repeat. States are feasible by construction (rows through a random point of the box, with
a random margin), so the fallback runs only where the certificate refuses; the count of
fallback states (answered by the single step) is printed, and the states the batch certified
infeasible (the region's correction beyond the box). numpy runs on one thread; rates are
states per CPU second of this process (``time.process_time``), so other load on the machine
slows the wall clock but not the figure (it still costs cache).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import casadi as ca
import numpy as np

from hcbf_qp import atomic
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.batch import BatchShield, _RawRows, solve_batch
from hcbf_qp.classk import Rational
from hcbf_qp.clf import LyapunovRow
from hcbf_qp.dynamics import double_integrator, single_integrator
from hcbf_qp.formulation.sources import Renamed
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.region import circle
from hcbf_qp.region_law_batch import JIT_AFTER
from hcbf_qp.shield import Shield

ROOT = Path(__file__).resolve().parents[1]
LIM = ([-1.0, -1.0], [1.0, 1.0])
LIM2 = ([-2.0, -2.0], [2.0, 2.0])
START, END = "<!-- bench_batch:start -->", "<!-- bench_batch:end -->"


def feasible(rng: np.random.Generator, N: int, r: int, m: int = 2) -> tuple[np.ndarray, ...]:
    A = rng.normal(size=(N, r, m))
    uc = rng.normal(size=(N, m))
    u0 = rng.uniform(-1.0, 1.0, size=(N, m))
    b = np.einsum("nrk,nk->nr", A, u0 - uc) + rng.exponential(0.5, size=(N, r))
    return A, b, uc


def kinds(rng, N, shields, inputs, zb, law, circle_in) -> None:
    """The other row kinds (issue 12): a high-order barrier, a CLF row, a non-linear class-K,
    ``Renamed``, several of them with box limits, a soft CLF row with a hard one."""
    X, UC, prm, rts = circle_in
    # a double integrator (position, velocity; acceleration input) around round obstacles
    di = double_integrator(2)
    obst = {}
    obst[1] = SymbolicBarrier(lambda x, c1: ca.sumsqr(x[:2] - c1) - 0.25, di, {"c1": 2}, constant=("c1",),
                              name="obstacle1")
    obst[2] = SymbolicBarrier(lambda x, c2: ca.sumsqr(x[:2] - c2) - 0.25, di, {"c2": 2}, constant=("c2",),
                              name="obstacle2")
    ho1 = HighOrderBarrier(obst[1], [1.0, 2.0])
    ho2 = HighOrderBarrier(obst[2], [1.0, 2.0])
    Xd = np.c_[rng.uniform(-3.0, 3.0, size=(N, 2)), rng.normal(scale=0.3, size=(N, 2))]
    c1 = rng.uniform(-3.0, 3.0, size=(N, 2))
    c2 = rng.uniform(-3.0, 3.0, size=(N, 2))
    UCd = rng.normal(size=(N, 2))
    # states outside both obstacles with psi_1 >= 0 (inside the safe set of the chain)
    for c in (c1, c2):
        e = Xd[:, :2] - c
        dist = np.sqrt((e * e).sum(axis=1))
        near = dist < 0.7
        Xd[near, :2] = c[near] + e[near] / dist[near, None] * 0.7
        e = Xd[:, :2] - c
        Xd[:, 2:] -= np.minimum(0.0, (e * Xd[:, 2:]).sum(axis=1))[:, None] * e / (e * e).sum(axis=1)[:, None]
    clf = SymbolicBarrier(lambda x, g: ca.sumsqr(x - g), single_integrator(2), {"g": 2}, constant=("g",),
                          name="clf")
    goal = rng.normal(size=(N, 2))
    ren = Renamed(law, {"alpha": "alpha_x"})
    prm_ren = {"x_h": prm["x_h"], "alpha_x": prm["alpha"]}
    rts_ren = {"x_h": rts["x_h"], "alpha_x": rts["alpha"]}
    lim_d = ([-4.0, -4.0], [4.0, 4.0])
    # a soft CLF row toward a goal with a hard obstacle row (the CLF-CBF-QP), states outside it
    obs = ZeroingBarrier(SymbolicBarrier(lambda x, c: ca.sumsqr(x - c) - 0.25, single_integrator(2), {"c": 2},
                                         constant=("c",), name="obs"), 1.0)
    Xs = rng.uniform(-2.0, 2.0, size=(N, 2))
    cs = rng.uniform(-2.0, 2.0, size=(N, 2))
    e = Xs - cs
    dist = np.sqrt((e * e).sum(axis=1))
    near = dist < 0.6
    Xs[near] = cs[near] + e[near] / dist[near, None] * 0.6
    clf_row = LyapunovRow(clf, 1.0)
    soft_in = (Xs, UC, {"g": goal, "c": cs}, {})
    new = {
        "`BatchShield`, `HighOrderBarrier` order 2": (
            Shield(ho1, backend="closed_form"), (Xd, UCd, {"c1": c1}, {})),
        "`BatchShield`, `LyapunovRow` (hard)": (
            Shield(LyapunovRow(clf, 1.0), backend="closed_form"), (X, UC, {"g": goal}, {})),
        "`BatchShield`, zeroing barrier, `Rational` class-K": (
            Shield(ZeroingBarrier(zb, Rational(1.0, 0.5)), backend="closed_form"), (X, UC, prm, rts)),
        "`BatchShield`, `Renamed` circle `RegionLaw`": (
            Shield(ren, backend="closed_form"), (X, UC, prm_ren, rts_ren)),
        "`BatchShield`, `HighOrderBarrier` order 2 + box": (
            Shield(ho1, input_limits=lim_d, backend="casadi_daqp"), (Xd, UCd, {"c1": c1}, {})),
        "`BatchShield`, 2 `HighOrderBarrier` order 2 + box": (
            Shield([ho1, ho2], input_limits=lim_d, backend="casadi_daqp"),
            (Xd, UCd, {"c1": c1, "c2": c2}, {})),
    }
    new["`BatchShield`, soft `LyapunovRow` (l2) + zeroing row"] = (
        Shield([clf_row, obs], soft={"clf": 5.0}, backend="casadi_daqp"), soft_in)
    new["`BatchShield`, soft `LyapunovRow` (l2) + zeroing row + box"] = (
        Shield([clf_row, obs], soft={"clf": 5.0}, input_limits=LIM2, backend="casadi_daqp"), soft_in)
    new["`BatchShield`, soft `LyapunovRow` (l1) + zeroing row + box"] = (
        Shield([clf_row, obs], soft={"clf": 5.0}, slack_kind="l1", input_limits=LIM2, backend="casadi_daqp"),
        soft_in)
    for name, (sh, args) in new.items():
        shields[name] = BatchShield(sh)
        inputs[name] = args


def timed(f) -> float:
    """CPU seconds of this process for ``f()`` (one thread: a core's time, whatever else runs)."""
    t0 = time.process_time()
    f()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer states and repeats; writes nothing")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repeats per case")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's rows between the markers")
    ap.add_argument("--only", default="", help="time only the cases whose label contains this text "
                    "(and the baseline); writes nothing")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    N = 20_000 if args.quick else 200_000
    n_step = 2_000 if args.quick else 20_000
    reps = 3 if args.quick else args.repeats
    cases = {"1 row, no limits": (1, None), "2 rows + box": (2, LIM), "3 rows + box": (3, LIM),
             "4 rows + box": (4, LIM)}
    data = {name: feasible(rng, N, r) for name, (r, _) in cases.items()}
    A1, b1, _ = data["1 row, no limits"]
    sh_cf = Shield(_RawRows(1, 2), backend="closed_form")
    sh_qp = Shield(_RawRows(4, 2), input_limits=LIM, backend="casadi_daqp")
    A4, b4, uc4 = data["4 rows + box"]
    z = [0.0]
    one = [({"A": A1[n], "b": b1[n]}) for n in range(n_step)]
    four = [({"A": A4[n], "b": b4[n]}, uc4[n].tolist()) for n in range(n_step)]

    # the shield-level batch: states, centres, radii and their rates of the paper's circle
    X, UC = rng.normal(size=(N, 2)), rng.normal(size=(N, 2))
    prm = {"x_h": rng.normal(size=(N, 2)), "alpha": rng.uniform(0.1, 1.5, N)}
    rts = {"x_h": rng.normal(size=(N, 2)), "alpha": rng.normal(size=N)}
    zb = SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x - x_h), single_integrator(2),
                         {"x_h": 2, "alpha": 1}, name="zeroing")
    law = circle().law(K=1.0, C=1.0, alpha_max=1.5)
    sh_region = Shield(law, backend="closed_form")
    shields = {
        "`BatchShield`, zeroing barrier": BatchShield(Shield(ZeroingBarrier(zb, 1.0), backend="closed_form")),
        "`BatchShield`, circle `RegionLaw`": BatchShield(sh_region),
        "`BatchShield`, circle `RegionLaw`, `mode=\"serial\"` (CasADi VM)": BatchShield(sh_region,
                                                                                        mode="serial"),
        "`BatchShield`, circle `RegionLaw` + box": BatchShield(Shield(law, input_limits=LIM2,
                                                                       backend="casadi_daqp")),
    }
    # the region with box limits: states within 1.2 radii of the centre, nominal inputs inside
    # the box (farther out the law's correction exceeds the box: certified infeasible states)
    ang = rng.uniform(0.0, 2.0 * np.pi, N)
    rad = prm["alpha"] * 1.2 * np.sqrt(rng.uniform(size=N))
    Xb = prm["x_h"] + np.c_[np.cos(ang), np.sin(ang)] * rad[:, None]
    UCb = rng.uniform(-1.0, 1.0, size=(N, 2))
    rtsb = {"x_h": 0.3 * rts["x_h"], "alpha": 0.3 * rts["alpha"]}
    inputs = {name: (X, UC, prm, rts) for name in shields}
    inputs["`BatchShield`, circle `RegionLaw` + box"] = (Xb, UCb, prm, rtsb)
    kinds(rng, N, shields, inputs, zb, law, (X, UC, prm, rts))
    region_args = [
        (X[n].tolist(), UC[n].tolist(), {"x_h": prm["x_h"][n].tolist(), "alpha": float(prm["alpha"][n])},
         {"x_h": rts["x_h"][n].tolist(), "alpha": float(rts["alpha"][n])})
        for n in range(n_step)
    ]

    def step_region() -> None:
        for a in region_args:
            sh_region.step(*a)

    def step_cf() -> None:
        for p in one:
            sh_cf.step(z, [0.0, 0.0], p, {})

    def step_qp() -> None:
        for p, uc in four:
            sh_qp.step(z, uc, p, {})

    steps = {"Shield.step, closed form": step_cf, "Shield.step, 4 rows + box": step_qp,
             "Shield.step, circle `RegionLaw`": step_region}
    if args.only:
        cases = {k: v for k, v in cases.items() if args.only in k}
        shields = {k: v for k, v in shields.items() if args.only in k}
        steps = {k: v for k, v in steps.items() if args.only in k}
    names = [*cases, *shields, *steps]
    rate: dict[str, list[float]] = {k: [] for k in names}
    ratio: dict[str, list[float]] = {k: [] for k in rate}
    fallback: dict[str, int] = {}
    for name, (_, lim) in cases.items():  # warm-up (first touch of the memory, imports)
        A, b, uc = data[name]
        solve_batch(A, b, u_c=uc, input_limits=lim)
    for name, bs in shields.items():  # and the mapped functions: the barrier's compiled to C on its first
        # call, a region's once it has served region_law_batch.JIT_AFTER states through mode "auto"
        for _ in range(-(-JIT_AFTER // N)):
            bs.step(*inputs[name])
    infeasible: dict[str, int] = {}
    for _ in range(reps):
        base = N / timed(lambda: solve_batch(A1, b1))
        for name, (_, lim) in cases.items():
            A, b, uc = data[name]
            holder: list = []

            def run(A=A, b=b, uc=uc, lim=lim, holder=holder) -> None:
                holder.append(solve_batch(A, b, u_c=uc, input_limits=lim))

            t = timed(run)
            rate[name].append(N / t)
            ratio[name].append((N / t) / base)
            fallback[name] = int((~holder[0].batched).sum())
        for name, bs in shields.items():
            out: list = []
            args_ = inputs[name]
            t = timed(lambda bs=bs, out=out, args_=args_: out.append(bs.step(*args_)))
            rate[name].append(N / t)
            ratio[name].append((N / t) / base)
            fallback[name] = int((~out[0].batched).sum())
            infeasible[name] = out[0].counts().get("infeasible", 0)
        for name, f in steps.items():
            r_ = n_step / timed(f)
            rate[name].append(r_)
            ratio[name].append(r_ / base)
    lines = [
        "| what (one core, states/s) | median | spread (min-max) | ratio to the batched closed form "
        "| fallback states |",
        "|---|---|---|---|---|",
    ]
    for name in rate:
        v = np.array(rate[name])
        q = np.array(ratio[name])
        label = f"`solve_batch`, {name}" if name in cases else name
        fb = f"{fallback[name]} of {N}" if name in fallback else ""
        if infeasible.get(name):
            fb += f" ({infeasible[name]} certified infeasible)"
        lines.append(
            f"| {label} | {np.median(v) / 1e6:.2f} M | {v.min() / 1e6:.2f}-{v.max() / 1e6:.2f} M | "
            f"{np.median(q):.3g} ({q.min():.3g}-{q.max():.3g}) | {fb} |"
        )
    head = (f"`python benchmarks/bench_batch.py`: {N} states per case, {reps} interleaved repeats, "
            f"Python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores "
            f"(load average {os.getloadavg()[0]:.1f} at the end).")
    table = head + "\n\n" + "\n".join(lines) + "\n"
    print(table)
    if not (args.quick or args.only):
        atomic.write_text(ROOT / "docs" / "speed-batch.md", "# Batched shield speed (written by "
                          "`benchmarks/bench_batch.py`)\n\n" + table)
        if args.readme:
            readme = ROOT / "README.md"
            text = readme.read_text()
            a, b_ = text.index(START), text.index(END)
            atomic.write_text(readme, text[: a + len(START)] + "\n" + table + text[b_:])


if __name__ == "__main__":
    main()

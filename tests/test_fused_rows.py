"""The fused step of every fusable shield (hcbf_qp.fused_rows) and the native kernels.

The fused route must give the general route's answer (and, where the QP is hard, the exact
answer of a brute-force KKT enumeration) to the solver's tolerance on random problems of every
row kind; a failure of the fused route (injected: a raising call, a corrupted answer, an output
the graph never wrote) must fall back to the general path and be counted; the direct DAQP/OSQP
kernels must give the statuses and answers of the QPProblem route they replace.
"""

from __future__ import annotations

import itertools
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import dynamics, solvers
from hcbf_qp.barrier import GrowthBarrier, SymbolicBarrier, ZeroingBarrier
from hcbf_qp.classk import Power
from hcbf_qp.errors import HcbfError, InvalidInputError
from hcbf_qp.formulation.sources import Renamed
from hcbf_qp.fused_rows import FusedRowsQP
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.qp import Status
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield
from hcbf_qp.solvers.kernel import DaqpKernel, OsqpKernel, ProblemKernel

SI2 = dynamics.single_integrator(2)
DI2 = dynamics.double_integrator(2)
CONIC = [b for b in ("casadi_daqp", "casadi_qpoases") if b in solvers.available_backends()]


def disc(name="disc"):
    return SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x), SI2, {"x_h": 2, "alpha": 1},
                           name=name)


def core():
    return SymbolicBarrier(
        lambda x, x_h, alpha: ca.sumsqr(x - x_h - ca.vertcat(0.3 * alpha, 0.0)) - (0.1 * alpha) ** 2,
        SI2, {"x_h": 2, "alpha": 1}, name="core")


def spread():
    return SymbolicBarrier(lambda x, x_h, alpha: ca.sumsqr(x_h - x) / (1.0 + alpha**2), SI2,
                           {"x_h": 2, "alpha": 1}, name="growth")


def keep_out():
    return SymbolicBarrier(lambda x, c, r: ca.sumsqr(x[:2] - c) - r**2, DI2, {"c": 2, "r": 1},
                           constant=("c", "r"), name="obs")


def circle_args(rng, n):
    out = []
    for _ in range(n):
        x_h = [float(v) for v in rng.normal(size=2)]
        alpha = float(rng.uniform(0.2, 1.5))
        x = [x_h[0] + float(v) for v in rng.normal(size=2) * alpha]
        out.append((x, [float(v) for v in rng.normal(size=2) * 2.0], {"x_h": x_h, "alpha": alpha},
                    {"x_h": [float(v) for v in rng.normal(size=2)], "alpha": float(rng.normal())}))
    return out


def hocbf_args(rng, n):
    return [([float(v) for v in rng.normal(size=4)], [float(v) for v in rng.normal(size=2) * 2.0],
             {"c": [0.0, 0.0], "r": 0.5}, {}) for _ in range(n)]


LAW = circle().law(K=1.0, C=1.0, alpha_max=2.0)
BOX = {"input_limits": ([-3.0, -2.5], [2.0, 3.0])}
SHARED = {"shared": ("x_h", "alpha")}

KINDS = {
    # name: (sources, shield options, argument maker)
    "zeroing": (lambda: [ZeroingBarrier(disc(), 1.0)], {}, circle_args),
    "zeroing_power": (lambda: [ZeroingBarrier(disc(), Power(2.0, 3.0))], {}, circle_args),
    "growth": (lambda: [GrowthBarrier(spread(), 1.0, 0.5)], {}, circle_args),
    "hocbf": (lambda: [HighOrderBarrier(keep_out(), [1.0, 2.0])], {}, hocbf_args),
    "renamed": (lambda: [Renamed(ZeroingBarrier(disc(), 2.0), {"alpha": "radius"})], {}, None),
    "limits": (lambda: [ZeroingBarrier(disc(), 1.0)], BOX, circle_args),
    "reference_weighted": (lambda: [ZeroingBarrier(disc(), 1.0)],
                           {"objective": "reference", "weight": [[2.0, 0.3], [0.3, 1.0]]}, circle_args),
    "two_rows_limits": (lambda: [ZeroingBarrier(disc(), 1.0), ZeroingBarrier(core(), 5.0)], {**BOX, **SHARED},
                        circle_args),
    "region_and_zeroing": (lambda: [LAW, ZeroingBarrier(disc(), 1.0)], SHARED, circle_args),
    "soft_l2": (lambda: [ZeroingBarrier(disc(), 1.0)], {"soft": {"disc": 50.0}}, circle_args),
    "soft_l1_two_rows": (lambda: [ZeroingBarrier(disc(), 1.0), ZeroingBarrier(core(), 5.0)],
                         {**SHARED, **BOX, "soft": {"disc": 30.0}, "slack_kind": "l1"}, circle_args),
}


def renamed_args(rng, n):
    out = []
    for x, u, p, r in circle_args(rng, n):
        out.append((x, u, {"x_h": p["x_h"], "radius": p["alpha"]}, {"x_h": r["x_h"], "radius": r["alpha"]}))
    return out


def make(kind, backend):
    srcs, opts, argf = KINDS[kind]
    argf = argf or renamed_args
    sh = Shield(srcs(), backend=backend, **opts)
    ref = Shield(srcs(), backend=backend, **opts)
    ref._fused = None  # the general path only
    return sh, ref, argf


def exact_qp(P, q, G, h, lb, ub):
    """Brute-force KKT enumeration of min 1/2 x'Px + q'x, G x <= h, lb <= x <= ub (small problems)."""
    k = P.shape[0]
    rows = [(G[j], h[j]) for j in range(G.shape[0])]
    for i in range(k):
        e = np.zeros(k)
        e[i] = 1.0
        if np.isfinite(ub[i]):
            rows.append((e, ub[i]))
        if np.isfinite(lb[i]):
            rows.append((-e, -lb[i]))
    A = np.array([r[0] for r in rows])
    b = np.array([r[1] for r in rows])
    best = None
    for size in range(0, min(k, len(rows)) + 1):
        for S in itertools.combinations(range(len(rows)), size):
            AS = A[list(S)]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            try:
                sol = np.linalg.solve(M, np.concatenate([-q, b[list(S)]]))
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(A @ x <= b + 1e-9 * np.maximum(1.0, np.abs(b))) and np.all(lam >= -1e-9):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0] - 1e-12:
                    best = (val, x)
    return None if best is None else best[1]


def uref_of(sh, a):
    return [v + 0.5 for v in a[1]] if sh.objective == "reference" else None


def outcome(sh, a):
    try:
        return sh.step(*a, u_ref=uref_of(sh, a))
    except HcbfError as exc:
        return type(exc).__name__


@pytest.mark.parametrize("backend", CONIC)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_fused_route_gives_the_general_and_the_exact_answer(kind, backend):
    sh, ref, argf = make(kind, backend)
    assert isinstance(sh._fused, FusedRowsQP), sh.fused_error
    rng = np.random.default_rng(sorted(KINDS).index(kind))
    tol = 100 * sh.tolerance
    fused = 0
    for a in argf(rng, 60):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s1, str) or isinstance(s2, str):
            assert s1 == s2 if isinstance(s1, str) else False, (s1, s2)
            continue
        fused += s1.message == "fused"
        assert s1.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.RELAXED)
        if s1.status is Status.OPTIMAL:
            assert not np.isnan(s1.u_b).any()
            scale = max(1.0, float(np.abs(s2.u_b).max()))
            assert np.abs(s1.u_b - s2.u_b).max() <= tol * scale, (s1.u_b, s2.u_b)
            # the rows the fused step reports are the sources' own rows
            for r1, r2 in zip(s1.rows, s2.rows):
                assert r1.name == r2.name
                np.testing.assert_allclose(r1.a, r2.a, rtol=1e-12, atol=1e-14)
                assert abs(r1.b - r2.b) <= 1e-12 * max(1.0, abs(r2.b))
            if not sh.soft:  # a hard QP: the exact answer, independently
                prob = ref.build(*a, u_ref=uref_of(sh, a))
                x = exact_qp(prob.P, prob.q, prob.G, prob.h,
                             prob.lb if prob.lb is not None else np.full(sh.m, -np.inf),
                             prob.ub if prob.ub is not None else np.full(sh.m, np.inf))
                if x is not None:
                    assert np.abs(s1.u_b - x).max() <= tol * max(1.0, float(np.abs(x).max()))
        else:
            assert s1.status is s2.status or s1.message != "fused"
    assert fused >= 30, (fused, sh._fused.fallbacks)


def test_reference_objective_uses_u_ref():
    sh, ref, argf = make("reference_weighted", CONIC[0])
    rng = np.random.default_rng(5)
    n = 0
    for x, u, p, r in argf(rng, 40):
        u_ref = [float(v) for v in rng.normal(size=2)]
        s1, s2 = sh.step(x, u, p, r, u_ref=u_ref), ref.step(x, u, p, r, u_ref=u_ref)
        assert s1.status is s2.status
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=1e-7)
        n += s1.message == "fused"
    assert n >= 30


def _one(kind="two_rows_limits"):
    sh, ref, argf = make(kind, CONIC[0])
    rng = np.random.default_rng(11)
    for a in argf(rng, 100):
        s = outcome(ref, a)
        if not isinstance(s, str) and s.status is Status.OPTIMAL:
            return sh, ref, a, s
    raise AssertionError("no feasible case")  # pragma: no cover


def test_injected_raise_falls_back_and_is_counted():
    sh, _ref, a, want = _one()
    f = sh._fused

    def boom():
        raise RuntimeError("injected")

    f._run = boom
    got = sh.step(*a)
    assert f.fallbacks["solver"] == 1
    assert got.message != "fused" and got.status is Status.OPTIMAL
    np.testing.assert_allclose(got.u_b, want.u_b, atol=1e-9)


def test_injected_stale_output_is_never_read():
    sh, _ref, a, want = _one()
    f = sh._fused
    rng = np.random.default_rng(3)
    sh.step(*circle_args(rng, 1)[0])  # leaves another step's output in the buffer
    f._run = lambda: None  # the graph "stopped" without writing its output
    got = sh.step(*a)
    assert f.fallbacks["solver"] == 1
    np.testing.assert_allclose(got.u_b, want.u_b, atol=1e-9)
    assert [r.b for r in got.rows] == [r.b for r in want.rows]


def test_injected_wrong_answer_is_refused_by_the_certificate():
    sh, _ref, a, want = _one()
    f = sh._fused
    real = f._unpack

    def corrupt(mv):
        o = list(real(mv))
        o[0] += 1e-3  # x off the optimum
        return tuple(o)

    f._unpack = corrupt
    got = sh.step(*a)
    assert f.fallbacks["uncertified"] == 1
    assert got.message != "fused" and got.status is Status.OPTIMAL
    np.testing.assert_allclose(got.u_b, want.u_b, atol=1e-9)


def test_unusual_inputs_take_the_general_path_and_its_errors():
    sh, ref, a, want = _one()
    f = sh._fused
    x, u, p, r = a
    arr = sh.step(x, u, {**p, "alpha": np.array([p["alpha"]])}, r)  # a float64 array: still fused
    assert arr.message == "fused" and not f.fallbacks
    np.testing.assert_allclose(arr.u_b, want.u_b, atol=1e-12)
    p1 = {**p, "alpha": 1}  # an int: the general path, which validates and converts it
    got, exp = outcome(sh, (x, u, p1, r)), outcome(ref, (x, u, {**p, "alpha": 1.0}, r))
    assert f.fallbacks["input"] == 1
    if isinstance(exp, str):
        assert got == exp
    else:
        assert got.status is exp.status and got.message != "fused"
        np.testing.assert_allclose(got.u_b, exp.u_b, atol=1e-9)
    with pytest.raises(InvalidInputError):
        sh.step(x, u, {"x_h": p["x_h"]}, r)  # missing alpha: the general path's typed error
    assert f.fallbacks["input"] == 2
    for bad in (float("nan"), float("inf")):  # never a NaN out: the same verdict as the general path
        got, exp = outcome(sh, (x, u, {**p, "alpha": bad}, r)), outcome(ref, (x, u, {**p, "alpha": bad}, r))
        if isinstance(exp, str):
            assert got == exp
        else:
            assert got.status is exp.status and not np.isnan(got.u_b).any()


def test_infeasible_rows_reach_the_policy_as_on_the_general_path():
    srcs, opts, argf = KINDS["two_rows_limits"]
    sh = Shield(srcs(), backend=CONIC[0], infeasible="relax", **opts)
    ref = Shield(srcs(), backend=CONIC[0], infeasible="relax", **opts)
    ref._fused = None
    rng = np.random.default_rng(2)
    relaxed = 0
    for a in argf(rng, 150):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s2, str):
            assert s1 == s2
            continue
        assert s1.status is s2.status
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=1e-6)
        relaxed += s1.status is Status.RELAXED
    assert relaxed >= 3 and sh._fused.fallbacks["uncertified"] + sh._fused.fallbacks["solver"] >= relaxed


class _Custom:
    """A user's row source (no CasADi expression): the fused step cannot compile it."""

    name = "custom"
    m = 2
    parameters: ClassVar[dict] = {}
    rate_names = ()

    def rows(self, x, u_c, params=None, rates=None):
        from hcbf_qp.barrier import ConstraintRow

        return (ConstraintRow(np.array([1.0, 0.0]), 1.0 - x[0], "custom", 0.0, {}),)


def test_shields_the_fused_step_does_not_compile_say_why():
    assert Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp")._fused is None  # neither conic nor native
    sh = Shield([_Custom(), ZeroingBarrier(disc(), 1.0)], backend=CONIC[0])
    assert sh._fused is None and "kind" in sh.fused_error
    s = sh.step([0.2, 0.1], [3.0, 0.0], {"x_h": [0.0, 0.0], "alpha": 1.0}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    assert s.status is Status.OPTIMAL and s.u_b[0] <= 0.8 + 1e-9  # the general path, certified
    assert s.message != "fused"
    sh2 = Shield([ZeroingBarrier(disc(), 1.0), ZeroingBarrier(core(), 2.0)], backend=CONIC[0],
                 shared=("x_h", "alpha"))
    assert isinstance(sh2._fused, FusedRowsQP) and sh2.fused_error == ""


# -- the direct native kernels ---------------------------------------------------------------


def random_qp(rng, k, r, bounds, infeasible=False):
    M = rng.normal(size=(k, k))
    P = M @ M.T + 0.5 * np.eye(k)
    q = rng.normal(size=k)
    G = rng.normal(size=(r, k))
    h = rng.normal(size=r)
    if infeasible and r >= 2:
        G[1] = -G[0]
        h[1] = -h[0] - 1.0
    lb = np.where(rng.random(k) < 0.5, -rng.uniform(0.1, 2, k), -np.inf) if bounds else np.full(k, -np.inf)
    ub = np.where(rng.random(k) < 0.5, rng.uniform(0.1, 2, k), np.inf) if bounds else np.full(k, np.inf)
    return P, q, G, h, lb, ub


@pytest.mark.parametrize("name,cls", [("daqp_native", DaqpKernel), ("osqp_native", OsqpKernel)])
def test_direct_kernels_match_the_problem_route(name, cls):
    be = solvers.get_backend(name)
    rng = np.random.default_rng(7)
    for k, r, bounds in [(2, 1, False), (2, 3, True), (3, 2, True), (4, 4, False)]:
        fast = cls(be, k, r)
        slow = ProblemKernel(solvers.get_backend(name), k, r)
        for t in range(15):
            data = random_qp(rng, k, r, bounds, infeasible=t % 5 == 4)
            for kern in (fast, slow):
                for arr, v in zip((kern.P, kern.q, kern.G, kern.h, kern.lb, kern.ub), data):
                    arr[...] = v
            s1, s2 = fast.solve(), slow.solve()
            assert s1.status is s2.status, (k, r, t, s1, s2)
            if s1.x is not None:
                x = exact_qp(*data)
                assert x is not None
                assert np.abs(np.array(s1.x) - x).max() <= 100 * be.tolerance * max(1.0, np.abs(x).max())
        assert fast.direct_solves > 0
        assert fast.slow_solves > 0 or r < 2  # the infeasible ones (r >= 2) took the slow route


def test_direct_kernel_failure_takes_the_slow_route():
    be = solvers.get_backend("daqp_native")
    kern = DaqpKernel(be, 2, 1)
    data = random_qp(np.random.default_rng(1), 2, 1, False)
    for arr, v in zip((kern.P, kern.q, kern.G, kern.h, kern.lb, kern.ub), data):
        arr[...] = v
    first = kern.solve()
    assert first.status is Status.OPTIMAL and kern.direct_solves == 1

    class Broken:
        def update(self, **kw):
            raise RuntimeError("injected")

    kern._ws = Broken()
    again = kern.solve()
    assert again.status is Status.OPTIMAL and kern.slow_solves == 1
    np.testing.assert_allclose(again.x, first.x, atol=1e-9)


@pytest.mark.parametrize("weight", [None, [3.0, 0.5], [[2.0, 0.4], [0.4, 1.0]]])
def test_row_in_box_shortcut_is_the_general_certificate(weight):
    """With no bound multiplier, the one-row-in-a-box shortcut accepts exactly what
    _certify_lists accepts, with the same active rows and bounds (near-boundary answers included)."""
    from hcbf_qp.certificate import _certify_lists
    from hcbf_qp.shield.verdict import _row_box_certificate, _row_in_box

    rng = np.random.default_rng(0 if weight is None else len(weight))
    agree = {True: 0, False: 0}
    boxes = [([-3.0, -2.5], [2.0, 3.0]), ([-0.5, -np.inf], [np.inf, 0.7]), ([-1e-3, -2.0], [1e-3, 2.0])]
    for lo, hi in boxes:
        sh = Shield([ZeroingBarrier(disc(), 1.0)], backend=CONIC[0], input_limits=(lo, hi), weight=weight)
        tol = sh._tol
        for _ in range(400):
            ul = [float(v) for v in rng.normal(size=2)]
            a = [float(v) for v in rng.normal(size=2)]
            sc = max(abs(a[0]), abs(a[1]), 1.0)
            a = [v / sc for v in a]
            x = [float(v) for v in rng.normal(size=2)]
            pick = rng.integers(4)
            if pick == 1:  # on a bound, give or take the tolerance
                i = int(rng.integers(2))
                edge = lo[i] - ul[i] if rng.random() < 0.5 else hi[i] - ul[i]
                if np.isfinite(edge):
                    x[i] = edge + float(rng.normal()) * tol * max(1.0, abs(edge))
            b = sum(ai * xi for ai, xi in zip(a, x))
            if pick >= 2:  # the row active (or nearly), its multiplier from stationarity or off it
                b += float(rng.normal()) * tol
            else:
                b += abs(float(rng.normal()))
            P = np.array(sh._Pn_list)
            z = abs(float(rng.normal())) if pick >= 2 else 0.0
            q = [float(v) for v in -(P @ np.array(x) + z * np.array(a))]  # x optimal for (q, z)
            if pick == 3:  # off by about the tolerance: either verdict
                z *= 1.0 + float(rng.normal()) * 3 * tol
                x = [x[0] + float(rng.normal()) * tol, x[1]]
            lb = [lo[i] - ul[i] for i in range(2)]
            ub = [hi[i] - ul[i] for i in range(2)]
            full = _certify_lists(sh._Pn_list, q, x, [a], [b], [], [], lb, ub, [z], None, [0.0, 0.0], tol)
            got = _row_in_box(sh, q, x, a, b, z, sh.limits, ul, tol)
            assert (got is not None) == full.ok, (x, a, b, z, full)
            agree[full.ok] += 1
            if full.ok:
                want = [sh.row_names[0]] if full.active else []
                want += [f"u_min[{i}]" for i in full.active_lower]
                want += [f"u_max[{i}]" for i in full.active_upper]
                assert list(got[0]) == want
                short = _row_box_certificate(sh._Pn_list, q, x, a, b, z, tol, sh._pmax_n, sh._pdiag_n, lb, ub)
                assert short == full, (short, full)  # every field, bit for bit
    assert agree[True] > 100 and agree[False] > 100, agree


def test_relaxed_answer_off_a_bound_is_polished_on_its_active_set():
    """casadi_daqp on zeroing_sampled's relaxed QP landed 1.47e-8 past an input bound (the exact
    penalty's q ~ 2e5 beside P = 2): the relax policy now solves it again on its active set and
    keeps that answer only if the certificate accepts it."""
    from hcbf_qp.formulation import make_formulation, random_contexts

    form = make_formulation("zeroing_sampled")
    sh, ref = form.shield("casadi_daqp"), form.shield("daqp_native")
    polished = 0
    for _, ctx in random_contexts(form, 60, 11):
        try:
            s1 = form.step(sh, ctx)
        except HcbfError:
            continue
        assert s1.status is not Status.OPTIMAL_INACCURATE, s1.message
        if "polished" in s1.message:
            polished += 1
            assert s1.status is Status.RELAXED
            s2 = form.step(ref, ctx)
            assert s2.status is Status.RELAXED
            assert np.abs(s1.u_b - s2.u_b).max() <= 100 * sh.tolerance * max(1.0, np.abs(s2.u_b).max())
            lo, hi = sh.limits
            u = np.array(ctx.u_c) + s1.u_b
            assert np.all(u <= np.array(hi) + 1e-12) and np.all(u >= np.array(lo) - 1e-12)
    assert polished >= 1

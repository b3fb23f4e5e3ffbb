"""The certificate as a CasADi Function (hcbf_qp.certificate_graph) and in the fused step's graph.

Its verdict must be the general routine's (``_certify_lists`` with given multipliers) field by
field: standalone on random QPs of several shapes, with answers near the tolerance and
injected wrong ones (a point off a bound, a negative multiplier, a violated row, NaN, inf);
and inside :class:`~hcbf_qp.fused_rows.FusedRowsQP` on thousands of random states of every
multi-row, limits and slack kind, against the certificate the fused route used before
(:func:`hcbf_qp.shield.verdict.fused_rows_certificate`), including answers injected into the
graph itself (a wrapped conic) that it must refuse with the same reason.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from test_fused_rows import CONIC, KINDS, make, outcome, renamed_args

from hcbf_qp import solvers
from hcbf_qp.certificate import _certify_lists
from hcbf_qp.certificate_graph import OUT, CompiledCertificate, certificate_function
from hcbf_qp.fused_rows import FusedRowsQP
from hcbf_qp.qp import Status
from hcbf_qp.shield import Shield
from hcbf_qp.shield.verdict import fused_rows_certificate

N = len(OUT)


def same(a: float, b: float) -> bool:
    return a == b or (a != a and b != b)


def fields(o, r, k):
    """The graph's verdict as the Certificate's fields (ok, residuals, scale, active sets)."""
    act = tuple(j for j in range(r) if o[N + j] == 1.0)
    alo = tuple(i for i in range(k) if o[N + r + i] == 1.0)
    aup = tuple(i for i in range(k) if o[N + r + k + i] == 1.0)
    return (o[0] == 1.0, *o[1:6]), act, alo, aup


def agree(o, cert, r, k, box):
    (ok, *nums), act, alo, aup = fields(o, r, k)
    want = (cert.primal, cert.stationarity, cert.dual_sign, cert.complementarity, cert.scale)
    assert ok == cert.ok, (o[:N], cert)
    assert all(same(a, b) for a, b in zip(nums, want)), (nums, want, cert.reason)
    assert act == cert.active, (act, cert)
    assert (alo, aup) == ((cert.active_lower, cert.active_upper) if box else ((), ())), (alo, aup, cert)
    code = sum(2**j for j in act) + sum(2 ** (r + i) for i in alo) + sum(2 ** (r + k + i) for i in aup)
    assert o[6] == code


SHAPES = [
    # (P, r, lower, upper, box)
    (np.diag([2.0, 2.0]).tolist(), 2, (True, True), (True, True), True),
    ([[2.0, 0.4], [0.4, 1.0]], 1, (True, False), (False, True), True),
    (np.diag([2.0, 2.0, 100.0]).tolist(), 1, (False, False, True), (False, False, False), True),
    (np.diag([1.0, 0.5, 2e-6, 2e-6]).tolist(), 2, (True, True, True, True), (True, True, False, False), True),
    (np.diag([2.0, 2.0]).tolist(), 3, (False, False), (False, False), False),
]


def random_case(rng, P, r, lower, upper, box, tol):
    """A QP answer built optimal for its own data, then pushed: near the tolerance, or wrong."""
    k = len(P)
    x = rng.normal(size=k) * 10.0 ** rng.integers(-3, 3)
    G = rng.normal(size=(r, k))
    G /= np.maximum(np.abs(G).max(axis=1, keepdims=True), 1.0)
    on = rng.random(r) < 0.6
    h = G @ x + np.where(on, 0.0, np.abs(rng.normal(size=r)))
    z = np.where(on, np.abs(rng.normal(size=r)) * (rng.random(r) < 0.8), 0.0)
    lb = np.where(lower, x - np.where(rng.random(k) < 0.4, 0.0, np.abs(rng.normal(size=k))), -np.inf)
    ub = np.where(upper, x + np.where(rng.random(k) < 0.4, 0.0, np.abs(rng.normal(size=k))), np.inf)
    zb = np.zeros(k)
    if box:
        zb = np.where((ub == x) & (rng.random(k) < 0.8), np.abs(rng.normal(size=k)), 0.0)
        zb = np.where((lb == x) & (zb == 0.0) & (rng.random(k) < 0.8), -np.abs(rng.normal(size=k)), zb)
    q = -(np.array(P) @ x) - G.T @ z - zb
    pick = rng.integers(9)
    if pick == 1:  # near the tolerance, every part
        x = x + rng.normal(size=k) * tol * rng.uniform(0.1, 3.0)
        z = z * (1.0 + rng.normal(size=r) * tol)
        h = h + rng.normal(size=r) * tol
    elif pick == 2 and (np.isfinite(lb).any() or np.isfinite(ub).any()):  # a point off a bound
        i = int(np.flatnonzero(np.isfinite(lb) | np.isfinite(ub))[0])
        x[i] = (ub[i] if np.isfinite(ub[i]) else lb[i]) + math.copysign(rng.uniform(0.5, 3.0) * tol, ub[i])
    elif pick == 3:  # a negative multiplier (or one against a side without a bound)
        if rng.random() < 0.5 or not box:
            z[rng.integers(r)] = -rng.uniform(0.1, 2.0) * tol * rng.choice([0.3, 3.0, 1e6])
        else:
            zb[rng.integers(k)] = rng.normal() * rng.choice([tol, 1.0])
    elif pick == 4:  # a violated row
        h[rng.integers(r)] -= rng.choice([0.5, 2.0, 1e3]) * tol
    elif pick == 5:  # not finite
        arr = [x, z, zb if box else x][rng.integers(3)]
        arr[rng.integers(arr.size)] = rng.choice([np.nan, np.inf, -np.inf])
    elif pick == 6:  # a multiplier on a slack row
        z[int(np.argmin(on))] += rng.choice([0.1, 10.0]) * tol
    return (x.tolist(), z.tolist(), zb.tolist() if box else None, G.tolist(), h.tolist(), q.tolist(),
            lb.tolist(), ub.tolist())


@pytest.mark.parametrize("shape", range(len(SHAPES)))
def test_standalone_certificate_is_the_general_routine_field_by_field(shape):
    P, r, lower, upper, box = SHAPES[shape]
    k = len(P)
    cc = CompiledCertificate(P, r, lower, upper, box)
    rng = np.random.default_rng(shape)
    tol = 1e-7
    verdicts = {True: 0, False: 0}
    near = 0
    reasons = set()
    for _ in range(1500):
        x, z, zb, G, h, q, lb, ub = random_case(rng, P, r, lower, upper, box, tol)
        lbl = lb if box else None
        ubl = ub if box else None
        want = _certify_lists(P, q, x, G, h, [], [], lbl, ubl, z, None, zb, tol)
        o = cc.raw(x, z, zb, G, h, q, lbl, ubl, tol)
        agree(o, want, r, k, box)
        got = cc(x, z, zb, G, h, q, lbl, ubl, tol)
        assert got == want or (not want.ok and got.reason == want.reason), (got, want)
        if want.ok:
            assert got == want  # every field, the tuples of multipliers and active sets included
        verdicts[want.ok] += 1
        worst = max(want.primal, want.stationarity, want.dual_sign, want.complementarity)
        near += 0.1 * tol <= worst <= 10 * tol
        reasons.update(p.split(" ")[0] for p in want.reason.split("; ") if p)
    assert verdicts[True] > 300 and verdicts[False] > 300, verdicts
    assert near > 100, near  # answers close to the tolerance, where a different rounding could flip
    assert {"primal", "stationarity", "dual", "complementarity"} <= reasons, reasons


def test_not_finite_is_refused_by_both_and_worded():
    P = np.diag([2.0, 2.0]).tolist()
    cc = CompiledCertificate(P, 1, (True, True), (True, True), True)
    base = ([0.0, 0.0], [0.0], [0.0, 0.0], [[1.0, 0.0]], [1.0], [0.0, 0.0], [-1.0, -1.0], [1.0, 1.0], 1e-8)
    assert cc(*base).ok
    for slot, part, where in ((0, "primal feasibility inf", "x1 (not finite)"),
                              (1, "dual sign inf", "row 0 (multiplier not finite)"),
                              (2, "dual sign inf", "bound of x1 (multiplier not finite)")):
        for bad in (math.nan, math.inf):
            args = list(base)
            vec = list(args[slot])
            vec[-1] = bad
            args[slot] = vec
            got = cc(*args)
            want = _certify_lists(P, args[5], args[0], args[3], args[4], [], [], args[6], args[7], args[1],
                                  None, args[2], 1e-8)
            assert not got.ok and got.reason == want.reason
            assert f"{part} at {where}" in want.reason, want.reason
            assert cc.raw(*args)[0] == 0.0


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError):
        certificate_function([[1.0, 0.0]], 1, (False,), (False,), False)
    with pytest.raises(ValueError):
        certificate_function([[1.0]], 1, (True,), (False,), False)


MULTI = sorted(KINDS)  # one row, limits, several rows, soft rows, renamed, the reference objective


def reference_of(sh, a):
    return [v + 0.5 for v in a[1]] if sh.objective == "reference" else None


@pytest.mark.parametrize("kind", MULTI)
def test_fused_graph_certificate_is_the_general_routine_on_every_kind(kind):
    backend = CONIC[0]
    sh, _ref, argf = make(kind, backend)
    f = sh._fused
    assert isinstance(f, FusedRowsQP)
    rng = np.random.default_rng(100 + MULTI.index(kind))
    n = {True: 0, False: 0}
    box = sh.limits is not None or f.k > f.m
    for a in (argf or renamed_args)(rng, 1500):
        x, u, p, r = a
        uref = reference_of(sh, a)
        if f(x, u, p, r, uref) is None:
            continue
        o = f.output()
        want = fused_rows_certificate(sh, o, u, uref)
        agree(o[f.cert_at :], want, f.r, f.k, box)
        assert (o[1], o[2]) == (o[f.cert_at], o[f.cert_at + 6])  # the verdict and code a step reads
        n[want.ok] += 1
        if want.ok:  # the Solution's certificate fields: status, active rows and bounds
            sol = sh.step(*a, u_ref=uref)
            names = [sh.row_names[j] for j in want.active]
            names += [f"u_min[{i}]" for i in want.active_lower if i < f.m]
            names += [f"u_max[{i}]" for i in want.active_upper if i < f.m]
            assert sol.status is Status.OPTIMAL and sol.message == "fused"
            assert list(sol.active_rows) == names
    assert n[True] >= 700, n


def _injected(sh, inject):
    """A FusedRowsQP of ``sh`` whose conic's answer passes through ``inject`` inside the graph."""
    real = ca.conic

    def conic(name, plugin, spec, opts):
        qp = real(name, plugin, spec, opts)
        names_in, names_out = qp.name_in(), qp.name_out()
        ins = [ca.MX.sym(nm, qp.sparsity_in(nm)) for nm in names_in]
        outs = qp.call(dict(zip(names_in, ins)))
        outs = inject(dict(outs), dict(zip(names_in, ins)))
        return ca.Function(name + "_injected", ins, [outs[nm] for nm in names_out], names_in, names_out)

    ca.conic = conic
    try:
        return FusedRowsQP(sh)
    finally:
        ca.conic = real


def _shift(i, d):
    def inject(out, ins):
        e = ca.DM.zeros(out["x"].numel())
        e[i] = d
        out["x"] = out["x"] + e
        return out
    return inject


INJECT = {
    # name: (kind, injection, the part of the reason it must be refused with)
    "x off the optimum": ("two_rows_limits", _shift(0, 1e-3), "stationarity"),
    "a point off a bound": ("limits", _shift(1, 10.0), "primal feasibility"),
    "a negative multiplier": ("two_rows_limits", lambda out, ins: {**out, "lam_a": -out["lam_a"] - 1e-3},
                              "dual sign"),
    "a bound multiplier against no bound": ("soft_l2", lambda out, ins: {**out, "lam_x": out["lam_x"] - 1e-3},
                                            "dual sign"),
    "a violated row": ("region_and_zeroing",
                       lambda out, ins: {**out, "x": out["x"] + ca.mtimes(ins["a"].T, ca.DM([10.0, 10.0]))},
                       "primal feasibility"),
    "NaN": ("soft_l1_two_rows", lambda out, ins: {**out, "x": out["x"] * math.nan}, "primal feasibility inf"),
}


@pytest.mark.parametrize("name", sorted(INJECT))
def test_answers_injected_into_the_graph_are_refused_with_the_same_reason(name):
    kind, inject, part = INJECT[name]
    sh, ref, argf = make(kind, CONIC[0])
    good = sh._fused
    bad = _injected(sh, inject)
    sh._fused = bad
    rng = np.random.default_rng(7)
    refused = hits = 0
    box = sh.limits is not None or bad.k > bad.m
    for a in argf(rng, 60):
        uref = reference_of(sh, a)
        if bad(*a, uref) is None:
            continue
        o = bad.output()
        want = fused_rows_certificate(sh, o, a[1], uref)
        agree(o[bad.cert_at :], want, bad.r, bad.k, box)
        if want.ok:
            continue
        hits += part in want.reason
        refused += 1
        before = bad.fallbacks["uncertified"]
        s1, s2 = outcome(sh, a), outcome(ref, a)
        assert bad.fallbacks["uncertified"] == before + 1
        if isinstance(s2, str):  # the general path's typed error (an infeasible step)
            assert s1 == s2
            continue
        assert s1.message != "fused" and s1.status is s2.status
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=1e-9)
    assert refused >= 10 and hits >= 10, (refused, hits)
    sh._fused = good


def test_a_row_not_finite_never_reaches_the_conic(capfd):
    """A NaN or inf in a row is irregular in the graph (it was not: ``e * 0 == 0`` is simplified
    to 1 by CasADi, so the conic was handed the NaN row and printed its inputs)."""
    sh, _ref, argf = make("two_rows_limits", CONIC[0])
    f = sh._fused
    rng = np.random.default_rng(4)
    x, u, p, r = argf(rng, 1)[0]
    capfd.readouterr()
    for bad in (math.nan, math.inf):
        assert f(x, u, {**p, "alpha": bad}, r, None) is None
    assert f.fallbacks["irregular"] == 2 and not f.fallbacks["solver"]
    assert capfd.readouterr().out == ""


def _region_shield():
    from test_fused_rows import LAW, circle_args

    from hcbf_qp.fused import FusedRegionQP

    sh = Shield([LAW], backend=CONIC[0])
    ref = Shield([LAW], backend=CONIC[0])
    ref._fused = None
    assert isinstance(sh._fused, FusedRegionQP)
    return sh, ref, circle_args


def test_fused_region_qp_refuses_a_failed_answer_quietly_and_never_reads_a_stale_output(capfd):
    """FusedRegionQP runs its conic without ``error_on_fail`` (which printed the conic's input on a
    failure inside the graph): an answer the certificate refuses takes the general path, and an
    output the graph did not write (the flag slot is cleared first) is never read."""
    sh, ref, argf = _region_shield()
    rng = np.random.default_rng(9)
    args = [a for a in argf(rng, 80) if not isinstance(outcome(ref, a), str)]
    active = [a for a in args if np.abs(outcome(ref, a).u_b).max() > 1e-3]
    assert len(active) >= 10
    good = sh._fused
    capfd.readouterr()
    real = ca.conic

    def nan_conic(name, plugin, spec, opts):
        assert opts["error_on_fail"] is False
        qp = real(name, plugin, spec, opts)
        names_in = qp.name_in()
        ins = [ca.MX.sym(nm, qp.sparsity_in(nm)) for nm in names_in]
        out = qp.call(dict(zip(names_in, ins)))
        out["x"] = out["x"] * math.nan  # a failed solve's answer
        return ca.Function(name, ins, [out[nm] for nm in qp.name_out()], names_in, qp.name_out())

    ca.conic = nan_conic
    try:
        sh._fused = sh._make_fused()
    finally:
        ca.conic = real
    for a in active:
        got, want = sh.step(*a), ref.step(*a)
        assert got.message != "fused" and got.status is want.status
        np.testing.assert_allclose(got.u_b, want.u_b, atol=1e-9)
    assert capfd.readouterr().out == ""
    sh._fused = good
    sh.step(*active[0])  # leaves this step's output in the buffer
    good._run = lambda: None  # the graph "stopped" without writing its output
    got = sh.step(*active[1])
    want = ref.step(*active[1])
    assert got.message != "fused"
    np.testing.assert_allclose(got.u_b, want.u_b, atol=1e-9)
    assert [r.b for r in got.rows] == [r.b for r in want.rows]


def test_a_region_row_in_limits_takes_the_rows_graph():
    from test_fused_rows import BOX, LAW

    sh = Shield([LAW], backend=CONIC[0], **BOX)
    assert isinstance(sh._fused, FusedRowsQP) and sh.fused_error == ""


NATIVE = [b for b in ("daqp_native", "osqp_native") if b in solvers.available_backends()]
KERNEL_KINDS = ["limits", "two_rows_limits", "region_and_zeroing", "soft_l2", "soft_l1_two_rows"]


@pytest.mark.parametrize("backend", [*NATIVE, CONIC[0]])
@pytest.mark.parametrize("kind", KERNEL_KINDS)
def test_kernel_routes_certify_with_the_solvers_multipliers_as_with_recovered_ones(
        kind, backend, monkeypatch):
    """The kernel routes try the solver's multipliers in the compiled certificate first; where it
    refuses, the recovered certificate is the verdict (every field). Where it accepts, the
    active set is the recovered certificate's, and where the recovered one refuses (its least
    squares put weight on a row near, not at, activity: a complementarity failure) the answer
    is the exact optimum of a brute-force KKT enumeration: the solver's multipliers proved it.
    The recovered certificate's refit in slack order (:mod:`hcbf_qp.multipliers`) rescues the same
    answers on its own: it is switched off for the recovered verdict to expose the refusals, and
    each rescued answer is then certified again with it switched on."""
    from types import SimpleNamespace

    from test_fused_rows import exact_qp

    from hcbf_qp.errors import HcbfError
    from hcbf_qp.shield import verdict
    from hcbf_qp.shield.assemble import load

    srcs, opts, argf = KINDS[kind]
    sh = Shield(srcs(), backend=backend, **opts)
    kern = sh._kernel
    rng = np.random.default_rng(3)
    lim = sh.limits
    lo, hi = (None, None) if lim is None else (lim.lower, lim.upper)
    given = rescued = 0
    states = argf(rng, 600)
    if "RegionLaw" in [type(s).__name__ for s in sh.sources]:  # the cross-check pool: near-boundary cases
        from hcbf_qp.crosscheck import random_cases

        states += [(list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
                    {"x_h": list(c.xh_dot), "alpha": c.alpha_dot}) for c in random_cases(1000, seed=0)]
    for x, u, p, r in states:
        try:
            rows = sh._rows(x, u, p, r)
        except HcbfError:
            continue
        load(kern, sh._layout, rows, u, None)
        res = kern.solve_raw()
        if res[1] is None:
            continue
        got = verdict.kernel_certificate(kern, res[1], rows, lo, hi, u, sh._tol)
        blind = SimpleNamespace(P_list=kern.P_list, q_list=kern.q_list, slack_rows=kern.slack_rows,
                                cert_pmax=kern.cert_pmax, cert_pdiag=kern.cert_pdiag,
                                slack_scales=kern.slack_scales)
        with monkeypatch.context() as mp:
            mp.setattr("hcbf_qp.multipliers.refit_by_slack", lambda *a: None)
            want = verdict.kernel_certificate(blind, res[1], rows, lo, hi, u, sh._tol)
        want_refit = verdict.kernel_certificate(blind, res[1], rows, lo, hi, u, sh._tol)
        assert want.recovered and want_refit.recovered
        if not got.recovered:
            given += 1
            assert got.ok
            assert (got.active, got.active_lower, got.active_upper) == (
                want.active, want.active_lower, want.active_upper)
            assert got.primal == want.primal
            if not want.ok:
                rescued += 1
                assert "complementarity" in want.reason and "primal" not in want.reason, want.reason
                assert want_refit.ok, want_refit.reason
                if not sh.soft:
                    prob = sh.build(x, u, p, r)
                    m = sh.m
                    xe = exact_qp(prob.P, prob.q, prob.G, prob.h,
                                  prob.lb if prob.lb is not None else np.full(m, -np.inf),
                                  prob.ub if prob.ub is not None else np.full(m, np.inf))
                    assert xe is not None
                    scale = max(1.0, float(np.abs(xe).max()))
                    assert np.abs(np.array(res[1][:m]) - xe).max() <= 100 * sh.tolerance * scale
        else:
            assert got == want_refit
    assert given >= 50 or (backend == "osqp_native" and kind != "region_and_zeroing"), given
    if kind == "region_and_zeroing" and backend != CONIC[0]:
        assert rescued >= 5, rescued  # the recovered certificate's false refusals are in the pool


@pytest.mark.skipif("casadi_qpoases" not in solvers.available_backends(), reason="needs casadi_qpoases")
def test_a_graph_stopped_by_a_failed_conic_is_never_read_as_certified():
    """qpOASES fails on an infeasible step and stops the graph after the rows' flag is written and
    before the certificate runs: the previous step's certified answer is still in the buffer (a
    stale pair that certifies against itself); the unwritten verdict slot sends it on."""
    sh, ref, argf = make("two_rows_limits", "casadi_qpoases")
    f = sh._fused
    rng = np.random.default_rng(0)
    args = argf(rng, 400)
    outcomes = [outcome(ref, a) for a in args]
    feasible = [a for a, s in zip(args, outcomes) if not isinstance(s, str) and s.status is Status.OPTIMAL]
    infeasible = [a for a, s in zip(args, outcomes) if isinstance(s, str)]
    assert feasible and len(infeasible) >= 3
    for bad in infeasible[:5]:
        assert sh.step(*feasible[0]).message == "fused"  # a certified output left in the buffer
        before = f.fallbacks["solver"] + f.fallbacks["uncertified"]
        assert outcome(sh, bad) == outcome(ref, bad)
        assert f.fallbacks["solver"] + f.fallbacks["uncertified"] == before + 1


def test_many_rows_read_the_active_flags_instead_of_the_code():
    """More rows and bounds than the bits of a double's integer: the step reads the flags."""
    from test_fused_rows import SHARED, disc

    from hcbf_qp.barrier import ZeroingBarrier

    rows = [ZeroingBarrier(disc(f"d{j}"), 1.0 + 0.1 * j) for j in range(50)]
    sh = Shield(rows, backend=CONIC[0], input_limits=([-3.0, -3.0], [3.0, 3.0]), **SHARED)
    ref = Shield(rows, backend=CONIC[0], input_limits=([-3.0, -3.0], [3.0, 3.0]), **SHARED)
    ref._fused = None
    f = sh._fused
    assert isinstance(f, FusedRowsQP) and not f._code_exact and f.n_read == f.output().__len__()
    rng = np.random.default_rng(2)
    from test_fused_rows import circle_args

    fused = 0
    for a in circle_args(rng, 40):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s2, str) or s2.status is not Status.OPTIMAL:
            continue
        if s1.message == "fused":
            fused += 1
            o = f.output()
            want = fused_rows_certificate(sh, o, a[1], None)
            names = [sh.row_names[j] for j in want.active]
            names += [f"u_min[{i}]" for i in want.active_lower] + [f"u_max[{i}]" for i in want.active_upper]
            assert list(s1.active_rows) == names
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=1e-6)
    assert fused >= 10, fused


@pytest.mark.parametrize("backend", NATIVE)
@pytest.mark.parametrize("kind", KERNEL_KINDS)
def test_native_fused_steps_certify_as_the_general_routine(kind, backend):
    """FusedNativeQP's compiled certificate, run in the step on the buffers the rows Function and
    the solver wrote: every residual, the scale, the verdict and the active set of
    ``_certify_lists`` on the same answer (:meth:`FusedNativeQP.output`, the former layout), to
    the bit, every state."""
    from hcbf_qp.fused_native import FusedNativeQP

    srcs, opts, argf = KINDS[kind]
    sh = Shield(srcs(), backend=backend, **opts)
    f = sh._fused
    if not isinstance(f, FusedNativeQP):
        pytest.skip(sh.fused_error)
    rng = np.random.default_rng(21)
    n = {True: 0, False: 0}
    for a in argf(rng, 400):
        x, u, p, r = a
        o = f(x, u, p, r, None)
        if o is None:
            continue
        assert f.certificate is not None
        want = fused_rows_certificate(sh, f.output(), u, None)
        c = f.cert_out.tolist()
        assert c[0] == float(want.ok)
        assert (c[1], c[2], c[3], c[4], c[5]) == (want.primal, want.stationarity, want.dual_sign,
                                                   want.complementarity, want.scale), (c[:6], want)
        before = f.fallbacks["uncertified"]
        got = sh._fused_verdict(sh, o, u, None)
        n[want.ok] += 1
        if not want.ok:
            assert got is None and f.fallbacks["uncertified"] == before + 1
            continue
        names = [sh.row_names[j] for j in want.active]
        names += [f"u_min[{i}]" for i in want.active_lower if i < f.m]
        names += [f"u_max[{i}]" for i in want.active_upper if i < f.m]
        assert got is not None and got.status is Status.OPTIMAL and list(got.active_rows) == names
    assert n[True] >= 200, n

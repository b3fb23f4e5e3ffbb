"""The batched rows of every built-in row kind (hcbf_qp.batch_rows) and BatchShield on them.

Each kind's rows at N states (its own compiled Function mapped over the states, on CasADi's VM
and compiled to C) are compared with the per-state ``row_values`` bit for bit (the bytes of every
float): high-order barriers of order 2 and 3 (time-varying parameters, a non-linear last
class-K, the growth chain), zeroing and CLF rows with a non-linear class-K, and ``Renamed``
wrappers of each. ``BatchShield.step`` is compared with ``Shield.step`` per state (status,
``u_b`` to 10 x the tolerance, active rows), with refusals injected into the certificate so
that the per-state fallback answers some states; adversarial values (a parameter shape the batch
does not vectorise, a non-finite parameter, a non-finite class-K) take the per-state branch and
give its rows or its typed error. A one-ulp change injected into the batched arithmetic is
caught by the comparison. A shield with soft rows (l2 and l1 slacks, with and without limits, both
objectives) gives the single step's ``u_b``, slack and active rows. Two threads on two
BatchShields that share their sources give the answers of a serial run.
"""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import batch_active_set
from hcbf_qp.barrier import GrowthBarrier, SymbolicBarrier, ZeroingBarrier
from hcbf_qp.batch import BatchShield
from hcbf_qp.batch_map import Mapped
from hcbf_qp.batch_rows import per_state_value, source_rows
from hcbf_qp.classk import Custom, Power, Rational
from hcbf_qp.clf import LyapunovRow
from hcbf_qp.dynamics import double_integrator, single_integrator
from hcbf_qp.errors import HcbfError
from hcbf_qp.formulation.sources import Renamed
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.region import circle
from hcbf_qp.shield import Shield


def _triple():
    """A chain of three integrators in 1-D (position, velocity, acceleration; jerk input)."""
    from hcbf_qp.dynamics import from_callables

    return from_callables(lambda x: ca.vertcat(x[1], x[2], 0.0), lambda x: ca.vertcat(0.0, 0.0, 1.0), 3, 1,
                          name="triple")


def _sources():
    di = double_integrator(2)
    moving = SymbolicBarrier(lambda x, c: ca.sumsqr(x[:2] - c) - 0.25, di, {"c": 2}, name="moving")
    fixed = SymbolicBarrier(lambda x, c: ca.sumsqr(x[:2] - c) - 0.25, di, {"c": 2}, constant=("c",),
                            name="fixed")
    grow = SymbolicBarrier(lambda x, c: 1.0 + ca.sumsqr(x[:2] - c), di, {"c": 2}, constant=("c",),
                           name="grow")
    wall = SymbolicBarrier(lambda x, w: w - x[0], _triple(), {"w": 1}, name="wall")
    si = single_integrator(2)
    disk = SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x - x_h), si, {"x_h": 2, "alpha": 1},
                           name="disk")
    clf = SymbolicBarrier(lambda x, g: ca.sumsqr(x - g), si, {"g": 2}, name="clf")
    gb = SymbolicBarrier(lambda x, x_h, alpha: 1.0 + ca.sumsqr(x - x_h) / alpha**2, si,
                         {"x_h": 2, "alpha": 1}, name="gb")
    law = circle().law(K=1.0, C=1.0, alpha_max=1.5)
    return {
        "hocbf2-moving": HighOrderBarrier(moving, [1.0, 2.0]),
        "hocbf2-fixed-power": HighOrderBarrier(fixed, [1.5, Power(2.0, 0.5)]),
        "hocbf2-growth": HighOrderBarrier(grow, growth=(1.0, 0.5), class_k=2.0),
        "hocbf3-wall": HighOrderBarrier(wall, [1.0, 2.0, 3.0]),
        "hocbf1-growth": HighOrderBarrier(gb, growth=(1.0, 0.5)),
        "zeroing-rational": ZeroingBarrier(disk, Rational(1.0, 0.5)),
        "zeroing-custom": ZeroingBarrier(disk, Custom(lambda e: ca.tanh(e) + e, name="tanh")),
        "growth": GrowthBarrier(gb, 1.0, 0.5),
        "lyapunov": LyapunovRow(clf, 1.0),
        "lyapunov-rational": LyapunovRow(clf, Rational(2.0, 1.0)),
        "renamed-hocbf": Renamed(HighOrderBarrier(moving, [1.0, 2.0], name="rm"),
                                 {"c": "c9", "c_dot": "c9_dot"}),
        "renamed-zeroing": Renamed(ZeroingBarrier(disk, 2.0, name="rz"), {"alpha": "alpha_z"}),
        "renamed-region": Renamed(law, {"alpha": "alpha_x"}),
    }


SOURCES = _sources()


def _state_dim(src):
    inner = getattr(src, "source", src)
    for o in (inner, getattr(inner, "region", None), getattr(inner, "barrier", None)):
        if isinstance(getattr(o, "n", None), int):
            return o.n
    raise AssertionError(src)


def _inputs(src, rng, N):
    """Random states, inputs, per-state parameters (a radius in (0.2, 1.4)) and rates."""
    n = _state_dim(src)
    X = rng.normal(size=(N, n))
    UC = rng.normal(size=(N, src.m))
    dims = dict(src.parameters)
    rn = tuple(getattr(src, "rate_names", dims))

    def val(k, d):
        if k.startswith("alpha"):
            return rng.uniform(0.2, 1.4, N)
        return rng.normal(size=N) if d == 1 else rng.normal(size=(N, d))

    p = {k: val(k, d) for k, d in dims.items()}
    r = {k: (rng.normal(size=N) if dims[k] == 1 else rng.normal(size=(N, dims[k]))) for k in rn}
    return X, UC, p, r


def _per_state(src, X, UC, p, r, n):
    N = X.shape[0]
    dims = dict(src.parameters)
    pn = {k: per_state_value(v, n, N, dims[k]) for k, v in p.items()}
    rn = {k: per_state_value(v, n, N, dims[k]) for k, v in r.items()}
    return X[n].tolist(), UC[n].tolist(), pn, rn


def _bits(x) -> bytes:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes()


def _differing(src, X, UC, p, r, A, b) -> list[int]:
    """The states whose batched rows differ from ``row_values`` in any bit."""
    bad = []
    for n in range(X.shape[0]):
        rows = src.row_values(*_per_state(src, X, UC, p, r, n))
        if any(_bits(a) != _bits(A[n, j]) or _bits(bj) != _bits(b[n, j]) for j, (a, bj) in enumerate(rows)):
            bad.append(n)
    return bad


@pytest.mark.parametrize("mode", ["serial", "jit"])
@pytest.mark.parametrize("name", list(SOURCES))
def test_rows_equal_row_values_bit_for_bit(name, mode):
    src = SOURCES[name]
    rng = np.random.default_rng(len(name) * 7 + len(mode))
    X, UC, p, r = _inputs(src, rng, 2600)  # one full chunk of 2048 and a padded one
    A, b = source_rows(src, X, UC, p, r, mode=mode)
    assert A.shape == (2600, 1, src.m) and b.shape == (2600, 1)
    assert _differing(src, X, UC, p, r, A, b) == []
    # shared values (one value for every state) give the same rows as that value per state
    p1 = {k: (float(v[3]) if v.ndim == 1 else v[3]) for k, v in p.items()}
    A1, b1 = source_rows(src, X[:50], UC[:50], p1, {k: v[:50] for k, v in r.items()}, mode=mode)
    pr = {k: np.repeat(np.atleast_2d(v[3]).reshape(1, -1), 50, axis=0) if v.ndim == 2 else np.full(50, v[3])
          for k, v in p.items()}
    A2, b2 = source_rows(src, X[:50], UC[:50], pr, {k: v[:50] for k, v in r.items()}, mode=mode)
    assert _bits(A1) == _bits(A2) and _bits(b1) == _bits(b2)


def test_the_comparison_catches_a_one_ulp_change(monkeypatch):
    """One ulp injected into the mapped Function's L_g psi of one state, or into a batched b, is caught."""
    src = SOURCES["hocbf2-moving"]
    X, UC, p, r = _inputs(src, np.random.default_rng(9), 300)
    real = Mapped.__call__
    col = src._o_lg.start

    def off(self, Z, out):
        real(self, Z, out)
        out[123, col] = np.nextafter(out[123, col], np.inf)
        return out

    monkeypatch.setattr(Mapped, "__call__", off)
    A, b = source_rows(src, X, UC, p, r, mode="serial")
    assert _differing(src, X, UC, p, r, A, b) == [123]
    monkeypatch.undo()
    for name in SOURCES:  # every kind: a b one ulp up, an a one ulp down
        s2 = SOURCES[name]
        X2, UC2, p2, r2 = _inputs(s2, np.random.default_rng(1), 60)
        A2, b2 = source_rows(s2, X2, UC2, p2, r2, mode="serial")
        assert _differing(s2, X2, UC2, p2, r2, A2, b2) == []
        b2[7, 0] = np.nextafter(b2[7, 0], np.inf)
        A2[31, 0, -1] = np.nextafter(A2[31, 0, -1], -np.inf)
        assert _differing(s2, X2, UC2, p2, r2, A2, b2) == [7, 31], name


def test_adversarial_values_take_the_per_state_branch():
    src = SOURCES["hocbf2-moving"]
    rng = np.random.default_rng(4)
    X, UC, p, r = _inputs(src, rng, 40)
    # a value of a shape the batch does not vectorise (a dimension-1 parameter as (N, 1)): every
    # state by row_values, which reads state n's [w] as its own
    wall = SOURCES["hocbf3-wall"]
    Xw, UCw, pw, rw = _inputs(wall, rng, 40)
    p_col = {k: v[:, None] for k, v in pw.items()}
    Aw, bw = source_rows(wall, Xw, UCw, p_col, rw, mode="serial")
    assert _differing(wall, Xw, UCw, pw, rw, Aw, bw) == []
    calls = []
    real = wall.row_values
    wall.row_values = lambda *a: calls.append(1) or real(*a)
    try:
        source_rows(wall, Xw, UCw, p_col, rw, mode="serial")
    finally:
        del wall.row_values
    assert len(calls) == 40
    # a non-finite parameter at one state: the batch raises the typed error the single step raises
    p_bad = {k: v.copy() for k, v in p.items()}
    p_bad["c"][17, 0] = np.inf
    with pytest.raises(HcbfError) as per:
        src.row_values(*_per_state(src, X, UC, p_bad, r, 17))
    with pytest.raises(type(per.value)):
        source_rows(src, X, UC, p_bad, r, mode="serial")
    # a class-K whose value overflows at one state: the single step's error type
    big = ZeroingBarrier(SymbolicBarrier(lambda x, k: k * x[0], single_integrator(2), {"k": 1}, name="big"),
                         Custom(lambda e: e**3, name="cube"))
    Xb = np.ones((30, 2))
    kk = np.ones(30)
    kk[5] = 1e200
    with pytest.raises(HcbfError) as per_b:
        Shield(big, backend="closed_form").step(Xb[5], [0.0, 0.0], {"k": 1e200}, {"k": 0.0})
    with pytest.raises(type(per_b.value)):
        BatchShield(Shield(big, backend="closed_form")).step(Xb, np.zeros((30, 2)), {"k": kk}, {"k": 0.0})


def _compare_steps(sh, sol, X, UC, p, r):
    N = X.shape[0]
    seen = 0
    for n in range(N):
        args = _per_state_sh(sh, X, UC, p, r, n)
        try:
            s = sh.step(*args)
        except HcbfError:
            assert not sol.ok[n]
            continue
        assert sol.status[n] is s.status, n
        scale = max(1.0, float(np.abs(s.u_b).max()))
        assert np.abs(sol.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * scale, n
        names = {nm for nm, a in zip(sol.constraint_names, sol.active_rows[n]) if a}
        assert names == set(s.active_rows), n
        seen += 1
    return seen


def _per_state_sh(sh, X, UC, p, r, n):
    N = X.shape[0]
    dims = {k: d for s in sh.sources for k, d in s.parameters.items()}
    return (X[n].tolist(), UC[n].tolist(), {k: per_state_value(v, n, N, dims[k]) for k, v in p.items()},
            {k: per_state_value(v, n, N, dims[k]) for k, v in r.items()})


@pytest.mark.parametrize("name", ["hocbf2-moving", "hocbf3-wall", "zeroing-rational", "lyapunov",
                                  "renamed-region", "renamed-hocbf"])
def test_batch_shield_equals_shield_step_closed_form(name, monkeypatch):
    src = SOURCES[name]
    sh = Shield(src, backend="closed_form")
    X, UC, p, r = _inputs(src, np.random.default_rng(31), 400)
    real = batch_active_set._closed_form

    def refuse(*a, **kw):  # every 9th state to the single step (the fallback answers it)
        ub, ok, act = real(*a, **kw)
        ok = ok.copy()
        ok[::9] = False
        return ub, ok, act & ok

    monkeypatch.setattr(batch_active_set, "_closed_form", refuse)
    sol = BatchShield(sh).step(X, UC, p, r)
    assert not sol.batched[::9].any()
    assert _compare_steps(sh, sol, X, UC, p, r) == 400
    assert len({s.value for s in sol.status}) >= 1 and sol.intervenes.any() and not sol.intervenes.all()


def test_batch_shield_several_kinds_with_box_equals_shield_step(monkeypatch):
    """A high-order row, a renamed one, a zeroing row (Rational class-K): double integrator, box limits."""
    di = double_integrator(2)
    o1 = HighOrderBarrier(SymbolicBarrier(lambda x, c1: ca.sumsqr(x[:2] - c1) - 0.25, di, {"c1": 2},
                                          constant=("c1",), name="o1"), [1.0, 2.0])
    o2 = Renamed(HighOrderBarrier(SymbolicBarrier(lambda x, c: ca.sumsqr(x[:2] - c) - 0.25, di, {"c": 2},
                                                  constant=("c",), name="o2"), [2.0, 2.0]), {"c": "c2"})
    vmax = ZeroingBarrier(SymbolicBarrier(lambda x: 4.0 - ca.sumsqr(x[2:]), di, name="vmax"),
                          Rational(1.0, 1.0))
    sh = Shield([o1, o2, vmax], input_limits=([-3.0, -3.0], [3.0, 3.0]), backend="casadi_daqp")
    rng = np.random.default_rng(8)
    N = 500
    X = np.c_[rng.uniform(-2, 2, size=(N, 2)), rng.normal(scale=0.5, size=(N, 2))]
    C1, C2 = rng.uniform(-2, 2, size=(N, 2)), rng.uniform(-2, 2, size=(N, 2))
    for c in (C1, C2):  # outside the obstacles
        e = X[:, :2] - c
        d = np.sqrt((e * e).sum(axis=1))
        X[d < 0.6, :2] = c[d < 0.6] + e[d < 0.6] / d[d < 0.6, None] * 0.6
    UC = rng.normal(size=(N, 2)) * 2.0
    real = batch_active_set._certify

    def refuse(*a, **kw):
        u, cert, resid = real(*a, **kw)
        cert = cert.copy()
        cert[::11] = False
        return u, cert, resid

    monkeypatch.setattr(batch_active_set, "_certify", refuse)
    p, r = {"c1": C1, "c2": C2}, {}
    sol = BatchShield(sh).step(X, UC, p, r)
    assert 0 < (~sol.batched).sum() < N
    assert _compare_steps(sh, sol, X, UC, p, r) > N // 2
    assert sol.active_rows.sum(axis=1).max() >= 2  # several constraints active somewhere


def _run_many(bs, data, reps):
    return [bs.step(*d) for d in data for _ in range(reps)]


def test_two_threads_on_two_shields_equal_a_serial_run():
    """Two BatchShields sharing their sources (one compiled map each), run on two threads at once."""
    law = circle().law(K=1.0, C=1.0, alpha_max=1.5)
    ho = SOURCES["hocbf2-moving"]
    zr = SOURCES["zeroing-rational"]
    shields = [BatchShield(Shield(law, backend="closed_form"), mode="serial"),
               BatchShield(Shield(law, backend="closed_form"), mode="serial")]
    hos = [BatchShield(Shield(ho, backend="closed_form"), mode="jit"),
           BatchShield(Shield(ho, backend="closed_form"), mode="jit")]
    zrs = [BatchShield(Shield(zr, backend="closed_form")), BatchShield(Shield(zr, backend="closed_form"))]
    rng = np.random.default_rng(12)
    N = 5000

    def region_in():
        return (rng.normal(size=(N, 2)), rng.normal(size=(N, 2)),
                {"x_h": rng.normal(size=(N, 2)), "alpha": rng.uniform(0.1, 1.5, N)},
                {"x_h": rng.normal(size=(N, 2)), "alpha": rng.normal(size=N)})

    work = []
    makers = ((shields, region_in), (hos, lambda: _inputs(ho, rng, N)), (zrs, lambda: _inputs(zr, rng, N)))
    for pair, make in makers:
        work.append((pair, [make() for _ in range(2)], [make() for _ in range(2)]))
    serial = [(_run_many(pair[0], d0, 3), _run_many(pair[1], d1, 3)) for pair, d0, d1 in work]
    got: dict[tuple[int, int], list] = {}

    def go(i, j, bs, data):
        got[i, j] = _run_many(bs, data, 3)

    threads = []
    for i, (pair, d0, d1) in enumerate(work):
        threads += [threading.Thread(target=go, args=(i, 0, pair[0], d0)),
                    threading.Thread(target=go, args=(i, 1, pair[1], d1))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, (s0, s1) in enumerate(serial):
        for j, ref in enumerate((s0, s1)):
            for a, b in zip(ref, got[i, j]):
                assert _bits(a.u_b) == _bits(b.u_b) and (a.code == b.code).all()


def test_each_thread_has_its_own_buffers():
    law = circle().law(K=1.0, C=1.0, alpha_max=1.5)
    from hcbf_qp.region_law_batch import _terms

    terms = _terms(law.region, "serial")
    assert isinstance(terms, Mapped)
    mine = terms._buffers()
    other = []
    t = threading.Thread(target=lambda: other.append(terms._buffers()))
    t.start()
    t.join()
    assert mine is terms._buffers() and other[0] is not mine and other[0][0] is not mine[0]


def _soft_case(rng, N):
    si = single_integrator(2)
    clf = LyapunovRow(SymbolicBarrier(lambda x, g: ca.sumsqr(x - g), si, {"g": 2}, constant=("g",),
                                      name="clf"), 1.0)
    obs = ZeroingBarrier(SymbolicBarrier(lambda x, c: ca.sumsqr(x - c) - 0.25, si, {"c": 2}, constant=("c",),
                                         name="obs"), 1.0)
    X = rng.uniform(-2, 2, size=(N, 2))
    C, G = rng.uniform(-2, 2, size=(N, 2)), rng.uniform(-2, 2, size=(N, 2))
    e = X - C
    d = np.sqrt((e * e).sum(axis=1))
    X[d < 0.6] = C[d < 0.6] + e[d < 0.6] / d[d < 0.6, None] * 0.6
    return [clf, obs], X, rng.normal(size=(N, 2)), {"g": G, "c": C}


@pytest.mark.parametrize("kind", ["l2", "l1"])
@pytest.mark.parametrize("limits", [None, ([-2.0, -2.0], [2.0, 2.0])])
@pytest.mark.parametrize("objective", ["min_norm", "reference"])
def test_soft_rows_equal_shield_step(kind, limits, objective, monkeypatch):
    """A soft CLF row and a hard CBF row: (u_b, slack) as the shield's QP, per state."""
    rng = np.random.default_rng(17)
    N = 600
    rows, X, UC, p = _soft_case(rng, N)
    sh = Shield(rows, soft={"clf": 5.0}, slack_kind=kind, input_limits=limits, objective=objective,
                weight=[[2.0, 0.3], [0.3, 1.0]], backend="casadi_daqp")
    UR = rng.normal(size=(N, 2)) if objective == "reference" else None
    real = batch_active_set._certify

    def refuse(*a, **kw):  # some states to the single step, whatever the enumeration found
        u, cert, resid = real(*a, **kw)
        cert = cert.copy()
        cert[::13] = False
        return u, cert, resid

    monkeypatch.setattr(batch_active_set, "_certify", refuse)
    sol = BatchShield(sh).step(X, UC, p, {}, u_ref=UR)
    assert sol.slack_names == ("clf",) and sol.slack.shape == (N, 1)
    assert sol.constraint_names == ("clf", "obs") + (() if limits is None else
                                                     ("u_min[0]", "u_max[0]", "u_min[1]", "u_max[1]"))
    assert 0 < sol.batched.sum() < N and (sol.slack > 0).any() and (sol.slack == 0).any()
    for n in range(N):
        s = sh.step(X[n], UC[n], {"g": p["g"][n], "c": p["c"][n]}, {}, u_ref=None if UR is None else UR[n])
        assert sol.status[n] is s.status, n
        scale = max(1.0, float(np.abs(s.u_b).max()))
        assert np.abs(sol.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * scale, n
        sl = s.slack.get("clf", 0.0)
        assert abs(sol.slack[n, 0] - sl) <= 10 * sh.tolerance * max(1.0, abs(sl)) * 100, n
        names = {nm for nm, a in zip(sol.constraint_names, sol.active_rows[n]) if a}
        assert names == set(s.active_rows), n
    assert sol.batched.mean() > 0.8  # an l1 slack too (its active bound snapped: batch_active_set._certify)


def test_a_wrong_slack_weight_is_caught():
    """The comparison above can fail: the batch's slack weight 0.1 % off moves u_b beyond 10 x tol."""
    rng = np.random.default_rng(2)
    rows, X, UC, p = _soft_case(rng, 300)
    sh = Shield(rows, soft={"clf": 5.0}, backend="casadi_daqp")
    bs = BatchShield(sh)
    right = bs.step(X, UC, p, {})
    sh.soft = {"clf": 5.005}  # read by the batch's QP only (the shield's kernel keeps 5.0)
    try:
        wrong = bs.step(X, UC, p, {})
    finally:
        sh.soft = {"clf": 5.0}
    relaxed = right.slack[:, 0] > 1e-3
    assert relaxed.sum() > 10 and wrong.batched[relaxed].all()
    off = np.abs(wrong.u_b - right.u_b).max(axis=1) > 10 * sh.tolerance
    assert off[relaxed].all() and not off[(right.slack[:, 0] == 0.0) & right.batched & wrong.batched].any()


def test_the_triple_stage_answers_three_active_constraints(monkeypatch):
    """Soft row + box: states with three active constraints certified by stage 3, as the shield's."""
    rng = np.random.default_rng(23)
    rows, X, UC, p = _soft_case(rng, 3000)
    sh = Shield(rows, soft={"clf": 5.0}, input_limits=([-1.0, -1.0], [1.0, 1.0]), backend="casadi_daqp")
    with_3 = BatchShield(sh).step(X, UC, p, {})
    real = batch_active_set._stage3
    monkeypatch.setattr(batch_active_set, "_stage3",
                        lambda *a: (lambda u, c, r: (u, np.zeros_like(c), r))(*real(*a)))
    without = BatchShield(sh).step(X, UC, p, {})
    three = with_3.batched & ~without.batched
    assert three.sum() > 20
    assert (with_3.active_rows[three].sum(axis=1) + (with_3.slack[three, 0] == 0.0) >= 3).all()
    for n in np.flatnonzero(three)[:60].tolist():
        s = sh.step(X[n], UC[n], {"g": p["g"][n], "c": p["c"][n]}, {})
        assert with_3.status[n] is s.status
        assert np.abs(with_3.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * max(1.0, np.abs(s.u_b).max())
        assert np.abs(without.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * max(1.0, np.abs(s.u_b).max())


@pytest.mark.parametrize("objective", ["min_norm", "reference"])
def test_one_soft_row_alone_is_the_shields_answer(objective):
    """One soft l2 row, no limits: the batch's closed form in (u_b, slack), every state batched."""
    rng = np.random.default_rng(29)
    rows, X, UC, p = _soft_case(rng, 400)
    sh = Shield(rows[:1], soft={"clf": 5.0}, objective=objective, weight=[[2.0, 0.3], [0.3, 1.0]],
                backend="casadi_daqp")
    UR = rng.normal(size=(400, 2)) if objective == "reference" else None
    sol = BatchShield(sh).step(X, UC, {"g": p["g"]}, {}, u_ref=UR)
    assert sol.batched.all() and (sol.slack > 0).any() and (sol.slack == 0).any()
    for n in range(400):
        s = sh.step(X[n], UC[n], {"g": p["g"][n]}, {}, u_ref=None if UR is None else UR[n])
        assert sol.status[n] is s.status
        assert np.abs(sol.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * max(1.0, np.abs(s.u_b).max())
        assert abs(sol.slack[n, 0] - s.slack.get("clf", 0.0)) <= 1e-7 * max(1.0, s.slack.get("clf", 0.0))
        assert {nm for nm, a in zip(sol.constraint_names, sol.active_rows[n]) if a} == set(s.active_rows)


def test_a_one_state_batch_reads_a_scalar_parameters_one_value_as_that_states():
    """N = 1: a dimension-1 parameter given as an ``(N,)`` array, ``(1,)``, is that state's value, as
    for any N (it raised ShapeError: the shape was read as a shared vector; the cross-check's
    ``batch_shield`` route failed on a single case), and the answer is the single step's."""
    from hcbf_qp.crosscheck import crosscheck
    from hcbf_qp.formulation import make_formulation, random_contexts

    assert per_state_value(np.array([0.25]), 0, 1, 1) == 0.25
    assert per_state_value(np.array([0.25, 0.5]), 1, 2, 1) == 0.5
    form = make_formulation("obstacle")
    ctxs = random_contexts(form, 1, 0)
    report = crosscheck(ctxs, formulation=form)
    assert report.ok, report
    (_, ctx), = ctxs
    sh = form.shield()
    p, r = form.params(ctx)
    one = BatchShield(sh).step(np.array([ctx.x_a], dtype=float), np.array([ctx.u_c], dtype=float),
                               {k: np.array([v], dtype=float) for k, v in p.items()},
                               {k: np.array([v], dtype=float) for k, v in r.items()})
    ref = sh.step(ctx.x_a, ctx.u_c, p, r)
    assert one.status[0] is ref.status
    np.testing.assert_allclose(one.u_b[0], ref.u_b, rtol=0, atol=10 * sh.tolerance)

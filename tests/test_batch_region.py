"""A RegionLaw's rows over N states in arrays (hcbf_qp.region_law_batch) and BatchShield on them.

Each batched row is compared with the per-state ``RegionLaw.row_values`` bit for bit (the bytes
of every float), on random states and on the law's edge cases: the centre (``s = 0``, the
unscaled row, handed to the per-state path), the boundary (``l = 0`` exactly, under both
``sign_of_zero`` conventions), the radius at 0, at a floor of 0.1 m and at ``alpha_max``, a
growing and a contracting radius, a moving centre and a rotating shape, states just inside the
boundary (``D`` large) and far outside. ``BatchShield`` answers are compared with ``law.step``
per state (closed form) and with ``Shield.step`` per state (box limits, a QP backend), with the
same status per state, including the states handed to the per-state fallbacks (row and solve).
"""

from __future__ import annotations

import zlib

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import batch_active_set
from hcbf_qp.batch import BatchShield
from hcbf_qp.batch_rows import per_state_value
from hcbf_qp.dynamics import from_callables, single_integrator
from hcbf_qp.errors import HcbfError, NotACBFError
from hcbf_qp.region import Region, circle
from hcbf_qp.region_law_batch import row_arrays
from hcbf_qp.shield import Shield

AM = 1.5


def _ellipse(x_a, x_h, axes, phi):
    c, s = ca.cos(phi), ca.sin(phi)
    e0, e1 = x_a[0] - x_h[0], x_a[1] - x_h[1]
    return ((c * e0 + s * e1) / axes[0]) ** 2 + ((-s * e0 + c * e1) / axes[1]) ** 2


def _drift_system():
    """A system with a drift and a state-dependent input matrix (L_f s != 0, g != I)."""
    return from_callables(
        lambda x: ca.vertcat(0.3 * x[1], -0.3 * x[0]),
        lambda x: ca.vertcat(ca.horzcat(1.0, 0.2), ca.horzcat(0.0, 1.0 + 0.1 * x[0] ** 2)),
        2, 2, name="drifting",
    )


def _laws():
    reg_c = circle()
    reg_e = Region(_ellipse, _drift_system(), theta={"axes": 2, "phi": 1}, constant=("axes",), name="ell")
    out = {}
    for act in ("as_printed", "offset"):
        for sz in (0.0, -1.0):
            for J in (True, False):
                out[f"circle-{act}-{sz:g}-{J}"] = reg_c.law(
                    K=1.3, C=0.7, alpha_max=AM, activation=act, sign_of_zero=sz, use_J=J
                )
    out["ellipse"] = reg_e.law(K=0.9, C=1.1, alpha_max=AM)
    out["ellipse-offset--1"] = reg_e.law(K=0.9, C=1.1, alpha_max=AM, activation="offset", sign_of_zero=-1.0)
    return out


LAWS = _laws()


def _states(rng, law, N=600):
    """Random states and the edge cases (listed in the module docstring), per-state arrays."""
    X = rng.normal(size=(N, 2)) * 1.2
    UC = rng.normal(size=(N, 2)) * 2.0
    XH = rng.normal(size=(N, 2)) * 0.5
    AL = rng.uniform(0.0, AM, N)
    AD = rng.normal(size=N)
    XHD = rng.normal(size=(N, 2))
    k = 0

    def put(x, xh, al, ad=None, xhd=None):
        nonlocal k
        X[k], XH[k], AL[k] = x, xh, al
        if ad is not None:
            AD[k] = ad
        if xhd is not None:
            XHD[k] = xhd
        k += 1

    for _ in range(3):
        c = rng.normal(size=2)
        put(c, c, float(rng.uniform(0.1, AM)))  # the centre: s = 0
        put(c, c, 0.0)  # the centre at radius 0 (l = 0 at s = 0)
    if law.region.theta:  # the boundary of the ellipse: exactly where s = alpha^2 needs no rounding
        for _ in range(4):
            put([0.0, 0.5], [0.0, 0.0], 0.5, xhd=[0.0, 0.0])  # phi chosen below: 0 for these
    else:
        for al in (0.5, 1.0, 0.25, 1.5):
            for sgn in (1.0, -1.0):
                put([al * sgn, 0.0], [0.0, 0.0], al)  # l = 0 exactly
                put([0.0, al * sgn], [0.0, 0.0], al, ad=0.0)
    for _ in range(6):
        put(rng.normal(size=2), rng.normal(size=2), 0.0)  # radius at 0
        put(rng.normal(size=2) * 0.1, [0.0, 0.0], 0.1)  # the floor
        put(rng.normal(size=2), rng.normal(size=2), AM)  # alpha_max
        put(rng.normal(size=2) * 0.5, [0.0, 0.0], 0.7, ad=3.0)  # growing
        put(rng.normal(size=2) * 0.5, [0.0, 0.0], 0.7, ad=-3.0)  # contracting
    for eps in (1e-3, 1e-6, 1e-9, 1e-12):  # just inside the boundary: D large
        put([(1.0 - eps) * 0.8, 0.0], [0.0, 0.0], 0.8)
    for _ in range(5):
        put(rng.normal(size=2) * 1e3, [0.0, 0.0], 0.3)  # far outside
    params = {"x_h": XH, "alpha": AL}
    rates = {"x_h": XHD, "alpha": AD}
    if law.region.theta:
        PHI = rng.uniform(-np.pi, np.pi, N)
        PHI[:k] = 0.0
        params.update(axes=[1.25, 0.8], phi=PHI)
        rates["phi"] = rng.normal(size=N)
        # the boundary states above have s = (0.5 / 0.8)^2: alpha = 0.625 makes l = 0 exactly
        on = np.flatnonzero((X[:k, 1] == 0.5) & (AL[:k] == 0.5))
        AL[on] = 0.625
    return X, UC, params, rates


def _per_state_fn(law, X, UC, params, rates):
    N = X.shape[0]
    dims = dict(law.parameters)

    def per_state(n):
        pn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in params.items()}
        rn = {k: per_state_value(v, n, N, dims.get(k, 1)) for k, v in rates.items()}
        return law.row_values(X[n].tolist(), UC[n].tolist(), pn, rn)

    return per_state


def _bits(x) -> bytes:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes()


def _same_rows(law, X, UC, params, rates, A, b) -> list[int]:
    """The states whose batched row differs from row_values' in any bit."""
    per_state = _per_state_fn(law, X, UC, params, rates)
    bad = []
    for n in range(X.shape[0]):
        ((a1, b1),) = per_state(n)
        if _bits(a1) != _bits(A[n]) or _bits(b1) != _bits(b[n]):
            bad.append(n)
    return bad


@pytest.mark.parametrize("mode", ["serial", "jit", "auto"])
@pytest.mark.parametrize("name", list(LAWS))
def test_rows_equal_the_per_state_rows_bit_for_bit(name, mode):
    law = LAWS[name]
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    X, UC, params, rates = _states(rng, law)
    A, b, vec = row_arrays(law, X, UC, params, rates, per_state=_per_state_fn(law, X, UC, params, rates),
                           mode=mode)
    assert _same_rows(law, X, UC, params, rates, A, b) == []
    if mode == "auto":  # a region's first states through "auto": CasADi's VM, nothing compiled
        assert "auto" not in law.region._row_batch
    # the centre (s = 0 with alpha > 0: q = inf, the unscaled row) is handed to the per-state path;
    # nearly every other state is vectorised
    cen = (X == params["x_h"]).all(axis=1) & (params["alpha"] > 0.0)
    assert cen.sum() == 3 and not vec[cen].any()
    assert vec[~cen].mean() > 0.98
    # both branches of the switch and both sides of the boundary occur
    s_in = np.array([law.step(x_a=X[n], x_h=params["x_h"][n], alpha=params["alpha"][n],
                              alpha_dot=rates["alpha"][n], xh_dot=rates["x_h"][n], u_c=UC[n],
                              theta={k: params[k] if k == "axes" else params[k][n]
                                     for k in law.region.theta},
                              theta_dot={k: rates[k][n] for k in law.region.varying_theta})
                     for n in range(0, X.shape[0], 5)])
    assert {r.intervenes for r in s_in} == {True, False} and {r.inside for r in s_in} == {True, False}


def test_the_boundary_states_are_on_the_boundary():
    """The edge cases are what they claim: l = 0 exactly (and both sign conventions differ there)."""
    law0, law1 = LAWS["circle-as_printed-0-True"], LAWS["circle-as_printed--1-True"]
    rng = np.random.default_rng(3)
    X, UC, params, rates = _states(rng, law0)
    s = ((X - params["x_h"]) ** 2).sum(axis=1)
    on = (params["alpha"] ** 2 - s == 0.0) & (s > 0.0)
    assert on.sum() == 16
    _, b0, _ = row_arrays(law0, X, UC, params, rates, per_state=_per_state_fn(law0, X, UC, params, rates))
    _, b1, _ = row_arrays(law1, X, UC, params, rates, per_state=_per_state_fn(law1, X, UC, params, rates))
    assert (b0[on] != b1[on]).all()  # sign(0) = 0 vs -1: q and J differ on the boundary
    assert (b0[~on] == b1[~on]).sum() > 0.9 * (~on).sum()


def test_the_bit_comparison_catches_one_ulp():
    """The comparison above fails on a row one ulp off (it can fail)."""
    law = LAWS["circle-as_printed-0-True"]
    rng = np.random.default_rng(5)
    X, UC, params, rates = _states(rng, law, N=80)
    A, b, _ = row_arrays(law, X, UC, params, rates, per_state=_per_state_fn(law, X, UC, params, rates))
    b2 = b.copy()
    b2[40] = np.nextafter(b2[40], np.inf)
    A2 = A.copy()
    A2[41, 1] = np.nextafter(A2[41, 1], -np.inf)
    assert _same_rows(law, X, UC, params, rates, A2, b2) == [40, 41]


def test_shared_parameters_and_the_per_state_loop_for_other_shapes():
    law = LAWS["ellipse"]
    rng = np.random.default_rng(8)
    N = 50
    X, UC = rng.normal(size=(N, 2)), rng.normal(size=(N, 2))
    params = {"x_h": [0.1, -0.2], "alpha": 0.9, "axes": [1.25, 0.8], "phi": 0.3}
    rates = {"x_h": [0.5, 0.0], "alpha": -0.2, "phi": 0.1}
    per = _per_state_fn(law, X, UC, params, rates)
    A, b, vec = row_arrays(law, X, UC, params, rates, per_state=per)
    assert vec.all() and _same_rows(law, X, UC, params, rates, A, b) == []
    # a (1,) radius is not a float: not vectorised, every state through row_values (which decides)
    calls = []

    def counting(n):
        calls.append(n)
        return [([1.0, 2.0], 3.0)]

    A, b, vec = row_arrays(law, X, UC, {**params, "alpha": [0.9]}, rates, per_state=counting)
    assert calls == list(range(N)) and not vec.any() and (b == 3.0).all()


@pytest.mark.parametrize("name", ["circle-as_printed-0-True", "circle-offset--1-False", "ellipse"])
def test_batch_shield_equals_law_step_per_state(name, monkeypatch):
    """Closed form: u_b of law.step to 1e-14 relative, OPTIMAL per state, batched or not."""
    law = LAWS[name]
    rng = np.random.default_rng(21)
    X, UC, params, rates = _states(rng, law, N=500)
    # hand every 7th state of the closed form to the single step (an injected refusal)
    real = batch_active_set._closed_form

    def refuse(*a, **kw):
        ub, ok, act = real(*a, **kw)
        ok = ok.copy()
        ok[::7] = False
        return ub, ok, act & ok

    monkeypatch.setattr(batch_active_set, "_closed_form", refuse)
    sh = Shield(law, backend="closed_form")
    sol = BatchShield(sh).step(X, UC, params, rates)
    assert not sol.batched[::7].any() and sol.batched.sum() == 500 - len(range(0, 500, 7))
    th = law.region.theta
    pdims = dict(law.parameters)
    for n in range(500):
        r = law.step(x_a=X[n], x_h=params["x_h"][n], alpha=params["alpha"][n], alpha_dot=rates["alpha"][n],
                     xh_dot=rates["x_h"][n], u_c=UC[n],
                     theta={k: params[k] if k == "axes" else params[k][n] for k in th},
                     theta_dot={k: rates[k][n] for k in law.region.varying_theta})
        assert sol.status[n].value == "optimal"
        scale = max(1.0, float(np.abs(r.u_b).max()))
        assert np.abs(sol.u_b[n] - r.u_b).max() <= 1e-14 * scale, n
        assert bool(sol.intervenes[n]) == bool(np.any(r.u_b != 0.0))
        s = sh.step(X[n].tolist(), UC[n].tolist(),
                    {k: per_state_value(v, n, 500, pdims[k]) for k, v in params.items()},
                    {k: per_state_value(v, n, 500, pdims[k]) for k, v in rates.items()})
        assert sol.status[n] is s.status
        assert bool(sol.active_rows[n, 0]) == (s.active_rows == (law.name,)), n


def test_batch_shield_with_limits_equals_shield_step_per_state(monkeypatch):
    """Region row + box on a QP backend: the single step's u_b to its tolerance and its status."""
    law = LAWS["circle-as_printed-0-True"]
    sh = Shield(law, input_limits=([-1.0, -1.0], [1.0, 1.0]), backend="casadi_daqp")
    rng = np.random.default_rng(4)
    X, UC, params, rates = _states(rng, law, N=300)
    real = batch_active_set._certify

    def refuse(*a, **kw):  # refuse the certificate of every 5th state of each block
        u, cert, resid = real(*a, **kw)
        cert = cert.copy()
        cert[::5] = False
        return u, cert, resid

    monkeypatch.setattr(batch_active_set, "_certify", refuse)
    sol = BatchShield(sh).step(X, UC, params, rates)
    assert 0 < (~sol.batched).sum() < 300
    pdims = dict(law.parameters)
    seen = set()
    for n in range(300):
        pn = {k: per_state_value(v, n, 300, pdims[k]) for k, v in params.items()}
        rn = {k: per_state_value(v, n, 300, pdims[k]) for k, v in rates.items()}
        try:
            s = sh.step(X[n].tolist(), UC[n].tolist(), pn, rn)
        except HcbfError:
            assert not sol.ok[n]
            seen.add("error")
            continue
        assert sol.status[n] is s.status
        assert np.abs(sol.u_b[n] - s.u_b).max() <= 10 * sh.tolerance * max(1.0, np.abs(s.u_b).max())
        names = {nm for nm, a in zip(sol.constraint_names, sol.active_rows[n]) if a}
        assert names == set(s.active_rows)
        seen.add(bool(sol.batched[n]))
    assert {True, False} <= seen


def test_errors_are_the_per_state_errors():
    """A state the per-state path refuses makes the batch raise the same typed error."""
    law = LAWS["circle-as_printed-0-True"]
    sh = Shield(law, backend="closed_form")
    bs = BatchShield(sh)
    rng = np.random.default_rng(1)
    N = 20
    X, UC = rng.normal(size=(N, 2)), rng.normal(size=(N, 2))
    base = {"x_h": rng.normal(size=(N, 2)), "alpha": rng.uniform(0.1, 1.0, N)}
    rates = {"x_h": np.zeros((N, 2)), "alpha": np.zeros(N)}
    for key, val in (("alpha", 2.0), ("alpha", -0.5), ("alpha", np.nan), ("x_h", np.nan)):
        p = {k: v.copy() for k, v in base.items()}
        p[key][7] = val
        with pytest.raises(HcbfError) as single:
            sh.step(X[7].tolist(), UC[7].tolist(),
                    {"x_h": p["x_h"][7].tolist(), "alpha": float(p["alpha"][7])},
                    {"x_h": [0.0, 0.0], "alpha": 0.0})
        with pytest.raises(type(single.value)) as batched:
            bs.step(X, UC, p, rates)
        assert str(batched.value) == str(single.value)
    # the law must act where L_g s = 0 (g vanishes at x_0 = 0): NotACBFError, as a single step
    sys = from_callables(lambda x: ca.vertcat(0.0, 0.0), lambda x: x[0] * ca.SX.eye(2), 2, 2, name="g0")
    reg = Region(lambda x_a, x_h: ca.sumsqr(x_h - x_a), sys, name="vanishing")
    law0 = reg.law(K=1.0, C=1.0, alpha_max=1.0)
    X[3] = [0.0, 3.0]
    p = {"x_h": np.zeros((N, 2)), "alpha": np.full(N, 1.0)}
    with pytest.raises(NotACBFError):
        Shield(law0, backend="closed_form").step(
            X[3].tolist(), UC[3].tolist(), {"x_h": [0.0, 0.0], "alpha": 1.0}, {"x_h": [0.0] * 2, "alpha": 0.0}
        )
    with pytest.raises(NotACBFError):
        BatchShield(Shield(law0, backend="closed_form")).step(X, UC, p, rates)


def test_inputs_are_left_untouched_and_single_integrator_dims():
    law = circle(single_integrator(3), name="ball").law(K=1.0, C=1.0, alpha_max=2.0)
    rng = np.random.default_rng(6)
    N = 2100  # more than one chunk of the mapped terms
    X, UC = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    params = {"x_h": rng.normal(size=(N, 3)), "alpha": rng.uniform(0.0, 2.0, N)}
    rates = {"x_h": rng.normal(size=(N, 3)), "alpha": rng.normal(size=N)}
    copies = [X.copy(), UC.copy(), *(v.copy() for v in params.values()), *(v.copy() for v in rates.values())]
    A, b, vec = row_arrays(law, X, UC, params, rates, per_state=_per_state_fn(law, X, UC, params, rates))
    assert vec.all() and _same_rows(law, X, UC, params, rates, A, b) == []
    now = [X, UC, *params.values(), *rates.values()]
    assert all(np.array_equal(x, y) for x, y in zip(now, copies))
    with pytest.raises(HcbfError):
        row_arrays(law, X, UC, params, rates, per_state=_per_state_fn(law, X, UC, params, rates), mode="fast")


def test_auto_compiles_once_the_region_has_served_enough_states(monkeypatch):
    from hcbf_qp import region_law_batch

    monkeypatch.setattr(region_law_batch, "JIT_AFTER", 1000)
    law = circle().law(K=1.0, C=1.0, alpha_max=1.0)
    rng = np.random.default_rng(2)
    X, UC = rng.normal(size=(600, 2)), rng.normal(size=(600, 2))
    params = {"x_h": [0.0, 0.0], "alpha": 0.5}
    rates = {"x_h": [0.1, 0.0], "alpha": 0.0}
    per = _per_state_fn(law, X, UC, params, rates)
    A1, b1, _ = row_arrays(law, X, UC, params, rates, per_state=per)
    assert set(law.region._row_batch) == {"serial"}  # 600 states: the VM
    A2, b2, _ = row_arrays(law, X, UC, params, rates, per_state=per)
    assert law.region._row_batch["auto"].mode in ("jit", "serial")  # 1200: compiled (if gcc works)
    assert _bits(A1) == _bits(A2) and _bits(b1) == _bits(b2)


def test_compiled_once_and_safe_across_threads():
    """The mapped terms are built once per region and mode; threads sharing them get their own rows."""
    import threading

    law = LAWS["ellipse"]
    rng = np.random.default_rng(17)
    jobs = []
    for _ in range(4):
        X, UC, params, rates = _states(rng, law, N=3000)
        jobs.append((X, UC, params, rates))
    first = row_arrays(law, *jobs[0], per_state=_per_state_fn(law, *jobs[0]), mode="serial")
    built = law.region._row_batch["serial"]
    out: dict[int, tuple] = {}

    def run(k):
        for _ in range(3):
            out[k] = row_arrays(law, *jobs[k], per_state=_per_state_fn(law, *jobs[k]), mode="serial")

    threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert law.region._row_batch["serial"] is built
    assert _bits(out[0][0]) == _bits(first[0]) and _bits(out[0][1]) == _bits(first[1])
    for k in range(4):
        A, b, _ = out[k]
        assert _same_rows(law, *jobs[k], A, b) == []


def test_batch_shield_modes_give_the_same_answers():
    law = LAWS["ellipse"]
    rng = np.random.default_rng(23)
    X, UC, params, rates = _states(rng, law, N=400)
    sh = Shield(law, backend="closed_form")
    sols = {mode: BatchShield(sh, mode=mode).step(X, UC, params, rates) for mode in ("serial", "jit", "auto")}
    for mode in ("jit", "auto"):
        assert _bits(sols[mode].u_b) == _bits(sols["serial"].u_b)
        assert np.array_equal(sols[mode].code, sols["serial"].code)
    assert "mode='jit'" in repr(BatchShield(sh, mode="jit"))
    with pytest.raises(HcbfError, match="mode"):
        BatchShield(sh, mode="threads")

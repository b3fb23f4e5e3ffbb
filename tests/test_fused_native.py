"""The compiled rows of daqp_native / osqp_native shields (hcbf_qp.fused_native).

The native fused route must give the general route's answer (rows in Python, the kernel, the
certificate) and, for a hard QP, a brute-force KKT enumeration's, to the solver's tolerance on
random problems of every row kind; the solvers' warm start (DAQP's active set, OSQP's primal-dual
pair) must never change a verdict; a failure of the solver (injected: it raises, it reports no
optimum, it returns a wrong answer, the graph writes nothing) must fall back to the general
path, be counted, and, if the general path fails too, be reported with its status.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from test_fused_rows import KINDS, _Custom, circle_args, disc, exact_qp, make, outcome, uref_of

from hcbf_qp import solvers
from hcbf_qp.barrier import ZeroingBarrier
from hcbf_qp.errors import HcbfError, SolverError
from hcbf_qp.fused_native import FusedNativeQP
from hcbf_qp.qp import Status
from hcbf_qp.shield import Shield

NATIVE = [b for b in ("daqp_native", "osqp_native") if b in solvers.available_backends()]
pytestmark = pytest.mark.skipif(not NATIVE, reason="neither daqp nor osqp installed")


@pytest.mark.parametrize("backend", NATIVE)
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_native_fused_route_gives_the_general_and_the_exact_answer(kind, backend):
    sh, ref, argf = make(kind, backend)
    assert isinstance(sh._fused, FusedNativeQP), sh.fused_error
    rng = np.random.default_rng(100 + sorted(KINDS).index(kind))
    tol = 100 * sh.tolerance
    fused = 0
    for a in argf(rng, 60):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s1, str) or isinstance(s2, str):
            assert s1 == s2, (s1, s2)
            continue
        fused += s1.message == "fused"
        assert s1.backend == backend
        if s1.status is Status.OPTIMAL:
            assert not np.isnan(s1.u_b).any()
            scale = max(1.0, float(np.abs(s2.u_b).max()))
            assert np.abs(s1.u_b - s2.u_b).max() <= tol * scale, (s1.u_b, s2.u_b)
            for r1, r2 in zip(s1.rows, s2.rows):  # the rows reported are the sources' own
                np.testing.assert_allclose(r1.a, r2.a, rtol=1e-12, atol=1e-14)
                assert abs(r1.b - r2.b) <= 1e-12 * max(1.0, abs(r2.b))
            if s2.status is not Status.OPTIMAL:  # the general path's certificate recovers its own
                assert s1.message == "fused" and s2.status is Status.OPTIMAL_INACCURATE  # multipliers
            if not sh.soft:
                prob = ref.build(*a, u_ref=uref_of(sh, a))
                x = exact_qp(prob.P, prob.q, prob.G, prob.h,
                             prob.lb if prob.lb is not None else np.full(sh.m, -np.inf),
                             prob.ub if prob.ub is not None else np.full(sh.m, np.inf))
                if x is not None:
                    assert np.abs(s1.u_b - x).max() <= tol * max(1.0, float(np.abs(x).max()))
        else:  # not certified on the fused route: the general path's own verdict
            assert s1.message != "fused" and s1.status is s2.status, (s1.status, s2.status)
    assert fused >= 30, (fused, sh._fused.fallbacks)


@pytest.mark.parametrize("backend", NATIVE)
def test_warm_start_never_changes_a_verdict(backend):
    """One shield stepped through states in two orders, and a fresh shield per state: the same
    statuses and answers (DAQP starts from the last active set, OSQP from the last iterate)."""
    srcs, opts, argf = KINDS["two_rows_limits"]
    rng = np.random.default_rng(21)
    args = argf(rng, 50)
    warm = Shield(srcs(), backend=backend, **opts)
    fwd = [outcome(warm, a) for a in args]
    back = [outcome(warm, a) for a in reversed(args)][::-1]
    tol = 100 * warm.tolerance
    for k, a in enumerate(args):
        cold = outcome(Shield(srcs(), backend=backend, **opts), a)
        for s in (fwd[k], back[k]):
            if isinstance(cold, str):
                assert s == cold
                continue
            assert s.status is cold.status, (k, s.status, cold.status)
            if cold.u_b is not None and s.status.has_x:
                assert np.abs(s.u_b - cold.u_b).max() <= tol * max(1.0, float(np.abs(cold.u_b).max()))
    assert warm._fused.setups == 1  # one workspace, updated in place


def _first_optimal(backend, kind="limits"):
    sh, ref, argf = make(kind, backend)
    for a in argf(np.random.default_rng(4), 100):
        s = outcome(ref, a)
        if not isinstance(s, str) and s.status is Status.OPTIMAL and s.active_rows:
            return sh, ref, a, s
    raise AssertionError("no case with an active row")  # pragma: no cover


class _Raises:
    def __getattr__(self, name):
        def boom(*args, **kwargs):
            raise RuntimeError("injected")
        return boom


@pytest.mark.parametrize("backend", NATIVE)
def test_a_raising_solver_falls_back_and_is_counted(backend):
    sh, _ref, a, want = _first_optimal(backend)
    f = sh._fused
    sh.step(*a)  # the workspace is set up
    f._ws = f._raw = _Raises()
    f._update = _Raises().update
    got = sh.step(*a)
    assert f.fallbacks["solver"] == 1 and got.message != "fused"
    assert got.status is Status.OPTIMAL
    np.testing.assert_allclose(got.u_b, want.u_b, atol=100 * sh.tolerance)
    again = sh.step(*a)  # the workspace is set up afresh
    assert again.message == "fused" and f.setups == 2


def _not_optimal(f, backend):
    """Make the fused solver report no optimum (DAQP exit flag -3, OSQP max_iter)."""
    if backend == "daqp_native":
        model = f._ws

        class Unsolved:
            def solve(self):
                x, fval, _, info = model.solve()
                return x, fval, -3, info

        f._ws = Unsolved()
    else:
        raw = f._raw

        class Info:
            status_val = 7  # not OSQP_SOLVED
            rho_updates = 0

        class Unsolved:
            def __getattr__(self, name):
                return Info() if name == "info" else getattr(raw, name)

        f._raw = Unsolved()
        f._info = Info()  # the step reads the info it kept from the set-up


@pytest.mark.parametrize("backend", NATIVE)
def test_a_solver_without_an_optimum_hands_the_step_on_and_its_status_is_reported(backend):
    sh, _ref, a, want = _first_optimal(backend)
    f = sh._fused
    sh.step(*a)
    _not_optimal(f, backend)
    got = sh.step(*a)
    assert f.fallbacks["solver"] == 1 and got.message != "fused" and got.status is Status.OPTIMAL
    np.testing.assert_allclose(got.u_b, want.u_b, atol=100 * sh.tolerance)
    # the general path fails too: its status is reported, never swallowed
    sh._kernel.solve_raw = lambda: (Status.MAX_ITER, None, "injected", 0.0)
    with pytest.raises(SolverError) as info:
        sh.step(*a)
    assert info.value.status is Status.MAX_ITER and "injected" in str(info.value)
    assert f.fallbacks["solver"] == 2


def _corrupt(f, backend, where):
    """Make the solver's answer wrong after it solved: ``x`` off the optimum, or a multiplier."""
    name = "_daqp" if backend == "daqp_native" else "_osqp"
    inner = getattr(f, name)

    def corrupt():
        o = inner()
        if o is None:
            return None
        if f.certificate is None:  # the one-row route: the tuple the verdict certifies
            return (o[0] + 1e-3, *o[1:]) if where == "x" else (*o[: f.k], o[f.k] + 1.0, *o[f.k + 1 :])
        if where == "x":  # the compiled route: the certificate's input, as the solver wrote it
            f.cert_in[0] += 1e-3
        else:  # the first row's multiplier, in the solver's order
            f.cert_in[2 * f.k if backend == "daqp_native" else f.k] += 1.0
        return o

    setattr(f, name, corrupt)


@pytest.mark.parametrize("backend", NATIVE)
@pytest.mark.parametrize("kind", ["zeroing", "limits", "two_rows_limits", "soft_l1_two_rows"])
@pytest.mark.parametrize("where", ["x", "multiplier"])
def test_a_wrong_answer_is_refused_by_the_certificate(backend, kind, where):
    sh, _ref, a, want = _first_optimal(backend, kind)
    f = sh._fused
    assert (f.certificate is None) == (kind == "zeroing")
    _corrupt(f, backend, where)
    got = sh.step(*a)
    assert f.fallbacks["uncertified"] == 1, f.fallbacks
    assert got.message != "fused" and got.status is Status.OPTIMAL
    np.testing.assert_allclose(got.u_b, want.u_b, atol=100 * sh.tolerance)


@pytest.mark.parametrize("backend", NATIVE)
def test_a_graph_that_writes_nothing_is_never_read(backend):
    sh, _ref, a, want = _first_optimal(backend)
    f = sh._fused
    sh.step(*circle_args(np.random.default_rng(9), 1)[0])  # another step's rows in the buffers
    f._run = lambda: None
    got = sh.step(*a)
    assert f.fallbacks["solver"] == 1
    np.testing.assert_allclose(got.u_b, want.u_b, atol=100 * sh.tolerance)
    assert [r.b for r in got.rows] == [r.b for r in want.rows]


def _step(sh, x, u, p, r, u_ref):
    try:
        return sh.step(x, u, p, r, u_ref=u_ref)
    except HcbfError as exc:
        return type(exc).__name__


def test_osqp_reference_objective_scaled_and_the_public_api():
    """A large reference offset makes OSQP's objective scale a power of two other than 1 (as the
    kernel's); the public update/solve route (``fast_path=False``) gives the same answers."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    srcs, opts, argf = KINDS["reference_weighted"]
    fast = Shield(srcs(), backend="osqp_native", **opts)
    public = Shield(srcs(), backend="osqp_native", backend_options={"fast_path": False}, **opts)
    ref = Shield(srcs(), backend="osqp_native", **opts)
    ref._fused = None
    rng = np.random.default_rng(8)
    scaled = fused = 0
    for x, u, p, r in argf(rng, 40):
        u_ref = [v + 300.0 * float(rng.normal()) for v in u]
        outs = [_step(sh, x, u, p, r, u_ref) for sh in (fast, public, ref)]
        if any(isinstance(s, str) for s in outs):
            assert len({s if isinstance(s, str) else "" for s in outs}) == 1
            continue
        s1, s2, s3 = outs
        assert s1.status is s3.status and s2.status is s3.status
        if s3.status is Status.OPTIMAL:
            for s in (s1, s2):
                scale = max(1.0, float(np.abs(s3.u_b).max()))
                assert np.abs(s.u_b - s3.u_b).max() <= 100 * fast.tolerance * scale
        scaled += fast._fused._sigma != 1.0
        fused += s1.message == "fused" and s2.message == "fused"
    assert scaled >= 10 and fused >= 20
    assert public._fused._raw is None


def test_native_shields_the_route_does_not_compile_say_why():
    for backend in NATIVE:
        sh = Shield([_Custom(), ZeroingBarrier(disc(), 1.0)], backend=backend)
        assert sh._fused is None and "kind" in sh.fused_error
        s = sh.step([0.2, 0.1], [3.0, 0.0], {"x_h": [0.0, 0.0], "alpha": 1.0},
                    {"x_h": [0.0, 0.0], "alpha": 0.0})
        assert s.status is Status.OPTIMAL and s.message != "fused"
    with pytest.raises(ValueError, match="native"):
        FusedNativeQP(Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp"))


def test_osqp_native_starts_cold_and_a_given_warm_start_does_not_stick():
    """osqp_native's workspace starts every solve from zero (DEFAULT_OPTIONS says why); OSQP turns
    warm starting on for good when given a start, so the backend turns it off again."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    from hcbf_qp.qp import QPProblem
    from hcbf_qp.solvers.osqp_native import DEFAULT_OPTIONS

    assert DEFAULT_OPTIONS["warm_starting"] is False and DEFAULT_OPTIONS["adaptive_rho_interval"] == 25
    be = solvers.get_backend("osqp_native")
    prob = QPProblem(2.0 * np.eye(2), [0.0, 0.0], [[1.0, 0.5]], [-1.0])
    first = be.solve(prob)
    settings = be._ws.solver._solver.get_settings
    assert settings().warm_starting == 0
    again = be.solve(prob, warm_start=[0.3, -0.2])
    assert settings().warm_starting == 0
    exact = np.array([1.0, 0.5]) * (-1.0 / 1.25)
    for s in (first, again):
        assert s.status is Status.OPTIMAL
        np.testing.assert_allclose(s.x, exact, atol=1e-12)


def test_osqp_route_settings_apply_by_shape_and_only_where_they_may():
    """One hard row: ONE_ROW_OSQP_SETTINGS; limits or several rows, and l1-soft rows:
    HARD_ROW_OSQP_SETTINGS; l2-soft rows: SOFT_ROW_OSQP_SETTINGS; each only for the settings the
    user did not set, and none with an ill-conditioned weight. The workspace is set up with the
    shield, with those settings, and the first step does not set it up again."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    from test_fused_rows import BOX

    from hcbf_qp.fused_native import HARD_ROW_OSQP_SETTINGS, ONE_ROW_OSQP_SETTINGS, SOFT_ROW_OSQP_SETTINGS

    hard = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native")
    assert hard._fused.osqp_settings == ONE_ROW_OSQP_SETTINGS and hard._fused.setups == 1
    got = hard._fused._raw.get_settings()
    assert (got.scaling, got.rho, got.alpha, got.sigma, got.adaptive_rho, got.polishing,
            got.check_termination, got.eps_abs, got.max_iter) == (0, 2.0, 1.0, 1e-12, 0, 0, 1, 1e-6, 100)
    sol = hard.step(*circle_args(np.random.default_rng(0), 1)[0])
    assert sol.message == "fused" and hard._fused.setups == 1
    boxed = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native", **BOX)
    assert boxed._fused.osqp_settings == HARD_ROW_OSQP_SETTINGS
    got = boxed._fused._raw.get_settings()
    assert (got.alpha, got.adaptive_rho, got.adaptive_rho_interval, got.max_iter) == (1.6, 1, 50, 1000)
    user = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native",
                  backend_options={"scaling": 4, "eps_abs": 1e-8, "rho": 0.5})
    for key in ("scaling", "eps_abs", "rho"):
        assert key not in user._fused.osqp_settings
    assert user._fused._options["scaling"] == 4 and user._fused._options["eps_abs"] == 1e-8
    assert user._fused._raw.get_settings().rho == 0.5
    soft = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native", soft={"disc": 10.0})
    assert soft._fused.osqp_settings == SOFT_ROW_OSQP_SETTINGS
    soft1 = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native", soft={"disc": 10.0}, slack_kind="l1")
    assert soft1._fused.osqp_settings == HARD_ROW_OSQP_SETTINGS
    skew = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native", weight=[1.0, 1e-5])
    assert skew._fused.osqp_settings == {}


@pytest.mark.parametrize("weight", [None, [[2.0, 0.3], [0.3, 1.0]]])
def test_one_osqp_row_scaled_to_unit_curvature_is_solved_in_two_iterations_exactly(weight):
    """The row divided by its norm in P's inverse has curvature 1/2, so rho = 2 without
    over-relaxation is ADMM's exact dual step: an active row converges at iteration 2 and an
    inactive one at 1, and with sigma 1e-12 the unpolished answer is the closed form's to 1e-12
    (relative), under a weight too (the norm is the weight's)."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    kw = {} if weight is None else {"weight": weight}
    sh = Shield([ZeroingBarrier(disc(), 1.0)], backend="osqp_native", **kw)
    exact = Shield([ZeroingBarrier(disc(), 1.0)], backend="closed_form", **kw)
    f = sh._fused
    active = 0
    for a in circle_args(np.random.default_rng(4), 300):
        try:
            want = exact.step(*a)
        except HcbfError:
            continue
        got = sh.step(*a)
        assert got.message == "fused" and got.status is Status.OPTIMAL
        iters = f._info.iter
        assert iters == (2 if want.active_rows else 1), (iters, want.active_rows)
        active += bool(want.active_rows)
        assert got.active_rows == want.active_rows
        scale = max(1.0, float(np.abs(want.u_b).max()))
        np.testing.assert_allclose(got.u_b, want.u_b, rtol=0, atol=1e-12 * scale)
    assert active >= 60 and sum(f.fallbacks.values()) == 0, (active, f.fallbacks)


def test_an_adapted_osqp_rho_is_set_back_so_no_step_depends_on_the_one_before():
    """Where two rows coincide ADMM adapts rho (every 50 iterations) and OSQP keeps it: the route
    sets it back to 2, so the next step is the same to the bit (answer, iterations) as on a
    fresh shield."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    sh, _ref, argf = make("region_and_zeroing", "osqp_native")
    f = sh._fused
    args = argf(np.random.default_rng(0), 400)
    adapted = 0
    for a, nxt in itertools.pairwise(args):
        outcome(sh, a)
        if not f._info.rho_updates:
            continue
        adapted += 1
        assert f._raw.get_settings().rho == 2.0
        fresh, _, _ = make("region_and_zeroing", "osqp_native")
        s1, s2 = outcome(sh, nxt), outcome(fresh, nxt)
        if isinstance(s1, str) or isinstance(s2, str):
            assert s1 == s2
            continue
        assert f._info.iter == fresh._fused._info.iter and s1.message == s2.message
        assert s1.u_b.tolist() == s2.u_b.tolist()
    assert adapted >= 3, adapted


@pytest.mark.parametrize("kind", ["limits", "two_rows_limits", "region_limits"])
def test_osqp_answers_keep_the_input_limits_exactly(kind):
    """ADMM leaves a bound up to its tolerance behind (about 1e-6 beyond an input limit, seen);
    the compiled certificate projects OSQP's x onto the bounds before judging it, so a reported
    input is inside the limits to rounding, and still the general path's answer."""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    sh, ref, argf = make(kind, "osqp_native")
    lo, hi = np.array(sh.limits.lower), np.array(sh.limits.upper)
    fused = 0
    for a in argf(np.random.default_rng(7), 200):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s1, str) or s1.status is not Status.OPTIMAL or s1.message != "fused":
            continue
        fused += 1
        u = s1.u_a
        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12), (u, lo, hi)
        scale = max(1.0, float(np.abs(s2.u_b).max()))
        assert np.abs(s1.u_b - s2.u_b).max() <= 100 * sh.tolerance * scale
    assert fused >= 100, fused


@pytest.mark.parametrize("kind", ["limits", "two_rows_limits", "region_and_zeroing"])
def test_unpolished_admm_stopped_short_is_refused_and_answered_by_the_general_path(kind):
    """The compiled OSQP route reports ADMM's unpolished answer: stopped far short of the
    tolerance (eps 0.1 injected into its workspace), most answers are refused by the
    certificate, counted, and solved again on the general path; every answer reported OPTIMAL,
    on either route, is the general path's to 100 times the tolerance. (Hard rows: with a soft
    row the certificate's scale includes the slack's weight, and an answer 1e-3 off in ``u``
    can pass it; at the route's eps 1e-6 none is that far.)"""
    if "osqp_native" not in NATIVE:
        pytest.skip("osqp not installed")
    sh, ref, argf = make(kind, "osqp_native")
    f = sh._fused
    assert f.osqp_settings and f.osqp_settings["polishing"] is False
    f._ws.update_settings(eps_abs=0.1, eps_rel=0.1)
    fused = 0
    for a in argf(np.random.default_rng(5), 150):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s1, str) or isinstance(s2, str):
            assert s1 == s2, (s1, s2)
            continue
        assert s1.status is s2.status, (s1.status, s2.status)
        fused += s1.message == "fused"
        if s1.status is Status.OPTIMAL:
            scale = max(1.0, float(np.abs(s2.u_b).max()))
            assert np.abs(s1.u_b - s2.u_b).max() <= 100 * sh.tolerance * scale, (s1.u_b, s2.u_b)
    assert f.fallbacks["uncertified"] >= 30, f.fallbacks
    assert f.fallbacks["uncertified"] + f.fallbacks["solver"] + f.fallbacks["irregular"] + fused >= 140


@pytest.mark.parametrize("backend", NATIVE)
def test_infeasible_rows_reach_the_relax_policy_as_on_the_general_path(backend):
    srcs, opts, argf = KINDS["two_rows_limits"]
    sh = Shield(srcs(), backend=backend, infeasible="relax", **opts)
    ref = Shield(srcs(), backend=backend, infeasible="relax", **opts)
    ref._fused = None
    rng = np.random.default_rng(2)
    relaxed = 0
    for a in argf(rng, 300):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s2, str):
            assert s1 == s2
            continue
        assert s1.status is s2.status, (s1.status, s2.status)
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=_agree(sh), rtol=_agree(sh))
        relaxed += s1.status is Status.RELAXED
        if s1.status is Status.RELAXED:
            assert s1.message != "fused"  # the relaxed QP is the general path's
    assert relaxed >= 3 and sh._fused.fallbacks["solver"] + sh._fused.fallbacks["uncertified"] >= relaxed


def _agree(sh):
    """How far two certified answers of the same QP may differ: DAQP's are exact (1e-6 is
    generous); OSQP's compiled route stops ADMM at its stated tolerance, unpolished where a bound
    or a second row is involved, so 100 times it, as the first test of this file (a certified
    answer of a nearly degenerate active set, a row almost parallel to a bound, lies about 1e-4
    from the exact one)."""
    return 1e-6 if sh.backend_name == "daqp_native" else 100 * sh.tolerance


def _fields(c, want):
    """The compiled certificate's head against ``_certify_lists``' Certificate, to the bit."""
    assert c[0] == float(want.ok)
    assert (c[1], c[2], c[3], c[4], c[5]) == (want.primal, want.stationarity, want.dual_sign,
                                               want.complementarity, want.scale), (c[:6], want)


@pytest.mark.parametrize("backend", NATIVE)
def test_reference_objective_in_limits_certified_in_the_step_as_the_general_routine(backend):
    """Two rows in the limits with the reference objective: ``q`` is the rows Function's (written
    twice into the certificate's input); on OSQP a large offset makes the objective's scale a power
    of two other than 1, so the multipliers are divided by it. Every field of ``_certify_lists``'
    certificate, the active set and the general path's answer."""
    from test_fused_rows import BOX, SHARED, core

    from hcbf_qp.shield.verdict import fused_rows_certificate

    srcs = lambda: [ZeroingBarrier(disc(), 1.0), ZeroingBarrier(core(), 5.0)]  # noqa: E731
    opts = {**BOX, **SHARED, "objective": "reference", "weight": [[2.0, 0.3], [0.3, 1.0]]}
    sh = Shield(srcs(), backend=backend, **opts)
    ref = Shield(srcs(), backend=backend, **opts)
    ref._fused = None
    f = sh._fused
    assert isinstance(f, FusedNativeQP) and f.certificate is not None and f.reference
    rng = np.random.default_rng(12)
    fused = scaled = 0
    for x, u, p, r in circle_args(rng, 80):
        big = 300.0 if rng.random() < 0.5 else 1.0
        u_ref = [v + big * float(rng.normal()) for v in u]
        s1, s2 = _step(sh, x, u, p, r, u_ref), _step(ref, x, u, p, r, u_ref)
        if isinstance(s1, str) or isinstance(s2, str):
            assert s1 == s2
            continue
        assert s1.status is s2.status
        if s1.message != "fused":
            continue
        fused += 1
        scaled += backend == "osqp_native" and f._sigma != 1.0
        want = fused_rows_certificate(sh, f.output(), u, u_ref)
        _fields(f.cert_out.tolist(), want)
        assert want.ok
        names = [sh.row_names[j] for j in want.active]
        names += [f"u_min[{i}]" for i in want.active_lower if i < f.m]
        names += [f"u_max[{i}]" for i in want.active_upper if i < f.m]
        assert list(s1.active_rows) == names
        scale = max(1.0, float(np.abs(s2.u_b).max()))
        assert np.abs(s1.u_b - s2.u_b).max() <= 100 * sh.tolerance * scale
    assert fused >= 40, (fused, f.fallbacks)
    assert backend == "daqp_native" or scaled >= 10, scaled


@pytest.mark.parametrize("backend", NATIVE)
def test_many_native_rows_read_the_active_flags_instead_of_the_code(backend):
    """More rows and bounds than a double's integer holds: the verdict reads the flags."""
    from test_fused_rows import SHARED

    from hcbf_qp.shield.verdict import fused_rows_certificate

    rows = [ZeroingBarrier(disc(f"d{j}"), 1.0 + 0.1 * j) for j in range(50)]
    sh = Shield(rows, backend=backend, input_limits=([-3.0, -3.0], [3.0, 3.0]), **SHARED)
    ref = Shield(rows, backend=backend, input_limits=([-3.0, -3.0], [3.0, 3.0]), **SHARED)
    ref._fused = None
    f = sh._fused
    assert isinstance(f, FusedNativeQP) and not f._code_exact
    fused = 0
    for a in circle_args(np.random.default_rng(2), 40):
        s1, s2 = outcome(sh, a), outcome(ref, a)
        if isinstance(s2, str) or s2.status is not Status.OPTIMAL:
            continue
        if s1.message == "fused":
            fused += 1
            want = fused_rows_certificate(sh, f.output(), a[1], None)
            _fields(f.cert_out.tolist(), want)
            names = [sh.row_names[j] for j in want.active]
            names += [f"u_min[{i}]" for i in want.active_lower] + [f"u_max[{i}]" for i in want.active_upper]
            assert list(s1.active_rows) == names
        np.testing.assert_allclose(s1.u_b, s2.u_b, atol=_agree(sh), rtol=_agree(sh))
    assert fused >= 10, fused


@pytest.mark.skipif(not {"daqp_native", "osqp_native"} <= set(NATIVE), reason="needs daqp and osqp")
@pytest.mark.parametrize("kind", ["soft_l2", "soft_l1_two_rows"])
def test_osqp_soft_rows_scaled_twice_certified_in_the_rows_own_units(kind):
    """OSQP's soft route composes the slack column in its equilibrated row's units (slack) with
    the rows' and bounds' division by their norms in P's inverse (osqp): the certificate undoes
    OSQP's y-scaling and maps the slack back (``x c``, bound multiplier ``/ c``). The answer and
    multipliers it judged (:meth:`FusedNativeQP.output`) are DAQP's (no metric scaling, an active
    set: exact) in the rows' own units, on steps whose row scales ``c`` are far from 1, and satisfy
    stationarity ``P x + q + G' z + z_box = 0`` computed here by hand in those units."""
    sh_o, _ref, argf = make(kind, "osqp_native")
    sh_d, _ref_d, _ = make(kind, "daqp_native")
    fo, fd = sh_o._fused, sh_d._fused
    assert fo.osqp_settings.get("rho") == 2.0 and fo.certificate is not None
    k, rr = fo.k, fo.r
    compared, far, bound_mult, relaxed = 0, 0, 0, 0
    for a in argf(np.random.default_rng(7), 60):
        s1, s2 = sh_o.step(*a), sh_d.step(*a)
        if s1.message != "fused" or s2.message != "fused":
            continue
        o1, o2 = np.array(fo.output()[: 2 * k + rr]), np.array(fd.output()[: 2 * k + rr])
        scale = max(1.0, float(np.abs(o2).max()))
        assert np.abs(o1 - o2).max() <= 100 * sh_o.tolerance * scale, (o1, o2)
        x, z, zb = o1[:k], o1[k : k + rr], o1[k + rr :]  # stationarity in the rows' own units, by hand
        at = 2 * k + rr
        G = fo.cert_in[at : at + rr * k].reshape(rr, k)
        q = fo.cert_in[at + rr * k + rr : at + rr * k + rr + k]
        res = np.array(fo.P_list) @ x + q + G.T @ z + zb
        assert np.abs(res).max() <= 100 * sh_o.tolerance * scale, res
        bound_mult += float(np.abs(zb[fo.m :]).max()) > 1e-3  # l1: a zero slack's bound holds
        relaxed += float(x[fo.m :].max()) > 1e-3  # l2: a slack taken
        compared += 1
        far += bool(np.any(np.abs(np.log10(fo._soft_sc)) > 0.5))
    assert compared >= 30 and far >= 10, (compared, far)
    assert (bound_mult if kind == "soft_l1_two_rows" else relaxed) >= 10, (bound_mult, relaxed)

"""The compiled lockstep kernel (numba) equals the per-operator simulation, and its pieces their references.

The cohort-level bit-equality of every logged array (all three controllers, both contraction rules,
the automation, the ``scale`` saturation, unfinished runs) runs in tests/test_sim_lockstep.py for
both lockstep engines (``cohort_runs`` is parametrised), with the injected one-ulp change. Here:
the ports (CPython's hypot, the C library's hypot the metrics use), the closed form's fallback to
the scalar law (stop, answer, resume), the batched noise filters, the engine choice, numba kept out
of ``import hcbf_qp``, and a kernel that cannot cache still running.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hcbf_qp.sim.lockstep import kernel_available, simulate_lockstep
from hcbf_qp.sim.lockstep_noise import NoiseBank, NoiseStream
from hcbf_qp.sim.operator_params import sample_operators

pytestmark = pytest.mark.skipif(not kernel_available(), reason="numba (the fast extra) is not installed")


def _special_pairs():
    rng = np.random.default_rng(0)
    x = rng.normal(size=20000) * np.exp(rng.normal(size=20000) * 20)
    y = rng.normal(size=20000) * np.exp(rng.normal(size=20000) * 20)
    special = [0.0, -0.0, 5e-324, -5e-324, 1e-310, 2.2250738585072014e-308, 1e-300, 1e300,
               1.7976931348623157e308, math.inf, -math.inf, 3.0, 4.0, -1.5]
    xs = np.concatenate([x, np.repeat(special, len(special))])
    ys = np.concatenate([y, np.tile(special, len(special))])
    return xs, ys


def test_the_kernel_hypot_is_cpython_hypot_bit_for_bit():
    from hcbf_qp.sim.lockstep_kernel import hypot_arrays

    xs, ys = _special_pairs()
    ref = np.array([math.hypot(a, b) for a, b in zip(xs.tolist(), ys.tolist())])
    got = hypot_arrays(xs, ys)
    assert np.array_equal(got, ref)
    assert np.isnan(hypot_arrays(np.array([math.nan, 1.0]), np.array([1.0, math.nan]))).all()
    with np.errstate(over="ignore"):
        assert (np.hypot(xs, ys) != ref).any()  # the C library's differs: why the port exists


def test_the_compiled_math_hypot_is_numpy_hypot():
    """The metrics' gaps and excursions: numba's math.hypot is the C library's, as numpy.hypot."""
    from hcbf_qp.sim.lockstep_kernel import hypot_arrays

    xs, ys = _special_pairs()
    with np.errstate(over="ignore"):
        assert np.array_equal(hypot_arrays(xs, ys, cpython=False), np.hypot(xs, ys))


def test_no_svml_and_a_cache_folder():
    from hcbf_qp.sim.lockstep_kernel import environment

    env = environment()
    assert env["numba"] is not None
    assert env["svml"] is False  # switched off before numba reads its configuration


@pytest.fixture(scope="module")
def small_cohort():
    from test_sim_lockstep import _cohort, _reference, short_scenario

    sc = short_scenario()
    ops, seeds, runs = _cohort()
    sel = [runs[r] for r in (0, 2, 3, 5, 15)]  # derived, as printed, the other operators
    return ops, seeds, sel, sc, _reference(ops, seeds, sel, sc, 9.0)


def test_the_scalar_law_fallback_stops_answers_and_resumes(small_cohort, monkeypatch):
    """With the fast path's lower bound on s raised to 1e-2 m^2, every state nearer the centre goes to
    the scalar law (whose own fast path gives the same answer): the runs still equal the reference."""
    from test_sim_lockstep import _fresh, _log_diffs, _metric_diffs

    from hcbf_qp.sim import lockstep_kernel_run as lkr

    ops, seeds, sel, sc, refs = small_cohort
    monkeypatch.setattr(lkr, "_S_LO", 1e-2)
    calls = []
    orig = lkr.KernelEngine._fallbacks

    def counted(self):
        calls.append(int((self.Z[:, lkr.lk.Z_fb] == 1).sum()))
        orig(self)

    monkeypatch.setattr(lkr.KernelEngine, "_fallbacks", counted)
    got = simulate_lockstep(ops, seeds, [(i, _fresh(c)) for i, c in sel], scenario=sc, t_max=9.0,
                            keep_logs=range(len(sel)), kernel=True)
    assert sum(calls) > 100 and len(calls) > 10  # stopped many times, several runs at once
    for q, (log, m) in enumerate(refs):
        assert _log_diffs(log, got.logs[q]) == [], q
        assert _metric_diffs(m, got.metrics[q]) == [], q


def test_a_wrong_fallback_answer_is_caught(small_cohort, monkeypatch):
    """The resumed run uses the scalar law's answer: one ulp in it changes the run."""
    from test_sim_lockstep import _fresh, _log_diffs

    from hcbf_qp.sim import lockstep_kernel_run as lkr

    ops, seeds, sel, sc, refs = small_cohort
    monkeypatch.setattr(lkr, "_S_LO", 1e-2)
    orig = lkr.KernelEngine._fallbacks

    def bent(self):
        orig(self)
        self.fbo[:, 0] = np.nextafter(self.fbo[:, 0], np.inf)

    monkeypatch.setattr(lkr.KernelEngine, "_fallbacks", bent)
    got = simulate_lockstep(ops, seeds, [(i, _fresh(c)) for i, c in sel[:2]], scenario=sc, t_max=9.0,
                            keep_logs=range(2), kernel=True)
    assert any(_log_diffs(refs[q][0], got.logs[q]) for q in range(2))


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "numpy"])
def test_a_non_finite_state_raises_as_the_reference_does(kernel):
    from test_sim_lockstep import _prop, short_scenario

    from hcbf_qp.errors import NumericalRangeError
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import SimulatedOperator

    p = dataclasses.replace(sample_operators(1, 0)[0], T_N=1e-300)  # the lag's gain overflows: NaN phi_h
    sc = short_scenario()
    with pytest.raises(NumericalRangeError):
        simulate(SimulatedOperator(p), _prop(), scenario=sc, seed=0, t_max=2.0)
    with pytest.raises(NumericalRangeError):
        simulate_lockstep([SimulatedOperator(p)], [0], [(0, _prop())], scenario=sc, t_max=2.0, kernel=kernel)


@pytest.mark.parametrize("compiled", [False, True], ids=["scipy", "compiled"])
def test_the_noise_bank_is_each_stream_bit_for_bit(compiled):
    from hcbf_qp.sim import lockstep_kernel_noise

    ps = sample_operators(5, 1)
    ps[2] = dataclasses.replace(ps[2], noise_band=(3.0, 10.0), remnant_cutoff=2.0)  # groups of their own
    ps[3] = dataclasses.replace(ps[3], remnant_deg=0.0)  # no remnant drawn

    def streams():
        return [NoiseStream(p, np.random.SeedSequence(i), 9000, 0.002, 0.001) for i, p in enumerate(ps)]

    one = streams()
    bank = NoiseBank(streams(), compiled=lockstep_kernel_noise if compiled else None)
    for m, rows in ((2048, None), (2048, None), (1000, [0, 2, 4]), (7, [2])):
        M, Rm, W = bank.next(m, rows)
        for o, s in enumerate(one):
            if rows is not None and o not in rows:  # left behind: zeros, and no draws
                assert not M[:, o].any() and not Rm[:, o].any() and not W[o].any()
                continue
            p = s.next(m)
            for got, ref in zip((M[0, o], M[1, o], Rm[0, o], Rm[1, o], W[o]), p):
                assert np.array_equal(got, ref), (m, o)


def test_import_hcbf_qp_does_not_import_numba():
    code = textwrap.dedent("""
        import sys
        import hcbf_qp
        from hcbf_qp.sim import lockstep, reproduce
        assert lockstep.kernel_available()
        assert "numba" not in sys.modules, "numba imported"
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_without_a_writable_cache_folder_the_kernel_compiles_in_process():
    """Every cache locator failing (a read-only site-packages, no user cache): no caching, still runs."""
    code = textwrap.dedent("""
        import numba.core.caching as c
        def fail(self):
            raise OSError("read-only")
        c._CacheLocator.ensure_cache_path = fail
        from hcbf_qp.sim import lockstep_kernel as lk
        assert lk.environment()["cache_dir"] is None, lk.environment()
        assert lk.py_hypot(3.0, 4.0) == 5.0
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr

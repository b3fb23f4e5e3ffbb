"""The compiled lockstep kernel on several threads: the same bits whatever their number, safe from any thread.

tests/test_sim_lockstep.py checks every logged array of a cohort against the per-operator
``simulate`` (the suite runs it on one kernel thread, ``HCBF_QP_THREADS=1`` in conftest.py). Here
the same cohort on 1 and on 2 threads gives every logged array and every metric bit for bit (so
2 threads equal the per-operator runs too), also with many runs stopping for the scalar law;
``threads`` is checked before any work; numba's thread count is restored after a cohort; two
Python threads running cohorts at once under numba's workqueue (not thread-safe) are serialised
by the lock, and without it the process aborts (the check can fail).
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError, OutOfRangeError
from hcbf_qp.sim.lockstep import kernel_available, simulate_lockstep
from hcbf_qp.sim.loop import LOG_FIELDS

pytestmark = pytest.mark.skipif(not kernel_available(), reason="numba (the fast extra) is not installed")


def _pool() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _bits(res) -> list:
    """Every logged array and every metric of a LockstepResult, floats as their exact hex."""
    out = []
    for r, log in sorted(res.logs.items()):
        for f in LOG_FIELDS:
            a = np.asarray(getattr(log, f))
            out.append((r, f, a.shape, a.dtype.str, a.tobytes()))
        out.append((r, "finished", log.finished, repr(log.t_trigger)))
    for r, m in enumerate(res.metrics):
        out.append((r, m.controller, m.finished))
        for area, am in m.areas.items():
            for f in dataclasses.fields(am):
                v = getattr(am, f.name)
                out.append((r, area, f.name, v.hex() if isinstance(v, float) else repr(v)))
    return out


def _run(threads, monkeypatch=None, t_max=21.0):
    from test_sim_lockstep import _cohort, _fresh, short_scenario

    ops, seeds, runs = _cohort()
    runs = [(i, _fresh(c)) for i, c in runs]
    return simulate_lockstep(ops, seeds, runs, scenario=short_scenario(), t_max=t_max,
                             keep_logs=range(len(runs)), kernel=True, threads=threads)


needs_two = pytest.mark.skipif(kernel_available() and _pool() < 2, reason="numba's pool has one thread")


@needs_two
@pytest.mark.parametrize("fallbacks", [False, True], ids=["fast_path", "many_fallbacks"])
def test_one_and_two_threads_give_the_same_bits(fallbacks, monkeypatch):
    """Runs ending at many different steps, five unfinished, the automation, both contraction
    rules; with ``fallbacks`` the closed form's fast path is narrowed so that many runs stop for
    the scalar law in a block and resume (the driver's fallback on both thread counts)."""
    import numba

    from hcbf_qp.sim import lockstep_kernel_run as lkr

    stops = []
    if fallbacks:
        monkeypatch.setattr(lkr, "_S_LO", 1e-2)
        orig_fb = lkr.KernelEngine._fallbacks

        def counted(self):
            stops.append(int((self.Z[:, lkr.lk.Z_fb] == 1).sum()))
            orig_fb(self)

        monkeypatch.setattr(lkr.KernelEngine, "_fallbacks", counted)
    seen = []
    orig = lkr.launch

    def spy(fn, *a):
        seen.append(numba.get_num_threads())
        return orig(fn, *a)

    monkeypatch.setattr(lkr, "launch", spy)
    before = numba.get_num_threads()
    one = _run(1, t_max=21.0 if not fallbacks else 9.0)
    assert set(seen) == {1} and numba.get_num_threads() == before
    seen.clear()
    two = _run(2, t_max=21.0 if not fallbacks else 9.0)
    assert set(seen) == {2} and numba.get_num_threads() == before  # set for the call, restored
    if fallbacks:  # many stops, several runs at once, on both thread counts
        assert sum(stops) > 200 and max(stops) > 1
    a, b = _bits(one), _bits(two)
    assert len(a) == len(b) and len(a) > 1000
    assert a == b
    # the comparison sees one ulp anywhere
    log = two.logs[3]
    xa = log.x_a
    xa[len(xa) // 2, 0] = np.nextafter(xa[len(xa) // 2, 0], math.inf)
    assert _bits(two) != a


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_bad_threads_are_refused_before_any_work(bad, monkeypatch):
    import importlib

    from hcbf_qp.sim import lockstep_kernel_run as lkr
    from hcbf_qp.sim.controllers import SimpleHSC
    from hcbf_qp.sim.operator import SimulatedOperator
    from hcbf_qp.sim.operator_params import sample_operators
    from hcbf_qp.sim.reproduce import CohortConfig, run_cohort

    rp = importlib.import_module("hcbf_qp.sim.reproduce")
    ran = []
    monkeypatch.setattr(rp, "sample_operators", lambda *a: ran.append(a) or [])
    monkeypatch.setattr(lkr.KernelEngine, "_pack", lambda self: ran.append("kernel"))
    with pytest.raises(OutOfRangeError) as e:
        run_cohort(CohortConfig(operators=2), threads=bad)
    assert e.value.argument == "threads" and not ran
    op = SimulatedOperator(sample_operators(1, 0)[0])
    with pytest.raises(OutOfRangeError) as e:
        simulate_lockstep([op], [0], [(0, SimpleHSC())], t_max=1.0, threads=bad)
    assert e.value.argument == "threads" and not ran


def test_the_environment_names_the_threading_layer():
    import os

    from hcbf_qp.sim.lockstep_kernel import environment

    want = os.environ.get("NUMBA_THREADING_LAYER") or "workqueue"
    _run(1, t_max=0.5)  # a launch: numba has picked its layer
    assert environment()["threading_layer"] == want


def test_more_threads_than_numba_s_pool_are_refused():
    from hcbf_qp.sim.lockstep_threads import check_threads

    top = _pool()
    assert check_threads(top) == top and check_threads(1) == 1
    with pytest.raises(OutOfRangeError, match="NUMBA_NUM_THREADS"):
        check_threads(top + 1)


def test_the_default_is_the_environment_else_the_cores(monkeypatch):
    import os

    from hcbf_qp.sim.lockstep_threads import ENV, default_threads

    monkeypatch.setenv(ENV, "1")
    assert default_threads() == 1
    monkeypatch.delenv(ENV)
    assert default_threads() == min(len(os.sched_getaffinity(0)), _pool())
    for bad in ("two", "0", str(_pool() + 1)):
        monkeypatch.setenv(ENV, bad)
        with pytest.raises(InvalidInputError) as e:
            default_threads()
        assert e.value.argument == ENV


def test_numba_s_thread_count_is_restored_after_an_error(monkeypatch):
    import numba

    from hcbf_qp.sim import lockstep_kernel_run as lkr

    if _pool() < 2:
        pytest.skip("numba's pool has one thread")
    before = numba.get_num_threads()

    def boom(fn, *a):
        assert numba.get_num_threads() == 2
        raise RuntimeError("injected")

    monkeypatch.setattr(lkr, "launch", boom)
    with pytest.raises(RuntimeError, match="injected"):
        _run(2, t_max=1.0)
    assert numba.get_num_threads() == before


_CONCURRENT = textwrap.dedent("""
    import sys, threading
    sys.path.insert(0, {tests!r})
    from test_sim_lockstep_kernel_threads import _bits, _run
    from hcbf_qp.sim import lockstep_kernel_run as lkr, lockstep_threads as lt
    if {unguarded}:
        lkr.launch = lambda fn, *a: fn(*a)  # no lock: what the guard prevents
    ref = _bits(_run(1, t_max=4.0))
    out = []
    def work():
        for _ in range(4):
            out.append(_bits(_run(1, t_max=4.0)))
    ts = [threading.Thread(target=work) for _ in range(2)]
    [t.start() for t in ts]
    [t.join() for t in ts]
    assert len(out) == 8 and all(o == ref for o in out)
    print("ok", lt.threading_layer())
""")


@pytest.mark.parametrize("unguarded", [False, True], ids=["locked", "unguarded"])
def test_cohorts_in_two_python_threads_under_the_workqueue(unguarded):
    """numba's workqueue aborts the process when two threads launch parallel code at once; the lock
    in ``lockstep_threads.launch`` serialises them (the same bits as alone); without it: abort."""
    import os
    from pathlib import Path

    env = dict(os.environ, NUMBA_THREADING_LAYER="workqueue", HCBF_QP_THREADS="1")
    code = _CONCURRENT.format(tests=str(Path(__file__).parent), unguarded=unguarded)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env)
    if unguarded:
        assert out.returncode != 0 and "Concurrent access" in out.stderr, (out.returncode, out.stderr[-2000:])
    else:
        assert out.returncode == 0 and out.stdout.strip() == "ok workqueue", out.stderr[-2000:]


def test_the_kernel_s_rmse_distance_is_grid_project_s():
    """Where the grid does not prove the hinted point global, the kernel measures the RMSE's squared
    distance itself (``_rmse_d2``): ``GridProject.project``'s answer squared (the end of Area C
    beyond it), equal but for ``math.atan2`` in place of ``numpy.arctan2`` on arcs (a few ulp of the
    coordinates in the distance); points near the path, on the run-out and outside the grid. A wrong
    candidate table is caught."""
    from hcbf_qp.sim import lockstep_kernel as lk
    from hcbf_qp.sim.lockstep_path import GridProject, PathArrays
    from hcbf_qp.sim.scenario import default_scenario

    sc = default_scenario()
    grid = GridProject(sc.path)
    T = np.ascontiguousarray(PathArrays(sc.path)._T)
    n = T.shape[0]
    cand = np.ascontiguousarray(np.stack(grid._cand, axis=1), dtype=np.uint8)
    fin = sc.finish_s
    ex, ey = sc.path.point(fin)
    rng = np.random.default_rng(7)
    pts = sc.path.sample(0.05)
    P = np.concatenate([pts + rng.normal(scale=0.4, size=pts.shape),
                        pts[::10] + rng.normal(scale=30.0, size=pts[::10].shape)])  # some outside the grid
    x, y = P[:, 0].copy(), P[:, 1].copy()
    sg, dg = grid.project(x, y)
    ref = np.where(sg > fin, np.hypot(x - ex, y - ey) ** 2, dg * dg)
    _, inside = grid.cells(x, y)
    assert (~inside).sum() > 20 and (sg > fin).sum() > 20

    def kernel(cd):
        return np.array([lk._rmse_d2(T, n, cd, a, b, False, grid._lo[0], grid._lo[1], grid._h, grid._nx,
                                     grid._ny, fin, ex, ey) for a, b in zip(x.tolist(), y.tolist())])

    got = kernel(cand)
    # the distances agree to a few ulp of the coordinates (~50 m: an ulp is 7e-15 m): an ulp of an
    # arc's angle moves its point by about the radius times 1e-16
    err = np.abs(np.sqrt(got) - np.sqrt(ref))
    assert err.max() <= 4 * np.spacing(np.abs(P).max()) and (got == ref).mean() > 0.95, (err.max(),
                                                                                      (got == ref).mean())
    # the run-out: the end of Area C, exactly numpy.hypot's
    ro = np.array([lk._rmse_d2(T, n, cand, a, b, True, grid._lo[0], grid._lo[1], grid._h, grid._nx,
                               grid._ny, fin, ex, ey) for a, b in zip(x[:50].tolist(), y[:50].tolist())])
    assert np.array_equal(ro, np.hypot(x[:50] - ex, y[:50] - ey) ** 2)
    # one candidate dropped from every cell that has two or more: some distances change
    bent = cand.copy()
    multi = bent.sum(axis=1) > 1
    first = np.argmax(bent, axis=1)
    bent[np.flatnonzero(multi), first[multi]] = 0
    assert (kernel(bent) != ref).any()


def test_the_cli_passes_threads_and_refuses_a_bad_one(tmp_path, monkeypatch, capsys):
    import importlib

    from hcbf_qp import cli

    rp = importlib.import_module("hcbf_qp.sim.reproduce")
    got = []

    def fake(cfg, out, **kw):
        got.append(kw["threads"])
        raise SystemExit(0)

    monkeypatch.setattr(rp, "reproduce", fake)
    for argv, want in ((["--threads", "2"], 2), ([], None)):
        with pytest.raises(SystemExit):
            cli.main(["reproduce", "--operators", "1", "--out", str(tmp_path), "--no-progress", *argv])
        assert got[-1] == want
    n = len(got)
    for bad in ("0", "-1", "two"):
        with pytest.raises(SystemExit) as e:
            cli.main(["reproduce", "--out", str(tmp_path), "--threads", bad])
        assert e.value.code == 2 and "--threads" in capsys.readouterr().err
    assert len(got) == n

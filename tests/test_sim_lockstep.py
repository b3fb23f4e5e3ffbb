"""The lockstep engine equals the per-operator simulation it is checked against.

Every run of a cohort advanced together (``hcbf_qp.sim.lockstep``) must give the per-operator
``simulate`` log bit for bit and ``compute_metrics``'s metrics (sums over a run to 1e-12
relative); the pieces it is built from (chunked noise, the grid projection, CPython's hypot on
arrays, the streamed Welch power) equal their references; an injected difference is caught; what
lockstep does not support runs sequentially.
"""

from __future__ import annotations

import dataclasses
import importlib
import math

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError, UnknownNameError
from hcbf_qp.sim import lockstep_path
from hcbf_qp.sim.controllers import Automation, Proposed, SimpleHSC
from hcbf_qp.sim.lockstep import kernel_available, simulate_lockstep, unsupported
from hcbf_qp.sim.lockstep_noise import NoiseStream
from hcbf_qp.sim.lockstep_path import GridProject, py_hypot
from hcbf_qp.sim.loop import LOG_FIELDS, simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.noise import band_noise, first_order_noise
from hcbf_qp.sim.operator import ScriptedOperator, SimulatedOperator
from hcbf_qp.sim.operator_params import operator_streams, sample_operators
from hcbf_qp.sim.path import Path
from hcbf_qp.sim.reproduce import CohortConfig, run_cohort
from hcbf_qp.sim.scenario import Area, Obstacle, Scenario, default_scenario

reproduce = importlib.import_module("hcbf_qp.sim.reproduce")


def short_scenario() -> Scenario:
    """A short task with all three areas, arcs of both signs and the obstacle (about 12 s)."""
    moves = [("line", 1.5), ("arc", 3.0, 90.0), ("arc", 2.0, -90.0), ("line", 4.0), ("arc", 2.0, -90.0),
             ("arc", 1.5, 120.0), ("line", 0.3), ("line", 3.0)]
    path = Path.from_moves(moves)
    sA = path.segments[3].s0
    sB = sA + 4.0
    sC = path.segments[-1].s0
    bx, by = path.segments[3].start
    ob = Obstacle(track_x=bx + 2.5, path_y=by, start_below=4.5, trigger_s=sA)
    areas = (Area("A", 0.0, sA, 1.5), Area("B", sA, sB, 1.5), Area("C", sB, sC, 1.0))
    return Scenario(path=path, areas=areas, obstacle=ob, t_max=40.0)


def _prop(options=None, **kw):
    """The proposed controller on the circle's closed form (its formulation's fast step)."""
    return Proposed("circle", "closed_form", options=options, **kw)


def _cohort():
    """Operators (sampled, one slowed so it cannot finish), seeds and a mix of controllers."""
    params = sample_operators(4, 3)
    params.append(dataclasses.replace(params[0], speed_frac_A=0.15, speed_frac_C=0.15))
    ops = [SimulatedOperator(p) for p in params]
    ops.append(SimulatedOperator(params[1], side_effects=False))
    seeds = [s for _, s in operator_streams(len(params), 3)] + [12345]
    runs = []
    for i in range(len(ops)):
        runs.append((i, _prop(rate_limit="derived")))
        runs.append((i, SimpleHSC()))
        runs.append((i, _prop(rate_limit="as_printed")))
    runs.append((0, Automation()))
    runs.append((2, _prop({"K": 3.0, "C": 0.5, "alpha_max": 0.8}, saturation="scale", eps=0.05)))
    runs.append((3, _prop(v_max=1.5)))
    return ops, seeds, runs


def _fresh(ctrl):
    """A controller configured as ``ctrl`` (a new object: the reference run resets its own)."""
    if isinstance(ctrl, Proposed):
        return _prop({"K": ctrl.K, "C": ctrl.C, "alpha_max": ctrl.alpha_max}, eps=ctrl.eps,
                     rate_limit=ctrl.rate_limit, v_max=ctrl.v_max, saturation=ctrl.saturation)
    return type(ctrl)()


def _metric_diffs(ref, got, rtol=1e-12):
    """Fields of two RunMetrics that differ beyond ``rtol`` (ints, bools and None exactly)."""
    bad = []
    if ref.finished != got.finished or ref.controller != got.controller:
        bad.append("finished/controller")
    for area, am in ref.areas.items():
        bm = got.areas[area]
        for f in dataclasses.fields(am):
            x, y = getattr(am, f.name), getattr(bm, f.name)
            if x is None or y is None or (isinstance(x, (int, bool)) and not isinstance(x, float)):
                if x != y or type(x) is not type(y):
                    bad.append(f"{area}.{f.name}: {x!r} != {y!r}")
            elif abs(x - y) > rtol * max(abs(x), abs(y), 1e-300):
                bad.append(f"{area}.{f.name}: {x!r} != {y!r}")
    return bad


def _log_diffs(ref, got):
    bad = [f for f in LOG_FIELDS if not (getattr(ref, f).shape == getattr(got, f).shape
                                          and np.array_equal(getattr(ref, f), getattr(got, f)))]
    if ref.finished != got.finished or ref.t_trigger != got.t_trigger:
        bad.append("finished/t_trigger")
    return bad


T_MAX = 21.0  # most runs finish (15-20 s), some simple-HSC runs and the slowed operator's do not
KEEP = (0, 1, 2, 4, 13, 18, 19, 20)  # the runs whose full logs are kept (the others: metrics only)


def _reference(ops, seeds, runs, sc, t_max):
    out = []
    for i, ctrl in runs:
        c = _fresh(ctrl)
        log = simulate(SimulatedOperator(ops[i].params, side_effects=ops[i].side_effects), c, scenario=sc,
                       seed=seeds[i], t_max=t_max)
        out.append((log, compute_metrics(log, c if isinstance(c, Proposed) else None)))
    return out


ENGINES = [False, pytest.param(True, marks=pytest.mark.skipif(not kernel_available(), reason="numba"))]


@pytest.fixture(scope="module")
def reference_runs():
    sc = short_scenario()
    ops, seeds, runs = _cohort()
    return _reference(ops, seeds, runs, sc, T_MAX), (ops, seeds, runs, sc)


@pytest.fixture(scope="module", params=ENGINES, ids=["numpy", "kernel"])
def cohort_runs(request, reference_runs):
    refs, (ops, seeds, runs, sc) = reference_runs
    res = simulate_lockstep(ops, seeds, runs, scenario=sc, t_max=T_MAX, keep_logs=KEEP, kernel=request.param)
    assert res.engine == ("kernel" if request.param else "numpy")
    return res, refs, (ops, seeds, runs, sc)


def test_every_run_equals_the_per_operator_simulation(cohort_runs):
    res, refs, _ = cohort_runs
    lengths = set()
    assert set(res.logs) == set(KEEP)
    for r, (log, m) in enumerate(refs):
        if r in res.logs:
            assert _log_diffs(log, res.logs[r]) == [], f"run {r}"
        assert _metric_diffs(m, res.metrics[r]) == [], f"run {r}"
        lengths.add(len(log))
    # the runs end at different steps, and one hits t_max unfinished
    assert len(lengths) > 5
    assert [m.finished for _, m in refs].count(False) >= 3
    assert res.steps == max(lengths) == math.floor(T_MAX / 0.002) + 1
    # the law intervened, the obstacle started, the contraction was limited somewhere
    assert any(log.intervenes.any() for log, _ in refs)
    assert all(log.t_trigger is not None for log, _ in refs)
    assert any((log.beta_dot > (log.alpha - log.beta) / 0.1 + 1e-9).any() for log, _ in refs[:3])


def test_an_injected_difference_is_caught(cohort_runs):
    """One ulp in one operator's neuromuscular lag: the logs of its runs differ, the others do not."""
    _, _, (ops, seeds, runs, sc) = cohort_runs
    sel = [runs[r] for r in (0, 1, 3, 4)]  # operators 0 and 1, proposed and simple HSC
    refs = _reference(ops, seeds, sel, sc, 7.0)
    p = ops[1].params
    bent = list(ops)
    bent[1] = SimulatedOperator(dataclasses.replace(p, T_N=float(np.nextafter(p.T_N, 1.0))))
    got = simulate_lockstep(bent, seeds, [(i, _fresh(c)) for i, c in sel], scenario=sc, t_max=7.0,
                            keep_logs=range(len(sel)), kernel=cohort_runs[0].engine == "kernel")
    for q, (i, _) in enumerate(sel):
        diffs = _log_diffs(refs[q][0], got.logs[q])
        assert (diffs != []) == (i == 1), (q, diffs)


def test_numpy_arctan2_in_place_of_math_s_is_caught(reference_runs, monkeypatch):
    """The progress on an arc needs math.atan2: numpy's vectorised arctan2 changes the runs (numpy engine)."""
    _, (ops, seeds, runs, sc) = reference_runs
    sel = [runs[r] for r in (0, 1, 3)]
    refs = _reference(ops, seeds, sel, sc, 5.0)
    monkeypatch.setattr(lockstep_path, "polar_angle", np.arctan2)
    got = simulate_lockstep(ops, seeds, [(i, _fresh(c)) for i, c in sel], scenario=sc, t_max=5.0,
                            keep_logs=range(len(sel)), kernel=False)
    assert any(_log_diffs(refs[q][0], got.logs[q]) for q in range(len(sel)))


@pytest.fixture
def short_task(monkeypatch):
    sc = short_scenario()
    monkeypatch.setattr(reproduce, "default_scenario", lambda origin=(0.0, 0.0): sc)
    return sc


def test_run_cohort_engines_agree_in_all_three_conditions(short_task):
    cfg = CohortConfig(operators=2, seed=2)
    a = run_cohort(cfg, engine="lockstep")
    b = run_cohort(cfg, engine="sequential")
    assert (a.engine, b.engine) == ("lockstep" if kernel_available() else "lockstep_numpy", "sequential")
    assert set(a.runs) == {"proposed", "simple_hsc", "proposed_as_printed"}
    for key in a.runs:
        for ma, mb in zip(a.runs[key], b.runs[key]):
            assert _metric_diffs(mb, ma) == [], key
    assert set(a.logs) == set(b.logs) == {"proposed", "simple_hsc"}
    for key in a.logs:
        assert _log_diffs(b.logs[key], a.logs[key]) == []
        assert a.logs[key].meta == b.logs[key].meta == {"operator": 0, "run": key}
    # Table 1 itself (means and sd per area, the checks, exits, collisions) prints the same; the
    # paired differences' bootstrap intervals are not compared (with a handful of operators their
    # bias correction sits on ties that an ulp can tip: docs/lockstep.md)
    ta, tb = (reproduce.format_table1(x).split("Paired differences")[0] for x in (a, b))
    assert ta == tb

    ca, cb = a.cohort(), b.cohort()
    for key in ca:
        for area in ca[key]:
            for f, st in ca[key][area].items():
                for q in ("mean", "sd", "min", "max"):
                    assert st[q] == pytest.approx(cb[key][area][f][q], rel=1e-12, abs=1e-15), (key, area, f)


def test_what_lockstep_does_not_run_runs_sequentially(short_task):
    cfg = CohortConfig(operators=1, seed=0, formulation="ellipse", backend="auto")
    a = run_cohort(cfg, engine="lockstep")
    assert a.engine == "sequential"
    assert a.to_dict() == run_cohort(cfg, engine="sequential").to_dict()
    # small: the kernel if numba is installed, else the per-operator loop (the faster then)
    small = run_cohort(CohortConfig(operators=1), engine="auto").engine
    assert small == ("lockstep" if kernel_available() else "sequential")
    with pytest.raises(UnknownNameError):
        run_cohort(cfg, engine="fast")


def test_unsupported_pairs_are_named_and_refused():
    op = SimulatedOperator(sample_operators(1, 0)[0])
    assert unsupported(op, Proposed()) is None and unsupported(op, SimpleHSC()) is None
    assert "ScriptedOperator" in unsupported(ScriptedOperator(), SimpleHSC())
    assert "region law" in unsupported(op, Proposed("ellipse", "auto"))
    assert "region law" in unsupported(op, Proposed("circle", "casadi_daqp"))
    assert "allow_growth" in unsupported(op, Proposed(allow_growth=True))
    assert "switches" in unsupported(op, _prop({"activation": "offset"}))
    with pytest.raises(InvalidInputError, match="allow_growth"):
        simulate_lockstep([op], [0], [(0, Proposed(allow_growth=True))])
    with pytest.raises(InvalidInputError, match="operator index"):
        simulate_lockstep([op], [0], [(1, SimpleHSC())])
    with pytest.raises(InvalidInputError, match="seed"):
        simulate_lockstep([op], [0, 1], [(0, SimpleHSC())])
    with pytest.raises(InvalidInputError, match="keep_logs"):
        simulate_lockstep([op], [0], [(0, SimpleHSC())], keep_logs=[3])


@pytest.mark.parametrize("chunks", [[7, 1, 300, 2000], [4096]])
def test_chunked_noise_is_the_one_shot_noise(chunks):
    p = sample_operators(1, 9)[0]
    N = sum(chunks)
    ns = NoiseStream(p, np.random.SeedSequence(77), N, 0.002, 0.001)
    parts = [ns.next(m) for m in chunks]
    got = [np.concatenate([q[k] for q in parts]) for k in range(5)]
    rng = np.random.default_rng(np.random.SeedSequence(77))
    lo, hi = p.noise_band
    m0 = band_noise(rng, 2 * N, 0.001, lo, hi)
    m1 = band_noise(rng, 2 * N, 0.001, lo, hi)
    sd = math.radians(p.remnant_deg)
    r0 = first_order_noise(rng, N, 0.002, sd, p.remnant_cutoff)
    r1 = first_order_noise(rng, N, 0.002, sd, p.remnant_cutoff)
    w = first_order_noise(rng, N, 0.002, p.aim_wander_sd, p.aim_wander_cutoff)
    for a, b in zip(got, (m0, m1, r0, r1, w)):
        assert np.array_equal(a, b)


def test_grid_projection_is_path_project_bit_for_bit():
    sc = default_scenario()
    g = GridProject(sc.path)
    rng = np.random.default_rng(4)
    pts = sc.path.sample(0.003)
    x = np.concatenate([pts[:, 0] + rng.normal(0, 0.4, len(pts)), rng.uniform(-15, 60, 4000)])
    y = np.concatenate([pts[:, 1] + rng.normal(0, 0.4, len(pts)), rng.uniform(-40, 40, 4000)])
    s_ref, d_ref = sc.path.project(np.column_stack((x, y)))
    s, d = g.project(x, y)
    assert np.array_equal(s, s_ref) and np.array_equal(d, d_ref)
    assert (g.single >= 0).mean() > 0.5  # most cells have one candidate segment


def test_py_hypot_is_cpython_hypot_on_adversarial_inputs():
    rng = np.random.default_rng(0)
    x = rng.normal(size=20000) * np.exp(rng.normal(size=20000) * 20)
    y = rng.normal(size=20000) * np.exp(rng.normal(size=20000) * 20)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e300, 1.7976931348623157e308,
               3.0, 4.0, -1.5]
    xs = np.concatenate([x, np.repeat(special, len(special))])
    ys = np.concatenate([y, np.tile(special, len(special))])
    ref = np.array([math.hypot(a, b) for a, b in zip(xs.tolist(), ys.tolist())])
    got = py_hypot(xs, ys)
    assert np.array_equal(got, ref)
    assert (np.hypot(x, y) != ref[: x.size]).any()  # why the port exists


def test_without_numba_the_numpy_engines_run(short_task, monkeypatch):
    """No numba: auto takes numpy lockstep for large cohorts, the loop for small ones; kernel=True refused."""
    from hcbf_qp.sim import lockstep

    monkeypatch.setattr(lockstep, "kernel_available", lambda: False)
    asked = []

    def numpy_lockstep(work, bar, *, kernel, threads=None):  # records what ran; the runs come from the loop
        asked.append(kernel)
        return [reproduce._run_job(w) for w in work]

    monkeypatch.setattr(reproduce, "_run_lockstep", numpy_lockstep)
    cfg = CohortConfig(operators=1, seed=1)
    assert run_cohort(cfg, engine="auto").engine == "sequential" and asked == []
    assert run_cohort(cfg, engine="lockstep").engine == "lockstep_numpy" and asked == [False]
    monkeypatch.setattr(reproduce, "LOCKSTEP_MIN_RUNS", 3)
    assert run_cohort(cfg, engine="auto").engine == "lockstep_numpy" and asked == [False, False]
    op = SimulatedOperator(sample_operators(1, 0)[0])
    with pytest.raises(InvalidInputError, match="numba"):
        simulate_lockstep([op], [0], [(0, SimpleHSC())], kernel=True)


def test_the_readme_cohort_block_is_the_benchmarks_table():
    """The README's cohort figures are docs/speed-cohort.md, as benchmarks/bench_cohort.py wrote both."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    a = readme.index("<!-- bench_cohort:start -->") + len("<!-- bench_cohort:start -->")
    block = readme[a:readme.index("<!-- bench_cohort:end -->")].strip()
    table = (root / "docs" / "speed-cohort.md").read_text().split("\n\n", 1)[1].strip()
    assert block and block == table
    assert "python benchmarks/bench_cohort.py" in block and "1000 operators" in block

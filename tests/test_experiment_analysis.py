"""The bench's parts that need no SDL: trial files, protocol, mapping files, the statistics, the analysis."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from scipy import stats

from hcbf_qp.errors import InvalidInputError, UnknownNameError
from hcbf_qp.experiment.analysis import SMALL_N_CAVEAT, analyze, format_report, paired_comparison
from hcbf_qp.experiment.protocol import (
    Protocol,
    balanced_latin_square,
    check_participant,
    parse_condition,
    plan_session,
)
from hcbf_qp.experiment.trial import TrialRecord, load_trial, save_trial, timing_summary
from hcbf_qp.sim.loop import LOG_FIELDS, replay, simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.operator import SimulatedOperator
from hcbf_qp.sim.operator_params import sample_operators

# --- the paired statistics, against hand computation ------------------------------------------


def test_paired_comparison_reports_hcbf_qp_stats_with_hand_checked_numbers():
    a = [1.0, 2.0, 4.0, 7.0]
    b = [0.5, 2.5, 3.0, 5.0]
    sd = math.sqrt((0.0625 + 1.5625 + 0.0625 + 1.5625) / 3)  # d = 0.5, -0.5, 1, 2: mean 0.75
    r = paired_comparison(a, b, label="x")
    assert r["n"] == 4 and r["mean_diff"] == pytest.approx(0.75, rel=1e-15) == r["mean"]
    assert r["sd"] == pytest.approx(sd, rel=1e-14)
    t = 0.75 / (sd / 2)
    assert r["p_t"] == pytest.approx(2 * stats.t.sf(t, 3), rel=1e-12)
    lo, hi = r["ci95"]
    assert lo < 0.75 < hi and (lo, hi) == (r["ci_low"], r["ci_high"])
    # Wilcoxon, exact with the tie |0.5| = |-0.5|: of the 16 sign patterns of the mid-ranks
    # (1.5, 1.5, 3, 4), those with T- <= 1.5 or T+ <= 1.5 are 3 + 3: p = 6/16
    assert r["p_wilcoxon"] == pytest.approx(6 / 16, rel=1e-12)
    assert r["caveat"] == SMALL_N_CAVEAT and r["caveats"]
    json.dumps(r, allow_nan=False)


def test_paired_comparison_exact_wilcoxon_floor_for_four_participants():
    # every participant better by a distinct amount: the smallest two-sided exact p for n = 4 is 2/16
    r = paired_comparison([1.1, 2.2, 3.3, 4.4], [1.0, 2.0, 3.0, 4.0])
    assert r["p_wilcoxon"] == pytest.approx(0.125, rel=1e-12)
    r8 = paired_comparison(np.arange(8) + np.linspace(0.1, 0.8, 8), np.arange(8))
    assert r8["p_wilcoxon"] == pytest.approx(2 / 2**8, rel=1e-12) and r8["caveat"] == ""


def test_paired_comparison_undefined_cases_and_bad_input():
    r = paired_comparison([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])  # no difference at all
    assert r["mean_diff"] == 0.0 and r["ci95"] == [0.0, 0.0]
    assert r["p_t"] is None and r["p_wilcoxon"] is None
    with pytest.raises(InvalidInputError):
        paired_comparison([1.0, 2.0], [1.0])
    with pytest.raises(InvalidInputError):
        paired_comparison([1.0, math.nan], [1.0, 2.0])


# --- protocol ----------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_balanced_latin_square_is_latin_and_balanced(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (2 * n if n % 2 else n)
    for r in rows:
        assert sorted(r) == list(range(n))
    for c in range(n):  # every condition in every position equally often
        for pos in range(n):
            assert sum(r[pos] == c for r in rows) == len(rows) // n
    if n > 1:  # every ordered pair adjacent equally often (carry-over balance)
        counts = {}
        for r in rows:
            for a, b in itertools.pairwise(r):
                counts[(a, b)] = counts.get((a, b), 0) + 1
        assert len(counts) == n * (n - 1) and len(set(counts.values())) == 1


def test_plan_session_counterbalances_two_conditions_with_practice_first():
    p = Protocol((parse_condition("proposed"), parse_condition("simple_hsc")), trials=2, practice=1)
    order0, plan0 = plan_session(p, 0)
    order1, plan1 = plan_session(p, 1)
    assert order0 == [0, 1] and order1 == [1, 0]
    assert [(t.condition.name, t.practice) for t in plan1] == [
        ("simple_hsc", True),
        ("simple_hsc", False),
        ("simple_hsc", False),
        ("proposed", True),
        ("proposed", False),
        ("proposed", False),
    ]
    assert [t.number for t in plan1] == list(range(1, 7))
    assert plan1[0].filename == "trial-001-simple_hsc-practice.npz"
    assert len({t.seed for t in plan0 + plan1}) == 12


def test_participant_ids_and_conditions_are_checked():
    assert check_participant("P01") == "P01"
    for bad in ("", "Jane Doe", "a/b", "x" * 33, 7):
        with pytest.raises(InvalidInputError):
            check_participant(bad)
    c = parse_condition("proposed/ellipse")
    assert (c.controller, c.formulation, c.backend, c.tag) == (
        "proposed",
        "ellipse",
        "closed_form",
        "proposed+ellipse",
    )
    assert parse_condition("proposed/circle/clarabel").make().law is not None
    for bad in ("manual", "simple_hsc/circle", "proposed/nonsense", "proposed/a/b/c"):
        with pytest.raises(InvalidInputError):
            parse_condition(bad)
    with pytest.raises(UnknownNameError):
        parse_condition("proposed/circle/no_such_backend")
    with pytest.raises(InvalidInputError):
        Protocol((parse_condition("proposed"), parse_condition("proposed")))


# --- trial files -------------------------------------------------------------------------------


def _record(
    controller="proposed", participant="P01", trial=1, seed=5, t_max=6.0, outcome="finished", practice=False
):
    cond = parse_condition(controller)
    log = simulate(SimulatedOperator(sample_operators(1, seed)[0]), cond.make(), seed=seed, t_max=t_max)
    meta = {
        "participant": participant,
        "condition": cond.name,
        "condition_config": cond.to_dict(),
        "trial": trial,
        "practice": practice,
        "outcome": outcome,
        "message": "",
        "realtime": True,
        "scenario": {"t_max": 150.0},
    }
    periods = np.full(len(log) - 1, 0.002) + np.linspace(0, 1e-4, len(log) - 1)
    return TrialRecord(log, periods, np.arange(3) * 0.01, np.ones((3, 2)) * 0.1, meta)


def test_trial_file_round_trip_is_exact_and_replays(tmp_path):
    rec = _record()
    p = save_trial(tmp_path / "t.npz", rec)
    back = load_trial(p)
    for name in LOG_FIELDS:
        a, b = getattr(rec.log, name), getattr(back.log, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert back.meta["hcbf_qp_version"] and back.meta["format"].startswith("hcbf-qp bench trial")
    assert back.log.controller == "proposed" and back.log.t_trigger == rec.log.t_trigger
    np.testing.assert_array_equal(back.periods, rec.periods)
    # the stored log is the simulator's: its inputs replay to the same trajectory
    again = replay(back.log, parse_condition("proposed").make())
    assert again.x_a.tobytes() == rec.log.x_a.tobytes()
    assert compute_metrics(back.log).areas["A"].rmse == compute_metrics(rec.log).areas["A"].rmse


def test_load_trial_rejects_other_files(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"not a zip")
    with pytest.raises(InvalidInputError):
        load_trial(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", a=np.zeros(2))
    with pytest.raises(InvalidInputError, match="missing"):
        load_trial(tmp_path / "y.npz")


def test_timing_summary_by_hand():
    p = np.array([0.002] * 98 + [0.004, 0.010])
    t = timing_summary(p, 0.002)
    assert t["median_ms"] == pytest.approx(2.0) and t["worst_ms"] == pytest.approx(10.0)
    assert t["late"] == 2 and t["steps"] == 100
    assert t["p99_ms"] == pytest.approx(1e3 * np.percentile(p, 99))


# --- the analysis ------------------------------------------------------------------------------


def test_analyze_builds_table1_and_paired_comparisons(tmp_path):
    # three participants x two conditions; one practice and one aborted trial that must not count
    pids = ["P01", "P02", "P03"]
    per = {}
    for i, pid in enumerate(pids):
        d = tmp_path / f"participant-{pid}"
        d.mkdir()
        for j, c in enumerate(("proposed", "simple_hsc")):
            rec = _record(c, pid, j + 1, seed=10 + i, t_max=4.0, outcome="time_cap")
            save_trial(d / f"trial-00{j + 1}-{c}.npz", rec)
            per[(pid, c)] = compute_metrics(rec.log).areas["all"].rmse
        save_trial(
            d / "trial-009-proposed-practice.npz", _record("proposed", pid, 9, practice=True, t_max=1.0)
        )
        save_trial(d / "trial-010-proposed.npz", _record("proposed", pid, 10, t_max=1.0, outcome="aborted"))
    with pytest.raises(InvalidInputError, match="none finished"):
        analyze(tmp_path)  # only time-capped trials: not used unless asked
    an = analyze(tmp_path, include_unfinished=True)
    assert an.conditions == ["proposed", "simple_hsc"] and an.participants == pids
    for pid in pids:
        assert an.table["proposed"][pid]["all"]["rmse"] == per[(pid, "proposed")]
    cmp = next(c for c in an.comparisons if c["area"] == "all" and c["metric"] == "rmse")
    want = paired_comparison([per[(p, "proposed")] for p in pids], [per[(p, "simple_hsc")] for p in pids])
    assert cmp["mean_diff"] == want["mean_diff"] and cmp["ci95"] == want["ci95"] and cmp["n"] == 3
    assert cmp["wilcoxon_p"] == want["wilcoxon_p"] and cmp["ttest_p"] == want["ttest_p"]
    m = an.summary["simple_hsc"]["all"]["rmse"]
    assert m["mean"] == pytest.approx(np.mean([per[(p, "simple_hsc")] for p in pids]), rel=1e-15)
    assert sum(not t["used"] for t in an.trials) == 6
    text = format_report(an)
    assert "Table 1 (3 participant(s)" in text and "caveat" in text and "practice" in text
    assert an.timing["pooled"]["steps"] == sum(t["steps"] for t in an.timing["per_trial"])
    json.dumps(an.to_dict(), allow_nan=False)


def test_analyze_rejects_a_missing_or_empty_folder(tmp_path):
    with pytest.raises(InvalidInputError):
        analyze(tmp_path / "nope")
    with pytest.raises(InvalidInputError):
        analyze(tmp_path)


# --- mapping files (no SDL needed to read one) -------------------------------------------------


def test_mapping_file_defaults_and_round_trip(tmp_path):
    from hcbf_qp.experiment.devices import Mapping, load_mapping, mapping_from_dict

    assert load_mapping(None) == Mapping()
    m = mapping_from_dict(
        {"stick_x": {"axis": 3, "deadzone": 0.05}, "gripper": {"axis": 4, "closed": 30000, "open": -30000}}
    )
    assert m.stick_x.axis == 3 and m.stick_x.deadzone == 0.05 and m.stick_y.invert
    p = tmp_path / "m.json"
    p.write_text(json.dumps(m.to_dict()))
    assert load_mapping(p) == m


@pytest.mark.parametrize(
    "doc, entry",
    [
        ({"stick_z": {"axis": 0}}, "stick_z"),
        ({"stick_x": {"axis": -1}}, "stick_x.axis"),
        ({"stick_x": {"axis": "leftx"}}, "game_controller"),
        ({"stick_x": {"axis": 0, "deadzone": 0.7}}, "deadzone"),
        ({"gripper": {"axis": 2, "closed": 100, "open": 100}}, "calibrate"),
        ({"gripper": {"axis": 2, "closed": 40000}}, "gripper.closed"),
        ({"force_sign_x": 2}, "force_sign_x"),
        ({"abort_button": -1}, "abort_button"),
        ({"force_full_scale": 0}, "force_full_scale"),
    ],
)
def test_bad_mapping_entries_are_named(doc, entry):
    from hcbf_qp.experiment.devices import MappingFileError, mapping_from_dict

    with pytest.raises(MappingFileError, match=entry):
        mapping_from_dict(doc)


def test_unreadable_mapping_files(tmp_path):
    from hcbf_qp.experiment.devices import MappingFileError, load_mapping

    with pytest.raises(MappingFileError, match="readable"):
        load_mapping(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"stick_x": ')
    with pytest.raises(MappingFileError, match="valid JSON"):
        load_mapping(tmp_path / "bad.json")


def test_everything_but_the_bench_works_without_pysdl2(tmp_path):
    # a fresh interpreter where "import sdl2" fails: the package, the CLI and the analysis still
    # work, and the bench says how to install what it needs
    import subprocess
    import sys

    (tmp_path / "participant-P01").mkdir()
    save_trial(tmp_path / "participant-P01" / "trial-001-proposed.npz", _record(t_max=1.0))
    code = f"""
import sys
sys.modules["sdl2"] = None  # any import of sdl2 raises ImportError
import hcbf_qp, hcbf_qp.experiment, hcbf_qp.experiment.bench, hcbf_qp.experiment.analysis
from hcbf_qp.cli import main
assert main(["experiment", "analyze", {str(tmp_path)!r}]) == 0
from hcbf_qp.experiment.devices import sdl
from hcbf_qp.experiment.trial import BenchError
try:
    sdl()
except BenchError as e:
    assert 'pip install "hcbf-qp[bench]"' in str(e), e
    print("OK")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Table 1 (1 participant(s)" in out.stdout and out.stdout.strip().endswith("OK")


def test_region_shape_finds_the_formulations_boundary():
    from hcbf_qp.experiment.window import RegionShape
    from hcbf_qp.sim.region_law import make_region_law

    circle = RegionShape(make_region_law("circle", "casadi_daqp").form, ())
    pts = circle.boundary((1.0, -2.0), 0.6, {})
    r = np.hypot(pts[:, 0] - 1.0, pts[:, 1] + 2.0)
    tol = 3 * 0.6 / 2**10  # the bisection's bracket after 10 halvings
    np.testing.assert_allclose(r, 0.6, atol=tol)
    form = make_region_law("ellipse", "closed_form").form
    shape = RegionShape(form, ("path_angle", "path_rate"))
    ctx0 = {"path_angle": 0.0, "path_rate": 0.0}
    p0 = shape.boundary((0.0, 0.0), 0.8, ctx0)
    n = p0.shape[0]
    d = form.excursion(p0, np.zeros((n, 2)), np.full(n, 0.8), path_angle=np.zeros(n), path_rate=np.zeros(n))
    assert np.abs(d).max() < 3 * 0.8 / 2**10 * 1.01
    r0 = np.hypot(*p0.T)
    assert r0.max() / r0.min() > 1.5  # an ellipse, not a circle
    # turned with the path: at a quarter turn the boundary is the same one rotated by 90 degrees
    p90 = shape.boundary((0.0, 0.0), 0.8, {"path_angle": math.pi / 2, "path_rate": 0.0})
    rot = np.column_stack([-p0[:, 1], p0[:, 0]])
    k = n // 4  # ray j of the rotated set is ray j + n/4 of the original
    np.testing.assert_allclose(np.roll(p90, -k, axis=0)[: n - k], rot[: n - k], atol=3 * 0.8 / 2**10 * 2)

"""Sweep specs, designs, keys, the store and the in-process runner (no Dask needed here)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

pytest.importorskip("pyarrow")

import hcbf_qp
from hcbf_qp import cli
from hcbf_qp.errors import CaseFileError, InvalidInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.sweep import SweepSpec, load_spec, point_key, read_results, run_sweep
from hcbf_qp.sweep import run as sweep_run

SHORT = {"scenario.t_max": 2.0}


def _spec(**kw):
    doc = {"operators": 1, "fixed": dict(SHORT), "axes": {"law.K": [0.5, 2.0]}}
    doc.update(kw)
    return SweepSpec.from_dict(doc)


# --- designs -------------------------------------------------------------------------


def test_grid_is_the_product_in_written_order_with_seeds_fastest():
    sp = SweepSpec.from_dict(
        {
            "axes": {"law.K": [1.0, 2.0], "rate_limit": ["derived", "as_printed"]},
            "seeds": [3, 4],
            "fixed": SHORT,
        }
    )
    pts = sp.points()
    assert len(pts) == 8
    got = [(p.values["law.K"], p.values["rate_limit"], p.values["seed"]) for p in pts]
    want = [(k, r, s) for k in (1.0, 2.0) for r in ("derived", "as_printed") for s in (3, 4)]
    assert got == want
    assert [p.index for p in pts] == list(range(8))
    assert pts[0].config["law"] == {"K": 1.0} and pts[0].config["seed"] == 3
    assert pts[0].config["scenario"] == {"t_max": 2.0}
    assert pts[0].config["formulation"] == "circle" and pts[0].config["operators"] == 4


def test_latin_hypercube_puts_one_sample_in_each_stratum():
    n = 7
    sp = SweepSpec.from_dict(
        {
            "design": "lhs",
            "samples": n,
            "design_seed": 5,
            "fixed": SHORT,
            "axes": {
                "law.K": {"low": 0.5, "high": 3.0},
                "law.alpha_max": {"low": 0.3, "high": 1.5, "log": True},
                "rate_limit": ["derived", "as_printed"],
            },
        }
    )
    vals = sp.design_values()
    assert len(vals) == n
    k = np.array([v["law.K"] for v in vals])
    assert sorted(np.floor((k - 0.5) / (2.5 / n)).astype(int).tolist()) == list(range(n))
    a = np.array([v["law.alpha_max"] for v in vals])
    u = (np.log(a) - np.log(0.3)) / (np.log(1.5) - np.log(0.3))
    assert sorted(np.floor(u * n).astype(int).tolist()) == list(range(n))
    assert {v["rate_limit"] for v in vals} <= {"derived", "as_printed"}
    assert sp.design_values() == vals  # seeded
    other = SweepSpec.from_dict({**sp.to_dict(), "design_seed": 6}).design_values()
    assert other != vals


def test_random_design_is_seeded_and_within_range_integers_rounded():
    doc = {
        "design": "random",
        "samples": 20,
        "fixed": SHORT,
        "axes": {"operators": {"low": 1, "high": 3, "integer": True}, "law.C": {"low": 0.5, "high": 2.0}},
    }
    v1 = SweepSpec.from_dict(doc).design_values()
    assert v1 == SweepSpec.from_dict(doc).design_values()
    assert all(isinstance(v["operators"], int) and 1 <= v["operators"] <= 3 for v in v1)
    assert all(0.5 <= v["law.C"] <= 2.0 for v in v1)
    assert v1 != SweepSpec.from_dict({**doc, "design_seed": 1}).design_values()


def test_round_trip_to_dict():
    sp = _spec(seeds=[0, 1], conditions=["proposed", "simple_hsc", "automation"])
    again = SweepSpec.from_dict(sp.to_dict())
    assert [p.key for p in again.points()] == [p.key for p in sp.points()]


# --- keys ------------------------------------------------------------------------------


def test_point_key_is_the_hash_of_config_and_version():
    pt = _spec().points()[0]
    text = json.dumps(
        {"config": pt.config, "hcbf_qp": hcbf_qp.__version__}, sort_keys=True, separators=(",", ":")
    )
    assert pt.key == hashlib.sha256(text.encode()).hexdigest()[:20]
    assert point_key(pt.config, "0.0.0-other") != pt.key
    changed = dict(pt.config, eps=0.2)
    assert point_key(changed) != pt.key
    # a default written out explicitly is the same point
    same = SweepSpec.from_dict(
        {"operators": 1, "fixed": {**SHORT, "eps": 0.1}, "axes": {"law.K": [0.5, 2.0]}}
    )
    assert [p.key for p in same.points()] == [p.key for p in _spec().points()]


# --- errors before any work -------------------------------------------------------------


@pytest.mark.parametrize(
    ("doc", "err"),
    [
        ({"axes": {"nope": [1]}}, UnknownNameError),
        ({"axes": {"operator.nope": [1]}}, UnknownNameError),
        ({"axes": {"joystick.K_LL": [1]}}, UnknownNameError),
        ({"axes": {"scenario.speed_D": [1]}}, UnknownNameError),
        ({"axes": {"law.K": {"low": 1, "high": 2}}}, InvalidInputError),  # a range in a grid
        ({"axes": {"law.K": [-1.0]}}, InvalidInputError),  # the law rejects it
        ({"axes": {"nominal.K_tight": [-3.0]}}, InvalidInputError),
        ({"axes": {"joystick.K_L": [0.0]}}, InvalidInputError),
        ({"axes": {"scenario.speed_A": [5.0]}}, OutOfRangeError),
        ({"axes": {"law.K": []}}, InvalidInputError),
        ({"axes": {"law.K": [float("nan")]}}, InvalidInputError),
        ({"conditions": ["proposed", "manual"]}, UnknownNameError),
        ({"conditions": ["proposed"], "baseline": "simple_hsc"}, InvalidInputError),
        ({"design": "sobol"}, UnknownNameError),
        ({"design": "lhs", "axes": {"law.K": {"low": 1, "high": 2}}}, OutOfRangeError),  # no samples
        ({"design": "lhs", "samples": 3, "axes": {"law.K": {"low": 2, "high": 1}}}, OutOfRangeError),
        ({"seeds": [0], "axes": {"seed": [1, 2]}}, InvalidInputError),
        ({"seeds": [-1]}, OutOfRangeError),
        ({"operators": 0}, OutOfRangeError),
        ({"metrics": ["speed"]}, UnknownNameError),
        ({"colour": "red"}, UnknownNameError),
        ({"fixed": {"law.K": 1.0}, "axes": {"law.K": [1.0]}}, InvalidInputError),
        ({"axes": {"formulation": ["no_such_shape"]}}, UnknownNameError),
    ],
)
def test_bad_specs_are_typed_errors(doc, err):
    with pytest.raises(err):
        SweepSpec.from_dict(doc)


def test_load_spec_toml_and_its_errors(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "x"\noperators = 1\n[fixed]\n"scenario.t_max" = 2.0\n[axes]\n"law.K" = [1.0, 2.0]\n')
    sp = load_spec(p)
    assert sp.name == "x" and len(sp.points()) == 2 and sp.source == p.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(CaseFileError):
        load_spec(bad)
    with pytest.raises(CaseFileError):
        load_spec(tmp_path / "missing.toml")
    assert cli.main(["sweep", str(bad), "--scheduler", "inline", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()  # nothing written before the spec was checked


# --- the runner in this process ----------------------------------------------------------


def test_tidy_tables_nulls_not_nan_and_differences_recomputed(tmp_path):
    import pyarrow.compute as pc

    sp = _spec(operators=3, conditions=["proposed", "simple_hsc", "automation"])
    run = run_sweep(sp, tmp_path, scheduler="inline", progress=False)
    assert run.complete and len(run.computed) == 2
    res = run.results
    assert res.num_rows == 2 * 3 * 3 * 4
    assert res.column_names[:2] == ["law.K", "point"]
    for name in res.column_names:
        col = res.column(name)
        if col.type == "double":
            assert not pc.any(pc.is_nan(col)).as_py(), name
    hsc = res.filter(pc.equal(res.column("condition"), "simple_hsc"))
    assert hsc.column("exits").null_count == hsc.num_rows  # no region: null, not 0 and not NaN
    df = read_results(tmp_path)
    dd = read_results(tmp_path, "differences")
    for cond in ("proposed", "automation"):
        for area in ("A", "all"):
            a = df[(df.point == 1) & (df.condition == cond) & (df.area == area)].sort_values("operator")
            b = df[(df.point == 1) & (df.condition == "simple_hsc") & (df.area == area)].sort_values(
                "operator"
            )
            row = dd[(dd.point == 1) & (dd.condition == cond) & (dd.area == area) & (dd.metric == "rmse")]
            assert len(row) == 1 and row.n.iloc[0] == 3 and row.baseline.iloc[0] == "simple_hsc"
            assert row["mean"].iloc[0] == pytest.approx(a.rmse.mean() - b.rmse.mean(), rel=1e-12, abs=1e-15)
    assert (
        (tmp_path / "results.csv").read_text().splitlines()[0].startswith('"law.K","point","key","operator"')
    )
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert [p["key"] for p in doc["points"]] == [p.key for p in sp.points()]


def test_a_point_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    real = sweep_run._simulate_point

    def flaky(config, baseline, metrics):
        if config["seed"] == 1:
            raise ValueError("injected failure")
        return real(config, baseline, metrics)

    monkeypatch.setattr(sweep_run, "_simulate_point", flaky)
    sp = _spec(seeds=[0, 1, 2], axes={"law.K": [1.0]})
    run = run_sweep(sp, tmp_path, scheduler="inline", progress=False)
    assert run.complete and len(run.errors) == 1
    bad = sp.points()[1].key
    assert run.errors[bad] == "ValueError: injected failure"
    df = read_results(tmp_path)
    err = df[df.point == 1]
    assert len(err) == 1 and err.error.iloc[0] == "ValueError: injected failure" and err.rmse.isna().all()
    assert len(df[df.point == 0]) == len(df[df.point == 2]) == 2 * 4
    again = run_sweep(sp, tmp_path, scheduler="inline", progress=False)
    assert again.computed == [] and len(again.skipped) == 3
    monkeypatch.setattr(sweep_run, "_simulate_point", real)
    fixed = run_sweep(sp, tmp_path, scheduler="inline", progress=False, retry_errors=True)
    assert fixed.computed == [bad] and not fixed.errors
    assert read_results(tmp_path).error.isna().all()


def test_cli_exit_status_is_1_when_a_point_raised(tmp_path, monkeypatch):
    def broken(config, baseline, metrics):
        raise RuntimeError("boom")

    monkeypatch.setattr(sweep_run, "_simulate_point", broken)
    p = tmp_path / "s.toml"
    p.write_text('operators = 1\n[fixed]\n"scenario.t_max" = 2.0\n')
    assert (
        cli.main(["sweep", str(p), "--scheduler", "inline", "--out", str(tmp_path / "o"), "--no-progress"])
        == 1
    )


def test_an_interrupted_client_loses_nothing_finished(tmp_path, monkeypatch):
    sp = _spec(seeds=[0, 1], axes={"law.K": [0.5, 2.0]})  # 4 points
    ref = run_sweep(sp, tmp_path / "ref", scheduler="inline", progress=False)
    calls = {"n": 0}
    real = sweep_run.run_point

    def interrupted(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(sweep_run, "run_point", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(sp, tmp_path / "out", scheduler="inline", progress=False)
    finished = sorted(p.stem for p in (tmp_path / "out" / "points").glob("*.json"))
    assert finished == sorted(p.key for p in sp.points()[:2])
    assert not list((tmp_path / "out" / "points").glob(".*"))  # no partial file left behind
    monkeypatch.setattr(sweep_run, "run_point", real)
    resumed = run_sweep(sp, tmp_path / "out", scheduler="inline", progress=False)
    assert sorted(resumed.skipped) == finished and len(resumed.computed) == 2
    assert (tmp_path / "out" / "results.csv").read_bytes() == (tmp_path / "ref" / "results.csv").read_bytes()
    assert resumed.results.equals(ref.results)


def test_operator_override_and_nominal_change_the_numbers(tmp_path):
    sp = SweepSpec.from_dict(
        {
            "operators": 2,
            "conditions": ["simple_hsc"],
            "baseline": "simple_hsc",
            "fixed": SHORT,
            "axes": {"operator.remnant_deg": [0.2, 1.5]},
        }
    )
    df = run_sweep(sp, tmp_path, scheduler="inline", progress=False).results.to_pandas()
    a = df[(df.point == 0) & (df.area == "A")].rmse.to_numpy()
    b = df[(df.point == 1) & (df.area == "A")].rmse.to_numpy()
    assert (a != b).all()


def test_plot_writes_one_png_per_axis(tmp_path):
    pytest.importorskip("pandas")
    p = tmp_path / "s.toml"
    p.write_text(
        'operators = 2\nseeds = [0, 1]\n[fixed]\n"scenario.t_max" = 2.0\n[axes]\n"law.K" = [0.5, 2.0]\n'
    )
    code = cli.main(
        ["sweep", str(p), "--scheduler", "inline", "--out", str(tmp_path / "o"), "--plot", "--no-progress"]
    )
    assert code == 0
    for name in ("plot_law_K.png", "plot_seed.png"):
        assert (tmp_path / "o" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_band_is_the_student_interval():
    from hcbf_qp.sweep.plot import band

    m, lo, hi = band([1.0, 2.0, 3.0])
    # t_{0.975, 2} = 4.302652729911275 (tables), s = 1, n = 3
    assert m == 2.0 and hi - m == pytest.approx(4.302652729911275 / np.sqrt(3), rel=1e-9) and lo == 2 * m - hi
    assert band([5.0]) == (5.0, 5.0, 5.0)


def test_unreachable_scheduler_is_a_typed_error(tmp_path):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    sp = _spec()
    with pytest.raises(InvalidInputError, match="running Dask scheduler"):
        run_sweep(sp, tmp_path, scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    with pytest.raises(InvalidInputError):
        run_sweep(sp, tmp_path, scheduler="localhost:8786", progress=False)
    assert not list((tmp_path / "points").glob("*.json"))

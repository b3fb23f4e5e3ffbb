"""The main job: determinism, cohort sampling, the ``hcbf-qp reproduce`` command end to end."""

from __future__ import annotations

import csv
import json

import pytest

from hcbf_qp import cli
from hcbf_qp.errors import OutOfRangeError, UnknownNameError
from hcbf_qp.sim.operator_params import OPERATOR_RANGES, sample_operators
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, run_cohort, write_results


def test_cohort_is_reproducible_bit_for_bit_and_independent_of_the_workers(tmp_path):
    cfg = CohortConfig(operators=2, seed=5)
    a = run_cohort(cfg, jobs=1)
    b = run_cohort(cfg, jobs=2)
    write_results(a, tmp_path / "a", figures=False)
    write_results(b, tmp_path / "b", figures=False)
    ja = (tmp_path / "a" / "metrics.json").read_bytes()
    assert ja == (tmp_path / "b" / "metrics.json").read_bytes()
    assert (tmp_path / "a" / "metrics.csv").read_bytes() == (tmp_path / "b" / "metrics.csv").read_bytes()
    data = json.loads(ja)
    assert data["config"]["seed"] == 5 and len(data["operators"]) == 2
    assert set(data["runs"]) == {"proposed", "simple_hsc", "proposed_as_printed"}
    assert data["cohort"]["proposed"]["all"]["rmse"]["n"] == 2
    # the table prints both methods, every area and the paper's values
    table = format_table1(a)
    for text in ("Area A", "Area B", "Area C", "All areas", "[0.398]", "[57.13]", "region exits"):
        assert text in table


def test_operators_do_not_depend_on_the_cohort_size_and_stay_in_their_ranges():
    four = sample_operators(4, 0)
    many = sample_operators(32, 0)
    assert many[:4] == four
    assert sample_operators(4, 1) != four
    for op in many:
        for name, (lo, hi) in OPERATOR_RANGES.items():
            assert lo <= getattr(op, name) <= hi
        assert 0.4 <= op.reaction_time <= 1.5 and op.crosstalk_sign in (-1.0, 1.0)


def test_cli_reproduce_end_to_end(tmp_path, capsys):
    out = tmp_path / "res"
    code = cli.main(["reproduce", "--operators", "1", "--seed", "3", "--out", str(out), "--no-progress"])
    assert code == 0
    stdout = capsys.readouterr().out
    assert "Table 1" in stdout and "Area B" in stdout and "Simple HSC" in stdout
    names = {p.name for p in out.iterdir()}
    assert names == {
        "metrics.json",
        "metrics.csv",
        "table1.txt",
        "fig4_trajectories.png",
        "fig5_region.png",
        "fig6_inputs.png",
    }
    for png in ("fig4_trajectories.png", "fig5_region.png", "fig6_inputs.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert len(rows) == 3 * 4  # three runs x (A, B, C, all) for one operator
    assert {r["run"] for r in rows} == {"proposed", "simple_hsc", "proposed_as_printed"}
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["operators"] == 1 and doc["config"]["rate_limit"] == "derived"
    assert doc["checks"]["unfinished"] == {"proposed": 0, "simple_hsc": 0, "proposed_as_printed": 0}


def test_cli_reports_bad_input_by_name(tmp_path, capsys):
    code = cli.main(["reproduce", "--operators", "1", "--formulation", "hexagon", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "formulation='hexagon'" in err and "'circle'" in err
    with pytest.raises(SystemExit) as exc:
        cli.main(["reproduce", "--operators", "0"])
    assert exc.value.code == 2
    assert "expected a positive integer" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--rate-limit", "printed"])
    assert cli.main([]) == 0  # no subcommand: help
    assert "reproduce" in capsys.readouterr().out


def test_cohort_config_validation():
    with pytest.raises(OutOfRangeError, match="operators=0"):
        CohortConfig(operators=0)
    with pytest.raises(OutOfRangeError, match="seed=-1"):
        CohortConfig(seed=-1)
    with pytest.raises(UnknownNameError, match="rate_limit='printed'"):
        CohortConfig(rate_limit="printed")
    with pytest.raises(UnknownNameError, match="backend='cplex'"):
        CohortConfig(backend="cplex")


def test_run_cohort_with_given_operators_matches_the_drawn_cohort():
    from dataclasses import replace

    from hcbf_qp.errors import InvalidInputError

    cfg = CohortConfig(operators=1, seed=2)
    drawn = run_cohort(cfg)
    given = run_cohort(cfg, operators=sample_operators(1, 2))
    assert [m.to_dict() for m in drawn.runs["proposed"]] == [m.to_dict() for m in given.runs["proposed"]]
    stiff = run_cohort(cfg, operators=[replace(sample_operators(1, 2)[0], K_tight=20.0)])
    assert stiff.operators[0].K_tight == 20.0
    assert stiff.runs["simple_hsc"][0].to_dict() != drawn.runs["simple_hsc"][0].to_dict()
    with pytest.raises(InvalidInputError, match="operators"):
        run_cohort(cfg, operators=[])


def test_the_paired_differences_are_computed_once_and_again_when_a_run_changes(monkeypatch):
    """The table, the checks and the JSON share one bootstrap per set of values; a changed run's
    metrics give fresh differences equal to an uncached computation."""
    import importlib
    from dataclasses import replace as dc_replace

    reproduce = importlib.import_module("hcbf_qp.sim.reproduce")  # the package's name is a function

    res = run_cohort(CohortConfig(operators=3, seed=2))
    calls = []
    real = reproduce.paired_difference

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(reproduce, "paired_difference", counting)
    first = res.differences()
    n = len(calls)
    assert n == 8  # rmse and time over A, B, C and all areas
    format_table1(res)
    res.checks()
    res.to_dict()
    assert len(calls) == n  # served from the cache
    again = res.differences()
    assert again == first and again is not first  # a fresh dict each time: a caller may edit it
    again["rmse"].clear()
    assert res.differences()["rmse"] == first["rmse"]
    # change one operator's Area A rmse: the cache must not answer for the new values
    r0 = res.runs["proposed"][0]
    areas = dict(r0.areas)
    areas["A"] = dc_replace(areas["A"], rmse=areas["A"].rmse + 0.25)
    res.runs["proposed"][0] = dc_replace(r0, areas=areas)
    changed = res.differences()
    assert len(calls) == 2 * n
    assert changed["rmse"]["A"].mean == pytest.approx(first["rmse"]["A"].mean + 0.25 / 3, rel=1e-12)
    monkeypatch.setattr(reproduce, "paired_difference", real)
    fresh = reproduce.CohortResult(res.config, res.operators, res.runs, res.logs).differences()
    assert changed == fresh

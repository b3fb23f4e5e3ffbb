"""The comparison: same scenario and seeds for every formulation, the table, JSON, the CLI."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from hcbf_qp import cli
from hcbf_qp.compare import Comparison, StressConfig, compare
from hcbf_qp.errors import OutOfRangeError, UnknownNameError

SHORT = StressConfig(duration=1.5)


def numbers(comp: Comparison) -> list[dict]:
    """Every summary without the timings (which vary from run to run)."""
    out = []
    for r in comp.results:
        s = r.summary()
        s.pop("solve_median_us")
        s.pop("solve_p99_us")
        out.append(s)
    return out


def test_stress_comparison_table_json_and_determinism():
    names = ["circle", "ellipse", "per_axis", "input_limited"]
    a = compare(names, scenario="stress", episodes=2, stress=SHORT)
    assert [r.name for r in a.results] == names
    table = a.table()
    for col in (
        "exits",
        "deepest [mm]",
        "effort [m2/s]",
        "RMSE [m]",
        "margin",
        "infeasible / handled",
        "solve med/p99 [us]",
    ):
        assert col in table
    for name in names:
        assert any(line.startswith(name) for line in table.splitlines())
    doc = a.to_json()
    text = json.dumps(doc, allow_nan=False)  # no NaN, ever
    assert json.loads(text)["formulations"][2]["rows"] == 2
    for r in a.results:
        s = r.summary()
        assert s["runs"] == 2 and s["steps"] == 2 * 750 and s["solve_median_us"] > 0
        assert s["margin"] < 1.0  # every exit within one step of relative motion
    # same seeds, same numbers: twice in this process and once across two workers
    b = compare(names, scenario="stress", episodes=2, stress=SHORT)
    c = compare(names, scenario="stress", episodes=2, stress=SHORT, jobs=2)
    assert numbers(a) == numbers(b) == numbers(c)


def test_raised_runs_and_unsupported_backends_are_reported_not_hidden():
    comp = compare(
        ["input_limited", "per_axis", "circle"],
        scenario="stress",
        backend="closed_form",
        episodes=2,
        stress=StressConfig(duration=3.0),
        options={"input_limited": {"infeasible": "raise"}},
    )
    res = {r.name: r for r in comp.results}
    assert res["per_axis"].error and "closed_form" in res["per_axis"].error  # two rows: no closed form
    assert res["input_limited"].error  # limits: no closed form either
    assert not res["circle"].error
    comp = compare(
        ["input_limited"],
        scenario="stress",
        episodes=3,
        options={"input_limited": {"infeasible": "raise"}},
    )
    s = comp.results[0].summary()
    assert s["raised"] and s["raised"][0]["error"].startswith("InfeasibleError")
    assert "raised (InfeasibleError" in comp.table()
    relax = compare(["input_limited"], scenario="stress", episodes=3)
    assert relax.results[0].summary()["not_optimal"].get("relaxed", 0) > 0
    assert "RELAXED" in relax.table()


def test_pilot_comparison_puts_the_papers_closed_form_beside_the_circle():
    comp = compare(["circle"], scenario="pilot", operators=1)
    paper_row, circle = (r.summary() for r in comp.results)
    assert paper_row["formulation"] == "paper" and circle["formulation"] == "circle"
    assert paper_row["backend"] == circle["backend"] == "closed_form"
    assert circle["statuses"] == {"optimal": circle["steps"]} and circle["finished"] == 1
    # the same law, the same operator and noise: the same task (the manual-mode chatter may differ)
    assert circle["rmse_m"] == pytest.approx(paper_row["rmse_m"], abs=2e-3)
    assert circle["task_time_s"] == pytest.approx(paper_row["task_time_s"], abs=0.05)
    assert circle["effort"] == pytest.approx(paper_row["effort"], rel=0.02)
    assert circle["deepest_m"] <= 0.005 and paper_row["deepest_m"] <= 0.005
    assert "paper" in comp.table() and "time [s]" in comp.table()


def test_compare_argument_errors():
    with pytest.raises(UnknownNameError, match="hexagon"):
        compare(["hexagon"], scenario="stress", episodes=1, stress=SHORT)
    with pytest.raises(UnknownNameError, match="scenario='lab'"):
        compare(["circle"], scenario="lab")
    with pytest.raises(OutOfRangeError, match="episodes=0"):
        compare(["circle"], scenario="stress", episodes=0)
    with pytest.raises(OutOfRangeError, match="human_speed"):
        StressConfig(human_speed=3.0)


def test_cli_compare_formulations(tmp_path, capsys):
    code = cli.main(
        [
            "compare-formulations",
            "--scenario",
            "stress",
            "--episodes",
            "1",
            "circle",
            "per_axis",
            "--json",
            "-",
            "--no-progress",
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert [f["name"] for f in doc["formulations"]] == ["circle", "per_axis"]
    assert doc["scenario"] == "stress" and doc["formulations"][1]["summary"]["rows"] == 2
    out = tmp_path / "cmp.json"
    code = cli.main(
        [
            "compare-formulations",
            "--scenario",
            "stress",
            "--episodes",
            "1",
            "zeroing",
            "--json",
            str(out),
            "--no-progress",
            "--crosscheck",
            "--cases",
            "6",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "cross-check of formulation 'zeroing'" in text and "verdict: ok" in text and "zeroing" in text
    assert json.loads(out.read_text())["crosscheck"][0]["ok"] is True
    code = cli.main(["compare-formulations", "hexagon", "--no-progress"])
    assert code == 2
    assert "formulation='hexagon'" in capsys.readouterr().err


def test_cli_reproduce_accepts_every_formulation_and_backend(monkeypatch, tmp_path, capsys):
    rep = importlib.import_module("hcbf_qp.sim.reproduce")

    seen = []

    def fake(cfg, out, **kw):
        seen.append(cfg)
        raise SystemExit(0)

    monkeypatch.setattr(rep, "reproduce", fake)
    for args, want in (
        ([], ("circle", "closed_form")),
        (["--formulation", "per_axis"], ("per_axis", "casadi_daqp")),
        (["--formulation", "ellipse", "--backend", "osqp_native"], ("ellipse", "osqp_native")),
        (
            ["--formulation", "hcbf_qp.formulations.superellipse:Superellipse"],
            ("hcbf_qp.formulations.superellipse:Superellipse", "closed_form"),
        ),
    ):
        with pytest.raises(SystemExit):
            cli.main(["reproduce", "--operators", "1", "--out", str(tmp_path), *args])
        assert (seen[-1].formulation, seen[-1].backend) == want
    code = cli.main(
        [
            "reproduce",
            "--operators",
            "1",
            "--formulation",
            "per_axis",
            "--backend",
            "closed_form",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2 and "backend='closed_form'" in capsys.readouterr().err
    assert np.isfinite(1.0)

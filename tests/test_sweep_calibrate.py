"""hcbf-qp calibrate: ranges, the objective's minimum, the held-out report (tiny, short runs)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("pandas")

from hcbf_qp.errors import InvalidInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.sim.joystick import JOYSTICK_RANGES
from hcbf_qp.sim.operator_params import OPERATOR_RANGES
from hcbf_qp.sweep import read_results
from hcbf_qp.sweep.calibrate import DEFAULT_PARAMETERS, LITERATURE_RANGES, calibrate, paper_target

SHORT = {"scenario.t_max": 3.0}


def test_literature_ranges_are_the_simulations_own():
    for name, rng in LITERATURE_RANGES.items():
        ns, field = name.split(".")
        table = JOYSTICK_RANGES if ns == "joystick" else OPERATOR_RANGES
        assert table[field] == rng, name
    assert set(DEFAULT_PARAMETERS) <= set(LITERATURE_RANGES)
    t = paper_target()
    assert t["rmse"]["B"] == 0.154 and t["time"]["C"] == 26.870


@pytest.mark.parametrize(
    ("kw", "err"),
    [
        ({"parameters": ["nominal.aim_wander_sd"]}, UnknownNameError),  # ours, not the literature's
        ({"parameters": []}, InvalidInputError),
        ({"target": {"speed": {"A": 1.0}}}, UnknownNameError),
        ({"target": {"rmse": {"D": 1.0}}}, UnknownNameError),
        ({"target": {"rmse": {"A": 0.0}}}, OutOfRangeError),
        ({"samples": 1}, OutOfRangeError),
        ({"holdout_seeds": [0]}, InvalidInputError),  # the fitting seed
    ],
)
def test_bad_calibration_arguments(tmp_path, kw, err):
    with pytest.raises(err):
        calibrate(tmp_path / "o", scheduler="inline", progress=False, **kw)
    assert not (tmp_path / "o").exists()


def test_a_target_from_a_design_point_is_fitted_exactly_then_predicted(tmp_path):
    kw = dict(
        parameters=["nominal.T_p", "joystick.K_L"],
        samples=4,
        refine=0,
        operators=1,
        holdout_seeds=[1, 2],
        fixed=SHORT,
        scheduler="inline",
        progress=False,
    )
    first = calibrate(tmp_path, **kw)
    for r in first.design:
        for k, (lo, hi) in first.parameters.items():
            assert lo <= r["values"][k] <= hi
    assert first.best_loss == min(r["loss"] for r in first.design)
    # the target: design point 2's own cohort means (Area A and overall; B and C are not reached in 3 s)
    df = read_results(tmp_path / "fit")
    sub = df[(df.point == 2) & (df.condition == "simple_hsc")]
    target = {m: {a: float(sub[sub.area == a][m].mean()) for a in ("A", "all")} for m in ("rmse", "time")}
    second = calibrate(tmp_path, target=target, **kw)
    assert second.best_loss == 0.0
    assert second.best == pytest.approx(next(r["values"] for r in second.design if r["loss"] == 0.0))
    assert second.fitted_row["rmse"]["A"] == target["rmse"]["A"]
    # held out: both conditions on seeds 1 and 2, the spread over seeds, the paper's values beside
    h = second.holdout["proposed"]["rmse"]["A"]
    assert len(h["per_seed"]) == 2 and h["paper"] == 0.103
    assert h["sd"] == pytest.approx(abs(h["per_seed"][0] - h["per_seed"][1]) / 2**0.5)
    assert len(second.signs) == 8 and {s["metric"] for s in second.signs} == {"rmse", "time"}
    for s in second.signs:
        assert s["predicted"] == (s["paper_sign"] == s["model_sign"])
    doc = json.loads((tmp_path / "calibration.json").read_text())
    assert doc["best"] == second.best
    md = (tmp_path / "calibration.md").read_text()
    assert "Held-out prediction" in md and "Predicted:" in md and "Not predicted:" in md

"""The pilot experiment on the BlueROV2 Heavy (issue 16): plant, F-AC, controllers, h >= 0, Table 1.

The default suite runs one 2-operator ROV cohort (6 runs, about 40 s of CPU on 2 workers) and
checks on it the README's 2-operator table, h >= 0 in every run, the thrust limits and the
radius filter; the stress episodes are 8 s each. The 4-operator README table is a slow test.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError, UnknownNameError
from hcbf_qp.sim.loop import replay
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, run_cohort
from hcbf_qp.sim.vehicle import check_vehicle, pilot_controller, pilot_scenario
from hcbf_qp.sim.vehicle_rov import (
    BETA_MIN,
    MARGIN,
    RovPlant,
    RovRegionLaw,
    VelocityLoop,
    rov_scenario,
)
from hcbf_qp.sim.vehicle_stress import rov_stress_episode
from hcbf_qp.vehicles import BLUEROV2_HEAVY

ROOT = Path(__file__).resolve().parents[1]
AREAS = ("Area A", "Area B", "Area C", "All")


# --- the plant and the velocity loop -------------------------------------------------------


def _fine(state, tau, dt, n):
    pl = RovPlant()
    for _ in range(n):
        state = pl.advance(state, tau[0], tau[1], dt / n)
    return state


@pytest.mark.parametrize("state,tau", [
    ([0.0, 0.0, 0.0, 0.0], (113.0, -113.0)),
    ([1.0, -2.0, 0.6, -0.5], (-113.0, 80.0)),
    ([0.0, 0.0, 0.01, -0.02], (-40.0, 50.0)),  # both velocities change sign within the step
])
def test_rk4_step_matches_a_fine_reference(state, tau):
    one = RovPlant().advance(state, tau[0], tau[1], 0.002)
    ref = _fine(state, tau, 0.002, 64)
    assert np.max(np.abs(np.subtract(one, ref))) < 1e-9


def test_plant_reaches_the_top_speed_of_the_coefficients():
    pl = RovPlant()
    s = pl.initial_state(0.0, 0.0)
    for _ in range(5000):  # 10 s at full thrust
        s = pl.advance(s, 113.0, 113.0, 0.002)
    assert s[2] == pytest.approx(BLUEROV2_HEAVY.top_speed(0), rel=1e-9)
    assert s[3] == pytest.approx(BLUEROV2_HEAVY.top_speed(1), rel=1e-9)
    assert pl.v_max == pytest.approx(min(BLUEROV2_HEAVY.top_speed(0), BLUEROV2_HEAVY.top_speed(1)))


def test_velocity_loop_feeds_the_drag_forward_and_clips():
    pl = RovPlant()
    loop = VelocityLoop(pl)
    # at the commanded velocity the thrust is exactly the drag there: the velocity is held
    t0, t1 = loop(0.4, -0.3, 0.4, -0.3)
    assert t0 == pytest.approx(13.7 * 0.4 + 141.0 * 0.16)
    assert t1 == pytest.approx(-217.0 * 0.09)
    s = pl.advance([0.0, 0.0, 0.4, -0.3], t0, t1, 0.002)
    assert s[2:] == pytest.approx([0.4, -0.3], abs=1e-12)
    assert loop(5.0, -5.0, 0.0, 0.0) == (113.0, -113.0)
    with pytest.raises(InvalidInputError):
        VelocityLoop(pl, time_constant=0.0)


def test_rov_scenario_is_the_task_slowed_down():
    sc, base = rov_scenario(), pilot_scenario("single_integrator")
    assert sc.path.length == base.path.length
    assert sc.area_speeds == pytest.approx(tuple(v / 3 for v in base.area_speeds))
    assert sc.obstacle.speed == pytest.approx(base.obstacle.speed / 3)
    # the obstacle still reaches the path when a vehicle at B's cruise would be there
    assert sc.obstacle.start_below / sc.obstacle.speed == pytest.approx(
        4.5 / sc.area_speeds[1], rel=1e-12
    )
    assert sc.v_max == pytest.approx(BLUEROV2_HEAVY.top_speed(1))
    with pytest.raises(InvalidInputError):
        rov_scenario(time_scale=2.0)


def test_bad_vehicle_options_are_refused_before_any_run():
    with pytest.raises(UnknownNameError, match="vehicle"):
        check_vehicle("boat")
    with pytest.raises(UnknownNameError, match="vehicle"):
        CohortConfig(vehicle="boat")
    with pytest.raises(UnknownNameError, match="formulation"):
        CohortConfig(vehicle="rov", formulation="ellipse", backend="casadi_daqp")
    with pytest.raises(UnknownNameError, match="backend"):
        CohortConfig(vehicle="rov", backend="closed_form")
    with pytest.raises(InvalidInputError, match="law_params"):
        CohortConfig(vehicle="rov", backend="casadi_daqp", law_params={"K": 1.0})
    with pytest.raises(InvalidInputError):
        pilot_controller("single_integrator")


def test_a_plant_and_its_controller_go_together():
    from hcbf_qp.sim.controllers import SimpleHSC
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import ScriptedOperator

    ctrl = pilot_controller("rov", "simple_hsc")
    with pytest.raises(InvalidInputError, match="plant"):
        simulate(ScriptedOperator(), ctrl, scenario=rov_scenario(), t_max=0.1)
    with pytest.raises(InvalidInputError, match="plant"):
        simulate(ScriptedOperator(), SimpleHSC(), scenario=rov_scenario(), plant=ctrl.plant, t_max=0.1)
    with pytest.raises(InvalidInputError, match="plant"):
        simulate(ScriptedOperator(), ctrl, scenario=rov_scenario(), plant=object(), t_max=0.1)
    log = simulate(ScriptedOperator(), ctrl, scenario=rov_scenario(), plant=ctrl.plant, t_max=0.1)
    assert set(log.plant) == {"v", "u", "u_nominal"} and len(log) == 51


# --- the 2-operator cohort ------------------------------------------------------------------


@pytest.fixture(scope="module")
def cohort():
    return run_cohort(CohortConfig(operators=2, seed=0, vehicle="rov", backend="casadi_daqp"), jobs=2)


def _readme_table(title: str) -> dict[str, list[str]]:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {title} |"))
    out = {}
    for ln in lines[start + 2 : start + 2 + len(AREAS)]:
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        out[cells[0]] = cells[1:]
    assert tuple(out) == AREAS, out
    return out


def _printed(result, brackets: bool) -> dict[str, list[str]]:
    out = {}
    for ln in format_table1(result).splitlines():
        m = re.match(r"(Area [ABC]|All areas)\s*\|(.*)", ln)
        if m:
            cells = [c.strip() for c in m.group(2).split("|")]
            if not brackets:
                cells = [re.sub(r"\s*\[[^\]]*\]", "", c) for c in cells]
            out["All" if m.group(1) == "All areas" else m.group(1)] = cells
    return out


def test_readme_rov_table_two_operators_is_what_reproduce_prints(cohort):
    assert _readme_table("ROV, 2 operators") == _printed(cohort, brackets=False)


@pytest.mark.slow
def test_readme_rov_table_four_operators_is_what_reproduce_prints():
    res = run_cohort(CohortConfig(operators=4, seed=0, vehicle="rov", backend="casadi_daqp"), jobs=2)
    assert _readme_table("ROV, 4 operators") == _printed(res, brackets=True)
    ch = res.checks()  # what the README says of it: A, C and the time as in the paper, B not
    assert ch["rmse_A_proposed_lower"]["holds_for_mean"] and ch["rmse_C_proposed_lower"]["holds_for_mean"]
    assert ch["time_total_proposed_shorter"]["holds_for_mean"]
    assert not ch["rmse_B_proposed_higher"]["holds_for_mean"]
    for key in ("proposed", "proposed_as_printed"):
        assert all(m.areas["all"].exits == 0 for m in res.runs[key])


def test_every_rov_run_stays_in_the_region_and_finishes(cohort):
    for key in ("proposed", "proposed_as_printed"):
        for m in cohort.runs[key]:
            al = m.areas["all"]
            assert m.finished
            assert al.exits == 0 and al.max_excursion == 0.0 and al.max_excursion_any == 0.0
            assert al.collisions == 0
    for m in cohort.runs["simple_hsc"]:
        assert m.finished and m.areas["all"].collisions == 0
    ch = cohort.checks()
    for k in ("rmse_A_proposed_lower", "rmse_B_proposed_higher", "rmse_C_proposed_lower",
              "time_total_proposed_shorter"):
        assert ch[k]["holds_for_mean"], k


def test_h_is_nonnegative_at_every_sample_of_the_pilot_run(cohort):
    log = cohort.logs["proposed"]
    d2 = np.sum((log.x_a - log.x_h) ** 2, axis=1)
    h = log.beta**2 - d2  # the region's l; the row keeps l - MARGIN >= 0 up to the sampled-data gap
    assert h.min() >= 0.0
    assert h.min() >= 0.5 * MARGIN
    assert log.beta.min() >= BETA_MIN - 1e-12
    # the squeeze happened: the region was small at some point and the shield worked there
    assert log.beta.min() < 0.2 and log.intervenes.any()


def test_thrust_limits_hold_and_the_logs_are_the_plants(cohort):
    log = cohort.logs["proposed"]
    assert np.abs(log.plant["u"]).max() <= 113.0 * (1 + 1e-6)
    # u = u_nominal + u_b (the correction in newtons)
    np.testing.assert_allclose(log.plant["u"], log.plant["u_nominal"] + log.u_b, atol=1e-9)
    np.testing.assert_array_equal(log.u_a, log.plant["v"])
    # the position is the integral of the velocity (RK4, within a step's curvature)
    dx = np.diff(log.x_a, axis=0) / log.dt
    vm = 0.5 * (log.plant["v"][1:] + log.plant["v"][:-1])
    assert np.max(np.abs(dx - vm)) < 1e-3
    assert cohort.logs["simple_hsc"].plant["u"].shape[1] == 2


def test_radius_filter_advances_exactly_with_a_held_second_derivative(cohort):
    log = cohort.logs["proposed"]
    b, bd, dt = log.beta, log.beta_dot, log.dt
    # beta_{k+1} = beta_k + dt (bd_k + bd_{k+1}) / 2 for a held second derivative (off the bounds)
    inner = (b[1:] > BETA_MIN + 1e-9) & (b[1:] < 1.0 - 1e-9)
    err = b[1:] - b[:-1] - 0.5 * dt * (bd[1:] + bd[:-1])
    assert np.max(np.abs(err[inner])) < 1e-12
    assert np.max(np.abs(np.diff(bd) / dt)[inner]) <= 2.0 + 1e-9  # RADIUS_ACCEL


def test_replay_on_the_plant_is_bit_for_bit():
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import SimulatedOperator
    from hcbf_qp.sim.operator_params import operator_streams, sample_operators

    op, seed = sample_operators(1, 0)[0], operator_streams(1, 0)[0][1]
    ctrl = pilot_controller("rov")
    sc = rov_scenario()
    log = simulate(SimulatedOperator(op), ctrl, scenario=sc, seed=seed, plant=ctrl.plant, t_max=12.0)
    assert log.intervenes.any()  # the shield acted in these 12 s
    ctrl = pilot_controller("rov")
    again = replay(log, ctrl, plant=ctrl.plant)
    for name in ("x_a", "x_h", "beta", "u_b", "u_a"):
        np.testing.assert_array_equal(getattr(again, name), getattr(log, name))
    np.testing.assert_array_equal(again.plant["u"], log.plant["u"])


# --- stress episodes ------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["circle", "circle_growth"])
def test_h_is_nonnegative_in_the_stress_episodes(formulation):
    law = RovRegionLaw(formulation)
    smallest = []
    for seed in range(3):
        log = rov_stress_episode(law, seed)
        assert log.error is None
        assert log.l.min() >= 0.0 and log.l_mid.min() >= 0.0, seed
        assert max(log.excursion.max(), log.excursion_mid.max()) <= 0.0
        assert np.abs(log.u_a).max() <= 113.0 * (1 + 1e-6)
        assert np.abs(log.u_b).max() > 50.0  # adversarial: the shield acted hard
        smallest.append(log.beta.min())
    assert min(smallest) < 0.3  # and a gripper shut the region to below 0.3 m


def test_the_stress_check_can_fail_without_the_shield():
    law = RovRegionLaw()
    free = rov_stress_episode(law, 0, shielded=False)
    assert free.excursion.max() > 0.5  # the same inputs, no region: far outside
    assert free.l.min() < 0.0


def test_compare_formulations_threads_the_vehicle():
    from hcbf_qp.compare import compare

    res = compare(scenario="stress", episodes=1, vehicle="rov")
    names = [r.name for r in res.results]
    assert names == ["circle", "circle_growth"]
    for r in res.results:
        s = r.summary()
        assert s["exits"] == 0 and s["raised"] == [] and s["deepest_m"] == 0.0
    assert res.config["vehicle"] == "rov"
    bad = compare(["ellipse"], scenario="stress", episodes=1, vehicle="rov")
    assert bad.results[0].error is not None and "formulation" in bad.results[0].error
    assert math.isfinite(res.results[0].summary()["rmse_m"])


def test_cli_takes_the_vehicle(tmp_path, capsys):
    import json

    from hcbf_qp.cli import main

    # a bad option on the ROV is refused before anything runs, by name
    assert main(["reproduce", "--vehicle", "rov", "--backend", "closed_form", "--out", str(tmp_path)]) == 2
    assert "backend" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
    assert main(["reproduce", "--vehicle", "rov", "--formulation", "ellipse", "--out", str(tmp_path)]) == 2
    assert "formulation" in capsys.readouterr().err
    rc = main(["compare-formulations", "--vehicle", "rov", "--scenario", "stress", "--episodes", "1",
               "--no-progress", "--json", "-"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["config"]["vehicle"] == "rov"
    assert [f["name"] for f in doc["formulations"]] == ["circle", "circle_growth"]
    assert all(f["summary"]["exits"] == 0 for f in doc["formulations"])

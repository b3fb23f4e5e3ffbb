"""Closed-loop runs with hand-checkable outcomes: scripted inputs, invariance, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp.sim.controllers import Automation, Proposed, SimpleHSC
from hcbf_qp.sim.joystick import JoystickParams
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.operator import ScriptedOperator, SimulatedOperator
from hcbf_qp.sim.operator_params import OperatorParams, operator_streams, sample_operators
from hcbf_qp.sim.reproduce import EXIT_MARGIN
from hcbf_qp.sim.scenario import default_scenario


def dist(log):
    return np.hypot(*(log.x_a - log.x_h).T)


def test_released_stick_and_open_gripper_make_the_proposed_method_equal_f_ac():
    released = ScriptedOperator()  # stick released, gripper fully open
    prop = simulate(released, Proposed(), seed=0)
    fac = simulate(ScriptedOperator(), Automation(), seed=0)
    assert prop.finished and fac.finished
    assert not prop.intervenes.any() and np.all(prop.u_b == 0.0)
    np.testing.assert_array_equal(prop.x_a, fac.x_a)
    np.testing.assert_array_equal(prop.u_a, prop.u_c)
    # the centre rode along on the HSC-guided stick (drifting by the stick's lag), inside the 1 m region
    assert np.all(prop.beta == 1.0) and dist(prop).max() < 0.8


def test_closed_gripper_pulls_the_vehicle_to_the_held_centre():
    # HSC off and the arm holding the stick upright: x_h stays at the start. The gripper is
    # open for 3 s (the automation drives off and is held at the 1 m boundary), then
    # squeezed shut: the region shrinks to x_h and the vehicle converges to it.
    op = ScriptedOperator(phi_h=lambda t: (0.0, 0.0), gripper=lambda t: 1.0 if t < 3.0 else -0.2)
    log = simulate(op, Proposed(), joystick=JoystickParams(loha=0.0), seed=0, t_max=8.0)
    assert np.all(log.x_h == log.x_h[0])
    d = dist(log)
    t = log.t
    # the law lets the vehicle approach the edge ever more slowly and never cross it
    assert np.all((d - log.beta)[log.alpha > 0] <= EXIT_MARGIN)
    k3 = round(3.0 / log.dt)
    assert 0.9 < d[k3] < 1.0 and np.all(np.diff(d[:k3]) >= -1e-12)
    assert np.all(d[t > 5.0] <= EXIT_MARGIN)  # converged to x_h within one step of travel
    assert log.beta[-1] < 1e-6 and log.alpha[-1] == 0.0


def test_simple_hsc_with_a_released_stick_follows_the_guidance():
    log = simulate(ScriptedOperator(), SimpleHSC(), seed=0)
    m = compute_metrics(log)
    auto = compute_metrics(simulate(ScriptedOperator(), Automation(), seed=0))
    assert log.finished
    # the stick lags phi_c a little: close to the automation, never better than 2x worse
    assert m.areas["all"].rmse < 2.0 * auto.areas["all"].rmse
    np.testing.assert_allclose(log.u_a, log.u_h)


@pytest.fixture(scope="module")
def operator0():
    return sample_operators(1, 0)[0], operator_streams(1, 0)[0][1]


def test_automation_alone_tracks_to_the_designed_accuracy(operator0):
    op, seed = operator0
    m = compute_metrics(simulate(SimulatedOperator(op), Automation(), seed=seed))
    for area in ("A", "C"):
        assert 0.04 <= m.areas[area].rmse <= 0.1
    assert m.areas["B"].collisions >= 1  # without the operator it runs into the obstacle


def test_region_invariance_of_a_simulated_operator_under_the_derived_limit(operator0):
    op, seed = operator0
    c = Proposed(rate_limit="derived")
    log = simulate(SimulatedOperator(op), c, seed=seed)
    m = compute_metrics(log, c.law).areas["all"]
    assert log.finished and m.collisions == 0
    assert m.max_excursion <= EXIT_MARGIN and m.max_excursion_any <= EXIT_MARGIN


def contraction_run(rule, origin):
    # HSC off, the arm holds the stick 5 deg forward: the centre climbs at 0.5 m/s across the
    # vehicle's path; the gripper is open for 2 s (the vehicle rides the region's edge), then
    # squeezed shut, so the region contracts at its limit while the centre moves.
    op = ScriptedOperator(phi_h=lambda t: (0.0, 0.087), gripper=lambda t: 1.0 if t < 2.0 else -0.2)
    c = Proposed(rate_limit=rule)
    log = simulate(
        op, c, joystick=JoystickParams(loha=0.0), seed=0, t_max=4.0, scenario=default_scenario(origin=origin)
    )
    return log, compute_metrics(log, c.law).areas["all"], c.law.excursion(log.x_a, log.x_h, log.beta)


def test_derived_limit_keeps_the_vehicle_in_a_contracting_region_and_the_as_printed_one_does_not():
    log, m, exc = contraction_run("derived", (0.0, 0.0))
    assert m.max_excursion == 0.0  # never outside while the gripper is open
    # after it: only the manual mode's chatter (beta ~ 0), one step of relative motion
    assert m.max_excursion_any <= EXIT_MARGIN
    assert np.all(exc[log.beta > 1e-3] <= 0.0)
    _, mp, _ = contraction_run("as_printed", (0.0, 0.0))
    # as printed, the branch (x_h - x_a).x_h > 0 allows 2 + |x_h'|: faster than the vehicle can follow
    assert mp.max_excursion_any > 20 * EXIT_MARGIN


def test_as_printed_limit_depends_on_the_origin_and_the_derived_one_does_not():
    d0, _, e0 = contraction_run("derived", (0.0, 0.0))
    d1, _, e1 = contraction_run("derived", (30.0, -5.0))
    # the same run, up to rounding, until the manual mode's mm-scale chatter (beta ~ 0) takes over
    live = d0.beta > 1e-3
    assert live.sum() > 1500
    np.testing.assert_allclose(e0[live], e1[live], atol=1e-6)
    np.testing.assert_allclose((d0.x_a - d0.x_a[0])[live], (d1.x_a - d1.x_a[0])[live], atol=1e-6)
    _, m0, _ = contraction_run("as_printed", (0.0, 0.0))
    _, m1, _ = contraction_run("as_printed", (30.0, -5.0))
    assert m0.max_excursion_any > 20 * EXIT_MARGIN and m1.max_excursion_any <= EXIT_MARGIN


def test_same_seed_same_run_bit_for_bit(operator0):
    op, seed = operator0
    a = simulate(SimulatedOperator(op), Proposed(), seed=seed, t_max=10.0)
    b = simulate(SimulatedOperator(op), Proposed(), seed=seed, t_max=10.0)
    c = simulate(
        SimulatedOperator(op), Proposed(), seed=seed + 1 if isinstance(seed, int) else 12345, t_max=10.0
    )
    for name in ("x_a", "x_h", "u_h", "beta", "phi"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.x_h, c.x_h)


def test_logs_are_finite_and_consistent(operator0):
    op, seed = operator0
    log = simulate(SimulatedOperator(op), Proposed(), seed=seed, t_max=5.0)
    assert len(log) == 2501 and not log.finished
    np.testing.assert_allclose(np.diff(log.t), 0.002, atol=1e-12)
    # x_h integrates u_h; x_a integrates u_a (exact for the single integrator)
    np.testing.assert_allclose(np.diff(log.x_h, axis=0), 0.002 * log.u_h[:-1], atol=1e-12)
    np.testing.assert_allclose(np.diff(log.x_a, axis=0), 0.002 * log.u_a[:-1], atol=1e-12)
    assert np.all(np.hypot(*log.u_a.T) <= 2.0 + 1e-12)
    kx, ky = JoystickParams().K_joy
    np.testing.assert_allclose(log.u_h, log.phi * [kx, ky])
    assert OperatorParams().open_A * 1.0 == pytest.approx(log.alpha[0])

"""Metrics against hand-computed values on tiny synthetic logs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError
from hcbf_qp.sim.loop import SimLog
from hcbf_qp.sim.metrics import cohort_summary, compute_metrics, summary_stats
from hcbf_qp.sim.path import Path
from hcbf_qp.sim.region_law import make_region_law
from hcbf_qp.sim.scenario import Area, Obstacle, Scenario


def tiny_scenario():
    # a 12 m straight along +x: A [0, 4), B [4, 6), C [6, 10), run-out to 12; obstacle track x = 5
    path = Path.from_moves([("line", 12.0)])
    areas = (Area("A", 0.0, 4.0, 1.0), Area("B", 4.0, 6.0, 1.0), Area("C", 6.0, 10.0, 1.0))
    ob = Obstacle(track_x=5.0, path_y=0.0, start_below=2.0, speed=1.0, radius=0.5, trigger_s=4.0)
    return Scenario(path=path, areas=areas, obstacle=ob, vehicle_radius=0.25)


def make_log(sc, x_a, x_h=None, beta=None, alpha=None, u_b=None, obstacle_y=None, t_trigger=None, dt=1.0):
    n = x_a.shape[0]
    z2 = np.zeros((n, 2))
    z1 = np.zeros(n)
    return SimLog(
        t=np.arange(n) * dt,
        x_a=x_a,
        x_h=x_a.copy() if x_h is None else x_h,
        u_c=z2,
        u_h=z2,
        u_a=z2,
        u_b=z2 if u_b is None else u_b,
        alpha=z1 if alpha is None else alpha,
        beta=z1 if beta is None else beta,
        beta_dot=z1,
        intervenes=np.zeros(n, dtype=bool),
        phi=z2,
        phi_h=z2,
        activation=z1,
        theta=z1,
        progress=np.clip(x_a[:, 0], 0.0, None),
        obstacle_y=np.full(n, -2.0) if obstacle_y is None else obstacle_y,
        controller="synthetic",
        dt=dt,
        finished=bool(x_a[-1, 0] >= sc.finish_s),
        t_trigger=t_trigger,
        scenario=sc,
    )


def test_rmse_and_times_by_area():
    sc = tiny_scenario()
    # one sample per second along x = 0..10, lateral offsets 0.1 in A, 0.2 and 0.4 in B, 0 in C
    x = np.arange(11.0)
    y = np.array([0.1, 0.1, 0.1, 0.1, 0.2, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0])
    log = make_log(sc, np.column_stack([x, y]))
    m = compute_metrics(log)
    assert m.finished
    a = m.areas
    assert a["A"].rmse == pytest.approx(0.1) and a["A"].samples == 4
    assert a["B"].rmse == pytest.approx(math.sqrt((0.2**2 + 0.4**2) / 2)) and a["B"].samples == 2
    assert a["C"].rmse == 0.0 and a["C"].samples == 5  # x = 10 (the end) counts in C
    assert a["all"].rmse == pytest.approx(math.sqrt((4 * 0.01 + 0.04 + 0.16) / 11))
    assert (a["A"].time, a["B"].time, a["C"].time, a["all"].time) == (4.0, 2.0, 4.0, 10.0)
    assert a["all"].exits is None and a["all"].max_excursion is None  # no region law given
    assert a["all"].collisions == 0 and a["all"].effort == 0.0


def test_distance_beyond_the_end_is_to_the_end_of_c_not_the_run_out():
    sc = tiny_scenario()
    log = make_log(sc, np.array([[0.0, 0.0], [11.0, 0.0]]))
    # progress 11 counts in C; the nearest point of the areas is the end of C at x = 10
    assert compute_metrics(log).areas["C"].rmse == pytest.approx(1.0)


def test_collisions_effort_and_region_exits():
    sc = tiny_scenario()
    n = 9
    x = np.linspace(3.0, 7.0, n)  # x = 3, 3.5, ..., 7, one sample per second
    x_a = np.column_stack([x, np.zeros(n)])
    # obstacle triggered at t = 2 (x = 4): it is at y = 0 (on the path) at t = 4 and 5, the vehicle
    # at x = 5 and 5.5 then: contact at t = 4 (distance 0 < 0.75) and t = 5 (0.5 < 0.75)
    oy = np.array([-2.0, -2.0, -2.0, -1.0, 0.0, 0.0, 1.0, 2.0, 3.0])
    # law correction 0.5 m/s at three samples: effort 3 * 0.25 * 1 s
    u_b = np.zeros((n, 2))
    u_b[[1, 2, 6], 0] = 0.5
    # region: centre on the vehicle but 0.3 m behind at samples 2-3 and 6; radius 0.2 (alpha > 0
    # except at sample 6)
    x_h = x_a.copy()
    x_h[[2, 3, 6], 0] -= 0.3
    beta = np.full(n, 0.2)
    alpha = np.full(n, 0.2)
    alpha[6] = 0.0
    log = make_log(sc, x_a, x_h=x_h, beta=beta, alpha=alpha, u_b=u_b, obstacle_y=oy, t_trigger=2.0)
    m = compute_metrics(log, make_region_law()).areas
    assert m["all"].collisions == 1 and m["all"].contact_time == 2.0
    assert m["B"].collisions == 1  # x = 5 and 5.5 are in B
    assert m["all"].effort == pytest.approx(0.75)
    assert m["all"].exits == 1  # samples 2-3; sample 6 has alpha = 0
    assert m["all"].exit_time == 2.0
    assert m["all"].max_excursion == pytest.approx(0.1)
    assert m["all"].max_excursion_any == pytest.approx(0.1)


def test_summary_statistics():
    s = summary_stats([1.0, 2.0, 3.0, 6.0])
    assert s == {
        "mean": 3.0,
        "sd": pytest.approx(np.std([1, 2, 3, 6], ddof=1)),
        "min": 1.0,
        "max": 6.0,
        "n": 4,
    }
    assert summary_stats([2.5])["sd"] == 0.0
    with pytest.raises(InvalidInputError, match="at least one value"):
        summary_stats([])
    sc = tiny_scenario()
    logs = [make_log(sc, np.column_stack([np.arange(11.0), np.full(11, v)])) for v in (0.1, 0.3)]
    co = cohort_summary([compute_metrics(g) for g in logs])
    assert co["all"]["rmse"]["mean"] == pytest.approx(0.2) and "exits" not in co["all"]


def test_min_clearance_against_a_direct_computation():
    from hcbf_qp.sim import SimulatedOperator, make_controller, sample_operators, simulate

    op = sample_operators(1, 3)[0]
    log = simulate(SimulatedOperator(op), make_controller("simple_hsc"), seed=5)
    m = compute_metrics(log)
    sc = log.scenario
    after = log.t >= log.t_trigger
    gap = np.hypot(log.x_a[:, 0] - sc.obstacle.track_x, log.x_a[:, 1] - log.obstacle_y) - (
        sc.obstacle.radius + sc.vehicle_radius
    )
    assert m.areas["all"].min_clearance == pytest.approx(gap[after].min())
    assert m.areas["A"].min_clearance is None  # the obstacle starts in Area B
    assert (m.areas["all"].min_clearance < 0) == (m.areas["all"].collisions > 0)


def test_save_figure_uses_the_extension(tmp_path):
    from matplotlib.figure import Figure

    from hcbf_qp.plots import save_figure

    fig = Figure()
    fig.subplots().plot([0, 1], [0, 1])
    assert save_figure(fig, tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert save_figure(fig, tmp_path / "b.pdf").read_bytes()[:5] == b"%PDF-"
    assert save_figure(fig, tmp_path / "sub" / "c.svg").read_text().lstrip().startswith("<?xml")


def test_compute_metrics_grid_projection_is_path_project_bit_for_bit(monkeypatch):
    """compute_metrics finds the RMSE's nearest points with GridProject: the same metrics as Path.project."""
    from hcbf_qp.sim import metrics as metrics_mod
    from hcbf_qp.sim.controllers import Proposed, SimpleHSC
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.operator import SimulatedOperator
    from hcbf_qp.sim.operator_params import sample_operators

    op = SimulatedOperator(sample_operators(1, 5)[0])
    logs = [(simulate(op, c, seed=5, t_max=30.0), c) for c in (Proposed(), SimpleHSC())]
    fast = [compute_metrics(log, c if isinstance(c, Proposed) else None) for log, c in logs]

    class PathProject:
        def __init__(self, path):
            self.path = path

        def project(self, x, y):
            return self.path.project(np.column_stack((x, y)))

    monkeypatch.setattr(metrics_mod, "_grid", PathProject)
    ref = [compute_metrics(log, c if isinstance(c, Proposed) else None) for log, c in logs]
    assert [m.to_dict() for m in fast] == [m.to_dict() for m in ref]

    class OneUlpOff(PathProject):
        def project(self, x, y):
            s, d = super().project(x, y)
            return s, np.nextafter(d, np.inf)

    monkeypatch.setattr(metrics_mod, "_grid", OneUlpOff)  # the comparison above can fail
    bent = [compute_metrics(log, c if isinstance(c, Proposed) else None) for log, c in logs]
    assert [m.to_dict() for m in bent] != [m.to_dict() for m in ref]

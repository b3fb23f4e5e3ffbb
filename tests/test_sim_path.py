"""Path geometry: the designed task's areas, continuity, nearest points against brute force."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hcbf_qp.errors import InvalidInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.sim.path import Path
from hcbf_qp.sim.scenario import default_scenario


@pytest.fixture(scope="module")
def sc():
    return default_scenario()


def test_area_lengths_match_the_design(sc):
    A, B, C = sc.areas
    assert [a.name for a in sc.areas] == ["A", "B", "C"]
    # A: 2 m + quarter, half, quarter circle of radius 4.2 m + 1 m
    assert A.length == pytest.approx(3.0 + 4.2 * (math.pi / 2 + math.pi + math.pi / 2), abs=1e-12)
    assert B.length == pytest.approx(7.5, abs=1e-12)
    # C: radius-2.5 arcs of 90 + 180 + 180 + 90 deg + 0.44 m
    assert C.length == pytest.approx(2.5 * 3 * math.pi + 0.44, abs=1e-12)
    assert sc.finish_s == C.s_end
    assert sc.path.length == pytest.approx(C.s_end + 3.0, abs=1e-12)  # the run-out
    # at the automation's speeds the areas take about the paper's proposed-method times
    assert A.length / A.speed == pytest.approx(19.6, abs=0.1)
    assert C.length / C.speed == pytest.approx(24.0, abs=0.1)


def test_path_is_continuous_in_position_and_heading(sc):
    segs = sc.path.segments
    for a, b in itertools.pairwise(segs):
        assert math.dist(a.end, b.start) < 1e-12
        assert abs((b.heading - a.end_heading + math.pi) % (2 * math.pi) - math.pi) < 1e-12
        assert b.s0 == pytest.approx(a.s0 + a.length, abs=1e-12)
    # sampled points: no jump larger than the sampling step
    pts = sc.path.sample(0.01)
    steps = np.hypot(*np.diff(pts, axis=0).T)
    assert steps.max() <= 0.01 + 1e-9


def test_b_is_straight_and_the_obstacle_crosses_it(sc):
    B = sc.areas[1]
    (x0, y0), (x1, y1) = sc.path.point(B.s_start), sc.path.point(B.s_end)
    assert y0 == pytest.approx(y1) and x1 - x0 == pytest.approx(7.5)
    ob = sc.obstacle
    assert x0 < ob.track_x < x1 and ob.path_y == pytest.approx(y0)
    # a vehicle that keeps the automation's speed reaches the crossing when the obstacle does
    t_vehicle = (ob.track_x - x0) / B.speed
    assert ob.y(t_vehicle) == pytest.approx(ob.path_y)


def test_global_nearest_matches_brute_force(sc):
    rng = np.random.default_rng(7)
    ds = 0.002
    dense = sc.path.sample(ds)
    s_idx = rng.integers(0, dense.shape[0], 200)
    pts = dense[s_idx] + rng.normal(0.0, 0.6, (200, 2))
    s, d = sc.path.project(pts)
    brute = np.min(np.hypot(pts[:, None, 0] - dense[None, :, 0], pts[:, None, 1] - dense[None, :, 1]), axis=1)
    # the exact distance is at most the sampled one, and within the sampling error of it
    assert np.all(d <= brute + 1e-12)
    assert np.all(brute - d <= ds / 2)  # half a sampling step at worst
    # the returned arc length gives back a point at that distance
    back = np.array([sc.path.point(v) for v in s])
    assert np.allclose(np.hypot(*(back - pts).T), d, atol=1e-9)


def test_hinted_nearest_tracks_the_global_one_along_the_path(sc):
    rng = np.random.default_rng(3)
    hint = 0
    path = sc.path
    for s in np.arange(0.0, path.length, 0.01):
        x, y = path.point(float(s))
        p = (x + rng.normal(0, 0.2), y + rng.normal(0, 0.2))
        near = path.nearest(p, hint)
        hint = near.segment
        glob = path.nearest(p)
        assert near.distance == pytest.approx(glob.distance, abs=1e-12)


def test_nearest_point_fields_on_a_line_and_an_arc():
    p = Path.from_moves([("line", 2.0), ("arc", 1.0, 90.0)])
    n = p.nearest((1.0, 0.3))
    assert n.s == pytest.approx(1.0) and n.distance == pytest.approx(0.3) and n.lateral == pytest.approx(0.3)
    assert n.tangent == pytest.approx((1.0, 0.0))
    # arc centred at (2, 1): the point (2 + cos(-45 deg) * 0.5, 1 + sin(-45 deg) * 0.5) is 0.5 inside
    q = (2 + 0.5 * math.cos(-math.pi / 4), 1 + 0.5 * math.sin(-math.pi / 4))
    n = p.nearest(q)
    assert n.s == pytest.approx(2.0 + math.pi / 4) and n.distance == pytest.approx(0.5)
    assert n.lateral == pytest.approx(0.5)  # left of a left turn: inside
    assert p.point(10.0) == pytest.approx((3.0, 1.0))  # clamped to the end


def test_path_input_errors_name_the_problem():
    with pytest.raises(UnknownNameError, match=r"moves\[0\]"):
        Path.from_moves([("spiral", 1.0)])
    with pytest.raises(OutOfRangeError, match="sweep_deg"):
        Path.from_moves([("arc", 1.0, 270.0)])
    with pytest.raises(OutOfRangeError, match=r"moves\[1\] length.*> 0"):
        Path.from_moves([("line", 1.0), ("line", -1.0)])
    good = Path.from_moves([("line", 1.0), ("line", 1.0)]).segments
    from dataclasses import replace

    with pytest.raises(InvalidInputError, match=r"segments\[1\].start"):
        Path([good[0], replace(good[1], start=(5.0, 0.0))])
    with pytest.raises(OutOfRangeError, match="hint"):
        Path(good).nearest((0.0, 0.0), hint=7)

"""Formulations in closed loop: invariance under adversarial inputs, and the simulator's seam.

The sampled-data margin (stated in ``docs/formulations.md``, the paper notes' margin generalised):
a vehicle that starts inside leaves a formulation's region by less than **one control step of
relative motion** of the vehicle and the boundary,
``dt (|u_a| + |x_h'| + kappa |beta'| + kappa beta |psi'| + sum |alpha_k'|)`` (``kappa`` the
formulation's boundary gain), and by at most **0.2 mm while the region's smallest radius of
curvature (its feature size; the circle's radius) is at least 1 cm** (the paper notes' margin for
the circle; worst measured 0.05 mm, the circle in ``hcbf-qp compare-formulations --scenario
stress``); the deep excursions come from regions finer than one step of travel (a thin
ellipse's tip, a nearly closed circle). Exceptions, each tested for what it is: the
obstacle formulation gives the region up (relaxed, by priority) to keep the obstacle row, and the
zeroing CBF's correction blows up like ``alpha alpha' / r`` next to the centre.
"""

from __future__ import annotations

import numpy as np
import pytest

from hcbf_qp import formulation as F
from hcbf_qp import paper
from hcbf_qp.compare import StressConfig, stress_episode
from hcbf_qp.errors import InvalidInputError, UnknownNameError
from hcbf_qp.formulation import Context, make_formulation
from hcbf_qp.sim import region_law as rl
from hcbf_qp.sim.controllers import Proposed
from hcbf_qp.sim.joystick import JoystickParams
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.operator import ScriptedOperator
from hcbf_qp.sim.reproduce import EXIT_MARGIN

CFG = StressConfig(duration=4.0)
MARGIN_WIDE = 2e-4  # m, while the feature size is >= 1 cm
SEEDS = range(4)
PAPER_FAMILY = [
    ("circle", {}),
    ("circle_no_j", {}),
    ("ellipse", {}),
    ("ellipse", {"driven": True}),
    ("ellipse", {"axes": (2.0, 0.1), "rotate": False}),
    ("superellipse", {}),
    ("superellipse", {"p": 8.0, "axes": (1.5, 0.7), "rotate": True}),
    ("per_axis", {}),
    ("per_axis", {"driven": True}),
    ("sphere3d", {}),
    ("input_limited", {}),
]


def transitions(log):
    """Steps k where the vehicle went from inside (at k) to outside (at k + 1) with beta > 0."""
    n = len(log.statuses)
    exc = log.excursion
    return np.flatnonzero((exc[:n] <= 0) & (exc[1 : n + 1] > 0) & (log.beta[1 : n + 1] > 0))


@pytest.mark.parametrize(
    ("name", "opts"), PAPER_FAMILY, ids=[f"{n}-{'-'.join(o) or 'default'}" for n, o in PAPER_FAMILY]
)
def test_invariance_under_adversarial_inputs_within_the_sampled_data_margin(name, opts):
    form = make_formulation(name, **opts)
    shield = form.shield()
    smallest = 1.0
    for seed in SEEDS:
        log = stress_episode(form, shield, seed, CFG)
        assert log.error is None, log.error
        n = len(log.statuses)
        exc = log.excursion
        k = transitions(log)
        assert np.all(exc[k + 1] < log.travel[k]), (seed, (exc[k + 1] / log.travel[k]).max())
        fine = log.feature[1 : n + 1] >= 0.01
        assert np.all(exc[1 : n + 1][fine] <= MARGIN_WIDE), (seed, exc[1 : n + 1][fine].max())
        smallest = min(smallest, float(log.beta.min()))
    assert smallest < 0.4  # the episodes did shrink the region (from 0.8 m) against the vehicle


def test_obstacle_keeps_its_hard_row_and_gives_the_region_up_only_when_relaxed():
    form = make_formulation("obstacle")
    shield = form.shield()
    relaxed_exits = 0
    for seed in SEEDS:
        log = stress_episode(form, shield, seed, CFG)
        assert log.error is None
        n = len(log.statuses)
        dist = np.sqrt(np.sum((log.x_a - log.obstacle) ** 2, axis=1))
        r_safe = CFG.obstacle_radius + 0.3 + 0.05
        step = CFG.dt * (2.0 * np.sqrt(2) + CFG.obstacle_speed)  # one step of relative motion
        assert dist.min() >= r_safe - step, (seed, dist.min())
        st = np.array(log.statuses)
        k = transitions(log)
        relaxed = st[k] == "relaxed"
        relaxed_exits += int(relaxed.sum())
        kk = k[~relaxed]  # exits at steps the shield did not relax: within one step of motion
        assert np.all(log.excursion[kk + 1] < log.travel[kk])
        assert set(st) <= {"optimal", "relaxed"} and n > 0
    assert relaxed_exits > 0  # the pursuer did force the region out


def test_without_input_limits_the_two_rows_are_a_sampled_data_instability():
    """Documented in formulations/obstacle.py: unbounded, nearly opposed rows blow up step by step."""
    form = make_formulation("obstacle", input_limits=None)
    log = stress_episode(form, form.shield(), 0, StressConfig(duration=4.0))
    assert np.abs(log.u_b).max() > 1e3


def test_zeroing_correction_blows_up_next_to_the_centre_while_the_region_shrinks():
    """h = alpha^2 - r^2 has L_g h = 0 at the centre but dh/dalpha alpha' < 0: |u_b| ~ alpha alpha' / r."""
    zero = make_formulation("zeroing", gamma=1.0)
    sh = zero.shield()
    products = []
    for r in (1e-1, 1e-2, 1e-3, 1e-4):
        ctx = Context(
            x_a=[r, 0.0], x_h=[0.0, 0.0], xh_dot=[0.0, 0.0], alpha=0.3, alpha_dot=-1.0, u_c=[0.0, 0.0]
        )
        u = zero.step(sh, ctx).u_b
        products.append(np.linalg.norm(u) * r)
        ref = paper.proposed_law(
            **{k: getattr(ctx, k) for k in ("x_a", "x_h", "alpha", "alpha_dot", "xh_dot", "u_c")},
            K=2.0,
            C=1.0,
            alpha_max=1.0,
        )
        assert not ref.intervenes  # the paper's law does not act there
    # (2 alpha alpha' + gamma (alpha^2 - r^2)) / 2 -> (0.6 - 0.09) / 2 = 0.255 m^2/s
    np.testing.assert_allclose(products[1:], 0.255, rtol=1e-3)


# ---------------------------------------------------------------------------
# the simulator's seam
# ---------------------------------------------------------------------------


def test_default_region_law_is_still_the_papers_closed_form():
    assert isinstance(rl.make_region_law(), rl.CircleClosedForm)
    assert isinstance(rl.make_region_law("circle", "auto"), rl.CircleClosedForm)
    assert isinstance(Proposed().law, rl.CircleClosedForm)
    assert Proposed().boundary_gain is None


def test_formulation_law_through_the_seam_equals_the_papers_law():
    law = rl.make_region_law("circle", "casadi_daqp")
    ref = rl.make_region_law()
    assert isinstance(law, rl.FormulationLaw) and law.backend == "casadi_daqp"
    rng = np.random.default_rng(2)
    for _ in range(500):
        xa = rng.normal(size=2).tolist()
        xh = (np.array(xa) + rng.normal(0, 0.6, size=2)).tolist()
        args = (
            xa,
            xh,
            rng.normal(size=2).tolist(),
            float(rng.uniform(0, 1)),
            float(rng.normal()),
            rng.normal(size=2).tolist(),
        )
        (u0, u1), act = law(*args)
        (r0, r1), ract = ref(*args)
        scale = max(1.0, abs(r0), abs(r1))
        assert abs(u0 - r0) <= 1e-7 * scale and abs(u1 - r1) <= 1e-7 * scale
        assert act == ract or max(abs(r0), abs(r1)) < 1e-6
    assert law.statuses == {"optimal": 500} and len(law.times) == 500


def test_every_formulation_and_backend_is_accepted_by_name():
    pairs = rl.available_region_laws()
    for name in F.builtin_formulations():
        assert (name, make_formulation(name).default_backend()) in pairs
    assert ("per_axis", "closed_form") not in pairs and ("circle", "osqp") in pairs
    with pytest.raises(UnknownNameError, match=r"formulation='hexagon'.*'circle'.*'ellipse'"):
        rl.make_region_law("hexagon")
    with pytest.raises(UnknownNameError, match=r"backend='closed_form'.*for formulation 'per_axis'"):
        rl.make_region_law("per_axis", "closed_form")
    with pytest.raises(UnknownNameError, match=r"options='radius'"):
        rl.make_region_law("ellipse", "auto", radius=1.0)
    with pytest.raises(InvalidInputError, match="one gripper"):
        rl.make_region_law("per_axis", "auto", driven=True)


def _held_centre_run(law):
    # HSC off, the arm holding the stick upright: x_h stays at the start; the gripper is open for
    # 2 s (the automation drives off and is held at the boundary), then squeezed shut: the region
    # shrinks onto x_h and the vehicle is brought there (tests/test_sim_closed_loop.py, shorter)
    op = ScriptedOperator(phi_h=lambda t: (0.0, 0.0), gripper=lambda t: 1.0 if t < 2.0 else -0.2)
    ctrl = Proposed(law)
    log = simulate(op, ctrl, joystick=JoystickParams(loha=0.0), seed=0, t_max=4.5)
    return log, compute_metrics(log, law).areas["all"]


@pytest.mark.parametrize(
    "name",
    ["circle", "ellipse", "superellipse", "per_axis", "sphere3d", "input_limited", "obstacle", "circle_no_j"],
)
def test_every_formulation_runs_in_the_pilot_loop_and_keeps_its_region(name):
    law = rl.FormulationLaw(name, "auto")
    log, m = _held_centre_run(law)
    assert m.max_excursion <= EXIT_MARGIN and m.max_excursion_any <= EXIT_MARGIN, name
    d = np.hypot(*(log.x_a - log.x_h).T)
    assert d[log.t > 4.0].max() <= EXIT_MARGIN  # converged onto the held centre
    assert sum(law.statuses.values()) == len(log)
    if name in ("circle", "sphere3d"):  # the paper's law: the paper's trajectory until the manual-mode
        ref, _ = _held_centre_run(rl.make_region_law())  # chatter (beta ~ 0) amplifies rounding
        k = log.t < 4.0
        np.testing.assert_allclose(log.x_a[k], ref.x_a[k], atol=1e-9)


def test_pilot_context_tracks_the_loops_obstacle_and_the_path_tangent():
    """Released stick, open gripper: the vehicle runs the F-AC into Area B, where the obstacle starts."""
    law = rl.make_region_law("obstacle", "auto")
    ctrl = Proposed(law)
    log = simulate(ScriptedOperator(), ctrl, seed=0, t_max=26.0)
    assert log.t_trigger is not None
    oy = np.array([p[1] for p in law.history["obstacle"]])
    np.testing.assert_array_equal(oy, log.obstacle_y)  # the loop's obstacle, bit for bit
    ell = rl.make_region_law("ellipse", "auto")
    log2 = simulate(ScriptedOperator(), Proposed(ell), seed=0, t_max=6.0)
    psi = np.array(ell.history["path_angle"])
    sc = log2.scenario
    s_h, _ = sc.path.project(log2.x_h)
    tang = np.array([sc.path.tangent(float(s)) for s in s_h])
    np.testing.assert_allclose(np.cos(psi), tang[:, 0], atol=1e-9)
    np.testing.assert_allclose(np.sin(psi), tang[:, 1], atol=1e-9)
    # the rate is the derivative of the angle along the run (forward differences, 2 ms)
    rate = np.array(ell.history["path_rate"])
    fd = np.diff(psi) / log2.dt
    assert np.abs(rate).max() > 0.1  # the first arc of Area A
    assert np.percentile(np.abs(fd - rate[:-1]), 99) <= 1e-3
    # a law whose scenario is not the simulated one is an error, not silently wrong
    moved = rl.make_region_law("ellipse", "auto", origin=(5.0, 0.0))
    with pytest.raises(InvalidInputError, match="scenario"):
        simulate(ScriptedOperator(), Proposed(moved), seed=0, t_max=0.1)


def test_the_obstacle_formulation_avoids_the_collision_the_automation_has():
    """Stick released: the automation meets the Area B obstacle (by design); the hard row avoids it."""
    auto = simulate(ScriptedOperator(), Proposed(rl.make_region_law()), seed=0, t_max=27.0)
    assert compute_metrics(auto).areas["B"].collisions >= 1
    law = rl.make_region_law("obstacle", "auto")
    log = simulate(ScriptedOperator(), Proposed(law), seed=0, t_max=27.0)
    m = compute_metrics(log, law).areas["B"]
    assert m.collisions == 0 and set(law.statuses) <= {"optimal", "relaxed"}

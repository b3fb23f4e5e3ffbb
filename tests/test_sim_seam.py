"""The simulator steps a Formulation with a Context: one seam from a shape to the simulator, bench, sweep.

A shape written here (as in a notebook: a Formulation subclass, nothing registered) runs through
``simulate``, the bench's headless virtual-joystick trial and a one-point sweep. The circle's fast
step is the paper's law bit for bit; every other formulation steps its shield exactly as the old
seam (``FormulationLaw``) did; the task's context the formulation declares is the simulator's.
"""

from __future__ import annotations

import pathlib
import warnings
from typing import Any, ClassVar

import casadi as ca
import numpy as np
import pytest

from hcbf_qp import formulation as F
from hcbf_qp import paper
from hcbf_qp.errors import InvalidInputError, UnknownNameError
from hcbf_qp.formulation import Context, Formulation, formulation_reference, make_formulation
from hcbf_qp.region import Region
from hcbf_qp.sim import region_law as rl
from hcbf_qp.sim.controllers import Proposed, make_controller
from hcbf_qp.sim.joystick import JoystickParams
from hcbf_qp.sim.loop import LOG_FIELDS, replay, simulate
from hcbf_qp.sim.metrics import compute_metrics
from hcbf_qp.sim.operator import ScriptedOperator, SimulatedOperator
from hcbf_qp.sim.operator_params import sample_operators
from hcbf_qp.sim.reproduce import EXIT_MARGIN


class Lens(Formulation):
    """A lens-shaped region (1.4 alpha along the path, 0.7 alpha across), turned with the path tangent."""

    name = "lens"
    n = 2
    defaults: ClassVar[dict[str, Any]] = {}

    def barriers(self) -> list[Any]:
        def s(x_a: Any, x_h: Any, phi: Any) -> Any:
            e = x_a - x_h
            c, sn = ca.cos(phi), ca.sin(phi)
            u = c * e[0] + sn * e[1]
            v = -sn * e[0] + c * e[1]
            return (u / 1.4) ** 2 + (v / 0.7) ** 2

        return [self.region_law(Region(s, self.dynamics, theta={"phi": 1}, name="lens"))]

    @property
    def needs(self) -> tuple[str, ...]:
        return ("path",)

    @property
    def boundary_gain(self) -> float:
        return 1.4

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        return (
            {"x_h": ctx.x_h, "alpha": ctx.alpha, "phi": ctx.path_angle},
            {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot, "phi": ctx.path_rate},
        )


OP = sample_operators(1, 3)[0]


def _old(make: Any) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return make()


def _same_logs(a: Any, b: Any) -> None:
    for name in LOG_FIELDS:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


# --- the circle: its fast step is the paper's law --------------------------------------------


def test_the_circles_fast_step_is_the_papers_law_bit_for_bit():
    form = make_formulation("circle", K=1.5, C=0.7, alpha_max=1.2, use_J=True)
    assert form.has_fast_step and not make_formulation("circle_no_j").has_fast_step
    rng = np.random.default_rng(5)
    for _ in range(500):
        xa = rng.normal(size=2).tolist()
        ctx = Context(
            x_a=xa, x_h=(np.array(xa) + rng.normal(0, 0.6, 2)).tolist(), xh_dot=rng.normal(size=2).tolist(),
            alpha=float(rng.uniform(0, 1.2)), alpha_dot=float(rng.normal()), u_c=rng.normal(size=2).tolist(),
        )
        ub, act = form.fast_step(ctx)
        ref = paper.proposed_law(
            x_a=ctx.x_a, x_h=ctx.x_h, alpha=ctx.alpha, alpha_dot=ctx.alpha_dot, xh_dot=ctx.xh_dot,
            u_c=ctx.u_c, K=1.5, C=0.7, alpha_max=1.2,
        )
        assert ub == ref.u_b.tolist() and act == ref.intervenes
    with pytest.raises(NotImplementedError):
        make_formulation("ellipse").fast_step(ctx)


@pytest.mark.parametrize("name", [n for n in F.builtin_formulations() if make_formulation(n).has_fast_step])
def test_every_fast_step_equals_its_shields_closed_form(name):
    form = make_formulation(name)
    shield = form.shield("closed_form")
    worst = 0.0
    for where, ctx in F.random_contexts(form, 300, seed=7):
        ub, act = form.fast_step(ctx)
        sol = form.step(shield, ctx)
        ref = sol.u_b.tolist()
        scale = max(1.0, *map(abs, ref))
        worst = max(worst, max(abs(a - b) for a, b in zip(ub, ref)) / scale)
        if max(map(abs, ref)) > 1e-9 and where != "boundary":
            assert act, (where, ctx)
    assert worst <= 1e-12, worst


def test_proposed_on_the_circle_is_the_old_closed_form_run_bit_for_bit():
    new = Proposed()
    assert new.backend == "closed_form" and new.shield is None and new.boundary_gain is None
    a = simulate(SimulatedOperator(OP), new, seed=4, t_max=12.0)
    b = simulate(SimulatedOperator(OP), _old(lambda: Proposed(rl.CircleClosedForm())), seed=4, t_max=12.0)
    _same_logs(a, b)
    assert a.intervenes.any()  # the law did act
    assert new.excursion(a.x_a, a.x_h, a.beta).tobytes() == rl.CircleClosedForm.excursion(
        new.law, a.x_a, a.x_h, a.beta
    ).tobytes()
    # the same law through the QP layer (fast_step=False): equal to rounding, not bit for bit
    qp = Proposed("circle", "closed_form", fast_step=False)
    assert qp.shield is not None and qp.backend == "closed_form"
    c = simulate(SimulatedOperator(OP), qp, seed=4, t_max=3.0)
    np.testing.assert_allclose(c.x_a, a.x_a[: len(c)], atol=1e-9)


# --- a shape written here: simulator, bench, sweep ---------------------------------------------


def test_a_new_shape_runs_in_the_simulator_with_the_simulators_context():
    ctrl = Proposed(Lens)
    assert ctrl.backend == "closed_form" and ctrl.boundary_gain == 1.4
    op = ScriptedOperator(phi_h=lambda t: (0.0, 0.0), gripper=lambda t: 1.0 if t < 2.0 else -0.2)
    log = simulate(op, ctrl, joystick=JoystickParams(loha=0.0), seed=0, t_max=4.5)
    # the context it declared is the simulator's: the path tangent at x_h, every step
    psi = np.array(ctrl.history["path_angle"])
    assert len(psi) == len(log)
    s_h, _ = log.scenario.path.project(log.x_h)
    tang = np.array([log.scenario.path.tangent(float(s)) for s in s_h])
    np.testing.assert_allclose(np.column_stack([np.cos(psi), np.sin(psi)]), tang, atol=1e-9)
    m = compute_metrics(log, ctrl).areas["all"]
    assert m.max_excursion <= EXIT_MARGIN and ctrl.statuses == {"optimal": len(log)}
    assert np.hypot(*(log.x_a - log.x_h).T)[log.t > 4.0].max() <= EXIT_MARGIN  # brought onto x_h
    # the old seam built around the same class gives the same run, bit for bit
    old = _old(lambda: rl.FormulationLaw(Lens, "auto"))
    again = simulate(op, _old(lambda: Proposed(old)), joystick=JoystickParams(loha=0.0), seed=0, t_max=4.5)
    _same_logs(log, again)
    assert old.history["path_angle"] == ctrl.history["path_angle"]


@pytest.mark.parametrize(("name", "backend"), [("obstacle", "auto"), ("ellipse", "casadi_daqp"),
                                               ("sphere3d", "auto"), ("input_limited", "auto")])
def test_every_other_formulation_steps_as_the_old_seam_bit_for_bit(name, backend):
    a_ctrl = Proposed(name, backend)
    t_max = 26.0 if name == "obstacle" else 4.0
    a = simulate(ScriptedOperator(), a_ctrl, seed=0, t_max=t_max)
    old = _old(lambda: rl.make_region_law(name, backend))
    b = simulate(ScriptedOperator(), _old(lambda: Proposed(old)), seed=0, t_max=t_max)
    _same_logs(a, b)
    assert a_ctrl.statuses == old.statuses
    np.testing.assert_array_equal(a_ctrl.excursion(a.x_a, a.x_h, a.beta), old.excursion(b.x_a, b.x_h, b.beta))
    if name == "obstacle":  # the obstacle the formulation saw is the loop's, bit for bit
        assert a.t_trigger is not None
        np.testing.assert_array_equal([p[1] for p in a_ctrl.history["obstacle"]], a.obstacle_y)


def test_a_moved_task_needs_no_origin_the_context_is_the_simulated_one():
    from hcbf_qp.sim.scenario import default_scenario

    sc = default_scenario(origin=(5.0, -3.0))
    ctrl = Proposed("ellipse")
    log = simulate(ScriptedOperator(), ctrl, scenario=sc, seed=0, t_max=3.0)
    s_h, _ = sc.path.project(log.x_h)
    tang = np.array([sc.path.tangent(float(s)) for s in s_h])
    np.testing.assert_allclose(np.cos(ctrl.history["path_angle"]), tang[:, 0], atol=1e-9)


def test_a_shape_runs_in_the_bench_headless_with_a_virtual_joystick(tmp_path):
    pytest.importorskip("sdl2")
    from hcbf_qp.experiment.bench import BenchConfig, run_session
    from hcbf_qp.experiment.protocol import Protocol, parse_condition
    from hcbf_qp.experiment.trial import load_trial

    cond = parse_condition(Lens)
    assert cond.formulation == f"{__name__}:Lens" and cond.backend == "closed_form"
    proto = Protocol((cond,), trials=1, practice=0, t_max=2.0, seed=3)
    cfg = BenchConfig(
        out=pathlib.Path(tmp_path), participant="P01", protocol=proto, input="scripted", headless=True,
        realtime=False, auto_continue=True, operator=OP,
    )
    res = run_session(cfg)
    assert len(res.written) == 1
    rec = load_trial(res.written[0])
    assert rec.condition == cond.name and len(rec.log) > 500
    again = replay(rec.log, parse_condition(rec.condition).make())  # the trial, bit for bit
    _same_logs(again, rec.log)
    # and its analysis measures exits with the trial's own context (the path tangent it saw)
    from hcbf_qp.experiment.analysis import analyze

    res = analyze(tmp_path, include_unfinished=True)
    ctrl = parse_condition(rec.condition).make()
    replay(rec.log, ctrl)
    m = compute_metrics(rec.log, ctrl).areas["all"]
    assert res.table[cond.name]["P01"]["all"]["rmse"] == m.rmse


def test_a_shape_runs_in_a_one_point_sweep(tmp_path):
    from hcbf_qp.sweep import SweepSpec, read_results, run_sweep

    spec = SweepSpec.from_dict(
        {
            "operators": 1,
            "conditions": ["proposed", "simple_hsc"],
            "fixed": {"formulation": Lens, "scenario.t_max": 3.0, "law.K": 1.5},
        }
    )
    (pt,) = spec.points()
    assert pt.config["formulation"] == f"{__name__}:Lens"
    run = run_sweep(spec, tmp_path, scheduler="inline", progress=False)
    assert run.complete and not run.errors, run.errors
    df = read_results(tmp_path)
    prop = df[(df.condition == "proposed") & (df.area == "all")]
    assert len(prop) == 1 and prop.rmse.iloc[0] > 0
    # the point is the simulator's run of that shape with the point's law parameters, exactly
    from hcbf_qp.sim.operator_params import OperatorParams, operator_streams, sample_operator
    from hcbf_qp.sim.scenario import default_scenario

    (par, noise), = operator_streams(1, 0)
    op = sample_operator(np.random.default_rng(par), OperatorParams())
    ctrl = Proposed(Lens, options={"K": 1.5})
    log = simulate(SimulatedOperator(op), ctrl, scenario=default_scenario(t_max=3.0), seed=noise)
    assert compute_metrics(log, ctrl).areas["all"].rmse == prop.rmse.iloc[0]


# --- errors and deprecations -------------------------------------------------------------------


def test_bad_formulations_are_typed_errors_before_any_work():
    with pytest.raises(UnknownNameError, match=r"formulation='hexagon'"):
        Proposed("hexagon")
    with pytest.raises(UnknownNameError, match=r"backend='cplex'.*for formulation 'circle'"):
        Proposed("circle", "cplex")
    with pytest.raises(UnknownNameError, match=r"options='k'"):
        Proposed("circle", options={"k": 2.0})
    with pytest.raises(InvalidInputError, match="one gripper"):
        Proposed("per_axis", options={"driven": True})
    with pytest.raises(InvalidInputError, match="fast_step"):
        Proposed(fast_step=1)  # type: ignore[arg-type]

    def local() -> type[Formulation]:
        class Hidden(Lens):
            name = "hidden"

        return Hidden

    with pytest.raises(InvalidInputError, match="top level of a module"):
        formulation_reference(local())
    assert formulation_reference(make_formulation("ellipse").__class__) == "ellipse"


def test_a_formulation_needing_the_task_refuses_to_run_outside_it():
    ctrl = Proposed(Lens)
    with pytest.raises(InvalidInputError, match="PilotStep"):
        ctrl.reset(0.5, 0.002)
    Proposed("ellipse", options={"rotate": False}).reset(0.5, 0.002)  # needs nothing: fine


def test_the_old_names_warn_and_still_work():
    with pytest.warns(DeprecationWarning, match="make_region_law is deprecated"):
        law = rl.make_region_law()
    with pytest.warns(DeprecationWarning, match="CircleClosedForm is deprecated"):
        rl.CircleClosedForm()
    with pytest.warns(DeprecationWarning, match="FormulationLaw is deprecated"):
        rl.FormulationLaw("ellipse", "auto")
    with pytest.warns(DeprecationWarning, match="available_region_laws is deprecated"):
        assert ("circle", "closed_form") in rl.available_region_laws()
    with pytest.warns(DeprecationWarning, match="RegionLaw is deprecated"):
        assert isinstance(law, rl.RegionLaw)
    with pytest.warns(DeprecationWarning, match="register_region_law is deprecated"):
        rl.register_region_law("test_seam_toy", "toy", rl.CircleClosedForm)
    rl._REGISTRY.pop(("test_seam_toy", "toy"))
    with pytest.warns(DeprecationWarning, match="passing a region-law object"):
        Proposed(law)
    with warnings.catch_warnings():  # the new path and the default controller warn nothing
        warnings.simplefilter("error", DeprecationWarning)
        ctrl = make_controller("proposed")
        assert ctrl.K == 2.0 and ctrl.C == 1.0 and ctrl.alpha_max == 1.0
        assert isinstance(ctrl.law, rl.CircleClosedForm)  # the old view of the same law


def test_the_bench_status_bar_says_what_is_drawn():
    pytest.importorskip("sdl2")
    from hcbf_qp.experiment.window import status_labels

    # gripper squeezed shut, the drawn (filtered) region still 0.35 m and the vehicle in it
    mode, _, sizes = status_labels(True, 0.35, 0.0)
    assert mode == "inside region: automation (F-AC)"
    assert sizes == ("drawn region: beta 0.35 m, closing", "gripper: alpha 0.00 m")
    assert status_labels(True, 0.8, 0.8)[2][0] == "drawn region: beta 0.80 m"  # settled: not closing
    assert status_labels(False, 0.5, 0.2)[2][0].endswith(", closing")
    assert status_labels(True, 0.01, 0.0) == (
        "region closed: you drive (HSC)",
        (255, 200, 90),
        ("drawn region: beta 0.01 m", "gripper: alpha 0.00 m"),
    )
    assert status_labels(None, 0.8, 0.8)[0] == "haptic guidance (simple HSC)"

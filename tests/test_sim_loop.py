"""The shared control step (``PilotStep``) leaves every number of the simulator unchanged.

``simulate_main`` below is main's ``simulate`` before the loop was split into
:class:`~hcbf_qp.sim.loop.PilotStep` (the control step, shared with the bench) and
:class:`~hcbf_qp.sim.loop.SimulatedDevice` (operator, hand and stick), copied verbatim: the
refactored loop must reproduce it bit for bit, for every controller and operator kind.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hcbf_qp._validate import as_float
from hcbf_qp.errors import InvalidInputError, NumericalRangeError
from hcbf_qp.sim.controllers import Automation, Proposed, SimpleHSC
from hcbf_qp.sim.fac import LineOfSight
from hcbf_qp.sim.hand import Hand
from hcbf_qp.sim.joystick import Joystick, JoystickParams
from hcbf_qp.sim.loop import LOG_FIELDS, SimLog, replay, simulate
from hcbf_qp.sim.noise import band_noise
from hcbf_qp.sim.operator import OperatorContext, ScriptedOperator, SimulatedOperator
from hcbf_qp.sim.operator_params import operator_streams, sample_operators
from hcbf_qp.sim.region_law import make_region_law
from hcbf_qp.sim.scenario import Scenario, default_scenario

Controller = Any
Operator = Any


# --- main's loop, verbatim (the reference) ---------------------------------------------------
def simulate_main(
    operator: Operator,
    controller: Controller,
    *,
    scenario: Scenario | None = None,
    joystick: JoystickParams | None = None,
    fac: LineOfSight | None = None,
    seed: Any = 0,
    dt: float = 0.002,
    dt_stick: float = 0.001,
    t_max: float | None = None,
) -> SimLog:
    """Run the task once.

    Parameters
    ----------
    operator : SimulatedOperator or ScriptedOperator
    controller : Proposed, SimpleHSC or Automation
    scenario : Scenario, optional
        Default :func:`~hcbf_qp.sim.scenario.default_scenario`.
    joystick : JoystickParams, optional
        Default ``JoystickParams()``.
    fac : LineOfSight, optional
        Default ``LineOfSight(scenario)``.
    seed : int or numpy.random.SeedSequence
        Seed of this run's noise (``numpy.random.default_rng(seed)``).
    dt : float
        Control step (s); the paper's 2 ms.
    dt_stick : float
        Stick integration step (s); 1 ms; ``dt`` must be a whole multiple of it.
    t_max : float, optional
        Cap on the simulated time (s); default ``scenario.t_max``.

    Returns
    -------
    SimLog

    Raises
    ------
    InvalidInputError
        Bad steps (``dt`` not a multiple of ``dt_stick``).
    NumericalRangeError
        A non-finite value appeared in the run (never expected; raised instead of
        returning NaN).
    """
    sc = scenario if scenario is not None else default_scenario()
    dev = joystick if joystick is not None else JoystickParams()
    dt = as_float("dt", dt, positive=True)
    dts = as_float("dt_stick", dt_stick, positive=True)
    n_sub = round(dt / dts)
    if n_sub < 1 or abs(n_sub * dts - dt) > 1e-12:
        raise InvalidInputError("dt", dt, f"a whole multiple of dt_stick = {dts!r}")
    tm = sc.t_max if t_max is None else as_float("t_max", t_max, positive=True)
    N = math.floor(tm / dt) + 1
    follower = fac if fac is not None else LineOfSight(sc)
    follower.reset()
    rng = np.random.default_rng(seed)

    # --- noise, drawn before the loop in a fixed order
    # (drawn whenever a hand is on the stick, used only with side effects: switching the side
    # effects off leaves every other random input of the run unchanged)
    if operator.on_stick:
        lo, hi = operator.params.noise_band
        nz = (
            band_noise(rng, N * n_sub, dts, lo, hi).tolist(),
            band_noise(rng, N * n_sub, dts, lo, hi).tolist(),
        )
    else:
        nz = None
    stick = Joystick(dev, dts)
    stick.reset((0.0, 0.0), nz)

    # --- preallocated logs (Python lists: ~30 ns per write)
    L_t = [0.0] * N
    L_xa0, L_xa1, L_xh0, L_xh1 = ([0.0] * N for _ in range(4))
    L_uc0, L_uc1, L_uh0, L_uh1 = ([0.0] * N for _ in range(4))
    L_ua0, L_ua1, L_ub0, L_ub1 = ([0.0] * N for _ in range(4))
    L_al, L_be, L_bd = ([0.0] * N for _ in range(3))
    L_act = [False] * N
    L_p0, L_p1, L_ph0, L_ph1 = ([0.0] * N for _ in range(4))
    L_a, L_th, L_s, L_oy = ([0.0] * N for _ in range(4))

    has_region = controller.has_region
    ctx = OperatorContext(
        scenario=sc,
        dt=dt,
        n_steps=N,
        K_joy=dev.K_joy,
        phi_max=dev.phi_max,
        v_max=sc.v_max,
        has_region=has_region,
        x_a0=L_xa0,
        x_a1=L_xa1,
        x_h0=L_xh0,
        x_h1=L_xh1,
        beta=L_be,
    )
    operator.reset(ctx, rng)
    hand = Hand(operator.params, dev, dt, on_stick=operator.on_stick, side_effects=operator.side_effects)
    grip0, a0 = operator.initial_grip
    hand.reset(grip0, a0)
    alpha_max = controller.alpha_max if isinstance(controller, Proposed) else 1.0
    K_theta = alpha_max / dev.theta_max
    controller.reset(K_theta * hand.theta, dt)

    kj0, kj1 = dev.K_joy
    pm0, pm1 = dev.phi_max
    vmax = sc.v_max
    trig_s = sc.obstacle.trigger_s
    fin_s = sc.finish_s
    obs = sc.obstacle
    oy0 = obs.path_y - obs.start_below
    ospeed = obs.speed
    x0, y0 = sc.path.point(0.0)
    xa0, xa1 = x0, y0
    xh0, xh1 = x0, y0
    t_trig = math.inf
    finished = False
    ctrl_step = controller.step
    op_step = operator.step
    hand_step = hand.step
    stick_step = stick.step
    n = N
    for k in range(N):
        t = k * dt
        phi0, phi1 = stick.phi0, stick.phi1
        uh0 = kj0 * phi0
        uh1 = kj1 * phi1
        uc0, uc1, s = follower(xa0, xa1)
        if t_trig == math.inf and s >= trig_s:
            t_trig = t
        alpha = K_theta * hand.theta
        ua0, ua1, ub0, ub1, act, beta, bdot = ctrl_step([xa0, xa1], [xh0, xh1], [uh0, uh1], [uc0, uc1], alpha)
        sp = math.sqrt(ua0 * ua0 + ua1 * ua1)
        if sp > vmax:
            ua0 *= vmax / sp
            ua1 *= vmax / sp
        L_t[k] = t
        L_xa0[k] = xa0
        L_xa1[k] = xa1
        L_xh0[k] = xh0
        L_xh1[k] = xh1
        L_uc0[k] = uc0
        L_uc1[k] = uc1
        L_uh0[k] = uh0
        L_uh1[k] = uh1
        L_ua0[k] = ua0
        L_ua1[k] = ua1
        L_ub0[k] = ub0
        L_ub1[k] = ub1
        L_al[k] = alpha
        L_be[k] = beta
        L_bd[k] = bdot
        L_act[k] = act
        L_p0[k] = phi0
        L_p1[k] = phi1
        L_a[k] = hand.a
        L_th[k] = hand.theta
        L_s[k] = s
        L_oy[k] = oy0 + ospeed * (t - t_trig) if t > t_trig else oy0
        if s >= fin_s:
            finished = True
            n = k + 1
            if k:
                L_ph0[k] = L_ph0[k - 1]
                L_ph1[k] = L_ph1[k - 1]
            break
        ph0, ph1, th_cmd, a_task = op_step(k, t, t_trig)
        L_ph0[k] = ph0
        L_ph1[k] = ph1
        hand_step(th_cmd, a_task)
        c0 = uc0 / kj0
        c1 = uc1 / kj1
        c0 = pm0 if c0 > pm0 else (-pm0 if c0 < -pm0 else c0)
        c1 = pm1 if c1 > pm1 else (-pm1 if c1 < -pm1 else c1)
        stick_step(n_sub, c0, c1, ph0, ph1, hand.K_a, hand.B_a, hand.J_a, hand.ct0, hand.ct1, hand.noise_sd)
        xa0 += dt * ua0
        xa1 += dt * ua1
        if has_region:
            xh0 += dt * uh0
            xh1 += dt * uh1
        else:
            xh0, xh1 = xa0, xa1

    def arr(*cols: list[Any]) -> np.ndarray:
        if len(cols) == 1:
            return np.array(cols[0][:n])
        return np.column_stack([np.array(c[:n]) for c in cols])

    log = SimLog(
        t=arr(L_t),
        x_a=arr(L_xa0, L_xa1),
        x_h=arr(L_xh0, L_xh1),
        u_c=arr(L_uc0, L_uc1),
        u_h=arr(L_uh0, L_uh1),
        u_a=arr(L_ua0, L_ua1),
        u_b=arr(L_ub0, L_ub1),
        alpha=arr(L_al),
        beta=arr(L_be),
        beta_dot=arr(L_bd),
        intervenes=np.array(L_act[:n], dtype=bool),
        phi=arr(L_p0, L_p1),
        phi_h=arr(L_ph0, L_ph1),
        activation=arr(L_a),
        theta=arr(L_th),
        progress=arr(L_s),
        obstacle_y=arr(L_oy),
        controller=controller.name,
        dt=dt,
        finished=finished,
        t_trigger=None if t_trig == math.inf else t_trig,
        scenario=sc,
    )
    for name in LOG_FIELDS:
        v = getattr(log, name)
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            raise NumericalRangeError(f"log {name!r}", "a non-finite value appeared in the simulation")
    return log


# --- the checks ------------------------------------------------------------------------------


def assert_logs_identical(a: SimLog, b: SimLog) -> None:
    assert len(a) == len(b)
    for name in LOG_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f"{name} differs"
    assert (a.controller, a.dt, a.finished, a.t_trigger) == (b.controller, b.dt, b.finished, b.t_trigger)


OPS = sample_operators(3, 7)
SEEDS = [s for _, s in operator_streams(3, 7)]


def _controllers():
    return {
        "proposed": lambda: Proposed(),
        "proposed_as_printed": lambda: Proposed(rate_limit="as_printed"),
        "simple_hsc": lambda: SimpleHSC(),
        "automation": lambda: Automation(),
    }


@pytest.mark.parametrize(
    ("name", "i"), [(n, 0) for n in sorted(_controllers())] + [("proposed", 1), ("simple_hsc", 2)]
)
def test_simulate_equals_mains_loop_bit_for_bit_whole_task(name, i):
    make = _controllers()[name]
    new = simulate(SimulatedOperator(OPS[i]), make(), seed=SEEDS[i])
    ref = simulate_main(SimulatedOperator(OPS[i]), make(), seed=SEEDS[i])
    assert new.finished and new.t_trigger is not None  # the whole task, through Area B
    assert_logs_identical(new, ref)


def test_simulate_equals_mains_loop_for_scripted_released_and_side_effect_free_runs():
    ops = [
        lambda: ScriptedOperator(),
        lambda: ScriptedOperator(phi_h=lambda t: (0.1 * math.sin(t), -0.05), gripper=lambda t: 1.0 - 0.1 * t),
        lambda: SimulatedOperator(OPS[2], side_effects=False),
    ]
    for make in ops:
        for ctrl in (Proposed, SimpleHSC):
            new = simulate(make(), ctrl(), seed=3, t_max=12.0, joystick=JoystickParams(K_L=1.0))
            ref = simulate_main(make(), ctrl(), seed=3, t_max=12.0, joystick=JoystickParams(K_L=1.0))
            assert_logs_identical(new, ref)


def test_simulate_equals_mains_loop_through_a_qp_backend_and_another_formulation():
    for args in (("circle", "clarabel"), ("ellipse", "closed_form")):  # 3 s each: the law is what differs
        a = simulate(SimulatedOperator(OPS[0]), Proposed(make_region_law(*args)), seed=SEEDS[0], t_max=3.0)
        b = simulate_main(
            SimulatedOperator(OPS[0]), Proposed(make_region_law(*args)), seed=SEEDS[0], t_max=3.0
        )
        assert_logs_identical(a, b)


def test_the_reference_copy_can_tell_a_difference():
    # the comparison is not vacuous: a different seed changes the logs
    a = simulate(SimulatedOperator(OPS[0]), Proposed(), seed=1, t_max=3.0)
    b = simulate_main(SimulatedOperator(OPS[0]), Proposed(), seed=2, t_max=3.0)
    with pytest.raises(AssertionError):
        assert_logs_identical(a, b)


@pytest.mark.parametrize("name", ["proposed", "simple_hsc"])
def test_replaying_a_runs_inputs_reproduces_it_bit_for_bit(name):
    make = _controllers()[name]
    log = simulate(SimulatedOperator(OPS[1]), make(), seed=SEEDS[1])
    again = replay(log, make())
    assert_logs_identical(again, log)
    # and the inputs matter: a perturbed stick changes the trajectory
    log.phi[100:, 0] += 1e-3
    other = replay(log, make())
    assert not np.array_equal(other.x_a, again.x_a)


def test_replay_rejects_a_non_log():
    with pytest.raises(InvalidInputError):
        replay("not a log", Proposed())  # type: ignore[arg-type]

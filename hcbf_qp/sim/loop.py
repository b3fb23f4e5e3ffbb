r"""The simulation loop: one operator, one controller, the whole task.

Per control step :math:`k` (``dt`` = 2 ms, the paper's Unity control period), at
:math:`t_k = k\,\Delta t`:

1. sense: :math:`u_h = K_{joy}\phi` (eq. 14), the F-AC's :math:`u_c` and progress
   :math:`s` at :math:`x_a`; the obstacle starts when :math:`s` first reaches Area B;
   the task ends when :math:`s` reaches the end of Area C;
2. :math:`\alpha = K_\theta\theta` (eq. 14, :math:`K_\theta = \alpha_{max}/\theta_{max}`),
   the controller's :math:`u_a` (and :math:`u_b`, :math:`\beta`, :math:`\dot\beta`),
   saturated to the top speed: :math:`u_a \leftarrow u_a \min(1, v_{max}/\|u_a\|)`;
3. log step :math:`k`;
4. the operator (sees the logs :math:`\tau_v` late) gives :math:`\phi_h^*`, the gripper
   command and the task activation; the hand advances (gripper, co-contraction,
   impedance, cross-talk);
5. the stick advances ``dt / dt_stick`` sub-steps (1 ms) under the HSC torque toward
   :math:`\phi_c = \mathrm{clip}(u_c / K_{joy})` and the arm;
6. integrate (exact for the single integrator with the input held over the step):
   :math:`x_a \mathrel{+}= \Delta t\,u_a`; under the proposed method
   :math:`x_h \mathrel{+}= \Delta t\,u_h` (the paper's :math:`\dot x_h = u_h`), otherwise
   :math:`x_h = x_a` (no region).

The loop runs on Python floats with preallocated list logs; the random inputs are drawn
before it starts (motor noise axis 0, axis 1, then the operator's remnant), from
``numpy.random.default_rng(seed)``. About 20 us per step with the closed-form law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .._validate import as_float
from ..errors import InvalidInputError, NumericalRangeError
from .controllers import Automation, Proposed, SimpleHSC
from .fac import LineOfSight
from .hand import Hand
from .joystick import Joystick, JoystickParams
from .noise import band_noise
from .operator import OperatorContext
from .scenario import Scenario, default_scenario

__all__ = ["LOG_FIELDS", "Operator", "SimLog", "simulate"]


class Operator(Protocol):
    """What the loop needs of an operator.

    Implemented by :class:`~hcbf_qp.sim.operator.SimulatedOperator` and
    :class:`~hcbf_qp.sim.operator.ScriptedOperator`.
    """

    params: Any
    side_effects: bool
    on_stick: bool

    @property
    def initial_grip(self) -> tuple[float, float]:
        """Gripper opening and task activation at the start."""
        ...

    def reset(self, ctx: OperatorContext, rng: np.random.Generator) -> None:
        """Start a run."""
        ...

    def step(self, k: int, t: float, t_trigger: float) -> tuple[float, float, float, float]:
        """``(phi_h0*, phi_h1*, gripper command, a_task)``."""
        ...


LOG_FIELDS: tuple[str, ...] = (
    "t",
    "x_a",
    "x_h",
    "u_c",
    "u_h",
    "u_a",
    "u_b",
    "alpha",
    "beta",
    "beta_dot",
    "active",
    "phi",
    "phi_h",
    "activation",
    "theta",
    "progress",
    "obstacle_y",
)
"""The arrays of a :class:`SimLog`."""


@dataclass
class SimLog:
    r"""Time series of one run (N samples, one per control step) and its metadata.

    Attributes
    ----------
    t : ndarray (N,)
        Time (s).
    x_a, x_h : ndarray (N, 2)
        Vehicle position and region centre (m).
    u_c, u_h, u_a, u_b : ndarray (N, 2)
        F-AC input, HSC input :math:`K_{joy}\phi`, applied input (after the top-speed
        limit), law correction (m/s).
    alpha, beta, beta_dot : ndarray (N,)
        Gripper radius, filtered radius (m), its rate (m/s). ``beta = alpha`` without a region.
    active : ndarray (N,) of bool
        The law intervenes.
    phi, phi_h : ndarray (N, 2)
        Stick angles and the arm's equilibrium angles (rad).
    activation, theta : ndarray (N,)
        Co-contraction (0-1) and gripper angle (rad).
    progress : ndarray (N,)
        Arc length of the vehicle's (hinted) nearest path point (m).
    obstacle_y : ndarray (N,)
        Obstacle centre height (m); its x is ``scenario.obstacle.track_x``.
    controller : str
    dt : float
    finished : bool
        The progress reached the end of Area C before ``scenario.t_max``.
    t_trigger : float or None
        Obstacle start time (s).
    scenario : Scenario
    meta : dict
        Free-form run description (operator parameters, seeds).
    """

    t: np.ndarray
    x_a: np.ndarray
    x_h: np.ndarray
    u_c: np.ndarray
    u_h: np.ndarray
    u_a: np.ndarray
    u_b: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    beta_dot: np.ndarray
    active: np.ndarray
    phi: np.ndarray
    phi_h: np.ndarray
    activation: np.ndarray
    theta: np.ndarray
    progress: np.ndarray
    obstacle_y: np.ndarray
    controller: str
    dt: float
    finished: bool
    t_trigger: float | None
    scenario: Scenario
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])


Controller = Proposed | SimpleHSC | Automation


def simulate(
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
        active=np.array(L_act[:n], dtype=bool),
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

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

Steps 1-3 and 6 are :class:`PilotStep`, the one control step the simulator and the
human-in-the-loop bench (:mod:`hcbf_qp.experiment`) share; steps 4-5 are
:class:`SimulatedDevice` (the modelled operator, hand and stick), which the bench's headless
runs put behind a virtual SDL joystick. :func:`replay` runs a recorded run's inputs (stick
and gripper angles) through the same step: bit for bit the recorded trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .._deprecate import _WHY_BOOL, renamed
from .._validate import as_float
from ..errors import InvalidInputError, NumericalRangeError
from .controllers import Automation, Proposed, SimpleHSC
from .fac import LineOfSight
from .hand import Hand
from .joystick import Joystick, JoystickParams
from .noise import band_noise
from .operator import OperatorContext
from .scenario import Scenario, default_scenario

__all__ = [
    "LOG_FIELDS",
    "Operator",
    "PilotStep",
    "SimLog",
    "SimulatedDevice",
    "operator_context",
    "replay",
    "simulate",
]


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
        """Start a run.

        Parameters
        ----------
        ctx : OperatorContext
            The run's context and display logs.
        rng : numpy.random.Generator
            The run's generator.
        """
        ...

    def step(self, k: int, t: float, t_trigger: float) -> tuple[float, float, float, float]:
        """``(phi_h0*, phi_h1*, gripper command, a_task)``.

        Parameters
        ----------
        k : int
            Step index.
        t : float
            Time (s).
        t_trigger : float
            Obstacle start (s), ``inf`` before.
        """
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
    "intervenes",
    "phi",
    "phi_h",
    "activation",
    "theta",
    "progress",
    "obstacle_y",
)
"""The arrays of a :class:`SimLog` (``intervenes`` was ``active``: see :class:`SimLog`)."""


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
    intervenes : ndarray (N,) of bool
        The law intervenes (the controller's switch, ``LawResult.intervenes``; ``docs/names.md``).
        Was ``active``: reading or assigning :attr:`active` still works for this release and
        warns :class:`~hcbf_qp.errors.HcbfDeprecationWarning`.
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
    plant : dict of str to ndarray (N, 2)
        Runs on a plant (``PilotStep(..., plant=...)``) only, else empty: the vehicle's
        velocity ``v`` (m/s), the applied input ``u`` and the nominal (F-AC's) input
        ``u_nominal`` in the plant's units (N for the ROV). On a plant ``u_a`` is the
        vehicle's velocity and ``u_b`` the correction in the plant's units.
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
    intervenes: np.ndarray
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
    plant: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def active(self) -> np.ndarray:
        """Deprecated alias of :attr:`intervenes` (warns ``DeprecationWarning``)."""
        renamed("SimLog", "active", "intervenes", _WHY_BOOL)
        return self.intervenes

    @active.setter
    def active(self, value: np.ndarray) -> None:
        renamed("SimLog", "active", "intervenes", _WHY_BOOL)
        self.intervenes = value


Controller = Proposed | SimpleHSC | Automation


class PilotStep:
    r"""One control step of the pilot task: steps 1-3 and 6 of the module docstring.

    Shared by :func:`simulate` (with :class:`SimulatedDevice` as the input) and the
    human-in-the-loop bench (:mod:`hcbf_qp.experiment`, with a real or virtual SDL joystick
    as the input): the same F-AC, the same controller, the same top-speed limit, the same
    integration and the same logs, so a bench trial is a :class:`SimLog` and its inputs,
    replayed (:func:`replay`), give its trajectory bit for bit.

    Parameters
    ----------
    controller : Proposed, SimpleHSC or Automation
        Already ``reset`` by the caller (with the initial radius).
    scenario : Scenario
    device : JoystickParams
        For the stick gains :math:`K_{joy}` and the gripper's :math:`\theta_{max}`.
    follower : LineOfSight
        The F-AC, already ``reset``.
    dt : float
        Control step (s).
    n_steps : int
        Log length (steps): the most this run can take.
    plant : Plant, optional
        A vehicle with dynamics (:mod:`hcbf_qp.sim.vehicle`; e.g.
        :class:`~hcbf_qp.sim.vehicle_rov.RovPlant`) and a controller for it: its state is
        integrated by ``plant.advance`` with the controller's input held over the step, the
        top-speed limit is the plant's own (its input limits), ``u_a`` logs the vehicle's
        velocity, ``u_b`` the correction in the plant's input units, and ``SimLog.plant`` the
        velocity ``v``, the applied input ``u`` and the nominal input ``u_nominal``. ``None``
        (default): the paper's single integrator, integrated here as before.

    Attributes
    ----------
    K_theta : float
        :math:`\alpha_{max} / \theta_{max}` (eq. 14).
    t_trigger : float
        Obstacle start time (s); ``inf`` before.
    n : int
        Steps logged so far (the log's length once finished).
    finished : bool
        The progress reached the end of Area C.
    x_a0, x_a1, x_h0, x_h1, beta, u_c0, u_c1, phi_h0, phi_h1 : list of float
        Some of the preallocated logs (what an operator sees and what the stick needs).
    """

    def __init__(
        self,
        controller: Controller,
        scenario: Scenario,
        device: JoystickParams,
        follower: LineOfSight,
        dt: float,
        n_steps: int,
        plant: Any = None,
    ) -> None:
        N = int(n_steps)
        self.controller = controller
        self.scenario = scenario
        self.device = device
        self.dt = dt
        self.n_steps = N
        if isinstance(controller, Proposed):
            alpha_max = controller.alpha_max
        else:  # a plant's controller with a region has its own alpha_max (issue 16)
            alpha_max = getattr(controller, "alpha_max", 1.0)
        self.K_theta = alpha_max / device.theta_max
        # --- preallocated logs (Python lists: ~30 ns per write)
        self._L = {name: [0.0] * N for name in _LIST_NAMES}
        self._L["intervenes"] = [False] * N
        L = self._L
        self.x_a0, self.x_a1, self.x_h0, self.x_h1 = L["xa0"], L["xa1"], L["xh0"], L["xh1"]
        self.beta = L["be"]
        self.u_c0, self.u_c1 = L["uc0"], L["uc1"]
        self.phi_h0, self.phi_h1 = L["ph0"], L["ph1"]
        self.t_trigger = math.inf
        self.finished = False
        self.n = 0
        self.plant = plant
        si = isinstance(controller, (Proposed, SimpleHSC, Automation))
        if plant is None and not si and getattr(controller, "plant", None) is not None:
            raise InvalidInputError("plant", None, f"the plant of {type(controller).__name__} (its .plant)")
        if plant is not None and (si or not callable(getattr(plant, "advance", None))
                                  or not callable(getattr(plant, "initial_state", None))):
            raise InvalidInputError(
                "plant", type(plant).__name__,
                "a Plant (initial_state, advance) with a controller for it (sim.vehicle), or None "
                f"for {type(controller).__name__}",
            )
        if plant is None:
            self.control = self._build(follower)
        else:
            for name in _PLANT_NAMES:
                self._L[name] = [0.0] * N
            self.control = _build_plant(self, follower, plant)

    def _build(self, follower: LineOfSight) -> Any:
        """The hot path as a closure (locals and cells only: no attribute look-ups per step)."""
        sc = self.scenario
        dt = self.dt
        controller = self.controller
        bind = getattr(controller, "bind", None)  # the task's context for the controller's formulation
        if bind is not None:
            bind(self)
        L = self._L
        L_t = L["t"]
        L_xa0, L_xa1, L_xh0, L_xh1 = L["xa0"], L["xa1"], L["xh0"], L["xh1"]
        L_uc0, L_uc1, L_uh0, L_uh1 = L["uc0"], L["uc1"], L["uh0"], L["uh1"]
        L_ua0, L_ua1, L_ub0, L_ub1 = L["ua0"], L["ua1"], L["ub0"], L["ub1"]
        L_al, L_be, L_bd = L["al"], L["be"], L["bd"]
        L_act = L["intervenes"]
        L_p0, L_p1, L_ph0, L_ph1 = L["p0"], L["p1"], L["ph0"], L["ph1"]
        L_a, L_th, L_s, L_oy = L["a"], L["th"], L["s"], L["oy"]
        has_region = controller.has_region
        kj0, kj1 = self.device.K_joy
        K_theta = self.K_theta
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
        ctrl_step = controller.step
        me = self

        def control(k: int, phi0: float, phi1: float, theta: float, act_a: float) -> bool:
            """Step ``k`` from the stick angles (rad), gripper angle (rad) and activation.

            Logs step ``k`` (all but ``phi_h``, the caller's) and, unless the task has just
            finished, integrates to step ``k + 1``. Returns ``True`` when finished.
            """
            nonlocal xa0, xa1, xh0, xh1, t_trig
            t = k * dt
            uh0 = kj0 * phi0
            uh1 = kj1 * phi1
            uc0, uc1, s = follower(xa0, xa1)
            if t_trig == math.inf and s >= trig_s:
                t_trig = t
                me.t_trigger = t
            alpha = K_theta * theta
            ua0, ua1, ub0, ub1, act, beta, bdot = ctrl_step(
                [xa0, xa1], [xh0, xh1], [uh0, uh1], [uc0, uc1], alpha
            )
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
            L_a[k] = act_a
            L_th[k] = theta
            L_s[k] = s
            L_oy[k] = oy0 + ospeed * (t - t_trig) if t > t_trig else oy0
            me.n = k + 1
            if s >= fin_s:
                me.finished = True
                if k:
                    L_ph0[k] = L_ph0[k - 1]
                    L_ph1[k] = L_ph1[k - 1]
                return True
            xa0 += dt * ua0
            xa1 += dt * ua1
            if has_region:
                xh0 += dt * uh0
                xh1 += dt * uh1
            else:
                xh0, xh1 = xa0, xa1
            return False

        return control

    def to_log(self, meta: dict[str, Any] | None = None) -> SimLog:
        """The :class:`SimLog` of the steps so far (checked finite).

        Parameters
        ----------
        meta : dict, optional
            The log's free-form description.

        Raises
        ------
        NumericalRangeError
            A logged value is not finite.
        """
        n = self.n
        L = self._L

        def arr(*names: str) -> np.ndarray:
            if len(names) == 1:
                return np.array(L[names[0]][:n])
            return np.column_stack([np.array(L[c][:n]) for c in names])

        plant_logs = {}
        if self.plant is not None:
            plant_logs = {
                "v": arr("pv0", "pv1"),
                "u": arr("pu0", "pu1"),
                "u_nominal": arr("pn0", "pn1"),
            }
        log = SimLog(
            t=arr("t"),
            x_a=arr("xa0", "xa1"),
            x_h=arr("xh0", "xh1"),
            u_c=arr("uc0", "uc1"),
            u_h=arr("uh0", "uh1"),
            u_a=arr("ua0", "ua1"),
            u_b=arr("ub0", "ub1"),
            alpha=arr("al"),
            beta=arr("be"),
            beta_dot=arr("bd"),
            intervenes=np.array(L["intervenes"][:n], dtype=bool),
            phi=arr("p0", "p1"),
            phi_h=arr("ph0", "ph1"),
            activation=arr("a"),
            theta=arr("th"),
            progress=arr("s"),
            obstacle_y=arr("oy"),
            controller=self.controller.name,
            dt=self.dt,
            finished=self.finished,
            t_trigger=None if self.t_trigger == math.inf else self.t_trigger,
            scenario=self.scenario,
            meta=dict(meta or {}),
            plant=plant_logs,
        )
        for name in LOG_FIELDS:
            v = getattr(log, name)
            if v.dtype.kind == "f" and not np.isfinite(v).all():
                raise NumericalRangeError(f"log {name!r}", "a non-finite value appeared in the simulation")
        for name, v in plant_logs.items():
            if not np.isfinite(v).all():
                raise NumericalRangeError(f"log plant[{name!r}]", "a non-finite value appeared in the run")
        return log


_LIST_NAMES = (
    "t", "xa0", "xa1", "xh0", "xh1", "uc0", "uc1", "uh0", "uh1", "ua0", "ua1", "ub0", "ub1",
    "al", "be", "bd", "p0", "p1", "ph0", "ph1", "a", "th", "s", "oy",
)

_PLANT_NAMES = ("pv0", "pv1", "pu0", "pu1", "pn0", "pn1")


def _build_plant(me: PilotStep, follower: LineOfSight, plant: Any) -> Any:
    """The control step on a plant (:class:`PilotStep`'s ``plant``): the same logs, the plant's state."""
    sc = me.scenario
    dt = me.dt
    controller = me.controller
    L = me._L
    L_t = L["t"]
    L_xa0, L_xa1, L_xh0, L_xh1 = L["xa0"], L["xa1"], L["xh0"], L["xh1"]
    L_uc0, L_uc1, L_uh0, L_uh1 = L["uc0"], L["uc1"], L["uh0"], L["uh1"]
    L_ua0, L_ua1, L_ub0, L_ub1 = L["ua0"], L["ua1"], L["ub0"], L["ub1"]
    L_al, L_be, L_bd = L["al"], L["be"], L["bd"]
    L_act = L["intervenes"]
    L_p0, L_p1, L_ph0, L_ph1 = L["p0"], L["p1"], L["ph0"], L["ph1"]
    L_a, L_th, L_s, L_oy = L["a"], L["th"], L["s"], L["oy"]
    L_pv0, L_pv1, L_pu0, L_pu1, L_pn0, L_pn1 = (L[n] for n in _PLANT_NAMES)
    has_region = controller.has_region
    kj0, kj1 = me.device.K_joy
    K_theta = me.K_theta
    trig_s = sc.obstacle.trigger_s
    fin_s = sc.finish_s
    obs = sc.obstacle
    oy0 = obs.path_y - obs.start_below
    ospeed = obs.speed
    x0, y0 = sc.path.point(0.0)
    state = plant.initial_state(x0, y0)
    xh0, xh1 = x0, y0
    t_trig = math.inf
    ctrl_step: Any = controller.step  # a plant's controller: (u0, u1, ub0, ub1, act, beta, bdot, un0, un1)
    advance = plant.advance

    def control(k: int, phi0: float, phi1: float, theta: float, act_a: float) -> bool:
        """Step ``k`` on the plant (as :meth:`PilotStep._build`'s ``control``)."""
        nonlocal state, xh0, xh1, t_trig
        t = k * dt
        uh0 = kj0 * phi0
        uh1 = kj1 * phi1
        xa0, xa1 = state[0], state[1]
        uc0, uc1, s = follower(xa0, xa1)
        if t_trig == math.inf and s >= trig_s:
            t_trig = t
            me.t_trigger = t
        alpha = K_theta * theta
        u0, u1, ub0, ub1, act, beta, bdot, un0, un1 = ctrl_step(
            state, [xh0, xh1], [uh0, uh1], [uc0, uc1], alpha
        )
        L_t[k] = t
        L_xa0[k] = xa0
        L_xa1[k] = xa1
        L_xh0[k] = xh0
        L_xh1[k] = xh1
        L_uc0[k] = uc0
        L_uc1[k] = uc1
        L_uh0[k] = uh0
        L_uh1[k] = uh1
        L_ua0[k] = state[2]
        L_ua1[k] = state[3]
        L_ub0[k] = ub0
        L_ub1[k] = ub1
        L_al[k] = alpha
        L_be[k] = beta
        L_bd[k] = bdot
        L_act[k] = act
        L_p0[k] = phi0
        L_p1[k] = phi1
        L_a[k] = act_a
        L_th[k] = theta
        L_s[k] = s
        L_oy[k] = oy0 + ospeed * (t - t_trig) if t > t_trig else oy0
        L_pv0[k] = state[2]
        L_pv1[k] = state[3]
        L_pu0[k] = u0
        L_pu1[k] = u1
        L_pn0[k] = un0
        L_pn1[k] = un1
        me.n = k + 1
        if s >= fin_s:
            me.finished = True
            if k:
                L_ph0[k] = L_ph0[k - 1]
                L_ph1[k] = L_ph1[k - 1]
            return True
        state = advance(state, u0, u1, dt)
        if has_region:
            xh0 += dt * uh0
            xh1 += dt * uh1
        else:
            xh0, xh1 = state[0], state[1]
        return False

    return control


class SimulatedDevice:
    r"""The modelled joystick, gripper and hand with an operator on them: steps 4-5.

    What :func:`simulate` uses as its input device, and what drives the virtual SDL
    joystick of the bench's headless runs.

    Parameters
    ----------
    operator : SimulatedOperator or ScriptedOperator
    device : JoystickParams
    dt, dt_stick : float
        Control and stick steps (s); ``dt`` a whole multiple of ``dt_stick``.
    n_steps : int
        Log length (steps).
    rng : numpy.random.Generator
        The run's generator: the motor noise (axis 0, axis 1) is drawn first when a hand is
        on the stick, then the operator's own draws (in :meth:`start`).

    Attributes
    ----------
    stick : Joystick
    hand : Hand
    """

    def __init__(
        self,
        operator: Operator,
        device: JoystickParams,
        dt: float,
        dt_stick: float,
        n_steps: int,
        rng: np.random.Generator,
    ) -> None:
        self.operator = operator
        self.device = device
        self.dt = dt
        self.n_sub = round(dt / dt_stick)
        self.rng = rng
        N = int(n_steps)
        # --- noise, drawn before the loop in a fixed order
        # (drawn whenever a hand is on the stick, used only with side effects: switching the side
        # effects off leaves every other random input of the run unchanged)
        if operator.on_stick:
            lo, hi = operator.params.noise_band
            nz: tuple[list[float], list[float]] | None = (
                band_noise(rng, N * self.n_sub, dt_stick, lo, hi).tolist(),
                band_noise(rng, N * self.n_sub, dt_stick, lo, hi).tolist(),
            )
        else:
            nz = None
        self.stick = Joystick(device, dt_stick)
        self.stick.reset((0.0, 0.0), nz)
        self.hand = Hand(
            operator.params, device, dt, on_stick=operator.on_stick, side_effects=operator.side_effects
        )

    def start(self, ctx: OperatorContext) -> None:
        """Reset the operator (its draws from the run's generator) and settle the hand.

        Parameters
        ----------
        ctx : OperatorContext
            The run's context, its display logs those of the :class:`PilotStep`.
        """
        self.operator.reset(ctx, self.rng)
        grip0, a0 = self.operator.initial_grip
        self.hand.reset(grip0, a0)

    def advance(self, k: int, t: float, t_trigger: float, uc0: float, uc1: float) -> tuple[float, float]:
        r"""The operator acts, the hand and the stick advance one control step.

        Parameters
        ----------
        k : int
            Step index (logged up to ``k``).
        t : float
            Time (s).
        t_trigger : float
            Obstacle start (s), ``inf`` before.
        uc0, uc1 : float
            The F-AC's input at step ``k`` (m/s): the HSC target
            :math:`\phi_c = \mathrm{clip}(u_c / K_{joy})`.

        Returns
        -------
        (float, float)
            The arm's equilibrium angles :math:`\phi_h^*` of step ``k`` (rad).
        """
        ph0, ph1, th_cmd, a_task = self.operator.step(k, t, t_trigger)
        hand = self.hand
        hand.step(th_cmd, a_task)
        dev = self.device
        kj0, kj1 = dev.K_joy
        pm0, pm1 = dev.phi_max
        c0 = uc0 / kj0
        c1 = uc1 / kj1
        c0 = pm0 if c0 > pm0 else (-pm0 if c0 < -pm0 else c0)
        c1 = pm1 if c1 > pm1 else (-pm1 if c1 < -pm1 else c1)
        self.stick.step(
            self.n_sub, c0, c1, ph0, ph1, hand.K_a, hand.B_a, hand.J_a, hand.ct0, hand.ct1, hand.noise_sd
        )
        return ph0, ph1


def _check_steps(dt: float, dt_stick: float) -> tuple[float, float]:
    dt = as_float("dt", dt, positive=True)
    dts = as_float("dt_stick", dt_stick, positive=True)
    n_sub = round(dt / dts)
    if n_sub < 1 or abs(n_sub * dts - dt) > 1e-12:
        raise InvalidInputError("dt", dt, f"a whole multiple of dt_stick = {dts!r}")
    return dt, dts


def operator_context(step: PilotStep, v_max: float) -> OperatorContext:
    """The :class:`OperatorContext` whose display logs are ``step``'s.

    Parameters
    ----------
    step : PilotStep
    v_max : float
        The vehicle's top speed (m/s).
    """
    dev = step.device
    return OperatorContext(
        scenario=step.scenario,
        dt=step.dt,
        n_steps=step.n_steps,
        K_joy=dev.K_joy,
        phi_max=dev.phi_max,
        v_max=v_max,
        has_region=step.controller.has_region,
        x_a0=step.x_a0,
        x_a1=step.x_a1,
        x_h0=step.x_h0,
        x_h1=step.x_h1,
        beta=step.beta,
    )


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
    plant: Any = None,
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
    plant : Plant, optional
        A vehicle with dynamics and a ``controller`` for it (:class:`PilotStep`); default the
        paper's single integrator.

    Returns
    -------
    SimLog

    Raises
    ------
    InvalidInputError
        Bad steps (``dt`` not a multiple of ``dt_stick``); a plant with a single-integrator
        controller, or a plant's controller without its plant.
    NumericalRangeError
        A non-finite value appeared in the run (never expected; raised instead of
        returning NaN).
    """
    sc = scenario if scenario is not None else default_scenario()
    dev = joystick if joystick is not None else JoystickParams()
    dt, dts = _check_steps(dt, dt_stick)
    tm = sc.t_max if t_max is None else as_float("t_max", t_max, positive=True)
    N = math.floor(tm / dt) + 1
    follower = fac if fac is not None else LineOfSight(sc)
    follower.reset()
    rng = np.random.default_rng(seed)
    sim = SimulatedDevice(operator, dev, dt, dts, N, rng)
    step = PilotStep(controller, sc, dev, follower, dt, N, plant)
    sim.start(operator_context(step, sc.v_max))
    hand = sim.hand
    stick = sim.stick
    controller.reset(step.K_theta * hand.theta, dt)
    control = step.control
    advance = sim.advance
    L_uc0, L_uc1, L_ph0, L_ph1 = step.u_c0, step.u_c1, step.phi_h0, step.phi_h1
    for k in range(N):
        if control(k, stick.phi0, stick.phi1, hand.theta, hand.a):
            break
        L_ph0[k], L_ph1[k] = advance(k, k * dt, step.t_trigger, L_uc0[k], L_uc1[k])
    return step.to_log()


def replay(
    log: SimLog,
    controller: Controller,
    *,
    joystick: JoystickParams | None = None,
    fac: LineOfSight | None = None,
    plant: Any = None,
) -> SimLog:
    r"""Run the task again on a recorded run's inputs: the stick angles and the gripper angle.

    The inputs of step ``k`` are ``log.phi[k]``, ``log.theta[k]`` (with ``log.activation``
    and ``log.phi_h`` copied as recorded); everything else is recomputed by the same
    :class:`PilotStep` the recording used. For a log written by :func:`simulate` or by the
    bench with the same controller, device and scenario, every array comes out equal bit
    for bit.

    Parameters
    ----------
    log : SimLog
        The recording (its ``scenario`` and ``dt`` are used).
    controller : Proposed, SimpleHSC or Automation
        A fresh controller configured as the recording's (it is reset here from
        ``log.theta[0]``).
    joystick : JoystickParams, optional
        The device parameters of the recording (its ``K_joy`` and ``theta_max``); default
        ``JoystickParams()``.
    fac : LineOfSight, optional
        Default ``LineOfSight(log.scenario)``.
    plant : Plant, optional
        The recording's plant (:class:`PilotStep`); default the single integrator.

    Returns
    -------
    SimLog

    Raises
    ------
    InvalidInputError
        ``log`` is not a non-empty :class:`SimLog`.
    """
    if not isinstance(log, SimLog) or len(log) == 0:
        raise InvalidInputError("log", type(log).__name__, "a non-empty SimLog")
    dev = joystick if joystick is not None else JoystickParams()
    sc = log.scenario
    follower = fac if fac is not None else LineOfSight(sc)
    follower.reset()
    n = len(log)
    step = PilotStep(controller, sc, dev, follower, log.dt, n, plant)
    phi = log.phi.tolist()
    theta = log.theta.tolist()
    act = log.activation.tolist()
    ph = log.phi_h.tolist()
    controller.reset(step.K_theta * theta[0], log.dt)
    for k in range(n):
        done = step.control(k, phi[k][0], phi[k][1], theta[k], act[k])
        step.phi_h0[k], step.phi_h1[k] = ph[k][0], ph[k][1]
        if done:
            break
    return step.to_log(meta=dict(log.meta))

r"""The pilot experiment on a BlueROV2 Heavy: plant, F-AC, stick mapping, controllers, task.

The vehicle is :func:`hcbf_qp.vehicles.rov_2d` with :data:`~hcbf_qp.vehicles.BLUEROV2_HEAVY`'s
coefficients (von Benzon et al. 2022): per axis
:math:`M\dot v = \tau - X v - X_{|v|}|v|v`, :math:`\dot p = v`, thrust limits
:math:`|\tau_i| \le 113` N. Everything else is the single integrator's pilot experiment
(:mod:`hcbf_qp.sim`: path, operators, hand, stick, metrics, Table 1); what changes is below.

Plant (:class:`RovPlant`)
    State :math:`[p_x, p_y, v_x, v_y]`, the thrust held over each 2 ms control step (a
    zero-order hold, what a digital controller applies) and integrated by one classical RK4
    step per axis (the axes are decoupled at fixed heading). The fastest time scale is the
    quadratic drag's :math:`M/(2X_{|v|}|v|)`, about 0.06 s at the top sway speed: 30 steps, well
    inside RK4's stability region; its error against 64 sub-steps is about 1e-11 m per step at
    full thrust (``tests/test_sim_vehicle_rov.py``). (An exact solution exists per axis, a
    Riccati equation, but it changes form where :math:`v` changes sign; RK4 is as good at this
    step and simpler.)
Task (:func:`rov_scenario`)
    The same path, areas and obstacle with the *time scaled*: the ROV's top speed is 0.85 m/s in
    surge and 0.72 m/s in sway (:meth:`~hcbf_qp.vehicles.RovParameters.top_speed`), below the
    paper's 1.5 m/s cruise, so the F-AC's area speeds and the obstacle's speed are multiplied by
    :data:`TIME_SCALE` (1/3: 0.5, 0.5, 0.33 m/s; the obstacle rises at 1 m/s and reaches the
    path when a vehicle at B's cruise would be there, as on the single integrator), ``t_max`` is
    divided by it, and the top speed ``v_max`` is the speed full thrust holds in every direction
    (the sway axis', 0.72 m/s). At 0.5 m/s the drag takes 54 N of the 113 N in sway, leaving the
    rest for corrections. The operators are unchanged (their reaction times, lags and noise are
    human, not scaled); they aim at the scenario's speeds.
F-AC (:class:`VelocityLoop`)
    The line-of-sight velocity command :math:`u_c` (:class:`~hcbf_qp.sim.fac.LineOfSight`,
    unchanged) turned into thrust by a velocity loop with drag feed-forward,
    :math:`\tau_c = M(u_c - v)/T_v + X u_c + X_{|v|}|u_c|u_c` per axis (:math:`T_v` = 0.25 s),
    clipped to the thrust limits. Simple HSC and the automation use the same loop on
    :math:`u_h` and :math:`u_c`.
Joystick
    As on the single integrator: :math:`u_h = K_{joy}\phi` (m/s), the region's centre moves
    with it, :math:`x_h \mathrel{+}= \Delta t\,u_h`, and the HSC torque guides the stick to
    :math:`\mathrm{clip}(u_c/K_{joy})`. Under simple HSC :math:`u_h` is the ROV's velocity
    command.
Proposed (:class:`RovProposed`)
    The F-AC's thrust :math:`\tau_c` through a :class:`~hcbf_qp.shield.Shield` with the
    region's :class:`~hcbf_qp.hocbf.HighOrderBarrier` row and the thrust limits (backend
    ``casadi_daqp`` by default, ``infeasible="relax"``: a step the limits cannot satisfy is
    relaxed and counted, never silently). Two constructions (:data:`ROV_FORMULATIONS`):
    ``"circle"``, the zeroing form :math:`h = \beta^2 - \|x_h - p\|^2 - m` with poles
    :data:`POLES` and a sampled-data margin :math:`m` = :data:`MARGIN`; ``"circle_growth"``, the
    paper's eq. 6 with Definition 1 as the first order (``GROWTH`` of
    :mod:`hcbf_qp.examples.rov`). The row needs :math:`x_h, \dot x_h, \ddot x_h` and
    :math:`\beta, \dot\beta, \ddot\beta`:

    * :math:`\dot x_h = u_h` (exact: the centre moves with the held stick command) and
      :math:`\ddot x_h \approx (u_{h,k} - u_{h,k-1})/\Delta t`, the backward difference of the
      stick's command (what a real joystick gives; 0 at the first step);
    * the radius filter is second order so that :math:`\ddot\beta` exists and is bounded: the
      paper's first-order rate with the contraction limit,
      :math:`r = \max((\alpha - \beta)/\epsilon, -c)` (:func:`hcbf_qp.paper.limited_beta_rate`,
      the chosen rule, the speed it counts on :data:`CONTRACTION_SPEED` of ``v_max``), is the
      target of :math:`\ddot\beta = \mathrm{clip}((r - \dot\beta)/\epsilon_2, \pm a_{max})`
      (:math:`\epsilon_2 = \epsilon/4`: critically damped; :math:`a_{max}` =
      :data:`RADIUS_ACCEL`), held over the step, with :math:`r` kept within
      :math:`\pm\sqrt{a_{max} d}` of a bound :math:`d` away (:math:`\alpha_{max}` above,
      :data:`BETA_MIN` below: the radius brakes at half its deceleration limit before it, so it is
      never clamped there, which would be a jump of :math:`\dot\beta` the row never saw) and
      above :math:`-k_1(\beta^2 - m)/(4\beta)`: half the contraction the first auxiliary barrier
      :math:`\psi_1 = \dot h + k_1 h \ge 0` allows a vehicle at rest at the centre (a small
      region cannot shrink at the paper's rate: :math:`h`'s relative decay
      :math:`2|\dot\beta|/\beta` would exceed :math:`k_1` and leave the ROV a row its thrust
      cannot meet). :math:`\beta, \dot\beta` advance exactly and the row's :math:`\ddot\beta`
      is exact over the step. The radius never falls below
      :data:`BETA_MIN` (a squeezed gripper leaves the ROV a 0.1 m disc around the stick's
      point: a vehicle with mass cannot follow a moving point exactly, unlike
      :math:`\dot x_a = u_a`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from .. import paper
from .._validate import as_array, as_float, check_choice
from ..barrier import SymbolicBarrier
from ..errors import InvalidInputError
from ..hocbf import HighOrderBarrier
from ..region import circle
from ..shield import Shield
from ..vehicles import BLUEROV2_HEAVY, RovParameters, rov_2d
from .scenario import Scenario, default_scenario

__all__ = [
    "BETA_MIN",
    "CONTRACTION_SPEED",
    "MARGIN",
    "POLES",
    "RADIUS_ACCEL",
    "ROV_FORMULATIONS",
    "TIME_SCALE",
    "RovManual",
    "RovPlant",
    "RovProposed",
    "RovRegionLaw",
    "VelocityLoop",
    "make_rov_controller",
    "rov_scenario",
]

TIME_SCALE = 1.0 / 3.0
"""The ROV's task runs at this fraction of the single integrator's speeds (module docstring)."""
POLES = (2.0, 4.0)
""":math:`k_1, k_2` (1/s) of the zeroing construction."""
MARGIN = 0.002
"""m^2: the zeroing construction's allowance for the sampled-data gap (the held thrust, the
backward-difference :math:`\\ddot x_h`)."""
GROWTH = (0.1, 0.01, 3.0)
"""``(K, C, k2)`` of the growth construction (:data:`hcbf_qp.examples.rov.GROWTH`)."""
BETA_MIN = 0.1
"""Smallest radius (m) of the ROV's region."""
RADIUS_ACCEL = 2.0
r""":math:`a_{max}` (m/s^2): the radius filter's largest :math:`|\ddot\beta|`."""
CONTRACTION_SPEED = 0.5
"""The contraction limit counts on this fraction of ``v_max`` (the rest is left to brake and to
the F-AC's drag)."""
ROV_FORMULATIONS: tuple[str, ...] = ("circle", "circle_growth")
"""The region constructions on the ROV (module docstring)."""
T_V = 0.25  # s: the velocity loop's time constant


class RovPlant:
    r"""The planar ROV, integrated one control step at a time (module docstring).

    Parameters
    ----------
    params : RovParameters
        Default :data:`~hcbf_qp.vehicles.BLUEROV2_HEAVY`.

    Attributes
    ----------
    n : int
        4: :math:`[p_x, p_y, v_x, v_y]`.
    M, X, Xq, tau_max : (float, float)
        Mass with added mass (kg), linear (N s/m) and quadratic (N s^2/m^2) drag, thrust
        limit (N), per axis.
    v_max : float
        The speed full thrust holds in every direction (m/s): the smaller axis top speed.
    """

    n = 4

    def __init__(self, params: RovParameters = BLUEROV2_HEAVY) -> None:
        if not isinstance(params, RovParameters):
            raise InvalidInputError("params", type(params).__name__, "a hcbf_qp.vehicles.RovParameters")
        self.params = params
        self.M = (params.mass + params.added_mass[0], params.mass + params.added_mass[1])
        self.X = (float(params.linear_drag[0]), float(params.linear_drag[1]))
        self.Xq = (float(params.quadratic_drag[0]), float(params.quadratic_drag[1]))
        self.tau_max = (float(params.thrust_max[0]), float(params.thrust_max[1]))
        self.v_max = min(params.top_speed(0), params.top_speed(1))

    def initial_state(self, x0: float, y0: float) -> list[float]:
        """At rest at ``(x0, y0)``.

        Parameters
        ----------
        x0, y0 : float
            Position (m).
        """
        return [float(x0), float(y0), 0.0, 0.0]

    def advance(self, state: list[float], u0: float, u1: float, dt: float) -> list[float]:
        r"""One RK4 step of length ``dt`` with the thrust ``(u0, u1)`` (N) held.

        Parameters
        ----------
        state : list of float
            :math:`[p_x, p_y, v_x, v_y]`.
        u0, u1 : float
            Thrust (N).
        dt : float
            Step (s).
        """
        p0, v0 = _rk4_axis(state[0], state[2], u0, self.M[0], self.X[0], self.Xq[0], dt)
        p1, v1 = _rk4_axis(state[1], state[3], u1, self.M[1], self.X[1], self.Xq[1], dt)
        return [p0, p1, v0, v1]


def _rk4_axis(p: float, v: float, tau: float, M: float, b: float, c: float, h: float) -> tuple[float, float]:
    """RK4 on ``p' = v, M v' = tau - b v - c|v|v`` (``tau`` held)."""
    k1 = (tau - b * v - c * abs(v) * v) / M
    v2 = v + 0.5 * h * k1
    k2 = (tau - b * v2 - c * abs(v2) * v2) / M
    v3 = v + 0.5 * h * k2
    k3 = (tau - b * v3 - c * abs(v3) * v3) / M
    v4 = v + h * k3
    k4 = (tau - b * v4 - c * abs(v4) * v4) / M
    return p + h * (v + h * (k1 + k2 + k3) / 6.0), v + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0


class VelocityLoop:
    r"""A velocity command turned into thrust: P loop with drag feed-forward, within the limits.

    :math:`\tau_i = \mathrm{clip}(M_i(w_i - v_i)/T_v + X_i w_i + X_{|v|,i}|w_i|w_i,\ \pm\tau_{max,i})`.

    Parameters
    ----------
    plant : RovPlant
    time_constant : float
        :math:`T_v` (s), ``> 0``; default 0.25 s.
    """

    def __init__(self, plant: RovPlant, time_constant: float = T_V) -> None:
        self.plant = plant
        self.time_constant = as_float("time_constant", time_constant, positive=True)
        self._k = (plant.M[0] / self.time_constant, plant.M[1] / self.time_constant)

    def __call__(self, w0: float, w1: float, v0: float, v1: float) -> tuple[float, float]:
        """Thrust (N) for the velocity command ``(w0, w1)`` at velocity ``(v0, v1)`` (m/s)."""
        pl = self.plant
        t0 = self._k[0] * (w0 - v0) + pl.X[0] * w0 + pl.Xq[0] * abs(w0) * w0
        t1 = self._k[1] * (w1 - v1) + pl.X[1] * w1 + pl.Xq[1] * abs(w1) * w1
        m0, m1 = pl.tau_max
        t0 = m0 if t0 > m0 else (-m0 if t0 < -m0 else t0)
        t1 = m1 if t1 > m1 else (-m1 if t1 < -m1 else t1)
        return t0, t1


def rov_scenario(
    params: RovParameters = BLUEROV2_HEAVY,
    *,
    origin: tuple[float, float] = (0.0, 0.0),
    time_scale: float = TIME_SCALE,
) -> Scenario:
    """The pilot task for the ROV: the designed task with its speeds scaled (module docstring).

    Parameters
    ----------
    params : RovParameters
        The vehicle (its top speed becomes ``v_max``).
    origin : (float, float)
        Start of the path (m).
    time_scale : float
        In (0, 1]: the area speeds and the obstacle's speed are multiplied by it, ``t_max``
        divided by it.
    """
    s = as_float("time_scale", time_scale, positive=True)
    if s > 1.0:
        raise InvalidInputError("time_scale", time_scale, "a factor in (0, 1]")
    base = default_scenario(1.5 * s, 1.5 * s, 1.0 * s, t_max=150.0 / s, origin=origin)
    v_max = RovPlant(params).v_max
    return replace(base, obstacle=replace(base.obstacle, speed=base.obstacle.speed * s), v_max=v_max)


class RovRegionLaw:
    r"""The region's high-order row on the ROV, in a shield with the thrust limits.

    Parameters
    ----------
    formulation : {"circle", "circle_growth"}
        The construction (module docstring).
    backend : str
        The shield's QP backend (default ``"casadi_daqp"``; ``"auto"``: the fastest installed).
    params : RovParameters
    alpha_max : float
        Largest radius (m); default 1 m, as the single integrator's.

    Attributes
    ----------
    shield : Shield
    barrier : HighOrderBarrier
    times : list of float
        Every step's solve time (s), since :meth:`reset`.
    statuses : dict of str to int
        Steps per shield status, since :meth:`reset`.
    """

    def __init__(
        self,
        formulation: str = "circle",
        backend: str = "casadi_daqp",
        params: RovParameters = BLUEROV2_HEAVY,
        *,
        alpha_max: float = 1.0,
    ) -> None:
        self.formulation = check_choice("formulation", formulation, ROV_FORMULATIONS)
        self.alpha_max = as_float("alpha_max", alpha_max, positive=True)
        rov = rov_2d(params)
        if formulation == "circle":
            h = SymbolicBarrier(
                lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x[:2]) - MARGIN,
                rov,
                {"x_h": 2, "alpha": 1},
                name="region",
            )
            self.barrier = HighOrderBarrier(h, list(POLES), order=2)
        else:
            K, C, k2 = GROWTH
            hb = circle(rov, position=(0, 1), name="region").as_barrier()
            self.barrier = HighOrderBarrier(hb, k2, growth=(K, C), order=2, name="region")
        self.shield = Shield(
            self.barrier, input_limits=params.input_limits(), backend=backend, infeasible="relax",
            name=f"rov_{formulation}",
        )
        self.backend = self.shield.backend_name
        self.times: list[float] = []
        self.statuses: dict[str, int] = {}

    def reset(self, dt: float) -> None:
        """Start a run: forget the times and statuses.

        Parameters
        ----------
        dt : float
            Control step (s); unused.
        """
        self.times = []
        self.statuses = {}

    def __call__(
        self, state: list[float], tau_c: list[float], params: dict[str, Any], rates: dict[str, Any]
    ) -> tuple[float, float, bool]:
        """The thrust correction ``(tb0, tb1, active)`` (N) for the nominal thrust ``tau_c``."""
        t0 = time.perf_counter()
        sol = self.shield.step(state, tau_c, params, rates)
        self.times.append(time.perf_counter() - t0)
        st = sol.status.value
        self.statuses[st] = self.statuses.get(st, 0) + 1
        ub = sol.u_b
        return float(ub[0]), float(ub[1]), bool(sol.active_rows)

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        r""":math:`\|x_a - x_h\| - \alpha` (m; ``<= 0`` inside), shape (N,).

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Radii (m).
        """
        xa = as_array("x_a", x_a, (None, 2))
        xh = as_array("x_h", x_h, (xa.shape[0], 2))
        al = as_array("alpha", alpha, (xa.shape[0],))
        return np.hypot(xa[:, 0] - xh[:, 0], xa[:, 1] - xh[:, 1]) - al


class RovProposed:
    r"""The proposed method on the ROV: the F-AC's thrust through the region's high-order shield.

    Parameters
    ----------
    region_law : RovRegionLaw, optional
        Default ``RovRegionLaw()`` (the zeroing construction).
    plant : RovPlant, optional
        Default ``RovPlant()``.
    eps : float
        Radius filter time constant :math:`\epsilon` (s), ``> 0``.
    rate_limit : {"derived", "as_printed"}
        The contraction-limit rule.
    allow_growth : bool
        As :func:`hcbf_qp.paper.limited_beta_rate`.

    Attributes
    ----------
    law : RovRegionLaw
        What the metrics ask for the region (``excursion``).
    """

    name = "proposed"
    has_region = True

    def __init__(
        self,
        region_law: RovRegionLaw | None = None,
        *,
        plant: RovPlant | None = None,
        eps: float = 0.1,
        rate_limit: str = "derived",
        allow_growth: bool = False,
    ) -> None:
        self.law = region_law if region_law is not None else RovRegionLaw()
        self.plant = plant if plant is not None else RovPlant()
        self.loop = VelocityLoop(self.plant)
        self.eps = as_float("eps", eps, positive=True)
        self.rate_limit = check_choice("rate_limit", rate_limit, paper.CONTRACTION_RULES)
        self.allow_growth = bool(allow_growth)
        self.alpha_max = self.law.alpha_max
        self.v_lim = CONTRACTION_SPEED * self.plant.v_max
        self.beta = self.beta_dot = 0.0
        self._dt = 0.0
        self._uh_prev: tuple[float, float] | None = None

    def reset(self, alpha0: float, dt: float) -> None:
        r"""Start a run: :math:`\beta = \max(\alpha_0, \beta_{min})`, :math:`\dot\beta = 0`.

        Parameters
        ----------
        alpha0 : float
            Initial radius (m).
        dt : float
            Control step (s).
        """
        self.beta = min(max(float(alpha0), BETA_MIN), self.alpha_max)
        self.beta_dot = 0.0
        self._dt = float(dt)
        self._uh_prev = None
        self.law.reset(self._dt)

    def step(
        self, state: list[float], x_h: list[float], u_h: list[float], u_c: list[float], alpha: float
    ) -> tuple[float, float, float, float, bool, float, float, float, float]:
        r"""One step: ``(tau0, tau1, tb0, tb1, active, beta, beta_dot, tc0, tc1)``, then advance beta.

        Parameters
        ----------
        state : list of float
            The ROV's :math:`[p_x, p_y, v_x, v_y]`.
        x_h : list of float
            Region centre (m).
        u_h : list of float
            :math:`\dot x_h = K_{joy}\phi` (m/s).
        u_c : list of float
            The F-AC's velocity command (m/s).
        alpha : float
            The gripper's radius (m).
        """
        dt = self._dt
        beta, bd = self.beta, self.beta_dot
        prev = self._uh_prev
        if prev is None:
            ah0 = ah1 = 0.0
        else:
            ah0 = (u_h[0] - prev[0]) / dt
            ah1 = (u_h[1] - prev[1]) / dt
        self._uh_prev = (u_h[0], u_h[1])
        target = paper.limited_beta_rate(
            max(alpha, BETA_MIN), beta, self.eps, state[:2], x_h, u_h, v_max=self.v_lim,
            rule=self.rate_limit, allow_growth=self.allow_growth,
        )
        # brake before the radius's bounds: a clamp there would be a jump of beta_dot the row never saw
        am = self.alpha_max
        up = math.sqrt(RADIUS_ACCEL * max(am - beta, 0.0))
        down = -math.sqrt(RADIUS_ACCEL * max(beta - BETA_MIN, 0.0))
        # and no faster than the first auxiliary barrier allows a vehicle resting at the centre:
        # psi_1 = 2 beta beta_dot + k1 (beta^2 - m) >= 0, at half of it
        floor = -0.25 * POLES[0] * max(beta * beta - MARGIN, 0.0) / beta
        if down < floor:
            down = floor
        target = up if target > up else (down if target < down else target)
        bdd = (target - bd) / (0.25 * self.eps)
        bdd = RADIUS_ACCEL if bdd > RADIUS_ACCEL else (-RADIUS_ACCEL if bdd < -RADIUS_ACCEL else bdd)
        tc0, tc1 = self.loop(u_c[0], u_c[1], state[2], state[3])
        params = {"x_h": x_h, "x_h_dot": u_h, "alpha": beta, "alpha_dot": bd}
        rates = {"x_h_dot": [ah0, ah1], "alpha_dot": bdd}
        tb0, tb1, active = self.law(state, [tc0, tc1], params, rates)
        nb = beta + dt * bd + 0.5 * dt * dt * bdd
        nbd = bd + dt * bdd
        if nb > am:
            nb, nbd = am, min(nbd, 0.0)
        elif nb < BETA_MIN:
            nb, nbd = BETA_MIN, max(nbd, 0.0)
        self.beta, self.beta_dot = nb, nbd
        return tc0 + tb0, tc1 + tb1, tb0, tb1, active, beta, bd, tc0, tc1


class RovManual:
    r"""The ROV without a region: simple HSC (follows :math:`u_h`) or the automation (:math:`u_c`).

    Parameters
    ----------
    follows : {"u_h", "u_c"}
        ``"u_h"``: simple HSC (the guided stick's velocity command); ``"u_c"``: the automation.
    plant : RovPlant, optional
        Default ``RovPlant()``.
    """

    has_region = False

    def __init__(self, follows: str = "u_h", *, plant: RovPlant | None = None) -> None:
        self.follows = check_choice("follows", follows, ("u_h", "u_c"))
        self.name = "simple_hsc" if follows == "u_h" else "automation"
        self.plant = plant if plant is not None else RovPlant()
        self.loop = VelocityLoop(self.plant)

    def reset(self, alpha0: float, dt: float) -> None:
        """Start a run (stateless).

        Parameters
        ----------
        alpha0 : float
            Initial radius (m); unused.
        dt : float
            Control step (s); unused.
        """

    def step(
        self, state: list[float], x_h: list[float], u_h: list[float], u_c: list[float], alpha: float
    ) -> tuple[float, float, float, float, bool, float, float, float, float]:
        """``(tau0, tau1, 0, 0, False, alpha, 0, tau0, tau1)``: the velocity loop on the followed input.

        Parameters
        ----------
        state : list of float
            The ROV's state.
        x_h : list of float
            Unused (no region).
        u_h, u_c : list of float
            The stick's and the F-AC's velocity commands (m/s).
        alpha : float
            Passed through as ``beta``.
        """
        w = u_h if self.follows == "u_h" else u_c
        t0, t1 = self.loop(w[0], w[1], state[2], state[3])
        return t0, t1, 0.0, 0.0, False, alpha, 0.0, t0, t1


def make_rov_controller(
    name: str,
    *,
    formulation: str = "circle",
    backend: str = "casadi_daqp",
    rate_limit: str = "derived",
    eps: float = 0.1,
    params: RovParameters = BLUEROV2_HEAVY,
) -> RovProposed | RovManual:
    """A controller on the ROV by name (``"proposed"``, ``"simple_hsc"``, ``"automation"``).

    Parameters
    ----------
    name : {"proposed", "simple_hsc", "automation"}
    formulation : {"circle", "circle_growth"}
        The proposed method's construction.
    backend : str
        Its shield's backend.
    rate_limit : {"derived", "as_printed"}
        Its contraction-limit rule.
    eps : float
        Its radius filter time constant (s).
    params : RovParameters
        The vehicle.
    """
    check_choice("name", name, ("proposed", "simple_hsc", "automation"))
    plant = RovPlant(params)
    if name == "proposed":
        law = RovRegionLaw(formulation, backend, params)
        return RovProposed(law, plant=plant, eps=eps, rate_limit=rate_limit)
    return RovManual("u_h" if name == "simple_hsc" else "u_c", plant=plant)



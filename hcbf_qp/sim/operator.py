r"""The operators: a simulated pilot (perception, intent, neuromuscular lag) and scripted inputs.

Simulated operator, per control step
------------------------------------
The operator sees the display :math:`\tau_v` late: the vehicle :math:`\tilde x_a`, and
under the proposed method the region's centre :math:`\tilde x_h` and radius
:math:`\tilde\beta`. With :math:`\tilde s` the perceived progress, :math:`V` the
automation's speed there, :math:`f` the operator's speed fraction (``speed_frac_A`` or
``speed_frac_C`` under simple HSC; ``speed_frac_region`` = 1 under the proposed method,
where the vehicle keeps the automation's pace) and :math:`w(t)` a slow lateral aim error
(``aim_wander_sd``, first-order noise at 0.2 Hz) along the path normal :math:`n`:

.. math::

    V_{des} = f\,V,\qquad p = \text{path}(\tilde s + T_p V_{des}) + w(t)\,n,\qquad
    v_h = V_{des}\,\frac{p - \tilde x_a}{\|p - \tilde x_a\|}

(pure pursuit, OPERATOR_MODEL.md). Under the proposed method the operator also keeps
the region on the vehicle (``centre_tolerance`` :math:`\rho`, ``region_keeping_gain``
:math:`k_r`, see :mod:`hcbf_qp.sim.operator_params`):

.. math::

    d = \tilde x_a - \tilde x_h,\qquad
    v_h \mathrel{+}= k_r\,\max(0,\ \|d\| - \rho\tilde\beta)\,\frac{d}{\|d\|}.

Then :math:`|v_h| \le v_{max}`, :math:`\phi_{cmd} = \mathrm{clip}(v_h / K_{joy},
\pm\phi_{max}) + r(t)` per axis (remnant :math:`r`: first-order noise, corner 1 Hz), and
the neuromuscular lag :math:`T_N\dot\phi_h^* = \phi_{cmd} - \phi_h^*` gives the arm's
equilibrium angle :math:`\phi_h^*`.

Gripper and grip by area: A, and B until the obstacle, ``open_A`` with ``a_task_A``; C
``open_C`` with ``a_task_C`` and the slower ``speed_frac_C``. In B, ``reaction_time``
after the obstacle starts, the operator grips hard (``a_task_B``), commands a stop
(:math:`v_h = 0`) and, under the proposed method, squeezes the gripper fully
(``squeeze``: manual control); under simple HSC the gripper sets nothing and stays where
it is. Once the obstacle has cleared (seen :math:`\tau_v` late) plus
``hold_after_clear``, they release over ``release_time`` (gripper and activation ramp
back to A's values) and resume the pursuit.

Scripted operator
-----------------
Deterministic profiles for tests: the arm's equilibrium angles :math:`\phi_h^*(t)`
(or a released stick), the gripper command and the task activation as functions of
time, no remnant, and by default no cross-talk or motor noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .noise import first_order_noise
from .operator_params import OperatorParams
from .scenario import Scenario

__all__ = ["OperatorContext", "ScriptedOperator", "SimulatedOperator"]


@dataclass
class OperatorContext:
    """What the loop gives an operator at the start of a run.

    Attributes
    ----------
    scenario : Scenario
    dt : float
        Control step (s).
    n_steps : int
        Length of the logs (steps).
    K_joy, phi_max : tuple of float
        Stick gains ((m/s)/rad) and tilt limits (rad) per axis.
    v_max : float
        Vehicle top speed (m/s).
    has_region : bool
        Whether the controller has an operator-defined region (the proposed method).
    x_a0, x_a1, x_h0, x_h1, beta : list of float
        The loop's logs, filled up to the current step: the display the operator sees.
    """

    scenario: Scenario
    dt: float
    n_steps: int
    K_joy: tuple[float, float]
    phi_max: tuple[float, float]
    v_max: float
    has_region: bool
    x_a0: list[float]
    x_a1: list[float]
    x_h0: list[float]
    x_h1: list[float]
    beta: list[float]


class SimulatedOperator:
    """The simulated pilot of the module docstring.

    Parameters
    ----------
    params : OperatorParams
    side_effects : bool
        Cross-talk and motor noise of the grip (default on).
    """

    on_stick = True
    _ctx: OperatorContext  # set by reset()

    def __init__(self, params: OperatorParams, *, side_effects: bool = True) -> None:
        self.params = params
        self.side_effects = bool(side_effects)

    @property
    def initial_grip(self) -> tuple[float, float]:
        """Gripper opening (fraction) and task activation at the start (Area A)."""
        return (self.params.open_A, self.params.a_task_A)

    def reset(self, ctx: OperatorContext, rng: np.random.Generator) -> None:
        """Start a run: draw the remnant (axis 0, axis 1), then the aim wander, from ``rng``.

        Parameters
        ----------
        ctx : OperatorContext
            The run's context (scenario, step, log length, stick gains, the display logs);
            kept for :meth:`step`.
        rng : numpy.random.Generator
            The run's generator; the remnant is drawn only when ``remnant_deg > 0`` and
            the wander only when ``aim_wander_sd > 0``.
        """
        op = self.params
        self._ctx = ctx
        sd = math.radians(op.remnant_deg)
        n = ctx.n_steps
        if sd > 0.0:
            self._rem0 = first_order_noise(rng, n, ctx.dt, sd, op.remnant_cutoff).tolist()
            self._rem1 = first_order_noise(rng, n, ctx.dt, sd, op.remnant_cutoff).tolist()
        else:
            self._rem0 = self._rem1 = [0.0] * n
        if op.aim_wander_sd > 0.0:
            self._wander = first_order_noise(rng, n, ctx.dt, op.aim_wander_sd, op.aim_wander_cutoff).tolist()
        else:
            self._wander = [0.0] * n
        self._delay = max(0, round(op.tau_v / ctx.dt))
        self._hint = 0
        self._ph0 = self._ph1 = 0.0
        sc = ctx.scenario
        self._ends = sc.area_ends
        self._speeds = sc.area_speeds
        self._clear = sc.obstacle.clear_time(sc.vehicle_radius)

    def step(self, k: int, t: float, t_trigger: float) -> tuple[float, float, float, float]:
        """One control step: ``(phi_h0*, phi_h1*, gripper command, a_task)``.

        Parameters
        ----------
        k : int
            Step index; the logs hold steps ``0..k``.
        t : float
            Time (s).
        t_trigger : float
            Time the obstacle started (s); ``inf`` before.
        """
        ctx = self._ctx
        op = self.params
        kd = k - self._delay
        if kd < 0:
            kd = 0
        xa0 = ctx.x_a0[kd]
        xa1 = ctx.x_a1[kd]
        path = ctx.scenario.path
        s, seg, _ = path._nearest(xa0, xa1, self._hint)
        self._hint = seg
        ends = self._ends
        area = 0
        while area < len(ends) - 1 and s >= ends[area]:
            area += 1
        if area == 2:
            theta = op.open_C
            a_task = op.a_task_C
            frac = op.speed_frac_C
        else:
            theta = op.open_A
            a_task = op.a_task_A
            frac = op.speed_frac_A
        if ctx.has_region:
            frac = op.speed_frac_region
        pursue = True
        if t_trigger < math.inf:
            t_sq = t_trigger + op.reaction_time
            t_rel = max(t_trigger + self._clear + op.tau_v, t_sq) + op.hold_after_clear
            # the squeeze sets alpha: only where there is a region (simple HSC: same grip, no alpha)
            sq = op.squeeze if ctx.has_region else theta
            if t_sq <= t < t_rel:
                theta = sq
                a_task = op.a_task_B
                pursue = False
            elif t_rel <= t < t_rel + op.release_time:
                f = (t - t_rel) / op.release_time
                theta = sq + f * (theta - sq)
                a_task = op.a_task_B + f * (a_task - op.a_task_B)
        v0 = v1 = 0.0
        if pursue:
            V = frac * self._speeds[area]
            px, py, tx, ty, _ = path._point(s + op.T_p * V, seg)
            w = self._wander[k]
            px -= w * ty
            py += w * tx
            dx = px - xa0
            dy = py - xa1
            n = math.sqrt(dx * dx + dy * dy)
            if n > 1e-9:
                v0 = V * dx / n
                v1 = V * dy / n
            if ctx.has_region and op.region_keeping_gain > 0.0:
                d0 = xa0 - ctx.x_h0[kd]
                d1 = xa1 - ctx.x_h1[kd]
                nd = math.sqrt(d0 * d0 + d1 * d1)
                excess = nd - op.centre_tolerance * ctx.beta[kd]
                if excess > 0.0 and nd > 0.0:
                    g = op.region_keeping_gain * excess / nd
                    v0 += g * d0
                    v1 += g * d1
            sp = math.sqrt(v0 * v0 + v1 * v1)
            if sp > ctx.v_max:
                v0 *= ctx.v_max / sp
                v1 *= ctx.v_max / sp
        kj0, kj1 = ctx.K_joy
        pm0, pm1 = ctx.phi_max
        c0 = v0 / kj0
        c1 = v1 / kj1
        c0 = pm0 if c0 > pm0 else (-pm0 if c0 < -pm0 else c0)
        c1 = pm1 if c1 > pm1 else (-pm1 if c1 < -pm1 else c1)
        c0 += self._rem0[k]
        c1 += self._rem1[k]
        g = ctx.dt / op.T_N
        self._ph0 += g * (c0 - self._ph0)
        self._ph1 += g * (c1 - self._ph1)
        return self._ph0, self._ph1, theta, a_task


def _one(_: float) -> float:
    return 1.0


def _zero(_: float) -> float:
    return 0.0


class ScriptedOperator:
    """Deterministic input profiles (tests, demonstrations).

    Parameters
    ----------
    phi_h : callable or None
        ``phi_h(t) -> (phi0, phi1)``: the arm's equilibrium angles (rad) at time ``t`` (s),
        held with the arm impedance of ``params``; ``None`` (default) releases the stick.
    gripper : callable
        ``gripper(t) -> fraction`` of the full opening (1 open, 0 closed, < 0 squeezed past
        the closed stop); default fully open.
    a_task : callable
        ``a_task(t) -> activation`` in [0, 1]; default 0.
    params : OperatorParams, optional
        Arm, gripper and grip parameters (default: the nominal operator).
    side_effects : bool
        Cross-talk and motor noise (default off).
    """

    def __init__(
        self,
        phi_h: Callable[[float], tuple[float, float]] | None = None,
        gripper: Callable[[float], float] = _one,
        a_task: Callable[[float], float] = _zero,
        *,
        params: OperatorParams | None = None,
        side_effects: bool = False,
    ) -> None:
        self.phi_h = phi_h
        self.gripper = gripper
        self.a_task = a_task
        self.params = params if params is not None else OperatorParams()
        self.side_effects = bool(side_effects)
        self.on_stick = phi_h is not None

    @property
    def initial_grip(self) -> tuple[float, float]:
        """Gripper opening and task activation at ``t = 0``."""
        return (float(self.gripper(0.0)), float(self.a_task(0.0)))

    def reset(self, ctx: OperatorContext, rng: np.random.Generator) -> None:
        """Start a run (draws nothing).

        Parameters
        ----------
        ctx : OperatorContext
            The run's context (kept, unused by the profiles).
        rng : numpy.random.Generator
            The run's generator (unused: a scripted operator draws nothing).
        """
        self._ctx = ctx

    def step(self, k: int, t: float, t_trigger: float) -> tuple[float, float, float, float]:
        """``(phi_h0*, phi_h1*, gripper command, a_task)`` at time ``t``.

        Parameters
        ----------
        k : int
            Step index (unused: the profiles are functions of time).
        t : float
            Time (s).
        t_trigger : float
            Time the obstacle started (s), ``inf`` before (unused).

        Returns
        -------
        (float, float, float, float)
            The arm's equilibrium angles (rad; 0 for a released stick), the gripper command
            (fraction of full opening) and the task activation.
        """
        if self.phi_h is None:
            p0 = p1 = 0.0
        else:
            p0, p1 = self.phi_h(t)
        return float(p0), float(p1), float(self.gripper(t)), float(self.a_task(t))

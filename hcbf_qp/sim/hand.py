r"""The operator's hand: gripper, grip force, co-contraction, arm impedance, squeeze side effects.

Per control step (``dt``), from the gripper command :math:`\theta_{cmd}` (a fraction of
the full opening :math:`\theta_{max}`) and the task's grip activation :math:`a_{task}`:

.. math::

    T_\theta\dot\theta = \theta_{cmd}\theta_{max} - \theta,\quad 0 \le \theta \le \theta_{max},
    \qquad \alpha = K_\theta\theta,\ K_\theta = \alpha_{max} / \theta_{max},

.. math::

    F_g = F_{hold} + \min\bigl(k_g(\theta_{max} - \theta),\ \tau_{g,max}\bigr) / r_g,
    \qquad k_g = \tau_{g,max} / \theta_{max},

(the gripper's motor resists closing with up to its 0.7 N m, reached fully closed),

.. math::

    a^* = \mathrm{clip}\bigl(a_{task} + (F_g - F_{hold}) / F_{g,max},\ 0,\ 1\bigr),\qquad
    \dot a = (a^* - a) / T_a,\ T_a = T_{a,rise} \text{ if } a^* > a \text{ else } T_{a,fall},

.. math::

    K_a = K_{rel} + (K_{tight} - K_{rel})\,a,\qquad B_a = 2\zeta\sqrt{K_a(J_s + J_a)},

.. math::

    \tau_{ct} = r_{off}(k_1 F_g + k_2\dot F_g)\,\hat d,\qquad
    \operatorname{sd}(\tau_n) = \sigma_0(1 + k_{sdn}\,a).

Deviation from OPERATOR_MODEL.md, which writes :math:`a^* = \mathrm{clip}(F_g / F_{g,max}
+ a_{task})`: the holding force :math:`F_{hold}` is left out of the activation, because
the light grip it describes is already :math:`a_{task}`. Counting it would put the
relaxed arm at :math:`a \ge 0.25 + a_{task}` and leave the automation about 0.25 of the
stick in Area A instead of the model's "about 0.4". With this form and the default
:math:`K_L = 2` the automation's share :math:`K_L / (K_L + K_a)` is 0.37 in A and 0.20
squeezing in B. :math:`F_{hold}` still drives the cross-talk.
"""

from __future__ import annotations

import math

from .joystick import JoystickParams
from .operator_params import OperatorParams

__all__ = ["Hand"]


class Hand:
    r"""State of the operator's hand on the joystick and gripper.

    Parameters
    ----------
    op : OperatorParams
    device : JoystickParams
        For :math:`J_s`, :math:`\theta_{max}` and :math:`\tau_{g,max}`.
    dt : float
        Control step (s).
    on_stick : bool
        ``False``: the stick is released (no arm impedance, inertia, cross-talk or motor
        noise); the gripper still works.
    side_effects : bool
        ``False`` switches off the cross-talk and the motor noise (scripted runs).

    Attributes
    ----------
    theta, a, F_g : float
        Gripper angle (rad), co-contraction (0-1), grip force (N).
    K_a, B_a, J_a : float
        Arm stiffness, damping, inertia seen by the stick (0 when released).
    ct0, ct1 : float
        Cross-talk torque per axis (N m).
    noise_sd : float
        Motor noise scale (N m).
    """

    __slots__ = (
        "B_a",
        "F_g",
        "J_a",
        "K_a",
        "_d0",
        "_d1",
        "_dev",
        "_dt",
        "_kg",
        "_op",
        "_side",
        "a",
        "ct0",
        "ct1",
        "noise_sd",
        "on_stick",
        "theta",
    )

    def __init__(
        self,
        op: OperatorParams,
        device: JoystickParams,
        dt: float,
        *,
        on_stick: bool = True,
        side_effects: bool = True,
    ) -> None:
        self._op = op
        self._dev = device
        self._dt = dt
        self._kg = device.tau_g_max / device.theta_max
        self._d0, self._d1 = op.crosstalk_direction
        self.on_stick = bool(on_stick)
        self._side = bool(side_effects) and self.on_stick
        self.reset(1.0, 0.0)

    def reset(self, theta_frac: float, a_task: float) -> None:
        """Settle the hand at a gripper opening (fraction) and task activation (steady state)."""
        dev = self._dev
        self.theta = min(max(theta_frac, 0.0), 1.0) * dev.theta_max
        self.F_g = self._grip_force(self.theta)
        self.a = self._a_star(a_task, self.F_g)
        self._impedance()
        self.ct0 = self.ct1 = 0.0
        if self._side:
            f = self._op.r_off * self._op.k1 * self.F_g
            self.ct0, self.ct1 = f * self._d0, f * self._d1
        self.noise_sd = self._op.sigma_0 * (1.0 + self._op.k_sdn * self.a) if self._side else 0.0

    def _grip_force(self, theta: float) -> float:
        dev = self._dev
        tg = self._kg * (dev.theta_max - theta)
        if tg > dev.tau_g_max:
            tg = dev.tau_g_max
        return self._op.F_hold + tg / self._op.r_g

    def _a_star(self, a_task: float, F_g: float) -> float:
        op = self._op
        v = a_task + (F_g - op.F_hold) / op.F_gmax
        return 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)

    def _impedance(self) -> None:
        op = self._op
        if not self.on_stick:
            self.K_a = self.B_a = self.J_a = 0.0
            return
        K = op.K_rel + (op.K_tight - op.K_rel) * self.a
        self.K_a = K
        self.J_a = op.J_a
        self.B_a = 2.0 * op.zeta * math.sqrt(K * (self._dev.J_s + op.J_a))

    def step(self, theta_cmd: float, a_task: float) -> None:
        """Advance one control step with gripper command ``theta_cmd`` (fraction of full opening)."""
        op = self._op
        dt = self._dt
        tmax = self._dev.theta_max
        th = self.theta + dt * (theta_cmd * tmax - self.theta) / op.T_theta
        th = 0.0 if th < 0.0 else (tmax if th > tmax else th)
        self.theta = th
        Fg = self._grip_force(th)
        dF = (Fg - self.F_g) / dt
        self.F_g = Fg
        a_star = self._a_star(a_task, Fg)
        a = self.a
        a += dt * (a_star - a) / (op.T_a_rise if a_star > a else op.T_a_fall)
        self.a = a
        self._impedance()
        if self._side:
            f = op.r_off * (op.k1 * Fg + op.k2 * dF)
            self.ct0 = f * self._d0
            self.ct1 = f * self._d1
            self.noise_sd = op.sigma_0 * (1.0 + op.k_sdn * a)

r"""Vehicles beyond the single integrator, as :class:`~hcbf_qp.dynamics.ControlAffine` systems.

Planar underwater vehicle (:func:`rov_2d`)
------------------------------------------
A small ROV in the horizontal plane with its heading held by an inner loop (so body and world
axes coincide; the BlueROV2 Heavy's four vectored horizontal thrusters make surge and sway
independently actuated). State :math:`[x, y, u, v]` (m, m/s), input the thrust
:math:`\tau = [\tau_x, \tau_y]` (N). Per axis (Fossen's decoupled model, no currents, no
Coriolis at fixed heading),

.. math::

    (m + X_{\dot u})\,\dot u = -X_u u - X_{u|u|}\,|u|\,u + \tau_x,\qquad
    (m + Y_{\dot v})\,\dot v = -Y_v v - Y_{v|v|}\,|v|\,v + \tau_y .

A position barrier has relative degree 2 on it: use :class:`hcbf_qp.hocbf.HighOrderBarrier`.

Coefficients (:data:`BLUEROV2_HEAVY`): von Benzon, Sørensen, Uth, Jouffroy, Liniger & Pedersen,
"An Open-Source Benchmark Simulator: Control of a BlueROV2 Underwater Robot", *J. Mar. Sci.
Eng.* 10(12):1898, 2022, Table of hydrodynamic parameters (BlueROV2 Heavy):
:math:`m = 13.5` kg, :math:`X_{\dot u} = 6.36` kg, :math:`Y_{\dot v} = 7.12` kg,
:math:`X_u = 13.7` N s/m, :math:`Y_v = 0` N s/m, :math:`X_{u|u|} = 141` N s²/m²,
:math:`Y_{v|v|} = 217` N s²/m². Thrust limit: four T200 thrusters at 45° to the axes; taking
about 40 N per thruster (the T200's reverse thrust at 16 V, about 4.1 kgf, Blue Robotics'
datasheet: the smaller of forward and reverse, so the limit holds in both directions) gives
:math:`4 \cdot 40 \cos 45° \approx 113` N per axis (``thrust_max``; an approximation of the
allocation, stated as such).

Adaptive cruise control (:func:`acc_car`)
-----------------------------------------
Ames, Grizzle & Tabuada, "Control barrier function based quadratic programs with application to
adaptive cruise control", CDC 2014, Table 1, as in the CBF-CLF-Helper demo
(github.com/HybridRobotics/CBF-CLF-Helper, ``demos/run_cbf_clf_simulation_acc.m``): state
:math:`[p, v, z]` (position, speed, gap to the lead car), input the wheel force :math:`u` (N),

.. math::

    \dot p = v,\quad \dot v = -F_r(v)/m + u/m,\quad \dot z = v_0 - v,\qquad
    F_r = f_0 + f_1 v + f_2 v^2 .
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ._validate import as_float
from .dynamics import ControlAffine, _sx_state

__all__ = ["ACC_PARAMETERS", "BLUEROV2_HEAVY", "AccParameters", "RovParameters", "acc_car", "rov_2d"]


@dataclass(frozen=True)
class RovParameters:
    r"""Planar ROV coefficients (SI units; see the module docstring for the source).

    Attributes
    ----------
    mass : float
        Rigid-body mass, kg.
    added_mass : (float, float)
        :math:`X_{\dot u}, Y_{\dot v}`, kg (as positive numbers).
    linear_drag : (float, float)
        :math:`X_u, Y_v`, N s/m.
    quadratic_drag : (float, float)
        :math:`X_{u|u|}, Y_{v|v|}`, N s²/m².
    thrust_max : (float, float)
        Per-axis thrust limit, N.
    name : str
        For messages.
    """

    mass: float
    added_mass: tuple[float, float]
    linear_drag: tuple[float, float]
    quadratic_drag: tuple[float, float]
    thrust_max: tuple[float, float]
    name: str = "rov"

    def input_limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``(lower, upper)`` thrust limits for :class:`~hcbf_qp.shield.Shield` (N)."""
        return ((-self.thrust_max[0], -self.thrust_max[1]), self.thrust_max)

    def top_speed(self, axis: int = 0) -> float:
        r"""The steady speed at full thrust on ``axis`` (m/s).

        The positive root of :math:`X_u v + X_{u|u|} v^2 = \tau_{max}`.

        Parameters
        ----------
        axis : int
            0 (surge, x) or 1 (sway, y).
        """
        a, b, t = self.quadratic_drag[axis], self.linear_drag[axis], self.thrust_max[axis]
        return float((-b + (b * b + 4 * a * t) ** 0.5) / (2 * a))


BLUEROV2_HEAVY = RovParameters(
    mass=13.5,
    added_mass=(6.36, 7.12),
    linear_drag=(13.7, 0.0),
    quadratic_drag=(141.0, 217.0),
    thrust_max=(113.0, 113.0),
    name="bluerov2_heavy",
)
"""BlueROV2 Heavy (von Benzon et al. 2022; thrust limit approximated, see the module docstring)."""


def rov_2d(params: RovParameters = BLUEROV2_HEAVY) -> ControlAffine:
    r"""The planar ROV of the module docstring: state :math:`[x, y, u, v]`, input thrust (N).

    Parameters
    ----------
    params : RovParameters
        Coefficients; default :data:`BLUEROV2_HEAVY`.

    Returns
    -------
    ControlAffine
    """
    if not isinstance(params, RovParameters):
        from .errors import ShapeError

        raise ShapeError("params", params, "a hcbf_qp.vehicles.RovParameters")
    m = as_float("params.mass", params.mass, positive=True)
    Mx = m + as_float("params.added_mass[0]", params.added_mass[0], nonnegative=True)
    My = m + as_float("params.added_mass[1]", params.added_mass[1], nonnegative=True)
    Xu = as_float("params.linear_drag[0]", params.linear_drag[0], nonnegative=True)
    Yv = as_float("params.linear_drag[1]", params.linear_drag[1], nonnegative=True)
    Xuu = as_float("params.quadratic_drag[0]", params.quadratic_drag[0], nonnegative=True)
    Yvv = as_float("params.quadratic_drag[1]", params.quadratic_drag[1], nonnegative=True)
    x = _sx_state(4)
    u, v = x[2], x[3]
    f = ca.vertcat(u, v, (-Xu * u - Xuu * ca.fabs(u) * u) / Mx, (-Yv * v - Yvv * ca.fabs(v) * v) / My)
    g = ca.vertcat(ca.SX.zeros(2, 2), ca.diag(ca.vertcat(1.0 / Mx, 1.0 / My)))
    return ControlAffine(x, f, g, name=params.name)


@dataclass(frozen=True)
class AccParameters:
    r"""Adaptive cruise control (Ames et al. 2014, Table 1; CBF-CLF-Helper's demo values).

    Attributes
    ----------
    m : float
        Mass, kg.
    g : float
        Gravity, m/s^2.
    f0, f1, f2 : float
        Rolling resistance :math:`F_r = f_0 + f_1 v + f_2 v^2` (N, N s/m, N s²/m²).
    v0 : float
        Lead car speed, m/s.
    vd : float
        Desired speed, m/s.
    T_h : float
        Time headway, s.
    ca, cd : float
        Acceleration and deceleration limits as fractions of g (input bounds
        :math:`-c_d m g \le u \le c_a m g`).
    """

    m: float = 1650.0
    g: float = 9.81
    f0: float = 0.1
    f1: float = 5.0
    f2: float = 0.25
    v0: float = 13.89
    vd: float = 24.0
    T_h: float = 1.8
    ca: float = 0.3
    cd: float = 0.3

    def input_limits(self) -> tuple[float, float]:
        """``(-cd m g, ca m g)`` (N)."""
        return (-self.cd * self.m * self.g, self.ca * self.m * self.g)


ACC_PARAMETERS = AccParameters()
"""The CBF-CLF-Helper values (v0 = 13.89 m/s, i.e. 50 km/h; the helper's demo rounds it to 14)."""


def acc_car(params: AccParameters = ACC_PARAMETERS) -> ControlAffine:
    r"""The ACC car of the module docstring: state :math:`[p, v, z]`, input wheel force (N).

    Parameters
    ----------
    params : AccParameters
        Default :data:`ACC_PARAMETERS`.

    Returns
    -------
    ControlAffine
    """
    x = _sx_state(3)
    v = x[1]
    Fr = params.f0 + params.f1 * v + params.f2 * v * v
    f = ca.vertcat(v, -Fr / params.m, params.v0 - v)
    g = ca.vertcat(0.0, 1.0 / params.m, 0.0)
    return ControlAffine(x, f, g, name="acc_car")

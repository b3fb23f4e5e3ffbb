r"""The force-feedback joystick with haptic shared control (HSC), per stick axis.

Axis 0 is left/right (it moves the vehicle along x, lateral on the display), axis 1 is
fore/aft (y, vertical on the display). Each axis, integrated at ``dt_stick`` (1 ms):

.. math::

    (J_s + J_a)\ddot\phi = w\,\tau_{hsc} + K_a(\phi_h^* - \phi) - (B_a + b_s)\dot\phi
                           - \tau_c\,\mathrm{sgn}(\dot\phi) + \tau_{ct} + \tau_n,
    \qquad |\phi| \le \phi_{max}\ \text{(hard stops)},

.. math::

    \tau_{hsc} = \mathrm{sat}_{\tau_{max}}\bigl(K_L(\phi_c - \phi) - B_L\dot\phi\bigr),
    \qquad \phi_c = \mathrm{clip}(u_c / K_{joy}, \pm\phi_{max}),

the guidance torque rendered by the motors at ``1 / render_period`` (100 Hz) from the
stick state sampled ``render_latency`` (10 ms) earlier, held between updates. The arm
terms (:math:`J_a, K_a, B_a, \phi_h^*`) and the squeeze torques (:math:`\tau_{ct},
\tau_n`) come from :mod:`hcbf_qp.sim.hand` and :mod:`hcbf_qp.sim.operator`.
:math:`K_{joy} = v_{max} / \phi_{max}` per axis maps full tilt to the vehicle's top speed
(about 4.58 and 5.73 (m/s)/rad). For a static arm and no friction the stick settles at

.. math:: \phi_\infty = \frac{K_L\phi_c + K_a\phi_h^*}{K_L + K_a}

(inside the torque limit): a stiffer arm takes authority from the automation.

Integration: semi-implicit Euler; Coulomb friction that cannot reverse the motion within
a step and holds a stuck stick while the other torques stay below :math:`\tau_c`
(Karnopp); an inelastic hard stop (the position is clamped and the velocity into the
stop zeroed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .._validate import as_float
from ..errors import OutOfRangeError

__all__ = ["JOYSTICK_RANGES", "Joystick", "JoystickParams"]


@dataclass(frozen=True)
class JoystickParams:
    """Parameters of the joystick, its HSC rendering and the gripper hardware.

    Defaults and ranges are OPERATOR_MODEL.md's literature values unless noted; the
    same device serves every simulated operator, so a cohort keeps these at their
    defaults (the ranges, in :data:`JOYSTICK_RANGES`, are for sensitivity studies).

    Attributes
    ----------
    J_s : float
        Stick inertia about its pivot (kg m^2); 2e-3 [1e-3, 5e-3].
    b_s : float
        Stick viscous friction (N m s/rad); 0.02 [0.01, 0.05].
    tau_c : float
        Stick Coulomb friction (N m); 0.02 [0, 0.05].
    tau_max : float
        HSC torque limit (N m); 0.5 [0.3, 0.8] (SideWinder FF2 motors at 6.0 V).
    K_L : float
        HSC guidance stiffness, the level of haptic authority (N m/rad); 2.0 [0.5, 3].
        OPERATOR_MODEL.md's nominal is 1.5; 2.0 is within its range and gives the
        automation about 0.37 of the stick with a relaxed grip and 0.2 with a tight
        one (its "about 0.4 to 0.15", see :mod:`hcbf_qp.sim.hand`).
    B_L : float
        HSC virtual damping (N m s/rad); 0.03.
    phi_max_lr_deg, phi_max_fa_deg : float
        Tilt limits left/right and fore/aft (deg); the paper's 25 and 20.
    render_period : float
        HSC torque update period (s); 0.01 (about 100 Hz, USB force-feedback rate).
    render_latency : float
        Delay from sampling the stick to applying the torque (s); 0.01. Rounded to a
        whole number of render periods.
    loha : float
        Multiplier ``w`` of the guidance torque (1: the paper's fixed HSC; 0: HSC off).
    v_max : float
        Vehicle top speed reached at full tilt (m/s); the paper's 2 m/s.
    theta_max : float
        Gripper opening when fully open (rad); 1.0 (not given by the paper: only
        ``theta / theta_max`` matters, because ``K_theta = alpha_max / theta_max``).
    tau_g_max : float
        Gripper motor torque limit (N m); the paper's 0.7 (Dynamixel AX-12A).
    """

    J_s: float = 2e-3
    b_s: float = 0.02
    tau_c: float = 0.02
    tau_max: float = 0.5
    K_L: float = 2.0
    B_L: float = 0.03
    phi_max_lr_deg: float = 25.0
    phi_max_fa_deg: float = 20.0
    render_period: float = 0.01
    render_latency: float = 0.01
    loha: float = 1.0
    v_max: float = 2.0
    theta_max: float = 1.0
    tau_g_max: float = 0.7

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("tau_c", "render_latency", "loha", "B_L", "b_s"):
                as_float(f.name, v, nonnegative=True)
            else:
                as_float(f.name, v, positive=True)
        for name in ("phi_max_lr_deg", "phi_max_fa_deg"):
            if getattr(self, name) >= 90.0:
                raise OutOfRangeError(name, getattr(self, name), "a tilt limit < 90 deg")

    @property
    def phi_max(self) -> tuple[float, float]:
        """Tilt limits (rad), (left/right, fore/aft)."""
        return (math.radians(self.phi_max_lr_deg), math.radians(self.phi_max_fa_deg))

    @property
    def K_joy(self) -> tuple[float, float]:
        """Stick gain ``v_max / phi_max`` per axis ((m/s)/rad), eq. 14."""
        a, b = self.phi_max
        return (self.v_max / a, self.v_max / b)


JOYSTICK_RANGES: dict[str, tuple[float, float]] = {
    "J_s": (1e-3, 5e-3),
    "b_s": (0.01, 0.05),
    "tau_c": (0.0, 0.05),
    "tau_max": (0.3, 0.8),
    "K_L": (0.5, 3.0),
}
"""Literature ranges of the device parameters (OPERATOR_MODEL.md), for sensitivity studies."""


class Joystick:
    """State and dynamics of the two stick axes with the HSC motors.

    Parameters
    ----------
    params : JoystickParams
    dt_stick : float
        Integration step of the stick (s); 1e-3 (the stick's arm-loaded natural
        frequency is about 3-8 Hz, so 1 ms is over 20 steps per period).

    Notes
    -----
    :meth:`step` advances ``n_sub`` sub-steps (one control step) and is the hot path:
    Python floats only. The noise torques are read from per-sub-step sequences set by
    :meth:`reset`.
    """

    __slots__ = (
        "_fifo",
        "_n_lat",
        "_noise0",
        "_noise1",
        "_render_every",
        "_sub",
        "_tau0",
        "_tau1",
        "dt",
        "p",
        "phi0",
        "phi1",
        "phid0",
        "phid1",
    )

    def __init__(self, params: JoystickParams, dt_stick: float = 1e-3) -> None:
        self.p = params
        self.dt = as_float("dt_stick", dt_stick, positive=True)
        self._render_every = max(1, round(params.render_period / self.dt))
        self._n_lat = round(params.render_latency / params.render_period)
        self.reset()

    def reset(
        self, phi: tuple[float, float] = (0.0, 0.0), noise: tuple[list[float], list[float]] | None = None
    ) -> None:
        """Put the stick at rest at ``phi`` (rad) and set the unit noise sequences (one per axis).

        Parameters
        ----------
        phi : (float, float)
            Initial angles (rad), (left/right, fore/aft); default upright. Not clipped to the
            tilt limits.
        noise : (list of float, list of float), optional
            Unit motor-noise sequences of axes 0 and 1, one value per stick sub-step from
            now on (scaled by ``noise_sd`` in :meth:`step`; zero once exhausted). Default
            none: no motor noise.
        """
        self.phi0, self.phi1 = float(phi[0]), float(phi[1])
        self.phid0 = self.phid1 = 0.0
        self._sub = 0
        self._tau0 = self._tau1 = 0.0
        self._fifo: list[tuple[float, float]] = []
        self._noise0, self._noise1 = noise if noise is not None else ([], [])

    def step(
        self,
        n_sub: int,
        phic0: float,
        phic1: float,
        phih0: float,
        phih1: float,
        K_a: float,
        B_a: float,
        J_a: float,
        ext0: float,
        ext1: float,
        noise_sd: float,
    ) -> tuple[float, float]:
        r"""Advance ``n_sub`` sub-steps; return the stick angles ``(phi0, phi1)`` (rad).

        Parameters
        ----------
        n_sub : int
            Sub-steps of ``dt_stick``.
        phic0, phic1 : float
            HSC targets :math:`\phi_c` (rad), already clipped to the tilt limits.
        phih0, phih1 : float
            The arm's equilibrium angles :math:`\phi_h^*` (rad).
        K_a, B_a, J_a : float
            Arm stiffness (N m/rad), damping (N m s/rad), inertia (kg m^2); zeros for a
            released stick.
        ext0, ext1 : float
            Cross-talk torques :math:`\tau_{ct}` (N m), constant over the call.
        noise_sd : float
            Scale of the motor noise :math:`\tau_n` (N m) multiplying the unit sequences.
        """
        p = self.p
        dt = self.dt
        J = p.J_s + J_a
        inv = dt / J
        B = B_a + p.b_s
        tc = p.tau_c
        KL = p.K_L
        BL = p.B_L
        tmax = p.tau_max
        w = p.loha
        pm0, pm1 = p.phi_max
        x0, x1, v0, v1 = self.phi0, self.phi1, self.phid0, self.phid1
        t0, t1 = self._tau0, self._tau1
        sub = self._sub
        ns0, ns1 = self._noise0, self._noise1
        nn = len(ns0)
        for _ in range(n_sub):
            if sub % self._render_every == 0:  # the motors' update: sample now, apply after the latency
                a0 = KL * (phic0 - x0) - BL * v0
                a1 = KL * (phic1 - x1) - BL * v1
                a0 = tmax if a0 > tmax else (-tmax if a0 < -tmax else a0)
                a1 = tmax if a1 > tmax else (-tmax if a1 < -tmax else a1)
                if self._n_lat == 0:
                    t0, t1 = a0, a1
                else:
                    self._fifo.append((a0, a1))
                    if len(self._fifo) > self._n_lat:
                        t0, t1 = self._fifo.pop(0)
            if sub < nn:
                n0 = noise_sd * ns0[sub]
                n1 = noise_sd * ns1[sub]
            else:
                n0 = n1 = 0.0
            F0 = w * t0 + K_a * (phih0 - x0) - B * v0 + ext0 + n0
            F1 = w * t1 + K_a * (phih1 - x1) - B * v1 + ext1 + n1
            v0 = _friction_step(v0, F0, tc, inv)
            v1 = _friction_step(v1, F1, tc, inv)
            x0 += dt * v0
            x1 += dt * v1
            if x0 > pm0:
                x0 = pm0
                v0 = 0.0 if v0 > 0.0 else v0
            elif x0 < -pm0:
                x0 = -pm0
                v0 = 0.0 if v0 < 0.0 else v0
            if x1 > pm1:
                x1 = pm1
                v1 = 0.0 if v1 > 0.0 else v1
            elif x1 < -pm1:
                x1 = -pm1
                v1 = 0.0 if v1 < 0.0 else v1
            sub += 1
        self.phi0, self.phi1, self.phid0, self.phid1 = x0, x1, v0, v1
        self._tau0, self._tau1 = t0, t1
        self._sub = sub
        return x0, x1

    @property
    def torque(self) -> tuple[float, float]:
        """The HSC torque being applied now (N m), per axis, before the ``loha`` multiplier."""
        return (self._tau0, self._tau1)


def _friction_step(v: float, F: float, tc: float, inv: float) -> float:
    """Velocity after one step with Coulomb friction ``tc`` (``inv = dt / J``)."""
    if v > 0.0:
        vn = v + inv * (F - tc)
        return vn if vn > 0.0 else 0.0
    if v < 0.0:
        vn = v + inv * (F + tc)
        return vn if vn < 0.0 else 0.0
    if F > tc:
        return inv * (F - tc)
    if F < -tc:
        return inv * (F + tc)
    return 0.0

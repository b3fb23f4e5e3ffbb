r"""The HSC guidance torque on the bench: computed as the model does, rendered as the device can.

Every ``render_period`` (10 ms: every 5th control step at 2 ms) the bench computes the
simple-HSC guidance torque of :mod:`hcbf_qp.sim.joystick` from the stick it has just read,

.. math::

    \tau = \mathrm{sat}_{\tau_{max}}\bigl(K_L(\phi_c - \phi) - B_L\hat{\dot\phi}\bigr),\qquad
    \phi_c = \mathrm{clip}(u_c / K_{joy}, \pm\phi_{max}),

with :math:`\hat{\dot\phi}` the stick's rate over the last render period (a backward
difference of the read angles), times the level of haptic authority ``loha``. The device's
own motors and USB add their latency (the model's 10 ms ``render_latency`` stands for it).
What the device gets, by class:

* **force-feedback joystick** (an SDL haptic device with ``SDL_HAPTIC_CONSTANT``: the
  SideWinder FF2, Logitech Force 3D, most force-feedback wheels and sticks):
  :class:`ConstantForce`, one ``SDL_HAPTIC_CONSTANT`` effect in a Cartesian direction, updated
  at 100 Hz with ``SDL_HapticUpdateEffect``: the torque's direction and size (up to the
  mapping's ``force_full_scale``);
* **game pad that only rumbles** (Xbox, PlayStation): :class:`Rumble`,
  ``SDL_JoystickRumble`` at :math:`|\tau|/\tau_{max}`: the guidance's size, not its direction;
* **anything else** (a plain joystick, keyboard, mouse, an SDL virtual joystick: SDL gives
  virtual joysticks no haptic device): nothing is rendered (:class:`NoHaptics`).

Whatever the class, :class:`Recorder` keeps every torque asked of the device (the trial file
stores it; the tests read it).
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from ..sim.joystick import JoystickParams
from .devices import Mapping, sdl

__all__ = ["ConstantForce", "HSCTorque", "NoHaptics", "Recorder", "Rumble", "open_haptics"]


class HSCTorque:
    """The guidance torque of the module docstring, sampled every ``render_period``.

    Parameters
    ----------
    device : JoystickParams
    dt : float
        Control step (s).
    """

    def __init__(self, device: JoystickParams, dt: float) -> None:
        self.p = device
        self.every = max(1, round(device.render_period / dt))
        self.dt_r = self.every * dt
        self._last: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the last sample (start of a trial)."""
        self._last = None

    def due(self, k: int) -> bool:
        """A render update is due at control step ``k``.

        Parameters
        ----------
        k : int
            Control step.
        """
        return k % self.every == 0

    def __call__(self, phi0: float, phi1: float, uc0: float, uc1: float) -> tuple[float, float]:
        """Torque (N m) per axis from the stick angles (rad) and the F-AC input (m/s); updates the rate."""
        p = self.p
        kj0, kj1 = p.K_joy
        pm0, pm1 = p.phi_max
        c0 = uc0 / kj0
        c1 = uc1 / kj1
        c0 = pm0 if c0 > pm0 else (-pm0 if c0 < -pm0 else c0)
        c1 = pm1 if c1 > pm1 else (-pm1 if c1 < -pm1 else c1)
        if self._last is None:
            v0 = v1 = 0.0
        else:
            v0 = (phi0 - self._last[0]) / self.dt_r
            v1 = (phi1 - self._last[1]) / self.dt_r
        self._last = (phi0, phi1)
        tm = p.tau_max
        a0 = p.K_L * (c0 - phi0) - p.B_L * v0
        a1 = p.K_L * (c1 - phi1) - p.B_L * v1
        a0 = tm if a0 > tm else (-tm if a0 < -tm else a0)
        a1 = tm if a1 > tm else (-tm if a1 < -tm else a1)
        return p.loha * a0, p.loha * a1


class NoHaptics:
    """Renders nothing (plain joysticks, keyboard, mouse, virtual joysticks)."""

    kind = "none"

    def render(self, tau0: float, tau1: float) -> None:
        """Ignore the torque.

        Parameters
        ----------
        tau0, tau1 : float
            Torque (N m), unused.
        """

    def stop(self) -> None:
        """Nothing to stop."""


class ConstantForce:
    """One SDL constant-force effect, its direction and level updated per call.

    Parameters
    ----------
    haptic : SDL_Haptic pointer
        From ``SDL_HapticOpenFromJoystick``, supporting ``SDL_HAPTIC_CONSTANT``.
    mapping : Mapping
        Force signs and full scale.
    """

    kind = "constant_force"

    def __init__(self, haptic: Any, mapping: Mapping) -> None:
        s = sdl()
        self._s = s
        self.h = haptic
        self.m = mapping
        eff = s.SDL_HapticEffect()
        eff.type = s.SDL_HAPTIC_CONSTANT
        c = eff.constant
        c.type = s.SDL_HAPTIC_CONSTANT
        c.direction.type = s.SDL_HAPTIC_CARTESIAN
        c.length = s.SDL_HAPTIC_INFINITY
        c.level = 0
        self.eff = eff
        self.id = s.SDL_HapticNewEffect(haptic, ctypes.byref(eff))
        if self.id < 0:
            from .trial import BenchError

            raise BenchError(f"SDL_HapticNewEffect failed: {s.SDL_GetError().decode(errors='replace')}")
        s.SDL_HapticRunEffect(haptic, self.id, 1)

    def render(self, tau0: float, tau1: float) -> None:
        """Set the effect to the torque ``(tau0, tau1)`` (N m).

        SDL's Cartesian direction is where the force comes *from* (x to the right, y toward
        the user), so a torque pushing the stick right and forward comes from the left and
        from the user: ``dir = (-tau0, +tau1)`` before the mapping's signs.

        Parameters
        ----------
        tau0, tau1 : float
            Torque (N m), left/right and fore/aft.
        """
        m = self.m
        x = -m.force_sign_x * tau0
        y = m.force_sign_y * tau1
        mag = math.hypot(x, y)
        c = self.eff.constant
        lvl = min(1.0, mag / m.force_full_scale)
        c.level = round(32767 * lvl)
        if mag > 0.0:
            c.direction.dir[0] = round(10000 * x / mag)
            c.direction.dir[1] = round(10000 * y / mag)
        self._s.SDL_HapticUpdateEffect(self.h, self.id, ctypes.byref(self.eff))

    def stop(self) -> None:
        """Stop the effect and close the device."""
        self._s.SDL_HapticStopAll(self.h)
        self._s.SDL_HapticClose(self.h)


class Rumble:
    """Rumble at the guidance torque's size (no direction): for game pads.

    Parameters
    ----------
    joystick : SDL_Joystick pointer
    tau_max : float
        Torque (N m) of full rumble.
    """

    kind = "rumble"

    def __init__(self, joystick: Any, tau_max: float) -> None:
        self._s = sdl()
        self.j = joystick
        self.tau_max = float(tau_max)

    def render(self, tau0: float, tau1: float) -> None:
        """Rumble both motors at ``|tau| / tau_max`` for 50 ms (renewed every update).

        Parameters
        ----------
        tau0, tau1 : float
            Torque (N m).
        """
        f = min(1.0, math.hypot(tau0, tau1) / self.tau_max)
        v = round(0xFFFF * f)
        self._s.SDL_JoystickRumble(self.j, v, v, 50)

    def stop(self) -> None:
        """Stop rumbling."""
        self._s.SDL_JoystickRumble(self.j, 0, 0, 0)


class Recorder:
    """Keeps every torque asked of the device, then passes it on.

    Parameters
    ----------
    inner : NoHaptics, ConstantForce or Rumble
        The device's rendering.
    """

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.kind = inner.kind
        self.t: list[float] = []
        self.k: list[int] = []
        self.tau: list[tuple[float, float]] = []

    def render_at(self, k: int, t: float, tau0: float, tau1: float) -> None:
        """Record and render one update.

        Parameters
        ----------
        k : int
            Control step.
        t : float
            Task time (s).
        tau0, tau1 : float
            Torque (N m).
        """
        self.k.append(k)
        self.t.append(t)
        self.tau.append((tau0, tau1))
        self.inner.render(tau0, tau1)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, tau)``: times (H,) and torques (H, 2)."""
        return np.array(self.t, dtype=float), np.array(self.tau, dtype=float).reshape(-1, 2)

    def stop(self) -> None:
        """Stop the device's rendering."""
        self.inner.stop()


def open_haptics(input_device: Any, mapping: Mapping, device: JoystickParams) -> Recorder:
    """The best rendering the input device supports, inside a :class:`Recorder`.

    Parameters
    ----------
    input_device : JoystickInput or KeyboardMouseInput
    mapping : Mapping
    device : JoystickParams
        ``tau_max`` for the rumble scale.
    """
    joy = getattr(input_device, "joy", None)
    if joy is None:
        return Recorder(NoHaptics())
    s = sdl()
    if s.SDL_JoystickIsHaptic(joy) == 1:
        h = s.SDL_HapticOpenFromJoystick(joy)
        if h and s.SDL_HapticQuery(h) & s.SDL_HAPTIC_CONSTANT:
            return Recorder(ConstantForce(h, mapping))
        if h:
            s.SDL_HapticClose(h)
    if s.SDL_JoystickHasRumble(joy):
        return Recorder(Rumble(joy, device.tau_max))
    return Recorder(NoHaptics())

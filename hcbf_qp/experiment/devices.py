r"""Input devices of the bench: SDL joysticks and game controllers, keyboard and mouse, a virtual joystick.

Every device gives, once per control step, the stick angles :math:`\phi` (rad, left/right and
fore/aft, within the tilt limits of :class:`~hcbf_qp.sim.joystick.JoystickParams`) and the
gripper angle :math:`\theta \in [0, \theta_{max}]` (rad); the control step then applies the
paper's eq. 14, :math:`u_h = K_{joy}\phi`, :math:`\alpha = K_\theta\theta`.

* :class:`JoystickInput`: any SDL joystick or game controller, through a :class:`Mapping`
  (a JSON file): which axis is the stick's x and y, which axis is the gripper (an analog
  trigger, a throttle or a second stick axis) and its calibrated raw range, which buttons
  continue and abort. A raw axis value :math:`r \in [-32768, 32767]` becomes
  :math:`\phi = \phi_{max}\,\mathrm{dz}(\pm r / 32767)` (``invert`` flips the sign, ``deadzone``
  zeroes a small band and rescales the rest), the gripper
  :math:`\theta = \theta_{max}\,\mathrm{clip}((r - r_{closed})/(r_{open} - r_{closed}), 0, 1)`.
* :class:`KeyboardMouseInput`: the fallback. Arrow keys (or WASD) tilt the stick to
  ``keyboard_tilt`` of full tilt, or, with ``mouse=True``, the mouse's offset from the window's
  centre is the stick; space (or the left mouse button) squeezes the gripper, closing it at
  ``1 / squeeze_time`` of its range per second, released it opens at the same rate.
* :class:`VirtualJoystick`: an SDL virtual joystick (``SDL_JoystickAttachVirtual``) whose axes
  are set from the modelled device (:class:`~hcbf_qp.sim.loop.SimulatedDevice`: the simulated
  or scripted operator, their hand and the HSC-guided stick); the bench reads it back through
  :class:`JoystickInput` like a real one (quantised to SDL's 16-bit axes). Headless tests and
  demonstrations use it.

SDL is imported from PySDL2 (``pip install "hcbf-qp[bench]"``; the SDL library itself comes
from the ``pysdl2-dll`` wheel).
"""

from __future__ import annotations

import ctypes
import json
import os
import warnings
from collections.abc import Mapping as _MappingABC
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError
from ..sim.joystick import JoystickParams
from .trial import BenchError, DeviceLostError

__all__ = [
    "AXIS_MAX",
    "AxisMap",
    "GripperMap",
    "JoystickInput",
    "KeyboardMouseInput",
    "Mapping",
    "MappingFileError",
    "VirtualJoystick",
    "init_sdl",
    "list_devices",
    "load_mapping",
    "sdl",
]

AXIS_MAX = 32767
"""Full scale of an SDL axis."""

_CONTROLLER_AXES = ("leftx", "lefty", "rightx", "righty", "triggerleft", "triggerright")


def sdl() -> Any:
    """The ``sdl2`` module (PySDL2), or a :class:`BenchError` saying how to install it."""
    try:
        with warnings.catch_warnings():  # "Using SDL2 binaries from pysdl2-dll": the intended set-up
            warnings.simplefilter("ignore", UserWarning)
            import sdl2
            import sdl2.sdlgfx
            import sdl2.sdlttf
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise BenchError(
            f'the bench needs PySDL2 and the SDL library: pip install "hcbf-qp[bench]" (import failed: {exc})'
        ) from exc
    return sdl2


class MappingFileError(InvalidInputError):
    """A mapping file that cannot be used: names the entry, its value and what was expected."""


@dataclass(frozen=True)
class AxisMap:
    """One stick axis.

    Attributes
    ----------
    axis : int or str
        Joystick axis index (``SDL_JoystickGetAxis``), or a game-controller axis name
        (``leftx``, ``lefty``, ``rightx``, ``righty``, ``triggerleft``, ``triggerright``).
    invert : bool
        Flip the sign (SDL's y axes are positive pulled back: fore/aft usually needs it).
    deadzone : float
        Fraction of full scale read as zero, in [0, 0.5).
    """

    axis: int | str
    invert: bool = False
    deadzone: float = 0.0


@dataclass(frozen=True)
class GripperMap:
    """The gripper: an axis and its calibrated raw range.

    Attributes
    ----------
    axis : int or str
        As :attr:`AxisMap.axis`.
    closed, open : int
        Raw axis values with the gripper squeezed shut and fully open (calibrated with
        ``hcbf-qp experiment calibrate``); ``closed`` may be above ``open``.
    """

    axis: int | str
    closed: int = -AXIS_MAX
    open: int = AXIS_MAX


@dataclass(frozen=True)
class Mapping:
    """What each control of the device does (a mapping file, JSON).

    Attributes
    ----------
    stick_x, stick_y : AxisMap
        Left/right (vehicle x) and fore/aft (vehicle y, pushed forward is up).
    gripper : GripperMap
    continue_button, abort_button : int
        Joystick button indices: continue from the pause screen; abort the trial.
    game_controller : bool
        Open the device as an SDL game controller (named axes); needed for string axes.
    force_sign_x, force_sign_y : int
        +1 or -1: the direction of the device's constant force per axis (check once per
        device: ``docs/bench.md``, "The mapping file").
    force_full_scale : float
        Torque (N m) the device renders at full effect level (the SideWinder FF2: about 0.5).
    """

    stick_x: AxisMap = field(default_factory=lambda: AxisMap(0))
    stick_y: AxisMap = field(default_factory=lambda: AxisMap(1, invert=True))
    gripper: GripperMap = field(default_factory=lambda: GripperMap(2))
    continue_button: int = 0
    abort_button: int = 1
    game_controller: bool = False
    force_sign_x: int = 1
    force_sign_y: int = 1
    force_full_scale: float = 0.5

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the mapping file's layout)."""
        return asdict(self)


_TOP_KEYS = {f for f in Mapping.__dataclass_fields__}


def _check_axis(where: str, v: Any, game_controller: bool) -> int | str:
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise MappingFileError(where, v, "an axis index (int >= 0) or a game-controller axis name")
    if isinstance(v, int):
        if v < 0:
            raise MappingFileError(where, v, "an axis index >= 0")
        return v
    if v not in _CONTROLLER_AXES:
        raise MappingFileError(where, v, f"one of {_CONTROLLER_AXES}")
    if not game_controller:
        raise MappingFileError(where, v, "an axis index", 'named axes need "game_controller": true')
    return v


def _sub(where: str, doc: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(doc, _MappingABC):
        raise MappingFileError(where, doc, "an object")
    extra = set(doc) - allowed
    if extra:
        raise MappingFileError(where, sorted(extra), f"only the keys {sorted(allowed)}")
    return dict(doc)


def mapping_from_dict(doc: Any, *, source: str = "mapping") -> Mapping:
    """Validate a mapping document (the parsed JSON of a mapping file).

    Parameters
    ----------
    doc : dict
        Keys of :class:`Mapping`; omitted keys take the defaults.
    source : str
        Name used in error messages (the file).

    Raises
    ------
    MappingFileError
        Unknown keys, wrong types, a gripper range of zero width, a bad sign or scale.
    """
    d = _sub(source, doc, _TOP_KEYS)
    gc = d.get("game_controller", False)
    if not isinstance(gc, bool):
        raise MappingFileError(f"{source}: game_controller", gc, "true or false")
    axes: dict[str, AxisMap] = {}
    for name, default in (("stick_x", AxisMap(0)), ("stick_y", AxisMap(1, invert=True))):
        if name not in d:
            axes[name] = default
            continue
        a = _sub(f"{source}: {name}", d[name], {"axis", "invert", "deadzone"})
        if "axis" not in a:
            raise MappingFileError(f"{source}: {name}", a, 'an object with an "axis"')
        inv = a.get("invert", default.invert)
        if not isinstance(inv, bool):
            raise MappingFileError(f"{source}: {name}.invert", inv, "true or false")
        dz = a.get("deadzone", 0.0)
        if isinstance(dz, bool) or not isinstance(dz, (int, float)) or not 0.0 <= dz < 0.5:
            raise MappingFileError(f"{source}: {name}.deadzone", dz, "a number in [0, 0.5)")
        axes[name] = AxisMap(_check_axis(f"{source}: {name}.axis", a["axis"], gc), inv, float(dz))
    if "gripper" in d:
        g = _sub(f"{source}: gripper", d["gripper"], {"axis", "closed", "open"})
        if "axis" not in g:
            raise MappingFileError(f"{source}: gripper", g, 'an object with an "axis"')
        vals = {}
        for key, dv in (("closed", -AXIS_MAX), ("open", AXIS_MAX)):
            v = g.get(key, dv)
            if isinstance(v, bool) or not isinstance(v, int) or not -AXIS_MAX - 1 <= v <= AXIS_MAX:
                raise MappingFileError(
                    f"{source}: gripper.{key}", v, "a raw axis value, an int in [-32768, 32767]"
                )
            vals[key] = v
        if vals["closed"] == vals["open"]:
            raise MappingFileError(
                f"{source}: gripper", vals, "closed != open", "calibrate: hcbf-qp experiment calibrate"
            )
        gripper = GripperMap(
            _check_axis(f"{source}: gripper.axis", g["axis"], gc), vals["closed"], vals["open"]
        )
    else:
        gripper = GripperMap(2)
    ints: dict[str, int] = {}
    for key, dv in (("continue_button", 0), ("abort_button", 1), ("force_sign_x", 1), ("force_sign_y", 1)):
        v = d.get(key, dv)
        ok = isinstance(v, int) and not isinstance(v, bool)
        if key.startswith("force_sign"):
            ok = ok and v in (-1, 1)
        else:
            ok = ok and v >= 0
        if not ok:
            raise MappingFileError(
                f"{source}: {key}", v, "+1 or -1" if key.startswith("force") else "an int >= 0"
            )
        ints[key] = v
    fs = d.get("force_full_scale", 0.5)
    if isinstance(fs, bool) or not isinstance(fs, (int, float)) or not fs > 0:
        raise MappingFileError(f"{source}: force_full_scale", fs, "a torque > 0 (N m)")
    return Mapping(
        axes["stick_x"], axes["stick_y"], gripper, game_controller=gc, force_full_scale=float(fs), **ints
    )


def load_mapping(path: str | Path | None) -> Mapping:
    """Read and validate a mapping file (JSON); ``None`` gives the default mapping.

    Parameters
    ----------
    path : str, Path or None

    Raises
    ------
    MappingFileError
        The file is missing, not JSON, or not a valid mapping (the message names the entry).
    """
    if path is None:
        return Mapping()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MappingFileError("mapping", str(p), "a readable mapping file (JSON)", str(exc)) from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MappingFileError("mapping", str(p), "valid JSON", f"line {exc.lineno}: {exc.msg}") from exc
    return mapping_from_dict(doc, source=str(p))


def init_sdl(*, headless: bool = False) -> Any:
    """Initialise SDL's video, events, joystick, game-controller and haptic subsystems.

    Parameters
    ----------
    headless : bool
        Use SDL's dummy video and audio drivers (no display needed).

    Returns
    -------
    module
        ``sdl2``.

    Raises
    ------
    BenchError
        SDL could not be initialised (its error message included).
    """
    if headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
        os.environ["SDL_AUDIODRIVER"] = "dummy"
    s = sdl()
    s.SDL_SetHint(s.SDL_HINT_JOYSTICK_ALLOW_BACKGROUND_EVENTS, b"1")
    flags = s.SDL_INIT_VIDEO | s.SDL_INIT_EVENTS | s.SDL_INIT_JOYSTICK | s.SDL_INIT_GAMECONTROLLER
    if s.SDL_Init(flags) != 0:
        raise BenchError(f"SDL_Init failed: {s.SDL_GetError().decode(errors='replace')}")
    s.SDL_InitSubSystem(s.SDL_INIT_HAPTIC)  # optional: no haptic subsystem is not an error
    return s


def list_devices() -> list[dict[str, Any]]:
    """The attached joysticks: index, name, axes, buttons, game controller, haptic, virtual.

    Call after :func:`init_sdl`.
    """
    s = sdl()
    out = []
    for i in range(s.SDL_NumJoysticks()):
        j = s.SDL_JoystickOpen(i)
        if not j:
            continue
        name = (s.SDL_JoystickName(j) or b"").decode(errors="replace")
        out.append(
            {
                "index": i,
                "name": name,
                "axes": s.SDL_JoystickNumAxes(j),
                "buttons": s.SDL_JoystickNumButtons(j),
                "game_controller": bool(s.SDL_IsGameController(i)),
                "haptic": s.SDL_JoystickIsHaptic(j) == 1,
                "virtual": bool(s.SDL_JoystickIsVirtual(i)),
            }
        )
        s.SDL_JoystickClose(j)
    return out


class JoystickInput:
    r"""A joystick or game controller read through a :class:`Mapping`.

    Parameters
    ----------
    mapping : Mapping
    device : JoystickParams
        Tilt limits and :math:`\\theta_{max}`.
    index : int
        SDL device index (:func:`list_devices`).

    Raises
    ------
    BenchError
        No device at ``index``.
    MappingFileError
        The mapping names an axis or button the device does not have.
    """

    kind = "joystick"

    def __init__(self, mapping: Mapping, device: JoystickParams, index: int = 0) -> None:
        s = sdl()
        self._s = s
        self.mapping = mapping
        self.device = device
        n = s.SDL_NumJoysticks()
        if not 0 <= index < n:
            raise BenchError(f"no joystick at index {index} ({n} attached; see hcbf-qp experiment devices)")
        self.gc = None
        if mapping.game_controller:
            if not s.SDL_IsGameController(index):
                raise MappingFileError("game_controller", True, "a device SDL knows as a game controller")
            self.gc = s.SDL_GameControllerOpen(index)
            self.joy = s.SDL_GameControllerGetJoystick(self.gc)
        else:
            self.joy = s.SDL_JoystickOpen(index)
        if not self.joy:
            raise BenchError(f"could not open joystick {index}: {s.SDL_GetError().decode(errors='replace')}")
        self.name = (s.SDL_JoystickName(self.joy) or b"").decode(errors="replace")
        self.instance_id = s.SDL_JoystickInstanceID(self.joy)
        n_axes = s.SDL_JoystickNumAxes(self.joy)
        n_buttons = s.SDL_JoystickNumButtons(self.joy)
        for where, ax in (
            ("stick_x", mapping.stick_x.axis),
            ("stick_y", mapping.stick_y.axis),
            ("gripper", mapping.gripper.axis),
        ):
            if isinstance(ax, int) and ax >= n_axes:
                raise MappingFileError(f"{where}.axis", ax, f"an axis of {self.name!r} (it has {n_axes})")
        for where, b in (
            ("continue_button", mapping.continue_button),
            ("abort_button", mapping.abort_button),
        ):
            if b >= n_buttons:
                raise MappingFileError(where, b, f"a button of {self.name!r} (it has {n_buttons})")
        self._readers = [
            self._reader(mapping.stick_x.axis),
            self._reader(mapping.stick_y.axis),
            self._reader(mapping.gripper.axis),
        ]
        self.phi_max = device.phi_max

    def _reader(self, axis: int | str) -> Any:
        s = self._s
        if isinstance(axis, str):
            code = s.SDL_GameControllerGetAxisFromString(axis.encode())
            gc = self.gc
            return lambda: s.SDL_GameControllerGetAxis(gc, code)
        j = self.joy
        return lambda: s.SDL_JoystickGetAxis(j, axis)

    @property
    def attached(self) -> bool:
        """The device is still there."""
        return bool(self._s.SDL_JoystickGetAttached(self.joy))

    def raw(self) -> tuple[int, int, int]:
        """Raw axis values (stick x, stick y, gripper), after ``SDL_JoystickUpdate``."""
        rx, ry, rg = self._readers
        return int(rx()), int(ry()), int(rg())

    @staticmethod
    def _axis(raw: int, m: AxisMap) -> float:
        v = raw / AXIS_MAX
        v = 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
        if m.invert:
            v = -v
        dz = m.deadzone
        if dz > 0.0:
            a = abs(v)
            v = 0.0 if a <= dz else (a - dz) / (1.0 - dz) * (1.0 if v > 0 else -1.0)
        return v

    def read(self) -> tuple[float, float, float]:
        """``(phi0, phi1, theta)`` (rad) now.

        Raises
        ------
        DeviceLostError
            The device was unplugged.
        """
        s = self._s
        s.SDL_JoystickUpdate()
        if not s.SDL_JoystickGetAttached(self.joy):
            raise DeviceLostError(f"the input device {self.name!r} was disconnected")
        m = self.mapping
        rx, ry, rg = self.raw()
        g = m.gripper
        f = (rg - g.closed) / (g.open - g.closed)
        f = 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)
        return (
            self.phi_max[0] * self._axis(rx, m.stick_x),
            self.phi_max[1] * self._axis(ry, m.stick_y),
            f * self.device.theta_max,
        )

    def button(self, b: int) -> bool:
        """Button ``b`` is held.

        Parameters
        ----------
        b : int
            Joystick button index.
        """
        return bool(self._s.SDL_JoystickGetButton(self.joy, b))

    def close(self) -> None:
        """Close the device (idempotent)."""
        if self.gc is not None:
            self._s.SDL_GameControllerClose(self.gc)
            self.gc = None
        elif self.joy:
            self._s.SDL_JoystickClose(self.joy)
        self.joy = None


class KeyboardMouseInput:
    """Keyboard (and optionally mouse) as the stick and the gripper (module docstring).

    Parameters
    ----------
    device : JoystickParams
    dt : float
        Control step (s), for the gripper's rate.
    keyboard_tilt : float
        Fraction of full tilt an arrow key gives, in (0, 1]; default 0.6.
    squeeze_time : float
        Time to close the gripper fully (s); default 0.3.
    mouse : bool
        The mouse's offset from the window centre is the stick (a quarter of the window's
        width or height is full tilt); default off.
    window_size : (int, int)
        The window's size (pixels), for ``mouse``.
    """

    kind = "keyboard"
    name = "keyboard"

    def __init__(
        self,
        device: JoystickParams,
        dt: float,
        *,
        keyboard_tilt: float = 0.6,
        squeeze_time: float = 0.3,
        mouse: bool = False,
        window_size: tuple[int, int] = (1000, 700),
    ) -> None:
        s = sdl()
        self._s = s
        self.device = device
        self.phi_max = device.phi_max
        self.tilt = float(keyboard_tilt)
        self.rate = float(dt) / float(squeeze_time)
        self.mouse = bool(mouse)
        self.window_size = window_size
        self.frac = 1.0
        self.attached = True
        n = ctypes.c_int(0)
        self._keys = s.SDL_GetKeyboardState(ctypes.byref(n))
        self._nkeys = n.value
        self.kind = "mouse" if mouse else "keyboard"
        self.name = self.kind

    def _down(self, *codes: int) -> bool:
        k = self._keys
        return any(k[c] for c in codes if c < self._nkeys)

    def read(self) -> tuple[float, float, float]:
        """``(phi0, phi1, theta)`` (rad) now."""
        s = self._s
        pm0, pm1 = self.phi_max
        squeeze = self._down(s.SDL_SCANCODE_SPACE)
        if self.mouse:
            x, y = ctypes.c_int(0), ctypes.c_int(0)
            b = s.SDL_GetMouseState(ctypes.byref(x), ctypes.byref(y))
            w, h = self.window_size
            v0 = max(-1.0, min(1.0, (x.value - w / 2) / (w / 4)))
            v1 = max(-1.0, min(1.0, -(y.value - h / 2) / (h / 4)))
            squeeze = squeeze or bool(b & s.SDL_BUTTON_LMASK)
        else:
            v0 = self.tilt * (
                self._down(s.SDL_SCANCODE_RIGHT, s.SDL_SCANCODE_D)
                - self._down(s.SDL_SCANCODE_LEFT, s.SDL_SCANCODE_A)
            )
            v1 = self.tilt * (
                self._down(s.SDL_SCANCODE_UP, s.SDL_SCANCODE_W)
                - self._down(s.SDL_SCANCODE_DOWN, s.SDL_SCANCODE_S)
            )
        f = self.frac + (-self.rate if squeeze else self.rate)
        self.frac = 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)
        return pm0 * v0, pm1 * v1, self.frac * self.device.theta_max

    def button(self, b: int) -> bool:
        """Return for continue (button 0), Escape for abort (button 1).

        Parameters
        ----------
        b : int
            0 (continue) or 1 (abort).
        """
        s = self._s
        return self._down(s.SDL_SCANCODE_RETURN) if b == 0 else self._down(s.SDL_SCANCODE_ESCAPE)

    def close(self) -> None:
        """Nothing to close."""


class VirtualJoystick:
    r"""An SDL virtual joystick set from a modelled device (3 axes, 4 buttons).

    Parameters
    ----------
    device : JoystickParams
        Tilt limits and :math:`\\theta_{max}` of the axis scaling.
    mapping : Mapping, optional
        The layout to present (default :class:`Mapping`): the axes are written so that
        :class:`JoystickInput` with this mapping reads them back.

    Attributes
    ----------
    index : int
        Its SDL device index.
    """

    def __init__(self, device: JoystickParams, mapping: Mapping | None = None) -> None:
        s = sdl()
        self._s = s
        self.device = device
        self.mapping = mapping if mapping is not None else Mapping()
        mp = self.mapping
        for where, ax in (
            ("stick_x", mp.stick_x.axis),
            ("stick_y", mp.stick_y.axis),
            ("gripper", mp.gripper.axis),
        ):
            if not isinstance(ax, int) or ax > 2:
                raise MappingFileError(
                    f"{where}.axis", ax, "axis 0, 1 or 2 of the virtual joystick (it has 3)"
                )
        idx = s.SDL_JoystickAttachVirtual(s.SDL_JOYSTICK_TYPE_GAMECONTROLLER, 3, 4, 0)
        if idx < 0:
            raise BenchError(f"SDL_JoystickAttachVirtual failed: {s.SDL_GetError().decode(errors='replace')}")
        self.index = idx
        self.joy = s.SDL_JoystickOpen(idx)  # a virtual joystick's axes can only be set while it is open
        self._attached = True

    @staticmethod
    def _raw(v: float, invert: bool) -> int:
        v = -v if invert else v
        r = round(v * AXIS_MAX)
        return AXIS_MAX if r > AXIS_MAX else (-AXIS_MAX if r < -AXIS_MAX else r)

    def set(self, phi0: float, phi1: float, theta: float) -> None:
        """Put the stick at ``(phi0, phi1)`` (rad) and the gripper at ``theta`` (rad).

        Parameters
        ----------
        phi0, phi1 : float
            Stick angles (rad), left/right and fore/aft.
        theta : float
            Gripper angle (rad), 0 closed to ``theta_max`` open.
        """
        if not self._attached:
            return
        s = self._s
        m = self.mapping
        pm0, pm1 = self.device.phi_max
        s.SDL_JoystickSetVirtualAxis(self.joy, m.stick_x.axis, self._raw(phi0 / pm0, m.stick_x.invert))
        s.SDL_JoystickSetVirtualAxis(self.joy, m.stick_y.axis, self._raw(phi1 / pm1, m.stick_y.invert))
        g = m.gripper
        f = min(max(theta / self.device.theta_max, 0.0), 1.0)
        s.SDL_JoystickSetVirtualAxis(self.joy, g.axis, round(g.closed + f * (g.open - g.closed)))

    def press(self, button: int, down: bool = True) -> None:
        """Press (or release) a button.

        Parameters
        ----------
        button : int
            Button index (0-3).
        down : bool
            Pressed (default) or released.
        """
        if self._attached:
            self._s.SDL_JoystickSetVirtualButton(self.joy, button, 1 if down else 0)

    def detach(self) -> None:
        """Unplug it (idempotent)."""
        if self._attached:
            self._attached = False
            self._s.SDL_JoystickClose(self.joy)
            self._s.SDL_JoystickDetachVirtual(self.index)

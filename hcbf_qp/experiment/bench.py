r"""The real-time bench: one control loop at 2 ms on its own thread, the window at the display's rate.

Per control step :math:`k` (on the control thread, scheduled at :math:`t_0 + k\,\Delta t` on
``time.perf_counter``; a step more than ten periods late re-anchors the schedule):

1. read the device (:mod:`hcbf_qp.experiment.devices`): stick angles :math:`\phi`, gripper
   angle :math:`\theta`; an unplugged device ends the trial;
2. :class:`~hcbf_qp.sim.loop.PilotStep`, the simulator's own control step: F-AC, the
   condition's controller (eq. 14 for :math:`u_h` and :math:`\alpha`), the top-speed limit,
   the log, the vehicle's integration;
3. every ``render_period`` the HSC guidance torque to the device
   (:mod:`hcbf_qp.experiment.haptics`, recorded whatever the device);
4. with the scripted input, the modelled operator, hand and stick
   (:class:`~hcbf_qp.sim.loop.SimulatedDevice`) advance and set the virtual joystick's axes.

The measured period of every step is kept; the trial file has them and their summary
(median, 99th percentile, worst). The main thread handles SDL's events (window closed,
Escape or the abort button: the trial is aborted and saved as such) and draws at ``fps``.
Between trials it shows the pause screen and waits for the continue button (or Enter).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..atomic import check_writable_dir
from ..sim.fac import LineOfSight
from ..sim.joystick import JoystickParams
from ..sim.loop import PilotStep, SimulatedDevice, operator_context
from ..sim.operator import SimulatedOperator
from ..sim.operator_params import OperatorParams
from ..sim.scenario import default_scenario
from . import trial as trial_io
from .devices import (
    JoystickInput,
    KeyboardMouseInput,
    Mapping,
    VirtualJoystick,
    init_sdl,
    sdl,
)
from .haptics import HSCTorque, Recorder, open_haptics
from .protocol import (
    Protocol,
    TrialPlan,
    check_participant,
    count_participants,
    participant_dir,
    plan_session,
    write_session,
)
from .trial import BenchError, DeviceLostError, TrialRecord, timing_summary
from .window import BenchWindow, RegionShape

__all__ = ["BenchConfig", "ScriptedDriver", "SessionResult", "run_session", "run_trial", "wait_until"]

INPUTS = ("joystick", "keyboard", "mouse", "scripted")


class ScriptedDriver:
    """The modelled device behind an SDL virtual joystick (headless runs and tests).

    Parameters
    ----------
    operator : callable
        ``operator() -> SimulatedOperator or ScriptedOperator``: a fresh operator per trial.
    device : JoystickParams
    mapping : Mapping
        The layout the virtual joystick presents (and the bench reads with).
    unplug_at : (int, float), optional
        ``(trial number, task time in s)`` at which the virtual joystick is detached (an
        unplugged device).

    Attributes
    ----------
    vj : VirtualJoystick
    sim : SimulatedDevice
        The current trial's modelled device.
    """

    def __init__(
        self,
        operator: Any,
        device: JoystickParams,
        mapping: Mapping,
        *,
        unplug_at: tuple[int, float] | None = None,
    ) -> None:
        self.make_operator = operator
        self.device = device
        self.vj = VirtualJoystick(device, mapping)
        self.unplug_at = unplug_at

    @property
    def index(self) -> int:
        """SDL index of the virtual joystick."""
        return self.vj.index

    def start(self, step: PilotStep, seed: int, number: int = 0) -> None:
        """A new modelled device for the trial of ``step``; its first axes.

        Parameters
        ----------
        step : PilotStep
            The trial's control step (whose logs the operator sees).
        seed : int
            The trial's seed (motor noise and remnant).
        number : int
            The trial's number (for ``unplug_at``).
        """
        self._unplug_t = math.inf
        if self.unplug_at is not None and self.unplug_at[0] == number:
            self._unplug_t = float(self.unplug_at[1])
        rng = np.random.default_rng(seed)
        self.sim = SimulatedDevice(self.make_operator(), self.device, step.dt, 0.001, step.n_steps, rng)
        self.sim.start(operator_context(step, step.scenario.v_max))
        self.push()

    def push(self) -> None:
        """Set the virtual axes from the modelled stick and gripper."""
        self.vj.set(self.sim.stick.phi0, self.sim.stick.phi1, self.sim.hand.theta)

    @property
    def activation(self) -> float:
        """The modelled co-contraction (logged as the trial's ``activation``)."""
        return self.sim.hand.a

    def advance(self, k: int, t: float, t_trigger: float, uc0: float, uc1: float) -> tuple[float, float]:
        """Advance the model one step and set the axes; unplug at ``unplug_at``.

        Parameters
        ----------
        k : int
            Step.
        t : float
            Task time (s).
        t_trigger : float
            Obstacle start (s), ``inf`` before.
        uc0, uc1 : float
            F-AC input (m/s).
        """
        ph = self.sim.advance(k, t, t_trigger, uc0, uc1)
        if t >= self._unplug_t:
            self.vj.detach()
        else:
            self.push()
        return ph

    def close(self) -> None:
        """Detach the virtual joystick."""
        self.vj.detach()


@dataclass
class BenchConfig:
    """A session's configuration.

    Attributes
    ----------
    out : Path
        The data folder.
    participant : str
    protocol : Protocol
    participant_number : int or None
        Latin-square row; default the number of participants already in ``out``.
    input : {"joystick", "keyboard", "mouse", "scripted"}
    device_index : int
        SDL joystick index.
    mapping : Mapping
    joystick : JoystickParams
        Device parameters (tilt limits, HSC gains, render period).
    headless : bool
        SDL's dummy video and audio drivers.
    realtime : bool
        Keep the 2 ms schedule (``False``: as fast as possible, for tests and replays).
    auto_continue : bool
        Do not wait at the pause screen (default for the scripted input).
    pause_seconds : float
        With ``auto_continue``, how long the pause screen stays (s).
    operator : OperatorParams
        The scripted input's simulated operator.
    screenshot : Path or None
        Save one frame of the first trial there (PNG).
    screenshot_at : float
        Task time of that frame (s).
    fps : float
        Drawing rate (Hz).
    unplug_at : (int, float) or None
        Scripted input only: detach the virtual joystick in trial ``unplug_at[0]`` at task time
        ``unplug_at[1]`` (s).
    """

    out: Path
    participant: str
    protocol: Protocol
    participant_number: int | None = None
    input: str = "joystick"
    device_index: int = 0
    mapping: Mapping = field(default_factory=Mapping)
    joystick: JoystickParams = field(default_factory=JoystickParams)
    headless: bool = False
    realtime: bool = True
    auto_continue: bool = False
    pause_seconds: float = 0.0
    operator: OperatorParams = field(default_factory=OperatorParams)
    screenshot: Path | None = None
    screenshot_at: float = 0.0
    fps: float = 60.0
    unplug_at: tuple[int, float] | None = None


@dataclass
class SessionResult:
    """What a session did.

    Attributes
    ----------
    folder : Path
        The participant's folder.
    written : list of Path
        Trial files written in this session.
    skipped : list of Path
        Complete trial files found and kept (resumed session).
    outcomes : list of str
    timings : list of dict
        The loop-timing summary of each trial written (:func:`timing_summary`).
    """

    folder: Path
    written: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)
    outcomes: list[str] = field(default_factory=list)
    timings: list[dict[str, Any]] = field(default_factory=list)


def wait_until(deadline: float) -> None:
    """Return at ``time.perf_counter() >= deadline``: sleep to 0.5 ms before it, then spin.

    Parameters
    ----------
    deadline : float
        A ``time.perf_counter`` time (s).
    """
    clock = time.perf_counter
    while True:
        rem = deadline - clock()
        if rem <= 0.0:
            return
        if rem > 6e-4:
            time.sleep(rem - 5e-4)


class _Shared:
    """State the control thread publishes to the main thread."""

    def __init__(self) -> None:
        self.k = -1
        self.abort = False
        self.done = False
        self.outcome = "running"
        self.message = ""
        self.error: BaseException | None = None
        self.hold_at = -1  # without real time: stop after this step until the main thread drew it
        self.drawn = threading.Event()


def _control_thread(
    step: PilotStep,
    inp: Any,
    driver: ScriptedDriver | None,
    haptics: Recorder,
    torque: HSCTorque,
    first: tuple[float, float, float],
    periods: list[float],
    shared: _Shared,
    realtime: bool,
) -> None:
    dt = step.dt
    control = step.control
    uc0L, uc1L, ph0L, ph1L = step.u_c0, step.u_c1, step.phi_h0, step.phi_h1
    phi0, phi1, th = first
    clock = time.perf_counter
    try:
        t_next = clock()
        last = t_next
        for k in range(step.n_steps):
            if realtime:
                wait_until(t_next)
            now = clock()
            if k:
                periods.append(now - last)
                phi0, phi1, th = inp.read()
            last = now
            t_next += dt
            if now - t_next > 10 * dt:  # far behind (a stall): re-anchor instead of bursting
                t_next = now + dt
            a = driver.activation if driver is not None else 0.0
            done = control(k, phi0, phi1, th, a)
            if torque.due(k):
                tau0, tau1 = torque(phi0, phi1, uc0L[k], uc1L[k])
                haptics.render_at(k, k * dt, tau0, tau1)
            shared.k = k
            if k == shared.hold_at:
                shared.drawn.wait(5.0)
            if done:
                shared.outcome = "finished"
                break
            if shared.abort:
                shared.outcome = "aborted"
                shared.message = "aborted by the experimenter"
                break
            if driver is not None:
                ph0L[k], ph1L[k] = driver.advance(k, k * dt, step.t_trigger, uc0L[k], uc1L[k])
        else:
            shared.outcome = "time_cap"
    except DeviceLostError as exc:
        shared.outcome = "device_lost"
        shared.message = str(exc)
    except BaseException as exc:  # reported by the main thread
        shared.outcome = "error"
        shared.message = f"{type(exc).__name__}: {exc}"
        shared.error = exc
    finally:
        shared.done = True


def _area_name(step: PilotStep, s: float) -> str:
    sc = step.scenario
    if s >= sc.finish_s:
        return "-"
    return sc.areas[sc.area_index(s)].name


def _poll(s: Any, inp: Any, mapping: Mapping) -> tuple[bool, bool]:
    """Handle SDL's events: ``(abort, continue)``."""
    ev = s.SDL_Event()
    abort = cont = False
    import ctypes

    while s.SDL_PollEvent(ctypes.byref(ev)):
        if ev.type == s.SDL_QUIT:
            abort = True
        elif ev.type == s.SDL_KEYDOWN:
            if ev.key.keysym.sym == s.SDLK_ESCAPE:
                abort = True
            elif ev.key.keysym.sym in (s.SDLK_RETURN, s.SDLK_KP_ENTER, s.SDLK_SPACE):
                cont = True
        elif ev.type == s.SDL_JOYBUTTONDOWN and getattr(inp, "instance_id", None) == ev.jbutton.which:
            if ev.jbutton.button == mapping.abort_button:
                abort = True
            elif ev.jbutton.button == mapping.continue_button:
                cont = True
    return abort, cont


def run_trial(
    plan: TrialPlan,
    cfg: BenchConfig,
    inp: Any,
    window: BenchWindow | None,
    driver: ScriptedDriver | None = None,
    header: str = "",
    screenshot: Path | None = None,
) -> TrialRecord:
    """Run one trial in real time; return its record (not yet written).

    Parameters
    ----------
    plan : TrialPlan
    cfg : BenchConfig
    inp : JoystickInput or KeyboardMouseInput
        The opened input device.
    window : BenchWindow or None
        Where to draw (``None``: no drawing).
    driver : ScriptedDriver, optional
        The scripted input behind ``inp``.
    header : str
        Status-bar text.
    screenshot : Path, optional
        Save the frame at ``cfg.screenshot_at`` there.

    Returns
    -------
    TrialRecord
        With ``meta["outcome"]`` one of ``finished``, ``time_cap``, ``aborted``, ``device_lost``.

    Raises
    ------
    BenchError
        The loop failed for any other reason (its message).
    """
    s = sdl()
    dev = cfg.joystick
    dt = 0.002
    sc = default_scenario(t_max=cfg.protocol.t_max)
    ctrl = plan.condition.make()
    follower = LineOfSight(sc)
    follower.reset()
    N = math.floor(sc.t_max / dt) + 1
    step = PilotStep(ctrl, sc, dev, follower, dt, N)
    if driver is not None:
        driver.start(step, plan.seed, plan.number)
    first = inp.read()
    ctrl.reset(step.K_theta * first[2], dt)
    haptics = open_haptics(inp, cfg.mapping, dev)
    torque = HSCTorque(dev, dt)
    periods: list[float] = []
    shared = _Shared()
    hist = getattr(ctrl, "history", None)
    fields: tuple[str, ...] = ()
    if window is not None:
        window.set_region_shape(None)
    if window is not None and hasattr(ctrl, "alpha_max"):
        window.set_alpha_max(ctrl.alpha_max)
        form = getattr(ctrl, "formulation", None)
        if form is not None and form.name != "circle":
            # the drawing thread's own instance of the formulation (nothing shared with the loop)
            own: Any = plan.condition.make()
            fields = tuple(f for f in form.fields_needed if f in (hist or {}))
            window.set_region_shape(RegionShape(own.formulation, fields))
    th = threading.Thread(
        target=_control_thread,
        args=(step, inp, driver, haptics, torque, first, periods, shared, cfg.realtime),
        name="hcbf-qp control loop",
        daemon=True,
    )
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # let the control thread take the GIL within 0.2 ms
    wall0 = time.time()
    frame = 1.0 / cfg.fps
    shot = screenshot
    if shot is not None and not cfg.realtime and window is not None:
        shared.hold_at = min(N - 1, round(cfg.screenshot_at / dt))
    th.start()
    try:
        while not shared.done:
            t_frame = time.perf_counter()
            abort, _ = _poll(s, inp, cfg.mapping)
            if abort:
                shared.abort = True
            k = shared.k
            if window is not None and k >= 0:
                t = k * dt
                has_region = ctrl.has_region
                xa = (step.x_a0[k], step.x_a1[k])
                xh = (step.x_h0[k], step.x_h1[k]) if has_region else None
                beta = step.beta[k]
                L = step._L
                inside = None
                if has_region:
                    inside = math.hypot(xa[0] - xh[0], xa[1] - xh[1]) <= beta  # type: ignore[index]
                take = None
                if (
                    shot is not None
                    and t >= cfg.screenshot_at
                    and (shared.hold_at < 0 or k == shared.hold_at)
                ):
                    take, shot = shot, None
                context = None
                if fields and hist is not None:
                    try:
                        context = {f: hist[f][k] for f in fields}
                    except IndexError:
                        context = None
                window.draw(
                    t,
                    xa,
                    xh,
                    beta,
                    L["al"][k],
                    L["oy"][k],
                    _area_name(step, L["s"][k]),
                    inside,
                    header,
                    screenshot=take,
                    context=context,
                )
                if take is not None:
                    shared.drawn.set()
            rest = frame - (time.perf_counter() - t_frame)
            if rest > 0:
                time.sleep(rest if not shared.done else 0)
        th.join()
    finally:
        shared.abort = True
        th.join(timeout=5.0)
        sys.setswitchinterval(old_switch)
        haptics.stop()
    if shared.outcome == "error":
        raise BenchError(f"trial {plan.number} failed: {shared.message}") from shared.error
    log = step.to_log()
    ht, htau = haptics.arrays()
    per = np.array(periods, dtype=float)
    meta = {
        "participant": cfg.participant,
        "condition": plan.condition.name,
        "condition_config": plan.condition.to_dict(),
        "trial": plan.number,
        "practice": plan.practice,
        "seed": plan.seed,
        "outcome": shared.outcome,
        "message": shared.message,
        "started_unix": wall0,
        "realtime": cfg.realtime,
        "input": {"kind": cfg.input, "name": getattr(inp, "name", ""), "mapping": cfg.mapping.to_dict()},
        "haptics": haptics.kind,
        "device": dict(vars(dev)),
        "scenario": {"t_max": sc.t_max},
        "timing": timing_summary(per, dt),
        "hcbf_qp_version": __version__,
    }
    if driver is not None:
        meta["operator"] = driver.sim.operator.params.to_dict()
    return TrialRecord(log=log, periods=per, haptic_t=ht, haptic_tau=htau, meta=meta)


def _pause(window: BenchWindow, inp: Any, cfg: BenchConfig, lines: list[str]) -> bool:
    """Show the pause screen until continue; ``False`` when the experimenter quits."""
    s = sdl()
    t0 = time.perf_counter()
    while True:
        window.pause(lines)
        abort, cont = _poll(s, inp, cfg.mapping)
        if abort:
            return False
        if cfg.auto_continue and time.perf_counter() - t0 >= cfg.pause_seconds:
            return True
        if cont:
            return True
        time.sleep(1.0 / 30.0)


def _existing(folder: Path) -> dict[str, Any]:
    import json

    p = folder / "session.json"
    if not p.is_file():
        return {}
    try:
        return dict(json.loads(p.read_text(encoding="utf-8")))
    except (OSError, ValueError) as exc:
        raise BenchError(f"{p} is unreadable ({exc}); move it away to start this participant again") from exc


def run_session(cfg: BenchConfig) -> SessionResult:
    """Run (or resume) a participant's session: every planned trial, each written when it ends.

    Parameters
    ----------
    cfg : BenchConfig

    Returns
    -------
    SessionResult

    Raises
    ------
    BenchError
        The session could not go on (device unplugged, a trial that could not be written, SDL
        failure); the message says which trial and that the earlier trials are intact.
    InvalidInputError
        Bad participant id, input kind or mapping (before any work).
    """
    from ..errors import InvalidInputError

    check_participant(cfg.participant)
    if cfg.input not in INPUTS:
        raise InvalidInputError("input", cfg.input, f"one of {INPUTS}")
    check_writable_dir(cfg.out)
    folder = participant_dir(cfg.out, cfg.participant)
    prev = _existing(folder)
    if prev:
        number = int(prev["participant_number"])
        if cfg.participant_number is not None and cfg.participant_number != number:
            raise InvalidInputError(
                "participant_number",
                cfg.participant_number,
                f"{number}, this participant's number in {folder / 'session.json'}",
            )
    else:
        number = cfg.participant_number if cfg.participant_number is not None else count_participants(cfg.out)
    order, plan = plan_session(cfg.protocol, number)
    if prev and [p["file"] for p in prev.get("plan", [])] != [p.filename for p in plan]:
        raise BenchError(f"{folder} holds a session with another plan; use another participant id or folder")
    result = SessionResult(folder)
    done: list[dict[str, Any]] = list(prev.get("done", [])) if prev else []
    complete = set()
    for p in plan:
        f = folder / p.filename
        if f.is_file():
            try:
                if trial_io.load_trial(f).complete:
                    complete.add(p.filename)
                    result.skipped.append(f)
            except InvalidInputError:
                pass
    s = init_sdl(headless=cfg.headless)
    driver: ScriptedDriver | None = None
    window: BenchWindow | None = None
    inp: Any = None
    extra = {"input": cfg.input, "mapping": cfg.mapping.to_dict(), "device": dict(vars(cfg.joystick))}
    try:
        if cfg.input == "scripted":
            op = cfg.operator
            driver = ScriptedDriver(
                lambda: SimulatedOperator(op), cfg.joystick, cfg.mapping, unplug_at=cfg.unplug_at
            )
            inp = JoystickInput(cfg.mapping, cfg.joystick, driver.index)
        elif cfg.input == "joystick":
            inp = JoystickInput(cfg.mapping, cfg.joystick, cfg.device_index)
        else:
            inp = KeyboardMouseInput(cfg.joystick, 0.002, mouse=cfg.input == "mouse")
        window = BenchWindow(default_scenario(t_max=cfg.protocol.t_max))
        folder.mkdir(parents=True, exist_ok=True)

        def session_file() -> None:
            try:
                write_session(folder, cfg.participant, number, cfg.protocol, order, plan, done, extra)
            except OSError as exc:
                raise BenchError(
                    f"could not write {folder / 'session.json'}: {exc.strerror or exc}; the trial files "
                    f"written so far are intact in {folder}"
                ) from exc

        session_file()
        shot = cfg.screenshot
        measured = [p for p in plan if not p.practice]
        for p in plan:
            if p.filename in complete:
                continue
            kind = "practice" if p.practice else f"trial {measured.index(p) + 1} of {len(measured)}"
            lines = [
                f"Next: {kind}",
                f"condition: {p.condition.name}   (session trial {p.number} of {len(plan)})",
                _instructions(p.condition.controller),
                "press the continue button (or Enter) to start; Escape ends the session",
            ]
            if not _pause(window, inp, cfg, lines):
                result.outcomes.append("quit")
                break
            header = f"participant {cfg.participant} | {kind} | {p.condition.name}"
            rec = run_trial(p, cfg, inp, window, driver, header, screenshot=shot)
            shot = None
            target = folder / p.filename
            try:
                trial_io.save_trial(target, rec)
            except OSError as exc:
                n_before = len(result.written) + len(result.skipped)
                msg = (
                    f"could not write trial {p.number} ({target.name}): {exc.strerror or exc}; this trial "
                    f"is lost, the {n_before} trial(s) written before are intact in {folder}"
                )
                raise BenchError(msg) from exc
            result.written.append(target)
            result.outcomes.append(str(rec.meta["outcome"]))
            result.timings.append(dict(rec.meta["timing"]))
            done.append(
                {
                    "file": p.filename,
                    "outcome": rec.meta["outcome"],
                    "message": rec.meta["message"],
                    "timing": rec.meta["timing"],
                }
            )
            session_file()
            if rec.meta["outcome"] == "device_lost":
                raise DeviceLostError(
                    f"trial {p.number} ended: {rec.meta['message']}; it was saved as incomplete "
                    f"({target.name}), the trials before it are intact in {folder}; reconnect the device "
                    "and run the same command again to resume"
                )
            if rec.meta["outcome"] == "aborted":
                break
    finally:
        if window is not None:
            window.close()
        if inp is not None:
            inp.close()
        if driver is not None:
            driver.close()
        s.SDL_Quit()
    return result


def _instructions(controller: str) -> str:
    if controller == "proposed":
        return "follow the path; open the gripper to let the automation drive, squeeze it to take over"
    if controller == "simple_hsc":
        return "follow the path with the stick; the stick's force guides you"
    return "watch: the automation drives"

"""``hcbf-qp experiment ACTION``: run, analyze, calibrate, devices (arguments in :mod:`hcbf_qp.cli`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError

__all__ = ["ACTIONS", "calibrate_gripper", "main"]

ACTIONS = ("run", "analyze", "calibrate", "devices")


def calibrate_gripper(raw: Any, prompt: Any, seconds: float = 3.0, rate: float = 100.0) -> tuple[int, int]:
    """The gripper's raw ``(closed, open)``: the median raw value over each of two holds.

    Parameters
    ----------
    raw : callable
        ``raw() -> int``: the gripper axis now.
    prompt : callable
        ``prompt(text)``: tells the participant what to hold (called before each hold).
    seconds : float
        Length of each hold (s).
    rate : float
        Samples per second.

    Raises
    ------
    InvalidInputError
        The two holds gave the same value (the axis did not move: wrong axis?).
    """
    out = []
    for what in ("fully OPEN", "squeezed fully CLOSED"):
        prompt(f"hold the gripper {what} for {seconds:g} s")
        vals = []
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            vals.append(int(raw()))
            time.sleep(1.0 / rate)
        vals.sort()
        out.append(vals[len(vals) // 2])
    opened, closed = out
    if opened == closed:
        raise InvalidInputError(
            "gripper.axis",
            opened,
            "an axis that moves between open and closed",
            "both holds read the same value; check the mapping's gripper axis",
        )
    return closed, opened


def _protocol(args: argparse.Namespace) -> Any:
    from .protocol import Protocol, parse_condition

    conds = tuple(parse_condition(c, rate_limit=args.rate_limit) for c in args.conditions)
    return Protocol(conds, trials=args.trials, practice=args.practice, t_max=args.t_max, seed=args.seed)


def _run(args: argparse.Namespace) -> int:
    from ..sim.operator_params import sample_operators
    from .bench import BenchConfig, run_session
    from .devices import load_mapping

    if not args.participant:
        raise InvalidInputError("--participant", None, "a participant id (e.g. P01)")
    mapping = load_mapping(args.mapping)
    protocol = _protocol(args)
    cfg = BenchConfig(
        out=Path(args.out),
        participant=args.participant,
        protocol=protocol,
        participant_number=args.participant_number,
        input=args.input,
        device_index=args.device,
        mapping=mapping,
        headless=args.headless,
        realtime=not args.no_realtime,
        auto_continue=args.auto_continue or args.input == "scripted",
        pause_seconds=0.5 if args.input == "scripted" else 0.0,
        operator=sample_operators(1, args.seed)[0],
        screenshot=Path(args.screenshot) if args.screenshot else None,
        screenshot_at=args.screenshot_at,
    )
    res = run_session(cfg)
    for f in res.skipped:
        print(f"kept (already complete): {f}")
    for f, o, t in zip(res.written, res.outcomes, res.timings):
        loop = (
            f"loop period median {t['median_ms']:.3f} ms, p99 {t['p99_ms']:.3f} ms, "
            f"worst {t['worst_ms']:.3f} ms"
            if cfg.realtime
            else "not real time"
        )
        print(f"wrote {f} ({o}; {loop})")
    if cfg.screenshot is not None and cfg.screenshot.is_file():
        print(f"wrote {cfg.screenshot}")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from .analysis import analyze, format_report, write_figures, write_json_report

    if not args.dir:
        raise InvalidInputError("DIR", None, "the bench's data folder: hcbf-qp experiment analyze DIR")
    an = analyze(args.dir, include_unfinished=args.include_unfinished)
    print(format_report(an))
    if args.json_out:
        print(f"wrote {write_json_report(an, args.json_out)}")
    if args.figures:
        pid = args.participant or an.participants[0]
        for p in write_figures(an, pid, args.figures):
            print(f"wrote {p}")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..atomic import write_json
    from ..sim.joystick import JoystickParams
    from .devices import JoystickInput, init_sdl, load_mapping, sdl

    if not args.mapping:
        raise InvalidInputError("--mapping", None, "the mapping file to calibrate (created if absent)")
    path = Path(args.mapping)
    mapping = load_mapping(path if path.is_file() else None)
    init_sdl(headless=args.headless)
    inp = JoystickInput(mapping, JoystickParams(), args.device)
    s = sdl()

    def raw() -> int:
        s.SDL_JoystickUpdate()
        return inp.raw()[2]

    try:
        closed, opened = calibrate_gripper(raw, lambda t: print(t, flush=True), seconds=args.seconds)
    finally:
        inp.close()
    new = replace(mapping, gripper=replace(mapping.gripper, closed=closed, open=opened))
    write_json(path, new.to_dict())
    print(f"gripper closed={closed} open={opened}; wrote {path}")
    return 0


def _devices(args: argparse.Namespace) -> int:
    from .devices import init_sdl, list_devices

    init_sdl(headless=args.headless)
    devs = list_devices()
    if not devs:
        print("no joystick or game controller attached (the keyboard works: --input keyboard)")
    for d in devs:
        print(
            f"{d['index']}: {d['name']!r} axes={d['axes']} buttons={d['buttons']} "
            f"game_controller={d['game_controller']} haptic={d['haptic']}"
        )
    return 0


def main(args: argparse.Namespace) -> int:
    """Dispatch ``args.action``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``hcbf-qp experiment`` arguments.
    """
    run = {"run": _run, "analyze": _analyze, "calibrate": _calibrate, "devices": _devices}[args.action]
    code = run(args)
    sys.stdout.flush()
    return code

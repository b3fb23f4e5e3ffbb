"""The bench end to end, headless: SDL's dummy video driver, a virtual joystick moved by the model.

Short trials (a few seconds of task time). The real-time runs take their task time in wall
time; the others run with ``realtime=False`` (the same loop without waiting).
"""

from __future__ import annotations

import errno
import hashlib
import json
import pathlib
import threading
import time

import numpy as np
import pytest

pytest.importorskip("sdl2")

from hcbf_qp.cli import main
from hcbf_qp.experiment.analysis import analyze
from hcbf_qp.experiment.bench import BenchConfig, run_session
from hcbf_qp.experiment.devices import AXIS_MAX, JoystickInput, Mapping, VirtualJoystick, init_sdl
from hcbf_qp.experiment.protocol import Protocol, parse_condition
from hcbf_qp.experiment.trial import BenchError, DeviceLostError, load_trial
from hcbf_qp.sim.joystick import JoystickParams
from hcbf_qp.sim.loop import LOG_FIELDS, replay, simulate
from hcbf_qp.sim.operator import SimulatedOperator
from hcbf_qp.sim.operator_params import sample_operators


def _cfg(out, *, conditions=("proposed", "simple_hsc"), t_max=2.0, realtime=False, **kw):
    proto = Protocol(tuple(parse_condition(c) for c in conditions), trials=1, practice=0, t_max=t_max, seed=3)
    return BenchConfig(
        out=pathlib.Path(out),
        participant=kw.pop("participant", "P01"),
        protocol=proto,
        input="scripted",
        headless=True,
        realtime=realtime,
        auto_continue=True,
        operator=sample_operators(1, 3)[0],
        **kw,
    )


def _digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.glob("trial-*.npz"))}


def test_cli_short_realtime_session_end_to_end_and_analyze(tmp_path, capsys):
    out = tmp_path / "data"
    shot = tmp_path / "shot.png"
    code = main(
        [
            "experiment",
            "run",
            "--participant",
            "P07",
            "--out",
            str(out),
            "--input",
            "scripted",
            "--headless",
            "--trials",
            "1",
            "--practice",
            "0",
            "--t-max",
            "2.5",
            "--seed",
            "4",
            "--screenshot",
            str(shot),
            "--screenshot-at",
            "1.0",
        ]
    )
    assert code == 0
    folder = out / "participant-P07"
    files = sorted(folder.glob("trial-*.npz"))
    assert [f.name for f in files] == ["trial-001-proposed.npz", "trial-002-simple_hsc.npz"]
    session = json.loads((folder / "session.json").read_text())
    assert session["order"] == ["proposed", "simple_hsc"] and len(session["done"]) == 2
    for f in files:
        rec = load_trial(f)
        assert rec.meta["outcome"] == "time_cap" and rec.meta["realtime"]
        assert len(rec.log) == 1251 and rec.log.t[-1] == pytest.approx(2.5)
        tm = rec.meta["timing"]
        assert tm["steps"] == 1250 == rec.periods.size
        # the loop keeps a schedule, never runs ahead of it: step k starts no earlier than k * 2 ms
        # (a lower bound, not a speed claim: on a loaded machine steps come late, see the benchmark)
        assert rec.periods.sum() >= 1250 * 0.002 - 1e-3 and rec.periods.min() > 0.0
        assert tm["median_ms"] == pytest.approx(1e3 * np.median(rec.periods))
        assert rec.meta["haptics"] == "none" and "Virtual" in rec.meta["input"]["name"]
    # the screenshot: a 1000 x 700 PNG with a real picture in it
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[:2] == (700, 1000) and np.unique(img.reshape(-1, img.shape[2]), axis=0).shape[0] > 20
    capsys.readouterr()
    js = tmp_path / "a.json"
    assert (
        main(
            [
                "experiment",
                "analyze",
                str(out),
                "--include-unfinished",
                "--json",
                str(js),
                "--figures",
                str(tmp_path / "figs"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "Table 1 (1 participant(s)" in text and "Control loop (2500 periods)" in text
    doc = json.loads(js.read_text())
    assert set(doc["table1"]) == {"proposed", "simple_hsc"}
    assert doc["loop_timing"]["pooled"]["steps"] == 2500
    assert sorted(p.name for p in (tmp_path / "figs").glob("*.png")) == [
        "fig4_trajectories.png",
        "fig5_region.png",
        "fig6_inputs.png",
    ]


def test_the_bench_log_is_the_simulators_its_inputs_replay_bit_for_bit(tmp_path):
    res = run_session(_cfg(tmp_path, t_max=3.0))
    for f in res.written:
        rec = load_trial(f)
        cond = parse_condition(rec.condition)
        again = replay(rec.log, cond.make())
        for name in LOG_FIELDS:
            assert getattr(again, name).tobytes() == getattr(rec.log, name).tobytes(), name
        # the stick came through SDL: every angle sits on the 16-bit axis grid
        pm = np.array(JoystickParams().phi_max)
        q = rec.log.phi / pm * AXIS_MAX
        assert np.abs(q - np.round(q)).max() < 1e-6
        # and it is the simulated operator's: the offline simulation with the same operator and
        # seed differs only by that quantisation (0.7 mrad of stick, a few mm of vehicle)
        sim = simulate(
            SimulatedOperator(sample_operators(1, 3)[0]), cond.make(), seed=rec.meta["seed"], t_max=3.0
        )
        n = min(len(sim), len(rec.log))
        assert np.abs(sim.phi[:n] - rec.log.phi[:n]).max() < 2e-3
        assert np.abs(sim.x_a[:n] - rec.log.x_a[:n]).max() < 5e-3
        assert not np.array_equal(sim.phi[:n], rec.log.phi[:n])


def test_the_haptic_recorder_saw_the_models_hsc_torque(tmp_path):
    res = run_session(_cfg(tmp_path, conditions=("simple_hsc",), t_max=2.0))
    rec = load_trial(res.written[0])
    p = JoystickParams()
    log = rec.log
    every = round(p.render_period / log.dt)
    ks = np.arange(0, len(log), every)
    np.testing.assert_array_equal(rec.haptic_t, ks * log.dt)
    # the model's HSC law (hcbf_qp.sim.joystick): sat(K_L (phi_c - phi) - B_L phi'), phi_c = clip(u_c / K_joy)
    kj = np.array(p.K_joy)
    pm = np.array(p.phi_max)
    phi = log.phi[ks]
    phic = np.clip(log.u_c[ks] / kj, -pm, pm)
    rate = np.vstack([np.zeros((1, 2)), np.diff(phi, axis=0) / (every * log.dt)])
    want = np.clip(p.K_L * (phic - phi) - p.B_L * rate, -p.tau_max, p.tau_max)
    np.testing.assert_allclose(rec.haptic_tau, want, rtol=1e-12, atol=1e-15)
    assert np.abs(rec.haptic_tau).max() > 0.01  # the guidance is not trivially zero
    # and the simulator's own joystick model (no latency), put in the same state, computes the same torque
    from hcbf_qp.sim.joystick import Joystick

    model = Joystick(JoystickParams(render_latency=0.0), 1e-3)
    for i in range(ks.size):
        model.reset((float(phi[i, 0]), float(phi[i, 1])))
        model.phid0, model.phid1 = float(rate[i, 0]), float(rate[i, 1])
        model.step(1, float(phic[i, 0]), float(phic[i, 1]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        assert model.torque == pytest.approx(tuple(rec.haptic_tau[i]), rel=1e-12, abs=1e-15)


def test_a_bad_mapping_file_stops_before_any_trial_and_leaves_earlier_trials_intact(tmp_path, capsys):
    out = tmp_path / "data"
    args = [
        "experiment",
        "run",
        "--participant",
        "P01",
        "--out",
        str(out),
        "--input",
        "scripted",
        "--headless",
        "--no-realtime",
        "--trials",
        "1",
        "--practice",
        "0",
        "--t-max",
        "1.0",
    ]
    assert main([*args, "--conditions", "proposed"]) == 0
    folder = out / "participant-P01"
    before = _digest(folder)
    assert list(before) == ["trial-001-proposed.npz"]
    bad = tmp_path / "mapping.json"
    bad.write_text(json.dumps({"gripper": {"axis": 2, "closed": 5, "open": 5}}))
    capsys.readouterr()
    assert main([*args, "--conditions", "proposed", "--mapping", str(bad), "--participant", "P02"]) == 2
    err = capsys.readouterr().err
    assert "gripper" in err and "closed != open" in err and "calibrate" in err
    bad.write_text(json.dumps({"stick_x": {"axis": 7}}))  # valid JSON, an axis the device lacks
    assert main([*args, "--conditions", "proposed", "--mapping", str(bad), "--participant", "P02"]) == 2
    assert "stick_x.axis" in capsys.readouterr().err
    assert _digest(folder) == before
    assert not (out / "participant-P02").exists() or not list((out / "participant-P02").glob("trial-*"))


def test_an_unplugged_device_ends_the_trial_cleanly(tmp_path):
    cfg = _cfg(tmp_path, t_max=1.5, unplug_at=(2, 0.6))
    with pytest.raises(DeviceLostError, match="disconnected") as ei:
        run_session(cfg)
    assert "intact" in str(ei.value) and "trial 2" in str(ei.value)
    folder = tmp_path / "participant-P01"
    first = load_trial(folder / "trial-001-proposed.npz")
    assert first.meta["outcome"] == "time_cap" and len(first.log) == 751
    lost = load_trial(folder / "trial-002-simple_hsc.npz")
    assert lost.meta["outcome"] == "device_lost" and not lost.complete
    assert lost.log.t[-1] == pytest.approx(0.602, abs=0.005)  # ended at the unplug, its steps kept
    session = json.loads((folder / "session.json").read_text())
    assert [d["outcome"] for d in session["done"]] == ["time_cap", "device_lost"]
    # plugging back in and running again resumes: trial 1 is kept, trial 2 is run again
    before = _digest(folder)["trial-001-proposed.npz"]
    res = run_session(_cfg(tmp_path, t_max=1.5))
    assert [p.name for p in res.skipped] == ["trial-001-proposed.npz"]
    assert [p.name for p in res.written] == ["trial-002-simple_hsc.npz"]
    assert _digest(folder)["trial-001-proposed.npz"] == before
    assert load_trial(folder / "trial-002-simple_hsc.npz").meta["outcome"] == "time_cap"


def test_a_full_disk_ends_the_session_cleanly_with_earlier_trials_intact(tmp_path, monkeypatch):
    real = pathlib.Path.write_bytes

    def full_disk(self, data):
        if ".trial-002-" in self.name:  # the atomic writer's temporary file of trial 2
            real(self, data[: len(data) // 3])  # part of it reached the disk, then
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(pathlib.Path, "write_bytes", full_disk)
    with pytest.raises(BenchError, match="No space left on device") as ei:
        run_session(_cfg(tmp_path, t_max=1.0))
    msg = str(ei.value)
    assert "trial 2" in msg and "1 trial(s) written before are intact" in msg
    folder = tmp_path / "participant-P01"
    assert sorted(p.name for p in folder.iterdir()) == ["session.json", "trial-001-proposed.npz"]  # no debris
    assert load_trial(folder / "trial-001-proposed.npz").meta["outcome"] == "time_cap"


def test_a_full_disk_at_the_session_file_is_reported_too(tmp_path, monkeypatch):
    real = pathlib.Path.write_bytes
    calls = {"session": 0}

    def full_disk(self, data):
        if ".session.json." in self.name:
            calls["session"] += 1
            if calls["session"] == 2:  # the update after trial 1
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(pathlib.Path, "write_bytes", full_disk)
    with pytest.raises(BenchError, match=r"session\.json: No space left on device.*intact"):
        run_session(_cfg(tmp_path, t_max=1.0))
    folder = tmp_path / "participant-P01"
    assert sorted(p.name for p in folder.iterdir()) == ["session.json", "trial-001-proposed.npz"]
    assert load_trial(folder / "trial-001-proposed.npz").meta["outcome"] == "time_cap"
    assert json.loads((folder / "session.json").read_text())["done"] == []  # the old one, whole


def test_virtual_joystick_round_trip_and_gripper_calibration():
    from hcbf_qp.experiment.commands import calibrate_gripper

    s = init_sdl(headless=True)
    try:
        dev = JoystickParams()
        m = Mapping()
        vj = VirtualJoystick(dev, m)
        inp = JoystickInput(m, dev, vj.index)
        pm0, pm1 = dev.phi_max
        vj.set(0.5 * pm0, -0.25 * pm1, 0.3)
        phi0, phi1, th = inp.read()
        assert phi0 == pytest.approx(0.5 * pm0, abs=pm0 / AXIS_MAX)
        assert phi1 == pytest.approx(-0.25 * pm1, abs=pm1 / AXIS_MAX)
        assert th == pytest.approx(0.3, abs=2.0 / AXIS_MAX)
        assert inp.raw()[1] == round(0.25 * AXIS_MAX)  # fore/aft is inverted on the wire, as SDL's y

        # calibration: the participant holds open (raw 20000), then closed (raw -12000)
        def prompt(text):
            s.SDL_JoystickSetVirtualAxis(vj.joy, 2, 20000 if "OPEN" in text else -12000)

        def raw():
            s.SDL_JoystickUpdate()
            return inp.raw()[2]

        assert calibrate_gripper(raw, prompt, seconds=0.05) == (-12000, 20000)
        with pytest.raises(Exception, match="moves"):
            calibrate_gripper(raw, lambda t: None, seconds=0.02)
        vj.detach()
        with pytest.raises(DeviceLostError):
            inp.read()
        inp.close()
    finally:
        s.SDL_Quit()


def test_abort_from_the_window_saves_the_trial_as_aborted(tmp_path):
    import sdl2

    cfg = _cfg(tmp_path, conditions=("proposed",), t_max=20.0, realtime=True)

    def press_escape():  # once the trial's control loop runs (not at the pause screen)
        t_end = time.monotonic() + 60.0
        while time.monotonic() < t_end and not any(
            t.name == "hcbf-qp control loop" for t in threading.enumerate()
        ):
            time.sleep(0.01)
        time.sleep(0.5)
        ev = sdl2.SDL_Event()
        ev.type = sdl2.SDL_QUIT
        sdl2.SDL_PushEvent(ev)

    threading.Thread(target=press_escape, daemon=True).start()
    res = run_session(cfg)
    rec = load_trial(res.written[0])
    assert rec.meta["outcome"] == "aborted" and rec.log.t[-1] < 10.0
    with pytest.raises(Exception, match="none finished"):
        analyze(tmp_path, include_unfinished=True)


def test_game_controller_named_axes_keyboard_and_the_constant_force_direction():
    import ctypes

    from hcbf_qp.experiment.devices import KeyboardMouseInput, mapping_from_dict
    from hcbf_qp.experiment.haptics import ConstantForce

    s = init_sdl(headless=True)
    try:
        dev = JoystickParams()
        pm0, pm1 = dev.phi_max
        # a game controller read by SDL's axis names (the virtual device is one)
        gm = mapping_from_dict(
            {
                "game_controller": True,
                "stick_x": {"axis": "leftx"},
                "stick_y": {"axis": "lefty", "invert": True},
                "gripper": {"axis": "rightx", "closed": -32767, "open": 32767},
            }
        )
        vj = VirtualJoystick(dev, Mapping())
        inp = JoystickInput(gm, dev, vj.index)
        for ax, raw in ((0, 16384), (1, -8192), (2, 0)):
            s.SDL_JoystickSetVirtualAxis(vj.joy, ax, raw)
        phi0, phi1, th = inp.read()
        assert phi0 == pytest.approx(pm0 * 16384 / AXIS_MAX) and phi1 == pytest.approx(pm1 * 8192 / AXIS_MAX)
        assert th == pytest.approx(0.5 * dev.theta_max, abs=1e-4)
        inp.close()
        vj.detach()
        # keyboard: right arrow tilts to 0.6 of full tilt, space closes the gripper at 1 / 0.3 s
        kb = KeyboardMouseInput(dev, 0.002)
        keys = ctypes.cast(kb._keys, ctypes.POINTER(ctypes.c_uint8))
        keys[s.SDL_SCANCODE_RIGHT] = 1
        keys[s.SDL_SCANCODE_SPACE] = 1
        for _ in range(30):
            phi0, phi1, th = kb.read()
        assert (phi0, phi1) == (pytest.approx(0.6 * pm0), 0.0)
        assert th == pytest.approx(1.0 - 30 * 0.002 / 0.3)
        keys[s.SDL_SCANCODE_RIGHT] = keys[s.SDL_SCANCODE_SPACE] = 0
        # the constant force: SDL's direction is where the force comes from, level is |tau| / full scale
        cf = ConstantForce.__new__(ConstantForce)
        cf._s, cf.h, cf.m, cf.id = s, None, Mapping(force_full_scale=0.5), 0
        eff = s.SDL_HapticEffect()
        eff.type = s.SDL_HAPTIC_CONSTANT
        cf.eff = eff
        cf.render(0.25, 0.0)  # push the stick right: the force comes from the left
        c = eff.constant
        assert (c.level, c.direction.dir[0], c.direction.dir[1]) == (16384, -10000, 0)
        cf.render(0.0, -1.0)  # pull back, saturated: from the front (SDL's -y), full level
        assert (c.level, c.direction.dir[0], c.direction.dir[1]) == (32767, 0, -10000)
    finally:
        s.SDL_Quit()


def test_keyboard_fallback_runs_a_trial_without_any_joystick(tmp_path):
    out = tmp_path / "kb"
    assert (
        main(
            [
                "experiment",
                "run",
                "--participant",
                "K1",
                "--out",
                str(out),
                "--input",
                "keyboard",
                "--headless",
                "--no-realtime",
                "--auto-continue",
                "--conditions",
                "proposed",
                "--trials",
                "1",
                "--practice",
                "0",
                "--t-max",
                "1.0",
            ]
        )
        == 0
    )
    rec = load_trial(out / "participant-K1" / "trial-001-proposed.npz")
    assert rec.meta["input"]["kind"] == "keyboard" and rec.meta["haptics"] == "none"
    # no key held: the stick stays upright and the gripper open; the region's centre stays at the
    # start while the automation drives off, and the law holds the vehicle inside the 1 m region
    log = rec.log
    assert not log.phi.any() and np.all(log.theta == JoystickParams().theta_max)
    assert np.all(log.x_h == log.x_h[0]) and np.all(log.beta == 1.0)
    dist = np.hypot(*(log.x_a - log.x_h).T)
    assert dist.max() <= 1.0 + 0.005 and dist[-1] > 0.7 and log.intervenes[-1]
    assert np.hypot(*log.u_a[-1]) < 0.5 * np.hypot(*log.u_c[-1])  # slowed down near the boundary
    assert rec.haptic_tau.shape[0] == 101  # the guidance is still computed and recorded at 100 Hz


def test_a_whole_task_finishes_replays_and_makes_table1(tmp_path):
    from hcbf_qp.sim.metrics import compute_metrics

    res = run_session(_cfg(tmp_path, conditions=("proposed",), t_max=150.0))
    rec = load_trial(res.written[0])
    log = rec.log
    assert rec.meta["outcome"] == "finished" and log.finished and log.t_trigger is not None
    assert log.progress[-1] >= log.scenario.finish_s > log.progress[-2]
    again = replay(log, parse_condition("proposed").make())  # through Area B's obstacle and the squeeze
    for name in LOG_FIELDS:
        assert getattr(again, name).tobytes() == getattr(log, name).tobytes(), name
    an = analyze(tmp_path)  # a finished trial: used without --include-unfinished
    m = compute_metrics(log, parse_condition("proposed").make().law)
    for area in ("A", "B", "C", "all"):
        assert an.table["proposed"]["P01"][area]["rmse"] == m.areas[area].rmse
        assert an.table["proposed"]["P01"][area]["time"] == m.areas[area].time
    assert an.summary["proposed"]["all"]["time"]["mean"] == m.areas["all"].time

"""The stick with HSC torque, the hand (gripper, co-contraction) and the noise generators."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcbf_qp.errors import OutOfRangeError
from hcbf_qp.sim.hand import Hand
from hcbf_qp.sim.joystick import Joystick, JoystickParams
from hcbf_qp.sim.noise import band_noise, first_order_noise
from hcbf_qp.sim.operator_params import OperatorParams


def run_static(dev, seconds, phic, phih, K_a, B_a, J_a, ext=(0.0, 0.0)):
    js = Joystick(dev, 1e-3)
    for _ in range(round(seconds / 2e-3)):
        js.step(2, phic[0], phic[1], phih[0], phih[1], K_a, B_a, J_a, ext[0], ext[1], 0.0)
    return js


@pytest.mark.parametrize("K_a", [0.0, 2.0, 8.0])
def test_stick_settles_at_the_stiffness_weighted_mean(K_a):
    dev = JoystickParams(tau_c=0.0)
    phic, phih = (0.20, -0.15), (-0.05, 0.10)
    js = run_static(dev, 4.0, phic, phih, K_a, 0.3, 0.008)
    for ax, (c, h) in enumerate(zip(phic, phih)):
        expect = (dev.K_L * c + K_a * h) / (dev.K_L + K_a)
        assert (js.phi0, js.phi1)[ax] == pytest.approx(expect, abs=1e-9)
    # the automation's share of the stick K_L / (K_L + K_a): 1 released, ~0.2 squeezing
    share = dev.K_L / (dev.K_L + K_a)
    assert js.phi0 == pytest.approx(share * phic[0] + (1 - share) * phih[0], abs=1e-9)


def test_coulomb_friction_holds_the_stick_within_its_band():
    dev = JoystickParams(tau_c=0.02)
    K_a = 2.0
    js = run_static(dev, 4.0, (0.2, 0.0), (0.0, 0.0), K_a, 0.2, 0.008)
    expect = dev.K_L * 0.2 / (dev.K_L + K_a)
    assert abs(js.phi0 - expect) <= dev.tau_c / (dev.K_L + K_a) + 1e-12
    assert js.phid0 == 0.0  # stuck: friction holds it


def test_hard_stops_hold():
    dev = JoystickParams()
    pm = dev.phi_max
    js = Joystick(dev, 1e-3)
    top = [0.0, 0.0]
    for k in range(1500):
        sgn = 1.0 if k < 750 else -1.0
        js.step(2, sgn * 1.0, -sgn * 1.0, sgn * 2.0, -sgn * 2.0, 20.0, 0.1, 0.008, 0.0, 0.0, 0.0)
        top = [max(top[0], abs(js.phi0)), max(top[1], abs(js.phi1))]
        assert abs(js.phi0) <= pm[0] and abs(js.phi1) <= pm[1]
    assert top == pytest.approx(list(pm))  # pushed into the stops, which held exactly
    assert js.phi0 == -pm[0] and js.phi1 == pm[1]
    assert math.radians(25) == pm[0] and math.radians(20) == pm[1]


def test_hsc_torque_is_rendered_at_100_hz_with_10_ms_latency():
    dev = JoystickParams(tau_c=0.0, b_s=0.0, B_L=0.0)
    js = Joystick(dev, 1e-3)
    seen = []
    for _ in range(20):  # 40 ms of a released stick, target 0.1 rad from t = 0
        js.step(2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        seen.append(js.torque[0])
    # seen[k]: the torque in force during sub-step 2k+1 (t in [2k+1, 2k+2) ms).
    # 0 for the first 10 ms; from 10 ms the torque sampled at t = 0 (stick at 0), K_L * 0.1; from
    # 20 ms the one sampled at 10 ms, the same (no torque had acted yet); from 30 ms the one
    # sampled at 20 ms, smaller: the stick has moved toward the target.
    assert seen[:5] == [0.0] * 5
    assert seen[5:15] == [pytest.approx(dev.K_L * 0.1, abs=1e-15)] * 10
    assert 0.0 < seen[15] < dev.K_L * 0.1
    assert len(set(seen[15:20])) == 1  # held between updates


def test_stick_gains_map_full_tilt_to_top_speed():
    kx, ky = JoystickParams().K_joy
    assert kx == pytest.approx(2.0 / math.radians(25)) and ky == pytest.approx(2.0 / math.radians(20))
    assert kx == pytest.approx(4.58, abs=0.01) and ky == pytest.approx(5.73, abs=0.01)


def test_hand_steady_states_give_the_documented_automation_share():
    dev = JoystickParams()
    op = OperatorParams()
    h = Hand(op, dev, 0.002)
    h.reset(op.open_A, op.a_task_A)
    share_A = dev.K_L / (dev.K_L + h.K_a)
    assert share_A == pytest.approx(0.37, abs=0.01)
    for _ in range(2000):  # squeeze fully and grip hard for 4 s
        h.step(op.squeeze, op.a_task_B)
    assert h.theta == 0.0  # squeezed past the closed stop: alpha exactly 0
    assert h.a == pytest.approx(1.0, abs=1e-6)
    assert dev.K_L / (dev.K_L + h.K_a) == pytest.approx(dev.K_L / (dev.K_L + op.K_tight), abs=1e-6)
    assert h.F_g == pytest.approx(op.F_hold + dev.tau_g_max / op.r_g)
    # cross-talk: r_off k1 F_g along d_hat, mostly fore/aft
    d0, d1 = op.crosstalk_direction
    f = op.r_off * op.k1 * h.F_g
    assert (h.ct0, h.ct1) == pytest.approx((f * d0, f * d1), abs=1e-9)
    assert h.noise_sd == pytest.approx(op.sigma_0 * (1 + op.k_sdn))


def test_released_hand_has_no_impedance():
    h = Hand(OperatorParams(), JoystickParams(), 0.002, on_stick=False)
    h.step(0.5, 0.9)
    assert (h.K_a, h.B_a, h.J_a, h.ct0, h.ct1, h.noise_sd) == (0.0,) * 6


def test_noise_generators_have_the_stated_statistics():
    rng = np.random.default_rng(0)
    y = first_order_noise(rng, 400_000, 0.002, 0.5, 1.0)
    assert np.std(y) == pytest.approx(0.5, rel=0.03)
    a = math.exp(-2 * math.pi * 1.0 * 0.002)
    assert np.corrcoef(y[:-1], y[1:])[0, 1] == pytest.approx(a, abs=2e-3)
    z = band_noise(rng, 400_000, 0.001, 4.0, 12.0)
    assert np.std(z) == pytest.approx(1.0, rel=0.03)
    f = np.fft.rfftfreq(z.size, 0.001)
    P = np.abs(np.fft.rfft(z)) ** 2
    assert P[(f > 3.0) & (f < 14.0)].sum() / P.sum() > 0.8
    with pytest.raises(OutOfRangeError, match="Nyquist"):
        band_noise(rng, 10, 0.05, 4.0, 12.0)

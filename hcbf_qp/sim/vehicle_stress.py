r"""Randomised adversarial episodes for the region on the ROV (the stress scenario's counterpart).

:func:`hcbf_qp.compare.stress_episode` drives the single integrator; this drives the ROV's
proposed controller (:class:`~hcbf_qp.sim.vehicle_rov.RovProposed`: velocity-loop F-AC, the
region's high-order shield, thrust limits, the second-order radius filter) through the same kind
of episode, in the ROV's units. Per 2 ms step:

* the F-AC's velocity command :math:`u_c = \dot r + (r - p)` (clipped to ``fac_speed``) tracks a
  reference :math:`r(t)` drifting at 0.3 m/s plus two sinusoids (each at most 0.1 m/s);
* every ``switch`` seconds the operator picks a mode, *flee* (the centre runs straight away from
  the vehicle at ``human_speed``), *random* (a random velocity up to ``human_speed``) or *still*,
  and every ``grip_switch`` seconds a gripper command among
  :math:`\{0, 0.05, 0.3, 0.8, 1\}\alpha_{max}` (longer than ``switch``: on the ROV a region
  contracts slowly, and a command held 0.5 s would never shut it); the stick command
  :math:`u_h` follows the chosen velocity through the arm's lag (first order, ``stick_lag``: a
  real stick has mass and cannot jump), and :math:`x_h \mathrel{+}= \Delta t\,u_h`;
* the ROV integrates its state with the controller's thrust held (:class:`RovPlant`).

The log has :math:`l = \beta^2 - \|x_h - p\|^2` and the excursion :math:`\|p - x_h\| - \beta`
at every sample and at the midpoint of every step (the RK4 state at half a step), so a
between-sample exit is seen too. ``shielded=False`` applies the nominal thrust unfiltered: the
same episode without the region (the tests show it exits, so the check can fail).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_float
from ..errors import HcbfError
from .vehicle_rov import RovPlant, RovProposed, RovRegionLaw

__all__ = ["RovStressConfig", "RovStressLog", "rov_stress_episode"]


@dataclass(frozen=True)
class RovStressConfig:
    """The ROV's adversarial episode (SI units).

    Attributes
    ----------
    duration, dt : float
        Episode length and control step (s).
    fac_speed : float
        Largest F-AC velocity command (m/s).
    human_speed : float
        Largest speed of the region's centre (m/s), below the ROV's top speed.
    switch : float
        Interval between new operator commands (s).
    grip_switch : float
        Interval between new gripper commands (s).
    stick_lag : float
        Time constant of the stick command's response (s).
    eps : float
        Radius filter time constant (s).
    """

    duration: float = 8.0
    dt: float = 0.002
    fac_speed: float = 0.5
    human_speed: float = 0.3
    switch: float = 0.5
    grip_switch: float = 2.0
    stick_lag: float = 0.1
    eps: float = 0.1

    def __post_init__(self) -> None:
        names = ("duration", "dt", "fac_speed", "human_speed", "switch", "grip_switch", "stick_lag", "eps")
        for name in names:
            as_float(name, getattr(self, name), positive=True)


@dataclass
class RovStressLog:
    r"""One episode (N steps, N + 1 samples; the attribute names of the stress scenario's log).

    Attributes
    ----------
    t : ndarray (N + 1,)
    x_a, x_h, ref : ndarray (N + 1, 2)
        Vehicle position, region centre, the F-AC's reference (m).
    beta : ndarray (N + 1,)
        Region radius (m).
    u_b, u_a : ndarray (N, 2)
        Thrust correction and applied thrust (N).
    l, l_mid : ndarray
        :math:`\beta^2 - \|x_h - p\|^2` (m^2) at the samples (N + 1) and mid-steps (N).
    excursion, excursion_mid : ndarray
        :math:`\|p - x_h\| - \beta` (m) at the samples and mid-steps.
    travel : ndarray (N,)
        One step of relative motion, :math:`\Delta t(\|v\| + \|u_h\| + |\dot\beta|)` (m).
    feature, obstacle : ndarray
        The radius (the region's smallest feature) and no obstacle (far away), for the
        comparison's record.
    statuses : list of str
    times : ndarray
        Solve times (s).
    error : str or None
    """

    t: np.ndarray
    x_a: np.ndarray
    x_h: np.ndarray
    ref: np.ndarray
    beta: np.ndarray
    u_b: np.ndarray
    u_a: np.ndarray
    l: np.ndarray
    l_mid: np.ndarray
    excursion: np.ndarray
    excursion_mid: np.ndarray
    travel: np.ndarray
    feature: np.ndarray
    obstacle: np.ndarray
    statuses: list[str] = field(default_factory=list)
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    error: str | None = None


def rov_stress_episode(
    law: RovRegionLaw | None = None,
    seed: int = 0,
    config: RovStressConfig | None = None,
    *,
    shielded: bool = True,
) -> RovStressLog:
    """Run one adversarial episode on the ROV (module docstring).

    Parameters
    ----------
    law : RovRegionLaw, optional
        The region's shield (built once, reused over episodes); default ``RovRegionLaw()``.
    seed : int
        Seed of the episode's random inputs.
    config : RovStressConfig, optional
    shielded : bool
        False: the nominal thrust unfiltered (the same inputs, no region).

    Returns
    -------
    RovStressLog
        An error raised by the shield ends the episode and is kept in ``error``.
    """
    cfg = config if config is not None else RovStressConfig()
    lw = law if law is not None else RovRegionLaw()
    plant = RovPlant()
    ctrl = RovProposed(lw, plant=plant, eps=cfg.eps)
    dt = cfg.dt
    N = round(cfg.duration / dt)
    rng = np.random.default_rng(seed)
    head = rng.uniform(-math.pi, math.pi)
    d0 = np.array([math.cos(head), math.sin(head)])
    amps = rng.normal(size=(2, 2))
    om = rng.uniform(0.4, 1.2, size=2)
    ph = rng.uniform(0, 2 * math.pi, size=2)
    amps *= (0.1 / om)[:, None] / np.linalg.norm(amps, axis=1)[:, None]
    t = np.arange(N + 1) * dt
    ref = 0.3 * t[:, None] * d0
    refd = np.tile(0.3 * d0, (N + 1, 1))
    for j in range(2):
        ref += amps[j] * np.sin(om[j] * t + ph[j])[:, None]
        refd += amps[j] * om[j] * np.cos(om[j] * t + ph[j])[:, None]
    n_sw = math.ceil(cfg.duration / cfg.switch) + 1
    modes = rng.choice(3, size=n_sw, p=[0.5, 0.35, 0.15])
    rand_v = rng.normal(size=(n_sw, 2))
    rand_v *= (cfg.human_speed * rng.uniform(0.3, 1.0, size=n_sw) / np.linalg.norm(rand_v, axis=1))[:, None]
    levels = np.array([0.0, 0.05, 0.3, 0.8, 1.0])
    n_grip = math.ceil(cfg.duration / cfg.grip_switch) + 1
    alpha_cmd = levels[rng.integers(0, levels.size, size=n_grip)] * ctrl.alpha_max
    alpha_cmd[0] = 0.8 * ctrl.alpha_max
    gsw = max(1, round(cfg.grip_switch / dt))
    ctrl.reset(0.8 * ctrl.alpha_max, dt)
    sw = max(1, round(cfg.switch / dt))
    lag = dt / cfg.stick_lag
    state = plant.initial_state(float(ref[0, 0]), float(ref[0, 1]))
    x_h = [state[0], state[1]]
    u_h = [0.0, 0.0]
    X_a, X_h, B = np.zeros((N + 1, 2)), np.zeros((N + 1, 2)), np.zeros(N + 1)
    U_b, U_a = np.zeros((N, 2)), np.zeros((N, 2))
    mid_a, mid_h, mid_b = np.zeros((N, 2)), np.zeros((N, 2)), np.zeros(N)
    travel = np.zeros(N)
    X_a[0], X_h[0], B[0] = state[:2], x_h, ctrl.beta
    error = None
    steps = N
    for k in range(N):
        j = k // sw
        mode = int(modes[j])
        if mode == 0:
            e0, e1 = x_h[0] - state[0], x_h[1] - state[1]
            ne = math.hypot(e0, e1)
            hs = cfg.human_speed
            w = [hs * e0 / ne, hs * e1 / ne] if ne > 1e-9 else [hs, 0.0]
        elif mode == 1:
            w = [float(rand_v[j, 0]), float(rand_v[j, 1])]
        else:
            w = [0.0, 0.0]
        u_h = [u_h[0] + lag * (w[0] - u_h[0]), u_h[1] + lag * (w[1] - u_h[1])]
        uc = refd[k] + (ref[k] - np.asarray(state[:2]))
        sp = float(np.hypot(uc[0], uc[1]))
        if sp > cfg.fac_speed:
            uc *= cfg.fac_speed / sp
        beta, bd = ctrl.beta, ctrl.beta_dot
        try:
            # the radius filter runs in both cases; the thrust is the shield's only when shielded
            out = ctrl.step(state, list(x_h), u_h, uc.tolist(), float(alpha_cmd[k // gsw]))
            if shielded:
                tau0, tau1, tb0, tb1 = out[:4]
            else:
                tau0, tau1 = ctrl.loop(float(uc[0]), float(uc[1]), state[2], state[3])
                tb0 = tb1 = 0.0
        except HcbfError as exc:
            error = f"{type(exc).__name__}: {exc}"
            steps = k
            break
        U_b[k], U_a[k] = (tb0, tb1), (tau0, tau1)
        travel[k] = dt * (math.hypot(state[2], state[3]) + math.hypot(*u_h) + abs(bd))
        half = plant.advance(state, tau0, tau1, 0.5 * dt)
        mid_a[k] = half[:2]
        mid_h[k] = (x_h[0] + 0.5 * dt * u_h[0], x_h[1] + 0.5 * dt * u_h[1])
        mid_b[k] = beta + 0.5 * dt * bd + 0.125 * dt * dt * (2.0 * (ctrl.beta - beta - dt * bd) / (dt * dt))
        state = plant.advance(state, tau0, tau1, dt)
        x_h = [x_h[0] + dt * u_h[0], x_h[1] + dt * u_h[1]]
        X_a[k + 1], X_h[k + 1], B[k + 1] = state[:2], x_h, ctrl.beta
    M = steps + 1
    d = np.hypot(*(X_a[:M] - X_h[:M]).T)
    dm = np.hypot(*(mid_a[:steps] - mid_h[:steps]).T)
    st: list[str] = []
    for s, c in lw.statuses.items():
        st += [s] * c
    return RovStressLog(
        t=t[:M],
        x_a=X_a[:M],
        x_h=X_h[:M],
        ref=ref[:M],
        beta=B[:M],
        u_b=U_b[:steps],
        u_a=U_a[:steps],
        l=B[:M] ** 2 - d**2,
        l_mid=mid_b[:steps] ** 2 - dm**2,
        excursion=d - B[:M],
        excursion_mid=dm - mid_b[:steps],
        travel=travel[:steps],
        feature=B[:M].copy(),
        obstacle=X_a[:M] + 1e6,
        statuses=st,
        times=np.asarray(lw.times),
        error=error,
    )

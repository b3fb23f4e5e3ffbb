"""The stress scenario: a randomised adversarial episode with one formulation's shield.

:class:`StressConfig` describes the episode, :func:`_stress_inputs` draws every random input (in
3-D, in a fixed order, so every formulation sees the same ones) and :func:`stress_episode` runs
it and returns its time series (:class:`StressLog`); :func:`hcbf_qp.compare.stress_metrics.stress_record`
turns that into the comparison's numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_float
from ..errors import HcbfError, OutOfRangeError
from ..formulation import Context, Formulation, limited_rate

__all__ = ["StressConfig", "StressLog", "stress_episode"]


@dataclass(frozen=True)
class StressConfig:
    """The randomised adversarial episode (SI units).

    Attributes
    ----------
    duration : float
        Episode length (s).
    dt : float
        Control step (s), the paper's 2 ms.
    v_max : float
        The vehicle's speed the contraction limit counts on (m/s); a formulation's
        ``guaranteed_speed`` may lower it.
    eps : float
        Radius filter time constant (s).
    fac_speed : float
        Largest F-AC speed (m/s).
    human_speed : float
        Largest speed of the region centre (m/s): the adversarial operator.
    switch : float
        Interval between new operator commands (s).
    obstacle_speed, obstacle_radius, vehicle_radius : float
        The pursuing obstacle (m/s, m; faster than the centre, slower than the vehicle) and the
        vehicle's body radius for collisions (m).
    """

    duration: float = 6.0
    dt: float = 0.002
    v_max: float = 2.0
    eps: float = 0.05
    fac_speed: float = 1.5
    human_speed: float = 1.0
    switch: float = 0.5
    obstacle_speed: float = 1.2
    obstacle_radius: float = 0.4
    vehicle_radius: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "duration",
            "dt",
            "v_max",
            "eps",
            "fac_speed",
            "human_speed",
            "switch",
            "obstacle_speed",
        ):
            as_float(name, getattr(self, name), positive=True)
        for name in ("obstacle_radius", "vehicle_radius"):
            as_float(name, getattr(self, name), nonnegative=True)
        if self.human_speed >= self.v_max:
            raise OutOfRangeError("human_speed", self.human_speed, f"a speed below v_max = {self.v_max}")


@dataclass
class StressLog:
    r"""Time series of one stress episode (N steps; N + 1 states).

    Attributes
    ----------
    t : ndarray (N + 1,)
        Time (s).
    x_a, x_h, ref : ndarray (N + 1, n)
        Vehicle, region centre and the F-AC's reference (m).
    beta : ndarray (N + 1,)
        The filtered radius (m); with driven radii, the larger of them.
    u_b : ndarray (N, n)
        The law's correction (m/s).
    travel : ndarray (N,)
        One step of relative motion :math:`\delta_k` (m), the scale of ``margin``.
    excursion : ndarray (N + 1,)
        How far the vehicle is outside the region (m; <= 0 inside).
    feature : ndarray (N + 1,)
        The region's smallest radius of curvature (m).
    obstacle : ndarray (N + 1, n)
        The pursuing obstacle's centre (m).
    statuses : list of str
        Each step's shield status.
    times : ndarray (N,)
        Each step's solve time (s).
    error : str or None
        The error that ended the episode early, if one did (then N is the steps run).
    u_a : ndarray (N, n) or None
        The applied input :math:`u_c + u_b` (m/s).
    """

    t: np.ndarray
    x_a: np.ndarray
    x_h: np.ndarray
    ref: np.ndarray
    beta: np.ndarray
    u_b: np.ndarray
    travel: np.ndarray
    excursion: np.ndarray
    feature: np.ndarray
    obstacle: np.ndarray
    statuses: list[str]
    times: np.ndarray
    error: str | None = None
    u_a: np.ndarray | None = None


def _stress_inputs(seed: int, cfg: StressConfig, N: int) -> dict[str, Any]:
    """Every random input of an episode, drawn in 3-D in a fixed order (shared by every formulation)."""
    rng = np.random.default_rng(seed)
    dt = cfg.dt
    t = np.arange(N + 1) * dt
    head = rng.uniform(-math.pi, math.pi)
    d0 = np.array([math.cos(head), math.sin(head), 0.0])
    r0 = rng.normal(size=3)
    amps = rng.normal(size=(2, 3))
    om = rng.uniform(0.4, 1.2, size=2)
    ph = rng.uniform(0, 2 * math.pi, size=2)
    amps *= (0.2 / om)[:, None] / np.linalg.norm(amps, axis=1)[:, None]  # |d/dt| <= 0.2 m/s each
    ref = r0 + 0.8 * t[:, None] * d0
    refd = np.tile(0.8 * d0, (N + 1, 1))
    refdd = np.zeros((N + 1, 3))
    for j in range(2):
        ref += amps[j] * np.sin(om[j] * t + ph[j])[:, None]
        refd += amps[j] * om[j] * np.cos(om[j] * t + ph[j])[:, None]
        refdd -= amps[j] * om[j] ** 2 * np.sin(om[j] * t + ph[j])[:, None]
    psi = np.unwrap(np.arctan2(refd[:, 1], refd[:, 0]))
    psi_dot = (refd[:, 0] * refdd[:, 1] - refd[:, 1] * refdd[:, 0]) / (refd[:, 0] ** 2 + refd[:, 1] ** 2)
    n_sw = math.ceil(cfg.duration / cfg.switch) + 1
    modes = rng.choice(3, size=n_sw, p=[0.5, 0.35, 0.15])  # flee, random, still
    rand_v = rng.normal(size=(n_sw, 3))
    rand_v *= (cfg.human_speed * rng.uniform(0.3, 1.0, size=n_sw) / np.linalg.norm(rand_v, axis=1))[:, None]
    levels = np.array([0.0, 0.05, 0.3, 0.8, 1.0])
    alpha_cmd = levels[rng.integers(0, levels.size, size=(n_sw, 3))]
    alpha_cmd[0] = 0.8
    side = rng.normal(size=3)
    side[2] = 0.0
    p_o0 = r0 + 3.0 * side / np.linalg.norm(side)  # the pursuer starts 3 m from the vehicle
    return {
        "t": t,
        "ref": ref,
        "refd": refd,
        "psi": psi,
        "psi_dot": psi_dot,
        "modes": modes,
        "rand_v": rand_v,
        "alpha_cmd": alpha_cmd,
        "p_o0": p_o0,
        "flee_dir": rng.normal(size=(n_sw, 3)),
    }


def stress_episode(
    form: Formulation, shield: Any, seed: int, config: StressConfig | None = None
) -> StressLog:
    r"""Run one randomised adversarial episode with a formulation's shield.

    Per step (2 ms): the F-AC :math:`u_c = \dot r + 2(r - x_a)` (clipped to ``fac_speed``)
    tracks a smooth reference :math:`r(t)` (0.8 m/s drift plus two sinusoids); every
    ``switch`` seconds the operator picks a mode, *flee* (the centre runs straight away from the
    vehicle at ``human_speed``), *random* (a constant random velocity) or *still*, and a
    gripper command among :math:`\{0, 0.05, 0.3, 0.8, 1\}\alpha_{max}`; the filtered radius
    follows with the shape-aware contraction limit (:func:`hcbf_qp.formulation.limited_rate`
    with the formulation's ``boundary_gain`` and ``guaranteed_speed``); the path tangent is the
    reference's heading; an obstacle, starting 3 m away, pursues the vehicle at
    ``obstacle_speed`` (its velocity, held over the step, is the context's exact rate). The
    vehicle integrates :math:`x_a \mathrel{+}= \Delta t\,(u_c + u_b)`.

    Parameters
    ----------
    form : Formulation
    shield : Shield
        The formulation's shield (built once, reused over episodes).
    seed : int
        Seed of the episode's random inputs.
    config : StressConfig, optional

    Returns
    -------
    StressLog
        An error raised by the shield ends the episode and is kept in ``error``.
    """
    cfg = config if config is not None else StressConfig()
    n = form.n
    N = round(cfg.duration / cfg.dt)
    dt = cfg.dt
    inp = _stress_inputs(seed, cfg, N)
    am = form.alpha_max
    gain = form.boundary_gain
    if gain is not None:
        gain = float(gain)  # a numpy float would keep every step's arithmetic in numpy scalars
    kap = 1.0 if gain is None else gain
    v_lim = float(form.guaranteed_speed(cfg.v_max))
    needs = form.needs
    driven = "alpha_axes" in needs
    sw = max(1, round(cfg.switch / dt))
    ref = inp["ref"][:, :n]
    refd = inp["refd"][:, :n]
    p_o = np.zeros((N + 1, n))
    p_o[0] = inp["p_o0"][:n]
    x_a = ref[0].copy()
    x_h = ref[0].copy()
    beta = 0.8 * am
    betas = [0.8 * am] * n
    X_a = np.zeros((N + 1, n))
    X_h = np.zeros((N + 1, n))
    B = np.zeros(N + 1)
    U_b = np.zeros((N, n))
    U_a = np.zeros((N, n))
    travel = np.zeros(N)
    axes_log = np.zeros((N + 1, n))
    X_a[0], X_h[0], B[0] = x_a, x_h, beta
    axes_log[0] = betas
    statuses: list[str] = []
    times: list[float] = []
    error = None
    ctx = Context(x_a=[], x_h=[], xh_dot=[], alpha=0.0, alpha_dot=0.0, u_c=[], u_h=[])
    steps = N
    for k in range(N):
        j = k // sw
        mode = int(inp["modes"][j])
        if mode == 0:
            e = x_h - x_a
            ne = float(np.linalg.norm(e))
            dirv = e / ne if ne > 1e-9 else inp["flee_dir"][j, :n] / np.linalg.norm(inp["flee_dir"][j, :n])
            u_h = cfg.human_speed * dirv
        elif mode == 1:
            u_h = inp["rand_v"][j, :n].copy()
        else:
            u_h = np.zeros(n)
        u_c = refd[k] + 2.0 * (ref[k] - x_a)
        sp = float(np.linalg.norm(u_c))
        if sp > cfg.fac_speed:
            u_c *= cfg.fac_speed / sp
        xa_l, xh_l, uh_l = x_a.tolist(), x_h.tolist(), u_h.tolist()
        a_cmd = float(inp["alpha_cmd"][j, 0]) * am
        bdot = limited_rate(a_cmd, beta, cfg.eps, xa_l, xh_l, uh_l, v_max=v_lim, gain=gain)
        ctx.x_a, ctx.x_h, ctx.xh_dot, ctx.u_c, ctx.u_h = xa_l, xh_l, uh_l, u_c.tolist(), uh_l
        ctx.alpha, ctx.alpha_dot, ctx.t = beta, bdot, k * dt
        ax_dot = [0.0] * n
        if driven:
            for q in range(n):  # each radius: a share 1/sqrt(n) of the conservative limit
                ax_dot[q] = limited_rate(
                    float(inp["alpha_cmd"][j, q]) * am, betas[q], cfg.eps, xa_l, xh_l, uh_l, v_max=v_lim,
                    gain=math.sqrt(n) * kap,
                )
            ctx.alpha_axes, ctx.alpha_axes_dot = list(betas), ax_dot
        if "path" in needs:
            ctx.path_angle = float(inp["psi"][k])
            ctx.path_rate = float(inp["psi_dot"][k])
        eo = x_a - p_o[k]
        neo = float(np.linalg.norm(eo))
        v_o = cfg.obstacle_speed * eo / neo if neo > 1e-9 else np.zeros(n)  # the pursuer's velocity
        if "obstacle" in needs:
            ctx.obstacle = p_o[k].tolist()
            ctx.obstacle_velocity = v_o.tolist()
            ctx.obstacle_radius = cfg.obstacle_radius
        try:
            sol = form.step(shield, ctx)
        except HcbfError as exc:
            error = f"{type(exc).__name__}: {exc}"
            steps = k
            break
        statuses.append(sol.status.value)
        times.append(sol.total_time)
        u_b = sol.u_b
        u_a = u_c + u_b
        U_b[k] = u_b
        U_a[k] = u_a
        travel[k] = dt * (
            float(np.linalg.norm(u_a))
            + float(np.linalg.norm(u_h))
            + kap * abs(bdot)
            + (kap * beta * abs(float(inp["psi_dot"][k])) if "path" in needs else 0.0)
            + (sum(abs(v) for v in ax_dot) if driven else 0.0)
        )
        x_a = x_a + dt * u_a
        x_h = x_h + dt * u_h
        p_o[k + 1] = p_o[k] + dt * v_o
        beta = min(am, max(0.0, beta + dt * bdot))
        if driven:
            betas = [min(am, max(0.0, b + dt * d)) for b, d in zip(betas, ax_dot)]
        X_a[k + 1], X_h[k + 1], B[k + 1] = x_a, x_h, beta
        axes_log[k + 1] = betas
    M = steps + 1
    fields: dict[str, np.ndarray] = {}
    if "path" in needs:
        fields["path_angle"] = inp["psi"][:M]
        fields["path_rate"] = inp["psi_dot"][:M]
    if driven:
        fields["alpha_axes"] = axes_log[:M]
    if "obstacle" in needs:
        fields["obstacle"] = p_o[:M]
    excur = np.asarray(form.excursion(X_a[:M], X_h[:M], B[:M], **fields), dtype=float)
    feat = np.asarray(form.feature_size(B[:M], **fields), dtype=float)
    if driven:  # the region's size is the larger driven radius
        B[:M] = axes_log[:M].max(axis=1)
    return StressLog(
        t=inp["t"][:M],
        x_a=X_a[:M],
        x_h=X_h[:M],
        ref=ref[:M],
        beta=B[:M],
        u_b=U_b[:steps],
        travel=travel[:steps],
        excursion=excur,
        feature=feat,
        obstacle=p_o[:M],
        statuses=statuses,
        times=np.asarray(times),
        error=error,
        u_a=U_a[:steps],
    )

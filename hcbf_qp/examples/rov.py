r"""The paper's human-centred region on a BlueROV2 Heavy, through a high-order construction.

The vehicle is :func:`hcbf_qp.vehicles.rov_2d` (mass, added mass, linear and quadratic drag,
thrust limits of about 113 N per axis; coefficients of von Benzon et al. 2022). The pilot's
acceptable region is the paper's circle of centre :math:`x_h(t)` (the human's desired position)
and radius :math:`\alpha(t)` (set by the pilot's grip), and the autonomy's nominal thrust
:math:`u_c` heads for its own target, often outside the region. A position barrier has relative
degree 2 on the ROV, so the row is a :class:`~hcbf_qp.hocbf.HighOrderBarrier`, in one of two
forms (``kind``):

``"zeroing"``
    :math:`h = l = \alpha^2 - \|x_h - p\|^2` (the region's eq. 7), an exponential CBF with poles
    ``POLES``: :math:`\psi_1 = \dot h + k_1 h`, row :math:`\dot\psi_1 + k_2\psi_1 \ge 0`.
``"growth"``
    The paper's barrier, eq. 6 (:meth:`hcbf_qp.region.Region.as_barrier`), with Definition 1's
    condition as the first order: :math:`\psi_1 = K B + C - \dot B \ge 0`, row
    :math:`\dot\psi_1 + k_2\psi_1 \ge 0`. (The paper's eq. 8 scales :math:`Q` by
    :math:`\alpha/\alpha_{max}` and adds :math:`J` outside the region; here the vehicle starts
    inside and the condition is Definition 1's, with constant :math:`K, C`.) Definition 1 bounds
    :math:`B(t) \le (B_0 + C/K)e^{Kt} - C/K`: finite at every finite time, but a nominal input
    that keeps pushing drives :math:`B` up exponentially, and the sampled-data gap of
    :math:`\psi_1` grows with it, so :math:`K` is kept small (``GROWTH``; with :math:`K = 1` the
    30 s pilot episode reaches :math:`B \approx 10^5` and an infeasible step). On the double
    integrator (no drag) it is infeasible in the ``pilot``, ``shrink`` and ``push`` episodes:
    :math:`B = s^3/l^2` is flat near the centre, so the row has almost no authority
    (:math:`L_g\psi_1 \propto \partial B/\partial p`) until the vehicle is already fast, and
    the deceleration it then asks for exceeds the limits. The zeroing form has no such flat spot.

Both need the centre's velocity and acceleration and the radius's rate and second derivative:
``x_h_dot``, ``alpha_dot`` are parameters and their rates are :math:`\ddot x_h`,
:math:`\ddot\alpha`. The scenarios (``episode``) give all of them analytically:

``"pilot"`` (30 s)
    The pilot point sweeps :math:`x_h = (0.15 t,\ 0.8\sin 0.2 t)`, the grip breathes
    :math:`\alpha = 0.75 + 0.2\sin 0.35 t`, the autonomy circles 1.5 m around the pilot point.
``"shrink"`` (8 s)
    The pilot clamps the grip: :math:`\alpha` from 1.0 to 0.4 m in 2 s (peak
    :math:`|\dot\alpha| = 0.47` m/s) while the autonomy pushes for a target 2 m away.
``"dash"`` (8 s)
    The pilot point starts moving at 0.5 m/s (in 1 s), the autonomy holds the old position.
``"push"`` (6 s)
    The autonomy demands more than full thrust outward the whole time.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ..barrier import SymbolicBarrier
from ..dynamics import double_integrator
from ..hocbf import HighOrderBarrier
from ..region import circle
from ..shield import Shield
from ..vehicles import BLUEROV2_HEAVY, RovParameters, rov_2d
from ._loop import Trace, record, rk4_hold

__all__ = [
    "DI_ACCEL",
    "EPISODES",
    "GROWTH",
    "KINDS",
    "MARGIN",
    "POLES",
    "VEHICLES",
    "build",
    "main",
    "region_at",
    "run",
]

POLES = (1.5, 3.0)  # k1, k2 (1/s)
GROWTH = (0.1, 0.01, 3.0)  # K (1/s), C (m^2/s), k2 (1/s)
MARGIN = 0.005  # m^2: the zeroing form's allowance for the sampled-data gap at dt = 0.01 s (docs/beyond.md)
KINDS = ("zeroing", "growth")
EPISODES = {"pilot": 30.0, "shrink": 8.0, "dash": 8.0, "push": 6.0}
KP, KD = 60.0, 40.0  # the autonomy's PD gains (N/m, N s/m)
VEHICLES = ("rov", "double_integrator")
DI_ACCEL = 4.0  # m/s^2: the double integrator's limit (the ROV's full thrust gives about 5.7 at rest)
DI_MASS = 20.0  # kg: the double integrator's nominal is the ROV's PD divided by this (about M_x)


def _vehicle(vehicle: str, params: RovParameters) -> tuple[Any, tuple[Any, Any], float]:
    """The plant, its input limits and the nominal's scale (1 for the ROV, 1/DI_MASS for the DI)."""
    if vehicle == "rov":
        return rov_2d(params), params.input_limits(), 1.0
    if vehicle == "double_integrator":
        return double_integrator(2), ((-DI_ACCEL, -DI_ACCEL), (DI_ACCEL, DI_ACCEL)), 1.0 / DI_MASS
    raise ValueError(vehicle)


def _ramp(t: float, t0: float, T: float) -> tuple[float, float, float]:
    """A cosine ramp from 0 to 1 over [t0, t0 + T]: value, first and second derivative."""
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t0 + T:
        return 1.0, 0.0, 0.0
    w = math.pi / T
    a = w * (t - t0)
    return 0.5 * (1 - math.cos(a)), 0.5 * w * math.sin(a), 0.5 * w * w * math.cos(a)


def region_at(episode: str, t: float) -> dict[str, object]:
    """The region and the autonomy's target at time ``t`` of an episode (all derivatives exact).

    Parameters
    ----------
    episode : str
        One of :data:`EPISODES`.
    t : float
        Time, s.

    Returns
    -------
    dict
        ``x_h``, ``x_h_dot``, ``x_h_ddot`` (lists of 2), ``alpha``, ``alpha_dot``,
        ``alpha_ddot`` (floats), ``target`` (list of 2) or ``push`` (a thrust, list of 2).
    """
    if episode == "pilot":
        xh = [0.15 * t, 0.8 * math.sin(0.2 * t)]
        xhd = [0.15, 0.16 * math.cos(0.2 * t)]
        xhdd = [0.0, -0.032 * math.sin(0.2 * t)]
        al, ald, aldd = (
            0.75 + 0.2 * math.sin(0.35 * t),
            0.07 * math.cos(0.35 * t),
            -0.0245 * math.sin(0.35 * t),
        )
        tgt = [xh[0] + 1.5 * math.cos(0.4 * t), xh[1] + 1.5 * math.sin(0.4 * t)]
        return {
            "x_h": xh,
            "x_h_dot": xhd,
            "x_h_ddot": xhdd,
            "alpha": al,
            "alpha_dot": ald,
            "alpha_ddot": aldd,
            "target": tgt,
        }
    if episode == "shrink":
        r, rd, rdd = _ramp(t, 2.0, 2.0)
        return {
            "x_h": [0.0, 0.0],
            "x_h_dot": [0.0, 0.0],
            "x_h_ddot": [0.0, 0.0],
            "alpha": 1.0 - 0.6 * r,
            "alpha_dot": -0.6 * rd,
            "alpha_ddot": -0.6 * rdd,
            "target": [2.0, 0.3],
        }
    if episode == "dash":
        # velocity 0.5 r(t): position is the integral of the ramp
        if t <= 1.0:
            px = 0.0
        elif t <= 2.0:
            px = 0.25 * ((t - 1.0) - math.sin(math.pi * (t - 1.0)) / math.pi)
        else:
            px = 0.25 + 0.5 * (t - 2.0)
        r, rd, _ = _ramp(t, 1.0, 1.0)
        return {
            "x_h": [px, 0.0],
            "x_h_dot": [0.5 * r, 0.0],
            "x_h_ddot": [0.5 * rd, 0.0],
            "alpha": 0.6,
            "alpha_dot": 0.0,
            "alpha_ddot": 0.0,
            "target": [0.0, 0.0],
        }
    if episode == "push":
        return {
            "x_h": [0.0, 0.0],
            "x_h_dot": [0.0, 0.0],
            "x_h_ddot": [0.0, 0.0],
            "alpha": 0.8,
            "alpha_dot": 0.0,
            "alpha_ddot": 0.0,
            "push": [200.0, 150.0],
        }
    raise ValueError(episode)


def build(
    kind: str = "zeroing",
    params: RovParameters = BLUEROV2_HEAVY,
    *,
    vehicle: str = "rov",
    margin: float = 0.0,
    backend: str = "auto",
) -> tuple:
    r"""The ROV, the barrier, its high-order row and the shield (thrust limits as input limits).

    Parameters
    ----------
    kind : {"zeroing", "growth"}
        The construction (module docstring).
    margin : float
        ``"zeroing"`` only: :math:`h = \alpha^2 - \|x_h - p\|^2 - \mathrm{margin}` (m^2), room for
        the gap between the continuous-time guarantee and a sampled, held input.
    params : RovParameters
        The ROV's coefficients.
    vehicle : {"rov", "double_integrator"}
        The plant: the ROV, or a 2-D double integrator (acceleration limits ``DI_ACCEL``) for
        the same region law and episodes.
    backend : str
        The shield's QP backend.

    Returns
    -------
    (ControlAffine, SymbolicBarrier, HighOrderBarrier, Shield)
    """
    rov, limits, _ = _vehicle(vehicle, params)
    if kind == "zeroing":
        h = SymbolicBarrier(
            lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x[:2]) - margin,
            rov,
            {"x_h": 2, "alpha": 1},
            name="region",
        )
        hb = HighOrderBarrier(h, list(POLES))
    elif kind == "growth":
        h = circle(rov, position=(0, 1), name="region").as_barrier()
        K, C, k2 = GROWTH
        hb = HighOrderBarrier(h, k2, growth=(K, C), name="region")
    else:
        raise ValueError(kind)
    shield = Shield(hb, input_limits=limits, backend=backend, name=f"{vehicle}_{kind}")
    return rov, h, hb, shield


def run(
    kind: str = "zeroing",
    episode: str = "pilot",
    *,
    vehicle: str = "rov",
    dt: float = 0.01,
    duration: float | None = None,
    substeps: int = 4,
    margin: float = 0.0,
    backend: str = "auto",
    shielded: bool = True,
) -> Trace:
    r"""One episode in closed loop, from rest at the region's centre.

    Parameters
    ----------
    kind : {"zeroing", "growth"}
        The construction.
    episode : str
        One of :data:`EPISODES`.
    vehicle : {"rov", "double_integrator"}
        As :func:`build`.
    dt : float
        Control period, s.
    duration : float, optional
        Default the episode's length.
    substeps : int
        RK4 steps per period (the region's inside margin :math:`l` is also recorded at each).
    margin : float
        As :func:`build`.
    backend : str
        The shield's QP backend.
    shielded : bool
        False applies the nominal thrust (clipped to the limits) unfiltered.

    Returns
    -------
    Trace
        ``h["l"]``: :math:`l = \alpha^2 - \|x_h - p\|^2` at the samples (``h_fine["l"]`` between
        them; :math:`l \ge 0` is "inside the region"), ``h["psi1"]``: the first auxiliary barrier.
    """
    rov, _, hb, shield = build(kind, vehicle=vehicle, margin=margin, backend=backend)
    _, (lo, hi), scale = _vehicle(vehicle, BLUEROV2_HEAVY)
    T = EPISODES[episode] if duration is None else duration
    N = round(T / dt)
    p0 = np.asarray(region_at(episode, 0.0)["x_h"], dtype=float)
    x = np.concatenate([p0, [0.0, 0.0]])
    xs, us, ls, psi1, fine, steps = [x], [], [], [], [], []

    def lval(t: float, xx: np.ndarray) -> float:
        o = region_at(episode, t)
        d = np.asarray(o["x_h"]) - xx[:2]
        return float(o["alpha"]) ** 2 - float(d @ d)  # type: ignore[arg-type]

    for k in range(N):
        t = k * dt
        o = region_at(episode, t)
        params = {"x_h": o["x_h"], "x_h_dot": o["x_h_dot"], "alpha": o["alpha"], "alpha_dot": o["alpha_dot"]}
        rates = {"x_h_dot": o["x_h_ddot"], "alpha_dot": o["alpha_ddot"]}
        if "push" in o:
            uc = scale * np.array(o["push"], dtype=float)
        else:
            uc = scale * (KP * (np.asarray(o["target"]) - x[:2]) - KD * x[2:])
        if shielded:
            sol = shield.step(x.tolist(), uc.tolist(), params, rates)
            steps.append(record(t, x, uc, sol))
            u = np.array(sol.u_a)
            psi1.append(float(hb.psi_values(x, params, rates)[1]))
        else:
            u = np.clip(uc, lo, hi)
        us.append(u)
        ls.append(lval(t, x))
        x = rk4_hold(rov, x, u, dt, substeps, lambda tt, xx: fine.append(lval(tt, xx)), t)
        xs.append(x)
    ls.append(lval(N * dt, x))
    return Trace(
        t=np.arange(N + 1) * dt,
        x=np.array(xs),
        u=np.array(us),
        h={"l": np.array(ls), "psi1": np.array(psi1)},
        steps=steps,
        h_fine={"l": np.array(fine)},
    )


def main() -> None:
    """Run every episode with both constructions and print the smallest inside margin."""
    for vehicle in VEHICLES:
        forms = (("zeroing", 0.0), ("zeroing", MARGIN)) + ((("growth", 0.0),) if vehicle == "rov" else ())
        for kind, margin in forms:
            for ep in EPISODES:
                tr = run(kind, ep, vehicle=vehicle, margin=margin)
                free = run(kind, ep, vehicle=vehicle, shielded=False)
                print(
                    f"{vehicle:17s} {kind:7s} margin {margin:.3f} {ep:6s} l >= {tr.h_fine['l'].min():+.5f} "
                    f"m^2 (unshielded {free.h_fine['l'].min():+.5f}), max |u| = {np.abs(tr.u).max():.1f}"
                )


if __name__ == "__main__":
    main()

r"""A unicycle past two moving obstacles: a state-dependent :math:`g(x)`, two barrier rows.

State :math:`[p_x, p_y, \psi]`, input :math:`[v, \omega]` with
:math:`-0.2 \le v \le 1.2` m/s, :math:`|\omega| \le 2` rad/s. A barrier on the centre's
distance has :math:`L_g h = [2(p - c)\cdot(\cos\psi, \sin\psi),\ 0]`: :math:`\omega` never
enters, so each obstacle's barrier is written on the look-ahead point
:math:`q = p + \ell(\cos\psi, \sin\psi)`, :math:`\ell = 0.2` m (a standard choice; then
:math:`\omega` enters through :math:`\partial q/\partial\psi`), with a margin for the look-ahead:
:math:`h_i = \|q - c_i\|^2 - (r_i + \ell)^2`. Two :class:`~hcbf_qp.barrier.ZeroingBarrier` rows
(relative degree 1), parameters named per obstacle (``c1``, ``c2``). The nominal input heads
for a goal.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from .. import dynamics
from ..barrier import SymbolicBarrier, ZeroingBarrier
from ..shield import Shield
from ._loop import Trace, closed_loop

__all__ = ["GAMMA", "LIMITS", "LOOKAHEAD", "R_OBS", "build", "main", "obstacles_at", "run"]

LOOKAHEAD = 0.2
GAMMA = 1.5
R_OBS = (0.4, 0.3)
LIMITS = ((-0.2, -2.0), (1.2, 2.0))
GOAL = np.array([5.0, 0.0])


def obstacles_at(t: float) -> dict[str, list[float]]:
    """Both obstacles' centres (m) and velocities (m/s) at time ``t`` (constant radii).

    Parameters
    ----------
    t : float
        Time, s.
    """
    return {
        "c1": [2.0, -1.0 + 0.3 * t],
        "c1_rate": [0.0, 0.3],
        "c2": [3.8 - 0.1 * t, 0.9 * math.sin(0.5 * t)],
        "c2_rate": [-0.1, 0.45 * math.cos(0.5 * t)],
    }


def build(*, backend: str = "auto") -> tuple:
    """The unicycle, its two barrier rows and the shield.

    Parameters
    ----------
    backend : str
        The shield's QP backend.

    Returns
    -------
    (ControlAffine, list of SymbolicBarrier, Shield)
    """
    sys = dynamics.unicycle()

    def make(i: int) -> SymbolicBarrier:
        r = R_OBS[i - 1] + LOOKAHEAD

        def fn(x: ca.SX, **p: ca.SX) -> ca.SX:
            q = ca.vertcat(x[0] + LOOKAHEAD * ca.cos(x[2]), x[1] + LOOKAHEAD * ca.sin(x[2]))
            return ca.sumsqr(q - p[f"c{i}"]) - r**2

        return SymbolicBarrier(fn, sys, {f"c{i}": 2}, name=f"obstacle{i}")

    bars = [make(1), make(2)]
    shield = Shield(
        [ZeroingBarrier(b, GAMMA) for b in bars], input_limits=LIMITS, backend=backend, name="unicycle"
    )
    return sys, bars, shield


def nominal(x: np.ndarray) -> np.ndarray:
    r"""Head for the goal: :math:`v = \min(1, |e|)`, :math:`\omega = 2\,\mathrm{wrap}(\angle e - \psi)`.

    Parameters
    ----------
    x : ndarray, shape (3,)
        The state.
    """
    e = GOAL - x[:2]
    err = math.atan2(e[1], e[0]) - x[2]
    err = math.atan2(math.sin(err), math.cos(err))
    return np.array([min(1.0, float(np.hypot(*e))), 2.0 * err])


def run(*, dt: float = 0.02, duration: float = 12.0, substeps: int = 4, backend: str = "auto") -> Trace:
    """The closed loop from the origin, heading along x.

    Parameters
    ----------
    dt : float
        Control period, s.
    duration : float
        Simulated time, s.
    substeps : int
        RK4 steps per period.
    backend : str
        The shield's QP backend.

    Returns
    -------
    Trace
        ``h["obstacle1"]``, ``h["obstacle2"]`` at the samples.
    """
    sys, bars, shield = build(backend=backend)

    def inputs(t: float) -> tuple[dict[str, Any], dict[str, Any]]:
        o = obstacles_at(t)
        return {"c1": o["c1"], "c2": o["c2"]}, {"c1": o["c1_rate"], "c2": o["c2_rate"]}

    def values(t: float, x: np.ndarray) -> dict[str, float]:
        o = obstacles_at(t)
        return {b.name: b.value(x, {f"c{i}": o[f"c{i}"]}) for i, b in enumerate(bars, 1)}

    return closed_loop(sys, shield, np.zeros(3), lambda t, x: nominal(x), values, dt=dt, duration=duration,
                       substeps=substeps, inputs=inputs)


def main() -> None:
    """Run and print a summary."""
    tr = run()
    print(f"unicycle, two moving obstacles, {len(tr.steps)} steps")
    for k, v in tr.h.items():
        print(f"  min {k} = {v.min():.5f}")
    print(f"  final position {tr.x[-1, :2].round(3).tolist()} (goal {GOAL.tolist()})")


if __name__ == "__main__":
    main()

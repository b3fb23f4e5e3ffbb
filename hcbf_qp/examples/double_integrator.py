r"""A 2-D double integrator past a moving, breathing obstacle, through a high-order CBF.

State :math:`[p, v] \in \mathbb R^4` (m, m/s), input the acceleration (m/s², :math:`|u_k| \le 2`).
The obstacle is a disc of centre :math:`c(t)` and radius :math:`r(t)`:
:math:`h = \|p - c\|^2 - r^2` has relative degree 2 (a :class:`~hcbf_qp.barrier.ZeroingBarrier`
on it is refused), so :class:`~hcbf_qp.hocbf.HighOrderBarrier` builds
:math:`\psi_1 = \dot h + k_1 h` and the row :math:`\dot\psi_1 + k_2\psi_1 \ge 0`, with the
obstacle's velocity ``c_dot`` and the radius rate ``r_dot`` as parameters and their derivatives
as rates. The nominal input is a PD law to a goal behind the obstacle.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from .. import dynamics
from ..barrier import SymbolicBarrier
from ..hocbf import HighOrderBarrier
from ..shield import Shield
from ._loop import Trace, closed_loop

__all__ = ["GAINS", "U_MAX", "build", "main", "obstacle_at", "run"]

GAINS = (2.0, 2.0)  # k1, k2 (1/s): an exponential CBF with poles -2, -2
U_MAX = 2.0  # m/s^2
GOAL = np.array([4.0, 0.2])


def obstacle_at(t: float) -> dict[str, Any]:
    r"""The obstacle's centre and radius and their first two derivatives at time ``t``.

    The centre moves across the path, :math:`c = (2 + 0.3\sin(0.5 t),\ -0.8 + 0.25 t)`, and
    the radius breathes, :math:`r = 0.6 + 0.1\sin t` (all analytic, so the derivatives are exact).

    Parameters
    ----------
    t : float
        Time, s.

    Returns
    -------
    dict
        ``c``, ``c_dot``, ``c_ddot`` (shape (2,)), ``r``, ``r_dot``, ``r_ddot`` (floats).
    """
    return {
        "c": np.array([2.0 + 0.3 * math.sin(0.5 * t), -0.8 + 0.25 * t]),
        "c_dot": np.array([0.15 * math.cos(0.5 * t), 0.25]),
        "c_ddot": np.array([-0.075 * math.sin(0.5 * t), 0.0]),
        "r": 0.6 + 0.1 * math.sin(t),
        "r_dot": 0.1 * math.cos(t),
        "r_ddot": -0.1 * math.sin(t),
    }


def build(*, backend: str = "auto") -> tuple:
    """The system, the barrier, its high-order row and the shield.

    Parameters
    ----------
    backend : str
        The shield's QP backend.

    Returns
    -------
    (ControlAffine, SymbolicBarrier, HighOrderBarrier, Shield)
    """
    sys = dynamics.double_integrator(2)
    h = SymbolicBarrier(lambda x, c, r: ca.sumsqr(x[:2] - c) - r**2, sys, {"c": 2, "r": 1}, name="obstacle")
    hb = HighOrderBarrier(h, list(GAINS))
    shield = Shield(hb, input_limits=(-U_MAX, U_MAX), backend=backend, name="di")
    return sys, h, hb, shield


def nominal(x: np.ndarray) -> np.ndarray:
    """PD to the goal, :math:`u_c = -1.5(p - p_g) - 2 v` (not clipped: the shield's limits act).

    Parameters
    ----------
    x : ndarray, shape (4,)
        The state.
    """
    return -1.5 * (x[:2] - GOAL) - 2.0 * x[2:]


def run(
    *,
    dt: float = 0.01,
    duration: float = 8.0,
    substeps: int = 4,
    backend: str = "auto",
    shielded: bool = True,
) -> Trace:
    """The closed loop from rest at the origin.

    Parameters
    ----------
    dt : float
        Control period, s.
    duration : float
        Simulated time, s.
    substeps : int
        RK4 steps per period (the barrier is also recorded at each, in ``h_fine``).
    backend : str
        The shield's QP backend.
    shielded : bool
        False applies the nominal input (clipped to the limits) unfiltered: the comparison that
        shows the obstacle is in the way.

    Returns
    -------
    Trace
        ``h["obstacle"]`` at the samples, ``h_fine["obstacle"]`` between them.
    """
    sys, h, _, shield = build(backend=backend)

    def inputs(t: float) -> tuple[dict[str, Any], dict[str, Any]]:
        o = obstacle_at(t)
        params = {"c": o["c"].tolist(), "c_dot": o["c_dot"].tolist(), "r": o["r"], "r_dot": o["r_dot"]}
        return params, {"c_dot": o["c_ddot"].tolist(), "r_dot": o["r_ddot"]}

    def values(t: float, x: np.ndarray) -> dict[str, float]:
        o = obstacle_at(t)
        return {"obstacle": h.value(x, {"c": o["c"], "r": o["r"]})}

    return closed_loop(
        sys, shield, np.zeros(4), lambda t, x: nominal(x), values, dt=dt, duration=duration,
        substeps=substeps, inputs=inputs, fine=True,
        unfiltered=None if shielded else (lambda uc: np.clip(uc, -U_MAX, U_MAX)),
    )


def main() -> None:
    """Run and print a summary."""
    tr = run()
    print(f"double integrator, HOCBF order 2, {len(tr.steps)} steps")
    print(
        f"  min h = {tr.h['obstacle'].min():.5f} at the samples, "
        f"{tr.h_fine['obstacle'].min():.5f} between them"
    )
    print(f"  final position {tr.x[-1, :2].round(3).tolist()} (goal {GOAL.tolist()})")


if __name__ == "__main__":
    main()

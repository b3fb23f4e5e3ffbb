"""A small, self-contained closed loop for the examples: zero-order hold and RK4.

The shield is evaluated once per control period ``dt`` at the sampled state; the input is
held over the period while the plant is integrated with ``substeps`` classical Runge-Kutta
steps (the plant's own :meth:`~hcbf_qp.dynamics.ControlAffine.xdot`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics import ControlAffine

__all__ = ["StepRecord", "Trace", "rk4_hold"]


@dataclass
class StepRecord:
    """What one control step solved: enough to re-solve it independently.

    Attributes
    ----------
    t : float
        Time, s.
    x : ndarray
        The sampled state.
    u_c : ndarray
        The nominal input.
    rows : list of (list of float, float)
        The rows ``a . u_b <= b`` (as the row sources gave them), in the shield's order.
    row_names : tuple of str
        Their names.
    u_b : ndarray
        The shield's correction.
    slack : dict of str to float
        The slack of every softened row.
    status : str
        The solution's status name.
    """

    t: float
    x: np.ndarray
    u_c: np.ndarray
    rows: list[tuple[list[float], float]]
    row_names: tuple[str, ...]
    u_b: np.ndarray
    slack: dict[str, float]
    status: str


@dataclass
class Trace:
    """A closed-loop run.

    Attributes
    ----------
    t : ndarray, shape (N + 1,)
        Sample times, s.
    x : ndarray, shape (N + 1, n)
        States at the samples.
    u : ndarray, shape (N, m)
        Applied inputs (held over each period).
    h : dict of str to ndarray
        Monitored barrier values at the samples.
    steps : list of StepRecord
        Every step's QP data.
    h_fine : dict of str to ndarray
        Monitored values at every RK4 substep (between the samples), where the example records
        them.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    h: dict[str, np.ndarray]
    steps: list[StepRecord] = field(repr=False)
    h_fine: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


def rk4_hold(
    sys: ControlAffine,
    x: np.ndarray,
    u: np.ndarray,
    dt: float,
    substeps: int,
    monitor: Callable[[float, np.ndarray], Any] | None = None,
    t0: float = 0.0,
) -> np.ndarray:
    """Integrate ``sys`` from ``x`` over ``dt`` with ``u`` held, by ``substeps`` RK4 steps.

    Parameters
    ----------
    sys : ControlAffine
        The plant.
    x : ndarray, shape (n,)
        Initial state.
    u : ndarray, shape (m,)
        The held input.
    dt : float
        The period, s.
    substeps : int
        RK4 steps per period.
    monitor : callable, optional
        ``monitor(t, x)`` after every substep (e.g. to record the barrier between samples).
    t0 : float
        The time at the start of the period.

    Returns
    -------
    ndarray, shape (n,)
    """
    h = dt / substeps
    for k in range(substeps):
        k1 = sys.xdot(x, u)
        k2 = sys.xdot(x + 0.5 * h * k1, u)
        k3 = sys.xdot(x + 0.5 * h * k2, u)
        k4 = sys.xdot(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if monitor is not None:
            monitor(t0 + (k + 1) * h, x)
    return x


def record(t: float, x: Any, u_c: Any, sol: Any) -> StepRecord:
    """A :class:`StepRecord` from a :class:`~hcbf_qp.shield.Solution`.

    Parameters
    ----------
    t : float
        Time, s.
    x, u_c : array_like
        State and nominal input of the step.
    sol : Solution
        The shield's answer.
    """
    rows = [(list(r.a), float(r.b)) for r in sol.rows]
    return StepRecord(
        t=t,
        x=np.array(x, dtype=float),
        u_c=np.array(u_c, dtype=float),
        rows=rows,
        row_names=tuple(r.name for r in sol.rows),
        u_b=np.array(sol.u_b, dtype=float),
        slack=dict(sol.slack),
        status=sol.status.name,
    )

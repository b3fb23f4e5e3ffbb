"""A small, self-contained closed loop for the examples: zero-order hold and RK4.

The shield is evaluated once per control period ``dt`` at the sampled state; the input is
held over the period while the plant is integrated with ``substeps`` classical Runge-Kutta
steps (the plant's own :meth:`~hcbf_qp.dynamics.ControlAffine.xdot`). :func:`closed_loop` is
that loop, shared by the examples: each says only its nominal input, its parameters over time
and what it monitors.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics import ControlAffine

__all__ = ["StepRecord", "Trace", "closed_loop", "rk4_hold"]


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


def closed_loop(
    sys: ControlAffine,
    shield: Any,
    x0: Any,
    nominal: Callable[[float, np.ndarray], Any],
    values: Callable[[float, np.ndarray], dict[str, float]],
    *,
    dt: float,
    duration: float,
    substeps: int,
    inputs: Callable[[float], tuple[dict[str, Any], dict[str, Any]]] | None = None,
    fine: bool = False,
    unfiltered: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Trace:
    r"""Run the sampled loop: at :math:`t_k = k\,dt` filter :math:`u_c`, hold :math:`u`, RK4.

    Parameters
    ----------
    sys : ControlAffine
        The plant.
    shield : Shield
        The filter (built once; ``step`` once per period).
    x0 : array_like, shape (n,)
        The initial state.
    nominal : callable
        ``nominal(t, x) -> u_c`` (shape (m,)).
    values : callable
        ``values(t, x) -> {name: value}``: the monitored quantities, recorded at every sample
        (and the last state) in :attr:`Trace.h`.
    dt : float
        Control period, s.
    duration : float
        Simulated time, s (``round(duration / dt)`` periods).
    substeps : int
        RK4 steps per period.
    inputs : callable, optional
        ``inputs(t) -> (params, rates)`` of the shield's step (default none: ``{}, {}``).
    fine : bool
        Also record ``values`` after every RK4 substep, in :attr:`Trace.h_fine`.
    unfiltered : callable, optional
        ``unfiltered(u_c) -> u``: apply this instead of the shield (no step recorded), for the
        comparison without the filter.

    Returns
    -------
    Trace
    """
    N = round(duration / dt)
    x = np.array(x0, dtype=float)
    xs, us, steps = [x], [], []
    hs: dict[str, list[float]] = {}
    hf: dict[str, list[float]] = {}

    def keep(store: dict[str, list[float]], t: float, xx: np.ndarray) -> None:
        for k, v in values(t, xx).items():
            store.setdefault(k, []).append(v)

    monitor = (lambda tt, xx: keep(hf, tt, xx)) if fine else None
    for k in range(N):
        t = k * dt
        params, rates = inputs(t) if inputs is not None else ({}, {})
        uc = np.asarray(nominal(t, x), dtype=float)
        if unfiltered is None:
            sol = shield.step(x.tolist(), uc.tolist(), params, rates)
            steps.append(record(t, x, uc, sol))
            u = np.array(sol.u_a)
        else:
            u = unfiltered(uc)
        us.append(u)
        keep(hs, t, x)
        x = rk4_hold(sys, x, u, dt, substeps, monitor, t)
        xs.append(x)
    keep(hs, N * dt, x)
    return Trace(
        t=np.arange(N + 1) * dt,
        x=np.array(xs),
        u=np.array(us),
        h={k: np.array(v) for k, v in hs.items()},
        steps=steps,
        h_fine={k: np.array(v) for k, v in hf.items()},
    )

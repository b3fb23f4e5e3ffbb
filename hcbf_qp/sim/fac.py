r"""The fully autonomous controller (F-AC): line-of-sight path following.

.. math::

    u_c = V(s)\,\frac{p(s + \Delta) - x_a}{\|p(s + \Delta) - x_a\|},\qquad
    \Delta = \max(\Delta_{min},\ V(s)\,T_{la}),

with :math:`s` the vehicle's progress (hinted nearest path point), :math:`p(\cdot)` the
path point at an arc length, and :math:`V(s)` the cruise speed of the area holding
:math:`s`. For the paper's single integrator the lateral error decays with time constant
:math:`\Delta / V`, and on an arc of radius R the look-ahead cuts the corner by
:math:`R(1 - \cos(\Delta / R)) \approx \Delta^2 / 2R` in steady state.

Default ``lookahead_time`` 0.5 s: 0.75 m at 1.5 m/s on the 4.2 m arcs of Area A (corner
cut 0.067 m) and 0.5 m at 1.0 m/s on the 2.5 m arcs of Area C (0.050 m), so the
automation alone tracks to about 0.05-0.07 m RMSE in A and C, the 0.05-0.1 m that
OPERATOR_MODEL.md asks of it (a perfect tracker would erase the paper's finding that
even F-AC mode has a small error, Table 1: 0.079 m in C). Line-of-sight rather than a
guiding vector field because its error is set by one interpretable look-ahead.
"""

from __future__ import annotations

import math

from .._validate import as_float
from .scenario import Scenario

__all__ = ["LineOfSight"]


class LineOfSight:
    r"""Line-of-sight path follower at the scenario's per-area speed.

    Parameters
    ----------
    scenario : Scenario
        Path and per-area speeds.
    lookahead_time : float
        :math:`T_{la}` (s), ``> 0``; default 0.5 s (see the module docstring).
    min_lookahead : float
        :math:`\Delta_{min}` (m), ``> 0``; default 0.3 m, keeps the direction defined at
        low speed.

    Notes
    -----
    Calling the object is the hot path: ``fac(x, y)`` returns ``(u0, u1, s)`` as Python
    floats and advances an internal segment hint; :meth:`reset` rewinds it.
    """

    __slots__ = ("_ends", "_hint", "_path", "_speeds", "lookahead_time", "min_lookahead")

    def __init__(self, scenario: Scenario, lookahead_time: float = 0.5, min_lookahead: float = 0.3) -> None:
        self.lookahead_time = as_float("lookahead_time", lookahead_time, positive=True)
        self.min_lookahead = as_float("min_lookahead", min_lookahead, positive=True)
        self._path = scenario.path
        self._ends = scenario.area_ends
        self._speeds = scenario.area_speeds
        self._hint = 0

    def reset(self) -> None:
        """Forget the segment hint (start of a run)."""
        self._hint = 0

    def speed(self, s: float) -> float:
        """Cruise speed (m/s) at progress ``s``: that of the area holding it (the last beyond C).

        Parameters
        ----------
        s : float
            Progress along the path (m); before the first area's end it is the first area's
            speed (not validated: the hot path).

        Returns
        -------
        float
        """
        ends = self._ends
        for k in range(len(ends)):
            if s < ends[k]:
                return self._speeds[k]
        return self._speeds[-1]

    def __call__(self, x: float, y: float) -> tuple[float, float, float]:
        """F-AC input at vehicle position ``(x, y)``: ``(u_c0, u_c1, progress s)``."""
        path = self._path
        s, seg, _ = path._nearest(x, y, self._hint)
        self._hint = seg
        v = self.speed(s)
        d = v * self.lookahead_time
        if d < self.min_lookahead:
            d = self.min_lookahead
        px, py, tx, ty, _ = path._point(s + d, seg)
        dx = px - x
        dy = py - y
        n = math.sqrt(dx * dx + dy * dy)
        if n < 1e-9:
            return v * tx, v * ty, s
        return v * dx / n, v * dy / n, s

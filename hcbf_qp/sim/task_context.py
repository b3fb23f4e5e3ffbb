r"""The pilot task's context: what the simulator writes into a formulation's :class:`Context`.

A formulation declares the optional context groups it needs (:attr:`Formulation.needs
<hcbf_qp.formulation.Formulation.needs>`); the simulator fills those it knows of the task. At
control step :math:`k` of a :class:`~hcbf_qp.sim.loop.PilotStep` (the one step the simulator
and the bench share), :class:`TaskContext` writes

* ``t = k dt`` (s), always;
* group ``"path"``: the path tangent at the region centre, ``path_angle`` :math:`\psi` (rad,
  continuous) and ``path_rate`` :math:`\dot\psi = \kappa\,\dot s` with the nearest point's speed
  :math:`\dot s = t^\top\dot x_h / (1 - \kappa d)` (curvature :math:`\kappa`, lateral offset
  :math:`d`; the denominator is floored at 0.2, i.e. within 80 % of the radius of curvature; 0
  where the projection is clamped at the path's ends), from :func:`path_tangent`;
* group ``"obstacle"``: the Area B obstacle, ``obstacle`` :math:`(x_o, y_o)` (m),
  ``obstacle_velocity`` (m/s) and ``obstacle_radius`` (m): at rest until the loop's own trigger
  (:attr:`PilotStep.t_trigger <hcbf_qp.sim.loop.PilotStep.t_trigger>`, set when the vehicle's
  progress reaches Area B), then moving up at the obstacle's speed; the loop's logged
  ``obstacle_y`` by construction (the same trigger and the same expression).

Groups the task cannot supply (``"alpha_axes"``: per-axis radii driven by the operator; the task
has one gripper) are refused when the controller is built.
"""

from __future__ import annotations

from typing import Any

from ..formulation import Context

__all__ = ["TASK_GROUPS", "TaskContext", "path_tangent"]

TASK_GROUPS: tuple[str, ...] = ("u_h", "path", "obstacle")
"""The optional context groups the pilot task supplies (``u_h`` is the stick's :math:`\\dot x_h`)."""


def path_tangent(
    path: Any, h0: float, h1: float, hint: int, xhd0: float, xhd1: float
) -> tuple[float, float, int]:
    r"""The path tangent at the region centre: ``(psi, psi_dot, segment)``.

    Parameters
    ----------
    path : Path
        The task's path.
    h0, h1 : float
        Region centre :math:`x_h` (m).
    hint : int
        Segment to start the nearest-point search from (the previous step's).
    xhd0, xhd1 : float
        :math:`\dot x_h` (m/s).

    Returns
    -------
    (float, float, int)
        :math:`\psi` (rad), :math:`\dot\psi` (rad/s; module docstring) and the nearest segment
        (the next step's hint).
    """
    s, seg, _ = path._nearest(h0, h1, hint)
    qx, qy, tx, ty, j = path._point(s, seg)
    g = path.segments[j]
    kap = g.curvature
    angle = g.heading + kap * (s - g.s0)
    if kap == 0.0 or s <= 0.0 or s >= path.length:
        return angle, 0.0, seg
    d = tx * (h1 - qy) - ty * (h0 - qx)
    den = 1.0 - kap * d
    if den < 0.2:
        den = 0.2
    return angle, kap * (tx * xhd0 + ty * xhd1) / den, seg


class TaskContext:
    r"""Fills the task's fields of a :class:`~hcbf_qp.formulation.Context` at every control step.

    Parameters
    ----------
    step : PilotStep
        The control step being driven: its ``scenario``, ``dt``, and per step its ``n`` (the
        step index :math:`k` while the controller runs) and ``t_trigger``.
    path, obstacle : bool
        Which groups to fill (those the formulation needs).
    """

    def __init__(self, step: Any, *, path: bool, obstacle: bool) -> None:
        sc = step.scenario
        self.step = step
        self.path = bool(path)
        self.obstacle = bool(obstacle)
        self._P = sc.path
        self._dt = float(step.dt)
        ob = sc.obstacle
        self._ox = float(ob.track_x)
        self._oy0 = float(ob.path_y - ob.start_below)
        self._ospeed = float(ob.speed)
        self._orad = float(ob.radius)
        self._hint_h = 0

    def reset(self) -> None:
        """Start a run (the path search starts from the first segment again)."""
        self._hint_h = 0

    def fill(self, ctx: Context) -> None:
        """Write this step's ``t`` and the needed groups into ``ctx``.

        Parameters
        ----------
        ctx : Context
            The step's context, its ``x_h`` and ``xh_dot`` already set.
        """
        st = self.step
        t = st.n * self._dt
        ctx.t = t
        if self.obstacle:
            tt = st.t_trigger
            y = self._oy0 + self._ospeed * (t - tt) if t > tt else self._oy0
            ctx.obstacle = [self._ox, y]
            ctx.obstacle_velocity = [0.0, self._ospeed if t >= tt else 0.0]
            ctx.obstacle_radius = self._orad
        if self.path:
            xh = ctx.x_h
            xhd = ctx.xh_dot
            ctx.path_angle, ctx.path_rate, self._hint_h = path_tangent(
                self._P, xh[0], xh[1], self._hint_h, xhd[0], xhd[1]
            )


r"""A moving obstacle avoided by a hard zeroing row, composed with the relaxable human-centred row.

Two rows on :math:`u_b`:

.. math::

    \text{region (the circle, eqs. 6-10):}\quad w^\top u_b \le q - i - j[\text{active}],\\
    \text{obstacle:}\quad h = \|x_a - p_o\|^2 - r^2 \ge 0,\qquad \dot h \ge -\gamma h
    \iff -L_g h\,u_b \le L_f h + L_g h\,u_c + \frac{\partial h}{\partial p_o}\dot p_o + \gamma h,

with :math:`r` = obstacle radius + vehicle radius + margin, and the input limits
:math:`u_{min} \le u_c + u_b \le u_{max}`. The limits matter: where the two rows are nearly
opposed their intersection lies far out and an unbounded min-norm correction grows without
bound from one 2 ms step to the next (a sampled-data instability the stress scenario shows
with ``input_limits=None``); with them such a conflict becomes infeasible and is relaxed.
**Priorities**: the obstacle row
is hard (never relaxed), the input limits (if any) are hard, the region row is the one given
up: when the two rows conflict the policy ``infeasible="relax"`` (default) solves again with an
exact l1 slack on the region row (weight ``relax_weight``), status ``RELAXED``. If the hard
obstacle row itself conflicts with the input limits, the shield raises
:class:`~hcbf_qp.errors.InfeasibleError` naming ``obstacle`` and the limits (``"relax"`` never
relaxes a hard row) or, with ``infeasible="human"``, applies the human's input clipped to the
limits (``FALLBACK``). Never a silent fallback.

Parameters: ``K``, ``C``, ``alpha_max``; options ``gamma`` (1/s, default 2), ``vehicle_radius``
(m, 0.3), ``margin`` (m, 0.05), ``obstacle_radius`` (m, 0.5; the context's
``obstacle_radius`` wins when given), ``input_limits`` (``(lower, upper)`` per axis, m/s,
default the vehicle's 2 m/s on each axis; ``None`` for none), ``infeasible``, ``relax_weight``
(default 1e3) and the circle's. Context: ``obstacle`` and
``obstacle_velocity`` (like the Area B obstacle of the pilot task).

When it helps: safety that does not depend on the operator squeezing the gripper in time; the
operator keeps authority everywhere except where it would hit the obstacle.
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
from hcbf_qp.formulations.circle import Circle

from hcbf_qp import region
from hcbf_qp.barrier import SymbolicBarrier
from hcbf_qp.formulation import Context, FastZeroing, option_choice, option_float, option_pair
from hcbf_qp.shield import POLICIES


def h_obstacle(x: Any, p_o: Any, r_safe: Any) -> Any:
    r""":math:`\\|x - p_o\\|^2 - r^2` (CasADi)."""
    return ca.sumsqr(x - p_o) - r_safe**2


class MovingObstacle(Circle):
    """The paper's circle (relaxable) plus a hard zeroing barrier around a moving obstacle."""

    name = "obstacle"
    defaults: ClassVar[dict[str, Any]] = {
        **Circle.defaults,
        "gamma": 2.0,
        "vehicle_radius": 0.3,
        "margin": 0.05,
        "obstacle_radius": 0.5,
        "input_limits": ((-2.0, -2.0), (2.0, 2.0)),
        "infeasible": "relax",
        "relax_weight": 1e3,
    }

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """Positive ``gamma``, non-negative radii, limits as pairs, a known policy."""
        options["gamma"] = option_float("gamma", options["gamma"], positive=True)
        for k in ("vehicle_radius", "margin", "obstacle_radius"):
            options[k] = option_float(k, options[k], nonnegative=True)
        lim = options["input_limits"]
        if lim is not None:
            lo, hi = lim
            options["input_limits"] = (
                option_pair("lower", lo, positive=False),
                option_pair("upper", hi, positive=False),
            )
        option_choice("infeasible", options["infeasible"], POLICIES)
        options["relax_weight"] = option_float("relax_weight", options["relax_weight"], positive=True)
        return super().validate(options)

    @property
    def row_count(self) -> int:
        """Two rows: region and obstacle."""
        return 2

    @property
    def needs(self) -> tuple[str, ...]:
        """The obstacle (and ``u_h`` for the ``"human"`` policy)."""
        return ("obstacle",) + (("u_h",) if self.options["infeasible"] == "human" else ())

    def guaranteed_speed(self, v_max: float) -> float:
        """``v_max``, or the smallest limit magnitude when limits are set."""
        lim = self.options["input_limits"]
        if lim is None:
            return v_max
        return min(v_max, *(-a for a in lim[0]), *lim[1])

    def barriers(self) -> list[Any]:
        """The circle's row (``region``) and the zeroing row (``obstacle``)."""
        o = {k: self.options[k] for k in ("activation", "sign_of_zero", "use_J")}
        law = self.region_law(region.circle(self.dynamics, name="region"), **o)
        h = SymbolicBarrier(
            h_obstacle, self.dynamics, {"p_o": self.n, "r_safe": 1}, constant=("r_safe",), name="obstacle"
        )
        return [law, FastZeroing(h, self.options["gamma"])]

    def shield_options(self) -> dict[str, Any]:
        """Obstacle hard, region relaxable, the policy and the limits."""
        o = self.options
        return {
            "hard": ("obstacle",),
            "infeasible": o["infeasible"],
            "relax_weight": o["relax_weight"],
            "input_limits": o["input_limits"],
        }

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre, radius, obstacle position and safety radius; rates of the centre, radius, obstacle."""
        o = self.options
        ro = o["obstacle_radius"] if ctx.obstacle_radius is None else ctx.obstacle_radius
        r_safe = float(ro) + o["vehicle_radius"] + o["margin"]
        return (
            {"x_h": ctx.x_h, "alpha": ctx.alpha, "p_o": ctx.obstacle, "r_safe": r_safe},
            {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot, "p_o": ctx.obstacle_velocity},
        )


FORMULATION = MovingObstacle

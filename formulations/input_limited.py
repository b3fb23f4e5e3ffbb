r"""The paper's law under asymmetric per-axis limits on the applied input (the vehicle's top speed).

The shield

.. math::

    \min_{u_b}\|u_b\|^2\quad\text{s.t.}\quad w^\top u_b \le q - i - j[\text{active}],\qquad
    u_{min} \le u_c + u_b \le u_{max}

(the circle's row, eqs. 6-10, and box limits per axis, e.g. a thruster faster forward than
back). The limits are always hard. When the row and the limits conflict (the law asks for more
speed than the vehicle has) the infeasibility **policy is explicit** (option ``infeasible``):

* ``"relax"`` (default): the region row gets a slack with the exact l1 penalty
  ``relax_weight`` per unit of violation; the limits hold, the row is violated by exactly the
  reported slack (as little as the limits force); status ``RELAXED``;
* ``"human"``: the human's input (context ``u_h``), clipped to the limits; status ``FALLBACK``;
* ``"raise"``: :class:`~hcbf_qp.errors.InfeasibleError` naming the row and the limits.

Parameters: ``K``, ``C``, ``alpha_max``; options ``lower``, ``upper`` (m/s per axis, default
(-1.2, -1.6) and (2.0, 1.6)), ``infeasible``, ``relax_weight`` (default 1e4) and the circle's.

When it helps: a real vehicle cannot follow the unbounded law; this makes the limit part of the
problem (the law's correction is chosen knowing it) instead of a saturation after it. The
vehicle is guaranteed :math:`\min(|u_{min}|, u_{max})` in every direction, which is what the
contraction limit may count on.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hcbf_qp.formulations.circle import Circle

from hcbf_qp.errors import OutOfRangeError
from hcbf_qp.formulation import option_choice, option_float, option_pair
from hcbf_qp.shield import POLICIES


class InputLimited(Circle):
    """The paper's circle law with asymmetric per-axis input limits and an explicit infeasibility policy."""

    name = "input_limited"
    defaults: ClassVar[dict[str, Any]] = {
        **Circle.defaults,
        "lower": (-1.2, -1.6),
        "upper": (2.0, 1.6),
        "infeasible": "relax",
        "relax_weight": 1e4,
    }

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """Limits with ``lower < 0 < upper`` per axis, a policy of :data:`hcbf_qp.shield.POLICIES`."""
        lo = option_pair("lower", options["lower"], positive=False)
        hi = option_pair("upper", options["upper"], positive=False)
        if not all(a < 0.0 < b for a, b in zip(lo, hi)):
            raise OutOfRangeError(
                "lower, upper", (lo, hi), "lower < 0 < upper on every axis (u = 0 admissible)"
            )
        options["lower"], options["upper"] = lo, hi
        option_choice("infeasible", options["infeasible"], POLICIES)
        options["relax_weight"] = option_float("relax_weight", options["relax_weight"], positive=True)
        return super().validate(options)

    def barriers(self) -> list[Any]:
        """The circle's row (named ``region``)."""
        from hcbf_qp import region

        o = {k: self.options[k] for k in ("activation", "sign_of_zero", "use_J")}
        return [self.region_law(region.circle(self.dynamics, name="region"), **o)]

    def shield_options(self) -> dict[str, Any]:
        """The limits, the policy and its weight."""
        o = self.options
        return {
            "input_limits": (o["lower"], o["upper"]),
            "infeasible": o["infeasible"],
            "relax_weight": o["relax_weight"],
        }

    @property
    def needs(self) -> tuple[str, ...]:
        """``u_h`` for the ``"human"`` policy."""
        return ("u_h",) if self.options["infeasible"] == "human" else ()

    def guaranteed_speed(self, v_max: float) -> float:
        r""":math:`\\min(v_{max}, |u_{min}|, u_{max})` (m/s)."""
        return min(v_max, *(-a for a in self.options["lower"]), *self.options["upper"])


FORMULATION = InputLimited

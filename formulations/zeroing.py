r"""The standard zeroing CBF on the circle: :math:`h = \alpha^2 - s`, :math:`\dot h \ge -\gamma h`.

.. math::

    h = \alpha^2 - \|x_h - x_a\|^2,\qquad
    -L_g h\,u_b \le L_f h + L_g h\,u_c + \frac{\partial h}{\partial x_h}\dot x_h
    + \frac{\partial h}{\partial\alpha}\dot\alpha + \gamma h

(one row, min-norm: the textbook CBF-QP, Ames et al.). Inside it lets the vehicle approach the
boundary at :math:`\dot h = -\gamma h`; outside (:math:`h < 0`) it brings the vehicle back with
:math:`h` recovering like :math:`e^{-\gamma t}`: no human-centred switch, no :math:`J`, no
authority factor :math:`\alpha/\alpha_{max}`. ``K`` and ``C`` are not used.

Parameters: ``alpha_max`` (m); option ``gamma`` (1/s, default 1: near the boundary the vehicle
may approach it at about :math:`\gamma\delta`, the paper's law with K = 2 at
:math:`\alpha/\alpha_{max} \approx 0.8` at about :math:`0.8\delta`).

When it helps: the baseline that shows what the paper's barrier shape (:math:`s^3/l^2`) and its
outside branch change against the standard construction.
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from hcbf_qp._validate import as_float
from hcbf_qp.barrier import SymbolicBarrier
from hcbf_qp.errors import OutOfRangeError
from hcbf_qp.formulation import Context, FastZeroing, Formulation, circle_excursion, option_float


def h_disc(x: Any, x_h: Any, alpha: Any) -> Any:
    r""":math:`\\alpha^2 - \\|x_h - x\\|^2` (CasADi)."""
    return alpha**2 - ca.sumsqr(x_h - x)


class Zeroing(Formulation):
    r"""The textbook zeroing CBF :math:`h = \alpha^2 - \|x_h - x_a\|^2`, :math:`\dot h \ge -\gamma h`."""

    name = "zeroing"
    n = 2
    defaults: ClassVar[dict[str, Any]] = {"gamma": 1.0}

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``gamma > 0``."""
        options["gamma"] = option_float("gamma", options["gamma"], positive=True)
        return options

    def barriers(self) -> list[Any]:
        """One zeroing row."""
        h = SymbolicBarrier(h_disc, self.dynamics, {"x_h": self.n, "alpha": 1}, name=self.name)
        return [FastZeroing(h, self.options["gamma"])]

    @property
    def boundary_gain(self) -> None:
        """``None``: the region is the circle (the paper's derived contraction limit)."""
        return None

    def excursion(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> Any:
        r""":math:`\|x_a - x_h\| - \alpha` (m): the circle."""
        return circle_excursion(x_a, x_h, alpha)

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre and radius, with their rates.

        Raises
        ------
        OutOfRangeError
            ``alpha < 0`` or ``alpha > alpha_max`` (as the paper's circle refuses them).
        """
        alpha = ctx.alpha
        if not (type(alpha) is float and 0.0 <= alpha <= self.alpha_max):
            alpha = as_float("alpha", alpha, nonnegative=True)
            if alpha > self.alpha_max:
                raise OutOfRangeError("alpha", ctx.alpha, f"alpha <= alpha_max = {self.alpha_max!r}")
        return {"x_h": ctx.x_h, "alpha": alpha}, {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot}


FORMULATION = Zeroing

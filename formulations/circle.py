r"""The paper's circle: Sato & Wada (IFAC 2025), eqs. 6-10.

.. math::

    s = \|x_h - x_a\|^2,\qquad l = \alpha^2 - s,\qquad
    B = \begin{cases} s^3/l^2 & l > 0\\ s & l \le 0\end{cases}

and the law of eqs. 8-10 as one shield row :math:`w^\top u_b \le q - i - j[\text{active}]`
(the scaled form of :mod:`hcbf_qp.region`), whose min-norm solution is eq. 9: equal to
:func:`hcbf_qp.paper.proposed_law` to rounding (only the summation order of :math:`I` differs).

Parameters: ``K`` (1/s), ``C`` (m^2/s), ``alpha_max`` (m); options ``activation``
(``"as_printed"``: switch on :math:`I > Q`; ``"offset"``: on :math:`I + J > Q`),
``sign_of_zero`` (0 or -1) and ``use_J`` (include eq. 10's :math:`J`).

When it helps: the reference every other formulation is compared with; one row and no limits,
so the closed form solves it exactly (about 5 us per step through the shield).
"""

from __future__ import annotations

from typing import Any, ClassVar

from hcbf_qp import paper, region
from hcbf_qp.formulation import Context, Formulation, option_bool, option_choice


class Circle(Formulation):
    """The paper's circular region of radius alpha around x_h with the law of eqs. 6-10."""

    name = "circle"
    n = 2
    defaults: ClassVar[dict[str, Any]] = {"activation": "as_printed", "sign_of_zero": 0.0, "use_J": True}

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """The switches of :func:`hcbf_qp.paper.proposed_law`."""
        option_choice("activation", options["activation"], paper.ACTIVATIONS)
        options["use_J"] = option_bool("use_J", options["use_J"])
        return options

    def barriers(self) -> list[Any]:
        r"""One row: the paper's law on :math:`s = \|x_h - x_a\|^2`."""
        return [self.region_law(region.circle(self.dynamics, name=self.name), **self.options)]

    @property
    def boundary_gain(self) -> None:
        """``None``: the paper's derived contraction limit is exact for the circle."""
        return None

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre and radius, with their rates."""
        return {"x_h": ctx.x_h, "alpha": ctx.alpha}, {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot}


FORMULATION = Circle

r"""The paper's law without :math:`J`: eq. 9 with the offset :math:`I - Q` only.

.. math::

    u_b = -\frac{I - Q}{L_g B\,L_g B^\top}\,L_g B^\top\quad (I > Q),\qquad u_b = 0\quad (I \le Q)

on the paper's circle (:math:`s = \|x_h - x_a\|^2`, eqs. 6-8). Inside the region this is the
paper's law exactly (:math:`J = 0` there); outside, without the Sontag-type term
:math:`J = \sqrt{I^2 + \|L_g B\|^4}` of eq. 10, it only holds
:math:`\dot B \le -(\alpha/\alpha_{max})(K B + C)` instead of the stronger
:math:`\dot B = -(\alpha/\alpha_{max})(KB + C) - J` (eq. 13).

Parameters: ``K``, ``C``, ``alpha_max``; options as ``circle`` (``use_J`` is fixed to False).

When it helps: the ablation that shows what :math:`J` buys: how fast a vehicle that is outside
(manual mode, :math:`\alpha \to 0`) is brought back to the operator's point, and the effort it costs.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hcbf_qp.formulations.circle import Circle


class CircleNoJ(Circle):
    """The paper's circle and law of eqs. 6-9 without the Sontag-type term J of eq. 10."""

    name = "circle_no_j"
    defaults: ClassVar[dict[str, Any]] = {"activation": "as_printed", "sign_of_zero": 0.0}

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """As the circle, with ``use_J=False``."""
        return super().validate({**options, "use_J": False})


FORMULATION = CircleNoJ

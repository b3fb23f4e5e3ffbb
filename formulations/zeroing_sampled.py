r"""The zeroing CBF on the circle with the sampled-data margin: :math:`\dot h \ge -\gamma h + \nu`.

.. math::

    h = \alpha^2 - \|x_h - x_a\|^2,\qquad
    -L_g h\,u_b \le L_f h + L_g h\,u_c + \frac{\partial h}{\partial x_h}\dot x_h
    + \frac{\partial h}{\partial\alpha}\dot\alpha + \gamma h - \nu,\qquad \nu = \Delta t\,M,

the ``zeroing`` row wrapped in :class:`hcbf_qp.sampled.SampledMargin`: :math:`M` bounds the change
of the row's residual :math:`\psi = \dot h + \gamma h` over one sample (Breeden, Garg & Panagou
2022), so the continuous condition holds at every instant of the step and not only at its start.
``bound="analytic"`` (default) uses the rigorous :func:`hcbf_qp.sampled.circle_zeroing_bound`;
``"estimate"`` the general first-order estimate from the row's own gradients (what any row source
gets). Then, for a step whose applied input is within ``input_bound``,
:math:`h(t) \ge (1 - \gamma (t - t_k))\,h_k \ge 0` over the step: from inside, the next sample is
inside.

Parameters: ``alpha_max`` (m); options ``gamma`` (1/s, default 1), ``dt`` (s, default 2 ms),
``input_bound`` (m/s, default 2: the pilot's top speed), ``bound`` (``"analytic"`` or
``"estimate"``).

When it helps: the sampled-data margin as a general option, shown on the textbook row: what it
costs (a row tightened by :math:`\nu`) and what it buys (no leak of one step of motion).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from hcbf_qp.formulations.zeroing import Zeroing

from hcbf_qp.discrete import check_period
from hcbf_qp.formulation import option_choice, option_float
from hcbf_qp.sampled import SampledMargin, circle_zeroing_bound


class ZeroingSampled(Zeroing):
    """The zeroing CBF on the circle with a sampled-data margin nu = dt M on its row."""

    name = "zeroing_sampled"
    defaults: ClassVar[dict[str, Any]] = {"gamma": 1.0, "dt": 0.002, "input_bound": 2.0, "bound": "analytic"}

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``gamma > 0``, ``dt > 0``, ``input_bound > 0``, ``bound`` in (analytic, estimate)."""
        options["dt"] = check_period("dt", options["dt"])
        options["input_bound"] = option_float("input_bound", options["input_bound"], positive=True)
        option_choice("bound", options["bound"], ("analytic", "estimate"))
        return super().validate(options)

    def barriers(self) -> list[Any]:
        """The zeroing row, wrapped."""
        (row,) = super().barriers()
        o = self.options
        bound = None
        if o["bound"] == "analytic":
            bound = circle_zeroing_bound(o["input_bound"], gamma=o["gamma"], dt=o["dt"])
        return [SampledMargin(row, dt=o["dt"], input_bound=o["input_bound"], bound=bound)]

    def shield_options(self) -> dict[str, Any]:
        r"""Box limits :math:`|u_k| \le U/\sqrt{n}` (so :math:`\|u\| \le U`, covered); relax."""
        v = self.options["input_bound"] / math.sqrt(self.n)
        return {"input_limits": ([-v] * self.n, [v] * self.n), "infeasible": "relax"}

    @property
    def row_count(self) -> int:
        """One row (and the box)."""
        return 1

    def supports(self, backend: str) -> bool:
        """Every QP backend (the box rules out the closed form).

        Parameters
        ----------
        backend : str
            A backend name.
        """
        return backend != "closed_form"

    def guaranteed_speed(self, v_max: float) -> float:
        r""":math:`\min(v_{max}, U/\sqrt{n})`: the box's speed in every direction.

        Parameters
        ----------
        v_max : float
            The vehicle's top speed (m/s).
        """
        return min(float(v_max), self.options["input_bound"] / math.sqrt(self.n))


FORMULATION = ZeroingSampled

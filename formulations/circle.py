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

import numpy as np

from hcbf_qp import paper, region
from hcbf_qp._validate import as_array
from hcbf_qp.formulation import Context, Formulation, option_bool, option_choice

# the law's switch of eq. 9: ``intervenes`` once the results' names are aligned (issue 15 item 4),
# ``active`` before (its deprecated alias there); looked up once, not per step
_INTERVENES = "intervenes" if hasattr(paper.LawResult, "intervenes") else "active"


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

    @property
    def has_fast_step(self) -> bool:
        """``True`` for the circle itself: its fast step is the paper's closed form.

        ``False`` for a subclass (it may change the rows; it opts in by overriding this).
        """
        return type(self) is Circle

    def fast_step(self, ctx: Context) -> tuple[list[float], bool]:
        """:func:`hcbf_qp.paper.proposed_law` on the context's floats (its 2-D fast path, ~2 us).

        Bit for bit the paper's reference law (eqs. 6-10 as printed), with this formulation's
        ``K``, ``C``, ``alpha_max`` and switches.

        Parameters
        ----------
        ctx : Context
            The step's context (``x_a``, ``x_h``, ``xh_dot``, ``alpha``, ``alpha_dot``, ``u_c``).
        """
        o = self.options
        r = paper.proposed_law(
            x_a=ctx.x_a,
            x_h=ctx.x_h,
            alpha=ctx.alpha,
            alpha_dot=ctx.alpha_dot,
            xh_dot=ctx.xh_dot,
            u_c=ctx.u_c,
            K=self.K,
            C=self.C,
            alpha_max=self.alpha_max,
            activation=o["activation"],
            sign_of_zero=o["sign_of_zero"],
            use_J=o["use_J"],
        )
        return r.u_b.tolist(), getattr(r, _INTERVENES)

    def fast_excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        r""":math:`\|x_a - x_h\| - \alpha` (m), shape (N,), with ``numpy.hypot`` (the reference route's).

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Radii (m).
        """
        xa = as_array("x_a", x_a, (None, 2))
        xh = as_array("x_h", x_h, (xa.shape[0], 2))
        al = as_array("alpha", alpha, (xa.shape[0],))
        return np.hypot(xa[:, 0] - xh[:, 0], xa[:, 1] - xh[:, 1]) - al

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre and radius, with their rates."""
        return {"x_h": ctx.x_h, "alpha": ctx.alpha}, {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot}


FORMULATION = Circle

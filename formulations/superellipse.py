r"""A superellipse: the p-norm region, p = 2 the circle (or ellipse), large p close to a box.

With :math:`(u, v)` the offset :math:`x_a - x_h` in axes rotated by :math:`\psi` (as ``ellipse``),

.. math::

    s = \Bigl(\Bigl|\frac{u}{a_x}\Bigr|^p + \Bigl|\frac{v}{a_y}\Bigr|^p\Bigr)^{2/p},\qquad
    \text{region } s < \alpha^2 \iff \|(u/a_x, v/a_y)\|_p < \alpha,

and the paper's construction and law on it. :math:`s` is :math:`C^1` (for :math:`p \ge 2`
also :math:`C^2` away from the centre) and homogeneous of degree 2 like the circle's; at the
centre it is 0 with gradient 0 (guarded, so no 0/0). :math:`p = 2` with equal axes is the
circle, :math:`p \to \infty` the box :math:`\max(|u|/a_x, |v|/a_y) < \alpha` with its corners
rounded.

Parameters: ``K``, ``C``, ``alpha_max``; options ``p`` (:math:`2 \le p \le 64`, default 4),
``axes`` (default (1, 1)), ``rotate`` (default False), ``angle``, ``driven``, ``min_ratio``
(as ``ellipse``).

When it helps: a lane-like, box-shaped tolerance (large p) with the paper's smooth law; the
corners reach :math:`2^{1/2 - 1/p}` times farther than the sides, so the boundary gain (and the
contraction limit) grows with p.
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
from hcbf_qp.formulations.ellipse import Ellipse

from hcbf_qp.barrier import guard
from hcbf_qp.errors import OutOfRangeError


class Superellipse(Ellipse):
    """The p-norm region ||(u/a_x, v/a_y)||_p < alpha (p = 2: ellipse; large p: a rounded box)."""

    name = "superellipse"
    defaults: ClassVar[dict[str, Any]] = {
        "p": 4.0,
        "axes": (1.0, 1.0),
        "rotate": False,
        "angle": 0.0,
        "driven": False,
        "min_ratio": 0.05,
    }

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``2 <= p <= 64`` and the ellipse's options."""
        p = options["p"]
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 2.0 <= float(p) <= 64.0:
            raise OutOfRangeError("p", p, "a number with 2 <= p <= 64")
        options["p"] = float(p)
        self.p = options["p"]
        return super().validate(options)

    def shape(self, x_a: Any, x_h: Any, axes: Any, phi: Any) -> Any:
        """:math:`(|u/a_x|^p + |v/a_y|^p)^{2/p}`, guarded at the centre."""
        e = x_a - x_h
        c, s = ca.cos(phi), ca.sin(phi)
        u = c * e[0] + s * e[1]
        v = -s * e[0] + c * e[1]
        p = self.p
        N = ca.fabs(u / axes[0]) ** p + ca.fabs(v / axes[1]) ** p
        return ca.if_else(N > 0, guard(N > 0, N, 1.0) ** (2.0 / p), 0.0)

    @property
    def boundary_gain(self) -> float:
        r"""The corner's reach :math:`2^{1/2 - 1/p}\max(a_x, a_y)` (1 when driven)."""
        return 1.0 if self.options["driven"] else 2.0 ** (0.5 - 1.0 / self.p) * max(self.options["axes"])


FORMULATION = Superellipse

r"""An ellipse with per-axis radii, optionally rotated to the path tangent.

With the offset :math:`e = x_a - x_h` seen in axes rotated by :math:`\psi`,
:math:`(u, v) = (e_0\cos\psi + e_1\sin\psi,\ -e_0\sin\psi + e_1\cos\psi)`,

.. math::

    s = \Bigl(\frac{u}{a_x}\Bigr)^2 + \Bigl(\frac{v}{a_y}\Bigr)^2,\qquad
    \text{region } s < \alpha^2:\ \text{radii } a_x\alpha \text{ (along) and } a_y\alpha \text{ (across)},

and the paper's construction and law on it (:mod:`hcbf_qp.region`, eqs. 6-10 with
:math:`\theta = (a_x, a_y, \psi)`; a rotating or reshaped region enters :math:`I` through
:math:`\partial s/\partial\theta\,\dot\theta`, exactly like a moving centre).

Parameters: ``K``, ``C``, ``alpha_max``; options

* ``axes = (a_x, a_y)``: the radii per unit :math:`\alpha` (default (1.25, 0.8), about the
  circle's area); equal axes give the circle of radius :math:`a\alpha`;
* ``rotate``: :math:`\psi` is the path tangent at the centre (context ``path_angle``,
  ``path_rate``; default True); otherwise the constant ``angle`` (rad, default 0);
* ``driven``: the operator drives both radii (context ``alpha_axes`` = :math:`(\alpha_x,
  \alpha_y)` m and their rates); then :math:`\alpha = \max(\alpha_x, \alpha_y)` and
  :math:`a_k = \max(\alpha_k / \alpha, r_{min})` (rates by the quotient rule; ``min_ratio``
  :math:`r_{min}` = 0.05 keeps the ellipse from degenerating to a segment), ``axes`` and the
  context's ``alpha`` are not used.

When it helps: more freedom along the path than across it, so the automation may cut less of
a corner and the operator's lateral authority engages sooner. Its boundary moves at up to
:math:`\max(a_x, a_y)|\dot\alpha|` (the :attr:`boundary_gain` the contraction limit divides by).
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
import numpy as np

from hcbf_qp.formulation import (
    Context,
    Formulation,
    option_bool,
    option_float,
    option_pair,
)
from hcbf_qp.region import Region


def s_ellipse(x_a: Any, x_h: Any, axes: Any, phi: Any) -> Any:
    """The region function :math:`(u/a_x)^2 + (v/a_y)^2` (CasADi)."""
    e = x_a - x_h
    c, s = ca.cos(phi), ca.sin(phi)
    u = c * e[0] + s * e[1]
    v = -s * e[0] + c * e[1]
    return (u / axes[0]) ** 2 + (v / axes[1]) ** 2


class Ellipse(Formulation):
    """An ellipse of radii a_x alpha, a_y alpha, optionally rotated to the path tangent."""

    name = "ellipse"
    n = 2
    defaults: ClassVar[dict[str, Any]] = {
        "axes": (1.25, 0.8), "rotate": True, "angle": 0.0, "driven": False, "min_ratio": 0.05,
    }
    p = 2.0  # the norm of the region (superellipse overrides it)

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``axes`` positive, ``rotate``/``driven`` bools, ``angle`` finite."""
        options["axes"] = option_pair("axes", options["axes"])
        options["rotate"] = option_bool("rotate", options["rotate"])
        options["driven"] = option_bool("driven", options["driven"])
        options["angle"] = option_float("angle", options["angle"])
        options["min_ratio"] = option_float("min_ratio", options["min_ratio"], positive=True)
        return options

    def shape(self, x_a: Any, x_h: Any, axes: Any, phi: Any) -> Any:
        """The region function of this shape."""
        return s_ellipse(x_a, x_h, axes, phi)

    def barriers(self) -> list[Any]:
        """One row: the paper's law on the (rotated) ellipse."""
        o = self.options
        const = [k for k, varies in (("axes", o["driven"]), ("phi", o["rotate"])) if not varies]
        reg = Region(self.shape, self.dynamics, theta={"axes": 2, "phi": 1}, constant=const, name=self.name)
        return [self.region_law(reg)]

    @property
    def needs(self) -> tuple[str, ...]:
        """``path`` when rotated, ``alpha_axes`` when driven."""
        o = self.options
        return (("path",) if o["rotate"] else ()) + (("alpha_axes",) if o["driven"] else ())

    @property
    def boundary_gain(self) -> float:
        """The largest radius per unit alpha (1 when driven: each radius has its own rate)."""
        return 1.0 if self.options["driven"] else max(self.options["axes"])

    def _driven(self, ctx: Context) -> tuple[float, float, list[float], list[float]]:
        """``alpha = max(alpha_x, alpha_y)``, its rate, ``axes = alpha_k / alpha`` and their rates.

        A ratio is floored at ``min_ratio`` (rate 0 there): a zero radius next to a positive one
        is a degenerate ellipse (``s`` infinite off its axis).
        """
        (ax, ay), (dx, dy) = ctx.alpha_axes, ctx.alpha_axes_dot  # type: ignore[misc]
        al, ad = (float(ax), float(dx)) if ax >= ay else (float(ay), float(dy))
        if al <= 0.0:
            return 0.0, 0.0, [1.0, 1.0], [0.0, 0.0]
        lo = self.options["min_ratio"]
        axes, rates = [], []
        for a, d in ((ax, dx), (ay, dy)):
            ratio = a / al
            if ratio <= lo:
                axes.append(lo)
                rates.append(0.0)
            else:
                axes.append(ratio)
                rates.append((d * al - a * ad) / (al * al))
        return al, ad, axes, rates

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre, size, axes and angle (the path tangent when rotated), with the varying rates."""
        o = self.options
        rates: dict[str, Any] = {"x_h": ctx.xh_dot}
        if o["driven"]:
            alpha, rates["alpha"], axes, rates["axes"] = self._driven(ctx)
        else:
            alpha, rates["alpha"], axes = ctx.alpha, ctx.alpha_dot, list(o["axes"])
        if o["rotate"]:
            phi = ctx.path_angle
            rates["phi"] = ctx.path_rate
        else:
            phi = o["angle"]
        return {"x_h": ctx.x_h, "alpha": alpha, "axes": axes, "phi": phi}, rates

    def excursion(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> np.ndarray:
        """Euclidean distance outside the (super)ellipse (m; inside a lower bound of the depth)."""
        from hcbf_qp.formulations.superellipse import superellipse_excursion  # p = 2 is its case

        u, v, al, axes = self._local(x_a, x_h, alpha, fields)
        return superellipse_excursion(u, v, al, axes, self.p)

    def feature_size(self, alpha: Any, **fields: Any) -> np.ndarray:
        r"""The boundary's smallest radius of curvature (m): :math:`\alpha\min(a)^2/\max(a)` for p = 2."""
        if self.options["driven"]:
            radii = np.asarray(fields["alpha_axes"], dtype=float)
            big = radii.max(axis=1)
            small = np.maximum(radii.min(axis=1), self.options["min_ratio"] * big)
            return big * self._unit_radius(small / np.where(big > 0, big, 1.0))
        a = self.options["axes"]
        return np.asarray(alpha, dtype=float) * self._unit_radius(np.array([min(a) / max(a)]))[0] * max(a)

    def _unit_radius(self, ratio: np.ndarray) -> np.ndarray:
        """Smallest radius of curvature of the shape with axes (1, ratio)."""
        if self.p == 2.0:
            return ratio**2
        from hcbf_qp.formulations.superellipse import superellipse_min_curvature_radius

        cache = self.__dict__.setdefault("_rc_cache", {})
        out = np.empty(len(ratio))
        for k, r in enumerate(np.round(ratio, 3)):
            if r not in cache:
                cache[r] = superellipse_min_curvature_radius((1.0, max(float(r), 1e-3)), self.p)
            out[k] = cache[r]
        return out

    def inside(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> np.ndarray:
        r""":math:`\|(u/a_x, v/a_y)\|_p < \alpha` (cheap: no distance search)."""
        u, v, al, axes = self._local(x_a, x_h, alpha, fields)
        ax = np.broadcast_to(np.asarray(axes, dtype=float), (len(u), 2))
        au = np.abs(u) / ax[:, 0]
        av = np.abs(v) / ax[:, 1]
        m = np.maximum(au, av)
        safe = np.where(m > 0, m, 1.0)
        return m * ((au / safe) ** self.p + (av / safe) ** self.p) ** (1.0 / self.p) < al

    def _local(self, x_a: Any, x_h: Any, alpha: Any, fields: dict[str, Any]) -> tuple[Any, Any, Any, Any]:
        """Offsets in the region's axes, the size and the axes per state."""
        e = np.asarray(x_a, dtype=float) - np.asarray(x_h, dtype=float)
        psi = fields["path_angle"] if self.options["rotate"] else self.options["angle"]
        c, s = np.cos(psi), np.sin(psi)
        u = c * e[:, 0] + s * e[:, 1]
        v = -s * e[:, 0] + c * e[:, 1]
        if self.options["driven"]:
            radii = np.asarray(fields["alpha_axes"], dtype=float)
            al = radii.max(axis=1)
            axes = np.where(al[:, None] > 0, radii / np.where(al > 0, al, 1.0)[:, None], 1.0)
            axes = np.maximum(axes, self.options["min_ratio"])
        else:
            al = np.asarray(alpha, dtype=float)
            axes = np.asarray(self.options["axes"], dtype=float)
        return u, v, al, axes


FORMULATION = Ellipse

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

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from hcbf_qp.formulations.ellipse import Ellipse

from hcbf_qp.barrier import guard
from hcbf_qp.errors import OutOfRangeError


def _superellipse_polar(phi: np.ndarray, ax: np.ndarray, ay: np.ndarray, p: float) -> np.ndarray:
    """Radius of the unit superellipse ``|x/ax|^p + |y/ay|^p = 1`` in direction ``phi``."""
    c = np.abs(np.cos(phi)) / ax
    s = np.abs(np.sin(phi)) / ay
    if p == 2.0:
        return 1.0 / np.hypot(c, s)
    m = np.maximum(c, s)
    return 1.0 / (m * ((c / m) ** p + (s / m) ** p) ** (1.0 / p))


def superellipse_min_curvature_radius(axes: Sequence[float], p: float) -> float:
    r"""Smallest radius of curvature (m) of :math:`|x/a_x|^p + |y/a_y|^p = 1`.

    For ``p = 2`` the ellipse's :math:`\min(a)^2/\max(a)`; otherwise from the parametrisation
    :math:`x = a_x\cos^{2/p}\tau`, :math:`y = a_y\sin^{2/p}\tau` on a fine grid of the
    first quadrant (the curve is symmetric), to about 1e-6 relative.

    Parameters
    ----------
    axes : (float, float)
        Half-axes :math:`a_x, a_y` (m).
    p : float
        The norm, ``>= 2``.
    """
    ax, ay = float(axes[0]), float(axes[1])
    if p == 2.0:
        return min(ax, ay) ** 2 / max(ax, ay)
    tau = np.linspace(1e-6, math.pi / 2 - 1e-6, 200001)
    q = 2.0 / p
    c, s = np.cos(tau), np.sin(tau)
    x = ax * c**q
    y = ay * s**q
    # analytic derivatives of the parametrisation
    x1 = -ax * q * c ** (q - 1) * s
    y1 = ay * q * s ** (q - 1) * c
    x2 = ax * q * ((q - 1) * c ** (q - 2) * s * s - c**q)
    y2 = ay * q * ((q - 1) * s ** (q - 2) * c * c - s**q)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        kap = np.abs(x1 * y2 - y1 * x2) / (x1 * x1 + y1 * y1) ** 1.5
    kap = kap[np.isfinite(kap)]
    del x, y
    return float(1.0 / kap.max())


def superellipse_excursion(u: Any, v: Any, alpha: Any, axes: Any = (1.0, 1.0), p: float = 2.0) -> np.ndarray:
    r"""Distance outside the region :math:`|u/(a_x\alpha)|^p + |v/(a_y\alpha)|^p < 1` (m).

    ``u, v`` are the offsets of the vehicle from the centre in the region's own axes. Outside,
    the exact Euclidean distance to the boundary (the nearest boundary point found by a polar
    search refined twice, to about 1e-9 m); inside (``<= 0``) the lower bound
    :math:`-(\alpha - \rho)\min(a_x, a_y)` of the depth, with :math:`\rho` the scaled p-norm.
    ``p = 2`` is an ellipse; ``p = 2`` with equal axes the circle.

    Parameters
    ----------
    u, v : array_like, shape (N,)
        Offsets along and across the region's axes (m).
    alpha : array_like, shape (N,) or float
        Region size (m).
    axes : array_like, shape (2,) or (N, 2)
        Radii per unit alpha.
    p : float
        The norm, ``>= 2``.
    """
    U = np.atleast_1d(np.asarray(u, dtype=float))
    V = np.atleast_1d(np.asarray(v, dtype=float))
    al = np.broadcast_to(np.asarray(alpha, dtype=float), U.shape)
    A = np.asarray(axes, dtype=float)
    axv = np.broadcast_to(A[..., 0], U.shape)
    ayv = np.broadcast_to(A[..., 1], U.shape)
    au = np.abs(U) / axv
    av = np.abs(V) / ayv
    mx = np.maximum(au, av)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(
            mx > 0.0,
            mx * ((au / np.where(mx > 0, mx, 1.0)) ** p + (av / np.where(mx > 0, mx, 1.0)) ** p) ** (1.0 / p),
            0.0,
        )
    out = -(al - rho) * np.minimum(axv, ayv)
    idx = np.flatnonzero(rho > al)
    if idx.size:
        pu, pv = U[idx], V[idx]
        a, bx, by = al[idx], axv[idx], ayv[idx]
        if p == 2.0 and np.all(bx == by):  # circle: exact in closed form
            out[idx] = np.hypot(pu, pv) - a * bx
        else:
            center = np.arctan2(pv, pu)
            half = np.full(idx.size, math.pi)
            best = center
            for M in (721, 61, 61, 61):
                grid = np.linspace(-1.0, 1.0, M)
                phi = best[:, None] + half[:, None] * grid[None, :]
                r = a[:, None] * _superellipse_polar(phi, bx[:, None], by[:, None], p)
                d2 = (pu[:, None] - r * np.cos(phi)) ** 2 + (pv[:, None] - r * np.sin(phi)) ** 2
                k = np.argmin(d2, axis=1)
                best = phi[np.arange(idx.size), k]
                dmin = np.sqrt(d2[np.arange(idx.size), k])
                half = half * 2.0 / (M - 1)
            out[idx] = dmin
    return out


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

r"""Distances to simple regions (vectorised) and the shape-aware contraction limit.

The contraction limit of a general shape
----------------------------------------
The paper limits how fast the (filtered) radius :math:`\beta` may shrink so that a vehicle of
top speed :math:`v_{max}` can keep up (:func:`hcbf_qp.paper.limited_beta_rate`, derived for the
circle). For a region :math:`\{s(x_a, x_h, \theta) < \alpha^2\}` whose boundary point moves at
most :math:`\kappa|\dot\alpha|` along its normal (the formulation's
:attr:`~Formulation.boundary_gain`: the largest radius ratio for an ellipse, the corner's reach
for a superellipse or a box), :func:`limited_rate` uses the conservative

.. math::

    \dot\beta = \max\Bigl(\frac{\alpha - \beta}{\epsilon},\ -\frac{\max(0, v_{max} - \|\dot x_h\|)}
    {\kappa}\Bigr),

and, for the paper's circle (``boundary_gain`` ``None``), the paper's derived rule
(:math:`-\dot\beta \le v_{max} - \hat e^\top\dot x_h`, exact for the circle), bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import paper

__all__ = ["box_excursion", "circle_excursion", "limited_rate"]


def circle_excursion(x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
    r""":math:`\|x_a - x_h\| - \alpha` (m), vectorised over N rows of any dimension.

    Parameters
    ----------
    x_a, x_h : array_like, shape (N, n)
        Vehicle positions and centres (m).
    alpha : array_like, shape (N,)
        Radii (m).
    """
    xa = np.asarray(x_a, dtype=float)
    xh = np.asarray(x_h, dtype=float)
    return np.sqrt(np.sum((xa - xh) ** 2, axis=-1)) - np.asarray(alpha, dtype=float)


def box_excursion(e: Any, radii: Any) -> np.ndarray:
    r"""Distance outside the box :math:`|e_k| \le r_k` (m; ``<= 0`` inside: the smallest margin).

    .. math:: d = \|\max(|e| - r, 0)\|\ \text{outside},\qquad d = \max_k(|e_k| - r_k)\ \text{inside}.

    Parameters
    ----------
    e : array_like, shape (N, n)
        Offsets :math:`x_a - x_h` (m).
    radii : array_like, shape (N, n) or (n,)
        Half-widths (m); ``inf`` for an unbounded axis.
    """
    over = np.abs(np.asarray(e, dtype=float)) - np.asarray(radii, dtype=float)
    pos = np.sqrt(np.sum(np.maximum(over, 0.0) ** 2, axis=-1))
    return np.where(pos > 0.0, pos, np.max(over, axis=-1))


def limited_rate(
    alpha: float,
    beta: float,
    eps: float,
    x_a: Sequence[float],
    x_h: Sequence[float],
    xh_dot: Sequence[float],
    *,
    v_max: float = 2.0,
    gain: float | None = None,
    rule: str = "derived",
    allow_growth: bool = False,
) -> float:
    r"""The filtered radius rate with a shape-aware contraction limit (m/s).

    ``gain`` is the formulation's :attr:`~Formulation.boundary_gain` :math:`\kappa`. ``None``
    (the circle) is :func:`hcbf_qp.paper.limited_beta_rate` (bit for bit, either ``rule``).
    A number is the conservative rule of the module docstring:
    :math:`\dot\beta = \max((\alpha - \beta)/\epsilon, -c)`,
    :math:`c = \max(0, v_{max} - \|\dot x_h\|)/\kappa` (with ``allow_growth`` the clip at 0 is
    dropped, so a centre that outruns the vehicle makes the region grow); ``rule`` does not
    apply (the as-printed rule is the circle's).

    Parameters
    ----------
    alpha : float
        Commanded size (m).
    beta : float
        Filtered size (m).
    eps : float
        Filter time constant (s).
    x_a, x_h, xh_dot : sequence of float
        Vehicle, centre (m) and centre velocity (m/s).
    v_max : float
        The speed the vehicle can reach in every direction (m/s).
    gain : float or None
        :math:`\kappa` (``None``: the circle).
    rule : {"derived", "as_printed"}
        The circle's rule (:func:`hcbf_qp.paper.contraction_limit`).
    allow_growth : bool
        Let a negative limit grow the region.
    """
    if gain is None:
        return paper.limited_beta_rate(
            alpha, beta, eps, x_a, x_h, xh_dot, v_max=v_max, rule=rule, allow_growth=allow_growth  # type: ignore[arg-type]
        )
    raw = (alpha - beta) / eps
    sp = 0.0
    for v in xh_dot:
        sp += v * v
    c = (v_max - math.sqrt(sp)) / gain
    if not allow_growth and c < 0.0:
        c = 0.0
    return max(raw, -c)

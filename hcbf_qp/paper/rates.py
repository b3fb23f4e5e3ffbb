r"""The simulation-side pieces of the paper (Section 3.1).

The low-pass radius rate, the contraction
limit and the filtered radius rate it limits.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from .._validate import as_float, as_float_list, check_choice
from ..errors import NumericalRangeError
from .ranges import _isfinite

__all__ = ["CONTRACTION_RULES", "beta_rate", "contraction_limit", "limited_beta_rate"]

ContractionRule = Literal["derived", "as_printed"]
CONTRACTION_RULES: tuple[str, ...] = ("derived", "as_printed")


def beta_rate(alpha: Any, beta: Any, eps: Any) -> float:
    r"""Low-pass radius rate :math:`\dot\beta = (\alpha - \beta)/\epsilon` (m/s).

    Parameters
    ----------
    alpha : float
        Radius commanded by the gripper (m), ``>= 0``.
    beta : float
        Filtered radius (m), ``>= 0``.
    eps : float
        Filter time constant (s), ``> 0``.

    Raises
    ------
    NumericalRangeError
        The rate exceeds float64 (``eps`` tiny against ``alpha - beta``).
    """
    a = as_float("alpha", alpha, nonnegative=True)
    b = as_float("beta", beta, nonnegative=True)
    ep = as_float("eps", eps, positive=True)
    rate = (a - b) / ep
    if not _isfinite(rate):
        raise NumericalRangeError(
            "beta_dot = (alpha - beta) / eps", f"eps = {ep!r} is too small for alpha - beta = {a - b!r}"
        )
    return rate


def contraction_limit(
    x_a: Any, x_h: Any, xh_dot: Any, *, v_max: Any = 2.0, rule: ContractionRule = "derived"
) -> float:
    r"""Largest admissible contraction speed :math:`-\dot\beta` of the region (m/s).

    Parameters
    ----------
    x_a, x_h, xh_dot : array_like, shape (n,)
        Vehicle position, region centre (m) and centre velocity (m/s).
    v_max : float
        The vehicle's top speed (m/s), ``> 0``; the paper's 2 m/s.
    rule : {"derived", "as_printed"}
        ``"as_printed"`` is the paper's formula,
        :math:`2 + |\dot x_h|` if :math:`(x_h - x_a)^\top x_h > 0`, else
        :math:`2 - |\dot x_h|`, with ``2`` read as ``v_max``. Its condition
        depends on where the origin is (ambiguity 4). ``"derived"`` (default)
        is the geometric limit: the nearest boundary point closes on the
        vehicle at :math:`-\dot\beta + \hat e^\top\dot x_h` with
        :math:`\hat e = (x_h - x_a)/\|x_h - x_a\|`, which a vehicle of top
        speed :math:`v_{max}` can match while
        :math:`-\dot\beta \le v_{max} - \hat e^\top \dot x_h`. At
        :math:`x_a = x_h` the worst direction is taken:
        :math:`v_{max} - \|\dot x_h\|`.

    Returns
    -------
    float
        The limit; negative when the centre outruns the vehicle (then the
        region must grow for the vehicle to keep up).
    """
    check_choice("rule", rule, CONTRACTION_RULES)
    xa = as_float_list("x_a", x_a)
    n = len(xa)
    xh = as_float_list("x_h", x_h, n)
    xhd = as_float_list("xh_dot", xh_dot, n)
    vm = as_float("v_max", v_max, positive=True)
    e = [h - v for h, v in zip(xh, xa)]
    speed = math.hypot(*xhd)
    if rule == "as_printed":
        cond = 0.0
        for ek, hk in zip(e, xh):
            cond += ek * hk
        return vm + speed if cond > 0.0 else vm - speed
    ne = math.hypot(*e)
    if ne == 0.0:
        return vm - speed
    proj = 0.0
    for ek, vk in zip(e, xhd):
        proj += (ek / ne) * vk
    return vm - proj


def limited_beta_rate(
    alpha: Any,
    beta: Any,
    eps: Any,
    x_a: Any,
    x_h: Any,
    xh_dot: Any,
    *,
    v_max: Any = 2.0,
    rule: ContractionRule = "derived",
    allow_growth: bool = False,
) -> float:
    r"""The filtered radius rate with the contraction limit applied (m/s).

    :math:`\dot\beta = \max\bigl((\alpha - \beta)/\epsilon,\ -c\bigr)` with
    :math:`c =` :func:`contraction_limit`. With ``allow_growth=False``
    (default) a negative limit is clipped to 0: the limit only ever slows a
    contraction, it never inflates the region against the operator. With
    ``allow_growth=True`` a negative limit forces the region to grow at
    :math:`|c|`, which keeps the vehicle inside even when the centre outruns it.

    Parameters
    ----------
    alpha, beta, eps, x_a, x_h, xh_dot, v_max, rule
        As in :func:`beta_rate` and :func:`contraction_limit`.
    allow_growth : bool
        See above.
    """
    # Fast path (the simulator's control loop): floats, 2-D lists/tuples, the derived rule.
    if rule == "derived" and allow_growth is False:
        try:
            a0, a1 = x_a
            h0, h1 = x_h
            v0, v1 = xh_dot
            fast = (
                type(alpha) is float and type(beta) is float and type(eps) is float
                and type(v_max) is float and type(a0) is float and type(a1) is float
                and type(h0) is float and type(h1) is float and type(v0) is float and type(v1) is float
                and alpha >= 0.0 and beta >= 0.0 and eps > 0.0 and v_max > 0.0
                and _isfinite(alpha + beta + eps + v_max + a0 + a1 + h0 + h1 + v0 + v1)
            )
        except (TypeError, ValueError):
            fast = False
        if fast:
            rate = (alpha - beta) / eps
            if not _isfinite(rate):
                return max(beta_rate(alpha, beta, eps), 0.0)  # raises NumericalRangeError
            e0 = h0 - a0
            e1 = h1 - a1
            ne = math.hypot(e0, e1)
            if ne == 0.0:
                c = v_max - math.hypot(v0, v1)
            else:
                proj = (e0 / ne) * v0
                proj += (e1 / ne) * v1
                c = v_max - proj
            return max(rate, -max(c, 0.0))
    rate = beta_rate(alpha, beta, eps)
    c = contraction_limit(x_a, x_h, xh_dot, v_max=v_max, rule=rule)
    if not allow_growth:
        c = max(c, 0.0)
    return max(rate, -c)

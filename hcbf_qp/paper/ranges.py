"""Float64 ranges of the scaled law (:data:`SCALED_RANGE`) and the scalar helpers the law shares.

The saturating products, the barrier's scalar formulas (eqs. 6-7) and the not-a-CBF error, which the
float law, its results and its 50-digit fallback share.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import NotACBFError, OutOfRangeError

__all__ = ["SCALED_RANGE"]

_sqrt = math.sqrt
_isfinite = math.isfinite
_INF = math.inf
# Below/above these, w.w is rescaled before use so subnormal or huge values
# keep full precision (never reached in physical use).
_WW_LO = 1e-280
_WW_HI = 1e280
SCALED_RANGE: tuple[float, float] = (1e-290, 1e290)
"""Open interval in which the scaled quantities ``s`` and ``w.w`` are computed in float64;
outside it (for the circle ``|x_h - x_a|`` below 1e-145 m or above 1e145 m) the law takes the
extended-range decimal path."""
_S_LO, _S_HI = SCALED_RANGE
# Inside, below this ratio r = s/l the scale D = r^2 (3 + 2r) would leave the normal float64
# range (or r itself underflow to 0, e.g. alpha^2 overflowing to l = inf): the law then takes
# the extended-range path, which also decides activity exactly (I = D i need not be negligible
# against Q there). Likewise when alpha / alpha_max underflows with alpha > 0.
_R_LO = 1e-150
_TINY = 2.2250738585072014e-308  # smallest normal float64
_J_LO = 1.5e-154  # below it, J = sqrt(i^2 + (w.w)^2) lost digits to underflow: extended path


def _sign(l: float, sign_of_zero: float) -> float:
    return 1.0 if l > 0.0 else (-1.0 if l < 0.0 else sign_of_zero)


def _smul(a: float, b: float) -> float:
    """``a * b`` with ``0 * inf = 0`` (saturating product for reporting)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _check_sign_of_zero(value: Any) -> float:
    if value in (0, -1) and not isinstance(value, bool):
        return float(value)
    raise OutOfRangeError(
        "sign_of_zero", value, "0 (sign(0) = 0, the standard convention) or -1 (boundary as outside)"
    )


def _barrier_scalars(s: float, l: float, alpha: float) -> tuple[float, float, float, float]:
    """Return ``(B, D, dB_dalpha, r)`` for given ``s``, ``l``, ``alpha`` (saturating)."""
    if l > 0.0:
        if s == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        r = s / l
        rr = r * r
        D = rr * (3.0 + 2.0 * r)
        B = s * rr
        dBda = -4.0 * alpha * (rr * r) if alpha != 0.0 else 0.0
        return B, D, dBda, r
    return s, 1.0, 0.0, 0.0


def _not_a_cbf(x_a: Any) -> NotACBFError:
    return NotACBFError(
        "the law must act (I > Q) but L_g B = 0: no input changes B' at this state "
        f"(x_a={x_a!r}, g^T e = 0); the barrier is not a CBF here"
    )


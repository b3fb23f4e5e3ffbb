"""The law's 50-digit fallback.

The scaled law in decimal arithmetic with an unbounded exponent,
for the states where float64 would underflow or overflow in an intermediate (see :mod:`hcbf_qp.paper`).
"""

from __future__ import annotations

import decimal
import math

import numpy as np

from ..errors import NumericalRangeError
from .ranges import _isfinite, _not_a_cbf
from .results import LawResult, _ExactLawResult

__all__: list[str] = []


def _keep_sign(x: decimal.Decimal) -> float:
    """``float(x)``, but a non-zero value below the float range keeps its sign (as +-5e-324)."""
    v = float(x)
    if v == 0.0 and x != 0:
        return math.copysign(5e-324, float(decimal.Decimal(1).copy_sign(x)))
    return v


def _law_extended(
    xa: list[float],
    xh: list[float],
    xhd: list[float],
    uc: list[float],
    fv: list[float] | None,
    Gl: list[list[float]] | None,
    al: float,
    ad: float,
    K: float,
    C: float,
    am: float,
    sz: float,
    use_J: bool,
    offset: bool,
) -> LawResult:
    """The scaled law in 50-digit decimal arithmetic with an unbounded exponent range.

    Taken only where float64 would underflow or overflow in an intermediate
    (``|x_h - x_a|`` below about 1e-145 m or above 1e145 m, or huge rates): the
    same formulas, exact to far below float64 rounding, so that such inputs still
    get the law's true value (or a :class:`NumericalRangeError` when that value
    itself is not representable), never a NaN or a spurious zero.
    """
    with decimal.localcontext() as ctx:
        ctx.prec = 50
        ctx.Emax = 10**8
        ctx.Emin = -(10**8)
        ctx.traps[decimal.InvalidOperation] = True
        ctx.traps[decimal.DivisionByZero] = True
        Dec = decimal.Decimal
        zero, one, two = Dec(0), Dec(1), Dec(2)
        r = zero
        e = [Dec(h) - Dec(v) for h, v in zip(xh, xa)]
        s = sum((ek * ek for ek in e), zero)
        A = Dec(al)
        l = A * A - s
        dv = [Dec(v) for v in xhd]
        if fv is not None:
            dv = [dk - Dec(fk) for dk, fk in zip(dv, fv)]
        ucd = [Dec(v) for v in uc]
        if Gl is None:
            w = [-two * ek for ek in e]
        else:
            w = [-two * sum((Dec(Gl[r][k]) * e[r] for r in range(len(e))), zero) for k in range(len(uc))]
        i = two * sum((ek * dk for ek, dk in zip(e, dv)), zero) + sum(
            (wk * uk for wk, uk in zip(w, ucd)), zero
        )
        ww = sum((wk * wk for wk in w), zero)
        a = A / Dec(am)
        Kd, Cd = Dec(K), Dec(C)
        if l > 0 and s > 0:
            r = s / l
            t = r / (3 + two * r)
            D = r * r * (3 + two * r)
            q = a * (Kd * (l * t) + Cd / D) + 4 * A * Dec(ad) * t
            j = zero
        elif l > 0:  # s = 0: at the centre, D = 0, certainly inactive
            D, q, j = zero, None, zero
        else:
            D = one
            sg = Dec(-1) if l < 0 else Dec(sz)
            q = sg * (a * (Kd * s + Cd))
            j = max(zero, -sg * (i * i + ww * ww).sqrt()) if use_J else zero
        if q is None:
            active = False
        else:
            active = (i + j > q) if offset else (i > q)
        p = (tuple(float(wk) for wk in w), tuple(uc), al, ad, float(a), K, C)
        qf = math.inf if q is None else float(q)
        if qf == 0.0 and q != 0:
            qf = _keep_sign(q)  # type: ignore[arg-type]
        # l saturates to +-inf where alpha^2 leaves float64 (the law's answer may still be
        # representable); D may underflow to 0, then q = inf as in the float path
        fields = (_keep_sign(s), _keep_sign(l), float(D), float(i), qf, float(j))
        if (
            not all(_isfinite(v) for v in (fields[0], fields[2], fields[3]))
            or math.isnan(qf)
            or not _isfinite(fields[5])
        ):
            raise NumericalRangeError("I, Q or J (eq. 8-10)", "the inputs are too large for float64")
        if fields[2] == 0.0 and l > 0 and s > 0:
            fields = (*fields[:4], math.inf, *fields[5:])  # as the float path: D underflowed
        # the unscaled quantities, exactly (saturating to +-inf, never NaN)
        if l > 0 and s > 0:
            B = s * r * r
            dBda = -4 * A * r * r * r
            Qd = D * q  # type: ignore[operator]
        elif l > 0:
            B = dBda = zero
            Qd = a * Cd
        else:
            B, dBda, Qd = s, zero, q  # type: ignore[assignment]
        exact = (  # float() of a Decimal rounds correctly, to +-inf or +-0 beyond float64
            float(B), float(D * i), float(Qd), float(D * j), float(dBda),
            tuple(float(D * wk) for wk in w), float(D * D * ww),
        )
        if active:
            if ww == 0:
                raise _not_a_cbf(xa)
            c = -((i + j) - q) / ww  # type: ignore[operator]
            ub = [float(c * wk) for wk in w]
            if not all(_isfinite(v) for v in ub):
                raise NumericalRangeError("u_b", "the correction exceeds float64")
            return _ExactLawResult(np.array(ub), True, *fields, p, exact)
        return _ExactLawResult(np.zeros(len(uc)), False, *fields, p, exact)

r"""The path queries and float helpers of the lockstep engine, vectorised over runs.

Each function is the array form of a scalar routine the per-operator loop calls, with the same
arithmetic in the same order, so every element equals the scalar answer bit for bit:

* :class:`PathArrays` ``nearest`` / ``point``: :meth:`Path._nearest` (the hinted nearest point,
  walking to a neighbour while it is nearer) and :meth:`Path._point` (point and tangent at an
  arc length from a hint), one hint per run. The polar angle on an arc is taken with
  :func:`math.atan2` element by element (``numpy.arctan2`` differs from it in about 7 % of
  arguments on AVX-512 builds); ``numpy.sin``, ``numpy.cos``, ``numpy.sqrt`` and ``%`` agree
  with :mod:`math` and are used as they are.
* :func:`py_hypot`: CPython's two-argument :func:`math.hypot` (its scaled, corrected
  ``vector_norm``), which ``numpy.hypot`` (the C library's) is not bit-equal to.
* :func:`pymax`: Python's ``max(a, b)`` (``a`` unless ``b > a``), which differs from
  ``numpy.maximum`` on signed zeros.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .path import Path

__all__ = ["PathArrays", "py_hypot", "pymax"]

_TWO_PI = 2.0 * math.pi
_atan2 = math.atan2


def pymax(a: Any, b: Any) -> np.ndarray:
    """Python's ``max(a, b)`` elementwise: ``b`` where ``b > a``, else ``a``.

    Parameters
    ----------
    a, b : array_like
        Operands (broadcast).
    """
    return np.where(b > a, b, a)


def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = x * 134217729.0
    hi = t - (t - x)
    return hi, x - hi


def _dl_mul(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


def py_hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r"""CPython's ``math.hypot(x, y)`` on arrays, bit for bit.

    Scale by the power of two of the larger magnitude, sum the squares as double-length
    values (Dekker's product, a fast two-sum), take the root and apply one differential
    correction :math:`h \mathrel{+}= (s - h^2) / 2h`, as CPython 3.8+ does. Elements whose
    larger magnitude is subnormal, infinite or NaN are handed to :func:`math.hypot`.

    Parameters
    ----------
    x, y : ndarray
        Same shape, float64.

    Returns
    -------
    ndarray
    """
    ax = np.abs(x)
    ay = np.abs(y)
    mx = np.where(ay > ax, ay, ax)
    _, e = np.frexp(mx)
    scale = np.ldexp(1.0, -e)
    csum = np.ones_like(ax)
    f1 = np.zeros_like(ax)
    f2 = np.zeros_like(ax)
    for v in (ax, ay):
        v = v * scale
        ph, pl = _dl_mul(v, v)
        sh = csum + ph
        sl = ph - (sh - csum)
        csum = sh
        f1 = f1 + pl
        f2 = f2 + sl
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.sqrt(csum - 1.0 + (f1 + f2))
        ph, pl = _dl_mul(-h, h)
        sh = csum + ph
        sl = ph - (sh - csum)
        f1 = f1 + pl
        f2 = f2 + sl
        r = sh - 1.0 + (f1 + f2)
        h = h + r / (2.0 * h)
        out = h / scale
    out = np.where(mx == 0.0, 0.0, out)
    odd = ~((mx >= 2.2250738585072014e-308) & (mx < math.inf)) & (mx != 0.0)
    if odd.any():
        idx = np.flatnonzero(odd)
        out[idx] = [math.hypot(a, b) for a, b in zip(x[idx].tolist(), y[idx].tolist())]
    return out


class PathArrays:
    """A :class:`~hcbf_qp.sim.path.Path`'s packed segments as arrays, queried for many runs.

    Parameters
    ----------
    path : Path
        The path (its packed segments are read, not copied from a second source).
    """

    def __init__(self, path: Path) -> None:
        P = path._p
        self.n = len(P)
        self.length = path.length
        col = list(zip(*P))
        self.is_arc = np.array(col[0], dtype=bool)
        (self.x0, self.y0, self.c, self.s, self.L, self.k, self.S0, self.cx, self.cy,
         self.R, self.psi0, self.sgn, self.sweep) = (np.array(c, dtype=float) for c in col[1:])
        self.S0L = self.S0 + self.L  # P[j][7] + P[j][5], as the scalar loop computes it

    def seg_point(self, j: np.ndarray, sig: np.ndarray) -> tuple[np.ndarray, ...]:
        """Point and unit tangent at local arc length ``sig`` of segments ``j``.

        Parameters
        ----------
        j : ndarray of int
            Segment per element.
        sig : ndarray
            Local arc length (m).
        """
        arc = self.is_arc[j]
        c = self.c[j]
        s = self.s[j]
        px = self.x0[j] + sig * c
        py = self.y0[j] + sig * s
        tx = c
        ty = s
        if arc.any():
            sg = self.sgn[j]
            R = self.R[j]
            psi = self.psi0[j] + sg * sig / R
            cps = np.cos(psi)
            sps = np.sin(psi)
            px = np.where(arc, self.cx[j] + R * cps, px)
            py = np.where(arc, self.cy[j] + R * sps, py)
            tx = np.where(arc, -sg * sps, tx)
            ty = np.where(arc, sg * cps, ty)
        return px, py, tx, ty

    def seg_nearest(self, j: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local arc length of the nearest point of segments ``j`` and the squared distance.

        Parameters
        ----------
        j : ndarray of int
            Segment per element.
        x, y : ndarray
            Query points (m).
        """
        L = self.L[j]
        arc = self.is_arc[j]
        c = self.c[j]
        s = self.s[j]
        sig = (x - self.x0[j]) * c + (y - self.y0[j]) * s
        sig = np.where(sig < 0.0, 0.0, np.where(sig > L, L, sig))
        if arc.any():
            ia = np.flatnonzero(arc)
            ja = j[ia]
            vx = x[ia] - self.cx[ja]
            vy = y[ia] - self.cy[ja]
            r = np.sqrt(vx * vx + vy * vy)
            ang = np.fromiter(map(_atan2, vy.tolist(), vx.tolist()), float, ia.size)
            d = (self.sgn[ja] * (ang - self.psi0[ja])) % _TWO_PI
            sweep = self.sweep[ja]
            La = L[ia]
            sa = np.where(d <= sweep, d * self.R[ja], np.where((d - sweep) < (_TWO_PI - d), La, 0.0))
            sa = np.where(r == 0.0, 0.0, sa)
            sig[ia] = sa
        qx, qy, _, _ = self.seg_point(j, sig)
        dx = x - qx
        dy = y - qy
        return sig, dx * dx + dy * dy

    def nearest(self, x: np.ndarray, y: np.ndarray, hint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hinted nearest points: ``(s, segment)`` per element, as :meth:`Path._nearest`.

        Parameters
        ----------
        x, y : ndarray
            Query points (m).
        hint : ndarray of int
            Segment hint per element.
        """
        j = hint.copy()
        sig, bd = self.seg_nearest(j, x, y)
        walk = np.arange(j.size)
        n = self.n
        while walk.size:
            jw = j[walk]
            sw = sig[walk]
            back = (sw <= 0.0) & (jw > 0)
            fwd = ~back & (sw >= self.L[jw]) & (jw + 1 < n)
            move = back | fwd
            if not move.any():
                break
            walk = walk[move]
            k = np.where(back[move], jw[move] - 1, jw[move] + 1)
            sg, d2 = self.seg_nearest(k, x[walk], y[walk])
            ok = d2 < bd[walk]
            walk = walk[ok]
            j[walk] = k[ok]
            sig[walk] = sg[ok]
            bd[walk] = d2[ok]
        return self.S0[j] + sig, j

    def point(self, s: np.ndarray, hint: np.ndarray) -> tuple[np.ndarray, ...]:
        """Point, unit tangent and segment at arc length ``s`` (clamped), as :meth:`Path._point`.

        Parameters
        ----------
        s : ndarray
            Arc length (m).
        hint : ndarray of int
            Segment hint per element.
        """
        lo = s <= 0.0
        hi = ~lo & (s >= self.length)
        s = np.where(lo, 0.0, np.where(hi, self.length, s))
        j = np.where(lo, 0, np.where(hi, self.n - 1, hint))
        mid = ~(lo | hi)
        while True:
            m = mid & (j > 0) & (s < self.S0[j])
            if not m.any():
                break
            j = np.where(m, j - 1, j)
        while True:
            m = mid & (j < self.n - 1) & (s >= self.S0L[j])
            if not m.any():
                break
            j = np.where(m, j + 1, j)
        x, y, tx, ty = self.seg_point(j, s - self.S0[j])
        return x, y, tx, ty, j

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

__all__ = ["GridProject", "PathArrays", "polar_angle", "py_hypot", "pymax"]

_TWO_PI = 2.0 * math.pi
_atan2 = math.atan2


def polar_angle(vy: np.ndarray, vx: np.ndarray) -> np.ndarray:
    """:func:`math.atan2` elementwise (``numpy.arctan2`` is not bit-equal to it).

    Parameters
    ----------
    vy, vx : ndarray
        Same shape, 1-D.
    """
    return np.fromiter(map(_atan2, vy.tolist(), vx.tolist()), float, vy.size)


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
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return _py_hypot(x, y)


def _py_hypot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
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
        self._T = np.array([[float(v) for v in p] for p in P])

    def _rows(self, j: np.ndarray) -> np.ndarray:
        """The packed segments ``j`` as rows ``(n, 14)``, transposed to ``(14, n)`` (one gather)."""
        return self._T[j].T

    def seg_point(
        self, j: np.ndarray, sig: np.ndarray, G: np.ndarray | None = None
    ) -> tuple[np.ndarray, ...]:
        """Point and unit tangent at local arc length ``sig`` of segments ``j``.

        Parameters
        ----------
        j : ndarray of int
            Segment per element.
        sig : ndarray
            Local arc length (m).
        G : ndarray, optional
            ``self._rows(j)``, if already gathered.
        """
        if G is None:
            G = self._rows(j)
        arc = G[0] != 0.0
        c = G[3]
        s = G[4]
        px = G[1] + sig * c
        py = G[2] + sig * s
        tx = c
        ty = s
        if arc.any():
            sg = G[12]
            R = G[10]
            psi = G[11] + sg * sig / R
            cps = np.cos(psi)
            sps = np.sin(psi)
            px = np.where(arc, G[8] + R * cps, px)
            py = np.where(arc, G[9] + R * sps, py)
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
        G = self._rows(j)
        L = G[5]
        arc = G[0] != 0.0
        sig = (x - G[1]) * G[3] + (y - G[2]) * G[4]
        sig = np.where(sig < 0.0, 0.0, np.where(sig > L, L, sig))
        if arc.any():
            ia = np.flatnonzero(arc)
            Ga = G[:, ia]
            vx = x[ia] - Ga[8]
            vy = y[ia] - Ga[9]
            r = np.sqrt(vx * vx + vy * vy)
            ang = polar_angle(vy, vx)
            d = (Ga[12] * (ang - Ga[11])) % _TWO_PI
            sweep = Ga[13]
            sa = np.where(d <= sweep, d * Ga[10], np.where((d - sweep) < (_TWO_PI - d), Ga[5], 0.0))
            sa = np.where(r == 0.0, 0.0, sa)
            sig[ia] = sa
        qx, qy, _, _ = self.seg_point(j, sig, G)
        dx = x - qx
        dy = y - qy
        return sig, dx * dx + dy * dy

    def nearest(
        self, x: np.ndarray, y: np.ndarray, hint: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hinted nearest points: ``(s, segment, squared distance)``, as :meth:`Path._nearest`.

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
        return self.S0[j] + sig, j, bd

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
        G = self._rows(j)
        x, y, tx, ty = self.seg_point(j, s - G[7], G)
        return x, y, tx, ty, j


class GridProject:
    r""":meth:`Path.project` (the global nearest point) with a grid that skips far segments.

    ``Path.project`` evaluates every segment for every point. Here the plane around the path is
    cut into square cells of side ``h``; a segment is a candidate for a cell when its distance
    from the cell's centre is within :math:`2r` (:math:`r = h/\sqrt 2`, plus 1e-6 m) of the
    nearest segment's: the distance to a segment is 1-Lipschitz, so any other segment is
    farther from every point of the cell than the nearest one, and skipping it cannot change
    the answer. Candidates are evaluated with ``Path.project``'s own arithmetic, in segment
    order with its strict ``<``, so the result is equal bit for bit (tested); points outside the
    grid are evaluated against every segment.

    Parameters
    ----------
    path : Path
    cell : float
        Cell side ``h`` (m).
    margin : float
        How far the grid reaches beyond the path's bounding box (m).
    """

    def __init__(self, path: Path, cell: float = 0.25, margin: float = 4.0) -> None:
        self._p = path._p
        pts = path.sample(0.05)
        self._lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
        self._h = float(cell)
        self._nx, self._ny = (int(v) for v in np.ceil((hi - self._lo) / cell))
        gx = self._lo[0] + (np.arange(self._nx) + 0.5) * cell
        gy = self._lo[1] + (np.arange(self._ny) + 0.5) * cell
        cx = np.repeat(gx, self._ny)
        cy = np.tile(gy, self._nx)
        d = np.sqrt(np.stack([self._seg(p, cx, cy)[1] for p in self._p], axis=1))
        lim = d.min(axis=1, keepdims=True) + 2.0 * (cell / math.sqrt(2.0)) + 1e-6
        cand = d <= lim
        self._cand = [np.ascontiguousarray(c) for c in cand.T]
        #: per cell, the one candidate segment, or -1 (several, or none)
        self.single = np.where(cand.sum(axis=1) == 1, np.argmax(cand, axis=1), -1)

    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cell index, inside the grid)`` of each point.

        Parameters
        ----------
        x, y : ndarray
            Points (m).
        """
        ix = np.floor((x - self._lo[0]) / self._h)
        iy = np.floor((y - self._lo[1]) / self._h)
        inside = (ix >= 0) & (ix < self._nx) & (iy >= 0) & (iy < self._ny)
        return np.where(inside, ix * self._ny + iy, 0).astype(np.int64), inside

    def single_segment(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The only segment that can hold each point's global nearest point, or -1.

        Parameters
        ----------
        x, y : ndarray
            Points (m).
        """
        cell, inside = self.cells(x, y)
        return np.where(inside, self.single[cell], -1)

    @staticmethod
    def _seg(p: Any, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(sig, d2)`` of one packed segment, exactly as ``Path.project`` computes them."""
        L = p[5]
        if not p[0]:
            sig = np.clip((x - p[1]) * p[3] + (y - p[2]) * p[4], 0.0, L)
            qx = p[1] + sig * p[3]
            qy = p[2] + sig * p[4]
        else:
            vx = x - p[8]
            vy = y - p[9]
            d = np.mod(p[12] * (np.arctan2(vy, vx) - p[11]), _TWO_PI)
            sweep = p[13]
            sig = np.where(d <= sweep, d * p[10], np.where(d - sweep < _TWO_PI - d, L, 0.0))
            psi = p[11] + p[12] * sig / p[10]
            qx = p[8] + p[10] * np.cos(psi)
            qy = p[9] + p[10] * np.sin(psi)
        return sig, (x - qx) ** 2 + (y - qy) ** 2

    def project(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(s, distance)`` of the global nearest path points of ``(x, y)``, as ``Path.project``.

        Parameters
        ----------
        x, y : ndarray, shape (N,)
            Query points (m).
        """
        cell, inside = self.cells(x, y)
        out = ~inside
        any_out = bool(out.any())
        best_d2 = np.full(x.shape, np.inf)
        best_s = np.zeros(x.shape)
        for p, cand in zip(self._p, self._cand):
            m = cand[cell]
            if any_out:
                m |= out
            idx = np.flatnonzero(m)
            if idx.size == 0:
                continue
            sig, d2 = self._seg(p, x[idx], y[idx])
            better = d2 < best_d2[idx]
            bi = idx[better]
            best_d2[bi] = d2[better]
            best_s[bi] = p[7] + sig[better]
        return best_s, np.sqrt(best_d2)

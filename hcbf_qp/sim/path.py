r"""Planar paths made of line and arc segments, parametrised by arc length.

A :class:`Path` is G1-continuous (position and heading continuous at every junction)
by construction: :meth:`Path.from_moves` chains ``("line", length)`` and
``("arc", radius, sweep_deg)`` moves from a start pose. Arc length :math:`s` (m) runs
from 0 to :attr:`Path.length`.

Two nearest-point queries:

* :meth:`Path.nearest` (one point, Python floats, about 1 us): searches the hinted
  segment and its two neighbours, which is exact for a point that moves less than a
  segment length between calls (the control loop: at most 4 mm per 2 ms step). The
  vehicle's *progress* along the path is this hinted projection.
* :meth:`Path.project` (many points, vectorised): the global nearest point over all
  segments, used for the RMSE ("distance to the nearest path point").

Nearest point on an arc of centre c, radius R: the polar angle of :math:`p - c`,
clamped to the arc's sweep (the nearer end when outside it); on a line: the
orthogonal projection clamped to the segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_array, as_float, as_float_list
from ..errors import InvalidInputError, OutOfRangeError, ShapeError, UnknownNameError

__all__ = ["NearestPoint", "Path", "Segment"]

_TWO_PI = 2.0 * math.pi
_atan2 = math.atan2
_cos = math.cos
_sin = math.sin
_sqrt = math.sqrt


@dataclass(frozen=True)
class Segment:
    """One line or arc of a :class:`Path`.

    Attributes
    ----------
    kind : {"line", "arc"}
    start : tuple of float
        Start point (m).
    heading : float
        Heading at the start (rad, counter-clockwise from +x).
    length : float
        Arc length (m), ``> 0``.
    curvature : float
        Signed curvature (1/m): ``> 0`` turns left, ``< 0`` right, 0 for a line.
    s0 : float
        Arc length of the start along the whole path (m).
    """

    kind: str
    start: tuple[float, float]
    heading: float
    length: float
    curvature: float
    s0: float

    @property
    def end(self) -> tuple[float, float]:
        """End point (m)."""
        x, y, _, _ = _seg_point(_pack(self), self.length)
        return (x, y)

    @property
    def end_heading(self) -> float:
        """Heading at the end (rad)."""
        return self.heading + self.curvature * self.length


@dataclass(frozen=True)
class NearestPoint:
    """Result of :meth:`Path.nearest`.

    Attributes
    ----------
    s : float
        Arc length of the nearest point (m).
    point : tuple of float
        The nearest point (m).
    distance : float
        Euclidean distance to it (m).
    lateral : float
        Signed lateral offset of the query point (m), positive to the left of the path.
    tangent : tuple of float
        Unit tangent at the nearest point.
    segment : int
        Index of the segment holding it (a hint for the next query).
    """

    s: float
    point: tuple[float, float]
    distance: float
    lateral: float
    tangent: tuple[float, float]
    segment: int


# packed segment: (is_arc, x0, y0, c0, s0_tangent, L, k, S0, cx, cy, R, psi0, sgn, sweep)
_Packed = tuple[Any, ...]


def _pack(seg: Segment) -> _Packed:
    x0, y0 = seg.start
    h = seg.heading
    c, s = _cos(h), _sin(h)
    k = seg.curvature
    if seg.kind == "line":
        return (False, x0, y0, c, s, seg.length, 0.0, seg.s0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    R = 1.0 / abs(k)
    sgn = 1.0 if k > 0.0 else -1.0
    cx = x0 - sgn * R * s
    cy = y0 + sgn * R * c
    psi0 = h - sgn * 0.5 * math.pi
    return (True, x0, y0, c, s, seg.length, k, seg.s0, cx, cy, R, psi0, sgn, seg.length / R)


def _seg_point(p: _Packed, sig: float) -> tuple[float, float, float, float]:
    """Point and unit tangent at local arc length ``sig`` of a packed segment."""
    if not p[0]:
        return p[1] + sig * p[3], p[2] + sig * p[4], p[3], p[4]
    psi = p[11] + p[12] * sig / p[10]
    cps, sps = _cos(psi), _sin(psi)
    # tangent = heading psi + sgn*pi/2: (-sgn sin psi, sgn cos psi)
    return p[8] + p[10] * cps, p[9] + p[10] * sps, -p[12] * sps, p[12] * cps


def _seg_nearest(p: _Packed, x: float, y: float) -> tuple[float, float]:
    """Local arc length of the nearest point of a packed segment, and the squared distance."""
    L = p[5]
    if not p[0]:
        sig = (x - p[1]) * p[3] + (y - p[2]) * p[4]
        if sig < 0.0:
            sig = 0.0
        elif sig > L:
            sig = L
        dx = x - (p[1] + sig * p[3])
        dy = y - (p[2] + sig * p[4])
        return sig, dx * dx + dy * dy
    vx = x - p[8]
    vy = y - p[9]
    r = _sqrt(vx * vx + vy * vy)
    if r == 0.0:
        sig = 0.0
    else:
        d = (p[12] * (_atan2(vy, vx) - p[11])) % _TWO_PI
        sweep = p[13]
        if d <= sweep:
            sig = d * p[10]
        else:
            sig = L if (d - sweep) < (_TWO_PI - d) else 0.0
    qx, qy, _, _ = _seg_point(p, sig)
    dx = x - qx
    dy = y - qy
    return sig, dx * dx + dy * dy


class Path:
    """A G1-continuous planar path of line and arc segments.

    Parameters
    ----------
    segments : sequence of Segment
        Consecutive segments; each must start where the previous one ends, with the
        same heading (checked to 1e-9 m and 1e-9 rad).

    Raises
    ------
    InvalidInputError
        Empty, or a junction that is not continuous in position or heading.
    """

    def __init__(self, segments: Sequence[Segment]) -> None:
        segs = list(segments)
        if not segs:
            raise ShapeError("segments", segments, "at least one Segment")
        s = 0.0
        for k, seg in enumerate(segs):
            if abs(seg.s0 - s) > 1e-9:
                raise InvalidInputError(f"segments[{k}].s0", seg.s0, f"{s!r} (the arc length so far)")
            if k:
                prev = segs[k - 1]
                ex, ey = prev.end
                if math.hypot(seg.start[0] - ex, seg.start[1] - ey) > 1e-9:
                    raise InvalidInputError(
                        f"segments[{k}].start", seg.start, f"the previous end {(ex, ey)!r}"
                    )
                dh = (seg.heading - prev.end_heading + math.pi) % _TWO_PI - math.pi
                if abs(dh) > 1e-9:
                    raise InvalidInputError(
                        f"segments[{k}].heading",
                        seg.heading,
                        f"the previous end heading {prev.end_heading!r}",
                    )
            s += seg.length
        self.segments: tuple[Segment, ...] = tuple(segs)
        self.length: float = s
        self._p: list[_Packed] = [_pack(g) for g in segs]
        self._n = len(segs)

    @classmethod
    def from_moves(
        cls,
        moves: Sequence[Sequence[Any]],
        start: Sequence[float] = (0.0, 0.0),
        heading: float = 0.0,
    ) -> Path:
        """Build a path by chaining moves from a start pose.

        Parameters
        ----------
        moves : sequence
            Each ``("line", length)`` or ``("arc", radius, sweep_deg)``: lengths and radii
            in m, ``> 0``; ``sweep_deg`` in degrees, positive turns left, non-zero,
            ``|sweep_deg| <= 180``.
        start : (float, float)
            Start point (m).
        heading : float
            Start heading (rad).
        """
        x, y = as_float_list("start", start, 2)
        h = as_float("heading", heading)
        s = 0.0
        segs: list[Segment] = []
        for k, mv in enumerate(moves):
            if not isinstance(mv, (list, tuple)) or not mv:
                raise ShapeError(f"moves[{k}]", mv, "('line', length) or ('arc', radius, sweep_deg)")
            kind = mv[0]
            if kind == "line" and len(mv) == 2:
                L = as_float(f"moves[{k}] length", mv[1], positive=True)
                seg = Segment("line", (x, y), h, L, 0.0, s)
            elif kind == "arc" and len(mv) == 3:
                R = as_float(f"moves[{k}] radius", mv[1], positive=True)
                sw = as_float(f"moves[{k}] sweep_deg", mv[2])
                if sw == 0.0 or abs(sw) > 180.0:
                    raise OutOfRangeError(f"moves[{k}] sweep_deg", mv[2], "0 < |sweep_deg| <= 180")
                L = R * math.radians(abs(sw))
                seg = Segment("arc", (x, y), h, L, math.copysign(1.0 / R, sw), s)
            else:
                raise UnknownNameError(f"moves[{k}]", mv, "('line', length) or ('arc', radius, sweep_deg)")
            segs.append(seg)
            x, y = seg.end
            h = seg.end_heading
            s += L
        return cls(segs)

    # ------------------------------------------------------------------ scalar queries

    def point(self, s: float) -> tuple[float, float]:
        """The point at arc length ``s`` (m), clamped to ``[0, length]``.

        Parameters
        ----------
        s : float
            Arc length (m); values outside ``[0, length]`` give the nearer end.

        Returns
        -------
        (float, float)
            The point (m).
        """
        sv = as_float("s", s)
        x, y, _, _, _ = self._point(sv, 0)
        return (x, y)

    def tangent(self, s: float) -> tuple[float, float]:
        """The unit tangent at arc length ``s`` (clamped).

        Parameters
        ----------
        s : float
            Arc length (m); values outside ``[0, length]`` give the tangent at the nearer end.

        Returns
        -------
        (float, float)
            The unit tangent (direction of increasing ``s``).
        """
        sv = as_float("s", s)
        _, _, tx, ty, _ = self._point(sv, 0)
        return (tx, ty)

    def nearest(self, point: Sequence[float], hint: int | None = None) -> NearestPoint:
        """Nearest path point to ``point``.

        Parameters
        ----------
        point : (float, float)
            Query point (m).
        hint : int, optional
            Segment index of a previous answer: only that segment and its neighbours are
            searched. ``None`` (default) searches every segment (the global nearest).
        """
        x, y = as_float_list("point", point, 2)
        if hint is None:
            s, seg, d2 = self._nearest_global(x, y)
        else:
            if isinstance(hint, bool) or not isinstance(hint, (int, np.integer)) or not 0 <= hint < self._n:
                raise OutOfRangeError("hint", hint, f"a segment index in [0, {self._n - 1}] or None")
            s, seg, d2 = self._nearest(x, y, int(hint))
        qx, qy, tx, ty, _ = self._point(s, seg)
        lat = tx * (y - qy) - ty * (x - qx)
        return NearestPoint(s, (qx, qy), math.sqrt(d2), lat, (tx, ty), seg)

    def _nearest(self, x: float, y: float, hint: int) -> tuple[float, int, float]:
        """Hinted nearest point: ``(s, segment, squared distance)``; floats, no validation.

        The hinted segment is searched first; while the projection lands on the end of
        the current segment and the neighbour on that side is nearer, the search walks on
        (a local descent along the path: usually one segment, two when a short segment
        is skipped).
        """
        P = self._p
        j = hint
        p = P[j]
        sig, bd = _seg_nearest(p, x, y)
        while True:
            if sig <= 0.0 and j > 0:
                k = j - 1
            elif sig >= p[5] and j + 1 < self._n:
                k = j + 1
            else:
                break
            q = P[k]
            sg, d2 = _seg_nearest(q, x, y)
            if d2 >= bd:
                break
            j, p, sig, bd = k, q, sg, d2
        return p[7] + sig, j, bd

    def _nearest_global(self, x: float, y: float) -> tuple[float, int, float]:
        best = 0.0
        bseg = 0
        bd = math.inf
        for j, p in enumerate(self._p):
            sig, d2 = _seg_nearest(p, x, y)
            if d2 < bd:
                bd = d2
                best = p[7] + sig
                bseg = j
        return best, bseg, bd

    def _point(self, s: float, hint: int) -> tuple[float, float, float, float, int]:
        """Point, unit tangent and segment index at arc length ``s`` (clamped), from a hint."""
        P = self._p
        j = hint
        if s <= 0.0:
            s = 0.0
            j = 0
        elif s >= self.length:
            s = self.length
            j = self._n - 1
        else:
            while j > 0 and s < P[j][7]:
                j -= 1
            while j < self._n - 1 and s >= P[j][7] + P[j][5]:
                j += 1
        x, y, tx, ty = _seg_point(P[j], s - P[j][7])
        return x, y, tx, ty, j

    # ------------------------------------------------------------------ vectorised

    def project(self, points: Any) -> tuple[np.ndarray, np.ndarray]:
        """Global nearest path points of many points, vectorised.

        Parameters
        ----------
        points : array_like, shape (N, 2)
            Query points (m).

        Returns
        -------
        s : ndarray, shape (N,)
            Arc length of each nearest point (m).
        distance : ndarray, shape (N,)
            Distance to it (m).
        """
        pts = as_array("points", points, (None, 2))
        x = pts[:, 0]
        y = pts[:, 1]
        best_d2 = np.full(x.shape, np.inf)
        best_s = np.zeros(x.shape)
        for p in self._p:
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
            d2 = (x - qx) ** 2 + (y - qy) ** 2
            better = d2 < best_d2
            best_d2 = np.where(better, d2, best_d2)
            best_s = np.where(better, p[7] + sig, best_s)
        return best_s, np.sqrt(best_d2)

    def distance(self, points: Any) -> np.ndarray:
        """Distance of each point to the nearest path point (m), shape (N,).

        Parameters
        ----------
        points : array_like, shape (N, 2)
            Query points (m).

        Returns
        -------
        ndarray, shape (N,)
            The global nearest-point distances of :meth:`project` (m).
        """
        return self.project(points)[1]

    def sample(self, ds: float = 0.05) -> np.ndarray:
        """Points every ``ds`` metres (or closer) from start to end, shape (M, 2).

        Parameters
        ----------
        ds : float
            Largest spacing along the path (m), ``> 0``; default 0.05 m. The points are
            evenly spaced in arc length, both ends included (at least 2 points).

        Returns
        -------
        ndarray, shape (M, 2)
            The points (m).
        """
        step = as_float("ds", ds, positive=True)
        n = max(2, math.ceil(self.length / step) + 1)
        out = np.empty((n, 2))
        hint = 0
        for i, s in enumerate(np.linspace(0.0, self.length, n).tolist()):
            x, y, _, _, hint = self._point(s, hint)
            out[i, 0] = x
            out[i, 1] = y
        return out

    def __repr__(self) -> str:
        return f"Path({self._n} segments, length={self.length:.3f} m)"

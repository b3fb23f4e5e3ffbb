"""The path's geometry in the lockstep kernel: nearest points and points along a packed path, compiled.

Scalar ports of :class:`~hcbf_qp.sim.path.Path`'s ``_seg_point``, ``_seg_nearest``, ``_nearest``
and ``_point`` on the kernel's packed segment table ``T`` (one row per segment: kind, start,
direction, length, arc centre, radius, start angle, sign), the same IEEE operations in the same
order, so the kernel's path progress is the per-operator loop's bit for bit (tested in
``tests/test_sim_lockstep_kernel.py``), and :func:`_rmse_d2`, the RMSE's distance where the
grid does not prove the hinted point global (a few ulp from ``Path.project``: ``math.atan2``
where it has ``numpy.arctan2``). Called by :func:`hcbf_qp.sim.lockstep_kernel.advance`.
"""

from __future__ import annotations

import math

import numpy as np

from .lockstep_jit import _jit

__all__: list[str] = []

_TWO_PI = 2.0 * math.pi
_INF = math.inf


@_jit
def _seg_point(T: np.ndarray, j: int, sig: float) -> tuple[float, float, float, float]:
    """``path._seg_point`` of packed segment ``j``."""
    if T[j, 0] == 0.0:
        return T[j, 1] + sig * T[j, 3], T[j, 2] + sig * T[j, 4], T[j, 3], T[j, 4]
    psi = T[j, 11] + T[j, 12] * sig / T[j, 10]
    cps = math.cos(psi)
    sps = math.sin(psi)
    return T[j, 8] + T[j, 10] * cps, T[j, 9] + T[j, 10] * sps, -T[j, 12] * sps, T[j, 12] * cps


@_jit
def _seg_nearest(T: np.ndarray, j: int, x: float, y: float) -> tuple[float, float]:
    """``path._seg_nearest`` of packed segment ``j``: ``(sig, squared distance)``."""
    L = T[j, 5]
    if T[j, 0] == 0.0:
        sig = (x - T[j, 1]) * T[j, 3] + (y - T[j, 2]) * T[j, 4]
        if sig < 0.0:
            sig = 0.0
        elif sig > L:
            sig = L
        dx = x - (T[j, 1] + sig * T[j, 3])
        dy = y - (T[j, 2] + sig * T[j, 4])
        return sig, dx * dx + dy * dy
    vx = x - T[j, 8]
    vy = y - T[j, 9]
    r = math.sqrt(vx * vx + vy * vy)
    if r == 0.0:
        sig = 0.0
    else:
        d = (T[j, 12] * (math.atan2(vy, vx) - T[j, 11])) % _TWO_PI
        sweep = T[j, 13]
        if d <= sweep:
            sig = d * T[j, 10]
        else:
            sig = L if (d - sweep) < (_TWO_PI - d) else 0.0
    qx, qy, _, _ = _seg_point(T, j, sig)
    dx = x - qx
    dy = y - qy
    return sig, dx * dx + dy * dy


@_jit
def _nearest(T: np.ndarray, n: int, x: float, y: float, hint: int) -> tuple[float, int, float]:
    """``Path._nearest``: the hinted nearest point ``(s, segment, squared distance)``."""
    j = hint
    sig, bd = _seg_nearest(T, j, x, y)
    while True:
        if sig <= 0.0 and j > 0:
            k = j - 1
        elif sig >= T[j, 5] and j + 1 < n:
            k = j + 1
        else:
            break
        sg, d2 = _seg_nearest(T, k, x, y)
        if d2 >= bd:
            break
        j = k
        sig = sg
        bd = d2
    return T[j, 7] + sig, j, bd


@_jit
def _point(T: np.ndarray, n: int, length: float, s: float, hint: int) -> tuple[float, float, float, float]:
    """``Path._point``: point and unit tangent at arc length ``s`` (clamped) from a hint."""
    j = hint
    if s <= 0.0:
        s = 0.0
        j = 0
    elif s >= length:
        s = length
        j = n - 1
    else:
        while j > 0 and s < T[j, 7]:
            j -= 1
        while j < n - 1 and s >= T[j, 7] + T[j, 5]:
            j += 1
    return _seg_point(T, j, s - T[j, 7])


@_jit
def _rmse_d2(
    T: np.ndarray, n: int, cand: np.ndarray, x: float, y: float, runout: bool, glo0: float, glo1: float,
    gh: float, gnx: int, gny: int, fin_s: float, ex: float, ey: float,
) -> float:
    """The RMSE's squared distance of ``(x, y)`` where the grid does not prove the hinted point global.

    :meth:`GridProject.project` (``Path.project``'s global nearest point, over the cell's candidate
    segments in segment order with a strict ``<``; every segment outside the grid) squared, or,
    for a point on the run-out (``runout``, or a nearest point beyond ``fin_s``), the squared
    distance to the end of Area C ``(ex, ey)`` (``math.hypot``, the C library's, as
    ``numpy.hypot``). The arcs' polar angle is ``math.atan2`` where ``Path.project`` uses
    ``numpy.arctan2`` (an ulp apart in some arguments): this distance, and only it, may differ
    from the reference by an ulp; it enters the RMSE, a sum over the run compared to 1e-12.
    """
    if not runout:
        ix = np.floor((x - glo0) / gh)
        iy = np.floor((y - glo1) / gh)
        inside = ix >= 0 and ix < gnx and iy >= 0 and iy < gny
        cell = int(ix * gny + iy) if inside else 0
        best = _INF
        bs = 0.0
        for j in range(n):
            if inside and cand[cell, j] == 0:
                continue
            sig, d2 = _seg_nearest(T, j, x, y)
            if d2 < best:
                best = d2
                bs = T[j, 7] + sig
        dg = math.sqrt(best)
        if not (bs > fin_s):
            return dg * dg
    h = math.hypot(x - ex, y - ey)
    return h * h

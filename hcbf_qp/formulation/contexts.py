"""Seeded random contexts of a formulation: inside, outside and near its boundary."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import OutOfRangeError
from .base import Context, Formulation

__all__ = ["random_contexts"]


def _boundary_distance(form: Formulation, ctx: Context, d: np.ndarray) -> float:
    """Distance from ``x_h`` along the unit direction ``d`` to the region's boundary.

    Vectorised bracketing: 513 points per round, five rounds (to about 1e-13 of the bracket).
    """
    xh = np.asarray(ctx.x_h, dtype=float)
    extra = _fields_as_arrays(form, [ctx])
    M = 513

    def inside(ts: np.ndarray) -> np.ndarray:
        rep = {k: np.repeat(v, len(ts), axis=0) for k, v in extra.items()}
        pts = xh[None, :] + ts[:, None] * d[None, :]
        return np.asarray(
            form.inside(pts, np.repeat(xh[None, :], len(ts), axis=0), np.full(len(ts), ctx.alpha), **rep)
        )

    hi = max(ctx.alpha, 1e-6)
    while bool(inside(np.array([hi]))[0]):
        hi *= 2.0
        if hi > 1e6:  # pragma: no cover - an unbounded region along d
            return math.inf
    lo = 0.0
    for _ in range(5):
        ts = np.linspace(lo, hi, M)
        ins = inside(ts)
        out = np.flatnonzero(~ins)
        k = int(out[0]) if out.size else M - 1
        if k == 0:
            return float(lo)
        lo, hi = float(ts[k - 1]), float(ts[k])
    return 0.5 * (lo + hi)


def _fields_as_arrays(form: Formulation, ctxs: Sequence[Context]) -> dict[str, np.ndarray]:
    return {f: np.array([getattr(c, f) for c in ctxs], dtype=float) for f in form.fields_needed}


def random_contexts(form: Formulation, count: int, seed: int = 0) -> list[tuple[str, Context]]:
    """``count`` seeded random contexts: a third inside, a third outside, a third near the boundary.

    Parameters
    ----------
    form : Formulation
    count : int
        Number of contexts.
    seed : int

    Returns
    -------
    list of (str, Context)
        ``(where, ctx)`` with ``where`` in ``"inside"``, ``"outside"``, ``"boundary"`` (a relative
        distance ``10**U(-9, -3)`` inside or outside); every field the formulation needs filled.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise OutOfRangeError("count", count, "an integer >= 1")
    rng = np.random.default_rng(seed)
    n = form.n
    am = form.alpha_max
    out: list[tuple[str, Context]] = []
    for k in range(count):
        where = ("inside", "outside", "boundary")[k % 3]
        x_h = rng.normal(size=n)
        alpha = float(rng.uniform(0.1, 1.0)) * am
        ctx = Context(
            x_a=x_h.tolist(),
            x_h=x_h.tolist(),
            xh_dot=rng.normal(size=n).tolist(),
            alpha=alpha,
            alpha_dot=float(rng.normal()) * am,
            u_c=(1.5 * rng.normal(size=n)).tolist(),
            u_h=rng.normal(size=n).tolist(),
            t=float(rng.uniform(0, 10)),
        )
        if "path" in form.needs:
            ctx.path_angle = float(rng.uniform(-math.pi, math.pi))
            ctx.path_rate = float(rng.normal(0.0, 0.5))
        if "alpha_axes" in form.needs:
            ax = rng.uniform(0.1, 1.0, size=n) * am
            ctx.alpha_axes = ax.tolist()
            ctx.alpha_axes_dot = rng.normal(size=n).tolist()
            ctx.alpha = float(ax.max())
        d = rng.normal(size=n)
        d /= np.linalg.norm(d)
        rb = _boundary_distance(form, ctx, d)
        if where == "inside":
            frac = float(rng.uniform(0.0, 0.95))
        elif where == "outside":
            frac = float(rng.uniform(1.05, 2.5))
        else:
            frac = 1.0 + float(10.0 ** rng.uniform(-9, -3)) * float(rng.choice([-1.0, 1.0]))
        x_a = x_h + min(frac * rb, 5.0 * am + 5.0) * d
        ctx.x_a = x_a.tolist()
        if "obstacle" in form.needs:
            od = rng.normal(size=n)
            od /= np.linalg.norm(od)
            ctx.obstacle = (x_a + float(rng.uniform(0.9, 3.0)) * od).tolist()
            ctx.obstacle_velocity = rng.normal(size=n).tolist()
            ctx.obstacle_radius = 0.5
        out.append((where, ctx))
    return out

r"""The bench window: the scene in metres, the region, a status line, the pause screen.

Drawn with SDL's 2-D renderer (hardware where there is a display, SDL's software renderer
under the dummy video driver), circles and thick lines from SDL2_gfx, text from SDL2_ttf with
matplotlib's bundled DejaVu Sans (no font to install). The view follows the vehicle at
``scale`` pixels per metre; a mini-map in the corner shows the whole path. What is drawn:

* the path, coloured by area (A blue, B orange, C green), the area names at their starts;
* the moving obstacle (red) and its track; out of view, a marker on the window's edge with its
  distance (and a dot on the mini-map);
* the vehicle (white disc of the vehicle's radius);
* under the proposed method the operator's region (yellow) around :math:`x_h` (a cross): the
  circle of radius :math:`\beta` (the filtered :math:`\alpha`), or for another formulation
  its boundary at size :math:`\beta` in the latest context (a rotated ellipse turns with the
  path), found by bisection along 32 rays from :math:`x_h` on its ``excursion`` and redrawn
  at 5 Hz (:class:`RegionShape`);
* the status bar: time, area, mode (inside the region: *automation (F-AC)*; outside:
  *haptic guidance (HSC)*; simple HSC: *haptic guidance*), the drawn radius :math:`\beta`
  (*closing* while it still shrinks towards the gripper's :math:`\alpha`) and the gripper's
  :math:`\alpha` (:func:`status_labels`), and a gripper bar.

Between trials :meth:`BenchWindow.pause` draws the pause screen (the next trial, its
condition, practice or measured, how to continue).
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..sim.scenario import Scenario
from .devices import sdl
from .trial import BenchError

__all__ = ["BenchWindow", "RegionShape", "font_path", "status_labels"]

_AREA_COLOURS = {"A": (90, 170, 255), "B": (255, 160, 60), "C": (110, 220, 120)}
_BG = (12, 28, 48)


def font_path() -> str:
    """Matplotlib's DejaVu Sans (always installed with hcbf-qp)."""
    import matplotlib

    return os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans.ttf")


class RegionShape:
    r"""The boundary of a formulation's region, for drawing: bisection along rays from :math:`x_h`.

    Parameters
    ----------
    form : Formulation
        A formulation instance of the drawing thread's own (never the one the control loop
        evaluates: its buffers are not shared across threads).
    fields : tuple of str
        Context fields its ``excursion`` needs (``form.fields_needed``).
    rays : int
        Directions (default 32).
    iterations : int
        Bisection steps per ray (default 10: 0.1 % of the bracket).
    reach : float
        The bracket is :math:`[0, \text{reach}\,\beta]` (default 3); a ray still inside at its
        end is drawn there.
    """

    def __init__(
        self, form: Any, fields: tuple[str, ...], rays: int = 32, iterations: int = 10, reach: float = 3.0
    ) -> None:
        self.form = form
        self.fields = tuple(fields)
        ang = np.linspace(0.0, 2.0 * np.pi, int(rays), endpoint=False)
        self.u = np.column_stack([np.cos(ang), np.sin(ang)])
        self.iterations = int(iterations)
        self.reach = float(reach)

    def boundary(self, x_h: tuple[float, float], beta: float, context: dict[str, Any]) -> np.ndarray:
        """Boundary points (m), shape (rays, 2), at size ``beta`` around ``x_h``.

        Parameters
        ----------
        x_h : (float, float)
            Region centre (m).
        beta : float
            Region size (m).
        context : dict
            The latest value of each needed field.
        """
        n = self.u.shape[0]
        xh = np.tile(np.asarray(x_h, dtype=float), (n, 1))
        al = np.full(n, float(beta))
        extra = {f: np.repeat(np.asarray(context[f], dtype=float)[None, ...], n, axis=0) for f in self.fields}
        lo = np.zeros(n)
        hi = np.full(n, self.reach * max(float(beta), 1e-3))
        for _ in range(self.iterations):
            mid = 0.5 * (lo + hi)
            pts = xh + mid[:, None] * self.u
            out = np.asarray(self.form.excursion(pts, xh, al, **extra), dtype=float) > 0.0
            hi = np.where(out, mid, hi)
            lo = np.where(out, lo, mid)
        r = 0.5 * (lo + hi)
        return xh + r[:, None] * self.u



def status_labels(
    inside: bool | None, beta: float, alpha: float
) -> tuple[str, tuple[int, int, int], tuple[str, str]]:
    r"""The status bar's mode, its colour and the two size lines, saying what is drawn.

    The drawn region is the filtered radius :math:`\beta`, which follows the gripper's
    :math:`\alpha` with a lag (and a limited contraction rate): the mode is the drawn region's
    (inside it the automation drives); the first size line names the drawn radius, with
    ``closing`` while :math:`\beta` still shrinks towards a smaller :math:`\alpha`, the second the
    gripper's.

    Parameters
    ----------
    inside : bool or None
        The vehicle is inside the drawn region; ``None`` without a region (simple HSC).
    beta : float
        The drawn region's radius :math:`\beta` (m).
    alpha : float
        The gripper's :math:`\alpha` (m).

    Returns
    -------
    (str, (int, int, int), (str, str))
        The mode, its RGB colour, and ``("drawn region: beta B m[, closing]", "gripper: alpha A m")``.
    """
    if inside is None:
        mode, colour = "haptic guidance (simple HSC)", (200, 200, 255)
    elif beta < 0.02:
        mode, colour = "region closed: you drive (HSC)", (255, 200, 90)
    elif inside:
        mode, colour = "inside region: automation (F-AC)", (120, 230, 120)
    else:
        mode, colour = "outside region: haptic guidance (HSC)", (255, 200, 90)
    closing = inside is not None and beta >= 0.02 and alpha < beta - 0.005
    drawn = f"drawn region: beta {beta:4.2f} m" + (", closing" if closing else "")
    return mode, colour, (drawn, f"gripper: alpha {alpha:4.2f} m")


class BenchWindow:
    """The window (module docstring).

    Parameters
    ----------
    scenario : Scenario
    size : (int, int)
        Window size (pixels); default 1000 x 700.
    scale : float
        Pixels per metre of the following view; default 70.
    title : str
        Window title.

    Raises
    ------
    BenchError
        No window or renderer could be made (SDL's message included).
    """

    def __init__(
        self,
        scenario: Scenario,
        size: tuple[int, int] = (1000, 700),
        scale: float = 70.0,
        title: str = "hcbf-qp bench",
    ) -> None:
        s = sdl()
        import sdl2.sdlgfx as gfx
        import sdl2.sdlttf as ttf

        self._s, self._gfx, self._ttf = s, gfx, ttf
        self.sc = scenario
        self.w, self.h = size
        self.scale = float(scale)
        self.win = s.SDL_CreateWindow(
            title.encode(),
            s.SDL_WINDOWPOS_CENTERED,
            s.SDL_WINDOWPOS_CENTERED,
            self.w,
            self.h,
            s.SDL_WINDOW_SHOWN,
        )
        if not self.win:
            raise BenchError(f"SDL_CreateWindow failed: {s.SDL_GetError().decode(errors='replace')}")
        # with a display: synchronised to its refresh (SDL_RenderPresent waits for it, outside the GIL)
        self.ren = s.SDL_CreateRenderer(
            self.win, -1, s.SDL_RENDERER_ACCELERATED | s.SDL_RENDERER_PRESENTVSYNC
        )
        if not self.ren:
            self.ren = s.SDL_CreateRenderer(self.win, -1, 0)
        if not self.ren:
            self.ren = s.SDL_CreateRenderer(self.win, -1, s.SDL_RENDERER_SOFTWARE)
        if not self.ren:
            raise BenchError(f"SDL_CreateRenderer failed: {s.SDL_GetError().decode(errors='replace')}")
        if not ttf.TTF_WasInit() and ttf.TTF_Init() != 0:
            raise BenchError("TTF_Init failed")
        fp = font_path().encode()
        self.font = ttf.TTF_OpenFont(fp, 18)
        self.font_big = ttf.TTF_OpenFont(fp, 30)
        self.font_small = ttf.TTF_OpenFont(fp, 14)
        if not self.font or not self.font_big or not self.font_small:
            raise BenchError(f"could not open the font {fp!r}")
        pts = scenario.path.sample(0.1)
        s_pts = np.linspace(0.0, scenario.path.length, pts.shape[0])
        self._runs: list[tuple[tuple[int, int, int], np.ndarray]] = []
        for ar in scenario.areas:
            m = (s_pts >= ar.s_start) & (s_pts <= ar.s_end)
            self._runs.append((_AREA_COLOURS.get(ar.name, (200, 200, 200)), pts[m]))
        m = s_pts >= scenario.finish_s
        self._runs.append(((110, 110, 120), pts[m]))
        self._labels = [(ar.name, scenario.path.point(ar.s_start)) for ar in scenario.areas]
        self._finish = scenario.path.point(scenario.finish_s)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self._mm = (lo, hi)
        self._mm_pts = pts[::4]
        self.shape: RegionShape | None = None
        self._shape_pts: np.ndarray | None = None
        self._shape_t = -1.0

    def set_region_shape(self, shape: RegionShape | None) -> None:
        """Draw this formulation's boundary instead of the circle (``None``: the circle).

        Parameters
        ----------
        shape : RegionShape or None
        """
        self.shape = shape
        self._shape_pts = None
        self._shape_t = -1.0

    # --- drawing helpers
    def _text(
        self,
        text: str,
        x: int,
        y: int,
        colour: tuple[int, int, int] = (235, 235, 235),
        big: bool = False,
        centre: bool = False,
        small: bool = False,
    ) -> None:
        s, ttf = self._s, self._ttf
        font = self.font_big if big else (self.font_small if small else self.font)
        surf = ttf.TTF_RenderUTF8_Blended(font, text.encode(), s.SDL_Color(*colour, 255))
        if not surf:
            return
        tex = s.SDL_CreateTextureFromSurface(self.ren, surf)
        w, h = surf.contents.w, surf.contents.h
        if centre:
            x -= w // 2
        s.SDL_RenderCopy(self.ren, tex, None, s.SDL_Rect(x, y, w, h))
        s.SDL_DestroyTexture(tex)
        s.SDL_FreeSurface(surf)

    def _clear(self) -> None:
        s = self._s
        s.SDL_SetRenderDrawColor(self.ren, *_BG, 255)
        s.SDL_RenderClear(self.ren)

    def _polyline(self, xy: np.ndarray, colour: tuple[int, int, int], width: int) -> None:
        """One SDL_RenderDrawLinesF call per pixel of width (the points culled to the window)."""
        s = self._s
        inside = (xy[:, 0] > -50) & (xy[:, 0] < self.w + 50) & (xy[:, 1] > -50) & (xy[:, 1] < self.h + 50)
        if not inside.any():
            return
        idx = np.flatnonzero(inside)
        lo, hi = max(idx[0] - 1, 0), min(idx[-1] + 2, xy.shape[0])
        pts = np.ascontiguousarray(xy[lo:hi], dtype=np.float32)
        n = pts.shape[0]
        if n < 2:
            return
        s.SDL_SetRenderDrawColor(self.ren, *colour, 255)
        r = (width - 1) // 2
        offsets = [(0, 0)] + [
            (dx, dy) for j in range(1, r + 1) for dx, dy in ((j, 0), (-j, 0), (0, j), (0, -j))
        ]
        for dx, dy in offsets:
            q = pts + np.array([dx, dy], dtype=np.float32)
            arr = q.ctypes.data_as(ctypes.POINTER(s.SDL_FPoint))
            s.SDL_RenderDrawLinesF(self.ren, arr, n)

    def draw(
        self,
        t: float,
        x_a: tuple[float, float],
        x_h: tuple[float, float] | None,
        beta: float,
        alpha: float,
        obstacle_y: float,
        area: str,
        inside: bool | None,
        header: str = "",
        screenshot: str | os.PathLike[str] | None = None,
        context: dict[str, Any] | None = None,
    ) -> None:
        """Draw one frame of a running trial (and present it).

        Parameters
        ----------
        t : float
            Task time (s).
        x_a : (float, float)
            Vehicle (m).
        x_h : (float, float) or None
            Region centre (m); ``None`` without a region (simple HSC).
        beta, alpha : float
            Region radius drawn (the filtered one, m) and the gripper's alpha (m).
        obstacle_y : float
            Obstacle centre height (m).
        area : str
            Area name (or ``"-"`` past the end).
        inside : bool or None
            The vehicle is inside the region; ``None`` without a region.
        header : str
            Trial description for the status bar.
        screenshot : path, optional
            Also save this frame as a PNG there.
        context : dict, optional
            The latest context fields of the region (for :meth:`set_region_shape`).
        """
        s, gfx = self._s, self._gfx
        self._clear()
        sc = self.scale
        cx, cy = self.w / 2, self.h / 2 + 20
        ox, oy = x_a

        def px(p: np.ndarray) -> np.ndarray:
            return np.column_stack([cx + sc * (p[:, 0] - ox), cy - sc * (p[:, 1] - oy)])

        def pt(x: float, y: float) -> tuple[int, int]:
            return round(cx + sc * (x - ox)), round(cy - sc * (y - oy))

        for colour, run in self._runs:
            if run.shape[0] > 1:
                self._polyline(px(run), colour, 3)
        for name, (lx, ly) in self._labels:
            X, Y = pt(lx, ly)
            self._text(f"Area {name}", X + 6, Y - 28, _AREA_COLOURS.get(name, (220, 220, 220)))
        fx, fy = pt(*self._finish)
        gfx.thickLineRGBA(self.ren, fx, fy - 18, fx, fy + 18, 3, 255, 255, 255, 255)
        ob = self.sc.obstacle
        tx0, ty0 = pt(ob.track_x, ob.path_y - ob.start_below)
        tx1, ty1 = pt(ob.track_x, ob.path_y + 3.0)
        gfx.lineRGBA(self.ren, tx0, ty0, tx1, ty1, 120, 60, 60, 255)
        X, Y = pt(ob.track_x, obstacle_y)
        gfx.filledCircleRGBA(self.ren, X, Y, max(2, int(sc * ob.radius)), 230, 60, 60, 255)
        if (Y > self.h or Y < 44) and 0 <= X < self.w:  # out of view: a marker on the edge, and how far
            edge = self.h - 86 if Y > self.h else 58
            tip = edge + (10 if Y > self.h else -10)
            gfx.filledTrigonRGBA(self.ren, X - 10, edge, X + 10, edge, X, tip, 230, 60, 60, 255)
            dist = abs(obstacle_y - oy)
            self._text(
                f"obstacle {dist:.1f} m", X + 14, edge - 12 if Y > self.h else edge - 4, (240, 110, 110)
            )
        vr = max(3, int(sc * self.sc.vehicle_radius))
        X, Y = pt(ox, oy)
        gfx.filledCircleRGBA(self.ren, X, Y, vr, 245, 245, 245, 255)
        if x_h is not None:
            hx, hy = pt(*x_h)
            pts_b = None
            if self.shape is not None and context is not None:
                if self._shape_pts is None or t - self._shape_t >= 0.2 or screenshot is not None:
                    try:
                        self._shape_pts = self.shape.boundary(x_h, beta, context)
                        self._shape_t = t
                    except Exception:  # a shape that cannot be drawn: the circle from now on
                        self.shape = None
                        self._shape_pts = None
                pts_b = self._shape_pts
            if pts_b is not None:
                ring = np.vstack([pts_b, pts_b[:1]])
                self._polyline(px(ring), (255, 220, 60), 3)
                if inside is not None:  # against the drawn boundary: the ray nearest the vehicle
                    d = np.array([x_a[0] - x_h[0], x_a[1] - x_h[1]])
                    rad = np.hypot(pts_b[:, 0] - x_h[0], pts_b[:, 1] - x_h[1])
                    j = int(np.argmax((pts_b - np.asarray(x_h)) @ d / np.maximum(rad, 1e-12)))
                    inside = bool(np.hypot(*d) <= rad[j])
            else:
                rr = max(1, round(sc * beta))
                gfx.aacircleRGBA(self.ren, hx, hy, rr, 255, 220, 60, 255)
                gfx.aacircleRGBA(self.ren, hx, hy, rr + 1, 255, 220, 60, 255)
            gfx.thickLineRGBA(self.ren, hx - 8, hy, hx + 8, hy, 2, 255, 220, 60, 255)
            gfx.thickLineRGBA(self.ren, hx, hy - 8, hx, hy + 8, 2, 255, 220, 60, 255)
        self._minimap(x_a, obstacle_y)
        # status bar
        s.SDL_SetRenderDrawColor(self.ren, 0, 0, 0, 255)
        s.SDL_RenderFillRect(self.ren, s.SDL_Rect(0, 0, self.w, 44))
        mode, mc, (drawn, grip) = status_labels(inside, beta, alpha)
        self._text(f"t {t:5.1f} s", 12, 11)
        self._text(f"Area {area}", 130, 11, _AREA_COLOURS.get(area, (235, 235, 235)))
        self._text(mode, 230, 11, mc)
        if x_h is not None:
            self._text(drawn, self.w - 400, 4, (255, 220, 60), small=True)
            self._text(grip, self.w - 400, 23, small=True)
            self._gripper_bar(alpha / max(1e-9, self._alpha_max))
        if x_h is not None:
            legend = (
                "white: the vehicle   yellow: your region (gripper open = large, squeezed = "
                "small)   +: its centre (your stick)   red: obstacle"
            )
        else:
            legend = (
                "white: the vehicle   follow the path with the stick; its force guides you   red: obstacle"
            )
        self._text(legend, 12, self.h - 56, (200, 205, 215), small=True)
        if header:
            self._text(header, 12, self.h - 30, (160, 170, 190))
        if screenshot is not None:
            self.screenshot(screenshot)
        s.SDL_RenderPresent(self.ren)

    _alpha_max = 1.0

    def set_alpha_max(self, alpha_max: float) -> None:
        """Full scale of the gripper bar (m).

        Parameters
        ----------
        alpha_max : float
            The region's largest radius (m).
        """
        self._alpha_max = float(alpha_max)

    def _gripper_bar(self, f: float) -> None:
        s = self._s
        f = min(max(f, 0.0), 1.0)
        x0, y0, w, h = self.w - 150, 14, 130, 16
        s.SDL_SetRenderDrawColor(self.ren, 80, 80, 80, 255)
        s.SDL_RenderDrawRect(self.ren, s.SDL_Rect(x0, y0, w, h))
        s.SDL_SetRenderDrawColor(self.ren, 255, 220, 60, 255)
        s.SDL_RenderFillRect(self.ren, s.SDL_Rect(x0 + 1, y0 + 1, int((w - 2) * f), h - 2))

    def _minimap(self, x_a: tuple[float, float], obstacle_y: float) -> None:
        s, gfx = self._s, self._gfx
        lo, hi = self._mm
        W, H = 220, 150
        x0, y0 = self.w - W - 10, 54
        k = min((W - 16) / (hi[0] - lo[0]), (H - 16) / (hi[1] - lo[1]))
        s.SDL_SetRenderDrawColor(self.ren, 0, 0, 0, 255)
        s.SDL_RenderFillRect(self.ren, s.SDL_Rect(x0, y0, W, H))

        def mp(x: float, y: float) -> tuple[int, int]:
            return int(x0 + 8 + k * (x - lo[0])), int(y0 + H - 8 - k * (y - lo[1]))

        mm = np.column_stack(
            [x0 + 8 + k * (self._mm_pts[:, 0] - lo[0]), y0 + H - 8 - k * (self._mm_pts[:, 1] - lo[1])]
        )
        self._polyline(mm, (150, 150, 170), 1)
        X, Y = mp(*x_a)
        gfx.filledCircleRGBA(self.ren, X, Y, 4, 255, 255, 255, 255)
        ob = self.sc.obstacle
        X, Y = mp(ob.track_x, obstacle_y)
        if y0 <= Y < y0 + H:
            gfx.filledCircleRGBA(self.ren, X, Y, 3, 230, 60, 60, 255)

    def pause(self, lines: list[str]) -> None:
        """Draw the pause screen: ``lines`` centred, the first one large.

        Parameters
        ----------
        lines : list of str
        """
        self._clear()
        y = self.h // 3
        for i, line in enumerate(lines):
            self._text(
                line, self.w // 2, y, (255, 255, 255) if i == 0 else (200, 210, 230), big=i == 0, centre=True
            )
            y += 56 if i == 0 else 32
        self._s.SDL_RenderPresent(self.ren)

    def screenshot(self, path: str | os.PathLike[str]) -> None:
        """Save what the renderer holds now (before it is presented) as a PNG, atomically.

        Parameters
        ----------
        path : str or path-like
        """
        s = self._s
        buf = (ctypes.c_uint8 * (self.w * self.h * 4))()
        if s.SDL_RenderReadPixels(self.ren, None, s.SDL_PIXELFORMAT_ABGR8888, buf, self.w * 4) != 0:
            raise BenchError(f"SDL_RenderReadPixels failed: {s.SDL_GetError().decode(errors='replace')}")
        img = np.frombuffer(bytes(buf), dtype=np.uint8).reshape(self.h, self.w, 4)[:, :, :3].copy()
        import matplotlib.image as mpimg

        with atomic_path(path) as tmp:
            mpimg.imsave(tmp, img, format="png")

    def close(self) -> None:
        """Close the window (idempotent)."""
        s, ttf = self._s, self._ttf
        if self.ren:
            ttf.TTF_CloseFont(self.font)
            ttf.TTF_CloseFont(self.font_big)
            ttf.TTF_CloseFont(self.font_small)
            s.SDL_DestroyRenderer(self.ren)
            s.SDL_DestroyWindow(self.win)
            self.ren = None

"""Figures of the pilot experiment, in the layout of the paper's Figs. 4-6.

Built on :class:`matplotlib.figure.Figure` without :mod:`matplotlib.pyplot`, so nothing
global (backend, rc settings) changes on import and no display is needed; PNG output goes
through the Agg renderer.

* :func:`plot_trajectories` (Fig. 4): the path coloured by area, the obstacle's track,
  and the vehicle's trajectory under each method.
* :func:`plot_region` (Fig. 5): lateral (x) and vertical (y) position over time, the
  vehicle (red) and the region's centre (green) with the band ``x_h +/- beta``.
* :func:`plot_inputs` (Fig. 6): the inputs ``u_a``, ``u_c``, ``u_h`` over time, per axis.

The figures take arrays, not the simulator's types: a run is any object with the attributes of
:class:`FigureLog` (the simulator's :class:`~hcbf_qp.sim.loop.SimLog`, which the bench's trials
are too, or a :class:`types.SimpleNamespace` of arrays read from a file), so this module sits
below the simulator and imports nothing of it. A run lacking an attribute, or whose arrays do not have
one row per sample, is refused with an :class:`~hcbf_qp.errors.InvalidInputError` before
anything is drawn.

The functions return a :class:`~matplotlib.figure.Figure` that no pyplot window manages: in
a notebook show it with ``IPython.display.display(fig)`` (or make it the cell's last
expression), save it with :func:`save_figure` (atomically: :func:`hcbf_qp.atomic.atomic_path`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .atomic import atomic_path
from .errors import InvalidInputError, ShapeError

__all__ = [
    "FigureArea",
    "FigureLog",
    "FigureObstacle",
    "FigurePath",
    "FigureScenario",
    "plot_inputs",
    "plot_region",
    "plot_trajectories",
    "save_figure",
]


class FigureArea(Protocol):
    """One area of the task: its name and where it starts and ends along the path (m)."""

    @property
    def name(self) -> str: ...  # noqa: D102
    @property
    def s_start(self) -> float: ...  # noqa: D102
    @property
    def s_end(self) -> float: ...  # noqa: D102


class FigurePath(Protocol):
    """The reference path: its length (m) and points along it."""

    @property
    def length(self) -> float: ...  # noqa: D102

    def sample(self, ds: float = 0.05) -> np.ndarray:
        """Points along the path, the end included.

        Parameters
        ----------
        ds : float
            Spacing along the path (m); the figures ask for 0.05.

        Returns
        -------
        ndarray (M, 2)
            The points (m).
        """
        ...


class FigureObstacle(Protocol):
    """The moving obstacle: its vertical track ``x = track_x``, start, speed and radius (m, m/s)."""

    @property
    def track_x(self) -> float: ...  # noqa: D102
    @property
    def path_y(self) -> float: ...  # noqa: D102
    @property
    def start_below(self) -> float: ...  # noqa: D102
    @property
    def speed(self) -> float: ...  # noqa: D102
    @property
    def radius(self) -> float: ...  # noqa: D102


class FigureScenario(Protocol):
    """The task a run was on: its path, areas and obstacle (:class:`hcbf_qp.sim.scenario.Scenario`)."""

    @property
    def path(self) -> FigurePath: ...  # noqa: D102
    @property
    def areas(self) -> Sequence[FigureArea]: ...  # noqa: D102
    @property
    def obstacle(self) -> FigureObstacle: ...  # noqa: D102


class FigureLog(Protocol):
    r"""What the figures read of one run (N samples); :class:`hcbf_qp.sim.loop.SimLog` is one.

    Attributes
    ----------
    t : ndarray (N,)
        Time (s).
    dt : float
        Sample interval (s), for the 0.1 s moving average of Fig. 6.
    x_a, x_h : ndarray (N, 2)
        Vehicle position and region centre (m).
    u_c, u_h, u_a : ndarray (N, 2)
        F-AC, HSC and applied inputs (m/s).
    beta : ndarray (N,)
        The region's radius :math:`\beta` (m).
    progress : ndarray (N,)
        Arc length along the path (m): where each area starts and ends in time.
    obstacle_y : ndarray (N,)
        The obstacle centre's height (m).
    t_trigger : float or None
        When the obstacle started (s); ``None``: it never did.
    scenario : FigureScenario
        The path, areas and obstacle.
    """

    @property
    def t(self) -> np.ndarray: ...  # noqa: D102
    @property
    def dt(self) -> float: ...  # noqa: D102
    @property
    def x_a(self) -> np.ndarray: ...  # noqa: D102
    @property
    def x_h(self) -> np.ndarray: ...  # noqa: D102
    @property
    def u_c(self) -> np.ndarray: ...  # noqa: D102
    @property
    def u_h(self) -> np.ndarray: ...  # noqa: D102
    @property
    def u_a(self) -> np.ndarray: ...  # noqa: D102
    @property
    def beta(self) -> np.ndarray: ...  # noqa: D102
    @property
    def progress(self) -> np.ndarray: ...  # noqa: D102
    @property
    def obstacle_y(self) -> np.ndarray: ...  # noqa: D102
    @property
    def t_trigger(self) -> float | None: ...  # noqa: D102
    @property
    def scenario(self) -> FigureScenario: ...  # noqa: D102


_SERIES = {
    "t": 1, "beta": 1, "progress": 1, "obstacle_y": 1, "x_a": 2, "x_h": 2, "u_c": 2, "u_h": 2, "u_a": 2,
}
"""The arrays a figure may read and their number of dimensions ((N,) or (N, 2))."""


def _check_log(argument: str, log: Any, arrays: Sequence[str], scalars: Sequence[str] = ()) -> None:
    """Refuse a run that lacks an attribute the figure reads, or whose arrays disagree in length."""
    names = [*arrays, "t", *scalars, "scenario"]
    missing = [a for a in dict.fromkeys(names) if not hasattr(log, a)]
    if missing:
        raise InvalidInputError(
            argument, log, "a run log with " + ", ".join(dict.fromkeys(names)) + " (e.g. hcbf_qp.sim.SimLog)",
            "missing: " + ", ".join(missing),
        )
    n = np.shape(log.t)[0] if np.ndim(log.t) == 1 else -1
    for a in dict.fromkeys(["t", *arrays]):
        shape = np.shape(getattr(log, a))
        want = (n,) if _SERIES[a] == 1 else (n, 2)
        if n < 1 or shape != want:
            raise ShapeError(
                f"{argument}.{a}", getattr(log, a),
                f"an array of shape {want if n >= 1 else '(N,) with N >= 1'} (one row per sample of t)",
            )


_AREA_COLOURS = {"A": "tab:blue", "B": "tab:orange", "C": "tab:purple"}
_METHOD_LABELS = {"proposed": "Proposed", "simple_hsc": "Simple HSC", "automation": "F-AC alone"}


def _area_spans(log: FigureLog) -> list[tuple[str, float, float]]:
    """(name, t_enter, t_leave) of each area from the log's progress."""
    out = []
    for ar in log.scenario.areas:
        hit0 = np.flatnonzero(log.progress >= ar.s_start)
        hit1 = np.flatnonzero(log.progress >= ar.s_end)
        t0 = float(log.t[hit0[0]]) if hit0.size and ar.s_start > 0 else 0.0
        t1 = float(log.t[hit1[0]]) if hit1.size else float(log.t[-1])
        out.append((ar.name, t0, t1))
    return out


def _mark_areas(ax: Axes, log: FigureLog) -> None:
    for name, t0, t1 in _area_spans(log):
        ax.axvspan(t0, t1, color=_AREA_COLOURS.get(name, "grey"), alpha=0.07, lw=0)
        ax.text(
            0.5 * (t0 + t1),
            1.0,
            f"Area {name}",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=8,
        )


def plot_trajectories(logs: Mapping[str, FigureLog], title: str = "") -> Figure:
    """Fig. 4: the vehicle's trajectories under each method, one panel per method.

    Parameters
    ----------
    logs : mapping of str to FigureLog
        Method name (``"simple_hsc"``, ``"proposed"``, ...) to its run (a
        :class:`~hcbf_qp.sim.loop.SimLog` or any :class:`FigureLog`), same scenario: the
        first run's path, areas and obstacle are drawn in every panel.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per run (x against y, m, equal aspect), a shared legend below.
    """
    if not isinstance(logs, Mapping) or not logs:
        raise InvalidInputError("logs", logs, "a mapping of method name to run log with at least one entry")
    for name, log in logs.items():
        _check_log(f"logs[{name!r}]", log, ("x_a", "obstacle_y"), ("t_trigger",))
    first = next(iter(logs.values()))
    sc = first.scenario
    fig = Figure(figsize=(10.0, 2.9 * len(logs) + 1.0), layout="constrained")
    axes = fig.subplots(len(logs), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    pts = sc.path.sample(0.05)
    s_pts = np.linspace(0.0, sc.path.length, pts.shape[0])
    ob = sc.obstacle
    for ax, (name, log) in zip(axes, logs.items()):
        for ar in sc.areas:
            m = (s_pts >= ar.s_start) & (s_pts <= ar.s_end)
            ax.plot(
                pts[m, 0],
                pts[m, 1],
                color=_AREA_COLOURS.get(ar.name, "grey"),
                lw=6,
                alpha=0.25,
                solid_capstyle="butt",
                label=f"path, Area {ar.name}",
            )
            if not m.any():  # an area shorter than the sampling step: nothing to draw or label
                continue
            mid = pts[m][m.sum() // 2]
            ax.annotate(
                f"{ar.name}",
                mid,
                xytext=(0, 14),
                textcoords="offset points",
                ha="center",
                fontsize=11,
                weight="bold",
                color=_AREA_COLOURS.get(ar.name, "grey"),
            )
        ax.plot(pts[:, 0], pts[:, 1], color="k", lw=0.8, ls="--", label="reference path")
        ax.plot(
            [ob.track_x, ob.track_x],
            [ob.path_y - ob.start_below, ob.path_y + 3.0],
            color="tab:green",
            lw=1,
            ls=":",
            label=f"obstacle track (moves up at {ob.speed:.0f} m/s)",
        )
        ax.plot(log.x_a[:, 0], log.x_a[:, 1], color="tab:red", lw=1.2, label="vehicle $x_a$")
        if log.t_trigger is not None:
            k = int(np.argmin(np.hypot(log.x_a[:, 0] - ob.track_x, log.x_a[:, 1] - log.obstacle_y)))
            circ = ob.radius
            th = np.linspace(0, 2 * np.pi, 60)
            ax.fill(
                ob.track_x + circ * np.cos(th),
                log.obstacle_y[k] + circ * np.sin(th),
                color="tab:green",
                alpha=0.5,
                label="obstacle at closest approach",
            )
        ax.set_title(_METHOD_LABELS.get(name, name))
        ax.set_ylabel("vertical position y [m]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("lateral position x [m]")
    axes[0].set_ylim(min(pts[:, 1].min(), ob.path_y) - 2.5, pts[:, 1].max() + 1.5)
    handles, labels = axes[-1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def plot_region(log: FigureLog, title: str = "") -> Figure:
    r"""Fig. 5: lateral and vertical position over time with the region (centre and radius band).

    Parameters
    ----------
    log : FigureLog
        One run, e.g. a :class:`~hcbf_qp.sim.loop.SimLog` (the proposed method's shows the
        region; without a region ``x_h = x_a`` and the band is the gripper radius around the
        vehicle).
    title : str
        Figure title; default none.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels (x and y against time, s), with the areas marked and the radius
        :math:`\beta` (m) dashed on a second axis.
    """
    _check_log("log", log, ("x_a", "x_h", "beta", "progress"))
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for j, (ax, lab) in enumerate(zip(axes, ("lateral position x [m]", "vertical position y [m]"))):
        ax.fill_between(
            log.t,
            log.x_h[:, j] - log.beta,
            log.x_h[:, j] + log.beta,
            color="tab:green",
            alpha=0.2,
            lw=0,
            label=r"region $x_h \pm \beta$",
        )
        ax.plot(log.t, log.x_h[:, j], color="tab:green", lw=1.0, label="region centre $x_h$")
        ax.plot(log.t, log.x_a[:, j], color="tab:red", lw=1.0, label="vehicle $x_a$")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _mark_areas(ax, log)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(loc="upper left", fontsize=8)
    ax2 = axes[1].twinx()
    ax2.plot(log.t, log.beta, color="tab:gray", lw=0.8, ls="--")
    ax2.set_ylabel(r"radius $\beta$ [m] (dashed)", color="tab:gray")
    if title:
        fig.suptitle(title)
    return fig


def plot_inputs(log: FigureLog, title: str = "") -> Figure:
    """Fig. 6: the vehicle input ``u_a``, the F-AC input ``u_c`` and the HSC input ``u_h``, per axis.

    Parameters
    ----------
    log : FigureLog
        One run, e.g. a :class:`~hcbf_qp.sim.loop.SimLog`.
    title : str
        Figure title; default none.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels (x and y inputs in m/s against time, s), with ``u_a`` also as a 0.1 s
        centred moving average and the areas marked.
    """
    _check_log("log", log, ("u_c", "u_h", "u_a", "progress"), ("dt",))
    dt = getattr(log, "dt", None)
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not (0 < dt < np.inf):
        raise InvalidInputError("log.dt", dt, "the sample interval in s, a finite number > 0")
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for j, (ax, lab) in enumerate(zip(axes, ("lateral input (x) [m/s]", "vertical input (y) [m/s]"))):
        ax.plot(log.t, log.u_c[:, j], color="tab:blue", lw=1.0, label="$u_c$ (F-AC)")
        ax.plot(log.t, log.u_h[:, j], color="tab:green", lw=1.0, label="$u_h$ (HSC, joystick)")
        ax.plot(log.t, log.u_a[:, j], color="tab:red", lw=0.5, alpha=0.35, label="$u_a$ (to the vehicle)")
        ax.plot(
            log.t,
            _moving_average(log.u_a[:, j], max(1, round(0.1 / dt))),
            color="tab:red",
            lw=1.2,
            label="$u_a$, 0.1 s moving average",
        )
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _mark_areas(ax, log)
    axes[-1].set_xlabel("time [s]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)  # off the data
    if title:
        fig.suptitle(title)
    return fig


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (shorter windows at the ends)."""
    if n <= 1:
        return x
    c = np.concatenate(([0.0], np.cumsum(x)))
    lo = np.clip(np.arange(x.size) - n // 2, 0, x.size)
    hi = np.clip(np.arange(x.size) + n - n // 2, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def save_figure(fig: Figure, path: str | FilePath, dpi: int = 130) -> FilePath:
    """Write ``fig`` (parent folders created) in the format of the file's extension; return the path.

    The file is written atomically (:func:`hcbf_qp.atomic.atomic_path`): an interrupted or failed
    save leaves the previous file, or none, never half a figure.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, e.g. of :func:`plot_trajectories`.
    path : str or pathlib.Path
        Output file; its extension chooses the format (``.png``, ``.pdf``, ``.svg``, ...;
        PNG when there is none).
    dpi : int
        Resolution (dots per inch); default 130.

    Returns
    -------
    pathlib.Path
        ``path`` as a :class:`pathlib.Path`.
    """
    p = FilePath(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=dpi, format=p.suffix.lstrip(".").lower() or "png")
    return p

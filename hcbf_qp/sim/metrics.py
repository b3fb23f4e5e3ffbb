r"""Task metrics of a run, per area and overall, and cohort statistics.

For a :class:`~hcbf_qp.sim.loop.SimLog` with samples :math:`k` (step ``dt``):

* **area of a sample**: the area holding the vehicle's progress :math:`s_k` (its hinted
  nearest path point); samples past the end of C count in C.
* **RMSE** (m): :math:`\sqrt{\operatorname{mean}_k d_k^2}` over the area's samples, with
  :math:`d_k` the distance from :math:`x_a` to the nearest point of the path (the areas,
  not the run-out), found globally over all segments.
* **required time** (s): from the first sample whose progress reaches the area's start
  to the first that reaches its end (the last sample if it never does: the run did not
  finish).
* **collisions**: contact episodes with the obstacle (centre distance below the sum of
  the radii), counted at their first sample; ``contact_time`` (s) their total duration.
* **effort** (m^2/s): :math:`\int\|u_b\|^2 dt` (the law's correction; 0 without a region).
* **region exits while alpha > 0** (controllers with a region): samples with
  :math:`\alpha_k > 0` and a positive excursion outside the region
  :math:`(x_h, \beta)` (:meth:`RegionLaw.excursion`); ``exits`` counts the episodes,
  ``exit_time`` (s) their duration, ``max_excursion`` (m) the deepest (0 if none);
  ``max_excursion_any`` (m) the deepest at any sample with :math:`\beta > 0`, which adds
  the end of a squeeze (the gripper already shut, the region still contracting) and the
  manual mode (:math:`\beta \approx 0`).
* **sampled-data figures** (added for issue 14; the fields above are unchanged):
  ``exits_deep`` counts the exit episodes while :math:`\alpha > 0` deeper than
  :data:`EXIT_TOLERANCE` (1e-9 m: rounding of a vehicle placed exactly on the boundary is not an
  exit, anything else is); ``chatter_tv`` (m/s^2) the total variation of the applied input per
  second, :math:`\sum_k\|u_{a,k+1} - u_{a,k}\| / T` over the area's consecutive samples;
  ``chatter_hf`` ((m/s)^2) the power of :math:`u_a` above :data:`CHATTER_CUTOFF` (50 Hz), from
  Welch's periodogram (:func:`scipy.signal.welch`, Hann windows of 256 samples, both axes
  summed), i.e. the mean square of its content above 50 Hz; ``effort_applied`` (m^2/s)
  :math:`\int\|u_a - u_c\|^2 dt`, the correction actually applied (after the top-speed
  saturation), beside ``effort`` on the law's :math:`u_b`.

Values are Python floats and ints; a quantity that does not apply is ``None`` (never NaN).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._validate import as_array
from ..errors import InvalidInputError
from .loop import SimLog

__all__ = [
    "CHATTER_CUTOFF",
    "EXIT_TOLERANCE",
    "AreaMetrics",
    "RunMetrics",
    "chatter",
    "cohort_summary",
    "compute_metrics",
    "summary_stats",
]

EXIT_TOLERANCE = 1e-9
"""Depth (m) beyond which a sample outside the region counts in ``exits_deep``."""

CHATTER_CUTOFF = 50.0
"""Frequency (Hz) above which the power of :math:`u_a` counts as chatter."""


@dataclass(frozen=True)
class AreaMetrics:
    r"""Metrics of one area (or ``"all"``): see the module docstring for definitions.

    Attributes
    ----------
    rmse : float
        Root mean square distance of the vehicle to the path over the area's samples (m);
        0 without samples.
    time : float
        Required time (s): from reaching the area's start to reaching its end.
    samples : int
        Number of samples (control steps) in the area.
    collisions : int
        Contact episodes with the obstacle.
    contact_time : float
        Total duration of contact (s).
    effort : float
        :math:`\int\|u_b\|^2 dt` (m^2/s).
    exits : int or None
        Region-exit episodes while :math:`\alpha > 0`; None without a region.
    exit_time : float or None
        Their total duration (s); None without a region.
    max_excursion : float or None
        Deepest excursion outside the region while :math:`\alpha > 0` (m; 0 if none); None
        without a region.
    max_excursion_any : float or None
        Deepest excursion at any sample with :math:`\beta > 0` (m; 0 if none); None
        without a region.
    active_fraction : float
        Fraction of the area's samples at which the law intervenes (0 without samples).
    min_clearance : float or None
        Smallest gap between the vehicle's and the obstacle's surfaces after the obstacle
        started (m; negative while in contact); None if it never started within the block.
    exits_deep : int or None
        Exit episodes while :math:`\alpha > 0` deeper than :data:`EXIT_TOLERANCE` (1e-9 m); None
        without a region.
    chatter_tv : float
        Total variation of :math:`u_a` per second over the area (m/s^2).
    chatter_hf : float
        Power of :math:`u_a` above :data:`CHATTER_CUTOFF` (50 Hz), ((m/s)^2).
    effort_applied : float
        :math:`\int\|u_a - u_c\|^2 dt` (m^2/s): the correction applied after saturation.
    """

    rmse: float
    time: float
    samples: int
    collisions: int
    contact_time: float
    effort: float
    exits: int | None
    exit_time: float | None
    max_excursion: float | None
    max_excursion_any: float | None
    active_fraction: float
    min_clearance: float | None = None
    """Smallest gap between the vehicle's and the obstacle's surfaces after the obstacle
    started (m; negative while in contact), None if it never started within the block."""
    exits_deep: int | None = None
    """Exit episodes while alpha > 0 deeper than :data:`EXIT_TOLERANCE`; None without a region."""
    chatter_tv: float = 0.0
    """Total variation of :math:`u_a` per second over the area (m/s^2)."""
    chatter_hf: float = 0.0
    """Power of :math:`u_a` above :data:`CHATTER_CUTOFF` ((m/s)^2)."""
    effort_applied: float = 0.0
    """:math:`\\int\\|u_a - u_c\\|^2 dt` (m^2/s): the applied correction, after saturation."""


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run.

    Attributes
    ----------
    controller : str
    finished : bool
    areas : dict of str to AreaMetrics
        ``"A"``, ``"B"``, ``"C"`` and ``"all"``.
    """

    controller: str
    finished: bool
    areas: dict[str, AreaMetrics]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "controller": self.controller,
            "finished": self.finished,
            "areas": {k: asdict(v) for k, v in self.areas.items()},
        }


def chatter(u: Any, dt: float) -> tuple[float, float]:
    r"""``(total variation per second, power above 50 Hz)`` of an input series.

    Parameters
    ----------
    u : array_like, shape (N, m)
        Consecutive samples of an input (m/s).
    dt : float
        Sample period (s).

    Returns
    -------
    (float, float)
        :math:`\sum_k\|u_{k+1} - u_k\| / (N\,\Delta t)` (m/s^2) and the integral of Welch's
        power spectral density above :data:`CHATTER_CUTOFF`, summed over the axes ((m/s)^2); both
        0 for fewer than 2 samples (the power for fewer than 8).
    """
    from scipy.signal import welch

    a = np.asarray(u, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    N = a.shape[0]
    if N < 2:
        return 0.0, 0.0
    tv = float(np.sum(np.sqrt(np.sum(np.diff(a, axis=0) ** 2, axis=1)))) / (N * dt)
    if N < 8:
        return tv, 0.0
    f, pxx = welch(a, fs=1.0 / dt, nperseg=min(256, N), axis=0)
    df = float(f[1] - f[0])
    hf = float(np.sum(pxx[f > CHATTER_CUTOFF]) * df)
    return tv, hf


_GRIDS: weakref.WeakKeyDictionary[Any, Any] = weakref.WeakKeyDictionary()


def _grid(path: Any) -> Any:
    """The path's :class:`~hcbf_qp.sim.lockstep_path.GridProject` (built once per path, ~40 ms).

    ``Path.project``'s global nearest points, bit for bit, 3-5 times faster: a grid over the plane
    skips the segments that cannot be nearest (tests/test_sim_lockstep.py and
    tests/test_sim_metrics.py check the equality).
    """
    g = _GRIDS.get(path)
    if g is None:
        from .lockstep_path import GridProject

        g = GridProject(path)
        _GRIDS[path] = g
    return g


def _episodes(mask: np.ndarray) -> int:
    """Number of runs of ``True`` in a boolean array."""
    if mask.size == 0:
        return 0
    m = mask.astype(np.int8)
    return int(m[0] + np.count_nonzero(np.diff(m) == 1))


def compute_metrics(log: SimLog, region_law: Any = None) -> RunMetrics:
    """Metrics of a run.

    Parameters
    ----------
    log : SimLog
    region_law : RegionLaw, optional
        The law whose region defines the exits (its ``excursion``); ``None`` for
        controllers without a region (exit metrics are then ``None``).
    """
    if not isinstance(log, SimLog):
        raise InvalidInputError("log", log, "a SimLog")
    sc = log.scenario
    dt = log.dt
    n = len(log)
    fin = sc.finish_s
    xa = as_array("log.x_a", log.x_a, (n, 2))  # Path.project's check
    s_near, d = _grid(sc.path).project(xa[:, 0], xa[:, 1])  # = Path.project, bit for bit
    beyond = s_near > fin
    if beyond.any():  # nearest point on the run-out: measure to the end of C instead
        ex, ey = sc.path.point(fin)
        d = np.where(beyond, np.hypot(log.x_a[:, 0] - ex, log.x_a[:, 1] - ey), d)
    ends = np.array(sc.area_ends)
    area_idx = np.minimum(np.searchsorted(ends, log.progress, side="right"), len(sc.areas) - 1)

    ob = sc.obstacle
    if log.t_trigger is not None:
        dist_o = np.hypot(log.x_a[:, 0] - ob.track_x, log.x_a[:, 1] - log.obstacle_y)
        gap = dist_o - (ob.radius + sc.vehicle_radius)
        started = log.t >= log.t_trigger
        contact = (gap < 0.0) & started
    else:
        gap = None
        started = np.zeros(n, dtype=bool)
        contact = np.zeros(n, dtype=bool)
    ub2 = log.u_b[:, 0] ** 2 + log.u_b[:, 1] ** 2
    corr = log.u_a - log.u_c
    ua2 = corr[:, 0] ** 2 + corr[:, 1] ** 2
    exc: np.ndarray | None = None
    outside: np.ndarray | None = None
    outside_any: np.ndarray | None = None
    if region_law is not None:
        exc = np.asarray(region_law.excursion(log.x_a, log.x_h, log.beta), dtype=float)
        outside = (exc > 0.0) & (log.alpha > 0.0)
        outside_any = (exc > 0.0) & (log.beta > 0.0)

    def first_time(s_mark: float) -> float:
        hit = np.flatnonzero(log.progress >= s_mark)
        return float(log.t[hit[0]]) if hit.size else float(log.t[-1])

    def block(mask: np.ndarray, t0: float, t1: float) -> AreaMetrics:
        k = int(np.count_nonzero(mask))
        rmse = float(math.sqrt(float(np.mean(d[mask] ** 2)))) if k else 0.0
        cmask = contact & mask
        if exc is not None and outside is not None and outside_any is not None:
            om = outside & mask
            exits: int | None = _episodes(om)
            exit_time: float | None = float(np.count_nonzero(om) * dt)
            mx: float | None = float(exc[om].max()) if om.any() else 0.0
            oa = outside_any & mask
            mxa: float | None = float(exc[oa].max()) if oa.any() else 0.0
            deep: int | None = _episodes(om & (exc > EXIT_TOLERANCE))
        else:
            exits = exit_time = mx = mxa = deep = None
        tv, hf = chatter(log.u_a[mask], dt) if k else (0.0, 0.0)
        return AreaMetrics(
            rmse=rmse,
            time=float(t1 - t0),
            samples=k,
            collisions=_episodes(cmask),
            contact_time=float(np.count_nonzero(cmask) * dt),
            effort=float(np.sum(ub2[mask]) * dt),
            exits=exits,
            exit_time=exit_time,
            max_excursion=mx,
            max_excursion_any=mxa,
            active_fraction=float(np.count_nonzero(log.intervenes & mask) / k) if k else 0.0,
            min_clearance=(
                float(gap[started & mask].min()) if gap is not None and (started & mask).any() else None
            ),
            exits_deep=deep,
            chatter_tv=tv,
            chatter_hf=hf,
            effort_applied=float(np.sum(ua2[mask]) * dt),
        )

    areas: dict[str, AreaMetrics] = {}
    for j, ar in enumerate(sc.areas):
        areas[ar.name] = block(area_idx == j, first_time(ar.s_start) if j else 0.0, first_time(ar.s_end))
    areas["all"] = block(np.ones(n, dtype=bool), 0.0, first_time(sc.areas[-1].s_end))
    return RunMetrics(controller=log.controller, finished=bool(log.finished), areas=areas)


def summary_stats(values: Sequence[float]) -> dict[str, float | int]:
    """``{"mean", "sd", "min", "max", "n"}`` of a sequence (sd with ddof = 1; 0 for one value)."""
    a = np.asarray(list(values), dtype=float)
    if a.size == 0:
        raise InvalidInputError("values", values, "at least one value")
    sd = float(np.std(a, ddof=1)) if a.size > 1 else 0.0
    return {
        "mean": float(np.mean(a)),
        "sd": sd,
        "min": float(np.min(a)),
        "max": float(np.max(a)),
        "n": int(a.size),
    }


_COHORT_FIELDS = (
    "rmse",
    "time",
    "collisions",
    "contact_time",
    "effort",
    "exits",
    "exit_time",
    "max_excursion",
    "max_excursion_any",
    "exits_deep",
    "chatter_tv",
    "chatter_hf",
    "effort_applied",
)


def cohort_summary(runs: Sequence[RunMetrics]) -> dict[str, dict[str, dict[str, float | int]]]:
    """Mean, sd, min, max of every metric over a cohort's runs of one controller.

    Returns ``{area: {metric: stats}}``; metrics that are ``None`` for these runs are left out.

    Parameters
    ----------
    runs : sequence of RunMetrics
        At least one run, all with the areas of the first (e.g. one controller's runs of
        :func:`~hcbf_qp.sim.reproduce.run_cohort`).

    Returns
    -------
    dict
        ``{area: {metric: {"mean", "sd", "min", "max", "n"}}}`` over ``rmse``, ``time``,
        ``collisions``, ``contact_time``, ``effort`` and the exit metrics (sd with
        ddof = 1, 0 for one run).

    Raises
    ------
    InvalidInputError
        ``runs`` is empty.
    """
    if not runs:
        raise InvalidInputError("runs", runs, "at least one RunMetrics")
    out: dict[str, dict[str, dict[str, float | int]]] = {}
    for area in runs[0].areas:
        out[area] = {}
        for f in _COHORT_FIELDS:
            vals = [getattr(r.areas[area], f) for r in runs]
            if any(v is None for v in vals):
                continue
            out[area][f] = summary_stats(vals)
    return out

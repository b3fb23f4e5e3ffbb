r"""The path-following task of the pilot experiment: path, three areas, obstacle, vehicle.

The paper's path figure (Fig. 3) is missing from the source, so the path is designed here
(``docs/simulation.md``, "The path"). Starting at the origin heading +x (east):

* **Area A, smooth manoeuvring** (29.39 m at 1.5 m/s, about 19.6 s): a 2 m straight, then
  an S of three arcs of radius 4.2 m (left 90 deg, right 180 deg, left 90 deg), then a
  1 m straight.
* **Area B, obstacle** (7.5 m at 1.5 m/s): a straight segment heading east. When the
  vehicle enters B, a round obstacle (radius 0.5 m) 9 m below the path, on a vertical
  track 4.5 m into B, starts moving up at 3 m/s. It reaches the path after 3.0 s, exactly
  when a vehicle that kept going at 1.5 m/s would be there: the operator must stop (or
  dodge).
* **Area C, high-precision tracking** (24.0 m at 1.0 m/s, about 24 s): four tight arcs of
  radius 2.5 m (left 90, right 180, left 180, right 90 deg) and a 0.44 m straight.
* A 3 m straight **run-out** after C (not part of any area) keeps the F-AC's look-ahead
  point off the path's end; the task ends when the vehicle's progress reaches the end
  of C.

The automation's per-area speeds are chosen so the proposed method, which runs the F-AC
inside the operator's region, takes about the paper's times (Table 1: 19.6, 7.7, 24.0 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .._validate import as_float
from ..errors import InvalidInputError, OutOfRangeError
from .path import Path

__all__ = ["AREA_NAMES", "Area", "Obstacle", "Scenario", "default_scenario"]

AREA_NAMES: tuple[str, ...] = ("A", "B", "C")


@dataclass(frozen=True)
class Area:
    """A stretch of the path with its own automation speed.

    Attributes
    ----------
    name : str
    s_start, s_end : float
        Arc-length bounds (m), ``s_start < s_end``.
    speed : float
        The F-AC's cruise speed in this area (m/s).
    """

    name: str
    s_start: float
    s_end: float
    speed: float

    @property
    def length(self) -> float:
        """``s_end - s_start`` (m)."""
        return self.s_end - self.s_start


@dataclass(frozen=True)
class Obstacle:
    r"""The moving obstacle of Area B.

    When the vehicle's progress first reaches ``trigger_s`` (the start of B), the obstacle
    appears at ``(track_x, path_y - start_below)`` and moves up (+y) at ``speed``.

    Attributes
    ----------
    track_x : float
        x of its vertical track (m).
    path_y : float
        y of the path where the track crosses it (m).
    start_below : float
        Initial distance below the path (m); default 9 m, so the obstacle's centre crosses
        the path 3 s after the trigger, when a vehicle at 1.5 m/s would be 4.5 m into B.
    speed : float
        Upward speed (m/s); the paper's 3 m/s.
    radius : float
        Obstacle radius (m); 0.5 m (the paper's "green object" has no stated size).
    trigger_s : float
        Arc length at which it starts (m).
    """

    track_x: float
    path_y: float
    start_below: float = 9.0
    speed: float = 3.0
    radius: float = 0.5
    trigger_s: float = 0.0

    def y(self, t_since_trigger: float) -> float:
        """Centre height (m) at time ``t_since_trigger`` (s) after the trigger.

        Parameters
        ----------
        t_since_trigger : float
            Time since the obstacle started (s); a negative time gives the start height.

        Returns
        -------
        float
        """
        return self.path_y - self.start_below + self.speed * max(0.0, t_since_trigger)

    def clear_time(self, vehicle_radius: float) -> float:
        """Time after the trigger (s) when the obstacle's lower edge passes ``path_y + vehicle_radius``.

        Parameters
        ----------
        vehicle_radius : float
            Radius of the vehicle's body (m), ``>= 0``: the obstacle has cleared a vehicle
            stopped on the path once its lower edge is above the vehicle.

        Returns
        -------
        float
            ``(start_below + radius + vehicle_radius) / speed``.
        """
        return (self.start_below + self.radius + vehicle_radius) / self.speed


@dataclass(frozen=True)
class Scenario:
    """Path, areas, obstacle and vehicle of the task.

    Attributes
    ----------
    path : Path
        The whole path including the run-out.
    areas : tuple of Area
        A, B, C in order, contiguous, starting at s = 0.
    obstacle : Obstacle
    vehicle_radius : float
        Vehicle body radius for collisions (m); 0.3 m (a small ROV, e.g. BlueROV2 is
        0.46 x 0.34 m).
    v_max : float
        Vehicle top speed (m/s); the paper's 2 m/s (its contraction limit uses 2).
    finish_s : float
        The task ends when the progress reaches it (m): the end of C.
    t_max : float
        Cap on the simulated time (s); a run that has not finished by then is reported as
        unfinished.
    """

    path: Path
    areas: tuple[Area, ...]
    obstacle: Obstacle
    vehicle_radius: float = 0.3
    v_max: float = 2.0
    finish_s: float = field(default=0.0)
    t_max: float = 150.0

    def __post_init__(self) -> None:
        if not self.areas:
            raise InvalidInputError("areas", self.areas, "at least one Area")
        if self.areas[0].s_start != 0.0:
            raise InvalidInputError("areas[0].s_start", self.areas[0].s_start, "0.0")
        for k, ar in enumerate(self.areas):
            if not ar.s_start < ar.s_end:
                raise InvalidInputError(f"areas[{k}]", ar, "s_start < s_end")
            if k and ar.s_start != self.areas[k - 1].s_end:
                raise InvalidInputError(f"areas[{k}].s_start", ar.s_start, "the previous area's s_end")
            as_float(f"areas[{k}].speed", ar.speed, positive=True)
        if self.areas[-1].s_end > self.path.length:
            raise OutOfRangeError(
                "areas[-1].s_end", self.areas[-1].s_end, f"<= path length {self.path.length}"
            )
        as_float("vehicle_radius", self.vehicle_radius, nonnegative=True)
        as_float("v_max", self.v_max, positive=True)
        as_float("t_max", self.t_max, positive=True)
        if self.finish_s == 0.0:
            object.__setattr__(self, "finish_s", self.areas[-1].s_end)

    def area_index(self, s: float) -> int:
        """Index of the area holding progress ``s`` (clamped to the first and last).

        Parameters
        ----------
        s : float
            Progress along the path (m).

        Returns
        -------
        int
            The first area whose ``s_end`` exceeds ``s``; the last area beyond the end.
        """
        for k, ar in enumerate(self.areas):
            if s < ar.s_end:
                return k
        return len(self.areas) - 1

    @property
    def area_ends(self) -> tuple[float, ...]:
        """``s_end`` of every area (m)."""
        return tuple(a.s_end for a in self.areas)

    @property
    def area_speeds(self) -> tuple[float, ...]:
        """F-AC speed of every area (m/s)."""
        return tuple(a.speed for a in self.areas)


# The designed path (see the module docstring); lengths in m, sweeps in degrees.
_A_MOVES = [("line", 2.0), ("arc", 4.2, 90.0), ("arc", 4.2, -180.0), ("arc", 4.2, 90.0), ("line", 1.0)]
_B_LENGTH = 7.5
_C_MOVES = [
    ("arc", 2.5, 90.0),
    ("arc", 2.5, -180.0),
    ("arc", 2.5, 180.0),
    ("arc", 2.5, -90.0),
    ("line", 0.44),
]
_RUN_OUT = 3.0
_OBSTACLE_INTO_B = 4.5


def default_scenario(
    speed_A: float = 1.5,
    speed_B: float = 1.5,
    speed_C: float = 1.0,
    t_max: float = 150.0,
    origin: tuple[float, float] = (0.0, 0.0),
) -> Scenario:
    """The designed task of the module docstring.

    Parameters
    ----------
    speed_A, speed_B, speed_C : float
        F-AC cruise speed per area (m/s), ``0 < v <= 2`` (the vehicle's top speed).
        Defaults 1.5, 1.5, 1.0 m/s: with the area lengths 29.39, 7.5, 24.0 m they give the
        paper's proposed-method times (19.6 s in A, 24 s in C; B is dominated by the stop).
    t_max : float
        Cap on the simulated time (s).
    origin : (float, float)
        Start of the path (m). The task is the same anywhere; only a rule that depends on
        where the origin is (the as-printed contraction limit) can tell the difference.
    """
    speeds = [
        as_float(n, v, positive=True)
        for n, v in (("speed_A", speed_A), ("speed_B", speed_B), ("speed_C", speed_C))
    ]
    for n, v in zip(("speed_A", "speed_B", "speed_C"), speeds):
        if v > 2.0:
            raise OutOfRangeError(n, v, "a speed <= 2 m/s (the vehicle's top speed)")
    moves = [*_A_MOVES, ("line", _B_LENGTH), *_C_MOVES, ("line", _RUN_OUT)]
    path = Path.from_moves(moves, start=origin)
    nA = len(_A_MOVES)
    sA = path.segments[nA].s0
    b_seg = path.segments[nA]
    sB = sA + _B_LENGTH
    sC = path.segments[-1].s0
    areas = (Area("A", 0.0, sA, speeds[0]), Area("B", sA, sB, speeds[1]), Area("C", sB, sC, speeds[2]))
    bx, by = b_seg.start
    obstacle = Obstacle(
        track_x=bx + _OBSTACLE_INTO_B * math.cos(b_seg.heading),
        path_y=by + _OBSTACLE_INTO_B * math.sin(b_seg.heading),
        trigger_s=sA,
    )
    return Scenario(path=path, areas=areas, obstacle=obstacle, t_max=as_float("t_max", t_max, positive=True))

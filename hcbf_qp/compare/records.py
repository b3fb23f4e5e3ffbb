"""The comparison's records: one run of one formulation, and every run of one formulation.

:class:`RunRecord` holds one run's numbers (an operator of the pilot cohort or one stress
episode); :class:`FormulationResult` holds a formulation's runs and reduces them to the table's
summary (:meth:`FormulationResult.summary`). Both are plain data, JSON-ready through
``to_dict`` / ``summary``; the columns are described in :mod:`hcbf_qp.compare`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["EXIT_TOLERANCE", "PAPER", "FormulationResult", "RunRecord"]

PAPER = "paper"
"""Name of the reference row: the paper's closed form (:func:`hcbf_qp.paper.proposed_law`)."""
EXIT_TOLERANCE = 1e-9
"""Depth (m) beyond which an exit counts in the ``exits>1nm`` column.

The simulator's :data:`hcbf_qp.sim.metrics.EXIT_TOLERANCE`, which the records are computed
with; repeated here so that importing :mod:`hcbf_qp.compare` does not import the simulator
(``tests/test_compare_golden.py`` checks the two are equal)."""


@dataclass
class RunRecord:
    r"""One run (an operator of the pilot cohort, or one stress episode) of one formulation.

    Lengths in m, times in s, effort in m^2/s; ``None`` where a quantity does not apply.

    Attributes
    ----------
    run : int
        Operator index (pilot) or episode index (stress).
    steps : int
        Control steps run.
    finished : bool
        The task finished (pilot) / the episode ran to its end (stress).
    exits : int
        Region exits (see the module docstring).
    deepest, deepest_any : float
        The two deepest-excursion figures (m).
    effort : float
        :math:`\int\|u_b\|^2 dt` (m^2/s).
    rmse : float
        Tracking error (m).
    task_time : float or None
        Task time (s, pilot).
    margin : float or None
        Worst exit over one step of relative motion (stress).
    collisions : int
        Contact episodes with the obstacle.
    clearance : float or None
        Smallest distance to the obstacle minus both radii (m).
    statuses : dict of str to int
        Steps per shield status.
    error, error_time : str or None, float or None
        The error that ended the run and when (s).
    times : ndarray
        Every step's solve time (s).
    areas : dict of str to dict
        Pilot: per area (``"A"``, ``"B"``, ``"C"``, ``"all"``) its ``rmse`` (m) and ``time``
        (s), for the paired differences; empty for stress episodes.
    exits_deep : int
        Exits deeper than 1e-9 m (see the module docstring).
    chatter_tv, chatter_hf : float
        Chatter of :math:`u_a` in Area B (pilot) or the episode (stress): m/s^2, (m/s)^2.
    effort_applied : float
        :math:`\int\|u_a - u_c\|^2 dt` (m^2/s).
    """

    run: int
    steps: int = 0
    finished: bool = False
    exits: int = 0
    deepest: float = 0.0
    deepest_any: float = 0.0
    effort: float = 0.0
    rmse: float = 0.0
    task_time: float | None = None
    margin: float | None = None
    collisions: int = 0
    clearance: float | None = None
    statuses: dict[str, int] = field(default_factory=dict)
    error: str | None = None
    error_time: float | None = None
    times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    areas: dict[str, dict[str, float]] = field(default_factory=dict)
    exits_deep: int = 0
    chatter_tv: float = 0.0
    chatter_hf: float = 0.0
    effort_applied: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (times left out: the row has their statistics)."""
        d = asdict(self)
        d.pop("times")
        return d


@dataclass
class FormulationResult:
    """Every run of one formulation, and its summary.

    Attributes
    ----------
    name : str
    backend : str
    rows : int
        Constraint rows of its shield.
    description : str
    runs : list of RunRecord
    error : str or None
        Why the formulation was not run (e.g. a backend it does not support).
    """

    name: str
    backend: str
    rows: int
    description: str
    runs: list[RunRecord]
    error: str | None = None

    @property
    def ok_runs(self) -> list[RunRecord]:
        """Runs that were not ended by an error."""
        return [r for r in self.runs if r.error is None]

    def summary(self) -> dict[str, Any]:
        """The table's numbers (JSON-ready)."""
        runs = self.runs
        ok = self.ok_runs
        t = np.concatenate([r.times for r in runs]) if runs else np.zeros(0)
        st: dict[str, int] = {}
        for r in runs:
            for k, v in r.statuses.items():
                st[k] = st.get(k, 0) + v

        def mean(vals: list[float]) -> float | None:
            return float(np.mean(vals)) if vals else None

        margins = [r.margin for r in ok if r.margin is not None]
        clear = [r.clearance for r in runs if r.clearance is not None]
        return {
            "formulation": self.name,
            "backend": self.backend,
            "rows": self.rows,
            "runs": len(runs),
            "finished": sum(r.finished for r in runs),
            "exits": int(sum(r.exits for r in runs)),
            "deepest_m": float(max((r.deepest for r in runs), default=0.0)),
            "deepest_any_m": float(max((r.deepest_any for r in runs), default=0.0)),
            "effort": mean([r.effort for r in ok]),
            "rmse_m": mean([r.rmse for r in ok]),
            "task_time_s": mean([r.task_time for r in ok if r.task_time is not None]),
            "margin": float(max(margins)) if margins else None,
            "collisions": int(sum(r.collisions for r in runs)),
            "min_clearance_m": float(min(clear)) if clear else None,
            "steps": int(sum(r.steps for r in runs)),
            "statuses": st,
            "not_optimal": {k: v for k, v in st.items() if k != "optimal"},
            "raised": [
                {"run": r.run, "error": r.error, "t": r.error_time} for r in runs if r.error is not None
            ],
            "solve_median_us": float(np.median(t) * 1e6) if t.size else None,
            "solve_p99_us": float(np.percentile(t, 99) * 1e6) if t.size else None,
            "error": self.error,
            "exits_deep": int(sum(r.exits_deep for r in runs)),
            "chatter_tv": mean([r.chatter_tv for r in ok]),
            "chatter_hf": mean([r.chatter_hf for r in ok]),
            "effort_applied": mean([r.effort_applied for r in ok]),
        }

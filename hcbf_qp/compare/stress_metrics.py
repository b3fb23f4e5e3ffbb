"""The comparison's numbers for one stress episode: exits, depths, margin, effort, collisions, chatter.

:func:`stress_record` reduces a :class:`~hcbf_qp.compare.stress.StressLog` to a
:class:`~hcbf_qp.compare.records.RunRecord` (the columns are described in
:mod:`hcbf_qp.compare`).
"""

from __future__ import annotations

import numpy as np

from .records import RunRecord
from .stress import StressConfig, StressLog

__all__ = ["stress_record"]


def stress_record(log: StressLog, run: int, cfg: StressConfig) -> RunRecord:
    r"""The comparison's numbers for one stress episode.

    Exits are inside-to-outside transitions while :math:`\beta > 0`, collisions contact
    episodes with the obstacle, chatter that of :func:`hcbf_qp.sim.metrics.chatter`; an exit
    counts in ``exits_deep`` beyond :data:`hcbf_qp.sim.metrics.EXIT_TOLERANCE` (the simulator's
    metrics, imported when a record is made so that importing :mod:`hcbf_qp.compare` stays light).

    Parameters
    ----------
    log : StressLog
        The episode (:func:`hcbf_qp.compare.stress.stress_episode`).
    run : int
        Its index in the comparison.
    cfg : StressConfig
        The configuration it ran with (step, obstacle and vehicle radii).

    Returns
    -------
    RunRecord
        An episode ended by an error keeps the error and its time.
    """
    from ..sim.metrics import EXIT_TOLERANCE, _episodes, chatter

    exc, beta, trav = log.excursion, log.beta, log.travel
    steps = len(log.statuses)
    rec = RunRecord(run=run, steps=steps, finished=log.error is None)
    if steps:
        pos = beta[1:] > 0.0
        out_now = exc[1:] > 0.0
        was_in = exc[:-1] <= 0.0
        trans = out_now & was_in & pos
        rec.exits = int(np.count_nonzero(trans))
        rec.deepest = float(max(0.0, exc[1:][pos].max())) if pos.any() else 0.0
        wide = log.feature[1:] >= 0.01
        rec.deepest_any = float(max(0.0, exc[1:][wide].max())) if wide.any() else 0.0
        ratio = np.where(trans, exc[1:] / np.maximum(trav, 1e-300), 0.0)
        rec.margin = float(ratio.max()) if ratio.size else 0.0
        rec.effort = float(np.sum(log.u_b**2) * cfg.dt)
        rec.rmse = float(np.sqrt(np.mean(np.sum((log.x_a - log.ref) ** 2, axis=1))))
        d = np.sqrt(np.sum((log.x_a - log.obstacle) ** 2, axis=1)) - cfg.obstacle_radius - cfg.vehicle_radius
        rec.collisions = _episodes(d < 0.0)
        rec.clearance = float(d.min())
        deep = (exc[1:] > EXIT_TOLERANCE) & (exc[:-1] <= EXIT_TOLERANCE) & pos
        rec.exits_deep = int(np.count_nonzero(deep))
        if log.u_a is not None:
            rec.chatter_tv, rec.chatter_hf = chatter(log.u_a, cfg.dt)
            u_c = log.u_a - log.u_b
            rec.effort_applied = float(np.sum((log.u_a - u_c) ** 2) * cfg.dt)
    st: dict[str, int] = {}
    for s in log.statuses:
        st[s] = st.get(s, 0) + 1
    rec.statuses = st
    rec.times = log.times
    if log.error is not None:
        rec.error = log.error
        rec.error_time = steps * cfg.dt
    return rec

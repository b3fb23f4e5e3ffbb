"""The pilot scenario: one simulated operator drives the task with one formulation as its law.

:func:`_pilot_run` runs one job of :func:`hcbf_qp.compare.compare` (a formulation, a backend,
its options, an operator of the seed's cohort and its noise seed) through the simulator
(:func:`hcbf_qp.sim.loop.simulate` with the proposed controller) and reduces the log with
:func:`hcbf_qp.sim.metrics.compute_metrics` to a :class:`~hcbf_qp.compare.records.RunRecord`.
The reference row ``paper`` is the paper's closed form: the circle formulation's fast step
(:meth:`Circle.fast_step <hcbf_qp.formulation.Formulation.fast_step>`, bit for bit
:func:`hcbf_qp.paper.proposed_law`), each call timed by the controller (``Proposed(...,
time_steps=True)``), as the other rows' shield steps are.
The simulator is imported inside the functions: importing :mod:`hcbf_qp.compare` stays light.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..errors import HcbfError
from .records import PAPER, RunRecord

__all__: list[str] = []


class _TimedPaper:
    """Deprecated: the closed form (:class:`~hcbf_qp.sim.region_law.CircleClosedForm`), its call timed.

    Kept importable for old imports only; the ``paper`` row steps ``Proposed("circle",
    "closed_form", time_steps=True)`` (no deprecated seam).
    """

    formulation = PAPER
    backend = "closed_form"

    def __init__(self, **params: Any) -> None:
        from ..sim.region_law import CircleClosedForm

        self._law = CircleClosedForm(**params)
        self.alpha_max = self._law.alpha_max
        self.times: list[float] = []
        self.statuses: dict[str, int] = {}

    def reset(self, dt: float) -> None:
        self.times = []
        self.statuses = {}

    def __call__(self, *args: Any) -> tuple[tuple[float, ...], bool]:
        t0 = time.perf_counter()
        out = self._law(*args)
        self.times.append(time.perf_counter() - t0)
        return out

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        return self._law.excursion(x_a, x_h, alpha)


def _pilot_run(job: tuple[Any, ...]) -> RunRecord:
    spec, backend, options, i, op, noise_seed, vehicle = job
    from ..sim.controllers import Proposed
    from ..sim.loop import simulate
    from ..sim.metrics import compute_metrics
    from ..sim.operator import SimulatedOperator
    from ..sim.scenario import default_scenario

    plant = None
    if vehicle != "single_integrator":  # issue 16: the vehicle's plant, controller and task
        from ..sim.vehicle import pilot_controller, pilot_scenario

        ctrl: Any = pilot_controller(vehicle, formulation=spec, backend=backend)
        law, plant, sc = ctrl.law, ctrl.plant, pilot_scenario(vehicle)
    elif spec == PAPER:  # the circle's fast step (the paper's law), each call timed
        ctrl = Proposed("circle", "closed_form", options=options, time_steps=True)
        sc, law = default_scenario(), ctrl
    else:  # the formulation's own shield on this backend, stepped by the simulator with a Context
        ctrl, sc = Proposed(spec, backend, options=options, fast_step=False), default_scenario()
        law = ctrl
    rec = RunRecord(run=i)
    try:
        log = simulate(SimulatedOperator(op), ctrl, scenario=sc, seed=noise_seed, plant=plant)
    except HcbfError as exc:
        rec.error = f"{type(exc).__name__}: {exc}"
        n = len(law.times)
        rec.error_time = n * 0.002
        rec.steps = n
        rec.times = np.asarray(law.times)
        rec.statuses = dict(law.statuses) if law.statuses else {}
        return rec
    metrics = compute_metrics(log, law)
    per_area = metrics.areas
    rec.areas = {a: {"rmse": float(v.rmse), "time": float(v.time)} for a, v in per_area.items()}
    m = per_area["all"]
    rec.steps = len(log)
    rec.finished = bool(log.finished)
    rec.exits = int(m.exits or 0)
    rec.deepest = float(m.max_excursion or 0.0)
    rec.deepest_any = float(m.max_excursion_any or 0.0)
    rec.effort = float(m.effort)
    rec.rmse = float(m.rmse)
    rec.task_time = float(m.time)
    rec.collisions = int(m.collisions)
    if log.t_trigger is not None:
        sc = log.scenario
        d = np.hypot(log.x_a[:, 0] - sc.obstacle.track_x, log.x_a[:, 1] - log.obstacle_y)
        rec.clearance = float((d - sc.obstacle.radius - sc.vehicle_radius)[log.t >= log.t_trigger].min())
    rec.times = np.asarray(law.times)
    rec.statuses = dict(law.statuses) if law.statuses else {"optimal": len(log)}
    rec.exits_deep = int(m.exits_deep or 0)
    rec.effort_applied = float(m.effort_applied)
    mb = metrics.areas.get("B")
    if mb is not None:
        rec.chatter_tv, rec.chatter_hf = float(mb.chatter_tv), float(mb.chatter_hf)
    return rec

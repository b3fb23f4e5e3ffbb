"""The simulated pilot experiment of Sato & Wada (IFAC 2025).

A 2-D vehicle (``f = 0``, ``g = I``) follows a path with three areas (A smooth, B with a
moving obstacle, C precise) under the proposed method or simple haptic shared control,
driven through a modelled force-feedback joystick with a gripper by a simulated operator.
See ``docs/simulation.md`` for the model, every parameter and what it shows.

Modules: :mod:`~hcbf_qp.sim.path` (geometry), :mod:`~hcbf_qp.sim.scenario` (the task),
:mod:`~hcbf_qp.sim.fac` (F-AC), :mod:`~hcbf_qp.sim.joystick` (stick + HSC),
:mod:`~hcbf_qp.sim.hand` (gripper, grip, arm impedance), :mod:`~hcbf_qp.sim.operator`
and :mod:`~hcbf_qp.sim.operator_params` (the operators), :mod:`~hcbf_qp.sim.task_context`
(the task's fields of a formulation's context), :mod:`~hcbf_qp.sim.controllers` (the proposed
controller steps a formulation), :mod:`~hcbf_qp.sim.region_law` (deprecated: the old seam),
:mod:`~hcbf_qp.sim.loop`, :mod:`~hcbf_qp.sim.metrics`, :mod:`~hcbf_qp.sim.reproduce` (the main job),
:mod:`~hcbf_qp.sim.noise`.
"""

from .controllers import CONTROLLERS, Automation, Proposed, SimpleHSC, make_controller
from .fac import LineOfSight
from .joystick import Joystick, JoystickParams
from .loop import SimLog, simulate
from .metrics import AreaMetrics, RunMetrics, cohort_summary, compute_metrics
from .operator import ScriptedOperator, SimulatedOperator
from .operator_params import (
    OPERATOR_RANGES,
    OperatorParams,
    operator_streams,
    sample_operator,
    sample_operators,
)
from .path import Path, Segment
from .region_law import (
    CircleClosedForm,
    FormulationLaw,
    PilotContext,
    available_region_laws,
    make_region_law,
    register_region_law,
)
from .reproduce import (
    EXIT_MARGIN,
    PAPER_TABLE1,
    CohortConfig,
    CohortResult,
    format_table1,
    reproduce,
    run_cohort,
)
from .scenario import Area, Obstacle, Scenario, default_scenario
from .task_context import TaskContext

__all__ = [
    "CONTROLLERS",
    "EXIT_MARGIN",
    "OPERATOR_RANGES",
    "PAPER_TABLE1",
    "Area",
    "AreaMetrics",
    "Automation",
    "CircleClosedForm",
    "CohortConfig",
    "CohortResult",
    "FormulationLaw",
    "Joystick",
    "JoystickParams",
    "LineOfSight",
    "Obstacle",
    "OperatorParams",
    "Path",
    "PilotContext",
    "Proposed",
    "RegionLaw",
    "RunMetrics",
    "Scenario",
    "ScriptedOperator",
    "Segment",
    "SimLog",
    "SimpleHSC",
    "SimulatedOperator",
    "TaskContext",
    "available_region_laws",
    "cohort_summary",
    "compute_metrics",
    "default_scenario",
    "format_table1",
    "make_controller",
    "make_region_law",
    "operator_streams",
    "register_region_law",
    "reproduce",
    "run_cohort",
    "sample_operator",
    "sample_operators",
    "simulate",
]


def __getattr__(name: str) -> object:
    if name == "RegionLaw":  # deprecated (warns)
        from . import region_law

        return region_law.RegionLaw
    raise AttributeError(f"module 'hcbf_qp.sim' has no attribute {name!r}")

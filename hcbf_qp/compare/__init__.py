r"""Every formulation on the same scenario with the same seeds: the comparison table.

Two scenarios:

``"pilot"`` (default)
    The simulated pilot experiment (:mod:`hcbf_qp.sim`, ``docs/simulation.md``): a cohort of
    simulated operators (:func:`~hcbf_qp.sim.operator_params.sample_operators`, the same as
    ``hcbf-qp reproduce``'s for a seed) drives the whole task under the proposed controller with
    each formulation (``Proposed(formulation, backend)``, :class:`~hcbf_qp.sim.controllers.Proposed`),
    plus the paper's closed form (the circle's fast step, ``Proposed("circle", "closed_form")``)
    as the reference row ``paper``. Each operator's noise is the same for every formulation.
``"stress"``
    A randomised adversarial episode for each seed (:func:`stress_episode`): the F-AC tracks a
    smooth reference, the centre :math:`x_h` runs away from the vehicle, the gripper commands
    jump among fully closed and open, the path tangent turns, an obstacle pursues the
    vehicle. The vehicle is the paper's single integrator without saturation (a formulation's
    own input limits excepted). Every formulation sees the same random inputs (3-D ones are
    drawn and the first n components used).

Columns (per formulation, over its runs):

* **exits** -- region exits of a vehicle that started inside: episodes outside the region
  while :math:`\alpha > 0` (pilot; the metrics of :mod:`hcbf_qp.sim.metrics`) or transitions
  from inside to outside while :math:`\beta > 0` (stress); **deepest** the largest excursion
  (mm) while :math:`\alpha > 0` (pilot) / :math:`\beta > 0` (stress), and, second figure,
  while :math:`\beta > 0` (pilot) / while the region's smallest feature (its smallest radius of
  curvature, :meth:`~hcbf_qp.formulation.Formulation.feature_size`; the circle's radius) is at
  least 1 cm (stress);
* **effort** -- :math:`\int\|u_b\|^2 dt` (m^2/s, mean per run);
* **RMSE** -- tracking error (m, mean per run): to the path (pilot), to the reference (stress);
* **time** -- task time (s, pilot) / the worst exit relative to one step of relative motion
  (stress, ``margin``: :math:`\max\,\mathrm{exc}_{k+1}/\delta_k`, :math:`\delta_k` =
  :math:`\Delta t(\|u_a\| + \|\dot x_h\| + \kappa|\dot\beta| + \kappa\beta|\dot\psi| +
  \sum|\dot\alpha_k|)`);
* **collisions** with the obstacle;
* **infeasible** -- steps whose status is not ``OPTIMAL``, by status (``RELAXED``,
  ``FALLBACK``, ``OPTIMAL_INACCURATE``) and runs ended by a raised error (``raised``);
* **solve** -- median and 99th percentile of ``Solution.total_time`` (us) over every step
  (for ``paper``: the time of :func:`hcbf_qp.paper.proposed_law`);
* **sampled-data columns** (issue 14): **exits>1nm** the exits deeper than
  :data:`hcbf_qp.sim.metrics.EXIT_TOLERANCE` (1e-9 m; pilot: episodes while :math:`\alpha > 0`,
  stress: transitions while :math:`\beta > 0`); **chatter** the total variation of the applied
  input :math:`u_a` per second (m/s^2) and its power above 50 Hz ((m/s)^2), in Area B (pilot,
  where the operator takes over) or over the episode (stress), mean per run
  (:func:`hcbf_qp.sim.metrics.chatter`); **applied effort** :math:`\int\|u_a - u_c\|^2 dt`
  (m^2/s, mean per run), the correction after the top-speed saturation, beside ``effort`` on the
  law's :math:`u_b`.

Nothing here is a wall-clock assertion; times are reported, not judged.

The package, one idea per module (every name is importable from :mod:`hcbf_qp.compare`):

* :mod:`~hcbf_qp.compare.run` -- the driver :func:`compare`, :func:`check_backend_name`,
  :func:`default_formulations`;
* :mod:`~hcbf_qp.compare.pilot` -- one pilot run through the simulator;
* :mod:`~hcbf_qp.compare.stress` -- the stress episode (:class:`StressConfig`,
  :func:`stress_episode`), :mod:`~hcbf_qp.compare.stress_metrics` -- its numbers;
* :mod:`~hcbf_qp.compare.records` -- :class:`RunRecord`, :class:`FormulationResult`;
* :mod:`~hcbf_qp.compare.comparison` -- :class:`Comparison` (reference row, paired differences,
  JSON), :mod:`~hcbf_qp.compare.table` -- its plain-text table.
"""

from __future__ import annotations

from .comparison import Comparison
from .pilot import _pilot_run, _TimedPaper
from .records import EXIT_TOLERANCE, PAPER, FormulationResult, RunRecord
from .run import SCENARIOS, _stress_run, check_backend_name, compare, default_formulations
from .stress import StressConfig, StressLog, _stress_inputs, stress_episode
from .stress_metrics import stress_record
from .table import _diff_line, _num, format_table

__all__ = [
    "SCENARIOS",
    "Comparison",
    "FormulationResult",
    "RunRecord",
    "StressConfig",
    "check_backend_name",
    "compare",
    "default_formulations",
    "stress_episode",
]

# names of the single-module hcbf_qp/compare.py that are not in __all__, kept importable from here
_KEPT = (EXIT_TOLERANCE, PAPER, StressLog, format_table, stress_record, _TimedPaper, _diff_line,
         _num, _pilot_run, _stress_inputs, _stress_run)

r"""The CBF-QP shield: barriers, limits and slack as one QP solved every control step.

A :class:`Shield` is built once from barrier row sources (anything with the
:class:`~hcbf_qp.barrier.RowSource` interface: :class:`~hcbf_qp.region.RegionLaw`,
:class:`~hcbf_qp.barrier.ZeroingBarrier`, :class:`~hcbf_qp.barrier.GrowthBarrier`, your
own) and options; :meth:`Shield.step` is called once per control step with the state, the
parameters and their rates and the nominal input :math:`u_c`, and returns a
:class:`Solution`. The decision variable is the correction :math:`u_b` (applied input
:math:`u = u_c + u_b`), with one slack :math:`\sigma_j \ge 0` per softened row:

.. math::

    \min_{u_b,\,\sigma}\ \|u_b - d\|_W^2 + \sum_j \rho_j\,\phi(\sigma_j)
    \quad\text{s.t.}\quad a_j u_b - \sigma_j \le b_j,\quad
    u_{min} - u_c \le u_b \le u_{max} - u_c,\quad \sigma \ge 0

with :math:`d = 0` for the paper's objective ``"min_norm"`` (:math:`\min\|u_b\|^2`,
:math:`W = I` by default) and :math:`d = u_{ref} - u_c` for ``"reference"`` (closeness of the
applied input to a reference); :math:`\phi(\sigma) = \sigma^2` (``slack_kind="l2"``) or
:math:`\sigma + 10^{-6}\sigma^2` (``"l1"``, exact once :math:`\rho` exceeds the row's
multiplier). Rows come from each source's ``rows`` (or the faster ``row_values``); the
paper's law as a row is :meth:`~hcbf_qp.region.RegionLaw.rows`, whose one-row min-norm
solution *is* eq. 9.

Before a QP backend sees them, rows are equilibrated (each divided by
:math:`\max(\max|a_j|, |b_j|)`, slack columns included so that slacks stay in their row's
units): the feasible set is unchanged and far-inactive rows (a huge :math:`b` at a small
:math:`a`, as near the region's centre) no longer stall interior-point solvers.

Building and solving are separate: :meth:`Shield.build` returns the
:class:`~hcbf_qp.qp.QPProblem` of a step (printable, testable without a solver); the
control-loop path writes the same numbers into a preallocated
:class:`~hcbf_qp.solvers.kernel.QPKernel` instead of building objects.

Backends
--------
``"closed_form"`` (exact, one row, no limits, no slack), any name of
:func:`hcbf_qp.solvers.available_backends`, or ``"auto"``: the closed form where the problem
allows it, else the fastest installed general backend (:data:`AUTO_PREFERENCE`:
``casadi_daqp``, ``daqp_native``, ``osqp_native``, then the registry's order). Every answer,
the closed form's included, goes through one certificate (:mod:`hcbf_qp.certificate`):
primal feasibility, stationarity, dual sign and complementarity, each relative to the
problem's own scale (a positive factor on the objective changes no verdict), held to ten
times the backend's stated tolerance. An answer it rejects is reported
``OPTIMAL_INACCURATE`` with the certificate's reason, never ``OPTIMAL``. A row
``0 . u_b <= b < 0`` (:math:`L_g h = 0`) is infeasible whatever a backend claims: the
infeasibility policy acts.

The package's parts, each testable alone: :mod:`~hcbf_qp.shield.limits`,
:mod:`~hcbf_qp.shield.assemble`, :mod:`~hcbf_qp.shield.verdict`,
:mod:`~hcbf_qp.shield.policies`, :mod:`~hcbf_qp.shield.solution`, and the facade
:mod:`~hcbf_qp.shield.shield`; the fused compiled step is :mod:`hcbf_qp.fused`.

Infeasibility policies (``infeasible=``), and what each still guarantees
-------------------------------------------------------------------------
``"raise"`` (default)
    :class:`~hcbf_qp.errors.InfeasibleError` naming an irreducible set of conflicting rows
    and bounds (:func:`~hcbf_qp.qp.diagnose_infeasibility`). Nothing is applied.
``"relax"``
    Solve again with a slack on every row not listed in ``hard`` (exact l1 penalty
    ``relax_weight`` per unit of violation, in each row's own units; by default derived at
    each relaxed step from the problem's own scale, :func:`~hcbf_qp.shield.assemble.relax_weights`,
    so that a violation costs far more than any change of the input within the limits). Guarantees, to the
    backend's tolerance (the optimality check verifies them): the input limits and the hard
    rows hold; each relaxed row is violated by its reported slack, and the weighted total
    violation is minimal (for ``relax_weight`` above the rows' multipliers). Status
    ``RELAXED``; an answer the check rejects keeps ``OPTIMAL_INACCURATE`` (and its reason
    appended to the message) and meets ``on_inaccurate``. If even that is infeasible (the
    hard rows conflict with the limits), :class:`~hcbf_qp.errors.InfeasibleError`.
``"human"``
    Apply the human's input ``u_h`` (given to :meth:`Shield.step`), clipped to the input
    limits. Guarantees: the input limits hold; no barrier row is enforced. Status
    ``FALLBACK``; :attr:`Solution.infeasible_rows` names the conflict.

An answer the backend or the shield's check calls inaccurate is returned with status
``OPTIMAL_INACCURATE`` and its reason in :attr:`Solution.message` (``on_inaccurate="accept"``,
default), or raises, or is replaced by the human's input (``"raise"``, ``"human"``).
A backend failure that is not infeasibility (``MAX_ITER``, ``NUMERICAL_ERROR``,
``SOLVER_ERROR``, ...) follows ``on_failure``: ``"raise"`` (default,
:class:`~hcbf_qp.errors.SolverError` carrying the status) or ``"human"`` (as above, status
``FALLBACK``, the backend's status in :attr:`Solution.backend_status`).
"""

from __future__ import annotations

from .limits import InputLimits
from .shield import (
    AUTO_PREFERENCE,
    FAILURE_POLICIES,
    INACCURATE_POLICIES,
    OBJECTIVES,
    POLICIES,
    SLACK_KINDS,
    Shield,
)
from .solution import RowValue, Solution

__all__ = [
    "AUTO_PREFERENCE",
    "FAILURE_POLICIES",
    "INACCURATE_POLICIES",
    "OBJECTIVES",
    "POLICIES",
    "SLACK_KINDS",
    "InputLimits",
    "RowValue",
    "Shield",
    "Solution",
]

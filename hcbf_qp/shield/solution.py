r"""What one shield step returns: :class:`Solution` (and :class:`RowValue`, one named row).

A Solution owns its data: the nominal input and the rows are copies made at the step, so
changing the caller's lists afterwards changes nothing here.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._deprecate import _WHY_ROWS, renamed
from ..qp import QPProblem, Status

__all__ = ["RowValue", "Solution"]


class RowValue(NamedTuple):
    """One constraint row ``a . u_b <= b`` of a step (as evaluated from its barrier)."""

    name: str
    a: tuple[float, ...]
    b: float


class Solution:
    r"""The outcome of one :meth:`Shield.step`.

    Parameters
    ----------
    u_b, status, active_rows, backend
        Stored as the attributes of the same names (below).
    slack, slack_penalty, backend_status, solve_time, policy, message
        Returned by the properties of the same names (below).
    rows : list of (list of float, float)
        The step's rows ``(a, b)`` in the shield's row order, as the barriers gave them (not
        equilibrated); the property ``rows`` names them.
    shield : Shield
        Internal: the shield of the step (row names, and the QP for ``problem`` and
        ``infeasible_rows``).
    u_c : list of float
        Internal: the nominal input of the step (for ``u`` and ``problem``).
    u_ref : list of float or None
        Internal: the reference input (``objective="reference"``), else None.
    infeasible : tuple of str or None
        Internal: the conflicting rows and bounds if already known; None (default) has
        ``infeasible_rows`` diagnose them on first access after an infeasible backend
        status.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The correction.
    status : Status
        ``OPTIMAL`` / ``OPTIMAL_INACCURATE`` (from the backend), ``RELAXED`` or
        ``FALLBACK`` (set by a policy).
    active_rows : tuple of str
        Rows (and bounds, as ``u_min[k]`` / ``u_max[k]``) holding with equality. Was ``active``
        (a deprecated alias for one release; see ``docs/names.md``).
    backend : str
        The backend that produced ``u_b`` (``"policy:human"`` for a fallback).
    total_time : float
        Seconds for the whole step (barrier evaluation, QP, this object).

    Notes
    -----
    Properties: ``u_a`` (the applied input :math:`u_c + u_b`; was ``u``), ``u_c`` (the nominal
    input), ``intervenes`` (whether the shield changed the input, :math:`u_b \ne 0`), ``slack``
    (dict: the slack of every softened or relaxed row, in its row's units), ``slack_penalty`` (the penalty
    term's value :math:`\sum_j \rho_j\phi(\sigma_j)`), ``backend_status`` (what the
    backend reported; differs from ``status`` after a policy acted), ``solve_time``
    (seconds in the backend; 0 for the closed form), ``rows`` (tuple of
    :class:`RowValue`), ``policy`` (``""``, ``"relax"`` or ``"human"``: the policy that
    acted), ``message`` (the backend's message or the policy's reason), ``problem`` (the
    step's :class:`~hcbf_qp.qp.QPProblem`), ``infeasible_rows`` (after an infeasibility
    policy: the conflicting rows and bounds).

    Notes
    -----
    Solutions are built by :meth:`Shield.step`; the constructor is not public API.
    """

    __slots__ = ("_d", "_infeasible", "active_rows", "backend", "status", "total_time", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        status: Status,
        active_rows: tuple[str, ...],
        slack: dict[str, float],
        slack_penalty: float,
        backend: str,
        backend_status: Status,
        solve_time: float,
        rows: list[tuple[list[float], float]],
        policy: str,
        message: str,
        shield: Any,
        u_c: list[float],
        u_ref: list[float] | None,
        infeasible: tuple[str, ...] | None = None,
    ) -> None:
        self.u_b = u_b
        self.status = status
        self.active_rows = active_rows
        self.backend = backend
        self.total_time = 0.0
        self._d = (
            slack,
            slack_penalty,
            backend_status,
            solve_time,
            rows,
            policy,
            message,
            shield,
            u_c,
            u_ref,
        )
        self._infeasible = infeasible

    @property
    def slack(self) -> dict[str, float]:
        """Slack of every softened or relaxed row (0 where the row holds)."""
        return self._d[0]

    @property
    def slack_penalty(self) -> float:
        r"""The penalty term's value :math:`\sum_j \rho_j\phi(\sigma_j)`."""
        return self._d[1]

    @property
    def backend_status(self) -> Status:
        """What the backend reported (differs from ``status`` after a policy acted)."""
        return self._d[2]

    @property
    def solve_time(self) -> float:
        """Seconds in the backend (0 for the closed form's arithmetic)."""
        return self._d[3]

    @property
    def policy(self) -> str:
        """``""``, ``"relax"`` or ``"human"``: the policy that acted."""
        return self._d[5]

    @property
    def message(self) -> str:
        """The backend's message, or the policy's reason."""
        return self._d[6]

    @property
    def u_a(self) -> np.ndarray:
        """The applied input :math:`u_a = u_c + u_b` (the name of the laws' results)."""
        return np.array(self._d[8]) + self.u_b

    @property
    def u_c(self) -> np.ndarray:
        """The nominal input :math:`u_c` of the step (a copy)."""
        return np.array(self._d[8], dtype=np.float64)

    @property
    def intervenes(self) -> bool:
        r"""Whether the shield changed the nominal input (:math:`u_b \ne 0`); the laws' switch.

        For the one-row law this is the law's ``intervenes`` (eq. 9's switch), but for the
        boundary case where the switch holds and the correction rounds to zero.
        """
        return any(v != 0.0 for v in self.u_b.tolist())

    @property
    def u(self) -> np.ndarray:
        """Deprecated alias of :attr:`u_a`."""
        renamed("Solution", "u", "u_a", "the laws' results name the applied input u_a")
        return self.u_a

    @property
    def active(self) -> tuple[str, ...]:
        """Deprecated alias of :attr:`active_rows` (the tuple of binding rows and bounds)."""
        renamed("Solution", "active", "active_rows", _WHY_ROWS)
        return self.active_rows

    @active.setter
    def active(self, value: tuple[str, ...]) -> None:
        renamed("Solution", "active", "active_rows", _WHY_ROWS)
        self.active_rows = value

    @property
    def rows(self) -> tuple[RowValue, ...]:
        """The rows of the step, named (a tuple of :class:`RowValue`)."""
        return tuple(RowValue(nm, tuple(a), b) for nm, (a, b) in zip(self._d[7].row_names, self._d[4]))

    @property
    def problem(self) -> QPProblem:
        """The :class:`~hcbf_qp.qp.QPProblem` of this step (without the relax policy's slacks)."""
        return self._d[7]._assemble(self.rows, self._d[8], self._d[9])

    @property
    def infeasible_rows(self) -> tuple[str, ...]:
        """The conflicting rows and bounds when a policy replaced an infeasible QP, else ()."""
        if self._infeasible is None:
            if self.backend_status is not Status.INFEASIBLE:
                return ()
            self._infeasible = self._d[7]._diagnose(self.problem)
        return self._infeasible

    def _replace(self, *, message: str | None = None, backend_status: Status | None = None) -> None:
        d = list(self._d)
        if message is not None:
            d[6] = message
        if backend_status is not None:
            d[2] = backend_status
        self._d = tuple(d)  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Solution(u_b={self.u_b!r}, status={self.status.name}, active_rows={self.active_rows!r}, "
            f"backend={self.backend!r}, slack={self.slack!r}, policy={self.policy!r})"
        )

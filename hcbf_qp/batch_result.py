r"""What the batched shield returns: :class:`BatchSolution`, one status per state.

The status codes index :data:`STATUSES` (``STATUSES[code]`` is the :class:`~hcbf_qp.qp.Status`).
Re-exported by :mod:`hcbf_qp.batch`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._deprecate import _WHY_ROWS, renamed
from .qp import Status

__all__ = ["STATUSES", "BatchSolution"]

STATUSES: tuple[Status, ...] = tuple(Status)
"""The order of the codes in :attr:`BatchSolution.code` (``STATUSES[code]`` is the status)."""
_CODE = {s: np.int8(k) for k, s in enumerate(STATUSES)}
_OPTIMAL = _CODE[Status.OPTIMAL]


class BatchSolution:
    r"""The answers of :func:`solve_batch` / :meth:`BatchShield.step` for N states.

    Parameters
    ----------
    u_b : ndarray, shape (N, m)
        Stored as the attribute of the same name.
    code : ndarray of int8, shape (N,)
        Status codes (indices into :data:`STATUSES`).
    batched : ndarray of bool, shape (N,)
        True where the vectorised path answered the state: an optimum its KKT certificate
        accepted, or (with ``infeasible="raise"``) a row its box certificate shows no input
        within the limits satisfies.
    active_rows : ndarray of bool, shape (N, K)
        Stored as the attribute of the same name.
    constraint_names : tuple of str
        The K constraint names (rows, then ``u_min[k]`` / ``u_max[k]``).
    messages : dict of int to str
        Messages of the states the single step answered with a message.
    slack : ndarray, shape (N, s), optional
        Stored as the attribute of the same name.
    slack_names : tuple of str
        The s soft rows, in the columns' order.

    Attributes
    ----------
    u_b : ndarray, shape (N, m)
        The corrections (0 where the state has no answer: see ``ok``).
    code : ndarray of int8, shape (N,)
        ``STATUSES[code[n]]`` is state n's :class:`~hcbf_qp.qp.Status`.
    batched : ndarray of bool, shape (N,)
        The state was answered by the vectorised path (else by the single step): certified
        optimal, or certified infeasible.
    active_rows : ndarray of bool, shape (N, K)
        Constraints holding with equality (to the tolerance), in ``constraint_names`` order:
        the mask of ``Solution.active_rows``. For states the single step answered, from its
        ``Solution.active_rows``. Was ``active`` (a deprecated alias for one release; see
        ``docs/names.md``).
    constraint_names : tuple of str
    messages : dict of int to str
    slack : ndarray, shape (N, s), or None
        The slack of every soft row at every state, in its row's units (as ``Solution.slack``),
        in ``slack_names`` order; None for a shield without soft rows.
    slack_names : tuple of str
    """

    __slots__ = ("active_rows", "batched", "code", "constraint_names", "messages", "slack", "slack_names",
                 "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        code: np.ndarray,
        batched: np.ndarray,
        active_rows: np.ndarray,
        constraint_names: tuple[str, ...],
        messages: dict[int, str],
        *,
        slack: np.ndarray | None = None,
        slack_names: tuple[str, ...] = (),
    ) -> None:
        self.u_b = u_b
        self.slack = slack
        self.slack_names = slack_names
        self.code = code
        self.batched = batched
        self.active_rows = active_rows
        self.constraint_names = constraint_names
        self.messages = messages

    def __len__(self) -> int:
        return int(self.code.shape[0])

    @property
    def intervenes(self) -> np.ndarray:
        """Whether the shield intervenes at each state, ``u_b != 0`` (as ``Solution.intervenes``)."""
        return np.asarray((self.u_b != 0.0).any(axis=1))

    @property
    def active(self) -> np.ndarray:
        """Deprecated alias of :attr:`active_rows` (warns ``DeprecationWarning``)."""
        renamed("BatchSolution", "active", "active_rows", _WHY_ROWS)
        return self.active_rows

    @active.setter
    def active(self, value: np.ndarray) -> None:
        renamed("BatchSolution", "active", "active_rows", _WHY_ROWS)
        self.active_rows = value

    @property
    def status(self) -> np.ndarray:
        """The per-state :class:`~hcbf_qp.qp.Status` (an object array, shape (N,))."""
        return np.array(STATUSES, dtype=object)[self.code]

    @property
    def ok(self) -> np.ndarray:
        """Where the state has an answer to apply (``OPTIMAL``, ``RELAXED`` or ``FALLBACK``)."""
        good = [_CODE[Status.OPTIMAL], _CODE[Status.RELAXED], _CODE[Status.FALLBACK]]
        return np.isin(self.code, good)

    def counts(self) -> dict[str, int]:
        """How many states have each status (statuses that occur), and how many were batched."""
        vals, cnt = np.unique(self.code, return_counts=True)
        out = {STATUSES[int(v)].value: int(c) for v, c in zip(vals, cnt)}
        out["batched"] = int(self.batched.sum())
        return out

    def u(self, u_c: Any) -> np.ndarray:
        """The applied inputs :math:`u_c + u_b` for the nominal inputs ``u_c`` (shape (N, m))."""
        return np.asarray(u_c, dtype=float) + self.u_b

    def __repr__(self) -> str:
        return f"BatchSolution(N={len(self)}, counts={self.counts()!r})"



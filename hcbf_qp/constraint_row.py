r"""The row a barrier gives a shield, and the protocol of a row source.

:class:`ConstraintRow` is one linear constraint :math:`a\,u_b \le b` on the correction
:math:`u_b` of the applied input :math:`u = u_c + u_b`, with the barrier's value and
diagnostics; :class:`RowSource` is what a shield needs from anything that makes rows
(:class:`~hcbf_qp.first_order.ZeroingBarrier`, :class:`~hcbf_qp.first_order.GrowthBarrier`,
:class:`~hcbf_qp.region_law.RegionLaw`, :class:`~hcbf_qp.hocbf.HighOrderBarrier`,
:class:`~hcbf_qp.clf.LyapunovRow`). Both are re-exported by :mod:`hcbf_qp.barrier`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ._deprecate import RenamedKeys
from ._validate import as_float_list
from .errors import NotACBFError, NumericalRangeError

__all__ = ["ConstraintRow", "RowInfo", "RowSource"]


class RowInfo(RenamedKeys):
    """The ``info`` of a region law's row: a ``dict`` whose old key ``"active"`` warns when read.

    ``info["active"]`` is ``info["intervenes"]`` (the law's switch, ``docs/names.md``), kept
    for one release: reading it warns :class:`~hcbf_qp.errors.HcbfDeprecationWarning`. In every
    other way a plain ``dict`` (equality, pickling, copies keep the type).
    """

    owner: ClassVar[str] = "ConstraintRow.info"
    renamed_keys: ClassVar[Mapping[str, str]] = {"active": "intervenes"}


@dataclass(frozen=True, slots=True)
class ConstraintRow:
    r"""One linear constraint :math:`a\,u_b \le b` on the correction :math:`u_b`.

    Attributes
    ----------
    a : ndarray, shape (m,)
    b : float
        Both finite.
    name : str
        The barrier's name (for infeasibility reports).
    value : float
        The barrier value at the state (:math:`h` or :math:`B`).
    info : dict
        Diagnostics (the Lie derivatives, rates, gains, scaling). A region law's row
        (:meth:`~hcbf_qp.region_law.RegionLaw.row_from`) gives a :class:`RowInfo`, whose
        deprecated key ``"active"`` warns (read ``"intervenes"``).
    """

    a: np.ndarray
    b: float
    name: str
    value: float
    info: dict[str, Any]

    def residual(self, u_b: Any) -> float:
        r""":math:`a\,u_b - b` (``<= 0`` when the row holds).

        Parameters
        ----------
        u_b : array_like, shape (m,)
            A correction (the applied input is :math:`u_c + u_b`), finite.

        Returns
        -------
        float
            In the units of ``b``.
        """
        uu = as_float_list("u_b", u_b, self.a.shape[0])
        acc = -self.b
        for ak, uk in zip(self.a.tolist(), uu):
            acc += ak * uk
        return acc

    def min_norm(self) -> np.ndarray:
        r"""The closed form of :math:`\min \|u_b\|^2` subject to this row alone.

        .. math::

            u_b = \begin{cases} \dfrac{b}{a a^\top}\,a^\top & b < 0\\ 0 & b \ge 0\end{cases}

        Raises
        ------
        NotACBFError
            ``b < 0`` with ``a = 0``: no correction satisfies the row.
        """
        if not self.b < 0.0:
            return np.zeros(self.a.shape[0])
        a = self.a.tolist()
        big = max(abs(v) for v in a)
        if big == 0.0:
            raise NotACBFError(f"row {self.name!r}: a = 0 but b = {self.b!r} < 0; no correction satisfies it")
        an = [v / big for v in a]  # rescaled: no under/overflow in a.a
        nn = 0.0
        for v in an:
            nn += v * v
        c = (self.b / nn) / big
        out = np.array([c * v for v in an])
        if not np.isfinite(out).all():
            raise NumericalRangeError("u_b", f"row {self.name!r}: a is too close to zero for this b")
        return out


@runtime_checkable
class RowSource(Protocol):
    """What a shield needs from a barrier: its name, input size, parameters and rows."""

    name: str
    m: int

    @property
    def parameters(self) -> Mapping[str, int]:
        """Parameter names and dimensions that :meth:`rows` expects in ``params``."""
        ...

    def rows(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> tuple[ConstraintRow, ...]:
        """The constraint rows ``a . u_b <= b`` at state ``x`` for the nominal input ``u_c``.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal input; the rows constrain the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every name of :attr:`parameters`.
        rates : mapping of str to array_like, optional
            The rates of the time-varying parameters (a missing rate is an error, never
            taken as zero).

        Returns
        -------
        tuple of ConstraintRow
            As many rows as the source has (``n_rows``, default 1).
        """
        ...


class _OneRow:
    """A row source of one row: :meth:`rows` is ``(row(...),)`` (shared by the barrier rows).

    A subclass defines ``row(x, u_c, params, rates) -> ConstraintRow``.
    """

    n_rows = 1

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        """The row at ``x`` (each subclass)."""
        raise NotImplementedError

    def rows(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> tuple[ConstraintRow, ...]:
        r"""``(row(...),)``: the :class:`RowSource` interface.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the source's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every name of ``parameters`` (a float or a length-1 vector for
            dimension 1); may be omitted only when there is none.
        rates : mapping of str to array_like, optional
            The rates of the time-varying parameters (``rate_names``), and only those; may be
            omitted only when none varies.

        Returns
        -------
        tuple of ConstraintRow
            The one row of ``row``.
        """
        return (self.row(x, u_c, params, rates),)

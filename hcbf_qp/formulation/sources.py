"""Row sources a formulation builds from.

:class:`Renamed` (a source under renamed parameters)
and :data:`FastZeroing` (the zeroing row with the shield's float fast path).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import UnknownNameError

__all__ = ["FastZeroing", "Renamed"]


class Renamed:
    """A row source whose parameters are known to the shield under other names.

    A :class:`~hcbf_qp.shield.Shield` shares parameters between its sources by name; two
    :class:`~hcbf_qp.region.RegionLaw` rows with their own radius (``per_axis``) therefore
    rename ``alpha`` to ``alpha_x`` and ``alpha_y``. Rows, ``row_values`` and the parameter and
    rate names are forwarded with the mapping applied.

    Parameters
    ----------
    source : RowSource
    rename : mapping of str to str
        Source name -> shield name (names not listed keep their own).
    """

    def __init__(self, source: Any, rename: Mapping[str, str]) -> None:
        for k in rename:
            if k not in source.parameters:
                raise UnknownNameError(
                    "rename", k, "a parameter of the source: " + ", ".join(source.parameters)
                )
        self.source = source
        self.name = source.name
        self.m = source.m
        self.n_rows = int(getattr(source, "n_rows", 1))
        self.n: int | None = next(
            (
                int(getattr(o, "n"))  # noqa: B009 - o may be None (getattr keeps mypy honest)
                for o in (source, getattr(source, "region", None), getattr(source, "barrier", None))
                if isinstance(getattr(o, "n", None), int)
            ),
            None,
        )
        self._to = dict(rename)
        self._from = {v: k for k, v in rename.items()}
        self._params = {self._to.get(k, k): d for k, d in source.parameters.items()}
        names = getattr(source, "rate_names", None)
        self._rates = tuple(self._to.get(k, k) for k in (names if names is not None else source.parameters))
        fast = getattr(source, "row_values", None)
        if fast is not None:
            self._fast = fast
            self.row_values = self._row_values

    @property
    def parameters(self) -> Mapping[str, int]:
        """Parameter names (renamed) and dimensions."""
        return self._params

    @property
    def rate_names(self) -> tuple[str, ...]:
        """Names (renamed) of the parameters whose rates are needed."""
        return self._rates

    def _back(self, values: Mapping[str, Any] | None) -> dict[str, Any]:
        f = self._from
        return {f.get(k, k): v for k, v in (values or {}).items()}

    def rows(self, x: Any, u_c: Any, params: Any = None, rates: Any = None) -> Any:
        """The source's rows for the renamed ``params`` and ``rates``.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal input.
        params, rates : mapping of str to array_like
            Values and rates under the shield's (renamed) names.
        """
        return self.source.rows(x, u_c, self._back(params), self._back(rates))

    def _row_values(self, x: Any, u_c: Any, params: Any, rates: Any) -> Any:
        return self._fast(x, u_c, self._back(params), self._back(rates))

    def __repr__(self) -> str:
        return f"Renamed({self.source!r}, {self._to!r})"


def _fast_zeroing() -> Any:
    from ..barrier import ZeroingBarrier

    return ZeroingBarrier


FastZeroing = _fast_zeroing()
"""The zeroing row with the shield's float fast path: now simply
:class:`~hcbf_qp.barrier.ZeroingBarrier`, whose ``row_values`` packs plain floats straight into
the barrier's bound buffers (the name is kept for the formulations written against it)."""


def _unrename(source: Any) -> Any:
    return source.source if isinstance(source, Renamed) else source


r"""What a shield accepts as row sources, and how their parameters meet (issue 16's ergonomics).

Three small rules the :class:`~hcbf_qp.shield.Shield` applies when it is built:

* :func:`as_row_source`: a bare :class:`~hcbf_qp.barrier.SymbolicBarrier` is wrapped in the row
  its relative degree calls for -- :class:`~hcbf_qp.barrier.ZeroingBarrier` with
  :math:`\kappa(h) = h` at relative degree 1, :class:`~hcbf_qp.hocbf.HighOrderBarrier` with
  unit linear gains above -- with an :class:`~hcbf_qp.errors.HcbfWarning` saying which row it
  built and how to choose another (the gains are a design choice the shield cannot make).
* :func:`check_parameter_names`: two sources that declare the same parameter name would be
  given one value (the shield passes parameters by name). That is right for a quantity they
  share (the region's centre ``x_h`` seen by two rows) and silently wrong for two obstacles that
  both call their centre ``c``; so a name declared by several sources is an error unless it is
  listed in ``shared`` (or ``shared="all"``).
* :func:`scalar_input`: a one-input system (``m = 1``) may take its inputs as plain numbers.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import HcbfWarning, InvalidInputError, ShapeError

__all__ = ["as_row_source", "check_parameter_names", "scalar_input"]


def as_row_source(source: Any) -> Any:
    """``source`` itself, or the row a bare SymbolicBarrier calls for (with a warning naming it).

    Parameters
    ----------
    source : RowSource or SymbolicBarrier
        A row source (returned unchanged) or a bare barrier.

    Returns
    -------
    RowSource

    Warns
    -----
    HcbfWarning
        When a bare barrier was wrapped: which row, with which gain, and how to choose.
    """
    from .barrier import SymbolicBarrier
    from .errors import RelativeDegreeError
    from .first_order import ZeroingBarrier, _check_first_order

    if not isinstance(source, SymbolicBarrier):
        return source
    try:
        _check_first_order(source, "ZeroingBarrier")
    except RelativeDegreeError:
        from .hocbf import HighOrderBarrier

        row: Any = HighOrderBarrier(source, 1.0)
        built = (
            f"HighOrderBarrier({source.name!r}, class_k=1.0): relative degree {row.order}, "
            f"unit linear gains at every order; its parameters are {list(row.parameters)} and its rates "
            f"{list(row.rate_names)}"
        )
    else:
        row = ZeroingBarrier(source, 1.0)
        built = f"ZeroingBarrier({source.name!r}, gamma=1.0): the row h' >= -h"
    warnings.warn(
        f"Shield: {source.name!r} is a bare SymbolicBarrier; built {built}. Pass a row source "
        "(ZeroingBarrier, GrowthBarrier, HighOrderBarrier, LyapunovRow) to choose the row and its gains.",
        HcbfWarning,
        stacklevel=3,
    )
    return row


def check_parameter_names(sources: Sequence[Any], shared: Any = ()) -> tuple[str, ...]:
    """Refuse a parameter name declared by several sources unless it is shared on purpose.

    Parameters
    ----------
    sources : sequence of RowSource
        The shield's sources (each with ``name`` and ``parameters``).
    shared : sequence of str or "all"
        Names that several sources may declare (one value, given once, reaches all of them);
        ``"all"`` allows every collision (the behaviour before issue 16).

    Returns
    -------
    tuple of str
        The names declared by more than one source (all of them allowed).

    Raises
    ------
    InvalidInputError
        A name declared by several sources and not in ``shared`` (the message names the sources
        and both fixes); a ``shared`` name no source declares; ``shared`` not a sequence of str.
    """
    owners: dict[str, list[str]] = {}
    for s in sources:
        for k in s.parameters:
            owners.setdefault(k, []).append(s.name)
    multi = {k: v for k, v in owners.items() if len(v) > 1}
    if isinstance(shared, str) and shared == "all":
        return tuple(multi)
    if isinstance(shared, str) or not isinstance(shared, (Sequence, set, frozenset)):
        raise ShapeError("shared", shared, 'a sequence of parameter names, or "all"')
    allowed = set()
    for k in shared:
        if not isinstance(k, str):
            raise ShapeError("shared", shared, 'a sequence of parameter names, or "all"')
        if k not in owners:
            raise InvalidInputError(
                "shared", k, "a parameter of the sources: " + (", ".join(owners) or "(none)")
            )
        allowed.add(k)
    bad = [k for k in multi if k not in allowed]
    if bad:
        k = bad[0]
        who = " and ".join(repr(n) for n in multi[k])
        raise InvalidInputError(
            "barriers",
            [s.name for s in sources],
            "sources whose parameter names are distinct, or shared on purpose",
            f"{who} both name a parameter {k!r}, so one value would reach both; if they are "
            f"different quantities, rename them (e.g. {k}_1, {k}_2, or hcbf_qp.formulation.Renamed); "
            f"if it is the same quantity, pass shared=({k!r},)",
        )
    return tuple(multi)


def scalar_input(argument: str, value: Any, m: int) -> Any:
    """``[value]`` for a plain number when ``m == 1``; anything else unchanged (validated later).

    Parameters
    ----------
    argument : str
        The argument's name (unused unless the value is a bool, which is refused).
    value : Any
        An input (``u_c``, ``u_ref``, ``u_h``).
    m : int
        The input dimension.
    """
    if m != 1:
        return value
    if isinstance(value, (bool, np.bool_)):
        raise ShapeError(argument, value, "a real number or a length-1 sequence, not a bool")
    if isinstance(value, (int, float, np.integer, np.floating)):
        return [float(value)]
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return [float(value)]
    return value

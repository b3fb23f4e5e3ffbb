"""Deprecated names of hcbf-qp, kept for one release, and how they warn.

:data:`ALIASES` lists every deprecated name with its replacement: the renamed result fields
(issue 15 item 4, ``SimLog.active``), the renamed key of ``ConstraintRow.info`` and the
module-level names of the old simulator seam. The tests build from it (each alias warns and
returns the new name's value; ``docs/names.md`` lists each one; no notebook, benchmark or doc
uses one), and a test checks that every warning the package raises is in it.

:func:`renamed` warns :class:`~hcbf_qp.errors.HcbfDeprecationWarning` (a
:class:`DeprecationWarning`) naming the old and the new name, pointing at the caller's line;
:class:`RenamedKeys` is a ``dict`` whose deprecated keys warn when read.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple

from .errors import HcbfDeprecationWarning

__all__ = ["ALIASES", "Alias", "RenamedKeys", "deprecated", "renamed"]

_WHY_BOOL = "one word, two meanings: Solution.active was the tuple of its binding rows"
_WHY_ROWS = "one word, two meanings: the laws' active was a bool, now intervenes"


class Alias(NamedTuple):
    """One deprecated name.

    Attributes
    ----------
    owner : str
        The class whose attribute was renamed (``"Solution"``), the dictionary whose key was
        renamed (``"ConstraintRow.info"``) or the module of a deprecated name
        (``"hcbf_qp.sim.region_law"``).
    old : str
        The deprecated attribute, key or name.
    new : str
        The attribute or key that replaces it, or (for a name) what to use instead.
    kind : {"attribute", "key", "name"}
        What ``old`` is.
    """

    owner: str
    old: str
    new: str
    kind: str

    @property
    def spelled(self) -> str:
        """How the old name is written: ``Solution.active``, ``ConstraintRow.info["active"]``, a name."""
        if self.kind == "attribute":
            return f"{self.owner}.{self.old}"
        if self.kind == "key":
            return f'{self.owner}["{self.old}"]'
        return self.old


_SEAM = "hcbf_qp.sim.region_law"
_STEP = "Proposed(formulation, backend) (hcbf_qp.sim.controllers)"

ALIASES: tuple[Alias, ...] = (
    # the laws' switch: a bool (issue 15)
    Alias("LawResult", "active", "intervenes", "attribute"),
    Alias("RegionLawResult", "active", "intervenes", "attribute"),
    Alias("HumanAssistResult", "active", "intervenes", "attribute"),
    Alias("LawBatchResult", "active", "intervenes", "attribute"),
    Alias("SimLog", "active", "intervenes", "attribute"),
    Alias("ConstraintRow.info", "active", "intervenes", "key"),
    # the rows holding with equality: a tuple of names or a mask (issue 15)
    Alias("Solution", "active", "active_rows", "attribute"),
    Alias("BallSolution", "active", "active_rows", "attribute"),
    Alias("BatchSolution", "active", "active_rows", "attribute"),
    # the applied input
    Alias("Solution", "u", "u_a", "attribute"),
    # the simulator's old region-law seam (issue 15)
    Alias(_SEAM, "CircleClosedForm", _STEP + ' with the formulation "circle"', "name"),
    Alias(_SEAM, "FormulationLaw", _STEP, "name"),
    Alias(_SEAM, "PilotContext", "the simulator's task context (hcbf_qp.sim.task_context)", "name"),
    Alias(_SEAM, "RegionLaw", _STEP + "; a controller's law is its formulation", "name"),
    Alias(_SEAM, "available_region_laws", "available_formulations() and Formulation.backends()", "name"),
    Alias(_SEAM, "make_region_law", _STEP, "name"),
    Alias(_SEAM, "register_region_law", "a Formulation subclass (docs/formulations.md)", "name"),
    Alias("hcbf_qp.formulation", "crosscheck_formulation",
          "hcbf_qp.crosscheck.crosscheck(cases, formulation=spec)", "name"),
)
"""Every deprecated name of this release (removed in the next one)."""


def deprecated(message: str, stacklevel: int = 2) -> None:
    """Warn :class:`~hcbf_qp.errors.HcbfDeprecationWarning` with ``message``.

    Parameters
    ----------
    message : str
        What is deprecated and what to use instead.
    stacklevel : int
        As :func:`warnings.warn`, counted from the caller of this function (2: the caller's
        caller, the line that used the deprecated name).
    """
    warnings.warn(message, HcbfDeprecationWarning, stacklevel=stacklevel + 1)


def renamed(owner: str, old: str, new: str, detail: str = "") -> None:
    """Warn that ``owner.old`` is deprecated in favour of ``owner.new``.

    Parameters
    ----------
    owner : str
        The class whose attribute was renamed (e.g. ``"Solution"``).
    old, new : str
        The deprecated and the new attribute name.
    detail : str, optional
        Why, in a few words (appended to the message).
    """
    msg = f"{owner}.{old} is deprecated and will be removed in the next release; use {owner}.{new}"
    if detail:
        msg += f" ({detail})"
    warnings.warn(msg, HcbfDeprecationWarning, stacklevel=3)


class RenamedKeys(dict):  # type: ignore[type-arg]
    """A ``dict`` whose deprecated keys (:attr:`renamed_keys`, old to new) warn when read.

    Both keys are stored, so equality, iteration, ``len``, ``in``, pickling and
    :func:`copy.deepcopy` are those of the plain ``dict`` (the type is kept on copies);
    reading an old key through ``d[key]``, :meth:`get` or :meth:`pop` warns
    :class:`~hcbf_qp.errors.HcbfDeprecationWarning` naming the new key. A subclass sets
    :attr:`owner` and :attr:`renamed_keys`.
    """

    owner: ClassVar[str] = "dict"
    renamed_keys: ClassVar[Mapping[str, str]] = {}

    def _warn(self, key: Any) -> None:
        new = self.renamed_keys.get(key) if isinstance(key, str) else None
        if new is not None:
            warnings.warn(
                f'{self.owner}["{key}"] is deprecated and will be removed in the next release; '
                f'use {self.owner}["{new}"]',
                HcbfDeprecationWarning,
                stacklevel=3,
            )

    def __getitem__(self, key: Any) -> Any:
        self._warn(key)
        return dict.__getitem__(self, key)

    def get(self, key: Any, default: Any = None) -> Any:
        """``d[key]`` if present, else ``default`` (a deprecated key warns).

        Parameters
        ----------
        key : hashable
        default : object, optional
        """
        self._warn(key)
        return dict.get(self, key, default)

    def pop(self, key: Any, *default: Any) -> Any:
        """Remove ``key`` and return its value (a deprecated key warns), as :meth:`dict.pop`.

        Parameters
        ----------
        key : hashable
        *default : object
            At most one: returned when ``key`` is absent.
        """
        self._warn(key)
        return dict.pop(self, key, *default)

    def copy(self) -> RenamedKeys:
        """A shallow copy of the same type."""
        return type(self)(self)

    def __or__(self, other: Any) -> Any:
        if not isinstance(other, Mapping):
            return NotImplemented
        out = self.copy()
        out.update(other)
        return out

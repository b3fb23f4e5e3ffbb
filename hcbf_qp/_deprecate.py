"""Deprecated aliases of renamed result fields (issue 15 item 4), kept for one release.

:func:`renamed` warns :class:`DeprecationWarning` naming the old and the new name, pointing at
the caller's line. The name table is in ``docs/names.md``; the CHANGELOG lists every alias.
"""

from __future__ import annotations

import warnings

__all__ = ["renamed"]

_WHY_BOOL = "one word, two meanings: Solution.active was the tuple of its binding rows"
_WHY_ROWS = "one word, two meanings: the laws' active was a bool, now intervenes"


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
    warnings.warn(msg, DeprecationWarning, stacklevel=3)

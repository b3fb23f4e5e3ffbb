"""Copies and pickles of objects that hold compiled CasADi graphs: rebuilt from their recipe.

A :class:`~hcbf_qp.region.Region`, a :class:`~hcbf_qp.region.RegionLaw`, a
:class:`~hcbf_qp.shield.Shield`, and (through :class:`FromRecipe`) a
:class:`~hcbf_qp.barrier.SymbolicBarrier`, the first-order rows, a
:class:`~hcbf_qp.hocbf.HighOrderBarrier` and a :class:`~hcbf_qp.clf.LyapunovRow` keep the
arguments that built them (their *recipe*: a factory, positional and keyword arguments);
``copy.deepcopy`` and ``pickle`` rebuild the object from them instead of copying SWIG handles
(which cannot be copied). What cannot be pickled (a lambda or a local function as a region or
barrier function, a source without a recipe) raises :class:`~hcbf_qp.errors.CopyError` saying
so, before any partial output.
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

from .errors import CopyError

__all__ = ["FromRecipe", "check_picklable", "deepcopy_recipe", "rebuild"]


def rebuild(factory: Any, args: tuple[Any, ...], kwargs: dict[str, Any]) -> Any:
    """``factory(*args, **kwargs)``: the unpickling side of a recipe."""
    return factory(*args, **kwargs)


def check_picklable(what: str, recipe: Any) -> None:
    """Raise :class:`CopyError` unless ``recipe`` pickles (tried once, the bytes discarded)."""
    try:
        pickle.dumps(recipe)
    except CopyError:
        raise
    except Exception as exc:
        hint = ""
        text = str(exc)
        if "lambda" in text or "local" in text:
            hint = "; define the function at module level (copy.deepcopy works either way)"
        first = text.splitlines()[0] if text else ""
        raise CopyError(f"{what} cannot be pickled: {type(exc).__name__}: {first}{hint}") from exc


def deepcopy_recipe(
    what: str, recipe: tuple[Any, tuple[Any, ...], dict[str, Any]], memo: dict[int, Any]
) -> Any:
    """A new object from a deep copy of the recipe (functions are kept, as deepcopy does)."""
    factory, args, kwargs = recipe
    try:
        args, kwargs = copy.deepcopy((args, kwargs), memo)
    except CopyError:
        raise
    except Exception as exc:
        raise CopyError(f"{what} cannot be copied: {type(exc).__name__}: {exc}") from exc
    return factory(*args, **kwargs)


class FromRecipe:
    """``copy.deepcopy`` and ``pickle`` through ``self._recipe`` (set by the constructor).

    An object without a recipe (a subclass whose constructor did not set one) raises
    :class:`~hcbf_qp.errors.CopyError` rather than copying compiled handles.
    """

    _recipe: tuple[Any, tuple[Any, ...], dict[str, Any]] | None = None

    def _copy_label(self) -> str:
        return f"{type(self).__name__} {getattr(self, 'name', '?')!r}"

    def _checked_recipe(self) -> tuple[Any, tuple[Any, ...], dict[str, Any]]:
        recipe = self._recipe
        if recipe is None:
            raise CopyError(
                f"{self._copy_label()} has no recipe to rebuild it from (a subclass with its own "
                "constructor must set self._recipe = (factory, args, kwargs)); build a new one instead"
            )
        return recipe

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the recipe that built the object; nothing compiled is copied."""
        recipe = self._checked_recipe()
        check_picklable(self._copy_label(), recipe)
        return (rebuild, recipe)

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        return deepcopy_recipe(self._copy_label(), self._checked_recipe(), memo)

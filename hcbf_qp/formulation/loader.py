"""The loader of formulations.

Built-in formulations by name, a user's file (``my_shape.py``), a dotted module
(``mypkg.shapes:Thing``) and installed packages (entry-point group ``hcbf_qp.formulations``).

Loading a file or a module imports it, which runs its code: trusted code only.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import pkgutil
import sys
from pathlib import Path
from typing import Any

from ..errors import InvalidInputError, ShapeError, UnknownNameError
from .base import Formulation

__all__ = [
    "ENTRY_POINT_GROUP",
    "available_formulations",
    "builtin_formulations",
    "formulation_reference",
    "load_formulation",
    "make_formulation",
]

ENTRY_POINT_GROUP = "hcbf_qp.formulations"
"""Entry-point group through which installed packages provide formulations."""


def builtin_formulations() -> tuple[str, ...]:
    """Names of the built-in formulations (the files of ``formulations/``), sorted."""
    from .. import formulations

    return tuple(
        sorted(m.name for m in pkgutil.iter_modules(formulations.__path__) if not m.name.startswith("_"))
    )


def _entry_points() -> dict[str, Any]:
    from importlib.metadata import entry_points

    eps = entry_points(group=ENTRY_POINT_GROUP)  # Python >= 3.10 (the package's floor)
    return {ep.name: ep for ep in eps}


def available_formulations() -> tuple[str, ...]:
    """Built-in formulations and those of installed packages (entry points), sorted."""
    return tuple(sorted(set(builtin_formulations()) | set(_entry_points())))


def _from_module(module: Any, attr: str | None, spec: str) -> type[Formulation]:
    if attr is None:
        obj = getattr(module, "FORMULATION", None)
        if obj is None:
            cands = [
                v
                for v in vars(module).values()
                if inspect.isclass(v)
                and issubclass(v, Formulation)
                and v is not Formulation
                and v.__module__ == module.__name__
            ]
            if len(cands) != 1:
                raise InvalidInputError(
                    "formulation",
                    spec,
                    "a module defining FORMULATION (a Formulation subclass) or exactly one "
                    "Formulation subclass",
                    f"found {len(cands)}",
                )
            obj = cands[0]
    else:
        try:
            obj = getattr(module, attr)
        except AttributeError as exc:
            raise UnknownNameError("formulation", spec, f"an attribute of {module.__name__!r}") from exc
    return _as_class(obj, spec)


def _as_class(obj: Any, spec: str) -> type[Formulation]:
    if inspect.isclass(obj) and issubclass(obj, Formulation):
        if not obj.name:
            raise InvalidInputError("formulation", spec, "a Formulation subclass with a non-empty name")
        return obj
    raise InvalidInputError("formulation", spec, "a hcbf_qp.formulation.Formulation subclass", f"got {obj!r}")


def _load_path(path: Path, attr: str | None, spec: str) -> type[Formulation]:
    """Import a formulation file (this runs its code: trusted files only).

    The module is keyed on the file's resolved path *and* a hash of its contents, so an edited
    file is imported afresh (a running notebook sees the edit) while an unchanged one is reused.
    A file whose import raises anything (``SystemExit`` included) leaves nothing in
    ``sys.modules``; ``KeyboardInterrupt`` propagates after the clean-up.
    """
    if not path.is_file():
        raise InvalidInputError("formulation", spec, "an existing Python file", f"{path} not found")
    resolved = path.resolve()
    try:
        source = resolved.read_bytes()
    except OSError as exc:
        raise InvalidInputError("formulation", spec, "a readable Python file", str(exc)) from exc
    where = hashlib.sha1(str(resolved).encode()).hexdigest()[:10]
    what = hashlib.sha1(source).hexdigest()[:10]
    modname = f"hcbf_qp_user_formulations.{resolved.stem}_{where}_{what}"
    module = sys.modules.get(modname)
    if module is None:
        mspec = importlib.util.spec_from_file_location(modname, resolved)
        if mspec is None or mspec.loader is None:  # pragma: no cover - not a .py file
            raise InvalidInputError("formulation", spec, "a Python source file")
        module = importlib.util.module_from_spec(mspec)
        sys.modules[modname] = module
        try:
            # compile what was hashed (not a re-read that may differ)
            exec(compile(source, str(resolved), "exec"), module.__dict__)  # runs the file: trusted code only
        except KeyboardInterrupt:
            sys.modules.pop(modname, None)
            raise
        except BaseException as exc:  # SystemExit too: never leave a half-imported module
            sys.modules.pop(modname, None)
            raise InvalidInputError(
                "formulation", spec, "a Python file that imports cleanly", repr(exc)
            ) from exc
        prefix = f"hcbf_qp_user_formulations.{resolved.stem}_{where}_"
        for stale in [k for k in sys.modules if k.startswith(prefix) and k != modname]:
            del sys.modules[stale]  # an earlier version of this file (its classes live on)
    return _from_module(module, attr, spec)


def load_formulation(spec: Any) -> type[Formulation]:
    """Resolve a formulation by name, file, module or entry point.

    Parameters
    ----------
    spec : str or Formulation subclass
        * a built-in name (``"ellipse"``: ``formulations/ellipse.py``);
        * a file path (``"my_shape.py"``, optionally ``"my_shape.py:MyShape"``);
        * a dotted module with an attribute (``"mypkg.shapes:MyShape"``) or a module
          (``"mypkg.shapes"``, its ``FORMULATION``);
        * the name of an entry point of group ``hcbf_qp.formulations`` (installed packages);
        * a :class:`Formulation` subclass (returned as is).

        A module or file defines ``FORMULATION = <its Formulation subclass>`` (or exactly one
        subclass).

        **Loading a file, a module or an entry point runs its code** (as ``import`` does):
        load only formulations you trust. A file is keyed on its path and the hash of its
        contents, so an edited file is imported afresh in a running session; a file or module
        whose import raises (``SystemExit`` included) is not left half-imported.

    Raises
    ------
    UnknownNameError
        Nothing of that name; the message lists the built-in and installed formulations.
    InvalidInputError
        The file or module does not define a formulation, or fails to import (any exception
        its code raises, ``SystemExit`` included, is reported here).
    """
    if inspect.isclass(spec):
        return _as_class(spec, repr(spec))
    if isinstance(spec, Formulation):
        return type(spec)
    if not isinstance(spec, str) or not spec:
        raise ShapeError("formulation", spec, "a formulation name, file path or module:attribute")
    text = spec
    attr: str | None = None
    if ".py" in text and not text.endswith(".py") and ".py:" in text:
        text, attr = text.rsplit(":", 1)
    if text.endswith(".py") or "/" in text or "\\" in text:
        return _load_path(Path(text), attr, spec)
    builtins = builtin_formulations()
    if text in builtins:
        module = importlib.import_module(f"hcbf_qp.formulations.{text}")
        return _from_module(module, None, spec)
    eps = _entry_points()
    if text in eps:
        try:
            obj = eps[text].load()
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # SystemExit too (the import system drops the module)
            raise InvalidInputError("formulation", spec, "an entry point that loads", repr(exc)) from exc
        if inspect.ismodule(obj):
            return _from_module(obj, None, spec)
        return _as_class(obj, spec)
    if ":" in text or "." in text:
        modname, _, attr2 = text.partition(":")
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name and not (modname == exc.name or modname.startswith(exc.name + ".")):
                raise InvalidInputError(  # the module exists but one of its imports does not
                    "formulation", spec, "a module that imports cleanly", repr(exc)
                ) from exc
            raise UnknownNameError(
                "formulation",
                spec,
                "a built-in (" + ", ".join(map(repr, builtins)) + ") or an importable module",
            ) from exc
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # raised while importing (SystemExit too)
            raise InvalidInputError(
                "formulation", spec, "a module that imports cleanly", repr(exc)
            ) from exc
        return _from_module(module, attr2 or None, spec)
    raise UnknownNameError(
        "formulation",
        spec,
        "one of "
        + ", ".join(repr(n) for n in available_formulations())
        + ", a file path (my_shape.py) or a module:attribute",
    )


def make_formulation(spec: Any, **kwargs: Any) -> Formulation:
    """:func:`load_formulation` and instantiate with ``K``, ``C``, ``alpha_max`` and the options.

    Parameters
    ----------
    spec : str, Formulation subclass or Formulation
        As :func:`load_formulation` (an instance is returned as is, with no ``kwargs``).
    **kwargs
        ``K``, ``C``, ``alpha_max`` and the formulation's options; an unknown name raises
        :class:`~hcbf_qp.errors.UnknownNameError`.
    """
    if isinstance(spec, Formulation):
        if kwargs:
            raise InvalidInputError("kwargs", sorted(kwargs), "none for an already built formulation")
        return spec
    return load_formulation(spec)(**kwargs)



def formulation_reference(spec: Any) -> str:
    """A string :func:`load_formulation` resolves back to ``spec``: how a class travels in a file.

    A string is returned as it is (after checking that it loads); a built-in class as its name;
    any other :class:`Formulation` subclass (a shape written in a notebook or a test file) as
    ``"module:QualName"``, which must load back to the same class (it is defined at the top level
    of an imported module: ``__main__`` in a notebook or script).

    Parameters
    ----------
    spec : str or Formulation subclass
        What to refer to.

    Raises
    ------
    InvalidInputError
        A class that cannot be found again by that reference (defined inside a function, or
        replaced since), or an instance (its options would be lost: pass the class and the
        options separately).
    UnknownNameError
        A string that does not load.
    """
    if isinstance(spec, str):
        load_formulation(spec)
        return spec
    if isinstance(spec, Formulation):
        raise InvalidInputError(
            "formulation", spec, "a formulation name or class (its options given separately)",
            "an instance's options would be lost in a reference",
        )
    cls = load_formulation(spec)
    if cls.name in builtin_formulations() and cls.__module__ == f"hcbf_qp.formulations.{cls.name}":
        return cls.name
    ref = f"{cls.__module__}:{cls.__qualname__}"
    try:
        back = load_formulation(ref) if "<" not in cls.__qualname__ else None
    except (InvalidInputError, UnknownNameError):
        back = None
    if back is not cls:
        raise InvalidInputError(
            "formulation",
            spec,
            "a Formulation subclass defined at the top level of a module (found again as "
            "'module:ClassName')",
            f"{ref!r} does not load back to it",
        )
    return ref

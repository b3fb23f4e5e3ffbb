"""QP backends behind one signature, and the registry that finds them.

Every backend is a :class:`~hcbf_qp.solvers.base.Backend` with
``solve(problem, *, warm_start=None) -> QPSolution``; the registry below is plain data
(:data:`REGISTRY`, in preference order) and availability is derived from what is
importable, checked with :func:`importlib.util.find_spec` (and, for CasADi plugins,
the presence of the plugin library file) without importing any native library.

>>> from hcbf_qp.solvers import available_backends, get_backend
>>> backend = get_backend("closed_form")
>>> backend.name
'closed_form'

Preference order (:func:`available_backends` keeps it): exact and active-set backends
first, the persistent ones before their per-call twins, because the shield's QPs are
tiny and dense and solved every control step; interior-point and ADMM backends after
them; HiGHS last (slowest per call). ``closed_form`` comes first but accepts only one
row without finite bounds (it raises ``UnsupportedProblemError`` otherwise).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from dataclasses import dataclass
from typing import Any

from ..errors import SolverNotAvailableError, UnknownNameError
from .base import KINDS, Backend

__all__ = [
    "KINDS",
    "REGISTRY",
    "Backend",
    "BackendSpec",
    "available_backends",
    "backend_info",
    "get_backend",
    "is_available",
]


@dataclass(frozen=True)
class BackendSpec:
    """Registry entry of one backend (data only; nothing is imported).

    Attributes
    ----------
    name : str
        Registry name (``get_backend(name)``).
    module : str
        Module of the backend class, relative to ``hcbf_qp.solvers``.
    cls : str
        Class name in that module.
    requires : tuple of str
        Top-level modules that must be importable.
    casadi_plugin : str or None
        CasADi conic plugin that must be present (its library file is looked for).
    install : str
        Command that installs what is missing.
    kind : str
        One of :data:`~hcbf_qp.solvers.base.KINDS`.
    tolerance : float
        Stated accuracy of ``x`` (equals the class attribute; a test checks it).
    persistent : bool
        Keeps a workspace between calls.
    requires_definite : bool
        ``P`` must be positive definite.
    summary : str
        When to use it.
    """

    name: str
    module: str
    cls: str
    requires: tuple[str, ...]
    install: str
    kind: str
    tolerance: float
    persistent: bool = False
    requires_definite: bool = False
    casadi_plugin: str | None = None
    summary: str = ""


_CORE = "pip install hcbf-qp  (a core dependency: reinstall hcbf-qp)"

REGISTRY: tuple[BackendSpec, ...] = (
    BackendSpec("closed_form", ".closed_form", "ClosedFormBackend", ("numpy",), _CORE, "exact", 1e-12,
                requires_definite=True,
                summary="one row, no finite bounds, P definite: the paper's law; exact, fastest"),
    BackendSpec("daqp_native", ".daqp_native", "DaqpNativeBackend", ("daqp",),
                'pip install "hcbf-qp[daqp]"', "active-set", 1e-9, persistent=True,
                summary="control loop, any small dense QP (P semidefinite allowed)"),
    BackendSpec("casadi_daqp", ".casadi_conic", "CasadiDaqpBackend", ("casadi",),
                'pip install "casadi>=3.6"  (wheels ship the daqp plugin)', "active-set", 1e-9,
                persistent=True, requires_definite=True, casadi_plugin="daqp",
                summary="control loop, P definite; CasADi conic through Function.buffer()"),
    BackendSpec("daqp", ".daqp_", "DaqpBackend", ("qpsolvers", "daqp"),
                'pip install "hcbf-qp[daqp]"', "active-set", 1e-9,
                summary="one-off solves through qpsolvers; exact"),
    BackendSpec("quadprog", ".quadprog_", "QuadprogBackend", ("qpsolvers", "quadprog"),
                'pip install "hcbf-qp[quadprog]"', "active-set", 1e-9, requires_definite=True,
                summary="one-off solves, P definite; exact"),
    BackendSpec("casadi_qpoases", ".casadi_conic", "CasadiQpoasesBackend", ("casadi",),
                'pip install "casadi>=3.6"  (wheels ship the qpoases plugin)', "active-set", 1e-8,
                persistent=True, casadi_plugin="qpoases",
                summary="alternative active-set conic; handles semidefinite P"),
    BackendSpec("osqp_native", ".osqp_native", "OsqpNativeBackend", ("osqp",), _CORE, "ADMM", 1e-6,
                persistent=True, summary="control loop with an open, robust first-order method"),
    BackendSpec("piqp", ".piqp_", "PiqpBackend", ("qpsolvers", "piqp"), 'pip install "hcbf-qp[piqp]"',
                "interior-point", 1e-6, summary="interior point, cheap per call"),
    BackendSpec("proxqp", ".proxqp_", "ProxqpBackend", ("qpsolvers", "proxsuite"),
                'pip install "hcbf-qp[proxsuite]"', "augmented-Lagrangian", 1e-6,
                summary="proximal augmented Lagrangian; warm start ignored (see quirks)"),
    BackendSpec("clarabel", ".clarabel_", "ClarabelBackend", ("qpsolvers", "clarabel"), _CORE,
                "interior-point", 1e-6, summary="interior point with infeasibility certificates"),
    BackendSpec("osqp", ".osqp_", "OsqpBackend", ("qpsolvers", "osqp"), _CORE, "ADMM", 1e-6,
                summary="one-off solves; reference for osqp_native"),
    BackendSpec("highs", ".highs_", "HighsBackend", ("qpsolvers", "highspy"),
                'pip install "hcbf-qp[highspy]"', "active-set", 1e-3, requires_definite=True,
                summary="P definite; slowest; unreliable when |h| < 1e-4 (see quirks)"),
)
"""All known backends, in preference order."""

_BY_NAME: dict[str, BackendSpec] = {s.name: s for s in REGISTRY}


def _spec(name: Any) -> BackendSpec:
    spec = _BY_NAME.get(name) if isinstance(name, str) else None
    if spec is None:
        raise UnknownNameError("name", name, "a backend name: one of " + ", ".join(s.name for s in REGISTRY))
    return spec


def _casadi_plugin_present(plugin: str) -> bool:
    """Whether CasADi's ``libcasadi_conic_<plugin>`` library file exists (no import)."""
    spec = importlib.util.find_spec("casadi")
    if spec is None or not spec.submodule_search_locations:
        return False
    for folder in spec.submodule_search_locations:
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        prefix = f"libcasadi_conic_{plugin}."
        alt = f"casadi_conic_{plugin}."  # Windows naming
        if any(n.startswith(prefix) or n.startswith(alt) for n in names):
            return True
    return False


def is_available(name: str) -> bool:
    """Whether backend ``name`` can be used here (found without importing native code).

    Parameters
    ----------
    name : str
        One of the names of :data:`REGISTRY`.

    Returns
    -------
    bool
        Every module the backend requires is importable (and, for a CasADi conic backend,
        the plugin library file is present).

    Raises
    ------
    UnknownNameError
        ``name`` is not a known backend.
    """
    spec = _spec(name)
    for mod in spec.requires:
        try:
            if importlib.util.find_spec(mod) is None:
                return False
        except (ImportError, ValueError):
            return False
    return spec.casadi_plugin is None or _casadi_plugin_present(spec.casadi_plugin)


def available_backends() -> tuple[str, ...]:
    """Names of the installed backends, in preference order."""
    return tuple(s.name for s in REGISTRY if is_available(s.name))


def backend_info() -> tuple[dict[str, Any], ...]:
    """One dict per known backend: the registry entry plus ``available``."""
    out = []
    for s in REGISTRY:
        out.append({
            "name": s.name, "available": is_available(s.name), "kind": s.kind, "tolerance": s.tolerance,
            "persistent": s.persistent, "requires_definite": s.requires_definite, "install": s.install,
            "module": "hcbf_qp.solvers" + s.module, "class": s.cls, "summary": s.summary,
        })
    return tuple(out)


def get_backend(name: str, **options: Any) -> Backend:
    """Return a new backend instance.

    Parameters
    ----------
    name : str
        One of the names of :data:`REGISTRY`.
    **options
        Backend settings (checked by the backend: unknown keys raise
        :class:`~hcbf_qp.errors.UnknownNameError`).

    Raises
    ------
    UnknownNameError
        Unknown ``name`` (the message lists the known ones), or an unknown option name.
    InvalidInputError
        An option value the solver refuses (found by one solve of a one-variable problem,
        made only when options are given): refused here, not at the first step.
    SolverNotAvailableError
        Known but not installed (the message gives the install command), or installed
        but broken: importing it or building it raised ``OSError``/``ImportError`` (the
        message names the backend and the cause).
    """
    spec = _spec(name)
    if not is_available(name):
        raise SolverNotAvailableError(name, spec.install)
    try:
        for mod in spec.requires:  # the native libraries load here, not at the first step
            importlib.import_module(mod)
        module = importlib.import_module(spec.module, __name__)
        cls = getattr(module, spec.cls)
        backend = cls(**options)
    except (OSError, ImportError) as exc:  # installed but broken (a missing .so, a bad wheel)
        if isinstance(exc, SolverNotAvailableError):
            raise
        raise SolverNotAvailableError(
            name, spec.install, cause=f"{type(exc).__name__}: {exc}"
        ) from exc
    backend._probe_options(options)
    return backend  # type: ignore[no-any-return]


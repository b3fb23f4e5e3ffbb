r"""What a sweep runs: the spec (a TOML file or a dict), its design, and its points.

A spec names **parameters** by a dotted path, gives some a **fixed** value and sweeps others
along **axes**; a **design** turns the axes into points; every point is crossed with the
**seeds**. Each point runs a cohort of ``operators`` simulated operators under every
**condition** (:mod:`hcbf_qp.sweep.run`).

Parameters (every one has a default; a misspelled name is an error before any work):

=======================  ============================================================
``formulation``          formulation of the proposed method (``"circle"``, ``"ellipse"``, a
                         file, ``"module:Class"``, or the class itself in a dict spec)
``backend``              its backend (``"auto"``: the closed form where it applies)
``rate_limit``           contraction-limit rule, ``"derived"`` or ``"as_printed"``
``eps``, ``saturation``  radius filter time constant (s); top-speed handling
``seed``                 cohort seed (the operators and their noise); ``seeds`` crosses it
``operators``            cohort size (>= 1)
``law.NAME``             keyword of the region law: ``K``, ``C``, ``alpha_max``, a
                         formulation's options
``operator.NAME``        a field of :class:`~hcbf_qp.sim.operator_params.OperatorParams`,
                         given to every operator of the cohort (after the draw)
``nominal.NAME``         the nominal value (mode of the per-operator draw) of that field
``joystick.NAME``        a field of :class:`~hcbf_qp.sim.joystick.JoystickParams`
``scenario.NAME``        a keyword of :func:`~hcbf_qp.sim.scenario.default_scenario`:
                         ``speed_A``, ``speed_B``, ``speed_C``, ``t_max``, ``origin``
=======================  ============================================================

The TOML form::

    name = "gains"
    design = "grid"              # "grid" (default), "random" or "lhs" (Latin hypercube)
    samples = 16                 # points of a random / lhs design
    design_seed = 0
    seeds = [0, 1]               # every point runs with each cohort seed
    operators = 4
    conditions = ["proposed", "simple_hsc"]   # also "automation", "formulation:NAME"
    baseline = "simple_hsc"      # paired differences are condition - baseline

    [fixed]
    "scenario.t_max" = 80.0

    [axes]
    "law.K" = [0.5, 1.0, 2.0]                  # a list: grid values, or choices
    "nominal.K_tight" = {low = 4.0, high = 20.0}   # a range (random / lhs)
    "law.alpha_max" = {low = 0.3, high = 1.5, log = true}

A **grid** takes the Cartesian product of the listed values in the order the axes are
written (the last axis varies fastest). A **random** design draws ``samples`` points,
each range uniformly (log-uniformly with ``log = true``, rounded with ``integer = true``)
and each list uniformly, from ``numpy.random.default_rng(design_seed)``. An **lhs** design
takes ``samples`` points of :class:`scipy.stats.qmc.LatinHypercube` (``seed=design_seed``)
and maps each coordinate :math:`u \in [0, 1)` onto its axis (a range linearly or
logarithmically, a list by index :math:`\lfloor u\,n \rfloor`). Points are then crossed
with the seeds (seed fastest).

Conditions: ``"proposed"`` (the point's formulation, backend and law), ``"simple_hsc"``,
``"automation"`` (F-AC alone), ``"formulation:NAME"`` (the proposed method with another
formulation, its ``auto`` backend and the point's ``K``, ``C``, ``alpha_max``: for
formulation - circle comparisons put ``"formulation:circle"`` as the baseline).

Each point's full configuration (:attr:`Point.config`, every parameter including the
defaults) with hcbf-qp's version is hashed (SHA-256) into its :attr:`Point.key`: a rerun
finds its finished points by key, and a changed parameter or version is a new point.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CaseFileError, InvalidInputError, OutOfRangeError, UnknownNameError

__all__ = [
    "CONDITIONS",
    "DESIGNS",
    "TOP_LEVEL",
    "Axis",
    "Point",
    "SweepSpec",
    "load_spec",
    "point_key",
]

DESIGNS: tuple[str, ...] = ("grid", "random", "lhs")
"""Designs a spec can use."""

CONDITIONS: tuple[str, ...] = ("proposed", "simple_hsc", "automation")
"""Named conditions; ``"formulation:NAME"`` adds the proposed method with formulation NAME."""

TOP_LEVEL: dict[str, Any] = {
    "formulation": "circle",
    "backend": "auto",
    "rate_limit": "derived",
    "eps": 0.1,
    "saturation": "priority",
    "seed": 0,
    "operators": 4,
}
"""The top-level parameters and their defaults."""

_NAMESPACES = ("law", "operator", "nominal", "joystick", "scenario")
_SCENARIO_KEYS = ("speed_A", "speed_B", "speed_C", "t_max", "origin")
_SPEC_KEYS = {
    "name",
    "design",
    "samples",
    "design_seed",
    "seeds",
    "operators",
    "conditions",
    "baseline",
    "fixed",
    "axes",
    "metrics",
}


def _version() -> str:
    from .. import __version__

    return __version__


def _check_name(name: str, where: str) -> tuple[str, str | None]:
    """Split and check a parameter name; return ``(namespace or name, field or None)``."""
    if not isinstance(name, str) or not name:
        raise InvalidInputError(where, name, "a parameter name (str)")
    if name in TOP_LEVEL:
        return name, None
    ns, dot, rest = name.partition(".")
    if not dot or ns not in _NAMESPACES or not rest:
        raise UnknownNameError(
            where,
            name,
            f"one of {', '.join(TOP_LEVEL)} or NAMESPACE.NAME with NAMESPACE in {', '.join(_NAMESPACES)}",
        )
    if ns in ("operator", "nominal"):
        from ..sim.operator_params import OperatorParams

        known = [f.name for f in fields(OperatorParams)]
        if rest not in known:
            raise UnknownNameError(where, name, f"{ns}.FIELD with FIELD one of {', '.join(known)}")
    elif ns == "joystick":
        from ..sim.joystick import JoystickParams

        known = [f.name for f in fields(JoystickParams)]
        if rest not in known:
            raise UnknownNameError(where, name, f"joystick.FIELD with FIELD one of {', '.join(known)}")
    elif ns == "scenario" and rest not in _SCENARIO_KEYS:
        raise UnknownNameError(where, name, f"scenario.NAME with NAME one of {', '.join(_SCENARIO_KEYS)}")
    return ns, rest


def _plain(value: Any, where: str) -> Any:
    """A JSON-plain copy of a parameter value (bool, int, float, str, or a list of them).

    A :class:`~hcbf_qp.formulation.Formulation` subclass (a shape written in a notebook) becomes
    its :func:`~hcbf_qp.formulation.formulation_reference` (``"module:ClassName"``).
    """
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, type):
        from ..formulation import Formulation, formulation_reference

        if issubclass(value, Formulation):
            return formulation_reference(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            raise InvalidInputError(where, value, "a finite number")
        return v
    if isinstance(value, (list, tuple)):
        return [_plain(v, where) for v in value]
    raise InvalidInputError(where, value, "a number, a string, a boolean or a list of them")


@dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes
    ----------
    name : str
        Parameter name (see the module docstring).
    values : tuple or None
        Listed values (grid values; choices of a random / lhs design).
    low, high : float or None
        A range (random / lhs designs).
    log : bool
        Sample the range log-uniformly (``low > 0``).
    integer : bool
        Round sampled values to integers.
    """

    name: str
    values: tuple[Any, ...] | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False

    @classmethod
    def parse(cls, name: str, value: Any) -> Axis:
        """An axis from its TOML value: a list, or a table ``{low, high, log?, integer?}``.

        Parameters
        ----------
        name : str
            Parameter name.
        value : list or mapping
            The listed values, or the range.
        """
        where = f"axes.{name}"
        _check_name(name, where)
        if isinstance(value, Mapping):
            extra = set(value) - {"low", "high", "log", "integer"}
            if extra:
                raise UnknownNameError(where, sorted(extra), "a range {low, high, log, integer}")
            if "low" not in value or "high" not in value:
                raise InvalidInputError(where, dict(value), "a range with both low and high")
            lo, hi = _plain(value["low"], where), _plain(value["high"], where)
            if isinstance(lo, (bool, str, list)) or isinstance(hi, (bool, str, list)) or not lo < hi:
                raise OutOfRangeError(where, dict(value), "numbers low < high")
            log = bool(value.get("log", False))
            if log and lo <= 0:
                raise OutOfRangeError(where, dict(value), "low > 0 for a log range")
            return cls(name, None, float(lo), float(hi), log, bool(value.get("integer", False)))
        if isinstance(value, (list, tuple)):
            if not value:
                raise InvalidInputError(where, value, "at least one value")
            return cls(name, tuple(_plain(v, where) for v in value))
        raise InvalidInputError(where, value, "a list of values or a range {low, high}")

    def from_unit(self, u: float) -> Any:
        """The axis value at ``u`` in [0, 1) (lists by index, ranges linearly or in log).

        Parameters
        ----------
        u : float
            A coordinate in [0, 1).
        """
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        lo, hi = float(self.low), float(self.high)  # type: ignore[arg-type]
        v = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if self.log else lo + u * (hi - lo)
        return round(v) if self.integer else v

    def to_dict(self) -> Any:
        """The TOML / JSON form."""
        if self.values is not None:
            return list(self.values)
        d: dict[str, Any] = {"low": self.low, "high": self.high}
        if self.log:
            d["log"] = True
        if self.integer:
            d["integer"] = True
        return d


def point_key(config: Mapping[str, Any], version: str | None = None) -> str:
    """The key of a point: SHA-256 (first 20 hex digits) of its configuration and hcbf-qp's version.

    Parameters
    ----------
    config : mapping
        The point's full configuration (:attr:`Point.config`), JSON-plain.
    version : str, optional
        hcbf-qp's version (default the installed one).
    """
    doc = {"config": config, "hcbf_qp": version if version is not None else _version()}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Point:
    """One point of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (0-based).
    values : dict
        The swept parameters' values at this point (``seed`` included when seeds cross).
    config : dict
        The full configuration (every parameter; JSON-plain): ``formulation``, ``backend``,
        ``rate_limit``, ``eps``, ``saturation``, ``seed``, ``operators``, ``conditions``,
        and dicts ``law``, ``operator``, ``nominal``, ``joystick``, ``scenario``.
    key : str
        :func:`point_key` of ``config``.
    """

    index: int
    values: dict[str, Any]
    config: dict[str, Any]
    key: str


@dataclass(frozen=True)
class SweepSpec:
    """A sweep: parameters, design, conditions (see the module docstring).

    Attributes
    ----------
    name : str
    design : {"grid", "random", "lhs"}
    axes : tuple of Axis
    fixed : dict
        Parameter name to value, for every point.
    seeds : tuple of int
        Cohort seeds crossed with the design (empty: the ``seed`` parameter alone).
    conditions : tuple of str
    baseline : str
        Condition the others are compared against (paired differences).
    samples : int or None
        Points of a random / lhs design.
    design_seed : int
    metrics : tuple of str
        Metrics of the paired differences and plots (default RMSE and time).
    source : str or None
        The TOML text the spec was read from (written beside the results).
    """

    name: str = "sweep"
    design: str = "grid"
    axes: tuple[Axis, ...] = ()
    fixed: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = ()
    conditions: tuple[str, ...] = ("proposed", "simple_hsc")
    baseline: str = "simple_hsc"
    samples: int | None = None
    design_seed: int = 0
    metrics: tuple[str, ...] = ("rmse", "time")
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.design not in DESIGNS:
            raise UnknownNameError("design", self.design, f"one of {', '.join(DESIGNS)}")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise InvalidInputError("axes", names, "each parameter on one axis only")
        for k in self.fixed:
            _check_name(k, f"fixed.{k}")
            if k in names:
                raise InvalidInputError(f"fixed.{k}", self.fixed[k], "a parameter that is not also an axis")
        if self.seeds and ("seed" in names or "seed" in self.fixed):
            raise InvalidInputError("seeds", list(self.seeds), "seeds, or a seed axis / fixed seed, not both")
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise OutOfRangeError("seeds", list(self.seeds), "integers >= 0")
        if self.design == "grid":
            for a in self.axes:
                if a.values is None:
                    raise InvalidInputError(
                        f"axes.{a.name}", a.to_dict(), "a list of values for a grid design"
                    )
        else:
            if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
                raise OutOfRangeError("samples", self.samples, f"an integer >= 1 for a {self.design} design")
            if not self.axes:
                raise InvalidInputError("axes", [], f"at least one axis for a {self.design} design")
        if (
            isinstance(self.design_seed, bool)
            or not isinstance(self.design_seed, int)
            or self.design_seed < 0
        ):
            raise OutOfRangeError("design_seed", self.design_seed, "an integer >= 0")
        if not self.conditions:
            raise InvalidInputError("conditions", list(self.conditions), "at least one condition")
        for c in self.conditions:
            if c not in CONDITIONS and not (isinstance(c, str) and c.startswith("formulation:") and c[12:]):
                raise UnknownNameError("conditions", c, f"one of {', '.join(CONDITIONS)} or formulation:NAME")
        if len(set(self.conditions)) != len(self.conditions):
            raise InvalidInputError("conditions", list(self.conditions), "each condition once")
        if self.baseline not in self.conditions:
            raise InvalidInputError(
                "baseline", self.baseline, f"one of the conditions {list(self.conditions)}"
            )
        from ..sim.metrics import AreaMetrics

        known = [f.name for f in fields(AreaMetrics)]
        for m in self.metrics:
            if m not in known:
                raise UnknownNameError("metrics", m, f"metrics of the areas: {', '.join(known)}")

    # --- construction -------------------------------------------------------------------

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, source: str | None = None) -> SweepSpec:
        """A spec from its TOML / JSON form (the keys of the module docstring).

        Parameters
        ----------
        doc : mapping
            The parsed spec.
        source : str, optional
            Its text, kept to be written beside the results.
        """
        if not isinstance(doc, Mapping):
            raise InvalidInputError("spec", doc, "a table of the keys of a sweep spec")
        extra = set(doc) - _SPEC_KEYS
        if extra:
            raise UnknownNameError("spec", sorted(extra), f"keys among {', '.join(sorted(_SPEC_KEYS))}")
        fixed = dict(doc.get("fixed", {}) or {})
        if not isinstance(doc.get("fixed", {}), Mapping):
            raise InvalidInputError("fixed", doc.get("fixed"), "a table of parameter = value")
        fixed = {k: _plain(v, f"fixed.{k}") for k, v in fixed.items()}
        if "operators" in doc:
            if "operators" in fixed:
                raise InvalidInputError(
                    "operators", doc["operators"], "operators at the top or in fixed, not both"
                )
            fixed["operators"] = _plain(doc["operators"], "operators")
        axes_doc = doc.get("axes", {}) or {}
        if not isinstance(axes_doc, Mapping):
            raise InvalidInputError("axes", axes_doc, "a table of parameter = values or range")
        axes = tuple(Axis.parse(k, v) for k, v in axes_doc.items())
        seeds = doc.get("seeds", ())
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            seeds = [seeds]
        if not isinstance(seeds, (list, tuple)):
            raise InvalidInputError("seeds", seeds, "a list of integers >= 0")
        conds = doc.get("conditions", ("proposed", "simple_hsc"))
        if isinstance(conds, str) or not isinstance(conds, (list, tuple)):
            raise InvalidInputError("conditions", conds, "a list of conditions")
        baseline = doc.get("baseline", "simple_hsc" if "simple_hsc" in conds else (conds[0] if conds else ""))
        metrics = doc.get("metrics", ("rmse", "time"))
        if isinstance(metrics, str) or not isinstance(metrics, (list, tuple)):
            raise InvalidInputError("metrics", metrics, "a list of metric names")
        spec = cls(
            name=str(doc.get("name", "sweep")),
            design=doc.get("design", "grid"),
            axes=axes,
            fixed=fixed,
            seeds=tuple(seeds),
            conditions=tuple(conds),
            baseline=baseline,
            samples=doc.get("samples"),
            design_seed=doc.get("design_seed", 0),
            metrics=tuple(metrics),
            source=source,
        )
        spec.points()  # every point's configuration is checked now, before any work
        return spec

    def to_dict(self) -> dict[str, Any]:
        """The spec's TOML / JSON form (what :meth:`from_dict` reads)."""
        d: dict[str, Any] = {
            "name": self.name,
            "design": self.design,
            "conditions": list(self.conditions),
            "baseline": self.baseline,
            "metrics": list(self.metrics),
            "design_seed": self.design_seed,
            "fixed": dict(self.fixed),
            "axes": {a.name: a.to_dict() for a in self.axes},
        }
        if self.seeds:
            d["seeds"] = list(self.seeds)
        if self.samples is not None:
            d["samples"] = self.samples
        return d

    # --- points -------------------------------------------------------------------------

    def design_values(self) -> list[dict[str, Any]]:
        """The design's axis values per point, before crossing with the seeds."""
        if not self.axes:
            return [{}]
        if self.design == "grid":
            combos = itertools.product(*(a.values or () for a in self.axes))
            return [dict(zip((a.name for a in self.axes), c)) for c in combos]
        n = int(self.samples)  # type: ignore[arg-type]
        if self.design == "random":
            rng = np.random.default_rng(self.design_seed)
            u = rng.random((n, len(self.axes)))
        else:
            from scipy.stats import qmc

            u = qmc.LatinHypercube(d=len(self.axes), seed=self.design_seed).random(n)
        return [
            {a.name: _plain(a.from_unit(float(u[i, j])), a.name) for j, a in enumerate(self.axes)}
            for i in range(n)
        ]

    def points(self) -> list[Point]:
        """Every point, in order (design order, seeds fastest), each with its full configuration.

        Raises
        ------
        InvalidInputError
            A parameter value that the simulation would reject (checked by building the
            operator, joystick, scenario and region law of each distinct configuration).
        """
        base = self.design_values()
        seeds: Sequence[int | None] = self.seeds if self.seeds else (None,)
        out: list[Point] = []
        checked: set[str] = set()
        for vals in base:
            for s in seeds:
                values = dict(vals)
                if s is not None:
                    values["seed"] = s
                cfg = self._config(values)
                sig = json.dumps({k: v for k, v in cfg.items() if k != "seed"}, sort_keys=True)
                if sig not in checked:
                    _check_config(cfg)
                    checked.add(sig)
                out.append(Point(len(out), values, cfg, point_key(cfg)))
        return out

    def _config(self, values: Mapping[str, Any]) -> dict[str, Any]:
        cfg: dict[str, Any] = dict(TOP_LEVEL)
        cfg["conditions"] = list(self.conditions)
        for ns in _NAMESPACES:
            cfg[ns] = {}
        for name, v in itertools.chain(self.fixed.items(), values.items()):
            ns, rest = _check_name(name, name)
            if rest is None:
                cfg[ns] = v
            else:
                cfg[ns][rest] = v
        for ns in _NAMESPACES:
            cfg[ns] = dict(sorted(cfg[ns].items()))
        return cfg


def _check_config(cfg: Mapping[str, Any]) -> None:
    """Build what a point would build (cheaply), so a bad value fails before any work."""
    from dataclasses import replace

    from .. import paper
    from .._validate import as_float, check_choice
    from ..sim.controllers import SATURATIONS, Proposed
    from ..sim.joystick import JoystickParams
    from ..sim.operator_params import OperatorParams
    from ..sim.scenario import default_scenario

    n = cfg["operators"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise OutOfRangeError("operators", n, "an integer >= 1")
    s = cfg["seed"]
    if isinstance(s, bool) or not isinstance(s, int) or s < 0:
        raise OutOfRangeError("seed", s, "an integer >= 0")
    check_choice("rate_limit", cfg["rate_limit"], paper.CONTRACTION_RULES)
    check_choice("saturation", cfg["saturation"], SATURATIONS)
    as_float("eps", cfg["eps"], positive=True)
    for ns in ("operator", "nominal"):
        try:
            replace(OperatorParams(), **cfg[ns])
        except TypeError as exc:
            raise InvalidInputError(ns, cfg[ns], "fields of OperatorParams", str(exc)) from exc
    try:
        JoystickParams(**cfg["joystick"])
    except TypeError as exc:
        raise InvalidInputError("joystick", cfg["joystick"], "fields of JoystickParams", str(exc)) from exc
    sc = dict(cfg["scenario"])
    if "origin" in sc:
        sc["origin"] = tuple(sc["origin"])
    default_scenario(**sc)
    if "proposed" in cfg["conditions"]:
        Proposed(cfg["formulation"], cfg["backend"], options=cfg["law"])
    shared = {k: v for k, v in cfg["law"].items() if k in ("K", "C", "alpha_max")}
    for c in cfg["conditions"]:
        if c.startswith("formulation:"):
            Proposed(c[12:], "auto", options=shared)


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read a sweep spec from a TOML file (``tomllib``; ``tomli`` on Python 3.10).

    Parameters
    ----------
    path : str or path-like
        The TOML file.

    Raises
    ------
    CaseFileError
        The file is missing or not valid TOML (the parser's message says where).
    InvalidInputError
        A key or value of the spec is wrong (as :meth:`SweepSpec.from_dict`).
    """
    p = Path(path)
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise CaseFileError("spec", str(p), "a readable TOML file", exc.strerror or str(exc)) from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseFileError("spec", str(p), "valid TOML", str(exc)) from exc
    return SweepSpec.from_dict(doc, source=text)

r"""The cross-check's cases: one state of the paper's law, random cases, and case and context files.

A :class:`Case` holds the arguments of :func:`hcbf_qp.paper.proposed_law` on the paper's planar
single integrator; :func:`random_cases` draws them inside, outside and near the boundary;
:func:`load_cases` reads a user's JSON case file and :func:`load_contexts` a JSON file of
:class:`~hcbf_qp.formulation.Context` objects for any formulation. A file that is not UTF-8, not
JSON, nested deeper than :data:`MAX_DEPTH`, holds an integer of more than :data:`MAX_INT_DIGITS`
digits or a wrong key, length or value is a :class:`~hcbf_qp.errors.CaseFileError` naming the entry
and the key, raised before any route runs. The routes and the report are
:mod:`hcbf_qp.crosscheck`'s.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._validate import as_float, as_float_list
from .errors import CaseFileError, InvalidInputError

__all__ = [
    "CASE_DIM",
    "CASE_KEYS",
    "CONTEXT_KEYS",
    "MAX_DEPTH",
    "MAX_INT_DIGITS",
    "Case",
    "load_cases",
    "load_contexts",
    "random_cases",
]

CASE_KEYS: tuple[str, ...] = ("x_a", "x_h", "alpha", "alpha_dot", "xh_dot", "u_c", "K", "C", "alpha_max")
_VECTOR_KEYS = ("x_a", "x_h", "xh_dot", "u_c")

CASE_DIM = 2
"""Length of every vector of a case: the paper's planar single integrator (``f = 0``, ``g = I``)."""

MAX_DEPTH = 16
"""Deepest JSON nesting a case file may have (a case needs 3: list, object, vector)."""

MAX_INT_DIGITS = 400
"""Longest integer literal a case file may hold (more digits than any float64)."""


@dataclass(frozen=True)
class Case:
    r"""One state of the paper's law (the arguments of :func:`hcbf_qp.paper.proposed_law`).

    The single integrator of the paper (``f = 0``, ``g = I``): every vector has the same
    length n. Built validated by :meth:`from_mapping`, :func:`load_cases` and
    :func:`random_cases`; the constructor itself does not validate.

    Attributes
    ----------
    x_a : tuple of float
        Vehicle position (m).
    x_h : tuple of float
        Region centre (m).
    alpha : float
        Region radius (m), ``0 <= alpha <= alpha_max``.
    alpha_dot : float
        :math:`\dot\alpha` (m/s).
    xh_dot : tuple of float
        :math:`\dot x_h` (m/s).
    u_c : tuple of float
        F-AC input (m/s).
    K, C : float
        Gains of Definition 1, ``> 0`` (K in 1/s, C in m^2/s).
    alpha_max : float
        Largest radius (m), ``> 0``.
    """

    x_a: tuple[float, ...]
    x_h: tuple[float, ...]
    alpha: float
    alpha_dot: float
    xh_dot: tuple[float, ...]
    u_c: tuple[float, ...]
    K: float
    C: float
    alpha_max: float

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`hcbf_qp.paper.proposed_law`."""
        return {
            "x_a": list(self.x_a), "x_h": list(self.x_h), "alpha": self.alpha, "alpha_dot": self.alpha_dot,
            "xh_dot": list(self.xh_dot), "u_c": list(self.u_c), "K": self.K, "C": self.C,
            "alpha_max": self.alpha_max,
        }

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "case") -> Case:
        """Validated case from a mapping with exactly :data:`CASE_KEYS`."""
        if not isinstance(data, Mapping):
            raise CaseFileError(where, data, "an object with keys " + ", ".join(CASE_KEYS))
        missing = [k for k in CASE_KEYS if k not in data]
        extra = [k for k in data if k not in CASE_KEYS]
        if missing or extra:
            detail = "; ".join(
                p for p in (
                    "missing " + ", ".join(missing) if missing else "",
                    "unknown " + ", ".join(map(str, extra)) if extra else "",
                ) if p
            )
            raise CaseFileError(where, sorted(map(str, data)), "the keys " + ", ".join(CASE_KEYS), detail)
        try:
            x_a = as_float_list(f"{where}.x_a", data["x_a"], CASE_DIM)
            n = len(x_a)
            vals: dict[str, Any] = {
                "x_a": tuple(x_a),
                "x_h": tuple(as_float_list(f"{where}.x_h", data["x_h"], n)),
                "xh_dot": tuple(as_float_list(f"{where}.xh_dot", data["xh_dot"], n)),
                "u_c": tuple(as_float_list(f"{where}.u_c", data["u_c"], n)),
                "alpha": as_float(f"{where}.alpha", data["alpha"], nonnegative=True),
                "alpha_dot": as_float(f"{where}.alpha_dot", data["alpha_dot"]),
                "K": as_float(f"{where}.K", data["K"], positive=True),
                "C": as_float(f"{where}.C", data["C"], positive=True),
                "alpha_max": as_float(f"{where}.alpha_max", data["alpha_max"], positive=True),
            }
        except InvalidInputError as exc:
            detail = str(exc).split(f"expected {exc.expected}", 1)[-1].strip(" ()")
            if exc.argument == f"{where}.x_a" and "length" in exc.expected:
                detail = (detail + "; " if detail else "") + (
                    "every route implements the paper's planar single integrator"
                )
            raise CaseFileError(exc.argument, exc.value, exc.expected, detail) from exc
        if vals["alpha"] > vals["alpha_max"]:
            raise CaseFileError(f"{where}.alpha", vals["alpha"], f"alpha <= alpha_max = {vals['alpha_max']}")
        return cls(**vals)


def random_cases(
    n: int, seed: int = 0, *, K: float = 1.0, C: float = 1.0, alpha_max: float = 2.0
) -> list[Case]:
    r"""``n`` seeded random 2-D cases: a third inside, a third outside, a third near the boundary.

    Near the boundary means :math:`1 - |x_h - x_a|/\alpha` log-uniform in
    :math:`[10^{-12}, 10^{-3}]`; some cases have :math:`x_a = x_h` or :math:`\alpha = 0`.

    Parameters
    ----------
    n : int
        Number of cases, ``>= 1``.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same cases.
    K, C : float
        Gains of Definition 1 given to every case, ``> 0`` (K in 1/s, C in m^2/s); defaults 1.
    alpha_max : float
        Largest radius (m), ``> 0``, default 2. The radii are drawn in
        ``[0.05, 1] * alpha_max``, the radius rates as ``alpha_max`` times a standard normal
        (m/s); centres, centre velocities (m/s) and F-AC inputs (m/s, sd 2) are normal.

    Returns
    -------
    list of Case

    Raises
    ------
    InvalidInputError
        ``n`` or ``seed`` not a non-negative integer (``n >= 1``), ``K``, ``C`` or
        ``alpha_max`` not finite and positive.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InvalidInputError("n", n, "a positive integer")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise InvalidInputError("seed", seed, "an integer >= 0")
    K = as_float("K", K, positive=True)
    C = as_float("C", C, positive=True)
    alpha_max = as_float("alpha_max", alpha_max, positive=True)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        alpha = float(rng.uniform(0.05, 1.0)) * alpha_max
        x_h = rng.normal(size=2)
        ang = rng.uniform(0, 2 * np.pi)
        kind = k % 3
        if kind == 0:
            frac = rng.uniform(0, 0.99)
        elif kind == 1:
            frac = rng.uniform(1.01, 3.0)
        else:
            frac = 1 - 10.0 ** rng.uniform(-12, -3) * rng.choice([-1, 1])
        x_a = x_h - frac * alpha * np.array([math.cos(ang), math.sin(ang)])
        if k % 97 == 5:
            x_a = x_h.copy()
        if k % 89 == 7:
            alpha = 0.0
        out.append(Case(
            tuple(x_a.tolist()), tuple(x_h.tolist()), alpha, float(rng.normal()) * alpha_max,
            tuple(rng.normal(size=2).tolist()), tuple((2 * rng.normal(size=2)).tolist()), K, C, alpha_max,
        ))
    return out


def load_cases(path: str | Path) -> list[Case]:
    """Cases from a JSON file (a list of objects with :data:`CASE_KEYS`).

    Parameters
    ----------
    path : str or pathlib.Path
        The file: a non-empty JSON list of objects with exactly the keys :data:`CASE_KEYS`
        (vectors as lists, all of one length n).

    Returns
    -------
    list of Case
        Validated, in file order.

    Raises
    ------
    CaseFileError
        The file is missing, not UTF-8 or not JSON, nested deeper than :data:`MAX_DEPTH`, holds
        an integer of more than :data:`MAX_INT_DIGITS` digits, is not a list, or an entry is
        malformed (the message names the entry and the key), e.g. vectors not of length 2.
    """
    return [Case.from_mapping(d, f"cases[{i}]") for i, d in enumerate(_read_json_list(path))]


def _read_json_list(path: str | Path) -> list[Any]:
    """The non-empty JSON list of a case file, or a :class:`CaseFileError` saying what is wrong."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CaseFileError("file", str(p), "a readable JSON file", exc.strerror or str(exc)) from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        detail = f"byte {exc.start} is {raw[exc.start:exc.start + 1]!r}: {exc.reason}"
        raise CaseFileError("file", str(p), "a UTF-8 text file", detail) from None
    depth = _max_depth(text)
    if depth > MAX_DEPTH:
        raise CaseFileError(
            "file", str(p), f"JSON nested at most {MAX_DEPTH} deep", f"nested {depth} deep"
        )
    try:
        data = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}: {exc.msg}"
        raise CaseFileError("file", str(p), "valid JSON", where) from None
    except _LongInteger as exc:
        raise CaseFileError(
            "file", str(p), f"integers of at most {MAX_INT_DIGITS} digits", f"one has {exc.digits}"
        ) from None
    except (RecursionError, ValueError) as exc:  # belt and braces: the checks above come first
        raise CaseFileError("file", str(p), "a JSON file of cases", type(exc).__name__) from None
    if not isinstance(data, list) or not data:
        raise CaseFileError("file", str(p), "a non-empty JSON list of case objects")
    return data


CONTEXT_KEYS: tuple[str, ...] = ("x_a", "x_h", "xh_dot", "alpha", "alpha_dot", "u_c")
"""The keys every context of a formulation's case file has (:func:`load_contexts`); the optional
groups a formulation needs (``u_h``, ``path_angle``, ``obstacle``, ...) are further keys."""


def load_contexts(path: str | Path, formulation: Any) -> list[tuple[str, Any]]:
    """A formulation's cases from a JSON file: a list of objects with :class:`Context` fields.

    Parameters
    ----------
    path : str or pathlib.Path
        The file: a non-empty JSON list of objects, each with :data:`CONTEXT_KEYS` and the fields
        of the optional groups the formulation needs (:attr:`~hcbf_qp.formulation.Formulation.needs`),
        vectors of the formulation's dimension ``n``; no other keys. Read with the same guards as
        :func:`load_cases` (UTF-8, :data:`MAX_DEPTH`, :data:`MAX_INT_DIGITS`).
    formulation : str, Formulation subclass or Formulation
        As :func:`hcbf_qp.formulation.make_formulation` (built with its defaults if not built).

    Returns
    -------
    list of (str, Context)
        ``("file", ctx)`` in file order, as :func:`hcbf_qp.formulation.random_contexts` gives.

    Raises
    ------
    CaseFileError
        The file is unreadable or malformed, or an entry lacks a key, has an unknown one, a wrong
        length or a non-finite value (the message names the entry and the key).
    """
    from dataclasses import fields as dc_fields

    from .formulation import Context, Formulation, make_formulation

    form = formulation if isinstance(formulation, Formulation) else make_formulation(formulation)
    known = [f.name for f in dc_fields(Context)]
    need = list(CONTEXT_KEYS) + [f for f in form.fields_needed if f not in CONTEXT_KEYS]
    vectors = {"x_a", "x_h", "xh_dot", "u_c", "u_h", "obstacle", "obstacle_velocity", "alpha_axes",
               "alpha_axes_dot"}
    out: list[tuple[str, Any]] = []
    for i, d in enumerate(_read_json_list(path)):
        where = f"cases[{i}]"
        if not isinstance(d, Mapping):
            raise CaseFileError(where, d, "an object with keys " + ", ".join(need))
        missing = [k for k in need if k not in d]
        extra = [k for k in d if k not in known]
        if missing or extra:
            detail = "; ".join(
                q for q in (
                    "missing " + ", ".join(missing) if missing else "",
                    "unknown " + ", ".join(map(str, extra)) if extra else "",
                ) if q
            )
            raise CaseFileError(where, sorted(map(str, d)), "the keys " + ", ".join(need)
                                + " (and any other Context field)", detail)
        vals: dict[str, Any] = {}
        try:
            for k, v in d.items():
                if v is None:
                    vals[k] = None
                elif k in vectors:
                    vals[k] = as_float_list(f"{where}.{k}", v, form.n)
                else:
                    vals[k] = as_float(f"{where}.{k}", v, nonnegative=k in ("alpha", "obstacle_radius"))
        except InvalidInputError as exc:
            raise CaseFileError(exc.argument, exc.value, exc.expected) from exc
        if vals["alpha"] > form.alpha_max:
            raise CaseFileError(f"{where}.alpha", vals["alpha"], f"alpha <= alpha_max = {form.alpha_max}")
        ctx = Context(**vals)
        try:
            form.check_context(ctx)
        except InvalidInputError as exc:
            raise CaseFileError(where, exc.value, exc.expected) from exc
        out.append(("file", ctx))
    return out


class _LongInteger(Exception):
    def __init__(self, digits: int) -> None:
        self.digits = digits
        super().__init__(digits)


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _LongInteger(digits)
    return int(text)


def _max_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` outside strings (vectorised; no recursion)."""
    bare = _STRING.sub("", text).encode("utf-8", "replace")
    if not bare:
        return 0
    b = np.frombuffer(bare, dtype=np.uint8)
    step = (np.isin(b, _OPEN).astype(np.int64) - np.isin(b, _CLOSE).astype(np.int64))
    return int(max(0, np.cumsum(step).max()))


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)
_OPEN = np.frombuffer(b"[{", dtype=np.uint8)
_CLOSE = np.frombuffer(b"]}", dtype=np.uint8)

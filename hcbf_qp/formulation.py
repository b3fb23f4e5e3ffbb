r"""Formulations: a region shape and a law, defined once, built into a shield, compared on equal terms.

A *formulation* is a small object that says, symbolically and once,

* which barrier rows act on the correction :math:`u_b` (the paper's construction on a region
  function :math:`s(x_a, x_h, \theta)` through :class:`~hcbf_qp.region.Region`, a zeroing
  barrier :math:`h(x, p)` through :class:`~hcbf_qp.barrier.ZeroingBarrier`, several rows);
* which input limits, hard and relaxable rows and infeasibility policy its shield has;
* how a per-step scenario :class:`Context` (vehicle, region centre and radius with their rates,
  the F-AC input, the human input, the path tangent, an obstacle, ...) maps to the shield's
  ``params`` and ``rates``;
* how far a vehicle is outside its region (:meth:`Formulation.excursion`, vectorised, m).

:meth:`Formulation.shield` compiles everything into a :class:`~hcbf_qp.shield.Shield` once; a
control loop then calls :meth:`Formulation.step` (``params`` + ``Shield.step``) every control
step. The built-in formulations live one per file in the top-level ``formulations/`` folder
(installed as :mod:`hcbf_qp.formulations`); :func:`load_formulation` also reads a user's file
(``my_shape.py``), a dotted module (``mypkg.shapes:Thing``) and installed packages (entry-point
group ``hcbf_qp.formulations``). ``docs/formulations.md`` walks through writing one.

The per-step context
--------------------
:class:`Context` carries the basic quantities of the paper's law (always present) and optional
groups a formulation may declare in :attr:`Formulation.needs`:

======================  =====================================================  ==========
group                   fields (SI units)                                      used by
======================  =====================================================  ==========
(basic)                 ``x_a, x_h, xh_dot, alpha, alpha_dot, u_c`` (m, m/s)   all
``"u_h"``               ``u_h``: the human's input (m/s), for ``"human"``      policies
``"path"``              ``path_angle`` :math:`\psi` (rad), ``path_rate``       rotated shapes
                        :math:`\dot\psi` (rad/s): the path tangent at the
                        region centre
``"obstacle"``          ``obstacle`` :math:`p_o` (m), ``obstacle_velocity``    ``obstacle``
                        :math:`\dot p_o` (m/s); ``obstacle_radius`` (m,
                        optional)
``"alpha_axes"``        ``alpha_axes`` per-axis radii (m) driven by the        ``driven``
                        operator, ``alpha_axes_dot`` (m/s)                     modes
======================  =====================================================  ==========

A missing field that a formulation needs raises :class:`~hcbf_qp.errors.InvalidInputError`
naming it: a rate is never silently taken as zero.

The contraction limit of a general shape
----------------------------------------
The paper limits how fast the (filtered) radius :math:`\beta` may shrink so that a vehicle of
top speed :math:`v_{max}` can keep up (:func:`hcbf_qp.paper.limited_beta_rate`, derived for the
circle). For a region :math:`\{s(x_a, x_h, \theta) < \alpha^2\}` whose boundary point moves at
most :math:`\kappa|\dot\alpha|` along its normal (the formulation's
:attr:`~Formulation.boundary_gain`: the largest radius ratio for an ellipse, the corner's reach
for a superellipse or a box), :func:`limited_rate` uses the conservative

.. math::

    \dot\beta = \max\Bigl(\frac{\alpha - \beta}{\epsilon},\ -\frac{\max(0, v_{max} - \|\dot x_h\|)}
    {\kappa}\Bigr),

and, for the paper's circle (``boundary_gain`` ``None``), the paper's derived rule
(:math:`-\dot\beta \le v_{max} - \hat e^\top\dot x_h`, exact for the circle), bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import itertools
import math
import pkgutil
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from . import paper
from ._validate import as_float
from .errors import (
    HcbfError,
    InvalidInputError,
    OutOfRangeError,
    ShapeError,
    UnknownNameError,
)

__all__ = [
    "CONTEXT_GROUPS",
    "ENTRY_POINT_GROUP",
    "PREFERRED_QP_BACKENDS",
    "BackendCheck",
    "Context",
    "DerivativeCheck",
    "FastZeroing",
    "Formulation",
    "FormulationCheck",
    "Renamed",
    "available_formulations",
    "box_excursion",
    "builtin_formulations",
    "check_backends",
    "check_derivatives",
    "circle_excursion",
    "crosscheck_formulation",
    "limited_rate",
    "load_formulation",
    "make_formulation",
    "option_bool",
    "option_choice",
    "option_float",
    "option_pair",
    "random_contexts",
    "superellipse_excursion",
    "superellipse_min_curvature_radius",
]

ENTRY_POINT_GROUP = "hcbf_qp.formulations"
"""Entry-point group through which installed packages provide formulations."""

CONTEXT_GROUPS: dict[str, tuple[str, ...]] = {
    "u_h": ("u_h",),
    "path": ("path_angle", "path_rate"),
    "obstacle": ("obstacle", "obstacle_velocity"),
    "alpha_axes": ("alpha_axes", "alpha_axes_dot"),
}
"""The optional context groups (:attr:`Formulation.needs`) and their fields."""

PREFERRED_QP_BACKENDS: tuple[str, ...] = ("casadi_daqp", "daqp_native", "casadi_qpoases", "osqp_native")
"""The persistent QP backends, fastest first on the shields' tiny QPs (measured: casadi_daqp 7-27 us
per step, daqp_native 28-50 us on the development machine; ``docs/formulations.md``)."""

_isfinite = math.isfinite


# ---------------------------------------------------------------------------
# the per-step context
# ---------------------------------------------------------------------------


@dataclass(slots=True)
class Context:
    r"""What a formulation may need at one control step (SI units).

    Mutable on purpose: a control loop keeps one and overwrites its fields every step.

    Attributes
    ----------
    x_a : sequence of float, shape (n,)
        Vehicle position (m).
    x_h : sequence of float, shape (n,)
        Region centre (m).
    xh_dot : sequence of float, shape (n,)
        :math:`\dot x_h` (m/s).
    alpha : float
        Region size (m), ``0 <= alpha <= alpha_max`` (the filtered :math:`\beta` in the paper's
        simulation).
    alpha_dot : float
        :math:`\dot\alpha` (m/s).
    u_c : sequence of float, shape (m,)
        F-AC input (m/s).
    u_h : sequence of float, optional
        The human's input (m/s); applied by the ``"human"`` infeasibility policy.
    t : float
        Time (s).
    path_angle, path_rate : float, optional
        Path tangent angle :math:`\psi` at the region centre (rad) and :math:`\dot\psi` (rad/s).
    obstacle, obstacle_velocity : sequence of float, optional
        Obstacle centre (m) and its velocity (m/s).
    obstacle_radius : float, optional
        Obstacle radius (m).
    alpha_axes, alpha_axes_dot : sequence of float, optional
        Per-axis radii driven by the operator (m) and their rates (m/s).
    """

    x_a: Sequence[float]
    x_h: Sequence[float]
    xh_dot: Sequence[float]
    alpha: float
    alpha_dot: float
    u_c: Sequence[float]
    u_h: Sequence[float] | None = None
    t: float = 0.0
    path_angle: float | None = None
    path_rate: float | None = None
    obstacle: Sequence[float] | None = None
    obstacle_velocity: Sequence[float] | None = None
    obstacle_radius: float | None = None
    alpha_axes: Sequence[float] | None = None
    alpha_axes_dot: Sequence[float] | None = None

    # (field, its rate) pairs moved by advanced()
    _RATES: ClassVar[tuple[tuple[str, str], ...]] = (
        ("x_h", "xh_dot"),
        ("alpha", "alpha_dot"),
        ("path_angle", "path_rate"),
        ("obstacle", "obstacle_velocity"),
        ("alpha_axes", "alpha_axes_dot"),
    )

    def advanced(self, h: float, xa_dot: Sequence[float]) -> Context:
        r"""The context ``h`` seconds later, every field moved along its rate (rates held).

        Used by the finite-difference checks: a formulation's ``rates`` must be the time
        derivatives of its ``params`` along this motion.

        Parameters
        ----------
        h : float
            Time step (s; negative for the past).
        xa_dot : sequence of float, shape (n,)
            The vehicle's velocity :math:`\dot x_a = f + g u` (m/s).

        Returns
        -------
        Context
            A new context: ``x_a + h xa_dot``, each rate-carrying field (``x_h``, ``alpha``,
            ``path_angle``, ``obstacle``, ``alpha_axes``) moved by ``h`` times its rate, ``t + h``.
        """
        kw: dict[str, Any] = {"x_a": [a + h * v for a, v in zip(self.x_a, xa_dot)], "t": self.t + h}
        for name, rate in self._RATES:
            val = getattr(self, name)
            r = getattr(self, rate)
            if val is None or r is None:
                continue
            if isinstance(val, (int, float)):
                kw[name] = float(val) + h * float(r)
            else:
                kw[name] = [v + h * d for v, d in zip(val, r)]
        return replace(self, **kw)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (lists and floats; ``None`` where a field is absent)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = None if v is None else (float(v) if isinstance(v, (int, float)) else list(v))
        return out


# ---------------------------------------------------------------------------
# a row source with renamed parameters
# ---------------------------------------------------------------------------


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
    from .barrier import ZeroingBarrier

    return ZeroingBarrier


FastZeroing = _fast_zeroing()
"""The zeroing row with the shield's float fast path: now simply
:class:`~hcbf_qp.barrier.ZeroingBarrier`, whose ``row_values`` packs plain floats straight into
the barrier's bound buffers (the name is kept for the formulations written against it)."""


# ---------------------------------------------------------------------------
# geometry helpers (vectorised)
# ---------------------------------------------------------------------------


def circle_excursion(x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
    r""":math:`\|x_a - x_h\| - \alpha` (m), vectorised over N rows of any dimension.

    Parameters
    ----------
    x_a, x_h : array_like, shape (N, n)
        Vehicle positions and centres (m).
    alpha : array_like, shape (N,)
        Radii (m).
    """
    xa = np.asarray(x_a, dtype=float)
    xh = np.asarray(x_h, dtype=float)
    return np.sqrt(np.sum((xa - xh) ** 2, axis=-1)) - np.asarray(alpha, dtype=float)


def box_excursion(e: Any, radii: Any) -> np.ndarray:
    r"""Distance outside the box :math:`|e_k| \le r_k` (m; ``<= 0`` inside: the smallest margin).

    .. math:: d = \|\max(|e| - r, 0)\|\ \text{outside},\qquad d = \max_k(|e_k| - r_k)\ \text{inside}.

    Parameters
    ----------
    e : array_like, shape (N, n)
        Offsets :math:`x_a - x_h` (m).
    radii : array_like, shape (N, n) or (n,)
        Half-widths (m); ``inf`` for an unbounded axis.
    """
    over = np.abs(np.asarray(e, dtype=float)) - np.asarray(radii, dtype=float)
    pos = np.sqrt(np.sum(np.maximum(over, 0.0) ** 2, axis=-1))
    return np.where(pos > 0.0, pos, np.max(over, axis=-1))


def _superellipse_polar(phi: np.ndarray, ax: np.ndarray, ay: np.ndarray, p: float) -> np.ndarray:
    """Radius of the unit superellipse ``|x/ax|^p + |y/ay|^p = 1`` in direction ``phi``."""
    c = np.abs(np.cos(phi)) / ax
    s = np.abs(np.sin(phi)) / ay
    if p == 2.0:
        return 1.0 / np.hypot(c, s)
    m = np.maximum(c, s)
    return 1.0 / (m * ((c / m) ** p + (s / m) ** p) ** (1.0 / p))


def superellipse_min_curvature_radius(axes: Sequence[float], p: float) -> float:
    r"""Smallest radius of curvature (m) of :math:`|x/a_x|^p + |y/a_y|^p = 1`.

    For ``p = 2`` the ellipse's :math:`\min(a)^2/\max(a)`; otherwise from the parametrisation
    :math:`x = a_x\cos^{2/p}\tau`, :math:`y = a_y\sin^{2/p}\tau` on a fine grid of the
    first quadrant (the curve is symmetric), to about 1e-6 relative.

    Parameters
    ----------
    axes : (float, float)
        Half-axes :math:`a_x, a_y` (m).
    p : float
        The norm, ``>= 2``.
    """
    ax, ay = float(axes[0]), float(axes[1])
    if p == 2.0:
        return min(ax, ay) ** 2 / max(ax, ay)
    tau = np.linspace(1e-6, math.pi / 2 - 1e-6, 200001)
    q = 2.0 / p
    c, s = np.cos(tau), np.sin(tau)
    x = ax * c**q
    y = ay * s**q
    # analytic derivatives of the parametrisation
    x1 = -ax * q * c ** (q - 1) * s
    y1 = ay * q * s ** (q - 1) * c
    x2 = ax * q * ((q - 1) * c ** (q - 2) * s * s - c**q)
    y2 = ay * q * ((q - 1) * s ** (q - 2) * c * c - s**q)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        kap = np.abs(x1 * y2 - y1 * x2) / (x1 * x1 + y1 * y1) ** 1.5
    kap = kap[np.isfinite(kap)]
    del x, y
    return float(1.0 / kap.max())


def superellipse_excursion(u: Any, v: Any, alpha: Any, axes: Any = (1.0, 1.0), p: float = 2.0) -> np.ndarray:
    r"""Distance outside the region :math:`|u/(a_x\alpha)|^p + |v/(a_y\alpha)|^p < 1` (m).

    ``u, v`` are the offsets of the vehicle from the centre in the region's own axes. Outside,
    the exact Euclidean distance to the boundary (the nearest boundary point found by a polar
    search refined twice, to about 1e-9 m); inside (``<= 0``) the lower bound
    :math:`-(\alpha - \rho)\min(a_x, a_y)` of the depth, with :math:`\rho` the scaled p-norm.
    ``p = 2`` is an ellipse; ``p = 2`` with equal axes the circle.

    Parameters
    ----------
    u, v : array_like, shape (N,)
        Offsets along and across the region's axes (m).
    alpha : array_like, shape (N,) or float
        Region size (m).
    axes : array_like, shape (2,) or (N, 2)
        Radii per unit alpha.
    p : float
        The norm, ``>= 2``.
    """
    U = np.atleast_1d(np.asarray(u, dtype=float))
    V = np.atleast_1d(np.asarray(v, dtype=float))
    al = np.broadcast_to(np.asarray(alpha, dtype=float), U.shape)
    A = np.asarray(axes, dtype=float)
    axv = np.broadcast_to(A[..., 0], U.shape)
    ayv = np.broadcast_to(A[..., 1], U.shape)
    au = np.abs(U) / axv
    av = np.abs(V) / ayv
    mx = np.maximum(au, av)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(
            mx > 0.0,
            mx * ((au / np.where(mx > 0, mx, 1.0)) ** p + (av / np.where(mx > 0, mx, 1.0)) ** p) ** (1.0 / p),
            0.0,
        )
    out = -(al - rho) * np.minimum(axv, ayv)
    idx = np.flatnonzero(rho > al)
    if idx.size:
        pu, pv = U[idx], V[idx]
        a, bx, by = al[idx], axv[idx], ayv[idx]
        if p == 2.0 and np.all(bx == by):  # circle: exact in closed form
            out[idx] = np.hypot(pu, pv) - a * bx
        else:
            center = np.arctan2(pv, pu)
            half = np.full(idx.size, math.pi)
            best = center
            for M in (721, 61, 61, 61):
                grid = np.linspace(-1.0, 1.0, M)
                phi = best[:, None] + half[:, None] * grid[None, :]
                r = a[:, None] * _superellipse_polar(phi, bx[:, None], by[:, None], p)
                d2 = (pu[:, None] - r * np.cos(phi)) ** 2 + (pv[:, None] - r * np.sin(phi)) ** 2
                k = np.argmin(d2, axis=1)
                best = phi[np.arange(idx.size), k]
                dmin = np.sqrt(d2[np.arange(idx.size), k])
                half = half * 2.0 / (M - 1)
            out[idx] = dmin
    return out


def limited_rate(
    alpha: float,
    beta: float,
    eps: float,
    x_a: Sequence[float],
    x_h: Sequence[float],
    xh_dot: Sequence[float],
    *,
    v_max: float = 2.0,
    gain: float | None = None,
    rule: str = "derived",
    allow_growth: bool = False,
) -> float:
    r"""The filtered radius rate with a shape-aware contraction limit (m/s).

    ``gain`` is the formulation's :attr:`~Formulation.boundary_gain` :math:`\kappa`. ``None``
    (the circle) is :func:`hcbf_qp.paper.limited_beta_rate` (bit for bit, either ``rule``).
    A number is the conservative rule of the module docstring:
    :math:`\dot\beta = \max((\alpha - \beta)/\epsilon, -c)`,
    :math:`c = \max(0, v_{max} - \|\dot x_h\|)/\kappa` (with ``allow_growth`` the clip at 0 is
    dropped, so a centre that outruns the vehicle makes the region grow); ``rule`` does not
    apply (the as-printed rule is the circle's).

    Parameters
    ----------
    alpha : float
        Commanded size (m).
    beta : float
        Filtered size (m).
    eps : float
        Filter time constant (s).
    x_a, x_h, xh_dot : sequence of float
        Vehicle, centre (m) and centre velocity (m/s).
    v_max : float
        The speed the vehicle can reach in every direction (m/s).
    gain : float or None
        :math:`\kappa` (``None``: the circle).
    rule : {"derived", "as_printed"}
        The circle's rule (:func:`hcbf_qp.paper.contraction_limit`).
    allow_growth : bool
        Let a negative limit grow the region.
    """
    if gain is None:
        return paper.limited_beta_rate(
            alpha, beta, eps, x_a, x_h, xh_dot, v_max=v_max, rule=rule, allow_growth=allow_growth  # type: ignore[arg-type]
        )
    raw = (alpha - beta) / eps
    sp = 0.0
    for v in xh_dot:
        sp += v * v
    c = (v_max - math.sqrt(sp)) / gain
    if not allow_growth and c < 0.0:
        c = 0.0
    return max(raw, -c)


# ---------------------------------------------------------------------------
# the base class
# ---------------------------------------------------------------------------


def _first_paragraph(doc: str | None) -> str:
    if not doc:
        return ""
    text = inspect.cleandoc(doc)
    return " ".join(text.split("\n\n", 1)[0].split())


_CONTEXT_FIELDS: frozenset[str] = frozenset(
    f.name for f in dataclasses.fields(Context) if f.name not in ("x_a", "x_h", "alpha")
)
"""The names a vectorised method's ``**fields`` may take (the optional context fields)."""


def _checks_fields(fn: Any) -> Any:
    """Decorate a vectorised method taking ``**fields``: unknown field names raise."""
    import functools

    @functools.wraps(fn)
    def wrapper(self: Any, *args: Any, **fields: Any) -> Any:
        for k in fields:
            if k not in _CONTEXT_FIELDS:
                raise UnknownNameError(
                    "fields", k, "a context field: " + ", ".join(sorted(_CONTEXT_FIELDS))
                )
        return fn(self, *args, **fields)

    wrapper._fields_checked = True  # type: ignore[attr-defined]
    return wrapper


class Formulation:
    r"""Base class of a formulation: a region shape and a law, built once into a shield.

    Subclasses set :attr:`name`, :attr:`n` and :attr:`defaults` and implement
    :meth:`barriers` and :meth:`params`; most also override :meth:`excursion` and, where their
    shield is not one unconstrained row, :meth:`shield_options`.

    Parameters
    ----------
    K : float
        Gain of Definition 1 (1/s), ``> 0``; default 2 (the simulator's).
    C : float
        Gain of Definition 1 (m^2/s), ``> 0``; default 1.
    alpha_max : float
        Largest region size (m), ``> 0``; default 1.
    **options
        The formulation's own options (:attr:`defaults` lists them with their defaults); an
        unknown name raises :class:`~hcbf_qp.errors.UnknownNameError`.

    Attributes
    ----------
    options : dict
        The validated options.
    dynamics : ControlAffine
        The vehicle, :func:`~hcbf_qp.dynamics.single_integrator` ``(n)`` unless a subclass
        overrides :meth:`make_dynamics`.

    Examples
    --------
    >>> from hcbf_qp.formulation import Context, make_formulation
    >>> form = make_formulation("ellipse", axes=(1.5, 0.5), rotate=False)
    >>> shield = form.shield()                      # compiled once; closed form for one row
    >>> ctx = Context(x_a=[0.0, 0.0], x_h=[0.4, 0.3], xh_dot=[0.0, 0.0], alpha=0.5,
    ...               alpha_dot=0.0, u_c=[-1.0, 0.0])
    >>> sol = form.step(shield, ctx)                # once per control step
    >>> sol.status.name, sol.backend
    ('OPTIMAL', 'closed_form')
    """

    name: ClassVar[str] = ""
    """Registry name (the file name of a built-in)."""
    n: ClassVar[int] = 2
    """State (position) dimension of the vehicle."""
    defaults: ClassVar[Mapping[str, Any]] = {}
    """The formulation's own options and their default values."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Wrap a subclass's ``excursion``, ``feature_size`` and ``inside`` field checks.

        Their ``**fields`` then reject a name that is not a context field (a misspelling
        never passes).
        """
        super().__init_subclass__(**kwargs)
        for meth in ("excursion", "feature_size", "inside"):
            fn = cls.__dict__.get(meth)
            if fn is not None and not getattr(fn, "_fields_checked", False):
                setattr(cls, meth, _checks_fields(fn))

    def __init__(self, *, K: Any = 2.0, C: Any = 1.0, alpha_max: Any = 1.0, **options: Any) -> None:
        self.K = as_float("K", K, positive=True)
        self.C = as_float("C", C, positive=True)
        self.alpha_max = as_float("alpha_max", alpha_max, positive=True)
        known = dict(self.defaults)
        for k in options:
            if k not in known:
                raise UnknownNameError(
                    "options",
                    k,
                    f"an option of formulation {self.name!r}: "
                    + (", ".join(["K", "C", "alpha_max", *known]) or "(none)"),
                )
        merged = {**known, **options}
        self.options: dict[str, Any] = dict(self.validate(merged))
        self.dynamics = self.make_dynamics()
        self._sources: tuple[Any, ...] | None = None

    # -- to implement / override ---------------------------------------------

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """Check and normalise the options (typed errors); return them. Default: as given.

        Parameters
        ----------
        options : dict
            The defaults updated with the caller's options.
        """
        return options

    def make_dynamics(self) -> Any:
        """The vehicle's control-affine dynamics (default the single integrator of dimension n)."""
        from .dynamics import single_integrator

        return single_integrator(self.n)

    def barriers(self) -> Sequence[Any]:
        """The row sources (built once, by :attr:`sources`): regions' laws, zeroing barriers, ..."""
        raise NotImplementedError(f"{type(self).__name__} must define barriers()")

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """The shield's ``(params, rates)`` for one step's context.

        Parameters
        ----------
        ctx : Context
            The step's context.
        """
        raise NotImplementedError(f"{type(self).__name__} must define params(ctx)")

    def shield_options(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~hcbf_qp.shield.Shield` besides the sources and backend.

        ``input_limits``, ``hard``, ``soft``, ``infeasible``, ``relax_weight``, ... Default none:
        the paper's min-norm shield, ``infeasible="raise"``.
        """
        return {}

    @property
    def needs(self) -> tuple[str, ...]:
        """The optional :data:`CONTEXT_GROUPS` this formulation (with its options) needs."""
        return ()

    @property
    def row_count(self) -> int:
        """Number of constraint rows (known without compiling; default 1)."""
        return 1

    @property
    def boundary_gain(self) -> float | None:
        r"""Largest normal speed of the boundary per unit :math:`\dot\alpha` (see the module docstring).

        ``None`` for the paper's circle, whose derived contraction limit is exact; a number
        :math:`\kappa` selects the conservative limit of :func:`limited_rate`. Default 1 (a
        region scaled by alpha whose farthest boundary point is alpha away): override it for
        shapes that reach farther.
        """
        return 1.0

    def guaranteed_speed(self, v_max: float) -> float:
        """The speed (m/s) the vehicle can reach in every direction (default ``v_max``).

        Parameters
        ----------
        v_max : float
            The vehicle's top speed (m/s) without this formulation's own limits.
        """
        return v_max

    def excursion(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> np.ndarray:
        r"""How far outside the region (m, ``<= 0`` inside), vectorised over N states.

        Default: from the first region row's own function :math:`s` (compiled on first use,
        never inside a control loop), the distance along the level set's normal

        .. math::

            d = \bigl(\sqrt{s} - \alpha\bigr)\,\frac{2\sqrt{s}}{\|\partial s/\partial x_a\|},

        exact for the circle (:math:`\|x_a - x_h\| - \alpha`) and along an ellipse's axes, a
        first-order estimate with the right sign for any other shape (a region function
        homogeneous of degree 2 in :math:`x_a - x_h`, as every scaled shape is, gives the ray's
        length to the boundary). A shape with a cheaper or exact distance overrides it (the
        built-in ellipse, superellipse and box do). Without a region row: the circle's formula.

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, n)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        **fields
            The needed context fields (:attr:`fields_needed`) as arrays, e.g. ``path_angle``
            (N,), ``alpha_axes`` (N, n).
        """
        return self._generic_excursion(x_a, x_h, alpha, fields)

    def _generic_excursion(self, x_a: Any, x_h: Any, alpha: Any, fields: dict[str, Any]) -> np.ndarray:
        from .region import RegionLaw

        src = next((s for s in self.sources if isinstance(_unrename(s), RegionLaw)), None)
        XA = np.atleast_2d(np.asarray(x_a, dtype=float))
        XH = np.atleast_2d(np.asarray(x_h, dtype=float))
        al = np.broadcast_to(np.asarray(alpha, dtype=float), (XA.shape[0],))
        if src is None:
            return circle_excursion(XA, XH, al)
        reg = _unrename(src).region
        N = XA.shape[0]
        cols = [XA.T, XH.T]
        if reg.theta:
            vals: dict[str, list[Any]] = {k: [] for k in reg.theta}
            zero = [0.0] * self.n
            for k in range(N):
                ctx = Context(x_a=XA[k].tolist(), x_h=XH[k].tolist(), xh_dot=zero, alpha=float(al[k]),
                              alpha_dot=0.0, u_c=[0.0] * self.dynamics.m)
                for f, arr in fields.items():
                    v = arr[k]
                    setattr(ctx, f, float(v) if np.ndim(v) == 0 else np.asarray(v, dtype=float).tolist())
                p, _ = self.params(ctx)
                own = src._back(p) if isinstance(src, Renamed) else p
                for name in reg.theta:
                    vals[name].append(np.atleast_1d(np.asarray(own[name], dtype=float)))
            cols += [np.array(vals[name]).T for name in reg.theta]
        maps = self.__dict__.setdefault("_s_grad_maps", {})
        fn = self.__dict__.get("_s_grad")
        if fn is None:
            import casadi as ca

            sy = reg.symbols
            ins = [sy["x_a"], sy["x_h"], *(sy[k] for k in reg.theta)]
            g = ca.jacobian(reg.s_expr, sy["x_a"])
            fn = ca.Function(f"{reg.name}_s_grad", ins, [reg.s_expr, ca.sqrt(ca.sumsqr(g))])
            self.__dict__["_s_grad"] = fn
        fm = maps.get(N)
        if fm is None:
            if len(maps) > 8:
                maps.clear()
            fm = maps[N] = fn.map(N)
        out = fm(*cols)
        sv = np.asarray(out[0], dtype=float).ravel()
        gv = np.asarray(out[1], dtype=float).ravel()
        rt = np.sqrt(np.maximum(sv, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(gv > 0.0, (rt - al) * 2.0 * rt / np.where(gv > 0.0, gv, 1.0), -al)
        return d

    def feature_size(self, alpha: Any, **fields: Any) -> np.ndarray:
        """The region's smallest length scale (m), vectorised: default ``alpha`` (the circle's radius).

        The smallest radius of curvature of the boundary (or a box's smallest half-width). Below
        one control step of travel no sampled-data controller keeps a vehicle inside, and the
        comparison's second ``deepest`` figure counts only states where it is at least 1 cm
        (for the circle: the paper notes' ``beta >= 1 cm``).

        Parameters
        ----------
        alpha : array_like, shape (N,)
            Region sizes (m).
        **fields
            The needed context fields as arrays (see :meth:`excursion`).
        """
        return np.asarray(alpha, dtype=float)

    def inside(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> np.ndarray:
        """Whether each state is inside the region (vectorised; default ``excursion <= 0``).

        Override it when :meth:`excursion` is expensive outside (a numerical distance): the
        cross-check's sampling bisects on it.

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, n)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        **fields
            The needed context fields as arrays (see :meth:`excursion`).
        """
        return np.asarray(self.excursion(x_a, x_h, alpha, **fields)) <= 0.0

    # -- provided --------------------------------------------------------------

    @property
    def description(self) -> str:
        """The first paragraph of the class docstring."""
        return _first_paragraph(type(self).__doc__)

    @property
    def fields_needed(self) -> tuple[str, ...]:
        """The optional context fields of :attr:`needs`."""
        return tuple(f for g in self.needs for f in CONTEXT_GROUPS[g])

    @property
    def sources(self) -> tuple[Any, ...]:
        """The row sources of :meth:`barriers`, compiled on first use and cached."""
        if self._sources is None:
            srcs = tuple(self.barriers())
            if not srcs:
                raise InvalidInputError("barriers", srcs, "at least one row source")
            self._sources = srcs
        return self._sources

    def region_law(self, region: Any, *, alpha_max: float | None = None, **law: Any) -> Any:
        """The paper's law (eqs. 8-10) on ``region`` with this formulation's ``K, C, alpha_max``.

        Parameters
        ----------
        region : Region
            The region function (:class:`hcbf_qp.region.Region`).
        alpha_max : float, optional
            Overrides the formulation's (for a row whose size is a multiple of alpha).
        **law
            The switches of :class:`~hcbf_qp.region.RegionLaw` (``activation``, ``sign_of_zero``,
            ``use_J``); a misspelled one is rejected by it.
        """
        am = self.alpha_max if alpha_max is None else alpha_max
        return region.law(K=self.K, C=self.C, alpha_max=am, **law)

    def supports(self, backend: str) -> bool:
        """Whether ``backend`` can solve this formulation's shield (``closed_form``: one row, no limits).

        Parameters
        ----------
        backend : str
            A backend name.
        """
        if backend == "closed_form":
            o = self.shield_options()
            return self.row_count == 1 and o.get("input_limits") is None and not o.get("soft")
        return True

    def backends(self) -> tuple[str, ...]:
        """The installed backends that support this formulation, in preference order."""
        from . import solvers

        return tuple(b for b in solvers.available_backends() if self.supports(b))

    def default_backend(self) -> str:
        """``closed_form`` where it applies, else the fastest installed QP backend.

        Fastest as measured for these tiny QPs (``docs/solvers.md``, ``docs/formulations.md``):
        :data:`PREFERRED_QP_BACKENDS` in that order, then the registry's order.
        """
        names = self.backends()
        if "closed_form" in names:
            return "closed_form"
        for b in PREFERRED_QP_BACKENDS:
            if b in names:
                return b
        return names[0]

    def shield(self, backend: str = "auto", **overrides: Any) -> Any:
        """Build the :class:`~hcbf_qp.shield.Shield` (compiles the barriers on first use).

        Parameters
        ----------
        backend : str
            ``"auto"`` (:meth:`default_backend`) or a backend this formulation supports.
        **overrides
            Shield keyword arguments replacing :meth:`shield_options` (e.g. ``infeasible``);
            checked by :class:`~hcbf_qp.shield.Shield`, which rejects unknown ones.

        Raises
        ------
        UnknownNameError
            A backend that is not installed or does not support this formulation (the message
            lists those that do).
        """
        from .shield import Shield

        if not isinstance(backend, str):
            raise ShapeError("backend", backend, "a backend name (str)")
        names = self.backends()
        if backend == "auto":
            backend = self.default_backend()
        elif backend not in names:
            raise UnknownNameError(
                "backend",
                backend,
                "one of 'auto', "
                + ", ".join(repr(b) for b in names)
                + f" for formulation {self.name!r}"
                + ("" if self.supports("closed_form") else " (its shield is not one unconstrained row)"),
            )
        opts = {**self.shield_options(), **overrides}
        # the sources share x_h, alpha, ... by design (issue 16 refuses unshared collisions)
        return Shield(list(self.sources), backend=backend, name=self.name, shared="all", **opts)

    def check_context(self, ctx: Context) -> None:
        """Raise :class:`~hcbf_qp.errors.InvalidInputError` if a needed context field is missing.

        Parameters
        ----------
        ctx : Context
            The step's context.
        """
        missing = [f for f in self.fields_needed if getattr(ctx, f) is None]
        if missing:
            raise InvalidInputError(
                "ctx",
                ", ".join(missing),
                f"the context fields formulation {self.name!r} needs: " + ", ".join(self.fields_needed),
                "missing " + ", ".join(missing),
            )

    def step(self, shield: Any, ctx: Context) -> Any:
        """One control step: ``shield.step`` with this context's ``params`` and ``rates``.

        Parameters
        ----------
        shield : Shield
            This formulation's shield (:meth:`shield`).
        ctx : Context
            The step's context.

        Returns
        -------
        Solution

        Raises
        ------
        InvalidInputError
            A field the formulation needs is missing (:meth:`check_context`).
        InfeasibleError, SolverError
            As the shield's policies say.
        """
        for f in self.fields_needed:
            if getattr(ctx, f) is None:
                self.check_context(ctx)
        p, r = self.params(ctx)
        return shield.step(ctx.x_a, ctx.u_c, p, r, u_h=ctx.u_h)

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return (
            f"{type(self).__name__}(K={self.K!r}, C={self.C!r}, alpha_max={self.alpha_max!r}"
            + (f", {opts}" if opts else "")
            + ")"
        )


# -- option helpers for formulation files --------------------------------------


def option_pair(
    name: str, value: Any, *, positive: bool = True, allow_inf: bool = False
) -> tuple[float, ...]:
    """A validated pair of floats (e.g. per-axis ratios); ``None`` or ``inf`` entries where allowed.

    Parameters
    ----------
    name : str
        The option's name (for the message).
    value : sequence
        Two numbers.
    positive : bool
        Require each > 0.
    allow_inf : bool
        Accept ``None`` or ``inf`` (returned as ``inf``).
    """
    try:
        items = list(value)
    except TypeError as exc:
        raise ShapeError(name, value, "a pair of numbers") from exc
    if len(items) != 2:
        raise ShapeError(name, value, "a pair of numbers", f"got length {len(items)}")
    out = []
    for v in items:
        if allow_inf and (v is None or (isinstance(v, float) and v == math.inf)):
            out.append(math.inf)
            continue
        out.append(as_float(name, v, positive=positive))
    return tuple(out)


def option_bool(name: str, value: Any) -> bool:
    """A validated bool.

    Parameters
    ----------
    name : str
        The option's name.
    value : bool
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ShapeError(name, value, "a bool")
    return bool(value)


def option_float(name: str, value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    """A validated finite float.

    Parameters
    ----------
    name : str
        The option's name.
    value : float
    positive, nonnegative : bool
        Require > 0 or >= 0.
    """
    return as_float(name, value, positive=positive, nonnegative=nonnegative)


def option_choice(name: str, value: Any, choices: Sequence[Any]) -> Any:
    """``value`` if it is one of ``choices``, else :class:`~hcbf_qp.errors.UnknownNameError` listing them.

    Parameters
    ----------
    name : str
        The option's name.
    value : Any
    choices : sequence
    """
    if value in choices:
        return value
    raise UnknownNameError(name, value, "one of " + ", ".join(repr(c) for c in choices))


# ---------------------------------------------------------------------------
# the loader
# ---------------------------------------------------------------------------


def builtin_formulations() -> tuple[str, ...]:
    """Names of the built-in formulations (the files of ``formulations/``), sorted."""
    from . import formulations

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


# ---------------------------------------------------------------------------
# the cross-check of a formulation: random contexts, derivatives, backends
# ---------------------------------------------------------------------------


def _boundary_distance(form: Formulation, ctx: Context, d: np.ndarray) -> float:
    """Distance from ``x_h`` along the unit direction ``d`` to the region's boundary.

    Vectorised bracketing: 513 points per round, five rounds (to about 1e-13 of the bracket).
    """
    xh = np.asarray(ctx.x_h, dtype=float)
    extra = _fields_as_arrays(form, [ctx])
    M = 513

    def inside(ts: np.ndarray) -> np.ndarray:
        rep = {k: np.repeat(v, len(ts), axis=0) for k, v in extra.items()}
        pts = xh[None, :] + ts[:, None] * d[None, :]
        return np.asarray(
            form.inside(pts, np.repeat(xh[None, :], len(ts), axis=0), np.full(len(ts), ctx.alpha), **rep)
        )

    hi = max(ctx.alpha, 1e-6)
    while bool(inside(np.array([hi]))[0]):
        hi *= 2.0
        if hi > 1e6:  # pragma: no cover - an unbounded region along d
            return math.inf
    lo = 0.0
    for _ in range(5):
        ts = np.linspace(lo, hi, M)
        ins = inside(ts)
        out = np.flatnonzero(~ins)
        k = int(out[0]) if out.size else M - 1
        if k == 0:
            return float(lo)
        lo, hi = float(ts[k - 1]), float(ts[k])
    return 0.5 * (lo + hi)


def _fields_as_arrays(form: Formulation, ctxs: Sequence[Context]) -> dict[str, np.ndarray]:
    return {f: np.array([getattr(c, f) for c in ctxs], dtype=float) for f in form.fields_needed}


def random_contexts(form: Formulation, count: int, seed: int = 0) -> list[tuple[str, Context]]:
    """``count`` seeded random contexts: a third inside, a third outside, a third near the boundary.

    Parameters
    ----------
    form : Formulation
    count : int
        Number of contexts.
    seed : int

    Returns
    -------
    list of (str, Context)
        ``(where, ctx)`` with ``where`` in ``"inside"``, ``"outside"``, ``"boundary"`` (a relative
        distance ``10**U(-9, -3)`` inside or outside); every field the formulation needs filled.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise OutOfRangeError("count", count, "an integer >= 1")
    rng = np.random.default_rng(seed)
    n = form.n
    am = form.alpha_max
    out: list[tuple[str, Context]] = []
    for k in range(count):
        where = ("inside", "outside", "boundary")[k % 3]
        x_h = rng.normal(size=n)
        alpha = float(rng.uniform(0.1, 1.0)) * am
        ctx = Context(
            x_a=x_h.tolist(),
            x_h=x_h.tolist(),
            xh_dot=rng.normal(size=n).tolist(),
            alpha=alpha,
            alpha_dot=float(rng.normal()) * am,
            u_c=(1.5 * rng.normal(size=n)).tolist(),
            u_h=rng.normal(size=n).tolist(),
            t=float(rng.uniform(0, 10)),
        )
        if "path" in form.needs:
            ctx.path_angle = float(rng.uniform(-math.pi, math.pi))
            ctx.path_rate = float(rng.normal(0.0, 0.5))
        if "alpha_axes" in form.needs:
            ax = rng.uniform(0.1, 1.0, size=n) * am
            ctx.alpha_axes = ax.tolist()
            ctx.alpha_axes_dot = rng.normal(size=n).tolist()
            ctx.alpha = float(ax.max())
        d = rng.normal(size=n)
        d /= np.linalg.norm(d)
        rb = _boundary_distance(form, ctx, d)
        if where == "inside":
            frac = float(rng.uniform(0.0, 0.95))
        elif where == "outside":
            frac = float(rng.uniform(1.05, 2.5))
        else:
            frac = 1.0 + float(10.0 ** rng.uniform(-9, -3)) * float(rng.choice([-1.0, 1.0]))
        x_a = x_h + min(frac * rb, 5.0 * am + 5.0) * d
        ctx.x_a = x_a.tolist()
        if "obstacle" in form.needs:
            od = rng.normal(size=n)
            od /= np.linalg.norm(od)
            ctx.obstacle = (x_a + float(rng.uniform(0.9, 3.0)) * od).tolist()
            ctx.obstacle_velocity = rng.normal(size=n).tolist()
            ctx.obstacle_radius = 0.5
        out.append((where, ctx))
    return out


def _source_values(
    form: Formulation, src: Any, p: Mapping[str, Any], r: Mapping[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The values and rates of one row source from ``form.params(ctx)``, or the shield's message.

    A name the source needs and ``params(ctx)`` did not return raises the same
    :class:`~hcbf_qp.errors.InvalidInputError` as :meth:`Shield.step` would (never a raw
    ``KeyError``).
    """
    from .barrier import _missing

    rate_names = tuple(getattr(src, "rate_names", None) or src.parameters)
    if not isinstance(p, Mapping) or not isinstance(r, Mapping):
        raise InvalidInputError(
            "params(ctx)", (p, r), f"formulation {form.name!r} to return (params, rates) as two mappings"
        )
    _missing("params", p, src.parameters,
             f"a value for every parameter of {src.name!r} from formulation {form.name!r}'s params(ctx): "
             + ", ".join(src.parameters))
    _missing("rates", r, rate_names,
             f"a rate for every time-varying parameter of {src.name!r} from formulation "
             f"{form.name!r}'s params(ctx): " + ", ".join(rate_names),
             " (declare it constant if it does not vary)")
    return {k: p[k] for k in src.parameters}, {k: r[k] for k in rate_names}


def _barrier_value(source: Any, x: list[float], params: Mapping[str, Any]) -> float:
    """The barrier value (B or h) of one row source at ``x`` for ``params`` (its own names)."""
    from .barrier import GrowthBarrier, ZeroingBarrier
    from .region import RegionLaw

    if isinstance(source, Renamed):
        return _barrier_value(source.source, x, source._back(params))
    if isinstance(source, RegionLaw):
        reg = source.region
        theta = {k: params[k] for k in reg.theta}
        return reg.barrier(x, params["x_h"], params["alpha"], theta).B
    if isinstance(source, (ZeroingBarrier, GrowthBarrier)):
        return source.barrier.value(x, {k: params[k] for k in source.parameters})
    raise InvalidInputError("source", source, "a RegionLaw, ZeroingBarrier, GrowthBarrier or Renamed of one")


def _unrename(source: Any) -> Any:
    return source.source if isinstance(source, Renamed) else source


def _inner(source: Any) -> Any:
    return source.source if isinstance(source, Renamed) else source


def _predicted_rate(source: Any, row: Any, u_b: np.ndarray, params: Mapping[str, Any]) -> float | None:
    r"""The barrier's rate implied by its row for the correction ``u_b``; None where not defined.

    RegionLaw (scaled row):
    :math:`\dot B = \mathrm{sign}(l)(\alpha/\alpha_{max})(KB + C) + D(a u_b - b - j[\cdot])`;
    zeroing: :math:`\dot h = b - \gamma h - a u_b`; growth: :math:`\dot B = Q - b + a u_b`.
    """
    from .barrier import GrowthBarrier, ZeroingBarrier
    from .region import RegionLaw

    src = _inner(source)
    au = float(np.dot(row.a, u_b))
    info = row.info
    if isinstance(src, RegionLaw):
        if info["q"] == math.inf or info["l"] == 0.0:
            return None
        alpha = float(params["alpha"])
        sg = 1.0 if info["l"] > 0 else -1.0
        jact = info["j"] if info["active"] else 0.0
        return sg * (alpha / src.alpha_max) * (src.K * info["B"] + src.C) + info["scale"] * (
            au - row.b - jact
        )
    if isinstance(src, ZeroingBarrier):
        return row.b - info["kappa"] - au  # kappa(h): gamma h for a linear class-K (issue 16)
    if isinstance(src, GrowthBarrier):
        return info["Q"] - row.b + au
    return None


@dataclass
class DerivativeCheck:
    """Finite-difference check of one quantity: the largest relative error over the cases.

    Attributes
    ----------
    quantity : str
        ``"<row>: <derivative>"``.
    cases : int
        Cases checked.
    max_rel_error : float
        The largest relative error.
    tolerance : float
    """

    quantity: str
    cases: int
    max_rel_error: float
    tolerance: float

    @property
    def ok(self) -> bool:
        """Within tolerance (and at least one case checked)."""
        return self.cases > 0 and self.max_rel_error <= self.tolerance


@dataclass
class BackendCheck:
    r"""One backend against the exact QP answer (or the reference backend where relaxed).

    Attributes
    ----------
    backend : str
    tolerance : float
        The backend's stated tolerance.
    cases : int
        Cases compared.
    max_rel_error : float
        Largest :math:`\|u_b - u_b^*\|_\infty / \max(1, \|u_b^*\|_\infty)`.
    statuses : dict of str to int
        Steps per status.
    failures : list of str
        What went wrong, case by case.
    """

    backend: str
    tolerance: float
    cases: int
    max_rel_error: float
    statuses: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No failure and within 100 times the stated tolerance (the shield's own check is 10x)."""
        return not self.failures and self.max_rel_error <= 100.0 * self.tolerance


@dataclass
class FormulationCheck:
    """Outcome of :func:`crosscheck_formulation`.

    Attributes
    ----------
    formulation : str
    derivatives : list of DerivativeCheck
    backends : list of BackendCheck
    """

    formulation: str
    derivatives: list[DerivativeCheck]
    backends: list[BackendCheck]

    @property
    def ok(self) -> bool:
        """Every derivative and backend check passed."""
        return all(d.ok for d in self.derivatives) and all(b.ok for b in self.backends)

    def table(self) -> str:
        """Plain-text report."""
        lines = [
            f"cross-check of formulation {self.formulation!r}",
            "",
            "finite differences (central, relative error):",
        ]
        for d in self.derivatives:
            lines.append(
                f"  {d.quantity:<34} {d.cases:5d} cases  max {d.max_rel_error:9.2e}  tol {d.tolerance:7.1e}  "
                + ("ok" if d.ok else "FAILED")
            )
        lines += ["", "backends (relative error of u_b against the exact QP answer):"]
        for b in self.backends:
            st = ", ".join(f"{k} {v}" for k, v in sorted(b.statuses.items()))
            lines.append(
                f"  {b.backend:<16} {b.cases:5d} cases  max {b.max_rel_error:9.2e}  tol {b.tolerance:7.1e}  "
                f"[{st}]  " + ("ok" if b.ok else "FAILED")
            )
            for msg in b.failures[:3]:
                lines.append(f"      {msg}")
        lines += ["", "verdict: " + ("ok" if self.ok else "FAILED")]
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "formulation": self.formulation,
            "ok": self.ok,
            "derivatives": [dict(vars(d), ok=d.ok) for d in self.derivatives],
            "backends": [dict(vars(b), ok=b.ok) for b in self.backends],
        }


def check_derivatives(
    form: Formulation, contexts: Iterable[tuple[str, Context]], *, h: float = 1e-6, tolerance: float = 1e-5
) -> list[DerivativeCheck]:
    r"""Central finite differences of every derivative a formulation's rows use.

    Per row source and case:

    * ``<row>: dB/dx, dB/dp`` -- the compiled gradients (:meth:`hcbf_qp.region.Region.barrier`
      for the paper's construction: :math:`\partial B/\partial x_a`, :math:`\partial B/\partial x_h`,
      :math:`\partial B/\partial\alpha`, :math:`\partial B/\partial\theta`;
      :meth:`~hcbf_qp.barrier.SymbolicBarrier.evaluate` for zeroing rows) against differences of
      the barrier value;
    * ``<row>: B' along the motion`` -- the rate the row implies for a random correction
      :math:`u_b` (:func:`_predicted_rate`) against the difference of the barrier along
      :meth:`Context.advanced` with :math:`\dot x_a = f + g(u_c + u_b)` and the formulation's
      own ``params``: this checks the context-to-rates mapping too.

    Cases within 5 % of the boundary (:math:`|l| < 0.05\alpha^2`: B jumps at the boundary and
    varies like :math:`1/l^2` inside it) and at :math:`x_a = x_h` are skipped for the differences.

    Parameters
    ----------
    form : Formulation
    contexts : iterable of (str, Context)
        From :func:`random_contexts`.
    h : float
        Difference step (relative to ``max(1, |value|)``; s for the motion).
    tolerance : float
        The largest relative error accepted.

    Returns
    -------
    list of DerivativeCheck
        One per row and quantity, in the rows' order.
    """
    from .barrier import GrowthBarrier, ZeroingBarrier
    from .region import RegionLaw

    srcs = form.sources
    errs: dict[str, list[float]] = {}
    rng = np.random.default_rng(12345)

    def rel(a: float, b: float, scale: float) -> float:
        # relative to the larger value, floored at 1e-3 of the case's gradient scale (components
        # that vanish, e.g. d|u|^p/du at u = 0, are compared with the gradient's size)
        return abs(a - b) / max(abs(a), abs(b), scale, 1e-300)

    for _, ctx in contexts:
        p, r = form.params(ctx)
        x = [float(v) for v in ctx.x_a]
        for src in srcs:
            inner = _inner(src)
            ps, rs = _source_values(form, src, p, r)
            own_p = src._back(ps) if isinstance(src, Renamed) else ps
            if isinstance(inner, RegionLaw):
                reg = inner.region
                theta = {k: own_p[k] for k in reg.theta}
                bv = reg.barrier(x, own_p["x_h"], own_p["alpha"], theta)
                if abs(bv.l) < 0.05 * float(own_p["alpha"]) ** 2 + 1e-4 or bv.s < 1e-8:
                    continue  # B jumps at the boundary and varies like 1/l^2 next to it
                scale = 1e-3 * (float(np.abs(bv.dB_dx_a).max()) + abs(bv.B))

                def B(
                    xa: Any = None,
                    xh: Any = None,
                    al: Any = None,
                    th: Any = None,
                    _reg: Any = reg,
                    _p: Any = own_p,
                    _x: Any = x,
                    _t: Any = theta,
                ) -> float:
                    return _reg.barrier(
                        _x if xa is None else xa,
                        _p["x_h"] if xh is None else xh,
                        _p["alpha"] if al is None else al,
                        _t if th is None else th,
                    ).B

                q = f"{src.name}: dB/dx_a"
                for k in range(len(x)):
                    hk = h * max(1.0, abs(x[k]))
                    xp = list(x)
                    xm = list(x)
                    xp[k] += hk
                    xm[k] -= hk
                    errs.setdefault(q, []).append(rel((B(xa=xp) - B(xa=xm)) / (2 * hk), bv.dB_dx_a[k], scale))
                xh0 = [float(v) for v in own_p["x_h"]]
                q = f"{src.name}: dB/dx_h"
                for k in range(len(xh0)):
                    hk = h * max(1.0, abs(xh0[k]))
                    hp = list(xh0)
                    hm = list(xh0)
                    hp[k] += hk
                    hm[k] -= hk
                    errs.setdefault(q, []).append(rel((B(xh=hp) - B(xh=hm)) / (2 * hk), bv.dB_dx_h[k], scale))
                al = float(own_p["alpha"])
                if al > 2 * h:
                    fd = (B(al=al + h) - B(al=al - h)) / (2 * h)
                    errs.setdefault(f"{src.name}: dB/dalpha", []).append(rel(fd, bv.dB_dalpha, scale))
                for name, dim in reg.theta.items():
                    val = np.atleast_1d(np.asarray(theta[name], dtype=float))
                    for k in range(dim):
                        hk = h * max(1.0, abs(val[k]))
                        tp = dict(theta)
                        tm = dict(theta)
                        vp = val.copy()
                        vm = val.copy()
                        vp[k] += hk
                        vm[k] -= hk
                        tp[name] = vp.tolist() if dim > 1 else float(vp[0])
                        tm[name] = vm.tolist() if dim > 1 else float(vm[0])
                        fd = (B(th=tp) - B(th=tm)) / (2 * hk)
                        errs.setdefault(f"{src.name}: dB/d{name}", []).append(
                            rel(fd, bv.dB_dtheta[name][k], scale)
                        )
            elif isinstance(inner, (ZeroingBarrier, GrowthBarrier)):
                bar = inner.barrier
                own_r = src._back(rs) if isinstance(src, Renamed) else rs
                ev = bar.evaluate(x, own_p, {k: own_r[k] for k in bar.varying})
                scale = 1e-3 * (float(np.abs(ev.dB_dx).max()) + abs(ev.B))
                q = f"{src.name}: dh/dx"
                for k in range(len(x)):
                    hk = h * max(1.0, abs(x[k]))
                    xp = list(x)
                    xm = list(x)
                    xp[k] += hk
                    xm[k] -= hk
                    fd = (bar.value(xp, own_p) - bar.value(xm, own_p)) / (2 * hk)
                    errs.setdefault(q, []).append(rel(fd, ev.dB_dx[k], scale))
                for name, dim in bar.parameters.items():
                    val = np.atleast_1d(np.asarray(own_p[name], dtype=float))
                    for k in range(dim):
                        hk = h * max(1.0, abs(val[k]))
                        vp = val.copy()
                        vm = val.copy()
                        vp[k] += hk
                        vm[k] -= hk
                        pp = dict(own_p)
                        pm = dict(own_p)
                        pp[name] = vp.tolist() if dim > 1 else float(vp[0])
                        pm[name] = vm.tolist() if dim > 1 else float(vm[0])
                        fd = (bar.value(x, pp) - bar.value(x, pm)) / (2 * hk)
                        errs.setdefault(f"{src.name}: dh/d{name}", []).append(
                            rel(fd, ev.dB_dp[name][k], scale)
                        )
            else:
                continue
            # B' along the motion for a random correction
            rows = src.rows(x, list(ctx.u_c), ps, rs)
            u_b = rng.normal(size=src.m)
            pred = _predicted_rate(src, rows[0], u_b, own_p)
            if pred is None:
                continue
            u = np.asarray(ctx.u_c, dtype=float) + u_b
            xdot = form.dynamics.xdot(x, u).tolist()
            vals = []
            for sgn in (1.0, -1.0):
                c2 = ctx.advanced(sgn * h, xdot)
                p2, _ = form.params(c2)
                vals.append(
                    _barrier_value(src, [float(v) for v in c2.x_a], {k: p2[k] for k in src.parameters})
                )
            fd = (vals[0] - vals[1]) / (2 * h)
            B0 = _barrier_value(src, x, ps)
            errs.setdefault(f"{src.name}: B' along the motion", []).append(
                rel(fd, pred, 1e-3 * (abs(B0) + 1e-6))
            )
    order = [s.name for s in srcs]
    keys = sorted(errs, key=lambda q: order.index(q.split(":", 1)[0]) if q.split(":", 1)[0] in order else 0)
    return [DerivativeCheck(q, len(errs[q]), float(max(errs[q])), tolerance) for q in keys]


def _exact_qp(problem: Any) -> np.ndarray | None:
    """Exact solution of a tiny QP by enumerating active sets (None when infeasible)."""
    P = np.asarray(problem.P)
    q = np.asarray(problem.q)
    k = P.shape[0]
    A = [np.asarray(problem.G)] if problem.r else []
    b = [np.asarray(problem.h)] if problem.r else []
    lb = np.asarray(problem.lb)
    ub = np.asarray(problem.ub)
    eye = np.eye(k)
    for i in range(k):
        if ub[i] < math.inf:
            A.append(eye[i : i + 1])
            b.append(ub[i : i + 1])
        if lb[i] > -math.inf:
            A.append(-eye[i : i + 1])
            b.append(-lb[i : i + 1])
    Am = np.vstack(A) if A else np.zeros((0, k))
    bm = np.concatenate(b) if b else np.zeros(0)
    best: tuple[float, np.ndarray] | None = None
    scale = 1.0 + float(np.abs(bm).max()) if bm.size else 1.0
    for size in range(0, min(k, Am.shape[0]) + 1):
        for S in itertools.combinations(range(Am.shape[0]), size):
            idx = list(S)
            AS = Am[idx]
            M = np.block([[P, AS.T], [AS, np.zeros((size, size))]])
            rhs = np.concatenate([-q, bm[idx]])
            try:
                sol = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                continue
            x, lam = sol[:k], sol[k:]
            if np.all(Am @ x <= bm + 1e-10 * scale) and np.all(lam >= -1e-10 * scale):
                val = 0.5 * x @ P @ x + q @ x
                if best is None or val < best[0] - 1e-14 * (1 + abs(val)):
                    best = (val, x)
    return None if best is None else best[1]


def check_backends(
    form: Formulation, contexts: Iterable[tuple[str, Context]], backends: Sequence[str] | None = None
) -> list[BackendCheck]:
    r"""Every backend's ``u_b`` against the exact QP answer, case by case.

    The exact answer enumerates the active sets of the step's built QP
    (:meth:`~hcbf_qp.shield.Shield.build`). Where the QP is infeasible there is no exact answer:
    every backend must then report the same policy outcome (status), and ``u_b`` is compared with
    the first backend's. Each backend must stay within 100 times its stated tolerance, relative to
    :math:`\max(1, \|u_b\|_\infty)`.

    Parameters
    ----------
    form : Formulation
    contexts : iterable of (str, Context)
        From :func:`random_contexts`.
    backends : sequence of str, optional
        Default every installed backend that supports the formulation.

    Returns
    -------
    list of BackendCheck
    """
    names = list(form.backends() if backends is None else backends)
    shields = {b: form.shield(b) for b in names}
    cases = list(contexts)
    results = {b: BackendCheck(b, float(shields[b].tolerance), 0, 0.0) for b in names}
    for _, ctx in cases:
        p, r = form.params(ctx)
        sh0 = shields[names[0]]  # not a QP (a ball shield: no build()): the first backend is the reference
        exact = _exact_qp(sh0.build(ctx.x_a, ctx.u_c, p, r)) if hasattr(sh0, "build") else None
        ref: np.ndarray | None = None if exact is None else exact[: form.dynamics.m]
        ref_status: str | None = None
        for b in names:
            res = results[b]
            try:
                sol = shields[b].step(ctx.x_a, ctx.u_c, p, r, u_h=ctx.u_h)
            except HcbfError as exc:
                st = type(exc).__name__
                res.statuses[st] = res.statuses.get(st, 0) + 1
                if exact is not None:
                    res.failures.append(f"{type(exc).__name__}: {exc}")
                elif ref_status is None:
                    ref_status = st
                elif st != ref_status:
                    res.failures.append(f"raised {st}, the first backend gave {ref_status}")
                continue
            st = sol.status.value
            res.statuses[st] = res.statuses.get(st, 0) + 1
            if exact is None:
                if ref is None:
                    ref, ref_status = sol.u_b, st
                    continue
                if st != ref_status:
                    res.failures.append(f"status {st}, the first backend gave {ref_status}")
                    continue
            res.cases += 1
            assert ref is not None
            err = float(np.abs(sol.u_b - ref).max()) / max(1.0, float(np.abs(ref).max()))
            res.max_rel_error = max(res.max_rel_error, err)
    return [results[b] for b in names]


def crosscheck_formulation(
    spec: Any, *, cases: int = 60, seed: int = 0, backends: Sequence[str] | None = None, **kwargs: Any
) -> FormulationCheck:
    """Finite differences of every derivative and every backend's answer for one formulation.

    Parameters
    ----------
    spec : str, Formulation subclass or Formulation
        As :func:`load_formulation`; ``kwargs`` (gains and options) build it.
    cases : int
        Random contexts (:func:`random_contexts`).
    seed : int
    backends : sequence of str, optional
        Default every installed backend that supports the formulation.
    """
    form = make_formulation(spec, **kwargs)
    ctxs = random_contexts(form, cases, seed)
    return FormulationCheck(form.name, check_derivatives(form, ctxs), check_backends(form, ctxs, backends))


for _meth in ("excursion", "feature_size", "inside"):
    setattr(Formulation, _meth, _checks_fields(getattr(Formulation, _meth)))
del _meth

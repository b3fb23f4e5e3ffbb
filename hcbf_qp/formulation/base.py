r"""The base of every formulation: the context, the base class and the option validators.

:class:`Context` is the per-step scenario; :class:`Formulation` a region shape and a law, built
once into a shield.
The context's fields and optional groups are tabulated in :mod:`hcbf_qp.formulation`.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np

from .._validate import as_float
from ..errors import InvalidInputError, ShapeError, UnknownNameError
from .geometry import circle_excursion
from .sources import Renamed, _unrename

__all__ = [
    "CONTEXT_GROUPS",
    "PREFERRED_QP_BACKENDS",
    "Context",
    "Formulation",
    "option_bool",
    "option_choice",
    "option_float",
    "option_pair",
]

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
        from ..dynamics import single_integrator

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

    @property
    def has_fast_step(self) -> bool:
        """Whether :meth:`fast_step` is this formulation's exact step (default ``False``).

        A formulation with an exact step on Python floats cheaper than its shield (the paper's
        circle: :func:`hcbf_qp.paper.proposed_law`) returns ``True`` here and implements
        :meth:`fast_step`; the simulator then steps it instead of the shield when the backend is
        ``"auto"`` or ``"closed_form"``. A subclass that changes the rows must not inherit it:
        answer ``True`` only for the class whose rows :meth:`fast_step` solves.
        """
        return False

    def fast_step(self, ctx: Context) -> tuple[list[float], bool]:
        r"""The formulation's own exact step: ``(u_b, intervenes)`` for one context.

        Only where :attr:`has_fast_step`; it must equal the shield's closed-form step to
        rounding (``tests/test_sim_seam.py`` checks every built-in that has one). ``u_b`` is a
        list of floats (m/s), ``intervenes`` whether the law intervenes. The simulator takes it only
        for a planar formulation (``n == 2``) that needs no task context.

        Parameters
        ----------
        ctx : Context
            The step's context (the basic fields are Python floats and lists of them).

        Raises
        ------
        NotImplementedError
            The formulation has no fast step (:attr:`has_fast_step` is ``False``).
        """
        raise NotImplementedError(f"{type(self).__name__} has no fast step: step its shield")

    def fast_excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        r"""The excursion (m, ``<= 0`` inside) a run of :meth:`fast_step` is measured with.

        Default :meth:`excursion` (without context fields); the circle's is the paper's
        :math:`\|x_a - x_h\| - \alpha` as its reference route computes it.

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, n)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        """
        return np.asarray(self.excursion(x_a, x_h, alpha), dtype=float)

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
        from ..region import RegionLaw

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
        from .. import solvers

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
        from ..shield import Shield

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



for _meth in ("excursion", "feature_size", "inside"):
    setattr(Formulation, _meth, _checks_fields(getattr(Formulation, _meth)))
del _meth

r"""Deprecated: the old seam between the simulator and a region law (the CBF correction :math:`u_b`).

.. deprecated:: 0.2
    The simulator now steps a :class:`~hcbf_qp.formulation.Formulation` directly:
    ``Proposed(formulation, backend)`` (:class:`hcbf_qp.sim.controllers.Proposed`), the circle's
    closed form being the formulation's own :meth:`~hcbf_qp.formulation.Formulation.fast_step`
    and the task's context filled by the simulator (:mod:`hcbf_qp.sim.task_context`).
    :func:`make_region_law`, :class:`RegionLaw`, :class:`FormulationLaw`,
    :class:`CircleClosedForm`, :class:`PilotContext`, :func:`register_region_law` and
    :func:`available_region_laws` keep working for this release and raise
    :class:`DeprecationWarning` when called (instantiated; :class:`RegionLaw` when looked up);
    their results are unchanged.

A region law is any object with

* ``__call__(x_a, x_h, xh_dot, alpha, alpha_dot, u_c) -> (u_b, active)``: the correction
  (a tuple of floats, m/s) and whether it intervenes, for the vehicle at ``x_a``, the
  region centred at ``x_h`` moving at ``xh_dot`` with size ``alpha`` changing at
  ``alpha_dot``, and the F-AC input ``u_c``. Arguments are sequences of Python floats (the
  control loop's fast path) and floats. Called once per 2 ms control step: keep it cheap.
* ``excursion(x_a, x_h, alpha) -> ndarray``: vectorised over N logged states
  (``x_a``, ``x_h`` of shape (N, 2), ``alpha`` (N,)), how far the vehicle is outside the
  region (m; ``<= 0`` inside). The metrics count region exits with it.
* attributes ``formulation`` and ``backend`` (names) and ``alpha_max`` (m).

:func:`make_region_law` builds one by name from a registry; :func:`register_region_law`
adds a ``(formulation, backend)`` pair explicitly. ``("circle", "closed_form")`` is
:class:`CircleClosedForm`: the paper's law, :func:`hcbf_qp.paper.proposed_law`, called with
float lists so it takes its fast path (about 2 us), bit for bit the reference. Every other
pair is :class:`FormulationLaw`: any formulation of :mod:`hcbf_qp.formulation` (a built-in
name, a file ``my_shape.py``, ``module:attribute``, an installed entry point) through any
backend it supports, its shield built once per law and stepped once per control step.

Optional parts of the seam (used by :class:`~hcbf_qp.sim.controllers.Proposed` when present;
a law without them behaves as before):

* ``reset(dt)``: called at the start of every run with the control step (s); a law that keeps
  time, a context tracker or statistics starts over;
* ``speed_limit`` (float, m/s, optional): the speed the law's own input limits guarantee in
  every direction; the contraction limit counts on no more than it;
* ``boundary_gain`` (float, or ``None``/absent for the circle): the region's boundary moves at
  most ``boundary_gain * |alpha_dot|`` along its normal; the controller then uses the
  conservative contraction limit divided by it (:func:`hcbf_qp.formulation.limited_rate`), so
  a non-circular region shrinks no faster than the vehicle can follow. For the circle the
  paper's limit is used unchanged (bit for bit).

Formulations that need more context than the six arguments (the path tangent at the centre,
the Area B obstacle) get it from a :class:`PilotContext`, which the law builds from the
scenario (``scenario=`` or ``origin=``) and advances with the calls: time is the step count
times ``dt``, the obstacle's trigger is computed from the vehicle's progress exactly as the
loop does it, and the first call checks that the vehicle starts where the scenario's path
does (a mismatched scenario is an error, never silently wrong).
"""

from __future__ import annotations

import contextlib
import inspect
import math
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .. import paper
from .._validate import as_array, as_float, check_choice
from ..errors import HcbfDeprecationWarning, InvalidInputError, UnknownNameError
from ..formulation import Context, Formulation, builtin_formulations, load_formulation, make_formulation
from .task_context import path_tangent

__all__ = [
    "CircleClosedForm",
    "FormulationLaw",
    "PilotContext",
    "RegionLaw",  # noqa: F822 (deprecated: the module's __getattr__)
    "available_region_laws",
    "make_region_law",
    "register_region_law",
]


_QUIET = threading.local()


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """No deprecation warnings inside (a deprecated name built by another, or by the controller)."""
    depth = getattr(_QUIET, "depth", 0)
    _QUIET.depth = depth + 1
    try:
        yield
    finally:
        _QUIET.depth = depth


def _deprecated(name: str, instead: str) -> None:
    if not getattr(_QUIET, "depth", 0):
        warnings.warn(
            f"hcbf_qp.sim.region_law.{name} is deprecated (removed in the next release): {instead}",
            HcbfDeprecationWarning,
            stacklevel=3,
        )


_STEP_A_FORMULATION = (
    "the simulator steps a Formulation directly: Proposed(formulation, backend) "
    "(hcbf_qp.sim.controllers.Proposed)"
)


@runtime_checkable
class _RegionLaw(Protocol):
    """Deprecated: protocol of a region law (see the module docstring)."""

    formulation: str
    backend: str
    alpha_max: float

    def __call__(
        self,
        x_a: Sequence[float],
        x_h: Sequence[float],
        xh_dot: Sequence[float],
        alpha: float,
        alpha_dot: float,
        u_c: Sequence[float],
    ) -> tuple[tuple[float, ...], bool]:
        """Return ``(u_b, active)``."""
        ...

    def excursion(self, x_a: np.ndarray, x_h: np.ndarray, alpha: np.ndarray) -> np.ndarray:
        """Distance outside the region (m, ``<= 0`` inside), vectorised.

        Parameters
        ----------
        x_a, x_h : ndarray, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : ndarray, shape (N,)
            Region sizes (m).
        """
        ...


class CircleClosedForm:
    r"""Deprecated: the paper's circular region with its closed-form law (eqs. 6-10).

    Use ``Proposed("circle")``: the formulation's own fast step is this law, bit for bit.

    Parameters
    ----------
    K : float
        Gain of Definition 1 (1/s), ``> 0``. Default 2: near the boundary the law lets
        the vehicle approach it at about :math:`(\alpha/\alpha_{max}) K \delta / 2` (m/s)
        at distance :math:`\delta`, so it engages within about 0.1 m at walking-pace
        radial speeds. (The paper gives no value.)
    C : float
        Gain of Definition 1 (m^2/s), ``> 0``. Default 1. (The paper gives no value.)
    alpha_max : float
        Largest radius (m), ``> 0``; default 1 m (OPERATOR_MODEL.md, range [0.3, 1.5]).
    activation, sign_of_zero, use_J
        The switches of :func:`hcbf_qp.paper.proposed_law` (defaults: as printed; the fast
        path is taken only with the defaults).
    """

    formulation = "circle"
    backend = "closed_form"

    def __init__(
        self,
        *,
        K: float = 2.0,
        C: float = 1.0,
        alpha_max: float = 1.0,
        activation: str = "as_printed",
        sign_of_zero: float = 0.0,
        use_J: bool = True,
    ) -> None:
        _deprecated("CircleClosedForm", _STEP_A_FORMULATION + ' with the formulation "circle"')
        self.K = as_float("K", K, positive=True)
        self.C = as_float("C", C, positive=True)
        self.alpha_max = as_float("alpha_max", alpha_max, positive=True)
        self.activation = check_choice("activation", activation, paper.ACTIVATIONS)
        if sign_of_zero not in (0, -1) or isinstance(sign_of_zero, bool):
            raise InvalidInputError("sign_of_zero", sign_of_zero, "0 or -1")
        self.sign_of_zero = float(sign_of_zero)
        if not isinstance(use_J, bool):
            raise InvalidInputError("use_J", use_J, "a bool")
        self.use_J = use_J
        self._law = paper.proposed_law

    def __call__(
        self,
        x_a: Sequence[float],
        x_h: Sequence[float],
        xh_dot: Sequence[float],
        alpha: float,
        alpha_dot: float,
        u_c: Sequence[float],
    ) -> tuple[tuple[float, ...], bool]:
        """The correction ``u_b`` (m/s) and whether the law is active (``I > Q``)."""
        r = self._law(
            x_a=x_a,
            x_h=x_h,
            alpha=alpha,
            alpha_dot=alpha_dot,
            xh_dot=xh_dot,
            u_c=u_c,
            K=self.K,
            C=self.C,
            alpha_max=self.alpha_max,
            activation=self.activation,
            sign_of_zero=self.sign_of_zero,
            use_J=self.use_J,
        )
        return tuple(r.u_b.tolist()), r.intervenes

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        r""":math:`\|x_a - x_h\| - \alpha` (m), shape (N,).

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Radii (m).
        """
        xa = as_array("x_a", x_a, (None, 2))
        xh = as_array("x_h", x_h, (xa.shape[0], 2))
        al = as_array("alpha", alpha, (xa.shape[0],))
        return np.hypot(xa[:, 0] - xh[:, 0], xa[:, 1] - xh[:, 1]) - al

    def __repr__(self) -> str:
        return f"CircleClosedForm(K={self.K!r}, C={self.C!r}, alpha_max={self.alpha_max!r})"


class PilotContext:
    r"""Deprecated: the pilot task's context for formulations that need more than the region.

    The simulator now fills the context itself (:class:`~hcbf_qp.sim.task_context.TaskContext`).

    Fills a :class:`~hcbf_qp.formulation.Context` at every control step ``k`` with

    * ``t = k dt`` (s);
    * the path tangent at the region centre, ``path_angle`` :math:`\psi` (rad, continuous)
      and ``path_rate`` :math:`\dot\psi = \kappa\,\dot s` with the nearest point's speed
      :math:`\dot s = t^\top\dot x_h / (1 - \kappa d)` (curvature :math:`\kappa`, lateral offset
      :math:`d`; the denominator is floored at 0.2, i.e. within 80 % of the radius of
      curvature; 0 where the projection is clamped at the path's ends);
    * the Area B obstacle, ``obstacle`` :math:`(x_o, y_o)` (m), ``obstacle_velocity`` (m/s) and
      ``obstacle_radius``: at rest until the vehicle's progress (the hinted nearest point of
      :math:`x_a`, as the F-AC and the loop compute it) reaches Area B, then moving up at the
      obstacle's speed; exactly the loop's ``obstacle_y``.

    Parameters
    ----------
    scenario : Scenario
        The task the simulation runs.
    path, obstacle : bool
        Which groups to fill.
    """

    def __init__(self, scenario: Any, *, path: bool = True, obstacle: bool = True) -> None:
        _deprecated(
            "PilotContext",
            "the simulator fills a formulation's Context itself (hcbf_qp.sim.task_context.TaskContext, "
            "bound by the PilotStep that drives the controller)",
        )
        self.scenario = scenario
        self.path = bool(path)
        self.obstacle = bool(obstacle)
        self._P = scenario.path
        ob = scenario.obstacle
        self._ox = float(ob.track_x)
        self._oy0 = float(ob.path_y - ob.start_below)
        self._ospeed = float(ob.speed)
        self._orad = float(ob.radius)
        self._trig_s = float(ob.trigger_s)
        self._start = scenario.path.point(0.0)
        self.reset(0.002)

    def reset(self, dt: float) -> None:
        """Start a run.

        Parameters
        ----------
        dt : float
            Control step (s).
        """
        self._dt = float(dt)
        self._k = 0
        self._hint_a = 0
        self._hint_h = 0
        self._t_trig = math.inf

    def fill(self, ctx: Context) -> None:
        """Write this step's fields into ``ctx``.

        Parameters
        ----------
        ctx : Context
            The step's context, its ``x_a``, ``x_h``, ``xh_dot`` already set.
        """
        k = self._k
        t = k * self._dt
        ctx.t = t
        x0, x1 = ctx.x_a[0], ctx.x_a[1]
        if k == 0:
            sx, sy = self._start
            if abs(x0 - sx) > 1e-9 or abs(x1 - sy) > 1e-9:
                raise InvalidInputError(
                    "scenario",
                    (x0, x1),
                    f"a vehicle starting at the scenario's path start {self._start!r}",
                    "the region law's scenario is not the simulated one: pass scenario= or origin= "
                    "to make_region_law",
                )
        if self.obstacle:
            if self._t_trig == math.inf:
                s, self._hint_a, _ = self._P._nearest(x0, x1, self._hint_a)
                if s >= self._trig_s:
                    self._t_trig = t
            tt = self._t_trig
            y = self._oy0 + self._ospeed * (t - tt) if t > tt else self._oy0
            ctx.obstacle = [self._ox, y]
            ctx.obstacle_velocity = [0.0, self._ospeed if t >= tt else 0.0]
            ctx.obstacle_radius = self._orad
        if self.path:
            xh = ctx.x_h
            xhd = ctx.xh_dot
            ctx.path_angle, ctx.path_rate, self._hint_h = path_tangent(
                self._P, xh[0], xh[1], self._hint_h, xhd[0], xhd[1]
            )
        self._k = k + 1


class FormulationLaw:
    r"""Deprecated: any formulation, through any backend it supports, as the simulator's region law.

    Use ``Proposed(formulation, backend)``: the same steps, the task's context filled by the simulator.

    Builds the formulation's :class:`~hcbf_qp.shield.Shield` once; each call maps the six
    arguments (and, where the formulation needs them, the :class:`PilotContext` fields) to a
    :class:`~hcbf_qp.formulation.Context`, the shield's ``params`` and ``rates``, and one
    ``Shield.step``. The human's input for the ``"human"`` policy is :math:`u_h = \dot x_h`
    (the simulator's :math:`\dot x_h = u_h`). A 3-D formulation is embedded at zero depth
    (the third components 0, the correction's first two returned).

    Parameters
    ----------
    formulation : str, Formulation subclass or Formulation
        As :func:`hcbf_qp.formulation.load_formulation`.
    backend : str
        ``"auto"`` (closed form where it applies, else the fastest QP backend) or a backend the
        formulation supports.
    scenario : Scenario, optional
        The simulated task, for formulations that need the path or the obstacle; default
        :func:`~hcbf_qp.sim.scenario.default_scenario` at ``origin``.
    origin : (float, float), optional
        Start of the default scenario's path (m); default (0, 0).
    **options
        ``K`` (default 2), ``C`` (1), ``alpha_max`` (1 m) and the formulation's options.

    Attributes
    ----------
    formulation, backend : str
    alpha_max : float
    boundary_gain : float or None
        ``None`` for circular regions (the paper's contraction limit applies).
    speed_limit : float
        Only for formulations with input limits: the speed they guarantee in every direction.
    form : Formulation
    shield : Shield
    statuses : dict of str to int
        Steps per :class:`~hcbf_qp.qp.Status` value since the last :meth:`reset`.
    times : list of float
        Every step's ``Solution.total_time`` (s) since the last :meth:`reset`.

    Raises
    ------
    UnknownNameError
        Unknown formulation, option, or a backend the formulation does not support.
    InvalidInputError
        A formulation the task cannot drive (per-axis radii driven by the operator: the task
        has one gripper).

    Notes
    -----
    A failure of the shield (an infeasible step under ``infeasible="raise"``, a hard row
    against the limits, a backend failure) propagates out of the call and ends the run: it is
    reported, never replaced silently.
    """

    def __init__(
        self,
        formulation: Any = "circle",
        backend: str = "auto",
        *,
        scenario: Any = None,
        origin: Sequence[float] | None = None,
        **options: Any,
    ) -> None:
        _deprecated("FormulationLaw", _STEP_A_FORMULATION)
        form = make_formulation(formulation, **options)
        if form.n < 2:
            raise InvalidInputError(
                "formulation", form.name, "a formulation of dimension >= 2 (the task is planar)"
            )
        if "alpha_axes" in form.needs:
            raise InvalidInputError(
                "formulation",
                form.name,
                "a formulation the pilot task can drive: its one gripper sets one alpha "
                "(per-axis radii driven by the operator need two; use driven=False)",
            )
        self.form: Formulation = form
        self.shield = form.shield(backend)
        self.formulation = formulation if isinstance(formulation, str) else form.name
        self.backend = self.shield.backend_name
        self.alpha_max = form.alpha_max
        gain = form.boundary_gain
        self.boundary_gain: float | None = None if gain is None else float(gain)
        vg = float(form.guaranteed_speed(math.inf))
        if vg < math.inf:
            self.speed_limit = vg
        needs = form.needs
        if "path" in needs or "obstacle" in needs:
            if scenario is None:
                from .scenario import default_scenario

                o = (0.0, 0.0) if origin is None else (float(origin[0]), float(origin[1]))
                scenario = default_scenario(origin=o)
            with _quiet():
                self.tracker: PilotContext | None = PilotContext(
                    scenario, path="path" in needs, obstacle="obstacle" in needs
                )
        else:
            self.tracker = None
        self._record = [f for f in form.fields_needed if f in ("path_angle", "path_rate", "obstacle")]
        self._pad = [0.0] * (form.n - 2)
        z = [0.0] * form.n
        self._ctx = Context(x_a=z, x_h=z, xh_dot=z, alpha=0.0, alpha_dot=0.0, u_c=z, u_h=z)
        self._tol = 0.0 if self.backend == "closed_form" else 10.0 * float(self.shield.tolerance)
        self.reset(float(form.options.get("dt", 0.002)))

    def reset(self, dt: float) -> None:
        """Start a run: step counter, context tracker, statistics and the recorded context.

        Parameters
        ----------
        dt : float
            Control step (s).
        """
        self._dt = as_float("dt", dt, positive=True)
        own = self.form.options.get("dt")  # a sampled-data formulation's period must be the loop's
        if own is not None and abs(float(own) - self._dt) > 1e-12 * self._dt:
            raise InvalidInputError("dt", dt, f"the period of formulation {self.form.name!r}, dt = {own!r} s")
        if self.tracker is not None:
            self.tracker.reset(self._dt)
        self._counts: dict[Any, int] = {}
        self.times: list[float] = []
        self.history: dict[str, list[Any]] = {f: [] for f in self._record}

    def __call__(
        self,
        x_a: Sequence[float],
        x_h: Sequence[float],
        xh_dot: Sequence[float],
        alpha: float,
        alpha_dot: float,
        u_c: Sequence[float],
    ) -> tuple[tuple[float, ...], bool]:
        """The correction ``u_b`` (m/s, first two components) and whether it intervenes."""
        ctx = self._ctx
        pad = self._pad
        if pad:
            xa = [*x_a, *pad]
            xh = [*x_h, *pad]
            xhd = [*xh_dot, *pad]
            uc = [*u_c, *pad]
        else:
            xa, xh, xhd, uc = list(x_a), list(x_h), list(xh_dot), list(u_c)
        ctx.x_a = xa
        ctx.x_h = xh
        ctx.xh_dot = xhd
        ctx.alpha = alpha
        ctx.alpha_dot = alpha_dot
        ctx.u_c = uc
        ctx.u_h = xhd
        tr = self.tracker
        if tr is not None:
            tr.fill(ctx)
            if pad and ctx.obstacle is not None and len(ctx.obstacle) == 2:
                ctx.obstacle = [*ctx.obstacle, *pad]
                ctx.obstacle_velocity = [*ctx.obstacle_velocity, *pad]  # type: ignore[misc]
        p, r = self.form.params(ctx)
        sol = self.shield.step(xa, uc, p, r, u_h=xhd)
        st = sol.status
        counts = self._counts
        counts[st] = counts.get(st, 0) + 1
        self.times.append(sol.total_time)
        for f in self._record:
            self.history[f].append(getattr(ctx, f))
        ub = sol.u_b.tolist()
        tol = self._tol
        u0 = ub[0]
        u1 = ub[1]
        active = u0 > tol or u0 < -tol or u1 > tol or u1 < -tol or sol.policy != ""
        if not active and len(ub) > 2:
            active = any(v > tol or v < -tol for v in ub[2:])
        return (u0, u1), active

    @property
    def statuses(self) -> dict[str, int]:
        """Steps per :class:`~hcbf_qp.qp.Status` value since the last :meth:`reset`."""
        return {k.value: v for k, v in self._counts.items()}

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        """Distance outside the formulation's region (m, ``<= 0`` inside), vectorised.

        For a formulation whose region depends on recorded context (a region rotated to the path
        tangent) the rows must be the steps since the last :meth:`reset`, in order (as the
        simulator's log is).

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        """
        xa = as_array("x_a", x_a, (None, 2))
        N = xa.shape[0]
        xh = as_array("x_h", x_h, (N, 2))
        al = as_array("alpha", alpha, (N,))
        if self._pad:
            zeros = np.zeros((N, len(self._pad)))
            xa = np.hstack([xa, zeros])
            xh = np.hstack([xh, zeros])
        extra = {}
        for f in self.form.fields_needed:
            if f not in self.history:
                continue
            rec = self.history[f]
            if len(rec) != N:
                raise InvalidInputError(
                    "x_a",
                    f"{N} states",
                    f"the {len(rec)} steps this law ran since its last reset (its region depends on the "
                    f"recorded {f})",
                )
            extra[f] = np.asarray(rec, dtype=float)
        return np.asarray(self.form.excursion(xa, xh, al, **extra), dtype=float)

    def __repr__(self) -> str:
        return f"FormulationLaw({self.form!r}, backend={self.backend!r})"


_REGISTRY: dict[tuple[str, str], Callable[..., _RegionLaw]] = {
    ("circle", "closed_form"): CircleClosedForm,
}


def available_region_laws() -> tuple[tuple[str, str], ...]:
    """Deprecated: every ``(formulation, backend)`` pair :func:`make_region_law` accepts by name, sorted.

    The registered pairs and, for every built-in formulation, each installed backend that
    supports it (``"auto"`` and formulations given as files or modules are accepted too).
    """
    _deprecated(
        "available_region_laws",
        "list formulations with hcbf_qp.formulation.available_formulations() and a formulation's "
        "backends with make_formulation(name).backends()",
    )
    pairs = set(_REGISTRY)
    for name in builtin_formulations():
        pairs |= {(name, b) for b in make_formulation(name).backends()}
    return tuple(sorted(pairs))


def register_region_law(formulation: str, backend: str, factory: Callable[..., _RegionLaw]) -> None:
    """Deprecated: register ``factory(**params) -> RegionLaw`` under ``(formulation, backend)``.

    Re-registering a pair replaces it (so a module can be reloaded). A registered pair takes
    precedence over the generic :class:`FormulationLaw` of the same names.

    Parameters
    ----------
    formulation, backend : str
        The names :func:`make_region_law` is called with.
    factory : callable
        ``factory(**params) -> RegionLaw``.
    """
    _deprecated(
        "register_region_law",
        "write a Formulation subclass (a file, a module:attribute or an entry point; "
        "docs/formulations.md): Proposed, the bench and the sweeps take it as it is",
    )
    for name, v in (("formulation", formulation), ("backend", backend)):
        if not isinstance(v, str) or not v:
            raise InvalidInputError(name, v, "a non-empty string")
    if not callable(factory):
        raise InvalidInputError("factory", factory, "a callable returning a RegionLaw")
    _REGISTRY[(formulation, backend)] = factory


def make_region_law(formulation: Any = "circle", backend: str = "closed_form", **params: Any) -> _RegionLaw:
    """Deprecated: build a region law (use ``Proposed(formulation, backend)``).

    Parameters
    ----------
    formulation : str, Formulation subclass or Formulation
        A registered formulation, or anything :func:`hcbf_qp.formulation.load_formulation`
        resolves (a built-in name such as ``"ellipse"``, a file ``"my_shape.py"``, a
        ``"module:attribute"``, an installed entry point).
    backend : str
        ``"closed_form"`` (for ``"circle"``: :func:`hcbf_qp.paper.proposed_law`), ``"auto"``
        (the closed form where the formulation allows it, else the fastest installed QP
        backend) or any backend the formulation supports.
    **params
        Keyword parameters of that law (for the circle's closed form: ``K``, ``C``,
        ``alpha_max``, ``activation``, ``sign_of_zero``, ``use_J``; for a
        :class:`FormulationLaw`: ``K``, ``C``, ``alpha_max``, ``scenario``, ``origin`` and the
        formulation's options). A misspelled name is an error, not silently ignored.

    Raises
    ------
    UnknownNameError
        Unknown formulation, unknown backend for that formulation (the message lists what
        exists), or an unknown parameter.
    """
    _deprecated("make_region_law", _STEP_A_FORMULATION)
    with _quiet():
        return _make_region_law(formulation, backend, params)


def _make_region_law(formulation: Any, backend: str, params: dict[str, Any]) -> Any:
    if not isinstance(backend, str):
        raise InvalidInputError("backend", backend, "a backend name (str)")
    if isinstance(formulation, str) and backend == "auto":
        known = {f for f, _ in _REGISTRY}
        if formulation in known and (formulation, "closed_form") in _REGISTRY:
            backend = "closed_form"
    key = (formulation, backend) if isinstance(formulation, str) else None
    if key is not None and key in _REGISTRY:
        return _call_factory(_REGISTRY[key], formulation, backend, params)
    registered = sorted({f for f, _ in _REGISTRY})
    try:
        cls = load_formulation(formulation)
    except UnknownNameError:
        if isinstance(formulation, str) and formulation in registered:
            backends = sorted(b for f, b in _REGISTRY if f == formulation)
            raise UnknownNameError(
                "backend",
                backend,
                "one of " + ", ".join(repr(b) for b in backends) + f" for formulation {formulation!r}",
            ) from None
        names = sorted(set(registered) | set(builtin_formulations()))
        raise UnknownNameError(
            "formulation",
            formulation,
            "one of " + ", ".join(repr(n) for n in names)
            + ", a file path (my_shape.py) or a module:attribute",
        ) from None
    spec = formulation if isinstance(formulation, (str, Formulation)) else cls
    return FormulationLaw(spec, backend, **params)


def _call_factory(
    factory: Callable[..., _RegionLaw], formulation: str, backend: str, params: dict[str, Any]
) -> Any:
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # builtins without a signature: let the call decide
        sig = None
    if sig is not None and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        known = [n for n, p in sig.parameters.items() if p.kind in kinds]
        for key in params:
            if key not in known:
                raise UnknownNameError(
                    "params", key, f"a parameter of the {formulation}/{backend} law: " + ", ".join(known)
                )
    return factory(**params)


def _legacy_view(ctrl: Any) -> Any:
    """The region-law view of a :class:`~hcbf_qp.sim.controllers.Proposed` stepping a formulation.

    For the circle's fast step a :class:`CircleClosedForm` with the formulation's parameters (the
    law the controller computes, bit for bit); otherwise a :class:`_ControllerLaw` reading the
    controller's shield, statistics and recorded context.
    """
    form = ctrl.formulation
    if ctrl.shield is None and form.name == "circle" and form.has_fast_step:
        o = form.options
        with _quiet():
            return CircleClosedForm(
                K=form.K, C=form.C, alpha_max=form.alpha_max, activation=o["activation"],
                sign_of_zero=o["sign_of_zero"], use_J=o["use_J"],
            )
    return _ControllerLaw(ctrl)


class _ControllerLaw:
    """The old region-law interface over a controller's own formulation, shield and logs."""

    def __init__(self, ctrl: Any) -> None:
        self._ctrl = ctrl
        self.form = ctrl.formulation
        self.shield = ctrl.shield
        self.formulation = self.form.name
        self.backend = ctrl.backend
        self.alpha_max = ctrl.alpha_max
        self.boundary_gain = ctrl.boundary_gain

    @property
    def statuses(self) -> dict[str, int]:
        """Steps per status since the controller's last reset."""
        return self._ctrl.statuses

    @property
    def times(self) -> list[float]:
        """Every step's ``Solution.total_time`` (s) since the controller's last reset."""
        return self._ctrl.times

    @property
    def history(self) -> dict[str, list[Any]]:
        """The recorded context fields since the controller's last reset."""
        return self._ctrl.history

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        """The controller's :meth:`~hcbf_qp.sim.controllers.Proposed.excursion`.

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        """
        return self._ctrl.excursion(x_a, x_h, alpha)

    def __repr__(self) -> str:
        return f"<region-law view of {self._ctrl!r}>"


def __getattr__(name: str) -> Any:
    if name == "RegionLaw":
        _deprecated("RegionLaw", _STEP_A_FORMULATION + "; a controller's law is its formulation")
        return _RegionLaw
    raise AttributeError(f"module 'hcbf_qp.sim.region_law' has no attribute {name!r}")

r"""What drives the vehicle: the proposed method, simple HSC, or the automation alone.

* :class:`Proposed` (the paper's method). The gripper's radius :math:`\alpha` is
  low-passed and its contraction rate-limited,

  .. math:: \dot\beta = \max\bigl((\alpha - \beta)/\epsilon,\ -c\bigr),

  with :math:`c` from :func:`hcbf_qp.paper.limited_beta_rate` (rule ``"derived"`` by
  default, ``"as_printed"`` selectable), and :math:`\beta, \dot\beta` replace
  :math:`\alpha, \dot\alpha` in the formulation's law: :math:`u_a = u_c + u_b`. The centre
  moves with the stick, :math:`\dot x_h = u_h`, and the law is given :math:`\dot x_h = u_h`.
  The controller steps a :class:`~hcbf_qp.formulation.Formulation` with a
  :class:`~hcbf_qp.formulation.Context` (the task's fields it needs filled by the simulator,
  :mod:`hcbf_qp.sim.task_context`): the circle's fast step (the paper's closed form) or the
  formulation's shield, built once. A region that is not the circle declares its
  ``boundary_gain`` :math:`\kappa` (its boundary moves at up to :math:`\kappa|\dot\beta|`;
  ``None``: the circle); then :math:`c` is the conservative
  :math:`\max(0, v_{max} - \|\dot x_h\|)/\kappa` (:func:`hcbf_qp.formulation.limited_rate`).
  A formulation that limits the input guarantees a speed in every direction
  (:meth:`~hcbf_qp.formulation.Formulation.guaranteed_speed`), which replaces ``v_max`` in the
  limit when smaller.
* :class:`SimpleHSC` (the paper's baseline): :math:`u_a = u_h`; the stick is guided
  toward :math:`u_c` by the HSC torque (in :mod:`hcbf_qp.sim.joystick`).
* :class:`Automation` (F-AC alone): :math:`u_a = u_c`, the stick ignored.

The vehicle's top speed (``Scenario.v_max``) is applied by the loop to every :math:`u_a`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from time import perf_counter
from typing import Any, cast

import numpy as np

from .. import paper
from .._validate import as_array, as_float, check_choice
from ..errors import HcbfDeprecationWarning, InvalidInputError
from ..formulation import Context, Formulation, limited_rate, make_formulation
from .task_context import TASK_GROUPS, TaskContext

__all__ = ["CONTROLLERS", "SATURATIONS", "Automation", "Proposed", "SimpleHSC", "make_controller"]

CONTROLLERS: tuple[str, ...] = ("proposed", "simple_hsc", "automation")
SATURATIONS: tuple[str, ...] = ("priority", "scale")


class Proposed:
    r"""The proposed controller: F-AC inside the operator's region, HSC outside.

    Steps a :class:`~hcbf_qp.formulation.Formulation` with a
    :class:`~hcbf_qp.formulation.Context`: the basic fields from the loop (:math:`x_a`,
    :math:`x_h`, :math:`\dot x_h = u_h`, :math:`\beta`, :math:`\dot\beta`, :math:`u_c`; the
    human's input for the ``"human"`` policy is :math:`u_h`), the task's fields the formulation
    needs (:attr:`Formulation.needs <hcbf_qp.formulation.Formulation.needs>`: time, the path
    tangent, the Area B obstacle) from the simulator (:mod:`hcbf_qp.sim.task_context`; the
    :class:`~hcbf_qp.sim.loop.PilotStep` driving the controller calls :meth:`bind`). A formulation
    with its own exact step (:attr:`~hcbf_qp.formulation.Formulation.has_fast_step`: the paper's
    circle, :func:`hcbf_qp.paper.proposed_law` on floats, about 2 us) takes it under the
    ``"auto"`` and ``"closed_form"`` backends; every other one steps its shield, built once here.
    A 3-D formulation is embedded at zero depth (third components 0, the correction's first two
    applied).

    Parameters
    ----------
    formulation : str, Formulation subclass or Formulation
        The region and its law: a built-in name (``"circle"``, ``"ellipse"``, ...), a file
        ``"my_shape.py"``, a ``"module:attribute"``, an installed entry point, a subclass (a
        shape written in a notebook) or an instance (:func:`hcbf_qp.formulation.make_formulation`).
        Default the paper's ``"circle"``. (Deprecated: an object of the old region-law protocol
        of :mod:`hcbf_qp.sim.region_law`, stepped as before.)
    backend : str
        ``"auto"`` (default: the formulation's fast step, else its closed form where it applies,
        else the fastest installed QP backend), ``"closed_form"`` or any backend the formulation
        supports.
    options : mapping, optional
        ``K`` (default 2), ``C`` (1), ``alpha_max`` (1 m) and the formulation's own options, for a
        formulation given by name, file or class.
    fast_step : bool
        Take the formulation's fast step where it has one (default ``True``); ``False`` steps its
        shield (for the circle: the same law through the QP layer, equal to rounding).
    eps : float
        Time constant of the radius filter :math:`\epsilon` (s), ``> 0``; default 0.1 s
        (the paper gives none: fast next to the gripper's 0.12 s, slow next to the 2 ms
        step, so :math:`\dot\beta` is smooth).
    rate_limit : {"derived", "as_printed"}
        Rule of the contraction limit (:func:`hcbf_qp.paper.contraction_limit`).
    v_max : float
        Vehicle top speed used by the limit (m/s); the paper's 2.
    allow_growth : bool
        See :func:`hcbf_qp.paper.limited_beta_rate` (default ``False``: the limit only
        slows a contraction).
    saturation : {"priority", "scale"}
        How :math:`u_a = u_c + u_b` is brought within the top speed ``v_max`` when the
        law is active. ``"priority"`` (default) keeps the component along :math:`u_b`
        (for a one-row min-norm law, the constraint's normal :math:`L_g B^\top`) and
        shortens the rest: the input the derived contraction limit counts on (the full
        top speed towards the centre) stays available. ``"scale"`` shrinks the whole
        vector, as the vehicle's own saturation would; with F-AC moving across the
        radius it takes radial speed away and the vehicle can slip out of a region that
        contracts at the limit (``docs/simulation.md``).
    time_steps : bool
        Record the wall time of every fast step in :attr:`times` (default ``False``: the fast
        step records none): a ``perf_counter`` pair around each call of the formulation's
        :meth:`~hcbf_qp.formulation.Formulation.fast_step`. A shield's steps are timed always
        (their ``Solution.total_time``).

    Attributes
    ----------
    formulation : Formulation or None
        The formulation stepped (``None`` for a deprecated region-law object).
    backend : str
        ``"closed_form"`` for the fast step, else the shield's backend.
    shield : Shield or None
        The formulation's shield (``None`` under the fast step).
    alpha_max, K, C : float
        The law's largest radius (m) and gains.
    boundary_gain : float or None
        ``None`` for the circle (the paper's contraction limit); otherwise the shape's
        :attr:`~hcbf_qp.formulation.Formulation.boundary_gain` (the conservative limit).
    times : list of float
        Every shield step's ``Solution.total_time`` (s) since the last :meth:`reset`; under the
        fast step, each step's wall time (s) with ``time_steps=True``, else empty.
    history : dict of str to list
        The recorded task fields (``path_angle``, ``path_rate``, ``obstacle``) the formulation
        needs, one per step since the last :meth:`reset` (for :meth:`excursion`).

    Raises
    ------
    UnknownNameError
        Unknown formulation, option, or a backend the formulation does not support.
    InvalidInputError
        A formulation the task cannot drive (planar task: dimension >= 2; one gripper: no
        per-axis radii driven by the operator).

    Notes
    -----
    A failure of the shield (an infeasible step under ``infeasible="raise"``, a hard row
    against the limits, a backend failure) propagates out of :meth:`step` and ends the run: it
    is reported, never replaced silently.
    """

    name = "proposed"
    has_region = True

    def __init__(
        self,
        formulation: Any = "circle",
        backend: str = "auto",
        *,
        options: Mapping[str, Any] | None = None,
        fast_step: bool = True,
        eps: float = 0.1,
        rate_limit: str = "derived",
        v_max: float = 2.0,
        allow_growth: bool = False,
        saturation: str = "priority",
        time_steps: bool = False,
    ) -> None:
        self.saturation = check_choice("saturation", saturation, SATURATIONS)
        self.eps = as_float("eps", eps, positive=True)
        self.rate_limit = check_choice("rate_limit", rate_limit, paper.CONTRACTION_RULES)
        self.v_max = as_float("v_max", v_max, positive=True)
        self.allow_growth = bool(allow_growth)
        if not isinstance(backend, str):
            raise InvalidInputError("backend", backend, "a backend name (str)")
        if not isinstance(fast_step, bool):
            raise InvalidInputError("fast_step", fast_step, "a bool")
        if not isinstance(time_steps, bool):
            raise InvalidInputError("time_steps", time_steps, "a bool")
        if options is not None and not isinstance(options, Mapping):
            raise InvalidInputError("options", options, "a mapping of option names to values")
        self.formulation: Formulation | None = None
        self.shield: Any = None
        self.backend = "closed_form"
        self._counts: dict[Any, int] = {}
        self.times: list[float] = []
        self.history: dict[str, list[Any]] = {}
        self._legacy: Any = None
        self._view: Any = None
        self._task: TaskContext | None = None
        self._needs_task = False
        self._record: list[str] = []
        self._pad: list[float] = []
        if _is_region_law(formulation):
            if backend != "auto" or options:
                raise InvalidInputError(
                    "backend", backend, "'auto' and no options with a region-law object (it is built already)"
                )
            if time_steps:
                raise InvalidInputError(
                    "time_steps", time_steps, "False with a region-law object (it keeps its own times)"
                )
            self._init_legacy(formulation)
        else:
            self._init_formulation(formulation, backend, dict(options or {}), fast_step, time_steps)
        self._v_lim = self.v_max  # the speed the contraction limit counts on
        if self._speed_limit is not None:  # the law limits the input: count on no more than it
            self._v_lim = min(self.v_max, as_float("speed_limit", self._speed_limit, positive=True))
        self.beta = 0.0
        self._dt = 0.0

    def _init_legacy(self, law: Any) -> None:
        import warnings

        warnings.warn(
            "passing a region-law object to Proposed is deprecated (removed in the next release): "
            "pass the Formulation (a name, file, class or instance) and a backend",
            HcbfDeprecationWarning,
            stacklevel=3,
        )
        self._legacy = law
        self._law: Any = law
        self.backend = getattr(law, "backend", "")
        gain = getattr(law, "boundary_gain", None)
        self.boundary_gain = None if gain is None else as_float("boundary_gain", gain, positive=True)
        self._law_reset = getattr(law, "reset", None)
        self._speed_limit = getattr(law, "speed_limit", None)
        self.alpha_max = law.alpha_max

    def _init_formulation(
        self, spec: Any, backend: str, options: dict[str, Any], fast: bool, timed: bool
    ) -> None:
        form = make_formulation(spec, **options)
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
        unknown = [g for g in form.needs if g not in TASK_GROUPS]
        if unknown:
            raise InvalidInputError(
                "formulation",
                form.name,
                "a formulation needing only context the pilot task supplies: " + ", ".join(TASK_GROUPS),
                "it needs " + ", ".join(unknown),
            )
        self.formulation = form
        needs = form.needs
        self._needs_task = "path" in needs or "obstacle" in needs
        self._law_reset = self._reset_law
        if (
            fast
            and backend in ("auto", "closed_form")
            and form.has_fast_step
            and form.n == 2
            and not self._needs_task
        ):  # the fast step gets the loop's planar floats as they are
            self._fast = form.fast_step
            self._law = self._timed_fast_law if timed else self._fast_law
        else:
            self.shield = form.shield(backend)
            self.backend = self.shield.backend_name
            self._law = self._shield_law
        self.alpha_max = form.alpha_max
        gain = form.boundary_gain
        self.boundary_gain = None if gain is None else as_float("boundary_gain", gain, positive=True)
        vg = float(form.guaranteed_speed(math.inf))
        self._speed_limit = vg if vg < math.inf else None
        self._record = [f for f in form.fields_needed if f in ("path_angle", "path_rate", "obstacle")]
        self.history = {f: [] for f in self._record}
        self._pad = [0.0] * (form.n - 2)
        z = [0.0] * form.n
        self._ctx = Context(x_a=z, x_h=z, xh_dot=z, alpha=0.0, alpha_dot=0.0, u_c=z, u_h=z)
        self._tol = 0.0 if self.backend == "closed_form" else 10.0 * float(self.shield.tolerance)
        self._own_dt = form.options.get("dt")  # a sampled-data formulation's period must be the loop's

    # -- what other parts read --------------------------------------------------

    @property
    def K(self) -> float:
        """Gain of Definition 1 (1/s)."""
        return float(self.formulation.K if self.formulation is not None else self._legacy.K)

    @property
    def C(self) -> float:
        """Gain of Definition 1 (m^2/s)."""
        return float(self.formulation.C if self.formulation is not None else self._legacy.C)

    @property
    def statuses(self) -> dict[str, int]:
        """Shield steps per :class:`~hcbf_qp.qp.Status` value since the last :meth:`reset`."""
        if self._legacy is not None:
            return dict(getattr(self._legacy, "statuses", {}) or {})
        return {k.value: v for k, v in self._counts.items()}

    @property
    def law(self) -> Any:
        """The old region-law interface (:mod:`hcbf_qp.sim.region_law`) of what this controller steps.

        For the circle's fast step a ``CircleClosedForm`` with the formulation's parameters;
        otherwise a view of this controller's shield, statistics and :meth:`excursion`. Prefer
        :attr:`formulation` and the controller itself.
        """
        if self._legacy is not None:
            return self._legacy
        if self._view is None:
            from .region_law import _legacy_view

            self._view = _legacy_view(self)
        return self._view

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        """Distance outside the region (m, ``<= 0`` inside), vectorised over a run's N steps.

        For a formulation whose region depends on the task's context (a region rotated to the
        path tangent) the rows must be the steps since the last :meth:`reset`, in order (as the
        simulator's log is).

        Parameters
        ----------
        x_a, x_h : array_like, shape (N, 2)
            Vehicle positions and region centres (m).
        alpha : array_like, shape (N,)
            Region sizes (m).
        """
        if self._legacy is not None:
            return np.asarray(self._legacy.excursion(x_a, x_h, alpha), dtype=float)
        form = cast(Formulation, self.formulation)  # not None without a legacy law
        if self.shield is None:
            return form.fast_excursion(x_a, x_h, alpha)
        xa = as_array("x_a", x_a, (None, 2))
        N = xa.shape[0]
        xh = as_array("x_h", x_h, (N, 2))
        al = as_array("alpha", alpha, (N,))
        if self._pad:
            zeros = np.zeros((N, len(self._pad)))
            xa = np.hstack([xa, zeros])
            xh = np.hstack([xh, zeros])
        extra = {}
        for f in form.fields_needed:
            if f not in self.history:
                continue
            rec = self.history[f]
            if len(rec) != N:
                raise InvalidInputError(
                    "x_a",
                    f"{N} states",
                    f"the {len(rec)} steps this controller ran since its last reset (its region depends "
                    f"on the recorded {f})",
                )
            extra[f] = np.asarray(rec, dtype=float)
        return np.asarray(form.excursion(xa, xh, al, **extra), dtype=float)

    # -- the run ------------------------------------------------------------------

    def bind(self, step: Any) -> None:
        """Drive this controller from ``step``: the task's context comes from it.

        Called by :class:`~hcbf_qp.sim.loop.PilotStep` when it is built (so :func:`simulate
        <hcbf_qp.sim.loop.simulate>`, :func:`~hcbf_qp.sim.loop.replay` and the bench bind it).

        Parameters
        ----------
        step : PilotStep
            Its ``scenario``, ``dt``, and per step ``n`` and ``t_trigger``.
        """
        form = self.formulation
        if form is None or self.shield is None:
            return
        needs = form.needs
        self._task = TaskContext(step, path="path" in needs, obstacle="obstacle" in needs)

    def _reset_law(self, dt: float) -> None:
        own = self._own_dt
        if own is not None and abs(float(own) - dt) > 1e-12 * dt:
            raise InvalidInputError(
                "dt", dt, f"the period of formulation {self.formulation.name!r}, dt = {own!r} s"  # type: ignore[union-attr]
            )
        if self._needs_task and self._task is None:
            raise InvalidInputError(
                "controller",
                self,
                "a controller driven by a PilotStep (simulate, replay and the bench bind it: "
                "Proposed.bind)",
                f"formulation {self.formulation.name!r} needs the task's path or obstacle",  # type: ignore[union-attr]
            )
        if self._task is not None:
            self._task.reset()
        self._counts = {}
        self.times = []
        self.history = {f: [] for f in self._record}

    def reset(self, alpha0: float, dt: float) -> None:
        r"""Start a run with :math:`\beta = \alpha_0` (the statistics and recorded context start over).

        Parameters
        ----------
        alpha0 : float
            Initial radius (m).
        dt : float
            Control step (s).

        Raises
        ------
        InvalidInputError
            ``dt`` is not a sampled-data formulation's own period, or the formulation needs the
            task's context and no :class:`~hcbf_qp.sim.loop.PilotStep` drives the controller.
        """
        self._dt = as_float("dt", dt, positive=True)
        self.beta = min(max(float(alpha0), 0.0), self.alpha_max)
        if self._law_reset is not None:
            self._law_reset(self._dt)

    def _fast_law(
        self, x_a: list[float], x_h: list[float], xh_dot: list[float], alpha: float, alpha_dot: float,
        u_c: list[float],
    ) -> tuple[list[float], bool]:
        ctx = self._ctx
        ctx.x_a = x_a
        ctx.x_h = x_h
        ctx.xh_dot = xh_dot
        ctx.alpha = alpha
        ctx.alpha_dot = alpha_dot
        ctx.u_c = u_c
        return self._fast(ctx)

    def _timed_fast_law(
        self, x_a: list[float], x_h: list[float], xh_dot: list[float], alpha: float, alpha_dot: float,
        u_c: list[float],
    ) -> tuple[list[float], bool]:
        t0 = perf_counter()  # the context's writes are timed with the law, as a region law's call is
        out = self._fast_law(x_a, x_h, xh_dot, alpha, alpha_dot, u_c)
        self.times.append(perf_counter() - t0)
        return out

    def _shield_law(
        self, x_a: list[float], x_h: list[float], xh_dot: list[float], alpha: float, alpha_dot: float,
        u_c: list[float],
    ) -> tuple[list[float], bool]:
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
        task = self._task
        if task is not None:
            task.fill(ctx)
            if pad and ctx.obstacle is not None and len(ctx.obstacle) == 2:
                ctx.obstacle = [*ctx.obstacle, *pad]
                ctx.obstacle_velocity = [*ctx.obstacle_velocity, *pad]  # type: ignore[misc]
        form = self.formulation
        p, r = form.params(ctx)  # type: ignore[union-attr]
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
        return ub, active

    def step(
        self, x_a: list[float], x_h: list[float], u_h: list[float], u_c: list[float], alpha: float
    ) -> tuple[float, float, float, float, bool, float, float]:
        r"""One control step: ``(u_a0, u_a1, u_b0, u_b1, active, beta, beta_dot)``, then advance beta.

        Parameters
        ----------
        x_a, x_h : list of float
            Vehicle and region centre (m).
        u_h : list of float
            The human's input :math:`u_h = \dot x_h` (m/s).
        u_c : list of float
            The F-AC input (m/s).
        alpha : float
            The gripper's radius (m).
        """
        beta = self.beta
        if self.boundary_gain is None:  # the circle: the paper's limit
            bdot = paper.limited_beta_rate(
                alpha,
                beta,
                self.eps,
                x_a,
                x_h,
                u_h,
                v_max=self._v_lim,
                rule=self.rate_limit,
                allow_growth=self.allow_growth,
            )
        else:  # a non-circular region: the shape-aware conservative limit
            bdot = limited_rate(
                alpha, beta, self.eps, x_a, x_h, u_h, v_max=self._v_lim, gain=self.boundary_gain,
                allow_growth=self.allow_growth,
            )
        ub, active = self._law(x_a, x_h, u_h, beta, bdot, u_c)
        ub0 = ub[0]
        ub1 = ub[1]
        nb = beta + self._dt * bdot
        am = self.alpha_max
        self.beta = 0.0 if nb < 0.0 else (am if nb > am else nb)
        ua0 = u_c[0] + ub0
        ua1 = u_c[1] + ub1
        vm = self.v_max
        if active and self.saturation == "priority" and ua0 * ua0 + ua1 * ua1 > vm * vm:
            ua0, ua1 = _priority_saturate(ua0, ua1, ub0, ub1, vm)
        return ua0, ua1, ub0, ub1, active, beta, bdot

    def __repr__(self) -> str:
        what = repr(self._legacy) if self._legacy is not None else repr(self.formulation)
        return f"Proposed({what}, backend={self.backend!r})"


def _is_region_law(obj: Any) -> bool:
    """An object of the deprecated region-law protocol (not a formulation spec)."""
    if isinstance(obj, (str, Formulation)) or inspect.isclass(obj):
        return False
    return callable(obj) and hasattr(obj, "excursion") and hasattr(obj, "alpha_max")


def _priority_saturate(ua0: float, ua1: float, ub0: float, ub1: float, vm: float) -> tuple[float, float]:
    """Bring ``u_a`` within ``|u| <= vm`` keeping its component along ``u_b`` (up to ``vm``)."""
    nb = math.sqrt(ub0 * ub0 + ub1 * ub1)
    if nb == 0.0:
        sp = math.sqrt(ua0 * ua0 + ua1 * ua1)
        return ua0 * vm / sp, ua1 * vm / sp
    n0 = ub0 / nb
    n1 = ub1 / nb
    r = ua0 * n0 + ua1 * n1
    if abs(r) >= vm:
        r = math.copysign(vm, r)
        return r * n0, r * n1
    t0 = ua0 - r * n0
    t1 = ua1 - r * n1
    tn = math.sqrt(t0 * t0 + t1 * t1)
    tmax = math.sqrt(vm * vm - r * r)
    if tn > tmax:
        t0 *= tmax / tn
        t1 *= tmax / tn
    return r * n0 + t0, r * n1 + t1


class _NoRegion:
    """A controller without a region: the vehicle follows one of the two inputs as it is."""

    name = ""
    has_region = False
    follows = "u_h"  # or "u_c"

    def reset(self, alpha0: float, dt: float) -> None:
        """Start a run (stateless).

        Parameters
        ----------
        alpha0 : float
            Initial radius (m); unused (no region).
        dt : float
            Control step (s); unused.
        """

    def step(
        self, x_a: list[float], x_h: list[float], u_h: list[float], u_c: list[float], alpha: float
    ) -> tuple[float, float, float, float, bool, float, float]:
        r"""``(u0, u1, 0, 0, False, alpha, 0)`` with ``u`` the followed input.

        Parameters
        ----------
        x_a, x_h : list of float
            Vehicle and region centre (m); unused.
        u_h : list of float
            The human's input, the guided stick's :math:`K_{joy}\phi` (m/s).
        u_c : list of float
            The F-AC input (m/s).
        alpha : float
            The gripper's radius (m), passed through as ``beta``.
        """
        u = u_h if self.follows == "u_h" else u_c
        return u[0], u[1], 0.0, 0.0, False, alpha, 0.0


class SimpleHSC(_NoRegion):
    """Simple haptic shared control: the vehicle follows the guided stick, :math:`u_a = u_h`."""

    name = "simple_hsc"
    follows = "u_h"


class Automation(_NoRegion):
    """The automation alone: :math:`u_a = u_c` (the stick and gripper are ignored)."""

    name = "automation"
    follows = "u_c"


def make_controller(
    name: str,
    *,
    formulation: Any = "circle",
    backend: str = "auto",
    rate_limit: str = "derived",
    eps: float = 0.1,
    v_max: float = 2.0,
    **law_params: Any,
) -> Proposed | SimpleHSC | Automation:
    r"""Build a controller by name (``"proposed"``, ``"simple_hsc"``, ``"automation"``).

    For ``"proposed"``: ``Proposed(formulation, backend, options=law_params, ...)``; the other
    controllers take no parameters.

    Parameters
    ----------
    name : {"proposed", "simple_hsc", "automation"}
        The controller.
    formulation : str, Formulation subclass or Formulation
        Region formulation of the proposed controller (as :class:`Proposed`), default the
        paper's ``"circle"``.
    backend : str
        Its backend (as :class:`Proposed`), default ``"auto"``: for the circle its fast step,
        the paper's closed form.
    rate_limit : {"derived", "as_printed"}
        The contraction-limit rule (:func:`hcbf_qp.paper.contraction_limit`).
    eps : float
        Time constant of the radius filter :math:`\beta' = (\alpha - \beta)/\epsilon` (s).
    v_max : float
        The vehicle's top speed (m/s).
    **law_params
        ``K``, ``C``, ``alpha_max`` and the formulation's options; an unknown name raises
        :class:`~hcbf_qp.errors.UnknownNameError`.
    """
    check_choice("name", name, CONTROLLERS)
    if law_params and name != "proposed":
        raise InvalidInputError("law_params", sorted(law_params), f"no region-law parameters for {name!r}")
    if name != "proposed":
        return SimpleHSC() if name == "simple_hsc" else Automation()
    from . import region_law

    key = (formulation, backend) if isinstance(formulation, str) and isinstance(backend, str) else None
    if key is not None and key in region_law._REGISTRY and key != ("circle", "closed_form"):
        # a pair registered through the deprecated register_region_law: built as before
        law = region_law.make_region_law(formulation, backend, **law_params)
        return Proposed(law, eps=eps, rate_limit=rate_limit, v_max=v_max)
    return Proposed(formulation, backend, options=law_params, eps=eps, rate_limit=rate_limit, v_max=v_max)

r"""What drives the vehicle: the proposed method, simple HSC, or the automation alone.

* :class:`Proposed` (the paper's method). The gripper's radius :math:`\alpha` is
  low-passed and its contraction rate-limited,

  .. math:: \dot\beta = \max\bigl((\alpha - \beta)/\epsilon,\ -c\bigr),

  with :math:`c` from :func:`hcbf_qp.paper.limited_beta_rate` (rule ``"derived"`` by
  default, ``"as_printed"`` selectable), and :math:`\beta, \dot\beta` replace
  :math:`\alpha, \dot\alpha` in the region law: :math:`u_a = u_c + u_b`. The centre moves
  with the stick, :math:`\dot x_h = u_h`, and the law is given :math:`\dot x_h = u_h`.
  A law whose region is not the circle declares its ``boundary_gain`` :math:`\kappa` (its
  boundary moves at up to :math:`\kappa|\dot\beta|`; ``None`` or absent: the circle); then
  :math:`c` is the conservative
  :math:`\max(0, v_{max} - \|\dot x_h\|)/\kappa` (:func:`hcbf_qp.formulation.limited_rate`).
  A law that limits the input declares ``speed_limit`` (the speed it guarantees in every
  direction, m/s), which replaces ``v_max`` in the limit when smaller. A law with a
  ``reset(dt)`` method is reset at the start of every run.
* :class:`SimpleHSC` (the paper's baseline): :math:`u_a = u_h`; the stick is guided
  toward :math:`u_c` by the HSC torque (in :mod:`hcbf_qp.sim.joystick`).
* :class:`Automation` (F-AC alone): :math:`u_a = u_c`, the stick ignored.

The vehicle's top speed (``Scenario.v_max``) is applied by the loop to every :math:`u_a`.
"""

from __future__ import annotations

import math

from .. import paper
from .._validate import as_float, check_choice
from ..errors import InvalidInputError
from ..formulation import limited_rate
from .region_law import RegionLaw, make_region_law

__all__ = ["CONTROLLERS", "SATURATIONS", "Automation", "Proposed", "SimpleHSC", "make_controller"]

CONTROLLERS: tuple[str, ...] = ("proposed", "simple_hsc", "automation")
SATURATIONS: tuple[str, ...] = ("priority", "scale")


class Proposed:
    r"""The proposed controller: F-AC inside the operator's region, HSC outside.

    Parameters
    ----------
    region_law : RegionLaw, optional
        Default ``make_region_law("circle", "closed_form")``.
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
    """

    name = "proposed"
    has_region = True

    def __init__(
        self,
        region_law: RegionLaw | None = None,
        *,
        eps: float = 0.1,
        rate_limit: str = "derived",
        v_max: float = 2.0,
        allow_growth: bool = False,
        saturation: str = "priority",
    ) -> None:
        self.law = region_law if region_law is not None else make_region_law()
        gain = getattr(self.law, "boundary_gain", None)
        self.boundary_gain = None if gain is None else as_float("boundary_gain", gain, positive=True)
        self._law_reset = getattr(self.law, "reset", None)
        self._speed_limit = getattr(self.law, "speed_limit", None)
        self.saturation = check_choice("saturation", saturation, SATURATIONS)
        self.eps = as_float("eps", eps, positive=True)
        self.rate_limit = check_choice("rate_limit", rate_limit, paper.CONTRACTION_RULES)
        self.v_max = as_float("v_max", v_max, positive=True)
        self._v_lim = self.v_max  # the speed the contraction limit counts on
        if self._speed_limit is not None:  # the law limits the input: count on no more than it
            self._v_lim = min(self.v_max, as_float("speed_limit", self._speed_limit, positive=True))
        self.allow_growth = bool(allow_growth)
        self.alpha_max = self.law.alpha_max
        self.beta = 0.0
        self._dt = 0.0

    def reset(self, alpha0: float, dt: float) -> None:
        r"""Start a run with :math:`\beta = \alpha_0`; the region law's ``reset(dt)`` if it has one.

        Parameters
        ----------
        alpha0 : float
            Initial radius (m).
        dt : float
            Control step (s).
        """
        self.beta = min(max(float(alpha0), 0.0), self.alpha_max)
        self._dt = float(dt)
        if self._law_reset is not None:
            self._law_reset(self._dt)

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
        (ub0, ub1), active = self.law(x_a, x_h, u_h, beta, bdot, u_c)
        nb = beta + self._dt * bdot
        am = self.alpha_max
        self.beta = 0.0 if nb < 0.0 else (am if nb > am else nb)
        ua0 = u_c[0] + ub0
        ua1 = u_c[1] + ub1
        vm = self.v_max
        if active and self.saturation == "priority" and ua0 * ua0 + ua1 * ua1 > vm * vm:
            ua0, ua1 = _priority_saturate(ua0, ua1, ub0, ub1, vm)
        return ua0, ua1, ub0, ub1, active, beta, bdot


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
    formulation: str = "circle",
    backend: str = "closed_form",
    rate_limit: str = "derived",
    eps: float = 0.1,
    v_max: float = 2.0,
    **law_params: float,
) -> Proposed | SimpleHSC | Automation:
    r"""Build a controller by name (``"proposed"``, ``"simple_hsc"``, ``"automation"``).

    For ``"proposed"`` the region law is ``make_region_law(formulation, backend,
    **law_params)``; the other controllers take no parameters.

    Parameters
    ----------
    name : {"proposed", "simple_hsc", "automation"}
        The controller.
    formulation : str
        Region formulation of the proposed controller (:func:`make_region_law`), default the
        paper's ``"circle"``.
    backend : str
        Its backend, default ``"closed_form"``.
    rate_limit : {"derived", "as_printed"}
        The contraction-limit rule (:func:`hcbf_qp.paper.contraction_limit`).
    eps : float
        Time constant of the radius filter :math:`\beta' = (\alpha - \beta)/\epsilon` (s).
    v_max : float
        The vehicle's top speed (m/s).
    **law_params
        Parameters of the region law (e.g. ``K``, ``C``, ``alpha_max``); an unknown name
        raises :class:`~hcbf_qp.errors.UnknownNameError`.
    """
    check_choice("name", name, CONTROLLERS)
    if law_params and name != "proposed":
        raise InvalidInputError("law_params", sorted(law_params), f"no region-law parameters for {name!r}")
    if name == "proposed":
        return Proposed(
            make_region_law(formulation, backend, **law_params), eps=eps, rate_limit=rate_limit, v_max=v_max
        )
    return SimpleHSC() if name == "simple_hsc" else Automation()

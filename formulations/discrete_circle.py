r"""A discrete-time CBF for the paper's circle (Agrawal & Sreenath 2017), exact at the sample period.

With :math:`h = \alpha - \|x_a - x_h\|` (m; the signed depth inside the circle) and the
single integrator held over one sample :math:`\Delta t`, the condition

.. math::

    h_{k+1} \ge (1 - \gamma_\pm\Delta t)\,h_k,\qquad
    h_{k+1} = \alpha_{k+1} - \|x_{a,k} + \Delta t\,u - x_{h,k+1}\|,

with the region moved along its rates over the step, :math:`x_{h,k+1} = x_{h,k} + \Delta t\,\dot x_h`
and :math:`\alpha_{k+1} = \mathrm{clip}(\alpha_k + \Delta t\,\dot\alpha, 0, \alpha_{max})`, is the
ball :math:`\|u - c\| \le R` in the applied input,

.. math::

    c = \dot x_h - \frac{x_a - x_h}{\Delta t},\qquad
    R = \frac{\alpha_{k+1} - (1 - \gamma_\pm\Delta t)\,h_k}{\Delta t},

(:mod:`hcbf_qp.discrete`). The shield is the min-norm correction of :math:`u_c` under this ball
and the vehicle's speed disk :math:`\|u_c + u_b\| \le v`: the projection onto two balls, solved
exactly in closed form (or as an SOCP through Clarabel, the cross-check). :math:`\gamma_+`
(``gamma``) applies inside (:math:`h_k \ge 0`: how fast the vehicle may approach the boundary),
:math:`\gamma_-` (``gamma_out``) outside (how fast it is brought back: with :math:`\alpha = 0`
the offset to :math:`x_h` shrinks by the factor :math:`1 - \gamma_-\Delta t` per sample, never
crossing it). When the ball is out of reach within the speed limit (a fast squeeze with the
vehicle near the centre, a vehicle far outside) the shield applies the best reachable input, full
speed towards the next centre, with status ``RELAXED``.

What it guarantees, exactly (rounding aside), for a moving, resizing region:

* if the region's centre and size move over the step as their rates say (held over the step, as
  both simulators integrate them; the size clipped to :math:`[0, \alpha_{max}]`), every step from
  inside (:math:`h_k \ge 0`) that is not ``RELAXED`` ends inside: :math:`h_{k+1} \ge
  (1 - \gamma_+\Delta t)h_k \ge 0`;
* under the sampled contraction limit :math:`-\dot\alpha \le \max(0, v - \|\dot x_h\|)` (the
  conservative limit, which this formulation selects through ``boundary_gain = 1``), a
  ``RELAXED`` step from inside ends inside too: the best reachable distance to the next centre is
  :math:`\max(0, \|e_k - \Delta t\dot x_h\| - \Delta t v) \le \alpha_k + \Delta t\|\dot x_h\| -
  \Delta t v \le \alpha_{k+1}`; so the vehicle never leaves the region at a sample. (Under the
  paper's derived limit the best reachable distance may exceed :math:`\alpha_{k+1}` by up to
  :math:`\Delta t^2\|\dot x_{h\perp}\|^2/(2(\|e_k\| - \Delta t\|\dot x_h\|))`: second order, the
  tangential motion of the centre.)
* If the rates change during the step (a centre accelerating at up to :math:`a_h`, a size at
  :math:`\ddot\alpha`), the prediction of the next centre and size misses by at most
  :math:`\tfrac12\Delta t^2(a_h + |\ddot\alpha|)` (2 um per 1 m/s^2 at 2 ms), and so does the
  next sample: an inner margin of that size (subtract it from :math:`\rho`) restores the
  guarantee.

Between samples the vehicle moves on a straight line and the region's centre too, with its radius
changing linearly; since :math:`\|x_a(t) - x_h(t)\|` is convex in time and :math:`\alpha(t)` is
linear, :math:`h(t)` is concave on the step, so :math:`h_k, h_{k+1} \ge 0` gives
:math:`h(t) \ge 0` throughout: no exit between samples either.

Parameters: ``alpha_max`` (m; ``K`` and ``C`` are not used); options ``dt`` (s, the sample period,
default the paper's 2 ms; must match the loop's), ``gamma`` (1/s, default 5), ``gamma_out``
(1/s, default 50; both at most :math:`1/\Delta t`), ``speed_limit`` (m/s, default 2, the pilot's
top speed; ``inf`` for none).

When it helps: a controller that runs at the paper's 2 ms and must keep the vehicle inside at
every sample (no leak of one step of relative motion), and settle on :math:`x_h` when the operator
takes over (:math:`\alpha = 0`) instead of chattering around it.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from hcbf_qp.formulations._ball import SampledBallFormulation

from hcbf_qp.discrete import BALL_BACKENDS, BallShield
from hcbf_qp.errors import OutOfRangeError
from hcbf_qp.formulation import circle_excursion, option_float

_ROUNDING = 1e-12
"""An inner margin (m) that absorbs the rounding of ``x + dt u`` (a vehicle placed on the ball's edge)."""


def _h_disc(x: Any, x_h: Any, alpha: Any) -> Any:
    import casadi as ca

    return alpha**2 - ca.sumsqr(x_h - x)


class DiscreteCircle(SampledBallFormulation):
    """A discrete-time CBF h_{k+1} >= (1 - gamma dt) h_k on the paper's circle, a ball in u solved exactly."""

    name = "discrete_circle"
    defaults: ClassVar[dict[str, Any]] = {"dt": 0.002, "gamma": 5.0, "gamma_out": 50.0, "speed_limit": 2.0}
    ball_backends = BALL_BACKENDS  # closed_form (exact reduction) and clarabel_socp (SOCP)

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``dt > 0``; ``0 < gamma, gamma_out <= 1/dt``; ``speed_limit > 0`` (``inf``: none).

        Parameters
        ----------
        options : dict
            The defaults updated with the caller's options.
        """
        options = super().validate(options)
        dt = options["dt"]
        for k in ("gamma", "gamma_out"):
            g = option_float(k, options[k], positive=True)
            if g * dt > 1.0:
                raise OutOfRangeError(k, g, f"a rate <= 1/dt = {1.0 / dt:g} /s (a decay factor in [0, 1))")
            options[k] = g
        return options

    def barriers(self) -> list[Any]:
        r"""The continuous counterpart :math:`\alpha^2 - s` (a zeroing row; only for derivative checks)."""
        from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier

        h = SymbolicBarrier(_h_disc, self.dynamics, {"x_h": self.n, "alpha": 1}, name=self.name)
        return [ZeroingBarrier(h, self.options["gamma"])]

    def make_shield(self, backend: str) -> BallShield:
        """The ball shield (:class:`hcbf_qp.discrete.BallShield`) of :meth:`ball`.

        Parameters
        ----------
        backend : str
            ``"closed_form"`` or ``"clarabel_socp"``.
        """
        return BallShield(self.ball, m=self.n, n=self.n, speed_limit=self.options["speed_limit"],
                          backend=backend, name=self.name)

    def ball(self, x: list[float], u_c: list[float], params: Any, rates: Any) -> tuple[list[float], float]:
        r"""The condition's centre :math:`c` (m/s) and radius :math:`R` (m/s) at one step.

        Parameters
        ----------
        x : list of float
            The vehicle :math:`x_a` (m).
        u_c : list of float
            The F-AC input (unused: the ball does not depend on it).
        params : mapping
            ``x_h`` (m), ``alpha`` (m).
        rates : mapping
            ``x_h`` (m/s), ``alpha`` (m/s).
        """
        o = self.options
        dt = o["dt"]
        xh = params["x_h"]
        vh = rates["x_h"]
        al = float(params["alpha"])
        ad = float(rates["alpha"])
        e = [a - b for a, b in zip(x, xh)]
        d = math.sqrt(sum(v * v for v in e))
        h = al - d
        a1 = min(max(al + dt * ad, 0.0), self.alpha_max)
        g = o["gamma"] if h >= 0.0 else o["gamma_out"]
        rho = a1 - (1.0 - g * dt) * h - _ROUNDING
        c = [float(v) - ek / dt for v, ek in zip(vh, e)]
        return c, rho / dt

    def excursion(self, x_a: Any, x_h: Any, alpha: Any, **fields: Any) -> Any:
        r""":math:`\|x_a - x_h\| - \alpha` (m): the circle."""
        return circle_excursion(x_a, x_h, alpha)


FORMULATION = DiscreteCircle

r"""The paper's law, its sampled step capped: inside the next region, outside converging without overshoot.

Inside the region (:math:`l > 0`) the correction is eqs. 6-10 (:func:`hcbf_qp.paper.proposed_law`),
unchanged wherever its step keeps the next sample inside the next region; otherwise the least change
of the paper's applied input :math:`u_p = u_c + u_b^{paper}` that does. Outside (:math:`l \le 0`,
:math:`B = s = d^2`, :math:`d = \|x_a - x_h\|`) the paper's law brings the vehicle to :math:`x_h`
at the rate of eq. 13,

.. math::

    \dot B = I + L_gB\,u_b = \begin{cases} Q - J & I > Q\\ I & I \le Q\end{cases},\qquad
    \dot d_{paper} = \frac{\dot B}{2d},

which near :math:`x_h` grows without bound while :math:`d \to 0` (:math:`J \ge |I|`): within one
2 ms step of relative motion the continuous correction crosses :math:`x_h` and comes back, every
step (the +-1.5 m/s chatter of Fig. 6 in manual mode, :math:`\alpha = 0`). Here the paper's rate
is applied to the *next sample*, capped at full convergence. Both branches are one ball in
:math:`u` (:mod:`hcbf_qp.discrete`), :math:`\|x_{a,k+1} - x_{h,k+1}\| \le \rho`, with

.. math::

    \rho = \alpha_{k+1}\ (l > 0),\qquad
    \rho = \max\bigl(0,\ \min(d_k + \Delta t\,\dot d_{paper},\
    d_k + \alpha_{k+1} - \alpha_k)\bigr)\ (l \le 0),

and :math:`u = ` the projection of :math:`u_p` onto that ball and the speed disk
:math:`\|u\| \le v` (beyond reach: full speed towards the next centre, status ``RELAXED``).

What changes against eqs. 9-10: outside, :math:`u_b` is no longer the multiple of
:math:`L_gB^\top` of eq. 9 with :math:`J` of eq. 10 but the least change of it that makes the
*sampled* distance to :math:`x_h` shrink as eq. 13 says, never below zero (when
:math:`\Delta t\,|\dot d_{paper}| \ge d_k` the vehicle lands on :math:`x_{h,k+1}` instead of
passing it) and never falling further behind a contracting boundary. Why it keeps the paper's
intent: the proof of eq. 13 asks only that :math:`B` decrease, so that the state converges to the
human's point when the region is gone; the sampled branch decreases :math:`B` at the paper's rate
whenever that is reachable, reaches :math:`B = 0` in finite time, and then holds :math:`x_a = x_h`
(:math:`u_a = \dot x_h`: the vehicle follows the operator exactly, which is what manual mode
means), where the continuous branch chatters. Like ``discrete_circle`` it declares
``boundary_gain = 1`` (the conservative contraction limit), under which the inside cap is always
reachable within the speed limit.

Parameters: ``K``, ``C``, ``alpha_max`` as the circle; options ``dt`` (s, default 2 ms),
``speed_limit`` (m/s, default 2; ``inf`` for none).

When it helps: the paper's law and its feel inside, no leak of one step at the boundary, and a
calm manual mode: with :math:`\alpha = 0` the vehicle settles on :math:`x_h` instead of chattering
at 500 Hz.
"""

from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import numpy as np
from hcbf_qp.formulations._ball import SampledBallFormulation

from hcbf_qp import paper, region
from hcbf_qp.discrete import BallShield


class _NoOvershootShield:
    """The paper's closed form inside; the sampled ball projection outside."""

    def __init__(self, form: CircleNoOvershoot) -> None:
        self.form = form
        self.name = form.name
        self.m = self.n = form.n
        self.backend_name = "closed_form"
        self.tolerance = 1e-12
        self._last_rho = 0.0
        self._ball = BallShield(self._ball_fn, m=form.n, n=form.n, speed_limit=form.options["speed_limit"],
                                name=form.name)

    def _ball_fn(self, x: Any, u_c: Any, params: Any, rates: Any) -> tuple[list[float], float]:
        dt = self.form.options["dt"]
        e = [a - b for a, b in zip(x, params["x_h"])]
        return [float(v) - ek / dt for v, ek in zip(rates["x_h"], e)], self._last_rho / dt

    def step(self, x: Any, u_c: Any, params: Any = None, rates: Any = None, *, u_h: Any = None) -> Any:
        """One control step (see the module docstring).

        Parameters
        ----------
        x : sequence of float
            The vehicle (m).
        u_c : sequence of float
            The F-AC input (m/s).
        params, rates : mapping
            ``x_h``, ``alpha`` and their rates.
        u_h : sequence of float, optional
            Unused.
        """
        t0 = time.perf_counter()
        f = self.form
        r = paper.proposed_law(
            x_a=x, x_h=params["x_h"], alpha=params["alpha"], alpha_dot=rates["alpha"], xh_dot=rates["x_h"],
            u_c=u_c, K=f.K, C=f.C, alpha_max=f.alpha_max,
        )
        dt = f.options["dt"]
        al = float(params["alpha"])
        a1 = min(max(al + dt * float(rates["alpha"]), 0.0), f.alpha_max)
        if r.l > 0.0:  # inside: the next sample inside the next region
            self._last_rho = a1
        else:
            d = math.sqrt(r.s)
            if d > 0.0:  # outside D = 1: B' of the paper's closed loop, dd/dt = B'/(2d)
                bdot = r.i + float(np.dot(r.w, r.u_b))
                # at the paper's rate, never crossing x_h, and never falling further behind the boundary
                self._last_rho = max(0.0, min(d + dt * bdot / (2.0 * d), d + (a1 - al)))
            else:
                self._last_rho = 0.0
        self._last_rho = max(0.0, self._last_rho - 1e-12)  # absorbs the rounding of x + dt u
        ua = [a + b for a, b in zip(u_c, r.u_b.tolist())]
        sol = self._ball.step(x, ua, params, rates)  # the least change of the paper's u_a
        sol.u_b = sol.u_b + r.u_b
        if r.intervenes and not sol.active_rows:
            sol.active_rows = ("region",)
        sol.total_time = time.perf_counter() - t0
        return sol


class CircleNoOvershoot(SampledBallFormulation):
    """The paper's circle law with an outside branch that converges to x_h without crossing it in a step."""

    name = "circle_no_overshoot"
    defaults: ClassVar[dict[str, Any]] = {"dt": 0.002, "speed_limit": 2.0}

    def barriers(self) -> list[Any]:
        """The paper's row on the circle (its inside branch; used by derivative checks)."""
        return [self.region_law(region.circle(self.dynamics, name=self.name))]

    def make_shield(self, backend: str) -> Any:
        """The two-branch shield (the paper's closed form, then the ball projection).

        Parameters
        ----------
        backend : str
            ``"closed_form"``.
        """
        return _NoOvershootShield(self)


FORMULATION = CircleNoOvershoot

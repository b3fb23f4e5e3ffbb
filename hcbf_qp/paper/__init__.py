r"""The paper's laws, exactly: the reference implementation of hcbf-qp.

Sato & Wada, *Human-Centered Cooperative Control Coupling Autonomous and Haptic
Shared Control via Control Barrier Function*, IFAC 2025 (arXiv 2511.19869).
Plain numpy and Python floats; no CasADi. Every other route of the package
(symbolic barriers, QP backends) is checked against this module.

Notation (SI units: positions in m, velocities in m/s, radii in m)
-------------------------------------------------------------------
Vehicle :math:`\dot x_a = f(x_a) + g(x_a)(u_c + u_b)`, desired point
:math:`x_h`, region radius :math:`\alpha`, and

.. math::

    e = x_h - x_a,\qquad s = e^\top e,\qquad l = \alpha^2 - s \quad\text{(eq. 7)}

.. math::

    B = \begin{cases} s^3 / l^2 & l > 0 \text{ (inside)}\\ s & l \le 0 \text{ (outside)}
        \end{cases}\quad\text{(eq. 6)}

.. math::

    I &= L_f B + L_g B\,u_c + \tfrac{\partial B}{\partial x_h}\dot x_h,\\
    Q &= \operatorname{sign}(l)\,\tfrac{\alpha}{\alpha_{max}}(K B + C)
         - \tfrac{\partial B}{\partial \alpha}\dot\alpha \quad\text{(eq. 8)}\\
    J &= \max\bigl(0, -\operatorname{sign}(l)\sqrt{I^2 + \|L_g B\|^4}\bigr)
         \quad\text{(eq. 10)}\\
    u_b &= \begin{cases} -\dfrac{I + J - Q}{L_g B\, L_g B^\top} L_g B^\top & I > Q\\
           0 & I \le Q\end{cases}\quad\text{(eq. 9)}

The scaled form
---------------
Inside, :math:`dB/ds = D = r^2(3 + 2r)` with :math:`r = s/l`, and every term of
:math:`I` and :math:`Q` carries the factor :math:`D`, which grows like
:math:`1/l^3` as the vehicle nears the boundary (and :math:`B` like
:math:`1/l^2`). This module therefore computes the *scaled* quantities

.. math::

    w = -2 g^\top e = L_g B^\top / D,\qquad
    i = I / D = 2 e^\top(\dot x_h - f) + w^\top u_c,

.. math::

    q = Q / D = \tfrac{\alpha}{\alpha_{max}}\bigl(K\, l\, t + C / D\bigr)
        + 4 \alpha \dot\alpha\, t,\qquad t = \frac{r}{3 + 2r} \in (0, \tfrac12]

(outside :math:`D = 1`), decides activity by :math:`i > q` (equivalent to
:math:`I > Q` because :math:`D > 0`) and forms
:math:`u_b = -(i + j - q)\, w / (w^\top w)`, in which :math:`D` cancels. As
:math:`l \to 0^+`, :math:`t \to 1/2` and :math:`q \to 2\alpha\dot\alpha`
(plus a vanishing term): ``u_b`` reaches its finite limit without overflow however
small ``l`` is. (With float64 positions, ``l`` cannot come closer to 0 than about
``2.2e-16 alpha^2`` by rounding, so ``l ~ 1e-200`` needs radii near 1e-100 m; at metre
scale the printed formulas evaluated naively still agree with the scaled form to about
4e-16 because ``D`` stays below about 1e48 there. The scaled form is what keeps every
scale exact and the reported ``B, I, Q`` from overflowing into NaN.) The unscaled ``B``,
``I``, ``Q``, ``J`` and ``L_g B`` are reported as properties; where they exceed float64 (for example
``B`` at ``l = 1e-200``) they saturate to ``inf`` with the correct sign, never
NaN.

Where float64 cannot carry the scaled form (``s`` or ``w.w`` outside :data:`SCALED_RANGE`,
``alpha^2`` overflowing so that ``l = inf``, the ratio ``r = s/l`` below 1e-150 so that ``D``
would leave the normal range, ``alpha / alpha_max`` or ``J`` underflowing, ``alpha^2``
underflowing at the centre), the law takes a 50-digit decimal path with an unbounded exponent:
the activity and ``u_b`` are then exact, and the reported ``B, I, Q, J, LgB, dB_dalpha`` of such a
state are its exact values rounded to float64 (``Q = 1`` at ``alpha = 1e300``, ``1e-100`` at
``x_h = 1e-200, alpha = 1e-100``), while ``l`` saturates to ``inf`` and ``scale`` may underflow to
0. Only a result that is itself not representable raises :class:`NumericalRangeError`.

Choices where the paper is ambiguous are listed in ``docs/paper-notes.md``;
the ones that change results have switches here (``activation``,
``sign_of_zero``, ``use_J``, and ``rule`` of :func:`contraction_limit`).

Modules
-------
Every name below is importable from :mod:`hcbf_qp.paper` itself (``paper.proposed_law``); the
package imports nothing of hcbf-qp but its base layer (errors, validation).

* :mod:`~hcbf_qp.paper.law` -- :func:`barrier`, :func:`proposed_law` (the 2-D fast path and the
  validating general path), :func:`human_assist_law`;
* :mod:`~hcbf_qp.paper.results` -- :class:`BarrierValue`, :class:`LawResult`,
  :class:`HumanAssistResult`;
* :mod:`~hcbf_qp.paper.extended` -- the 50-digit fallback;
* :mod:`~hcbf_qp.paper.batch` -- :func:`barrier_batch`, :func:`proposed_law_batch`, bit for bit
  the scalar law;
* :mod:`~hcbf_qp.paper.rates` -- :func:`beta_rate`, :func:`contraction_limit`,
  :func:`limited_beta_rate`;
* :mod:`~hcbf_qp.paper.ranges` -- :data:`SCALED_RANGE` and the saturating scalar helpers.
"""

from __future__ import annotations

from .batch import BarrierBatch, LawBatchResult, barrier_batch, proposed_law_batch
from .law import ACTIVATIONS, barrier, human_assist_law, proposed_law
from .law import Activation as Activation
from .ranges import SCALED_RANGE
from .rates import CONTRACTION_RULES, beta_rate, contraction_limit, limited_beta_rate
from .rates import ContractionRule as ContractionRule
from .results import BarrierValue, HumanAssistResult, LawResult

__all__ = [
    "ACTIVATIONS",
    "CONTRACTION_RULES",
    "SCALED_RANGE",
    "BarrierBatch",
    "BarrierValue",
    "HumanAssistResult",
    "LawBatchResult",
    "LawResult",
    "barrier",
    "barrier_batch",
    "beta_rate",
    "contraction_limit",
    "human_assist_law",
    "limited_beta_rate",
    "proposed_law",
    "proposed_law_batch",
]

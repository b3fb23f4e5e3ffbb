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

Modules
-------
Every public name below is importable from :mod:`hcbf_qp.formulation` itself.

* :mod:`~hcbf_qp.formulation.base` -- :class:`Context`, :class:`Formulation`, the option validators
  (:func:`option_pair`, :func:`option_bool`, :func:`option_float`, :func:`option_choice`);
* :mod:`~hcbf_qp.formulation.sources` -- :class:`Renamed`, :data:`FastZeroing`;
* :mod:`~hcbf_qp.formulation.geometry` -- :func:`circle_excursion`, :func:`box_excursion`,
  :func:`limited_rate`;
* :mod:`~hcbf_qp.formulation.loader` -- :func:`load_formulation`, :func:`make_formulation`,
  :func:`builtin_formulations`, :func:`available_formulations`, :func:`formulation_reference`;
* :mod:`~hcbf_qp.formulation.contexts` -- :func:`random_contexts`;
* :mod:`~hcbf_qp.formulation.checks` -- :func:`check_derivatives`, :func:`check_backends`,
  :func:`run_backends` and their results (the machinery of :mod:`hcbf_qp.crosscheck`, the one
  cross-check of any formulation).

The superellipse's geometry (:func:`superellipse_excursion`,
:func:`superellipse_min_curvature_radius`) lives with its formulation in
:mod:`hcbf_qp.formulations.superellipse`; the names here load it on first use (it imports CasADi).
"""

from __future__ import annotations

from typing import Any

from .base import (
    CONTEXT_GROUPS,
    PREFERRED_QP_BACKENDS,
    Context,
    Formulation,
    option_bool,
    option_choice,
    option_float,
    option_pair,
)
from .checks import (
    BackendCheck,
    BackendRun,
    DerivativeCheck,
    FormulationCheck,
    check_backends,
    check_derivatives,
    crosscheck_formulation,
    run_backends,
)
from .contexts import random_contexts
from .geometry import box_excursion, circle_excursion, limited_rate
from .loader import (
    ENTRY_POINT_GROUP,
    available_formulations,
    builtin_formulations,
    formulation_reference,
    load_formulation,
    make_formulation,
)
from .sources import FastZeroing, Renamed

__all__ = [
    "CONTEXT_GROUPS",
    "ENTRY_POINT_GROUP",
    "PREFERRED_QP_BACKENDS",
    "BackendCheck",
    "BackendRun",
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
    "formulation_reference",
    "limited_rate",
    "load_formulation",
    "make_formulation",
    "option_bool",
    "option_choice",
    "option_float",
    "option_pair",
    "random_contexts",
    "run_backends",
    "superellipse_excursion",
    "superellipse_min_curvature_radius",
]

_SUPERELLIPSE = frozenset({"superellipse_excursion", "superellipse_min_curvature_radius"})


def __getattr__(name: str) -> Any:
    if name in _SUPERELLIPSE:  # lazily: the superellipse's module imports CasADi
        from ..formulations import superellipse

        return getattr(superellipse, name)
    raise AttributeError(f"module 'hcbf_qp.formulation' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _SUPERELLIPSE)

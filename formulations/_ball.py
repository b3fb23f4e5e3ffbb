r"""What the sampled-ball formulations share: a shield of their own (no QP), a period, a speed limit.

``discrete_circle`` and ``circle_no_overshoot`` both turn a condition on the *next sample* of the
single integrator into a ball :math:`\|u - c\| \le R` in the input and solve it with
:class:`hcbf_qp.discrete.BallShield` under the vehicle's speed disk :math:`\|u\| \le v`. This
private module (its name starts with ``_``: not a formulation of its own) holds what they share:
the options ``dt`` and ``speed_limit`` and their checks, the conservative contraction limit
(``boundary_gain = 1``), the speed they guarantee, their backends and the shield's argument
checks, and the circle's parameters. Each subclass says what its ball is (:meth:`make_shield`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from hcbf_qp.discrete import check_period
from hcbf_qp.errors import OutOfRangeError, ShapeError, UnknownNameError
from hcbf_qp.formulation import Context, Formulation

__all__ = ["SampledBallFormulation"]


class SampledBallFormulation(Formulation):
    """A planar formulation whose shield is a ball projection at the sample period (not a QP).

    Subclasses set ``name``, ``defaults`` (with ``dt`` and ``speed_limit``), :attr:`ball_backends`
    and :meth:`make_shield`.
    """

    n = 2
    ball_backends: ClassVar[tuple[str, ...]] = ("closed_form",)
    """The backends of :meth:`make_shield`, the first the default."""

    def validate(self, options: dict[str, Any]) -> dict[str, Any]:
        """``dt > 0`` (s); ``speed_limit > 0`` (m/s; ``inf`` for none).

        Parameters
        ----------
        options : dict
            The defaults updated with the caller's options.
        """
        options["dt"] = check_period("dt", options["dt"])
        v = options["speed_limit"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(float(v)):
            raise ShapeError("speed_limit", v, "a speed (m/s) > 0, or inf for none")
        if not float(v) > 0.0:
            raise OutOfRangeError("speed_limit", v, "a speed > 0 (m/s), or inf for none")
        options["speed_limit"] = float(v)
        return options

    @property
    def boundary_gain(self) -> float:
        """1: the conservative contraction limit, under which a sampled step from inside stays feasible."""
        return 1.0

    def guaranteed_speed(self, v_max: float) -> float:
        """``min(v_max, speed_limit)`` (m/s).

        Parameters
        ----------
        v_max : float
            The vehicle's top speed (m/s).
        """
        return min(float(v_max), self.options["speed_limit"])

    def supports(self, backend: str) -> bool:
        """Only :attr:`ball_backends`.

        Parameters
        ----------
        backend : str
            A backend name.
        """
        return backend in self.ball_backends

    def backends(self) -> tuple[str, ...]:
        """:attr:`ball_backends`."""
        return self.ball_backends

    def default_backend(self) -> str:
        """The first of :attr:`ball_backends` (``closed_form``)."""
        return self.ball_backends[0]

    def shield(self, backend: str = "auto", **overrides: Any) -> Any:
        """The formulation's own shield (:meth:`make_shield`), built once.

        Parameters
        ----------
        backend : str
            ``"auto"`` (the default backend) or one of :attr:`ball_backends`.
        **overrides
            None accepted (a ball shield has no QP options).
        """
        if overrides:
            raise UnknownNameError("overrides", sorted(overrides)[0], "no shield options for a ball shield")
        be = self.default_backend() if backend == "auto" else backend
        if be not in self.ball_backends:
            raise UnknownNameError(
                "backend", backend, "one of 'auto', " + ", ".join(repr(b) for b in self.ball_backends)
                + f" for formulation {self.name!r}"
            )
        return self.make_shield(be)

    def make_shield(self, backend: str) -> Any:
        """The shield for ``backend`` (one of :attr:`ball_backends`, already checked).

        Parameters
        ----------
        backend : str
            The backend.
        """
        raise NotImplementedError(f"{type(self).__name__} must define make_shield()")

    def params(self, ctx: Context) -> tuple[dict[str, Any], dict[str, Any]]:
        """Centre and radius, with their rates.

        Parameters
        ----------
        ctx : Context
            The step's context.
        """
        return {"x_h": ctx.x_h, "alpha": ctx.alpha}, {"x_h": ctx.xh_dot, "alpha": ctx.alpha_dot}

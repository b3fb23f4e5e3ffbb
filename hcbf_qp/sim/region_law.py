r"""The seam between the simulator and a region law (the CBF correction :math:`u_b`).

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
adds a ``(formulation, backend)`` pair (the QP shield and the other formulations plug in
here). Only ``("circle", "closed_form")`` exists now: the paper's law,
:func:`hcbf_qp.paper.proposed_law`, called with float lists so it takes its fast path
(about 2 us).

The region's contraction limit (:func:`hcbf_qp.paper.limited_beta_rate`) is the
controller's, not the law's: it is derived for the circle.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .. import paper
from .._validate import as_array, as_float, check_choice
from ..errors import InvalidInputError, UnknownNameError

__all__ = [
    "CircleClosedForm",
    "RegionLaw",
    "available_region_laws",
    "make_region_law",
    "register_region_law",
]


@runtime_checkable
class RegionLaw(Protocol):
    """Protocol of a region law (see the module docstring)."""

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
        """Distance outside the region (m, ``<= 0`` inside), vectorised."""
        ...


class CircleClosedForm:
    r"""The paper's circular region with its closed-form law (eqs. 6-10).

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
        return tuple(r.u_b.tolist()), r.active

    def excursion(self, x_a: Any, x_h: Any, alpha: Any) -> np.ndarray:
        r""":math:`\|x_a - x_h\| - \alpha` (m), shape (N,)."""
        xa = as_array("x_a", x_a, (None, 2))
        xh = as_array("x_h", x_h, (xa.shape[0], 2))
        al = as_array("alpha", alpha, (xa.shape[0],))
        return np.hypot(xa[:, 0] - xh[:, 0], xa[:, 1] - xh[:, 1]) - al

    def __repr__(self) -> str:
        return f"CircleClosedForm(K={self.K!r}, C={self.C!r}, alpha_max={self.alpha_max!r})"


_REGISTRY: dict[tuple[str, str], Callable[..., RegionLaw]] = {
    ("circle", "closed_form"): CircleClosedForm,
}


def available_region_laws() -> tuple[tuple[str, str], ...]:
    """The registered ``(formulation, backend)`` pairs, sorted."""
    return tuple(sorted(_REGISTRY))


def register_region_law(formulation: str, backend: str, factory: Callable[..., RegionLaw]) -> None:
    """Register ``factory(**params) -> RegionLaw`` under ``(formulation, backend)``.

    Re-registering a pair replaces it (so a module can be reloaded).
    """
    for name, v in (("formulation", formulation), ("backend", backend)):
        if not isinstance(v, str) or not v:
            raise InvalidInputError(name, v, "a non-empty string")
    if not callable(factory):
        raise InvalidInputError("factory", factory, "a callable returning a RegionLaw")
    _REGISTRY[(formulation, backend)] = factory


def make_region_law(formulation: str = "circle", backend: str = "closed_form", **params: Any) -> RegionLaw:
    """Build a registered region law.

    Parameters
    ----------
    formulation : str
        Shape of the region (``"circle"``: the paper's).
    backend : str
        How the law is computed (``"closed_form"``: :func:`hcbf_qp.paper.proposed_law`).
    **params
        Keyword parameters of that law (for the circle: ``K``, ``C``, ``alpha_max``,
        ``activation``, ``sign_of_zero``, ``use_J``). A misspelled name is an error, not
        silently ignored.

    Raises
    ------
    UnknownNameError
        Unknown formulation, unknown backend for that formulation (the message lists what
        exists), or an unknown parameter.
    """
    forms = sorted({f for f, _ in _REGISTRY})
    check_choice("formulation", formulation, forms)
    backends = sorted(b for f, b in _REGISTRY if f == formulation)
    if backend not in backends:
        raise UnknownNameError(
            "backend",
            backend,
            "one of " + ", ".join(repr(b) for b in backends) + f" for formulation {formulation!r}",
        )
    factory = _REGISTRY[(formulation, backend)]
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # builtins without a signature: let the call decide
        sig = None
    if sig is not None and not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        known = [n for n, p in sig.parameters.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
        for key in params:
            if key not in known:
                raise UnknownNameError(
                    "params", key, f"a parameter of the {formulation}/{backend} law: " + ", ".join(known)
                )
    return factory(**params)

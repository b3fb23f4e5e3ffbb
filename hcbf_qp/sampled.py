r"""A sampled-data margin for any row source: the row holds over the whole sample, not only at its start.

A continuous-time CBF row :math:`a(z)\,u_b \le b(z)` (:math:`z` the state, the parameters and their
rates; the paper's row, a zeroing row, any :class:`~hcbf_qp.barrier.RowSource`) is evaluated at the
sample :math:`t_k` and its answer held for :math:`\Delta t`. Its residual

.. math::

    \psi(t) = b(z(t)) - a(z(t))\,u_{b,k}

is :math:`\ge 0` at :math:`t_k` only; the continuous guarantee needs it over the whole step. In the
manner of Breeden, Garg & Panagou (2022), :class:`SampledMargin` tightens the row by a bound on its
change over the step,

.. math::

    a\,u_b \le b - \nu,\qquad \nu = \Delta t\,M,\qquad
    M \ge \sup_{t \in [t_k, t_k + \Delta t]} |\dot\psi(t)|,

so that :math:`\psi(t) \ge \psi(t_k) - (t - t_k)M \ge 0` on the step: the continuous-time condition
(and with it the row's forward-invariance argument) holds at every instant, not just at samples.

:math:`M` comes from bounds the caller states: the input :math:`\|u\| \le U` (``input_bound``; the
state moves at most at ``state_speed``, default :math:`U`, exact for the single integrator), the
parameters' rates :math:`\|\dot p\| \le r_p` (``rate_bounds``; default the step's own rates, held
over the step as both simulators hold them) and their changes :math:`\|\ddot p\| \le c_p`
(``rate_change_bounds``; default 0, rates held). Either

* ``bound=`` a callable ``(x, u_c, params, rates) -> M`` (a rigorous bound the caller derived,
  e.g. :func:`circle_zeroing_bound` for the zeroing circle), or
* by default, the first-order estimate from the row's own gradients at the sample (central
  differences of the source's rows; :math:`u_b` bounded by :math:`U + \|u_c\|`):

  .. math::

      M = S\bigl(\|\nabla_x b\| + \|\partial_x a\|_F B_u\bigr)
        + \sum_p r_p\bigl(\|\nabla_p b\| + \|\partial_p a\|_F B_u\bigr)
        + \sum_p c_p\,\|\nabla_{\dot p} b\|,\qquad B_u = U + \|u_c\|,

  exact for rows affine in :math:`z` over the step and an estimate to :math:`O(\Delta)` of the
  gradients' change otherwise (``safety`` multiplies it; default 1.5).

Rows are tightened in their own units (a shield's equilibration comes after). The margin is only as
good as its bounds: a step whose input exceeds ``input_bound`` is outside what it covers
(:meth:`SampledMargin.covers` says so).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ._validate import as_float
from .errors import HcbfError, InvalidInputError, UnknownNameError

__all__ = ["SampledMargin", "circle_zeroing_bound"]


def _norm(v: Any) -> float:
    """Euclidean norm without overflow (``math.hypot``)."""
    return math.hypot(*(float(t) for t in np.atleast_1d(np.asarray(v, dtype=float)).ravel()))


class SampledMargin:
    r"""Wrap a row source so that its rows hold over a whole sample (module docstring).

    Parameters
    ----------
    source : RowSource
        Any row source (``rows``; ``row_values`` used when present).
    dt : float
        The sample period (s), ``> 0``.
    input_bound : float
        :math:`U`: the largest applied input :math:`\|u_c + u_b\|` the margin covers (m/s).
    state_speed : float, optional
        The largest :math:`\|\dot x\|` over the step (default ``input_bound``: the single integrator).
    rate_bounds : mapping of str to float, optional
        :math:`r_p`: the largest :math:`\|\dot p\|` over the step, per parameter of the source
        (default, per parameter, the norm of the step's own rate: rates held over the step).
    rate_change_bounds : mapping of str to float, optional
        :math:`c_p`: the largest :math:`\|\ddot p\|` (default 0).
    bound : callable, optional
        ``bound(x, u_c, params, rates) -> M`` (a bound on :math:`|\dot\psi|`, one number for every
        row); replaces the first-order estimate.
    safety : float
        Multiplies the estimate (default 1.5; ignored with ``bound``).
    name : str, optional
        Default the source's name.

    Raises
    ------
    InvalidInputError, UnknownNameError
        A non-positive period or bound; a rate bound for a parameter the source does not have.
    """

    def __init__(
        self,
        source: Any,
        *,
        dt: float,
        input_bound: float,
        state_speed: float | None = None,
        rate_bounds: Mapping[str, float] | None = None,
        rate_change_bounds: Mapping[str, float] | None = None,
        bound: Callable[[Any, Any, Any, Any], float] | None = None,
        safety: float = 1.5,
        name: str | None = None,
    ) -> None:
        if not (hasattr(source, "rows") and hasattr(source, "parameters") and hasattr(source, "m")):
            raise InvalidInputError("source", source, "a row source (name, m, parameters, rows)")
        self.source = source
        self.dt = as_float("dt", dt, positive=True)
        self.input_bound = as_float("input_bound", input_bound, positive=True)
        self.state_speed = (
            self.input_bound
            if state_speed is None
            else as_float("state_speed", state_speed, nonnegative=True)
        )
        self.safety = as_float("safety", safety, positive=True)
        self.name = str(source.name if name is None else name)
        self.m = int(source.m)
        self.n_rows = int(getattr(source, "n_rows", 1))
        n = getattr(source, "n", None)
        if not isinstance(n, int):
            for o in (getattr(source, "barrier", None), getattr(source, "region", None)):
                if isinstance(getattr(o, "n", None), int):
                    n = getattr(o, "n")  # noqa: B009 - o may be None
                    break
        self.n = n if isinstance(n, int) else None
        names = getattr(source, "rate_names", None)
        self.rate_names = tuple(names if names is not None else source.parameters)
        self._rb: dict[str, float] = {}
        self._rc: dict[str, float] = {}
        for label, given, out in (("rate_bounds", rate_bounds, self._rb),
                                  ("rate_change_bounds", rate_change_bounds, self._rc)):
            for k, v in dict(given or {}).items():
                if k not in self.rate_names:
                    raise UnknownNameError(
                        label, k, "a time-varying parameter: " + ", ".join(self.rate_names)
                    )
                out[k] = as_float(f"{label}[{k!r}]", v, nonnegative=True)
        if bound is not None and not callable(bound):
            raise InvalidInputError("bound", bound, "a callable (x, u_c, params, rates) -> M")
        self.bound = bound
        self.last_margin = 0.0

    @property
    def parameters(self) -> Mapping[str, int]:
        """The source's parameter names and dimensions."""
        return self.source.parameters

    # -- the source's rows as plain floats ----------------------------------------

    def _raw(
        self, x: list[float], u_c: list[float], params: Any, rates: Any
    ) -> list[tuple[list[float], float]]:
        fast = getattr(self.source, "row_values", None)
        if fast is not None:
            return [(list(map(float, a)), float(b)) for a, b in fast(x, u_c, params, rates)]
        return [(row.a.tolist(), float(row.b)) for row in self.source.rows(x, u_c, params, rates)]

    def _grad(
        self, base: list[tuple[list[float], float]], f: Callable[[Any], list[tuple[list[float], float]]],
        dim: int, h: float, setter: Callable[[int, float], Any],
    ) -> list[tuple[float, float]]:
        """Per row: (||grad b||, ||d a||_F) along ``dim`` coordinates by central differences."""
        gb = [0.0] * len(base)
        ga = [0.0] * len(base)
        for i in range(dim):
            rp = f(setter(i, +h))
            try:
                rm, w = f(setter(i, -h)), 2.0 * h
            except HcbfError:  # at the edge of the parameter's range (a radius at 0): one-sided
                rm, w = base, h
            for j, ((ap, bp), (am, bm)) in enumerate(zip(rp, rm)):
                db = (bp - bm) / w
                gb[j] += db * db
                ga[j] += sum(((p - q) / w) ** 2 for p, q in zip(ap, am))
        return [(math.sqrt(b), math.sqrt(a)) for b, a in zip(gb, ga)]

    def margin(self, x: Any, u_c: Any, params: Any = None, rates: Any = None) -> list[float]:
        r"""The margin :math:`\nu` (row units) of every row at one step.

        Parameters
        ----------
        x, u_c : sequence of float
            State and nominal input.
        params, rates : mapping
            As the source's ``rows``.
        """
        xl = [float(v) for v in x]
        ul = [float(v) for v in u_c]
        params = dict(params or {})
        rates = dict(rates or {})
        if self.bound is not None:
            M0 = float(self.bound(xl, ul, params, rates))
            if not (math.isfinite(M0) and M0 >= 0.0):
                raise InvalidInputError("bound", M0, "a finite bound >= 0 from the bound callable")
            return [self.dt * M0] * self.n_rows
        base = self._raw(xl, ul, params, rates)
        Bu = self.input_bound + _norm(ul)
        M = [0.0] * len(base)

        def add(terms: list[tuple[float, float]], speed: float, with_a: bool) -> None:
            for j, (gb, ga) in enumerate(terms):
                M[j] += speed * (gb + (ga * Bu if with_a else 0.0))

        hx = 1e-6 * max(1.0, max((abs(v) for v in xl), default=1.0))

        def sx(i: int, d: float) -> list[float]:
            y = list(xl)
            y[i] += d
            return y

        def fx(y: Any) -> list[tuple[list[float], float]]:
            return self._raw(y, ul, params, rates)

        add(self._grad(base, fx, len(xl), hx, sx), self.state_speed, True)
        for name in self.source.parameters:
            val = np.atleast_1d(np.asarray(params[name], dtype=float))
            scalar = np.ndim(params[name]) == 0
            hp = 1e-6 * max(1.0, float(np.abs(val).max()))

            def sp(i: int, d: float, _v: np.ndarray = val, _s: bool = scalar) -> Any:
                w = _v.copy()
                w[i] += d
                return float(w[0]) if _s else w.tolist()

            r_p = self._rb.get(name, _norm(rates.get(name, 0.0)) if name in self.rate_names else 0.0)
            if r_p > 0.0:
                def fp(v: Any, _n: str = name) -> list[tuple[list[float], float]]:
                    return self._raw(xl, ul, {**params, _n: v}, rates)

                terms = self._grad(base, fp, val.size, hp, sp)
                add(terms, r_p, True)
            c_p = self._rc.get(name, 0.0)
            if c_p > 0.0 and name in rates:
                rv = np.atleast_1d(np.asarray(rates[name], dtype=float))
                rs = np.ndim(rates[name]) == 0
                hr = 1e-6 * max(1.0, float(np.abs(rv).max()))

                def sr(i: int, d: float, _v: np.ndarray = rv, _s: bool = rs) -> Any:
                    w = _v.copy()
                    w[i] += d
                    return float(w[0]) if _s else w.tolist()

                def fr(v: Any, _n: str = name) -> list[tuple[list[float], float]]:
                    return self._raw(xl, ul, params, {**rates, _n: v})

                terms = self._grad(base, fr, rv.size, hr, sr)
                add(terms, c_p, False)
        return [self.dt * self.safety * v for v in M]

    def covers(self, u: Any) -> bool:
        """Whether an applied input is within the bound the margin assumed.

        Parameters
        ----------
        u : sequence of float
            The applied input :math:`u_c + u_b` (m/s).
        """
        return _norm(u) <= self.input_bound * (1.0 + 1e-12)

    # -- the row source interface ----------------------------------------------------

    def row_values(
        self, x: list[float], u_c: list[float], params: Any, rates: Any
    ) -> list[tuple[list[float], float]]:
        """The source's rows with ``b`` tightened by the margin, as ``[(a, b)]``.

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input.
        params, rates : mapping
            As the source's ``rows``.
        """
        base = self._raw(list(x), list(u_c), params, rates)
        nu = self.margin(x, u_c, params, rates)
        self.last_margin = max(nu) if nu else 0.0
        return [(a, b - v) for (a, b), v in zip(base, nu)]

    def rows(self, x: Any, u_c: Any, params: Any = None, rates: Any = None) -> tuple[Any, ...]:
        """The source's rows (``ConstraintRow``) with ``b`` tightened; ``info["sampled_margin"]`` the margin.

        Parameters
        ----------
        x, u_c : array_like
            State and nominal input.
        params, rates : mapping
            As the source's ``rows``.
        """
        rows = self.source.rows(x, u_c, params, rates)
        nu = self.margin(x, u_c, params, rates)
        self.last_margin = max(nu) if nu else 0.0
        return tuple(
            dataclasses.replace(r, b=float(r.b) - v, info=r.info | {"sampled_margin": v})  # keeps a RowInfo
            for r, v in zip(rows, nu)
        )

    def __repr__(self) -> str:
        return f"SampledMargin({self.source!r}, dt={self.dt!r}, input_bound={self.input_bound!r})"


def circle_zeroing_bound(
    input_bound: float, *, gamma: float, centre_speed: float | None = None, alpha_speed: float | None = None,
    dt: float = 0.002,
) -> Callable[[Any, Any, Any, Any], float]:
    r"""A rigorous :math:`M` for the zeroing circle row :math:`h = \alpha^2 - \|x_a - x_h\|^2`.

    With the single integrator, the input and the rates held over the step (:math:`w = u - \dot x_h`),
    :math:`\psi = \dot h + \gamma h = 2\alpha\dot\alpha - 2e^\top w + \gamma h` and

    .. math::

        |\dot\psi| = |2\dot\alpha^2 - 2\|w\|^2 + \gamma\dot h|
        \le 2A^2 + 2W^2 + 2\gamma\bigl((\alpha + \Delta t A)A + (d + \Delta t W)W\bigr),

    :math:`W = U + V` (:math:`V` the centre's speed), :math:`A = |\dot\alpha|`, :math:`d = \|e\|`.

    Parameters
    ----------
    input_bound : float
        :math:`U` (m/s).
    gamma : float
        The row's :math:`\gamma` (1/s).
    centre_speed, alpha_speed : float, optional
        :math:`V`, :math:`A` bounds; default the step's own rates.
    dt : float
        The sample period (s).

    Returns
    -------
    callable
        ``bound(x, u_c, params, rates) -> M`` for :class:`SampledMargin`.
    """
    U = as_float("input_bound", input_bound, positive=True)
    g = as_float("gamma", gamma, nonnegative=True)
    T = as_float("dt", dt, positive=True)

    def bound(x: Any, u_c: Any, params: Any, rates: Any) -> float:
        V = _norm(rates["x_h"]) if centre_speed is None else float(centre_speed)
        A = abs(float(rates["alpha"])) if alpha_speed is None else float(alpha_speed)
        al = float(params["alpha"])
        d = math.hypot(*(float(a) - float(b) for a, b in zip(x, params["x_h"])))
        W = U + V
        return 2 * A * A + 2 * W * W + 2 * g * ((al + T * A) * A + (d + T * W) * W)

    return bound

r"""Relative degree of a barrier: whether the input enters :math:`\dot h`, symbolically.

For :math:`\dot x = f(x) + g(x)u` the relative degree of :math:`h` is the smallest :math:`r`
with :math:`L_g L_f^{r-1} h \not\equiv 0` (time-varying parameters add their terms to each
:math:`L_f`, see :mod:`hcbf_qp.hocbf`). A first-order row (:class:`~hcbf_qp.barrier.ZeroingBarrier`,
:class:`~hcbf_qp.barrier.GrowthBarrier`) on a barrier of relative degree :math:`r > 1` has
:math:`a = 0` everywhere: it applies no correction far from the boundary and cannot be met near
it. :func:`identically_zero` decides :math:`L_g(\cdot) \equiv 0` in two steps:

1. structurally: ``casadi.simplify`` the expression, then it is zero when every entry is a
   structural or numeric zero (``is_zero``) or it depends on none of the inputs
   (``casadi.depends_on``) and evaluates to 0;
2. a numerical probe as a guard: the expression at 24 seeded random points of the inputs
   (standard normal: moderate magnitudes, where rounding stays near the machine epsilon of
   the terms; e.g. :math:`\cosh^2` of a large argument would drown the identity). A
   structurally non-zero expression that is 0 at every finite probe, to rounding relative to
   the size of its terms, is an identity that simplification missed (e.g.
   :math:`\cosh^2 - \sinh^2 - 1`) and counts as zero; a structural zero that is non-zero at a
   probe would be a CasADi defect and raises.

Everything here runs at construction only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Literal

import casadi as ca
import numpy as np

__all__ = ["identically_zero", "relative_degree"]

_N_PROBE = 24
_SEED = 16


def identically_zero(
    expr: Any, inputs: Sequence[Any], scale: Any = None
) -> Literal["", "structural", "numerical"]:
    r"""Whether the SX ``expr`` vanishes identically in the symbols ``inputs``.

    Parameters
    ----------
    expr : casadi.SX
        Any shape (e.g. the row :math:`L_g h`, shape (1, m)).
    inputs : sequence of casadi.SX
        Every symbol ``expr`` may depend on (state, parameters, rates).
    scale : casadi.SX, optional
        A non-negative scalar expression of the size of the terms that cancel (for
        :math:`L_g h = \partial h/\partial x\, g`: :math:`\|\partial h/\partial x\|\,\|g\|`); the
        probe counts a value as zero when it is within :math:`10^{-10}` of it (rounding of an
        unsimplified identity). Default: exact zeros only. The test is relative, so a barrier in
        any units gets the same answer.

    Returns
    -------
    str
        ``"structural"`` (zero after simplification), ``"numerical"`` (not simplified away but
        exactly 0 at every probe point), or ``""`` (not identically zero).

    Raises
    ------
    RuntimeError
        A structural zero that evaluates non-zero (cannot happen unless CasADi is broken).
    """
    e = ca.simplify(ca.densify(ca.SX(expr)))
    ins = [ca.SX(v) for v in inputs if v.numel() > 0]
    allin = ca.vertcat(*ins) if ins else ca.SX(0, 1)
    sc = ca.SX(0.0) if scale is None else ca.SX(scale)
    fn = ca.Function("hcbf_reldeg_probe", ins, [e, sc])
    if not bool(e.is_zero()) and (allin.numel() == 0 or not ca.depends_on(e, allin)):
        return "structural" if not np.asarray(ca.evalf(e)).any() else ""  # a constant
    structural = bool(e.is_zero())
    rng = np.random.default_rng(_SEED)
    finite = 0
    nonzero = False
    for _ in range(_N_PROBE):
        args = [rng.standard_normal(v.numel()) for v in ins]
        with np.errstate(all="ignore"):
            res = fn(*args)
        val = np.asarray(res[0]).ravel()
        tol = 1e-10 * abs(float(res[1]))
        if not np.isfinite(val).all() or not np.isfinite(tol):
            continue
        finite += 1
        if (np.abs(val) > tol).any():
            nonzero = True
            break
    if structural:
        if nonzero:
            raise RuntimeError(f"structurally zero expression {e} evaluates non-zero")
        return "structural"
    if finite > 0 and not nonzero:
        return "numerical"
    return ""


def relative_degree(
    expr: Any,
    x: Any,
    f: Any,
    g: Any,
    inputs: Sequence[Any],
    *,
    time_derivative: Callable[[Any], Any] | None = None,
    max_order: int | None = None,
) -> tuple[int, Literal["structural", "numerical"], Any]:
    r"""The relative degree :math:`r` of ``expr`` and the drift chain up to it.

    Iterates :math:`e_0 = h`, :math:`e_{k+1} = L_f e_k + \partial_t e_k` until
    :math:`L_g e_k \not\equiv 0` (:func:`identically_zero` with the scale
    :math:`\|\partial e_k/\partial x\|\,\|g\|`).

    Parameters
    ----------
    expr : casadi.SX
        The scalar :math:`h`.
    x : casadi.SX
        The state symbol.
    f, g : casadi.SX
        Drift (n, 1) and input matrix (n, m) in ``x``.
    inputs : sequence of casadi.SX
        Every other symbol the chain may depend on (parameters, their derivatives).
    time_derivative : callable, optional
        ``e -> \partial_t e`` (the parameters' terms); default none (a time-invariant chain).
        It may create symbols: they must be in ``inputs`` by the time it returns (a list that it
        extends is fine).
    max_order : int, optional
        Give up after this many orders; default n.

    Returns
    -------
    (int, str, list of casadi.SX)
        :math:`r` (``0`` when the input enters no derivative up to ``max_order``), how the last
        zero was decided (``"structural"`` or ``"numerical"``; ``"structural"`` when ``r = 1``),
        and the chain :math:`[e_0, \dots, e_{r-1}]`.
    """
    n = int(x.shape[0])
    top = n if max_order is None else max_order
    e = ca.SX(expr)
    chain = [e]
    how: Literal["structural", "numerical"] = "structural"
    gnorm = ca.norm_fro(g)
    for k in range(1, top + 1):
        J = ca.jacobian(e, x)
        Lg = J @ g
        z = identically_zero(Lg, [x, *inputs], ca.norm_2(J.T) * gnorm)
        if not z:
            return k, how, chain
        how = z
        e = ca.simplify(J @ f + (time_derivative(e) if time_derivative is not None else 0))
        chain.append(e)
    return 0, how, chain

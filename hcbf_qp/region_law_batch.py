r"""The QP row of a :class:`~hcbf_qp.region_law.RegionLaw` at N states at once.

:meth:`RegionLaw.row_values` gives the row of one state: the region's compiled terms
:math:`(s, i, w)` (one CasADi call through bound buffers) and the scalar post-processing of the
scaled law (:math:`l, r, t, D, q, j`, the switch and :math:`b = q - i - j[\text{active}]`) in
Python floats. :func:`row_arrays` does the same for N states: the terms from the region's
Function mapped over chunks of 2048 states (``casadi.Function.map``, on CasADi's virtual
machine or JIT-compiled to C like :meth:`SymbolicBarrier.batch
<hcbf_qp.barrier.SymbolicBarrier.batch>`: :data:`ROW_MODES`; each thread through its own
buffers, :mod:`hcbf_qp.batch_map`, so concurrent batches need no lock), and the post-processing as
numpy array operations that are the scalar ones, in the same order, element by element, so
every row is the per-state row bit for bit (tested in both modes; the VM runs the same
instructions as the per-state call, and the C code of the same expression graph evaluates the
same IEEE operations).

States where the per-state path takes a special branch are handed to it (``row_values`` of
that state, which returns its row or raises its typed error):

* the scale :math:`D` is 0 (at the centre :math:`s = 0`, or underflowed): the unscaled row;
* a scaled quantity outside float64's safe range (:math:`s`, :math:`w^\top w` outside
  ``SCALED_RANGE``, a non-finite :math:`i`, :math:`l = \infty`, a non-finite :math:`J`);
* the law must act but :math:`w = 0` (:class:`~hcbf_qp.errors.NotACBFError`);
* a parameter that is not finite, or a radius outside :math:`[0, \alpha_{max}]`, or a
  non-finite :math:`\dot\alpha` (the validating path raises the error naming it).

A value that does not have one of the batch's shapes (per state ``(N, dim)``, or ``(N,)`` for
dimension 1, or shared ``(dim,)`` / a float) is not vectorised at all: every state goes through
``row_values``, which reports it as before.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ._validate import check_choice
from .batch_map import BUILD_LOCK, CHUNK, Mapped
from .errors import CompilerNotAvailableError

if TYPE_CHECKING:
    from .region import Region
    from .region_law import RegionLaw

__all__ = ["JIT_AFTER", "ROW_MODES", "row_arrays"]

ROW_MODES: tuple[str, ...] = ("auto", "jit", "serial")
"""How the region's terms are evaluated over N states: ``"jit"`` (the mapped Function compiled
to C with the system compiler, about 0.25 s once per region, then about twice as fast as the
VM), ``"serial"`` (CasADi's virtual machine, nothing compiled), ``"auto"`` (the default):
``"serial"`` until the region has served :data:`JIT_AFTER` states through ``"auto"``, then
``"jit"`` (``"serial"`` for good when no C compiler works), so the compile is paid only where
it pays for itself."""

JIT_AFTER = 1_000_000
"""States a region serves through ``mode="auto"`` before its terms are compiled to C (the
compile costs about as much as 1.7 M states on the VM save on the 2-core development machine)."""

_CHUNK = CHUNK  # states per call of the mapped terms
_BLOCK = 8192  # states per block of the post-processing


class _NotVectorised(Exception):
    """A parameter value of a shape the batch does not vectorise: use the per-state loop."""


class _Terms(Mapped):
    """The region's ``(s, i, w)`` Function mapped over ``_CHUNK`` states (:class:`~hcbf_qp.batch_map.Mapped`).

    The compiled map is shared; every thread evaluates it through its own buffers.
    """

    def __init__(self, region: Region, mode: str) -> None:
        F = region.function
        m = region.m
        z = ca.SX.sym("z", F.nnz_in(0))
        point = ca.Function(f"{region.name}_row_terms", [z], [F(z)[: 2 + m]])
        super().__init__(point, mode, f"{region.name}_row")


def _terms(region: Region, mode: str, N: int = 0) -> _Terms:
    """The mapped terms of ``region`` for ``mode`` and a call of N states (cached on the region).

    ``"auto"``: the VM's until the region has served :data:`JIT_AFTER` states through
    ``"auto"`` (this call's N included), then the compiled map, built once.
    """
    cache: dict[str, _Terms] = region.__dict__.setdefault("_row_batch", {})
    if mode == "auto":
        if "auto" not in cache:
            seen = region.__dict__.get("_row_batch_seen", 0) + N
            region.__dict__["_row_batch_seen"] = seen
            if seen < JIT_AFTER:
                return _terms(region, "serial")
            try:
                got = cache["jit"] if "jit" in cache else _terms(region, "jit")
            except CompilerNotAvailableError:
                got = _terms(region, "serial")
            cache["auto"] = got
        return cache["auto"]
    if mode not in cache:
        with BUILD_LOCK:  # built once when two threads ask at once (never held to evaluate)
            if mode not in cache:
                cache[mode] = _Terms(region, mode)
    return cache[mode]


def _column(value: Any, N: int, dim: int) -> np.ndarray:
    """A parameter as ``(N, dim)`` (per state) or ``(1, dim)`` (shared), as the batch reads it.

    The batch's rule (``hcbf_qp.batch_rows.per_state_value``): a dimension-1 parameter is a
    float shared by every state or an ``(N,)`` array, one value per state (also for N = 1); a vector
    parameter is a ``(dim,)`` vector shared by every state or an ``(N, dim)`` array. Any other
    shape (which the per-state path refuses or reads its own way) raises :class:`_NotVectorised`.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _NotVectorised from exc
    if dim == 1:
        if arr.ndim == 0:
            return arr.reshape(1, 1)
        if arr.ndim == 1 and arr.shape[0] == N:  # N = 1 too: (1,) is that state's value
            return arr[:, None]
    elif arr.ndim == 2 and arr.shape == (N, dim):
        return arr
    elif arr.ndim == 1 and arr.shape[0] == dim:
        return arr[None, :]
    raise _NotVectorised


def row_arrays(
    law: RegionLaw,
    X: np.ndarray,
    UC: np.ndarray,
    params: Mapping[str, Any],
    rates: Mapping[str, Any],
    *,
    per_state: Callable[[int], Sequence[tuple[Sequence[float], float]]],
    mode: str = "auto",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The law's row ``a u_b <= b`` at N states: ``(A (N, m), b (N,), vectorised (N,))``.

    Parameters
    ----------
    law : RegionLaw
        The law whose row is evaluated.
    X : ndarray, shape (N, n)
        The states :math:`x_a`, finite (validated by the caller).
    UC : ndarray, shape (N, m)
        The F-AC inputs, finite (validated by the caller).
    params : mapping of str to array_like
        ``x_h``, ``alpha`` and the shape parameters: per state ``(N, dim)`` (``(N,)`` for
        dimension 1) or shared ``(dim,)`` / a float.
    rates : mapping of str to array_like
        ``x_h``, ``alpha`` and the time-varying shape parameters' rates, the same shapes.
    per_state : callable
        ``per_state(n) -> [(a, b)]``, the per-state row of state n (``law.row_values`` on state
        n's values, as the caller reads them): called for every state the arrays hand over
        (see the module docstring); its errors propagate.
    mode : {"auto", "jit", "serial"}
        How the terms are evaluated (:data:`ROW_MODES`).

    Returns
    -------
    A : ndarray, shape (N, m)
        The rows' normals, :math:`w` (scaled) or :math:`L_g B` (unscaled, per state).
    b : ndarray, shape (N,)
        Their right-hand sides, :math:`q - i - j[\text{active}]` or :math:`Q - I`.
    vectorised : ndarray of bool, shape (N,)
        True where the arrays gave the row, False where the per-state path did.
    """
    check_choice("mode", mode, ROW_MODES)
    reg = law.region
    N, m = UC.shape
    A = np.empty((N, m))
    b = np.empty(N)
    try:
        if len(params) != law._n_params or len(rates) != law._n_rates:
            raise _NotVectorised
        cd = reg.center_dim
        layout = [_column(params["x_h"], N, cd)]
        layout += [_column(params[k], N, d) for k, d in law._theta_dims]
        layout.append(_column(rates["x_h"], N, cd))
        layout += [_column(rates[k], N, d) for k, d in law._theta_rate_dims]
        al = _column(params["alpha"], N, 1)[:, 0]
        ad = _column(rates["alpha"], N, 1)[:, 0]
    except (KeyError, _NotVectorised):
        for n in range(N):
            (a_n, b_n), = per_state(n)
            A[n] = a_n
            b[n] = b_n
        return A, b, np.zeros(N, dtype=bool)
    # a parameter that is not finite, a radius out of range: the validating per-state path
    good = np.ones(N, dtype=bool)
    for arr in layout:
        if not np.isfinite(arr).all():
            fin = np.isfinite(arr).all(axis=1)
            good &= fin if fin.shape[0] == N else bool(fin[0])
    with np.errstate(invalid="ignore"):
        good &= (al >= 0.0) & (al <= law.alpha_max) & np.isfinite(ad)
    alpha = np.broadcast_to(al, (N,))
    alpha_dot = np.broadcast_to(ad, (N,))
    # the packed inputs z = [x_a, x_h, theta, x_h', theta' (varying), u_c], one row per state
    Zall = np.empty((N, reg._nz))
    col = 0
    for arr in (X, *layout, UC):
        d = arr.shape[1]
        Zall[:, col : col + d] = arr
        col += d
    T = np.empty((N, 2 + m))  # the terms (s, i, w) per state
    _terms(reg, mode, N)(Zall, T)  # this thread's buffers: no lock (hcbf_qp.batch_map)
    A[:] = T[:, 2:]  # the scaled row's normal is w
    for k0 in range(0, N, _BLOCK):  # the scalar post-processing, in blocks that stay in cache
        k1 = min(N, k0 + _BLOCK)
        b[k0:k1] = _scaled_b(law, T[k0:k1, 0].copy(), T[k0:k1, 1].copy(), A[k0:k1], alpha[k0:k1],
                             alpha_dot[k0:k1], good[k0:k1])
    for n in np.flatnonzero(~good).tolist():
        (a_n, b_n), = per_state(n)
        A[n] = a_n
        b[n] = b_n
    return A, b, good


def _scaled_b(
    law: RegionLaw,
    s: np.ndarray,
    i: np.ndarray,
    w: np.ndarray,
    alpha: np.ndarray,
    alpha_dot: np.ndarray,
    good: np.ndarray,
) -> np.ndarray:
    r"""``b = q - i - j[active]`` of :meth:`RegionLaw._scaled`, element by element; clears ``good``.

    Each line is the scalar form's operation, in its order (``RegionLaw._scaled`` and the
    scaled branch of ``row_values``); a state where the scalar form branches otherwise (see the
    module docstring) has ``good`` cleared and its ``b`` is left to the per-state path.
    """
    from .region_law import _S_HI, _S_LO

    m = w.shape[1]
    with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
        ww = w[:, 0] * w[:, 0]
        for k in range(1, m):
            ww += w[:, k] * w[:, k]
        good &= ((s > _S_LO) & (s < _S_HI)) | (s == 0.0)
        in_range = (ww > _S_LO) & (ww < _S_HI)
        if not in_range.all():  # w.w out of range is fine where w = 0 exactly
            in_range |= (w == 0.0).all(axis=1)
            good &= in_range
        good &= np.isfinite(i)
        l = alpha * alpha - s
        a = alpha / law.alpha_max
        K, C = law.K, law.C
        ins = l > 0.0
        # inside: r = s / l, t = 1 / (3 / r + 2), D = r r (3 + 2 r),
        # q = a (K (l t) + C / D) + 4 alpha alpha_dot t
        r = s / l
        t = 1.0 / (3.0 / r + 2.0)
        D = r * r * (3.0 + 2.0 * r)
        q_in = a * (K * (l * t) + C / D) + 4.0 * alpha * alpha_dot * t
        # the scalar form's special branches inside: s = 0 or D = 0 (q = inf: the unscaled row),
        # l = inf (NumericalRangeError), r = 0 (t = 0): all to the per-state path
        good &= ~ins | ((s != 0.0) & (l != np.inf) & (r > 0.0) & (D != 0.0) & np.isfinite(q_in))
        # outside (l <= 0): sign(l) = -1, or sign_of_zero on the boundary
        neg = (l < 0.0) | ((l == 0.0) & (law.sign_of_zero < 0.0))
        q_out = np.where(neg, -(a * (K * s + C)), 0.0)
        if law.use_J:
            j_out = np.where(neg, np.sqrt(i * i + ww * ww), 0.0)
            good &= ins | np.isfinite(j_out)
        else:
            j_out = np.zeros_like(s)
        q = np.where(ins, q_in, q_out)
        j = np.where(ins, 0.0, j_out)
        active = (i > q) if law.activation == "as_printed" else (i + j > q)
        good &= ~(active & (ww == 0.0))  # NotACBFError: the per-state path raises it
        b = q - i
        b -= np.where(active, j, 0.0)
    return b

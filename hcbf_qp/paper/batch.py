r"""The batched forms of the barrier and the proposed law.

A leading axis N, vectorised numpy: the
same arithmetic in the same order as :func:`hcbf_qp.paper.proposed_law`, so every state's result
equals the scalar law's bit for bit (irregular states are handed to the scalar path).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .._deprecate import _WHY_BOOL, renamed
from .._validate import as_array, as_float, check_choice
from ..errors import NotACBFError, NumericalRangeError, OutOfRangeError, ShapeError
from .law import ACTIVATIONS, Activation, _law_floats
from .ranges import (
    _J_LO,
    _R_LO,
    _S_HI,
    _S_LO,
    _TINY,
    _check_sign_of_zero,
)
from .results import _ExactLawResult

__all__ = ["BarrierBatch", "LawBatchResult", "barrier_batch", "proposed_law_batch"]


@dataclass(frozen=True)
class BarrierBatch:
    r""":func:`barrier_batch` result: the fields of :class:`BarrierValue` as arrays over N.

    Attributes
    ----------
    B : ndarray, shape (N,)
        Eq. 6 per state (``inf`` where it exceeds float64).
    dB_dx_a, dB_dx_h : ndarray, shape (N, n)
        :math:`\partial B/\partial x_a = -2 D e^\top` and
        :math:`\partial B/\partial x_h = 2 D e^\top` per state (saturating).
    dB_dalpha : ndarray, shape (N,)
        :math:`\partial B/\partial\alpha = -4\alpha s^3/l^3` inside, 0 outside.
    dB_ds : ndarray, shape (N,)
        :math:`D = dB/ds` (1 outside, 0 at :math:`x_a = x_h`).
    l : ndarray, shape (N,)
        Eq. 7, :math:`\alpha^2 - s` (m^2).
    s : ndarray, shape (N,)
        :math:`\|x_h - x_a\|^2` (m^2).
    inside : ndarray of bool, shape (N,)
        ``l > 0``.
    """

    B: np.ndarray
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: np.ndarray
    dB_ds: np.ndarray
    l: np.ndarray
    s: np.ndarray
    inside: np.ndarray


def _batch_vec(name: str, value: Any, N: int | None, n: int | None) -> np.ndarray:
    arr = as_array(name, value, (None, None) if np.ndim(value) == 2 else (None,))
    if arr.ndim == 1:  # one vector for all N
        if n is not None and arr.shape[0] != n:
            raise ShapeError(name, value, f"shape (N, {n}) or ({n},)", f"got shape {arr.shape}")
        return arr[None, :]
    if (N is not None and arr.shape[0] not in (N,)) or (n is not None and arr.shape[1] != n):
        raise ShapeError(
            name, value, f"shape ({N if N is not None else 'N'}, {n if n is not None else 'n'})",
            f"got shape {arr.shape}",
        )
    return arr


def _batch_scalar(name: str, value: Any, N: int, **kw: bool) -> np.ndarray:
    if np.ndim(value) == 0:
        return np.full(N, as_float(name, value, **kw))
    arr = as_array(name, value, (N,))
    if kw.get("positive") and not (arr > 0).all():
        raise OutOfRangeError(name, arr[~(arr > 0)][0], "values > 0")
    if kw.get("nonnegative") and not (arr >= 0).all():
        raise OutOfRangeError(name, arr[~(arr >= 0)][0], "values >= 0")
    return arr


def _e_s(x_a: np.ndarray, x_h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = x_h - x_a
    n = e.shape[1]
    with np.errstate(over="ignore"):
        s = e[:, 0] * e[:, 0]
        for k in range(1, n):
            s = s + e[:, k] * e[:, k]
    if not np.isfinite(s).all():
        raise NumericalRangeError("s = |x_h - x_a|^2", "the coordinates are too large")
    return e, s


def _smul_arr(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        out = a * b
    return np.where((a == 0.0) | (b == 0.0), 0.0, out)


def _barrier_arrays(
    s: np.ndarray, l: np.ndarray, alpha: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vector form of :func:`_barrier_scalars`: ``(B, D, dB_dalpha)``."""
    ins = (l > 0.0) & (s > 0.0)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        r = np.where(ins, s / np.where(ins, l, 1.0), 0.0)
        rr = r * r
        D = np.where(ins, rr * (3.0 + 2.0 * r), np.where(l > 0.0, 0.0, 1.0))
        B = np.where(ins, s * rr, np.where(l > 0.0, 0.0, s))
        dBda = np.where(ins & (alpha != 0.0), -4.0 * alpha * (rr * r), 0.0)
    return B, D, dBda


def barrier_batch(x_a: Any, x_h: Any, alpha: Any) -> BarrierBatch:
    """Batched :func:`barrier` over N states (leading axis), vectorised numpy.

    Parameters
    ----------
    x_a : array_like, shape (N, n)
        Vehicle positions (m).
    x_h : array_like, shape (N, n) or (n,)
        Region centres (m); one centre broadcasts over N.
    alpha : float or array_like, shape (N,)
        Radii (m), ``>= 0``.
    """
    xa = as_array("x_a", x_a, (None, None))
    N, n = xa.shape
    xh = _batch_vec("x_h", x_h, N, n)
    al = _batch_scalar("alpha", alpha, N, nonnegative=True)
    e, s = _e_s(xa, xh)
    l = al * al - s
    B, D, dBda = _barrier_arrays(s, l, al)
    grad = _smul_arr(2.0 * D[:, None], e)
    return BarrierBatch(B=B, dB_dx_a=-grad, dB_dx_h=grad, dB_dalpha=dBda, dB_ds=D, l=l, s=s, inside=l > 0.0)


class LawBatchResult:
    r""":func:`proposed_law_batch` result: :class:`LawResult`'s fields as arrays over N.

    Eager attributes: ``u_b`` (N, m), ``intervenes``, ``s``, ``l``, ``scale``,
    ``i``, ``q``, ``j`` (N,). Derived on access (cached): ``inside``, ``u_a``,
    ``w``, and the unscaled ``B``, ``I``, ``Q``, ``J``, ``LgB``,
    ``dB_dalpha``, which saturate to ``±inf`` where they leave float64.

    Results are built by :func:`proposed_law_batch` (also in place, with its ``out=``); the
    constructor is not public API.

    Parameters
    ----------
    u_b, intervenes, s, l, scale, i, q, j : ndarray
        Stored as the attributes of the same names (below).
    w : ndarray, shape (N, m), or callable
        Internal: :math:`w = L_g B^\top / D = -2 g^\top e` per state, or a callable without
        arguments that computes it on first access of :attr:`w` (``g = I``: ``w = -2e``).
    u_c : ndarray, shape (N, m)
        Internal: the F-AC inputs, broadcast over N (for ``u_a``).
    alpha : ndarray, shape (N,)
        Internal: the radii (m), for the unscaled ``B``, ``Q`` and ``dB_dalpha``.
    alpha_dot, alpha_max, K, C : float or ndarray, shape (N,)
        Internal: :math:`\dot\alpha` (m/s), the largest radius (m) and the gains of
        Definition 1, for the unscaled ``Q``.

    Attributes
    ----------
    u_b : ndarray, shape (N, m)
        The CBF corrections (eq. 9).
    intervenes : ndarray of bool, shape (N,)
        Whether the law intervenes at each state: its switch of eq. 9, as
        ``LawResult.intervenes``. Was ``active`` (a deprecated alias for one release; see
        ``docs/names.md``).
    s, l : ndarray, shape (N,)
        :math:`\|e\|^2` and :math:`\alpha^2 - s` (m^2).
    scale : ndarray, shape (N,)
        :math:`D = dB/ds` (1 outside; ``inf`` or ``0`` where it leaves float64).
    i, q, j : ndarray, shape (N,)
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` where :math:`D`
        underflows to 0).
    """

    def __init__(
        self,
        u_b: np.ndarray,
        intervenes: np.ndarray,
        s: np.ndarray,
        l: np.ndarray,
        scale: np.ndarray,
        i: np.ndarray,
        q: np.ndarray,
        j: np.ndarray,
        w: Any,
        u_c: np.ndarray,
        alpha: np.ndarray,
        alpha_dot: Any,
        alpha_max: Any,
        K: Any,
        C: Any,
    ) -> None:
        self.u_b = u_b
        self.intervenes = intervenes
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._w = w  # ndarray, or a callable producing it (g = I: w = -2e)
        self._p = (u_c, alpha, alpha_dot, alpha_max, K, C)

    @property
    def active(self) -> np.ndarray:
        """Deprecated alias of :attr:`intervenes` (warns ``DeprecationWarning``)."""
        renamed("LawBatchResult", "active", "intervenes", _WHY_BOOL)
        return self.intervenes

    _exact_rows: list[tuple[int, Any]] = []  # noqa: RUF012 - states of the extended path

    def __len__(self) -> int:
        return int(self.s.shape[0])

    def _patch(self, arr: np.ndarray, name: str) -> np.ndarray:
        """``arr`` with the states of the extended-range path replaced by their exact values."""
        if self._exact_rows:
            arr = np.array(arr, dtype=np.float64)
            for k, r1 in self._exact_rows:
                arr[k] = getattr(r1, name)
        return arr

    @cached_property
    def inside(self) -> np.ndarray:
        """``l > 0``."""
        return self.l > 0.0

    @cached_property
    def u_a(self) -> np.ndarray:
        r"""Applied inputs :math:`u_c + u_b`, shape (N, m)."""
        return self._p[0] + self.u_b

    @cached_property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = -2 g^\top e`, shape (N, m)."""
        return self._w() if callable(self._w) else self._w

    @cached_property
    def _barrier(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        B, D, dBda = _barrier_arrays(self.s, self.l, self._p[1])
        return self._patch(B, "B"), D, self._patch(dBda, "dB_dalpha")

    @property
    def B(self) -> np.ndarray:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return self._barrier[0]

    @property
    def dB_dalpha(self) -> np.ndarray:
        r""":math:`\partial B/\partial\alpha`."""
        return self._barrier[2]

    @cached_property
    def I(self) -> np.ndarray:  # noqa: E743 - the paper's name
        """Eq. 8, unscaled."""
        return self._patch(_smul_arr(self.scale, self.i), "I")

    @cached_property
    def Q(self) -> np.ndarray:
        """Eq. 8, unscaled (evaluated directly where the scale underflowed)."""
        _, alpha, alpha_dot, alpha_max, K, C = self._p
        B, _, dBda = self._barrier
        under = self.q == np.inf
        with np.errstate(over="ignore", invalid="ignore"):
            direct = (alpha / alpha_max) * (K * B + C) - _smul_arr(dBda, np.broadcast_to(alpha_dot, B.shape))
        return self._patch(
            np.where(under, direct, _smul_arr(self.scale, np.where(under, 0.0, self.q))), "Q"
        )

    @cached_property
    def J(self) -> np.ndarray:
        """Eq. 10, unscaled (zero inside)."""
        return self._patch(_smul_arr(self.scale, self.j), "J")

    @cached_property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D w^\top`, shape (N, m)."""
        return self._patch(_smul_arr(self.scale[:, None], self.w), "LgB")


_CHUNK = 8192


def _law_kernel(
    s: np.ndarray,
    i: np.ndarray,
    ww: np.ndarray,
    w_cols: list[np.ndarray],
    regular: np.ndarray,
    al: np.ndarray,
    ad: Any,
    am: Any,
    K: Any,
    C: Any,
    boundary_outside: bool,
    use_J: bool,
    offset: bool,
    out: tuple[np.ndarray, ...],
    tmp: list[np.ndarray],
    base: int,
) -> np.ndarray:
    """The scaled law on one chunk, writing ``u_b, active, l, D, q, j`` into ``out``.

    The same operations, in the same order, as the scalar form (in-place ufuncs on
    preallocated scratch arrays ``tmp``). Returns the mask of rows that need the
    scalar extended-range path (``regular`` false, or an overflow in J or u_b);
    the caller overwrites their outputs.
    """
    ub_o, act_o, l_o, D_o, q_o, j_o = out
    t1, t2, t3, t4, t5 = tmp[:5]
    b1, b2, b3 = tmp[5], tmp[6], tmp[7]
    with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
        np.multiply(al, al, out=t1)
        np.subtract(t1, s, out=l_o)  # l = alpha^2 - s
        a = np.divide(al, am, out=t2)  # a = alpha / alpha_max
        ins = np.greater(l_o, 0.0, out=b1)
        r = np.divide(s, l_o, out=t3)  # r = s / l
        # as the scalar form: D off float64's normal range (r < _R_LO, also l = inf) or
        # alpha / alpha_max underflowed -> the extended path (s = 0 at the centre is regular)
        np.less(r, _R_LO, out=b3)
        b3 &= ins
        b3 &= s > 0.0
        b3 |= (a < _TINY) & (al > 0.0)
        b3 |= (l_o == 0.0) & (s == 0.0) & (al > 0.0)  # alpha^2 underflowed at the centre
        t = np.divide(3.0, r, out=t4)
        np.add(t, 2.0, out=t)
        np.divide(1.0, t, out=t)  # t = 1 / (3/r + 2)
        np.multiply(r, 2.0, out=t5)
        np.add(t5, 3.0, out=t5)
        np.multiply(r, r, out=t1)
        np.multiply(t1, t5, out=D_o)  # D = r r (3 + 2r)
        np.multiply(l_o, t, out=t1)
        np.multiply(t1, K, out=t1)
        np.divide(C, D_o, out=t5)
        np.add(t1, t5, out=t1)
        np.multiply(a, t1, out=t1)  # a (K (l t) + C / D)
        np.multiply(al, 4.0, out=t5)
        np.multiply(t5, ad, out=t5)
        np.multiply(t5, t, out=t5)
        np.add(t1, t5, out=t1)  # q inside
        neg = np.less_equal(l_o, 0.0, out=b2) if boundary_outside else np.less(l_o, 0.0, out=b2)
        np.multiply(s, K, out=t5)
        np.add(t5, C, out=t5)
        np.multiply(a, t5, out=t5)  # a (K s + C)
        q_o.fill(0.0)  # sign(0) = 0 on the boundary
        np.negative(t5, out=q_o, where=neg)
        np.copyto(q_o, t1, where=ins)
        j_o.fill(0.0)
        if use_J:
            np.multiply(i, i, out=t3)
            np.multiply(ww, ww, out=t5)
            np.add(t3, t5, out=t3)
            np.sqrt(t3, out=j_o, where=neg)
            b3 |= neg & (j_o < _J_LO)  # as the scalar form: J underflowed -> the extended path
        np.add(i, j_o, out=t3)  # i + j
        if offset:
            np.greater(t3, q_o, out=act_o)
        else:
            np.greater(i, q_o, out=act_o)
        np.subtract(t3, q_o, out=t3)  # (i + j) - q
        np.negative(t3, out=t3)
        np.divide(t3, ww, out=t3)  # c = -((i + j) - q) / w.w
        np.logical_not(act_o, out=b2)
        t3[b2] = 0.0
        for k, wk in enumerate(w_cols):
            np.multiply(t3, wk, out=ub_o[:, k])
        ok = np.isfinite(t3, out=b2)
        for k in range(len(w_cols)):
            ok &= np.isfinite(ub_o[:, k])
        ok &= np.isfinite(j_o)
    np.logical_not(ins, out=b1)
    D_o[b1] = 1.0
    ok &= regular
    np.logical_not(b3, out=b3)
    ok &= b3
    irregular = ~ok
    bad = act_o & (ww == 0.0) & ok
    if bad.any():
        k = int(np.argmax(bad))
        raise NotACBFError(
            f"state {base + k}: the law must act (I > Q) but L_g B = 0; the barrier is not a CBF here"
        )
    return irregular


def proposed_law_batch(
    *,
    x_a: Any,
    x_h: Any,
    alpha: Any,
    alpha_dot: Any,
    xh_dot: Any,
    u_c: Any,
    K: Any,
    C: Any,
    alpha_max: Any,
    f: Any = None,
    g: Any = None,
    activation: Activation = "as_printed",
    sign_of_zero: float = 0.0,
    use_J: bool = True,
    out: LawBatchResult | None = None,
) -> LawBatchResult:
    r"""Batched :func:`proposed_law` over N states, vectorised numpy.

    Same parameters as :func:`proposed_law` with a leading axis N: ``x_a``
    (N, n); ``x_h``, ``xh_dot``, ``f`` (N, n) or (n,); ``u_c`` (N, m) or
    (m,); ``g`` (N, n, m) or (n, m); ``alpha``, ``alpha_dot``, ``K``, ``C``,
    ``alpha_max`` scalars or (N,). The arithmetic is the scalar form's, in the
    same order, so every state's result equals :func:`proposed_law`'s bit for
    bit. Work is done in cache-sized chunks of 8192 states.

    Parameters
    ----------
    x_a : array_like, shape (N, n)
        Vehicle states (m), one row per state, ``n >= 1``.
    x_h : array_like, shape (N, n) or (n,)
        Region centres (m); one centre is shared by all N states.
    alpha : float or array_like, shape (N,)
        Region radii (m), ``0 <= alpha <= alpha_max`` state by state.
    alpha_dot : float or array_like, shape (N,)
        :math:`\dot\alpha` (m/s).
    xh_dot : array_like, shape (N, n) or (n,)
        :math:`\dot x_h` (m/s).
    u_c : array_like, shape (N, m) or (m,)
        F-AC inputs (m/s for the single integrator).
    K, C : float or array_like, shape (N,)
        Gains of Definition 1, all ``> 0`` (K in 1/s, C in m^2/s).
    alpha_max : float or array_like, shape (N,)
        Largest radius (m), ``> 0``.
    f : array_like, shape (N, n) or (n,), optional
        The values :math:`f(x_a)`; default 0.
    g : array_like, shape (N, n, m) or (n, m), optional
        The values :math:`g(x_a)`; default the identity (``m = n``).
    activation : {"as_printed", "offset"}
        Switch condition of eq. 9, as in :func:`proposed_law` (default ``"as_printed"``).
    sign_of_zero : {0, -1}
        :math:`\mathrm{sign}(0)` in eqs. 8 and 10, as in :func:`proposed_law` (default 0).
    use_J : bool
        Include the term J (eq. 10), as in :func:`proposed_law` (default True).
    out : LawBatchResult, optional
        A previous result with the same N and m whose arrays are overwritten
        (like numpy's ``out=``), saving the allocation of about 65 bytes per
        state; it is returned. Arrays taken from it before stay aliased.

    Returns
    -------
    LawBatchResult

    Raises
    ------
    InvalidInputError
        As :func:`proposed_law`, for any state (the message names the argument and, for a
        radius above ``alpha_max``, the state); also an ``out`` of the wrong N or m.
    NotACBFError
        A state where the law must act but :math:`L_g B = 0` (the message gives its index).
    NumericalRangeError
        As :func:`proposed_law`.
    """
    xa = as_array("x_a", x_a, (None, None))
    N, n = xa.shape
    if n == 0:
        raise ShapeError("x_a", x_a, "shape (N, n) with n >= 1")
    xh = _batch_vec("x_h", x_h, N, n)
    xhd = _batch_vec("xh_dot", xh_dot, N, n)
    al = _batch_scalar("alpha", alpha, N, nonnegative=True)
    ad = _batch_param("alpha_dot", alpha_dot, N)
    Kf = _batch_param("K", K, N, positive=True)
    Cf = _batch_param("C", C, N, positive=True)
    am = _batch_param("alpha_max", alpha_max, N, positive=True)
    over = al > am
    if over.any():
        k = int(np.argmax(over))
        amk = am if np.ndim(am) == 0 else am[k]
        raise OutOfRangeError("alpha", al[k], f"alpha <= alpha_max = {amk!r} (state {k})")
    check_choice("activation", activation, ACTIVATIONS)
    sz = _check_sign_of_zero(sign_of_zero)
    if not isinstance(use_J, (bool, np.bool_)):
        raise ShapeError("use_J", use_J, "a bool")
    fv = None if f is None else _batch_vec("f", f, N, n)
    G = None
    if g is None:
        m = n
        uc = _batch_vec("u_c", u_c, N, n)
    else:
        G = as_array("g", g, (None, n, "m") if np.ndim(g) == 3 else (n, "m"))
        if G.ndim == 3 and G.shape[0] != N:
            raise ShapeError("g", g, f"shape ({N}, {n}, m) or ({n}, m)", f"got shape {G.shape}")
        m = G.shape[-1]
        if m == 0:
            raise ShapeError("g", g, f"shape ({n}, m) with m >= 1")
        uc = _batch_vec("u_c", u_c, N, m)

    if out is not None:
        if not isinstance(out, LawBatchResult) or out.u_b.shape != (N, m):
            raise ShapeError("out", out, f"a LawBatchResult of a previous call with N={N}, m={m}")
        ub, active, s, l, D, i, q, j = out.u_b, out.intervenes, out.s, out.l, out.scale, out.i, out.q, out.j
    else:
        ub = np.empty((N, m))
        active = np.empty(N, dtype=bool)
        s, l, D, i, q, j = (np.empty(N) for _ in range(6))
    w_all = None if G is None else np.empty((N, m))
    c_max = min(N, _CHUNK)
    tmp = [np.empty(c_max) for _ in range(5)] + [np.empty(c_max, dtype=bool) for _ in range(3)]
    e_cols = [np.empty(c_max) for _ in range(n)]
    d_cols = [np.empty(c_max) for _ in range(n)]
    w_cols_g = None if G is None else [np.empty(c_max) for _ in range(m)]
    cww_g = np.empty(c_max)
    t_a = np.empty(c_max)

    def rows(arr: Any, k0: int, k1: int) -> Any:
        return arr[k0:k1] if np.ndim(arr) >= 1 and np.shape(arr)[0] == N and N > 1 else arr

    offset = activation == "offset"
    exact_rows: list[tuple[int, _ExactLawResult]] = []
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        for k0 in range(0, N, _CHUNK):
            k1 = min(N, k0 + _CHUNK)
            c = k1 - k0
            xh_c, xa_c, xhd_c, uc_c = rows(xh, k0, k1), xa[k0:k1], rows(xhd, k0, k1), rows(uc, k0, k1)
            f_c = None if fv is None else rows(fv, k0, k1)
            cs = s[k0:k1]
            ci = i[k0:k1]
            ta = t_a[:c]
            e = [col[:c] for col in e_cols]
            d = [col[:c] for col in d_cols]
            for k in range(n):
                np.subtract(xh_c[:, k], xa_c[:, k], out=e[k])
                if f_c is None:
                    np.copyto(d[k], np.broadcast_to(xhd_c[:, k], (c,)))
                else:
                    np.subtract(xhd_c[:, k], f_c[:, k], out=d[k])
            np.multiply(e[0], e[0], out=cs)
            for k in range(1, n):
                np.multiply(e[k], e[k], out=ta)
                np.add(cs, ta, out=cs)
            if G is None:
                # g = I: w = -2e, i = 2 e.(xh_dot - f - u_c), w.w = 4 s (as the scalar form)
                for k in range(n):
                    np.subtract(d[k], uc_c[:, k], out=d[k])
                np.multiply(e[0], d[0], out=ci)
                for k in range(1, n):
                    np.multiply(e[k], d[k], out=ta)
                    np.add(ci, ta, out=ci)
                np.multiply(ci, 2.0, out=ci)
                cww = np.multiply(cs, 4.0, out=cww_g[:c])
                w_cols = [np.multiply(ek, -2.0, out=dk) for ek, dk in zip(e, d)]  # reuse d
                regular = (cs > _S_LO) & (cs < _S_HI / 4.0)
                zero = cs == 0.0
                if zero.any():  # exactly at the centre is regular; an underflowed s is not
                    exact = zero.copy()
                    for ek in e:
                        exact &= ek == 0.0
                    regular |= exact
            else:
                Gc = G if G.ndim == 2 else G[k0:k1]
                w_cols = [col[:c] for col in w_cols_g]  # type: ignore[union-attr]
                for kk in range(m):
                    np.multiply(Gc[..., 0, kk], e[0], out=w_cols[kk])
                    for k in range(1, n):
                        np.multiply(Gc[..., k, kk], e[k], out=ta)
                        np.add(w_cols[kk], ta, out=w_cols[kk])
                    np.multiply(w_cols[kk], -2.0, out=w_cols[kk])
                    w_all[k0:k1, kk] = w_cols[kk]  # type: ignore[index]
                np.multiply(e[0], d[0], out=ci)
                for k in range(1, n):
                    np.multiply(e[k], d[k], out=ta)
                    np.add(ci, ta, out=ci)
                np.multiply(ci, 2.0, out=ci)
                ucb = np.broadcast_to(uc_c, (c, m))
                cww = cww_g[:c]
                np.multiply(w_cols[0], w_cols[0], out=cww)
                np.multiply(w_cols[0], ucb[:, 0], out=ta)
                np.add(ci, ta, out=ci)
                for k in range(1, m):
                    np.multiply(w_cols[k], ucb[:, k], out=ta)
                    np.add(ci, ta, out=ci)
                    np.multiply(w_cols[k], w_cols[k], out=ta)
                    np.add(cww, ta, out=cww)
                e_zero = e[0] == 0.0
                for ek in e[1:]:
                    e_zero &= ek == 0.0
                w_zero = w_cols[0] == 0.0
                for wk in w_cols[1:]:
                    w_zero &= wk == 0.0
                regular = (((cs > _S_LO) & (cs < _S_HI)) | e_zero) & (
                    ((cww > _S_LO) & (cww < _S_HI)) | w_zero
                )
            regular &= np.isfinite(ci)
            irregular = _law_kernel(
                cs, ci, cww, w_cols, regular, al[k0:k1], rows(ad, k0, k1), rows(am, k0, k1),
                rows(Kf, k0, k1), rows(Cf, k0, k1), sz == -1.0, bool(use_J), offset,
                (ub[k0:k1], active[k0:k1], l[k0:k1], D[k0:k1], q[k0:k1], j[k0:k1]),
                [arr[:c] for arr in tmp], k0,
            )
            for kk in (np.flatnonzero(irregular) + k0).tolist():  # rare: the scalar extended path
                r1 = _law_floats(
                    xa[kk].tolist(), _row(xh, kk), _row(xhd, kk), _row(uc, kk),
                    None if fv is None else _row(fv, kk),
                    None if G is None else (G if G.ndim == 2 else G[kk]).tolist(),
                    float(al[kk]), float(_row(ad, kk)), float(_row(Kf, kk)), float(_row(Cf, kk)),
                    float(_row(am, kk)), sz, bool(use_J), offset,
                )
                ub[kk] = r1.u_b
                active[kk] = r1.intervenes
                s[kk], l[kk], D[kk], i[kk], q[kk], j[kk] = r1.s, r1.l, r1.scale, r1.i, r1.q, r1.j
                if w_all is not None:
                    w_all[kk] = r1._p[0]
                if isinstance(r1, _ExactLawResult):
                    exact_rows.append((kk, r1))

    if G is None:
        def w_lazy() -> np.ndarray:
            return -2.0 * (xh - xa)
        w_arg: Any = w_lazy
    else:
        w_arg = w_all
    args = (ub, active, s, l, D, i, q, j, w_arg, np.broadcast_to(uc, (N, m)), al, ad, am, Kf, Cf)
    if out is not None:
        out.__dict__.clear()  # drop cached derived properties
        out.__init__(*args)  # type: ignore[misc]
        res = out
    else:
        res = LawBatchResult(*args)
    if exact_rows:
        res._exact_rows = exact_rows
    return res


def _row(arr: Any, k: int) -> Any:
    """Row ``k`` of a per-state array (as a list for vectors), or the shared value."""
    if isinstance(arr, np.ndarray) and arr.ndim >= 1:
        row = arr[k] if arr.shape[0] > 1 or k == 0 else arr[0]
        return row.tolist() if row.ndim else float(row)
    return arr


def _batch_param(name: str, value: Any, N: int, **kw: bool) -> Any:
    """A per-state parameter: a Python float if scalar (cheap broadcasting), else (N,)."""
    if np.ndim(value) == 0:
        return as_float(name, value, **kw)
    return _batch_scalar(name, value, N, **kw)

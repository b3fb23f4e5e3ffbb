r"""The certificate of :mod:`hcbf_qp.certificate` as a CasADi Function, for one problem shape.

For a QP of fixed shape (``k`` variables, ``r`` inequality rows, a fixed Hessian ``P``, a
fixed pattern of finite bounds; no equalities) and given multipliers, the four residuals of
:func:`hcbf_qp.certificate.certify` (primal feasibility, stationarity, dual sign,
complementarity, each relative to the problem's scale :math:`S`) are a straight-line
computation: this module writes it as one SX Function, so that a compiled step can certify its
own answer in the same call that solves it (:class:`hcbf_qp.fused_rows.FusedRowsQP` calls it
inside its graph, after the conic) and Python only reads the verdict.

The arithmetic is that of :func:`hcbf_qp.certificate._certify_lists` with given multipliers,
operation for operation and in the same order (the row products :math:`G_j x` term by term
from :math:`-h_j`, the gradient :math:`q + P x` from :math:`q`, its scale from
:math:`(Px)_i = g_i - q_i`, the multipliers' terms added row by row, then the bounds'), so the
residuals are the same doubles, the same to the last bit up to the sign of a zero (tested
field by field in ``tests/test_certificate_graph.py``). Three details keep it so:

* every entry of ``G`` and ``P`` is an input symbol, so a zero entry's product is computed as
  Python computes it (CasADi drops products with a constant zero, which differ where ``x`` is
  not finite: ``0 * inf`` is NaN);
* ``q`` enters twice, as two symbols fed with the same values: the gradient is built from one
  and its scale's :math:`g_i - q_i` subtracts the other, because CasADi simplifies
  :math:`(q + t) - q` to :math:`t`, which is not the same double;
* maxima are ``fmax`` chains from ``0``, which, like Python's ``if v > s`` comparisons, skip a
  NaN.

A non-finite answer or multiplier is refused by both: the primal residual is :math:`+\infty`
for a non-finite ``x``, the dual-sign residual :math:`+\infty` for a non-finite multiplier.

The Function's one input is the flat vector ``[x (k), z (r), z_box (k), G (r*k, row by
row), h (r), q (k), q again (k), lb (k), ub (k), P (k*k, row by row), tol]`` (``lb``/``ub`` entries without a
bound in the pattern are not read) and its one output the vector of :data:`OUT` followed by
the row-active flags (r), the lower-active flags (k) and the upper-active flags (k).
:class:`CompiledCertificate` binds it to buffers for a call from Python and returns a
:class:`~hcbf_qp.certificate.Certificate`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from .certificate import Certificate, _certify_lists

__all__ = ["OUT", "CompiledCertificate", "certificate_function"]

OUT = ("ok", "primal", "stationarity", "dual_sign", "complementarity", "scale", "code")
"""The first entries of the Function's output: the verdict (1.0 or 0.0), the four residuals, the
scale :math:`S` and ``code`` = :math:`\\sum_j 2^j\\,[\\text{row } j \\text{ active}] + \\sum_i
2^{r+i}\\,[x_i \\text{ at its lower bound}] + \\sum_i 2^{r+k+i}\\,[x_i \\text{ at its upper
bound}]` (an exact integer in a double while :math:`r + 2k \\le 53`)."""


_N_OUT = len(OUT)


def _finite(e: Any) -> Any:
    return ca.fabs(e) < ca.inf  # False for +-inf and NaN (``e * 0 == 0`` simplifies to 1)


def certificate_function(
    P: Sequence[Sequence[float]],
    r: int,
    lower: Sequence[bool],
    upper: Sequence[bool],
    box: bool,
    name: str = "certificate",
) -> ca.Function:
    r"""The certificate of one QP shape as an SX Function (module docstring for the layout).

    Parameters
    ----------
    P : sequence of sequence of float, shape (k, k)
        The QP's Hessian (its shape; the values are an input of the Function).
    r : int
        The number of inequality rows :math:`G x \le h` (every ``h`` finite).
    lower, upper : sequence of bool, length k
        Which variables have a finite lower / upper bound.
    box : bool
        Whether the bound multipliers ``z_box`` are read (``_certify_lists`` with ``lb``/``ub``
        given); False: no bounds at all, ``z_box`` taken as zero (``lower``/``upper`` must
        then be all False).
    name : str, optional
        The Function's name.

    Returns
    -------
    casadi.Function
        ``v (flat input) -> out`` (:data:`OUT`, then the active flags).
    """
    Pl = [[float(v) for v in row] for row in P]
    k = len(Pl)
    lower = [bool(v) for v in lower]
    upper = [bool(v) for v in upper]
    if any(len(row) != k for row in Pl) or len(lower) != k or len(upper) != k:
        raise ValueError("P must be k x k and lower, upper of length k")
    if not box and (any(lower) or any(upper)):
        raise ValueError("bounds without box multipliers")
    n_in = k + r + k + r * k + r + 4 * k + k * k + 1
    v = ca.SX.sym("v", n_in)
    o = 0
    x = [v[o + i] for i in range(k)]
    o += k
    z = [v[o + j] for j in range(r)]
    o += r
    zb = [v[o + i] for i in range(k)]
    o += k
    G = [[v[o + j * k + i] for i in range(k)] for j in range(r)]
    o += r * k
    h = [v[o + j] for j in range(r)]
    o += r
    qg = [v[o + i] for i in range(k)]
    o += k
    qs = [v[o + i] for i in range(k)]
    o += k
    lb = [v[o + i] for i in range(k)]
    o += k
    ub = [v[o + i] for i in range(k)]
    o += k
    Ps = [[v[o + i * k + j] for j in range(k)] for i in range(k)]
    o += k * k
    tol = v[o]
    zero = ca.SX(0.0)
    inf = ca.SX(math.inf)
    # -- primal feasibility, and the relative slacks (rows, then lower, then upper bounds) --
    primal: Any = zero
    gn = []
    slack = []
    for j in range(r):
        g_n: Any = zero
        for a in G[j]:
            g_n = ca.fmax(g_n, ca.fabs(a))
        gn.append(g_n)
        acc = -h[j]
        for a, xv in zip(G[j], x):
            acc = acc + a * xv
        sc = ca.fmax(g_n, ca.fabs(h[j]))
        sc = ca.if_else(sc == 0.0, 1.0, sc)
        s = -acc / sc
        slack.append(s)
        primal = ca.fmax(primal, -s)
    lo_sl: list[Any] = [None] * k
    up_sl: list[Any] = [None] * k
    for i in range(k):
        if lower[i]:
            s = (x[i] - lb[i]) / ca.fmax(1.0, ca.fabs(lb[i]))
            lo_sl[i] = s
            primal = ca.fmax(primal, -s)
    for i in range(k):
        if upper[i]:
            s = (ub[i] - x[i]) / ca.fmax(1.0, ca.fabs(ub[i]))
            up_sl[i] = s
            primal = ca.fmax(primal, -s)
    # -- the gradient and its floor scale ------------------------------------------------
    pmax: Any = zero
    g = []
    scale: Any = zero
    for i in range(k):
        acc = qg[i]
        for p, xv in zip(Ps[i], x):
            acc = acc + p * xv
            pmax = ca.fmax(pmax, ca.fabs(p))
        g.append(acc)
        scale = ca.fmax(scale, ca.fabs(acc - qs[i]))
        scale = ca.fmax(scale, ca.fabs(qs[i]))
    scale = ca.fmax(scale, pmax)
    # -- stationarity, dual sign, complementarity -----------------------------------------
    res = list(g)
    for j in range(r):
        scale = ca.fmax(scale, ca.fabs(z[j]) * gn[j])
        for i in range(k):
            res[i] = res[i] + z[j] * G[j][i]
    if box:
        for i in range(k):
            scale = ca.fmax(scale, ca.fabs(zb[i]))
            res[i] = res[i] + zb[i]
    scale = ca.if_else(scale > 0.0, scale, 1.0)
    worst: Any = zero
    for i in range(k):
        worst = ca.fmax(worst, ca.fabs(res[i]))
    stat = worst / scale
    dual: Any = zero
    comp: Any = zero
    for j in range(r):
        t = ca.fabs(z[j]) * gn[j] / scale
        dual = ca.fmax(dual, ca.if_else(z[j] < 0.0, t, 0.0))
        comp = ca.fmax(comp, ca.if_else(slack[j] > 0.0, t * slack[j], 0.0))
    if box:
        for i in range(k):
            t = ca.fabs(zb[i]) / scale
            if upper[i]:
                comp = ca.fmax(comp, ca.if_else((zb[i] > 0.0) * (up_sl[i] > 0.0), t * up_sl[i], 0.0))
            else:  # a multiplier against a side without a bound
                dual = ca.fmax(dual, ca.if_else(zb[i] > 0.0, t, 0.0))
            if lower[i]:
                comp = ca.fmax(comp, ca.if_else((zb[i] < 0.0) * (lo_sl[i] > 0.0), t * lo_sl[i], 0.0))
            else:
                dual = ca.fmax(dual, ca.if_else(zb[i] < 0.0, t, 0.0))
    # -- not finite: refused --------------------------------------------------------------
    fin_x: Any = 1
    for xv in x:
        fin_x = fin_x * _finite(xv)
    fin_m: Any = 1
    for zv in z + (zb if box else []):
        fin_m = fin_m * _finite(zv)
    primal = ca.if_else(fin_x, primal, inf)
    dual = ca.if_else(fin_m, dual, inf)
    ok = (primal <= tol) * (stat <= tol) * (dual <= tol) * (comp <= tol)
    # -- active sets ----------------------------------------------------------------------
    flags: list[Any] = []
    for j in range(r):
        flags.append((-tol <= slack[j]) * (slack[j] <= tol))
    for sl in (lo_sl, up_sl):
        for i in range(k):
            flags.append(zero if sl[i] is None else (-tol <= sl[i]) * (sl[i] <= tol))
    code: Any = zero
    for bit, fl in enumerate(flags):
        code = code + fl * float(2**bit)
    out = ca.vertcat(ok, primal, stat, dual, comp, scale, code, *flags)
    return ca.Function(name, [v], [out])


class CompiledCertificate:
    r"""A :func:`certificate_function` bound to buffers: the certificate of one QP shape from Python.

    The same verdict as :func:`hcbf_qp.certificate._certify_lists` with given multipliers
    (every field of the :class:`~hcbf_qp.certificate.Certificate`; an answer it refuses is
    worded by ``_certify_lists`` itself), for the shield's routes that hold their solver's
    multipliers (the native kernels may call it).

    Parameters
    ----------
    P : sequence of sequence of float, shape (k, k)
        The QP's Hessian.
    r : int
        The number of inequality rows.
    lower, upper : sequence of bool, length k
        Which variables have a finite lower / upper bound.
    box : bool
        Whether bound multipliers are read (bounds given); see :func:`certificate_function`.

    Attributes
    ----------
    function : casadi.Function
        The compiled certificate.
    k, r : int
        Its shape.
    """

    def __init__(self, P: Sequence[Sequence[float]], r: int, lower: Sequence[bool], upper: Sequence[bool],
                 box: bool) -> None:
        self.function = certificate_function(P, r, lower, upper, box)
        self.P_list = [[float(v) for v in row] for row in P]
        self._P_flat = [v for row in self.P_list for v in row]
        self._P_src: Any = None  # the last Hessian given to raw() (its flat copy is _P_flat)
        self._sets: dict[float, tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]] = {}
        self.k = len(self.P_list)
        self.r = int(r)
        self.lower = tuple(bool(v) for v in lower)
        self.upper = tuple(bool(v) for v in upper)
        self.box = bool(box)
        self._zin = np.zeros(self.function.nnz_in(0))
        self._zout = np.zeros(self.function.nnz_out(0))
        buf, trig = self.function.buffer()
        buf.set_arg(0, memoryview(self._zin))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(self._zout))  # type: ignore[call-arg, arg-type]
        self._buf = buf
        self._run = trig
        self._pack = struct.Struct(f"{self._zin.size}d").pack_into
        self._unpack = struct.Struct(f"{self._zout.size}d").unpack_from
        self._zin_mv = memoryview(self._zin)  # type: ignore[arg-type]
        self._zout_mv = memoryview(self._zout)  # type: ignore[arg-type]

    def raw(
        self, x: Sequence[float], z: Sequence[float], z_box: Sequence[float] | None,
        G: Sequence[Sequence[float]], h: Sequence[float], q: Sequence[float], lb: Sequence[float] | None,
        ub: Sequence[float] | None, tol: float, P: Sequence[Sequence[float]] | None = None,
    ) -> tuple[float, ...]:
        """The Function's output for these values (:data:`OUT`, then the flags).

        Parameters
        ----------
        x, z, z_box, G, h, q, lb, ub, tol
            As :meth:`__call__`.
        P : sequence of sequence of float, optional
            The Hessian of this call (default: the one given at construction).
        """
        k = self.k
        vals = [*x, *z, *(z_box if z_box is not None else [0.0] * k)]
        for row in G:
            vals += row
        vals += h
        vals += q
        vals += q
        vals += lb if lb is not None else [-math.inf] * k
        vals += ub if ub is not None else [math.inf] * k
        if P is not None and P is not self._P_src:  # a new Hessian (a kernel's weights rewritten)
            flat: list[float] = []
            for row in P:
                flat += row
            self._P_src, self._P_flat = P, flat
        vals += self._P_flat
        vals.append(tol)
        self._pack(self._zin_mv, 0, *vals)
        self._run()
        out: tuple[float, ...] = self._unpack(self._zout_mv)
        return out

    def __call__(
        self, x: Sequence[float], z: Sequence[float], z_box: Sequence[float] | None,
        G: Sequence[Sequence[float]], h: Sequence[float], q: Sequence[float], lb: Sequence[float] | None,
        ub: Sequence[float] | None, tol: float,
    ) -> Certificate:
        """The :class:`~hcbf_qp.certificate.Certificate` of ``x`` with the multipliers ``z``, ``z_box``.

        Parameters
        ----------
        x : sequence of float, length k
            The answer.
        z : sequence of float, length r
            Its row multipliers.
        z_box : sequence of float, length k, or None
            Its bound multipliers (None without bounds: ``box=False``).
        G : sequence of rows, r x k
            The inequality rows.
        h : sequence of float, length r
            Their right-hand sides (finite).
        q : sequence of float, length k
            The linear term.
        lb, ub : sequence of float, length k, or None
            The bounds (entries outside the pattern are not read).
        tol : float
            The tolerance of each residual.
        """
        o = self.raw(x, z, z_box, G, h, q, lb, ub, tol)
        if o[0] != 1.0:  # refused: the general routine words it (and gives the same numbers)
            return _certify_lists(self.P_list, list(q), list(x), [list(g) for g in G], list(h), [], [],
                                  None if lb is None else list(lb), None if ub is None else list(ub),
                                  list(z), None, None if z_box is None else list(z_box), float(tol))
        return self.certificate(o, z, z_box, tol)

    def certificate(self, o: Sequence[float], z: Sequence[float], z_box: Sequence[float] | None,
                    tol: float) -> Certificate:
        """The :class:`~hcbf_qp.certificate.Certificate` of an accepted output ``o`` of the Function.

        Parameters
        ----------
        o : sequence of float
            The Function's output (:data:`OUT`, then the flags), with ``ok == 1``.
        z, z_box : sequence of float or None
            The multipliers the Function was given.
        tol : float
            The tolerance it was given.
        """
        k, r = self.k, self.r
        code = o[6]
        sets = self._sets.get(code) if r + 2 * k <= 52 else None
        if sets is None:
            fl = o[_N_OUT : _N_OUT + r + 2 * k]
            act = tuple([j for j in range(r) if fl[j] == 1.0])
            alo: tuple[int, ...] = ()
            aup: tuple[int, ...] = ()
            if self.box:
                alo = tuple([i for i in range(k) if fl[r + i] == 1.0])
                aup = tuple([i for i in range(k) if fl[r + k + i] == 1.0])
            sets = (act, alo, aup)
            if r + 2 * k <= 52 and len(self._sets) < 4096:
                self._sets[code] = sets
        zb = tuple(z_box) if (self.box and z_box is not None) else (0.0,) * k
        return tuple.__new__(Certificate, (True, o[1], o[2], o[3], o[4], float(tol), o[5], "", tuple(z), (),
                                           zb, False, *sets))

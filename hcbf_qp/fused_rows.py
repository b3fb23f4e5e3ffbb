r"""Any shield's step as one compiled CasADi Function: every row, equilibration, slack and QP.

:class:`~hcbf_qp.fused.FusedRegionQP` fuses a lone :class:`~hcbf_qp.region.RegionLaw` row;
this module fuses every shield on a CasADi ``conic`` backend (``casadi_daqp``,
``casadi_qpoases``) whose row sources are all of the kinds whose row is a closed CasADi
expression of the state, the nominal input and the parameters:

* :class:`~hcbf_qp.barrier.ZeroingBarrier` (:math:`a = -L_g h`,
  :math:`b = L_f h + L_g h\,u_c + \partial_t h + \kappa(h)`; a non-linear class-K through its
  :meth:`~hcbf_qp.classk.ClassK.sx`),
* :class:`~hcbf_qp.barrier.GrowthBarrier` (:math:`a = L_g B`, :math:`b = K B + C - I`),
* :class:`~hcbf_qp.hocbf.HighOrderBarrier` (its chain Function, the last order's row),
* :class:`~hcbf_qp.region.RegionLaw` (:func:`hcbf_qp.fused.region_row`),
* any of these under :class:`~hcbf_qp.formulation.sources.Renamed` parameters,

each read from the source's own compiled Function (``SymbolicBarrier.step_function``,
``HighOrderBarrier.function``, ``Region.function``), called symbolically: nothing of the
sources is rebuilt or restructured. One SX Function then chains the rows (the arithmetic of
their ``row_values``, in the same order), each row's equilibration by
:math:`\max(\max_k|a_{jk}|, |b_j|)` (:func:`~hcbf_qp.shield.assemble.row_scale`), the soft rows'
slack columns (in the equilibrated row's units, the penalty at the row's scale: the conic solves
:math:`\sigma' = \sigma / c`, :mod:`hcbf_qp.shield.assemble`; weights fixed when the shield is
built; the answer is mapped back, :math:`\sigma = c\sigma'`, before it is certified and read), the input
limits :math:`u_{min} - u_c \le u_b \le u_{max} - u_c` and the reference objective's
:math:`q = 2W(u_c - u_{ref})`; an MX Function puts the conic after it, and
``Function.buffer()`` binds it to numpy arrays: a step is one ``struct`` pack, one trigger and
one unpack.

The answer is judged in the same call: after the conic, the graph runs the certificate
(:mod:`hcbf_qp.certificate_graph`: the residuals of :func:`hcbf_qp.certificate._certify_lists`,
to the bit, on the equilibrated rows the conic solved, with the conic's multipliers, slack
columns and input limits included) and writes its verdict and active set beside the answer;
:func:`hcbf_qp.shield.verdict.fused_rows` reads them.

Anything unusual takes the shield's general path, which reports it properly, and is counted
in :attr:`FusedRowsQP.fallbacks` by reason:

* ``"input"``: a parameter or rate that is not a float, a list of floats or a float64 array of
  its dimension, a missing or extra name (the general path raises the typed error);
* ``"irregular"``: a row or term not finite, a growth barrier below zero, a zero row
  :math:`0\cdot u_b \le b < 0`, a region row the law cannot use (radius out of range, a scaled
  quantity out of :data:`~hcbf_qp.paper.SCALED_RANGE`, :math:`L_g B = 0` while active), or a
  single hard row the input limits cannot meet (:math:`\min_{box}\hat a u > \hat b`): such a
  step hands the conic harmless rows and the flag sends it on;
* ``"uncertified"``: the certificate did not accept the conic's answer (several rows that
  conflict, an iteration limit, an inaccurate answer): the conic is built without
  ``error_on_fail`` (a failure inside the MX graph would print the conic's inputs), so a
  failed solve is known by its answer alone; the general path solves the step again, maps the
  status and applies the policy;
* ``"solver"``: the compiled call raised, or stopped before it wrote its output (the flag slot
  is cleared and the verdict slot marked unwritten before each call, so that a stale output
  from the previous step is never read: a qpOASES conic that fails on an infeasible problem
  stops the graph after the rows' flag is written and before the certificate runs).
"""

from __future__ import annotations

import contextlib
import struct
import sys
import time
from collections import Counter
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from .certificate_graph import OUT as CERT_OUT
from .certificate_graph import certificate_function
from .shield.assemble import slack_penalty
from .solvers.base import DISCARD, quiet_stdout

__all__ = ["FusedRowsQP", "fusable"]

_perf = time.perf_counter
_F64 = np.float64
_F64_DTYPE = np.dtype(np.float64)


def _quiet(on: bool) -> Any:
    return quiet_stdout() if on else contextlib.nullcontext()


def _unwrap(src: Any) -> tuple[Any, dict[str, str]]:
    """The source under :class:`~hcbf_qp.formulation.sources.Renamed`, and its name map."""
    # by duck type: the formulation layer sits above this one
    to = getattr(src, "_to", None)
    if type(src).__name__ == "Renamed" and hasattr(src, "source") and isinstance(to, dict):
        return src.source, dict(src._to)
    return src, {}


def _kind(src: Any) -> str | None:
    """``"zeroing"``, ``"growth"``, ``"hocbf"``, ``"region"`` or None (not fusable)."""
    from .barrier import GrowthBarrier, ZeroingBarrier
    from .hocbf import HighOrderBarrier
    from .region import RegionLaw

    inner, _ = _unwrap(src)
    t = type(inner)
    if t is ZeroingBarrier:
        return "zeroing"
    if t is GrowthBarrier:
        return "growth"
    if t is HighOrderBarrier:
        return "hocbf"
    if t is RegionLaw:
        return "region"
    return None


def fusable(sources: Any) -> bool:
    """Whether every row source is of a kind this module compiles (module docstring).

    Parameters
    ----------
    sources : sequence of RowSource
        The shield's row sources.
    """
    return all(_kind(s) is not None and int(getattr(s, "n_rows", 1)) == 1 for s in sources)


def _sum(v: Any) -> Any:
    acc = v[0]
    for k in range(1, v.numel()):
        acc = acc + v[k]
    return acc


def _dot(a: Any, b: Any, m: int) -> Any:
    acc: Any = 0.0
    for k in range(m):
        acc = acc + a[k] * b[k]
    return acc


def _finite(e: Any) -> Any:
    return ca.fabs(e) < ca.inf  # 0 for +-inf and NaN (``e * 0 == 0`` is simplified to 1 by CasADi)


def _row(src: Any, x: Any, uc: Any, P: Any, R: Any, m: int) -> tuple[list[Any], Any, Any]:
    """One source's row ``(a, b, regular)`` in SX; ``P(name)``, ``R(name)`` give the symbols."""
    inner, to = _unwrap(src)

    def p(k: str) -> Any:
        return P(to.get(k, k))

    def r(k: str) -> Any:
        return R(to.get(k, k))

    kind = _kind(src)
    if kind in ("zeroing", "growth"):
        bar = inner.barrier
        n = bar.n
        z = ca.vertcat(x, *[p(k) for k in bar.parameters], *[r(k) for k in bar.varying])
        o = bar.step_function(z)
        lg = [o[2 + n + k] for k in range(m)]
        lf = o[1 + n]
        dt = o[o.numel() - 1]
        ok = _finite(_sum(o))
        if kind == "zeroing":
            h = o[0]
            kh = inner.gamma * h if inner.gamma is not None else inner.class_k.sx(h)
            b = lf + _dot(lg, uc, m) + dt + kh
            return [-v for v in lg], b, ok * _finite(b)
        B = o[0]
        I = lf + dt
        for k in range(m):
            I = I + lg[k] * uc[k]
        b = (inner.K * B + inner.C) - I
        return list(lg), b, ok * _finite(b) * (B >= 0)
    if kind == "hocbf":
        z = ca.vertcat(x, *[p(k) for k, _ in inner._pdims], *[r(k) for k, _ in inner._rdims])
        o = inner.function(z)
        order = inner.order
        lg = [o[order + 2 + k] for k in range(m)]
        psi = o[order - 1]
        ok = _finite(_sum(o))
        if inner.growth is not None and order == 1:
            Kg, Cg = inner.growth
            I = o[order] + o[order + 1]
            for k in range(m):
                I = I + lg[k] * uc[k]
            b = (Kg * psi + Cg) - I
            return list(lg), b, ok * _finite(b)
        kap = inner._last_gain * psi if inner._last_gain is not None else o[o.numel() - 1]
        b = o[order] + _dot(lg, uc, m) + o[order + 1] + kap
        return [-v for v in lg], b, ok * _finite(b)
    # region
    from .fused import region_row

    law = inner
    reg = law.region
    z = ca.vertcat(x, p("x_h"), *[p(k) for k, _ in law._theta_dims], r("x_h"),
                   *[r(k) for k, _ in law._theta_rate_dims], uc)
    al, ad = p("alpha"), r("alpha")
    a, b, ok = region_row(law, z, al, ad)
    assert reg.m == m
    ok = ok * (al >= 0) * (al <= law.alpha_max) * _finite(ad)
    return [a[k] for k in range(m)], b, ok


class RowGraph(NamedTuple):
    """A shield's rows in CasADi symbols, equilibrated.

    What :class:`FusedRowsQP` and :class:`hcbf_qp.fused_native.FusedNativeQP` both build before
    their QPs.

    ``zs`` is the step's input ``z = (x, u_c, parameters, rates[, u_ref])`` by the shield's
    names (``pspec``/``rspec``: name and dimension); row ``j`` is ``a_j . u_b <= b_j`` as its
    source gives it (``rows_a``, ``rows_b``) and divided by ``s_j = max(|b_j|, |a_j|_inf)`` (1 where
    that is 0): ``ah``, ``bh``, ``scs``. ``regular`` is 1 where every row is finite and no row is
    ``0 . u_b <= b < 0`` (the general path takes such a step).
    """

    pspec: tuple[tuple[str, int], ...]
    rspec: tuple[tuple[str, int], ...]
    zs: Any
    x: Any
    uc: Any
    uref: Any
    rows_a: list[list[Any]]
    rows_b: list[Any]
    regular: Any
    scs: list[Any]
    ah: list[list[Any]]
    bh: list[Any]


def row_graph(sh: Any, reference: bool) -> RowGraph:
    """The shield's rows in symbols, equilibrated (:class:`RowGraph`).

    Parameters
    ----------
    sh : Shield
        The shield (its sources, dimensions and parameter and rate names are read).
    reference : bool
        Whether the input ends with the reference input ``u_ref`` (``m`` more entries).
    """
    m, n = sh.m, sh.n
    dims: dict[str, int] = {}
    for s in sh.sources:
        for nm, d in s.parameters.items():
            if dims.setdefault(nm, int(d)) != int(d):
                raise ValueError(f"parameter {nm!r} has two dimensions")
    pspec = tuple((nm, dims[nm]) for nm in sh._param_names)
    rspec = tuple((nm, dims[nm]) for nm in sh._rate_names)
    n_in = n + m + sum(d for _, d in pspec) + sum(d for _, d in rspec)
    n_in += m if reference else 0
    zs = ca.SX.sym("z", n_in)
    x = zs[:n]
    uc = zs[n : n + m]
    off = n + m
    psym: dict[str, Any] = {}
    for nm, d in pspec:
        psym[nm] = zs[off : off + d]
        off += d
    rsym: dict[str, Any] = {}
    for nm, d in rspec:
        rsym[nm] = zs[off : off + d]
        off += d
    uref = zs[off : off + m] if reference else None
    rows_a: list[list[Any]] = []
    rows_b: list[Any] = []
    regular: Any = 1
    for s in sh.sources:
        a, b, ok = _row(s, x, uc, psym.__getitem__, rsym.__getitem__, m)
        rows_a.append(a)
        rows_b.append(b)
        a_zero: Any = 1
        for v in a:
            a_zero = a_zero * (v == 0)
        regular = regular * ok * (1 - a_zero * (b < 0))  # 0 . u_b <= b < 0: the general path
    scs: list[Any] = []
    ah: list[list[Any]] = []
    bh: list[Any] = []
    for a, b in zip(rows_a, rows_b):
        sc = ca.fabs(b)
        for v in a:
            sc = ca.fmax(sc, ca.fabs(v))
        sc = ca.if_else(sc > 0, sc, 1.0)
        scs.append(sc)
        ah.append([v / sc for v in a])
        bh.append(b / sc)
    return RowGraph(pspec, rspec, zs, x, uc, uref, rows_a, rows_b, regular, scs, ah, bh)


def coded_names(cache: dict[float, tuple[str, ...]], names: Any, code: float, r: int, k: int,
                m: int) -> tuple[str, ...]:
    """The rows and bounds the certificate's active-set ``code`` marks, kept in ``cache``.

    Bit ``j`` is row ``j``, bit ``r + i`` the lower and ``r + k + i`` the upper bound of input ``i``.

    Parameters
    ----------
    cache : dict
        Codes seen before and their names (up to 4,096 kept).
    names : sequence of str
        The rows' names.
    code : float
        The certificate's active-set code (:data:`hcbf_qp.certificate_graph.OUT`).
    r, k, m : int
        Rows, QP variables, inputs.
    """
    got = cache.get(code)
    if got is None:
        c = int(code)
        got = tuple([nm for j, nm in enumerate(names) if c >> j & 1]
                    + [f"u_min[{i}]" for i in range(m) if c >> (r + i) & 1]
                    + [f"u_max[{i}]" for i in range(m) if c >> (r + k + i) & 1])
        if len(cache) < 4096:
            cache[code] = got
    return got


def flagged_names(names: Any, fl: Any, r: int, k: int, m: int) -> tuple[str, ...]:
    """The rows and bounds the certificate's flags ``fl`` (rows, lower, upper bounds) mark active.

    Parameters
    ----------
    names : sequence of str
        The rows' names.
    fl : sequence of float
        ``r + 2 k`` flags, 1.0 where active.
    r, k, m : int
        Rows, QP variables, inputs (bounds beyond ``m`` are the slacks', not reported).
    """
    return tuple([nm for j, nm in enumerate(names) if fl[j] == 1.0]
                 + [f"u_min[{i}]" for i in range(m) if fl[r + i] == 1.0]
                 + [f"u_max[{i}]" for i in range(m) if fl[r + k + i] == 1.0])


class FusedRowsQP:
    r"""Every row of a shield and its QP compiled into one buffer-bound Function.

    Parameters
    ----------
    shield : Shield
        A shield on a CasADi conic backend whose sources are all :func:`fusable`; its layout,
        limits, objective, soft rows and backend options are read (nothing is changed).

    Attributes
    ----------
    fallbacks : collections.Counter
        Steps sent to the general path, by reason (module docstring).
    layout : dict of str to slice
        Where each output lies in the output tuple: ``flag`` (1 regular, -1 not, 0 the graph
        did not finish), ``ok`` and ``code`` (the certificate's verdict and active-set code),
        ``x`` (``k = m +`` soft rows, each slack in its row's own units), ``a`` (r*m), ``b``
        (r: the rows as the sources give them), then, beyond what a step reads, ``lam_a`` (r),
        ``lam_x`` (k, a slack bound's in its row's own units), ``a_hat`` (r*m, row by row),
        ``b_hat`` (r), ``inv_scale`` (r: in the rows' own units, the slack column of each
        equilibrated row is ``-inv_scale``; the conic's is ``-1``) and ``cert`` (the
        certificate of the answer, computed in the same call: :data:`hcbf_qp.certificate_graph.OUT`,
        then the active flags of the rows, the lower and the upper bounds).
    n_read : int
        How many outputs a step unpacks (through ``b``).
    tol : float
        The certificate's tolerance (the shield's, ten times the backend's).
    last_time : float
        Seconds of the last compiled call.
    """

    def __init__(self, shield: Any) -> None:
        sh = shield
        be = sh._backend
        lay = sh._layout
        m, n, rr = sh.m, sh.n, sh.r
        if n is None:
            raise ValueError("the sources do not agree on the state dimension")
        self.m, self.n, self.r = m, n, rr
        soft_idx = tuple(sh._soft_idx)
        ns = len(soft_idx)
        k = m + ns
        self.k = k
        self.soft_idx = soft_idx
        self.reference = sh.objective == "reference"
        rg = row_graph(sh, self.reference)
        self._pspec, self._rspec = rg.pspec, rg.rspec
        zs, uc, uref = rg.zs, rg.uc, rg.uref
        n_in = zs.numel()
        rows_a, rows_b, regular, scs, ah0, bh0 = rg.rows_a, rg.rows_b, rg.regular, rg.scs, rg.ah, rg.bh
        lim = sh.limits
        if lim is None:
            lbu = [-ca.inf] * m
            ubu = [ca.inf] * m
        else:
            lbu = [lo - uc[i] for i, lo in enumerate(lim.lower)]
            ubu = [hi - uc[i] for i, hi in enumerate(lim.upper)]
        if lim is not None and rr == 1 and ns == 0:
            # one hard row infeasible with the box (min over the box of a_hat.u > b_hat): the
            # general path takes it, and the conic is never handed a problem it must fail on
            lowest: Any = 0.0
            for i in range(m):
                ai = ah0[0][i]
                lowest = lowest + ca.if_else(ai > 0, ai * lbu[i], ca.if_else(ai < 0, ai * ubu[i], 0.0))
            regular = regular * (lowest <= bh0[0])
        flag = ca.if_else(regular, 1.0, -1.0)  # 1 regular, -1 not; 0 (cleared) the graph did not finish
        # an irregular step must not reach the conic: harmless rows 0 u <= 1 (the flag sends it on)
        ah = [[ca.if_else(regular, v, 0.0) for v in a] for a in ah0]
        bh = [ca.if_else(regular, b, 1.0) for b in bh0]
        A = ca.SX.zeros(rr, k)
        for j in range(rr):
            for i in range(m):
                A[j, i] = ah[j][i]
        # the certificate's rows: the slack in the row's own units (column -1 / c); the conic's:
        # in the equilibrated row's units (column -1, the penalty at the row's scale c;
        # hcbf_qp.shield.assemble's module notes): the same problem in sigma = c sigma'
        A_c = ca.SX(A)
        for col, j in enumerate(soft_idx):
            A[j, m + col] = -1.0
            A_c[j, m + col] = -1.0 / scs[j]
        Wn = lay.Wn
        H = np.zeros((k, k))
        H[:m, :m] = 2.0 * Wn
        q_const = np.zeros(k)
        self.slack_weights = [float(sh.soft[sh.row_names[j]]) for j in soft_idx]
        H_s = ca.SX(ca.DM(H))
        g = ca.SX(ca.DM(q_const))
        for col, rho in enumerate(self.slack_weights):
            rn = rho / lay.w_max
            H[m + col, m + col], q_const[m + col] = slack_penalty(rn, 1.0, sh.slack_kind)
            H_s[m + col, m + col], g_s = slack_penalty(rn, scs[soft_idx[col]], sh.slack_kind)
            if sh.slack_kind != "l2":
                g[m + col] = g_s
        self.P_list = H.tolist()
        """The certificate's Hessian (the slacks in their rows' own units)."""
        self.q_const = q_const.tolist()
        g_c = ca.SX(ca.DM(q_const))
        if uref is not None:
            d = uc - uref
            Wl = Wn.tolist()
            for i in range(m):
                acc: Any = 0.0
                for j in range(m):
                    acc = acc + Wl[i][j] * d[j]
                g[i] = 2.0 * acc
                g_c[i] = g[i]
        soft_sc = ca.vertcat(*[scs[j] for j in soft_idx]) if ns else ca.SX(0, 1)
        lbx = ca.vertcat(*lbu, *([0.0] * ns))
        ubx = ca.vertcat(*ubu, *([ca.inf] * ns))
        flat_ah = [v for a in ah for v in a]
        flat_a = [v for a in rows_a for v in a]
        post = ca.Function(
            f"{sh.name}_fused_rows", [zs],
            [ca.densify(A), ca.vertcat(*bh), g, lbx, ubx,
             ca.vertcat(*flat_ah, *bh, *[1.0 / sc for sc in scs]), ca.vertcat(*flat_a, *rows_b), flag,
             ca.densify(A_c), g_c, ca.densify(H_s), soft_sc],
        )
        zm = ca.MX.sym("zm", n_in)
        A_m, bh_m, g_m, lbx_m, ubx_m, eq_m, own_m, flag_m, Ac_m, gc_m, H_m, sc_m = post(zm)
        with _quiet(be.quiet_setup):
            qp = ca.conic(
                f"{sh.name}_fused_rows_qp", be.plugin,
                {"h": ca.Sparsity.dense(k, k), "a": ca.Sparsity.dense(rr, k)},
                # no error_on_fail: a failed solve inside the MX graph would print the conic's
                # inputs to C stdout; the certificate judges every answer, and the shield takes
                # the general path for one it does not accept (``fallbacks["uncertified"]``)
                {**dict(be.options), "error_on_fail": False},
            )
        sol = qp(h=H_m if ns else ca.DM(H), g=g_m, a=A_m, lba=-ca.inf, uba=bh_m, lbx=lbx_m, ubx=ubx_m)
        x_o, lam_x_o = sol["x"], sol["lam_x"]
        if ns:  # the answer in the rows' own units: sigma = c sigma', a slack bound's multiplier / c
            x_o = ca.vertcat(x_o[:m], x_o[m:] * sc_m)
            lam_x_o = ca.vertcat(lam_x_o[:m], lam_x_o[m:] / sc_m)
        # the certificate of the conic's answer, in the same graph (hcbf_qp.certificate_graph):
        # the general routine's residuals on the equilibrated rows, with the conic's multipliers
        box = lim is not None or ns > 0
        lower = [i >= m or (lim is not None and bool(np.isfinite(lim.lower[i]))) for i in range(k)]
        upper = [lim is not None and i < m and bool(np.isfinite(lim.upper[i])) for i in range(k)]
        self.tol = float(sh._tol)
        cert = certificate_function(self.P_list, rr, lower, upper, box, name=f"{sh.name}_fused_rows_cert")
        c_out = cert(ca.vertcat(x_o, sol["lam_a"], lam_x_o, ca.vec(Ac_m.T), bh_m, gc_m, gc_m, lbx_m,
                                ubx_m, ca.DM(H).T.reshape((k * k, 1)), self.tol))
        # what the verdict reads first (one short unpack), the rest after it
        out = ca.vertcat(flag_m, c_out[0], c_out[CERT_OUT.index("code")], x_o, own_m, sol["lam_a"],
                         lam_x_o, eq_m, c_out)
        with _quiet(be.quiet_setup):
            self.function = ca.Function(f"{sh.name}_fused_rows_step", [zm], [out])
        self._zin = np.zeros(self.function.nnz_in(0))
        self._zout = np.zeros(self.function.nnz_out(0))
        with _quiet(be.quiet_setup):
            buf, trig = self.function.buffer()
        buf.set_arg(0, memoryview(self._zin))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(self._zout))  # type: ignore[call-arg, arg-type]
        self._buf = buf  # keeps the raw pointers alive with the arrays
        self._run = trig
        self._pack = struct.Struct(f"{self._zin.size}d").pack_into
        self._unpack_all = struct.Struct(f"{self._zout.size}d").unpack_from
        self._code_exact = rr + 2 * k <= 52  # the active-set code is an exact integer in a double
        self.n_read = 3 + k + rr * m + rr if self._code_exact else self._zout.size
        """How many outputs a step reads (``flag, ok, code, x, a, b``, or all of them where the
        rows and bounds are too many for the active-set code; :attr:`layout`)."""
        self._unpack = struct.Struct(f"{self.n_read}d").unpack_from
        self._zin_mv = memoryview(self._zin)  # type: ignore[arg-type]
        self._zout_mv = memoryview(self._zout)  # type: ignore[arg-type]
        self._np = len(self._pspec)
        self._nr = len(self._rspec)
        self._quiet_calls = bool(be.quiet_calls)
        self.last_time = 0.0
        self.fallbacks: Counter[str] = Counter()
        o = 0
        self.layout: dict[str, slice] = {}
        for nm, size in (("flag", 1), ("ok", 1), ("code", 1), ("x", k), ("a", rr * m), ("b", rr),
                         ("lam_a", rr), ("lam_x", k), ("a_hat", rr * m), ("b_hat", rr), ("inv_scale", rr),
                         ("cert", len(CERT_OUT) + rr + 2 * k)):
            self.layout[nm] = slice(o, o + size)
            o += size
        L = self.layout
        self.cert_at = L["cert"].start
        """Where the certificate's whole output (:data:`hcbf_qp.certificate_graph.OUT`, then its
        flags) starts in :meth:`output`."""
        o_a, o_b = L["a"].start, L["b"].start
        self.rows_at = tuple((o_a + j * m, o_a + (j + 1) * m, o_b + j) for j in range(rr))
        """Where each row ``(a, b)`` as its source gave it lies: ``(start of a, end of a, b)``."""
        self._names = tuple(sh.row_names)
        self._active: dict[float, tuple[str, ...]] = {}
        self.one_row: tuple[int, ...] | None = (
            (L["lam_a"].start, L["a_hat"].start, L["b_hat"].start, L["a"].start, L["b"].start)
            if rr == 1 and ns == 0 and sh.limits is None else None
        )
        """Offsets ``(lam_a, a_hat, b_hat, a, b)`` for one hard row without limits (its verdict's
        shortcut), else None."""

    def active(self, o: tuple[float, ...]) -> tuple[str, ...]:
        """The active rows and bounds of a step's outputs ``o`` (its code, or its flags).

        Parameters
        ----------
        o : tuple of float
            What the step returned (its first :attr:`n_read` outputs).
        """
        if self._code_exact:
            return self.active_names(o[2])
        at = self.cert_at + len(CERT_OUT)
        return flagged_names(self._names, o[at : at + self.r + 2 * self.k], self.r, self.k, self.m)

    def active_names(self, code: float) -> tuple[str, ...]:
        """The active rows and bounds (``u_min[i]``, ``u_max[i]``) of the certificate's ``code``.

        Parameters
        ----------
        code : float
            The certificate's active-set code (:data:`hcbf_qp.certificate_graph.OUT`).
        """
        return coded_names(self._active, self._names, code, self.r, self.k, self.m)

    def _packed(
        self, x: list[float], u_c: list[float], params: dict[str, Any], rates: dict[str, Any],
        u_ref: list[float] | None,
    ) -> bool:
        """Write the step's inputs into the compiled input buffer; False (counted ``input``) if unusual."""
        try:
            if len(params) != self._np or len(rates) != self._nr or len(x) != self.n:
                self.fallbacks["input"] += 1
                return False
            vals = x + u_c
            values = FusedRowsQP._values  # explicit: FusedNativeQP borrows this method
            if not values(self, vals, params, self._pspec) or not values(self, vals, rates, self._rspec):
                self.fallbacks["input"] += 1
                return False
            if u_ref is not None:
                vals += u_ref
            self._pack(self._zin_mv, 0, *vals)
        except (KeyError, TypeError, ValueError, struct.error):
            self.fallbacks["input"] += 1
            return False
        return True

    def _values(self, vals: list[float], given: Any, spec: tuple[tuple[str, int], ...]) -> bool:
        """Append the floats of ``given`` by ``spec``; False for anything unusual."""
        for nm, d in spec:
            v = given[nm]
            t = type(v)
            if t is float:
                if d != 1:
                    return False
                vals.append(v)
            elif t is list or t is tuple:
                if len(v) != d:
                    return False
                for e in v:
                    if type(e) is not float:
                        return False
                vals += v
            elif t is _F64:
                if d != 1:
                    return False
                vals.append(float(v))
            elif t is np.ndarray:
                if v.dtype != _F64_DTYPE or v.size != d or v.ndim > 1:
                    return False
                vals += v.tolist()
            else:
                return False
        return True

    def __call__(
        self, x: list[float], u_c: list[float], params: dict[str, Any], rates: dict[str, Any],
        u_ref: list[float] | None,
    ) -> tuple[float, ...] | None:
        """The step's first :attr:`n_read` outputs (:attr:`layout`), or None: the general path (counted).

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input, validated by the shield.
        params, rates : dict
            As :meth:`Shield.step`.
        u_ref : list of float or None
            The reference input (``objective="reference"``).
        """
        fb = self.fallbacks
        if not self._packed(x, u_c, params, rates, u_ref):
            return None
        # a failed conic stops the graph: the flag (written by the rows' function, before the
        # conic) cleared, and the verdict (written only by the certificate, after it) marked unwritten
        mv = self._zout_mv
        mv[0] = 0.0  # type: ignore[call-overload]
        mv[1] = -1.0  # type: ignore[call-overload]
        try:
            t0 = _perf()
            if self._quiet_calls:
                saved = sys.stdout
                sys.stdout = DISCARD  # type: ignore[assignment]
                try:
                    self._run()
                finally:
                    sys.stdout = saved
            else:
                self._run()
            self.last_time = _perf() - t0
        except RuntimeError:  # the QP failed (error_on_fail): the general path reports it
            fb["solver"] += 1
            return None
        o: tuple[float, ...] = self._unpack(mv)
        if o[0] != 1.0 or o[1] == -1.0:
            fb["irregular" if o[0] == -1.0 else "solver"] += 1
            return None
        return o

    def output(self) -> tuple[float, ...]:
        """Every output of the last call (:attr:`layout`); a step reads only the first :attr:`n_read`."""
        out: tuple[float, ...] = self._unpack_all(self._zout_mv)
        return out

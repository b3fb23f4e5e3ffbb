r"""One compiled CasADi Function for a whole shield step: region row + QP, one buffer trigger.

For the common control-loop case -- one :class:`~hcbf_qp.region.RegionLaw` row (the paper's
law on any region function), a CasADi ``conic`` backend (``casadi_daqp``,
``casadi_qpoases``), optional input limits and a weighted objective, no slack -- the shield
compiles, once, an MX Function that chains

1. the region's packed terms (:math:`s, i, w` and the gradients; an SX Function),
2. the scaled law of eqs. 8-10 in SX (:math:`l, r, t, D, q, j`, the switch, the row
   :math:`a = w`, :math:`b = q - i - j[\text{active}]`, or the unscaled row where :math:`D = 0`),
   with the row equilibrated by :math:`\max(\max|a|, |b|)`,
3. the QP :math:`\min \|u_b - d\|_W^2` s.t. :math:`\hat a u_b \le \hat b`,
   :math:`u_{min} - u_c \le u_b \le u_{max} - u_c` (the conic node), whose answer and
   multipliers the shield certifies (:mod:`hcbf_qp.certificate`),

and binds it to numpy buffers with ``Function.buffer()``: a step is one ``struct`` pack, one
trigger and one unpack. The arithmetic of step 2 is :meth:`~hcbf_qp.region.RegionLaw._scaled`'s
(the same IEEE operations; CasADi's ``if_else`` discards the untaken branch's inf/NaN).

Anything unusual falls back to the shield's general path, which reports it properly: a
parameter that is not a plain float or float list, a radius out of range, a scaled quantity
outside :data:`~hcbf_qp.paper.SCALED_RANGE` or non-finite (NaN inputs land here), a row the law
cannot satisfy (:math:`L_g B = 0` while active), a row the input limits cannot meet (checked in
the graph: :math:`\min_{u \in box} \hat a u > \hat b`, so the conic is never handed an
infeasible problem), and any other QP failure. The conic is built without ``error_on_fail``
(as in :mod:`hcbf_qp.fused_rows`: a conic that fails inside an MX Function with it prints its
whole input to C's standard output), so a failed solve is known by its answer: the certificate
refuses it (:func:`hcbf_qp.shield.verdict.fused` then returns None) and the general path
re-solves it and maps the status; and since a failed conic may stop the graph before the output
is written, the flag slot is cleared before every call (a stale output is never read).
"""

from __future__ import annotations

import contextlib
import struct
import sys
import time
from typing import Any

import casadi as ca
import numpy as np

from .paper import SCALED_RANGE
from .region import RegionLaw, _floats
from .solvers.base import DISCARD, quiet_stdout

__all__ = ["FusedRegionQP", "region_row"]

_S_LO, _S_HI = SCALED_RANGE
_perf = time.perf_counter
_F64 = np.float64


def _quiet(on: bool) -> Any:
    return quiet_stdout() if on else contextlib.nullcontext()


class FusedRegionQP:
    r"""A :class:`~hcbf_qp.region.RegionLaw` row and its QP compiled into one Function.

    Parameters
    ----------
    law : RegionLaw
    plugin : str
        CasADi conic plugin (``"daqp"``, ``"qpoases"``).
    options : dict
        Plugin options (``error_on_fail`` is forced off: module docstring).
    W : ndarray, shape (m, m)
        Objective weight (SPD).
    limits : tuple of (lower, upper) sequences, optional
        Input limits on the applied input.
    reference : bool
        ``True`` for :math:`\min\|u_c + u_b - u_{ref}\|_W^2` (``u_ref`` an input).
    quiet_setup, quiet_calls : bool
        Silence the plugin's C output while building (qpOASES prints a banner) and during
        calls (its error lines reach Python's ``sys.stdout``).

    Notes
    -----
    The answer is not checked here: the shield hands it, with the conic's multipliers, to the
    certificate (:mod:`hcbf_qp.certificate`) like every other route's.

    Calling it returns the output tuple ``x (m), lam_a, lam_x (m), a_hat (m), b_hat, a (m),
    b, flag`` (the equilibrated row the conic solved, then the barrier's own row; offsets in
    :attr:`layout`), or ``None`` when the step must take the general path.
    """

    def __init__(
        self,
        law: RegionLaw,
        plugin: str,
        options: dict[str, Any],
        W: np.ndarray,
        limits: tuple[tuple[float, ...], tuple[float, ...]] | None,
        reference: bool,
        quiet_setup: bool = False,
        quiet_calls: bool = False,
    ) -> None:
        reg = law.region
        m = reg.m
        F = reg.function
        nz = F.nnz_in(0)
        self.law = law
        self.m = m
        self.reference = reference
        extra = m if reference else 0
        nin = nz + 2 + extra
        # -- step 2 in SX: every input split and every QP datum computed here ---------
        zs = ca.SX.sym("z", nin)
        u_c = zs[nz - m : nz]  # the region packs u_c last
        row_a, row_b, regular = region_row(law, zs[:nz], zs[nz], zs[nz + 1])
        sc = ca.fabs(row_b)
        for k in range(m):
            sc = ca.fmax(sc, ca.fabs(row_a[k]))
        sc = ca.if_else(sc > 0, sc, 1.0)
        Ws = ca.SX(ca.DM(W))
        d = (zs[nz + 2 :] - u_c) if reference else ca.SX.zeros(m)
        g = -2.0 * ca.mtimes(Ws, d)
        if limits is None:
            lbx = -ca.inf * ca.SX.ones(m)
            ubx = ca.inf * ca.SX.ones(m)
        else:
            lbx = ca.SX(ca.DM(list(limits[0]))) - u_c
            ubx = ca.SX(ca.DM(list(limits[1]))) - u_c
        ah0 = row_a / sc
        bh0 = row_b / sc
        if limits is not None:
            # infeasible with the box? min over the box of a_hat.u > b_hat: the general path takes
            # it (its policy decides), and the conic is never handed a problem it must fail on
            lo0 = ca.SX(ca.DM(list(limits[0]))) - u_c
            hi0 = ca.SX(ca.DM(list(limits[1]))) - u_c
            lowest: Any = 0.0
            for k in range(m):
                lowest = lowest + ca.if_else(
                    ah0[k] > 0, ah0[k] * lo0[k], ca.if_else(ah0[k] < 0, ah0[k] * hi0[k], 0.0)
                )
            regular = regular * (lowest <= bh0)
        # an irregular step (NaN in, out of range, not a CBF, infeasible) must not reach the conic:
        # it gets the harmless row 0 u <= 1 and the flag sends the step to the general path
        ah = ca.if_else(regular, ah0, ca.SX.zeros(m))
        bh = ca.if_else(regular, bh0, 1.0)
        post = ca.Function(
            f"{law.name}_fused_row", [zs],
            [ah.T, bh, g, lbx, ubx, ca.vertcat(row_a, row_b, regular)],
        )
        # -- the MX graph: post -> conic, two call nodes; the outputs are checked by the
        # certificate (hcbf_qp.certificate), the same one every other route uses ---------------
        zm = ca.MX.sym("zm", nin)
        ah_m, bh_m, g_m, lbx_m, ubx_m, rest_m = post(zm)
        with _quiet(quiet_setup):
            qp = ca.conic(
                f"{law.name}_fused_qp", plugin,
                {"h": ca.Sparsity.dense(m, m), "a": ca.Sparsity.dense(1, m)},
                {**options, "error_on_fail": False},
            )
        sol = qp(h=ca.DM(2.0 * W), g=g_m, a=ah_m, lba=-ca.inf, uba=bh_m, lbx=lbx_m, ubx=ubx_m)
        out = ca.vertcat(sol["x"], sol["lam_a"], sol["lam_x"], ah_m.T, bh_m, rest_m)
        with _quiet(quiet_setup):
            self.function = ca.Function(f"{law.name}_fused_step", [zm], [out])
        self._zin = np.zeros(self.function.nnz_in(0))
        self._zout = np.zeros(self.function.nnz_out(0))
        with _quiet(quiet_setup):
            buf, trig = self.function.buffer()
        buf.set_arg(0, memoryview(self._zin))  # type: ignore[call-arg, arg-type]
        buf.set_res(0, memoryview(self._zout))  # type: ignore[call-arg, arg-type]
        self._buf = buf  # keeps the raw pointers alive with the arrays
        self._run = trig
        self._pack = struct.Struct(f"{self._zin.size}d").pack_into
        self._unpack = struct.Struct(f"{self._zout.size}d").unpack_from
        self._zin_mv = memoryview(self._zin)  # type: ignore[arg-type]
        self._zout_mv = memoryview(self._zout)  # type: ignore[arg-type]
        self._theta = law._theta_names
        self._theta_rates = law._theta_rates
        self._n_params = law._n_params
        self._n_rates = law._n_rates
        self._amax = law.alpha_max
        self._plain = not self._theta and not self._theta_rates
        self._quiet_calls = quiet_calls
        self.last_time = 0.0
        # the output layout: x (m), lam_a, lam_x (m), a_hat (m), b_hat, a (m), b, flag
        self.layout = (m, m + 1, 2 * m + 1, 3 * m + 1, 3 * m + 2)

    def __call__(
        self, x: list[float], u_c: list[float], params: dict[str, Any], rates: dict[str, Any],
        u_ref: list[float] | None,
    ) -> tuple[Any, ...] | None:
        """The step's output tuple (see the class docstring), or None (the general path).

        The time of the compiled call (barrier, QP and check together) is left in
        :attr:`last_time` (s).
        """
        law = self.law
        try:
            if len(params) != self._n_params or len(rates) != self._n_rates:
                return None
            alpha = params["alpha"]
            alpha_dot = rates["alpha"]
            if type(alpha) is _F64:  # a numpy scalar (an array element, a numpy gain) stays fast
                alpha = float(alpha)
            if type(alpha_dot) is _F64:
                alpha_dot = float(alpha_dot)
            if type(alpha) is not float or type(alpha_dot) is not float or not (
                0.0 <= alpha <= self._amax and alpha_dot - alpha_dot == 0.0
            ):
                return None
            xh = params["x_h"]
            xhd = rates["x_h"]
            if self._plain:  # no shape parameters: the circle
                if type(xh) is list:
                    for v in xh:
                        if type(v) is not float:
                            return None
                else:
                    xh = _floats(xh)
                if type(xhd) is list:
                    for v in xhd:
                        if type(v) is not float:
                            return None
                else:
                    xhd = _floats(xhd)
                if u_ref is None:
                    self._pack(self._zin_mv, 0, *x, *xh, *xhd, *u_c, alpha, alpha_dot)
                else:
                    self._pack(self._zin_mv, 0, *x, *xh, *xhd, *u_c, alpha, alpha_dot, *u_ref)
            else:  # shape parameters: every length checked, so that nothing shifts in the packing
                vals = x + _floats(xh)
                if len(vals) != law._n_xh_end:
                    return None
                for k, dim in law._theta_dims:
                    v = _floats(params[k])
                    if len(v) != dim:
                        return None
                    vals += v
                v = _floats(xhd)
                if len(v) != law.region.center_dim:
                    return None
                vals += v
                for k, dim in law._theta_rate_dims:
                    v = _floats(rates[k])
                    if len(v) != dim:
                        return None
                    vals += v
                vals += u_c
                vals.append(alpha)
                vals.append(alpha_dot)
                if u_ref is not None:
                    vals += u_ref
                self._pack(self._zin_mv, 0, *vals)
        except (KeyError, TypeError, ValueError, struct.error):
            return None
        self._zout_mv[-1] = 0.0  # type: ignore[call-overload]  # a failed conic may stop the graph first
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
        except RuntimeError:  # the compiled call raised: the general path reports it
            return None
        o = self._unpack(self._zout_mv)
        if o[-1] != 1.0:  # irregular (out of range, non-finite, not a CBF here), or not written
            return None
        return o


def region_row(law: RegionLaw, z: Any, al: Any, ad: Any) -> tuple[Any, Any, Any]:
    r"""The row of a :class:`~hcbf_qp.region.RegionLaw` in SX: ``(a, b, regular)``.

    Parameters
    ----------
    law : RegionLaw
        The law.
    z : casadi.SX
        The region function's packed input (``x, x_h, theta, x_h_dot, theta_dot, u_c``).
    al, ad : casadi.SX
        :math:`\alpha` and :math:`\dot\alpha`.

    Returns
    -------
    tuple
        The row :math:`a` (SX, m), :math:`b` and the 0/1 flag of a regular step (scaled
        quantities in range, finite, a CBF here); the arithmetic of
        :meth:`~hcbf_qp.region.RegionLaw._scaled` (module docstring).
    """
    reg = law.region
    m = reg.m
    o = reg.function(z)
    s = o[0]
    i = o[1]
    w = o[2 : 2 + m]
    ww = w[0] * w[0]
    for k in range(1, m):
        ww = ww + w[k] * w[k]
    K, C, amax = law.K, law.C, law.alpha_max
    l = al * al - s
    a = al / amax
    inside = l > 0
    r = s / ca.if_else(inside, l, 1.0)
    t = 1.0 / (3.0 / r + 2.0)
    D = r * r * (3.0 + 2.0 * r)
    q_in = a * (K * (l * t) + C / D) + 4.0 * al * ad * t
    neg = (l <= 0) if law.sign_of_zero < 0 else (l < 0)
    q_out = ca.if_else(neg, -(a * (K * s + C)), 0.0)
    j_out = ca.if_else(neg, ca.sqrt(i * i + ww * ww), 0.0) if law.use_J else 0.0
    q = ca.if_else(inside, q_in, q_out)
    j = ca.if_else(inside, 0.0, j_out)
    active = (i + j > q) if law.activation == "offset" else (i > q)
    b_scaled = (q - i) - ca.if_else(active, j, 0.0)
    # where D = 0 (s = 0, or D underflowed) the row is the unscaled one: a = D w, b = Q - I
    zero = inside * (D == 0)
    B = s * r * r
    dBda = -4.0 * al * (r * r * r)
    Q = a * (K * B + C) - dBda * ad
    row_a = ca.if_else(zero, D * w, w)
    row_b = ca.if_else(zero, Q - D * i, b_scaled)
    w_zero = w[0] == 0
    for k in range(1, m):
        w_zero = w_zero * (w[k] == 0)
    regular = (
        (((s > _S_LO) * (s < _S_HI)) + (s == 0) > 0)
        * (((ww > _S_LO) * (ww < _S_HI)) + w_zero > 0)
        * (i * 0 == 0)
        * (j * 0 == 0)
        * (1 - active * (ww == 0))
    )
    return row_a, row_b, regular

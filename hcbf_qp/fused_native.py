r"""A shield's rows compiled once and written straight into a native DAQP or OSQP workspace.

:class:`~hcbf_qp.fused_rows.FusedRowsQP` puts every row, its equilibration and the QP into one
CasADi Function on a CasADi ``conic`` backend. ``daqp_native`` and ``osqp_native`` solve with the
``daqp`` and ``osqp`` packages themselves, so the QP cannot be inside the graph; this module does
the rest of the same step: one SX Function, built once from the same row expressions
(:func:`hcbf_qp.fused_rows._row`: each source's own compiled Function, the arithmetic of its
``row_values``), computes

* each row :math:`(a_j, b_j)` and its equilibration by :math:`s_j = \max(\max_k|a_{jk}|, |b_j|)`
  (:func:`~hcbf_qp.shield.assemble.row_scale`), the soft rows' slack columns :math:`-1` (in the
  equilibrated rows' units: the slack's Hessian entry and l1 gradient at the row's scale, written
  into the solver per step, docs/slack-units.md),
* the input limits :math:`u_{min} - u_c \le u_b \le u_{max} - u_c` and, for the reference
  objective, :math:`q = 2 W_n (u_c - u_{ref})`,
* a regularity flag (rows and terms finite, no zero row :math:`0\cdot u_b \le b < 0`, a region row
  the law can use, one hard row the limits can meet: as :mod:`hcbf_qp.fused_rows`),

and ``Function.buffer()`` binds its outputs to the very numpy arrays the solver reads: DAQP's
``A`` (row-major), ``bupper = [u_b upper bounds; b_hat]`` and ``blower``; OSQP's ``A`` values in
its CSC order (the dense pattern of ``[G; I]``), ``l`` and ``u``, each row scaled for ADMM (below).
A step is one ``struct`` pack, one trigger, the solver's own update and solve, and one unpack.
Nothing is rebuilt per step; OSQP's workspace is set up with the shield (about 1 ms, on
placeholder data of the steps' structure), DAQP's at the first step.

The answer is judged by the same certificate as the CasADi fused step's, at ten times the
backend's tolerance. One hard row without limits: the output tuple has the layout
:attr:`FusedNativeQP.layout` (``x``, ``lam_a``, ``lam_x``, the equilibrated rows, the rows as the
sources give them, the flag) and :func:`hcbf_qp.shield.verdict.fused_native` certifies it with
the one-row certificate in Python. Any other shape (limits, soft rows, several rows): the step
runs the compiled certificate itself (:mod:`hcbf_qp.certificate_graph`, the verdict of
:func:`~hcbf_qp.certificate._certify_lists` to the bit) on one persistent input buffer,
:attr:`FusedNativeQP.cert_in`: the rows Function writes the equilibrated rows ``G`` (slack
columns included), ``h``, ``q`` (twice: the certificate's two symbols) and the bounds straight into
it, ``P`` and the tolerance are written once, and a step copies the solver's ``x`` and its
multipliers, each in one slice in the solver's own order (DAQP's ``lam = [bounds; rows]``,
permuted inside the Function; OSQP's ``y = [rows; bounds]``, multiplied inside the Function by
the factors that undo the ADMM scaling below, written there by the rows Function, and by the
inverse of the objective's scale, a power of two). No list is built for it; the verdict reads
the certificate's ``ok`` and its active-set code, as :func:`~hcbf_qp.shield.verdict.fused_rows`
reads the in-graph certificate.
The multipliers are the solvers' own, with CasADi's sign convention (positive at an upper bound).

Anything else takes the general path (rows in Python, the backend's kernel, the certificate and
the policies), which reports it, and is counted in :attr:`FusedNativeQP.fallbacks`:

* ``"input"``, ``"irregular"``: as :class:`~hcbf_qp.fused_rows.FusedRowsQP` (an irregular step
  never reaches the solver);
* ``"solver"``: the solver raised, refused the data, or did not report an optimum (DAQP exit
  flag not 1 or 2, OSQP status not ``solved``, or a non-finite ``x``): the general path solves the
  step again through the backend's kernel and maps its status;
* ``"uncertified"`` (counted by the verdict): the certificate refused the answer.

The solver keeps its workspace between steps: DAQP starts from the previous active set. OSQP
runs with the backend's settings (``eps 1e-9``, Ruiz scaling, polishing, a cold start, ``rho``
adapted every 25 iterations: :data:`hcbf_qp.solvers.osqp_native.DEFAULT_OPTIONS`) only where the
weight is ill-conditioned (``W / w_max`` with smallest eigenvalue below
:data:`SCALING_OFF_MIN_EIG`). Everywhere else the route scales OSQP's constraints and sets, for
every setting the user did not set, the settings of its shape (docs/speed-native.md measures each):

* **Unit curvature.** ADMM's speed on a constraint :math:`A_j x \le u_j` depends on
  :math:`\rho\, A_j P^{-1} A_j^\top`. Each row is divided by its norm in ``P``'s inverse,
  :math:`n_j = \sqrt{2 A_j H^{-1} A_j^\top}` (a symbol of the graph; ``H = P``, ``2 W / w_max`` and
  the slack weights; an l1 slack's column does not count: its cost is linear), so that every row
  has curvature 1/2 whatever the state (the max-norm equilibration leaves :math:`|a|` anywhere
  in ``(0, sqrt(m)]``: far-violated rows had tiny ones, and took thousands of iterations), each
  bound (identity row) likewise by :math:`\sqrt{2 H^{-1}_{ii}}`; OSQP's ``y`` is multiplied back by
  ``1 / n_j``. A scaled bound of OSQP's infinity or more makes the step irregular.
* **One hard row without limits** (:data:`ONE_ROW_OSQP_SETTINGS`): ``rho = 2`` fixed, no
  over-relaxation: ``rho`` times the curvature is 1, ADMM's dual step is exact, and an active row
  converges at iteration 2 (an inactive one at 1: the cold start ``u_b = 0`` is its answer), with
  a check every iteration; ``sigma = 1e-12`` (the weight is definite), so the unpolished answer is
  exact to about ``sigma / 4`` relative: no polishing (which costs 2 us and prints a note for
  every inactive row). No Ruiz scaling (a rescale per new row).
* **Limits or several hard rows** (:data:`HARD_ROW_OSQP_SETTINGS`), and **l1-soft rows** (with
  every row and bound at 1/2): the ``r`` rows share the curvature 1/2 (each ``1/(2r)``:
  :data:`SHARE_ROW_CURVATURE`), each bound has 1/8 (:data:`BOUND_SCALE`), ``rho = 2``,
  over-relaxation 1.6, a check every 5 iterations, ADMM to ``osqp_native``'s stated tolerance
  1e-6, unpolished (polishing, 2-4 us, makes every answer exact; unpolished a minority is exact
  to 1e-12, all are certified). ``rho`` is adapted every 50 iterations, for the few states that
  take that long (rows that coincide: a fixed ``rho`` does not settle them), and set back to 2
  after such a step (OSQP keeps an adapted ``rho``; a step's answer must not depend on the steps
  before it).
* **l2-soft rows** (:data:`SOFT_ROW_OSQP_SETTINGS`): as the previous, without over-relaxation.

An answer ADMM leaves short of the certificate (ten times 1e-6 on the equilibrated rows) is
refused, and a state it does not settle within the route's ``max_iter`` (100 for one row, 1000
otherwise) is handed on; both are solved again on the general path with the backend's own
settings (counted).
"""

from __future__ import annotations

import math
import struct
import sys
import time
from collections import Counter
from typing import Any

import casadi as ca
import numpy as np

from .certificate_graph import OUT as CERT_OUT
from .certificate_graph import certificate_function
from .fused_rows import FusedRowsQP, _quiet, coded_names, flagged_names, fusable, row_graph
from .shield.assemble import L1_REG, slack_penalty
from .solvers.base import DISCARD

__all__ = ["HARD_ROW_OSQP_SETTINGS", "NATIVE_BACKENDS", "ONE_ROW_OSQP_SETTINGS", "SCALING_OFF_MIN_EIG",
           "SOFT_ROW_OSQP_SETTINGS", "FusedNativeQP", "native_fusable"]

NATIVE_BACKENDS: tuple[str, ...] = ("daqp_native", "osqp_native")
"""The backends whose shields take :class:`FusedNativeQP`."""

SCALING_OFF_MIN_EIG = 1e-3
"""The smallest eigenvalue of ``W / w_max`` at which :class:`FusedNativeQP` takes
:data:`HARD_ROW_OSQP_SETTINGS` for a shield of hard rows (a worse-conditioned weight keeps the
backend's)."""

BOUND_SCALE = 2.0
"""On the compiled OSQP route with bounds or several rows, each bound row is divided by this
times its norm in P's inverse (curvature 1/8, against the rows' 1/2 in total): measured, half the
ADMM iterations of unit bounds on the limits kinds (docs/speed-native.md)."""

SHARE_ROW_CURVATURE = True
r"""On the same routes, whether ``r`` rows share the curvature 1/2 (each ``1/(2r)``, the rows divided
by :math:`\sqrt r` more) rather than each having 1/2: measured, fewer iterations on two rows.
``BOUND_SCALE = 1`` and ``False`` here give every constraint the one row's 1/2 (what
``benchmarks/bench_solvers.py --osqp-anatomy`` compares)."""

_UNIT_CURVATURE: dict[str, Any] = {"scaling": 0, "rho": 2.0, "adaptive_rho": 0, "sigma": 1e-12,
                                   "eps_abs": 1e-6, "eps_rel": 1e-6, "polishing": False}

ONE_ROW_OSQP_SETTINGS: dict[str, Any] = {**_UNIT_CURVATURE, "alpha": 1.0, "check_termination": 1,
                                         "max_iter": 100}
"""OSQP's settings on the compiled route of one hard row without limits (module notes): the row
scaled to unit curvature, no Ruiz scaling, ``rho = 2`` fixed, no over-relaxation, ``sigma`` 1e-12,
a check every iteration: an inactive row stops at iteration 1, an active one at 2, exact to
about ``sigma / 4`` relative without polishing; at most 100 iterations (then the general path)."""

HARD_ROW_OSQP_SETTINGS: dict[str, Any] = {**_UNIT_CURVATURE, "alpha": 1.6, "check_termination": 5,
                                          "adaptive_rho": 1, "adaptive_rho_interval": 50, "max_iter": 1000}
"""OSQP's settings on the compiled route of hard rows with limits or of several hard rows: as
:data:`ONE_ROW_OSQP_SETTINGS`, with OSQP's over-relaxation 1.6 and a check every 5 iterations,
ADMM to ``osqp_native``'s stated tolerance 1e-6, not polished; ``rho`` adapted every 50
iterations (a state that takes that long: rows that coincide, many near-parallel rows; most
states stop before, at the fixed ``rho = 2``), and set back to 2 after such a step; at most 1000
iterations, then the general path (module notes)."""

SOFT_ROW_OSQP_SETTINGS: dict[str, Any] = {**_UNIT_CURVATURE, "alpha": 1.0, "check_termination": 5,
                                          "adaptive_rho": 1, "adaptive_rho_interval": 50, "max_iter": 1000}
"""OSQP's settings on the compiled route of a shield with l2-soft rows: as
:data:`HARD_ROW_OSQP_SETTINGS` without over-relaxation (l1-soft rows take
:data:`HARD_ROW_OSQP_SETTINGS`, their curvature measured on the inputs only: module notes)."""

_perf = time.perf_counter
_isfinite = math.isfinite
_OSQP_INF = 1e30
_packed: Any = FusedRowsQP._packed  # the same parameter packing as the CasADi fused step


def native_fusable(shield: Any) -> str:
    """Why ``shield`` cannot take :class:`FusedNativeQP` (an empty string when it can).

    Parameters
    ----------
    shield : Shield
        A shield on ``daqp_native`` or ``osqp_native``.
    """
    from .solvers.daqp_native import DaqpNativeBackend
    from .solvers.osqp_native import OsqpNativeBackend

    if type(shield._backend) not in (DaqpNativeBackend, OsqpNativeBackend):
        return "not a native DAQP or OSQP backend"
    if not fusable(shield.sources):
        return "a row source of a kind the fused step does not compile"
    if shield.n is None:
        return "the row sources do not agree on the state dimension"
    return ""


def _osqp_sigma(mp: float, mq: float) -> float:
    """The objective's power-of-two scale, as :class:`~hcbf_qp.solvers.kernel.OsqpKernel` takes it."""
    from .solvers.prepare import _pow2

    sigma = _pow2(mp if mp > mq else mq)
    if sigma < 1.0 and mp > 0.0:  # as prepare: never push P towards underflow
        sigma = max(sigma, math.ldexp(1.0, -30 - math.frexp(mp)[1]))
    return sigma


class FusedNativeQP:
    r"""A shield's rows compiled into buffers of a persistent ``daqp`` or ``osqp`` workspace.

    Parameters
    ----------
    shield : Shield
        A shield on ``daqp_native`` or ``osqp_native`` whose sources are all
        :func:`~hcbf_qp.fused_rows.fusable` (:func:`native_fusable` says why not); its layout,
        limits, objective, soft rows and backend options are read (nothing is changed).

    Attributes
    ----------
    fallbacks : collections.Counter
        Steps sent to the general path, by reason (module docstring).
    layout : dict of str to slice
        Where each output lies in the one-row step's output tuple and in :meth:`output` (as
        :attr:`FusedRowsQP.layout` was before its certificate moved into the graph).
    last_time : float
        Seconds of the last step's compiled rows, solver update and solve, and compiled
        certificate (where it runs in the step).
    solver : str
        ``"daqp"`` or ``"osqp"``.
    setups : int
        Workspace setups so far (the first step sets one up; a refused update sets up afresh).

    Raises
    ------
    ValueError
        The shield cannot take this step (:func:`native_fusable`).
    """

    def __init__(self, shield: Any) -> None:
        why = native_fusable(shield)
        if why:
            raise ValueError(why)
        from .solvers.daqp_native import DaqpNativeBackend

        sh = shield
        be = sh._backend
        lay = sh._layout
        m, n, rr = sh.m, sh.n, sh.r
        self.solver = "daqp" if type(be) is DaqpNativeBackend else "osqp"
        self.m, self.n, self.r = m, n, rr
        soft_idx = tuple(sh._soft_idx)
        ns = len(soft_idx)
        k = m + ns
        self.k = k
        self.soft_idx = soft_idx
        self.reference = sh.objective == "reference"
        self._options = dict(be.options)
        rg = row_graph(sh, self.reference)  # the rows, equilibrated: FusedRowsQP's arithmetic
        self._pspec, self._rspec = rg.pspec, rg.rspec
        zs, uc, uref = rg.zs, rg.uc, rg.uref
        n_in = zs.numel()
        rows_a, rows_b, regular, scs, ah, bh = rg.rows_a, rg.rows_b, rg.regular, rg.scs, rg.ah, rg.bh
        lim = sh.limits
        if lim is None:
            lbu: list[Any] = [-ca.inf] * m
            ubu: list[Any] = [ca.inf] * m
        else:
            lbu = [lo - uc[i] if lo > -math.inf else -ca.inf for i, lo in enumerate(lim.lower)]
            ubu = [hi - uc[i] if hi < math.inf else ca.inf for i, hi in enumerate(lim.upper)]
            if rr == 1 and ns == 0:  # one hard row the box cannot meet: the general path
                lowest: Any = 0.0
                for i in range(m):
                    ai = ah[0][i]
                    lowest = lowest + ca.if_else(ai > 0, ai * lbu[i], ca.if_else(ai < 0, ai * ubu[i], 0.0))
                regular = regular * (lowest <= bh[0])
        flag = ca.if_else(regular, 1.0, -1.0)
        A = [[ah[j][i] for i in range(m)] + [0.0] * ns for j in range(rr)]
        A_c = [list(row) for row in A]  # the certificate's: the slack in its row's own units
        for col, j in enumerate(soft_idx):  # the solver's: in the equilibrated row's units (fused_rows)
            A[j][m + col] = -1.0
            A_c[j][m + col] = -1.0 / scs[j]
        H = np.zeros((k, k))
        H[:m, :m] = 2.0 * lay.Wn
        q_const = np.zeros(k)
        self.slack_weights = [float(sh.soft[sh.row_names[j]]) for j in soft_idx]
        for col, rho in enumerate(self.slack_weights):
            rn = rho / lay.w_max
            if sh.slack_kind == "l2":
                H[m + col, m + col] = 2.0 * rn
            else:
                H[m + col, m + col] = 2.0 * L1_REG * rn
                q_const[m + col] = rn
        self.P_list = H.tolist()
        self.q_const = q_const.tolist()
        g: list[Any] = list(self.q_const)
        if uref is not None:
            d = uc - uref
            Wl = lay.Wn.tolist()
            for i in range(m):
                acc: Any = 0.0
                for j in range(m):
                    acc = acc + Wl[i][j] * d[j]
                g[i] = 2.0 * acc
        g_c = list(g)
        soft_pen = [slack_penalty(rho / lay.w_max, scs[j], sh.slack_kind)
                    for rho, j in zip(self.slack_weights, soft_idx)]
        for col, (_, qs) in enumerate(soft_pen):
            if sh.slack_kind != "l2":
                g[m + col] = qs
        lbx = lbu + [0.0] * ns
        ubx = ubu + [ca.inf] * ns
        self.with_bounds = lim is not None or ns > 0
        flat_ah = [v for a in ah for v in a]
        flat_a = [v for a in rows_a for v in a]
        rest = ca.vertcat(*flat_ah, *bh, *[1.0 / sc for sc in scs], *flat_a, *rows_b,
                          *[scs[j] for j in soft_idx], *[p for p, _ in soft_pen], flag)
        self._H = H.copy()  # the solver's (slack diagonal per step), H the certificate's
        self.osqp_settings: dict[str, Any] = {}
        """OSQP only: the settings this route sets in place of the backend's (module notes)."""
        tuned = (_route_settings(rr, lim is not None, ns, sh.slack_kind == "l1", lay.Wn)
                 if self.solver == "osqp" else {})
        if tuned:
            from .solvers.osqp_native import DEFAULT_OPTIONS as _OSQP_DEFAULTS

            for key, v in tuned.items():  # unless the user set them
                if self._options.get(key, _OSQP_DEFAULTS.get(key)) == _OSQP_DEFAULTS.get(key):
                    self._options[key] = v
                    self.osqp_settings[key] = v
        # the certificate's rows, objective and bounds, in its input's layout
        # (hcbf_qp.certificate_graph: G row by row, h, q, q again, lb, ub): written by this
        # Function straight into the certificate's input buffer
        cert_rows = ca.vertcat(*[v for row in A_c for v in row], *bh, *g_c, *g_c, *lbx, *ubx,
                               *[scs[j] for j in soft_idx])  # then the soft rows' scales
        if self.solver == "daqp":
            # DAQP: A row-major (r, k); bupper = [ubx; b_hat], blower = [lbx; -inf]
            outs = [ca.vertcat(*[v for row in A for v in row]), ca.vertcat(*ubx, *bh),
                    ca.vertcat(*lbx, *([-ca.inf] * rr)), ca.vertcat(*g), rest]
            sizes = [rr * k, k + rr, k + rr, k, rest.numel()]
        else:
            # OSQP: each row (a bound's too) divided by its norm in P's inverse, so that every
            # constraint has the curvature A_j P^-1 A_j' = 1/2 (module notes: with rho = 2 and
            # alpha = 1 ADMM then solves one active row in two iterations); A's values column by
            # column in the dense pattern of [G; I] (I with bounds only); l = [-inf; lbx],
            # u = [b_hat; ubx], clamped to OSQP's infinity; y_scale turns OSQP's multipliers back
            # into the equilibrated rows' (and unit bounds')
            # (a soft row's slack column is in its equilibrated row's units, A's -1, its penalty
            # rho c^2 (l2): the rows' norms are those in the rows' own units, A_c's -1/c with H's
            # rho, the same numbers; a slack's bound row, on sigma' = sigma / c, is scaled as its
            # own-units row sigma >= 0 (its norm divided by c): with the bound's norm 1 in the
            # equilibrated units instead, l1-soft rows stopped up to 1e-4 off the exact answer)
            n_metric = m if sh.slack_kind == "l1" and ns > 0 else k
            norms, bounds_norm = _metric_norms(A_c, H, n_metric) if tuned else ([1.0] * rr, [1.0] * k)
            if tuned and ns:  # the bound sigma' >= 0 is c sigma' = sigma >= 0 in the rows' own units
                bounds_norm = bounds_norm[:m] + [bn / scs[j] for bn, j in zip(bounds_norm[m:], soft_idx)]
            l1 = sh.slack_kind == "l1" and ns > 0
            if tuned and (rr > 1 or self.with_bounds) and not l1:  # module notes: measured iterations
                share = math.sqrt(rr) if SHARE_ROW_CURVATURE else 1.0
                norms = [nj * share for nj in norms]  # the rows' curvatures sum to 1/2
                bounds_norm = [c * BOUND_SCALE for c in bounds_norm]  # each bound's curvature 1/8
            big = _OSQP_INF
            ho = [bh[j] / norms[j] for j in range(rr)]
            for j in range(rr):
                regular = regular * (ca.fabs(ho[j]) < big)  # a huge scaled bound: the general path
            flag = ca.if_else(regular, 1.0, -1.0)
            rest = ca.vertcat(*flat_ah, *bh, *[1.0 / sc for sc in scs], *flat_a, *rows_b,
                              *[scs[j] for j in soft_idx], *[p for p, _ in soft_pen], flag)
            ax: list[Any] = []
            for i in range(k):
                ax += [A[j][i] / norms[j] for j in range(rr)]
                if self.with_bounds:
                    ax.append(1.0 / bounds_norm[i])
            lo: list[Any] = [-big] * rr
            hi: list[Any] = list(ho)
            y_scale: list[Any] = [1.0 / nj for nj in norms]
            if self.with_bounds:
                lo += [ca.fmax(v / c, -big) if not _is_inf(v) else -big for v, c in zip(lbx, bounds_norm)]
                hi += [ca.fmin(v / c, big) if not _is_inf(v) else big for v, c in zip(ubx, bounds_norm)]
                y_scale += [1.0 / c for c in bounds_norm]
            outs = [ca.vertcat(*ax), ca.vertcat(*hi), ca.vertcat(*lo), ca.vertcat(*g), rest,
                    ca.vertcat(*y_scale)]
            sizes = [len(ax), len(hi), len(lo), k, rest.numel(), len(y_scale)]
        self.one_row_certificate = rr == 1 and ns == 0 and lim is None
        """Whether the step is one hard row without limits (the verdict's one-row certificate in
        Python); otherwise the compiled certificate runs in the step (:attr:`certificate`)."""
        if not self.one_row_certificate:
            outs.append(cert_rows)
        with _quiet(bool(getattr(be, "quiet_setup", True))):
            self.function = ca.Function(f"{sh.name}_fused_native_rows", [zs],
                                        [ca.densify(ca.SX(o)) for o in outs])
            buf, trig = self.function.buffer()
        self._zin = np.zeros(n_in)
        arrays = [np.zeros(s) for s in sizes]
        buf.set_arg(0, memoryview(self._zin))  # type: ignore[call-arg, arg-type]
        for i, arr in enumerate(arrays):
            buf.set_res(i, memoryview(arr))  # type: ignore[call-arg, arg-type]
        self.certificate: ca.Function | None = None
        """The compiled certificate of a step's answer (:func:`_native_certificate`; None for one
        hard row without limits), bound to :attr:`cert_in` and :attr:`cert_out`."""
        self.cert_in = np.zeros(0)
        """The certificate's input: ``[x (k), the solver's multipliers, G, h, q, q, lb, ub, P,
        tol]`` (module notes); the rows Function writes ``G`` to ``ub`` into it, a step copies
        the solver's ``x`` and multipliers, ``P`` and ``tol`` are written once."""
        self.cert_out = np.zeros(0)
        """The certificate's output (:data:`hcbf_qp.certificate_graph.OUT`, then the flags)."""
        if not self.one_row_certificate:
            lower = [i >= m or (lim is not None and math.isfinite(lim.lower[i])) for i in range(k)]
            upper = [lim is not None and i < m and math.isfinite(lim.upper[i]) for i in range(k)]
            box = lim is not None or ns > 0
            self.tol = float(sh._tol)
            ny = rr + (k if self.with_bounds else 0)  # OSQP's y = [rows; bounds (with bounds only)]
            with _quiet(bool(getattr(be, "quiet_setup", True))):
                self.certificate = _native_certificate(self.P_list, rr, lower, upper, box, self.solver, ns,
                                                       f"{sh.name}_fused_native_cert", ny)
                cbuf, ctrig = self.certificate.buffer()
            self.cert_in = np.zeros(self.certificate.nnz_in(0))
            self.cert_out = np.zeros(self.certificate.nnz_out(0))
            at = 2 * k + rr
            n_rows = rr * k + rr + 4 * k + ns
            self._cert_rows = self.cert_in[at : at + n_rows]  # a view: the rows Function writes here
            self.cert_in[at + n_rows : at + n_rows + k * k] = H.ravel()
            self.cert_in[at + n_rows + k * k] = self.tol
            buf.set_res(len(outs) - 1, memoryview(self._cert_rows))  # type: ignore[call-arg, arg-type]
            if self.solver == "osqp":  # the rows Function writes y's scales into the certificate's input
                end = at + n_rows + k * k + 1
                self._cert_ys = self.cert_in[end : end + ny]
                buf.set_res(5, memoryview(self._cert_ys))  # type: ignore[call-arg, arg-type]
                self.cert_in[-1] = 1.0  # 1 / the objective's scale
            cbuf.set_arg(0, memoryview(self.cert_in))  # type: ignore[call-arg, arg-type]
            cbuf.set_res(0, memoryview(self.cert_out))  # type: ignore[call-arg, arg-type]
            self._cbuf = cbuf
            self._cert_run = ctrig
            self._cert_x_in = self.cert_in[:k]  # where the solver's x is written
            self._cert_x = self._cert_x_in  # the answer the certificate judged (the verdict reads it)
            if self.solver == "osqp":  # OSQP's x projected onto the bounds by the certificate Function
                self._cert_x = np.zeros(k)
                cbuf.set_res(1, memoryview(self._cert_x))  # type: ignore[call-arg, arg-type]
            self._cert_z = self.cert_in[k:at]  # DAQP: lam = [bounds; rows]; OSQP: y = [rows; bounds]
            self._cert_y = self.cert_in[k : k + rr + (k if self.with_bounds else 0)]
            self._cert_xs = self._cert_x[m:k]  # the slack columns
            self._code_exact = rr + 2 * k <= 52
            self._cert_head = struct.Struct(f"{len(CERT_OUT)}d").unpack_from
            self._cert_mv = memoryview(self.cert_out)  # type: ignore[arg-type]
            self._names = tuple(sh.row_names)
            self._active: dict[float, tuple[str, ...]] = {}
        self._buf = buf  # keeps the raw pointers alive with the arrays
        self._run = trig
        self._A, self._u, self._l, self._q, self._rest = arrays[:5]
        self._ys = arrays[5] if self.solver == "osqp" else np.zeros(0)  # OSQP's y to the rows'
        self._A2 = self._A.reshape(rr, k) if self.solver == "daqp" else self._A  # a view: same memory
        self._pack = struct.Struct(f"{n_in}d").pack_into
        self._unpack = struct.Struct(f"{self._rest.size}d").unpack_from
        self._own = struct.Struct(f"{rr * m + rr}d").unpack_from  # the rows as the sources give them
        self._own_at = 8 * (rr * m + 2 * rr)  # their byte offset in the rest
        self._zin_mv = memoryview(self._zin)  # type: ignore[arg-type]
        self._rest_mv = memoryview(self._rest)  # type: ignore[arg-type]
        self._np = len(self._pspec)
        self._nr = len(self._rspec)
        self._ws: Any = None
        self._raw: Any = None
        self._update: Any = None
        # what a step hands the solver's update: the objective only for the reference objective,
        # the lower bounds only when there are bounds (else both stay as set up)
        self._moves = self.reference or ns > 0  # the objective changes per step (slack: with c)
        self._f_arg = self._q if self.reference or (ns and sh.slack_kind != "l2") else None
        # the step's slack scales c and Hessian entries (in the rest, before the flag)
        o_sc = rr * m + 2 * rr + rr * m + rr
        self._soft_sc = self._rest[o_sc : o_sc + ns]
        self._soft_hd = self._rest[o_sc + ns : o_sc + 2 * ns]
        self._px_diag: list[int] = []  # OSQP: where the slacks' diagonal lies in P_x (set up)

        self._l_arg = self._l if self.with_bounds else None
        self._zeros_k = (0.0,) * k
        self._sigma = 1.0
        self._rho = float(self._options.get("rho", 0.1))  # OSQP's rho at the objective's unit scale
        self._mp = float(np.abs(H).max())  # the objective's scale: its slacks in their rows' own units
        self.setups = 0
        self.last_time = 0.0
        self.fallbacks: Counter[str] = Counter()
        o = 0
        self.layout: dict[str, slice] = {}
        for nm, size in (("x", k), ("lam_a", rr), ("lam_x", k), ("a_hat", rr * m), ("b_hat", rr),
                         ("inv_scale", rr), ("a", rr * m), ("b", rr)):
            self.layout[nm] = slice(o, o + size)
            o += size
        L = self.layout
        self.one_row: tuple[int, ...] | None = (
            (L["lam_a"].start, L["a_hat"].start, L["b_hat"].start, L["a"].start, L["b"].start)
            if rr == 1 and ns == 0 and sh.limits is None else None
        )
        """Offsets ``(lam_a, a_hat, b_hat, a, b)`` for one hard row without limits, else None."""
        if self.solver == "osqp":
            from .solvers.osqp_ import osqp_status_names

            self._solved = next(c for c, nm in osqp_status_names().items() if nm == "OSQP_SOLVED")
            self._fast = bool(getattr(be, "fast_path", True))
            self._polishes = bool(self._options.get("polishing", True))
            self._resets_rho = "rho" in self.osqp_settings and bool(self._options.get("adaptive_rho", 1))
            self._setup_early(lbx, ubx)

    # -- the workspaces ----------------------------------------------------------------

    def _setup_daqp(self) -> int:
        import daqp

        k, rr = self.k, self.r
        model = daqp.Model()
        if self._options:
            model.settings = dict(self._options)
        self._sense = np.zeros(k + rr, dtype=np.intc)
        flag = int(model.setup(self._H.copy(), self._q, self._A2, self._u, self._l, self._sense)[0])
        self.setups += 1
        self._ws = model if flag >= 0 else None
        self._update = model.update
        return flag

    def _setup_osqp(self) -> None:
        import osqp
        import scipy.sparse as spa

        k, rr = self.k, self.r
        sigma = self._sigma_now()
        self._set_sigma(sigma)
        rows, cols = [], []
        for j in range(k):
            for i in range(j + 1):
                rows.append(i)
                cols.append(j)
        self._P_rows, self._P_cols = np.array(rows), np.array(cols)
        diag = {i: t for t, (i, j) in enumerate(zip(rows, cols)) if i == j}
        self._px_diag = [diag[i] for i in range(self.m, k)]
        self._Px = self._H[self._P_rows, self._P_cols] * sigma
        P = spa.csc_matrix((self._Px.copy(), self._P_rows.copy(),
                            np.concatenate([[0], np.cumsum(np.arange(1, k + 1))])), shape=(k, k))
        per_col = rr + (1 if self.with_bounds else 0)
        idx: list[int] = []
        for j in range(k):
            idx.extend(range(rr))
            if self.with_bounds:
                idx.append(rr + j)
        mrows = rr + (k if self.with_bounds else 0)
        A = spa.csc_matrix((self._A.copy(), np.array(idx, dtype=np.int64), np.arange(k + 1) * per_col),
                           shape=(mrows, k))
        self._qs = self._q * sigma
        solver = osqp.OSQP()
        options = dict(self._options)
        if "rho" in self.osqp_settings:  # the curvature of the scaled rows is 1/2 of P's scale
            options["rho"] = self._rho * sigma
        solver.setup(P=P, q=self._qs.copy(), A=A, l=self._l.copy(), u=self._u.copy(), **options)
        raw: Any = getattr(solver, "_solver", None)
        self._raw = raw if self._fast and all(
            hasattr(raw, nm) for nm in ("update_data_vec", "update_data_mat", "update_rho", "solve", "info",
                                        "solution")
        ) else None
        if self._raw is not None:
            self._info = raw.info  # views of OSQP's own structs: read after every solve
            self._sol = raw.solution
        self._ws = solver
        self.setups += 1

    def _setup_early(self, lbx: list[Any], ubx: list[Any]) -> None:
        """OSQP's workspace set up with the shield (about 1 ms), not at its first step.

        The data are placeholders of the steps' structure (the dense pattern of ``A`` with zero
        values, each constraint of the kind it will be: a row one-sided, a bound finite where its
        limit is, ``q`` the constant objective); the first step overwrites them like any other.
        Where the set-up fails, the first step sets up again (and the general path reports a
        failure there).
        """
        rr, big = self.r, _OSQP_INF
        self._u[:rr] = 0.0
        self._l[:rr] = -big
        if self.with_bounds:
            self._l[rr:] = [-big if _is_inf(v) else (0.0 if self.k > self.m and i >= self.m else -1.0)
                            for i, v in enumerate(lbx)]
            self._u[rr:] = [big if _is_inf(v) else 1.0 for v in ubx]
        self._q[:] = self.q_const
        saved = sys.stdout
        sys.stdout = DISCARD  # type: ignore[assignment]
        try:
            self._setup_osqp()
        except Exception:  # the first step sets up again (and reports)
            self._ws = self._raw = None
        finally:
            sys.stdout = saved

    def _set_sigma(self, sigma: float) -> None:
        """The objective's scale, and its inverse where the certificate reads it (OSQP's y / sigma)."""
        self._sigma = sigma
        if self.certificate is not None:
            self.cert_in[-1] = 1.0 / sigma

    def _sigma_now(self) -> float:
        """OSQP's objective scale, from the objective with its slacks in their rows' own units.

        The slacks' entries move with the rows' scales at every step; the scale the problem had
        before they moved into the equilibrated rows' units keeps OSQP's set-up (and its Ruiz
        scaling equilibrates the rest), where a scale following the rows changed it on a third
        of the steps and one far row set it to 1e-19.
        """
        ql = self._q.tolist()
        if self.soft_idx:
            ql[self.m :] = self.q_const[self.m :]
        mq = float(max(abs(v) for v in ql)) if ql else 0.0
        return _osqp_sigma(self._mp, mq)

    # -- one step ----------------------------------------------------------------------

    def __call__(
        self, x: list[float], u_c: list[float], params: dict[str, Any], rates: dict[str, Any],
        u_ref: list[float] | None,
    ) -> tuple[float, ...] | None:
        """The step's outputs, or None: the general path (counted).

        One hard row without limits: the tuple in :attr:`layout`. Otherwise the compiled
        certificate's head (:data:`hcbf_qp.certificate_graph.OUT`: ``ok``, the residuals, the
        scale, the active-set code) and the rows as the sources gave them (``a`` row by row,
        then ``b``); the answer stays in :attr:`cert_in`, the active flags in :attr:`cert_out`.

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
        if not _packed(self, x, u_c, params, rates, u_ref):
            return None
        rest = self._rest
        rest[-1] = 0.0
        t0 = _perf()
        try:
            self._run()
        except RuntimeError:  # pragma: no cover - an SX Function of finite arithmetic does not raise
            fb["solver"] += 1
            return None
        if rest[-1] != 1.0:
            fb["irregular" if rest[-1] == -1.0 else "solver"] += 1
            return None
        if self.soft_idx:  # the slacks' penalty at the step's row scales (fused_rows, assemble)
            H = self._H
            for i, v in enumerate(self._soft_hd.tolist(), self.m):
                H[i, i] = v
        out = self._daqp() if self.solver == "daqp" else self._osqp()
        if out is None:
            self.last_time = _perf() - t0
            fb["solver"] += 1
            return None
        if self.certificate is None:  # one hard row: certified by the verdict in Python
            self.last_time = _perf() - t0
            return out + self._unpack(self._rest_mv)
        self._cert_run()  # the solver's x and multipliers are in cert_in, the rows were written there
        self.last_time = _perf() - t0
        head: tuple[float, ...] = self._cert_head(self._cert_mv)
        if head[0] != 1.0 and not _isfinite(sum(self._cert_x_in.tolist())):
            fb["solver"] += 1  # no finite answer: the solver's failure, not the certificate's refusal
            return None
        return head + self._own(self._rest_mv, self._own_at)

    def active_names(self, code: float) -> tuple[str, ...]:
        """The active rows and bounds (``u_min[i]``, ``u_max[i]``) of the certificate's ``code``.

        Parameters
        ----------
        code : float
            The certificate's active-set code (:data:`hcbf_qp.certificate_graph.OUT`).
        """
        return coded_names(self._active, self._names, code, self.r, self.k, self.m)

    def active(self) -> tuple[str, ...]:
        """The active rows and bounds of the last certified step (its code, or its flags)."""
        if self._code_exact:
            return self.active_names(float(self.cert_out[CERT_OUT.index("code")]))
        at = len(CERT_OUT)
        fl = self.cert_out[at : at + self.r + 2 * self.k].tolist()
        return flagged_names(self._names, fl, self.r, self.k, self.m)

    def output(self) -> tuple[float, ...]:
        """The last step's answer and rows in :attr:`layout` (a step that ran the certificate).

        ``x``, ``lam_a``, ``lam_x`` (zero without bounds) read back from :attr:`cert_in`, then
        the rows; what :func:`hcbf_qp.shield.verdict.fused_rows_certificate` takes.
        """
        k, rr = self.k, self.r
        ci = self.cert_in.tolist()
        ci[:k] = self._cert_x.tolist()  # OSQP's x as projected onto the bounds
        if self.solver == "daqp":
            lam_a, lam_x = ci[2 * k : 2 * k + rr], ci[k : 2 * k]
        else:  # OSQP's y, scaled back (_native_certificate)
            ny = self._cert_ys.size
            y = (self._cert_y * self._cert_ys * ci[-1]).tolist() + [0.0] * (rr + k - ny)
            lam_a, lam_x = y[:rr], y[rr:]
        x = ci[:k]
        for col, c in enumerate(self._soft_sc.tolist(), self.m):  # the slacks in their rows' own units
            x[col] *= c
            lam_x[col] /= c
        return (*x, *lam_a, *lam_x, *self._rest.tolist())

    def _daqp(self) -> tuple[float, ...] | None:
        model = self._ws
        try:
            if model is None:
                if self._setup_daqp() < 0:
                    return None
                model = self._ws
            elif self._update(H=self._H.copy() if self.soft_idx else None, f=self._f_arg, A=self._A2,
                              bupper=self._u, blower=self._l_arg) < 0:
                self._ws = None  # refused (e.g. a degenerate row): set up afresh next time
                return None
            xa, _, exitflag, info = model.solve()
        except Exception:  # the general path reports it
            self._ws = None
            return None
        if exitflag != 1 and exitflag != 2:
            return None
        if self.certificate is not None:  # into the certificate's input: x, then lam = [bounds; rows]
            self._cert_x_in[:] = xa
            self._cert_z[:] = info["lam"]
            return ()
        xl = xa.tolist()
        if not _isfinite(sum(xl)):
            return None
        lam = info["lam"].tolist()
        k = self.k
        return (*xl, *lam[k:], *lam[:k])

    def _osqp(self) -> tuple[float, ...] | None:
        saved = sys.stdout
        quiet = self._polishes or self._ws is None
        if quiet:  # OSQP prints only its polishing note (and nothing at setup with verbose off)
            sys.stdout = DISCARD  # type: ignore[assignment]
        try:
            raw = self._raw
            if self._ws is None:
                self._setup_osqp()
                raw = self._raw
            elif raw is not None and not self._moves:
                # positional: pybind11's keyword matching costs about 0.3 us a call
                if (raw.update_data_vec(None, self._l_arg, self._u)
                        or raw.update_data_mat(None, None, self._A, None)):
                    self._ws = None  # OSQP refused the data (its nonzero flag): set up afresh next time
                    return None
            elif self._osqp_update(raw):
                self._ws = None
                return None
            if raw is not None:
                raw.solve()
                info = self._info  # the wrappers of OSQP's own info and solution, kept
                status = info.status_val
                sol = self._sol
                xa, y = sol.x, sol.y
                if self._resets_rho and info.rho_updates:  # OSQP keeps an adapted rho: ours again
                    raw.update_rho(self._rho * self._sigma)
            else:
                res = self._ws.solve(raise_error=False)
                status = res.info.status_val
                xa, y = res.x, res.y
                if self._resets_rho and res.info.rho_updates:
                    self._ws.update_settings(rho=self._rho * self._sigma)
        except Exception:  # the general path reports it
            self._ws = None
            return None
        finally:
            if quiet:
                sys.stdout = saved
        if status != self._solved:
            return None
        if self.certificate is not None:  # into the certificate's input: x, then y = [rows; bounds]
            self._cert_x_in[:] = xa
            self._cert_y[:] = y  # as OSQP gives it: the certificate scales it (_native_certificate)
            return ()
        xl = xa.tolist()
        if not _isfinite(sum(xl)):
            return None
        lam = y.tolist()[0] * self._ys.tolist()[0] / self._sigma
        return (*xl, lam, *self._zeros_k)

    def _osqp_update(self, raw: Any) -> bool:
        """The update of the reference objective (its ``q`` and scale) or of OSQP's public API.

        Returns True when OSQP refused the data (a nonzero flag of its compiled update).
        """
        Px = None
        q = None
        rescaled = False  # the objective's scale moved (then OSQP's rho with it)
        if self.reference:
            sigma = self._sigma_now()
            if sigma != self._sigma:
                rescaled = True
                self._set_sigma(sigma)
                self._Px = self._H[self._P_rows, self._P_cols] * sigma
                Px = self._Px
        if self.soft_idx:  # the slacks' Hessian entries moved with the rows' scales
            Px = self._Px
            sigma = self._sigma
            for t, v in zip(self._px_diag, self._soft_hd.tolist()):
                Px[t] = v * sigma
        if self._f_arg is not None:  # the reference objective, an l1 slack's gradient
            np.multiply(self._q, self._sigma, out=self._qs)
            q = self._qs
        if raw is not None:
            bad = bool(raw.update_data_vec(q, self._l_arg, self._u)
                       or raw.update_data_mat(Px, None, self._A, None))
            if rescaled and "rho" in self.osqp_settings and not bad:
                bad = bool(raw.update_rho(self._rho * self._sigma))  # the curvature scales with P
            return bad
        kw: dict[str, Any] = {"u": self._u, "Ax": self._A}
        if q is not None:
            kw["q"] = q
        if self.with_bounds:
            kw["l"] = self._l
        if Px is not None:
            kw["Px"] = Px
        self._ws.update(**kw)
        if rescaled and "rho" in self.osqp_settings:
            self._ws.update_settings(rho=self._rho * self._sigma)
        return False


def _native_certificate(
    P: list[list[float]], r: int, lower: list[bool], upper: list[bool], box: bool, solver: str, ns: int,
    name: str, ny: int = 0,
) -> ca.Function:
    r""":func:`~hcbf_qp.certificate_graph.certificate_function` with the multipliers in the solver's order.

    The input is the certificate's (``[x, z, z_box, G, h, q, q, lb, ub, P, tol]``) with the
    multipliers as the solver gives them, so that a step copies them in one slice: DAQP's
    ``lam = [bounds (k); rows (r)]``, OSQP's ``y = [rows (r); bounds (k)]`` (the certificate's
    own order; ``ny`` of them), which OSQP solved for rows scaled to unit curvature: its input
    ends with ``ny`` more entries, the factors that turn ``y`` back into the equilibrated rows'
    and the bounds' multipliers, and ``1 / sigma`` (the objective's scale), multiplied in before
    the certificate; and OSQP's ``x`` is projected onto the bounds (ADMM leaves a bound up to its
    tolerance behind; the projection keeps the input limits exact), a second output, the answer
    the step reports (the slacks in the solver's units, as ``x``). The ``ns`` soft rows' scales
    :math:`c` follow ``ub``: the solver's slacks :math:`\sigma'` (in the equilibrated rows' units)
    are judged as :math:`\sigma = c\sigma'`, their bound multipliers (scaled back first, on
    OSQP) as :math:`z/c`, on the problem in the rows' own units (``G``, ``q``, ``P`` as given).
    Otherwise the symbols are only permuted: the arithmetic is the certificate's, to the bit.
    """
    k = len(P)
    m = k - ns
    inner = certificate_function(P, r, lower, upper, box, name=f"{name}_inner")
    n_in = inner.nnz_in(0)
    k = len(P)
    m = k - ns
    inner = certificate_function(P, r, lower, upper, box, name=f"{name}_inner")
    n_in = inner.nnz_in(0)
    at_sc = 2 * k + r + r * k + r + 4 * k  # the soft rows' scales follow ub
    if solver == "daqp":  # lam = [bounds; rows] -> z (rows), z_box (bounds)
        v = ca.SX.sym("v", n_in + ns)
        sc = v[at_sc : at_sc + ns]
        x = ca.vertcat(v[:m], v[m:k] * sc) if ns else v[:k]
        zb = ca.vertcat(v[k : k + m], v[k + m : 2 * k] / sc) if ns else v[k : 2 * k]
        w = ca.vertcat(x, v[2 * k : 2 * k + r], zb, v[2 * k + r : at_sc], v[at_sc + ns :])
        return ca.Function(name, [v], [inner(w)])
    # OSQP: y = [rows; bounds], scaled back to the equilibrated rows' (and bounds') multipliers
    end = n_in + ns
    v = ca.SX.sym("v", end + ny + 1)
    sc = v[at_sc : at_sc + ns]
    y = v[k : k + ny] * v[end : end + ny] * v[end + ny]
    lb_at = 2 * k + r + r * k + r + 2 * k  # [x, z, z_box, G, h, q, q,] lb, ub, sc, P, tol
    xp = ca.fmin(ca.fmax(v[:k], v[lb_at : lb_at + k]), v[lb_at + k : lb_at + 2 * k])
    x = ca.vertcat(xp[:m], xp[m:k] * sc) if ns else xp
    if ns:  # soft rows have bounds: ny = r + k
        y = ca.vertcat(y[: r + m], y[r + m : r + k] / sc)
    w = ca.vertcat(x, y, v[k + ny : at_sc], v[at_sc + ns : end])
    return ca.Function(name, [v], [inner(w), xp])


def _route_settings(r: int, limits: bool, soft: int, l1: bool, Wn: np.ndarray) -> dict[str, Any]:
    """The OSQP settings of the compiled route for its shape (module notes), or {} for the backend's."""
    if float(np.linalg.eigvalsh(Wn)[0]) < SCALING_OFF_MIN_EIG:
        return {}
    if soft:
        return HARD_ROW_OSQP_SETTINGS if l1 else SOFT_ROW_OSQP_SETTINGS
    return ONE_ROW_OSQP_SETTINGS if r == 1 and not limits else HARD_ROW_OSQP_SETTINGS


def _metric_norms(A: list[list[Any]], H: np.ndarray, n_metric: int) -> tuple[list[Any], list[float]]:
    r"""Each row's and each bound's norm in the objective's inverse, :math:`\sqrt{2 A_j H^{-1} A_j^\top}`.

    Dividing a row by it gives the row the curvature :math:`A_j H^{-1} A_j^\top = 1/2` that
    ADMM sees (OSQP's :math:`P = H`). Only the first ``n_metric`` columns count (an l1 slack's
    column, whose tiny quadratic penalty is not its cost, does not; its bound's norm is 1). The
    rows' norms are symbols (a zero row's is 1), the bounds' (identity rows) numbers. Without an
    inverse every norm is 1.
    """
    k = H.shape[0]
    Hm = H[:n_metric, :n_metric]
    try:
        Hi = np.linalg.inv(Hm)
        ok = bool(np.all(np.isfinite(Hi))) and float(np.linalg.eigvalsh(Hm)[0]) > 0.0
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        return [1.0] * len(A), [1.0] * k
    Hl = Hi.tolist()
    norms: list[Any] = []
    for row in A:
        n2: Any = 0.0
        for p in range(n_metric):
            if isinstance(row[p], float) and row[p] == 0.0:
                continue
            acc: Any = 0.0
            for q in range(n_metric):
                if Hl[p][q] != 0.0 and not (isinstance(row[q], float) and row[q] == 0.0):
                    acc = acc + Hl[p][q] * row[q]
            n2 = n2 + row[p] * acc
        n2 = 2.0 * n2
        norms.append(ca.sqrt(ca.if_else(n2 > 0, n2, 1.0)))
    return norms, [math.sqrt(2.0 * Hl[i][i]) for i in range(n_metric)] + [1.0] * (k - n_metric)


def _is_inf(v: Any) -> bool:
    return isinstance(v, float) and math.isinf(v)

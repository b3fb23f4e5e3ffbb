r"""The lockstep step compiled: every run of a cohort advanced by scalar code, run after run, with numba.

:mod:`hcbf_qp.sim.lockstep` writes the per-operator control step (:func:`hcbf_qp.sim.loop.simulate`)
as numpy array operations. Here the same step is scalar code compiled by numba
(``@njit(cache=True)``, no ``fastmath``): :func:`advance` takes every run still going, loads its
state, advances it step by step over a block of control steps exactly as the per-operator loop
does (the same IEEE operations in the same order: F-AC, controller, radius filter and contraction
limit, the closed-form circle law, priority saturation, top speed, integration, the operator with
its display delay, the hand, the stick's sub-steps with the HSC render latency) and stores it
back. Each run's values are then the per-operator run's bit for bit because they are computed by
the same operations, not by a vectorised equivalent:

* ``math.atan2``, ``math.sin``, ``math.cos`` and ``math.sqrt`` compile to the C library's
  functions, the ones CPython's :mod:`math` calls (``numpy.arctan2`` is numpy's own vectorised
  code and differs in about 7 % of arguments on AVX-512 builds); ``math.hypot`` (used by the
  metrics, as ``numpy.hypot`` is by the reference's) is the C library's too;
* CPython's ``math.hypot`` is not the C library's: :func:`py_hypot` ports its algorithm
  (a scaled double-length sum of squares and one correction step, CPython 3.8+), subnormal
  and non-finite arguments included;
* Python's ``max(a, b)`` and the loop's clips are written as the same comparisons (signed zeros);
* Python's float ``%`` is numba's ``%`` (Python's semantics: the sign of the divisor);
* numba does not contract ``a * b + c`` to a fused multiply-add unless ``fastmath`` is set; Intel's
  SVML (vectorised transcendental functions, used when ``icc_rt`` is installed) is switched off
  (``NUMBA_DISABLE_INTEL_SVML=1``, set before numba is imported; :func:`environment` reports it),
  and the loops here (a run's steps, data-dependent branches) are not vectorised anyway. The
  bit-equality tests (``tests/test_sim_lockstep.py``, ``tests/test_sim_lockstep_kernel.py``) would
  catch either.

What the kernel does not do: random draws (numpy's generators, :mod:`hcbf_qp.sim.lockstep_noise`,
a chunk of steps at a time, handed to the kernel), the closed form's general or extended-range
path (a run whose state leaves the float64 fast path of :func:`hcbf_qp.paper.proposed_law` stops
at that step with its inputs in ``fb``; the engine computes the law with the scalar function and
calls the kernel again for it with the answer in ``fbo``). The RMSE's distance to the global
nearest path point is the hinted one's where the grid proves it global, else measured here
(:func:`~hcbf_qp.sim.lockstep_kernel_path._rmse_d2`:
:class:`~hcbf_qp.sim.lockstep_path.GridProject`'s candidates, ``math.atan2``
where ``Path.project`` has ``numpy.arctan2``, so a few ulp from the reference's; it enters only
the RMSE, a sum over the run).

Threads: :func:`advance` is ``parallel=True``, its loop over the runs a ``numba.prange`` (each run
is :func:`_advance_run`, which touches only that run's rows, so the runs' values do not depend on
the number of threads or the order they run in; tested bit for bit with 1 and 2 threads).
:mod:`hcbf_qp.sim.lockstep_threads` sets the number for a cohort and guards numba's threading
layer; this module picks the workqueue layer unless ``NUMBA_THREADING_LAYER`` is set.
The metrics are accumulated from the block's logged values by
:func:`~hcbf_qp.sim.lockstep_kernel_metrics.accumulate` (sums per run
and area compensated, so they differ from ``numpy.sum``'s over the whole run by about the
rounding of the latter; counts, extremes and episodes exactly, from the same per-sample values),
the chatter power's Welch segments (:class:`~hcbf_qp.sim.lockstep_metrics.MetricAccumulator`)
transformed by numpy a block at a time.

Compiled once per machine: the first call (or the first after numba or this file changes)
compiles for some seconds and writes the machine code next to this file (``__pycache__``) or,
when that folder is not writable, to numba's user-wide cache (``NUMBA_CACHE_DIR`` overrides
both); where no folder is writable the functions are compiled in each process (:func:`_jit`).
Later processes load the cached code in about a second. Importing :mod:`hcbf_qp` does not import
numba (this module is imported when a cohort runs on the kernel, or the noise filters).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .lockstep_jit import HAVE_NUMBA, _jit, _jit_parallel, _prange, numba
from .lockstep_kernel_path import _nearest, _point, _rmse_d2

__all__ = ["HAVE_NUMBA", "advance", "environment", "hypot_arrays", "py_hypot"]


def environment() -> dict[str, Any]:
    """What the kernel runs on: numba's version, whether SVML is on, the cache folder, the threading layer.

    Returns
    -------
    dict
        ``{"numba", "svml", "cache_dir", "threading_layer"}``: numba's version (``None`` when it
        is not installed), whether it uses Intel's SVML, the folder the compiled kernel is cached
        in (``None``: compiled in each process, no folder was writable), and numba's threading
        layer (the one running once a parallel function has run in this process, else the one
        asked for: ``workqueue`` unless ``NUMBA_THREADING_LAYER`` says otherwise).
    """
    if not HAVE_NUMBA:
        return {"numba": None, "svml": False, "cache_dir": None, "threading_layer": None}
    from .lockstep_threads import threading_layer

    cache = getattr(advance, "_cache", None)
    return {
        "numba": numba.__version__,
        "svml": bool(getattr(numba.config, "USING_SVML", False)),
        "cache_dir": getattr(cache, "cache_path", None),
        "threading_layer": threading_layer() or str(getattr(numba.config, "THREADING_LAYER", "default")),
    }


@_jit
def _hypot_arrays(x: np.ndarray, y: np.ndarray, cpython: bool) -> np.ndarray:
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = py_hypot(x[i], y[i]) if cpython else math.hypot(x[i], y[i])
    return out


def hypot_arrays(x: np.ndarray, y: np.ndarray, cpython: bool = True) -> np.ndarray:
    """The kernel's hypotenuses elementwise (for tests): :func:`py_hypot`, or ``math.hypot`` compiled.

    Parameters
    ----------
    x, y : ndarray
        Same length, float64.
    cpython : bool
        ``True``: the port of CPython's ``math.hypot``; ``False``: numba's ``math.hypot`` (the C
        library's, as ``numpy.hypot``; the metrics use it).
    """
    return _hypot_arrays(np.ascontiguousarray(x, float), np.ascontiguousarray(y, float), bool(cpython))


_TWO_PI = 2.0 * math.pi
_INF = math.inf
_DBL_MIN = 2.2250738585072014e-308

# ---------------------------------------------------------------------------------------------
# column layout of the per-run arrays (the engine fills them; lockstep.py builds them by name)
# float parameters P[r, :]
(P_T_p, P_frac_A, P_frac_C, P_frac_region, P_open_A, P_open_C, P_a_task_A, P_a_task_B, P_a_task_C,
 P_reaction, P_hold_after, P_release, P_squeeze, P_centre_tol, P_keep_gain, P_T_N, P_tau_v,
 P_T_theta, P_F_hold, P_F_gmax, P_r_g, P_T_a_rise, P_T_a_fall, P_K_rel, P_K_tight, P_zeta, P_J_a,
 P_r_off, P_k1, P_k2, P_sigma_0, P_k_sdn, P_d0, P_d1, P_alpha_max, P_eps, P_v_lim, P_vm_c, P_K,
 P_C, P_lam, P_K_theta) = range(42)
NP = 42
# int parameters Q[r, :]
Q_row, Q_delay, Q_kind, Q_printed, Q_priority, Q_side, Q_keep = range(7)
NQ = 7
KIND_PROPOSED, KIND_HSC, KIND_AUTOMATION = 0, 1, 2
# float state X[r, :]
(X_xa0, X_xa1, X_xh0, X_xh1, X_beta, X_ph0, X_ph1, X_t_trig, X_phi0, X_phi1, X_phid0, X_phid1,
 X_tau0, X_tau1, X_theta, X_F_g, X_a, X_K_a, X_B_a, X_J_a, X_ct0, X_ct1, X_nsd) = range(23)
NX = 23
# int state Z[r, :]
Z_hint_f, Z_hint_o, Z_k, Z_done, Z_fb, Z_ovr, Z_nfifo, Z_final = range(8)
NZ = 8
# scalars G[:]
(G_dt, G_dts, G_kj0, G_kj1, G_pm0, G_pm1, G_vmax, G_trig_s, G_fin_s, G_oy0, G_ospeed, G_clear,
 G_look_t, G_look_min, G_theta_max, G_tau_g_max, G_J_s, G_b_s, G_tau_c, G_K_L, G_B_L, G_tau_max,
 G_loha, G_glo0, G_glo1, G_gh, G_length, G_S_LO, G_S_HI, G_R_LO, G_J_LO, G_TINY, G_ex, G_ey) = range(34)
NG = 34
# int scalars H[:]
H_n_sub, H_render_every, H_n_lat, H_N, H_gnx, H_gny, H_nseg = range(7)
NH = 7
# the block's logged quantities B[run, f, step] (lockstep_metrics.BLOCK_FIELDS, "act" as 0/1)
(B_xa0, B_xa1, B_xh0, B_xh1, B_ua0, B_ua1, B_uc0, B_uc1, B_ub0, B_ub1, B_al, B_be, B_act, B_s, B_oy,
 B_d2) = range(16)
NB = 16
# the extra log of a kept run KL[slot, step, :] (with B's fields: a full SimLog row)
L_uh0, L_uh1, L_bd, L_p0, L_p1, L_a, L_th, L_ph0, L_ph1 = range(9)
NK = 9
# fallback request fb[r, :] and answer fbo[r, :]
NFB = 10  # xa0, xa1, xh0, xh1, v0, v1, beta, bdot, c0, c1
NFBO = 3  # u_b0, u_b1, active


# ---------------------------------------------------------------------------------------------
# scalar helpers (each the port of the per-operator routine it names)

@_jit
def _split(x: float) -> tuple[float, float]:
    t = x * 134217729.0
    hi = t - (t - x)
    return hi, x - hi


@_jit
def _dl_mul(x: float, y: float) -> tuple[float, float]:
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@_jit
def _vector_norm2(ax: float, ay: float, mx: float) -> float:
    """CPython's ``vector_norm`` for two finite magnitudes, ``0 < mx = max(ax, ay)``."""
    if mx < _DBL_MIN:  # frexp exponent < -1021: CPython scales subnormals by DBL_MIN first
        _, e0 = math.frexp(mx)
        if e0 < -1023:
            return _DBL_MIN * _vector_norm2(ax / _DBL_MIN, ay / _DBL_MIN, mx / _DBL_MIN)
    _, e = math.frexp(mx)
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    f1 = 0.0
    f2 = 0.0
    v = ax * scale
    ph, pl = _dl_mul(v, v)
    sh = csum + ph
    sl = ph - (sh - csum)
    csum = sh
    f1 += pl
    f2 += sl
    v = ay * scale
    ph, pl = _dl_mul(v, v)
    sh = csum + ph
    sl = ph - (sh - csum)
    csum = sh
    f1 += pl
    f2 += sl
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    ph, pl = _dl_mul(-h, h)
    sh = csum + ph
    sl = ph - (sh - csum)
    csum = sh
    f1 += pl
    f2 += sl
    x = csum - 1.0 + (f1 + f2)
    h += x / (2.0 * h)
    return h / scale


@_jit
def py_hypot(x: float, y: float) -> float:
    """CPython's ``math.hypot(x, y)`` (3.8+), bit for bit, compiled.

    Parameters
    ----------
    x, y : float
        The legs.

    Returns
    -------
    float
    """
    ax = abs(x)
    ay = abs(y)
    if ax == _INF or ay == _INF:
        return _INF
    if ax != ax or ay != ay:
        return math.nan
    mx = ay if ay > ax else ax
    if mx == 0.0:
        return mx
    return _vector_norm2(ax, ay, mx)


@_jit
def _friction(v: float, F: float, tc: float, inv: float) -> float:
    """``joystick._friction_step``."""
    if v > 0.0:
        vn = v + inv * (F - tc)
        return vn if vn > 0.0 else 0.0
    if v < 0.0:
        vn = v + inv * (F + tc)
        return vn if vn < 0.0 else 0.0
    if F > tc:
        return inv * (F - tc)
    if F < -tc:
        return inv * (F + tc)
    return 0.0


@_jit
def _priority_saturate(ua0: float, ua1: float, ub0: float, ub1: float, vm: float) -> tuple[float, float]:
    """``controllers._priority_saturate``."""
    nb = math.sqrt(ub0 * ub0 + ub1 * ub1)
    if nb == 0.0:
        sp = math.sqrt(ua0 * ua0 + ua1 * ua1)
        return ua0 * vm / sp, ua1 * vm / sp
    n0 = ub0 / nb
    n1 = ub1 / nb
    r = ua0 * n0 + ua1 * n1
    if abs(r) >= vm:
        r = math.copysign(vm, r)
        return r * n0, r * n1
    t0 = ua0 - r * n0
    t1 = ua1 - r * n1
    tn = math.sqrt(t0 * t0 + t1 * t1)
    tmax = math.sqrt(vm * vm - r * r)
    if tn > tmax:
        t0 *= tmax / tn
        t1 *= tmax / tn
    return r * n0 + t0, r * n1 + t1


@_jit
def _law(
    a0: float, a1: float, h0: float, h1: float, v0: float, v1: float, alpha: float, alpha_dot: float,
    c0: float, c1: float, K: float, C: float, alpha_max: float, G: np.ndarray,
) -> tuple[float, float, bool, bool]:
    """``paper.proposed_law``'s 2-D float64 fast path: ``(u_b0, u_b1, active, ok)``.

    ``ok`` is ``False`` where the scalar law leaves its fast path (its general or extended-range
    path, or its error for ``I > Q`` with ``L_g B = 0``): the engine calls the scalar law there.
    """
    if not (math.isfinite(alpha_dot + K + C + alpha_max) and 0.0 <= alpha <= alpha_max
            and alpha_max > 0.0 and K > 0.0 and C > 0.0):
        return 0.0, 0.0, False, False
    e0 = h0 - a0
    e1 = h1 - a1
    s = e0 * e0 + e1 * e1
    i = 2.0 * (e0 * (v0 - c0) + e1 * (v1 - c1))
    if not ((G[G_S_LO] < s < G[G_S_HI] or (e0 == 0.0 and e1 == 0.0)) and math.isfinite(i)):
        return 0.0, 0.0, False, False
    w0 = -2.0 * e0
    w1 = -2.0 * e1
    ww = 4.0 * s
    l = alpha * alpha - s
    a = alpha / alpha_max
    if alpha > 0.0 and a < G[G_TINY]:
        return 0.0, 0.0, False, False
    if l > 0.0:
        j = 0.0
        if s == 0.0:
            q = _INF
        else:
            r = s / l
            if r < G[G_R_LO]:
                return 0.0, 0.0, False, False
            t = 1.0 / (3.0 / r + 2.0)
            D = r * r * (3.0 + 2.0 * r)
            q = a * (K * (l * t) + C / D) + 4.0 * alpha * alpha_dot * t
    elif l < 0.0:
        q = -(a * (K * s + C))
        j = math.sqrt(i * i + ww * ww)
        if not (G[G_J_LO] <= j < _INF):
            return 0.0, 0.0, False, False
    else:
        if s == 0.0 and alpha > 0.0:
            return 0.0, 0.0, False, False
        q = 0.0
        j = 0.0
    if i > q:
        if ww == 0.0:
            return 0.0, 0.0, False, False
        c = -((i + j) - q) / ww
        u0 = c * w0
        u1 = c * w1
        if not (math.isfinite(u0) and math.isfinite(u1)):
            return 0.0, 0.0, False, False
        return u0, u1, True, True
    return 0.0, 0.0, False, True


# ---------------------------------------------------------------------------------------------
# the step

@_jit
def _advance_run(
    r: int, k1: int, k0: int, ck: int,
    G: np.ndarray, H: np.ndarray, T: np.ndarray, ends: np.ndarray, speeds: np.ndarray, single: np.ndarray,
    cand: np.ndarray,
    P: np.ndarray, Q: np.ndarray, X: np.ndarray, Z: np.ndarray, ring: np.ndarray, fifo: np.ndarray,
    MOT: np.ndarray, REM: np.ndarray, WD: np.ndarray,
    B: np.ndarray, KL: np.ndarray, fb: np.ndarray, fbo: np.ndarray,
) -> int:
    """Run ``r`` of :func:`advance`: 1 if it stopped for the scalar law (``Z[r, Z_fb] == 1``), else 0.

    From its own step ``Z[r, Z_k]`` to ``k1``. Reads and writes row ``r`` of the per-run arrays
    only (and its ``KL`` slot), so runs may advance on different threads.
    """
    dt = G[G_dt]
    dts = G[G_dts]
    kj0 = G[G_kj0]
    kj1 = G[G_kj1]
    pm0 = G[G_pm0]
    pm1 = G[G_pm1]
    vmax = G[G_vmax]
    trig_s = G[G_trig_s]
    fin_s = G[G_fin_s]
    oy0 = G[G_oy0]
    ospeed = G[G_ospeed]
    clear = G[G_clear]
    look_t = G[G_look_t]
    look_min = G[G_look_min]
    tmax_g = G[G_theta_max]
    taug = G[G_tau_g_max]
    kg = taug / tmax_g
    J_s = G[G_J_s]
    b_s = G[G_b_s]
    tc = G[G_tau_c]
    KL_ = G[G_K_L]
    BL = G[G_B_L]
    tqmax = G[G_tau_max]
    loha = G[G_loha]
    glo0 = G[G_glo0]
    glo1 = G[G_glo1]
    gh = G[G_gh]
    length = G[G_length]
    ex = G[G_ex]
    ey = G[G_ey]
    n_sub = H[H_n_sub]
    render_every = H[H_render_every]
    n_lat = H[H_n_lat]
    gnx = H[H_gnx]
    gny = H[H_gny]
    nseg = H[H_nseg]
    nA = ends.shape[0]
    D = ring.shape[2]
    if Z[r, Z_done] != 0:
        return 0
    k = Z[r, Z_k]
    stopped = 0
    # parameters
    row = Q[r, Q_row]
    delay = Q[r, Q_delay]
    kind = Q[r, Q_kind]
    region = kind == KIND_PROPOSED
    printed = Q[r, Q_printed] != 0
    priority = Q[r, Q_priority] != 0
    side = Q[r, Q_side] != 0
    slot_k = Q[r, Q_keep]
    K_theta = P[r, P_K_theta]
    p_C = P[r, P_C]
    p_F_gmax = P[r, P_F_gmax]
    p_F_hold = P[r, P_F_hold]
    p_J_a = P[r, P_J_a]
    p_K = P[r, P_K]
    p_K_rel = P[r, P_K_rel]
    p_K_tight = P[r, P_K_tight]
    p_T_N = P[r, P_T_N]
    p_T_a_fall = P[r, P_T_a_fall]
    p_T_a_rise = P[r, P_T_a_rise]
    p_T_p = P[r, P_T_p]
    p_T_theta = P[r, P_T_theta]
    p_a_task_A = P[r, P_a_task_A]
    p_a_task_B = P[r, P_a_task_B]
    p_a_task_C = P[r, P_a_task_C]
    p_alpha_max = P[r, P_alpha_max]
    p_centre_tol = P[r, P_centre_tol]
    p_d0 = P[r, P_d0]
    p_d1 = P[r, P_d1]
    p_eps = P[r, P_eps]
    p_frac_A = P[r, P_frac_A]
    p_frac_C = P[r, P_frac_C]
    p_frac_region = P[r, P_frac_region]
    p_hold_after = P[r, P_hold_after]
    p_k1 = P[r, P_k1]
    p_k2 = P[r, P_k2]
    p_k_sdn = P[r, P_k_sdn]
    p_keep_gain = P[r, P_keep_gain]
    p_lam = P[r, P_lam]
    p_open_A = P[r, P_open_A]
    p_open_C = P[r, P_open_C]
    p_r_g = P[r, P_r_g]
    p_r_off = P[r, P_r_off]
    p_reaction = P[r, P_reaction]
    p_release = P[r, P_release]
    p_sigma_0 = P[r, P_sigma_0]
    p_squeeze = P[r, P_squeeze]
    p_tau_v = P[r, P_tau_v]
    p_v_lim = P[r, P_v_lim]
    p_vm_c = P[r, P_vm_c]
    p_zeta = P[r, P_zeta]
    # state
    xa0 = X[r, X_xa0]
    xa1 = X[r, X_xa1]
    xh0 = X[r, X_xh0]
    xh1 = X[r, X_xh1]
    beta = X[r, X_beta]
    oph0 = X[r, X_ph0]
    oph1 = X[r, X_ph1]
    t_trig = X[r, X_t_trig]
    x0 = X[r, X_phi0]
    x1 = X[r, X_phi1]
    v0s = X[r, X_phid0]
    v1s = X[r, X_phid1]
    tq0 = X[r, X_tau0]
    tq1 = X[r, X_tau1]
    theta = X[r, X_theta]
    F_g = X[r, X_F_g]
    act_a = X[r, X_a]
    Ka = X[r, X_K_a]
    B_a = X[r, X_B_a]
    J_a = X[r, X_J_a]
    ct0 = X[r, X_ct0]
    ct1 = X[r, X_ct1]
    nsd = X[r, X_nsd]
    hint_f = Z[r, Z_hint_f]
    hint_o = Z[r, Z_hint_o]
    nfifo = Z[r, Z_nfifo]
    ovr = Z[r, Z_ovr] != 0
    finished = False
    while k < k1:
        t = k * dt
        # 1. sense
        uh0 = kj0 * x0
        uh1 = kj1 * x1
        s, seg_f, bd = _nearest(T, nseg, xa0, xa1, hint_f)
        v = speeds[nA - 1]
        for m in range(nA):
            if s < ends[m]:
                v = speeds[m]
                break
        dl = v * look_t
        if dl < look_min:
            dl = look_min
        px, py, tx, ty = _point(T, nseg, length, s + dl, seg_f)
        dx = px - xa0
        dy = py - xa1
        nn = math.sqrt(dx * dx + dy * dy)
        if nn < 1e-9:
            uc0 = v * tx
            uc1 = v * ty
        else:
            uc0 = v * dx / nn
            uc1 = v * dy / nn
        tt = t_trig
        if tt == _INF and s >= trig_s:
            tt = t
        alpha = K_theta * theta
        # 2. the controller
        if region:
            rate = (alpha - beta) / p_eps
            vl = p_v_lim
            e0 = xh0 - xa0
            e1 = xh1 - xa1
            if printed:
                speed = py_hypot(uh0, uh1)
                cond = 0.0
                cond += e0 * xh0
                cond += e1 * xh1
                c = vl + speed if cond > 0.0 else vl - speed
            else:
                ne = py_hypot(e0, e1)
                if ne == 0.0:
                    c = vl - py_hypot(uh0, uh1)
                else:
                    proj = (e0 / ne) * uh0
                    proj += (e1 / ne) * uh1
                    c = vl - proj
            if 0.0 > c:
                c = 0.0
            bdot = rate
            if -c > rate:
                bdot = -c
            if ovr:
                ub0 = fbo[r, 0]
                ub1 = fbo[r, 1]
                act = fbo[r, 2] != 0.0
                ovr = False
            else:
                ub0, ub1, act, ok = _law(xa0, xa1, xh0, xh1, uh0, uh1, beta, bdot, uc0, uc1,
                                        p_K, p_C, p_lam, G)
                if not ok:  # the scalar law's other paths: stop this run here, before any change
                    fb[r, 0] = xa0
                    fb[r, 1] = xa1
                    fb[r, 2] = xh0
                    fb[r, 3] = xh1
                    fb[r, 4] = uh0
                    fb[r, 5] = uh1
                    fb[r, 6] = beta
                    fb[r, 7] = bdot
                    fb[r, 8] = uc0
                    fb[r, 9] = uc1
                    Z[r, Z_fb] = 1
                    stopped = 1
                    break
            nb = beta + dt * bdot
            am = p_alpha_max
            beta_log = beta
            beta = 0.0 if nb < 0.0 else (am if nb > am else nb)
            ua0 = uc0 + ub0
            ua1 = uc1 + ub1
            vm = p_vm_c
            if act and priority and ua0 * ua0 + ua1 * ua1 > vm * vm:
                ua0, ua1 = _priority_saturate(ua0, ua1, ub0, ub1, vm)
        else:
            if kind == KIND_AUTOMATION:
                ua0 = uc0
                ua1 = uc1
            else:
                ua0 = uh0
                ua1 = uh1
            ub0 = 0.0
            ub1 = 0.0
            act = False
            beta_log = alpha
            bdot = 0.0
        # the state of step k is committed from here on
        hint_f = seg_f
        t_trig = tt
        sp = math.sqrt(ua0 * ua0 + ua1 * ua1)
        if sp > vmax:
            ua0 *= vmax / sp
            ua1 *= vmax / sp
        oy = oy0 + ospeed * (t - t_trig) if t > t_trig else oy0
        # 3. log step k (the block's quantities; the display ring; a kept run's full row)
        kb = k - k0
        B[r, B_xa0, kb] = xa0
        B[r, B_xa1, kb] = xa1
        B[r, B_xh0, kb] = xh0
        B[r, B_xh1, kb] = xh1
        B[r, B_ua0, kb] = ua0
        B[r, B_ua1, kb] = ua1
        B[r, B_uc0, kb] = uc0
        B[r, B_uc1, kb] = uc1
        B[r, B_ub0, kb] = ub0
        B[r, B_ub1, kb] = ub1
        B[r, B_al, kb] = alpha
        B[r, B_be, kb] = beta_log
        B[r, B_act, kb] = 1.0 if act else 0.0
        B[r, B_s, kb] = s
        B[r, B_oy, kb] = oy
        # the squared distance to the global nearest path point (RMSE): the hinted one where
        # the grid proves it global, else NaN (the engine projects), -1 on the run-out
        d2 = math.nan
        ix = np.floor((xa0 - glo0) / gh)
        iy = np.floor((xa1 - glo1) / gh)
        if ix >= 0 and ix < gnx and iy >= 0 and iy < gny:
            if single[int(ix * gny + iy)] == seg_f:
                d2 = bd if not (s > fin_s) else -1.0
        B[r, B_d2, kb] = d2
        if not (d2 >= 0.0):  # not proven global by the grid (NaN), or on the run-out (-1)
            d2 = _rmse_d2(T, nseg, cand, xa0, xa1, d2 == -1.0, glo0, glo1, gh, gnx, gny, fin_s, ex, ey)
            B[r, B_d2, kb] = d2
        slot = k % D
        ring[r, 0, slot] = xa0
        ring[r, 1, slot] = xa1
        ring[r, 2, slot] = xh0
        ring[r, 3, slot] = xh1
        ring[r, 4, slot] = beta_log
        if slot_k >= 0:
            KL[slot_k, kb, L_uh0] = uh0
            KL[slot_k, kb, L_uh1] = uh1
            KL[slot_k, kb, L_bd] = bdot
            KL[slot_k, kb, L_p0] = x0
            KL[slot_k, kb, L_p1] = x1
            KL[slot_k, kb, L_a] = act_a
            KL[slot_k, kb, L_th] = theta
        if s >= fin_s:
            if slot_k >= 0:  # phi_h of the last step: the previous one's (0 at step 0)
                KL[slot_k, kb, L_ph0] = oph0
                KL[slot_k, kb, L_ph1] = oph1
            finished = True
            k += 1
            break
        # 6. integrate
        xa0 += dt * ua0
        xa1 += dt * ua1
        if region:
            xh0 += dt * uh0
            xh1 += dt * uh1
        else:
            xh0 = xa0
            xh1 = xa1
        # 4. the operator (SimulatedOperator.step)
        kk = k - ck
        kd = k - delay
        if kd < 0:
            kd = 0
        sd_ = kd % D
        dxa0 = ring[r, 0, sd_]
        dxa1 = ring[r, 1, sd_]
        so, seg_o, _ = _nearest(T, nseg, dxa0, dxa1, hint_o)
        hint_o = seg_o
        area = 0
        while area < nA - 1 and so >= ends[area]:
            area += 1
        if area == 2:
            th_cmd = p_open_C
            a_task = p_a_task_C
            frac = p_frac_C
        else:
            th_cmd = p_open_A
            a_task = p_a_task_A
            frac = p_frac_A
        if region:
            frac = p_frac_region
        pursue = True
        if t_trig < _INF:
            t_sq = t_trig + p_reaction
            t_rel = t_trig + clear + p_tau_v
            if t_sq > t_rel:
                t_rel = t_sq
            t_rel = t_rel + p_hold_after
            sq = p_squeeze if region else th_cmd
            rt = p_release
            if t_sq <= t < t_rel:
                th_cmd = sq
                a_task = p_a_task_B
                pursue = False
            elif t_rel <= t < t_rel + rt:
                f = (t - t_rel) / rt
                th_cmd = sq + f * (th_cmd - sq)
                aB = p_a_task_B
                a_task = aB + f * (a_task - aB)
        w0 = 0.0
        w1 = 0.0
        if pursue:
            V = frac * speeds[area]
            qx, qy, qtx, qty = _point(T, nseg, length, so + p_T_p * V, seg_o)
            w = WD[row, kk]
            qx -= w * qty
            qy += w * qtx
            ddx = qx - dxa0
            ddy = qy - dxa1
            n2 = math.sqrt(ddx * ddx + ddy * ddy)
            if n2 > 1e-9:
                w0 = V * ddx / n2
                w1 = V * ddy / n2
            gain = p_keep_gain
            if region and gain > 0.0:
                d0 = dxa0 - ring[r, 2, sd_]
                d1 = dxa1 - ring[r, 3, sd_]
                nd = math.sqrt(d0 * d0 + d1 * d1)
                excess = nd - p_centre_tol * ring[r, 4, sd_]
                if excess > 0.0 and nd > 0.0:
                    g = gain * excess / nd
                    w0 += g * d0
                    w1 += g * d1
            spo = math.sqrt(w0 * w0 + w1 * w1)
            if spo > vmax:
                w0 *= vmax / spo
                w1 *= vmax / spo
        c0 = w0 / kj0
        c1 = w1 / kj1
        c0 = pm0 if c0 > pm0 else (-pm0 if c0 < -pm0 else c0)
        c1 = pm1 if c1 > pm1 else (-pm1 if c1 < -pm1 else c1)
        c0 += REM[0, row, kk]
        c1 += REM[1, row, kk]
        g = dt / p_T_N
        oph0 += g * (c0 - oph0)
        oph1 += g * (c1 - oph1)
        # the hand (Hand.step)
        th = theta + dt * (th_cmd * tmax_g - theta) / p_T_theta
        th = 0.0 if th < 0.0 else (tmax_g if th > tmax_g else th)
        theta = th
        tg = kg * (tmax_g - th)
        if tg > taug:
            tg = taug
        Fg = p_F_hold + tg / p_r_g
        dF = (Fg - F_g) / dt
        F_g = Fg
        vv = a_task + (Fg - p_F_hold) / p_F_gmax
        a_star = 0.0 if vv < 0.0 else (1.0 if vv > 1.0 else vv)
        act_a += dt * (a_star - act_a) / (p_T_a_rise if a_star > act_a else p_T_a_fall)
        Kk = p_K_rel + (p_K_tight - p_K_rel) * act_a
        Ka = Kk
        J_a = p_J_a
        B_a = 2.0 * p_zeta * math.sqrt(Kk * (J_s + J_a))
        if side:
            f = p_r_off * (p_k1 * Fg + p_k2 * dF)
            ct0 = f * p_d0
            ct1 = f * p_d1
            nsd = p_sigma_0 * (1.0 + p_k_sdn * act_a)
        # 5. the stick (Joystick.step), HSC target clip(u_c / K_joy)
        pc0 = uc0 / kj0
        pc1 = uc1 / kj1
        pc0 = pm0 if pc0 > pm0 else (-pm0 if pc0 < -pm0 else pc0)
        pc1 = pm1 if pc1 > pm1 else (-pm1 if pc1 < -pm1 else pc1)
        J = J_s + J_a
        inv = dts / J
        Bv = B_a + b_s
        for qq in range(n_sub):
            sub = k * n_sub + qq
            if sub % render_every == 0:
                a0_ = KL_ * (pc0 - x0) - BL * v0s
                a1_ = KL_ * (pc1 - x1) - BL * v1s
                a0_ = tqmax if a0_ > tqmax else (-tqmax if a0_ < -tqmax else a0_)
                a1_ = tqmax if a1_ > tqmax else (-tqmax if a1_ < -tqmax else a1_)
                if n_lat == 0:
                    tq0 = a0_
                    tq1 = a1_
                else:
                    if nfifo == n_lat:  # full: the oldest leaves, the rest move up
                        tq0 = fifo[r, 0, 0]
                        tq1 = fifo[r, 0, 1]
                        for z in range(n_lat - 1):
                            fifo[r, z, 0] = fifo[r, z + 1, 0]
                            fifo[r, z, 1] = fifo[r, z + 1, 1]
                        fifo[r, n_lat - 1, 0] = a0_
                        fifo[r, n_lat - 1, 1] = a1_
                    else:
                        fifo[r, nfifo, 0] = a0_
                        fifo[r, nfifo, 1] = a1_
                        nfifo += 1
            js = kk * n_sub + qq
            n0 = nsd * MOT[0, row, js]
            n1 = nsd * MOT[1, row, js]
            F0 = loha * tq0 + Ka * (oph0 - x0) - Bv * v0s + ct0 + n0
            F1 = loha * tq1 + Ka * (oph1 - x1) - Bv * v1s + ct1 + n1
            v0s = _friction(v0s, F0, tc, inv)
            v1s = _friction(v1s, F1, tc, inv)
            x0 += dts * v0s
            x1 += dts * v1s
            if x0 > pm0:
                x0 = pm0
                v0s = 0.0 if v0s > 0.0 else v0s
            elif x0 < -pm0:
                x0 = -pm0
                v0s = 0.0 if v0s < 0.0 else v0s
            if x1 > pm1:
                x1 = pm1
                v1s = 0.0 if v1s > 0.0 else v1s
            elif x1 < -pm1:
                x1 = -pm1
                v1s = 0.0 if v1s < 0.0 else v1s
        if slot_k >= 0:
            KL[slot_k, kb, L_ph0] = oph0
            KL[slot_k, kb, L_ph1] = oph1
        k += 1
    # store the state
    X[r, X_xa0] = xa0
    X[r, X_xa1] = xa1
    X[r, X_xh0] = xh0
    X[r, X_xh1] = xh1
    X[r, X_beta] = beta
    X[r, X_ph0] = oph0
    X[r, X_ph1] = oph1
    X[r, X_t_trig] = t_trig
    X[r, X_phi0] = x0
    X[r, X_phi1] = x1
    X[r, X_phid0] = v0s
    X[r, X_phid1] = v1s
    X[r, X_tau0] = tq0
    X[r, X_tau1] = tq1
    X[r, X_theta] = theta
    X[r, X_F_g] = F_g
    X[r, X_a] = act_a
    X[r, X_K_a] = Ka
    X[r, X_B_a] = B_a
    X[r, X_J_a] = J_a
    X[r, X_ct0] = ct0
    X[r, X_ct1] = ct1
    X[r, X_nsd] = nsd
    Z[r, Z_hint_f] = hint_f
    Z[r, Z_hint_o] = hint_o
    Z[r, Z_nfifo] = nfifo
    Z[r, Z_ovr] = 1 if ovr else 0
    Z[r, Z_k] = k
    if finished:
        Z[r, Z_done] = 1
        Z[r, Z_final] = k
    return stopped


@_jit_parallel
def advance(
    idx: np.ndarray, k1: int, k0: int, ck: int,
    G: np.ndarray, H: np.ndarray, T: np.ndarray, ends: np.ndarray, speeds: np.ndarray, single: np.ndarray,
    cand: np.ndarray,
    P: np.ndarray, Q: np.ndarray, X: np.ndarray, Z: np.ndarray, ring: np.ndarray, fifo: np.ndarray,
    MOT: np.ndarray, REM: np.ndarray, WD: np.ndarray,
    B: np.ndarray, KL: np.ndarray, fb: np.ndarray, fbo: np.ndarray,
) -> int:
    """Advance the runs ``idx`` from their own step ``Z[r, Z_k]`` to step ``k1`` (exclusive).

    Parameters
    ----------
    idx : ndarray of int64
        Runs to advance (not finished).
    k1 : int
        End of the block (exclusive); at most the noise chunk's end and ``N``.
    k0 : int
        First step of the block (row 0 of ``B`` and ``KL``).
    ck : int
        First step of the noise chunk (row 0 of ``REM`` and ``WD``).
    G, H : ndarray
        Float and int scalars (the ``G_*`` and ``H_*`` columns).
    T : ndarray (segments, 14)
        The path's packed segments.
    ends, speeds : ndarray
        The areas' ends and speeds.
    single : ndarray of int64
        :attr:`GridProject.single` (the one candidate segment of each grid cell, or -1).
    cand : ndarray of uint8 (cells, segments)
        :class:`GridProject`'s candidate segments of each cell (:func:`_rmse_d2`).
    P, Q, X, Z : ndarray
        Per-run float and int parameters and state (``P_*``, ``Q_*``, ``X_*``, ``Z_*`` columns).
    ring : ndarray (runs, 5, D)
        The display the operator sees: ``x_a``, ``x_h``, ``beta`` of the last ``D`` steps.
    fifo : ndarray (runs, n_lat, 2)
        The HSC torques waiting out the render latency.
    MOT, REM, WD : ndarray
        The chunk's noise per operator row: motor ``(2, rows, steps n_sub)``, remnant
        ``(2, rows, steps)``, aim wander ``(rows, steps)``.
    B : ndarray (runs, 16, block)
        The block's logged quantities (see :data:`~hcbf_qp.sim.lockstep_metrics.BLOCK_FIELDS`).
    KL : ndarray (kept, block, 9)
        The rest of the log of the runs whose logs are kept (``Q_keep`` slot).
    fb, fbo : ndarray (runs, 10) and (runs, 3)
        Fallback requests and answers of the closed form (see the module docstring).

    Returns
    -------
    int
        Runs that stopped for the scalar law (``Z[r, Z_fb] == 1``).
    """
    nfb = 0
    for q in _prange(idx.shape[0]):  # runs are independent: one thread per share of them
        nfb += _advance_run(idx[q], k1, k0, ck, G, H, T, ends, speeds, single, cand, P, Q, X, Z, ring,
                            fifo, MOT, REM, WD, B, KL, fb, fbo)
    return nfb

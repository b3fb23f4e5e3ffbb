r"""The compiled metrics of a lockstep block, over the block buffer the kernel's step wrote.

:class:`~hcbf_qp.sim.lockstep_metrics.MetricAccumulator`'s ``add`` without the Welch transform, over
what :func:`hcbf_qp.sim.lockstep_kernel.advance` logged.

Sums per run and area are compensated (Neumaier), so they differ from ``numpy.sum`` over the whole run by
about the latter's rounding; counts, extremes and episodes are exact, from the same per-sample values. The
chatter power's Welch segments are detrended and windowed here and transformed by numpy a block at a time
(their power above the cutoff summed by :func:`welch_power`). Compiled with the kernel's rules
(:func:`hcbf_qp.sim.lockstep_jit._jit`); :func:`accumulate` shares the runs among numba's threads as
:func:`~hcbf_qp.sim.lockstep_kernel.advance` does, each run accumulated alone in its own sample order.
"""

from __future__ import annotations

import math

import numpy as np

from .lockstep_kernel import (
    B_act,
    B_al,
    B_be,
    B_d2,
    B_oy,
    B_s,
    B_ua0,
    B_ua1,
    B_ub0,
    B_ub1,
    B_uc0,
    B_uc1,
    B_xa0,
    B_xa1,
    B_xh0,
    B_xh1,
    _jit,
    _jit_parallel,
    _prange,
)

__all__ = ["accumulate"]


# ---------------------------------------------------------------------------------------------
# the metrics of a block (MetricAccumulator.add without the Welch segments)

_FINITE = (B_xa0, B_xa1, B_ua0, B_ua1, B_xh0, B_xh1, B_be, B_ub0, B_ub1)


@_jit
def _nsum(S: np.ndarray, Cm: np.ndarray, r: int, j: int, x: float) -> None:
    """Neumaier's compensated ``S[r, j] += x`` (the compensation in ``Cm``)."""
    s = S[r, j]
    t = s + x
    if abs(s) >= abs(x):
        Cm[r, j] += (s - t) + x
    else:
        Cm[r, j] += (x - t) + s
    S[r, j] = t


@_jit
def _accumulate_run(
    r: int, k0: int, rows: int, B: np.ndarray, n_final: np.ndarray, t_trig: np.ndarray,
    region: np.ndarray, ends: np.ndarray, sc: np.ndarray,
    I: np.ndarray, F: np.ndarray, S: np.ndarray, Cm: np.ndarray, first: np.ndarray,
    ring0: np.ndarray, ring1: np.ndarray, segs: np.ndarray, win: np.ndarray, segbuf: np.ndarray,
) -> int:
    """Run ``r`` of :func:`accumulate`: -1, or the ``B`` row of its first non-finite logged value.

    Reads and writes run ``r``'s entries only (its rows of ``I``, ``F``, ``S``, ``Cm``, ``first``,
    its rings, its slots ``r * areas + j`` of ``segs`` and ``segbuf``), so runs may be accumulated
    on different threads, each in its own sample order.
    """
    dt = sc[0]
    tx = sc[1]
    rr = sc[2]
    tol = sc[3]
    nA = ends.shape[0]
    na = nA + 1
    RING = ring0.shape[0] // (I.shape[1] * na)
    n = n_final[r] - k0
    if n > rows:
        n = rows
    reg = region[r]
    tt = t_trig[r]
    for kb in range(n):
        for f in _FINITE:
            if not math.isfinite(B[r, f, kb]):
                return f
        k = k0 + kb
        t = k * dt
        s = B[r, B_s, kb]
        area = 0
        while area < nA and ends[area] <= s:
            area += 1
        if area > nA - 1:
            area = nA - 1
        for m in range(nA):
            if s >= ends[m] and first[r, m] < 0:
                first[r, m] = k
        xa0 = B[r, B_xa0, kb]
        xa1 = B[r, B_xa1, kb]
        gap = math.hypot(xa0 - tx, xa1 - B[r, B_oy, kb]) - rr
        started = t >= tt
        contact = (gap < 0.0) and started
        ub0 = B[r, B_ub0, kb]
        ub1 = B[r, B_ub1, kb]
        ub2 = ub0 * ub0 + ub1 * ub1
        ua0 = B[r, B_ua0, kb]
        ua1 = B[r, B_ua1, kb]
        c0 = ua0 - B[r, B_uc0, kb]
        c1 = ua1 - B[r, B_uc1, kb]
        ua2 = c0 * c0 + c1 * c1
        be = B[r, B_be, kb]
        exc = math.hypot(xa0 - B[r, B_xh0, kb], xa1 - B[r, B_xh1, kb]) - be
        outside = (exc > 0.0) and (B[r, B_al, kb] > 0.0) and reg
        outside_any = (exc > 0.0) and (be > 0.0) and reg
        deep = outside and (exc > tol)
        act = B[r, B_act, kb] != 0.0
        d2 = B[r, B_d2, kb]
        for j in range(na):
            inj = j == nA or j == area
            cm = contact and inj
            om = outside and inj
            dm = deep and inj
            # rising edges over the steps (the previous step's mask, whatever its area)
            if cm and I[7, r, j] == 0:
                I[2, r, j] += 1
            I[7, r, j] = 1 if cm else 0
            if om and I[8, r, j] == 0:
                I[4, r, j] += 1
            I[8, r, j] = 1 if om else 0
            if dm and I[9, r, j] == 0:
                I[5, r, j] += 1
            I[9, r, j] = 1 if dm else 0
            if not inj:
                continue
            c = I[0, r, j]  # the series' length before this sample
            I[0, r, j] = c + 1
            _nsum(S[0], Cm[0], r, j, d2)
            if cm:
                I[1, r, j] += 1
            _nsum(S[1], Cm[1], r, j, ub2)
            _nsum(S[2], Cm[2], r, j, ua2)
            if act:
                I[3, r, j] += 1
            if om:
                I[6, r, j] += 1
                if exc > F[0, r, j]:
                    F[0, r, j] = exc
                I[10, r, j] = 1
            if outside_any:
                if exc > F[1, r, j]:
                    F[1, r, j] = exc
                I[11, r, j] = 1
            if started:
                if gap < F[2, r, j]:
                    F[2, r, j] = gap
                I[12, r, j] = 1
            base = (r * na + j) * RING
            if c > 0:
                li = base + (c - 1) % RING
                f0 = ua0 - ring0[li]
                f1 = ua1 - ring1[li]
                _nsum(S[3], Cm[3], r, j, math.sqrt(f0 * f0 + f1 * f1))
            wi = base + c % RING
            ring0[wi] = ua0
            ring1[wi] = ua1
            e = c + 1
            if e >= 256 and (e - 256) % 128 == 0:  # Welch's segment [e - 256, e) is complete
                sl = r * na + j  # at most one per series per block of <= 128 steps
                segs[sl] = e
                m0 = 0.0
                m1 = 0.0
                for z in range(256):
                    pz = base + (e - 256 + z) % RING
                    m0 += ring0[pz]
                    m1 += ring1[pz]
                m0 /= 256.0
                m1 /= 256.0
                for z in range(256):
                    pz = base + (e - 256 + z) % RING
                    segbuf[sl, 0, z] = (ring0[pz] - m0) * win[z]
                    segbuf[sl, 1, z] = (ring1[pz] - m1) * win[z]
    return -1


@_jit_parallel
def accumulate(
    idx: np.ndarray, k0: int, rows: int, B: np.ndarray, n_final: np.ndarray, t_trig: np.ndarray,
    region: np.ndarray, ends: np.ndarray, sc: np.ndarray,
    I: np.ndarray, F: np.ndarray, S: np.ndarray, Cm: np.ndarray, first: np.ndarray,
    ring0: np.ndarray, ring1: np.ndarray, segs: np.ndarray, win: np.ndarray, segbuf: np.ndarray,
    bad: np.ndarray,
) -> int:
    """The metrics of block ``k0 .. k0 + rows - 1`` of runs ``idx``, each run sample after sample.

    :meth:`~hcbf_qp.sim.lockstep_metrics.MetricAccumulator.add`'s quantities (the same per-sample
    values: ``numpy.hypot`` is the C library's ``hypot``, as ``math.hypot`` is here), accumulated
    per run and area (A, B, C, all) in sample order: counts, episodes (a rising edge of the
    per-step mask), extremes exactly; the sums (``S``: squared distance, ``|u_b|^2``,
    ``|u_a - u_c|^2``, total variation) compensated (``Cm``); each area's input series into its
    ring of the last 512 samples (the engine takes the Welch segments from it). The runs are
    shared among numba's threads (``prange``); each run's accumulation is its own, in its own
    order, so the result does not depend on the number of threads.

    Parameters
    ----------
    idx : ndarray of int64
        Runs with samples in the block.
    k0, rows : int
        The block.
    B : ndarray (runs, 16, block)
        The block's logged quantities.
    n_final : ndarray of int64
        Each run's log length (steps at or past it are not samples).
    t_trig : ndarray
        Each run's obstacle start (s).
    region : ndarray of bool
        Runs with a region.
    ends : ndarray
        The areas' ends.
    sc : ndarray
        ``(dt, obstacle track x, obstacle + vehicle radius, exit tolerance)``.
    I, F, S, Cm, first, ring0, ring1 : ndarray
        The accumulator's arrays (:class:`~hcbf_qp.sim.lockstep_metrics.MetricAccumulator`).
    segs : ndarray of int64 (runs x areas,)
        In: zeros; out: at slot ``r * areas + j`` the length of run ``r``'s series ``j`` at the
        end of the Welch segment completed in the block (at most one), 0 where none completed.
    win : ndarray (256,)
        Welch's Hann window.
    segbuf : ndarray (runs x areas, 2, 256)
        Out: at the slots ``segs`` marks, the segment's two axes with their mean removed,
        windowed (the engine takes their FFT).
    bad : ndarray of int64 (runs,)
        Scratch: each run's :func:`_accumulate_run` answer.

    Returns
    -------
    int
        -1, or the ``B`` row of a logged quantity that is not finite (of the first such run of
        ``idx``; the engine raises).
    """
    for q in _prange(idx.shape[0]):
        r = idx[q]
        bad[r] = _accumulate_run(r, k0, rows, B, n_final, t_trig, region, ends, sc, I, F, S, Cm, first,
                                 ring0, ring1, segs, win, segbuf)
    for q in range(idx.shape[0]):
        if bad[idx[q]] >= 0:
            return bad[idx[q]]
    return -1


@_jit
def welch_power(
    slots: np.ndarray, X: np.ndarray, hfw: np.ndarray, na: int, hf: np.ndarray, nseg: np.ndarray
) -> None:
    r"""Each transformed Welch segment's power above the cutoff, added to its run and area.

    For segment ``q`` of (run, area) ``divmod(slots[q], na)``:
    :math:`\mathrm{hf} \mathrel{+}= \sum_a \sum_k w_k |X_{q a k}|^2` over both axes ``a`` (bins
    of zero weight skipped), and one more segment in ``nseg`` (one thread: a few hundred
    microseconds a block, less than a parallel launch costs on a busy machine).

    Parameters
    ----------
    slots : ndarray of int64 (n,)
        Each segment's slot ``run * na + area``.
    X : ndarray of complex128 (n, 2, bins)
        The segments' real FFTs.
    hfw : ndarray (bins,)
        Each bin's weight: the density scale, doubled for a one-sided bin, 0 below the cutoff.
    na : int
        Areas and "all".
    hf, nseg : ndarray (runs, na)
        The accumulator's power sums and segment counts (updated).
    """
    nb = hfw.shape[0]
    for q in range(slots.shape[0]):
        sl = slots[q]
        r = sl // na
        j = sl - r * na
        p0 = 0.0
        p1 = 0.0
        for k in range(nb):
            w = hfw[k]
            if w != 0.0:
                a = X[q, 0, k]
                b = X[q, 1, k]
                p0 += w * (a.real * a.real + a.imag * a.imag)
                p1 += w * (b.real * b.real + b.imag * b.imag)
        hf[r, j] += p0 + p1
        nseg[r, j] += 1

r"""The task metrics of many runs, accumulated block by block: memory O(runs), not O(runs x steps).

:func:`hcbf_qp.sim.metrics.compute_metrics` reads a whole :class:`~hcbf_qp.sim.loop.SimLog`.
:class:`MetricAccumulator` takes the same logged quantities a block of control steps at a time
(arrays ``(steps, runs)``, samples past a run's end masked) and keeps per run and per area
(A, B, C and all) only running sums, counts, extremes, episode carries, the first sample at
each area boundary and, for the chatter power, the last 256 samples of each area's series:

* exact (the same operations on the same values): sample counts, required times, collisions and
  contact time, exits, exit time, the deepest excursions, the smallest clearance, the active
  fraction, and every gap and excursion (``numpy.hypot``, elementwise as the reference);
* equal to about 1e-13 relative, because a sum over a run is formed block by block instead of
  in one ``numpy.sum``/``numpy.mean`` (a different summation order), and the RMSE's squared
  distances (``d2``, given by the engine) come from the F-AC's nearest-point arithmetic where a
  grid proves that point is the global nearest one (``math.atan2`` on arcs, where
  ``Path.project`` uses ``numpy.arctan2``): the RMSE, both efforts,
  the input's total variation and its power above 50 Hz (Welch's periodogram, Hann windows of
  256 samples overlapping by 128, a constant detrend and density scaling as
  :func:`scipy.signal.welch`, averaged over the same segments). A series shorter than 256
  samples is handed, whole, to :func:`~hcbf_qp.sim.metrics.chatter`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .metrics import CHATTER_CUTOFF, EXIT_TOLERANCE, AreaMetrics, RunMetrics, chatter
from .scenario import Scenario

__all__ = ["BLOCK_FIELDS", "MetricAccumulator"]

BLOCK_FIELDS: tuple[str, ...] = (
    "xa0", "xa1", "xh0", "xh1", "ua0", "ua1", "uc0", "uc1", "ub0", "ub1", "al", "be", "act", "s", "oy", "d2",
)
"""The logged quantities a block carries, each ``(steps, runs)`` (``act`` bool; ``d2`` the squared
distance to the global nearest path point, measured to the end of C beyond it)."""

_SEG = 256
_HOP = 128
_RING = 512  # holds every sample a segment completing in a block of <= 128 steps needs
MAX_BLOCK = 128
"""Most steps per :meth:`MetricAccumulator.add` (one Welch segment per series per block)."""


class MetricAccumulator:
    """Running metrics of ``n_runs`` runs of one scenario.

    Parameters
    ----------
    scenario : Scenario
    dt : float
        Control step (s).
    region : ndarray of bool, shape (n_runs,)
        Runs whose controller has a region (circle excursion ``|x_a - x_h| - beta``).
    """

    def __init__(self, scenario: Scenario, dt: float, region: np.ndarray) -> None:
        from scipy.signal import get_window

        self.sc = scenario
        self.dt = float(dt)
        self.region = np.asarray(region, dtype=bool)
        R = self.region.size
        self.R = R
        self.ends = np.array(scenario.area_ends)
        self.nA = len(scenario.areas)
        na = self.nA + 1  # areas and "all"
        def z(dtype: Any = float) -> Any:
            return np.zeros((R, na), dtype=dtype)

        self.cnt = z(np.int64)
        self.d2 = z()
        self.contact_n = z(np.int64)
        self.contact_ep = z(np.int64)
        self.contact_prev = z(bool)
        self.ub2 = z()
        self.ua2 = z()
        self.act_n = z(np.int64)
        self.om_n = z(np.int64)
        self.om_ep = z(np.int64)
        self.om_prev = z(bool)
        self.deep_ep = z(np.int64)
        self.deep_prev = z(bool)
        self.om_max = np.full((R, na), -np.inf)
        self.oa_max = np.full((R, na), -np.inf)
        self.om_any = z(bool)
        self.oa_any = z(bool)
        self.gap_min = np.full((R, na), np.inf)
        self.gap_any = z(bool)
        self.tv = z()
        self._na = na
        self.ring0 = np.zeros(R * na * _RING)  # the last 512 samples of each run's series, axis 0
        self.ring1 = np.zeros(R * na * _RING)
        self.hf = z()
        self.nseg = z(np.int64)
        self.first = np.full((R, len(self.ends)), -1, dtype=np.int64)
        win = get_window("hann", _SEG)
        self._win = win[None, :]
        fs = 1.0 / self.dt
        self._scale = 1.0 / (fs * float((win * win).sum()))
        freqs = np.fft.rfftfreq(_SEG, self.dt)
        self._hf_bins = freqs > CHATTER_CUTOFF
        self._df = float(freqs[1] - freqs[0])
        ob = scenario.obstacle
        self._ob = (float(ob.track_x), float(ob.radius + scenario.vehicle_radius))
        self._fin = float(scenario.finish_s)
        self._end_pt = scenario.path.point(self._fin)

    def add(
        self, k0: int, rows: int, B: dict[str, np.ndarray], n_final: np.ndarray, t_trig: np.ndarray
    ) -> None:
        """Take steps ``k0 .. k0 + rows - 1`` of every run.

        Parameters
        ----------
        k0 : int
            First step of the block.
        rows : int
            Steps in the block (the leading rows of each array).
        B : dict of str to ndarray
            :data:`BLOCK_FIELDS`, each ``(>= rows, n_runs)``.
        n_final : ndarray of int, shape (n_runs,)
            Each run's log length so far (steps at or beyond it are not samples of the run).
        t_trig : ndarray, shape (n_runs,)
            Each run's obstacle start (s), ``inf`` before.
        """
        if rows > MAX_BLOCK:
            raise ValueError(f"blocks of at most {MAX_BLOCK} steps")
        B = {k: v[:rows] for k, v in B.items()}
        kg = k0 + np.arange(rows)
        V = kg[:, None] < n_final[None, :]
        if not V.any():
            return
        dt = self.dt
        t = (kg * dt)[:, None]
        s = B["s"]
        area = np.minimum(np.searchsorted(self.ends, s.ravel(), side="right"), self.nA - 1).reshape(s.shape)
        for m, mark in enumerate(self.ends.tolist()):
            hit = V & (s >= mark)
            anyh = hit.any(axis=0)
            new = anyh & (self.first[:, m] < 0)
            if new.any():
                self.first[new, m] = k0 + np.argmax(hit[:, new], axis=0)
        xa0, xa1 = B["xa0"], B["xa1"]
        D2 = B["d2"]
        tx, rr = self._ob
        gap = np.hypot(xa0 - tx, xa1 - B["oy"]) - rr
        started = t >= t_trig[None, :]
        contact = (gap < 0.0) & started
        ub2 = B["ub0"] ** 2 + B["ub1"] ** 2
        c0 = B["ua0"] - B["uc0"]
        c1 = B["ua1"] - B["uc1"]
        ua2 = c0**2 + c1**2
        exc = np.hypot(xa0 - B["xh0"], xa1 - B["xh1"]) - B["be"]
        reg = self.region[None, :]
        outside = (exc > 0.0) & (B["al"] > 0.0) & reg
        outside_any = (exc > 0.0) & (B["be"] > 0.0) & reg
        deep_x = outside & (exc > EXIT_TOLERANCE)
        act = B["act"]
        last_row = rows - 1
        for j in range(self.nA + 1):
            M = V & (area == j) if j < self.nA else V
            self.cnt[:, j] += M.sum(axis=0)
            self.d2[:, j] += np.where(M, D2, 0.0).sum(axis=0)
            cm = contact & M
            self.contact_n[:, j] += cm.sum(axis=0)
            self.contact_ep[:, j] += _rising(cm, self.contact_prev[:, j])
            self.contact_prev[:, j] = cm[last_row]
            self.ub2[:, j] += np.where(M, ub2, 0.0).sum(axis=0)
            self.ua2[:, j] += np.where(M, ua2, 0.0).sum(axis=0)
            self.act_n[:, j] += (act & M).sum(axis=0)
            om = outside & M
            self.om_n[:, j] += om.sum(axis=0)
            self.om_ep[:, j] += _rising(om, self.om_prev[:, j])
            self.om_prev[:, j] = om[last_row]
            dm = deep_x & M
            self.deep_ep[:, j] += _rising(dm, self.deep_prev[:, j])
            self.deep_prev[:, j] = dm[last_row]
            self.om_max[:, j] = np.maximum(self.om_max[:, j], np.where(om, exc, -np.inf).max(axis=0))
            self.om_any[:, j] |= om.any(axis=0)
            oa = outside_any & M
            self.oa_max[:, j] = np.maximum(self.oa_max[:, j], np.where(oa, exc, -np.inf).max(axis=0))
            self.oa_any[:, j] |= oa.any(axis=0)
            sm = started & M
            self.gap_min[:, j] = np.minimum(self.gap_min[:, j], np.where(sm, gap, np.inf).min(axis=0))
            self.gap_any[:, j] |= sm.any(axis=0)
            self._series(j, M, B["ua0"], B["ua1"])

    def _series(self, j: int, M: np.ndarray, u0: np.ndarray, u1: np.ndarray) -> None:
        """Total variation and Welch segments of the series of area ``j`` (masked samples in order)."""
        MT = M.T
        rid, _ = np.nonzero(MT)
        if rid.size == 0:
            return
        R = self.R
        v0 = u0.T[MT]
        v1 = u1.T[MT]
        m = np.bincount(rid, minlength=R)
        gstart = np.cumsum(m) - m
        c0 = self.cnt[:, j] - m  # the series' length before the block (cnt includes it)
        base = (np.arange(R) * self._na + j) * _RING  # each run's ring of this series, flat
        r0, r1 = self.ring0, self.ring1
        # total variation: consecutive samples of a run, and the first one after the ring's last
        d0 = np.diff(v0)
        d1 = np.diff(v1)
        step = np.sqrt(d0**2 + d1**2)
        same = rid[1:] == rid[:-1]
        tv = np.bincount(rid[1:][same], weights=step[same], minlength=R)
        hr = np.flatnonzero((m > 0) & (c0 > 0))
        if hr.size:
            li = base[hr] + (c0[hr] - 1) % _RING
            f0 = v0[gstart[hr]] - r0[li]
            f1 = v1[gstart[hr]] - r1[li]
            tv[hr] += np.sqrt(f0**2 + f1**2)
        self.tv[:, j] += tv
        wi = base[rid] + (c0[rid] + np.arange(rid.size) - gstart[rid]) % _RING
        r0[wi] = v0
        r1[wi] = v1
        self._welch(j, c0, c0 + m)

    def _welch(self, j: int, c0: np.ndarray, tot: np.ndarray) -> None:
        """Welch's segment ``[128 q, 128 q + 256)`` of each run's series ``j`` completed in this block.

        ``c0`` and ``tot`` are the series' lengths before and after the block (at most one
        segment completes per block of at most 128 samples).
        """
        base = (np.arange(self.R) * self._na + j) * _RING
        r0, r1 = self.ring0, self.ring1
        q = (tot - _SEG) // _HOP
        e = _HOP * q + _SEG
        done = np.flatnonzero((tot >= _SEG) & (e > c0))
        if done.size:
            pos = base[done, None] + (e[done, None] - _SEG + np.arange(_SEG)) % _RING
            hf = np.zeros(done.size)
            for rr in (r0, r1):
                W = rr[pos]  # (segments, 256)
                W = W - W.mean(axis=1, keepdims=True)
                X = np.fft.rfft(W * self._win, axis=1)
                P = (X.real**2 + X.imag**2) * self._scale
                P[:, 1:-1] *= 2.0
                hf += P[:, self._hf_bins].sum(axis=1)
            self.hf[done, j] += hf
            self.nseg[done, j] += 1

    def add_compiled(
        self, fn: Any, idx: np.ndarray, k0: int, rows: int, B3: np.ndarray, n_final: np.ndarray,
        t_trig: np.ndarray, launch: Any = None, power: Any = None,
    ) -> int:
        """:meth:`add` by the compiled :func:`~hcbf_qp.sim.lockstep_kernel_metrics.accumulate` (``fn``).

        Parameters
        ----------
        fn : callable
            :func:`hcbf_qp.sim.lockstep_kernel_metrics.accumulate`.
        idx : ndarray of int64
            Runs with samples in the block.
        k0, rows : int
            The block (at most :data:`MAX_BLOCK` steps).
        B3 : ndarray (runs, 16, block)
            :data:`BLOCK_FIELDS` stacked (``act`` as 0/1).
        n_final : ndarray of int64
            Each run's log length.
        t_trig : ndarray
            Each run's obstacle start (s), ``inf`` before.
        launch : callable, optional
            Calls ``fn`` (``launch(fn, *args)``): :func:`hcbf_qp.sim.lockstep_threads.launch`,
            which guards numba's threading layer; default a plain call.
        power : callable, optional
            :func:`hcbf_qp.sim.lockstep_kernel_metrics.welch_power` (the transformed segments' power
            above the cutoff, compiled); default numpy's.

        Notes
        -----
        Call :meth:`finish_compiled` after the last block, before :meth:`result`. The sums over a
        run are compensated (Neumaier) sums in sample order. Returns -1, or the row of ``B3``
        holding a non-finite logged value (nothing is accumulated after it). The Welch segments
        completed in the block are transformed in the order of their (run, area) slot, whatever
        the number of threads ``fn`` ran on.
        """
        if rows > MAX_BLOCK:
            raise ValueError(f"blocks of at most {MAX_BLOCK} steps")
        R, na = self.R, self._na
        if not hasattr(self, "_I"):
            self._I = np.zeros((13, R, na), np.int64)
            self._F = np.empty((3, R, na))
            self._F[0:2] = -np.inf
            self._F[2] = np.inf
            self._S = np.zeros((4, R, na))
            self._C = np.zeros((4, R, na))
            tx, rr = self._ob
            self._sc = np.array([self.dt, tx, rr, EXIT_TOLERANCE])
            self._segs = np.zeros(R * na, np.int64)
            self._segbuf = np.zeros((R * na, 2, _SEG))
            self._bad = np.full(R, -1, np.int64)
            self._ends_f = self.ends.astype(float)
            self._win1 = np.ascontiguousarray(self._win[0])
            w = np.where(self._hf_bins, 2.0, 0.0)
            w[-1] = 1.0 if self._hf_bins[-1] else 0.0  # Nyquist: one-sided once
            self._hfw = w * self._scale
        args = (idx, k0, rows, B3, n_final, t_trig, self.region, self._ends_f, self._sc,
                self._I, self._F, self._S, self._C, self.first, self.ring0, self.ring1, self._segs,
                self._win1, self._segbuf, self._bad)
        bad = fn(*args) if launch is None else launch(fn, *args)
        sl = np.flatnonzero(self._segs)
        if sl.size:
            self._segs[sl] = 0
            for b in range(0, sl.size, 512):  # Welch: the power above the cutoff, in batches (cache)
                s = sl[b:b + 512]
                X = np.fft.rfft(self._segbuf[s], axis=-1)
                if power is not None:
                    power(s, X, self._hfw, na, self.hf, self.nseg)
                    continue
                P = X.real**2 + X.imag**2
                hf = (P[:, 0] @ self._hfw) + (P[:, 1] @ self._hfw)
                r, j = np.divmod(s, na)
                self.hf[r, j] += hf
                self.nseg[r, j] += 1
        return int(bad)

    def finish_compiled(self) -> None:
        """Move the compiled accumulation's counts, extremes and sums where :meth:`result` reads them."""
        if not hasattr(self, "_I"):
            return
        I, F, S, C = self._I, self._F, self._S, self._C
        (self.cnt, self.contact_n, self.contact_ep, self.act_n, self.om_ep, self.deep_ep, self.om_n) = (
            I[0], I[1], I[2], I[3], I[4], I[5], I[6])
        self.om_any, self.oa_any, self.gap_any = I[10] != 0, I[11] != 0, I[12] != 0
        self.om_max, self.oa_max, self.gap_min = F[0], F[1], F[2]
        self.d2, self.ub2, self.ua2, self.tv = S[0] + C[0], S[1] + C[1], S[2] + C[2], S[3] + C[3]

    def _ring(self, r: int, j: int, k: int) -> np.ndarray:
        """The first ``k`` (<= 512) samples of run ``r``'s series ``j``, shape (k, 2)."""
        b = (r * self._na + j) * _RING
        return np.column_stack((self.ring0[b:b + k], self.ring1[b:b + k]))

    def result(self, r: int, controller: str, finished: bool, n: int) -> RunMetrics:
        """The :class:`~hcbf_qp.sim.metrics.RunMetrics` of run ``r``.

        Parameters
        ----------
        r : int
            Run index.
        controller : str
            The controller's name.
        finished : bool
            The run reached the end of Area C.
        n : int
            The run's log length (steps).
        """
        dt = self.dt

        def first_time(m: int) -> float:
            k = int(self.first[r, m])
            return float(k * dt) if k >= 0 else float((n - 1) * dt)

        ft = [first_time(m) for m in range(len(self.ends))]
        reg = bool(self.region[r])
        names = [a.name for a in self.sc.areas]
        areas: dict[str, AreaMetrics] = {}
        for j in range(self.nA + 1):
            k = int(self.cnt[r, j])
            if j < self.nA:
                t0, t1 = (ft[j - 1] if j else 0.0), ft[j]
            else:
                t0, t1 = 0.0, ft[-1]
            if k >= _SEG:
                tv = float(self.tv[r, j]) / (k * dt)
                hf = float(self.hf[r, j] / self.nseg[r, j] * self._df)
            elif k:
                tv, hf = chatter(self._ring(r, j, k), dt)
            else:
                tv, hf = 0.0, 0.0
            if reg:
                exits: int | None = int(self.om_ep[r, j])
                exit_time: float | None = float(int(self.om_n[r, j]) * dt)
                mx: float | None = float(self.om_max[r, j]) if self.om_any[r, j] else 0.0
                mxa: float | None = float(self.oa_max[r, j]) if self.oa_any[r, j] else 0.0
                deep: int | None = int(self.deep_ep[r, j])
            else:
                exits = exit_time = mx = mxa = deep = None
            areas[names[j] if j < self.nA else "all"] = AreaMetrics(
                rmse=float(math.sqrt(float(self.d2[r, j]) / k)) if k else 0.0,
                time=float(t1 - t0),
                samples=k,
                collisions=int(self.contact_ep[r, j]),
                contact_time=float(int(self.contact_n[r, j]) * dt),
                effort=float(self.ub2[r, j] * dt),
                exits=exits,
                exit_time=exit_time,
                max_excursion=mx,
                max_excursion_any=mxa,
                active_fraction=float(int(self.act_n[r, j]) / k) if k else 0.0,
                min_clearance=float(self.gap_min[r, j]) if self.gap_any[r, j] else None,
                exits_deep=deep,
                chatter_tv=tv,
                chatter_hf=hf,
                effort_applied=float(self.ua2[r, j] * dt),
            )
        return RunMetrics(controller=controller, finished=bool(finished), areas=areas)


def _rising(X: np.ndarray, prev: np.ndarray) -> Any:
    """Rising edges per column of ``X`` (steps, runs), the row before the first being ``prev``."""
    before = np.vstack((prev[None, :], X[:-1]))
    return (X & ~before).sum(axis=0)

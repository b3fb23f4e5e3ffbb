r"""A run's random inputs, generated chunk by chunk in the per-operator run's draw order.

The per-operator run (:func:`hcbf_qp.sim.loop.simulate`) draws, from
``numpy.random.default_rng(seed)``, the whole length of every sequence before it starts: the
stick's motor noise for axis 0, then axis 1 (:func:`~hcbf_qp.sim.noise.band_noise`, ``N n_sub +
warm`` normals each), then the operator's remnant for axis 0, axis 1 and the aim wander
(:func:`~hcbf_qp.sim.noise.first_order_noise`, ``N`` normals each). A cohort of a thousand
operators would hold gigabytes that way, most of it past the step where the run ends.

:class:`NoiseStream` gives the same values a chunk of control steps at a time: one generator per
sequence, started where the per-operator run's generator stands when that sequence begins, and
the filters carried across chunks with their state (``scipy.signal.sosfilt`` / ``lfilter`` with
``zi``). Chunked normals, chunked filtering and the normalisation are bit-equal to the one-shot
calls (tested).

Where a sequence begins depends on how many 64-bit words numpy's normal sampler consumed for the
earlier ones (a variable number: about 1.2 % of normals take more than one). On numpy alone the
earlier sequences are drawn and dropped (about 450,000 normals per operator, 5 ms here). The
kernel engine's :class:`NoiseBank` places its streams with
:func:`~hcbf_qp.sim.lockstep_kernel_noise.skip_normals` instead, numpy's sampler compiled to count
the words without making the normals (about three times sooner, the same generator state), and
draws every later normal with :func:`~hcbf_qp.sim.lockstep_kernel_noise.normals` (bit for bit
``standard_normal``); both checked against numpy once per process, falling back to numpy's own
sampler if they ever differ (tests/test_sim_lockstep_noise.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .operator_params import OperatorParams

__all__ = ["NoiseBank", "NoiseStream"]

_NORM_CACHE: dict[tuple[float, float, float], tuple[np.ndarray, float]] = {}


def _band(lo: float, hi: float, dt: float) -> tuple[np.ndarray, float]:
    """Second-order sections and unit-variance divisor of :func:`band_noise` (same code)."""
    key = (lo, hi, dt)
    if key not in _NORM_CACHE:
        from scipy import signal

        sos = signal.butter(2, [lo, hi], btype="bandpass", fs=1.0 / dt, output="sos")
        imp = np.zeros(math.ceil(20.0 / (lo * dt)))
        imp[0] = 1.0
        h = signal.sosfilt(sos, imp)
        _NORM_CACHE[key] = (sos, math.sqrt(float(np.dot(h, h))))
    return _NORM_CACHE[key]


_SCRATCH: list[np.ndarray] = [np.empty(0)]


def _scratch(n: int) -> np.ndarray:
    """A reused buffer of ``n`` floats for the draws that are dropped (no allocation per stream)."""
    if _SCRATCH[0].size < n:
        _SCRATCH[0] = np.empty(n)
    return _SCRATCH[0][:n]


def _drop(rng: np.random.Generator, n: int) -> None:
    """Move ``rng`` past ``n`` normals by drawing them (into a reused buffer)."""
    rng.standard_normal(out=_scratch(n))


def _clone(rng: np.random.Generator) -> np.random.Generator:
    bg = type(rng.bit_generator)()
    bg.state = rng.bit_generator.state
    return np.random.Generator(bg)


class NoiseStream:
    """The random inputs of one operator's runs, a chunk at a time.

    Parameters
    ----------
    params : OperatorParams
        The operator (remnant, wander and motor-noise parameters).
    seed : int or numpy.random.SeedSequence
        The run's seed, as given to :func:`~hcbf_qp.sim.loop.simulate`.
    n_steps : int
        The run's log length ``N`` (the per-operator run draws for all of it).
    dt, dt_stick : float
        Control and stick steps (s).

    Notes
    -----
    :meth:`next` returns, for the next ``m`` control steps, the unit motor noise of both axes
    (``m n_sub`` values each, one per stick sub-step), the remnant of both axes (rad) and the
    aim wander (m).
    """

    def __init__(self, params: OperatorParams, seed: Any, n_steps: int, dt: float, dt_stick: float) -> None:
        from scipy import signal

        self._signal = signal
        self._rng = np.random.default_rng(seed)
        self._n_steps = n_steps
        self.n_sub = round(dt / dt_stick)
        lo, hi = params.noise_band
        self._sos, self._norm = _band(float(lo), float(hi), dt_stick)
        self._warm = math.ceil(2.0 / (lo * dt_stick))
        self._zb = [np.zeros((self._sos.shape[0], 2)), np.zeros((self._sos.shape[0], 2))]
        sd = math.radians(params.remnant_deg)
        self._fo: list[tuple[float, float, float] | None] = []
        for s, fc in ((sd, params.remnant_cutoff), (sd, params.remnant_cutoff),
                      (params.aim_wander_sd, params.aim_wander_cutoff)):
            if s > 0.0:
                a = math.exp(-2.0 * math.pi * fc * dt)
                self._fo.append((a, s * math.sqrt(1.0 - a * a), s))
            else:
                self._fo.append(None)
        self._g: list[np.random.Generator | None] = []  # placed by _position, on first use
        self._zig: Any = None
        self._zf = [np.zeros(1), np.zeros(1), np.zeros(1)]
        self._first = True

    def _position(self, compiled: Any = None) -> None:
        """One generator per sequence, where the per-operator run's generator stands when it begins.

        The earlier sequences are skipped: drawn and dropped, or with ``compiled``
        (:mod:`~hcbf_qp.sim.lockstep_kernel_noise`, when its sampler passes its check) only
        counted (:func:`~hcbf_qp.sim.lockstep_kernel_noise.skip_normals`, the same state about three
        times sooner); the later draws of this stream then use its sampler too.

        Parameters
        ----------
        compiled : module, optional
            :mod:`hcbf_qp.sim.lockstep_kernel_noise`.
        """
        if self._g:
            return
        rng = self._rng
        fast = compiled is not None and compiled.ziggurat_checked(rng)
        skip = compiled.skip_normals if fast else _drop
        self._zig = compiled if fast else None
        nb = self._n_steps * self.n_sub
        for _ in range(2):
            self._g.append(_clone(rng))
            skip(rng, nb + self._warm)
        for k, fo in enumerate(self._fo):
            if fo is not None:
                self._g.append(_clone(rng))
                if k < 2:  # the wander is the last sequence: nothing after it to find
                    skip(rng, self._n_steps)
            else:
                self._g.append(None)

    def _fill(self, g: np.random.Generator, out: np.ndarray) -> None:
        """``g.standard_normal(out=out)`` (by the compiled sampler where :meth:`_position` chose it)."""
        if self._zig is not None:
            self._zig.normals(g, out)
        else:
            g.standard_normal(out=out)

    def next(self, m: int) -> tuple[np.ndarray, ...]:
        """The next ``m`` control steps: ``(motor0, motor1, remnant0, remnant1, wander)``.

        Parameters
        ----------
        m : int
            Control steps.
        """
        self._position()
        sig = self._signal
        out: list[np.ndarray] = []
        nb = m * self.n_sub
        for ax in range(2):
            g = self._g[ax]
            assert g is not None
            w = np.empty(nb + self._warm if self._first else nb)
            self._fill(g, w)
            y, self._zb[ax] = sig.sosfilt(self._sos, w, zi=self._zb[ax])
            if self._first:
                y = y[self._warm:]
            out.append(y / self._norm)
        for k in range(3):
            g = self._g[2 + k]
            fo = self._fo[k]
            if g is None or fo is None:
                out.append(np.zeros(m))
                continue
            a, b, sd = fo
            w = np.empty(m)
            self._fill(g, w)
            x = w * b
            if self._first:
                x[0] = sd * w[0]
            y, self._zf[k] = sig.lfilter([1.0], [1.0, -a], x, zi=self._zf[k])
            out.append(y)
        self._first = False
        return tuple(out)


class NoiseBank:
    """Many operators' :class:`NoiseStream` s, a chunk at a time, filtered together.

    With ``compiled`` the streams are placed (and later drawn) by its compiled sampler, where it
    passes its check (:func:`~hcbf_qp.sim.lockstep_kernel_noise.ziggurat_checked`).

    After each stream's first chunk (its filters' warm-up, drawn one by one), the streams whose
    filters have the same coefficients (the same motor-noise band, the same remnant and wander
    corners: a sampled cohort's operators all do) are filtered in one ``sosfilt`` / ``lfilter``
    call over a ``(streams, steps)`` array, with their states stacked: the same C loop per row,
    so bit for bit each stream's own :meth:`NoiseStream.next` (tested).

    Parameters
    ----------
    streams : sequence of NoiseStream
        One per operator row.
    compiled : module, optional
        :mod:`hcbf_qp.sim.lockstep_kernel_noise`: its compiled copies of the two filter loops
        (``sosfilt_rows``, ``first_order_rows``) filter the rows in place, without numpy's
        temporaries (bit for bit the same, tested); default scipy's filters.
    """

    def __init__(self, streams: list[NoiseStream], compiled: Any = None) -> None:
        self.streams = list(streams)
        self.compiled = compiled
        for x in self.streams:
            x._position(compiled)

    def next(
        self, m: int, rows: list[int] | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``m`` steps: motor ``(2, rows, m n_sub)``, remnant ``(2, rows, m)``, wander ``(rows, m)``.

        Parameters
        ----------
        m : int
            Control steps.
        rows : list of int, optional
            Only these streams advance (the others' rows are left zero, and they fall behind for
            good: the operators whose runs have all ended); default all.
        """
        st = self.streams
        n = len(st)
        ns = st[0].n_sub if st else 1
        MOT = np.zeros((2, n, m * ns))
        REM = np.zeros((2, n, m))
        WD = np.zeros((n, m))
        later: list[int] = []
        for o in range(n) if rows is None else rows:
            x = st[o]
            if x._first or x.n_sub != ns:
                p = x.next(m)
                MOT[0, o], MOT[1, o], REM[0, o], REM[1, o], WD[o] = p
            else:
                later.append(o)
        if not later:
            return MOT, REM, WD
        sig = st[later[0]]._signal
        nb = m * ns
        groups: dict[int, list[int]] = {}
        for o in later:
            groups.setdefault(id(st[o]._sos), []).append(o)
        cf = self.compiled
        for rows in groups.values():
            sos = st[rows[0]]._sos
            norm = st[rows[0]]._norm
            if cf is not None:
                ri = np.asarray(rows, dtype=np.int64)
                for ax in range(2):
                    for o in rows:
                        g = st[o]._g[ax]
                        assert g is not None
                        st[o]._fill(g, MOT[ax, o])
                    zi = np.stack([st[o]._zb[ax] for o in rows])
                    cf.sosfilt_rows(sos, MOT[ax], ri, zi, norm)
                    for q, o in enumerate(rows):
                        st[o]._zb[ax] = zi[q]
                continue
            for ax in range(2):
                W = np.empty((len(rows), nb))
                zi = np.empty((sos.shape[0], len(rows), 2))
                for q, o in enumerate(rows):
                    g = st[o]._g[ax]
                    assert g is not None
                    st[o]._fill(g, W[q])
                    zi[:, q] = st[o]._zb[ax]
                y, zo = sig.sosfilt(sos, W, axis=-1, zi=zi)
                _put(MOT[ax], rows, n, y / norm)
                for q, o in enumerate(rows):
                    st[o]._zb[ax] = zo[:, q].copy()
        for k in range(3):
            fgroups: dict[float, list[int]] = {}
            for o in later:
                fo = st[o]._fo[k]
                if st[o]._g[2 + k] is None or fo is None:
                    continue  # zeros
                fgroups.setdefault(fo[0], []).append(o)
            for a, rows in fgroups.items():
                if cf is not None:
                    out = REM[k] if k < 2 else WD
                    for o in rows:
                        g = st[o]._g[2 + k]
                        assert g is not None
                        st[o]._fill(g, out[o])
                    ri = np.asarray(rows, dtype=np.int64)
                    bb = np.array([st[o]._fo[k][1] for o in rows])  # type: ignore[index]
                    zz = np.array([float(st[o]._zf[k][0]) for o in rows])
                    cf.first_order_rows(out, ri, np.full(len(rows), a), bb, zz)
                    for q, o in enumerate(rows):
                        st[o]._zf[k] = np.array([zz[q]])
                    continue
                X = np.empty((len(rows), m))
                zi = np.empty((len(rows), 1))
                for q, o in enumerate(rows):
                    g = st[o]._g[2 + k]
                    fo = st[o]._fo[k]
                    assert g is not None and fo is not None
                    st[o]._fill(g, X[q])
                    X[q] *= fo[1]
                    zi[q] = st[o]._zf[k]
                y, zo = sig.lfilter([1.0], [1.0, -a], X, axis=-1, zi=zi)
                _put(REM[k] if k < 2 else WD, rows, n, y)
                for q, o in enumerate(rows):
                    st[o]._zf[k] = zo[q].copy()
        return MOT, REM, WD


def _put(out: np.ndarray, rows: list[int], n: int, y: np.ndarray) -> None:
    """``out[rows] = y`` (a slice when the rows are all of them, in order: no fancy indexing)."""
    if len(rows) == n and rows == list(range(n)):
        out[:] = y
    else:
        out[np.asarray(rows, dtype=np.intp)] = y

r"""The noise of the kernel engine, compiled: numpy's normal sampler and scipy.signal's filter loops.

:class:`~hcbf_qp.sim.lockstep_noise.NoiseBank` draws and filters every operator's noise with them,
bit for bit each stream's own numpy and scipy calls. Compiled with the kernel's rules
(:func:`hcbf_qp.sim.lockstep_jit._jit`).

* :func:`ziggurat_fill` is numpy's ``Generator.standard_normal`` (the 256-layer ziggurat of
  ``random_standard_normal`` in numpy's ``distributions.c``, its tables ``ki``, ``wi``, ``fi``)
  applied to the generator's raw 64-bit words (``bit_generator.random_raw``): the same words
  consumed in the same order, the same IEEE operations, so the same normals and the same number
  of words used. numpy's own sampler costs about 10 ns a normal here, the raw words 2 ns and this
  loop 4-6 ns; :func:`ziggurat_skip` is the same loop that only counts the words (the sequences
  the lockstep set-up skips to find where the next one starts).
* :func:`sosfilt_rows` and :func:`first_order_rows` are the loops of scipy's ``_sosfilt`` and
  ``_linear_filter`` over many operators' rows at once.

:func:`ziggurat_checked` compares :func:`ziggurat_fill` and :func:`ziggurat_skip` with numpy's
sampler once per process (values and generator state) and answers ``False`` if they ever differ
(another numpy's sampler, numba's copy of the tables missing): the caller then draws with numpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .lockstep_jit import HAVE_NUMBA, _jit

__all__ = [
    "ZIGGURAT",
    "first_order_rows",
    "normals",
    "skip_normals",
    "sosfilt_rows",
    "ziggurat_checked",
    "ziggurat_fill",
    "ziggurat_skip",
]

_U53 = 1.0 / 9007199254740992.0
"""numpy's ``next_double``: ``(word >> 11) * 2**-53``."""

_MOD = 1 << 128
"""PCG64's period: ``advance(_MOD - k)`` steps its state back ``k`` words."""


def _tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None:
    """The ziggurat tables of numpy (numba's verbatim copy of ``ziggurat_constants.h``), or ``None``."""
    if not HAVE_NUMBA:
        return None
    try:
        from numba.np.random import _constants as c
    except ImportError:  # pragma: no cover - another numba layout
        return None
    return (
        np.ascontiguousarray(c.ki_double, dtype=np.uint64),
        np.ascontiguousarray(c.wi_double, dtype=np.float64),
        np.ascontiguousarray(c.fi_double, dtype=np.float64),
        float(c.ziggurat_nor_r),
        float(c.ziggurat_nor_inv_r),
    )


ZIGGURAT = _tables()
"""``(ki, wi, fi, r, 1/r)`` of numpy's normal ziggurat, or ``None`` (numba or its tables missing)."""


@_jit
def _tail(raw: np.ndarray, i: int, inv_r: float) -> tuple[float, int]:
    """The tail of numpy's base layer: pairs of words from ``raw[i]`` until ``y + y > x^2``.

    Returns ``(x, next word)``, the excess over ``r`` and where the next normal starts, or
    ``(0, -1)`` when ``raw`` runs out first (the normal is drawn again from more words).
    """
    M = raw.shape[0]
    while True:
        if i + 2 > M:
            return 0.0, -1
        xx = -inv_r * math.log1p(-((raw[i] >> np.uint64(11)) * _U53))
        yy = -math.log1p(-((raw[i + 1] >> np.uint64(11)) * _U53))
        i += 2
        if yy + yy > xx * xx:
            return xx, i


@_jit
def ziggurat_fill(
    raw: np.ndarray, out: np.ndarray, k0: int, ki: np.ndarray, wi: np.ndarray, fi: np.ndarray,
    r_tail: float, inv_r: float,
) -> tuple[int, int]:
    r"""``out[k0:]`` filled with the normals numpy draws from the 64-bit words ``raw``, as far as they go.

    numpy's ``random_standard_normal``: a word ``w`` gives the layer ``i = w & 255``, a sign bit
    and a 52-bit ``a``; :math:`x = \pm a\,w_i` is accepted when ``a < k_i`` (about 99 % of
    words); otherwise a wedge (one more word ``u``: accepted when
    :math:`(f_{i-1} - f_i) u + f_i < e^{-x^2/2}`, else a new word) or, in the base layer, the
    tail (pairs of words until accepted, Marsaglia's method). Every operation as in numpy's C,
    in its order (no fused multiply-add: numba does not contract without ``fastmath``).

    Parameters
    ----------
    raw : ndarray of uint64
        The generator's next words (``bit_generator.random_raw``).
    out : ndarray of float64
        Filled from ``k0`` on.
    k0 : int
        The first element to fill.
    ki, wi, fi : ndarray
        numpy's tables (:data:`ZIGGURAT`).
    r_tail, inv_r : float
        The base layer's edge ``r`` and ``1 / r``.

    Returns
    -------
    (int, int)
        The words the filled normals consumed, and the end of the filled part (``len(out)`` when
        ``raw`` was enough; else the normal that did not fit starts at that word, not consumed).
    """
    M = raw.shape[0]
    i = 0
    for k in range(k0, out.shape[0]):
        i0 = i
        while True:
            if i >= M:
                return i0, k
            r = raw[i]
            i += 1
            idx = np.intp(r & np.uint64(0xFF))
            r = r >> np.uint64(8)
            neg = (r & np.uint64(1)) != np.uint64(0)
            rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
            x = rabs * wi[idx]
            if neg:
                x = -x
            if rabs < ki[idx]:
                out[k] = x
                break
            if idx == 0:
                xx, i = _tail(raw, i, inv_r)
                if i < 0:
                    return i0, k
                if ((rabs >> np.uint64(8)) & np.uint64(1)) != np.uint64(0):
                    out[k] = -(r_tail + xx)
                else:
                    out[k] = r_tail + xx
                break
            if i >= M:
                return i0, k
            u = (raw[i] >> np.uint64(11)) * _U53
            i += 1
            if (fi[idx - 1] - fi[idx]) * u + fi[idx] < math.exp(-0.5 * x * x):
                out[k] = x
                break
    return i, out.shape[0]


@_jit
def ziggurat_skip(
    raw: np.ndarray, n: int, ki: np.ndarray, wi: np.ndarray, fi: np.ndarray, r_tail: float, inv_r: float
) -> tuple[int, int]:
    """:func:`ziggurat_fill` of ``n`` normals that only counts (nothing kept): the words and normals.

    Parameters
    ----------
    raw : ndarray of uint64
        The generator's next words.
    n : int
        Normals wanted.
    ki, wi, fi : ndarray
        numpy's tables (:data:`ZIGGURAT`).
    r_tail, inv_r : float
        The base layer's edge ``r`` and ``1 / r`` (``r`` unused: the tail's value is not needed).

    Returns
    -------
    (int, int)
        The words the counted normals consumed, and how many normals (``n``, or fewer where
        ``raw`` ran out: the next one starts at that word).
    """
    M = raw.shape[0]
    i = 0
    k = 0
    while k < n:
        i0 = i
        if i >= M:
            return i0, k
        r = raw[i]
        i += 1
        idx = np.intp(r & np.uint64(0xFF))
        rabs = (r >> np.uint64(9)) & np.uint64(0x000FFFFFFFFFFFFF)
        if rabs < ki[idx]:
            k += 1
            continue
        if idx == 0:
            _, i = _tail(raw, i, inv_r)
            if i < 0:
                return i0, k
            k += 1
            continue
        if i >= M:
            return i0, k
        x = rabs * wi[idx]
        u = (raw[i] >> np.uint64(11)) * _U53
        i += 1
        if (fi[idx - 1] - fi[idx]) * u + fi[idx] < math.exp(-0.5 * x * x):
            k += 1
    return i, k


PIECE = 8192
"""Words drawn at a time (64 kB: reused memory, in cache)."""


def _words(n: int, piece: int) -> int:
    """Words to draw for ``n`` more normals: about 1.2 % need more than one word (3 % and 64 more)."""
    return min(piece, n + (n >> 5) + 64)


def normals(g: np.random.Generator, out: np.ndarray, piece: int = PIECE) -> None:
    """``g.standard_normal(out=out)``, bit for bit and to the same generator state, by :func:`ziggurat_fill`.

    Parameters
    ----------
    g : numpy.random.Generator
        On a PCG64 bit generator (``default_rng``'s); left where numpy's sampler leaves it (the
        words drawn beyond the normals are stepped back with ``advance``).
    out : ndarray of float64, 1-D, contiguous
        Filled.
    piece : int
        Words drawn at a time, ``>= 1`` (:data:`PIECE`; tests use small pieces).
    """
    assert ZIGGURAT is not None
    n = out.shape[0]
    bg: Any = g.bit_generator  # PCG64 (advance)
    k = 0
    while k < n:
        m = _words(n - k, piece)
        used, k1 = ziggurat_fill(bg.random_raw(m), out, k, *ZIGGURAT)
        if used < m:
            bg.advance(_MOD - (m - used))  # the words not consumed: numpy's sampler has not drawn them
        if k1 == k:  # one normal needs more words than a piece (the tail's loop): larger pieces
            piece = 2 * m
        k = k1


def skip_normals(g: np.random.Generator, n: int, piece: int = PIECE) -> None:
    """Move ``g`` as ``g.standard_normal(n)`` would (same state), without the normals (:func:`ziggurat_skip`).

    Parameters
    ----------
    g : numpy.random.Generator
        On a PCG64 bit generator.
    n : int
        Normals skipped.
    piece : int
        As :func:`normals`.
    """
    assert ZIGGURAT is not None
    bg: Any = g.bit_generator  # PCG64 (advance)
    while n > 0:
        m = _words(n, piece)
        used, k = ziggurat_skip(bg.random_raw(m), n, *ZIGGURAT)
        n -= k
        if used < m:
            bg.advance(_MOD - (m - used))
        if k == 0:  # as in normals
            piece = 2 * m


_CHECKED: list[bool] = []


def ziggurat_checked(g: Any = None) -> bool:
    """Whether :func:`normals` and :func:`skip_normals` may stand in for numpy's sampler here (checked once).

    ``False`` without numba or its tables, for a generator not on PCG64, or if the compiled
    sampler differs from numpy's on a check draw (50,000 normals of a fixed seed in pieces of
    several sizes, and a skip: values and generator state).

    Parameters
    ----------
    g : numpy.random.Generator, optional
        The generator to be drawn from (its bit generator must be PCG64).
    """
    if g is not None and type(g.bit_generator) is not np.random.PCG64:
        return False
    if not _CHECKED:
        _CHECKED.append(ZIGGURAT is not None and _self_check())
    return _CHECKED[0]


def _self_check() -> bool:
    a = np.random.default_rng(20251118)
    b = np.random.default_rng(20251118)
    for n in (1, 7, 4096, 40000):
        ref = a.standard_normal(n)
        got = np.empty(n)
        normals(b, got)
        if ref.tobytes() != got.tobytes():
            return False
    a.standard_normal(5000)
    skip_normals(b, 5000)
    return bool(a.bit_generator.state == b.bit_generator.state)


# ---------------------------------------------------------------------------------------------
# the noise filters (scipy.signal's loops, for the NoiseBank of the kernel engine)

@_jit
def sosfilt_rows(sos: np.ndarray, x: np.ndarray, rows: np.ndarray, zi: np.ndarray, norm: float) -> None:
    """``scipy.signal.sosfilt`` of rows ``rows`` of ``x`` in place, then ``/ norm``; states ``zi`` in place.

    The loop of scipy's ``_sosfilt`` (transposed direct form II per section, the same operations
    in the same order), so bit for bit ``sosfilt(sos, x[r], zi=zi[q])[0] / norm`` (tested).

    Parameters
    ----------
    sos : ndarray (sections, 6)
        Second-order sections.
    x : ndarray (signals, samples)
        Filtered in place.
    rows : ndarray of int64
        The rows of ``x`` to filter.
    zi : ndarray (len(rows), sections, 2)
        Filter states, updated.
    norm : float
        Divisor of the output.
    """
    ns = sos.shape[0]
    for q in range(rows.shape[0]):
        i = rows[q]
        for n in range(x.shape[1]):
            x_cur = 1.0 * x[i, n]
            for s in range(ns):
                x_new = sos[s, 0] * x_cur + zi[q, s, 0]
                zi[q, s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[q, s, 1]
                zi[q, s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
                x_cur = x_new
            x[i, n] = x_cur / norm


@_jit
def first_order_rows(x: np.ndarray, rows: np.ndarray, a: np.ndarray, b: np.ndarray, zi: np.ndarray) -> None:
    """``scipy.signal.lfilter([1], [1, -a], b x, zi=zi)`` of rows ``rows`` of ``x`` in place.

    The loop of scipy's ``_linear_filter`` for a first-order denominator (the numerator padded to
    ``[1, 0]``): ``y = z + 1 x``, ``z = 0 x - (-a) y``, bit for bit (tested).

    Parameters
    ----------
    x : ndarray (signals, samples)
        Unit normals in; the filtered sequence out.
    rows : ndarray of int64
        The rows of ``x``.
    a, b : ndarray
        Pole and input gain per row of ``rows``.
    zi : ndarray
        The filter state per row of ``rows``, updated.
    """
    for q in range(rows.shape[0]):
        i = rows[q]
        na = -a[q]
        bq = b[q]
        z = zi[q]
        for n in range(x.shape[1]):
            xn = x[i, n] * bq
            y = z + 1.0 * xn
            z = xn * 0.0 - y * na
            x[i, n] = y
        zi[q] = z

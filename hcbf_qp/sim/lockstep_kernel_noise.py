r"""The noise filters of the kernel engine, compiled: scipy.signal's loops over many operators' rows at once.

:class:`~hcbf_qp.sim.lockstep_noise.NoiseBank` filters every operator's noise with them, bit for bit each
stream's own filter (the same operations in the same order as scipy's ``_sosfilt`` and
``_linear_filter``). Compiled with the kernel's rules (:func:`hcbf_qp.sim.lockstep_kernel._jit`).
"""

from __future__ import annotations

import numpy as np

from .lockstep_kernel import _jit

__all__ = ["first_order_rows", "sosfilt_rows"]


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

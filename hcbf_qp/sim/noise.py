r"""Coloured noise sequences for the simulated operator, generated ahead of the run.

Every random input of a simulation run (the operator's remnant, the arm's motor noise) is
drawn once, vectorised, before the loop starts, from the run's own
:class:`numpy.random.Generator`. The loop then only reads Python floats by index: no
per-step call into numpy (about 1 us each) and a fixed, documented draw order, so a seed
gives the same run bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import as_float
from ..errors import OutOfRangeError

__all__ = ["band_noise", "first_order_noise"]


def first_order_noise(rng: np.random.Generator, n: int, dt: float, sd: float, cutoff: float) -> np.ndarray:
    r"""Stationary first-order (low-pass) coloured Gaussian noise.

    .. math::

        y_{k+1} = a\,y_k + \sigma\sqrt{1 - a^2}\,w_k,\qquad a = e^{-2\pi f_c\,\Delta t},
        \qquad w_k \sim \mathcal N(0, 1),

    started from the stationary distribution, so :math:`\operatorname{sd}(y_k) = \sigma`
    for every k.

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator (draws ``n`` normals).
    n : int
        Number of samples, ``>= 1``.
    dt : float
        Sample time (s), ``> 0``.
    sd : float
        Stationary standard deviation :math:`\sigma` (units of the result), ``>= 0``.
    cutoff : float
        Corner frequency :math:`f_c` (Hz), ``> 0``.
    """
    n = _check_n(n)
    dt = as_float("dt", dt, positive=True)
    sd = as_float("sd", sd, nonnegative=True)
    fc = as_float("cutoff", cutoff, positive=True)
    w = rng.standard_normal(n)
    a = math.exp(-2.0 * math.pi * fc * dt)
    b = sd * math.sqrt(1.0 - a * a)
    x = w * b
    x[0] = sd * w[0]  # y_0 = sd * w_0: the stationary start
    from scipy import signal  # imported on first use: scipy.signal costs ~0.7 s to import

    return signal.lfilter([1.0], [1.0, -a], x)


def band_noise(
    rng: np.random.Generator, n: int, dt: float, lo: float, hi: float, order: int = 2
) -> np.ndarray:
    r"""Unit-variance band-passed Gaussian noise.

    White noise through a Butterworth band-pass (``order`` per edge, ``lo``-``hi`` Hz),
    divided by the filter's theoretical output standard deviation
    :math:`\sqrt{\sum_k h_k^2}` (h: impulse response), so the result has unit variance
    in the stationary regime. The filter is started from zero state after a warm-up of
    ``2 / lo`` seconds of discarded samples.

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator.
    n : int
        Number of samples, ``>= 1``.
    dt : float
        Sample time (s), ``> 0``; ``hi`` must be below the Nyquist frequency.
    lo, hi : float
        Pass band (Hz), ``0 < lo < hi < 1 / (2 dt)``.
    order : int
        Butterworth order (2: the usual second-order shaping of physiological tremor).
    """
    n = _check_n(n)
    dt = as_float("dt", dt, positive=True)
    lo = as_float("lo", lo, positive=True)
    hi = as_float("hi", hi, positive=True)
    nyq = 0.5 / dt
    if not lo < hi < nyq:
        raise OutOfRangeError("hi", hi, f"lo < hi < Nyquist = {nyq:g} Hz (lo = {lo:g} Hz)")
    from scipy import signal  # imported on first use (as above)

    sos = signal.butter(order, [lo, hi], btype="bandpass", fs=1.0 / dt, output="sos")
    warm = math.ceil(2.0 / (lo * dt))
    w = rng.standard_normal(n + warm)
    y = signal.sosfilt(sos, w)[warm:]
    imp = np.zeros(math.ceil(20.0 / (lo * dt)))
    imp[0] = 1.0
    h = signal.sosfilt(sos, imp)
    return y / math.sqrt(float(np.dot(h, h)))


def _check_n(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise OutOfRangeError("n", n, "an integer >= 1")
    return int(n)

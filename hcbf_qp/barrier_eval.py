r"""What a compiled barrier returns, and the bound buffers of its per-step evaluation.

:class:`BarrierEval` holds :math:`B`, :math:`\partial B/\partial x`, :math:`L_f B`,
:math:`L_g B`, :math:`\partial B/\partial p` and :math:`\partial B/\partial t` at one state,
:class:`BarrierBatch` the same over N states (views of one packed array), and
:class:`FastEvaluator` the bound numpy buffers of the barrier's packed step Function for a
control loop. :class:`_Layout` is the offsets of that packed input and output. Re-exported by
:mod:`hcbf_qp.barrier`, which builds them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import as_float_list
from .dynamics import _Buffered

__all__ = ["BarrierBatch", "BarrierEval", "FastEvaluator"]


@dataclass(frozen=True)
class BarrierEval:
    r"""A barrier and its derivatives at one state.

    Attributes
    ----------
    B : float
        :math:`B(x, p)`.
    dB_dx : ndarray, shape (n,)
        :math:`\partial B/\partial x`.
    LfB : float
        :math:`L_f B`.
    LgB : ndarray, shape (m,)
        :math:`L_g B` (a row, as a 1-D array).
    dB_dp : dict of str to ndarray
        :math:`\partial B/\partial p_k` for every parameter (shape (dim,)).
    dB_dt : float
        :math:`\sum_k \partial B/\partial p_k\,\dot p_k` over the time-varying parameters.
    """

    B: float
    dB_dx: np.ndarray
    LfB: float
    LgB: np.ndarray
    dB_dp: dict[str, np.ndarray]
    dB_dt: float

    def B_dot(self, u: Any) -> float:
        r""":math:`\dot B = L_f B + L_g B\,u + \partial B/\partial t` for the applied input ``u``.

        Parameters
        ----------
        u : array_like, shape (m,)
            The applied input (:math:`u = u_c + u_b` for a shielded system), finite.

        Returns
        -------
        float
            The rate of :math:`B` along the motion (units of :math:`B` per second).
        """
        uu = as_float_list("u", u, self.LgB.shape[0])
        acc = self.LfB + self.dB_dt
        for gk, uk in zip(self.LgB.tolist(), uu):
            acc += gk * uk
        return acc


@dataclass(frozen=True)
class BarrierBatch:
    r""":meth:`SymbolicBarrier.batch` result: :class:`BarrierEval`'s fields over N states.

    ``B``, ``LfB``, ``dB_dt`` have shape (N,), ``dB_dx`` (N, n), ``LgB`` (N, m),
    ``dB_dp[name]`` (N, dim). They are views into one (N, k) array ``packed``.

    Attributes
    ----------
    B : ndarray, shape (N,)
        :math:`B(x, p)` per state.
    dB_dx : ndarray, shape (N, n)
        :math:`\partial B/\partial x`.
    LfB : ndarray, shape (N,)
        :math:`L_f B`.
    LgB : ndarray, shape (N, m)
        :math:`L_g B` (one row per state).
    dB_dp : dict of str to ndarray
        :math:`\partial B/\partial p_k` for every parameter, shape (N, dim).
    dB_dt : ndarray, shape (N,)
        :math:`\sum_k \partial B/\partial p_k\,\dot p_k` over the time-varying parameters.
    packed : ndarray, shape (N, k)
        The one C-contiguous array the fields above are views of (``k`` is
        :attr:`SymbolicBarrier.packed_width`); the ``out`` array of
        :meth:`SymbolicBarrier.batch` when one was given.
    """

    B: np.ndarray
    dB_dx: np.ndarray
    LfB: np.ndarray
    LgB: np.ndarray
    dB_dp: dict[str, np.ndarray]
    dB_dt: np.ndarray
    packed: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.B.shape[0])


class FastEvaluator:
    r"""Bound buffers of a :class:`SymbolicBarrier` for a control loop (no validation).

    Write the inputs into the views ``x``, ``params[name]``, ``rates[name]``
    (numpy float64 views into one input buffer), call the object, read the
    outputs ``B``, ``LfB``, ``dB_dt`` (floats) and the views ``dB_dx``,
    ``LgB``, ``dB_dp[name]``. Nothing is checked: NaN in gives NaN out. Use
    :meth:`SymbolicBarrier.evaluate` for the validated path. Not thread-safe;
    make one per thread with :meth:`SymbolicBarrier.fast`.

    Parameters
    ----------
    step : casadi.Function
        Internal: the barrier's packed step Function (:attr:`SymbolicBarrier.step_function`),
        one input ``[x, p, p_dot]`` and one output ``[B, dB/dx, LfB, LgB, dB/dp, dB/dt]``.
    layout : _Layout
        Internal: the offsets of the parameters, rates and outputs in those buffers.
        Evaluators are made by :meth:`SymbolicBarrier.fast`; the constructor is not public API.

    Attributes
    ----------
    x : ndarray, shape (n,)
        View of the state in the input buffer (write it).
    params, rates : dict of str to ndarray
        Views of each parameter's value and each time-varying parameter's rate in the input
        buffer (write them).
    dB_dx, LgB : ndarray
        Views of :math:`\partial B/\partial x` (n,) and :math:`L_g B` (m,) in the output buffer.
    dB_dp : dict of str to ndarray
        Views of :math:`\partial B/\partial p_k` in the output buffer.
    z, out : ndarray
        The whole packed input and output buffers.

    Examples
    --------
    >>> from hcbf_qp import dynamics, region
    >>> bar = region.circle(dynamics.single_integrator(2)).as_barrier()
    >>> ev = bar.fast()
    >>> ev.x[:] = (0.5, 0.0); ev.params["x_h"][:] = (0.0, 0.0); ev.params["alpha"][0] = 1.0
    >>> ev(); round(ev.B, 12)
    0.027777777778
    """

    __slots__ = ("LgB", "_b", "_run", "dB_dp", "dB_dx", "out", "params", "rates", "x", "z")

    def __init__(self, step: Any, layout: _Layout) -> None:
        b = _Buffered(step)
        self._b = b
        self._run = b.run
        self.z = b.z
        self.out = b.out
        L = layout
        self.x = b.z[: L.n]
        self.params = {k: b.z[sl] for k, sl in L.p_in.items()}
        self.rates = {k: b.z[sl] for k, sl in L.r_in.items()}
        self.dB_dx = b.out[L.o_dx]
        self.LgB = b.out[L.o_lg]
        self.dB_dp = {k: b.out[sl] for k, sl in L.p_out.items()}

    def __call__(self) -> None:
        """Evaluate at the current buffer contents (about 0.2-0.7 us)."""
        self._run()

    @property
    def B(self) -> float:
        """:math:`B` after the last call."""
        return float(self.out[0])

    @property
    def LfB(self) -> float:
        """:math:`L_f B` after the last call."""
        return float(self.out[1 + self.x.shape[0]])

    @property
    def dB_dt(self) -> float:
        r""":math:`\partial B/\partial t` after the last call."""
        return float(self.out[-1])


@dataclass(frozen=True)
class _Layout:
    """Offsets of the packed input and output of the step Function.

    Input ``[x, p, p_dot (varying only)]``; output ``[B, dB/dx, LfB, LgB, dB/dp, dB/dt]``.
    """

    n: int
    m: int
    P: int
    p_in: dict[str, slice]
    r_in: dict[str, slice]
    o_dx: slice
    o_lg: slice
    p_out: dict[str, slice]
    nz: int
    nout: int

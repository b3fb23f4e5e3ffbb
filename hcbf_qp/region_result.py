r"""What the region and its law return: :class:`RegionBarrierValue`, :class:`RegionLawResult`.

The scalars of eq. 6 from :math:`s`, :math:`l = \alpha^2 - s` and :math:`\alpha`
(``_barrier_scalars``: :math:`B`, :math:`D = dB/ds`, :math:`\partial B/\partial\alpha`, as
:mod:`hcbf_qp.paper`'s, saturating) and the saturating product ``_smul`` (``0 * inf = 0``) from
which the results' unscaled properties are derived. Re-exported by :mod:`hcbf_qp.region`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._deprecate import _WHY_BOOL, renamed

__all__ = ["RegionBarrierValue", "RegionLawResult"]

_INF = math.inf


def _smul(a: float, b: float) -> float:
    """``a * b`` with ``0 * inf = 0`` (saturating product for reporting)."""
    if a == 0.0 or b == 0.0:
        return 0.0
    return a * b


def _barrier_scalars(s: float, l: float, alpha: float) -> tuple[float, float, float]:
    """``(B, D, dB/dalpha)`` from ``s``, ``l``, ``alpha`` (as the paper's, saturating)."""
    if l > 0.0:
        if s == 0.0:
            return 0.0, 0.0, 0.0
        r = s / l
        rr = r * r
        D = rr * (3.0 + 2.0 * r)
        B = s * rr
        dBda = -4.0 * alpha * (rr * r) if alpha != 0.0 else 0.0
        return B, D, dBda
    return s, 1.0, 0.0


@dataclass(frozen=True)
class RegionBarrierValue:
    r"""The transformed barrier and its gradients at one state (cf. :class:`hcbf_qp.paper.BarrierValue`).

    Attributes
    ----------
    B : float
        Eq. 6 (``inf`` where it exceeds float64).
    dB_dx_a : ndarray, shape (n,)
        :math:`D\,\partial s/\partial x_a` (saturating: ``0 * inf = 0``).
    dB_dx_h : ndarray, shape (n_h,)
        :math:`D\,\partial s/\partial x_h`.
    dB_dalpha : float
        :math:`-4\alpha r^3` inside, 0 outside.
    dB_dtheta : dict of str to ndarray
        :math:`D\,\partial s/\partial\theta_k`.
    dB_ds : float
        :math:`D`.
    l, s : float
        :math:`\alpha^2 - s` and :math:`s`.
    inside : bool
        ``l > 0``.
    """

    B: float
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: float
    dB_dtheta: dict[str, np.ndarray]
    dB_ds: float
    l: float
    s: float
    inside: bool


class RegionLawResult:
    r"""Result of :meth:`RegionLaw.step` (the fields of :class:`hcbf_qp.paper.LawResult`).

    Parameters
    ----------
    u_b, intervenes, s, l, scale, i, q, j
        Stored as the attributes of the same names (below).
    w, u_c : list of float
        Stored as given; the attributes ``w`` and ``u_c`` return them as new arrays.
    p : tuple of float
        Internal: ``(alpha, alpha_dot, alpha / alpha_max, K, C)`` at the state, from which the
        unscaled properties are computed. Results are built by :meth:`RegionLaw.step`; the
        constructor is not public API.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The correction of eq. 9.
    intervenes : bool
        Whether the law intervenes: its switch of eq. 9. Was ``active`` (a deprecated alias
        for one release; see ``docs/names.md``).
    s, l : float
        Region function and :math:`\alpha^2 - s`.
    scale : float
        :math:`D` (1 outside; 0 at :math:`s = 0` or when it underflows).
    i, q, j : float
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` where
        :math:`D` is 0: the law is then certainly inactive).
    w : ndarray, shape (m,)
        :math:`L_g B^\top / D`.
    u_c : ndarray, shape (m,)
        The F-AC input.

    Derived properties ``inside``, ``u_a`` and the unscaled ``B``, ``I``,
    ``Q``, ``J``, ``LgB``, ``LgB_norm2``, ``dB_dalpha`` saturate to ``±inf``
    where they leave float64, never NaN.
    """

    __slots__ = ("_p", "_uc", "_w", "i", "intervenes", "j", "l", "q", "s", "scale", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        intervenes: bool,
        s: float,
        l: float,
        scale: float,
        i: float,
        q: float,
        j: float,
        w: list[float],
        u_c: list[float],
        p: tuple[float, float, float, float, float],
    ) -> None:
        self.u_b = u_b
        self.intervenes = intervenes
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._w = w
        self._uc = u_c
        self._p = p  # (alpha, alpha_dot, alpha/alpha_max, K, C)

    @property
    def inside(self) -> bool:
        """``l > 0``."""
        return self.l > 0.0

    @property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = (\partial s/\partial x_a\, g)^\top`."""
        return np.array(self._w)

    @property
    def u_c(self) -> np.ndarray:
        """The F-AC input."""
        return np.array(self._uc)

    @property
    def u_a(self) -> np.ndarray:
        """The applied input :math:`u_c + u_b`."""
        return np.array(self._uc) + self.u_b

    @property
    def active(self) -> bool:
        """Deprecated alias of :attr:`intervenes` (a bool; ``Solution.active`` was a tuple of rows)."""
        renamed("RegionLawResult", "active", "intervenes", _WHY_BOOL)
        return self.intervenes

    @property
    def B(self) -> float:
        """Eq. 6."""
        return _barrier_scalars(self.s, self.l, self._p[0])[0]

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return _barrier_scalars(self.s, self.l, self._p[0])[2]

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        """Eq. 8 (unscaled)."""
        return _smul(self.scale, self.i)

    @property
    def Q(self) -> float:
        """Eq. 8 (unscaled; evaluated directly where the scale is 0)."""
        if self.q == _INF:
            alpha, alpha_dot, a, K, C = self._p
            B, _, dBda = _barrier_scalars(self.s, self.l, alpha)
            return a * (K * B + C) - _smul(dBda, alpha_dot)
        return _smul(self.scale, self.q)

    @property
    def J(self) -> float:
        """Eq. 10 (zero inside)."""
        return _smul(self.scale, self.j)

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D\,w^\top` (a row, as a 1-D array)."""
        return np.array([_smul(self.scale, wk) for wk in self._w])

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        ww = 0.0
        for wk in self._w:
            ww += wk * wk
        return _smul(_smul(self.scale, self.scale), ww)

    def __repr__(self) -> str:
        return (
            f"RegionLawResult(u_b={self.u_b!r}, intervenes={self.intervenes}, inside={self.inside}, "
            f"l={self.l!r}, B={self.B!r}, I={self.I!r}, Q={self.Q!r}, J={self.J!r})"
        )


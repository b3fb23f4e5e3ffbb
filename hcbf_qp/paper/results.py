r"""The result types of the scalar laws.

:class:`BarrierValue` (eqs. 6-7), :class:`LawResult`
(eqs. 8-10, with the unscaled quantities as saturating properties; the extended path's subclass
stores them exactly) and :class:`HumanAssistResult` (eqs. 3-4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._deprecate import _WHY_BOOL, renamed
from .ranges import _INF, _barrier_scalars, _smul

__all__ = ["BarrierValue", "HumanAssistResult", "LawResult"]


@dataclass(frozen=True)
class BarrierValue:
    r"""Value and gradients of the paper's barrier at one state.

    Attributes
    ----------
    B : float
        Eq. 6 (``inf`` where it exceeds float64, i.e. ``s^3/l^2 > 1.8e308``).
    dB_dx_a, dB_dx_h : ndarray, shape (n,)
        :math:`\partial B/\partial x_a = -2 D e^\top` and
        :math:`\partial B/\partial x_h = 2 D e^\top` (saturating).
    dB_dalpha : float
        :math:`\partial B/\partial\alpha = -4\alpha s^3/l^3` inside, 0 outside.
    dB_ds : float
        :math:`D = dB/ds`: :math:`s^2(3l + 2s)/l^3` inside, 1 outside.
    l : float
        Eq. 7, :math:`\alpha^2 - s` (m^2).
    s : float
        :math:`\|x_h - x_a\|^2` (m^2).
    inside : bool
        ``l > 0``.
    """

    B: float
    dB_dx_a: np.ndarray
    dB_dx_h: np.ndarray
    dB_dalpha: float
    dB_ds: float
    l: float
    s: float
    inside: bool


class LawResult:
    r"""Result of :func:`proposed_law` at one state.

    Parameters
    ----------
    u_b, intervenes, s, l, scale, i, q, j
        Stored as the attributes of the same names (below).
    p : tuple
        Internal: ``(w, u_c, alpha, alpha_dot, alpha / alpha_max, K, C)`` at the state (``w``
        and ``u_c`` as tuples of floats), from which the derived properties are computed.
        Results are built by :func:`proposed_law`; the constructor is not public API.

    Attributes
    ----------
    u_b : ndarray, shape (m,)
        The CBF correction (eq. 9), m/s for the paper's single integrator.
    intervenes : bool
        Whether the law intervenes: its switch of eq. 9 (``I > Q`` as printed). Was ``active``
        (a deprecated alias for one release; see ``docs/names.md``).
    inside : bool
        ``l > 0``.
    s, l : float
        :math:`\|e\|^2` and :math:`\alpha^2 - s` (m^2).
    scale : float
        :math:`D = dB/ds` (1 outside; ``inf`` or ``0`` when it leaves float64).
    i, q, j : float
        The scaled :math:`I/D`, :math:`Q/D`, :math:`J/D` (``q = inf`` when
        :math:`D` underflows to 0: the law is then certainly inactive).

    Notes
    -----
    Derived properties: ``u_a`` (:math:`u_c + u_b`), ``u_c`` (the nominal input), ``w``
    (:math:`L_gB^\top/D = -2g^\top e`), and the unscaled ``B``, ``I``, ``Q``, ``J``, ``LgB``,
    ``LgB_norm2``, ``dB_dalpha``, which saturate to ``±inf`` where they leave float64, never NaN.
    """

    __slots__ = ("_p", "i", "intervenes", "j", "l", "q", "s", "scale", "u_b")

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
        p: tuple[Any, ...],
    ) -> None:
        self.u_b = u_b
        self.intervenes = intervenes
        self.s = s
        self.l = l
        self.scale = scale
        self.i = i
        self.q = q
        self.j = j
        self._p = p  # (w, u_c, alpha, alpha_dot, alpha/alpha_max, K, C)

    @property
    def inside(self) -> bool:
        """``l > 0``: the vehicle is inside the region."""
        return self.l > 0.0

    @property
    def u_a(self) -> np.ndarray:
        """The applied input :math:`u_c + u_b`."""
        return np.asarray(self._p[1], dtype=np.float64) + self.u_b

    @property
    def u_c(self) -> np.ndarray:
        """The nominal (F-AC) input :math:`u_c`."""
        return np.array(self._p[1], dtype=np.float64)

    @property
    def active(self) -> bool:
        """Deprecated alias of :attr:`intervenes` (a bool; ``Solution.active`` was a tuple of rows)."""
        renamed("LawResult", "active", "intervenes", _WHY_BOOL)
        return self.intervenes

    @property
    def w(self) -> np.ndarray:
        r""":math:`L_g B^\top / D = -2 g^\top e`."""
        return np.array(self._p[0], dtype=np.float64)

    @property
    def B(self) -> float:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return _barrier_scalars(self.s, self.l, self._p[2])[0]

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        r"""Eq. 8, :math:`L_fB + L_gB\,u_c + \partial B/\partial x_h\,\dot x_h`."""
        return _smul(self.scale, self.i)

    @property
    def Q(self) -> float:
        r"""Eq. 8, :math:`\mathrm{sign}(l)\frac{\alpha}{\alpha_{max}}(KB + C) - B_\alpha\dot\alpha`."""
        if self.q == _INF:  # D underflowed: evaluate unscaled (every term tiny but C)
            _, _, alpha, alpha_dot, a, K, C = self._p
            B, _, dBda, _ = _barrier_scalars(self.s, self.l, alpha)
            return a * (K * B + C) - _smul(dBda, alpha_dot)
        return _smul(self.scale, self.q)

    @property
    def J(self) -> float:
        """Eq. 10 (zero inside)."""
        return _smul(self.scale, self.j)

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B = D\,w^\top` (the row as a 1-D array)."""
        return np.array([_smul(self.scale, wk) for wk in self._p[0]])

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        ww = 0.0
        for wk in self._p[0]:
            ww += wk * wk
        return _smul(_smul(self.scale, self.scale), ww)

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return _barrier_scalars(self.s, self.l, self._p[2])[2]

    def __repr__(self) -> str:
        return (
            f"LawResult(u_b={self.u_b!r}, intervenes={self.intervenes}, inside={self.inside}, "
            f"l={self.l!r}, B={self.B!r}, I={self.I!r}, Q={self.Q!r}, J={self.J!r})"
        )


class _ExactLawResult(LawResult):
    """A :class:`LawResult` of the extended-range path, with its unscaled quantities stored.

    They were computed exactly (50 digits, unbounded exponent), not derived from the float
    fields (whose scale ``D`` may have underflowed to 0 or ``l`` saturated to ``inf``).
    """

    __slots__ = ("_exact",)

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
        p: tuple[Any, ...],
        exact: tuple[Any, ...],
    ) -> None:
        super().__init__(u_b, intervenes, s, l, scale, i, q, j, p)
        self._exact = exact  # (B, I, Q, J, dB_dalpha, LgB, LgB_norm2)

    @property
    def B(self) -> float:
        """Eq. 6 (``inf`` where it exceeds float64)."""
        return float(self._exact[0])

    @property
    def I(self) -> float:  # noqa: E743 - the paper's name
        """Eq. 8, :math:`I`."""
        return float(self._exact[1])

    @property
    def Q(self) -> float:
        """Eq. 8, :math:`Q`."""
        return float(self._exact[2])

    @property
    def J(self) -> float:
        """Eq. 10."""
        return float(self._exact[3])

    @property
    def dB_dalpha(self) -> float:
        r""":math:`\partial B/\partial\alpha`."""
        return float(self._exact[4])

    @property
    def LgB(self) -> np.ndarray:
        r""":math:`L_g B`."""
        return np.array(self._exact[5], dtype=np.float64)

    @property
    def LgB_norm2(self) -> float:
        r""":math:`L_g B\,L_g B^\top`."""
        return float(self._exact[6])


@dataclass(frozen=True)
class HumanAssistResult:
    """Result of :func:`human_assist_law`.

    Attributes
    ----------
    u : ndarray, shape (m,)
        The assist input of eq. 3.
    I, Q : float
        Eq. 4.
    intervenes : bool
        ``I > Q``: the law intervenes. Was ``active`` (a deprecated alias for one release).
    """

    u: np.ndarray
    I: float
    Q: float
    intervenes: bool

    @property
    def active(self) -> bool:
        """Deprecated alias of :attr:`intervenes`."""
        renamed("HumanAssistResult", "active", "intervenes", _WHY_BOOL)
        return self.intervenes

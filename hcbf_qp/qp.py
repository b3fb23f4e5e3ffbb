r"""Solver-independent quadratic programs: the problem, the solution and the status.

Every QP backend of :mod:`hcbf_qp.solvers` takes a :class:`QPProblem` and returns a
:class:`QPSolution` whose :attr:`~QPSolution.status` is one of our own :class:`Status`
values. The problem is small and dense (a shield has a handful of inputs and rows):

.. math::

    \begin{array}{ll}
        \underset{x \in \mathbb{R}^k}{\text{minimise}} & \tfrac12 x^\top P x + q^\top x \\
        \text{subject to} & G x \le h \quad (r \text{ rows}) \\
                          & lb \le x \le ub \quad (\text{entries may be } \pm\infty)
    \end{array}

with :math:`P` symmetric positive semidefinite. A built problem can be printed
(:meth:`QPProblem.describe`), evaluated (:meth:`QPProblem.objective`,
:meth:`QPProblem.residuals`) and handed to ``qpsolvers`` (:meth:`QPProblem.to_qpsolvers`)
without any of our backends. :func:`diagnose_infeasibility` names the rows and bounds
that conflict when no :math:`x` satisfies them all.

Dual convention (the one of ``qpsolvers``): row multipliers :math:`z \ge 0`, equality
multipliers :math:`y` of either sign, box multipliers :math:`z_{box}` negative where a
lower bound is active and positive where an upper bound is active, so that at an optimum

.. math::

    P x + q + G^\top z + A^\top y + z_{box} = 0 .
"""

from __future__ import annotations

import enum
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .errors import InvalidInputError, NonFiniteInputError, OutOfRangeError, ShapeError

if TYPE_CHECKING:  # pragma: no cover
    import qpsolvers

__all__ = [
    "PSD_TOLERANCE",
    "SYMMETRY_TOLERANCE",
    "QPProblem",
    "QPSolution",
    "QPStructure",
    "Status",
    "diagnose_infeasibility",
]

SYMMETRY_TOLERANCE = 1e-9
r"""Accepted asymmetry of ``P``: :math:`\max|P - P^\top| \le 10^{-9} \max(1, \max|P|)`.
An accepted ``P`` is stored symmetrised, :math:`(P + P^\top)/2`."""

PSD_TOLERANCE = 1e-10
r"""Accepted negative curvature of ``P``: :math:`\lambda_{min}(P) \ge -10^{-10} \max(1, \max|P|)`."""


class Status(enum.Enum):
    """Outcome of a QP solve, common to every backend.

    Backends map their native status codes onto these values (each backend module
    has a ``STATUS_MAP``). ``RELAXED`` and ``FALLBACK`` are set by the shield, never
    by a backend.
    """

    OPTIMAL = "optimal"
    """Solved to the backend's stated tolerance."""
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    """The backend returned an ``x`` but says it is not accurate to its tolerance."""
    INFEASIBLE = "infeasible"
    """The rows and bounds cannot all be met (primal infeasible)."""
    DUAL_INFEASIBLE = "dual_infeasible"
    """The objective is unbounded below on the feasible set."""
    MAX_ITER = "max_iter"
    """The iteration limit was reached before convergence."""
    TIME_LIMIT = "time_limit"
    """The time limit was reached before convergence."""
    NUMERICAL_ERROR = "numerical_error"
    """The backend broke down numerically, or returned NaN/inf."""
    SOLVER_ERROR = "solver_error"
    """The backend raised an exception, or returned a status we do not know."""
    NOT_SOLVED = "not_solved"
    """No solve was attempted or it stopped without a verdict."""
    RELAXED = "relaxed"
    """Set by the shield, never by a backend: solved with a slack > 0."""
    FALLBACK = "fallback"
    """Set by the shield, never by a backend: an infeasibility policy substituted an input."""

    @property
    def has_x(self) -> bool:
        """Whether a solution with this status carries a usable ``x``.

        True for ``OPTIMAL``, ``OPTIMAL_INACCURATE``, ``RELAXED`` and ``FALLBACK``.
        """
        return self in _HAS_X

    @property
    def set_by_shield(self) -> bool:
        """Whether this value is reserved to the shield (``RELAXED``, ``FALLBACK``)."""
        return self is Status.RELAXED or self is Status.FALLBACK


_HAS_X = frozenset({Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.RELAXED, Status.FALLBACK})


class QPStructure(NamedTuple):
    """What a persistent workspace depends on: sizes and which bounds are finite.

    (Rows with ``h = +inf`` count in ``r``: backends never see them, see
    :func:`hcbf_qp.solvers.base.prepare`.)

    Two problems with equal structures differ only in numbers, so a solver workspace
    set up for one can be updated in place for the other.
    """

    k: int
    """Number of variables."""
    r: int
    """Number of rows of ``G``."""
    lb_finite: tuple[bool, ...]
    """Per variable, whether its lower bound is finite (empty without ``lb``)."""
    ub_finite: tuple[bool, ...]
    """Per variable, whether its upper bound is finite (empty without ``ub``)."""
    me: int = 0
    """Number of equality rows."""

    @property
    def has_bounds(self) -> bool:
        """Whether any bound is finite."""
        return any(self.lb_finite) or any(self.ub_finite)


_isfinite = math.isfinite
_isnan = math.isnan
_F64 = np.dtype(np.float64)
_SMALL = 64  # arrays up to this size are checked with Python floats (faster than numpy calls)


def _is_sparse(value: Any) -> bool:
    """Whether ``value`` is a scipy.sparse matrix or array (duck-typed: scipy is not imported)."""
    return type(value).__module__.startswith("scipy.sparse") and hasattr(value, "toarray")


def _array(name: str, value: Any, ndim: int | tuple[int, ...], finite: bool, expect: str,
           column: bool = False) -> np.ndarray:
    """Return a read-only float64 copy of ``value`` with ``ndim`` dimensions (validated).

    A scipy.sparse matrix is densified; with ``column`` an ``(n, 1)`` array is accepted as
    the vector of shape ``(n,)`` (the shapes qpsolvers takes).
    """
    if type(value) is np.ndarray and value.dtype is _F64:
        arr = value.copy()
    elif _is_sparse(value):
        try:
            arr = np.array(value.toarray(), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError(name, value, expect, "a sparse matrix of non-real data") from exc
    else:
        if isinstance(value, (bool, np.bool_, str, bytes)):
            raise ShapeError(name, value, expect)
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError) as exc:
            raise ShapeError(name, value, expect) from exc
        if raw.dtype.kind not in "fiu":
            raise ShapeError(name, value, expect, f"got dtype {raw.dtype}")
        arr = np.array(raw, dtype=np.float64)
    if column and arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr.reshape(-1)
    if arr.ndim not in ((ndim,) if isinstance(ndim, int) else ndim):
        raise ShapeError(name, value, expect, f"got shape {arr.shape}")
    if arr.size <= _SMALL:
        flat = arr.ravel().tolist()
        bad = not all(map(_isfinite, flat)) if finite else any(map(_isnan, flat))
    else:
        bad = not bool(np.isfinite(arr).all()) if finite else bool(np.isnan(arr).any())
    if bad:
        if finite:
            raise NonFiniteInputError(name, value, "finite real entries (no NaN or inf)")
        raise NonFiniteInputError(name, value, "real entries without NaN (+/-inf allowed)")
    arr.setflags(write=False)
    return arr


_QPSOLVERS_PROBLEM: list[Any] = []


def _load_qpsolvers_problem() -> Any:
    """Import ``qpsolvers.Problem`` once (lazily: qpsolvers imports every solver)."""
    from qpsolvers import Problem

    _QPSOLVERS_PROBLEM.append(Problem)
    return Problem


def _fmt(v: float) -> str:
    return format(v, ".6g")


@dataclass(frozen=True, eq=False, repr=False, init=False)
class QPProblem:
    r"""A convex QP, validated when built (small and dense: sparse input is densified).

    .. math::

        \min_x\ \tfrac12 x^\top P x + q^\top x \quad\text{s.t.}\quad
        G x \le h,\quad A x = b,\quad lb \le x \le ub

    Parameters
    ----------
    P : array_like or scipy.sparse matrix, shape (k, k)
        Symmetric positive semidefinite cost matrix (finite). Asymmetry up to
        :data:`SYMMETRY_TOLERANCE` is accepted and removed by symmetrising.
    q : array_like, shape (k,) or (k, 1)
        Cost vector (finite).
    G : array_like or scipy.sparse matrix, shape (r, k), optional
        Row matrix (finite). A 1-D ``G`` of length ``k`` is one row; zero rows
        (``r = 0``) mean no rows. Given together with ``h``.
    h : array_like, shape (r,) or (r, 1), optional
        Row right-hand sides: finite, or ``+inf`` for a row that never binds (such rows
        are kept in the problem, dropped before any backend, and get multiplier 0).
    lb, ub : array_like, shape (k,) or (k, 1), optional
        Bounds; entries may be ``-inf`` (``lb``) and ``+inf`` (``ub``), never NaN, with
        ``lb <= ub``.
    row_names : sequence of str, optional
        One distinct name per row of ``G`` (default ``row0, row1, ...``).
    var_names : sequence of str, optional
        One distinct name per variable (default ``x0, x1, ...``). Bounds are named
        ``lb[<var>]`` and ``ub[<var>]``.
    A : array_like or scipy.sparse matrix, shape (m_e, k), optional
        Equality rows ``A x = b`` (finite; keyword only, qpsolvers' name). A 1-D ``A`` of
        length ``k`` is one row. Given together with ``b``.
    b : array_like, shape (m_e,) or (m_e, 1), optional
        Equality right-hand sides (finite).
    eq_names : sequence of str, optional
        One distinct name per equality row (default ``eq0, eq1, ...``), distinct from the
        row names.

    Raises
    ------
    ShapeError
        Wrong shapes, non-real data, names of the wrong count.
    NonFiniteInputError
        NaN or inf in ``P``, ``q``, ``G``, ``A``, ``b``; NaN in ``h``, ``lb``, ``ub``.
    OutOfRangeError
        ``lb > ub``, ``lb = +inf``, ``ub = -inf`` or ``h = -inf`` somewhere.
    InvalidInputError
        ``P`` not symmetric or not positive semidefinite (up to tolerance); ``G``
        without ``h``, ``A`` without ``b``, or the converse; duplicate names.

    Notes
    -----
    The stored arrays are read-only float64 copies: the problem cannot change after
    validation. Sparse ``P``, ``G``, ``A`` are stored dense (:attr:`sparse_input` records
    that they came sparse; backends that take sparse matrices get them in CSC form).
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray | None = None
    h: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    row_names: tuple[str, ...] = ()
    var_names: tuple[str, ...] = ()
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    eq_names: tuple[str, ...] = ()
    _w: tuple[Any, ...] = field(default=(), init=False, repr=False, compare=False)
    _e: tuple[Any, ...] = field(default=(None, None), init=False, repr=False, compare=False)
    _k: int = field(default=0, init=False, repr=False, compare=False)
    _r: int = field(default=0, init=False, repr=False, compare=False)
    _me: int = field(default=0, init=False, repr=False, compare=False)
    _sparse: bool = field(default=False, init=False, repr=False, compare=False)

    def __init__(
        self,
        P: Any,
        q: Any,
        G: Any = None,
        h: Any = None,
        lb: Any = None,
        ub: Any = None,
        row_names: Sequence[str] = (),
        var_names: Sequence[str] = (),
        *,
        A: Any = None,
        b: Any = None,
        eq_names: Sequence[str] = (),
    ) -> None:
        qv = _array("q", q, 1, True, "a real vector of shape (k,)", column=True)
        k = qv.shape[0]
        if k == 0:
            raise ShapeError("q", q, "a non-empty real vector")
        sparse = _is_sparse(P) or _is_sparse(G) or _is_sparse(A)
        Pv = _array("P", P, 2, True, f"a real matrix of shape ({k}, {k})")
        if Pv.shape != (k, k):
            raise ShapeError("P", P, f"a real matrix of shape ({k}, {k})", f"got shape {Pv.shape}")
        Pv = _check_psd(P, Pv, k)
        if (G is None) != (h is None):
            given, missing = ("G", "h") if h is None else ("h", "G")
            raise InvalidInputError(
                missing, None, f"an array since {given} is given (rows are G x <= h, both or neither)"
            )
        if (A is None) != (b is None):
            given, missing = ("A", "b") if b is None else ("b", "A")
            raise InvalidInputError(
                missing, None, f"an array since {given} is given (equalities are A x = b, both or neither)"
            )
        Gv = hv = None
        if G is not None:
            Gv, hv = _rows("G", G, "h", h, k, finite_rhs=False)
            if hv is not None and -math.inf in hv.tolist():
                raise OutOfRangeError(
                    "h", h, "entries > -inf (a row G x <= -inf never holds; +inf for no row)"
                )
        r = 0 if Gv is None else Gv.shape[0]
        Av = bv = None
        if A is not None:
            Av, bv = _rows("A", A, "b", b, k, finite_rhs=True)
        me = 0 if Av is None else Av.shape[0]
        lbv = ubv = None
        if lb is not None:
            lbv = _array("lb", lb, 1, False, f"a real vector of shape ({k},)", column=True)
            if lbv.shape != (k,):
                raise ShapeError("lb", lb, f"a real vector of shape ({k},)", f"got shape {lbv.shape}")
            if math.inf in lbv.tolist():
                raise OutOfRangeError("lb", lb, "entries < +inf (use -inf for no lower bound)")
        if ub is not None:
            ubv = _array("ub", ub, 1, False, f"a real vector of shape ({k},)", column=True)
            if ubv.shape != (k,):
                raise ShapeError("ub", ub, f"a real vector of shape ({k},)", f"got shape {ubv.shape}")
            if -math.inf in ubv.tolist():
                raise OutOfRangeError("ub", ub, "entries > -inf (use +inf for no upper bound)")
        vnames = _names("var_names", var_names, k, "x")
        rnames = _names("row_names", row_names, r, "row")
        enames = _names("eq_names", eq_names, me, "eq")
        if me and r and set(enames) & set(rnames):
            dup = sorted(set(enames) & set(rnames))
            raise InvalidInputError("eq_names", eq_names, "names distinct from row_names",
                                    f"shared: {', '.join(dup)}")
        if lbv is not None and ubv is not None and any(a > b for a, b in zip(lbv.tolist(), ubv.tolist())):
            i = int(np.argmax(lbv > ubv))
            raise OutOfRangeError(
                "lb", lb, "lb <= ub entrywise",
                f"lb[{vnames[i]}] = {_fmt(lbv[i])} > ub[{vnames[i]}] = {_fmt(ubv[i])}",
            )
        d = self.__dict__
        d["P"] = Pv
        d["q"] = qv
        d["G"] = Gv
        d["h"] = hv
        d["lb"] = lbv
        d["ub"] = ubv
        d["row_names"] = rnames
        d["var_names"] = vnames
        d["A"] = Av
        d["b"] = bv
        d["eq_names"] = enames
        d["_w"] = (Pv, qv, Gv, hv, lbv, ubv)
        d["_e"] = (Av, bv)
        d["_k"] = k
        d["_r"] = r
        d["_me"] = me
        d["_sparse"] = sparse

    @classmethod
    def _trusted(
        cls,
        P: np.ndarray,
        q: np.ndarray,
        G: np.ndarray | None,
        h: np.ndarray | None,
        lb: np.ndarray | None,
        ub: np.ndarray | None,
        row_names: tuple[str, ...] = (),
        var_names: tuple[str, ...] = (),
        A: np.ndarray | None = None,
        b: np.ndarray | None = None,
        eq_names: tuple[str, ...] = (),
        copy: bool = True,
    ) -> QPProblem:
        """A problem from data the caller guarantees valid: no checks, read-only copies.

        The caller guarantees float64 arrays of the right shapes, finite (``h`` may hold
        ``+inf``), a symmetric PSD ``P`` and ``lb <= ub``. For the shield's control-loop
        path, which builds its data itself, and for the backends' prepared problems
        (``copy=False``: arrays the caller made and never writes again); anything else uses
        the constructor.
        """
        self = object.__new__(cls)
        k = q.shape[0]
        r = 0 if G is None else G.shape[0]
        me = 0 if A is None else A.shape[0]
        arrs = []
        for a in (P, q, G, h, lb, ub, A, b):
            if a is not None:
                if copy:
                    a = a.copy()
                a.setflags(write=False)
            arrs.append(a)
        if r == 0:
            arrs[2] = arrs[3] = None
        if me == 0:
            arrs[6] = arrs[7] = None
        d = self.__dict__
        d["P"], d["q"], d["G"], d["h"], d["lb"], d["ub"], d["A"], d["b"] = arrs
        d["row_names"] = row_names or _names("row_names", (), r, "row")
        d["var_names"] = var_names or _names("var_names", (), k, "x")
        d["eq_names"] = eq_names or _names("eq_names", (), me, "eq")
        d["_w"] = tuple(arrs[:6])
        d["_e"] = (arrs[6], arrs[7])
        d["_k"] = k
        d["_r"] = r
        d["_me"] = me
        d["_sparse"] = False
        return self


    # -- sizes and structure -------------------------------------------------------

    @property
    def k(self) -> int:
        """Number of variables."""
        return self._k

    @property
    def r(self) -> int:
        """Number of rows of ``G`` (0 without rows), those with ``h = +inf`` included."""
        return self._r

    @property
    def me(self) -> int:
        """Number of equality rows of ``A`` (0 without equalities)."""
        return self._me

    @property
    def sparse_input(self) -> bool:
        """Whether ``P``, ``G`` or ``A`` was given as a scipy.sparse matrix."""
        return self._sparse

    @cached_property
    def structure(self) -> QPStructure:
        """The structure signature ``(k, r, lb_finite, ub_finite, me)`` (see :class:`QPStructure`)."""
        _, _, _, _, lb, ub = self._w
        lbf = () if lb is None else tuple(bool(v) for v in np.isfinite(lb))
        ubf = () if ub is None else tuple(bool(v) for v in np.isfinite(ub))
        return QPStructure(self.k, self.r, lbf, ubf, self._me)

    @property
    def has_finite_bounds(self) -> bool:
        """Whether any entry of ``lb`` or ``ub`` is finite."""
        w = self._w
        if w[4] is None and w[5] is None:
            return False
        return self.structure.has_bounds

    @property
    def bound_names(self) -> tuple[str, ...]:
        """Names of the finite bounds, ``lb[<var>]`` then ``ub[<var>]``, in variable order."""
        s = self.structure
        out = [f"lb[{n}]" for n, f in zip(self.var_names, s.lb_finite) if f]
        out += [f"ub[{n}]" for n, f in zip(self.var_names, s.ub_finite) if f]
        return tuple(out)

    # -- evaluation ----------------------------------------------------------------

    def _x(self, x: Any) -> np.ndarray:
        arr = _array("x", x, 1, True, f"a real vector of shape ({self.k},)")
        if arr.shape != (self.k,):
            raise ShapeError("x", x, f"a real vector of shape ({self.k},)", f"got shape {arr.shape}")
        return arr

    def objective(self, x: Any) -> float:
        r"""Return :math:`\tfrac12 x^\top P x + q^\top x` at ``x`` (shape (k,)).

        Parameters
        ----------
        x : array_like, shape (k,)
            A point, finite (in the units of the problem's variables).

        Returns
        -------
        float
            NaN when the objective or the residual at ``x`` is not finite in float64.

        Raises
        ------
        ShapeError
            ``x`` not a real vector of shape (k,).
        NonFiniteInputError
            NaN or inf in ``x``.
        """
        return self._objective(self._x(x))

    def _objective(self, x: np.ndarray) -> float:
        return self._evaluate(x)[0]

    def residuals(self, x: Any) -> float:
        r"""Return the largest violation of the rows and bounds at ``x`` (0 if feasible).

        .. math::

            \max\bigl(0,\ \max_i (G x - h)_i,\ \max_l |A x - b|_l,\
                      \max_j (lb - x)_j,\ \max_j (x - ub)_j\bigr)

        Parameters
        ----------
        x : array_like, shape (k,)
            A point, finite (in the units of the problem's variables).

        Returns
        -------
        float
            Unscaled, in the units of ``h`` and of the bounds; NaN when the objective or the
            residual at ``x`` is not finite in float64.

        Raises
        ------
        ShapeError
            ``x`` not a real vector of shape (k,).
        NonFiniteInputError
            NaN or inf in ``x``.
        """
        return self._residual(self._x(x))

    def _residual(self, x: np.ndarray) -> float:
        """:meth:`residuals` without validation (NaN or inf in ``x`` gives NaN)."""
        return self._evaluate(x)[1]

    def _evaluate(self, x: np.ndarray) -> tuple[float, float]:
        """``(objective, residual)`` at ``x`` without validation; ``(nan, nan)`` unless finite.

        Plain Python floats for small problems (faster than numpy calls there). A NaN or
        inf in ``x`` always reaches the objective (``0 * inf`` is NaN), so the final
        finiteness test covers ``x`` too.
        """
        P, q, G, h, lb, ub = self._w
        xs = x.tolist()
        k = len(xs)
        if k == 2:
            (p00, p01), (_, p11) = P.tolist()
            x0, x1 = xs
            q0, q1 = q.tolist()
            obj = 0.5 * (p00 * x0 * x0 + 2.0 * p01 * x0 * x1 + p11 * x1 * x1) + q0 * x0 + q1 * x1
            res = 0.0
            if G is not None and h is not None:
                if G.shape[0] == 1:
                    ((g0, g1),) = G.tolist()
                    res = g0 * x0 + g1 * x1 - h.item()
                    if res < 0.0:
                        res = 0.0
                else:
                    res = max(0.0, *[g0 * x0 + g1 * x1 - hi for (g0, g1), hi in zip(G.tolist(), h.tolist())])
        else:
            if k == 1:
                x0 = xs[0]
                obj = 0.5 * P[0, 0].item() * x0 * x0 + q[0].item() * x0
            else:
                obj = float(0.5 * (x @ P @ x) + q @ x)
            res = 0.0
            if G is not None and h is not None:
                if G.size <= _SMALL:
                    _mul = operator.mul
                    res = max(res, *[sum(map(_mul, g, xs)) - hi for g, hi in zip(G.tolist(), h.tolist())])
                else:
                    res = max(res, (G @ x - h).max().item())
        if lb is not None:
            res = max(res, max(map(operator.sub, lb.tolist(), xs)))
        if ub is not None:
            res = max(res, max(map(operator.sub, xs, ub.tolist())))
        A, b = self._e
        if A is not None:
            res = max(res, float(np.abs(A @ x - b).max()))
        if not (_isfinite(obj) and _isfinite(res)):
            return math.nan, math.nan
        return obj, res

    def row_values(self, x: Any) -> np.ndarray:
        """Return :math:`G x - h` at ``x`` (shape (r,), <= 0 where the row holds).

        Parameters
        ----------
        x : array_like, shape (k,)
            A point, finite (in the units of the problem's variables).

        Returns
        -------
        ndarray, shape (r,)
            Empty without rows.

        Raises
        ------
        ShapeError
            ``x`` not a real vector of shape (k,).
        NonFiniteInputError
            NaN or inf in ``x``.
        """
        xv = self._x(x)
        G, h = self._w[2], self._w[3]
        if G is None:
            return np.zeros(0)
        return G @ xv - h

    def active_constraints(self, x: Any, tol: float = 1e-7) -> tuple[str, ...]:
        r"""Names of the rows and bounds active at ``x``.

        A row is active when :math:`(G x - h)_i \ge -\text{tol}\,\max(1, |h_i|)`;
        a finite bound when :math:`|x_j - b_j| \le \text{tol}\,\max(1, |b_j|)`.

        Parameters
        ----------
        x : array_like, shape (k,)
            A point, finite (in the units of the problem's variables).
        tol : float
            Relative activity tolerance, ``>= 0``, default 1e-7.

        Returns
        -------
        tuple of str
            Row names (violated rows included; never a row with ``h = +inf``), the equality
            names (always active), then ``lb[<var>]`` and ``ub[<var>]`` of the active bounds,
            in variable order.

        Raises
        ------
        ShapeError
            ``x`` not a real vector of shape (k,).
        NonFiniteInputError
            NaN or inf in ``x``.
        """
        xv = self._x(x)
        tol = float(tol) if isinstance(tol, (int, float)) and not isinstance(tol, bool) else tol
        if not isinstance(tol, float) or not tol >= 0.0 or tol == math.inf:
            raise OutOfRangeError("tol", tol, "a finite tolerance >= 0")
        _, _, G, h, lb, ub = self._w
        out: list[str] = []
        if G is not None and h is not None:
            g = G @ xv - h
            out += [n for n, gi, hi in zip(self.row_names, g, h)
                    if hi < math.inf and gi >= -tol * max(1.0, abs(hi))]
        out += list(self.eq_names)
        for bound, tag in ((lb, "lb"), (ub, "ub")):
            if bound is not None:
                out += [
                    f"{tag}[{n}]"
                    for n, xi, bi in zip(self.var_names, xv, bound)
                    if math.isfinite(bi) and abs(xi - bi) <= tol * max(1.0, abs(bi))
                ]
        return tuple(out)

    # -- conversion ----------------------------------------------------------------

    def to_qpsolvers(self) -> qpsolvers.Problem:
        """Return the problem as a new :class:`qpsolvers.Problem` (writable copies).

        Bounds whose entries are all infinite are passed as ``None``; rows with
        ``h = +inf`` are left out (so the row count can be smaller than :attr:`r`).
        """
        return self._to_qpsolvers(copy=True)

    def _to_qpsolvers(self, copy: bool, sparse: bool = False) -> qpsolvers.Problem:
        """``qpsolvers.Problem`` on copies (``copy=True``) or on the read-only arrays.

        Some backends (DAQP, quadprog: Cython memoryviews) fail on read-only arrays. With
        ``sparse``, ``P``, ``G`` and ``A`` are passed as CSC matrices (for the backends that
        take them, when the problem came sparse).
        """
        Problem = _QPSOLVERS_PROBLEM[0] if _QPSOLVERS_PROBLEM else _load_qpsolvers_problem()
        P, q, G, h, lb, ub = self._w
        A, b = self._e
        if lb is not None or ub is not None:
            s = self.structure
            if lb is not None and not any(s.lb_finite):
                lb = None
            if ub is not None and not any(s.ub_finite):
                ub = None
        if h is not None and math.inf in h.tolist():
            keep = h < math.inf
            G, h = (G[keep], h[keep]) if keep.any() else (None, None)
        if copy:
            P, q = P.copy(), q.copy()
            G, h = (None, None) if G is None else (G.copy(), h.copy())  # type: ignore[union-attr]
            A, b = (None, None) if A is None else (A.copy(), b.copy())  # type: ignore[union-attr]
            lb = None if lb is None else lb.copy()
            ub = None if ub is None else ub.copy()
        if sparse:
            import scipy.sparse as spa

            P = spa.csc_matrix(P)
            G = None if G is None else spa.csc_matrix(G)
            A = None if A is None else spa.csc_matrix(A)
        return Problem(P, q, G, h, A, b, lb=lb, ub=ub)

    # -- printing ------------------------------------------------------------------

    def describe(self) -> str:
        """Return a readable multi-line description: objective, each named row, bounds."""
        P, q, G, h, lb, ub = self._w
        names = self.var_names
        lines = [
            f"QPProblem: {self.k} variable{'s' if self.k != 1 else ''} ({', '.join(names)}), "
            f"{self.r} row{'s' if self.r != 1 else ''}, "
            + (f"{self.me} equalit{'ies' if self.me != 1 else 'y'}, " if self.me else "")
            + f"{len(self.bound_names)} finite bound{'s' if len(self.bound_names) != 1 else ''}",
            "minimise 1/2 x'Px + q'x with",
        ]
        for i, n in enumerate(names):
            lines.append(f"  P[{n}] = [{', '.join(_fmt(v) for v in P[i])}]   q[{n}] = {_fmt(q[i])}")
        if G is not None and h is not None:
            lines.append("subject to")
            width = max(len(n) for n in self.row_names)
            for n, gi, hi in zip(self.row_names, G, h):
                lines.append(f"  {n:<{width}} : {_linear(gi, names)} <= {_fmt(hi)}")
        A, b = self._e
        if A is not None and b is not None:
            lines.append("equalities")
            width = max(len(n) for n in self.eq_names)
            for n, ai, bi in zip(self.eq_names, A, b):
                lines.append(f"  {n:<{width}} : {_linear(ai, names)} = {_fmt(bi)}")
        lines.append("bounds")
        for j, n in enumerate(names):
            lo = -math.inf if lb is None else lb[j]
            hi = math.inf if ub is None else ub[j]
            if math.isinf(lo) and math.isinf(hi):
                lines.append(f"  {n} free")
            elif lo == hi:
                lines.append(f"  {n} = {_fmt(lo)}")
            elif math.isinf(lo):
                lines.append(f"  {n} <= {_fmt(hi)}")
            elif math.isinf(hi):
                lines.append(f"  {n} >= {_fmt(lo)}")
            else:
                lines.append(f"  {_fmt(lo)} <= {n} <= {_fmt(hi)}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.describe()

    def __repr__(self) -> str:
        eq = f" eqs={self.eq_names!r}" if self._me else ""
        return f"<QPProblem k={self.k} r={self.r} rows={self.row_names!r}{eq} bounds={self.bound_names!r}>"


def _linear(coeffs: np.ndarray, names: tuple[str, ...]) -> str:
    """Format ``a . x`` as ``+2 x0 - 1 x1`` (zero coefficients omitted)."""
    terms = [(c, n) for c, n in zip(coeffs, names) if c != 0.0]
    if not terms:
        return "0"
    out = []
    for i, (c, n) in enumerate(terms):
        sign = "-" if c < 0 else ("+" if i else "")
        out.append(f"{sign}{' ' if i else ''}{_fmt(abs(c))} {n}")
    return " ".join(out)


def _rows(mname: str, M: Any, vname: str, v: Any, k: int, finite_rhs: bool
          ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Validate a row block ``M x (<= or =) v``: ``(M, v)`` read-only, or ``(None, None)`` if empty."""
    Mv = _array(mname, M, (1, 2), True, f"a real matrix of shape (r, {k})")
    if Mv.ndim == 1:
        Mv = Mv.reshape(1, -1)
    if Mv.shape[1] != k:
        raise ShapeError(mname, M, f"a real matrix of shape (r, {k})", f"got shape {Mv.shape}")
    n = Mv.shape[0]
    vv = _array(vname, v, (0, 1), finite_rhs, f"a real vector of shape ({n},)", column=True)
    if vv.ndim == 0:
        vv = vv.reshape(1)
    if vv.shape != (n,):
        raise ShapeError(vname, v, f"a real vector of shape ({n},)", f"got shape {vv.shape}")
    if n == 0:
        return None, None
    return Mv, vv


_DEFAULT_NAMES: dict[tuple[str, int], tuple[str, ...]] = {}


def _names(argument: str, value: Any, n: int, prefix: str) -> tuple[str, ...]:
    if value is None or (type(value) is tuple and not value) or (type(value) is list and not value):
        if not n:
            return ()
        key = (prefix, n)
        names = _DEFAULT_NAMES.get(key)
        if names is None:
            names = _DEFAULT_NAMES.setdefault(key, tuple(f"{prefix}{i}" for i in range(n)))
        return names
    if type(value) is tuple and len(value) == n and all(type(v) is str and v for v in value) \
            and len(set(value)) == n:
        return value
    if isinstance(value, str) or not isinstance(value, (tuple, list)):
        raise ShapeError(argument, value, f"a sequence of {n} str")
    names = tuple(value)
    if len(names) != n or not all(isinstance(s, str) and s for s in names):
        raise ShapeError(argument, value, f"a sequence of {n} non-empty str", f"got {len(names)} items")
    if len(set(names)) != n:
        dup = sorted({s for s in names if names.count(s) > 1})
        raise InvalidInputError(argument, value, "distinct names", f"repeated: {', '.join(dup)}")
    return names


def _check_psd(raw: Any, P: np.ndarray, k: int) -> np.ndarray:
    """Return ``P`` symmetrised (read-only), or raise if it is not symmetric PSD up to tolerance."""
    if k <= 2:
        if k == 1:
            a = P[0, 0].item()
            scale = max(1.0, abs(a))
            asym, lam = 0.0, a
        else:
            (a, b1), (b2, c) = P.tolist()
            scale = max(1.0, abs(a), abs(b1), abs(b2), abs(c))
            asym = abs(b1 - b2)
            b = 0.5 * (b1 + b2)
            lam = 0.5 * (a + c) - math.hypot(0.5 * (a - c), b)
    else:
        scale = max(1.0, float(np.abs(P).max()))
        asym = float(np.abs(P - P.T).max())
        lam = math.nan  # computed below, after symmetrising
    if asym > SYMMETRY_TOLERANCE * scale:
        raise InvalidInputError(
            "P", raw, "a symmetric matrix",
            f"max |P - P^T| = {asym:.3g} > {SYMMETRY_TOLERANCE:g} * max(1, max|P|) = "
            f"{SYMMETRY_TOLERANCE * scale:.3g}",
        )
    if asym:
        P = 0.5 * (P + P.T)
        P.setflags(write=False)
    if k > 2:
        lam = float(np.linalg.eigvalsh(P)[0])
    if lam < -PSD_TOLERANCE * scale:
        raise InvalidInputError(
            "P", raw, "a positive semidefinite matrix", f"smallest eigenvalue {lam:.3g}"
        )
    return P


@dataclass(slots=True)
class QPSolution:
    r"""What a backend returns for one :class:`QPProblem`.

    Attributes
    ----------
    found : bool
        Whether ``x`` is a usable solution (``status.has_x`` and ``x`` is not None).
    x : ndarray or None
        Primal solution, shape (k,), finite; None when not found.
    status : Status
        Our status (mapped from the backend's own).
    backend : str
        Name of the backend that produced this solution.
    objective : float or None
        :math:`\tfrac12 x^\top P x + q^\top x` at ``x``.
    z : ndarray or None
        Row multipliers (shape (r,), >= 0) where the backend gives them.
    z_box : ndarray or None
        Bound multipliers (shape (k,), < 0 at an active lower bound, > 0 at an
        active upper bound) where the backend gives them.
    y : ndarray or None
        Equality multipliers (shape (m_e,), any sign) for a problem with equalities.
    iterations : int or None
        Backend iterations, when reported.
    setup_time, solve_time : float
        Seconds (``time.perf_counter``) spent building the backend's data and in the
        solver call.
    primal_residual : float or None
        :meth:`QPProblem.residuals` at ``x``.
    message : str
        Backend message (native status name, exception text).
    extras : dict
        Backend specific outputs (native status, re-setup counts, ...).
    """

    found: bool
    x: np.ndarray | None
    status: Status
    backend: str
    objective: float | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None
    iterations: int | None = None
    setup_time: float = 0.0
    solve_time: float = 0.0
    primal_residual: float | None = None
    message: str = ""
    extras: dict[str, Any] = field(default_factory=dict)
    y: np.ndarray | None = None


# the diagnosis has its own module (it needs QPProblem, defined above); re-exported here
from .infeasibility import diagnose_infeasibility  # noqa: E402

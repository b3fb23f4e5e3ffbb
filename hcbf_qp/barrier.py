r"""Symbolic barriers with automatic Lie derivatives and time-varying parameters.

A barrier :math:`B(x, p)` is written by the user as a Python function over
CasADi ``SX`` symbols: the state :math:`x` of a
:class:`~hcbf_qp.dynamics.ControlAffine` system and named parameters
:math:`p = (p_1, \dots, p_K)` such as the region centre ``x_h`` and radius
``alpha``. At construction, and only then, everything symbolic is compiled into
CasADi Functions:

.. math::

    B,\quad \frac{\partial B}{\partial x},\quad L_f B = \frac{\partial B}{\partial x} f(x),\quad
    L_g B = \frac{\partial B}{\partial x} g(x),\quad \frac{\partial B}{\partial p_k},\quad
    \frac{\partial B}{\partial t} = \sum_{k\ \text{varying}} \frac{\partial B}{\partial p_k}\,\dot p_k .

A moving region is first-class: every parameter is time-varying unless declared
``constant``, and the rate :math:`\dot p_k` of every time-varying parameter is
*required* at evaluation (never silently taken as zero), so that

.. math::

    \dot B = L_f B + L_g B\,u + \frac{\partial B}{\partial t}.

Evaluation paths
----------------
* :meth:`SymbolicBarrier.evaluate`: validated, one state; the compiled
  Function runs through ``casadi.Function.buffer()`` with preallocated numpy
  buffers (about 0.2-0.7 us for the call itself instead of 20-30 us).
* :meth:`SymbolicBarrier.fast`: the same buffers exposed for a control loop,
  no validation.
* :meth:`SymbolicBarrier.batch`: many states through ``Function.map`` over
  chunks of 2048 points, by default JIT-compiled with the system C compiler.

Piecewise barriers
------------------
``casadi.if_else`` on ``SX`` evaluates both branches, but combines them with
CasADi's ``if_else_zero`` (``c ? y : 0``), which discards a NaN or inf of the
untaken branch; SX differentiation keeps every derivative term of a branch
under its condition, so gradients are clean too (the tests check this at and
near the paper's boundary). What CasADi cannot clean is a singular quantity
computed *outside* the ``if_else`` and masked arithmetically (``c*a + (1-c)*b``)
or reused elsewhere. Use :func:`guard` on the singular argument
(``l_in = guard(l > 0, l, 1.0)``). Whatever happens, no NaN or inf leaves this
module: a non-finite result raises :class:`~hcbf_qp.errors.NumericalRangeError`
naming the quantity.

Constraint rows
---------------
Barriers answer a shield through one interface, :class:`RowSource`:
``rows(x, u_c, params, rates)`` returns :class:`ConstraintRow` objects
``a . u_b <= b`` in the correction :math:`u_b` (applied input
:math:`u = u_c + u_b`), with diagnostics. :class:`ZeroingBarrier` gives the
zeroing-CBF row, :class:`GrowthBarrier` the row of Definition 1 (the paper's
eqs. 2-4), :class:`hcbf_qp.region.RegionLaw` the paper's eq. 9.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from ._validate import as_array, as_float, as_float_list, check_choice
from .classk import Linear, as_class_k
from .dynamics import (
    ControlAffine,
    _as_sx,
    _as_system,
    _bind_arg,
    _bind_res,
    _Buffered,
    _call_user,
    _check_dim,
    _check_name,
    _check_symbols,
    _jit_options,
)
from .errors import (
    BarrierDefinitionError,
    CompilerNotAvailableError,
    InvalidInputError,
    NotACBFError,
    NumericalRangeError,
    RelativeDegreeError,
    ShapeError,
    UnknownNameError,
)

__all__ = [
    "BATCH_MODES",
    "BarrierBatch",
    "BarrierEval",
    "ConstraintRow",
    "FastEvaluator",
    "GrowthBarrier",
    "RowSource",
    "SymbolicBarrier",
    "ZeroingBarrier",
    "guard",
]

BatchMode = Literal["auto", "jit", "serial"]
BATCH_MODES: tuple[str, ...] = ("auto", "jit", "serial")
"""Batch evaluation modes: ``"jit"`` compiles the mapped Function to C (the
default through ``"auto"``, which falls back to ``"serial"`` when no C compiler
works); ``"serial"`` runs CasADi's virtual machine. CasADi's ``"thread"`` map
was slower than serial on the 2-core development machine and ``"openmp"`` is
not compiled into the pip wheel (see ``benchmarks/bench_barrier.py``)."""

_CHUNK = 2048
_RESERVED = frozenset({"x", "u", "t"})
_isfinite = math.isfinite


def guard(cond: Any, value: Any, safe: Any) -> Any:
    r"""Return ``value`` where ``cond`` holds and ``safe`` elsewhere (symbolic).

    Use it on the *argument* of a singular operation inside one branch of a
    piecewise barrier, so that the branch is finite where it is not taken.
    The paper's barrier, with :math:`l = \alpha^2 - s`:

    .. math::

        B = \begin{cases} s\,r^2,\ r = s / l_{in} & l > 0\\ s & l \le 0\end{cases},
        \qquad l_{in} = \operatorname{guard}(l > 0,\ l,\ 1).

    Parameters
    ----------
    cond : casadi.SX
        The branch condition.
    value, safe : casadi.SX or float
        The argument, and a harmless stand-in (e.g. 1 for a divisor).
    """
    return ca.if_else(cond, value, safe)


# ---------------------------------------------------------------------------
# parameter bookkeeping
# ---------------------------------------------------------------------------


def _param_spec(
    params: Any, constant: Any, reserved: frozenset[str] = _RESERVED
) -> tuple[dict[str, int], frozenset[str]]:
    """Validate ``params`` (name -> dim) and ``constant`` (names)."""
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise BarrierDefinitionError(
            "params", params, "a mapping name -> dimension, e.g. {'x_h': 2, 'alpha': 1}"
        )
    spec: dict[str, int] = {}
    for k, v in params.items():
        _check_name("params", k)
        if k in reserved:
            raise BarrierDefinitionError(
                "params", k, "a parameter name other than " + ", ".join(sorted(reserved))
            )
        spec[k] = _check_dim(f"params[{k!r}]", v)
    if isinstance(constant, str):
        constant = (constant,)
    try:
        const = frozenset(constant)
    except TypeError as exc:
        raise BarrierDefinitionError("constant", constant, "an iterable of parameter names") from exc
    for k in const:
        if k not in spec:
            raise UnknownNameError(
                "constant", k, "one of the parameters " + (", ".join(map(repr, spec)) or "(none)")
            )
    return spec, const


def _vals(argument: str, value: Any, dim: int) -> list[float]:
    """A parameter value (or rate) as a list of ``dim`` floats."""
    t = type(value)
    if dim == 1 and (t is float or t is int or isinstance(value, (np.floating, np.integer))):
        return [as_float(argument, value)]
    if dim == 1 and isinstance(value, np.ndarray) and value.ndim == 0:
        return [as_float(argument, value)]
    return as_float_list(argument, value, dim)


def _check_keys(argument: str, given: Mapping[str, Any], allowed: Mapping[str, int], what: str) -> None:
    for k in given:
        if k not in allowed:
            raise UnknownNameError(
                argument, k, f"one of {what}: " + (", ".join(map(repr, allowed)) or "(none)")
            )


def _missing(argument: str, given: Mapping[str, Any], required: Iterable[str], expected: str,
             hint: str = "") -> None:
    """Raise :class:`InvalidInputError` naming the keys of ``required`` absent from ``given``."""
    missing = [k for k in required if k not in given]
    if missing:
        found = "missing " + ", ".join(map(repr, missing)) + hint
        raise InvalidInputError(argument, sorted(given), expected, found)


def _as_mapping(argument: str, value: Any) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ShapeError(argument, value, "a mapping name -> value")
    return value


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------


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


@dataclass(frozen=True, slots=True)
class ConstraintRow:
    r"""One linear constraint :math:`a\,u_b \le b` on the correction :math:`u_b`.

    Attributes
    ----------
    a : ndarray, shape (m,)
    b : float
        Both finite.
    name : str
        The barrier's name (for infeasibility reports).
    value : float
        The barrier value at the state (:math:`h` or :math:`B`).
    info : dict
        Diagnostics (the Lie derivatives, rates, gains, scaling).
    """

    a: np.ndarray
    b: float
    name: str
    value: float
    info: dict[str, Any]

    def residual(self, u_b: Any) -> float:
        r""":math:`a\,u_b - b` (``<= 0`` when the row holds).

        Parameters
        ----------
        u_b : array_like, shape (m,)
            A correction (the applied input is :math:`u_c + u_b`), finite.

        Returns
        -------
        float
            In the units of ``b``.
        """
        uu = as_float_list("u_b", u_b, self.a.shape[0])
        acc = -self.b
        for ak, uk in zip(self.a.tolist(), uu):
            acc += ak * uk
        return acc

    def min_norm(self) -> np.ndarray:
        r"""The closed form of :math:`\min \|u_b\|^2` subject to this row alone.

        .. math::

            u_b = \begin{cases} \dfrac{b}{a a^\top}\,a^\top & b < 0\\ 0 & b \ge 0\end{cases}

        Raises
        ------
        NotACBFError
            ``b < 0`` with ``a = 0``: no correction satisfies the row.
        """
        if not self.b < 0.0:
            return np.zeros(self.a.shape[0])
        a = self.a.tolist()
        big = max(abs(v) for v in a)
        if big == 0.0:
            raise NotACBFError(f"row {self.name!r}: a = 0 but b = {self.b!r} < 0; no correction satisfies it")
        an = [v / big for v in a]  # rescaled: no under/overflow in a.a
        nn = 0.0
        for v in an:
            nn += v * v
        c = (self.b / nn) / big
        out = np.array([c * v for v in an])
        if not np.isfinite(out).all():
            raise NumericalRangeError("u_b", f"row {self.name!r}: a is too close to zero for this b")
        return out


@runtime_checkable
class RowSource(Protocol):
    """What a shield needs from a barrier: its name, input size, parameters and rows."""

    name: str
    m: int

    @property
    def parameters(self) -> Mapping[str, int]:
        """Parameter names and dimensions that :meth:`rows` expects in ``params``."""
        ...

    def rows(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> tuple[ConstraintRow, ...]:
        """The constraint rows ``a . u_b <= b`` at state ``x`` for the nominal input ``u_c``.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        u_c : array_like, shape (m,)
            The nominal input; the rows constrain the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every name of :attr:`parameters`.
        rates : mapping of str to array_like, optional
            The rates of the time-varying parameters (a missing rate is an error, never
            taken as zero).

        Returns
        -------
        tuple of ConstraintRow
            As many rows as the source has (``n_rows``, default 1).
        """
        ...


# ---------------------------------------------------------------------------
# the compiled barrier
# ---------------------------------------------------------------------------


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


class SymbolicBarrier:
    r"""A barrier :math:`B(x, p)` defined symbolically, compiled once.

    Parameters
    ----------
    fn : callable
        ``fn(x, **params) -> casadi.SX`` (a scalar). ``x`` is the system's
        state symbol (an ``SX`` column of length n); every parameter is passed
        by keyword as an ``SX`` symbol of its dimension (a scalar ``SX`` for
        dimension 1). Use CasADi operations (``ca.sumsqr``, ``ca.if_else``,
        ``ca.cos``, ...) and :func:`guard` for singular branches.
    dynamics : ControlAffine
        The system whose :math:`f`, :math:`g` form the Lie derivatives.
    params : mapping of str to int, optional
        Parameter names and dimensions, in order, e.g. ``{"x_h": 2, "alpha": 1}``.
        Names are identifiers other than ``x``, ``u``, ``t``.
    constant : iterable of str
        Parameters that do not vary in time: they take no rate and do not
        enter :math:`\partial B/\partial t`. Every other parameter is
        time-varying and its rate is required at evaluation.
    name : str
        Used in messages, rows and generated code.

    Attributes
    ----------
    name : str
    dynamics : ControlAffine
    n, m : int
        State and input dimensions.
    parameters : dict of str to int
        Parameter names and dimensions.
    constant : frozenset of str
    varying : tuple of str
        The time-varying parameters (rates required), in order.
    expr : casadi.SX
        The expression :math:`B`; ``symbols`` maps ``"x"`` and the parameter
        names to their symbols, ``rate_symbols`` the varying names to the
        symbols of their rates.
    functions : dict of str to casadi.Function
        ``"B"``, ``"dB_dx"``, ``"LfB"``, ``"LgB"``, ``"dB_d<name>"`` for each
        parameter (inputs ``x`` and the parameters), and ``"dB_dt"`` (inputs
        ``x``, the parameters, then ``<name>_dot`` for each varying one). For
        inspection and code generation; evaluation uses one packed Function
        (``step_function``) through bound buffers.

    Raises
    ------
    BarrierDefinitionError
        ``fn`` fails on the symbols, does not return a scalar, uses symbols
        other than ``x`` and the parameters, or does not depend on ``x``; a bad
        parameter name or dimension.
    UnknownNameError
        A ``constant`` name that is not a parameter.

    Examples
    --------
    A disc of radius ``alpha`` around a moving ``x_h`` as a zeroing barrier
    :math:`h = \alpha^2 - \|x - x_h\|^2`:

    >>> import casadi as ca
    >>> from hcbf_qp import dynamics
    >>> h = SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x - x_h),
    ...                     dynamics.single_integrator(2), {"x_h": 2, "alpha": 1}, name="disc")
    >>> ev = h.evaluate([0.5, 0.0], {"x_h": [0.0, 0.0], "alpha": 1.0},
    ...                 rates={"x_h": [1.0, 0.0], "alpha": 0.0})
    >>> ev.B, ev.LgB.tolist(), ev.dB_dt
    (0.75, [-1.0, -0.0], 1.0)
    """

    def __init__(
        self,
        fn: Callable[..., Any],
        dynamics: ControlAffine,
        params: Mapping[str, int] | None = None,
        *,
        constant: Iterable[str] = (),
        name: str = "B",
    ) -> None:
        sys = _as_system("dynamics", dynamics)
        self.name = _check_name("name", name)
        spec, const = _param_spec(params, constant)
        self.dynamics = sys
        self.n = sys.n
        self.m = sys.m
        self.parameters = dict(spec)
        self.constant = const
        self.varying = tuple(k for k in spec if k not in const)
        for k in self.varying:  # the rate of k is named k_dot (issue 16: was a raw CasADi RuntimeError)
            if f"{k}_dot" in spec:
                raise BarrierDefinitionError(
                    "params", f"{k}_dot", f"a name other than {k}_dot (the rate of {k!r} is named so)"
                )
        x = sys.x
        syms = {k: ca.SX.sym(k, d) for k, d in spec.items()}
        expr = _as_sx("fn", _call_user("fn", fn, x, **syms), 1, 1)
        hint = "the state x and the parameters " + (", ".join(spec) or "(none)")
        _check_symbols("fn", fn, [expr], [x, *syms.values()], hint + " (use the symbols passed in)")
        if not ca.depends_on(expr, x):
            raise BarrierDefinitionError(
                "fn", fn, "a barrier that depends on the state x", "L_g B = 0 everywhere"
            )
        self.expr = expr
        self.symbols = {"x": x, **syms}
        rsyms = {k: ca.SX.sym(f"{k}_dot", spec[k]) for k in self.varying}
        self.rate_symbols = rsyms
        self._build(expr, x, syms, rsyms, sys)
        self._batch: dict[str, tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.batch_info: dict[str, Any] = {}

    # -- compilation (construction only) ------------------------------------

    def _build(
        self, expr: Any, x: Any, syms: dict[str, Any], rsyms: dict[str, Any], sys: ControlAffine
    ) -> None:
        n, m = self.n, self.m
        plist = list(syms.values())
        p = ca.vertcat(*plist) if plist else ca.SX(0, 1)
        dBdx = ca.densify(ca.jacobian(expr, x))
        LfB = ca.densify(dBdx @ sys.f_sym)
        LgB = ca.densify(dBdx @ sys.g_sym)
        grads = {k: ca.densify(ca.jacobian(expr, s)) for k, s in syms.items()}
        dBdt = ca.SX(0)
        for k, r in rsyms.items():
            dBdt = dBdt + grads[k] @ r
        dBdt = ca.densify(dBdt)
        dBdp = ca.horzcat(*grads.values()) if grads else ca.SX(1, 0)
        rlist = list(rsyms.values())
        pd = ca.vertcat(*rlist) if rlist else ca.SX(0, 1)
        z = ca.vertcat(x, p, pd)
        out = ca.densify(ca.vertcat(expr, dBdx.T, LfB, LgB.T, dBdp.T, dBdt))
        self.step_function = ca.Function(f"{self.name}_step", [z], [out], ["z"], ["packed"])
        names_in = ["x", *syms]
        ins = [x, *plist]
        fns = {
            "B": ca.Function(f"{self.name}_B", ins, [expr], names_in, ["B"]),
            "dB_dx": ca.Function(f"{self.name}_dB_dx", ins, [dBdx], names_in, ["dB_dx"]),
            "LfB": ca.Function(f"{self.name}_LfB", ins, [LfB], names_in, ["LfB"]),
            "LgB": ca.Function(f"{self.name}_LgB", ins, [LgB], names_in, ["LgB"]),
        }
        for k, gk in grads.items():
            fns[f"dB_d{k}"] = ca.Function(f"{self.name}_dB_d{k}", ins, [gk], names_in, [f"dB_d{k}"])
        fns["dB_dt"] = ca.Function(
            f"{self.name}_dB_dt", ins + rlist, [dBdt], names_in + [f"{k}_dot" for k in rsyms], ["dB_dt"]
        )
        self.functions = fns
        # layout
        P = int(p.shape[0])
        off = n
        p_in: dict[str, slice] = {}
        for k, d in self.parameters.items():
            p_in[k] = slice(off, off + d)
            off += d
        r_in: dict[str, slice] = {}
        for k in self.varying:
            d = self.parameters[k]
            r_in[k] = slice(off, off + d)
            off += d
        o = 1 + n + 1 + m
        p_out: dict[str, slice] = {}
        for k, d in self.parameters.items():
            p_out[k] = slice(o, o + d)
            o += d
        self._layout = _Layout(
            n=n,
            m=m,
            P=P,
            p_in=p_in,
            r_in=r_in,
            o_dx=slice(1, 1 + n),
            o_lg=slice(2 + n, 2 + n + m),
            p_out=p_out,
            nz=off,
            nout=o + 1,
        )
        self._ev = FastEvaluator(self.step_function, self._layout)

    def fast(self) -> FastEvaluator:
        """A new :class:`FastEvaluator` with its own bound buffers (for a control loop or a thread)."""
        return FastEvaluator(self.step_function, self._layout)

    # -- per-step evaluation ------------------------------------------------

    def _pack(self, x: Any, params: Any, rates: Any, need_rates: bool) -> list[float]:
        spec = self.parameters
        vals = as_float_list("x", x, self.n)
        pm = _as_mapping("params", params)
        if len(pm) != len(spec) or any(k not in pm for k in spec):
            _check_keys("params", pm, spec, f"the parameters of barrier {self.name!r}")
            expected = f"a value for every parameter of barrier {self.name!r}: " + ", ".join(spec)
            _missing("params", pm, spec, expected)
        for k, d in spec.items():
            vals += _vals(f"params[{k!r}]", pm[k], d)
        rm = _as_mapping("rates", rates)
        if need_rates:
            if len(rm) != len(self.varying) or any(k not in rm for k in self.varying):
                self._rate_error(rm)
            for k in self.varying:
                vals += _vals(f"rates[{k!r}]", rm[k], spec[k])
        else:
            if rm:
                self._rate_error(rm, missing_ok=True)
            vals += [0.0] * (self._layout.nz - len(vals))
        return vals

    def _rate_error(self, rm: Mapping[str, Any], missing_ok: bool = False) -> None:
        for k in rm:
            if k in self.constant:
                raise InvalidInputError(
                    "rates",
                    k,
                    "rates only of the time-varying parameters: " + (", ".join(self.varying) or "(none)"),
                    f"{k!r} is declared constant",
                )
            if k not in self.parameters:
                raise UnknownNameError(
                    "rates", k, "one of the time-varying parameters: " + (", ".join(self.varying) or "(none)")
                )
        if missing_ok:
            return
        _missing(
            "rates",
            rm,
            self.varying,
            f"a rate for every time-varying parameter of barrier {self.name!r}: " + ", ".join(self.varying),
            " (declare it constant if it does not vary)",
        )

    def _run(self, vals: list[float]) -> list[float]:
        ev = self._ev
        ev.z[:] = vals
        ev()
        o: list[float] = ev.out.tolist()
        if not _isfinite(sum(o)):
            self._check_finite(np.asarray(o)[None, :])
        return o

    def _check_finite(self, packed: np.ndarray) -> None:
        bad = ~np.isfinite(packed)
        if not bad.any():
            return
        row, col = (int(v[0]) for v in np.nonzero(bad))
        L = self._layout
        if col == 0:
            what = "B"
        elif col < L.o_dx.stop:
            what = "dB/dx"
        elif col == L.o_dx.stop:
            what = "L_f B"
        elif col < L.o_lg.stop:
            what = "L_g B"
        elif col == L.nout - 1:
            what = "dB/dt"
        else:
            what = next((f"dB/d{k}" for k, sl in L.p_out.items() if sl.start <= col < sl.stop), "dB/dp")
        where = f" at state {row}" if packed.shape[0] > 1 else ""
        raise NumericalRangeError(
            f"{what} of barrier {self.name!r}",
            f"NaN or inf{where} (a singular point, an overflow, or a NaN of an if_else branch "
            "computed outside the if_else: see hcbf_qp.barrier.guard)",
        )

    def evaluate(
        self, x: Any, params: Mapping[str, Any] | None = None, rates: Mapping[str, Any] | None = None
    ) -> BarrierEval:
        r"""Evaluate :math:`B` and all its derivatives at one state.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        params : mapping of str to array_like
            A value for every parameter (a float or a length-1 vector for
            dimension 1).
        rates : mapping of str to array_like
            :math:`\dot p_k` for every time-varying parameter, and only those.

        Returns
        -------
        BarrierEval

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed value or rate (the message names it).
        NumericalRangeError
            A result is NaN or inf at this state.
        """
        o = self._run(self._pack(x, params, rates, True))
        return self._result(o)

    def value(self, x: Any, params: Mapping[str, Any] | None = None) -> float:
        """:math:`B(x, p)` alone (no rates needed).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state.
        params : mapping of str to array_like, optional
            A value for every parameter (a float or a length-1 vector for dimension 1);
            may be omitted only when the barrier has none.

        Returns
        -------
        float

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed value; any rate given.
        NumericalRangeError
            A result is NaN or inf at this state.
        """
        return self._run(self._pack(x, params, None, False))[0]

    def _result(self, o: list[float]) -> BarrierEval:
        L = self._layout
        arr = np.array(o)
        return BarrierEval(
            B=o[0],
            dB_dx=arr[L.o_dx],
            LfB=o[L.o_dx.stop],
            LgB=arr[L.o_lg],
            dB_dp={k: arr[sl] for k, sl in L.p_out.items()},
            dB_dt=o[-1],
        )

    # -- batch evaluation ---------------------------------------------------

    def _batch_function(self, mode: str) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray]:
        """The mapped Function for ``mode`` (built on first use, then cached), bound to its buffers.

        Returns ``(buffer, trigger, Z, Xpad, flag)``. Input 0 (the states) is
        bound per chunk straight to the caller's array (``Xpad`` for the last,
        partial chunk); input 1 is ``Z`` (chunk, nz - n), the parameters and
        rates. Output 1, bound to ``flag`` (1,), is the sum of every output of
        the chunk (a ``reduce_out`` of the map): finite iff they all are,
        barring an overflow of the sum, which the caller then resolves.
        """
        if mode == "auto":
            if "auto" not in self._batch:
                try:
                    self._batch["auto"] = self._batch_function("jit")
                    self.batch_info["auto"] = "jit"
                except CompilerNotAvailableError as exc:  # no working C compiler: CasADi's VM
                    self._batch["auto"] = self._batch_function("serial")
                    self.batch_info["auto"] = "serial"
                    self.batch_info["jit_error"] = str(exc.__cause__)
            return self._batch["auto"]
        if mode in self._batch:
            return self._batch[mode]
        n, nz = self.n, self._layout.nz
        xs = ca.SX.sym("x", n)
        zs = ca.SX.sym("z", nz - n)
        packed = self.step_function(ca.vertcat(xs, zs))
        F = ca.Function(f"{self.name}_point", [xs, zs], [packed, ca.sum1(packed)])
        fmap = F.map(f"{self.name}_map", "serial", _CHUNK, [], [1])
        if mode == "jit":
            Xs = ca.MX.sym("X", n, _CHUNK)
            Zs = ca.MX.sym("Z", nz - n, _CHUNK)
            outs: Any = fmap(Xs, Zs)
            try:
                fm = ca.Function(f"{self.name}_batch", [Xs, Zs], list(outs), _jit_options())
            except RuntimeError as exc:  # no working C compiler
                raise CompilerNotAvailableError(
                    "batch evaluation with mode='jit'", "put gcc on PATH (or set $CC), or use mode='serial'"
                ) from exc
        else:
            fm = fmap
        Z = np.zeros((_CHUNK, nz - n))
        Xpad = np.zeros((_CHUNK, n))
        flag = np.zeros(1)
        buf, trigger = fm.buffer()
        _bind_arg(buf, 1, Z)
        _bind_res(buf, 1, flag)
        entry = (buf, trigger, Z, Xpad, flag)
        self._batch[mode] = entry
        return entry

    @property
    def packed_width(self) -> int:
        """Number of columns of :attr:`BarrierBatch.packed` (for the ``out`` argument of :meth:`batch`)."""
        return self._layout.nout

    def batch(
        self,
        x: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
        *,
        mode: BatchMode = "auto",
        out: np.ndarray | None = None,
    ) -> BarrierBatch:
        r"""Evaluate :math:`B` and its derivatives at N states.

        Parameters
        ----------
        x : array_like, shape (N, n)
            The states.
        params : mapping of str to array_like
            Each value of shape (N, dim) or (dim,) (shared by all states); for
            dimension 1 also (N,) or a float.
        rates : mapping of str to array_like
            Rates of the time-varying parameters, same shapes.
        mode : {"auto", "jit", "serial"}
            ``"auto"`` (default) JIT-compiles the mapped Function with the
            system C compiler on the first call (about 0.1 s, once per
            barrier) and falls back to ``"serial"`` if that fails
            (``batch_info`` records which). See :data:`BATCH_MODES`.
        out : ndarray, shape (N, packed_width), optional
            A C-contiguous float64 array to write the results into (reuse it
            across calls to avoid allocating, and first touching, fresh memory).

        Returns
        -------
        BarrierBatch
            Equal to :meth:`evaluate` state by state (the tests check it
            bit for bit).

        Raises
        ------
        NumericalRangeError
            A result is NaN or inf; the message names the quantity and the state.
        CompilerNotAvailableError
            ``mode="jit"`` and no C compiler works.

        Notes
        -----
        The mapped Function takes chunks of 2048 states in CasADi's
        column-major layout, which is the memory of a C-ordered (2048, k)
        numpy array: the states are bound in place (no copy), per-state
        parameters are copied into a bound chunk buffer (shared ones once per
        call), the outputs are written in place into the result, and a reduced
        sum output of the map flags a non-finite value at no extra cost. Not
        thread-safe.
        """
        check_choice("mode", mode, BATCH_MODES)
        L = self._layout
        X = as_array("x", x, (None, self.n))
        N = X.shape[0]
        pm = _as_mapping("params", params)
        rm = _as_mapping("rates", rates)
        _check_keys("params", pm, self.parameters, f"the parameters of barrier {self.name!r}")
        cols: list[tuple[slice, np.ndarray]] = [(slice(0, self.n), X)]
        for k, d in self.parameters.items():
            if k not in pm:
                raise InvalidInputError(
                    "params",
                    sorted(pm),
                    "a value for every parameter: " + ", ".join(self.parameters),
                    f"missing {k!r}",
                )
            cols.append((L.p_in[k], _batch_values(f"params[{k!r}]", pm[k], N, d)))
        if len(rm) != len(self.varying) or any(k not in rm for k in self.varying):
            self._rate_error(rm)
        for k in self.varying:
            cols.append((L.r_in[k], _batch_values(f"rates[{k!r}]", rm[k], N, self.parameters[k])))
        if out is None:
            res = np.empty((N, L.nout))
        else:
            res = out
            if (
                not isinstance(out, np.ndarray)
                or out.shape != (N, L.nout)
                or out.dtype != np.float64
                or not out.flags.c_contiguous
                or not out.flags.writeable
            ):
                raise ShapeError(
                    "out", out, f"a writeable C-contiguous float64 array of shape ({N}, {L.nout})"
                )
        buf, trigger, Z, Xpad, flag = self._batch_function(mode)
        n = self.n
        if not X.flags.c_contiguous:
            X = np.ascontiguousarray(X)
        varying_cols = []
        for sl, arr in cols[1:]:
            zsl = slice(sl.start - n, sl.stop - n)
            if arr.shape[0] == N and N > 1:
                varying_cols.append((zsl, arr))
            else:
                Z[:, zsl] = arr  # shared by every state: written once
        tail = None
        bad = False
        for k0 in range(0, N, _CHUNK):
            k1 = min(N, k0 + _CHUNK)
            r = k1 - k0
            for zsl, arr in varying_cols:
                Z[:r, zsl] = arr[k0:k1]
            if r == _CHUNK:
                _bind_arg(buf, 0, X[k0:k1])
                _bind_res(buf, 0, res[k0:k1])
                trigger()
            else:  # pad with copies of the last state (finite, discarded)
                Xpad[:r] = X[k0:k1]
                Xpad[r:] = X[k1 - 1]
                for zsl, _ in varying_cols:
                    Z[r:, zsl] = Z[r - 1, zsl]
                if tail is None:
                    tail = np.empty((_CHUNK, L.nout))
                _bind_arg(buf, 0, Xpad)
                _bind_res(buf, 0, tail)
                trigger()
                res[k0:k1] = tail[:r]
            if not _isfinite(flag[0]):
                bad = True
        if bad:
            self._check_finite(res)
        return BarrierBatch(
            B=res[:, 0],
            dB_dx=res[:, L.o_dx],
            LfB=res[:, L.o_dx.stop],
            LgB=res[:, L.o_lg],
            dB_dp={k: res[:, sl] for k, sl in L.p_out.items()},
            dB_dt=res[:, -1],
            packed=res,
        )

    def __repr__(self) -> str:
        return (
            f"SymbolicBarrier(name={self.name!r}, n={self.n}, m={self.m}, "
            f"parameters={self.parameters!r}, constant={sorted(self.constant)!r})"
        )


def _batch_values(argument: str, value: Any, N: int, dim: int) -> np.ndarray:
    """A batch parameter as an (N, dim) or (1, dim) float64 array."""
    nd = np.ndim(value)
    if nd == 0:
        if dim != 1:
            raise ShapeError(argument, value, f"shape (N, {dim}) or ({dim},)")
        return np.array([[as_float(argument, value)]])
    if nd == 1:
        arr = as_array(argument, value, (None,))
        if dim == 1 and arr.shape[0] == N:
            return arr[:, None]
        if arr.shape[0] != dim:
            raise ShapeError(argument, value, f"shape ({N}, {dim}) or ({dim},)", f"got {arr.shape}")
        return arr[None, :]
    return as_array(argument, value, (N, dim))


# ---------------------------------------------------------------------------
# rows
# ---------------------------------------------------------------------------


def _float_vals(v: Any, dim: int) -> list[float]:
    """A parameter value of dimension ``dim`` as plain floats; TypeError/ValueError otherwise."""
    t = type(v)
    if t is float:
        if dim != 1:
            raise ValueError
        return [v]
    if t is list or t is tuple:
        if len(v) != dim:
            raise ValueError
        for e in v:
            if type(e) is not float:
                raise TypeError
        return list(v)
    if t is np.ndarray and v.dtype.kind == "f" and v.size == dim:
        return v.ravel().tolist()
    raise TypeError


class _FastRow:
    """Float fast path shared by the zeroing and growth rows: pack, trigger, read.

    Anything unusual (a missing or extra name, a wrong length, a non-float, a non-finite
    result) raises ``KeyError``/``TypeError``/``ValueError`` for the caller to take the
    validating path, which raises the typed error.
    """

    __slots__ = ("_ev", "_o_lf", "_o_lg", "_pdims", "_rdims")

    def __init__(self, barrier: SymbolicBarrier) -> None:
        self._ev = barrier.fast()
        self._pdims = tuple(barrier.parameters.items())
        self._rdims = tuple((k, barrier.parameters[k]) for k in barrier.varying)
        n, m = barrier.n, barrier.m
        self._o_lf = 1 + n
        self._o_lg = slice(2 + n, 2 + n + m)

    def terms(self, x: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]) -> list[float]:
        if len(params) != len(self._pdims) or len(rates) != len(self._rdims):
            raise KeyError
        vals = list(x)
        for k, d in self._pdims:
            vals += _float_vals(params[k], d)
        for k, d in self._rdims:
            vals += _float_vals(rates[k], d)
        ev = self._ev
        ev.z[:] = vals  # ValueError on a wrong state length
        ev()
        o: list[float] = ev.out.tolist()
        if not _isfinite(sum(o)):
            raise ValueError
        return o


def _dot(a: list[float], b: list[float]) -> float:
    acc = 0.0
    for ak, bk in zip(a, b):
        acc += ak * bk
    return acc


_RELATIVE_DEGREE: weakref.WeakKeyDictionary[Any, tuple[int, str]] = weakref.WeakKeyDictionary()


def _check_first_order(barrier: Any, row: str) -> None:
    """Refuse a first-order row on a barrier whose ``L_g B`` vanishes identically (issue 16).

    Decided once per barrier (cached on it) by :func:`hcbf_qp.reldeg.relative_degree`.
    """
    if not isinstance(barrier, SymbolicBarrier):
        return
    r = _RELATIVE_DEGREE.get(barrier)
    if r is None:
        from .reldeg import relative_degree

        sys = barrier.dynamics
        syms = [v for k, v in barrier.symbols.items() if k != "x"]
        r = relative_degree(barrier.expr, sys.x, sys.f_sym, sys.g_sym, syms)[:2]
        _RELATIVE_DEGREE[barrier] = r
    if r[0] != 1:
        deg = f"relative degree {r[0]}" if r[0] else f"no input in its first {barrier.n} derivatives"
        raise RelativeDegreeError(
            "barrier",
            barrier.name,
            "a barrier whose L_g B is not identically zero for a first-order row",
            f"L_g B = 0 identically ({r[1]}) on system {barrier.dynamics.name!r}: {deg}; "
            f"a {row} would never correct anything. Use hcbf_qp.hocbf.HighOrderBarrier(barrier)"
            + (f" (order {r[0]})" if r[0] else ""),
        )


class _BarrierRows:
    """What the zeroing and growth rows share: the compiled barrier, its name, its parameters."""

    barrier: SymbolicBarrier
    name: str
    m: int

    def _bind(self, barrier: SymbolicBarrier, name: str | None) -> None:
        if not isinstance(barrier, SymbolicBarrier):
            raise ShapeError("barrier", barrier, "a hcbf_qp.barrier.SymbolicBarrier")
        _check_first_order(barrier, type(self).__name__)
        self.barrier = barrier
        self.name = barrier.name if name is None else _check_name("name", name)
        self.m = barrier.m
        self._fast = _FastRow(barrier)

    @property
    def parameters(self) -> Mapping[str, int]:
        """The barrier's parameters (name -> dimension)."""
        return self.barrier.parameters

    @property
    def rate_names(self) -> tuple[str, ...]:
        """The time-varying parameters, whose rates :meth:`rows` needs."""
        return tuple(self.barrier.varying)

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        """The row at ``x`` (each subclass)."""
        raise NotImplementedError

    def rows(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> tuple[ConstraintRow, ...]:
        r"""``(row(...),)``: the :class:`RowSource` interface.

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every parameter of the barrier (a float or a length-1 vector for
            dimension 1); may be omitted only when the barrier has none.
        rates : mapping of str to array_like, optional
            :math:`\dot p_k` for every time-varying parameter, and only those (constant
            ones take no rate); may be omitted only when none varies.

        Returns
        -------
        tuple of ConstraintRow
            The one row of :meth:`row`.
        """
        return (self.row(x, u_c, params, rates),)


class ZeroingBarrier(_BarrierRows):
    r"""A zeroing barrier :math:`h(x, p) \ge 0` with the condition :math:`\dot h \ge -\gamma h`.

    With :math:`u = u_c + u_b`,
    :math:`\dot h = L_f h + L_g h\,(u_c + u_b) + \frac{\partial h}{\partial p}\dot p`, so the
    condition is the row

    .. math::

        -L_g h\; u_b \;\le\; L_f h + L_g h\, u_c + \frac{\partial h}{\partial p}\dot p + \gamma h,

    i.e. ``a = -L_g h`` and ``b`` the right-hand side. Equality in the row
    gives :math:`\dot h = -\gamma h` exactly.

    Parameters
    ----------
    barrier : SymbolicBarrier
        The compiled :math:`h`.
    gamma : float or hcbf_qp.classk.ClassK
        Class-K gain :math:`\gamma > 0` (1/s) of :math:`\kappa(h) = \gamma h`, or any
        :class:`~hcbf_qp.classk.ClassK` (the row then has :math:`\kappa(h)` in place of
        :math:`\gamma h`; a :class:`~hcbf_qp.classk.Linear` gives the same numbers as its gain).
    name : str, optional
        Row name; default the barrier's name.

    Raises
    ------
    RelativeDegreeError
        :math:`L_g h` vanishes identically (relative degree > 1): use
        :class:`hcbf_qp.hocbf.HighOrderBarrier`.
    """

    def __init__(self, barrier: SymbolicBarrier, gamma: Any = 1.0, *, name: str | None = None) -> None:
        self._bind(barrier, name)
        self.class_k = as_class_k("gamma", gamma)
        self.gamma: float | None = self.class_k.gain if isinstance(self.class_k, Linear) else None

    @classmethod
    def from_function(
        cls,
        fn: Callable[..., Any],
        dynamics: ControlAffine,
        params: Mapping[str, int] | None = None,
        *,
        constant: Iterable[str] = (),
        gamma: float = 1.0,
        name: str = "h",
    ) -> ZeroingBarrier:
        """Build the :class:`SymbolicBarrier` of ``fn`` and wrap it (see :class:`SymbolicBarrier`)."""
        return cls(SymbolicBarrier(fn, dynamics, params, constant=constant, name=name), gamma)

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``a . u_b <= b`` at ``x`` for the nominal input ``u_c`` (see the class docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every parameter of the barrier (a float or a length-1 vector for
            dimension 1); may be omitted only when the barrier has none.
        rates : mapping of str to array_like, optional
            :math:`\dot p_k` for every time-varying parameter, and only those (constant
            ones take no rate); may be omitted only when none varies.

        Returns
        -------
        ConstraintRow
            :math:`a = -L_g h`, :math:`b = L_f h + L_g h\,u_c + \partial h/\partial t + \gamma h`;
            ``value`` is :math:`h`; ``info`` holds ``h``, ``LfB``, ``LgB``, ``dB_dt``, ``gamma``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        NumericalRangeError
            A derivative or ``b`` is not finite at this state.
        """
        bar = self.barrier
        o = bar._run(bar._pack(x, params, rates, True))
        uc = as_float_list("u_c", u_c, self.m)
        L = bar._layout
        lg = o[L.o_lg]
        h = o[0]
        lf = o[L.o_dx.stop]
        dt = o[-1]
        kh = self.gamma * h if self.gamma is not None else self.class_k(h)
        b = lf + _dot(lg, uc) + dt + kh
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        return ConstraintRow(
            np.array([-v for v in lg]),
            b,
            self.name,
            h,
            {"h": h, "LfB": lf, "LgB": np.array(lg), "dB_dt": dt, "gamma": self.gamma, "kappa": kh},
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path.

        The same row as :meth:`rows`, bit for bit; the parameters are packed straight into the
        barrier's bound buffers, and anything unusual takes the validating :meth:`rows`.

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input (the shield validates them).
        params, rates : mapping of str to float or list of float
            As :meth:`rows`.
        """
        try:
            o = self._fast.terms(x, params, rates)
            lg = o[self._fast._o_lg]
            kh = self.gamma * o[0] if self.gamma is not None else self.class_k(o[0])
            b = o[self._fast._o_lf] + _dot(lg, u_c) + o[-1] + kh
            if not _isfinite(b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [([-v for v in lg], b)]

    def __repr__(self) -> str:
        k = self.gamma if self.gamma is not None else self.class_k
        return f"ZeroingBarrier(name={self.name!r}, gamma={k!r}, barrier={self.barrier!r})"


class GrowthBarrier(_BarrierRows):
    r"""The condition of Definition 1 (eqs. 2-4): :math:`\dot B \le K B + C`.

    For a non-negative barrier that grows toward the boundary (the paper's
    time-varying CBF), with :math:`I = L_f B + L_g B\,u_c + \partial B/\partial t`
    and :math:`Q = K B + C` (eq. 4), the row is

    .. math::

        L_g B\; u_b \;\le\; Q - I,

    whose one-row min-norm solution is the human-assist law, eq. 3
    (:func:`hcbf_qp.paper.human_assist_law` with ``u_h = u_c``).

    Parameters
    ----------
    barrier : SymbolicBarrier
    K, C : float
        Gains of Definition 1, both ``> 0``.
    name : str, optional
        Row name; default the barrier's name.

    Raises
    ------
    RelativeDegreeError
        :math:`L_g B` vanishes identically (relative degree > 1): use
        :class:`hcbf_qp.hocbf.HighOrderBarrier` with ``growth=(K, C)``.
    """

    def __init__(self, barrier: SymbolicBarrier, K: float, C: float, *, name: str | None = None) -> None:
        self._bind(barrier, name)
        self.K = as_float("K", K, positive=True)
        self.C = as_float("C", C, positive=True)

    def row(
        self,
        x: Any,
        u_c: Any,
        params: Mapping[str, Any] | None = None,
        rates: Mapping[str, Any] | None = None,
    ) -> ConstraintRow:
        r"""The row ``L_g B u_b <= Q - I`` (see the class docstring).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state of the barrier's system.
        u_c : array_like, shape (m,)
            The nominal input; the row constrains the correction :math:`u_b` of
            :math:`u = u_c + u_b`.
        params : mapping of str to array_like, optional
            A value for every parameter of the barrier (a float or a length-1 vector for
            dimension 1); may be omitted only when the barrier has none.
        rates : mapping of str to array_like, optional
            :math:`\dot p_k` for every time-varying parameter, and only those (constant
            ones take no rate); may be omitted only when none varies.

        Returns
        -------
        ConstraintRow
            :math:`a = L_g B`, :math:`b = Q - I`; ``value`` is :math:`B`; ``info`` holds ``B``,
            ``I``, ``Q``, ``LfB``, ``LgB``, ``dB_dt``.

        Raises
        ------
        InvalidInputError
            A missing, unknown or malformed argument (the message names it).
        NumericalRangeError
            A derivative or ``b`` is not finite at this state.
        """
        bar = self.barrier
        o = bar._run(bar._pack(x, params, rates, True))
        uc = as_float_list("u_c", u_c, self.m)
        L = bar._layout
        lg = o[L.o_lg]
        B = o[0]
        if B < 0.0:
            raise NotACBFError(
                f"row {self.name!r}: B = {B!r} < 0 at this state; Definition 1 needs a non-negative B"
            )
        I = o[L.o_dx.stop] + o[-1]  # the order of paper.human_assist_law
        for gk, uk in zip(lg, uc):
            I += gk * uk
        Q = self.K * B + self.C
        b = Q - I
        if not _isfinite(b):
            raise NumericalRangeError(f"b of row {self.name!r}", "the terms are too large")
        return ConstraintRow(
            np.array(lg),
            b,
            self.name,
            B,
            {"B": B, "I": I, "Q": Q, "LfB": o[L.o_dx.stop], "LgB": np.array(lg), "dB_dt": o[-1]},
        )

    def row_values(
        self, x: list[float], u_c: list[float], params: Mapping[str, Any], rates: Mapping[str, Any]
    ) -> list[tuple[list[float], float]]:
        """The row as ``[(a, b)]`` with plain floats: the shield's per-step path.

        The same row as :meth:`rows`, bit for bit (:class:`ZeroingBarrier.row_values`).

        Parameters
        ----------
        x, u_c : list of float
            State and nominal input (the shield validates them).
        params, rates : mapping of str to float or list of float
            As :meth:`rows`.
        """
        try:
            o = self._fast.terms(x, params, rates)
            lg = o[self._fast._o_lg]
            B = o[0]
            if B < 0.0:
                raise ValueError  # the validating path raises NotACBFError
            I = o[self._fast._o_lf] + o[-1]
            for gk, uk in zip(lg, u_c):
                I += gk * uk
            b = (self.K * B + self.C) - I
            if not _isfinite(b):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            row = self.row(x, u_c, params, rates)
            return [(row.a.tolist(), row.b)]
        return [(list(lg), b)]

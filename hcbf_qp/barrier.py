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

Where things live
-----------------
This module holds the symbolic barrier itself (:class:`SymbolicBarrier`, :func:`guard`). What it
returns and its bound buffers are in :mod:`hcbf_qp.barrier_eval`, its batch evaluation in
:mod:`hcbf_qp.barrier_batch`, the row type and protocol in :mod:`hcbf_qp.constraint_row`, the
first-order rows (:class:`ZeroingBarrier`, :class:`GrowthBarrier`) in
:mod:`hcbf_qp.first_order`, the parameter bookkeeping in ``hcbf_qp._params``. Every name is
still importable from here.
"""


from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import casadi as ca
import numpy as np

from ._params import (
    _RESERVED,
    _as_mapping,
    _batch_values,
    _check_keys,
    _float_vals,
    _floats,
    _missing,
    _param_spec,
    _vals,
)
from ._recipe import FromRecipe
from ._validate import as_float_list
from .barrier_batch import _CHUNK, BATCH_MODES, BatchMode, _batch, _batch_function
from .barrier_eval import BarrierBatch, BarrierEval, FastEvaluator, _Layout
from .constraint_row import ConstraintRow, RowSource
from .dynamics import (
    ControlAffine,
    _as_sx,
    _as_system,
    _Buffered,
    _call_user,
    _check_name,
    _check_symbols,
    _jit_options,
)
from .errors import (
    BarrierDefinitionError,
    InvalidInputError,
    NumericalRangeError,
    UnknownNameError,
)
from .first_order import (
    _RELATIVE_DEGREE,
    GrowthBarrier,
    ZeroingBarrier,
    _BarrierRows,
    _check_first_order,
    _dot,
    _FastRow,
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

# Re-exported for the modules that imported them from here before the split (issue 15).
_REEXPORTED = (
    _RESERVED, _CHUNK, _RELATIVE_DEGREE, _BarrierRows, _Buffered, _FastRow, _batch_values, _check_first_order,
    _dot, _float_vals, _floats, _jit_options, _vals,
)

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



class SymbolicBarrier(FromRecipe):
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
        if type(self).__init__ is SymbolicBarrier.__init__:  # copies rebuild from it (issue 16)
            self._recipe = (type(self), (fn, dynamics, dict(spec)),
                            {"constant": tuple(sorted(const)), "name": name})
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
        self._batch: dict[str, Any] = {}  # mode -> barrier_batch._BarrierMap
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


    # -- batch evaluation (hcbf_qp.barrier_batch) ----------------------------

    def _batch_function(self, mode: str) -> tuple[Any, Any, np.ndarray, np.ndarray, np.ndarray]:
        """The mapped Function for ``mode``, bound to its buffers (:mod:`hcbf_qp.barrier_batch`)."""
        return _batch_function(self, mode)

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
        return _batch(self, x, params, rates, mode=mode, out=out)

    def __repr__(self) -> str:
        return (
            f"SymbolicBarrier(name={self.name!r}, n={self.n}, m={self.m}, "
            f"parameters={self.parameters!r}, constant={sorted(self.constant)!r})"
        )

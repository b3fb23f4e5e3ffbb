r"""Control-affine dynamics given symbolically with CasADi.

A system

.. math::

    \dot x = f(x) + g(x)\,u,\qquad x \in \mathbb{R}^n,\ u \in \mathbb{R}^m,

is described once by CasADi ``SX`` expressions :math:`f(x)` (n) and
:math:`g(x)` (n, m) over a state symbol :math:`x`. :class:`ControlAffine`
checks the shapes and the free symbols when it is built, compiles ``f`` and
``g`` into one CasADi Function, and evaluates it per call through
``casadi.Function.buffer()`` with preallocated numpy buffers (no CasADi graph
is built after construction). :mod:`hcbf_qp.barrier` and
:mod:`hcbf_qp.region` take the symbolic ``f`` and ``g`` from here to form the
Lie derivatives :math:`L_f B = \partial B/\partial x\, f` and
:math:`L_g B = \partial B/\partial x\, g`.

Ready-made systems (SI units: m, m/s, rad):

* :func:`single_integrator` ``(n)``: :math:`f = 0`, :math:`g = I_n` (the paper's
  pilot study with ``n = 2``);
* :func:`double_integrator` ``(d)``: state :math:`[p, v]`,
  :math:`f = [v, 0]`, :math:`g = [0; I_d]`;
* :func:`unicycle`: state :math:`[p_x, p_y, \psi]`, input :math:`[v, \omega]`;
* :func:`from_callables` ``(f, g, n, m)``: the user's Python functions over a
  CasADi state symbol.

The private helpers of this module (SX conversion and checks, buffered
evaluation, JIT options) are shared with :mod:`hcbf_qp.barrier` and
:mod:`hcbf_qp.region`.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ._validate import as_float_list
from .errors import BarrierDefinitionError, NumericalRangeError, ShapeError

__all__ = [
    "ControlAffine",
    "double_integrator",
    "from_callables",
    "single_integrator",
    "unicycle",
]

_isfinite = math.isfinite


# ---------------------------------------------------------------------------
# shared private helpers (also used by barrier.py and region.py)
# ---------------------------------------------------------------------------


def _check_name(argument: str, value: Any) -> str:
    """Return ``value`` if it is a non-empty identifier-like string."""
    if not isinstance(value, str) or not value.isidentifier():
        raise BarrierDefinitionError(argument, value, "a non-empty identifier (letters, digits, _)")
    return value


def _check_dim(argument: str, value: Any) -> int:
    """Return ``value`` as a positive int (a dimension)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise BarrierDefinitionError(argument, value, "a dimension: an int >= 1")
    return int(value)


def _as_sx(argument: str, value: Any, rows: int, cols: int | None) -> Any:
    """Convert a user's symbolic result to an ``SX`` of shape (rows, cols).

    Accepts an ``SX``, a ``DM``/number/numeric array (a constant), or a
    (nested) list, tuple or numpy object array of ``SX`` elements. ``cols=None``
    accepts any number of columns >= 1. A vector (``cols == 1``) may be given
    as a row. Raises :class:`BarrierDefinitionError` naming ``argument``.
    """
    want = f"shape ({rows}, {'m' if cols is None else cols})"
    if isinstance(value, ca.MX):
        raise BarrierDefinitionError(
            argument, value, "a casadi.SX expression", "got casadi.MX: build it from the SX symbols passed in"
        )
    try:
        if isinstance(value, ca.SX):
            out = value
        elif isinstance(value, (ca.DM, int, float, np.integer, np.floating)) and not isinstance(value, bool):
            out = ca.SX(ca.DM(value))
        elif isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
            out = ca.SX(ca.DM(np.atleast_1d(value).astype(np.float64)))
        elif isinstance(value, (list, tuple, np.ndarray)):
            items = value.tolist() if isinstance(value, np.ndarray) else list(value)
            if items and all(isinstance(r, (list, tuple)) for r in items):
                out = ca.vertcat(*[ca.horzcat(*[ca.SX(v) for v in r]) for r in items])
            else:
                out = ca.vertcat(*[ca.SX(v) for v in items]) if items else ca.SX(0, 1)
        else:
            raise TypeError(type(value).__name__)
    except (TypeError, NotImplementedError, RuntimeError, ValueError) as exc:
        raise BarrierDefinitionError(
            argument, value, f"a casadi.SX expression of {want}", f"cannot convert: {exc}"
        ) from exc
    if cols == 1 and out.shape == (1, rows) and rows > 1:
        out = out.T
    if out.shape[0] != rows or (cols is not None and out.shape[1] != cols) or out.shape[1] < 1:
        raise BarrierDefinitionError(argument, value, f"a casadi.SX expression of {want}", f"got {out.shape}")
    return out


def _check_symbols(
    argument: str, value: Any, exprs: Sequence[Any], allowed: Sequence[Any], hint: str
) -> None:
    """Raise if ``exprs`` depend on SX symbols other than ``allowed``."""
    probe = ca.Function("hcbf_probe", list(allowed), list(exprs), {"allow_free": True})
    if probe.has_free():
        names = sorted({str(v) for v in probe.free_sx()})
        raise BarrierDefinitionError(
            argument, value, f"an expression in {hint} only", "free symbols " + ", ".join(names)
        )


def _call_user(argument: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Call the user's symbolic function, turning its failure into a typed error."""
    if not callable(fn):
        raise BarrierDefinitionError(argument, fn, "a callable over CasADi symbols")
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # the user's code: report what failed, chained
        sig = ", ".join(["x", *[f"{k}=..." for k in kwargs]])
        raise BarrierDefinitionError(
            argument,
            fn,
            f"a function callable as {argument}({sig}) on CasADi SX symbols",
            f"it raised {type(exc).__name__}: {exc}",
        ) from exc


def _bind_arg(buf: Any, i: int, arr: Any) -> None:
    """Bind the memory of the C-contiguous float64 array ``arr`` to input ``i`` of a FunctionBuffer."""
    buf.set_arg(i, memoryview(arr))


def _bind_res(buf: Any, i: int, arr: Any) -> None:
    """Bind the memory of the C-contiguous float64 array ``arr`` to output ``i`` of a FunctionBuffer."""
    buf.set_res(i, memoryview(arr))


class _Buffered:
    """A one-input, one-output CasADi Function bound to preallocated numpy buffers.

    ``z`` (input) and ``out`` (output) are float64 arrays whose memory the
    Function reads and writes on each call of :meth:`run` (about 0.2-0.7 us,
    against 20-30 us for an ordinary call that converts its arguments).
    """

    __slots__ = ("_buf", "_fn", "out", "run", "z")

    def __init__(self, fn: Any) -> None:
        self._fn = fn
        self.z = np.zeros(fn.nnz_in(0))
        self.out = np.zeros(fn.nnz_out(0))
        buf, trigger = fn.buffer()
        _bind_arg(buf, 0, self.z)
        _bind_res(buf, 0, self.out)
        self._buf = buf  # the buffer holds raw pointers: keep z, out and buf alive together
        self.run = trigger


_JIT_DIR: list[str] = []


def _jit_dir() -> str:
    """A private temporary directory for JIT sources and libraries (removed at exit).

    Loaded libraries stay usable after their files are removed (POSIX).
    """
    if not _JIT_DIR:
        d = tempfile.mkdtemp(prefix="hcbf_qp_jit_")
        atexit.register(shutil.rmtree, d, True)
        _JIT_DIR.append(d)
    return _JIT_DIR[0]


def _jit_options() -> dict[str, Any]:
    """CasADi options compiling a Function with the system C compiler (``$CC`` or gcc, ``-O3``)."""
    return {
        "jit": True,
        "compiler": "shell",
        "jit_name": "hcbf_qp_jit",
        "jit_temp_suffix": True,
        "jit_cleanup": False,  # the whole directory is removed at exit instead (no CasADi warnings)
        "jit_options": {
            "compiler": os.environ.get("CC", "gcc"),
            "flags": ["-O3"],
            "verbose": False,
            "directory": _jit_dir(),
            "cleanup": False,
        },
    }


def _sx_state(n: int, name: str = "x") -> Any:
    return ca.SX.sym(name, n)


# ---------------------------------------------------------------------------
# the system
# ---------------------------------------------------------------------------


class ControlAffine:
    r"""A control-affine system :math:`\dot x = f(x) + g(x)\,u` given with CasADi.

    Parameters
    ----------
    x : casadi.SX, shape (n, 1)
        The state symbol (purely symbolic, e.g. ``casadi.SX.sym("x", n)``).
    f : casadi.SX or array_like, shape (n,)
        Drift :math:`f(x)`, an expression in ``x`` only.
    g : casadi.SX or array_like, shape (n, m)
        Input matrix :math:`g(x)`, an expression in ``x`` only.
    name : str
        A name, used in error messages and generated code.

    Attributes
    ----------
    n, m : int
        State and input dimensions.
    name : str
    x : casadi.SX
        The state symbol; :attr:`f_sym` and :attr:`g_sym` are expressions in it.
    f_sym, g_sym : casadi.SX
        The symbolic :math:`f` (n, 1) and :math:`g` (n, m).
    function : casadi.Function
        ``x -> (f, g)``, compiled once at construction.

    Raises
    ------
    BarrierDefinitionError
        ``x`` is not a purely symbolic column, ``f`` or ``g`` have the wrong
        shape, or depend on symbols other than ``x``.

    Notes
    -----
    :meth:`f`, :meth:`g` and :meth:`xdot` validate their argument and
    evaluate the compiled Function through bound buffers. The object is not
    thread-safe (the buffers are shared); build one per thread.
    """

    def __init__(self, x: Any, f: Any, g: Any, *, name: str = "system") -> None:
        self.name = _check_name("name", name)
        if not isinstance(x, ca.SX) or x.shape[1] != 1 or x.shape[0] < 1 or not x.is_valid_input():
            raise BarrierDefinitionError(
                "x", x, "a purely symbolic casadi.SX column, e.g. casadi.SX.sym('x', n)"
            )
        n = int(x.shape[0])
        if len(ca.symvar(x)) != n:
            raise BarrierDefinitionError("x", x, "n distinct symbols")
        f_sx = _as_sx("f", f, n, 1)
        g_sx = _as_sx("g", g, n, None)
        _check_symbols("f", f, [f_sx], [x], "the state x")
        _check_symbols("g", g, [g_sx], [x], "the state x")
        self.n = n
        self.m = int(g_sx.shape[1])
        self.x = x
        self.f_sym = f_sx
        self.g_sym = g_sx
        self.function = ca.Function(
            f"{self.name}_fg", [x], [ca.densify(ca.vertcat(f_sx, ca.vec(g_sx)))], ["x"], ["f_g"]
        )
        self._ev = _Buffered(self.function)

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle (and deep-copy) as the serialised ``x -> (f, g)`` Function; rebuilt symbolically."""
        return (_control_affine_from, (self.function.serialize(), self.n, self.m, self.name))

    # -- evaluation ---------------------------------------------------------

    def _eval(self, x: Any) -> np.ndarray:
        ev = self._ev
        ev.z[:] = as_float_list("x", x, self.n)
        ev.run()
        out = ev.out
        if not _isfinite(float(out.sum())) and not np.isfinite(out).all():
            raise NumericalRangeError(f"f(x) or g(x) of system {self.name!r}", "non-finite at this state")
        return out

    def f(self, x: Any) -> np.ndarray:
        """Evaluate :math:`f(x)`, shape (n,).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state (in the system's units, e.g. m and m/s), finite.

        Returns
        -------
        ndarray, shape (n,)
            A fresh array.

        Raises
        ------
        InvalidInputError
            ``x`` of the wrong length, or with NaN or inf.
        NumericalRangeError
            :math:`f` or :math:`g` is not finite at ``x``.
        """
        return self._eval(x)[: self.n].copy()

    def g(self, x: Any) -> np.ndarray:
        """Evaluate :math:`g(x)`, shape (n, m).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state, finite.

        Returns
        -------
        ndarray, shape (n, m)
            A fresh array.

        Raises
        ------
        InvalidInputError
            ``x`` of the wrong length, or with NaN or inf.
        NumericalRangeError
            :math:`f` or :math:`g` is not finite at ``x``.
        """
        return self._eval(x)[self.n :].reshape(self.m, self.n).T.copy()

    def xdot(self, x: Any, u: Any) -> np.ndarray:
        r"""Evaluate :math:`\dot x = f(x) + g(x)\,u`, shape (n,).

        Parameters
        ----------
        x : array_like, shape (n,)
            The state, finite.
        u : array_like, shape (m,)
            The input (e.g. m/s for the single integrator, m/s^2 for the double
            integrator), finite.

        Returns
        -------
        ndarray, shape (n,)

        Raises
        ------
        InvalidInputError
            ``x`` or ``u`` of the wrong length, or with NaN or inf.
        NumericalRangeError
            :math:`f` or :math:`g` is not finite at ``x``.
        """
        uu = np.asarray(as_float_list("u", u, self.m))
        out = self._eval(x)
        return out[: self.n] + out[self.n :].reshape(self.m, self.n).T @ uu

    # -- constructors -------------------------------------------------------

    @classmethod
    def from_callables(
        cls, f: Callable[[Any], Any], g: Callable[[Any], Any], n: int, m: int, *, name: str = "system"
    ) -> ControlAffine:
        r"""Build a system from Python functions over a CasADi state symbol.

        Parameters
        ----------
        f : callable
            ``f(x) -> (n,)`` expression; ``x`` is a ``casadi.SX`` column of
            length ``n``. May return an ``SX``, a list of ``SX`` elements or
            numbers, or a numeric array (a constant drift).
        g : callable
            ``g(x) -> (n, m)`` expression (an ``SX``, a nested list by rows,
            or a numeric array).
        n, m : int
            State and input dimensions, both ``>= 1``.
        name : str
            A name for messages and generated code.

        Raises
        ------
        BarrierDefinitionError
            A function raises, returns the wrong shape, or uses symbols other
            than its argument (the message names which and what).

        Examples
        --------
        A damped point mass, state :math:`[p, v]`, input a force:

        >>> import casadi as ca
        >>> sys = ControlAffine.from_callables(
        ...     lambda x: [x[1], -0.5 * x[1]], lambda x: [[0.0], [1.0]], 2, 1, name="mass")
        >>> sys.xdot([0.0, 2.0], [1.0]).tolist()
        [2.0, 0.0]
        """
        nn = _check_dim("n", n)
        mm = _check_dim("m", m)
        x = _sx_state(nn)
        f_val = _as_sx("f", _call_user("f", f, x), nn, 1)
        g_val = _as_sx("g", _call_user("g", g, x), nn, mm)
        return cls(x, f_val, g_val, name=name)

    def __repr__(self) -> str:
        return f"ControlAffine(name={self.name!r}, n={self.n}, m={self.m})"


def from_callables(
    f: Callable[[Any], Any], g: Callable[[Any], Any], n: int, m: int, *, name: str = "system"
) -> ControlAffine:
    """Build a :class:`ControlAffine` from Python functions (see :meth:`ControlAffine.from_callables`).

    Parameters
    ----------
    f : callable
        ``f(x) -> (n,)`` expression of the drift; ``x`` is a ``casadi.SX`` column of length
        ``n``. May return an ``SX``, a list of ``SX`` elements or numbers, or a numeric array
        (a constant drift).
    g : callable
        ``g(x) -> (n, m)`` expression of the input matrix (an ``SX``, a nested list by rows,
        or a numeric array).
    n, m : int
        State and input dimensions, both ``>= 1``.
    name : str
        A name for messages and generated code (an identifier); default ``"system"``.

    Returns
    -------
    ControlAffine

    Raises
    ------
    BarrierDefinitionError
        A function raises, returns the wrong shape, or uses symbols other than its
        argument; a bad dimension or name.
    """
    return ControlAffine.from_callables(f, g, n, m, name=name)


def _control_affine_from(data: str, n: int, m: int, name: str) -> ControlAffine:
    """The :class:`ControlAffine` of a serialised ``x -> [f; vec(g)]`` Function (unpickling)."""
    fn = ca.Function.deserialize(data)
    x = _sx_state(n)
    fg = fn(x)
    return ControlAffine(x, fg[:n], ca.reshape(fg[n:], n, m), name=name)


def single_integrator(n: int = 2) -> ControlAffine:
    r"""The single integrator :math:`\dot x = u`, :math:`x, u \in \mathbb{R}^n` (the paper's system).

    Parameters
    ----------
    n : int
        Dimension, ``>= 1`` (the pilot study uses 2; state in m, input in m/s).
    """
    nn = _check_dim("n", n)
    x = _sx_state(nn)
    return ControlAffine(x, ca.SX.zeros(nn, 1), ca.SX.eye(nn), name=f"single_integrator_{nn}")


def double_integrator(d: int = 2) -> ControlAffine:
    r"""The double integrator: state :math:`[p, v] \in \mathbb{R}^{2d}`, input acceleration.

    .. math::

        \dot p = v,\qquad \dot v = u,\qquad
        f = \begin{bmatrix} v \\ 0\end{bmatrix},\quad
        g = \begin{bmatrix} 0 \\ I_d\end{bmatrix}.

    Parameters
    ----------
    d : int
        Position dimension, ``>= 1`` (m; v in m/s, u in m/s^2).
    """
    dd = _check_dim("d", d)
    x = _sx_state(2 * dd)
    f = ca.vertcat(x[dd:], ca.SX.zeros(dd, 1))
    g = ca.vertcat(ca.SX.zeros(dd, dd), ca.SX.eye(dd))
    return ControlAffine(x, f, g, name=f"double_integrator_{dd}")


def unicycle() -> ControlAffine:
    r"""The kinematic unicycle: state :math:`[p_x, p_y, \psi]`, input :math:`[v, \omega]`.

    .. math::

        \dot p_x = v\cos\psi,\qquad \dot p_y = v\sin\psi,\qquad \dot\psi = \omega,
        \qquad f = 0,\quad g = \begin{bmatrix}\cos\psi & 0\\ \sin\psi & 0\\ 0 & 1\end{bmatrix}.

    Units: m, rad; v in m/s, :math:`\omega` in rad/s.
    """
    x = _sx_state(3)
    g = ca.vertcat(ca.horzcat(ca.cos(x[2]), 0), ca.horzcat(ca.sin(x[2]), 0), ca.horzcat(0, 1))
    return ControlAffine(x, ca.SX.zeros(3, 1), g, name="unicycle")


def _as_system(argument: str, value: Any) -> ControlAffine:
    if not isinstance(value, ControlAffine):
        raise ShapeError(argument, value, "a hcbf_qp.dynamics.ControlAffine")
    return value

"""The exception and warning tree of hcbf-qp.

Every error the package raises derives from :class:`HcbfError`, and also from
the natural built-in so that generic ``except ValueError`` code keeps working:

.. code-block:: text

    HcbfError
    ├── InvalidInputError (ValueError)       bad argument: names it, its value, what was expected
    │   ├── NonFiniteInputError              NaN or inf in an argument
    │   ├── ShapeError                       wrong shape or dtype
    │   ├── OutOfRangeError                  e.g. alpha < 0, K <= 0
    │   ├── UnknownNameError                 unknown backend, formulation, option value
    │   ├── CaseFileError                    malformed JSON case file
    │   ├── BarrierDefinitionError           a symbolic barrier/dynamics that cannot be built
    │   │   └── RelativeDegreeError          a first-order row on a barrier with L_g h = 0 identically
    │   └── UnsupportedProblemError          a backend given a problem outside its class
    ├── NumericalRangeError (ArithmeticError) a finite input whose result leaves float64
    ├── NotACBFError (ArithmeticError)       the CBF condition cannot be met: L_g B = 0 and I > Q
    └── SolverError (RuntimeError)           a backend failed; carries .status and .backend
        ├── InfeasibleError                  carries .rows (names of the rows in conflict)
        └── SolverNotAvailableError (ImportError)  carries the install command
    CompilerNotAvailableError (ImportError)      no C compiler for CasADi's JIT (batch evaluation)
    CopyError (TypeError)                        an object that cannot be copied or pickled (says why)

Warnings derive from :class:`HcbfWarning` (a ``UserWarning``). The package never
prints and never uses ``assert`` for validation.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "BarrierDefinitionError",
    "CaseFileError",
    "CompilerNotAvailableError",
    "CopyError",
    "HcbfDeprecationWarning",
    "HcbfError",
    "HcbfWarning",
    "InfeasibleError",
    "InvalidInputError",
    "NonFiniteInputError",
    "NotACBFError",
    "NumericalRangeError",
    "OutOfRangeError",
    "RelativeDegreeError",
    "ShapeError",
    "SolverError",
    "SolverNotAvailableError",
    "UnknownNameError",
    "UnsupportedProblemError",
]


def _short(value: Any, limit: int = 120) -> str:
    """Return ``repr(value)`` cut to ``limit`` characters for error messages."""
    text = " ".join(repr(value).split())  # one line, even for numpy arrays
    return text if len(text) <= limit else text[: limit - 3] + "..."


class HcbfError(Exception):
    """Root of every error raised by hcbf-qp."""


class InvalidInputError(HcbfError, ValueError):
    """An argument is invalid.

    Attributes
    ----------
    argument : str
        Name of the offending argument (as the caller spelled it).
    value : Any
        The value received.
    expected : str
        What was expected instead, in words.
    """

    def __init__(self, argument: str, value: Any, expected: str, detail: str = "") -> None:
        self.argument = argument
        self.value = value
        self.expected = expected
        msg = f"{argument}={_short(value)}: expected {expected}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)

    def __reduce__(self) -> tuple[Any, ...]:  # keep pickling (multiprocessing) working
        return (type(self), (self.argument, self.value, self.expected))


class NonFiniteInputError(InvalidInputError):
    """An argument contains NaN or inf."""


class ShapeError(InvalidInputError):
    """An argument has the wrong shape or dtype."""


class OutOfRangeError(InvalidInputError):
    """A scalar argument is outside its admissible range (e.g. ``alpha < 0``)."""


class UnknownNameError(InvalidInputError):
    """A name (backend, formulation, option value) is not one of the known ones."""


class CaseFileError(InvalidInputError):
    """A JSON case file is malformed."""


class BarrierDefinitionError(InvalidInputError):
    """A symbolic barrier, region or dynamics definition cannot be built (shapes, symbols)."""


class RelativeDegreeError(BarrierDefinitionError):
    r"""A first-order barrier row on a barrier whose ``L_g h`` vanishes identically.

    The input does not enter :math:`\dot h` (relative degree > 1, e.g. a position barrier on
    a double integrator), so a first-order row can never correct anything. The message names the
    relative degree found and the fix: :class:`hcbf_qp.hocbf.HighOrderBarrier`.
    """


class UnsupportedProblemError(InvalidInputError):
    """A backend was given a problem it does not handle (e.g. closed form with two rows)."""


class NumericalRangeError(HcbfError, ArithmeticError):
    """Finite inputs whose result cannot be represented in float64.

    Raised instead of returning NaN or inf, e.g. when ``|x_h - x_a|^2``
    overflows for absurdly large coordinates.
    """

    def __init__(self, quantity: str, detail: str = "") -> None:
        self.quantity = quantity
        msg = f"{quantity} is not representable in float64"
        if detail:
            msg += f": {detail}"
        super().__init__(msg)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.quantity,))


class NotACBFError(HcbfError, ArithmeticError):
    """The CBF condition cannot be met at this state.

    The min-norm law needs a correction (``I > Q``) but ``L_g B = 0``, so no
    input can change ``B'``: the barrier is not a control barrier function here
    (Definition 1, condition 2, fails).
    """


class SolverError(HcbfError, RuntimeError):
    """A QP backend failed.

    Attributes
    ----------
    status : object
        The package's :class:`~hcbf_qp.qp.Status` of the failure.
    backend : str
        Name of the backend that failed.
    """

    def __init__(self, message: str, *, status: Any = None, backend: str = "") -> None:
        self.status = status
        self.backend = backend
        super().__init__(message)


class InfeasibleError(SolverError):
    """The constraint rows cannot all be met; ``rows`` names the rows in conflict."""

    def __init__(
        self, message: str, *, rows: tuple[str, ...] = (), status: Any = None, backend: str = ""
    ) -> None:
        self.rows = tuple(rows)
        super().__init__(message, status=status, backend=backend)


class SolverNotAvailableError(SolverError, ImportError):
    """A backend is known but its Python package is not installed, or is installed but broken."""

    def __init__(self, backend: str, install: str, cause: str = "") -> None:
        self.install = install
        self.cause = cause
        if cause:
            text = (f"backend {backend!r} is installed but cannot be loaded ({cause}): "
                    f"reinstall it with `{install}`")
        else:
            text = f"backend {backend!r} is not installed: install it with `{install}`"
        super().__init__(text, backend=backend)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.backend, self.install, self.cause))


class CompilerNotAvailableError(HcbfError, ImportError):
    """CasADi's just-in-time compilation needs a C compiler and none works here."""

    def __init__(self, what: str, hint: str) -> None:
        self.what = what
        self.hint = hint
        super().__init__(f"{what} needs a working C compiler: {hint}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.what, self.hint))


class HcbfWarning(UserWarning):
    """Root of every warning emitted by hcbf-qp."""


class HcbfDeprecationWarning(DeprecationWarning):
    """A deprecated name of hcbf-qp was used (its replacement is in the message; ``docs/names.md``).

    A :class:`DeprecationWarning` (filtered as one), raised only by hcbf-qp, so
    ``warnings.simplefilter("error", HcbfDeprecationWarning)`` finds every use of an old name
    without tripping on other packages' deprecations.
    """


class CopyError(HcbfError, TypeError):
    """An object cannot be deep-copied or pickled.

    E.g. a lambda as a region function (pickle), or a row source that holds CasADi graphs and
    no recipe to rebuild them; the message says which and what to do instead.
    """

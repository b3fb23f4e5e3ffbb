"""hcbf-qp: human-centred control barrier functions for shared control.

The reference laws of Sato & Wada (IFAC 2025) live in :mod:`hcbf_qp.paper`;
errors in :mod:`hcbf_qp.errors`.
"""

from . import errors, paper
from .errors import HcbfError, InvalidInputError

__version__ = "0.1.0"

__all__ = ["HcbfError", "InvalidInputError", "__version__", "errors", "paper"]

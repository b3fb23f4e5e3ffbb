"""hcbf-qp: human-centred control barrier functions for shared control.

Modules (imported lazily, so ``import hcbf_qp`` does not pay for CasADi):

* :mod:`hcbf_qp.paper` -- the reference laws of Sato & Wada (IFAC 2025), plain numpy;
* :mod:`hcbf_qp.dynamics`, :mod:`hcbf_qp.barrier`, :mod:`hcbf_qp.region` -- symbolic
  (CasADi) control-affine systems, barriers with automatic Lie derivatives, and the paper's
  construction as a transform of any region function (the ideas beside them in
  :mod:`hcbf_qp.barrier_eval`, :mod:`hcbf_qp.barrier_batch`, :mod:`hcbf_qp.constraint_row`,
  :mod:`hcbf_qp.first_order`, :mod:`hcbf_qp.region_law`, :mod:`hcbf_qp.region_result`);
* :mod:`hcbf_qp.hocbf`, :mod:`hcbf_qp.classk`, :mod:`hcbf_qp.clf`, :mod:`hcbf_qp.reldeg`,
  :mod:`hcbf_qp.vehicles`, :mod:`hcbf_qp.examples` -- high-order barriers, class-K functions,
  CLF rows, relative degree, vehicles beyond the single integrator, the classic examples;
* :mod:`hcbf_qp.qp`, :mod:`hcbf_qp.solvers` -- the QP types and the backends;
  :mod:`hcbf_qp.certificate` -- the scale-relative KKT check behind every answer;
* :mod:`hcbf_qp.shield` -- the CBF-QP shield (and :mod:`hcbf_qp.fused`, its compiled step);
* :mod:`hcbf_qp.batch` -- the shield over N states at once, each state certified;
* :mod:`hcbf_qp.formulation`, :mod:`hcbf_qp.formulations`, :mod:`hcbf_qp.compare` -- region
  shapes and laws to compare with the paper's, loadable by name, and their comparison;
* :mod:`hcbf_qp.crosscheck` -- every route against the closed form;
* :mod:`hcbf_qp.plots`, :mod:`hcbf_qp.stats` -- Figs. 4-6 from any run log; paired statistics;
* :mod:`hcbf_qp.sim` -- the simulated pilot experiment;
* :mod:`hcbf_qp.sweep` -- parameter sweeps on Dask and the calibration of the operator model;
* :mod:`hcbf_qp.errors` -- the exception tree.
"""

from __future__ import annotations

import importlib
from typing import Any

from . import errors
from .errors import HcbfError, InvalidInputError

__version__ = "0.1.0"

_LAZY = {
    "atomic", "barrier", "batch", "certificate", "compare", "crosscheck", "dynamics", "formulation",
    "formulations", "fused", "paper", "plots", "qp", "region", "shield", "sim", "solvers", "stats", "sweep",
    "classk", "clf", "examples", "hocbf", "reldeg", "rows", "vehicles",  # issue 16
    "barrier_batch", "barrier_eval", "constraint_row", "first_order", "region_law", "region_result",  # 15
    "crosscheck_cases", "infeasibility", "fused_rows",
}

__all__ = ["HcbfError", "InvalidInputError", "__version__", "errors", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'hcbf_qp' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _LAZY)

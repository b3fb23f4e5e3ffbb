"""Parameter sweeps of the simulated pilot experiment, on Dask, resumable, with tidy results.

* :mod:`hcbf_qp.sweep.spec` -- the spec (TOML or dict): parameters, axes, designs, points;
* :mod:`hcbf_qp.sweep.run` -- one point, and the sweep on a ``LocalCluster``, a remote
  scheduler or in this process;
* :mod:`hcbf_qp.sweep.store` -- the point files and the tidy tables (Parquet, CSV);
* :mod:`hcbf_qp.sweep.plot` -- each axis against each metric with confidence bands;
* :mod:`hcbf_qp.sweep.calibrate` -- fit operator-model parameters on the baseline, predict
  the proposed method.

Needs the ``sweep`` extra (``pip install "hcbf-qp[sweep]"``): dask[distributed], pyarrow,
pandas. See ``docs/sweeps.md``.
"""

from __future__ import annotations

from .run import INLINE, SweepRun, run_point, run_sweep
from .spec import Axis, Point, SweepSpec, load_spec, point_key
from .store import load_done, read_results

__all__ = [
    "INLINE",
    "Axis",
    "Point",
    "SweepRun",
    "SweepSpec",
    "load_done",
    "load_spec",
    "point_key",
    "read_results",
    "run_point",
    "run_sweep",
]

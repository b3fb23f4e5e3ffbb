r"""Each swept axis against each metric, per condition and area, with 95 % confidence bands.

For an axis value :math:`x`, a condition and an area, the plotted value is the mean of the
metric over every result row at :math:`x` (the operators of every point with that value,
whatever the other axes), and the band its 95 % confidence interval,
:math:`\bar y \pm t_{0.975,\,n-1}\,s/\sqrt n` (Student; no band for one row). Numeric axes
are drawn as lines with shaded bands, others as points with error bars. One PNG per axis,
``plot_<axis>.png``, a grid of metrics (rows) by areas (columns), written atomically.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..errors import InvalidInputError
from .spec import SweepSpec, load_spec

__all__ = ["band", "plot_axis", "plot_sweep"]

_AREAS = ("A", "B", "C", "all")


def band(values: Any, confidence: float = 0.95) -> tuple[float, float, float]:
    r"""Mean and Student-t confidence interval of the mean: ``(mean, low, high)``.

    Parameters
    ----------
    values : array-like
        At least one finite value.
    confidence : float
        Level of the interval, in (0, 1).

    Returns
    -------
    (float, float, float)
        :math:`\bar y` and :math:`\bar y \mp t\,s/\sqrt n`; the interval is the mean itself
        for one value.
    """
    from scipy import stats as st

    y = np.asarray(values, dtype=float)
    y = y[np.isfinite(y)]
    if y.size == 0:
        raise InvalidInputError("values", values, "at least one finite value")
    if not 0.0 < confidence < 1.0:
        raise InvalidInputError("confidence", confidence, "a level in (0, 1)")
    m = float(y.mean())
    if y.size < 2:
        return m, m, m
    h = float(st.t.ppf(0.5 + confidence / 2, y.size - 1) * y.std(ddof=1) / np.sqrt(y.size))
    return m, m - h, m + h


def plot_axis(results: Any, axis: str, metrics: tuple[str, ...] = ("rmse", "time")) -> Any:
    """The figure of one axis: metrics by areas, one line (or marker set) per condition.

    Parameters
    ----------
    results : pandas.DataFrame
        The ``results`` table of a sweep (:func:`~hcbf_qp.sweep.store.read_results`).
    axis : str
        A column of it (a swept parameter).
    metrics : tuple of str
        Metric columns to draw (rows of the grid).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if axis not in results.columns:
        raise InvalidInputError("axis", axis, f"a column of the results: {', '.join(results.columns)}")
    df = results[results["error"].isna()] if "error" in results.columns else results
    xs = list(dict.fromkeys(sorted(df[axis].dropna().unique().tolist())))
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    conds = list(dict.fromkeys(df["condition"].dropna().tolist()))
    fig = Figure(figsize=(3.2 * len(_AREAS), 2.6 * len(metrics)), layout="constrained")
    axs = fig.subplots(len(metrics), len(_AREAS), squeeze=False)
    for i, met in enumerate(metrics):
        for j, area in enumerate(_AREAS):
            ax = axs[i][j]
            for k, cond in enumerate(conds):
                sub = df[(df["condition"] == cond) & (df["area"] == area)]
                pts = []
                for x in xs:
                    vals = sub[sub[axis] == x][met].dropna().to_numpy(dtype=float)
                    if vals.size:
                        pts.append((x, *band(vals)))
                if not pts:
                    continue
                if numeric:
                    px = np.array([p[0] for p in pts], dtype=float)
                    ax.plot(px, [p[1] for p in pts], marker="o", ms=3, label=cond, color=f"C{k}")
                    ax.fill_between(px, [p[2] for p in pts], [p[3] for p in pts], alpha=0.25, color=f"C{k}")
                else:
                    pos = np.array([xs.index(p[0]) for p in pts], dtype=float) + 0.1 * (
                        k - (len(conds) - 1) / 2
                    )
                    mid = np.array([p[1] for p in pts])
                    err = np.array([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]])
                    ax.errorbar(pos, mid, yerr=err, fmt="o", ms=3, capsize=3, label=cond, color=f"C{k}")
            if not numeric:
                ax.set_xticks(range(len(xs)), [str(x) for x in xs])
            if i == len(metrics) - 1:
                ax.set_xlabel(axis)
            if j == 0:
                ax.set_ylabel(met)
            if i == 0:
                ax.set_title("all areas" if area == "all" else f"Area {area}")
            ax.grid(alpha=0.3)
    axs[0][0].legend(fontsize=7)
    fig.suptitle(f"{axis}: mean over operators and other axes, 95 % confidence band", fontsize=9)
    return fig


def plot_sweep(
    out: str | os.PathLike[str], spec: SweepSpec | str | os.PathLike[str] | None = None
) -> list[Path]:
    """Draw every axis of a finished sweep against its metrics; return the PNG files written.

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder (with ``results.parquet``).
    spec : SweepSpec or path, optional
        The spec (default: ``spec.toml`` in ``out``, else the axes found in ``sweep.json``).
    """
    import json

    from .store import read_results

    o = Path(out)
    if spec is None:
        if (o / "spec.toml").is_file():
            sp = load_spec(o / "spec.toml")
        else:
            sp = SweepSpec.from_dict(json.loads((o / "sweep.json").read_text())["spec"])
    else:
        sp = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    df = read_results(o)
    axes = [a.name for a in sp.axes] + (["seed"] if sp.seeds else [])
    written = []
    for axis in axes:
        fig = plot_axis(df, axis, sp.metrics)
        name = "plot_" + re.sub(r"[^A-Za-z0-9_]+", "_", axis) + ".png"
        with atomic.atomic_path(o / name) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        written.append(o / name)
    return written

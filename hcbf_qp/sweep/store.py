"""Where a sweep keeps its results: one file per finished point, and the tidy tables.

Layout of the output folder::

    OUT/
      spec.toml            the spec as given (or spec.json for a spec built in Python)
      sweep.json           the resolved points (index, values, key, configuration), the version
      points/KEY.json      one finished point: its configuration, rows, differences or error
      results.parquet      one row per point x operator x condition x area (pyarrow)
      results.csv          the same table
      differences.parquet  paired differences per point x condition x area x metric
      differences.csv

Every file is written atomically (:mod:`hcbf_qp.atomic`): a point's file appears whole the
moment it finished, so killing a worker or the client loses nothing that finished, and a
rerun (:func:`load_done`) finds finished points by their key (a hash of the full
configuration and hcbf-qp's version, :func:`~hcbf_qp.sweep.spec.point_key`). The tables are
rebuilt from the point files at the end of every run, in point order, so they do not depend
on where or in which order the points ran. Missing values are nulls (empty in CSV), never NaN.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .. import atomic
from ..errors import InvalidInputError
from .spec import Point, SweepSpec

__all__ = [
    "DIFF_COLUMNS",
    "METRIC_COLUMNS",
    "ROW_COLUMNS",
    "build_tables",
    "load_done",
    "point_path",
    "read_results",
    "write_point",
    "write_spec",
    "write_tables",
]

METRIC_COLUMNS: tuple[tuple[str, str], ...] = (
    ("rmse", "float64"),
    ("time", "float64"),
    ("samples", "int64"),
    ("collisions", "int64"),
    ("contact_time", "float64"),
    ("effort", "float64"),
    ("exits", "int64"),
    ("exit_time", "float64"),
    ("max_excursion", "float64"),
    ("max_excursion_any", "float64"),
    ("active_fraction", "float64"),
    ("min_clearance", "float64"),
)
"""Metric columns of a result row (:class:`~hcbf_qp.sim.metrics.AreaMetrics`) and their types."""

ROW_COLUMNS: tuple[tuple[str, str], ...] = (
    ("point", "int64"),
    ("key", "string"),
    ("operator", "int64"),
    ("condition", "string"),
    ("area", "string"),
    ("finished", "bool"),
    *METRIC_COLUMNS,
    ("error", "string"),
)
"""Columns of ``results`` after the axis columns (which come first, one per swept parameter)."""

DIFF_COLUMNS: tuple[tuple[str, str], ...] = (
    ("point", "int64"),
    ("key", "string"),
    ("condition", "string"),
    ("baseline", "string"),
    ("area", "string"),
    ("metric", "string"),
    ("n", "int64"),
    ("mean", "float64"),
    ("ci_low", "float64"),
    ("ci_high", "float64"),
    ("wilcoxon_p", "float64"),
    ("ttest_p", "float64"),
    ("rank_biserial", "float64"),
    ("cohen_dz", "float64"),
    ("significant", "bool"),
    ("caveats", "string"),
)
"""Columns of ``differences`` after the axis columns."""


def point_path(out: str | os.PathLike[str], key: str) -> Path:
    """The file of the point with ``key`` under ``out``.

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    key : str
        The point's key.
    """
    return Path(out) / "points" / f"{key}.json"


def write_point(out: str | os.PathLike[str], record: Mapping[str, Any]) -> Path:
    """Write one finished point's record atomically (its ``key`` names the file).

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    record : mapping
        What :func:`~hcbf_qp.sweep.run.run_point` returned (JSON-plain, with ``key``).
    """
    p = point_path(out, str(record["key"]))
    p.parent.mkdir(parents=True, exist_ok=True)
    return atomic.write_json(p, dict(record), indent=None, sort_keys=True)


def load_done(out: str | os.PathLike[str], points: Sequence[Point]) -> dict[str, dict[str, Any]]:
    """The finished records among ``points`` (by key); unreadable files count as not done.

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    points : sequence of Point
        The points of the spec.
    """
    done: dict[str, dict[str, Any]] = {}
    for pt in points:
        p = point_path(out, pt.key)
        if not p.is_file():
            continue
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and rec.get("key") == pt.key:
            done[pt.key] = rec
    return done


def write_spec(out: str | os.PathLike[str], spec: SweepSpec, points: Sequence[Point]) -> list[Path]:
    """Write the spec (``spec.toml`` as given, else ``spec.json``) and ``sweep.json`` beside the results.

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    spec : SweepSpec
        The spec.
    points : sequence of Point
        Its points.
    """
    from .. import __version__

    o = Path(out)
    written = []
    if spec.source is not None:
        written.append(atomic.write_text(o / "spec.toml", spec.source))
    else:
        written.append(atomic.write_json(o / "spec.json", spec.to_dict()))
    doc = {
        "hcbf_qp": __version__,
        "spec": spec.to_dict(),
        "points": [{"index": p.index, "key": p.key, "values": p.values, "config": p.config} for p in points],
    }
    written.append(atomic.write_json(o / "sweep.json", doc))
    return written


def _axis_type(vals: Sequence[Any]) -> str:
    present = [v for v in vals if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return "bool"
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return "int64"
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return "float64"
    return "string"


def _axis_cell(v: Any, kind: str) -> Any:
    if v is None:
        return None
    if kind == "string":
        return v if isinstance(v, str) else json.dumps(v)
    if kind == "float64":
        return float(v)
    return v


def build_tables(
    spec: SweepSpec, points: Sequence[Point], records: Mapping[str, Mapping[str, Any]]
) -> tuple[Any, Any]:
    """The ``results`` and ``differences`` tables (:class:`pyarrow.Table`) of the finished points.

    Points are taken in order; a point without a record is left out; a point that raised
    has one ``results`` row with its ``error`` (other columns null) and no differences.

    Parameters
    ----------
    spec : SweepSpec
        The spec (its axes name the leading columns).
    points : sequence of Point
        Its points.
    records : mapping of str to mapping
        Finished records by key.
    """
    import pyarrow as pa

    axis_names = [a.name for a in spec.axes] + (["seed"] if spec.seeds else [])
    kinds = {n: _axis_type([p.values.get(n) for p in points]) for n in axis_names}
    types = {"float64": pa.float64(), "int64": pa.int64(), "string": pa.string(), "bool": pa.bool_()}

    rows: dict[str, list[Any]] = {n: [] for n in axis_names}
    for n, _ in ROW_COLUMNS:
        rows[n] = []
    drows: dict[str, list[Any]] = {n: [] for n in axis_names}
    for n, _ in DIFF_COLUMNS:
        drows[n] = []
    for pt in points:
        rec = records.get(pt.key)
        if rec is None:
            continue
        body = rec.get("rows") or []
        if rec.get("error") is not None:
            body = [{"error": rec["error"]}]
        for r in body:
            for n in axis_names:
                rows[n].append(_axis_cell(pt.values.get(n), kinds[n]))
            rows["point"].append(pt.index)
            rows["key"].append(pt.key)
            for n, _ in ROW_COLUMNS[2:]:
                rows[n].append(r.get(n))
        for dd in rec.get("differences") or []:
            for n in axis_names:
                drows[n].append(_axis_cell(pt.values.get(n), kinds[n]))
            drows["point"].append(pt.index)
            drows["key"].append(pt.key)
            for n, _ in DIFF_COLUMNS[2:]:
                drows[n].append(dd.get(n))

    def table(cols: dict[str, list[Any]], spec_cols: Sequence[tuple[str, str]]) -> Any:
        schema = [pa.field(n, types[kinds[n]]) for n in axis_names]
        schema += [pa.field(n, types[t]) for n, t in spec_cols]
        return pa.table(
            {f.name: pa.array(cols[f.name], type=f.type) for f in schema}, schema=pa.schema(schema)
        )

    return table(rows, ROW_COLUMNS), table(drows, DIFF_COLUMNS)


def write_tables(out: str | os.PathLike[str], results: Any, differences: Any) -> list[Path]:
    """Write both tables as Parquet and CSV, each file atomically.

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    results, differences : pyarrow.Table
        From :func:`build_tables`.
    """
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    o = Path(out)
    written = []
    for name, tab in (("results", results), ("differences", differences)):
        with atomic.atomic_path(o / f"{name}.parquet") as tmp:
            pq.write_table(tab, tmp)
        written.append(o / f"{name}.parquet")
        with atomic.atomic_path(o / f"{name}.csv") as tmp:
            pcsv.write_csv(tab, tmp)
        written.append(o / f"{name}.csv")
    return written


def read_results(out: str | os.PathLike[str], which: str = "results") -> Any:
    """Read a sweep's table back as a :class:`pandas.DataFrame` (from its Parquet file).

    Parameters
    ----------
    out : str or path-like
        The sweep's output folder.
    which : {"results", "differences"}
        Which table.
    """
    if which not in ("results", "differences"):
        raise InvalidInputError("which", which, "'results' or 'differences'")
    import pandas as pd

    p = Path(out) / f"{which}.parquet"
    if not p.is_file():
        raise InvalidInputError("out", str(out), f"a sweep folder with {which}.parquet", "not found")
    return pd.read_parquet(p)

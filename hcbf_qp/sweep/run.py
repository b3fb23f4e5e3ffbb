r"""Run a sweep's points: in this process, on an embedded Dask ``LocalCluster``, or on a remote scheduler.

:func:`run_point` is one point, a pure function of its configuration: it draws the cohort
(:func:`~hcbf_qp.sim.operator_params.operator_streams` of the point's seed; operator ``i``
keeps parameter and noise stream ``i``, so every condition of the point sees the same
operators and the same noise: a paired comparison), simulates every operator under every
condition (:func:`~hcbf_qp.sim.loop.simulate`, :func:`~hcbf_qp.sim.metrics.compute_metrics`),
and computes the paired differences condition - baseline per area and metric
(:func:`hcbf_qp.stats.paired_difference`, bootstrap seed 0). A point that raises returns its
error instead (``"Type: message"``), which is recorded and does not stop the sweep.

:func:`run_sweep` resolves the spec's points, skips those already finished in the output
folder (:func:`~hcbf_qp.sweep.store.load_done`), submits the others to Dask as one task each
(``client.submit(run_point, ...)``), writes each point's file atomically as it completes
(``distributed.as_completed``; progress on stderr), then rebuilds the tables from every
finished point. Nothing in a point's rows depends on where it ran: the same spec gives the
same tables in one process, on a ``LocalCluster`` and on a remote cluster. A task lost with
its worker (Dask's ``KilledWorker``, a lost connection) is reported as not run, and left for
the next run; only the point's own errors are stored.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..errors import InvalidInputError
from . import store
from .spec import Point, SweepSpec, load_spec

__all__ = ["INLINE", "SweepRun", "run_point", "run_sweep"]

INLINE = "inline"
"""The ``scheduler`` value that runs every point in this process, without Dask."""

_SIGNIFICANCE = 0.05


def _simulate_point(
    config: Mapping[str, Any], baseline: str, metrics: Sequence[str]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    from ..sim.controllers import Automation, Proposed, SimpleHSC
    from ..sim.joystick import JoystickParams
    from ..sim.loop import simulate
    from ..sim.metrics import compute_metrics
    from ..sim.operator import SimulatedOperator
    from ..sim.operator_params import OperatorParams, operator_streams, sample_operator
    from ..sim.scenario import default_scenario
    from ..stats import paired_difference

    sc_kw = dict(config["scenario"])
    if "origin" in sc_kw:
        sc_kw["origin"] = tuple(sc_kw["origin"])
    scenario = default_scenario(**sc_kw)
    joystick = JoystickParams(**config["joystick"])
    base = replace(OperatorParams(), **config["nominal"])
    streams = operator_streams(int(config["operators"]), int(config["seed"]))
    ops = [
        replace(sample_operator(np.random.default_rng(par), base), **config["operator"]) for par, _ in streams
    ]
    shared = {k: v for k, v in config["law"].items() if k in ("K", "C", "alpha_max")}
    rows: list[dict[str, Any]] = []
    values: dict[tuple[str, str, str], list[float]] = {}
    for cond in config["conditions"]:
        ctrl: Any = None
        if cond == "proposed" or cond.startswith("formulation:"):
            own = cond == "proposed"
            # one controller per condition: its shield is built once, each run resets it
            ctrl = Proposed(
                config["formulation"] if own else cond[12:],
                config["backend"] if own else "auto",
                options=config["law"] if own else shared,
                eps=config["eps"],
                rate_limit=config["rate_limit"],
                saturation=config["saturation"],
            )
        for i, op in enumerate(ops):
            if ctrl is None or not ctrl.has_region:
                ctrl = SimpleHSC() if cond == "simple_hsc" else Automation()
            log = simulate(
                SimulatedOperator(op), ctrl, scenario=scenario, joystick=joystick, seed=streams[i][1]
            )
            m = compute_metrics(log, ctrl if ctrl.has_region else None)
            for area, am in m.areas.items():
                row = {"operator": i, "condition": cond, "area": area, "finished": m.finished}
                row.update(asdict(am))
                row["error"] = None
                rows.append(row)
                for met in metrics:
                    v = row.get(met)
                    if v is not None:
                        values.setdefault((cond, area, met), []).append(float(v))
    diffs: list[dict[str, Any]] = []
    for cond in config["conditions"]:
        if cond == baseline:
            continue
        for area in ("A", "B", "C", "all"):
            for met in metrics:
                a, b = values.get((cond, area, met)), values.get((baseline, area, met))
                if not a or not b or len(a) != len(b):
                    continue
                d = paired_difference(a, b, label=f"{met} {area}: {cond} - {baseline}", seed=0)
                diffs.append(
                    {
                        "condition": cond,
                        "baseline": baseline,
                        "area": area,
                        "metric": met,
                        "n": d.n,
                        "mean": d.mean,
                        "ci_low": d.ci_low,
                        "ci_high": d.ci_high,
                        "wilcoxon_p": d.wilcoxon_p,
                        "ttest_p": d.ttest_p,
                        "rank_biserial": d.rank_biserial,
                        "cohen_dz": d.cohen_dz,
                        "significant": d.significant(_SIGNIFICANCE),
                        "caveats": "; ".join(d.caveats),
                    }
                )
    return rows, diffs


def run_point(
    config: Mapping[str, Any],
    baseline: str = "simple_hsc",
    metrics: Sequence[str] = ("rmse", "time"),
    key: str = "",
) -> dict[str, Any]:
    """Run one point (see the module docstring); never raises for the point's own errors.

    Parameters
    ----------
    config : mapping
        The point's full configuration (:attr:`~hcbf_qp.sweep.spec.Point.config`).
    baseline : str
        The condition the others are compared against.
    metrics : sequence of str
        Metrics of the paired differences.
    key : str
        The point's key, carried into the record.

    Returns
    -------
    dict
        JSON-plain: ``key``, ``hcbf_qp`` (version), ``config``, ``rows`` (per operator x
        condition x area: the metrics of :class:`~hcbf_qp.sim.metrics.AreaMetrics`),
        ``differences`` (per condition x area x metric), ``error`` (None, or
        ``"Type: message"`` with empty rows), ``elapsed`` and ``cpu`` (s, wall clock and this
        process's CPU time: in the point's file only, never in the tables).
    """
    from .. import __version__

    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        rows, diffs = _simulate_point(config, baseline, metrics)
        error = None
    except Exception as exc:  # recorded with the point; the sweep goes on
        rows, diffs, error = [], [], f"{type(exc).__name__}: {exc}"
    return {
        "key": key,
        "hcbf_qp": __version__,
        "config": dict(config),
        "rows": rows,
        "differences": diffs,
        "error": error,
        "elapsed": time.perf_counter() - t0,
        "cpu": time.process_time() - c0,
    }


@dataclass
class SweepRun:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    out : pathlib.Path
        The output folder.
    points : list of Point
    computed : list of str
        Keys of the points run now.
    skipped : list of str
        Keys of the points already finished before this run.
    errors : dict of str to str
        Points whose own run raised (recorded; by key).
    lost : dict of str to str
        Points not finished because their task was lost (worker killed, connection lost):
        not recorded, run again next time.
    results, differences : pyarrow.Table
        The tables of every finished point.
    files : list of pathlib.Path
        The tables and spec files written.
    elapsed : float
        Wall time of this run (s).
    complete : bool
        Every point is finished (its own error counts as finished).
    """

    out: Path
    points: list[Point]
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    lost: dict[str, str] = field(default_factory=dict)
    results: Any = None
    differences: Any = None
    files: list[Path] = field(default_factory=list)
    elapsed: float = 0.0
    complete: bool = False

    def summary(self) -> str:
        """One line for the console."""
        s = (
            f"{len(self.points)} points: {len(self.computed)} run, {len(self.skipped)} already done, "
            f"{len(self.errors)} raised, {len(self.lost)} lost; {self.elapsed:.1f} s"
        )
        return s


def _probe(address: str) -> None:
    """Fail at once (``OSError``) when nothing listens at a ``tcp://HOST:PORT`` address."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(address)
    if u.scheme in ("tcp", "tls") and u.hostname and u.port:
        socket.create_connection((u.hostname, u.port), timeout=10).close()


def _bar(total: int, progress: bool, desc: str) -> Any:
    if not progress or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="point", file=sys.stderr)


def _inline(
    todo: Sequence[Point], spec: SweepSpec
) -> Iterator[tuple[Point, dict[str, Any] | None, str | None]]:
    for pt in todo:
        yield pt, run_point(pt.config, spec.baseline, spec.metrics, pt.key), None


def _dask(
    todo: Sequence[Point], spec: SweepSpec, client: Any
) -> Iterator[tuple[Point, dict[str, Any] | None, str | None]]:
    from distributed import as_completed

    futures = {}
    for pt in todo:
        fut = client.submit(
            run_point, pt.config, spec.baseline, list(spec.metrics), pt.key, key=f"hcbf-qp-point-{pt.key}"
        )
        futures[fut] = pt
    for fut in as_completed(list(futures)):
        pt = futures[fut]
        try:
            rec = fut.result()
        except Exception as exc:  # the task was lost (KilledWorker, connection): not the point's error
            yield pt, None, f"{type(exc).__name__}: {exc}"
        else:
            yield pt, rec, None
        fut.release()


def run_sweep(
    spec: SweepSpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    retry_errors: bool = False,
) -> SweepRun:
    """Run every point of ``spec`` not yet finished in ``out``; write the point files and the tables.

    Parameters
    ----------
    spec : SweepSpec, or str / path-like of a TOML spec
        What to run.
    out : str or path-like
        Output folder (created; checked writable before any work).
    scheduler : str, optional
        ``None`` (default): an embedded Dask ``LocalCluster`` of ``workers`` single-threaded
        worker processes; ``"inline"``: every point in this process, no Dask; or the address
        of a running Dask scheduler (``"tcp://HOST:PORT"``).
    workers : int, optional
        Worker processes of the embedded ``LocalCluster`` (default: the CPU count, at most
        the number of points to run). Not used otherwise.
    progress : bool
        A progress bar on stderr (completed points).
    retry_errors : bool
        Run again the points whose earlier run raised (default: they count as finished).

    Returns
    -------
    SweepRun

    Raises
    ------
    InvalidInputError
        A bad spec, output folder, ``workers`` or ``scheduler`` (before any work).
    """
    t0 = time.perf_counter()
    sp = spec if isinstance(spec, SweepSpec) else load_spec(spec)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidInputError("workers", workers, "an integer >= 1")
    if (
        scheduler is not None
        and scheduler != INLINE
        and not (isinstance(scheduler, str) and "://" in scheduler)
    ):
        raise InvalidInputError(
            "scheduler", scheduler, f"None, {INLINE!r} or a scheduler address tcp://HOST:PORT"
        )
    try:
        import pyarrow  # noqa: F401

        if scheduler != INLINE:
            import distributed  # noqa: F401
    except ImportError as exc:
        raise InvalidInputError(
            "scheduler", scheduler, "the sweep extra installed: pip install 'hcbf-qp[sweep]'", str(exc)
        ) from exc
    o = atomic.check_writable_dir(out, what="out")
    (o / "points").mkdir(exist_ok=True)
    points = sp.points()
    files = store.write_spec(o, sp, points)
    done = store.load_done(o, points)
    if retry_errors:
        done = {k: v for k, v in done.items() if v.get("error") is None}
    run = SweepRun(out=o, points=points, files=files)
    seen: set[str] = set()
    todo: list[Point] = []
    for pt in points:
        if pt.key in done:
            run.skipped.append(pt.key)
        elif pt.key not in seen:  # identical configurations are one point
            todo.append(pt)
        seen.add(pt.key)
    bar = _bar(len(todo), progress, f"sweep {sp.name}")
    cluster = client = None
    try:
        if scheduler == INLINE or not todo:
            stream = _inline(todo, sp)
        else:
            from distributed import Client, LocalCluster

            if scheduler is None:
                n = workers if workers is not None else max(1, min(os.cpu_count() or 1, len(todo)))
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=40,
                )
                client = Client(cluster)
            else:
                try:
                    _probe(scheduler)
                    client = Client(scheduler, timeout=30)
                except (OSError, TimeoutError) as exc:
                    raise InvalidInputError(
                        "scheduler", scheduler, "the address of a running Dask scheduler", str(exc)
                    ) from exc
            stream = _dask(todo, sp, client)
        for pt, rec, lost in stream:
            if rec is None:
                run.lost[pt.key] = str(lost)
            else:
                store.write_point(o, rec)
                done[pt.key] = rec
                run.computed.append(pt.key)
                if rec.get("error") is not None:
                    run.errors[pt.key] = rec["error"]
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    run.complete = not run.lost and all(pt.key in done for pt in points)
    run.results, run.differences = store.build_tables(sp, points, done)
    run.files += store.write_tables(o, run.results, run.differences)
    run.elapsed = time.perf_counter() - t0
    return run

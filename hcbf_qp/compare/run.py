"""The driver: every formulation on the same scenario with the same seeds.

:func:`compare` validates its arguments before anything runs (:func:`check_backend_name`, the
counts, the seed), builds one job per formulation and run, runs them in this process or in a
pool of worker processes (:func:`hcbf_qp.compare.pilot._pilot_run`, :func:`_stress_run`; the
numbers do not depend on the number of workers) and collects the records into a
:class:`~hcbf_qp.compare.comparison.Comparison`.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from typing import Any

from .._validate import check_choice
from ..errors import HcbfError, OutOfRangeError, ShapeError, UnknownNameError
from ..formulation import available_formulations, builtin_formulations, make_formulation
from .comparison import Comparison
from .pilot import _pilot_run
from .records import PAPER, FormulationResult, RunRecord
from .stress import StressConfig, stress_episode
from .stress_metrics import stress_record

__all__ = ["SCENARIOS", "check_backend_name", "compare", "default_formulations"]

SCENARIOS: tuple[str, ...] = ("pilot", "stress")
"""The scenarios :func:`compare` runs (described in :mod:`hcbf_qp.compare`)."""


def check_backend_name(backend: Any) -> str:
    """``backend`` if it is ``"auto"`` or a known backend name, else a typed error listing them.

    Whether a known backend is installed and suits each formulation is decided per formulation
    (one that cannot use it is reported as not run); a name that is no backend at all is the
    caller's error, raised before anything runs.

    Parameters
    ----------
    backend : str
        ``"auto"`` or a name of :data:`hcbf_qp.solvers.REGISTRY`.

    Raises
    ------
    UnknownNameError
        Not ``"auto"`` and not a known backend (the message lists the known ones).
    """
    from ..solvers import REGISTRY

    if not isinstance(backend, str):
        raise ShapeError("backend", backend, "a backend name (str)")
    known = ["auto", *(s.name for s in REGISTRY)]
    if backend not in known:
        raise UnknownNameError("backend", backend, "one of " + ", ".join(map(repr, known)))
    return backend


def default_formulations() -> tuple[str, ...]:
    """The built-in formulations, the paper's circle first."""
    names = list(builtin_formulations())
    names.sort(key=lambda n: (n != "circle", n))
    return tuple(names)


def _stress_run(job: tuple[Any, ...]) -> RunRecord:
    spec, backend, options, i, seed, cfg, vehicle = job
    if vehicle != "single_integrator":  # issue 16: the ROV's episode (sim/vehicle_stress), its units
        from ..sim.vehicle_rov import RovRegionLaw
        from ..sim.vehicle_stress import rov_stress_episode

        rec = stress_record(rov_stress_episode(RovRegionLaw(spec, backend), seed), i, cfg)  # type: ignore[arg-type]
        rec.collisions, rec.clearance = 0, None  # no obstacle in the ROV's episode
        return rec
    form = make_formulation(spec, **options)
    shield = form.shield(backend)
    return stress_record(stress_episode(form, shield, seed, cfg), i, cfg)


def compare(
    formulations: Sequence[Any] | None = None,
    *,
    scenario: str = "pilot",
    backend: str = "auto",
    operators: int = 2,
    episodes: int = 4,
    seed: int = 0,
    include_paper: bool = True,
    options: dict[str, dict[str, Any]] | None = None,
    stress: StressConfig | None = None,
    jobs: int = 1,
    progress: bool = False,
    vehicle: str = "single_integrator",
) -> Comparison:
    """Run every formulation on the same scenario with the same seeds.

    Parameters
    ----------
    formulations : sequence, optional
        Names, file paths, ``module:attribute`` strings or Formulation subclasses
        (:func:`hcbf_qp.formulation.load_formulation`); default every built-in.
    scenario : {"pilot", "stress"}
        See the module docstring.
    backend : str
        ``"auto"`` (each formulation's default: the closed form where it applies) or one backend
        for all (a formulation it cannot solve is reported as not run).
    operators : int
        Pilot cohort size (operators ``0 .. operators - 1`` of the seed's cohort).
    episodes : int
        Stress episodes (seeds ``seed .. seed + episodes - 1``).
    seed : int
    include_paper : bool
        Add the paper's closed form as the first row (pilot only; in the stress scenario the
        ``circle`` row is it, through the shield's closed form).
    options : dict of str to dict, optional
        Per formulation name: its gains and options.
    stress : StressConfig, optional
    jobs : int
        Worker processes (results do not depend on it, times do).
    progress : bool
        A tqdm bar on stderr.
    vehicle : str
        ``"single_integrator"`` (default) or ``"rov"``: the ROV's constructions
        (:data:`hcbf_qp.sim.vehicle_rov.ROV_FORMULATIONS`, the default there) on its plant, in the
        pilot task or its stress episode (:mod:`hcbf_qp.sim.vehicle_stress`); no ``paper`` row;
        effort in N^2 s.
    """
    check_choice("scenario", scenario, SCENARIOS)
    from ..sim.vehicle import check_pilot_options, check_vehicle, default_backend

    if check_vehicle(vehicle) != "single_integrator" and formulations is None:
        from ..sim.vehicle_rov import ROV_FORMULATIONS

        formulations = ROV_FORMULATIONS
    check_backend_name(backend)
    for name, v in (("operators", operators), ("episodes", episodes), ("jobs", jobs)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise OutOfRangeError(name, v, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OutOfRangeError("seed", seed, "an integer >= 0")
    specs = list(default_formulations() if formulations is None else formulations)
    opts = dict(options or {})
    cfg = stress if stress is not None else StressConfig()
    results: list[FormulationResult] = []
    jobs_list: list[tuple[int, Any, tuple[Any, ...]]] = []
    if scenario == "pilot":
        from ..sim.operator_params import operator_streams, sample_operators

        ops = sample_operators(operators, seed)
        streams = operator_streams(operators, seed)
        n_runs = operators
    else:
        n_runs = episodes
    si = vehicle == "single_integrator"
    entries: list[Any] = ([PAPER] if include_paper and scenario == "pilot" and si else []) + specs
    for spec in entries:
        key = spec if isinstance(spec, str) else getattr(spec, "name", repr(spec))
        o = dict(opts.get(key, {}))
        if not si:  # issue 16: a construction of the vehicle's (sim/vehicle_rov)
            be = default_backend(vehicle) if backend == "auto" else backend
            try:
                check_pilot_options(vehicle, spec, be)
            except HcbfError as exc:
                err = f"{type(exc).__name__}: {exc}"
                results.append(FormulationResult(str(key), be, 0, "", [], error=err))
                continue
            res = FormulationResult(str(spec), be, 1, f"the region's high-order row on the {vehicle}", [])
        elif spec == PAPER:
            res = FormulationResult(
                PAPER, "closed_form", 1, "the paper's closed form (paper.proposed_law)", []
            )
            be = "closed_form"
        else:
            form = make_formulation(spec, **o)  # an unknown name or option is the caller's error
            try:
                be = form.default_backend() if backend == "auto" else backend
                if be not in form.backends():
                    raise OutOfRangeError(
                        "backend", be, "one of " + ", ".join(form.backends()) + f" for {form.name!r}"
                    )
                if scenario == "pilot" and "alpha_axes" in form.needs:
                    raise OutOfRangeError(
                        "formulation", form.name, "one the pilot's single gripper can drive"
                    )
            except HcbfError as exc:
                results.append(
                    FormulationResult(
                        str(key),
                        "" if backend == "auto" else backend,
                        0,
                        "",
                        [],
                        error=f"{type(exc).__name__}: {exc}",
                    )
                )
                continue
            res = FormulationResult(
                form.name,
                be,
                form.row_count,
                form.description,
                [],
            )
        results.append(res)
        idx = len(results) - 1
        for i in range(n_runs):
            if scenario == "pilot":
                job: tuple[Any, ...] = (spec, be, o, i, ops[i], streams[i][1], vehicle)
            else:
                job = (spec, be, o, i, seed + i, cfg, vehicle)
            jobs_list.append((idx, scenario, job))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs_list), desc=f"compare ({scenario})", unit="run", file=sys.stderr)
    fn = _pilot_run if scenario == "pilot" else _stress_run
    try:
        if jobs == 1:
            recs = []
            for _, _, job in jobs_list:
                recs.append(fn(job))
                if bar is not None:
                    bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as ex:
                recs = []
                for r in ex.map(fn, [j for _, _, j in jobs_list]):
                    recs.append(r)
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    for (idx, _, _), rec in zip(jobs_list, recs):
        results[idx].runs.append(rec)
    config = {
        "scenario": scenario,
        "backend": backend,
        "operators": operators if scenario == "pilot" else None,
        "episodes": episodes if scenario == "stress" else None,
        "seed": seed,
        "stress": asdict(cfg) if scenario == "stress" and si else None,
        "options": opts,
        "formulations": [str(s) if isinstance(s, str) else getattr(s, "name", repr(s)) for s in specs],
        "available": list(available_formulations()),
    } | ({} if si else {"vehicle": vehicle})
    return Comparison(scenario, seed, n_runs, results, config)

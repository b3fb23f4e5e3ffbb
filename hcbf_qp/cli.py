"""The ``hcbf-qp`` command.

Subcommands: ``reproduce`` (the pilot experiment), ``crosscheck`` (every route against the
closed form), ``compare-formulations`` (every formulation on the same scenario), ``sweep``
(parameter sweeps on Dask), ``calibrate`` (fit the operator model on the baseline) and
``experiment`` (the human-in-the-loop bench: ``run``, ``analyze DIR``, ``calibrate``, ``devices``).

Each subcommand is one function decorated with :func:`command`, which declares its name,
help and arguments; :func:`main` builds the parser from the registry. Adding a subcommand
(``crosscheck``, ``compare-formulations``, ...) is adding one such function::

    @command("crosscheck", "compare every QP backend with the closed form",
             arg("--cases", type=int, default=1000, help="random cases"))
    def _crosscheck(args: argparse.Namespace) -> int:
        ...
        return 0

Exit status: 0 success, 2 bad arguments or input (the error message names the argument),
1 when a run did not show what it should (``reproduce --strict``; ``crosscheck`` when a route
is outside its stated tolerance or failed; ``compare-formulations`` when every run raised),
130 on Ctrl-C. :func:`main` gives every subcommand the same handling: a typed error of the
package (or an ``OSError``) is one line on stderr and exit 2, Ctrl-C is one line
(``interrupted``) and exit 130, never a traceback. Commands check their output paths before
any work (:func:`hcbf_qp.atomic.check_writable_dir`, :func:`~hcbf_qp.atomic.check_writable_file`)
and write their files atomically.

Loading a formulation from a file, a module or an entry point (``--formulation``,
``compare-formulations FORMULATION``) imports it, which runs its code: trusted code only.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .errors import HcbfError

__all__ = ["arg", "command", "main"]


@dataclass(frozen=True)
class _Arg:
    flags: tuple[str, ...]
    kwargs: dict[str, Any]


@dataclass(frozen=True)
class _Command:
    name: str
    help: str
    args: tuple[_Arg, ...]
    run: Callable[[argparse.Namespace], int]


_COMMANDS: dict[str, _Command] = {}


def arg(*flags: str, **kwargs: Any) -> _Arg:
    """An argument of a subcommand: the arguments of :meth:`argparse.ArgumentParser.add_argument`."""
    return _Arg(flags, kwargs)


def command(
    name: str, help: str, *args: _Arg
) -> Callable[[Callable[[argparse.Namespace], int]], Callable[..., int]]:
    """Register the decorated function as subcommand ``name``; it returns the exit status."""

    def deco(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        _COMMANDS[name] = _Command(name, help, tuple(args), fn)
        return fn

    return deco


def _int_at_least(low: int, expected: str) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``>= low``, else "expected {expected}, got ..."."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from exc
        if v < low:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return v

    return parse


_positive_int = _int_at_least(1, "a positive integer")
_nonnegative_int = _int_at_least(0, "an integer >= 0")


@command(
    "reproduce",
    "run the simulated pilot experiment (Sato & Wada 2025): Table 1, Figs. 4-6, metrics as JSON and CSV",
    arg("--operators", type=_positive_int, default=4, help="cohort size (default 4, as in the paper)"),
    arg("--seed", type=_nonnegative_int, default=0, help="cohort seed (default 0)"),
    arg("--out", default="results", metavar="DIR", help="output folder (default results/)"),
    arg(
        "--formulation",
        default="circle",
        help="region formulation: a built-in name (circle, ellipse, per_axis, ...), a file my_shape.py "
        "or module:attribute (default circle); a file or module is imported, which runs its code: "
        "trusted code only",
    ),
    arg(
        "--backend",
        default=None,
        help="region-law backend: closed_form, auto or any installed QP backend the formulation supports "
        "(default: closed_form for the circle, else the formulation's default)",
    ),
    arg(
        "--rate-limit",
        default="derived",
        choices=("derived", "as_printed"),
        dest="rate_limit",
        help="contraction-limit rule of the Table 1 runs (the other rule is run for the exit comparison)",
    ),
    arg(
        "--origin",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("X", "Y"),
        help="start of the path in m (default 0 0); only the as-printed rate limit depends on it",
    ),
    arg("--jobs", type=_positive_int, default=1, help="worker processes (results do not depend on it)"),
    arg("--threads", type=_positive_int, default=None,
        help="threads of the compiled lockstep kernel (default: $HCBF_QP_THREADS, else the cores this "
             "process may use; results do not depend on it)"),
    arg(
        "--engine",
        default="auto",
        choices=("auto", "lockstep", "lockstep_numpy", "sequential"),
        help="lockstep: all runs together (the compiled kernel with the fast extra, else numpy arrays); "
        "lockstep_numpy: in numpy arrays; sequential: run after run; auto (default): the kernel if numba "
        "is installed, else lockstep for large cohorts (results do not depend on it)",
    ),
    arg("--vehicle", default="single_integrator", choices=("single_integrator", "rov"),
        help="the vehicle: the paper's single integrator (default) or the BlueROV2 Heavy (thrust, drag; "
             "formulation circle or circle_growth, docs/rov.md)"),
    arg("--no-figures", action="store_true", help="skip the PNG figures"),
    arg("--no-progress", action="store_true", help="no progress bar on stderr"),
    arg("--strict", action="store_true", help="exit 1 unless the paper's findings hold for the cohort mean"),
)
def _reproduce(args: argparse.Namespace) -> int:
    from .atomic import check_writable_dir
    from .sim.reproduce import CohortConfig, format_table1, reproduce

    check_writable_dir(args.out, what="--out")  # before anything runs
    cfg = CohortConfig(
        operators=args.operators,
        seed=args.seed,
        formulation=args.formulation,
        backend=(args.backend if args.backend is not None
                 else _default_backend(args.formulation, args.vehicle)),
        rate_limit=args.rate_limit,
        origin=(float(args.origin[0]), float(args.origin[1])),
        vehicle=args.vehicle,
    )
    t0 = time.perf_counter()
    res, files = reproduce(
        cfg, args.out, jobs=args.jobs, progress=not args.no_progress, figures=not args.no_figures,
        engine=args.engine, threads=args.threads,
    )
    wall = time.perf_counter() - t0
    print(format_table1(res))
    print()
    print(f"wrote {len(files)} files to {args.out}: " + ", ".join(f.name for f in files))
    print(f"wall time {wall:.1f} s", file=sys.stderr)
    if args.strict:
        ch = res.checks()
        keys = (
            "rmse_A_proposed_lower",
            "rmse_B_proposed_higher",
            "rmse_C_proposed_lower",
            "time_total_proposed_shorter",
        )
        if not all(ch[k]["holds_for_mean"] for k in keys):
            return 1
    return 0


def _default_backend(formulation: str, vehicle: str = "single_integrator") -> str:
    """``closed_form`` for the circle (the paper's law), else the formulation's own default."""
    if vehicle != "single_integrator":  # issue 16: the vehicle's own (a QP for the thrust limits)
        from .sim.vehicle import default_backend

        return default_backend(vehicle)
    if formulation == "circle":
        return "closed_form"
    from .formulation import make_formulation

    try:
        return make_formulation(formulation).default_backend()
    except HcbfError:  # reported by name when the cohort is configured
        return "closed_form"


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from exc
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


@command(
    "crosscheck",
    "cross-check a formulation (default the paper's circle): every route and backend against the "
    "reference (the closed form for the circle, else the exact QP answer), finite differences of "
    "every derivative",
    arg("formulation", nargs="?", default=None, metavar="FORMULATION",
        help="a built-in name, a file (my_shape.py) or module:attribute (default: circle, against the "
             "closed form); a file or module is imported, which runs its code: trusted code only"),
    arg("--cases", type=_positive_int, default=None,
        help="random cases (default 1000 for the circle, 60 for another formulation)"),
    arg("--seed", type=_nonnegative_int, default=0, help="seed of the random cases (default 0)"),
    arg("--file", default=None, metavar="CASES.json",
        help="cases from a JSON file: a list of objects with x_a, x_h, alpha, alpha_dot, xh_dot, u_c, "
             "K, C, alpha_max (the circle), or with the Context fields the formulation needs"),
    arg("--routes", nargs="+", default=None, metavar="ROUTE",
        help="routes to run: closed_form, batched, symbolic, shield:<backend> (default all installed "
             "but the known-inaccurate shield:casadi_qpoases, which runs only when named; another "
             "formulation: shield:<backend> for the backends that support it)"),
    arg("--json", default=None, metavar="OUT", dest="json_out",
        help="write every route's name, tolerance and u_b per case (null where it failed), and the "
             "finite differences, as JSON"),
    arg("--K", type=_positive_float, default=None,
        help="gain K (default 1 for the circle's random cases, else the formulation's own)"),
    arg("--C", type=_positive_float, default=None,
        help="gain C (default 1 for the circle's random cases, else the formulation's own)"),
    arg("--alpha-max", type=_positive_float, default=None, dest="alpha_max",
        help="alpha_max in m (default 2 for the circle's random cases, else the formulation's own)"),
    arg("--no-progress", action="store_true", help="no progress bar on stderr"),
)
def _crosscheck(args: argparse.Namespace) -> int:
    from .atomic import check_writable_file, write_json
    from .crosscheck import crosscheck, load_cases, load_contexts, random_cases

    if args.json_out:
        check_writable_file(args.json_out, what="--json")  # before anything runs
    circle = args.formulation in (None, "circle")
    gains = {k: v for k, v in (("K", args.K), ("C", args.C), ("alpha_max", args.alpha_max)) if v is not None}
    if circle:
        if args.file is not None:
            cases = load_cases(args.file)
        else:
            kw = {"K": 1.0, "C": 1.0, "alpha_max": 2.0, **gains}
            cases = random_cases(1000 if args.cases is None else args.cases, args.seed, **kw)
        report = crosscheck(cases, args.routes, progress=not args.no_progress)
    else:
        from .formulation import make_formulation, random_contexts

        form = make_formulation(args.formulation, **gains)
        if args.file is not None:
            ctxs = load_contexts(args.file, form)
        else:
            ctxs = random_contexts(form, 60 if args.cases is None else args.cases, args.seed)
        report = crosscheck(ctxs, args.routes, formulation=form)
    print(report.table())
    if args.json_out:
        write_json(args.json_out, report.to_json())
        print(f"wrote {args.json_out}")
    if not report.ok:
        print("some routes are outside their stated tolerance or failed (see above)", file=sys.stderr)
        return 1
    return 0


@command(
    "compare-formulations",
    "run every formulation (or the chosen ones) on the same scenario with the same seeds and print a "
    "table: region exits, effort, tracking error, infeasible steps, solve time",
    arg("formulations", nargs="*", metavar="FORMULATION",
        help="built-in names, files (my_shape.py) or module:attribute (default: every built-in); a "
             "file or module is imported, which runs its code: trusted code only"),
    arg("--scenario", default="pilot", choices=("pilot", "stress"),
        help="pilot: the simulated pilot experiment (default); stress: randomised adversarial episodes"),
    arg("--backend", default="auto",
        help="one backend for every formulation (default auto: each its own, the closed form where "
             "it applies)"),
    arg("--operators", type=_positive_int, default=2, help="pilot operators (default 2)"),
    arg("--episodes", type=_positive_int, default=4, help="stress episodes (default 4)"),
    arg("--seed", type=_nonnegative_int, default=0, help="seed (default 0)"),
    arg("--jobs", type=_positive_int, default=1, help="worker processes (the numbers do not depend on it)"),
    arg("--no-paper", action="store_true", help="leave out the paper's closed-form reference row (pilot)"),
    arg("--vehicle", default="single_integrator", choices=("single_integrator", "rov"),
        help="the vehicle: the paper's single integrator (default) or the BlueROV2 Heavy, whose "
             "constructions are circle and circle_growth (the default there; docs/rov.md)"),
    arg("--crosscheck", action="store_true",
        help="first cross-check each formulation: finite differences of every derivative, every backend"),
    arg("--cases", type=_positive_int, default=60, help="random cases of --crosscheck (default 60)"),
    arg("--json", default=None, metavar="OUT", dest="json_out",
        help="the numbers as JSON: written to OUT, or to stdout instead of the table with '--json -'"),
    arg("--no-progress", action="store_true", help="no progress bar on stderr"),
    arg("--strict", action="store_true",
        help="exit 1 if a run raised, a cross-check failed or (stress) an exit exceeded one step of motion"),
)
def _compare_formulations(args: argparse.Namespace) -> int:
    import json

    from .atomic import check_writable_file, write_json
    from .compare import check_backend_name, compare, default_formulations
    from .crosscheck import crosscheck
    from .formulation import make_formulation, random_contexts

    check_backend_name(args.backend)  # before anything runs
    if args.json_out and args.json_out != "-":
        check_writable_file(args.json_out, what="--json")
    names = list(args.formulations) or (list(default_formulations()) if args.vehicle == "single_integrator"
                                        else [])
    failed = False
    checks = []
    if args.crosscheck and args.vehicle == "single_integrator":
        for name in names:
            form = make_formulation(name)
            chk = crosscheck(random_contexts(form, args.cases, args.seed), formulation=form)
            checks.append(chk)
            failed |= not chk.ok
            if args.json_out != "-":
                print(chk.table())
                print()
    t0 = time.perf_counter()
    res = compare(
        names or None,  # None: the vehicle's own constructions
        scenario=args.scenario,
        backend=args.backend,
        operators=args.operators,
        episodes=args.episodes,
        seed=args.seed,
        include_paper=not args.no_paper,
        jobs=args.jobs,
        progress=not args.no_progress,
        vehicle=args.vehicle,
    )
    wall = time.perf_counter() - t0
    doc = res.to_json()
    if checks:
        doc["crosscheck"] = [c.to_json() for c in checks]
    if args.json_out == "-":
        print(json.dumps(doc, indent=1, allow_nan=False))
    else:
        print(res.table())
        if args.json_out:
            write_json(args.json_out, doc)
            print(f"wrote {args.json_out}")
    print(f"wall time {wall:.1f} s", file=sys.stderr)
    failed |= bool(res.problems())
    if res.nothing_ran():
        print("hcbf-qp compare-formulations: every run raised or was not run (see the table)",
              file=sys.stderr)
        return 1
    return 1 if (args.strict and failed) else 0


@command(
    "experiment",
    "the human-in-the-loop bench (docs/bench.md): 'run' participants on an SDL joystick, 'analyze DIR' "
    "(Table 1, paired comparisons, Figs. 4-6, loop timing), 'calibrate' the gripper, list 'devices'",
    arg("action", choices=("run", "analyze", "calibrate", "devices"), help="what to do"),
    arg("dir", nargs="?", default=None, help="analyze: the data folder"),
    arg("--participant", default=None,
        help="run: participant id (letters, digits, - and _; no names); analyze: whose figures"),
    arg("--out", default="bench-data", help="run: data folder (default bench-data)"),
    arg("--conditions", nargs="+", default=["proposed", "simple_hsc"],
        help="run: proposed, simple_hsc, automation or proposed/FORMULATION[/BACKEND] "
        "(default proposed simple_hsc)"),
    arg("--trials", type=_positive_int, default=3, help="run: measured trials per condition (default 3)"),
    arg("--practice", type=_nonnegative_int, default=1,
        help="run: practice trials per condition (default 1)"),
    arg("--t-max", type=_positive_float, default=150.0, help="run: time cap of a trial (s, default 150)"),
    arg("--seed", type=int, default=0, help="run: base seed (scripted input)"),
    arg("--rate-limit", choices=("derived", "as_printed"), default="derived",
        help="run: contraction-limit rule of the proposed method"),
    arg("--participant-number", type=_nonnegative_int, default=None,
        help="run: counterbalancing row (default: participants already in the folder)"),
    arg("--input", choices=("joystick", "keyboard", "mouse", "scripted"), default="joystick",
        help="run: input device; scripted drives a virtual joystick from the simulated operator"),
    arg("--device", type=_nonnegative_int, default=0,
        help="run/calibrate: SDL joystick index (see 'devices')"),
    arg("--mapping", default=None, help="run/calibrate: mapping file (JSON; docs/bench.md)"),
    arg("--headless", action="store_true", help="SDL's dummy video and audio drivers (no display)"),
    arg("--no-realtime", action="store_true", help="run: as fast as possible (tests and demonstrations)"),
    arg("--auto-continue", action="store_true", help="run: do not wait at the pause screen"),
    arg("--screenshot", default=None, help="run: save a frame of the first trial as PNG"),
    arg("--screenshot-at", type=_positive_float, default=5.0,
        help="run: task time of that frame (s, default 5)"),
    arg("--seconds", type=_positive_float, default=3.0, help="calibrate: length of each hold (s, default 3)"),
    arg("--json", dest="json_out", default=None, help="analyze: write the analysis as JSON"),
    arg("--figures", default=None, help="analyze: folder for Figs. 4-6 of one participant"),
    arg("--include-unfinished", action="store_true",
        help="analyze: also use trials stopped by the time cap"),
)
def _experiment(args: argparse.Namespace) -> int:
    from .experiment.commands import main as experiment_main

    return experiment_main(args)
@command(
    "sweep",
    "run a parameter sweep of the pilot experiment from a TOML spec on Dask (resumable; tidy Parquet/CSV)",
    arg("spec", metavar="SPEC.toml", help="the sweep spec (docs/sweeps.md)"),
    arg("--out", default=None, metavar="DIR", help="output folder (default sweeps/<spec name>)"),
    arg("--scheduler", default=None, metavar="ADDRESS",
        help="a running Dask scheduler tcp://HOST:PORT, or 'inline' for this process (default: an "
             "embedded LocalCluster)"),
    arg("--workers", type=_positive_int, default=None, help="LocalCluster worker processes (default: CPUs)"),
    arg("--retry-errors", action="store_true", help="run again the points whose earlier run raised"),
    arg("--plot", action="store_true", help="also draw each axis against each metric with confidence bands"),
    arg("--no-progress", action="store_true", help="no progress bar on stderr"),
)
def _sweep(args: argparse.Namespace) -> int:
    from .sweep.run import run_sweep
    from .sweep.spec import load_spec

    spec = load_spec(args.spec)
    out = args.out if args.out is not None else f"sweeps/{spec.name}"
    res = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.no_progress, retry_errors=args.retry_errors)
    print(res.summary())
    for key, err in res.errors.items():
        print(f"point {key} raised: {err}")
    for key, err in res.lost.items():
        print(f"point {key} not finished (run again to resume): {err}")
    if args.plot:
        from .sweep.plot import plot_sweep

        res.files += plot_sweep(res.out, spec)
    print(f"wrote {res.out}: " + ", ".join(f.name for f in res.files))
    return 0 if res.complete and not res.errors else 1


@command(
    "calibrate",
    "fit operator-model parameters (within their literature ranges) to the simple-HSC row of Table 1, "
    "then predict the proposed method's row on held-out cohorts",
    arg("--out", default="calibration", metavar="DIR", help="output folder (default calibration/)"),
    arg("--parameters", nargs="+", default=None, metavar="NAME",
        help="parameters to fit (default: joystick.K_L nominal.K_rel nominal.K_tight nominal.T_p "
             "nominal.remnant_deg nominal.speed_frac_C)"),
    arg("--target", default=None, metavar="TARGET.json",
        help="target table {metric: {area: value}} of simple HSC (default: the paper's)"),
    arg("--samples", type=_positive_int, default=24, help="Latin-hypercube points (default 24)"),
    arg("--refine", type=_nonnegative_int, default=12, help="refinement points around the best (default 12)"),
    arg("--operators", type=_positive_int, default=8, help="cohort size per point (default 8)"),
    arg("--seed", type=_nonnegative_int, default=0, help="cohort seed of the fit (default 0)"),
    arg("--holdout-seeds", type=_nonnegative_int, nargs="+", default=[1, 2, 3, 4], dest="holdout_seeds",
        help="cohort seeds of the held-out prediction (default 1 2 3 4)"),
    arg("--scheduler", default=None, metavar="ADDRESS", help="as for sweep (default: a LocalCluster)"),
    arg("--workers", type=_positive_int, default=None, help="LocalCluster worker processes"),
    arg("--no-progress", action="store_true", help="no progress bars on stderr"),
)
def _calibrate(args: argparse.Namespace) -> int:
    from .sweep.calibrate import DEFAULT_PARAMETERS, calibrate, load_target

    cal = calibrate(
        args.out,
        parameters=args.parameters or DEFAULT_PARAMETERS,
        target=load_target(args.target) if args.target else None,
        samples=args.samples,
        refine=args.refine,
        operators=args.operators,
        seed=args.seed,
        holdout_seeds=args.holdout_seeds,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print(cal.report())
    print(f"\nwrote {args.out}/calibration.json, {args.out}/calibration.md")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="hcbf-qp", description="human-centred control barrier functions for shared control"
    )
    parser.add_argument("--version", action="version", version=f"hcbf-qp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for c in _COMMANDS.values():
        p = sub.add_parser(c.name, help=c.help, description=c.help)
        for a in c.args:
            p.add_argument(*a.flags, **a.kwargs)
        p.set_defaults(_run=c.run)
    return parser


EXIT_INTERRUPTED = 130
"""Exit status on Ctrl-C (128 + SIGINT, as shells report it)."""


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hcbf-qp`` console command; returns the exit status.

    Every subcommand runs under the same handling: a typed error of the package
    (:class:`~hcbf_qp.errors.HcbfError`, e.g. a bad argument or an unwritable output path) or
    an ``OSError`` is printed as one line, ``hcbf-qp COMMAND: error: ...``, with exit status 2;
    Ctrl-C prints ``hcbf-qp COMMAND: interrupted`` and exits 130. Neither prints a traceback.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).
    """
    name = "hcbf-qp"
    try:
        parser = _build_parser()
        args = parser.parse_args(argv)
        if getattr(args, "_run", None) is None:
            parser.print_help()
            return 0
        name = f"hcbf-qp {args.command}"
        return int(args._run(args))
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except HcbfError as exc:
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled while writing: say so, not a traceback
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"{name}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":
    sys.exit(main())

r"""Cohorts in lockstep: every operator-run of a cohort advanced together in numpy arrays.

:func:`simulate_lockstep` runs many (operator, controller) pairs of the pilot task at once: one
array element per run for the path progress and the F-AC (:mod:`hcbf_qp.sim.fac`), the
operator model (:mod:`hcbf_qp.sim.operator`, its display delay kept as a ring of the last
``tau_v`` steps), the hand (:mod:`hcbf_qp.sim.hand`), the stick with its HSC motors, their
render latency and Coulomb friction (:mod:`hcbf_qp.sim.joystick`), the controller with its
radius filter, contraction limit and priority saturation (:class:`~hcbf_qp.sim.controllers.
Proposed`), the paper's closed-form circle law (eqs. 8-10, as :func:`hcbf_qp.paper.proposed_law`
computes it) and the top-speed limit. Every control step is the per-operator step
(:func:`hcbf_qp.sim.loop.simulate`) written as array operations in the same order; a run that
reaches the end of Area C leaves the arrays (finished runs are dropped, so the arrays shrink as
the cohort finishes). Each run's random inputs are drawn from its own generator in the
per-operator run's order, a chunk of steps at a time (:mod:`hcbf_qp.sim.lockstep_noise`), and
the metrics are accumulated a block of steps at a time (:mod:`hcbf_qp.sim.lockstep_metrics`):
memory is O(runs), not O(runs x steps). Full logs (:class:`~hcbf_qp.sim.loop.SimLog`) are kept
only for the runs asked for.

Equality with the per-operator path (the reference, kept; tests/test_sim_lockstep.py)
----------------------------------------------------------------------------------------
Every logged array of every run is equal to :func:`~hcbf_qp.sim.loop.simulate`'s bit for bit,
and so are the metrics that do not sum over a run. What had to be done, and what differs:

* ``numpy.arctan2`` is not bit-equal to :func:`math.atan2` (about 7 % of arguments differ by
  an ulp on this AVX-512 build): the polar angle of an arc's nearest point is taken with
  :func:`math.atan2` on the runs that are on an arc (:mod:`hcbf_qp.sim.lockstep_path`);
* ``numpy.hypot`` (the C library's) is not bit-equal to CPython's :func:`math.hypot`: the
  contraction limit uses :func:`~hcbf_qp.sim.lockstep_path.py_hypot`, CPython's algorithm on
  arrays;
* ``numpy.exp`` differs from :func:`math.exp`: it is used nowhere per step (the noise filters'
  coefficients are computed with :mod:`math`, once); ``numpy.sin``, ``numpy.cos``,
  ``numpy.sqrt`` and ``%`` agree with :mod:`math` on every argument tested;
* Python's ``max(a, b)`` and the loop's ``x if c else y`` clips are reproduced with
  ``numpy.where`` (not ``numpy.maximum``), so signed zeros come out as in the loop;
* metrics that sum over a run (RMSE, efforts, the input's total variation and its power above
  50 Hz) are summed block by block, and the RMSE's distances are the F-AC's hinted nearest
  point's where a grid (:class:`~hcbf_qp.sim.lockstep_path.GridProject`) proves it is the global
  one: equal to about 1e-13 relative (summation order, an ulp in a distance), not bit for bit.
  Table 1 prints them rounded, so it does not change.

A state the closed form's float64 fast path does not cover (the cases where
:func:`~hcbf_qp.paper.proposed_law` hands over to its general or extended-range path) is
computed for that run by the scalar law itself.

The same step compiled (numba, scalar code run after run, bit for bit the same logs) is
:mod:`hcbf_qp.sim.lockstep_kernel`; :func:`simulate_lockstep` uses it when numba is installed
(``kernel=None``), the arrays here otherwise or with ``kernel=False``.

What it supports: :class:`~hcbf_qp.sim.operator.SimulatedOperator` on the single integrator of
the default task, with :class:`~hcbf_qp.sim.controllers.SimpleHSC`,
:class:`~hcbf_qp.sim.controllers.Automation` or :class:`~hcbf_qp.sim.controllers.Proposed` with
the paper's circle in closed form (:class:`~hcbf_qp.sim.region_law.CircleClosedForm` with its
default switches, either contraction rule, no ``allow_growth``). :func:`unsupported` says why a
run is not; :func:`hcbf_qp.sim.reproduce.run_cohort` then runs the cohort sequentially.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import paper
from .._validate import as_float
from ..errors import InvalidInputError, NumericalRangeError
from ..paper.ranges import _J_LO, _R_LO, _S_HI, _S_LO, _TINY
from .controllers import Automation, Proposed, SimpleHSC
from .fac import LineOfSight
from .hand import Hand
from .joystick import JoystickParams
from .lockstep_metrics import BLOCK_FIELDS, MAX_BLOCK, MetricAccumulator
from .lockstep_noise import NoiseStream
from .lockstep_path import GridProject, PathArrays, py_hypot
from .loop import LOG_FIELDS, SimLog, _check_steps
from .metrics import RunMetrics
from .operator import SimulatedOperator
from .region_law import CircleClosedForm
from .scenario import Scenario, default_scenario

__all__ = ["LockstepResult", "kernel_available", "simulate_lockstep", "unsupported"]

_CHUNK = 2048  # control steps of noise drawn at a time


@dataclass
class LockstepResult:
    """Outcome of :func:`simulate_lockstep`.

    Attributes
    ----------
    metrics : list of RunMetrics
        One per run, in the order of ``runs``.
    logs : dict of int to SimLog
        The full logs of the runs asked for (``keep_logs``), by run index.
    steps : int
        Control steps the cohort took (its longest run).
    engine : {"kernel", "numpy"}
        What advanced the runs: the compiled kernel (:mod:`hcbf_qp.sim.lockstep_kernel`) or numpy
        arrays.
    """

    metrics: list[RunMetrics]
    logs: dict[int, SimLog] = field(default_factory=dict)
    steps: int = 0
    engine: str = "numpy"


def unsupported(operator: Any, controller: Any) -> str | None:
    """Why this (operator, controller) pair cannot run in lockstep, or ``None`` if it can.

    Parameters
    ----------
    operator : object
        Supported: a :class:`~hcbf_qp.sim.operator.SimulatedOperator`.
    controller : object
        Supported: :class:`~hcbf_qp.sim.controllers.SimpleHSC`,
        :class:`~hcbf_qp.sim.controllers.Automation`, or
        :class:`~hcbf_qp.sim.controllers.Proposed` on the closed-form circle with default
        switches and ``allow_growth=False``.

    Returns
    -------
    str or None
    """
    if type(operator) is not SimulatedOperator:
        return f"operator {type(operator).__name__} (lockstep runs SimulatedOperator)"
    if type(controller) in (SimpleHSC, Automation):
        return None
    if type(controller) is not Proposed:
        return f"controller {type(controller).__name__}"
    law = controller.law
    if type(law) is not CircleClosedForm:
        return f"region law {type(law).__name__} (lockstep runs the closed-form circle)"
    if law.activation != "as_printed" or law.sign_of_zero != 0.0 or law.use_J is not True:
        return "a circle law with non-default switches"
    if controller.boundary_gain is not None or getattr(law, "reset", None) is not None:
        return "a law with a boundary gain or a reset"
    if controller.allow_growth:
        return "allow_growth=True"
    return None


class _Live:
    """Per-run state and parameters of the runs still going (arrays, runs last, compacted together)."""

    def __getattr__(self, name: str) -> Any:  # the attributes are set by the engine
        raise AttributeError(name)

    def __setattr__(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def compact(self, keep: np.ndarray) -> None:
        for k, v in vars(self).items():
            setattr(self, k, v[..., keep])


def _arr(values: Iterable[Any], dtype: Any = float) -> np.ndarray:
    return np.array(list(values), dtype=dtype)


def simulate_lockstep(
    operators: Sequence[SimulatedOperator],
    seeds: Sequence[Any],
    runs: Sequence[tuple[int, Any]],
    *,
    scenario: Scenario | None = None,
    joystick: JoystickParams | None = None,
    dt: float = 0.002,
    dt_stick: float = 0.001,
    t_max: float | None = None,
    keep_logs: Sequence[int] = (),
    on_finish: Callable[[int], None] | None = None,
    kernel: bool | None = None,
    threads: int | None = None,
) -> LockstepResult:
    r"""Run every ``(operator index, controller)`` of ``runs`` together; their metrics (and some logs).

    Run ``r = (i, controller)`` is :func:`~hcbf_qp.sim.loop.simulate` of ``operators[i]`` with
    ``controller`` and ``seed=seeds[i]`` (the runs of one operator share its noise, as the
    cohort's paired comparison does), followed by
    :func:`~hcbf_qp.sim.metrics.compute_metrics` with the controller's region law: the same
    logs bit for bit, the same metrics (sums over a run to about 1e-13 relative; see the module
    docstring).

    Parameters
    ----------
    operators : sequence of SimulatedOperator
        The cohort's operators.
    seeds : sequence of int or numpy.random.SeedSequence
        One noise seed per operator.
    runs : sequence of (int, controller)
        Operator index and a fresh controller (it is ``reset`` here, as :func:`simulate` does).
    scenario : Scenario, optional
        Default :func:`~hcbf_qp.sim.scenario.default_scenario`.
    joystick : JoystickParams, optional
        Default ``JoystickParams()``.
    dt, dt_stick : float
        Control and stick steps (s), as :func:`simulate`.
    t_max : float, optional
        Cap on the simulated time (s); default ``scenario.t_max``.
    keep_logs : sequence of int
        Runs whose full :class:`SimLog` to return.
    on_finish : callable, optional
        Called with the number of runs that finished (or hit ``t_max``) at a step (per block of
        steps on the kernel).
    kernel : bool, optional
        ``True``: the compiled kernel (:mod:`hcbf_qp.sim.lockstep_kernel`; numba must be
        installed); ``False``: numpy arrays; ``None`` (default): the kernel when numba is
        installed. Both give the same logs bit for bit. ``LockstepResult.engine`` says which ran.
    threads : int, optional
        Threads the kernel shares the runs among (:mod:`hcbf_qp.sim.lockstep_threads`; default
        ``HCBF_QP_THREADS`` or the cores this process may use); the results do not depend on it.
        The numpy engine runs on one.

    Returns
    -------
    LockstepResult

    Raises
    ------
    InvalidInputError
        A run lockstep does not support (:func:`unsupported`), an operator index out of range,
        a seed list of the wrong length, bad steps, ``threads`` not an integer in
        ``[1, NUMBA_NUM_THREADS]``.
    NumericalRangeError
        A non-finite value appeared in a run.
    """
    sc = scenario if scenario is not None else default_scenario()
    dev = joystick if joystick is not None else JoystickParams()
    dt, dts = _check_steps(dt, dt_stick)
    tm = sc.t_max if t_max is None else as_float("t_max", t_max, positive=True)
    N = math.floor(tm / dt) + 1
    ops = list(operators)
    if len(list(seeds)) != len(ops):
        raise InvalidInputError("seeds", len(list(seeds)), f"one seed per operator ({len(ops)})")
    runs = list(runs)
    if not runs:
        raise InvalidInputError("runs", runs, "at least one (operator index, controller)")
    for r, (i, ctrl) in enumerate(runs):
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(ops):
            raise InvalidInputError(f"runs[{r}]", i, f"an operator index in [0, {len(ops) - 1}]")
        why = unsupported(ops[i], ctrl)
        if why is not None:
            raise InvalidInputError(f"runs[{r}]", why, "a run lockstep supports (see lockstep.unsupported)")
    keep = sorted({int(r) for r in keep_logs})
    for r in keep:
        if not 0 <= r < len(runs):
            raise InvalidInputError("keep_logs", r, f"a run index in [0, {len(runs) - 1}]")
    if kernel is None:
        kernel = kernel_available()
    elif kernel and not kernel_available():
        raise InvalidInputError(
            "kernel", kernel, "False or None: numba is not installed (pip install 'hcbf-qp[fast]')"
        )
    from .lockstep_threads import check_threads

    check_threads(threads, pool=False)
    if kernel:
        from .lockstep_kernel_run import KernelEngine

        nt = check_threads(threads)
        assert nt is not None
        return KernelEngine(ops, list(seeds), runs, sc, dev, dt, dts, N, keep, on_finish).run(nt)
    eng = _Engine(ops, list(seeds), runs, sc, dev, dt, dts, N, keep, on_finish)
    return eng.run()


def kernel_available() -> bool:
    """Whether numba is installed, so the compiled lockstep kernel can run (numba is not imported here).

    Returns
    -------
    bool
    """
    import importlib.util

    return importlib.util.find_spec("numba") is not None


class _Engine:
    """The lockstep loop (see the module docstring); one use.

    The runs are held region-first (controllers with a region in ``[:nreg]``), so the region law
    works on a slice; pairs of components are ``(2, runs)`` arrays where both axes are treated
    alike (the stick, the operator's command).
    """

    def __init__(
        self,
        ops: list[SimulatedOperator],
        seeds: list[Any],
        runs: list[tuple[int, Any]],
        sc: Scenario,
        dev: JoystickParams,
        dt: float,
        dts: float,
        N: int,
        keep: list[int],
        on_finish: Callable[[int], None] | None,
    ) -> None:
        self.ops, self.seeds, self.runs, self.sc, self.dev = ops, seeds, runs, sc, dev
        self.dt, self.dts, self.N, self.keep, self.on_finish = dt, dts, N, keep, on_finish
        self.n_sub = round(dt / dts)
        R = len(runs)
        self.R = R
        self.PA = PathArrays(sc.path)
        self.grid = GridProject(sc.path)
        fac = LineOfSight(sc)
        self.look_t = fac.lookahead_time
        self.look_min = fac.min_lookahead
        ctrls = [c for _, c in runs]
        self.ctrls = ctrls
        region = np.array([c.has_region for c in ctrls], dtype=bool)
        order = np.argsort(~region, kind="stable")  # region-first, otherwise in the given order
        self.nreg = int(region.sum())
        S = _Live()
        self.S = S
        S.id = order.astype(np.int64)
        runs_o = [runs[r] for r in order.tolist()]
        ctrl_o = [c for _, c in runs_o]
        S.op = _arr((i for i, _ in runs_o), np.int64)
        S.follow_c = _arr((type(c) is Automation for c in ctrl_o), bool)
        P = [ops[i].params for i, _ in runs_o]
        for name in (
            "T_p", "speed_frac_A", "speed_frac_C", "speed_frac_region", "open_A", "open_C", "a_task_A",
            "a_task_B", "a_task_C", "reaction_time", "hold_after_clear", "release_time", "squeeze",
            "centre_tolerance", "region_keeping_gain", "T_N", "tau_v", "T_theta", "F_hold", "F_gmax",
            "r_g", "T_a_rise", "T_a_fall", "K_rel", "K_tight", "zeta", "J_a", "r_off", "k1", "k2",
            "sigma_0", "k_sdn",
        ):
            setattr(S, "p_" + name, _arr(getattr(p, name) for p in P))
        S.dvec = np.array([p.crosstalk_direction for p in P], dtype=float).T.copy()
        S.side = _arr((ops[i].side_effects for i, _ in runs_o), bool)
        S.delay = _arr((max(0, round(p.tau_v / dt)) for p in P), np.int64)
        S.region = region[order]
        # the controllers' parameters (read from the objects)
        prop = [c if isinstance(c, Proposed) else None for c in ctrl_o]
        S.alpha_max = _arr(c.alpha_max if c else 1.0 for c in prop)
        S.eps = _arr(c.eps if c else 1.0 for c in prop)
        S.v_lim = _arr(
            (min(c.v_max, float(c._speed_limit)) if c._speed_limit is not None else c.v_max) if c else 1.0
            for c in prop
        )
        S.vm_c = _arr(c.v_max if c else 1.0 for c in prop)
        S.printed = _arr((c is not None and c.rate_limit == "as_printed" for c in prop), bool)
        S.priority = _arr((c is not None and c.saturation == "priority" for c in prop), bool)
        laws: list[Any] = [c.law if c else None for c in prop]  # CircleClosedForm (checked)
        S.K = _arr(law.K if law else 1.0 for law in laws)
        S.C = _arr(law.C if law else 1.0 for law in laws)
        S.lam = _arr(c.law.alpha_max if c else 1.0 for c in prop)
        S.K_theta = _arr((c.alpha_max if c else 1.0) / dev.theta_max for c in prop)
        # initial states: the reference objects' own reset
        th, Fg, a, Ka, Ba, Ja, ct0, ct1, nsd, beta = ([] for _ in range(10))
        for i, c in runs_o:
            op = ops[i]
            h = Hand(op.params, dev, dt, on_stick=op.on_stick, side_effects=op.side_effects)
            g0, a0 = op.initial_grip
            h.reset(g0, a0)
            th.append(h.theta)
            Fg.append(h.F_g)
            a.append(h.a)
            Ka.append(h.K_a)
            Ba.append(h.B_a)
            Ja.append(h.J_a)
            ct0.append(h.ct0)
            ct1.append(h.ct1)
            nsd.append(h.noise_sd)
            kt = (c.alpha_max if isinstance(c, Proposed) else 1.0) / dev.theta_max
            c.reset(kt * h.theta, dt)
            beta.append(c.beta if isinstance(c, Proposed) else 0.0)
        S.theta, S.F_g, S.a, S.K_a, S.B_a, S.J_a = (_arr(v) for v in (th, Fg, a, Ka, Ba, Ja))
        S.ct = np.array([ct0, ct1], dtype=float)
        S.noise_sd, S.beta = _arr(nsd), _arr(beta)
        x0, y0 = sc.path.point(0.0)
        S.xa = np.array([[x0], [y0]]).repeat(R, axis=1)
        S.xh = S.xa.copy()
        S.hint_f = np.zeros(R, np.int64)
        S.hint_o = np.zeros(R, np.int64)
        S.ph = np.zeros((2, R))
        S.t_trig = np.full(R, math.inf)
        S.phi = np.zeros((2, R))
        S.phid = np.zeros((2, R))
        S.tau = np.zeros((2, R))
        self.D = int(S.delay.max()) + 1
        self.ring = np.zeros((5, self.D, R))  # xa0, xa1, xh0, xh1, beta as the operator sees them
        self.fifo: list[np.ndarray] = []
        self.n_lat = round(dev.render_latency / dev.render_period)
        self.render_every = max(1, round(dev.render_period / dts))
        # noise, one stream per operator that has runs
        used = sorted({i for i, _ in runs})
        self.noise = {i: NoiseStream(ops[i].params, seeds[i], N, dt, dts) for i in used}
        row = {i: k for k, i in enumerate(used)}
        S.nrow = _arr((row[i] for i, _ in runs_o), np.int64)
        # outputs
        self.n_final = np.full(R, N, dtype=np.int64)
        self.finished = np.zeros(R, dtype=bool)
        self.t_trig_all = np.full(R, math.inf)
        self.acc = MetricAccumulator(sc, dt, region)
        self.Bk = int(min(MAX_BLOCK, max(16, 65536 // max(R, 1))))
        self.buf = {
            k: np.zeros((self.Bk, R), dtype=bool if k == "act" else float) for k in BLOCK_FIELDS
        }
        self.logs: dict[int, dict[str, list[Any]]] = {r: {f: [] for f in _LOG_KEYS} for r in keep}
        self._set_keep_pos()

    def _set_keep_pos(self) -> None:
        if not self.keep:
            self.kp: list[tuple[int, int]] = []
            return
        where = {int(r): p for p, r in enumerate(self.S.id.tolist())}
        self.kp = [(r, where[r]) for r in self.keep if r in where]

    # ------------------------------------------------------------------ per step
    def run(self) -> LockstepResult:
        S = self.S
        dt = self.dt
        N = self.N
        sc = self.sc
        kj0, kj1 = self.dev.K_joy
        KJ = np.array([[kj0], [kj1]])
        pm0, pm1 = self.dev.phi_max
        PM = np.array([[pm0], [pm1]])
        vmax = sc.v_max
        trig_s = sc.obstacle.trigger_s
        fin_s = sc.finish_s
        ob = sc.obstacle
        oy0 = ob.path_y - ob.start_below
        ospeed = ob.speed
        ends = np.array(sc.area_ends)
        nA = len(ends)
        speeds = np.array(sc.area_speeds)
        clear = ob.clear_time(sc.vehicle_radius)
        ex, ey = sc.path.point(fin_s)
        PA = self.PA
        grid = self.grid
        kb = 0  # row in the block
        k0 = 0
        noise: tuple[np.ndarray, ...] = ()
        ck = 0
        steps = 0
        ns = self.n_sub
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for k in range(N):
                R = S.id.size
                if R == 0:
                    break
                steps = k + 1
                if k % _CHUNK == 0:
                    noise = self._noise_chunk(min(_CHUNK, N - k))
                    ck = k
                t = k * dt
                nreg = self.nreg
                xa0, xa1 = S.xa
                # 1. sense; the display the operator sees (its delayed logs)
                uh0 = kj0 * S.phi[0]
                uh1 = kj1 * S.phi[1]
                alpha = S.K_theta * S.theta
                beta_log = alpha.copy()
                beta_log[:nreg] = S.beta[:nreg]
                slot = k % self.D
                rg = self.ring
                rg[0:2, slot] = S.xa
                rg[2:4, slot] = S.xh
                rg[4, slot] = beta_log
                kd = k - S.delay
                slotd = np.where(kd < 0, 0, kd) % self.D
                cols = np.arange(R)
                disp = rg[:, slotd, cols]  # (5, R): x_a, x_h, beta at step kd
                # the hinted nearest points of the F-AC (x_a) and of the operator (delayed x_a) at once
                sN, segN, bdN = PA.nearest(
                    np.concatenate((xa0, disp[0])), np.concatenate((xa1, disp[1])),
                    np.concatenate((S.hint_f, S.hint_o)),
                )
                s = sN[:R]
                seg_f = segN[:R]
                so = sN[R:]
                seg_o = segN[R:]
                S.hint_f = seg_f
                S.hint_o = seg_o
                v = speeds[np.minimum(np.searchsorted(ends, s, side="right"), nA - 1)]
                dl = v * self.look_t
                dl = np.where(dl < self.look_min, self.look_min, dl)
                area = np.zeros(R, np.int64)
                go = np.ones(R, bool)
                for m in range(nA - 1):
                    go = go & (so >= ends[m])
                    area += go
                inC = area == 2
                frac = np.where(inC, S.p_speed_frac_C, S.p_speed_frac_A)
                frac[:nreg] = S.p_speed_frac_region[:nreg]
                Vo = frac * speeds[area]
                px, py, tx, ty, _ = PA.point(
                    np.concatenate((s + dl, so + S.p_T_p * Vo)), np.concatenate((seg_f, seg_o))
                )
                # the F-AC's input
                dx = px[:R] - xa0
                dy = py[:R] - xa1
                n = np.sqrt(dx * dx + dy * dy)
                small = n < 1e-9
                uc0 = np.where(small, v * tx[:R], v * dx / n)
                uc1 = np.where(small, v * ty[:R], v * dy / n)
                # the squared distance to the global nearest path point (for the RMSE)
                d2 = bdN[:R]
                s_g = s
                odd = grid.single_segment(xa0, xa1) != seg_f
                if odd.any():
                    io = np.flatnonzero(odd)
                    sg, dg = grid.project(xa0[io], xa1[io])
                    d2 = d2.copy()
                    d2[io] = dg * dg
                    s_g = s.copy()
                    s_g[io] = sg
                beyond = s_g > fin_s
                if beyond.any():  # nearest point on the run-out: measured to the end of C
                    d2 = np.where(beyond, np.hypot(xa0 - ex, xa1 - ey) ** 2, d2)
                newtrig = (S.t_trig == math.inf) & (s >= trig_s)
                if newtrig.any():
                    S.t_trig = np.where(newtrig, t, S.t_trig)
                    self.t_trig_all[S.id[newtrig]] = t
                # 2. the controller, the top speed
                ua0, ua1, ub0, ub1, act, bdot = self._controller(uh0, uh1, uc0, uc1, alpha)
                sp = np.sqrt(ua0 * ua0 + ua1 * ua1)
                big = sp > vmax
                if big.any():
                    f = vmax / sp
                    ua0 = np.where(big, ua0 * f, ua0)
                    ua1 = np.where(big, ua1 * f, ua1)
                oy = np.where(t > S.t_trig, oy0 + ospeed * (t - S.t_trig), oy0)
                # 3. log step k
                ids = S.id
                B = self.buf
                for name, val in (
                    ("xa0", xa0), ("xa1", xa1), ("xh0", S.xh[0]), ("xh1", S.xh[1]), ("ua0", ua0),
                    ("ua1", ua1), ("uc0", uc0), ("uc1", uc1), ("ub0", ub0), ("ub1", ub1), ("al", alpha),
                    ("be", beta_log), ("act", act), ("s", s), ("oy", oy), ("d2", d2),
                ):
                    B[name][kb, ids] = val
                done = s >= fin_s
                if self.kp:
                    self._log_step(
                        t, uh0, uh1, uc0, uc1, ua0, ua1, ub0, ub1, alpha, beta_log, bdot, act, s, oy, done
                    )
                # 6. integrate
                S.xa = np.stack((xa0 + dt * ua0, xa1 + dt * ua1))
                xh = S.xa.copy()
                xh[0, :nreg] = S.xh[0, :nreg] + dt * uh0[:nreg]
                xh[1, :nreg] = S.xh[1, :nreg] + dt * uh1[:nreg]
                S.xh = xh
                # 4-5. the operator, the hand, the stick (every run: the finished are dropped after)
                kk = k - ck
                mot, rem, wd = noise
                nrow = S.nrow
                th_cmd, a_task = self._operator(
                    t, inC, Vo, px[R:], py[R:], tx[R:], ty[R:], disp, rem[kk][:, nrow], wd[kk, nrow], KJ, PM,
                    clear,
                )
                self._hand(th_cmd, a_task)
                pc = np.stack((uc0, uc1)) / KJ
                pc = np.where(pc > PM, PM, np.where(pc < -PM, -PM, pc))
                self._stick(k, pc, mot[kk * ns:(kk + 1) * ns][:, :, nrow], PM)
                for r, pos in self.kp:
                    if not done[pos]:
                        L = self.logs[r]
                        L["ph0"].append(float(S.ph[0, pos]))
                        L["ph1"].append(float(S.ph[1, pos]))
                if done.any():
                    fids = S.id[done]
                    self.n_final[fids] = k + 1
                    self.finished[fids] = True
                    keep = ~done
                    S.compact(keep)
                    self.nreg = int(S.region.sum())
                    self.ring = self.ring[:, :, keep]
                    self.fifo = [a[:, keep] for a in self.fifo]
                    self._set_keep_pos()
                    if self.on_finish is not None:
                        self.on_finish(int(fids.size))
                kb += 1
                if kb == self.Bk:
                    self._flush(k0, kb)
                    k0 += kb
                    kb = 0
            if kb:
                self._flush(k0, kb)
        if S.id.size and self.on_finish is not None:
            self.on_finish(int(S.id.size))
        metrics = [
            self.acc.result(r, self.ctrls[r].name, bool(self.finished[r]), int(self.n_final[r]))
            for r in range(self.R)
        ]
        logs = {r: self._to_log(r) for r in self.keep}
        return LockstepResult(metrics=metrics, logs=logs, steps=steps)

    def _noise_chunk(self, m: int) -> tuple[np.ndarray, ...]:
        """The next ``m`` steps of every operator's noise, operators last.

        ``(motor (m n_sub, 2, ops), remnant (m, 2, ops), wander (m, ops))``.
        """
        parts = [self.noise[i].next(m) for i in sorted(self.noise)]
        mot = np.stack([np.stack((p[0], p[1]), axis=1) for p in parts], axis=2)
        rem = np.stack([np.stack((p[2], p[3]), axis=1) for p in parts], axis=2)
        wd = np.stack([p[4] for p in parts], axis=1)
        return mot, rem, wd

    def _flush(self, k0: int, rows: int) -> None:
        B = self.buf
        kg = k0 + np.arange(rows)
        valid = kg[:, None] < self.n_final[None, :]
        for name in ("xa0", "xa1", "ua0", "ua1", "xh0", "xh1", "be", "ub0", "ub1"):
            if not np.isfinite(B[name][:rows][valid]).all():
                raise NumericalRangeError(f"log {name!r}", "a non-finite value appeared in the simulation")
        if not np.isfinite(self.S.ph).all():
            raise NumericalRangeError("log 'phi_h'", "a non-finite value appeared in the simulation")
        self.acc.add(k0, rows, B, self.n_final, self.t_trig_all)

    def _controller(
        self, uh0: np.ndarray, uh1: np.ndarray, uc0: np.ndarray, uc1: np.ndarray, alpha: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """``Proposed.step`` (on ``[:nreg]``), ``SimpleHSC.step`` / ``Automation.step`` (the rest)."""
        S = self.S
        n = self.nreg
        fc = S.follow_c
        ua0 = np.where(fc, uc0, uh0)
        ua1 = np.where(fc, uc1, uh1)
        ub0 = np.zeros_like(uh0)
        ub1 = np.zeros_like(uh0)
        bdot_all = np.zeros_like(uh0)
        act_all = np.zeros(uh0.shape, bool)
        if n == 0:
            return ua0, ua1, ub0, ub1, act_all, bdot_all
        beta = S.beta[:n]
        al = alpha[:n]
        xa0, xa1 = S.xa[0, :n], S.xa[1, :n]
        xh0, xh1 = S.xh[0, :n], S.xh[1, :n]
        v0, v1 = uh0[:n], uh1[:n]
        c0, c1 = uc0[:n], uc1[:n]
        # the contraction-limited radius rate (paper.limited_beta_rate)
        rate = (al - beta) / S.eps[:n]
        e0 = xh0 - xa0
        e1 = xh1 - xa1
        vl = S.v_lim[:n]
        hy = py_hypot(np.concatenate((v0, e0)), np.concatenate((v1, e1)))
        speed = hy[:n]
        ne = hy[n:]
        proj = (e0 / ne) * v0
        proj = proj + (e1 / ne) * v1
        c = np.where(ne == 0.0, vl - speed, vl - proj)
        pr = S.printed[:n]
        if pr.any():
            cond = e0 * xh0 + e1 * xh1
            c = np.where(pr, np.where(cond > 0.0, vl + speed, vl - speed), c)
        c = np.where(0.0 > c, 0.0, c)
        mc = -c
        bdot = np.where(mc > rate, mc, rate)
        # the law (paper.proposed_law's 2-D fast path, as CircleClosedForm calls it)
        b = beta
        s = e0 * e0 + e1 * e1
        i = 2.0 * (e0 * (v0 - c0) + e1 * (v1 - c1))
        w0 = -2.0 * e0
        w1 = -2.0 * e1
        ww = 4.0 * s
        l = b * b - s
        a = b / S.lam[:n]
        inside = l > 0.0
        outside = l < 0.0
        s0 = s == 0.0
        r = s / l
        tt = 1.0 / (3.0 / r + 2.0)
        D = r * r * (3.0 + 2.0 * r)
        K = S.K[:n]
        C = S.C[:n]
        q_in = np.where(s0, math.inf, a * (K * (l * tt) + C / D) + 4.0 * b * bdot * tt)
        q_out = -(a * (K * s + C))
        j_out = np.sqrt(i * i + ww * ww)
        q = np.where(inside, q_in, np.where(outside, q_out, 0.0))
        j = np.where(outside, j_out, 0.0)
        act = i > q
        cc = -((i + j) - q) / ww
        u0 = cc * w0
        u1 = cc * w1
        pb0 = np.where(act, u0, 0.0)
        pb1 = np.where(act, u1, 0.0)
        irr = ~(((_S_LO < s) & (s < _S_HI)) | ((e0 == 0.0) & (e1 == 0.0))) | ~np.isfinite(i)
        irr |= (b > 0.0) & (a < _TINY)
        irr |= inside & ~s0 & (r < _R_LO)
        irr |= outside & ~((j_out >= _J_LO) & (j_out < math.inf))
        irr |= ~inside & ~outside & s0 & (b > 0.0)
        irr |= act & ((ww == 0.0) | ~(np.isfinite(u0) & np.isfinite(u1)))
        if irr.any():  # the scalar law's other paths, run by run
            for p in np.flatnonzero(irr).tolist():
                law = self.ctrls[int(S.id[p])].law
                (g0, g1), ac = law(
                    [float(xa0[p]), float(xa1[p])], [float(xh0[p]), float(xh1[p])],
                    [float(v0[p]), float(v1[p])], float(b[p]), float(bdot[p]), [float(c0[p]), float(c1[p])],
                )
                pb0[p], pb1[p], act[p] = g0, g1, ac
        nb = b + self.dt * bdot
        am = S.alpha_max[:n]
        S.beta[:n] = np.where(nb < 0.0, 0.0, np.where(nb > am, am, nb))
        pa0 = c0 + pb0
        pa1 = c1 + pb1
        vm = S.vm_c[:n]
        sat = act & S.priority[:n] & (pa0 * pa0 + pa1 * pa1 > vm * vm)
        if sat.any():
            ix = np.flatnonzero(sat)
            pa0[ix], pa1[ix] = _priority_saturate(pa0[ix], pa1[ix], pb0[ix], pb1[ix], vm[ix])
        ua0[:n] = pa0
        ua1[:n] = pa1
        ub0[:n] = pb0
        ub1[:n] = pb1
        act_all[:n] = act
        bdot_all[:n] = bdot
        return ua0, ua1, ub0, ub1, act_all, bdot_all

    def _operator(
        self, t: float, inC: np.ndarray, V: np.ndarray, px: np.ndarray,
        py: np.ndarray, tx: np.ndarray, ty: np.ndarray, disp: np.ndarray, rem: np.ndarray, wander: np.ndarray,
        KJ: np.ndarray, PM: np.ndarray, clear: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``SimulatedOperator.step`` after its path queries; returns ``(gripper command, a_task)``."""
        S = self.S
        n = self.nreg
        theta = np.where(inC, S.p_open_C, S.p_open_A)
        a_task = np.where(inC, S.p_a_task_C, S.p_a_task_A)
        pursue = None
        tr = S.t_trig
        trig = tr < math.inf
        if trig.any():
            t_sq = tr + S.p_reaction_time
            a1_ = tr + clear + S.p_tau_v
            t_rel = np.where(t_sq > a1_, t_sq, a1_) + S.p_hold_after_clear
            sq = theta.copy()
            sq[:n] = S.p_squeeze[:n]
            hold = trig & (t_sq <= t) & (t < t_rel)
            rel = trig & ~hold & (t_rel <= t) & (t < t_rel + S.p_release_time)
            f = (t - t_rel) / S.p_release_time
            aB = S.p_a_task_B
            theta = np.where(hold, sq, np.where(rel, sq + f * (theta - sq), theta))
            a_task = np.where(hold, aB, np.where(rel, aB + f * (a_task - aB), a_task))
            pursue = ~hold
        xa0 = disp[0]
        xa1 = disp[1]
        px = px - wander * ty
        py = py + wander * tx
        dx = px - xa0
        dy = py - xa1
        nn = np.sqrt(dx * dx + dy * dy)
        far = nn > 1e-9
        v0 = np.where(far, V * dx / nn, 0.0)
        v1 = np.where(far, V * dy / nn, 0.0)
        if n:
            gain = S.p_region_keeping_gain[:n]
            d0 = xa0[:n] - disp[2, :n]
            d1 = xa1[:n] - disp[3, :n]
            nd = np.sqrt(d0 * d0 + d1 * d1)
            excess = nd - S.p_centre_tolerance[:n] * disp[4, :n]
            m = (gain > 0.0) & (excess > 0.0) & (nd > 0.0)
            g = gain * excess / nd
            v0[:n] = np.where(m, v0[:n] + g * d0, v0[:n])
            v1[:n] = np.where(m, v1[:n] + g * d1, v1[:n])
        sp = np.sqrt(v0 * v0 + v1 * v1)
        vmx = self.sc.v_max
        big = sp > vmx
        if big.any():
            fs = vmx / sp
            v0 = np.where(big, v0 * fs, v0)
            v1 = np.where(big, v1 * fs, v1)
        vv = np.stack((v0, v1))
        if pursue is not None:
            vv = np.where(pursue, vv, 0.0)
        cm = vv / KJ
        cm = np.where(cm > PM, PM, np.where(cm < -PM, -PM, cm))
        cm = cm + rem
        g = self.dt / S.p_T_N
        S.ph = S.ph + g * (cm - S.ph)
        return theta, a_task

    def _hand(self, theta_cmd: np.ndarray, a_task: np.ndarray) -> None:
        """``Hand.step`` (on the stick)."""
        S = self.S
        dt = self.dt
        dev = self.dev
        tmax = dev.theta_max
        th = S.theta + dt * (theta_cmd * tmax - S.theta) / S.p_T_theta
        th = np.where(th < 0.0, 0.0, np.where(th > tmax, tmax, th))
        S.theta = th
        tg = (dev.tau_g_max / dev.theta_max) * (dev.theta_max - th)
        tg = np.where(tg > dev.tau_g_max, dev.tau_g_max, tg)
        Fg = S.p_F_hold + tg / S.p_r_g
        dF = (Fg - S.F_g) / dt
        S.F_g = Fg
        v = a_task + (Fg - S.p_F_hold) / S.p_F_gmax
        a_star = np.where(v < 0.0, 0.0, np.where(v > 1.0, 1.0, v))
        a = S.a
        a = a + dt * (a_star - a) / np.where(a_star > a, S.p_T_a_rise, S.p_T_a_fall)
        S.a = a
        Kk = S.p_K_rel + (S.p_K_tight - S.p_K_rel) * a
        S.K_a = Kk
        S.J_a = S.p_J_a
        S.B_a = 2.0 * S.p_zeta * np.sqrt(Kk * (dev.J_s + S.p_J_a))
        side = S.side
        f = S.p_r_off * (S.p_k1 * Fg + S.p_k2 * dF)
        S.ct = np.where(side, f * S.dvec, S.ct)
        S.noise_sd = np.where(side, S.p_sigma_0 * (1.0 + S.p_k_sdn * a), S.noise_sd)

    def _stick(self, k: int, pc: np.ndarray, mot: np.ndarray, PM: np.ndarray) -> None:
        """``Joystick.step`` over the ``n_sub`` sub-steps of control step ``k``, both axes as rows."""
        S = self.S
        p = self.dev
        dt = self.dts
        inv = dt / (p.J_s + S.J_a)
        Bv = S.B_a + p.b_s
        tc = p.tau_c
        KL = p.K_L
        BL = p.B_L
        tmax = p.tau_max
        w = p.loha
        x, v, tq = S.phi, S.phid, S.tau
        Ka = S.K_a
        ph = S.ph
        ct = S.ct
        nsd = S.noise_sd
        for q in range(self.n_sub):
            sub = k * self.n_sub + q
            if sub % self.render_every == 0:
                am = KL * (pc - x) - BL * v
                am = np.where(am > tmax, tmax, np.where(am < -tmax, -tmax, am))
                if self.n_lat == 0:
                    tq = am
                else:
                    self.fifo.append(am)
                    if len(self.fifo) > self.n_lat:
                        tq = self.fifo.pop(0)
            F = w * tq + Ka * (ph - x) - Bv * v + ct + nsd * mot[q]
            v = _friction(v, F, tc, inv)
            x = x + dt * v
            hi = x > PM
            lo = ~hi & (x < -PM)
            x = np.where(hi, PM, np.where(lo, -PM, x))
            v = np.where(hi & (v > 0.0), 0.0, np.where(lo & (v < 0.0), 0.0, v))
        S.phi, S.phid, S.tau = x, v, tq

    # ------------------------------------------------------------------ logs of a few runs
    def _log_step(self, t: float, *vals: np.ndarray) -> None:
        S = self.S
        (uh0, uh1, uc0, uc1, ua0, ua1, ub0, ub1, alpha, beta, bdot, act, s, oy, done) = vals
        for r, p in self.kp:
            L = self.logs[r]
            for key, v in (
                ("xa0", S.xa[0]), ("xa1", S.xa[1]), ("xh0", S.xh[0]), ("xh1", S.xh[1]), ("uc0", uc0),
                ("uc1", uc1), ("uh0", uh0), ("uh1", uh1), ("ua0", ua0), ("ua1", ua1), ("ub0", ub0),
                ("ub1", ub1), ("al", alpha), ("be", beta), ("bd", bdot), ("p0", S.phi[0]), ("p1", S.phi[1]),
                ("a", S.a), ("th", S.theta), ("s", s), ("oy", oy),
            ):
                L[key].append(float(v[p]))
            L["active"].append(bool(act[p]))
            L["t"].append(t)
            if done[p]:  # phi_h of the last step: the previous one's (0 at step 0)
                L["ph0"].append(float(S.ph[0, p]))
                L["ph1"].append(float(S.ph[1, p]))

    def _to_log(self, r: int) -> SimLog:
        L = self.logs[r]

        def arr(*names: str) -> np.ndarray:
            if len(names) == 1:
                return np.array(L[names[0]])
            return np.column_stack([np.array(L[c]) for c in names])

        _, ctrl = self.runs[r]
        tt = self.t_trig_all[r]
        return SimLog(
            t=arr("t"), x_a=arr("xa0", "xa1"), x_h=arr("xh0", "xh1"), u_c=arr("uc0", "uc1"),
            u_h=arr("uh0", "uh1"), u_a=arr("ua0", "ua1"), u_b=arr("ub0", "ub1"), alpha=arr("al"),
            beta=arr("be"), beta_dot=arr("bd"), intervenes=np.array(L["active"], dtype=bool),
            phi=arr("p0", "p1"), phi_h=arr("ph0", "ph1"), activation=arr("a"), theta=arr("th"),
            progress=arr("s"), obstacle_y=arr("oy"), controller=ctrl.name, dt=self.dt,
            finished=bool(self.finished[r]), t_trigger=None if tt == math.inf else float(tt),
            scenario=self.sc, meta={},
        )


_LOG_KEYS = (
    "t", "xa0", "xa1", "xh0", "xh1", "uc0", "uc1", "uh0", "uh1", "ua0", "ua1", "ub0", "ub1", "al", "be",
    "bd", "active", "p0", "p1", "ph0", "ph1", "a", "th", "s", "oy",
)
assert len(LOG_FIELDS) == 17


def _friction(v: np.ndarray, F: np.ndarray, tc: float, inv: np.ndarray) -> np.ndarray:
    """``joystick._friction_step`` elementwise."""
    vp = v + inv * (F - tc)
    vn = v + inv * (F + tc)
    return np.where(
        v > 0.0, np.where(vp > 0.0, vp, 0.0),
        np.where(v < 0.0, np.where(vn < 0.0, vn, 0.0),
                 np.where(F > tc, inv * (F - tc), np.where(F < -tc, inv * (F + tc), 0.0))),
    )


def _priority_saturate(
    ua0: np.ndarray, ua1: np.ndarray, ub0: np.ndarray, ub1: np.ndarray, vm: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``controllers._priority_saturate`` elementwise."""
    nb = np.sqrt(ub0 * ub0 + ub1 * ub1)
    z = nb == 0.0
    sp = np.sqrt(ua0 * ua0 + ua1 * ua1)
    out0 = ua0 * vm / sp
    out1 = ua1 * vm / sp
    n0 = ub0 / nb
    n1 = ub1 / nb
    r = ua0 * n0 + ua1 * n1
    cap = np.abs(r) >= vm
    rc = np.copysign(vm, r)
    c0 = rc * n0
    c1 = rc * n1
    t0 = ua0 - r * n0
    t1 = ua1 - r * n1
    tn = np.sqrt(t0 * t0 + t1 * t1)
    tmx = np.sqrt(vm * vm - r * r)
    sh = tn > tmx
    f = tmx / tn
    t0 = np.where(sh, t0 * f, t0)
    t1 = np.where(sh, t1 * f, t1)
    g0 = r * n0 + t0
    g1 = r * n1 + t1
    res0 = np.where(z, out0, np.where(cap, c0, g0))
    res1 = np.where(z, out1, np.where(cap, c1, g1))
    return res0, res1


_ = paper  # the scalar law is reached through the controllers' own objects

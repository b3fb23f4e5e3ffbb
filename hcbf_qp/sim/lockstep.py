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
  50 Hz) are summed block by block: equal to about 1e-15 relative (summation order), not bit
  for bit. Table 1 prints them rounded, so it does not change.

A state the closed form's float64 fast path does not cover (the cases where
:func:`~hcbf_qp.paper.proposed_law` hands over to its general or extended-range path) is
computed for that run by the scalar law itself.

What it supports: :class:`~hcbf_qp.sim.operator.SimulatedOperator` on the single integrator of
the default task, with :class:`~hcbf_qp.sim.controllers.SimpleHSC`,
:class:`~hcbf_qp.sim.controllers.Automation` or :class:`~hcbf_qp.sim.controllers.Proposed` with
the paper's circle in closed form (:class:`~hcbf_qp.sim.region_law.CircleClosedForm` with its
default switches, either contraction rule, no ``allow_growth``). :func:`unsupported` says why a
run is not; :func:`hcbf_qp.sim.reproduce.run_cohort` then runs the cohort sequentially.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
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
from .lockstep_metrics import BLOCK_FIELDS, MetricAccumulator
from .lockstep_noise import NoiseStream
from .lockstep_path import PathArrays, py_hypot
from .loop import LOG_FIELDS, SimLog, _check_steps
from .metrics import RunMetrics
from .operator import SimulatedOperator
from .region_law import CircleClosedForm
from .scenario import Scenario, default_scenario

__all__ = ["LockstepResult", "simulate_lockstep", "unsupported"]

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
    """

    metrics: list[RunMetrics]
    logs: dict[int, SimLog] = field(default_factory=dict)
    steps: int = 0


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
    """Per-run state and parameters of the runs still going (1-D arrays, compacted together)."""

    def compact(self, keep: np.ndarray) -> None:
        for k, v in vars(self).items():
            setattr(self, k, v[keep])


def _arr(values: Sequence[Any], dtype: Any = float) -> np.ndarray:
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
) -> LockstepResult:
    r"""Run every ``(operator index, controller)`` of ``runs`` together; their metrics (and some logs).

    Run ``r = (i, controller)`` is :func:`~hcbf_qp.sim.loop.simulate` of ``operators[i]`` with
    ``controller`` and ``seed=seeds[i]`` (the runs of one operator share its noise, as the
    cohort's paired comparison does), followed by
    :func:`~hcbf_qp.sim.metrics.compute_metrics` with the controller's region law: the same
    logs bit for bit, the same metrics (sums over a run to about 1e-15 relative; see the module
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
        Called with the number of runs that finished (or hit ``t_max``) at a step.

    Returns
    -------
    LockstepResult

    Raises
    ------
    InvalidInputError
        A run lockstep does not support (:func:`unsupported`), an operator index out of range,
        a seed list of the wrong length, bad steps.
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
    eng = _Engine(ops, list(seeds), runs, sc, dev, dt, dts, N, keep, on_finish)
    return eng.run()


class _Engine:
    """The lockstep loop (see the module docstring); one use."""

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
        fac = LineOfSight(sc)
        self.look_t = fac.lookahead_time
        self.look_min = fac.min_lookahead
        S = _Live()
        self.S = S
        S.id = np.arange(R)
        S.op = _arr((i for i, _ in runs), np.int64)
        ctrls = [c for _, c in runs]
        self.ctrls = ctrls
        S.region = _arr((c.has_region for c in ctrls), bool)
        S.follow_c = _arr((type(c) is Automation for c in ctrls), bool)
        P = [ops[i].params for i, _ in runs]
        for name in (
            "T_p", "speed_frac_A", "speed_frac_C", "speed_frac_region", "open_A", "open_C", "a_task_A",
            "a_task_B", "a_task_C", "reaction_time", "hold_after_clear", "release_time", "squeeze",
            "centre_tolerance", "region_keeping_gain", "T_N", "tau_v", "T_theta", "F_hold", "F_gmax",
            "r_g", "T_a_rise", "T_a_fall", "K_rel", "K_tight", "zeta", "J_a", "r_off", "k1", "k2",
            "sigma_0", "k_sdn",
        ):
            setattr(S, "p_" + name, _arr(getattr(p, name) for p in P))
        S.d0 = _arr(p.crosstalk_direction[0] for p in P)
        S.d1 = _arr(p.crosstalk_direction[1] for p in P)
        S.side = _arr((ops[i].side_effects for i, _ in runs), bool)
        S.delay = _arr((max(0, round(p.tau_v / dt)) for p in P), np.int64)
        # the controllers' parameters (read from the objects)
        prop = [c if isinstance(c, Proposed) else None for c in ctrls]
        S.alpha_max = _arr(c.alpha_max if c else 1.0 for c in prop)
        S.eps = _arr(c.eps if c else 1.0 for c in prop)
        S.v_lim = _arr(
            (min(c.v_max, float(c._speed_limit)) if c._speed_limit is not None else c.v_max) if c else 1.0
            for c in prop
        )
        S.vm_c = _arr(c.v_max if c else 1.0 for c in prop)
        S.printed = _arr((c is not None and c.rate_limit == "as_printed" for c in prop), bool)
        S.priority = _arr((c is not None and c.saturation == "priority" for c in prop), bool)
        S.K = _arr(c.law.K if c else 1.0 for c in prop)
        S.C = _arr(c.law.C if c else 1.0 for c in prop)
        S.lam = _arr(c.law.alpha_max if c else 1.0 for c in prop)
        S.K_theta = S.alpha_max / dev.theta_max
        S.K_theta[~S.region] = 1.0 / dev.theta_max
        # initial states: the reference objects' own reset
        th, Fg, a, Ka, Ba, Ja, ct0, ct1, nsd, beta = ([] for _ in range(10))
        for (i, c) in runs:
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
        S.ct0, S.ct1, S.noise_sd, S.beta = (_arr(v) for v in (ct0, ct1, nsd, beta))
        x0, y0 = sc.path.point(0.0)
        S.xa0 = np.full(R, x0)
        S.xa1 = np.full(R, y0)
        S.xh0 = S.xa0.copy()
        S.xh1 = S.xa1.copy()
        S.hint_f = np.zeros(R, np.int64)
        S.hint_o = np.zeros(R, np.int64)
        S.ph0 = np.zeros(R)
        S.ph1 = np.zeros(R)
        S.t_trig = np.full(R, math.inf)
        S.phi0 = np.zeros(R)
        S.phi1 = np.zeros(R)
        S.phid0 = np.zeros(R)
        S.phid1 = np.zeros(R)
        S.tau0 = np.zeros(R)
        S.tau1 = np.zeros(R)
        S.kpos = np.zeros(R, np.int64)  # position in the display ring (set per step)
        self.D = int(S.delay.max()) + 1
        self.ring = np.zeros((5, self.D, R))  # xa0, xa1, xh0, xh1, beta as the operator sees them
        self.fifo: list[tuple[np.ndarray, np.ndarray]] = []
        self.n_lat = round(dev.render_latency / dev.render_period)
        self.render_every = max(1, round(dev.render_period / dts))
        # noise, one stream per operator that has runs
        used = sorted({i for i, _ in runs})
        self.noise = {i: NoiseStream(ops[i].params, seeds[i], N, dt, dts) for i in used}
        self.noise_row = {i: k for k, i in enumerate(used)}
        S.nrow = _arr((self.noise_row[i] for i, _ in runs), np.int64)
        # outputs
        self.n_final = np.full(R, N, dtype=np.int64)
        self.finished = np.zeros(R, dtype=bool)
        self.t_trig_all = np.full(R, math.inf)
        self.acc = MetricAccumulator(sc, dt, S.region.copy())
        self.Bk = int(min(1024, max(64, 2_000_000 // max(R, 1))))
        self.buf = {
            k: np.zeros((self.Bk, R), dtype=bool if k == "act" else float) for k in BLOCK_FIELDS
        }
        self.logs: dict[int, dict[str, list[Any]]] = {r: {f: [] for f in _LOG_KEYS} for r in keep}

    # ------------------------------------------------------------------ per step
    def run(self) -> LockstepResult:
        S = self.S
        dt = self.dt
        N = self.N
        sc = self.sc
        kj0, kj1 = self.dev.K_joy
        pm0, pm1 = self.dev.phi_max
        vmax = sc.v_max
        trig_s = sc.obstacle.trigger_s
        fin_s = sc.finish_s
        ob = sc.obstacle
        oy0 = ob.path_y - ob.start_below
        ospeed = ob.speed
        ends = np.array(sc.area_ends)
        speeds = np.array(sc.area_speeds)
        clear = ob.clear_time(sc.vehicle_radius)
        PA = self.PA
        kb = 0  # row in the block
        k0 = 0
        noise: tuple[np.ndarray, ...] = ()
        ck = 0
        steps = 0
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for k in range(N):
                if S.id.size == 0:
                    break
                steps = k + 1
                if k % _CHUNK == 0:
                    noise = self._noise_chunk(min(_CHUNK, N - k))
                    ck = k
                t = k * dt
                # 1. sense
                uh0 = kj0 * S.phi0
                uh1 = kj1 * S.phi1
                uc0, uc1, s = self._fac(S.xa0, S.xa1, speeds, ends)
                newtrig = (S.t_trig == math.inf) & (s >= trig_s)
                if newtrig.any():
                    S.t_trig = np.where(newtrig, t, S.t_trig)
                    self.t_trig_all[S.id[newtrig]] = t
                alpha = S.K_theta * S.theta
                # 2. the controller
                ua0, ua1, ub0, ub1, act, beta_log, bdot = self._controller(uh0, uh1, uc0, uc1, alpha)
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
                for name, v in (
                    ("xa0", S.xa0), ("xa1", S.xa1), ("xh0", S.xh0), ("xh1", S.xh1), ("ua0", ua0),
                    ("ua1", ua1), ("uc0", uc0), ("uc1", uc1), ("ub0", ub0), ("ub1", ub1), ("al", alpha),
                    ("be", beta_log), ("act", act), ("s", s), ("oy", oy),
                ):
                    B[name][kb, ids] = v
                slot = k % self.D
                rg = self.ring
                rg[0, slot] = S.xa0
                rg[1, slot] = S.xa1
                rg[2, slot] = S.xh0
                rg[3, slot] = S.xh1
                rg[4, slot] = beta_log
                done = s >= fin_s
                if self.keep:
                    self._log_step(k, t, uh0, uh1, uc0, uc1, ua0, ua1, ub0, ub1, alpha, beta_log, bdot, act,
                                   s, oy)
                # 6. integrate (all; the finished are dropped below)
                S.xa0 = S.xa0 + dt * ua0
                S.xa1 = S.xa1 + dt * ua1
                reg = S.region
                S.xh0 = np.where(reg, S.xh0 + dt * uh0, S.xa0)
                S.xh1 = np.where(reg, S.xh1 + dt * uh1, S.xa1)
                if done.any():
                    fids = S.id[done]
                    self.n_final[fids] = k + 1
                    self.finished[fids] = True
                    for r in fids.tolist():
                        if r in self.logs:  # phi_h of the last step: the previous one's
                            L = self.logs[r]
                            L["ph0"].append(L["ph0"][-1] if L["ph0"] else 0.0)
                            L["ph1"].append(L["ph1"][-1] if L["ph1"] else 0.0)
                    keep = ~done
                    S.compact(keep)
                    self.ring = self.ring[:, :, keep]
                    self.fifo = [(a[keep], b[keep]) for a, b in self.fifo]
                    uc0 = uc0[keep]
                    uc1 = uc1[keep]
                    if self.on_finish is not None:
                        self.on_finish(int(fids.size))
                if S.id.size:
                    # 4-5. the operator, the hand, the stick
                    kk = k - ck
                    m0, m1, r0, r1, wd = noise
                    nrow = S.nrow
                    ph0, ph1, th_cmd, a_task = self._operator(k, t, r0[kk, nrow], r1[kk, nrow], wd[kk, nrow],
                                                              ends, speeds, clear)
                    self._hand(th_cmd, a_task)
                    c0 = uc0 / kj0
                    c1 = uc1 / kj1
                    c0 = np.where(c0 > pm0, pm0, np.where(c0 < -pm0, -pm0, c0))
                    c1 = np.where(c1 > pm1, pm1, np.where(c1 < -pm1, -pm1, c1))
                    ns = self.n_sub
                    self._stick(k, c0, c1, ph0, ph1, m0[kk * ns:(kk + 1) * ns, nrow], m1[kk * ns:(kk + 1) * ns, nrow])
                    for r, pos in self._keep_pos():
                        L = self.logs[r]
                        L["ph0"].append(float(ph0[pos]))
                        L["ph1"].append(float(ph1[pos]))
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
        """The next ``m`` steps of every operator's noise: arrays ``(m [x n_sub], operators)``."""
        parts = [self.noise[i].next(m) for i in sorted(self.noise)]
        return tuple(np.ascontiguousarray(np.stack([p[q] for p in parts], axis=1)) for q in range(5))

    def _flush(self, k0: int, rows: int) -> None:
        B = self.buf
        for name in ("xa0", "xa1", "ua0", "ua1", "xh0", "xh1", "be", "ub0", "ub1"):
            v = B[name][:rows]
            kg = k0 + np.arange(rows)
            valid = kg[:, None] < self.n_final[None, :]
            if not np.isfinite(v[valid]).all():
                raise NumericalRangeError(f"log {name!r}", "a non-finite value appeared in the simulation")
        self.acc.add(k0, rows, B, self.n_final, self.t_trig_all)

    def _fac(self, x: np.ndarray, y: np.ndarray, speeds: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, ...]:
        """:class:`LineOfSight` ``(u_c0, u_c1, s)``; advances the hints."""
        S = self.S
        PA = self.PA
        s, seg = PA.nearest(x, y, S.hint_f)
        S.hint_f = seg
        v = speeds[np.minimum(np.searchsorted(ends, s, side="right"), len(ends) - 1)]
        d = v * self.look_t
        d = np.where(d < self.look_min, self.look_min, d)
        px, py, tx, ty, _ = PA.point(s + d, seg)
        dx = px - x
        dy = py - y
        n = np.sqrt(dx * dx + dy * dy)
        small = n < 1e-9
        u0 = np.where(small, v * tx, v * dx / n)
        u1 = np.where(small, v * ty, v * dy / n)
        return u0, u1, s

    def _controller(
        self, uh0: np.ndarray, uh1: np.ndarray, uc0: np.ndarray, uc1: np.ndarray, alpha: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """``Proposed.step`` / ``SimpleHSC.step`` / ``Automation.step`` on every run."""
        S = self.S
        reg = S.region
        nr = ~reg
        fc = S.follow_c
        ua0 = np.where(fc, uc0, uh0)
        ua1 = np.where(fc, uc1, uh1)
        zero = np.zeros_like(uh0)
        if not reg.any():
            return ua0, ua1, zero, zero.copy(), np.zeros(uh0.shape, bool), alpha, zero.copy()
        beta = S.beta
        xa0, xa1, xh0, xh1 = S.xa0, S.xa1, S.xh0, S.xh1
        # the contraction-limited radius rate (paper.limited_beta_rate)
        rate = (alpha - beta) / S.eps
        e0 = xh0 - xa0
        e1 = xh1 - xa1
        vl = S.v_lim
        speed = py_hypot(uh0, uh1)
        ne = py_hypot(e0, e1)
        proj = (e0 / ne) * uh0
        proj = proj + (e1 / ne) * uh1
        c_der = np.where(ne == 0.0, vl - speed, vl - proj)
        cond = e0 * xh0 + e1 * xh1
        c_pr = np.where(cond > 0.0, vl + speed, vl - speed)
        c = np.where(S.printed, c_pr, c_der)
        c = np.where(0.0 > c, 0.0, c)
        mc = -c
        bdot = np.where(mc > rate, mc, rate)
        # the law (paper.proposed_law's 2-D fast path, as CircleClosedForm calls it)
        b = beta
        s = e0 * e0 + e1 * e1
        i = 2.0 * (e0 * (uh0 - uc0) + e1 * (uh1 - uc1))
        w0 = -2.0 * e0
        w1 = -2.0 * e1
        ww = 4.0 * s
        l = b * b - s
        a = b / S.lam
        irr = ~(((_S_LO < s) & (s < _S_HI)) | ((e0 == 0.0) & (e1 == 0.0))) | ~np.isfinite(i)
        irr |= (b > 0.0) & (a < _TINY)
        inside = l > 0.0
        outside = l < 0.0
        s0 = s == 0.0
        r = s / l
        irr |= inside & ~s0 & (r < _R_LO)
        tt = 1.0 / (3.0 / r + 2.0)
        D = r * r * (3.0 + 2.0 * r)
        K = S.K
        C = S.C
        q_in = np.where(s0, math.inf, a * (K * (l * tt) + C / D) + 4.0 * b * bdot * tt)
        q_out = -(a * (K * s + C))
        j_out = np.sqrt(i * i + ww * ww)
        irr |= outside & ~((j_out >= _J_LO) & (j_out < math.inf))
        irr |= ~inside & ~outside & s0 & (b > 0.0)
        q = np.where(inside, q_in, np.where(outside, q_out, 0.0))
        j = np.where(outside, j_out, 0.0)
        act = (i > q) & reg
        irr |= act & (ww == 0.0)
        cc = -((i + j) - q) / ww
        u0 = cc * w0
        u1 = cc * w1
        irr |= act & ~(np.isfinite(u0) & np.isfinite(u1))
        ub0 = np.where(act, u0, 0.0)
        ub1 = np.where(act, u1, 0.0)
        irr &= reg
        if irr.any():  # the scalar law's other paths, run by run
            for p in np.flatnonzero(irr).tolist():
                law = self.ctrls[int(S.id[p])].law
                (v0, v1), ac = law(
                    [float(xa0[p]), float(xa1[p])], [float(xh0[p]), float(xh1[p])],
                    [float(uh0[p]), float(uh1[p])], float(b[p]), float(bdot[p]), [float(uc0[p]), float(uc1[p])],
                )
                ub0[p], ub1[p], act[p] = v0, v1, ac
        nb = b + self.dt * bdot
        am = S.alpha_max
        S.beta = np.where(reg, np.where(nb < 0.0, 0.0, np.where(nb > am, am, nb)), S.beta)
        pa0 = uc0 + ub0
        pa1 = uc1 + ub1
        vm = S.vm_c
        sat = act & S.priority & (pa0 * pa0 + pa1 * pa1 > vm * vm)
        if sat.any():
            ix = np.flatnonzero(sat)
            pa0[ix], pa1[ix] = _priority_saturate(pa0[ix], pa1[ix], ub0[ix], ub1[ix], vm[ix])
        ua0 = np.where(reg, pa0, ua0)
        ua1 = np.where(reg, pa1, ua1)
        ub0 = np.where(reg, ub0, 0.0)
        ub1 = np.where(reg, ub1, 0.0)
        beta_log = np.where(reg, b, alpha)
        bdot = np.where(reg, bdot, 0.0)
        act = act & reg
        del nr
        return ua0, ua1, ub0, ub1, act, beta_log, bdot

    def _operator(
        self, k: int, t: float, rem0: np.ndarray, rem1: np.ndarray, wander: np.ndarray, ends: np.ndarray,
        speeds: np.ndarray, clear: float,
    ) -> tuple[np.ndarray, ...]:
        """``SimulatedOperator.step``: ``(phi_h0*, phi_h1*, gripper command, a_task)``."""
        S = self.S
        PA = self.PA
        kd = k - S.delay
        kd = np.where(kd < 0, 0, kd)
        slot = kd % self.D
        cols = np.arange(S.id.size)
        rg = self.ring
        xa0 = rg[0][slot, cols]
        xa1 = rg[1][slot, cols]
        s, seg = PA.nearest(xa0, xa1, S.hint_o)
        S.hint_o = seg
        area = np.zeros(s.shape, np.int64)
        go = np.ones(s.shape, bool)
        for m in range(len(ends) - 1):
            go = go & (s >= ends[m])
            area += go
        inC = area == 2
        theta = np.where(inC, S.p_open_C, S.p_open_A)
        a_task = np.where(inC, S.p_a_task_C, S.p_a_task_A)
        frac = np.where(inC, S.p_speed_frac_C, S.p_speed_frac_A)
        reg = S.region
        frac = np.where(reg, S.p_speed_frac_region, frac)
        pursue = np.ones(s.shape, bool)
        tr = S.t_trig
        trig = tr < math.inf
        if trig.any():
            t_sq = tr + S.p_reaction_time
            a1_ = tr + clear + S.p_tau_v
            t_rel = np.where(t_sq > a1_, t_sq, a1_) + S.p_hold_after_clear
            sq = np.where(reg, S.p_squeeze, theta)
            hold = trig & (t_sq <= t) & (t < t_rel)
            rel = trig & ~hold & (t_rel <= t) & (t < t_rel + S.p_release_time)
            f = (t - t_rel) / S.p_release_time
            aB = S.p_a_task_B
            theta = np.where(hold, sq, np.where(rel, sq + f * (theta - sq), theta))
            a_task = np.where(hold, aB, np.where(rel, aB + f * (a_task - aB), a_task))
            pursue = ~hold
        V = frac * speeds[area]
        px, py, tx, ty, _ = PA.point(s + S.p_T_p * V, seg)
        px = px - wander * ty
        py = py + wander * tx
        dx = px - xa0
        dy = py - xa1
        n = np.sqrt(dx * dx + dy * dy)
        far = n > 1e-9
        v0 = np.where(far, V * dx / n, 0.0)
        v1 = np.where(far, V * dy / n, 0.0)
        keepr = reg & (S.p_region_keeping_gain > 0.0)
        if keepr.any():
            d0 = xa0 - rg[2][slot, cols]
            d1 = xa1 - rg[3][slot, cols]
            nd = np.sqrt(d0 * d0 + d1 * d1)
            excess = nd - S.p_centre_tolerance * rg[4][slot, cols]
            m = keepr & (excess > 0.0) & (nd > 0.0)
            g = S.p_region_keeping_gain * excess / nd
            v0 = np.where(m, v0 + g * d0, v0)
            v1 = np.where(m, v1 + g * d1, v1)
        sp = np.sqrt(v0 * v0 + v1 * v1)
        vmx = self.sc.v_max
        big = sp > vmx
        fs = vmx / sp
        v0 = np.where(big, v0 * fs, v0)
        v1 = np.where(big, v1 * fs, v1)
        v0 = np.where(pursue, v0, 0.0)
        v1 = np.where(pursue, v1, 0.0)
        kj0, kj1 = self.dev.K_joy
        pm0, pm1 = self.dev.phi_max
        c0 = v0 / kj0
        c1 = v1 / kj1
        c0 = np.where(c0 > pm0, pm0, np.where(c0 < -pm0, -pm0, c0))
        c1 = np.where(c1 > pm1, pm1, np.where(c1 < -pm1, -pm1, c1))
        c0 = c0 + rem0
        c1 = c1 + rem1
        g = self.dt / S.p_T_N
        S.ph0 = S.ph0 + g * (c0 - S.ph0)
        S.ph1 = S.ph1 + g * (c1 - S.ph1)
        return S.ph0, S.ph1, theta, a_task

    def _grip_force(self, th: np.ndarray) -> np.ndarray:
        dev = self.dev
        tg = (dev.tau_g_max / dev.theta_max) * (dev.theta_max - th)
        tg = np.where(tg > dev.tau_g_max, dev.tau_g_max, tg)
        return self.S.p_F_hold + tg / self.S.p_r_g

    def _hand(self, theta_cmd: np.ndarray, a_task: np.ndarray) -> None:
        """``Hand.step`` (on the stick)."""
        S = self.S
        dt = self.dt
        tmax = self.dev.theta_max
        th = S.theta + dt * (theta_cmd * tmax - S.theta) / S.p_T_theta
        th = np.where(th < 0.0, 0.0, np.where(th > tmax, tmax, th))
        S.theta = th
        Fg = self._grip_force(th)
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
        S.B_a = 2.0 * S.p_zeta * np.sqrt(Kk * (self.dev.J_s + S.p_J_a))
        side = S.side
        f = S.p_r_off * (S.p_k1 * Fg + S.p_k2 * dF)
        S.ct0 = np.where(side, f * S.d0, S.ct0)
        S.ct1 = np.where(side, f * S.d1, S.ct1)
        S.noise_sd = np.where(side, S.p_sigma_0 * (1.0 + S.p_k_sdn * a), S.noise_sd)

    def _stick(
        self, k: int, pc0: np.ndarray, pc1: np.ndarray, ph0: np.ndarray, ph1: np.ndarray, ns0: np.ndarray,
        ns1: np.ndarray,
    ) -> None:
        """``Joystick.step`` over the ``n_sub`` sub-steps of control step ``k``."""
        S = self.S
        p = self.dev
        dt = self.dts
        J = p.J_s + S.J_a
        inv = dt / J
        Bv = S.B_a + p.b_s
        tc = p.tau_c
        KL = p.K_L
        BL = p.B_L
        tmax = p.tau_max
        w = p.loha
        pm0, pm1 = p.phi_max
        x0, x1, v0, v1 = S.phi0, S.phi1, S.phid0, S.phid1
        t0, t1 = S.tau0, S.tau1
        Ka = S.K_a
        e0, e1 = S.ct0, S.ct1
        nsd = S.noise_sd
        for q in range(self.n_sub):
            sub = k * self.n_sub + q
            if sub % self.render_every == 0:
                a0 = KL * (pc0 - x0) - BL * v0
                a1 = KL * (pc1 - x1) - BL * v1
                a0 = np.where(a0 > tmax, tmax, np.where(a0 < -tmax, -tmax, a0))
                a1 = np.where(a1 > tmax, tmax, np.where(a1 < -tmax, -tmax, a1))
                if self.n_lat == 0:
                    t0, t1 = a0, a1
                else:
                    self.fifo.append((a0, a1))
                    if len(self.fifo) > self.n_lat:
                        t0, t1 = self.fifo.pop(0)
            n0 = nsd * ns0[q]
            n1 = nsd * ns1[q]
            F0 = w * t0 + Ka * (ph0 - x0) - Bv * v0 + e0 + n0
            F1 = w * t1 + Ka * (ph1 - x1) - Bv * v1 + e1 + n1
            v0 = _friction(v0, F0, tc, inv)
            v1 = _friction(v1, F1, tc, inv)
            x0 = x0 + dt * v0
            x1 = x1 + dt * v1
            hi0 = x0 > pm0
            lo0 = ~hi0 & (x0 < -pm0)
            x0 = np.where(hi0, pm0, np.where(lo0, -pm0, x0))
            v0 = np.where(hi0 & (v0 > 0.0), 0.0, np.where(lo0 & (v0 < 0.0), 0.0, v0))
            hi1 = x1 > pm1
            lo1 = ~hi1 & (x1 < -pm1)
            x1 = np.where(hi1, pm1, np.where(lo1, -pm1, x1))
            v1 = np.where(hi1 & (v1 > 0.0), 0.0, np.where(lo1 & (v1 < 0.0), 0.0, v1))
        S.phi0, S.phi1, S.phid0, S.phid1 = x0, x1, v0, v1
        S.tau0, S.tau1 = t0, t1

    # ------------------------------------------------------------------ logs of a few runs
    def _keep_pos(self) -> list[tuple[int, int]]:
        if not self.keep:
            return []
        ids = self.S.id
        pos = np.searchsorted(ids, self.keep)
        return [(r, int(p)) for r, p in zip(self.keep, pos.tolist()) if p < ids.size and ids[p] == r]

    def _log_step(self, k: int, t: float, *vals: np.ndarray) -> None:
        S = self.S
        (uh0, uh1, uc0, uc1, ua0, ua1, ub0, ub1, alpha, beta, bdot, act, s, oy) = vals
        for r, p in self._keep_pos():
            L = self.logs[r]
            for key, v in (
                ("xa0", S.xa0), ("xa1", S.xa1), ("xh0", S.xh0), ("xh1", S.xh1), ("uc0", uc0), ("uc1", uc1),
                ("uh0", uh0), ("uh1", uh1), ("ua0", ua0), ("ua1", ua1), ("ub0", ub0), ("ub1", ub1),
                ("al", alpha), ("be", beta), ("bd", bdot), ("p0", S.phi0), ("p1", S.phi1), ("a", S.a),
                ("th", S.theta), ("s", s), ("oy", oy),
            ):
                L[key].append(float(v[p]))
            L["active"].append(bool(act[p]))
            L["t"].append(t)

    def _to_log(self, r: int) -> SimLog:
        L = self.logs[r]

        def arr(*names: str) -> np.ndarray:
            if len(names) == 1:
                return np.array(L[names[0]])
            return np.column_stack([np.array(L[c]) for c in names])

        i, ctrl = self.runs[r]
        tt = self.t_trig_all[r]
        return SimLog(
            t=arr("t"), x_a=arr("xa0", "xa1"), x_h=arr("xh0", "xh1"), u_c=arr("uc0", "uc1"),
            u_h=arr("uh0", "uh1"), u_a=arr("ua0", "ua1"), u_b=arr("ub0", "ub1"), alpha=arr("al"),
            beta=arr("be"), beta_dot=arr("bd"), active=np.array(L["active"], dtype=bool),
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

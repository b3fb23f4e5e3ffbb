r"""The lockstep engine on the compiled kernel: the driver around :func:`lockstep_kernel.advance`.

:class:`KernelEngine` is the numpy engine of :mod:`hcbf_qp.sim.lockstep` (the same set-up: each
run's parameters and initial state read from the reference objects, the noise streams, the metric
accumulator, the kept logs) with its per-step loop replaced: the runs' parameters and state are
packed into a few arrays (the ``P_*``, ``Q_*``, ``X_*``, ``Z_*`` columns of
:mod:`~hcbf_qp.sim.lockstep_kernel`), and per block of :data:`BLOCK` control steps one call of
:func:`~hcbf_qp.sim.lockstep_kernel.advance` takes every run still going through the block, the
runs shared among ``threads`` numba threads (:mod:`~hcbf_qp.sim.lockstep_threads`). Between
blocks, in Python and numpy:

* the closed form's rare states: a run the kernel stopped (its law state outside the float64
  fast path) gets the scalar law's answer (:class:`~hcbf_qp.sim.region_law.CircleClosedForm`,
  the controller's own law) and is advanced again from that step;
* the block's metrics are accumulated by the compiled
  :func:`~hcbf_qp.sim.lockstep_kernel_metrics.accumulate` (threaded as the step) into the
  :class:`~hcbf_qp.sim.lockstep_metrics.MetricAccumulator` (its Welch segments transformed by
  numpy, their power above the cutoff compiled), and the kept runs' rows go to their logs;
* the operators' noise for the next chunk is drawn and filtered by a
  :class:`~hcbf_qp.sim.lockstep_noise.NoiseBank` (the filter loops compiled), only for the
  operators with runs still going.
"""

from __future__ import annotations

import numpy as np

from ..errors import NumericalRangeError
from ..paper.ranges import _J_LO, _R_LO, _S_HI, _S_LO, _TINY
from . import lockstep_kernel as lk
from . import lockstep_kernel_metrics as lkm
from . import lockstep_kernel_noise as lkn
from .lockstep import _CHUNK, LockstepResult, _Engine
from .lockstep_metrics import BLOCK_FIELDS, MAX_BLOCK
from .lockstep_noise import NoiseBank
from .lockstep_threads import launch, using

__all__ = ["BLOCK", "KernelEngine"]

BLOCK = MAX_BLOCK
"""Control steps per kernel call (a divisor of the noise chunk; the metric accumulator's block)."""

assert _CHUNK % BLOCK == 0

_P_NAMES = (
    "T_p", "speed_frac_A", "speed_frac_C", "speed_frac_region", "open_A", "open_C", "a_task_A", "a_task_B",
    "a_task_C", "reaction_time", "hold_after_clear", "release_time", "squeeze", "centre_tolerance",
    "region_keeping_gain", "T_N", "tau_v", "T_theta", "F_hold", "F_gmax", "r_g", "T_a_rise", "T_a_fall",
    "K_rel", "K_tight", "zeta", "J_a", "r_off", "k1", "k2", "sigma_0", "k_sdn",
)


class KernelEngine(_Engine):
    """:class:`hcbf_qp.sim.lockstep._Engine` with the steps run by the compiled kernel; one use."""

    def _pack(self) -> None:
        S = self.S
        R = self.R
        ids = S.id
        P = np.zeros((R, lk.NP))
        for c, name in enumerate(_P_NAMES):
            P[ids, c] = getattr(S, "p_" + name)
        P[ids, lk.P_d0] = S.dvec[0]
        P[ids, lk.P_d1] = S.dvec[1]
        for c, name in ((lk.P_alpha_max, "alpha_max"), (lk.P_eps, "eps"), (lk.P_v_lim, "v_lim"),
                        (lk.P_vm_c, "vm_c"), (lk.P_K, "K"), (lk.P_C, "C"), (lk.P_lam, "lam"),
                        (lk.P_K_theta, "K_theta")):
            P[ids, c] = getattr(S, name)
        Q = np.zeros((R, lk.NQ), np.int64)
        Q[ids, lk.Q_row] = S.nrow
        Q[ids, lk.Q_delay] = S.delay
        kind = np.where(S.region, lk.KIND_PROPOSED, np.where(S.follow_c, lk.KIND_AUTOMATION, lk.KIND_HSC))
        Q[ids, lk.Q_kind] = kind
        Q[ids, lk.Q_printed] = S.printed
        Q[ids, lk.Q_priority] = S.priority
        Q[ids, lk.Q_side] = S.side
        Q[:, lk.Q_keep] = -1
        for slot, r in enumerate(self.keep):
            Q[r, lk.Q_keep] = slot
        X = np.zeros((R, lk.NX))
        for c, v in ((lk.X_xa0, S.xa[0]), (lk.X_xa1, S.xa[1]), (lk.X_xh0, S.xh[0]), (lk.X_xh1, S.xh[1]),
                     (lk.X_beta, S.beta), (lk.X_ph0, S.ph[0]), (lk.X_ph1, S.ph[1]), (lk.X_t_trig, S.t_trig),
                     (lk.X_phi0, S.phi[0]), (lk.X_phi1, S.phi[1]), (lk.X_phid0, S.phid[0]),
                     (lk.X_phid1, S.phid[1]), (lk.X_tau0, S.tau[0]), (lk.X_tau1, S.tau[1]),
                     (lk.X_theta, S.theta), (lk.X_F_g, S.F_g), (lk.X_a, S.a), (lk.X_K_a, S.K_a),
                     (lk.X_B_a, S.B_a), (lk.X_J_a, S.J_a), (lk.X_ct0, S.ct[0]), (lk.X_ct1, S.ct[1]),
                     (lk.X_nsd, S.noise_sd)):
            X[ids, c] = v
        Z = np.zeros((R, lk.NZ), np.int64)
        Z[:, lk.Z_final] = self.N
        sc = self.sc
        dev = self.dev
        ob = sc.obstacle
        G = np.zeros(lk.NG)
        ex, ey = sc.path.point(sc.finish_s)
        kj0, kj1 = dev.K_joy
        pm0, pm1 = dev.phi_max
        for c, v in (
            (lk.G_dt, self.dt), (lk.G_dts, self.dts), (lk.G_kj0, kj0), (lk.G_kj1, kj1), (lk.G_pm0, pm0),
            (lk.G_pm1, pm1), (lk.G_vmax, sc.v_max), (lk.G_trig_s, ob.trigger_s), (lk.G_fin_s, sc.finish_s),
            (lk.G_oy0, ob.path_y - ob.start_below), (lk.G_ospeed, ob.speed),
            (lk.G_clear, ob.clear_time(sc.vehicle_radius)), (lk.G_look_t, self.look_t),
            (lk.G_look_min, self.look_min), (lk.G_theta_max, dev.theta_max), (lk.G_tau_g_max, dev.tau_g_max),
            (lk.G_J_s, dev.J_s), (lk.G_b_s, dev.b_s), (lk.G_tau_c, dev.tau_c), (lk.G_K_L, dev.K_L),
            (lk.G_B_L, dev.B_L), (lk.G_tau_max, dev.tau_max), (lk.G_loha, dev.loha),
            (lk.G_glo0, self.grid._lo[0]), (lk.G_glo1, self.grid._lo[1]), (lk.G_gh, self.grid._h),
            (lk.G_length, sc.path.length), (lk.G_S_LO, _S_LO), (lk.G_S_HI, _S_HI), (lk.G_R_LO, _R_LO),
            (lk.G_J_LO, _J_LO), (lk.G_TINY, _TINY), (lk.G_ex, ex), (lk.G_ey, ey),
        ):
            G[c] = v
        H = np.zeros(lk.NH, np.int64)
        for c, v in ((lk.H_n_sub, self.n_sub), (lk.H_render_every, self.render_every),
                     (lk.H_n_lat, self.n_lat), (lk.H_N, self.N), (lk.H_gnx, self.grid._nx),
                     (lk.H_gny, self.grid._ny), (lk.H_nseg, self.PA.n)):
            H[c] = v
        self.G, self.H, self.P, self.Q, self.X, self.Z = G, H, P, Q, X, Z
        self.T = np.ascontiguousarray(self.PA._T, dtype=float)
        self.ends = np.array(sc.area_ends, dtype=float)
        self.speeds = np.array(sc.area_speeds, dtype=float)
        self.single = np.ascontiguousarray(self.grid.single, dtype=np.int64)
        self.cand = np.ascontiguousarray(np.stack(self.grid._cand, axis=1), dtype=np.uint8)
        self.kring = np.zeros((R, 5, self.D))
        self.kfifo = np.zeros((R, max(self.n_lat, 1), 2))
        self.B3 = np.zeros((R, len(BLOCK_FIELDS), BLOCK))
        self.KL = np.zeros((max(len(self.keep), 1), BLOCK, lk.NK))
        self.fb = np.zeros((R, lk.NFB))
        self.fbo = np.zeros((R, lk.NFBO))

    def _chunk(self, m: int, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``m`` steps of the noise of the operators with runs ``alive``, one row per operator."""
        if not hasattr(self, "bank"):
            self.bank = NoiseBank([self.noise[i] for i in sorted(self.noise)], compiled=lkn)
        return self.bank.next(m, sorted(set(self.Q[alive, lk.Q_row].tolist())))

    def _fallbacks(self) -> None:
        """The scalar law for each run the kernel stopped; its answer is used when the run resumes."""
        Z, fb, fbo = self.Z, self.fb, self.fbo
        for r in np.flatnonzero(Z[:, lk.Z_fb] == 1).tolist():
            xa0, xa1, xh0, xh1, v0, v1, b, bd, c0, c1 = fb[r].tolist()
            (g0, g1), ac = self.ctrls[r].law([xa0, xa1], [xh0, xh1], [v0, v1], b, bd, [c0, c1])
            fbo[r, 0] = g0
            fbo[r, 1] = g1
            fbo[r, 2] = 1.0 if ac else 0.0
            Z[r, lk.Z_fb] = 0
            Z[r, lk.Z_ovr] = 1
            self.n_fallback += 1

    def run(self, threads: int = 1) -> LockstepResult:
        """Every block through the kernel, the metrics and the kept logs (see the module docstring).

        Parameters
        ----------
        threads : int
            numba threads the kernel's runs are shared among (checked by
            :func:`~hcbf_qp.sim.lockstep_threads.check_threads`); the results do not depend on it.
        """
        with using(threads):
            return self._run()

    def _run(self) -> LockstepResult:
        self._pack()
        self.n_fallback = 0
        N = self.N
        R = self.R
        Z = self.Z
        B3 = self.B3
        kslot = {r: s for s, r in enumerate(self.keep)}
        alive = np.arange(R, dtype=np.int64)
        k0 = 0
        MOT = REM = WD = np.zeros((1, 1, 1))
        ck = 0
        while k0 < N and alive.size:
            if k0 % _CHUNK == 0:
                MOT, REM, WD2 = self._chunk(min(_CHUNK, N - k0), alive)
                WD = WD2  # type: ignore[assignment]
                ck = k0
            k1 = min(k0 + BLOCK, N)
            rows = k1 - k0
            args = (self.G, self.H, self.T, self.ends, self.speeds, self.single, self.cand, self.P, self.Q,
                    self.X, Z,
                    self.kring, self.kfifo, MOT, REM, WD, B3, self.KL, self.fb, self.fbo)
            nfb = launch(lk.advance, alive, k1, k0, ck, *args)
            while nfb:
                self._fallbacks()
                nfb = launch(lk.advance, np.flatnonzero(Z[:, lk.Z_ovr] == 1).astype(np.int64), k1, k0, ck,
                             *args)
            done = Z[alive, lk.Z_done] == 1
            fin_ids = alive[done]
            n_final = Z[:, lk.Z_final].copy()
            self.n_final = n_final
            self.finished[fin_ids] = True
            tt = self.X[:, lk.X_t_trig]
            self.t_trig_all = tt.copy()
            for r, slot in kslot.items():
                self._append_log(r, slot, k0, min(k1, int(n_final[r])) - k0)
            if not np.isfinite(self.X[alive, lk.X_ph0:lk.X_ph1 + 1]).all():
                raise NumericalRangeError("log 'phi_h'", "a non-finite value appeared in the simulation")
            bad = self.acc.add_compiled(lkm.accumulate, alive, k0, rows, B3, n_final, self.t_trig_all, launch,
                                        lkm.welch_power)
            if bad >= 0:
                raise NumericalRangeError(
                    f"log {BLOCK_FIELDS[bad]!r}", "a non-finite value appeared in the simulation"
                )
            if fin_ids.size and self.on_finish is not None:
                self.on_finish(int(fin_ids.size))
            alive = alive[~done]
            k0 = k1
        if alive.size and self.on_finish is not None:
            self.on_finish(int(alive.size))
        self.acc.finish_compiled()
        metrics = [
            self.acc.result(r, self.ctrls[r].name, bool(self.finished[r]), int(self.n_final[r]))
            for r in range(self.R)
        ]
        logs = {r: self._to_log(r) for r in self.keep}
        steps = int(self.n_final.max())
        return LockstepResult(metrics=metrics, logs=logs, steps=steps, engine="kernel")

    def _append_log(self, r: int, slot: int, k0: int, n: int) -> None:
        """Rows ``k0 .. k0 + n - 1`` of kept run ``r`` into its log lists."""
        if n <= 0:
            return
        L = self.logs[r]
        B3 = self.B3
        KL = self.KL[slot]
        for key, c in (("xa0", 0), ("xa1", 1), ("xh0", 2), ("xh1", 3), ("ua0", 4), ("ua1", 5), ("uc0", 6),
                       ("uc1", 7), ("ub0", 8), ("ub1", 9), ("al", 10), ("be", 11), ("s", 13), ("oy", 14)):
            L[key].extend(B3[r, c, :n].tolist())
        L["active"].extend((B3[r, 12, :n] != 0.0).tolist())
        L["t"].extend([(k0 + i) * self.dt for i in range(n)])
        for key, c in (("uh0", lk.L_uh0), ("uh1", lk.L_uh1), ("bd", lk.L_bd), ("p0", lk.L_p0),
                       ("p1", lk.L_p1), ("a", lk.L_a), ("th", lk.L_th), ("ph0", lk.L_ph0), ("ph1", lk.L_ph1)):
            L[key].extend(KL[:n, c].tolist())

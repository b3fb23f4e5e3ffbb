r"""Discrete-time barrier conditions that are balls in the input, and their exact min-norm solve.

For the single integrator held over one sample, :math:`x_{k+1} = x_k + \Delta t\,u`, and a
circular region whose centre and radius move with rates held over the step,
:math:`x_{h,k+1} = x_{h,k} + \Delta t\,\dot x_h`, every condition
:math:`\|x_{a,k+1} - x_{h,k+1}\| \le \rho` on the *next sample* is a ball in :math:`u`:

.. math::

    \|u - c\| \le R,\qquad c = \dot x_h - \frac{x_a - x_h}{\Delta t},\qquad R = \frac{\rho}{\Delta t}.

:class:`BallShield` solves, once per control step, the min-norm correction of the nominal input
:math:`u_c` under such a ball and, optionally, the vehicle's speed disk :math:`\|u\| \le v`:

.. math::

    \min_{u_b}\ \|u_b\|^2\quad\text{s.t.}\quad \|u_c + u_b - c\| \le R,\quad \|u_c + u_b\| \le v,

i.e. the Euclidean projection of :math:`u_c` onto the intersection of two balls.

Exact reduction (``backend="closed_form"``)
    The projection onto one ball is :math:`c + R\,(p - c)/\max(R, \|p - c\|)`. Onto two: if the
    projection onto either ball lies in the other, it is the answer (at most one constraint is
    active); otherwise both are active (KKT) and the answer is the point of the intersection of
    the two spheres nearest :math:`u_c` -- an :math:`(n-2)`-sphere in the plane normal to
    :math:`c_2 - c_1` at distance :math:`a = (D^2 + R_1^2 - R_2^2)/(2D)` from :math:`c_1`, of
    radius :math:`\sqrt{R_1^2 - a^2}` (two points in 2-D), reached by projecting :math:`u_c` onto
    that plane and then radially onto the sphere. Rounding only: agrees with the SOCP to its
    tolerance (``tests/test_sampled.py``).
Second-order cone (``backend="clarabel_socp"``)
    The same problem as an SOCP, :math:`z = u`, :math:`\min z^\top z - 2u_c^\top z` with the cones
    :math:`(R, z - c) \in \mathcal{Q}^{n+1}` and :math:`(v, z) \in \mathcal{Q}^{n+1}`, solved by
    Clarabel (already a dependency). The solver is built once and only :math:`q, b` are updated
    per step. The independent check of the reduction; about 100 times slower. On a large ball
    barely reaching the speed disk (:math:`R \gg v`: a vehicle far from the centre at 2 ms gives
    :math:`R \sim 10^2`-:math:`10^3` m/s) the cone is ill-conditioned: Clarabel ends some random
    steps ``AlmostSolved`` short of its 1e-10 settings, and, rarely (a nearly tangent lens), with
    an answer off by far more than 1e-5. So its answer is refined and certified, never taken on
    Clarabel's word: Newton's method on the KKT equations of the balls it found active
    (:func:`_polish`; nothing of the exact reduction is used), accepted when the certificate
    :func:`check_projection` (feasibility and the KKT conditions, relative to
    :math:`\max(1, \|u_c\|, \|u\|)`) holds at 1e-10; else the unrefined answer, checked at the
    stated tolerance 1e-5. ``OPTIMAL`` means the certificate accepted it, whatever Clarabel said;
    an answer it refuses is ``OPTIMAL_INACCURATE``, with the failed condition in the message. On
    4,000 random ``discrete_circle`` steps every answer is certified and within 1e-9 of the exact
    reduction (``tests/test_discrete_crosscheck.py``).

Feasibility and its relaxation
    The two balls meet iff :math:`\|c\| - v \le R`. The smallest radius that meets the speed disk
    is :math:`R_{best} = \max(0, \|c\| - v)` (full speed towards :math:`c`: the input that brings
    the vehicle closest to the next centre). The shield solves with
    :math:`R_{eff} = \max(R, R_{best})`: when the requested ball is out of reach it returns the
    best reachable input, with status ``RELAXED`` and the shortfall
    :math:`\Delta t (R_{best} - R)` (m) as the slack ``"decay"``. Nothing is left unsolved and
    nothing is hidden: the status says which steps were relaxed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._deprecate import _WHY_ROWS, renamed
from ._validate import as_float
from .errors import InvalidInputError, SolverError, UnknownNameError
from .qp import Status

__all__ = [
    "BALL_BACKENDS", "BallShield", "BallSolution", "check_period", "check_projection", "project_ball",
    "project_two_balls",
]

BALL_BACKENDS: tuple[str, ...] = ("closed_form", "clarabel_socp")
"""The ways :class:`BallShield` solves its projection."""

_perf = time.perf_counter
_POLISHED = 1e-10
"""The certificate's tolerance for a polished SOCP answer (else the stated 1e-5 applies)."""
_sqrt = math.sqrt


def project_ball(p: Sequence[float], c: Sequence[float], r: float) -> list[float]:
    r"""Euclidean projection of ``p`` onto the ball :math:`\|u - c\| \le r` (``r >= 0``).

    Parameters
    ----------
    p, c : sequence of float, shape (m,)
        The point and the ball's centre.
    r : float
        The radius.

    Returns
    -------
    list of float
        :math:`c + r (p - c)/\|p - c\|` outside the ball, ``p`` inside it.
    """
    d2 = 0.0
    for a, b in zip(p, c):
        d2 += (a - b) * (a - b)
    if d2 <= r * r:
        return [float(a) for a in p]
    s = r / _sqrt(d2)
    return [b + s * (a - b) for a, b in zip(p, c)]


def _dist(p: Sequence[float], c: Sequence[float]) -> float:
    d2 = 0.0
    for a, b in zip(p, c):
        d2 += (a - b) * (a - b)
    return _sqrt(d2)


def project_two_balls(
    p: Sequence[float], c1: Sequence[float], r1: float, c2: Sequence[float], r2: float
) -> list[float] | None:
    r"""Euclidean projection of ``p`` onto the intersection of two balls (exact; ``None`` if empty).

    Parameters
    ----------
    p : sequence of float, shape (m,)
        The point.
    c1, c2 : sequence of float, shape (m,)
        The balls' centres.
    r1, r2 : float
        Their radii (``>= 0``; ``r2`` may be ``inf``: one ball).

    Returns
    -------
    list of float or None
        The nearest point of :math:`\{\|u - c_1\| \le r_1\} \cap \{\|u - c_2\| \le r_2\}`;
        ``None`` when the balls do not meet (beyond a relative 1e-12 of their size).
    """
    q1 = project_ball(p, c1, r1)
    if r2 == math.inf or _dist(q1, c2) <= r2:
        return q1
    q2 = project_ball(p, c2, r2)
    if _dist(q2, c1) <= r1:
        return q2
    D = _dist(c1, c2)
    tol = 1e-12 * (r1 + r2 + D)
    if D > r1 + r2 + tol or D < abs(r1 - r2) - tol or D == 0.0:
        # disjoint; or one inside the other (then a single projection above would have been feasible
        # up to rounding: return the smaller ball's projection, the only candidate)
        if D <= r1 + r2 + tol:
            return q1 if r1 <= r2 else q2
        return None
    nhat = [(b - a) / D for a, b in zip(c1, c2)]
    a = (D * D + r1 * r1 - r2 * r2) / (2.0 * D)
    a = min(max(a, -r1), r1)
    rho = _sqrt(max(r1 * r1 - a * a, 0.0))
    m = [x + a * nk for x, nk in zip(c1, nhat)]
    t = 0.0
    for pk, mk, nk in zip(p, m, nhat):
        t += (pk - mk) * nk
    w = [pk - mk - t * nk for pk, mk, nk in zip(p, m, nhat)]
    nw = _sqrt(sum(v * v for v in w))
    if nw == 0.0:  # p on the axis: every point of the circle is nearest; take one
        k = min(range(len(nhat)), key=lambda i: abs(nhat[i]))
        e = [0.0] * len(nhat)
        e[k] = 1.0
        d = sum(x * y for x, y in zip(e, nhat))
        w = [x - d * y for x, y in zip(e, nhat)]
        nw = _sqrt(sum(v * v for v in w))
    return [mk + rho * wk / nw for mk, wk in zip(m, w)]


def check_projection(
    p: Sequence[float] | np.ndarray,
    u: Sequence[float] | np.ndarray,
    balls: Sequence[tuple[Sequence[float], float]],
    tol: float,
) -> str:
    r"""The certificate of a projection onto an intersection of balls: ``""`` if accepted, else why not.

    ``u`` is accepted as the Euclidean projection of ``p`` onto
    :math:`\bigcap_i \{\|u - c_i\| \le R_i\}` when, with the scale
    :math:`S = \max(1, \|p\|, \|u\|)` (the inputs' own, m/s),

    * it is feasible: :math:`\|u - c_i\| - R_i \le \text{tol}\,S` for every ball;
    * it is stationary: for some subset :math:`A` of the balls holding with equality to
      :math:`\text{tol}\,S` and multipliers :math:`\mu_i \ge -\text{tol}\,S` (least squares),
      :math:`\|(p - u) - \sum_{i \in A} \mu_i n_i\| \le \text{tol}\,S` with the outward unit
      normals :math:`n_i = (u - c_i)/\|u - c_i\|` (the KKT conditions of
      :math:`\min \tfrac12\|u - p\|^2`; complementarity holds by the choice of :math:`A`).

    For this strongly convex problem the residuals bound the distance to the exact projection
    by about :math:`\text{tol}\,S`: the metric in which the ball shield states its tolerance.

    Parameters
    ----------
    p : array_like, shape (m,)
        The point projected (the nominal input).
    u : array_like, shape (m,)
        The answer to check.
    balls : sequence of (centre, radius)
        The balls (``radius`` may be ``inf``: no constraint).
    tol : float
        The relative tolerance.

    Returns
    -------
    str
        ``""`` when the certificate accepts ``u``; otherwise the condition that failed.
    """
    pa = np.asarray(p, dtype=float)
    ua = np.asarray(u, dtype=float)
    S = max(1.0, float(np.linalg.norm(pa)), float(np.linalg.norm(ua)))
    eps = tol * S
    near: list[np.ndarray] = []
    point = False
    for k, (c, R) in enumerate(balls):
        if R == math.inf:
            continue
        e = ua - np.asarray(c, dtype=float)
        d = float(np.linalg.norm(e))
        if d - R > eps:
            return f"infeasible: ball {k} violated by {d - R:.3g} (> {eps:.3g})"
        if R <= eps:
            point = True  # a ball of radius ~0: its centre is the only feasible point
        elif d >= R - eps:
            near.append(e / d)
    if point:
        return ""
    g = pa - ua
    best = float(np.linalg.norm(g))
    if best <= eps:
        return ""
    subsets = [[i] for i in range(len(near))] + ([list(range(len(near)))] if len(near) > 1 else [])
    for sub in subsets:
        N = np.array([near[i] for i in sub]).T
        mu, *_ = np.linalg.lstsq(N, g, rcond=None)
        if float(mu.min()) < -eps:
            continue
        best = min(best, float(np.linalg.norm(g - N @ mu)))
        if best <= eps:
            return ""
    return f"not stationary: KKT residual {best:.3g} (> {eps:.3g})"


def _newton_kkt(
    p: np.ndarray, u: np.ndarray, act: list[tuple[np.ndarray, float]], S: float
) -> np.ndarray | None:
    """Newton on the KKT equations with the balls ``act`` active, from ``u``."""
    m, k = len(u), len(act)
    G = np.array([u - ca for ca, _ in act]).T
    mu, *_ = np.linalg.lstsq(G, p - u, rcond=None)
    x = u.copy()
    for _ in range(8):
        G = np.array([x - ca for ca, _ in act]).T
        F = np.concatenate([(x - p) + G @ mu, [0.5 * (float(G[:, i] @ G[:, i]) - R * R)
                                                 for i, (_, R) in enumerate(act)]])
        J = np.zeros((m + k, m + k))
        J[:m, :m] = (1.0 + float(mu.sum())) * np.eye(m)
        J[:m, m:] = G
        J[m:, :m] = G.T
        try:
            step = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return None
        x = x + step[:m]
        mu = mu + step[m:]
        if float(np.abs(step[:m]).max()) <= 1e-15 * S:
            break
    return x if np.isfinite(x).all() else None


def _polish(
    p: np.ndarray, u: np.ndarray, balls: Sequence[tuple[Sequence[float], float]], tol: float
) -> np.ndarray | None:
    r"""Newton's method on the KKT equations of the active balls, from an interior-point answer.

    Each set of balls within ``tol * S`` of their sphere at ``u`` (``S`` as
    :func:`check_projection`'s) is tried as the active set: for it
    :math:`(u - p) + \sum_i \mu_i (u - c_i) = 0`, :math:`\tfrac12(\|u - c_i\|^2 - R_i^2) = 0`
    is solved by Newton from ``u`` and the least-squares multipliers (at most 8 steps, to
    rounding), then the empty set (``p`` itself), and the first result :func:`check_projection`
    accepts at :data:`_POLISHED` near ``u`` is returned. ``None`` when none is: the caller keeps
    (and certifies) the interior-point answer. Nothing of the exact reduction is used: the
    interior point finds the active set, the equations refine it, the certificate decides.
    """
    S = max(1.0, float(np.linalg.norm(p)), float(np.linalg.norm(u)))
    near = []
    for c, R in balls:
        if R == math.inf or not R > 0.0:
            continue
        ca = np.asarray(c, dtype=float)
        if abs(float(np.linalg.norm(u - ca)) - R) <= tol * S:
            near.append((ca, float(R)))
    subsets = ([near] if 1 < len(near) <= len(u) else []) + [[b] for b in near] + [[]]
    for act in subsets:
        x = _newton_kkt(p, u, act, S) if act else p.copy()  # nothing active: p itself, if feasible
        if x is not None and float(np.abs(x - u).max()) <= 1e3 * tol * S and not check_projection(
            p, x, balls, _POLISHED
        ):
            return x
    return None


class BallSolution:
    r"""The outcome of one :meth:`BallShield.step` (the fields a control loop reads of a Solution).

    Parameters
    ----------
    u_b : ndarray, shape (m,)
        The correction (m/s).
    status : Status
        ``OPTIMAL`` or ``RELAXED`` (the ball was out of reach: the best reachable input).
    active_rows : tuple of str
        The active constraints (``"ball"``, ``"speed"``), as ``Solution.active_rows``. Was
        ``active`` (a deprecated alias for one release; see ``docs/names.md``).
    backend : str
        Which solve.
    slack : dict of str to float
        ``{"decay": m}`` when relaxed: how far (m) the next sample misses the requested radius.
    total_time : float
        Time of the step (s).
    message : str
        Why a step was relaxed.
    """

    __slots__ = ("active_rows", "backend", "backend_status", "message", "policy", "slack", "solve_time",
                 "status", "total_time", "u_b")

    def __init__(
        self,
        u_b: np.ndarray,
        status: Status,
        active_rows: tuple[str, ...],
        backend: str,
        slack: dict[str, float],
        total_time: float,
        message: str = "",
    ) -> None:
        self.u_b = u_b
        self.status = status
        self.active_rows = active_rows
        self.backend = backend
        self.slack = slack
        self.total_time = total_time
        self.solve_time = total_time
        self.message = message
        self.policy = ""
        self.backend_status = Status.OPTIMAL

    @property
    def u(self) -> np.ndarray:
        """Not available without ``u_c``: use ``u_c + u_b``."""
        raise AttributeError("BallSolution has no u: add u_c")

    @property
    def active(self) -> tuple[str, ...]:
        """Deprecated alias of :attr:`active_rows`."""
        renamed("BallSolution", "active", "active_rows", _WHY_ROWS)
        return self.active_rows

    @active.setter
    def active(self, value: tuple[str, ...]) -> None:
        renamed("BallSolution", "active", "active_rows", _WHY_ROWS)
        self.active_rows = value

    def __repr__(self) -> str:
        return (f"BallSolution(u_b={self.u_b.tolist()!r}, status={self.status.name}, "
                f"active_rows={self.active_rows!r})")


class BallShield:
    r"""Min-norm correction under a ball condition in the input and a speed disk, built once.

    Parameters
    ----------
    ball : callable
        ``ball(x, u_c, params, rates) -> (c, R)``: the condition's centre (list of m floats, m/s)
        and radius (m/s; may be negative: a condition out of reach) for one step.
    m : int
        Input dimension.
    n : int
        State dimension (checked on every step).
    speed_limit : float
        :math:`v` (m/s) of :math:`\|u_c + u_b\| \le v`; ``inf`` for none.
    backend : {"closed_form", "clarabel_socp"}
        The exact reduction or the SOCP (module docstring).
    name : str
        For messages.
    """

    def __init__(
        self,
        ball: Callable[[Any, Any, Any, Any], tuple[list[float], float]],
        *,
        m: int,
        n: int,
        speed_limit: float = math.inf,
        backend: str = "closed_form",
        name: str = "ball",
    ) -> None:
        if backend not in BALL_BACKENDS:
            raise UnknownNameError("backend", backend, "one of " + ", ".join(repr(b) for b in BALL_BACKENDS))
        v = float(speed_limit)
        if not v > 0.0:
            raise InvalidInputError("speed_limit", speed_limit, "a speed > 0 (inf: none)")
        self._ball = ball
        self.m = int(m)
        self.n = int(n)
        self.v = v
        self.name = name
        self.backend_name = backend
        self.row_names = ("ball",) if v == math.inf else ("ball", "speed")
        self.tolerance = 1e-12 if backend == "closed_form" else 1e-5  # Clarabel, as hcbf_qp.solvers.clarabel_
        self._socp: Any = None
        if backend == "clarabel_socp":
            self._socp = self._build_socp()

    # -- the SOCP ---------------------------------------------------------------

    def _build_socp(self) -> Any:
        import clarabel
        import scipy.sparse as sp

        m = self.m
        P = sp.csc_matrix(2.0 * np.eye(m))
        blocks = [np.zeros((1, m)), -np.eye(m)]
        cones = [clarabel.SecondOrderConeT(m + 1)]
        if self.v < math.inf:
            blocks += [np.zeros((1, m)), -np.eye(m)]
            cones.append(clarabel.SecondOrderConeT(m + 1))
        A = sp.csc_matrix(np.vstack(blocks))
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False  # keep the structure fixed so that q and b can be updated
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-10  # may end AlmostSolved: then certified
        self._b = np.zeros(A.shape[0])
        if self.v < math.inf:
            self._b[m + 1] = self.v
        self._b[0] = 1.0
        solver = clarabel.DefaultSolver(P, np.zeros(m), A, self._b.copy(), cones, s)
        return solver

    def _solve_socp(self, uc: list[float], c: list[float], R: float) -> tuple[list[float], Status]:
        from .solvers.clarabel_ import STATUS_MAP

        m = self.m
        b = self._b
        b[0] = R
        for i in range(m):
            b[1 + i] = -c[i]
        q = np.array([-2.0 * v for v in uc])
        self._socp.update(q=q, b=b)
        res = self._socp.solve()
        st = STATUS_MAP.get(str(res.status), Status.SOLVER_ERROR)
        if st not in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE):  # Solved / AlmostSolved: certified by step
            raise SolverError(
                f"{self.name}: clarabel_socp returned {res.status} for the ball projection", status=st,
                backend="clarabel_socp",
            )
        return [float(v) for v in res.x], st

    # -- per step -----------------------------------------------------------------

    def step(
        self, x: Any, u_c: Any, params: Any = None, rates: Any = None, *, u_h: Any = None
    ) -> BallSolution:
        """One control step: the min-norm correction (see the module docstring).

        Parameters
        ----------
        x : sequence of float, shape (n,)
            The state.
        u_c : sequence of float, shape (m,)
            The nominal input (m/s).
        params, rates : mapping of str to array_like
            The condition's parameters and their rates (given to ``ball``).
        u_h : sequence of float, optional
            Unused (the relaxation never needs the human's input); accepted for the shield's
            interface.

        Returns
        -------
        BallSolution
        """
        t0 = _perf()
        xl = [float(v) for v in x]
        uc = [float(v) for v in u_c]
        if len(xl) != self.n or len(uc) != self.m:
            raise InvalidInputError(
                "x, u_c", (x, u_c), f"a state of length {self.n} and an input of length {self.m}"
            )
        for v in (*xl, *uc):
            if not math.isfinite(v):
                raise InvalidInputError("x, u_c", (x, u_c), "finite values")
        c, R = self._ball(xl, uc, params, rates)
        v = self.v
        nc = _sqrt(sum(ck * ck for ck in c))
        R_best = max(0.0, nc - v) if v < math.inf else 0.0
        status = Status.OPTIMAL
        slack: dict[str, float] = {}
        msg = ""
        if not R >= R_best:
            slack = {"decay": R_best - (R if math.isfinite(R) else 0.0)}
            status = Status.RELAXED
            msg = "the requested ball is out of reach within the speed limit: the best reachable input"
            R = R_best
        if status is Status.RELAXED and v < math.inf and nc > 0.0:
            # the two balls touch in one point (full speed towards c): exact, no projection needed
            u = [ck * (v / nc) for ck in c] if nc > v else list(c)
        elif self._socp is not None:
            u, st = self._solve_socp(uc, c, R)
            # Clarabel's own verdict is not the answer's: on a large, nearly flat ball (R >> v) it
            # ends AlmostSolved with answers within 1e-5; the certificate decides, at the stated tolerance
            balls = [(c, R)] if v == math.inf else [(c, R), ([0.0] * self.m, v)]
            fine = _polish(np.array(uc), np.array(u), balls, self.tolerance)
            if fine is not None:
                u = fine.tolist()  # the KKT refinement, certified at _POLISHED
            why = check_projection(uc, u, balls, self.tolerance)
            if why:
                msg = f"clarabel_socp ({st.name}): the answer is not certified: {why}"
                if status is Status.OPTIMAL:
                    status = Status.OPTIMAL_INACCURATE
        else:
            got = project_two_balls(uc, c, R, [0.0] * self.m, v)
            u = got if got is not None else ([ck * (v / nc) for ck in c] if nc > 0.0 else [0.0] * self.m)
        if v < math.inf:  # the speed disk is the vehicle's: clamp the last rounding (~1e-12 relative)
            nu = _sqrt(sum(a * a for a in u))
            if nu > v:
                u = [a * (v / nu) for a in u]
        ub = [a - b for a, b in zip(u, uc)]
        for val in ub:
            if not math.isfinite(val):
                raise SolverError(
                    f"{self.name}: a non-finite correction", status=Status.NUMERICAL_ERROR,
                    backend=self.backend_name,
                )
        act: list[str] = []
        if any(val != 0.0 for val in ub):
            if _dist(u, c) >= R * (1.0 - 1e-12) - 1e-15:
                act.append("ball")
            if v < math.inf and sum(a * a for a in u) >= v * v * (1.0 - 1e-12):
                act.append("speed")
        t = _perf() - t0
        return BallSolution(np.array(ub), status, tuple(act), self.backend_name, slack, t, msg)

    def __repr__(self) -> str:
        return f"BallShield({self.name!r}, speed_limit={self.v!r}, backend={self.backend_name!r})"


def check_period(name: str, dt: Any) -> float:
    """A validated sample period (s), ``> 0``.

    Parameters
    ----------
    name : str
        The option's name.
    dt : float
        The period.
    """
    return as_float(name, dt, positive=True)

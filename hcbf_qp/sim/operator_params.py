r"""Parameters of the simulated operator: defaults, ranges, sources, and cohort sampling.

Every number is OPERATOR_MODEL.md's literature value or estimate unless the table below
says otherwise; the paper itself gives none of them. A simulated operator draws each
ranged parameter from a triangular distribution on its range with the nominal value as
its mode (so the nominal stays the most likely value even where it is not the range's
midpoint), the reaction time from a normal distribution clipped to its range, and the
cross-talk direction (angle and sign) uniformly. Parameters without a range are fixed.

====================  ===========  ==============  ==========================================
parameter             nominal      range           source / reason
====================  ===========  ==============  ==========================================
J_a (kg m^2)          0.008        [0.007, 0.015]  hand-arm inertia at a 0.12 m grip height
K_rel (N m/rad)       2            [1, 4]          relaxed arm stiffness at the grip
K_tight (N m/rad)     8            [4, 20]         co-contracted arm stiffness
zeta                  0.4          [0.3, 0.6]      arm damping ratio
T_a_rise, T_a_fall    0.08, 0.5    fixed           co-contraction rises in ~0.08 s, falls ~0.5 s
tau_v (s)             0.2          [0.12, 0.3]     visual perception delay
T_N (s)               0.1          [0.08, 0.2]     neuromuscular lag
T_p (s)               0.8          [0.5, 1.2]      preview (aim) time, crossover/pure pursuit
remnant_deg (deg)     0.5          [0.2, 1.5]      stick remnant sd, first order at 1 Hz
aim_wander_sd (m)     0.3          [0.2, 0.4]      **added**: slow lateral aim error, 0.2 Hz
T_theta (s)           0.12         [0.08, 0.2]     gripper closing time constant
F_hold (N)            5            [3, 8]          force holding the handle
F_gmax (N)            20           fixed           grip force of full activation
r_g (m)               0.05         fixed           gripper lever arm
r_off (m)             0.02         [0.005, 0.02]   squeeze offset; **mode at the range top**
k1                    0.2          [0.05, 0.2]     cross-talk per N; **mode at the range top**
k2 (s)                0.02         fixed           cross-talk per N/s of grip change
crosstalk_angle_deg   0            [-20, 20]       d_hat "mostly fore/aft" (uniform)
crosstalk_sign        +1           {-1, +1}        "sign per operator" (fair coin)
sigma_0 (N m)         0.005        fixed           motor noise at rest, band 4-12 Hz
k_sdn                 3            [1, 5]          signal-dependent noise gain
open_A, open_C        0.8, 0.7     fixed           gripper opening in A (and B), in C
a_task_A/B/C          0.1/0.9/0.4  fixed           grip activation by task (B: the stop)
speed_frac_A          0.8          [0.7, 0.9]      **added** (calibrated, see below)
speed_frac_C          0.8          [0.6, 0.8]      "0.6-0.8 of the automation's"; mode at top
speed_frac_region     1.0          fixed           **added**: pace under the proposed method
reaction_time (s)     0.8          [0.4, 1.5]      normal, sd 0.2, clipped
hold_after_clear (s)  0.5          fixed           hold after the obstacle has cleared
release_time (s)      0.5          fixed           release over about 0.5 s
centre_tolerance      0.7          [0.5, 0.9]      **added** (fraction of the radius)
region_keeping_gain   2            [1, 3]          **added** (1/s)
====================  ===========  ==============  ==========================================

Not from OPERATOR_MODEL.md, or moved within its ranges (calibrations to the paper's Table 1,
all reported in ``docs/simulation.md``):

* ``aim_wander_sd``, ``aim_wander_cutoff``: a slowly wandering lateral offset of the
  operator's aim point (first-order noise, corner 0.2 Hz), the low-frequency weave of human
  path following (car drivers' standard deviation of lateral position is about 0.2 m,
  Verster & Roth 2011, doi:10.2147/IJGM.S19639). Without it the pursuit operator tracks to
  about 0.02 m, better than the automation, and simple HSC could not be worse than the
  proposed method anywhere; 0.3 m gives simple HSC the paper's 0.13-0.15 m.
* ``speed_frac_A``: the operator's own intended speed in Area A (and B) as a fraction of the
  automation's (OPERATOR_MODEL.md gives one only for C). 0.8 makes simple HSC about 19 %
  slower than the automation in A (the paper: 15 %).
* ``speed_frac_C``: the mode sits at the top of OPERATOR_MODEL.md's 0.6-0.8; even so simple
  HSC takes about 32 s in C against the paper's 26.9 s.
* ``r_off``, ``k1``: with OPERATOR_MODEL.md's nominal cross-talk (0.01 m, 0.1) the squeeze
  moves the stopped vehicle by about 3 cm; the modes are put at the top of their ranges.
* ``speed_frac_region``: under the proposed method the stick moves the region's centre,
  not the vehicle, and the vehicle goes at the automation's pace inside it; the operator
  paces the region to the vehicle they see (fraction 1 of the automation's speed) rather
  than at their own slower pace.
* ``centre_tolerance`` and ``region_keeping_gain``: under the proposed method the operator
  watches the vehicle (the paper: "the operator could not accurately perceive the center
  position within that region"): they steer as under simple HSC and move the region
  towards the vehicle only when the vehicle is more than ``centre_tolerance`` of the radius
  from the centre, with gain ``region_keeping_gain``. ``x_h`` therefore stays near the
  vehicle, as the paper's Fig. 5 shows, but anywhere inside the tolerance; when the operator
  squeezes, the vehicle goes where ``x_h`` is, which is the Area B result.
* Under simple HSC the gripper sets nothing, so the operator does not squeeze it to stop
  (same grip, ``a_task_B``; no alpha): the squeeze's cross-talk acts only under the
  proposed method, as the paper argues.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from .._validate import as_float
from ..errors import OutOfRangeError

__all__ = ["OPERATOR_RANGES", "OperatorParams", "operator_streams", "sample_operator", "sample_operators"]


@dataclass(frozen=True)
class OperatorParams:
    """One simulated operator (units and sources in the module docstring).

    Attributes
    ----------
    J_a, K_rel, K_tight, zeta, T_a_rise, T_a_fall
        Arm: inertia (kg m^2), relaxed and tight stiffness (N m/rad), damping ratio,
        co-contraction time constants (s).
    tau_v, T_N, T_p, remnant_deg, remnant_cutoff
        Perception delay (s), neuromuscular lag (s), preview time (s), remnant sd (deg)
        and corner frequency (Hz).
    aim_wander_sd, aim_wander_cutoff
        Slow lateral offset of the aim point: sd (m) and corner frequency (Hz).
    T_theta, F_hold, F_gmax, r_g
        Gripper time constant (s), holding force (N), full-activation grip force (N),
        gripper lever arm (m).
    r_off, k1, k2, crosstalk_angle_deg, crosstalk_sign
        Cross-talk of the squeeze onto the stick:
        ``tau_ct = r_off (k1 F_g + k2 F_g') d_hat``.
    sigma_0, k_sdn, noise_band
        Motor noise ``sigma_0 (1 + k_sdn a)``, band-passed in ``noise_band`` (Hz).
    open_A, open_C, a_task_A, a_task_B, a_task_C
        Gripper opening (fraction of full) and grip activation by area.
    speed_frac_A, speed_frac_C, speed_frac_region
        Intended speed as a fraction of the automation's: Areas A (and B) and C when the
        operator drives (simple HSC), and everywhere under the proposed method.
    reaction_time, hold_after_clear, release_time, squeeze
        Area B: reaction to the obstacle (s), hold after it has cleared (s), release
        ramp (s), and the gripper command of a full squeeze (fraction of full opening;
        ``-0.2`` squeezes past the closed stop, so the gripper reaches it).
    centre_tolerance, region_keeping_gain
        Region keeping under the proposed method (fraction of the radius, 1/s).
    """

    J_a: float = 0.008
    K_rel: float = 2.0
    K_tight: float = 8.0
    zeta: float = 0.4
    T_a_rise: float = 0.08
    T_a_fall: float = 0.5
    tau_v: float = 0.2
    T_N: float = 0.1
    T_p: float = 0.8
    remnant_deg: float = 0.5
    remnant_cutoff: float = 1.0
    aim_wander_sd: float = 0.3
    aim_wander_cutoff: float = 0.2
    T_theta: float = 0.12
    F_hold: float = 5.0
    F_gmax: float = 20.0
    r_g: float = 0.05
    r_off: float = 0.02
    k1: float = 0.2
    k2: float = 0.02
    crosstalk_angle_deg: float = 0.0
    crosstalk_sign: float = 1.0
    sigma_0: float = 0.005
    k_sdn: float = 3.0
    noise_band: tuple[float, float] = (4.0, 12.0)
    open_A: float = 0.8
    open_C: float = 0.7
    a_task_A: float = 0.1
    a_task_B: float = 0.9
    a_task_C: float = 0.4
    speed_frac_A: float = 0.8
    speed_frac_C: float = 0.8
    speed_frac_region: float = 1.0
    reaction_time: float = 0.8
    hold_after_clear: float = 0.5
    release_time: float = 0.5
    squeeze: float = -0.2
    centre_tolerance: float = 0.7
    region_keeping_gain: float = 2.0

    def __post_init__(self) -> None:
        signed = {"crosstalk_angle_deg", "squeeze", "crosstalk_sign"}
        zero_ok = {
            "k1",
            "k2",
            "r_off",
            "sigma_0",
            "k_sdn",
            "a_task_A",
            "a_task_B",
            "a_task_C",
            "hold_after_clear",
            "region_keeping_gain",
            "centre_tolerance",
            "remnant_deg",
            "aim_wander_sd",
        }
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "noise_band":
                lo, hi = (
                    as_float("noise_band[0]", v[0], positive=True),
                    as_float("noise_band[1]", v[1], positive=True),
                )
                if not lo < hi:
                    raise OutOfRangeError("noise_band", v, "(lo, hi) with 0 < lo < hi (Hz)")
            elif f.name in signed:
                as_float(f.name, v)
            elif f.name in zero_ok:
                as_float(f.name, v, nonnegative=True)
            else:
                as_float(f.name, v, positive=True)
        if self.crosstalk_sign not in (-1.0, 1.0):
            raise OutOfRangeError("crosstalk_sign", self.crosstalk_sign, "-1 or +1")
        for name in ("open_A", "open_C", "a_task_A", "a_task_B", "a_task_C", "centre_tolerance"):
            if getattr(self, name) > 1.0:
                raise OutOfRangeError(name, getattr(self, name), "a fraction in [0, 1]")
        if self.squeeze > 0.0:
            raise OutOfRangeError("squeeze", self.squeeze, "a gripper command <= 0 (closed or past it)")

    @property
    def crosstalk_direction(self) -> tuple[float, float]:
        """Unit vector ``d_hat`` (left/right, fore/aft) of the squeeze cross-talk torque."""
        a = math.radians(self.crosstalk_angle_deg)
        return (self.crosstalk_sign * math.sin(a), self.crosstalk_sign * math.cos(a))

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-ready dict."""
        d = asdict(self)
        d["noise_band"] = list(self.noise_band)
        return d


OPERATOR_RANGES: dict[str, tuple[float, float]] = {
    "J_a": (0.007, 0.015),
    "K_rel": (1.0, 4.0),
    "K_tight": (4.0, 20.0),
    "zeta": (0.3, 0.6),
    "tau_v": (0.12, 0.3),
    "T_N": (0.08, 0.2),
    "T_p": (0.5, 1.2),
    "remnant_deg": (0.2, 1.5),
    "aim_wander_sd": (0.2, 0.4),
    "T_theta": (0.08, 0.2),
    "F_hold": (3.0, 8.0),
    "r_off": (0.005, 0.02),
    "k1": (0.05, 0.2),
    "k_sdn": (1.0, 5.0),
    "speed_frac_A": (0.7, 0.9),
    "speed_frac_C": (0.6, 0.8),
    "centre_tolerance": (0.5, 0.9),
    "region_keeping_gain": (1.0, 3.0),
}
"""Ranges drawn per operator (triangular, mode at the nominal value)."""

_REACTION = (0.8, 0.2, 0.4, 1.5)  # mean, sd, low, high (s)
_CROSSTALK_ANGLE = 20.0  # deg, half-width of the uniform draw


def sample_operator(rng: np.random.Generator, base: OperatorParams | None = None) -> OperatorParams:
    """Draw one operator from the ranges around ``base`` (default: the nominal values).

    The draws are made in a fixed order (the keys of :data:`OPERATOR_RANGES`, then the
    reaction time, the cross-talk angle and sign), so a generator state gives one operator.
    A nominal value outside its range (possible with a custom ``base``) is clipped into it
    for the mode of the triangular draw.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator to draw from (advanced by the draws).
    base : OperatorParams, optional
        The nominal operator: the modes of the ranged parameters, and every parameter that
        is not drawn. Default ``OperatorParams()``.

    Returns
    -------
    OperatorParams
    """
    b = base if base is not None else OperatorParams()
    new: dict[str, Any] = {}
    for name, (lo, hi) in OPERATOR_RANGES.items():
        mode = min(max(getattr(b, name), lo), hi)
        new[name] = float(rng.triangular(lo, mode, hi))
    m, sd, lo, hi = _REACTION
    new["reaction_time"] = float(np.clip(rng.normal(m, sd), lo, hi))
    new["crosstalk_angle_deg"] = float(rng.uniform(-_CROSSTALK_ANGLE, _CROSSTALK_ANGLE))
    new["crosstalk_sign"] = 1.0 if rng.random() < 0.5 else -1.0
    return replace(b, **new)


def sample_operators(n: int, seed: int) -> list[OperatorParams]:
    """A seeded cohort of ``n`` operators.

    Operator ``i`` is drawn from the parameter stream of :func:`operator_streams`, so it
    is the same operator in every cohort size: the first 4 of a 32-operator cohort are
    the 4-operator cohort.

    Parameters
    ----------
    n : int
        Cohort size, ``>= 1``.
    seed : int
        Cohort seed, ``>= 0``.

    Returns
    -------
    list of OperatorParams

    Raises
    ------
    OutOfRangeError
        ``n < 1``, ``seed < 0``, or either not an integer.
    """
    return [sample_operator(np.random.default_rng(par)) for par, _ in operator_streams(n, seed)]


def operator_streams(n: int, seed: int) -> list[tuple[np.random.SeedSequence, np.random.SeedSequence]]:
    """Per-operator ``(parameter, noise)`` seed sequences of a cohort.

    ``numpy.random.SeedSequence(seed)`` spawns one child per operator, and each child two
    grandchildren: the first draws the operator's parameters, the second seeds the noise of
    each of that operator's runs (the same noise for every controller: a paired comparison).

    Parameters
    ----------
    n : int
        Cohort size, ``>= 1``.
    seed : int
        Cohort seed, ``>= 0``.

    Returns
    -------
    list of (numpy.random.SeedSequence, numpy.random.SeedSequence)
        Per operator, the parameter stream and the noise stream.

    Raises
    ------
    OutOfRangeError
        ``n < 1``, ``seed < 0``, or either not an integer.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise OutOfRangeError("n", n, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OutOfRangeError("seed", seed, "an integer >= 0")
    out = []
    for child in np.random.SeedSequence(int(seed)).spawn(int(n)):
        par, noise = child.spawn(2)
        out.append((par, noise))
    return out

"""The shields of ``bench_shield.py --kinds``: one per row-source kind, with the one-row problem
whose closed-form step is its baseline (the same barrier, no limits, no slack)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from hcbf_qp import dynamics
from hcbf_qp.barrier import GrowthBarrier, SymbolicBarrier, ZeroingBarrier
from hcbf_qp.crosscheck import random_cases
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.region import circle

SI2 = dynamics.single_integrator(2)
DI2 = dynamics.double_integrator(2)


def disc() -> SymbolicBarrier:
    return SymbolicBarrier(lambda x, x_h, alpha: alpha**2 - ca.sumsqr(x_h - x), SI2,
                           {"x_h": 2, "alpha": 1}, name="zeroing")


def spread() -> SymbolicBarrier:
    return SymbolicBarrier(lambda x, x_h, alpha: ca.sumsqr(x_h - x) / (1.0 + alpha**2), SI2,
                           {"x_h": 2, "alpha": 1}, name="growth")


def keep_out() -> SymbolicBarrier:
    return SymbolicBarrier(lambda x, c, r: ca.sumsqr(x[:2] - c) - r**2, DI2, {"c": 2, "r": 1},
                           constant=("c", "r"), name="obs")


def circle_args(n: int = 1000, seed: int = 0) -> list[tuple[Any, ...]]:
    return [
        (list(c.x_a), list(c.u_c), {"x_h": list(c.x_h), "alpha": c.alpha},
         {"x_h": list(c.xh_dot), "alpha": c.alpha_dot})
        for c in random_cases(n, seed=seed)
    ]


def hocbf_args(n: int = 1000, seed: int = 0) -> list[tuple[Any, ...]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = [float(v) for v in rng.normal(size=4)]
        u = [float(v) for v in rng.normal(size=2) * 2.0]
        out.append((x, u, {"c": [0.0, 0.0], "r": 0.5}, {}))
    return out


def kinds() -> list[tuple[str, dict[str, Any], list[Any], list[tuple[Any, ...]]]]:
    """``(label, shield keyword arguments, row sources, the step arguments)``; the first row
    source alone is the one-row problem of the closed-form baseline."""
    ca_args = circle_args()
    law = circle().law(K=1.0, C=1.0, alpha_max=2.0)
    z = ZeroingBarrier(disc(), 1.0)
    g = GrowthBarrier(spread(), 1.0, 1.0)
    obst = ZeroingBarrier(SymbolicBarrier(
        lambda x, x_h, alpha: ca.sumsqr(x - x_h - ca.vertcat(0.3 * alpha, 0.0)) - (0.1 * alpha)**2,
        SI2, {"x_h": 2, "alpha": 1}, name="core"), 5.0)
    hb = HighOrderBarrier(keep_out(), [1.0, 2.0])
    box = {"input_limits": ([-3.0, -3.0], [3.0, 3.0])}
    return [
        ("RegionLaw (paper's row)", {}, [law], ca_args),
        ("ZeroingBarrier", {}, [z], ca_args),
        ("GrowthBarrier", {}, [g], ca_args),
        ("HighOrderBarrier (order 2)", {}, [hb], hocbf_args()),
        ("ZeroingBarrier + input limits", box, [z], ca_args),
        ("ZeroingBarrier, soft (l2)", {"soft": {"zeroing": 100.0}}, [z], ca_args),
        ("Zeroing + Zeroing (2 rows) + limits", {**box, "shared": ("x_h", "alpha")}, [z, obst], ca_args),
        ("RegionLaw + Zeroing (2 rows)", {"shared": ("x_h", "alpha")}, [law, z], ca_args),
    ]

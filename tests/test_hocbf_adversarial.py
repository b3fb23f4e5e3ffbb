"""Closed-loop invariance of the high-order row under adversarial nominal inputs (hypothesis)."""

from __future__ import annotations

import casadi as ca
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hcbf_qp import dynamics
from hcbf_qp.barrier import SymbolicBarrier
from hcbf_qp.examples._loop import rk4_hold
from hcbf_qp.hocbf import HighOrderBarrier
from hcbf_qp.shield import Shield

DI = dynamics.double_integrator(2)
R, MARGIN, U = 0.5, 0.01, 2.0
H = SymbolicBarrier(
    lambda x, c: ca.sumsqr(x[:2] - c) - R**2 - MARGIN, DI, {"c": 2}, constant=["c"], name="obs"
)
HB = HighOrderBarrier(H, [2.0, 2.0])
SHIELD = Shield(HB, input_limits=(-U, U))


@settings(max_examples=25, deadline=None)
@given(
    angle=st.floats(0, 2 * np.pi),
    dist=st.floats(0.7, 2.0),
    pulls=st.lists(st.tuples(st.floats(-U, U), st.floats(-U, U)), min_size=6, max_size=6),
    attraction=st.floats(0.0, 4.0),
)
def test_obstacle_is_never_entered(angle, dist, pulls, attraction):
    """Nominal inputs that push toward and around the obstacle, piecewise constant, within the limits."""
    x = np.array([dist * np.cos(angle), dist * np.sin(angle), 0.0, 0.0])
    c = {"c": [0.0, 0.0]}
    worst = np.inf

    def mon(t, xx):
        nonlocal worst
        worst = min(worst, float(xx[:2] @ xx[:2]) - R**2)

    for k in range(300):  # 3 s at 100 Hz
        uc = np.clip(np.array(pulls[k // 50]) - attraction * x[:2], -U, U)
        sol = SHIELD.step(x.tolist(), uc.tolist(), c, {})
        assert sol.status.name == "OPTIMAL"
        x = rk4_hold(DI, x, np.array(sol.u_a), 0.01, 2, mon)
    assert worst >= 0.0  # outside the obstacle at every RK4 substep (the margin covers the hold)

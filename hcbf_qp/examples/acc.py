r"""Adaptive cruise control: the CLF-CBF-QP of Ames et al. (2014), CBF-CLF-Helper's demo.

Ames, Grizzle & Tabuada, "Control barrier function based quadratic programs with application
to adaptive cruise control", CDC 2014, Table 1; the demo
``demos/run_cbf_clf_simulation_acc.m`` of CBF-CLF-Helper (github.com/HybridRobotics/CBF-CLF-Helper):
:math:`m = 1650` kg, :math:`f_0 = 0.1` N, :math:`f_1 = 5` N s/m, :math:`f_2 = 0.25` N s²/m²,
:math:`v_0 = 13.89` m/s (the lead car), :math:`v_d = 24` m/s, :math:`T_h = 1.8` s, inputs
:math:`|u| \le 0.3\,m g`; CLF :math:`V = (v - v_d)^2` with rate 5, CBF
:math:`h = z - T_h v - \tfrac12 (v_0 - v)^2 / (c_d g)` with rate 5, objective
:math:`\tfrac12 u^\top H u + \tfrac12 p\,\delta^2` with :math:`H = 2/m^2`, :math:`p = 2\cdot10^{-2}`;
:math:`x_0 = [0, 20, 100]`, :math:`dt = 0.02` s, 20 s.

In the shield: :math:`u_c = 0` (the QP is on :math:`u` itself), :math:`W = H/2`,
:math:`\rho = p/2` (the same minimiser), the CLF row softened, the CBF row hard.
"""

from __future__ import annotations

from ..barrier import SymbolicBarrier, ZeroingBarrier
from ..clf import LyapunovRow
from ..shield import Shield
from ..vehicles import ACC_PARAMETERS, AccParameters, acc_car
from ._loop import Trace, closed_loop

__all__ = ["build", "main", "run"]

CLF_RATE = 5.0
CBF_RATE = 5.0
SLACK_P = 2e-2  # CBF-CLF-Helper's params.weight.slack (the p of 1/2 p delta^2)


def build(params: AccParameters = ACC_PARAMETERS, *, backend: str = "auto") -> tuple:
    """The car, the CLF and CBF barriers and the CLF-CBF-QP shield.

    Parameters
    ----------
    params : AccParameters
        The car and the road (default: the demo's).
    backend : str
        The shield's QP backend.

    Returns
    -------
    (ControlAffine, SymbolicBarrier, SymbolicBarrier, Shield)
        The car, :math:`V`, :math:`h` and the shield.
    """
    car = acc_car(params)
    P = params
    V = SymbolicBarrier(lambda x: (x[1] - P.vd) ** 2, car, name="clf")
    h = SymbolicBarrier(
        lambda x: x[2] - P.T_h * x[1] - 0.5 * (P.v0 - x[1]) ** 2 / (P.cd * P.g), car, name="cbf"
    )
    H = 2.0 / P.m**2
    shield = Shield(
        [LyapunovRow(V, CLF_RATE), ZeroingBarrier(h, CBF_RATE)],
        soft={"clf": SLACK_P / 2.0},  # the CLF row carries the slack; the CBF row is hard
        weight=H / 2.0,
        input_limits=P.input_limits(),
        backend=backend,
        name="acc",
    )
    return car, V, h, shield


def run(
    params: AccParameters = ACC_PARAMETERS,
    *,
    x0: tuple[float, float, float] = (0.0, 20.0, 100.0),
    dt: float = 0.02,
    duration: float = 20.0,
    substeps: int = 4,
    backend: str = "auto",
) -> Trace:
    """The demo's closed loop (RK4 with the input held over each period; the demo uses ode45).

    Parameters
    ----------
    params : AccParameters
        Car and road.
    x0 : (float, float, float)
        Initial :math:`[p, v, z]` (m, m/s, m).
    dt : float
        Control period, s.
    duration : float
        Simulated time, s.
    substeps : int
        RK4 steps per period.
    backend : str
        The shield's QP backend.

    Returns
    -------
    Trace
        ``h`` has ``"cbf"`` and ``"clf"`` (the values of :math:`h` and :math:`V`).
    """
    car, V, h, shield = build(params, backend=backend)
    return closed_loop(
        car, shield, x0, lambda t, x: [0.0], lambda t, x: {"cbf": h.value(x), "clf": V.value(x)},
        dt=dt, duration=duration, substeps=substeps,
    )


def main() -> None:
    """Run the demo and print a summary."""
    tr = run()
    print(f"ACC CLF-CBF-QP, {len(tr.steps)} steps of {tr.t[1]:.3f} s")
    print(f"  min h = {tr.h['cbf'].min():.4f} (>= 0: the gap rule holds)")
    print(f"  final v = {tr.x[-1, 1]:.3f} m/s (lead {ACC_PARAMETERS.v0} m/s), gap z = {tr.x[-1, 2]:.3f} m")
    print(
        f"  u in [{tr.u.min():.1f}, {tr.u.max():.1f}] N (limits +/- {ACC_PARAMETERS.input_limits()[1]:.1f} N)"
    )


if __name__ == "__main__":
    main()

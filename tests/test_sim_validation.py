"""Input validation of the simulator's public constructors: typed errors that name the argument."""

from __future__ import annotations

import pytest

from hcbf_qp.errors import InvalidInputError, NonFiniteInputError, OutOfRangeError, UnknownNameError
from hcbf_qp.sim.controllers import Proposed, make_controller
from hcbf_qp.sim.fac import LineOfSight
from hcbf_qp.sim.joystick import JoystickParams
from hcbf_qp.sim.loop import simulate
from hcbf_qp.sim.operator import ScriptedOperator
from hcbf_qp.sim.operator_params import OperatorParams, operator_streams, sample_operators
from hcbf_qp.sim.scenario import default_scenario


@pytest.mark.parametrize(
    ("build", "error", "message"),
    [
        (lambda: OperatorParams(T_N=-0.1), OutOfRangeError, r"T_N=-0.1: expected a value > 0"),
        (lambda: OperatorParams(tau_v=float("nan")), NonFiniteInputError, r"tau_v=nan"),
        (lambda: OperatorParams(open_A=1.5), OutOfRangeError, r"open_A=1.5: expected a fraction in \[0, 1\]"),
        (
            lambda: OperatorParams(crosstalk_sign=0.5),
            OutOfRangeError,
            r"crosstalk_sign=0.5: expected -1 or \+1",
        ),
        (lambda: OperatorParams(noise_band=(12.0, 4.0)), OutOfRangeError, r"noise_band"),
        (lambda: JoystickParams(phi_max_fa_deg=95.0), OutOfRangeError, r"phi_max_fa_deg=95.0"),
        (lambda: JoystickParams(K_L=0.0), OutOfRangeError, r"K_L=0.0: expected a value > 0"),
        (lambda: default_scenario(speed_A=3.0), OutOfRangeError, r"speed_A=3.0: expected a speed <= 2 m/s"),
        (lambda: default_scenario(origin=(0.0,)), InvalidInputError, r"start="),
        (lambda: LineOfSight(default_scenario(), lookahead_time=0.0), OutOfRangeError, r"lookahead_time=0.0"),
        (lambda: Proposed(eps=0.0), OutOfRangeError, r"eps=0.0"),
        (lambda: Proposed(rate_limit="printed"), UnknownNameError, r"rate_limit='printed'.*'derived'"),
        (lambda: Proposed(saturation="clip"), UnknownNameError, r"saturation='clip'.*'priority', 'scale'"),
        (lambda: make_controller("simple_hsc", K=1.0), InvalidInputError, r"no region-law parameters"),
        (lambda: sample_operators(0, 0), OutOfRangeError, r"n=0: expected an integer >= 1"),
        (lambda: operator_streams(2, -1), OutOfRangeError, r"seed=-1"),
        (lambda: simulate(ScriptedOperator(), Proposed(), dt=0.0015), InvalidInputError, r"whole multiple"),
        (lambda: simulate(ScriptedOperator(), Proposed(), t_max=-1.0), OutOfRangeError, r"t_max=-1.0"),
    ],
)
def test_bad_input_raises_a_typed_error_naming_the_argument(build, error, message):
    with pytest.raises(error, match=message):
        build()
    assert issubclass(error, ValueError)

"""The policies alone (hcbf_qp.shield.policies): what each reports when the relaxed QP itself fails,
is infeasible, or succeeds -- the branches the mutation run (tools/mutate.py) found untested."""

from __future__ import annotations

import pytest

from hcbf_qp import dynamics, solvers
from hcbf_qp.barrier import SymbolicBarrier, ZeroingBarrier
from hcbf_qp.errors import InfeasibleError, SolverError
from hcbf_qp.qp import Status
from hcbf_qp.shield import InputLimits, Shield

SI = dynamics.single_integrator(2)
DEG = ZeroingBarrier(SymbolicBarrier(lambda x: x[0] ** 2 - 1.0, SI, name="deg"))  # 0 . u <= -1 at 0
OK = ZeroingBarrier(SymbolicBarrier(lambda x: 4.0 - x[0] ** 2 - x[1] ** 2, SI, name="ok"))  # holds at 0
LIM = InputLimits.symmetric(2.0, 2)
BACKEND = next(b for b in solvers.available_backends() if b != "closed_form")
ARGS = ([0.0, 0.0], [0.0, 0.0])


def test_relaxed_message_names_only_the_relaxed_rows_with_their_slack():
    sol = Shield([DEG, OK], input_limits=LIM, infeasible="relax", backend=BACKEND).step(*ARGS)
    assert sol.status is Status.RELAXED and sol.backend_status is Status.INFEASIBLE
    assert sol.slack["ok"] == pytest.approx(0.0, abs=1e-9)
    assert sol.slack["deg"] == pytest.approx(1.0, rel=1e-6)
    assert "relaxed: deg by 1" in sol.message and "ok by" not in sol.message
    assert sol.message.startswith("infeasible (")


@pytest.mark.parametrize("status", [Status.MAX_ITER, Status.NUMERICAL_ERROR])
def test_relaxed_qp_failure_meets_on_failure(status):
    sh = Shield(DEG, input_limits=LIM, infeasible="relax", backend=BACKEND)
    sh._relax_kernel.solve_raw = lambda: (status, None, "it gave up", 0.25)
    with pytest.raises(SolverError) as err:
        sh.step(*ARGS)
    assert err.value.status is status and "relaxed QP: it gave up" in str(err.value)
    sh = Shield(DEG, input_limits=LIM, infeasible="relax", on_failure="human", backend=BACKEND)
    sh._relax_kernel.solve_raw = lambda: (status, None, "it gave up", 0.25)
    sol = sh.step(*ARGS, u_h=[0.5, -3.0])
    assert sol.status is Status.FALLBACK and sol.backend_status is status
    assert sol.u_a.tolist() == [0.5, -2.0]  # clipped to the limits
    assert sol.solve_time == 0.25 and "relaxed QP: it gave up" in sol.message and sol.policy == "human"
    assert sol.slack == {} and sol.slack_penalty == 0.0 and sol.active_rows == ()
    assert sol.backend == "policy:human"


def test_relaxed_qp_infeasible_raises_with_its_status_and_the_conflict():
    sh = Shield(DEG, input_limits=LIM, infeasible="relax", backend=BACKEND)
    sh._relax_kernel.solve_raw = lambda: (Status.INFEASIBLE, None, "no", 0.0)
    with pytest.raises(InfeasibleError) as err:
        sh.step(*ARGS)
    assert err.value.status is Status.INFEASIBLE and "deg" in err.value.rows
    assert "hard rows conflict" in str(err.value)


def test_every_row_hard_raises_naming_the_conflict():
    sh = Shield(DEG, input_limits=LIM, infeasible="relax", hard=["deg"], backend=BACKEND)
    with pytest.raises(InfeasibleError, match="every row is hard") as err:
        sh.step(*ARGS)
    assert err.value.rows == ("deg",) and err.value.status is Status.INFEASIBLE


def test_inaccurate_policies_on_a_rejected_answer():
    def liar(sh):
        sh._fused = None
        sh._kernel.solve_raw = lambda: (Status.OPTIMAL, [0.7, 0.0], "lies", 0.5)
        return sh

    with pytest.raises(SolverError) as err:
        liar(Shield(OK, backend=BACKEND, on_inaccurate="raise")).step(*ARGS)
    assert err.value.status is Status.OPTIMAL_INACCURATE and "stationarity" in str(err.value)
    sol = liar(Shield(OK, backend=BACKEND, on_inaccurate="human")).step(*ARGS, u_h=[0.1, 0.2])
    assert sol.status is Status.FALLBACK and sol.backend_status is Status.OPTIMAL_INACCURATE
    assert sol.u_a.tolist() == [0.1, 0.2] and sol.solve_time == 0.5 and "inaccurate answer" in sol.message
    (row,) = sol.rows  # the step's own row, kept by the fallback
    assert row.name == "ok" and row.a == (0.0, 0.0) and row.b == pytest.approx(4.0)
    sol = liar(Shield(OK, backend=BACKEND)).step(*ARGS)
    assert sol.status is Status.OPTIMAL_INACCURATE and sol.u_b.tolist() == [0.7, 0.0]


@pytest.mark.parametrize("order", [(OK, DEG), (DEG, OK)])
def test_relaxed_active_set_names_rows_and_input_bounds_only(order):
    sol = Shield(list(order), input_limits=LIM, infeasible="relax", backend=BACKEND).step(*ARGS)
    assert sol.status is Status.RELAXED
    allowed = {"deg", "ok", "u_min[0]", "u_min[1]", "u_max[0]", "u_max[1]"}
    assert set(sol.active_rows) <= allowed  # a slack at zero is not an input bound
    assert "deg" in sol.active_rows  # relaxed: holds with equality, by its slack
    # no limits: the slack's own bound is still certified (sigma >= 0), u_b free
    sol = Shield(list(order), infeasible="relax", backend=BACKEND).step(*ARGS)
    assert sol.status is Status.RELAXED and set(sol.active_rows) <= {"deg", "ok"}
    assert sol.slack["deg"] == pytest.approx(1.0, rel=1e-6)

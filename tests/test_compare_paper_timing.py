"""The ``paper`` row of ``compare`` times the circle's fast step, not the deprecated ``CircleClosedForm``.

``Proposed(..., time_steps=True)`` records one wall time per fast step; the law it steps is the
same bit for bit (the timer only wraps the call), and the compare row built on it has the
metrics of the old seam and raises no DeprecationWarning.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from hcbf_qp.compare import compare
from hcbf_qp.errors import InvalidInputError
from hcbf_qp.sim.controllers import Proposed


def _drive(ctrl: Proposed, n: int, seed: int = 0) -> list[tuple[float, ...]]:
    rng = np.random.default_rng(seed)
    ctrl.reset(0.8, 0.002)
    out = []
    for _ in range(n):
        x_h = rng.normal(size=2) * 0.5
        x_a = (x_h + rng.normal(size=2) * 0.6).tolist()
        u_h = rng.normal(size=2).tolist()
        u_c = rng.normal(size=2).tolist()
        out.append(ctrl.step(x_a, x_h.tolist(), u_h, u_c, float(rng.uniform(0.0, 1.0))))
    return out


def test_time_steps_records_one_time_per_fast_step_and_changes_nothing_else():
    plain = Proposed("circle", "closed_form")
    timed = Proposed("circle", "closed_form", time_steps=True)
    assert plain.shield is None and timed.shield is None  # both on the fast step
    a, b = _drive(plain, 300), _drive(timed, 300)
    assert a == b  # bit for bit: the timer wraps the call, it does not touch the law
    assert any(r[4] for r in b) and not all(r[4] for r in b)  # active and inactive steps both seen
    assert plain.times == []
    assert len(timed.times) == 300
    assert all(math.isfinite(t) and 0.0 < t < 1.0 for t in timed.times)
    timed.reset(0.5, 0.002)  # a new run starts its times over
    assert timed.times == []


def test_time_steps_is_a_bool_and_not_for_a_legacy_law():
    with pytest.raises(InvalidInputError, match="time_steps"):
        Proposed("circle", time_steps=1)  # type: ignore[arg-type]
    from hcbf_qp.sim.region_law import CircleClosedForm

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        law = CircleClosedForm()
        with pytest.raises(InvalidInputError, match="time_steps"):
            Proposed(law, time_steps=True)


def test_the_paper_row_is_timed_per_step_with_the_old_seams_metrics_and_no_deprecation():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        res = compare(["circle"], operators=1, seed=1, progress=False)
    paper_row = res.results[0]
    assert paper_row.name == "paper"
    rec = paper_row.runs[0]
    assert rec.error is None and rec.steps > 10_000
    assert rec.times.shape == (rec.steps,) and np.all(rec.times > 0.0)

    # the old seam, run here independently: the deprecated CircleClosedForm through Proposed
    from hcbf_qp.sim.loop import simulate
    from hcbf_qp.sim.metrics import compute_metrics
    from hcbf_qp.sim.operator import SimulatedOperator
    from hcbf_qp.sim.operator_params import operator_streams, sample_operators
    from hcbf_qp.sim.region_law import CircleClosedForm

    op, seed = sample_operators(1, 1)[0], operator_streams(1, 1)[0][1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = Proposed(CircleClosedForm())
    log = simulate(SimulatedOperator(op), old, seed=seed)
    m = compute_metrics(log, old.law).areas["all"]
    assert rec.steps == len(log)
    assert (rec.rmse, rec.effort, rec.exits, rec.deepest) == (
        float(m.rmse), float(m.effort), int(m.exits or 0), float(m.max_excursion or 0.0)
    )

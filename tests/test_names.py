"""One name per quantity across LawResult, RegionLawResult and Solution (issue 15 item 4).

The new names are the values of before under another name; the old ones warn
DeprecationWarning naming the new one and still return the same value (for one release); the
table of docs/names.md lists every alias that exists, and its example runs.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from hcbf_qp import paper
from hcbf_qp.batch import BatchShield
from hcbf_qp.discrete import BallShield
from hcbf_qp.region import circle
from hcbf_qp.shield import InputLimits, Shield

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "names.md").read_text(encoding="utf-8")
KW = dict(x_a=[0.0, 0.0], x_h=[1.0, 0.0], alpha=2.0, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=[-1.0, 0.0])
GAINS = dict(K=1.0, C=1.0, alpha_max=4.0)
LAW = circle().law(**GAINS)
SHIELD = Shield(LAW, backend="closed_form")
BALL = BallShield(lambda x, u, p, r: ([10.0, 0.0], 9.5), m=2, n=2, speed_limit=2.0)


def _no_warning(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn()


def _results():
    """One of each result type at the worked example (the law intervenes)."""
    sol = SHIELD.step(
        [0.0, 0.0], [-1.0, 0.0], {"x_h": [1.0, 0.0], "alpha": 2.0}, {"x_h": [0.0, 0.0], "alpha": 0.0}
    )
    return {
        "LawResult": paper.proposed_law(**KW, **GAINS),
        "RegionLawResult": LAW.step(**KW),
        "HumanAssistResult": paper.human_assist_law(
            LfB=0.0, LgB=[1.0, 0.0], u_h=[2.0, 0.0], dB_dt=0.0, B=1.0, K=1.0, C=1.0
        ),
        "Solution": sol,
        "BallSolution": BALL.step([0.0, 0.0], [-1.0, 0.0]),
        "LawBatchResult": paper.proposed_law_batch(**{**KW, "x_a": [[0.0, 0.0], [0.5, 0.0]]}, **GAINS),
        "BatchSolution": BatchShield(SHIELD).step(
            [[0.0, 0.0], [0.5, 0.0]], [[-1.0, 0.0], [-1.0, 0.0]], {"x_h": [1.0, 0.0], "alpha": 2.0},
            {"x_h": [0.0, 0.0], "alpha": 0.0},
        ),
    }


def test_the_worked_example_under_the_new_names():
    r = _no_warning(lambda: paper.proposed_law(**KW, **GAINS))
    assert _no_warning(lambda: r.intervenes) is True
    np.testing.assert_allclose(r.u_b, [7 / 22, 0.0], rtol=1e-15)
    np.testing.assert_array_equal(_no_warning(lambda: r.u_c), [-1.0, 0.0])
    np.testing.assert_allclose(r.u_a, [-15 / 22, 0.0], rtol=1e-15)
    # the docs' example block runs and states these values
    block = re.search(r"```python\n(.*?)```", DOC, re.S).group(1)
    ns: dict = {}
    exec(block, ns)
    assert "r.intervenes, r.u_b, r.u_c, r.u_a       # True, (7/22, 0), (-1, 0), (-15/22, 0)" in block
    assert ns["r"].intervenes is True and np.allclose(ns["r"].u_a, [-15 / 22, 0.0])


def test_the_three_results_name_one_step_alike():
    """The law, the region law and the shield's one-row QP agree quantity by quantity."""
    rng = np.random.default_rng(15)
    seen = {True: 0, False: 0}
    for _ in range(300):
        xa = rng.normal(size=2) * 1.5
        xh = rng.normal(size=2)
        uc = rng.normal(size=2)
        alpha = float(rng.uniform(0.1, 3.0))
        kw = dict(
            x_a=xa.tolist(), x_h=xh.tolist(), alpha=alpha, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=uc.tolist()
        )
        lr = paper.proposed_law(**kw, **GAINS)
        rr = LAW.step(**kw)
        sol = SHIELD.step(
            xa.tolist(), uc.tolist(), {"x_h": xh.tolist(), "alpha": alpha}, {"x_h": [0.0, 0.0], "alpha": 0.0}
        )
        assert lr.intervenes == rr.intervenes == sol.intervenes
        seen[lr.intervenes] += 1
        for res in (lr, rr, sol):
            np.testing.assert_array_equal(res.u_c, uc)
            np.testing.assert_allclose(res.u_a, uc + res.u_b, rtol=0, atol=0)
        np.testing.assert_allclose(sol.u_b, lr.u_b, rtol=1e-12, atol=1e-15)
        assert sol.active_rows == ((LAW.name,) if lr.intervenes else ())
    assert min(seen.values()) > 30  # both branches exercised


def test_solution_owns_its_nominal_input_and_active_rows_need_not_mean_intervening():
    uc = [2.0, 0.0]
    sh = Shield(LAW, input_limits=InputLimits.make([-2.0, -2.0], [2.0, 2.0], 2))
    sol = sh.step([0.0, 0.0], uc, {"x_h": [0.1, 0.0], "alpha": 2.0}, {"x_h": [0.0, 0.0], "alpha": 0.0})
    uc[0] = 99.0
    np.testing.assert_array_equal(sol.u_c, [2.0, 0.0])
    # deep inside the region the law does not act; the nominal input sits at its upper limit
    assert not sol.intervenes and np.all(sol.u_b == 0.0)
    assert "u_max[0]" in sol.active_rows


@pytest.mark.parametrize(
    ("owner", "old", "new"),
    [
        ("LawResult", "active", "intervenes"),
        ("RegionLawResult", "active", "intervenes"),
        ("HumanAssistResult", "active", "intervenes"),
        ("Solution", "active", "active_rows"),
        ("Solution", "u", "u_a"),
        ("BallSolution", "active", "active_rows"),
        ("LawBatchResult", "active", "intervenes"),
        ("BatchSolution", "active", "active_rows"),
    ],
)
def test_an_old_name_warns_naming_the_new_one_and_returns_its_value(owner, old, new):
    res = _results()[owner]
    expected = _no_warning(lambda: getattr(res, new))
    with pytest.warns(
        DeprecationWarning, match=rf"^{owner}\.{old} is deprecated .* use {owner}\.{new}\b"
    ) as rec:
        got = getattr(res, old)
    assert rec[0].filename == __file__  # points at the caller's line, not the library's
    if isinstance(expected, np.ndarray):
        np.testing.assert_array_equal(got, expected)
    else:
        assert got == expected
    assert f"`{owner}.{old}`" in DOC  # listed in the table


@pytest.mark.parametrize("owner", ["Solution", "BallSolution", "BatchSolution"])
def test_assigning_the_old_active_warns_and_sets_active_rows(owner):
    res = _results()[owner]
    new = np.zeros((2, 1), dtype=bool) if owner == "BatchSolution" else ("region",)
    with pytest.warns(DeprecationWarning, match=rf"{owner}\.active is deprecated"):
        res.active = new
    assert res.active_rows is new


def test_every_alias_in_the_table_exists_and_warns():
    row = next(line for line in DOC.splitlines() if line.startswith("| the rows and bounds"))
    aliases = set()
    for line in DOC.splitlines():
        if line.startswith("| ") and "deprecated" not in line and line.count("|") == 9:
            aliases.update(re.findall(r"`(\w+)\.(\w+)`", line.split("|")[8]))
    assert ("Solution", "active") in aliases and "active_rows" in row
    assert aliases == {
        ("Solution", "u"),
        ("LawResult", "active"),
        ("RegionLawResult", "active"),
        ("HumanAssistResult", "active"),
        ("Solution", "active"),
        ("BallSolution", "active"),
        ("LawBatchResult", "active"),
        ("BatchSolution", "active"),
    }
    results = _results()
    for owner, old in sorted(aliases):
        with pytest.warns(DeprecationWarning, match=rf"{owner}\.{old} is deprecated"):
            getattr(results[owner], old)


def test_the_batched_results_use_the_same_words_per_state():
    """LawBatchResult.intervenes and BatchSolution.intervenes / active_rows, state by state."""
    rng = np.random.default_rng(12)
    N = 200
    X = rng.normal(size=(N, 2)) * 1.5
    UC = rng.normal(size=(N, 2))
    XH = rng.normal(size=(N, 2))
    AL = rng.uniform(0.1, 3.0, N)
    rates = {"x_h": np.zeros((N, 2)), "alpha": np.zeros(N)}
    lb = _no_warning(lambda: paper.proposed_law_batch(
        x_a=X, x_h=XH, alpha=AL, alpha_dot=0.0, xh_dot=[0.0, 0.0], u_c=UC, **GAINS))
    sol = _no_warning(lambda: BatchShield(SHIELD).step(X, UC, {"x_h": XH, "alpha": AL}, rates))
    assert sol.constraint_names == (LAW.name,)
    for n in range(N):
        kw = dict(x_a=X[n].tolist(), x_h=XH[n].tolist(), alpha=float(AL[n]), alpha_dot=0.0,
                  xh_dot=[0.0, 0.0], u_c=UC[n].tolist())
        s = SHIELD.step(X[n].tolist(), UC[n].tolist(), {"x_h": XH[n].tolist(), "alpha": float(AL[n])},
                        {"x_h": [0.0, 0.0], "alpha": 0.0})
        assert bool(lb.intervenes[n]) == paper.proposed_law(**kw, **GAINS).intervenes
        assert bool(sol.intervenes[n]) == s.intervenes
        assert bool(sol.active_rows[n, 0]) == (s.active_rows == (LAW.name,))
    assert 0 < lb.intervenes.sum() < N

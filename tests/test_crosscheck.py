"""The cross-check: every route against the closed form, the JSON contract, case files, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hcbf_qp import paper, solvers
from hcbf_qp.cli import main
from hcbf_qp.crosscheck import (
    CASE_KEYS,
    Case,
    crosscheck,
    default_routes,
    load_cases,
    random_cases,
)
from hcbf_qp.errors import CaseFileError, UnknownNameError


def test_random_cases_cover_inside_outside_boundary():
    cases = random_cases(300, seed=1)
    assert len(cases) == 300
    ls = np.array([paper.proposed_law(**c.kwargs()).l for c in cases])
    alphas = np.array([c.alpha for c in cases])
    rel = ls / np.maximum(alphas, 1e-100) ** 2
    assert (rel > 1e-3).sum() > 50 and (rel < -1e-3).sum() > 50
    assert (np.abs(rel) < 1e-3).sum() > 50  # near the boundary
    assert any(c.x_a == c.x_h for c in cases) and any(c.alpha == 0.0 for c in cases)
    assert random_cases(5, seed=2) == random_cases(5, seed=2)


def test_every_route_within_its_tolerance_on_the_default_cases():
    cases = random_cases(200, seed=0)
    routes = list(default_routes())  # every installed route but the known-inaccurate opt-in ones
    assert "shield:casadi_qpoases" not in routes
    report = crosscheck(cases)
    assert {r.name for r in report.routes} == set(routes)
    names = [r.name for r in report.routes]
    assert names[0] == "closed_form" and set(names) == set(routes)
    for r in report.routes:
        assert r.within_tolerance, (r.name, r.max_rel_error, r.tolerance, r.failures)
        assert len(r.u_b) == len(cases)
    sym = next(r for r in report.routes if r.name == "symbolic")
    assert sym.max_rel_error <= 1e-12
    batched = next(r for r in report.routes if r.name == "batched")
    assert batched.max_abs_error == 0.0  # bit for bit


@pytest.mark.skipif("casadi_qpoases" not in solvers.available_backends(), reason="qpOASES not installed")
def test_a_backend_outside_tolerance_is_reported_not_hidden(monkeypatch):
    # qpOASES (CasADi's hot-started interface) returns feasible but non-optimal points on some of
    # these cases; the shield's certificate refuses them and its general path solves the step
    # again (issue 12: the fused step no longer reports them OPTIMAL_INACCURATE itself)
    cases = random_cases(1000, seed=0)
    assert crosscheck(cases, ["shield:casadi_qpoases"]).routes[1].within_tolerance
    # a route whose answers are off, and flagged, is reported: an inaccurate verdict injected
    from hcbf_qp.qp import Status
    from hcbf_qp.shield import Shield

    real = Shield.step

    def off(self, *args, **kwargs):
        sol = real(self, *args, **kwargs)
        sol.u_b = sol.u_b + 1e-4
        sol.status = Status.OPTIMAL_INACCURATE
        return sol

    monkeypatch.setattr(Shield, "step", off)
    report = crosscheck(cases[:50], ["shield:casadi_daqp"])
    r = report.routes[1]
    assert not r.within_tolerance and not report.ok
    assert r.flagged >= 1 and "optimal_inaccurate" in r.status
    assert "OUTSIDE TOLERANCE" in report.table()


def test_report_json_contract(tmp_path):
    cases = random_cases(20, seed=3)
    out = tmp_path / "cc.json"
    rc = main(["crosscheck", "--cases", "20", "--seed", "3", "--routes", "symbolic", "shield:closed_form",
               "--json", str(out), "--no-progress"])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["cases"] == 20 and data["reference"] == "closed_form"
    by_name = {r["name"]: r for r in data["routes"]}
    assert set(by_name) == {"closed_form", "symbolic", "shield:closed_form"}
    for r in data["routes"]:
        assert {"name", "tolerance", "u_b", "status", "max_abs_error", "max_rel_error",
                "median_time_us", "p99_time_us", "failures"} <= set(r)
        assert len(r["u_b"]) == 20 and len(r["status"]) == 20
    # u_b in input order: the reference is the closed form of each case
    for c, u in zip(cases, by_name["closed_form"]["u_b"]):
        assert u == paper.proposed_law(**c.kwargs()).u_b.tolist()


def test_failed_cases_are_null_with_status(monkeypatch, tmp_path):
    from hcbf_qp import crosscheck as cc
    from hcbf_qp.errors import SolverError
    from hcbf_qp.qp import Status

    real = cc._runner

    def runner(name):
        if name != "shield:flaky":
            return real(name)

        def flaky(c):
            if c.alpha > 1.0:
                raise SolverError("injected", status=Status.MAX_ITER, backend="flaky")
            return paper.proposed_law(**c.kwargs()).u_b.tolist()

        return flaky, 1e-9

    monkeypatch.setattr(cc, "_runner", runner)
    cases = random_cases(30, seed=4)
    rep = crosscheck(cases, ["shield:flaky"])
    r = rep.routes[1]
    bad = [i for i, c in enumerate(cases) if c.alpha > 1.0]
    assert bad and r.failures == len(bad)
    assert all(r.u_b[i] is None and r.status[i] == "max_iter" for i in bad)
    assert not r.within_tolerance
    assert rep.to_json()["routes"][1]["u_b"][bad[0]] is None


def test_case_file_round_trip_and_errors(tmp_path):
    cases = random_cases(5, seed=5)
    good = tmp_path / "cases.json"
    good.write_text(json.dumps([{k: (list(v) if isinstance(v, tuple) else v) for k, v in c.__dict__.items()}
                                for c in cases]))
    assert load_cases(good) == cases
    rc = main(["crosscheck", "--file", str(good), "--routes", "symbolic", "--no-progress"])
    assert rc == 0

    def bad(content, match):
        p = tmp_path / "bad.json"
        p.write_text(content)
        with pytest.raises(CaseFileError, match=match):
            load_cases(p)

    bad("{not json", "valid JSON")
    bad("{}", "non-empty JSON list")
    bad("[]", "non-empty JSON list")
    entry = {k: (list(v) if isinstance(v, tuple) else v) for k, v in cases[0].__dict__.items()}
    bad(json.dumps([{**entry, "alpha": "big"}]), r"cases\[0\]\.alpha")
    bad(json.dumps([{**entry, "K": -1}]), r"cases\[0\]\.K")
    bad(json.dumps([entry, {k: v for k, v in entry.items() if k != "u_c"}]), r"cases\[1\].*missing u_c")
    bad(json.dumps([{**entry, "gain": 1}]), "unknown gain")
    bad(json.dumps([{**entry, "x_h": [0.0]}]), r"cases\[0\]\.x_h")
    bad(json.dumps([{**entry, "alpha": 5.0, "alpha_max": 1.0}]), "alpha_max")
    bad(json.dumps([{**entry, "x_a": [float("nan"), 0.0]}]).replace("NaN", "NaN"), r"cases\[0\]\.x_a")
    with pytest.raises(CaseFileError, match="readable"):
        load_cases(tmp_path / "missing.json")
    # the CLI reports it as a usage error (exit 2) naming the entry
    p = tmp_path / "bad.json"
    p.write_text("[1]")
    assert main(["crosscheck", "--file", str(p), "--no-progress"]) == 2


def test_unknown_route():
    with pytest.raises(UnknownNameError, match="route"):
        crosscheck(random_cases(2), ["quantum"])
    with pytest.raises(UnknownNameError, match="backend"):
        crosscheck(random_cases(2), ["shield:nosuch"])


def test_case_keys_match_the_law():
    import inspect

    params = [p for p in inspect.signature(paper.proposed_law).parameters if p in CASE_KEYS]
    assert set(params) == set(CASE_KEYS) == set(Case.__dataclass_fields__)


def test_random_cases_validates_its_arguments():
    from hcbf_qp.errors import InvalidInputError, OutOfRangeError

    with pytest.raises(InvalidInputError, match="seed"):
        random_cases(3, seed=-1)
    with pytest.raises(OutOfRangeError, match="alpha_max"):
        random_cases(3, alpha_max=-2.0)
    with pytest.raises(OutOfRangeError, match="K"):
        random_cases(3, K=0.0)


def test_times_align_with_the_cases_and_exclude_construction(monkeypatch):
    from hcbf_qp import crosscheck as cc
    from hcbf_qp.errors import SolverError

    real = cc._runner
    events: list[str] = []

    def runner(name):
        if name != "shield:flaky":
            return real(name)
        fn, _ = real("shield:closed_form")

        def flaky(c):
            events.append("case")
            if c.alpha > 1.0:
                raise SolverError("injected", backend="flaky")
            return fn(c)

        def prepare(*a, **k):
            events.append("prepare")
            return fn.prepare(*a, **k)

        flaky.prepare = prepare
        return flaky, 1e-12

    monkeypatch.setattr(cc, "_runner", runner)
    cases = random_cases(40, seed=6)
    r = crosscheck(cases, ["shield:flaky"]).routes[1]
    assert r.times.shape == (40,)
    assert all(np.isnan(t) == (u is None) for t, u in zip(r.times, r.u_b))
    # the shield was built (prepare) before the first timed case, not inside its timing
    assert events[0] == "prepare" and events.count("prepare") == 1 and events.count("case") == 40, events


def test_batch_shield_route_is_the_closed_form_shield_bit_for_bit(monkeypatch):
    """The batched shield over all cases of a gain set gives the single closed-form step's bits."""
    import dataclasses

    import hcbf_qp.batch

    cases = random_cases(240, seed=4)
    cases = [dataclasses.replace(c, K=2.5, C=0.5) if k % 3 == 0 else c for k, c in enumerate(cases)]  # 2 sets
    report = crosscheck(cases, ["batch_shield", "shield:closed_form"])
    by = {r.name: r for r in report.routes}
    bs, one = by["batch_shield"], by["shield:closed_form"]
    assert report.ok and bs.within_tolerance and bs.failures == 0 and bs.tolerance == 1e-12
    assert bs.u_b == one.u_b and bs.status == one.status
    assert np.isfinite(bs.times).all() and len(set(bs.times.tolist())) == 2  # one time per gain set
    # a wrong batched answer is reported, not hidden
    real = hcbf_qp.batch.BatchShield.step

    def off(self, *a, **kw):
        sol = real(self, *a, **kw)
        sol.u_b = sol.u_b + 1e-6
        return sol

    monkeypatch.setattr(hcbf_qp.batch.BatchShield, "step", off)
    bad = crosscheck(cases, ["batch_shield"])
    r = next(r for r in bad.routes if r.name == "batch_shield")
    assert not r.within_tolerance and not bad.ok and r.max_abs_error == pytest.approx(1e-6, rel=1e-6)


def test_finite_differences_pass_on_every_seed_next_to_the_centre_too(monkeypatch):
    """Was: `hcbf-qp crosscheck --seed N` failed its finite differences on 4 of 20 seeds (300 cases):
    cases a millimetre from the region's centre, where B ~ |x_a - x_h|^6 and a fixed step of 1e-6
    is too coarse. Then those cases got no differences (FD_CENTRE = 1e-2); now every case gets
    them, each difference controlling its own error (checks._difference), and none is unresolved."""
    import hcbf_qp.crosscheck as cc
    import hcbf_qp.formulation.checks as checks

    def failing_seeds():
        ds = {s: cc._circle_derivatives(random_cases(300, seed=s)) for s in range(20)}
        assert all(d.unresolved == 0 for v in ds.values() for d in v)
        return [s for s, v in ds.items() if not all(d.ok for d in v)]

    assert cc.FD_CENTRE == 0.0
    assert failing_seeds() == []

    def fixed_step(f, v0, step, scale, tol, tries=checks.DIFF_STEPS):  # the old difference
        return (f(v0 + step) - f(v0 - step)) / (2 * step)

    monkeypatch.setattr(checks, "_difference", fixed_step)
    assert failing_seeds() == [3, 4, 10, 17]

"""One cross-check for any formulation: `hcbf-qp crosscheck [FORMULATION]`, one JSON contract.

The circle keeps its closed form as the reference (and today's JSON fields); any other
formulation (a built-in name, a user's file, module:attribute) is checked against the exact QP
answer with every backend, and every report carries finite differences of every derivative. A
wrong backend answer, a wrong context-to-rate mapping and a bad case file are injected to prove
the checks can fail.
"""

from __future__ import annotations

import json
import textwrap
import types
import warnings

import numpy as np
import pytest

from hcbf_qp import cli
from hcbf_qp.crosscheck import crosscheck, load_contexts, random_cases
from hcbf_qp.errors import CaseFileError, InvalidInputError, UnknownNameError
from hcbf_qp.formulation import (
    FormulationCheck,
    check_backends,
    crosscheck_formulation,
    make_formulation,
    random_contexts,
    run_backends,
)

MY_SHAPE = '''
"""A user's shape: an ellipse twice as long along x."""
from hcbf_qp.formulations.ellipse import Ellipse


class Stretched(Ellipse):
    """Stretched along x."""

    name = "stretched"

    def shape(self, x_a, x_h, axes, phi):
        e = x_a - x_h
        return (e[0] / (2 * axes[0])) ** 2 + (e[1] / axes[1]) ** 2


FORMULATION = Stretched
'''

# params(ctx) reports the radius rate twice too large: the rows then predict a wrong B', which
# only the finite difference along the motion can see
WRONG_RATE = '''
from hcbf_qp.formulations.circle import Circle


class WrongRate(Circle):
    """The circle with a wrong alpha rate."""

    name = "wrong_rate"

    def params(self, ctx):
        p, r = super().params(ctx)
        r["alpha"] = 2.0 * ctx.alpha_dot + 0.5
        return p, r


FORMULATION = WrongRate
'''

CONTRACT = {"formulation", "cases", "reference", "relative_error", "routes", "left_out", "derivatives", "ok"}
ROUTE_KEYS = {"name", "tolerance", "within_tolerance", "max_abs_error", "max_rel_error", "median_time_us",
              "p99_time_us", "failures", "flagged", "u_b", "status"}


def test_cli_crosscheck_a_users_file(tmp_path, capsys):
    """Was "unrecognized arguments"; now the file's formulation against the exact QP answer."""
    shape = tmp_path / "my_shape.py"
    shape.write_text(textwrap.dedent(MY_SHAPE))
    out = tmp_path / "report.json"
    code = cli.main(["crosscheck", str(shape), "--cases", "9", "--routes", "shield:closed_form",
                     "shield:casadi_daqp", "--json", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "formulation 'stretched'" in text and "finite differences" in text
    doc = json.loads(out.read_text())
    assert CONTRACT <= set(doc) and doc["formulation"] == "stretched" and doc["reference"] == "exact_qp"
    assert doc["cases"] == 9 and doc["ok"] is True
    assert [r["name"] for r in doc["routes"]] == ["shield:closed_form", "shield:casadi_daqp"]
    for r in doc["routes"]:
        assert set(r) == ROUTE_KEYS and len(r["u_b"]) == 9 and r["within_tolerance"]
    qs = {d["quantity"] for d in doc["derivatives"]}
    assert {"stretched: dB/dx_a", "stretched: dB/dalpha", "stretched: B' along the motion"} <= qs
    assert all(d["ok"] and d["cases"] > 0 for d in doc["derivatives"])


def test_circle_keeps_its_fields_and_adds_the_derivatives(tmp_path):
    out = tmp_path / "c.json"
    assert cli.main(["crosscheck", "--cases", "12", "--routes", "symbolic", "--json", str(out),
                     "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert doc["reference"] == "closed_form" and doc["formulation"] == "circle" and doc["cases"] == 12
    assert CONTRACT <= set(doc) and "backends" not in doc
    assert [r["name"] for r in doc["routes"]] == ["closed_form", "symbolic"]
    assert {d["quantity"] for d in doc["derivatives"]} >= {"circle: dB/dx_a", "circle: B' along the motion"}
    # the same as naming the circle
    out2 = tmp_path / "c2.json"
    assert cli.main(["crosscheck", "circle", "--cases", "12", "--routes", "symbolic", "--json", str(out2),
                     "--no-progress"]) == 0
    doc2 = json.loads(out2.read_text())
    assert [r["u_b"] for r in doc2["routes"]] == [r["u_b"] for r in doc["routes"]]


def test_a_wrong_rate_mapping_fails_the_finite_differences(tmp_path, capsys):
    f = tmp_path / "wrong_rate.py"
    f.write_text(textwrap.dedent(WRONG_RATE))
    ctxs = random_contexts(make_formulation(str(f)), 12, 0)
    rep = crosscheck(ctxs, ["shield:closed_form"], formulation=str(f))
    motion = [d for d in rep.derivatives if d.quantity.endswith("B' along the motion")]
    assert motion and not motion[0].ok and not rep.ok
    assert all(r.within_tolerance for r in rep.routes)  # the rows agree with the QP: only the FD sees it
    assert cli.main(["crosscheck", str(f), "--cases", "12", "--routes", "shield:closed_form"]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_a_wrong_backend_answer_is_reported(monkeypatch):
    form = make_formulation("superellipse")
    real = form.shield

    def shield(backend="auto", **kw):
        sh = real(backend, **kw)
        if backend != "casadi_daqp":
            return sh

        class Off:
            tolerance = sh.tolerance

            def build(self, *a, **k):
                return sh.build(*a, **k)

            def step(self, *a, **k):
                sol = sh.step(*a, **k)
                return types.SimpleNamespace(u_b=sol.u_b + 1e-3, status=sol.status)

        return Off()

    monkeypatch.setattr(form, "shield", shield)
    routes = ["shield:closed_form", "shield:casadi_daqp"]
    rep = crosscheck(random_contexts(form, 9, 2), routes, formulation=form)
    good, bad = rep.routes
    assert good.within_tolerance and good.max_rel_error < 1e-12
    assert not bad.within_tolerance and bad.max_abs_error == pytest.approx(1e-3, rel=1e-6)
    assert not rep.ok and not rep.backends[1].ok


def test_report_backends_are_check_backends():
    form = make_formulation("obstacle")
    ctxs = random_contexts(form, 15, 3)
    names = ["closed_form", "casadi_daqp", "osqp_native"]
    supported = [b for b in names if b in form.backends()]
    rep = crosscheck(ctxs, [f"shield:{b}" for b in supported], formulation=form)
    ref = check_backends(form, ctxs, supported)
    assert [dict(vars(b)) for b in rep.backends] == [dict(vars(b)) for b in ref]
    for r, b in zip(rep.routes, ref):
        assert r.max_rel_error == b.max_rel_error and r.tolerance == 100.0 * b.tolerance
    runs = run_backends(form, ctxs, supported)
    for run in runs:  # the per-case errors agree with the summary
        rels = [e / max(1.0, float(np.abs(np.asarray(u)).max())) for e, u in zip(run.abs_errors, run.u_b)
                if e is not None and u is not None]
        # the summary divides by the exact answer's norm, this by the backend's: they differ by
        # the error itself (an unpolished OSQP answer's, 1e-6 relative), hence rel 1e-4
        assert max(rels, default=0.0) == pytest.approx(run.check.max_rel_error, rel=1e-4, abs=1e-15)


def test_contexts_from_a_file(tmp_path):
    form = make_formulation("zeroing")
    ctxs = random_contexts(form, 6, 5)
    f = tmp_path / "ctx.json"
    f.write_text(json.dumps([{k: v for k, v in c.to_dict().items() if v is not None} for _, c in ctxs]))
    loaded = load_contexts(f, form)
    assert [c.to_dict() for _, c in loaded] == [c.to_dict() for _, c in ctxs]
    a = crosscheck(ctxs, ["shield:closed_form"], formulation=form)
    b = crosscheck(loaded, ["shield:closed_form"], formulation=form)
    assert a.routes[0].u_b == b.routes[0].u_b
    out = tmp_path / "o.json"
    assert cli.main(["crosscheck", "zeroing", "--file", str(f), "--routes", "shield:closed_form",
                     "--json", str(out)]) == 0
    assert json.loads(out.read_text())["routes"][0]["u_b"] == a.routes[0].u_b


@pytest.mark.parametrize(
    "entry, match",
    [
        ({"x_a": [0.1, 0.0]}, r"cases\[0\].*missing x_h, xh_dot"),
        ({"x_a": [0.1], "x_h": [0, 0], "xh_dot": [0, 0], "alpha": 0.5, "alpha_dot": 0, "u_c": [0, 0]},
         r"cases\[0\]\.x_a"),
        ({"x_a": [0.1, 0], "x_h": [0, 0], "xh_dot": [0, 0], "alpha": 0.5, "alpha_dot": 0, "u_c": [0, 0],
          "colour": 1}, "unknown colour"),
        ({"x_a": [0.1, 0], "x_h": [0, 0], "xh_dot": [0, 0], "alpha": 5.0, "alpha_dot": 0, "u_c": [0, 0]},
         "alpha_max"),
        ({"x_a": [0.1, 0], "x_h": [0, 0], "xh_dot": [0, 0], "alpha": 0.5, "alpha_dot": "fast", "u_c": [0, 0]},
         r"cases\[0\]\.alpha_dot"),
    ],
)
def test_bad_context_files_name_the_entry_and_key(tmp_path, entry, match):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps([entry]))
    with pytest.raises(CaseFileError, match=match):
        load_contexts(f, "zeroing")


def test_a_needed_group_missing_from_the_file(tmp_path, capsys):
    f = tmp_path / "noobst.json"
    f.write_text(json.dumps([{"x_a": [0.1, 0], "x_h": [0, 0], "xh_dot": [0, 0], "alpha": 0.5,
                              "alpha_dot": 0, "u_c": [0, 0]}]))
    assert cli.main(["crosscheck", "obstacle", "--file", str(f)]) == 2
    assert "missing obstacle, obstacle_velocity" in capsys.readouterr().err


def test_bad_routes_and_cases_are_typed_errors():
    form = make_formulation("zeroing")
    with pytest.raises(UnknownNameError, match="a route of formulation 'zeroing'"):
        crosscheck(random_contexts(form, 2), ["symbolic"], formulation=form)
    with pytest.raises(InvalidInputError, match="a Context"):
        crosscheck(random_cases(2), formulation=form)
    with pytest.raises(InvalidInputError, match="a Case"):
        crosscheck(random_contexts(form, 2))


def test_crosscheck_formulation_is_a_deprecated_alias():
    with pytest.warns(DeprecationWarning, match="hcbf_qp.crosscheck.crosscheck"):
        old = crosscheck_formulation("zeroing", cases=6, seed=1, backends=["closed_form", "casadi_daqp"])
    assert isinstance(old, FormulationCheck) and old.ok
    form = make_formulation("zeroing")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the new one does not warn
        new = crosscheck(random_contexts(form, 6, 1), ["shield:closed_form", "shield:casadi_daqp"],
                         formulation=form)
    assert [dict(vars(b)) for b in new.backends] == [dict(vars(b)) for b in old.backends]
    assert [dict(vars(d)) for d in new.derivatives] == [dict(vars(d)) for d in old.derivatives]


@pytest.mark.parametrize("name", ["ellipse", "per_axis", "input_limited"])
def test_the_batch_shield_route_on_a_formulation(name):
    """The default shield batched over every case (one row, two rows, limits with the relax policy)."""
    form = make_formulation(name)
    one = f"shield:{form.default_backend()}"
    rep = crosscheck(random_contexts(form, 45, 1), ["batch_shield", one], formulation=form)
    by = {r.name: r for r in rep.routes}
    b = by["batch_shield"]
    assert b.within_tolerance and b.failures == 0, rep.table()
    assert b.tolerance == 100.0 * form.shield().tolerance
    assert b.status == by[one].status  # ok / relaxed case by case, as the single step says
    for u, v in zip(b.u_b, by[one].u_b):
        assert (u is None) == (v is None)
        if u is not None:
            assert np.abs(np.subtract(u, v)).max() <= b.tolerance * max(1.0, np.abs(v).max())


def test_the_batch_shield_route_is_not_offered_where_it_cannot_run(monkeypatch):
    import hcbf_qp.batch

    form = make_formulation("discrete_circle")  # a ball shield, not a QP
    rep = crosscheck(random_contexts(form, 6, 0), formulation=form)
    assert "batch_shield" not in {r.name for r in rep.routes}
    assert "BallShield" in rep.left_out["batch_shield"]
    assert "not run: its shield is a BallShield" in rep.table()
    with pytest.raises(UnknownNameError):
        crosscheck(random_contexts(form, 2, 0), ["batch_shield"], formulation=form)
    # a wrong batched answer is reported
    real = hcbf_qp.batch.BatchShield.step

    def off(self, *a, **kw):
        sol = real(self, *a, **kw)
        sol.u_b = sol.u_b * 1.01 + 1e-3
        return sol

    monkeypatch.setattr(hcbf_qp.batch.BatchShield, "step", off)
    form = make_formulation("ellipse")
    rep = crosscheck(random_contexts(form, 9, 0), ["batch_shield"], formulation=form)
    assert not rep.ok and not rep.routes[0].within_tolerance

"""One name per quantity across LawResult, RegionLawResult, Solution and SimLog (issue 15 item 4, issue 12).

The new names are the values of before under another name; the old ones warn
HcbfDeprecationWarning (a DeprecationWarning) naming the new one and still return the same value
(for one release). Everything here is built from ``hcbf_qp._deprecate.ALIASES``, the list of
every deprecated name: each alias warns, the package raises no deprecation outside it,
docs/names.md lists each one (and its example runs), and no notebook, benchmark or doc uses one.
"""

from __future__ import annotations

import copy
import json
import math
import pickle
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from hcbf_qp import paper
from hcbf_qp._deprecate import ALIASES, RenamedKeys
from hcbf_qp.batch import BatchShield
from hcbf_qp.constraint_row import RowInfo
from hcbf_qp.discrete import BallShield
from hcbf_qp.errors import HcbfDeprecationWarning
from hcbf_qp.region import circle
from hcbf_qp.shield import InputLimits, Shield
from hcbf_qp.sim.controllers import Proposed
from hcbf_qp.sim.loop import LOG_FIELDS, SimLog, simulate
from hcbf_qp.sim.operator import ScriptedOperator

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


ATTRIBUTES = [a for a in ALIASES if a.kind == "attribute"]
KEYS = [a for a in ALIASES if a.kind == "key"]
NAMES = [a for a in ALIASES if a.kind == "name"]


def _log() -> SimLog:
    """A short run in which the law intervenes on some steps and not on others."""
    op = ScriptedOperator(phi_h=lambda t: (0.3 * math.sin(3 * t), 0.3), gripper=lambda t: max(0.2, 1 - t))
    return simulate(op, Proposed(), t_max=1.0)


def _results():
    """One of each result type at the worked example (the law intervenes), and a SimLog."""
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
        "SimLog": _log(),
    }


def test_the_worked_example_under_the_new_names():
    r = _no_warning(lambda: paper.proposed_law(**KW, **GAINS))
    assert _no_warning(lambda: r.intervenes) is True
    np.testing.assert_allclose(r.u_b, [7 / 22, 0.0], rtol=1e-15)
    np.testing.assert_array_equal(_no_warning(lambda: r.u_c), [-1.0, 0.0])
    np.testing.assert_allclose(r.u_a, [-15 / 22, 0.0], rtol=1e-15)
    # the docs' example block runs and states these values
    block = re.search(r"## The worked example\n\n```python\n(.*?)```", DOC, re.S).group(1)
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


@pytest.mark.parametrize("alias", ATTRIBUTES, ids=lambda a: a.spelled)
def test_an_old_name_warns_naming_the_new_one_and_returns_its_value(alias):
    owner, old, new = alias.owner, alias.old, alias.new
    res = _results()[owner]
    assert type(res).__name__ == owner
    expected = _no_warning(lambda: getattr(res, new))
    with pytest.warns(
        HcbfDeprecationWarning, match=rf"^{owner}\.{old} is deprecated .* use {owner}\.{new}\b"
    ) as rec:
        got = getattr(res, old)
    assert len(rec) == 1 and rec[0].filename == __file__  # points at the caller's line, not the library's
    if isinstance(expected, np.ndarray):
        np.testing.assert_array_equal(got, expected)
        assert got.dtype == expected.dtype
    else:
        assert got == expected
    assert f"`{owner}.{old}`" in DOC  # listed in the tables


@pytest.mark.parametrize("alias", ATTRIBUTES, ids=lambda a: a.spelled)
def test_assigning_an_old_name_warns_and_sets_the_new_one_or_is_refused(alias):
    res = _results()[alias.owner]
    prop = getattr(type(res), alias.old)
    assert isinstance(prop, property)  # an alias, never a second stored value
    value = copy.copy(_no_warning(lambda: getattr(res, alias.new)))
    if prop.fset is None:  # a read-only alias (of a frozen result): assigning fails, nothing is added
        with pytest.raises(AttributeError):
            setattr(res, alias.old, value)
        return
    with pytest.warns(HcbfDeprecationWarning, match=rf"{alias.owner}\.{alias.old} is deprecated"):
        setattr(res, alias.old, value)
    assert getattr(res, alias.new) is value


def test_the_simlog_names_the_switch_intervenes_and_its_files_keep_active(tmp_path):
    from hcbf_qp.experiment.trial import TrialRecord, load_trial, save_trial

    log = _log()
    assert "intervenes" in LOG_FIELDS and "active" not in LOG_FIELDS
    assert 10 < int(log.intervenes.sum()) < len(log) and log.intervenes.dtype == bool
    # the switch is the law's: u_b != 0 exactly where it intervenes (the closed form)
    np.testing.assert_array_equal(log.intervenes, np.any(log.u_b != 0.0, axis=1))
    with pytest.raises(TypeError, match="active"):  # the constructor takes the new name only
        SimLog(**{("active" if f == "intervenes" else f): getattr(log, f) for f in LOG_FIELDS},
               controller=log.controller, dt=log.dt, finished=log.finished, t_trigger=log.t_trigger,
               scenario=log.scenario)
    # a trial file stores both names; one written before the rename (active only) loads as before
    path = tmp_path / "t.npz"
    save_trial(path, TrialRecord(log=log, periods=np.zeros(len(log)), haptic_t=np.zeros(0),
                                 haptic_tau=np.zeros((0, 2)), meta={}))
    with np.load(path) as z:
        stored = {k: z[k] for k in z.files}
    np.testing.assert_array_equal(stored["intervenes"], log.intervenes)
    np.testing.assert_array_equal(stored["active"], log.intervenes)
    back = _no_warning(lambda: load_trial(path)).log
    np.testing.assert_array_equal(back.intervenes, log.intervenes)
    old = tmp_path / "old.npz"
    del stored["intervenes"]
    np.savez(old, **stored)
    np.testing.assert_array_equal(_no_warning(lambda: load_trial(old)).log.intervenes, log.intervenes)
    del stored["active"]
    np.savez(old, **stored)
    with pytest.raises(Exception, match="intervenes"):  # neither name: refused, saying which array
        load_trial(old)


def _row():
    params, rates = {"x_h": [1.0, 0.0], "alpha": 2.0}, {"x_h": [0.0, 0.0], "alpha": 0.0}
    return LAW.rows([0.0, 0.0], [-1.0, 0.0], params, rates)[0]


@pytest.mark.parametrize("alias", KEYS, ids=lambda a: a.spelled)
def test_an_old_info_key_warns_on_every_read_and_nothing_else_changes(alias):
    row = _row()
    info = row.info
    assert alias.owner == "ConstraintRow.info" and isinstance(info, RowInfo) and isinstance(info, dict)
    assert RowInfo.renamed_keys == {alias.old: alias.new}
    new = _no_warning(lambda: info[alias.new])
    assert new is True  # the worked example: the law intervenes
    msg = (rf'^ConstraintRow\.info\["{alias.old}"\] is deprecated '
           rf'.* use ConstraintRow\.info\["{alias.new}"\]')
    for read in (lambda d: d[alias.old], lambda d: d.get(alias.old), lambda d: d.get(alias.old, 0)):
        with pytest.warns(HcbfDeprecationWarning, match=msg) as rec:
            assert read(info) is new
        assert len(rec) == 1 and rec[0].filename == __file__
    # membership, iteration, the other keys and a plain dict's view: no warning
    _no_warning(lambda: (alias.old in info, list(info), dict(info), info["q"], info.get("nope"), len(info)))
    assert set(info) >= {alias.old, alias.new, "B", "s", "l", "scale", "i", "q", "j", "inside", "u_b"}
    assert _no_warning(lambda: info == dict(info))  # equal to the plain dict of the same entries
    # pickling, deep copies, copy() and | keep the type (and the warning); a row's pickle round-trips
    for other in (pickle.loads(pickle.dumps(info)), copy.deepcopy(info), copy.copy(info), info.copy(),
                  info | {"extra": 1}, pickle.loads(pickle.dumps(row)).info, copy.deepcopy(row).info):
        assert type(other) is RowInfo and set(other) >= set(info)
        np.testing.assert_array_equal(other["u_b"], info["u_b"])
        with pytest.warns(HcbfDeprecationWarning):
            assert other[alias.old] is new
    with pytest.warns(HcbfDeprecationWarning):
        assert info.copy().pop(alias.old) is new
    with pytest.raises(TypeError):
        info | [("x", 1)]  # not a mapping: as dict's |
    # a missing old key still raises KeyError (after the warning), as a dict
    bare = RowInfo({"intervenes": False})
    with pytest.warns(HcbfDeprecationWarning), pytest.raises(KeyError):
        bare[alias.old]


def test_a_sampled_margin_keeps_the_rows_info_type():
    from hcbf_qp.sampled import SampledMargin

    src = SampledMargin(LAW, dt=0.002, input_bound=2.0)
    params = {"x_h": [1.0, 0.0], "alpha": 2.0}
    rates = {"x_h": [0.0, 0.0], "alpha": 0.0}
    (row,) = src.rows([0.0, 0.0], [-1.0, 0.0], params, rates)
    assert type(row.info) is RowInfo and "sampled_margin" in row.info
    with pytest.warns(HcbfDeprecationWarning):
        row.info["active"]


def test_a_renamed_keys_dict_without_renames_is_a_plain_dict():
    d = RenamedKeys({"active": 1})
    assert _no_warning(lambda: (d["active"], d.get("active"), d.pop("active"))) == (1, 1, 1)


ROOT_PKG = ROOT / "hcbf_qp"


def _package_sources():
    return {p: p.read_text(encoding="utf-8") for p in sorted(ROOT_PKG.rglob("*.py"))}


def test_every_deprecation_the_package_raises_is_in_the_list():
    """renamed(...) calls, the old seam's _deprecated(...) and every other HcbfDeprecationWarning."""
    calls, seam, other = set(), set(), []
    for path, text in _package_sources().items():
        calls |= set(re.findall(r'renamed\(\s*"(\w+)",\s*"(\w+)",\s*"(\w+)"', text))
        if path.name == "region_law.py" and path.parent.name == "sim":
            seam |= set(re.findall(r'_deprecated\(\s*"(\w+)"', text))
        elif path.name != "_deprecate.py":
            other += [(path.name, m.strip()) for m in re.findall(r"^\s*HcbfDeprecationWarning,$", text, re.M)]
    assert calls == {(a.owner, a.old, a.new) for a in ATTRIBUTES}
    assert seam == {a.old for a in NAMES if a.owner == "hcbf_qp.sim.region_law"}
    # the two other deprecations: crosscheck_formulation (a name) and a region-law object given to
    # Proposed (an argument, not a name: the notebooks' test catches it at run time)
    assert sorted(other) == [(f, "HcbfDeprecationWarning,") for f in ("checks.py", "controllers.py")]
    assert {a.old for a in NAMES if a.owner == "hcbf_qp.formulation"} == {"crosscheck_formulation"}
    # the seam's names exist (and warn when used), so each alias is a real name
    import hcbf_qp.formulation
    import hcbf_qp.sim.region_law as seam_mod

    for a in NAMES:
        mod = seam_mod if a.owner == "hcbf_qp.sim.region_law" else hcbf_qp.formulation
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", HcbfDeprecationWarning)
            assert callable(getattr(mod, a.old)), a
    with pytest.warns(HcbfDeprecationWarning, match=r"sim\.region_law\.make_region_law is deprecated"):
        seam_mod.make_region_law()
    with pytest.warns(HcbfDeprecationWarning, match="crosscheck_formulation is deprecated"):
        hcbf_qp.formulation.crosscheck_formulation("circle", cases=1, backends=["closed_form"])


def test_every_deprecation_warns_a_deprecation_warning_of_hcbf_qp_only():
    assert issubclass(HcbfDeprecationWarning, DeprecationWarning)
    res = _results()["LawResult"]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        warnings.simplefilter("error", HcbfDeprecationWarning)
        warnings.warn("another package's", DeprecationWarning, stacklevel=1)  # not turned into an error
        with pytest.raises(HcbfDeprecationWarning):
            _ = res.active
    assert [type(w.message) for w in rec] == [DeprecationWarning]


def test_the_page_lists_every_alias_and_only_those():
    for a in ALIASES:
        assert f"`{a.spelled}`" in DOC, a.spelled
    listed = set()
    for table in re.findall(r"((?:^\|.*\|\n)+)", DOC, re.M):
        lines = table.splitlines()
        head = [c.strip() for c in lines[0].strip("|").split("|")]
        col = next((i for i, c in enumerate(head) if c.startswith("was")), None)
        if col is None:
            continue
        for line in lines[2:]:
            listed.update(re.findall(r"`(\w+(?:\.\w+)*(?:\[\"\w+\"\])?)`", line.strip("|").split("|")[col]))
    assert listed == {a.spelled for a in ATTRIBUTES + KEYS}


def _paragraphs(text):
    return re.split(r"\n\s*\n", text)


def _explains(paragraph):
    """A paragraph that says the name is old (where an old name may be mentioned)."""
    return re.search(r"deprecat|old name|alias", paragraph, re.I) is not None


def _unique(name):
    """No current definition of ``name`` elsewhere in the package (``RegionLaw`` names the region law too)."""
    pat = re.compile(rf"^(class|def) {name}\b", re.M)
    return not any(pat.search(t) for p, t in _package_sources().items()
                   if not (p.name == "region_law.py" and p.parent.name == "sim") and p.name != "checks.py")


def _spelled_patterns():
    pats = [rf"\b{re.escape(a.spelled)}\b" for a in ATTRIBUTES]
    for a in KEYS:
        pats.append(rf"""\binfo(\.get\(|\[)\s*["']{a.old}["']""")
    return re.compile("|".join(pats))


def _name_patterns():
    pats = [rf"\b{a.old}\b" for a in NAMES if _unique(a.old)]
    import hcbf_qp.sim.region_law as seam_mod

    if set(seam_mod.__all__) <= {a.old for a in NAMES}:  # the whole module is the old seam
        pats.append(r"\bsim\.region_law\b")
    return re.compile("|".join(pats))


def _notebook_cells():
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = json.loads(path.read_text(encoding="utf-8"))
        for i, cell in enumerate(nb["cells"]):
            yield path.name, i, cell["cell_type"], "".join(cell["source"])


def test_no_notebook_benchmark_or_doc_uses_a_deprecated_name():
    """A grep built from ALIASES: the spelled aliases (``Solution.active``, ``info["active"]``) and the
    old seam's names; prose may name one where it says it is old. The notebooks' test also runs each
    notebook with HcbfDeprecationWarning an error (it catches ``sol.active`` on any variable)."""
    spelled, names = _spelled_patterns(), _name_patterns()
    assert names.search("from hcbf_qp.sim.region_law import FormulationLaw")
    assert names.search("make_region_law(") and not names.search("RegionLaw(")  # RegionLaw is current too
    assert spelled.search("x = Solution.active") and spelled.search("row.info['active']")
    assert not spelled.search("Solution.active_rows") and not spelled.search('info["intervenes"]')
    found = []
    for nb, i, kind, src in _notebook_cells():
        if kind == "code":
            found += [(nb, i, m.group()) for pat in (spelled, names) for m in pat.finditer(src)]
        else:
            found += [(nb, i, m.group()) for par in _paragraphs(src) if not _explains(par)
                      for pat in (spelled, names) for m in pat.finditer(par)]
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        text = path.read_text(encoding="utf-8")
        found += [(path.name, m.group()) for pat in (spelled, names) for m in pat.finditer(text)]
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for path in docs:
        if path.name in ("names.md", "CHANGELOG.md"):
            continue
        found += [(path.name, m.group()) for par in _paragraphs(path.read_text(encoding="utf-8"))
                  if not _explains(par) for m in spelled.finditer(par)]
    assert not found, found


def test_the_package_reads_no_old_info_key():
    pat = _spelled_patterns()
    found = []
    for path, text in _package_sources().items():
        if path.name in ("_deprecate.py", "constraint_row.py"):
            continue
        found += [(path.name, m.group()) for m in pat.finditer(text) if m.group().startswith("info")]
    assert not found, found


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

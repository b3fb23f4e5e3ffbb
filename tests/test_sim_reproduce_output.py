"""What runs after the cohort: the figures drawn in a forked process, the lazy imports.

The figures of ``write_results`` are drawn in a child process while the parent computes the
statistics and writes the JSON (Linux): the files must be the in-process ones byte for byte, a
failure in the child must reach the caller and leave the previous output set as it was.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap

import pytest

from hcbf_qp.errors import InvalidInputError
from hcbf_qp.sim.reproduce import OUTPUT_FILES, CohortConfig, run_cohort, write_results

R = importlib.import_module("hcbf_qp.sim.reproduce")

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="figures are forked on Linux only")


@pytest.fixture(scope="module")
def cohort():
    return run_cohort(CohortConfig(operators=1, seed=2))


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@linux
def test_figures_drawn_in_the_child_are_the_in_process_figures(cohort, tmp_path, monkeypatch):
    write_results(cohort, tmp_path / "here")
    started = []
    real = R._FigureProcess.start
    spy = classmethod(lambda cls, r, o: started.append(1) or real(r, o))
    monkeypatch.setattr(R._FigureProcess, "start", spy)
    write_results(cohort, tmp_path / "child", figure_processes=True)
    assert started == [1]
    here, child = _files(tmp_path / "here"), _files(tmp_path / "child")
    assert set(here) == set(child) == set(OUTPUT_FILES)
    for name in OUTPUT_FILES:
        assert here[name] == child[name], name


def _boom(result, out, only=None):
    raise InvalidInputError("log", None, "a run log", "injected")


def _die(result, out, only=None):
    os._exit(3)


@linux
@pytest.mark.parametrize("fail, err", [(_boom, InvalidInputError), (_die, RuntimeError)])
def test_a_failure_in_the_child_reaches_the_caller_and_keeps_the_previous_set(cohort, tmp_path, monkeypatch,
                                                                              fail, err):
    out = tmp_path / "res"
    write_results(cohort, out, figure_processes=True)
    before = _files(out)
    monkeypatch.setattr(R, "_write_figures", fail)
    with pytest.raises(err):
        write_results(cohort, out, figure_processes=True)
    assert _files(out) == before  # nothing replaced, no staging folder left
    assert not [p for p in out.iterdir() if p.name.startswith(".hcbf-staging")]


def test_scipy_stats_and_matplotlib_are_not_imported_with_hcbf_qp_sim_and_pyplot_never(tmp_path):
    code = textwrap.dedent(f"""
        import importlib, sys
        import hcbf_qp, hcbf_qp.sim, hcbf_qp.stats
        R = importlib.import_module("hcbf_qp.sim.reproduce")
        bad = [m for m in ("scipy.stats", "matplotlib") if m in sys.modules]
        assert not bad, bad
        res = R.run_cohort(R.CohortConfig(operators=1, seed=2))  # scipy.signal imports scipy.stats
        R.write_results(res, {str(tmp_path / "out")!r})  # in this process: what it imports
        assert "matplotlib.figure" in sys.modules
        assert "matplotlib.pyplot" not in sys.modules
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr

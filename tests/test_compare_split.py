"""``hcbf_qp.compare`` as a package: one idea per module, the old names kept, the --strict verdict.

The outputs themselves are held to main's byte for byte by tests/test_compare_golden.py.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hcbf_qp.compare as cmp
from hcbf_qp import cli
from hcbf_qp.compare import Comparison, FormulationResult, RunRecord

ROOT = Path(__file__).resolve().parents[1]

# every top-level name of the single module hcbf_qp/compare.py (main, 6cf1c48) but the private
# _episodes_of, which nothing imported (the simulator's own metrics count the episodes now)
OLD_NAMES = {
    "SCENARIOS": "run", "PAPER": "records", "EXIT_TOLERANCE": "records", "check_backend_name": "run",
    "default_formulations": "run", "RunRecord": "records", "FormulationResult": "records",
    "Comparison": "comparison", "_diff_line": "table", "_num": "table", "_TimedPaper": "pilot",
    "_pilot_run": "pilot", "StressConfig": "stress", "StressLog": "stress", "_stress_inputs": "stress",
    "stress_episode": "stress", "stress_record": "stress_metrics", "_stress_run": "run", "compare": "run",
}


@pytest.mark.parametrize("name", sorted(OLD_NAMES))
def test_every_old_name_is_importable_from_the_package(name):
    home = importlib.import_module(f"hcbf_qp.compare.{OLD_NAMES[name]}")
    assert getattr(cmp, name) is getattr(home, name)


def test_the_public_api_is_unchanged():
    assert cmp.__all__ == [
        "SCENARIOS", "Comparison", "FormulationResult", "RunRecord", "StressConfig", "check_backend_name",
        "compare", "default_formulations", "stress_episode",
    ]


def test_one_idea_per_module_each_well_under_700_lines():
    files = sorted((ROOT / "hcbf_qp" / "compare").glob("*.py"))
    assert {f.stem for f in files} == {
        "__init__", "run", "pilot", "stress", "stress_metrics", "records", "comparison", "table",
    }
    for f in files:
        assert len(f.read_text(encoding="utf-8").splitlines()) < 700, f.name


def test_exit_tolerance_is_the_simulators():
    from hcbf_qp.sim import metrics

    assert cmp.EXIT_TOLERANCE == metrics.EXIT_TOLERANCE


def test_importing_compare_does_not_import_the_simulator():
    code = "import sys, hcbf_qp.compare; print(sorted(m for m in sys.modules if m.startswith('hcbf_qp.sim')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _rec(run, margin=None, error=None):
    return RunRecord(run=run, steps=3, finished=error is None, margin=margin, error=error,
                     error_time=None if error is None else 0.004, times=np.full(3, 1e-6))


def test_problems_name_every_reason_for_strict():
    ok = FormulationResult("circle", "closed_form", 1, "", [_rec(0, 0.5), _rec(1, 1.0)])
    deep = FormulationResult("ellipse", "closed_form", 1, "", [_rec(0, 1.25), _rec(1, 0.2)])
    runs = [_rec(0, 0.1), _rec(1, error="SolverError: x")]
    raised = FormulationResult("zeroing", "closed_form", 1, "", runs)
    not_run = FormulationResult("per_axis", "closed_form", 0, "", [], error="OutOfRangeError: backend")
    stress = Comparison("stress", 0, 2, [ok, deep, raised, not_run], {"backend": "auto"})
    assert stress.problems() == [
        "ellipse: an exit of 1.25 steps of relative motion (margin > 1)",
        "zeroing: run 1 raised (SolverError: x)",
        "per_axis: not run (OutOfRangeError: backend)",
    ]
    assert Comparison("stress", 0, 2, [ok], {}).problems() == []  # margin exactly 1 is within the bound
    # the margin is a stress-scenario verdict only
    assert Comparison("pilot", 0, 2, [ok, deep], {}).problems() == []


def test_cli_strict_exits_1_on_a_formulation_not_run(capsys):
    argv = ["compare-formulations", "circle", "input_limited", "--scenario", "stress", "--episodes", "1",
            "--backend", "closed_form", "--no-progress"]
    assert cli.main(argv) == 0
    assert "not run: OutOfRangeError" in capsys.readouterr().out
    assert cli.main([*argv, "--strict"]) == 1
    assert cli.main([*argv[:2], *argv[3:], "--strict"]) == 0  # circle alone: nothing to report

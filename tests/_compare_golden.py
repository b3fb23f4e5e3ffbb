"""Golden outputs of ``compare`` and ``hcbf-qp compare-formulations``, recorded before the split.

``hcbf_qp.compare`` was one 1,121-line module; it became the package ``hcbf_qp/compare/`` (issue
15 item 3). Its tables and JSON must not change by a byte. ``python tests/_compare_golden.py``
recorded ``tests/data/compare_golden/*`` on main *before* the split (commit 6cf1c48); the tests in
``tests/test_compare_golden.py`` rerun the same cases and compare byte for byte. The split passed
against that recording (through the merges of issue15-seam and issue16-rov, commit dd9bc7a); the
files were recorded again after merging issue12-fastpath, whose QP polish turns some
``casadi_daqp`` steps from OPTIMAL_INACCURATE into RELAXED (an intended change of the numbers).

Solve times are the one thing that differs between two runs of the same code, so every run's
``times`` are replaced by a deterministic sequence (a function of the run's step count only)
before the table and JSON are rendered: the solve column then checks the rendering, and
everything else (the episodes, the metrics, the statistics, the layout) is compared as it came.
The CLI case compares the printed table with only the solve cells and the ruler masked (their
widths follow the measured times).

Rerecord (``python tests/_compare_golden.py``) only when a change of the numbers is intended,
and say so in the commit.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN = Path(__file__).parent / "data" / "compare_golden"

# small cases: every column kind, paired differences (two runs), RELAXED / OPTIMAL_INACCURATE
# steps, formulations that are not run; explicit formulation lists so a new built-in elsewhere
# does not change them
CASES: dict[str, dict[str, Any]] = {
    "pilot": {
        "formulations": ["circle", "input_limited", "zeroing"],
        "scenario": "pilot",
        "operators": 2,
        "seed": 1,
    },
    "stress": {
        "formulations": ["circle", "ellipse", "obstacle", "per_axis", "discrete_circle", "zeroing_sampled"],
        "scenario": "stress",
        "episodes": 2,
        "seed": 3,
        "stress": {"duration": 1.5},
    },
    "stress_closed_form_only": {
        "formulations": ["circle", "superellipse", "input_limited", "sphere3d"],
        "scenario": "stress",
        "backend": "closed_form",
        "episodes": 1,
        "seed": 0,
        "stress": {"duration": 0.5, "human_speed": 0.5},
    },
}

CLI_ARGS = ["compare-formulations", "circle", "ellipse", "--scenario", "stress", "--episodes", "2",
            "--seed", "5", "--no-progress"]


def fixed_times(res: Any) -> None:
    """Replace every run's measured solve times by a deterministic sequence of the same length."""
    for k, fr in enumerate(res.results):
        for rec in fr.runs:
            n = len(rec.times)
            rec.times = np.linspace(1e-6, (2.0 + k) * 1e-6 + n * 1e-9, n)


def without_available(doc: dict[str, Any]) -> dict[str, Any]:
    """The JSON without ``config.available`` (every formulation installed: grows with the catalogue)."""
    doc = json.loads(json.dumps(doc))
    doc["config"].pop("available", None)
    return doc


def render(name: str) -> tuple[str, str]:
    """``(table, json text)`` of case ``name`` with fixed solve times."""
    from hcbf_qp.compare import StressConfig, compare

    kw = dict(CASES[name])
    if "stress" in kw:
        kw["stress"] = StressConfig(**kw["stress"])
    res = compare(**kw)
    fixed_times(res)
    return res.table() + "\n", json.dumps(without_available(res.to_json()), indent=1, allow_nan=False) + "\n"


_SOLVE = re.compile(r"\d+\.\d / \d+\.\d")


def mask_cli_table(text: str) -> list[list[str]]:
    """The CLI's table as cells (split on runs of 2+ spaces), solve cells and the ruler masked."""
    out = []
    for line in text.splitlines():
        if line and set(line) == {"-"}:
            out.append(["<ruler>"])
            continue
        cells = re.split(r" {2,}", line.strip())
        out.append(["<solve>" if _SOLVE.fullmatch(c) else c for c in cells])
    return out


def cli_stdout() -> str:
    """What ``hcbf-qp`` prints on stdout for :data:`CLI_ARGS`."""
    import contextlib
    import io

    from hcbf_qp import cli

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = cli.main(CLI_ARGS)
    assert rc == 0
    return buf.getvalue()


def record() -> None:
    """Write the golden files (run on the code whose output is the reference)."""
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        table, doc = render(name)
        (GOLDEN / f"{name}.txt").write_text(table, encoding="utf-8")
        (GOLDEN / f"{name}.json").write_text(doc, encoding="utf-8")
    (GOLDEN / "cli_stress.txt").write_text(cli_stdout(), encoding="utf-8")


if __name__ == "__main__":
    record()
    sys.exit(0)

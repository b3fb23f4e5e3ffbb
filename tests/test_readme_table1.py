"""The README's Table 1 is what ``hcbf-qp reproduce`` prints: a test, so the numbers cannot drift.

Runs the default cohort (4 operators, seed 0, circle, closed form) and the 32-operator one of
the README, formats them with :func:`hcbf_qp.sim.reproduce.format_table1` and compares every
cell (mean ± sd, and the paper's value in brackets for the 4-operator table) with the README.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hcbf_qp.sim.reproduce import CohortConfig, format_table1, run_cohort

ROOT = Path(__file__).resolve().parents[1]
AREAS = ("Area A", "Area B", "Area C", "All")


def _readme_table(title: str) -> dict[str, list[str]]:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {title}"))
    out = {}
    for ln in lines[start + 2 : start + 2 + len(AREAS)]:
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        out[cells[0]] = cells[1:]
    assert tuple(out) == AREAS, out
    return out


def _printed_table(operators: int, brackets: bool) -> dict[str, list[str]]:
    text = format_table1(run_cohort(CohortConfig(operators=operators, seed=0), jobs=2))
    out = {}
    for ln in text.splitlines():
        m = re.match(r"(Area [ABC]|All areas)\s*\|(.*)", ln)
        if m:
            cells = [c.strip() for c in m.group(2).split("|")]
            if not brackets:
                cells = [re.sub(r"\s*\[[^\]]*\]", "", c) for c in cells]
            out["All" if m.group(1) == "All areas" else m.group(1)] = cells
    assert tuple(out) == AREAS, text
    return out


def test_readme_table1_four_operators_is_what_reproduce_prints():
    assert _readme_table("4 operators") == _printed_table(4, brackets=True)


@pytest.mark.slow
def test_readme_table1_32_operators_is_what_reproduce_prints():
    assert _readme_table("32 operators") == _printed_table(32, brackets=False)

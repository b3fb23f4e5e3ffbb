"""Write the ROV's Table 1 into README.md between ``<!-- rov-table1:begin/end -->``.

Runs ``hcbf-qp reproduce --vehicle rov`` for 4 operators (the paper's cohort) and 2 operators
(the one ``tests/test_sim_vehicle_rov.py`` checks in the default suite; the 4-operator table is
checked by a slow test), seed 0, and formats them as the README's single-integrator tables. Run
from the repository root: ``python docs/make_rov_table.py`` (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from hcbf_qp.atomic import write_text
from hcbf_qp.sim.reproduce import CohortConfig, format_table1, run_cohort

ROOT = Path(__file__).resolve().parents[1]
TAG = "rov-table1"


def table_rows(operators: int, brackets: bool, jobs: int = 2) -> list[tuple[str, list[str]]]:
    """The rows (area, cells) of the ROV's Table 1 as :func:`format_table1` prints them."""
    text = format_table1(run_cohort(CohortConfig(operators=operators, seed=0, vehicle="rov",
                                                 backend="casadi_daqp"), jobs=jobs))
    rows = []
    for ln in text.splitlines():
        m = re.match(r"(Area [ABC]|All areas)\s*\|(.*)", ln)
        if m:
            cells = [c.strip() for c in m.group(2).split("|")]
            if not brackets:
                cells = [re.sub(r"\s*\[[^\]]*\]", "", c) for c in cells]
            rows.append(("All" if m.group(1) == "All areas" else m.group(1), cells))
    return rows


def markdown(title: str, rows: list[tuple[str, list[str]]]) -> str:
    """A README table."""
    head = f"| {title} | RMSE proposed [m] | RMSE simple HSC [m] | time proposed [s] | time simple HSC [s] |"
    lines = [head, "|---|---|---|---|---|"]
    lines += [f"| {name} | " + " | ".join(cells) + " |" for name, cells in rows]
    return "\n".join(lines)


def main() -> int:
    """Run both cohorts and rewrite the README block; 1 if the markers are missing."""
    path = ROOT / "README.md"
    pat = re.compile(rf"(<!-- {TAG}:begin -->\n).*?(<!-- {TAG}:end -->)", re.S)
    if not pat.search(path.read_text(encoding="utf-8")):  # before the cohorts run
        print(f"{path}: no <!-- {TAG}:begin/end --> markers", file=sys.stderr)
        return 1
    four = markdown("ROV, 4 operators", table_rows(4, brackets=True))
    two = markdown("ROV, 2 operators", table_rows(2, brackets=False))
    block = f"{four}\n\n{two}"
    src = path.read_text(encoding="utf-8")
    write_text(path, pat.sub(lambda m: m.group(1) + block + "\n" + m.group(2), src))
    print(block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The compare package prints what the 1,121-line ``hcbf_qp/compare.py`` printed, byte for byte.

The golden files were recorded on main before the split (``tests/_compare_golden.py`` says how and
why the solve times are fixed first). A failure here means the split changed an output.
"""

from __future__ import annotations

import re

import pytest
from _compare_golden import CASES, GOLDEN, cli_stdout, mask_cli_table, render

# the list of backends in a "not run" message grows when a backend is registered elsewhere
_BACKENDS = re.compile(r"expected one of [a-z_, ]+ for '")


def _norm(text: str) -> str:
    return _BACKENDS.sub("expected one of <backends> for '", text)


@pytest.mark.parametrize("name", sorted(CASES))
def test_table_and_json_are_byte_identical_to_main(name):
    table, doc = render(name)
    assert _norm(table) == _norm((GOLDEN / f"{name}.txt").read_text(encoding="utf-8"))
    assert _norm(doc) == _norm((GOLDEN / f"{name}.json").read_text(encoding="utf-8"))


def test_cli_table_is_identical_to_main_but_for_measured_times():
    got = cli_stdout()
    want = (GOLDEN / "cli_stress.txt").read_text(encoding="utf-8")
    assert mask_cli_table(got) == mask_cli_table(want)
    # the mask hides only the solve cells and the ruler: each row keeps its 14 cells
    rows = [r for r in mask_cli_table(got) if "<solve>" in r]
    assert len(rows) == 2 and all(len(r) == 14 for r in rows)


def test_the_golden_comparison_can_fail():
    table, _ = render("stress_closed_form_only")
    golden = (GOLDEN / "stress_closed_form_only.txt").read_text(encoding="utf-8")
    assert table.replace("0.026", "0.027", 1) != golden
    cli = (GOLDEN / "cli_stress.txt").read_text(encoding="utf-8")
    assert mask_cli_table(cli.replace("27.299", "27.300")) != mask_cli_table(cli)

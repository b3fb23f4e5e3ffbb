"""docs/beyond.md: its code blocks run, and what they print is what the page says."""

from __future__ import annotations

import contextlib
import io
import pathlib
import re

import pytest

DOC = pathlib.Path(__file__).resolve().parents[1] / "docs" / "beyond.md"


def test_code_blocks_run_and_print_what_the_page_says():
    text = DOC.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 5
    ns: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for b in blocks:
            exec(compile(b, str(DOC), "exec"), ns)
    lines = out.getvalue().splitlines()
    assert "relative degree 2" in lines[0] and "HighOrderBarrier(barrier) (order 2)" in lines[0]
    assert lines[1] == "2 {'c': 2, 'c_dot': 2, 'r': 1, 'r_dot': 1} ('c_dot', 'r_dot')"
    assert float(lines[3]) == pytest.approx(1.6, rel=1e-15)
    assert lines[4].startswith("HighOrderBarrier | Shield: 'obstacle' is a bare SymbolicBarrier")
    assert "'o1' and 'o2' both name a parameter 'c'" in lines[5] and "shared=('c',)" in lines[5]
    assert lines[6] == "True"


def test_numbers_on_the_page_are_the_codes():
    """The page's parameters are the modules' (a changed constant must change the page)."""
    from hcbf_qp.examples import acc, double_integrator, rov
    from hcbf_qp.vehicles import ACC_PARAMETERS as P
    from hcbf_qp.vehicles import BLUEROV2_HEAVY as R

    text = DOC.read_text()
    assert f"poles ({rov.POLES[0]:g}, {rov.POLES[1]:g})" in text
    assert f"poles ({double_integrator.GAINS[0]:g}, {double_integrator.GAINS[1]:g})" in text
    assert f"margin of {rov.MARGIN:g} m²" in text
    assert (
        f"`m = {R.mass:g} kg`, `X_udot = {R.added_mass[0]:g} kg`, `Y_vdot = {R.added_mass[1]:g} kg`" in text
    )
    assert f"`X_uu = {R.quadratic_drag[0]:g} N s²/m²`, `Y_vv = {R.quadratic_drag[1]:g} N s²/m²`" in text
    assert f"`{R.thrust_max[0]:g} N` per axis" in text
    assert f"`m = {P.m:g} kg`, `f0 = {P.f0:g} N`, `f1 = {P.f1:g} N s/m`, `f2 = {P.f2:g} N s²/m²`" in text
    assert f"`v0 = {P.v0:g} m/s`" in text and f"`vd = {P.vd:g} m/s`" in text
    assert f"rate {acc.CLF_RATE:g}" in text and f"`p = {acc.SLACK_P:g}`" in text

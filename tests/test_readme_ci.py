"""The README's two commands and .ci/run agree (CI installs exactly as the README says)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> tuple[str, str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert block, "the README must open with a bash block of two commands"
    lines = [ln.strip() for ln in block.group(1).strip().splitlines() if ln.strip()]
    assert len(lines) == 2, lines
    return lines[0], lines[1]


def test_readme_opens_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    first_block = text.index("```bash")
    assert text[:first_block].count("\n") <= 3, "the two commands come first"
    install_and_run, test = readme_commands()
    assert "pip install" in install_and_run and "&&" in install_and_run
    assert "pytest" in test


def test_ci_installs_as_the_readme_says_and_runs_its_test_command():
    install_and_run, test = readme_commands()
    ci = (ROOT / ".ci" / "run").read_text()
    pip = re.search(r"pip install [^&]+", install_and_run).group(0).strip()
    assert pip in ci, (pip, ci)
    assert test in ci.splitlines()[-1] or any(line.strip() == test for line in ci.splitlines())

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


def test_every_package_is_listed_for_the_wheel():
    """pyproject's explicit package list names every folder of hcbf_qp with an __init__.py.

    A package missing there installs in editable mode (the tests pass) but is absent from the
    wheel; CI's wheel check would fail late, this test fails at once.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "hcbf_qp").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert "hcbf_qp.formulations" in listed

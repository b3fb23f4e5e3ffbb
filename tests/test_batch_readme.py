"""The README's batch and cold-start figures are the tables the benchmarks wrote."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("name", "doc"), [("bench_batch", "speed-batch.md"), ("bench_cold", "speed-cold.md")]
)
def test_readme_block_is_the_benchmarks_table(name, doc):
    readme = (ROOT / "README.md").read_text()
    a = readme.index(f"<!-- {name}:start -->") + len(f"<!-- {name}:start -->")
    b = readme.index(f"<!-- {name}:end -->")
    block = readme[a:b].strip()
    table = (ROOT / "docs" / doc).read_text().split("\n\n", 1)[1].strip()
    assert block and block == table
    assert f"python benchmarks/{name}.py" in block

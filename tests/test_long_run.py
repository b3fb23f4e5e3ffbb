"""A shortened long run (benchmarks/long_run.py runs the full simulated hour): no NaN, no solver
failure, the invariant within its margin in every minute, resident memory flat."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location(
    "long_run", Path(__file__).resolve().parents[1] / "benchmarks" / "long_run.py"
)
long_run = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(long_run)


@pytest.mark.slow
def test_three_simulated_minutes_at_1khz():
    rows = long_run.run(3.0, 1000.0, "closed_form", 1, lambda row: None)["rows"]
    assert len(rows) == 3 and all(r["steps"] == 60_000 for r in rows)
    assert sum(r["nan"] for r in rows) == 0
    assert sum(r["not_optimal"] for r in rows) == 0
    # the margin at 1 ms (docs/paper-notes.md states 0.1 mm at 2 ms while beta >= 1 cm)
    assert max(r["worst_wide"] for r in rows) <= 1e-4
    # within one step of travel at any beta: |u| stays below ~6 m/s here, dt = 1 ms
    assert max(r["worst_any"] for r in rows) <= 6e-3
    assert rows[-1]["rss_mb"] - rows[0]["rss_mb"] <= 5.0

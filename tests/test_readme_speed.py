"""The README's top speed table is what ``docs/make_speed_table.py`` wrote.

The block must render byte for byte from the figures the script stored (``docs/speed-top.json``):
the commands, the columns and the numbers. The numbers are recomputed here independently of the
script's renderer (medians, ranges, per-round ratios with numpy), the check is shown to fail on
a drift of each kind, and a ``--quick`` run (a few seconds; nothing about its speed is asserted)
writes a block into a copy of the README that passes the same check and leaves the rest alone.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location("make_speed_table", ROOT / "docs" / "make_speed_table.py")
mst = importlib.util.module_from_spec(SPEC)
sys.modules.setdefault("make_speed_table", mst)  # its dataclasses look their module up
SPEC.loader.exec_module(mst)

README = ROOT / "README.md"
JSON = ROOT / "docs" / "speed-top.json"


def _rows(block: str) -> list[list[str]]:
    return [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in block.splitlines()
            if ln.startswith("| [")]


def _shows(text: str, value: float) -> bool:
    """Whether the printed number ``text`` is ``value`` rounded to the digits it shows."""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return abs(float(text) - value) <= 0.5 * 10.0**-decimals * (1 + 1e-9)


def test_the_readme_block_is_what_the_script_renders_from_its_figures():
    doc = json.loads(JSON.read_text(encoding="utf-8"))
    assert mst.check(README.read_text(encoding="utf-8"), doc) == []
    assert mst.main(["--check"]) == 0
    assert not doc["quick"] and doc["rounds"] >= 3  # the committed table is a full run
    assert set(doc["seconds"]) == {r.key for r in mst.ROWS} | {r.base for r in mst.ROWS if r.base}


def test_every_row_names_its_command_baseline_and_doc():
    block = mst.readme_block(README.read_text(encoding="utf-8"))
    lines = block.splitlines()
    assert lines[2] == mst.HEADER and lines[3] == mst.SEPARATOR
    rows = _rows(block)
    assert len(rows) == len(mst.ROWS)
    for cells, row in zip(rows, mst.ROWS):
        assert len(cells) == 6
        assert cells[0] == f"[{row.what}]({row.doc})"
        page, _, anchor = row.doc.partition("#")
        headings = [re.sub(r"[^a-z0-9 -]", "", h.lower()).replace(" ", "-")
                    for h in re.findall(r"^#+ (.*)$", (ROOT / page).read_text(encoding="utf-8"), re.M)]
        assert not anchor or anchor in headings, row.doc
        assert cells[1] == f"`{row.command}`"
        script = row.command.split()[1]
        assert (ROOT / script).is_file()
        assert cells[5] == row.baseline
        assert re.fullmatch(r"[0-9.]+ (us|M states/s|s)", cells[2])
        assert re.fullmatch(r"[0-9.]+-[0-9.]+ (us|M states/s|s)", cells[3])
        if row.base:
            assert re.fullmatch(r"[0-9.]+ \([0-9.]+-[0-9.]+\)", cells[4])
        else:
            assert cells[4] == "1 (baseline)"


def test_the_figures_are_the_medians_ranges_and_same_round_ratios_of_the_stored_rounds():
    doc = json.loads(JSON.read_text(encoding="utf-8"))
    sec = {k: np.asarray(v) for k, v in doc["seconds"].items()}
    assert all(len(v) == doc["rounds"] and np.all(np.isfinite(v)) and np.all(v > 0) for v in sec.values())
    scale = {"call": lambda s: s * 1e6, "rate": lambda s: 1e-6 / s, "run": lambda s: s * 3e4,
             "hour": lambda s: s * 3.6e6}
    rows = _rows(mst.readme_block(README.read_text(encoding="utf-8")))
    for cells, row in zip(rows, mst.ROWS):
        shown = scale[row.kind](sec[row.key])
        med, lo, hi = re.findall(r"[0-9.]+", cells[2] + " " + cells[3])[:3]
        assert _shows(med, float(np.median(shown))), (row.key, cells[2])
        assert _shows(lo, shown.min()) and _shows(hi, shown.max()), (row.key, cells[3])
        if row.base:
            ratio = sec[row.key] / sec[row.base]  # round by round
            rmed, rlo, rhi = re.findall(r"[0-9.]+", cells[4])
            assert _shows(rmed, float(np.median(ratio))), (row.key, cells[4])
            assert _shows(rlo, ratio.min()) and _shows(rhi, ratio.max()), (row.key, cells[4])
    stretch = doc["wall_over_cpu"]  # one per whole run: two pilot tasks and a long-run piece per round
    assert len(stretch) == 3 * doc["rounds"] and min(stretch) > 0.5
    lr = doc["long_run"]
    assert lr["nan"] == 0 and lr["not_optimal"] == 0
    assert lr["steps"] == round(lr["minutes"] * 60_000)


def test_the_check_fails_on_every_kind_of_drift():
    text = README.read_text(encoding="utf-8")
    doc = json.loads(JSON.read_text(encoding="utf-8"))
    block = mst.readme_block(text)
    first = _rows(block)[0]
    drifts = {
        "a command": text.replace("`python benchmarks/bench_paper.py`", "`python benchmarks/x.py`", 1),
        "a column": text.replace(mst.HEADER, mst.HEADER.rsplit(" | ", 1)[0] + " |"),
        "a row": text.replace(next(ln for ln in block.splitlines() if ln.startswith("| [one 60")) + "\n", ""),
        "a figure": text.replace(f"| {first[2]} |", "| 0.01 us |", 1),
        "the markers": text.replace(mst.END, ""),
    }
    for what, drifted in drifts.items():
        assert drifted != text, what
        assert mst.check(drifted, doc), what
    other = json.loads(json.dumps(doc))
    other["seconds"]["shield_daqp"][0] *= 2.0  # a measurement the block was not written from
    assert mst.check(text, other)


def test_a_quick_run_writes_a_block_that_checks_and_leaves_the_rest_of_the_readme(tmp_path):
    readme, figures = tmp_path / "README.md", tmp_path / "speed-top.json"
    before = README.read_text(encoding="utf-8")
    readme.write_text(before, encoding="utf-8")
    args = ["--readme", str(readme), "--json", str(figures)]
    assert mst.main(["--quick", "--rounds", "1", "--write", *args]) == 0
    after = readme.read_text(encoding="utf-8")
    doc = json.loads(figures.read_text(encoding="utf-8"))
    assert doc["quick"] and doc["rounds"] == 1
    assert mst.check(after, doc) == [] and mst.main(["--check", *args]) == 0
    old, new = mst.readme_block(before), mst.readme_block(after)
    assert after.replace(new, "") == before.replace(old, "")  # every other block as it was
    assert "(--quick)" in new
    assert all(len(v) == 1 and math.isfinite(v[0]) and v[0] > 0 for v in doc["seconds"].values())
    assert doc["long_run"]["nan"] == 0 and doc["long_run"]["not_optimal"] == 0
    assert mst.main(["--check", "--readme", str(README), "--json", str(figures)]) == 1  # other figures


def test_write_from_json_restores_a_hand_edited_block_without_measuring(tmp_path):
    text = README.read_text(encoding="utf-8")
    block = mst.readme_block(text)
    first = _rows(block)[0]
    readme, figures = tmp_path / "README.md", tmp_path / "speed-top.json"
    readme.write_text(text.replace(f"| {first[2]} |", "| 0.01 us |", 1), encoding="utf-8")
    figures.write_text(JSON.read_text(encoding="utf-8"), encoding="utf-8")
    args = ["--readme", str(readme), "--json", str(figures)]
    assert mst.main(["--check", *args]) == 1
    assert mst.main(["--write", "--from-json", *args]) == 0
    assert readme.read_text(encoding="utf-8") == text

"""The layers point one way: every import goes down (or sideways within a layer), never up.

The check reads the source tree (:mod:`hcbf_qp._layers`); a second test plants an upward import
in a copy of the tree to prove the check can fail, and a third keeps the picture in
docs/ARCHITECTURE.md equal to what the import graph draws.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

from hcbf_qp._layers import LAYERS, import_graph, layer_of, violations

ROOT = Path(__file__).resolve().parents[1]


def test_no_import_points_up_a_layer():
    found = violations(ROOT)
    assert not found, "imports against the layering:\n" + "\n".join(found)


def test_every_module_has_a_layer():
    graph = import_graph(ROOT)
    assert "hcbf_qp.paper" in graph and "hcbf_qp.formulations.circle" in graph
    assert all(layer_of(m) is not None for m in graph)


def test_reference_law_imports_nothing_symbolic():
    deps = import_graph(ROOT)["hcbf_qp.paper"]
    assert {layer_of(d).name for d in deps} <= {"base"}, deps


def test_check_catches_planted_violations(tmp_path):
    for folder in ("hcbf_qp", "formulations"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    assert violations(tmp_path) == []
    paper = tmp_path / "hcbf_qp" / "paper.py"
    paper.write_text(paper.read_text() + "\n\ndef _late():\n    from .barrier import SymbolicBarrier\n")
    qp = tmp_path / "hcbf_qp" / "qp.py"
    qp.write_text(qp.read_text() + "\nfrom hcbf_qp import paper as _p\n")
    (tmp_path / "hcbf_qp" / "stray.py").write_text("from .shield import Shield\n")
    found = violations(tmp_path)
    up = "hcbf_qp.paper (reference law) imports hcbf_qp.barrier"
    assert any(up in v and "up a layer" in v for v in found)
    assert any("hcbf_qp.qp (QP layer) imports hcbf_qp.paper" in v and "sibling" in v for v in found)
    assert any(v.startswith("hcbf_qp.stray: no layer claims it") for v in found)
    assert len(found) == 3, found


def test_layer_ranks_are_ordered():
    ranks = [layer.rank for layer in LAYERS]
    assert ranks == sorted(ranks)


def test_architecture_picture_is_current():
    spec = importlib.util.spec_from_file_location("make_architecture", ROOT / "docs" / "make_architecture.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    assert mod.render(text) == text, "docs/ARCHITECTURE.md is stale: run python docs/make_architecture.py"

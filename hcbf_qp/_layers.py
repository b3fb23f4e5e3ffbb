"""The package's layers and its import graph, read from the source (used by a test and the docs).

hcbf-qp's modules form layers; an import may point down or sideways within a layer, never up, so
data flows one way: formulation -> context -> rows -> QP -> backend -> certificate -> Solution,
and the simulator, the bench and the sweeps sit on top. Two layers of the same rank are siblings
that must not import each other: the reference law (:mod:`hcbf_qp.paper`) is independent of the
QP layer, and both of the symbolic layer above them, so each can check the others.

:func:`import_graph` parses every module with :mod:`ast` (imports inside functions and
``TYPE_CHECKING`` blocks count too) and :func:`violations` lists each import that points up a
layer or across siblings, or a module no layer claims. ``tests/test_architecture.py`` fails on
any, and ``docs/make_architecture.py`` draws the layer graph in ``docs/ARCHITECTURE.md``.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import NamedTuple

__all__ = ["LAYERS", "Layer", "import_graph", "layer_graph", "layer_of", "violations"]


class Layer(NamedTuple):
    """One layer: its name, its rank (imports go to lower ranks or the same layer) and its modules."""

    name: str
    rank: int
    modules: tuple[str, ...]
    """Module names or package prefixes (``hcbf_qp.sim`` claims ``hcbf_qp.sim.loop``)."""


LAYERS: tuple[Layer, ...] = (
    Layer("base", 0, ("hcbf_qp", "hcbf_qp.errors", "hcbf_qp._validate", "hcbf_qp.atomic", "hcbf_qp._layers",
                      "hcbf_qp._recipe", "hcbf_qp._deprecate")),
    Layer("reference law", 1, ("hcbf_qp.paper",)),
    Layer("QP layer", 1, ("hcbf_qp.qp", "hcbf_qp.infeasibility", "hcbf_qp.certificate",
                          "hcbf_qp.certificate_graph", "hcbf_qp.multipliers", "hcbf_qp.solvers")),
    Layer(
        "symbolic layer",
        2,
        (
            "hcbf_qp.dynamics", "hcbf_qp.barrier", "hcbf_qp.region", "hcbf_qp.classk", "hcbf_qp.hocbf",
            "hcbf_qp.clf", "hcbf_qp.vehicles", "hcbf_qp.symbolic", "hcbf_qp.reldeg",
            "hcbf_qp._params", "hcbf_qp.barrier_eval", "hcbf_qp.barrier_batch", "hcbf_qp.constraint_row",
            "hcbf_qp.first_order", "hcbf_qp.region_law", "hcbf_qp.region_result", "hcbf_qp.region_law_batch",
            "hcbf_qp.batch_map",
        ),
    ),
    Layer(
        "shield",
        3,
        ("hcbf_qp.shield", "hcbf_qp.fused", "hcbf_qp.fused_rows", "hcbf_qp.fused_native", "hcbf_qp.batch",
         "hcbf_qp.sampled", "hcbf_qp.discrete", "hcbf_qp.rows", "hcbf_qp.batch_active_set",
         "hcbf_qp.batch_args", "hcbf_qp.batch_closed_form", "hcbf_qp.batch_result", "hcbf_qp.batch_rows"),
    ),
    Layer("formulations", 4, ("hcbf_qp.formulation", "hcbf_qp.formulations", "hcbf_qp.crosscheck",
                                   "hcbf_qp.crosscheck_cases")),
    Layer("figures and statistics", 5, ("hcbf_qp.plots", "hcbf_qp.stats")),
    Layer("simulator", 6, ("hcbf_qp.sim", "hcbf_qp.examples")),
    Layer("studies", 7, ("hcbf_qp.compare", "hcbf_qp.experiment", "hcbf_qp.sweep")),
    Layer("command line", 8, ("hcbf_qp.cli", "hcbf_qp.__main__")),
)


def _module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "formulations":  # the top-level folder installs as hcbf_qp.formulations
        parts = ["hcbf_qp", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _sources(root: Path) -> dict[str, Path]:
    files = sorted(root.glob("hcbf_qp/**/*.py")) + sorted(root.glob("formulations/*.py"))
    return {_module_name(root, p): p for p in files}


def import_graph(root: str | Path) -> dict[str, set[str]]:
    """``{module: modules of hcbf_qp it imports}`` for every module under ``root`` (the repository)."""
    root = Path(root)
    sources = _sources(root)
    known = set(sources)
    graph: dict[str, set[str]] = {}
    for name, path in sources.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                elif node.module and (node.module == "hcbf_qp" or node.module.startswith("hcbf_qp.")):
                    target = node.module
                else:
                    continue
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in known]
                deps.update(subs if subs else [target])
            elif isinstance(node, ast.Import):
                ours = (a.name for a in node.names if a.name == "hcbf_qp" or a.name.startswith("hcbf_qp."))
                deps.update(ours)
        deps.discard(name)
        graph[name] = deps
    return graph


def layer_of(module: str) -> Layer | None:
    """The layer that claims ``module`` (the longest matching prefix), or ``None``."""
    best: tuple[int, Layer] | None = None
    for layer in LAYERS:
        for prefix in layer.modules:
            exact_only = prefix == "hcbf_qp"
            if module == prefix or (not exact_only and module.startswith(prefix + ".")):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), layer)
    return None if best is None else best[1]


def violations(root: str | Path) -> list[str]:
    """Every import that points up a layer or across sibling layers, and every unclaimed module."""
    out = []
    for module, deps in sorted(import_graph(root).items()):
        src = layer_of(module)
        if src is None:
            out.append(f"{module}: no layer claims it (add it to hcbf_qp._layers.LAYERS)")
            continue
        for dep in sorted(deps):
            dst = layer_of(dep)
            if dst is None or (dst.name == "base" and dep == "hcbf_qp") or dst == src:
                continue
            if dst.rank > src.rank:
                out.append(f"{module} ({src.name}) imports {dep} ({dst.name}): up a layer")
            elif dst.rank == src.rank:
                out.append(f"{module} ({src.name}) imports {dep} ({dst.name}): across sibling layers")
    return out


def layer_graph(root: str | Path) -> dict[str, set[str]]:
    """``{layer name: names of the layers it imports}``, the picture in docs/ARCHITECTURE.md."""
    out: dict[str, set[str]] = {layer.name: set() for layer in LAYERS}
    for module, deps in import_graph(root).items():
        src = layer_of(module)
        if src is None:
            continue
        for dep in deps:
            dst = layer_of(dep)
            if dst is not None and dst != src and dep != "hcbf_qp":
                out[src.name].add(dst.name)
    return out

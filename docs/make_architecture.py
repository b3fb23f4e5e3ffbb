"""Write the layer picture of docs/ARCHITECTURE.md from the code's import graph.

    python docs/make_architecture.py          # rewrite the block between the markers
    python docs/make_architecture.py --check  # exit 1 if the committed picture is stale

The picture is a Mermaid graph (rendered by GitHub and by the docs site as a code block) of the
layers of :mod:`hcbf_qp._layers`, one arrow per pair of layers with at least one import between
them, each labelled with how many imports it carries. ``tests/test_architecture.py`` runs the
check, so the picture cannot drift from the code.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hcbf_qp._layers import LAYERS, import_graph, layer_of  # noqa: E402

DOC = ROOT / "docs" / "ARCHITECTURE.md"
BEGIN = "<!-- layer graph: written by docs/make_architecture.py -->"
END = "<!-- end of layer graph -->"


def mermaid() -> str:
    """The Mermaid block of the layer graph, from the import graph of the source tree."""
    ids = {layer.name: f"L{i}" for i, layer in enumerate(LAYERS)}
    counts: dict[tuple[str, str], int] = {}
    modules: dict[str, int] = {layer.name: 0 for layer in LAYERS}
    for module, deps in import_graph(ROOT).items():
        src = layer_of(module)
        if src is None:
            continue
        modules[src.name] += 1
        for dep in deps:
            dst = layer_of(dep)
            if dst is not None and dst != src and dep != "hcbf_qp":
                counts[(src.name, dst.name)] = counts.get((src.name, dst.name), 0) + 1
    lines = ["```mermaid", "graph BT"]
    for layer in LAYERS:
        n = modules[layer.name]
        lines.append(f'  {ids[layer.name]}["{layer.name} ({n} module{"" if n == 1 else "s"})"]')
    for (src, dst), n in sorted(counts.items(), key=lambda kv: (ids[kv[0][0]], ids[kv[0][1]])):
        lines.append(f"  {ids[src]} -->|{n}| {ids[dst]}")
    lines.append("```")
    return "\n".join(lines)


def render(text: str) -> str:
    """``text`` with the block between the markers replaced by the current picture."""
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f"{DOC}: markers {BEGIN!r} ... {END!r} not found")
    return f"{head}{BEGIN}\n{mermaid()}\n{END}{tail}"


def main(argv: list[str]) -> int:
    """Rewrite (or with ``--check`` verify) the picture; the exit status."""
    text = DOC.read_text(encoding="utf-8")
    new = render(text)
    if "--check" in argv:
        if new != text:
            print("docs/ARCHITECTURE.md: the layer graph is stale; run python docs/make_architecture.py")
            return 1
        return 0
    if new != text:
        from hcbf_qp.atomic import write_text

        write_text(DOC, new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

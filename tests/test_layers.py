"""The layers of docs/ARCHITECTURE.md, checked on the source: library < systems < entry points.

* the library (``graspgf_drake/``) never imports ``systems``;
* the Drake systems and Diagrams (``systems/``) never import an entry point;
* no import circle between modules (imports inside functions count too).
Entry points (CLIs) may import anything; they are listed here and in docs/ARCHITECTURE.md.
"""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENTRY_POINTS = {
    "graspgf_drake.objects.__main__", "graspgf_drake.trajectories.__main__",
    "graspgf_drake.grasps.synthesize", "graspgf_drake.grasps.reverify", "graspgf_drake.grasps.manifest", "graspgf_drake.score.train", "graspgf_drake.score.export",
    "graspgf_drake.score.evaluate_generative", "graspgf_drake.task.evaluate", "graspgf_drake.evaluate",
    "graspgf_drake.residual.train", "graspgf_drake.residual.warm_start",
    "systems.simulate", "systems.deploy", "systems.hardware_sim",
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for top in ("graspgf_drake", "systems") for p in (REPO / top).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for t in targets:
                if t in modules and t != name:
                    graph[name].add(t)
    return graph


def _layer(module: str) -> int:
    if module in ENTRY_POINTS:
        return 2
    return 1 if module.split(".")[0] == "systems" else 0


def test_every_entry_point_exists():
    assert ENTRY_POINTS <= set(import_graph())


def test_no_module_imports_a_layer_above_it():
    up = sorted(f"{a} -> {b}" for a, deps in import_graph().items() for b in deps
                if _layer(b) > _layer(a) and not b.endswith("__init__"))
    assert not up, "imports from a lower layer into a higher one:\n" + "\n".join(up)


def test_no_import_circles():
    graph = import_graph()
    # a package's __init__ that only re-exports its own modules is not an edge back
    graph = {m: {d for d in deps if not (m.startswith(d + ".") or d.startswith(m + "."))} for m, deps in graph.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(m, stack):
        state[m] = 1
        stack.append(m)
        for d in graph[m]:
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d, stack)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    assert not cycles, "import circles:\n" + "\n".join(cycles)

"""Drawing a Drake Diagram: Graphviz SVG (pydot, a dependency of drake, plus the ``dot`` program)
when ``dot`` is installed, else a plain matplotlib drawing of the subsystems and their connections.

    svg = diagram_svg(diagram)            # None without the Graphviz program
    plot_diagram(diagram)                 # always works: boxes per subsystem, arrows per connection
"""

from __future__ import annotations

import shutil


def has_graphviz() -> bool:
    return shutil.which("dot") is not None


def diagram_svg(diagram, max_depth: int = 1) -> str | None:
    """The Diagram as an SVG image (Graphviz via pydot), or None when ``dot`` is not installed."""
    if not has_graphviz():
        return None
    import pydot

    graph = pydot.graph_from_dot_data(diagram.GetGraphvizString(max_depth=max_depth))[0]
    return graph.create_svg().decode()


def connections(diagram) -> list[tuple[str, str, str, str]]:
    """(source system, output port, destination system, input port) for every internal connection."""
    out = []
    for (dst, in_index), (src, out_index) in diagram.connection_map().items():
        out.append((src.get_name(), src.get_output_port(out_index).get_name(),
                    dst.get_name(), dst.get_input_port(in_index).get_name()))
    return sorted(out)


def _ranks(names: list[str], edges: list[tuple[str, str]]) -> dict[str, int]:
    """Layer per system: longest path from the sources over a DFS order (back edges of feedback
    loops are ignored)."""
    succ = {n: [] for n in names}
    for a, b in edges:
        succ[a].append(b)
    order, state = [], {}

    def visit(n):
        state[n] = 1
        for m in succ[n]:
            if m not in state:
                visit(m)
        state[n] = 2
        order.append(n)

    indeg = {n: 0 for n in names}
    for _, b in edges:
        indeg[b] += 1
    for n in sorted(names, key=lambda n: (indeg[n], n)):
        if n not in state:
            visit(n)
    order.reverse()
    pos = {n: i for i, n in enumerate(order)}
    rank = {n: 0 for n in names}
    for n in order:
        for m in succ[n]:
            if pos[m] > pos[n]:
                rank[m] = max(rank[m], rank[n] + 1)
    return rank


def plot_diagram(diagram, ax=None, fontsize: int = 7):
    """Subsystems as boxes (left to right by data flow), connections as labelled arrows."""
    import matplotlib.pyplot as plt

    names = [s.get_name() for s in diagram.GetSystems()]
    conns = connections(diagram)
    rank = _ranks(names, [(a, c) for a, _, c, _ in conns])
    order = sorted(names, key=lambda n: (rank[n], n))
    xy = {n: (3.0 * rank[n], -1.0 * i) for i, n in enumerate(order)}  # a staircase: arrows do not overlap
    if ax is None:
        _, ax = plt.subplots(figsize=(3.0 * (max(rank.values()) + 2), 1.1 * (len(names) + 1)))
    for n, (x, y) in xy.items():
        ax.text(x, y, n, ha="center", va="center", fontsize=fontsize + 1,
                bbox=dict(boxstyle="round", fc="#e8f0fe", ec="#3367d6"))
    labels: dict[tuple[str, str], list[str]] = {}
    for a, pa, b, pb in conns:
        labels.setdefault((a, b), []).append(pa if pa == pb else f"{pa} -> {pb}")
    for (a, b), text in labels.items():
        (x0, y0), (x1, y1) = xy[a], xy[b]
        back = rank[b] <= rank[a]
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops=dict(arrowstyle="->", color="#c5221f" if back else "#444", shrinkA=14, shrinkB=14,
                                    connectionstyle=f"arc3,rad={0.3 if back else -0.15}", lw=0.8))
        ax.text((x0 + x1) / 2 + (0.6 if back else -0.3), (y0 + y1) / 2, "\n".join(text), ha="center", va="center",
                fontsize=fontsize - 1, color="#c5221f" if back else "#333")
    xs = [p[0] for p in xy.values()]
    ys = [p[1] for p in xy.values()]
    ax.set_xlim(min(xs) - 1.6, max(xs) + 1.6)
    ax.set_ylim(min(ys) - 1.0, max(ys) + 1.0)
    ax.set_title(f"{diagram.get_name()}: {len(names)} systems, {len(conns)} connections (red: feedback)",
                 fontsize=fontsize + 2)
    ax.axis("off")
    return ax

"""A study's wiring as a Mermaid flowchart: each block a node, each wire an edge labelled with its ports.

The report shows it (Markdown viewers such as GitHub's draw Mermaid; the
HTML page shows the text). The wiring is read from a log's metadata, so the
picture is of the diagram that ran, the audits' monitor and any unit
conversions included.
"""

from __future__ import annotations

import re
from collections import defaultdict


def _node(name: str) -> str:
    """A Mermaid node id for a block name (letters, digits, underscores)."""
    return "b_" + re.sub(r"\W", "_", name)


def mermaid(wires: dict[str, str], blocks: dict[str, dict]) -> str:
    """The flowchart of ``wires`` (input endpoint -> output endpoint) between ``blocks`` (name -> metadata).

    Wires between the same two blocks share one edge, its label their ports
    (:func:`_labels`).
    """
    edges: dict[tuple[str, str], list[tuple[str, str]]] = defaultdict(list)
    for target, source in wires.items():
        src_block, _, src_port = source.partition(".")
        dst_block, _, dst_port = target.partition(".")
        edges[(src_block, dst_block)].append((src_port, dst_port))
    names = list(dict.fromkeys([*blocks, *(b for pair in edges for b in pair)]))
    lines = ["flowchart LR"]
    for name in names:
        kind = blocks.get(name, {}).get("type", "")
        lines.append(f'    {_node(name)}["{name}' + (f"<br/><small>{kind}</small>" if kind else "") + '"]')
    for (src, dst), ports in edges.items():
        label = ", ".join(_labels(ports)).replace('"', "'")
        lines.append(f'    {_node(src)} -->|"{label}"| {_node(dst)}')
    return "\n".join(lines)


def _labels(ports: list[tuple[str, str]]) -> list[str]:
    """An edge's label: each wire's ``source → input`` (the port's name once where they agree); the
    source ports alone for an edge of more than three wires (the audits' monitor reads many)."""
    if len(ports) > 3:
        return sorted({src for src, _ in ports})
    return sorted(src if src == dst else f"{src} → {dst}" for src, dst in ports)

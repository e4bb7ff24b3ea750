"""Diagrams: blocks wired by ``"block.port"`` strings, checked once at build.

``Diagram.build()`` rejects duplicate names, unconnected or doubly
connected inputs, size and unit mismatches and algebraic loops through
feedthrough blocks, naming the blocks and ports involved; it then fixes the
evaluation order and lays every output port out in one contiguous float64
array (the signal memory the master, the blocks and the recorder share).
String ports (an FMU's String variables, a block that wants text) live beside
it: each String output is one small object array, and an input wired to it
is a read-only view of the same array.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .block import Block, Port, Signals
from .errors import DiagramError, closest


def split_endpoint(text: str) -> tuple[str, str]:
    """Split ``"block.port"`` into its block and port names."""
    if not isinstance(text, str) or "." not in text:
        raise DiagramError(f"'{text}' is not of the form 'block.port'")
    block, port = text.split(".", 1)
    if not block or not port:
        raise DiagramError(f"'{text}' is not of the form 'block.port'")
    return block, port


@dataclass
class BuiltDiagram:
    """A checked diagram, ready for the master.

    Attributes
    ----------
    blocks
        In evaluation order.
    memory
        Every output's current value, one float64 array.
    slices
        ``"block.port"`` -> slice of ``memory`` for every output.
    inputs, outputs
        Per block name, the :class:`Signals` views it reads and writes.
    wires
        Input endpoint -> output endpoint.
    strings
        ``"block.port"`` -> object array of every String output (not in ``memory``).
    """

    blocks: list[Block]
    memory: np.ndarray
    slices: dict[str, slice]
    inputs: dict[str, Signals]
    outputs: dict[str, Signals]
    wires: dict[str, str]
    ports: dict[str, Port]
    conversions: tuple = ()  # the unit conversions build() put on wires: Diagram.conversions
    strings: dict[str, np.ndarray] = field(default_factory=dict)

    def initialize_memory(self) -> None:
        """Set every output to its port's initial value (a String's to its text, "" by default)."""
        for endpoint, sl in self.slices.items():
            self.memory[sl] = self.ports[endpoint].initial
        for endpoint, values in self.strings.items():
            initial = self.ports[endpoint].initial
            values[:] = initial if isinstance(initial, str) else ""

    def locate(self, index: int) -> str:
        """The output endpoint (with element) holding ``memory[index]``."""
        for endpoint, sl in self.slices.items():
            if sl.start <= index < sl.stop:
                size = sl.stop - sl.start
                return endpoint if size == 1 else f"{endpoint}[{index - sl.start}]"
        raise IndexError(index)


class Diagram:
    """Blocks and the wires between them."""

    def __init__(self) -> None:
        self.blocks: dict[str, Block] = {}
        self.wires: dict[str, str] = {}
        # (source, dest, unit from, unit to, scale, shift) of each wire build() converts
        self.conversions: list[tuple[str, str, str, str, float, float]] = []

    def add(self, block: Block) -> Block:
        """Add a block; its name must be new."""
        if not isinstance(block, Block):
            raise DiagramError(f"{block!r} is not a Block")
        if block.name in self.blocks:
            raise DiagramError(f"two blocks are named '{block.name}'")
        self.blocks[block.name] = block
        return block

    def connect(self, source: str, dest: str) -> None:
        """Wire output ``source`` ("block.port") to input ``dest``."""
        split_endpoint(source)
        split_endpoint(dest)
        if dest in self.wires:
            raise DiagramError(f"input {dest} is connected twice: to {self.wires[dest]} and {source}")
        self.wires[dest] = source

    def _block(self, name: str, endpoint: str) -> Block:
        if name not in self.blocks:
            raise DiagramError(f"wire endpoint {endpoint}: no block named '{name}'" + closest(name, self.blocks))
        return self.blocks[name]

    def _wire_units(self, source: str, dest: str):
        """The two ends' ports and their units' conversion (None if they do not convert)."""
        from .units import conversion

        sb, sp = split_endpoint(source)
        db, dp = split_endpoint(dest)
        src, dst = self._block(sb, source), self._block(db, dest)
        out, inp = src.output_port(sp), dst.input_port(dp)
        definitions = {**getattr(src, "unit_definitions", {}), **getattr(dst, "unit_definitions", {})}
        return src, out, inp, conversion(out.unit, inp.unit, definitions)

    def _convert_units(self) -> None:
        """Put a :class:`~cosim.library.UnitConversion` on each wire between units that convert.

        It fires with the wire's source (its period and offset). Units that are the same
        under two names (``N.m`` and ``J``) need none; units that do not convert are left for
        :meth:`_check_wires` to refuse. Each conversion is listed in :attr:`conversions`.
        """
        from .library import UnitConversion

        for dest, source in list(self.wires.items()):
            src, out, inp, converted = self._wire_units(source, dest)
            if converted is None or converted == (1.0, 0.0) or out.size != inp.size:
                continue
            name = re.sub(r"\W", "_", f"{dest}_units")
            while name in self.blocks:
                name += "_"
            block = UnitConversion(
                name,
                scale=converted[0],
                shift=converted[1],
                size=out.size,
                unit_in=out.unit,
                unit_out=inp.unit,
                period=src.period,
                offset=src.offset,
            )
            self.add(block)
            self.wires[f"{name}.u"] = source
            self.wires[dest] = f"{name}.y"
            self.conversions.append((source, dest, out.unit, inp.unit, *converted))

    def _check_wires(self) -> None:
        for dest, source in self.wires.items():
            _, out, inp, converted = self._wire_units(source, dest)
            if out.size != inp.size:
                raise DiagramError(f"wire {source} -> {dest}: size {out.size} does not match size {inp.size}")
            if (out.kind == "String") != (inp.kind == "String"):
                raise DiagramError(
                    f"wire {source} -> {dest}: a {out.kind} output cannot feed a {inp.kind} input (text is only "
                    "wired to text)"
                )
            if converted is None:
                raise DiagramError(
                    f"wire {source} -> {dest}: unit '{out.unit}' does not match '{inp.unit}', nor converts to it"
                )
        missing = [
            f"{b.name}.{p.name}"
            for b in self.blocks.values()
            for p in b.inputs
            if f"{b.name}.{p.name}" not in self.wires
        ]
        if missing:
            raise DiagramError("unconnected inputs: " + ", ".join(missing))

    def evaluation_order(self) -> list[Block]:
        """Blocks sorted so that a feedthrough block comes after its sources.

        Raises
        ------
        DiagramError
            On an algebraic loop, naming the blocks on it.
        """
        # Edge source -> dest only where dest's output depends on its input now.
        deps: dict[str, list[str]] = {name: [] for name in self.blocks}
        for dest, source in self.wires.items():
            (db, dp), sb = split_endpoint(dest), split_endpoint(source)[0]
            direct = self.blocks[db].feedthrough and self._block(db, dest).input_port(dp).feedthrough
            if direct and sb not in deps[db]:
                deps[db].append(sb)
        order: list[str] = []
        state: dict[str, int] = {}  # 1 visiting, 2 done

        def visit(name: str, path: list[str]) -> None:
            if state.get(name) == 2:
                return
            if state.get(name) == 1:
                loop = path[path.index(name) :] + [name]
                raise DiagramError("algebraic loop through feedthrough blocks: " + " -> ".join(loop))
            state[name] = 1
            for src in deps[name]:
                visit(src, path + [name])
            state[name] = 2
            order.append(name)

        for name in self.blocks:
            visit(name, [])
        return [self.blocks[n] for n in order]

    def build(self) -> BuiltDiagram:
        """Check the diagram and lay out its signal memory.

        Raises
        ------
        DiagramError
            Naming every problem's blocks and ports.
        """
        if not self.blocks:
            raise DiagramError("the diagram has no blocks")
        for block in self.blocks.values():
            for kind, ports in (("input", block.inputs), ("output", block.outputs)):
                names = [p.name for p in ports]
                if len(set(names)) != len(names):
                    raise DiagramError(f"block '{block.name}' declares an {kind} name twice")
        self._convert_units()
        self._check_wires()
        order = self.evaluation_order()
        slices: dict[str, slice] = {}
        ports: dict[str, Port] = {}
        offset = 0
        extent: dict[str, slice] = {}
        strings: dict[str, np.ndarray] = {}
        for block in order:  # a block's outputs are contiguous, in declaration order
            first = offset
            for port in block.outputs:
                endpoint = f"{block.name}.{port.name}"
                ports[endpoint] = port
                if port.kind == "String":
                    strings[endpoint] = np.full(port.size, "", dtype=object)
                    continue
                slices[endpoint] = slice(offset, offset + port.size)
                offset += port.size
            extent[block.name] = slice(first, offset)
        memory = np.zeros(offset)

        def output_view(endpoint: str) -> np.ndarray:
            return strings[endpoint] if endpoint in strings else memory[slices[endpoint]]

        inputs: dict[str, Signals] = {}
        outputs: dict[str, Signals] = {}
        for block in order:
            views = {}
            for port in block.inputs:
                view = output_view(self.wires[f"{block.name}.{port.name}"])[:]
                view.flags.writeable = False  # a block must not write its sources
                views[port.name] = view
            inputs[block.name] = Signals(views)
            outs = {port.name: output_view(f"{block.name}.{port.name}") for port in block.outputs}
            outputs[block.name] = Signals(outs, memory[extent[block.name]])
        built = BuiltDiagram(
            order, memory, slices, inputs, outputs, dict(self.wires), ports, tuple(self.conversions), strings
        )
        built.initialize_memory()
        for block in order:
            block.bind(inputs[block.name], outputs[block.name])
        return built

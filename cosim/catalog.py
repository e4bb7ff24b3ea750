"""What the registered block types are: their parameters (with defaults and docs) and ports.

For ``cosim blocks [NAME]``. Parameters come from each class's ``__init__``
signature, their one-line docs from the numpydoc ``Parameters`` section of
its docstring. Ports are often set by ``__init__`` from the parameters (a
robot's joint count), so they are read from an instance built with the
defaults; a type that cannot be built without more says so.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass, field
from typing import Any

from .block import Block, Port
from .registry import available, resolve

_SKIPPED = {"self", "name", "period", "offset", "kw", "kwargs"}


@dataclass
class Parameter:
    """One constructor parameter of a block type."""

    name: str
    default: Any  # inspect.Parameter.empty: required
    doc: str = ""

    @property
    def required(self) -> bool:
        return self.default is inspect.Parameter.empty


@dataclass
class BlockType:
    """A registered block type as ``cosim blocks`` shows it."""

    name: str
    cls: type[Block]
    summary: str
    parameters: list[Parameter]
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    ports_note: str = ""  # why the ports are not shown (they need parameters the defaults do not give)
    doc: str = field(default="", repr=False)

    def as_dict(self) -> dict:
        """The type as JSON-ready data."""

        def port(p: Port) -> dict:
            return {"name": p.name, "size": p.size, "unit": p.unit, "description": p.description}

        return {
            "name": self.name,
            "class": f"{self.cls.__module__}:{self.cls.__qualname__}",
            "summary": self.summary,
            "parameters": [
                {
                    "name": p.name,
                    "required": p.required,
                    "default": None if p.required else _jsonable(p.default),
                    "doc": p.doc,
                }
                for p in self.parameters
            ],  # fmt: skip
            "inputs": [port(p) for p in self.inputs],
            "outputs": [port(p) for p in self.outputs],
            "ports_note": self.ports_note,
        }


def _jsonable(value: Any) -> Any:
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return repr(value)


def parameter_docs(doc: str) -> dict[str, str]:
    """Each parameter's description (its first sentence-long line) from a numpydoc ``Parameters`` section.

    ``a, b`` entries document several names at once.
    """
    match = re.search(r"^\s*Parameters\s*\n\s*-{3,}\s*\n(.*?)(?:\n\s*\n\s*\w[\w ]*\n\s*-{3,}|\Z)", doc, re.S | re.M)
    if not match:
        return {}
    docs: dict[str, str] = {}
    names: list[str] = []
    indent = None
    for line in match.group(1).splitlines():
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        if indent is None or depth <= indent:
            indent = depth
            names = [n.strip() for n in line.split(":")[0].split(",") if n.strip()]
            for n in names:
                docs.setdefault(n, "")
        else:
            for n in names:
                docs[n] = (docs[n] + " " + line.strip()).strip()
    return docs


def describe(name: str) -> BlockType:
    """The block type ``name`` (a registered name or ``module:Class``), described.

    Raises
    ------
    InputError
        For an unknown type, with the closest names.
    """
    cls = resolve(name)
    doc = inspect.getdoc(cls) or ""
    docs = parameter_docs(doc)
    try:
        signature = inspect.signature(cls.__init__)
    except (TypeError, ValueError):
        signature = None
    parameters = []
    if signature is not None:
        for p in signature.parameters.values():
            if p.name in _SKIPPED or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            parameters.append(Parameter(p.name, p.default, docs.get(p.name, "")))
    inputs, outputs, note = cls.inputs, cls.outputs, ""
    if all(not p.required for p in parameters):
        try:
            instance = cls("example")
            inputs, outputs = instance.inputs, instance.outputs
            close = getattr(instance, "close", None)
            if close is not None:
                close()
        except Exception as exc:  # noqa: BLE001 - the defaults do not build one: say so, show the class's ports
            note = f"the ports depend on the parameters ({type(exc).__name__}: {exc})"
    else:
        required = ", ".join(p.name for p in parameters if p.required)
        note = f"the ports depend on the parameters (required: {required})"
    summary = doc.split("\n\n")[0].replace("\n", " ") if doc else ""
    return BlockType(name, cls, summary, parameters, tuple(inputs), tuple(outputs), note, doc)


def every_type() -> list[str]:
    """Every registered block type's name (the engine's own, then the entry points'), sorted."""
    return available()


def text(block: BlockType) -> str:
    """``cosim blocks NAME``'s page for one type."""
    lines = [f"{block.name}  ({block.cls.__module__}:{block.cls.__qualname__})", ""]
    if block.summary:
        lines += [block.summary, ""]
    lines.append("parameters:" if block.parameters else "parameters: none")
    for p in block.parameters:
        default = "required" if p.required else f"default {p.default!r}"
        lines.append(f"  {p.name} ({default})" + (f": {p.doc}" if p.doc else ""))
    for label, ports in (("inputs", block.inputs), ("outputs", block.outputs)):
        if ports or not block.ports_note:
            lines.append(f"{label}:" if ports else f"{label}: none")
        for port in ports:
            unit = f" [{port.unit}]" if port.unit else ""
            size = f" x{port.size}" if port.size > 1 else ""
            lines.append(f"  {port.name}{size}{unit}" + (f": {port.description}" if port.description else ""))
    if block.ports_note:
        lines.append(f"ports: {block.ports_note}")
    return "\n".join(lines)

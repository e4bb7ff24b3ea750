"""Ports from an FMU's variables: scalars grouped into array ports (``q[1]``..``q[4]`` become
``q``), power pairs from the model description, and a study's port maps (its names, gains
and units for another tool's variables)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..block import Port
from ..errors import FmuLoadError, InputError, closest
from ..units import Unit, conversion

ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
REAL_TYPES = ("Real", "Float64")
# An FMI variable's type as a port's kind: FMI 2.0's names in FMI 3.0's terms.
PORT_KINDS = {
    "Real": "Float64",
    "Float64": "Float64",
    "Float32": "Float32",
    "Integer": "Int32",
    **{t: t for t in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")},
    "Boolean": "Boolean",
    "Enumeration": "Enumeration",
    "String": "String",  # text: held beside the float64 memory (cosim.diagram)
}


def variable_unit(var: Any) -> str:
    """A variable's unit: its own, else its declared type's (FMI lets either carry it); "" if none."""
    if getattr(var, "unit", None):
        return var.unit
    declared = getattr(var, "declaredType", None)
    return getattr(declared, "unit", None) or ""


def value_count(var: Any) -> int:
    """How many values a variable holds: 1, or an FMI 3 array's elements (its dimensions' product,
    a structural parameter's start value where a dimension names one)."""
    shape = getattr(var, "shape", None) or ()
    if getattr(var, "dimensions", None) and not shape:
        raise FmuLoadError(f"'{var.name}': an array variable whose dimensions cannot be resolved")
    if any(n < 1 for n in shape):
        raise FmuLoadError(
            f"'{var.name}': an array with a dimension of {min(shape)} elements (a port needs at least one)"
        )
    return int(math.prod(shape)) if shape else 1


def group_ports(variables: list[Any], causality: str) -> tuple[list[Port], list[list[Any]]]:
    """Group an FMU's variables of one causality into ports.

    ``q[1]``...``q[n]`` become one port ``q`` of size n, and so does an
    FMI 3 array ``q`` of n elements (its dimensions fixed or given by
    structural parameters); other names stay scalar ports. Every numeric type, Boolean, Enumeration and
    String becomes a port of that ``kind``; the Float64 ports come first (the
    block reads them in one call straight into the signal memory), then the
    others. Binaries and clocks do not become ports.

    Returns
    -------
    ports, members
        The ports and, for each, its variables in element order.

    Raises
    ------
    FmuLoadError
        If array elements are not numbered 1..n, differ in unit or in type.
    """
    groups: dict[str, list[tuple[int, Any]]] = {}
    for var in variables:
        if var.causality != causality or var.type not in PORT_KINDS:
            continue
        if getattr(var, "dimensions", None):  # an FMI 3 array: a port of its own, sized by its shape
            groups[var.name] = [(-1, var)]
            continue
        match = ELEMENT.match(var.name)
        base, index = (match["base"], int(match["index"])) if match else (var.name, 0)
        groups.setdefault(base, []).append((index, var))
    ports, members = [], []
    for base, items in groups.items():
        items.sort(key=lambda item: item[0])
        indices = [i for i, _ in items]
        if indices == [-1]:
            var = items[0][1]
            ports.append(
                Port(
                    base,
                    size=value_count(var),
                    unit=variable_unit(var),
                    description=var.description or "",
                    kind=PORT_KINDS[var.type],
                )
            )
            members.append([var])
            continue
        if indices != [0] and indices != list(range(1, len(items) + 1)):
            raise FmuLoadError(f"variables of port '{base}' are not numbered 1..{len(items)}: {indices}")
        units = {variable_unit(v) for _, v in items}
        if len(units) > 1:
            raise FmuLoadError(f"elements of port '{base}' have different units: {sorted(units)}")
        kinds = {PORT_KINDS[v.type] for _, v in items}
        if len(kinds) > 1:
            raise FmuLoadError(f"elements of port '{base}' have different types: {sorted(kinds)}")
        port = Port(
            base, size=len(items), unit=units.pop(), description=items[0][1].description or "", kind=kinds.pop()
        )
        ports.append(port)
        members.append([v for _, v in items])
    order = sorted(range(len(ports)), key=lambda i: ports[i].kind != "Float64")  # stable: Float64 first
    return [ports[i] for i in order], [members[i] for i in order]


def power_ports(model_description: Path) -> dict[str, tuple[str, str | None]]:
    """Power-port roles and pairs from the FMU's vendor annotations, by port name.

    The project's builder writes them (FMI 2 ``VendorAnnotations/Tool``, FMI 3
    ``Annotations/Annotation``, both named ``adaptive-cosim``); an FMU without
    them simply has no power ports.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(model_description).getroot()
    except (ET.ParseError, OSError):
        return {}
    out = {}
    for holder in root.iter("PowerPorts"):
        for port in holder.iter("PowerPort"):
            if port.get("name") and port.get("role") in ("effort", "flow"):
                out[port.get("name")] = (port.get("role"), port.get("pair"))
    return out


def with_role(port: Port, roles: dict[str, tuple[str, str | None]]) -> Port:
    if port.name not in roles:
        return port
    from dataclasses import replace

    role, pair = roles[port.name]
    return replace(port, role=role, pair=pair)


# --- port mapping: a study's names for another FMU's variables ----------------


@dataclass(frozen=True)
class PortMap:
    """One study port mapped onto an FMU port: ``study value = scale * FMU value + offset``."""

    name: str  # the study's port name
    variable: str  # the FMU's port (variable base name)
    scale: float  # gain times the unit conversion's factor
    unit: str  # the study's unit
    offset: float = 0.0  # the unit conversion's offset (degF to degC), times the gain


def parse_port_maps(ports: dict, fmu_name: str) -> list[tuple[str, str, float, str | None]]:
    """``(study name, FMU variable, gain, unit)`` from a study's ``ports`` table, checked."""
    out = []
    for name, spec in ports.items():
        if isinstance(spec, str):
            spec = {"variable": spec}
        if not isinstance(spec, dict) or "variable" not in spec:
            raise InputError(
                f"ports.{name} of FMU {fmu_name}: expected a variable name or "
                "{ variable = ..., gain = ..., unit = ... }"
            )
        unknown = set(spec) - {"variable", "gain", "unit"}
        if unknown:
            raise InputError(f"ports.{name}: unknown keys {sorted(unknown)} (expected variable, gain, unit)")
        gain = spec.get("gain", 1.0)
        if isinstance(gain, bool) or not isinstance(gain, int | float) or gain == 0 or not math.isfinite(gain):
            raise InputError(f"ports.{name}.gain: expected a finite non-zero number, got {gain!r}")
        out.append((name, str(spec["variable"]), float(gain), spec.get("unit")))
    return out


def map_ports(
    ports: dict,
    in_ports: list[Port],
    out_ports: list[Port],
    fmu_name: str,
    definitions: Mapping[str, Unit] | None = None,
) -> tuple[list[Port], list[Port], dict[str, PortMap]]:
    """Rename FMU ports to the study's names, with their gain and unit conversion.

    Returns
    -------
    tuple
        The renamed inputs and outputs, and each mapped port's :class:`PortMap` by study name.

    Raises
    ------
    InputError
        Naming the ``ports.`` key for an unknown or doubly mapped variable, a clash or an
        inconvertible unit.
    """
    port_maps: dict[str, PortMap] = {}
    by_name = {p.name: p for p in (*in_ports, *out_ports)}
    renamed: dict[str, str] = {}
    for name, variable, gain, unit in parse_port_maps(ports, fmu_name):
        if variable not in by_name:
            raise InputError(
                f"ports.{name}: FMU {fmu_name} has no input or output '{variable}'" + closest(variable, list(by_name))
            )
        if variable in renamed.values():
            raise InputError(f"ports.{name}: FMU variable '{variable}' is already mapped")
        port = by_name[variable]
        converted = conversion(port.unit, unit, definitions) if unit is not None else (1.0, 0.0)
        if converted is None:
            raise InputError(
                f"ports.{name}: FMU {fmu_name}'s '{variable}' is in '{port.unit}', which does not convert to "
                f"'{unit}' (the FMU's unit definitions, or SI names such as m, cm, N.m, rad/s, deg, degC)"
            )
        factor, offset = converted
        if port.kind not in ("Float64", "Float32") and (gain * factor != 1.0 or offset):
            raise InputError(
                f"ports.{name}: FMU {fmu_name}'s '{variable}' is {port.kind}: it takes no gain or unit change"
            )
        renamed[name] = variable
        port_maps[name] = PortMap(name, variable, gain * factor, unit if unit is not None else port.unit, gain * offset)
    taken = set(by_name) - set(renamed.values())
    clash = taken & set(renamed)
    if clash:
        raise InputError(f"ports: {sorted(clash)} already name other ports of FMU {fmu_name}")
    back = {v: k for k, v in renamed.items()}

    def rename(port: Port) -> Port:
        if port.name not in back:
            return replace(port, pair=back.get(port.pair, port.pair)) if port.pair else port
        mapping = port_maps[back[port.name]]
        return replace(
            port,
            name=mapping.name,
            unit=mapping.unit,
            pair=back.get(port.pair, port.pair),
            description=(port.description + f" (FMU variable '{port.name}')").strip(),
        )

    return [rename(p) for p in in_ports], [rename(p) for p in out_ports], port_maps


@dataclass(frozen=True)
class Feedthrough:
    """Whether an FMU's outputs depend on its inputs at the same instant, and by which rule.

    ``rule`` says how the model structure was read: FMI's default (an output
    without ``dependencies`` depends on every input), the listed
    dependencies (with their ``dependenciesKind``), or the study's override.
    """

    direct: bool
    rule: str
    outputs: tuple[str, ...] = ()  # the outputs that depend on an input, by variable name


def model_feedthrough(md: Any, in_vars: list[Any]) -> Feedthrough:
    """Read the model structure's output dependencies as the FMI standard defines them.

    FMI 2.0 (section 2.2.8) and FMI 3.0 (section 2.4.8): an output whose
    ``dependencies`` attribute is absent depends on every known, the inputs
    included; an empty list means none; otherwise the listed knowns. Every
    ``dependenciesKind`` (``dependent``, ``constant``, ``fixed``, ``tunable``,
    ``discrete``) says how a listed input enters the output, and each one
    enters it at the same instant, so each is a direct feedthrough.
    """
    inputs = {id(v) for v in in_vars}
    if not inputs:
        return Feedthrough(False, "the FMU has no inputs")
    by_default, listed = [], []
    for unknown in md.outputs:
        if unknown.dependencies is None:
            by_default.append(unknown.variable.name)
            continue
        if any(id(d) in inputs for d in unknown.dependencies):
            listed.append(unknown.variable.name)
    if by_default:
        rule = f"{len(by_default)} output(s) without 'dependencies' depend on every input (the FMI default)"
        if listed:
            rule += f"; {len(listed)} list an input among their dependencies"
        return Feedthrough(True, rule, tuple(by_default + listed))
    if listed:
        return Feedthrough(True, f"{len(listed)} output(s) list an input among their dependencies", tuple(listed))
    return Feedthrough(False, "every output lists its dependencies, and none is an input")

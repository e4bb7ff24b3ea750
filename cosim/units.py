"""Units as FMI defines them: exponents of the SI base units (kg, m, s, A, K, mol, cd, rad), a
factor and an offset, ``value_SI = factor * value + offset`` (FMI 2.0 section 2.2.2, FMI 3.0
section 2.4.3).

Two units convert when their exponents agree. A unit comes from an FMU's ``UnitDefinitions``
(its ``BaseUnit`` and its ``DisplayUnit`` s) where the FMU defines it, else from its name, read
the Modelica way: factors joined by ``.``, one ``/``, integer exponents (``N.m``, ``m/s2``,
``kg.m2``, ``1/s``), SI prefixes, and the usual non-SI names (``deg``, ``rpm``, ``degC``,
``degF``, ``ft``, ...). A table of our own does this job: the FMI definition is eight integers
and two numbers, and a unit library (pint) reads a different grammar (``m/s**2``, not ``m/s2``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A unit: SI base-unit exponents (in :data:`BASE` order), ``value_SI = factor * value + offset``."""

    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    def times(self, other: Unit, power: int = 1) -> Unit:
        """This unit times ``other ** power`` (no offsets: an offset unit does not multiply)."""
        exponents = tuple(a + power * b for a, b in zip(self.exponents, other.exponents, strict=True))
        return Unit(exponents, self.factor * other.factor**power)


def _base(**exponents: int) -> tuple[int, ...]:
    return tuple(exponents.get(b, 0) for b in BASE)


_ONE = Unit(_base())
_KELVIN = _base(K=1)
# Named units, in SI: the base units, the derived ones with names, and the usual others.
SYMBOLS: dict[str, Unit] = {
    "1": _ONE,
    "kg": Unit(_base(kg=1)),
    "g": Unit(_base(kg=1), 1e-3),
    "m": Unit(_base(m=1)),
    "s": Unit(_base(s=1)),
    "A": Unit(_base(A=1)),
    "K": Unit(_KELVIN),
    "mol": Unit(_base(mol=1)),
    "cd": Unit(_base(cd=1)),
    "rad": Unit(_base(rad=1)),
    "N": Unit(_base(kg=1, m=1, s=-2)),
    "J": Unit(_base(kg=1, m=2, s=-2)),
    "W": Unit(_base(kg=1, m=2, s=-3)),
    "Pa": Unit(_base(kg=1, m=-1, s=-2)),
    "Hz": Unit(_base(s=-1)),
    "C": Unit(_base(A=1, s=1)),
    "V": Unit(_base(kg=1, m=2, s=-3, A=-1)),
    "Ohm": Unit(_base(kg=1, m=2, s=-3, A=-2)),
    "bar": Unit(_base(kg=1, m=-1, s=-2), 1e5),
    "l": Unit(_base(m=3), 1e-3),
    "min": Unit(_base(s=1), 60.0),
    "h": Unit(_base(s=1), 3600.0),
    "deg": Unit(_base(rad=1), math.pi / 180.0),
    "rev": Unit(_base(rad=1), 2.0 * math.pi),
    "rpm": Unit(_base(rad=1, s=-1), 2.0 * math.pi / 60.0),
    "degC": Unit(_KELVIN, 1.0, 273.15),
    "degF": Unit(_KELVIN, 5.0 / 9.0, 273.15 - 32.0 * 5.0 / 9.0),
    "ft": Unit(_base(m=1), 0.3048),
    "in": Unit(_base(m=1), 0.0254),
    "lb": Unit(_base(kg=1), 0.45359237),
    "lbf": Unit(_base(kg=1, m=1, s=-2), 4.4482216152605),
    "%": Unit(_base(), 0.01),
}
PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "m": 1e-3, "c": 1e-2, "d": 0.1, "k": 1e3, "M": 1e6, "G": 1e9}
_FACTOR = re.compile(r"^(?P<symbol>[A-Za-zµ%]+|1)(?P<power>-?\d+)?$")


def parse(name: str) -> Unit | None:
    """A unit from its name (``N.m``, ``m/s2``, ``kg.m2``, ``mN.m``, ``degC``); None if not understood."""
    if name in SYMBOLS:
        return SYMBOLS[name]
    numerator, _, denominator = name.partition("/")
    unit = _ONE
    for part, sign in ((numerator, 1), (denominator.strip("()"), -1)):
        if not part:
            continue
        for factor in part.split("."):
            match = _FACTOR.match(factor)
            symbol = _symbol(match["symbol"]) if match else None
            if symbol is None or (symbol.offset and name != match["symbol"]):
                return None  # unknown, or an offset unit (degC) inside a product
            unit = unit.times(symbol, sign * int(match["power"] or 1))
    return unit


def _symbol(text: str) -> Unit | None:
    if text in SYMBOLS:
        return SYMBOLS[text]
    prefix, rest = text[:1], text[1:]
    if prefix in PREFIXES and rest in SYMBOLS and not SYMBOLS[rest].offset:
        base = SYMBOLS[rest]
        return Unit(base.exponents, base.factor * PREFIXES[prefix])
    return None


def fmu_units(model_description: Any) -> dict[str, Unit]:
    """The units an FMU defines with a ``BaseUnit``, and each ``DisplayUnit`` of them, by name.

    A display unit shows ``value_display = factor * value_unit + offset`` (FMI 2.0; FMI 3.0's
    ``inverse`` display units are left out).
    """
    out: dict[str, Unit] = {}
    for definition in getattr(model_description, "unitDefinitions", None) or []:
        base = definition.baseUnit
        if base is None:
            continue  # only a name: read by :func:`parse`
        unit = Unit(tuple(int(getattr(base, b)) for b in BASE), float(base.factor or 1.0), float(base.offset or 0.0))
        out[definition.name] = unit
        for display in definition.displayUnits or []:
            if getattr(display, "inverse", False):
                continue
            f, o = float(display.factor or 1.0), float(display.offset or 0.0)
            # value_unit = (value_display - o) / f, so value_SI = unit.factor (v - o) / f + unit.offset
            out[display.name] = Unit(unit.exponents, unit.factor / f, unit.offset - unit.factor * o / f)
    return out


def lookup(name: str, definitions: Mapping[str, Unit] | None = None) -> Unit | None:
    """``name`` as the FMU defines it, else as :func:`parse` reads it."""
    if definitions and name in definitions:
        return definitions[name]
    return parse(name)


def conversion(
    unit_from: str, unit_to: str, definitions: Mapping[str, Unit] | None = None
) -> tuple[float, float] | None:
    """``(scale, offset)`` with ``value[unit_to] = scale * value[unit_from] + offset``.

    None when the units do not convert (different exponents, or one not understood). An empty
    unit matches anything, and a unit converts to itself, as before any definition.
    """
    if unit_from == unit_to or not unit_from or not unit_to:
        return 1.0, 0.0
    a, b = lookup(unit_from, definitions), lookup(unit_to, definitions)
    if a is None or b is None or a.exponents != b.exponents:
        return None
    return a.factor / b.factor, (a.offset - b.offset) / b.factor

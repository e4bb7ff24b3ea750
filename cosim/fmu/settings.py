"""A study's parameters and start values for an FMU, checked against its variables' types."""

from __future__ import annotations

from typing import Any

from ..errors import InputError, closest
from .ports import ELEMENT, REAL_TYPES, value_count


def resolve_settings(variables: dict[str, Any], parameters: dict, start: dict, fmu: str) -> list[tuple[Any, Any]]:
    """The study's parameters and start values as (variable, checked value) pairs, in the order given.

    An array port's base name (``q0`` for ``q0[1]``..``q0[4]``) takes a list.

    Raises
    ------
    InputError
        For an unknown variable (with the closest names), a parameter given as a start value
        or the reverse, a constant, a list of the wrong length, or a value of the wrong type.
    """
    arrays: dict[str, list[str]] = {}
    for vname in variables:
        match = ELEMENT.match(vname)
        if match:
            arrays.setdefault(match["base"], []).append(vname)
    settings = []
    for table, want_parameter in ((parameters, True), (start, False)):
        label = "parameter" if want_parameter else "start value"
        for key, value in table.items():
            if key in variables:
                names, values = [key], [value]
            elif key in arrays:
                names = sorted(arrays[key], key=lambda n: int(ELEMENT.match(n)["index"]))
                if not isinstance(value, (list, tuple)) or len(value) != len(names):
                    raise InputError(
                        f"{label} '{key}' of FMU {fmu} is an array of {len(names)}: give a list of {len(names)} values"
                    )
                values = list(value)
            else:
                raise InputError(f"FMU {fmu} has no variable '{key}'" + closest(key, [*variables, *arrays]))
            for vname, v in zip(names, values, strict=True):
                var = variables[vname]
                if getattr(var, "dimensions", None):  # an FMI 3 array: a list of all its values
                    count = value_count(var)
                    if not isinstance(v, (list, tuple)) or len(v) != count:
                        raise InputError(
                            f"{label} '{key}' of FMU {fmu} is an array of {count}: give a list of {count} values"
                        )
                is_parameter = var.causality == "parameter"
                if is_parameter != want_parameter or var.variability == "constant":
                    kind = "a parameter" if is_parameter else f"a variable of causality {var.causality}"
                    raise InputError(
                        f"'{vname}' of FMU {fmu} is {kind}; "
                        + ("set it under parameters" if is_parameter else "it cannot be set as a parameter")
                    )
                if getattr(var, "dimensions", None):
                    settings.append((var, tuple(checked_value(var, x, fmu) for x in v)))
                else:
                    settings.append((var, checked_value(var, v, fmu)))
    return settings


# The values each FMI integer type holds (FMI 2.0's Integer is a 32-bit int).
INTEGER_RANGES = {
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "Integer": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
FLOAT32_MAX = 3.4028234663852886e38


def checked_value(var: Any, value: Any, fmu: str) -> Any:
    """``value`` if it suits the variable: its type (a Float64 as float), its type's range (UInt8
    0..255, ...), an enumeration's items, and the variable's own ``min`` and ``max``; else an
    InputError naming the variable, the value and what it allows."""
    kind = var.type
    ok = {
        "Boolean": isinstance(value, bool),
        "String": isinstance(value, str),
    }.get(kind)
    if ok is None:
        if kind in REAL_TYPES or kind == "Float32":
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:  # integers and enumerations
            ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok:
        raise InputError(f"'{var.name}' of FMU {fmu} is {kind}; got {type(value).__name__} {value!r}")
    _check_range(var, value, fmu)
    return value


def _check_range(var: Any, value: Any, fmu: str) -> None:
    """The type's range, an enumeration's items and the declared ``min`` / ``max`` (FMI: min <= start <= max)."""
    kind, where = var.type, f"'{var.name}' of FMU {fmu}"
    if kind in INTEGER_RANGES:
        low, high = INTEGER_RANGES[kind]
        if not low <= value <= high:
            raise InputError(f"{where} is {kind}, which holds {low}..{high}; got {value}")
    if kind == "Float32" and abs(value) > FLOAT32_MAX:
        raise InputError(f"{where} is Float32, which holds magnitudes up to {FLOAT32_MAX:.4g}; got {value!r}")
    if kind == "Enumeration":
        items = {int(item.value): item.name for item in getattr(var.declaredType, "items", None) or []}
        if items and value not in items:
            listed = ", ".join(f"{v} ({n})" for v, n in sorted(items.items()))
            raise InputError(f"{where} is an enumeration of {listed}; got {value}")
    if kind in ("Boolean", "String"):
        return
    declared = var.declaredType
    low = var.min if var.min is not None else getattr(declared, "min", None)
    high = var.max if var.max is not None else getattr(declared, "max", None)
    if low is not None and value < float(low) or high is not None and value > float(high):
        bounds = f"{low if low is not None else '-inf'}..{high if high is not None else 'inf'}"
        raise InputError(f"{where} must lie in its declared range {bounds} (min..max); got {value!r}")

"""A study's parameters and start values for an FMU, checked against its variables' types."""

from __future__ import annotations

from typing import Any

from ..errors import InputError, closest
from .ports import ELEMENT, REAL_TYPES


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
                is_parameter = var.causality == "parameter"
                if is_parameter != want_parameter or var.variability == "constant":
                    kind = "a parameter" if is_parameter else f"a variable of causality {var.causality}"
                    raise InputError(
                        f"'{vname}' of FMU {fmu} is {kind}; "
                        + ("set it under parameters" if is_parameter else "it cannot be set as a parameter")
                    )
                settings.append((var, checked_value(var, v, fmu)))
    return settings


def checked_value(var: Any, value: Any, fmu: str) -> Any:
    """``value`` if it suits the variable's type (a Float64 as float), else an InputError naming it."""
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
    return value

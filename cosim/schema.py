"""Strict checking of TOML tables: unknown keys and wrong types are errors.

Used by the study loader and the plant builder so that every file the
engine reads reports problems the same way: the file, the key path, what was
expected and, for a misspelt key, the closest valid keys.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import StudyError, closest

_TYPE_NAMES = {
    str: "a string",
    int: "an integer",
    float: "a number",
    bool: "true or false",
    dict: "a table",
    list: "an array",
}


@dataclass(frozen=True)
class Key:
    """One allowed key of a table: its type(s) and whether it is required."""

    types: tuple[type, ...]
    required: bool = False


def key(*types: type, required: bool = False) -> Key:
    """Shorthand for :class:`Key`; ``float`` also admits integers."""
    return Key(types, required)


def describe(types: tuple[type, ...]) -> str:
    """Name the expected types in words."""
    return " or ".join(_TYPE_NAMES.get(t, t.__name__) for t in types)


def type_ok(value: Any, types: tuple[type, ...]) -> bool:
    """Whether ``value`` is of one of ``types`` (bools are not numbers)."""
    if isinstance(value, bool):
        return bool in types
    if isinstance(value, int) and float in types:
        return True
    return isinstance(value, types)


def where(path: Path | str, dotted: str) -> str:
    """Format a location as ``file: key``."""
    return f"{path}: {dotted}" if dotted else str(path)


def check_table(
    table: Any,
    spec: Mapping[str, Key],
    path: Path | str,
    dotted: str,
    error: type[Exception] = StudyError,
) -> dict[str, Any]:
    """Check one table against its allowed keys and types.

    Parameters
    ----------
    table
        The value read from the file.
    spec
        Allowed keys and their :class:`Key`.
    path
        The file, for messages.
    dotted
        The table's key path (e.g. ``"blocks.ctrl"``), for messages.
    error
        The exception class to raise.

    Returns
    -------
    dict
        The table, unchanged.

    Raises
    ------
    error
        On a value that is not a table, an unknown key, a missing required
        key or a wrong type.
    """
    if not isinstance(table, dict):
        raise error(f"{where(path, dotted)}: expected a table, got {type(table).__name__}")
    for name, value in table.items():
        full = f"{dotted}.{name}" if dotted else name
        if name not in spec:
            raise error(f"{where(path, full)}: unknown key{closest(name, spec)}")
        if not type_ok(value, spec[name].types):
            raise error(
                f"{where(path, full)}: expected {describe(spec[name].types)}, got {type(value).__name__} {value!r}"
            )
    for name, k in spec.items():
        if k.required and name not in table:
            full = f"{dotted}.{name}" if dotted else name
            raise error(f"{where(path, full)}: required key is missing")
    return table

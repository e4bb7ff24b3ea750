"""TOML values written on one line, for settings (``key=value``) and files people read.

Scalars are written by tomli-w (its escaping of strings, floats with every
digit); arrays are joined on one line here, since tomli-w puts each element
on a line of its own (a robot file's 4 x 4 matrix would take 24 lines).
"""

from __future__ import annotations

from typing import Any

import tomli_w


def inline(value: Any) -> str:
    """``value`` as TOML on one line: floats keep every digit, so a reader gets exactly this value.

    Raises
    ------
    TypeError
        For a value TOML cannot hold (None, an object).
    """
    if isinstance(value, list | tuple):
        return "[" + ", ".join(inline(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ " + ", ".join(f"{tomli_w.dumps({k: 0}).split(' = ')[0]} = {inline(v)}" for k, v in value.items()) + " }"
        )
    if hasattr(value, "item") and not isinstance(value, str):  # a numpy scalar
        value = value.item()
    try:
        return tomli_w.dumps({"v": value})[len("v = ") :].rstrip("\n")
    except TypeError as exc:
        raise TypeError(f"cannot write {value!r} as TOML") from exc

"""Checks shared by the controller blocks' parameters."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any, Literal, get_args, get_origin

import numpy as np

from cosim.errors import InputError, closest


def vector_of(value: float | Sequence[float], size: int, label: str) -> np.ndarray:
    """``value`` as a float vector of ``size``: one number for all, or exactly ``size`` numbers.

    Raises
    ------
    InputError
        Naming ``label`` when the size is wrong.
    """
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if arr.shape != (size,):
        raise InputError(f"{label} must be a number or a list of {size} numbers")
    return arr


def choice(value: object, allowed: Collection[str] | Any, label: str) -> str:
    """``value`` if it is one of the ``allowed`` strings of a block's option.

    ``allowed`` is a collection of strings or the option's ``Literal[...]`` type
    (one definition for the annotation and the check).

    Raises
    ------
    InputError
        Naming ``label``, the allowed values and the closest one.
    """
    if get_origin(allowed) is Literal:
        allowed = get_args(allowed)
    if not isinstance(value, str) or value not in allowed:
        options = ", ".join(repr(a) for a in sorted(allowed))
        hint = closest(value, sorted(allowed)) if isinstance(value, str) else ""
        raise InputError(f"{label} must be one of {options}, got {value!r}" + hint)
    return value

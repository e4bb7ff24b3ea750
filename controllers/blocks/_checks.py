"""Checks shared by the controller blocks' parameters."""

from __future__ import annotations

from collections.abc import Collection, Sequence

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


def choice(value: object, allowed: Collection[str], label: str) -> str:
    """``value`` if it is one of the ``allowed`` strings of a block's option.

    Raises
    ------
    InputError
        Naming ``label``, the allowed values and the closest one.
    """
    if not isinstance(value, str) or value not in allowed:
        options = ", ".join(repr(a) for a in sorted(allowed))
        hint = closest(value, sorted(allowed)) if isinstance(value, str) else ""
        raise InputError(f"{label} must be one of {options}, got {value!r}" + hint)
    return value

"""Checks shared by the controller blocks' parameters."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.errors import InputError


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

"""The blocks' compiled kernels, compiled when a run first calls them.

A block's hot loop is a plain function in its module; :func:`compiled` gives
numba's version of it (from numba's cache after the first run), importing
numba only then. Building a diagram (``cosim check``), listing blocks or
importing the controllers does not import numba, which costs about 0.3 s
of a short run's start.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any


@cache
def compiled(fn: Callable) -> Callable:
    """``numba.njit(cache=True)(fn)``, made once per function."""
    from numba import njit

    return njit(cache=True)(fn)


class Deferred:
    """Stands in ``owner.attribute`` for ``fn``'s compiled version: the first call compiles ``fn``,
    puts it in its place (so later calls go to numba directly) and runs it.

    A block binds ``compiled(fn)`` itself in ``reset``, so that in a run the first firing's output
    leaves the block as it found it (the block contract); this serves a block called directly.
    """

    __slots__ = ("owner", "attribute", "fn")

    def __init__(self, owner: object, attribute: str, fn: Callable):
        self.owner, self.attribute, self.fn = owner, attribute, fn

    def __call__(self, *args: Any) -> Any:
        kernel = compiled(self.fn)
        setattr(self.owner, self.attribute, kernel)
        return kernel(*args)

"""Where the blocks' compiled kernels come from: :mod:`controllers.blocks.native`, imported when a run
first needs it.

Building a diagram (``cosim check``), listing blocks or importing the
controllers does not import numba, which costs about 0.3 s of a short
run's start; a block's ``reset`` (or its first direct call) does.
"""

from __future__ import annotations

from functools import cache


@cache
def native():
    """:mod:`controllers.blocks.native`, the I/O blocks' kernels (numba imported with it)."""
    from . import native as module

    return module


class NativeKernels:
    """For a block whose firings run in :mod:`controllers.blocks.native`: its ``warm`` loads them
    (a sweep's worker server, :mod:`cosim.warm`)."""

    @classmethod
    def warm(cls) -> None:
        native()

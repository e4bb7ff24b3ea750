"""Optional numba compilation of the hot recursion.

With ``ADAPTIVE_COSIM_JIT=1`` in the environment, functions decorated with
:func:`jit` are compiled by ``numba.njit(cache=True)``; otherwise they run
as plain numpy. Compilation is opt-in until the speed issue makes it the
default, so that tests and short studies do not pay the compile time.
"""

from __future__ import annotations

import os


def jit(fn):
    """``numba.njit(cache=True)(fn)`` when enabled, else ``fn`` unchanged."""
    if os.environ.get("ADAPTIVE_COSIM_JIT") == "1":
        import numba

        return numba.njit(cache=True)(fn)
    return fn

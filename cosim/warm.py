"""What a sweep's worker server loads before it forks the workers, so that each starts warm.

A local sweep's workers fork from multiprocessing's "forkserver", a server
process that lives as long as the sweeping process. Imported there (its
preload), this module loads what every run would otherwise load again in
each worker: the engine, Arrow, FMPy, and every registered block type with what
its first run loads (:meth:`cosim.block.Block.warm`: numba's cached
kernels, the compiled recursion). A worker forked afterwards has all of it
in memory. The server is started with one BLAS thread (``cosim.sweep``), as
numpy reads the count when it loads.
"""

from __future__ import annotations

import importlib
import logging

logger = logging.getLogger("cosim.warm")


def warm_up() -> None:
    """Import the engine and every registered block type's module, and warm each type."""
    engine = ("numpy", "pyarrow", "pyarrow.parquet", "cosim.runner", "cosim.sweep", "cosim.tomlw")
    engine += ("fmpy", "fmpy.fmi2", "fmpy.fmi3", "fmpy.model_description", "fmpy.validation")  # an FMU: 0.1 s
    for module in engine:
        importlib.import_module(module)
    from .registry import available, resolve

    for name in available():
        try:
            resolve(name).warm()
        except Exception as exc:  # noqa: BLE001 - a block that cannot warm here loads in its run, as before
            logger.warning("block type %s: warm-up failed: %s: %s", name, type(exc).__name__, exc)


warm_up()

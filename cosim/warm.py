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


def warm_engine() -> None:
    """What a worker's first run loaded beyond the imports (it ran 0.1-0.17 s longer than its
    second, measured): FMPy's XML parser, the C loop and monitors, the shipped plants' specs and a
    first Parquet table. None of it starts a thread: the server forks afterwards."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .fmubuild import BuildError, load_plant_spec, shipped_plants
    from .fused import library
    from .recorder import _arrow_column

    try:
        importlib.import_module("lxml.etree")  # FMPy reads a model description with it where it is installed
    except ImportError:
        pass
    library()
    for folder in sorted(shipped_plants().iterdir()):
        if (folder / "fmu.toml").is_file():
            try:
                load_plant_spec(folder)
            except BuildError:  # a base (fmus/arm) is no plant of its own
                pass
    column = _arrow_column(np.zeros(1), np.float64)  # as the recorder makes them: pa.array would import pandas
    pq.write_table(pa.Table.from_arrays([column], names=["t"]), pa.BufferOutputStream(), use_dictionary=[])


def warm_up() -> None:
    """Import the engine and every registered block type's module, and warm each type."""
    engine = ("numpy", "pyarrow", "pyarrow.parquet", "cosim.runner", "cosim.sweep", "cosim.tomlw")
    engine += ("fmpy", "fmpy.fmi2", "fmpy.fmi3", "fmpy.model_description", "fmpy.validation")  # an FMU: 0.1 s
    for module in engine:
        importlib.import_module(module)
    try:
        warm_engine()
    except Exception as exc:  # noqa: BLE001 - what cannot warm here loads in the first run, as before
        logger.warning("engine warm-up failed: %s: %s", type(exc).__name__, exc)
    from .registry import available, resolve

    for name in available():
        try:
            resolve(name).warm()
        except Exception as exc:  # noqa: BLE001 - a block that cannot warm here loads in its run, as before
            logger.warning("block type %s: warm-up failed: %s: %s", name, type(exc).__name__, exc)


warm_up()

"""Where the project keeps what it builds, outside the source tree: plant FMUs and numba's
compiled functions, both keyed by content so a stale entry is never used; which FMUs' model
descriptions passed validation, by content; and the content hash of a file
(:func:`sha256_file`), which FMUs and log parts are identified by.

The root is ``$XDG_CACHE_HOME/adaptive-cosim`` (``~/.cache/adaptive-cosim``).
``$COSIM_CACHE_DIR`` moves the FMU cache and ``$NUMBA_CACHE_DIR`` numba's.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def cache_root() -> Path:
    """The user cache folder of the project."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "adaptive-cosim"


def valid_fmus_dir() -> Path:
    """Where :func:`cosim.fmu.open_fmu` notes the FMUs whose model description FMPy validated:
    an empty file per FMU content hash and FMPy version (the schemas come with FMPy)."""
    return cache_root() / "valid-fmus"


def fmu_cache_dir() -> Path:
    """Where built FMUs are kept: ``$COSIM_CACHE_DIR`` or ``<root>/fmus``."""
    if os.environ.get("COSIM_CACHE_DIR"):
        return Path(os.environ["COSIM_CACHE_DIR"])
    return cache_root() / "fmus"


def use_numba_cache() -> Path:
    """Point numba's on-disk cache (``njit(cache=True)``) at ``<root>/numba`` unless
    ``$NUMBA_CACHE_DIR`` is set, so compiling never writes ``__pycache__`` into the
    source tree (or fails on a read-only install). Call it before the first
    ``njit(cache=True)`` function is defined; numba reads the setting then.

    Returns
    -------
    Path
        The cache folder numba uses.
    """
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        folder = str(cache_root() / "numba")
        os.environ["NUMBA_CACHE_DIR"] = folder  # worker processes inherit it
        config = sys.modules.get("numba.core.config")
        if config is not None:  # numba imported first: its config has read the env already
            config.CACHE_DIR = folder
    return Path(folder)

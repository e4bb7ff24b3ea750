"""Shared fixtures: the test FMUs, built from C sources through the project's build path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"
TEST_FMUS = Path(__file__).resolve().parent / "fmus"


@pytest.fixture(scope="session", autouse=True)
def _private_fmu_cache(tmp_path_factory: pytest.TempPathFactory):
    """Build into a session cache so tests never depend on a user's cache.

    Subprocesses (CLI tests) inherit the variable.
    """
    old = os.environ.get("COSIM_CACHE_DIR")
    os.environ["COSIM_CACHE_DIR"] = str(tmp_path_factory.mktemp("fmu-cache"))
    yield
    if old is None:
        os.environ.pop("COSIM_CACHE_DIR", None)
    else:
        os.environ["COSIM_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def msd_fmu(_private_fmu_cache):
    """Mass-spring-damper FMUs by FMI version: ``msd_fmu[2]``, ``msd_fmu[3]``."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(ROOT / "fmus" / "msd", v) for v in (2, 3)}


@pytest.fixture(scope="session")
def faulty_fmu(_private_fmu_cache):
    """Fault-injection integrator FMUs by FMI version."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "faulty", v) for v in (2, 3)}

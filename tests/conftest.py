"""Shared fixtures: the test FMUs, built from C sources through the project's build path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
STUDIES = ROOT / "studies"
TEST_FMUS = Path(__file__).resolve().parent / "fmus"


def shared_fmu_cache() -> Path:
    """The tests' FMU cache: ``$COSIM_TEST_CACHE_DIR``, else ``<user cache>/adaptive-cosim/test-fmus``.

    Builds are keyed by the hash of everything that goes into them, so the
    cache is shared between test sessions (CMake runs once per plant change,
    not once per session) and kept apart from the user's own FMU cache.
    """
    from cosim.cache import cache_root

    return Path(os.environ.get("COSIM_TEST_CACHE_DIR") or cache_root() / "test-fmus")


@pytest.fixture(scope="session", autouse=True)
def _private_fmu_cache():
    """Build into the tests' cache so tests never depend on a user's cache.

    Subprocesses (CLI tests) inherit the variable.
    """
    old = os.environ.get("COSIM_CACHE_DIR")
    os.environ["COSIM_CACHE_DIR"] = str(shared_fmu_cache())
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


@pytest.fixture(scope="session")
def typed_fmu(_private_fmu_cache):
    """Integer and Boolean ports beside Float64 ones, by FMI version."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "typed", v) for v in (2, 3)}


@pytest.fixture(scope="session")
def widths_fmu(_private_fmu_cache):
    """An input and an output of every FMI 3.0 numeric type and Boolean (FMI 3.0 only)."""
    from cosim.fmubuild import build_fmu

    return build_fmu(TEST_FMUS / "widths", 3)


@pytest.fixture(scope="session")
def arrays_fmu(_private_fmu_cache):
    """FMI 3.0 arrays sized by a structural parameter (``arrays_fmu[3]``), the same as scalars in FMI 2.0."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "arrays", v) for v in (2, 3)}


@pytest.fixture(scope="session")
def ball_fmu(_private_fmu_cache):
    """A model-exchange bouncing ball (state, time and input events, an end on purpose), FMI 2.0 and 3.0."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "ball", v) for v in (2, 3)}


@pytest.fixture(scope="session")
def wall_fmu(_private_fmu_cache):
    """A mass on a penalty wall whose ``defect`` makes the wall return more energy than it stored (FMI 3.0)."""
    from cosim.fmubuild import build_fmu

    return build_fmu(TEST_FMUS / "wall", 3)


@pytest.fixture(scope="session")
def stiff_fmu(_private_fmu_cache):
    """A stiff linear chain offering model exchange and co-simulation, FMI 2.0 and 3.0."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "stiff", v) for v in (2, 3)}


@pytest.fixture(scope="session")
def text_fmu(_private_fmu_cache):
    """String input, parameter and output, FMI 2.0 and 3.0."""
    from cosim.fmubuild import build_fmu

    return {v: build_fmu(TEST_FMUS / "text", v) for v in (2, 3)}

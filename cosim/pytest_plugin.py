"""pytest on co-simulation results.

Installed as a pytest plugin (entry point ``pytest11``). The session-scoped
``cosim_run`` fixture runs a study (or one case of it) once per test session
and hands back its :class:`~cosim.results.StudyResult`::

    def test_pd_beats_p(cosim_run):
        result = cosim_run("studies/msd_pd.toml")
        result.assert_ok()
        assert result.cases["pd"].metrics["tracking_rms"] < 0.5 * result.cases["p"].metrics["tracking_rms"]
        x = result.log("pd")["plant.x"]
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import pytest

from .results import StudyResult
from .runner import run_study
from .study import load_study


@pytest.fixture(scope="session")
def cosim_run(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., StudyResult]:
    """Run a study once per session: ``cosim_run(path, case=None, settings=())``."""
    done: dict[tuple, StudyResult] = {}

    def run(study: str | Path, case: str | None = None, settings: Iterable[str] = ()) -> StudyResult:
        settings = tuple(settings)
        key = (str(Path(study).resolve()), case, settings)
        if key not in done:
            loaded = load_study(study, settings)
            out = tmp_path_factory.mktemp(f"cosim-{loaded.name}")
            done[key] = run_study(loaded, out, [case] if case else None, progress=False)
        return done[key]

    return run

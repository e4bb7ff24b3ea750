"""pytest on co-simulation results.

Installed as a pytest plugin (entry point ``pytest11``). The session-scoped
``cosim_run`` fixture runs a study (or one case of it) once per test session
and hands back its summary and logs::

    def test_pd_beats_p(cosim_run):
        result = cosim_run("studies/msd_pd.toml")
        result.assert_ok()
        assert result.metrics("pd")["tracking_rms"] < 0.5 * result.metrics("p")["tracking_rms"]
        x = result.log("pd")["plant.x"]
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from .recorder import Log, load_log
from .runner import StudyRun, run_study
from .study import load_study


@dataclass
class StudyResult:
    """A study run, as a test sees it."""

    run: StudyRun

    @property
    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` contents."""
        return self.run.summary

    @property
    def out_dir(self) -> Path:
        """The result folder."""
        return self.run.out_dir

    def assert_ok(self) -> None:
        """Fail the test with the run's error if it did not succeed."""
        if self.summary["status"] != "ok":
            pytest.fail(f"study {self.summary['study']} failed: {self.summary['error']}")

    def metrics(self, case: str | None = None) -> dict[str, Any]:
        """A case's metrics (the only case if there is one), or the comparisons."""
        cases = self.summary["cases"]
        if case is None:
            if len(cases) != 1:
                raise KeyError(f"the study has cases {sorted(cases)}: name one")
            case = next(iter(cases))
        return cases[case]["metrics"]

    def log(self, case: str | None = None) -> Log:
        """A case's recorded log."""
        logs = self.run.logs
        if case is None:
            if len(logs) != 1:
                raise KeyError(f"the study has logs for {sorted(logs)}: name one")
            case = next(iter(logs))
        return load_log(logs[case])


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
            done[key] = StudyResult(run_study(loaded, out, [case] if case else None, progress=False))
        return done[key]

    return run

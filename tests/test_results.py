"""Typed results: summary.json is StudyResult.to_json, read back equal; results are read-only and pickle."""

from __future__ import annotations

import dataclasses
import json
import pickle

import pytest

from cosim.results import StudyResult, SweepRow
from cosim.runner import run_study
from cosim.study import load_study

from .conftest import STUDIES


@pytest.fixture(scope="module")
def msd_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("results") / "run"
    return run_study(load_study(STUDIES / "msd_pd.toml", ["study.duration=2.0"]), out, progress=False)


def test_summary_json_is_the_results_json_and_reads_back_equal(msd_result):
    text = (msd_result.out_dir / "summary.json").read_text()
    assert text == json.dumps(msd_result.to_json(), indent=2) + "\n"  # byte for byte
    again = StudyResult.read(msd_result.out_dir)
    assert again == msd_result and again.to_json() == msd_result.to_json()
    assert set(again.logs) == {"p", "pd"} and again.log("pd")["plant.x"].shape == msd_result.log("pd")["plant.x"].shape
    assert list(json.loads(text)) == [
        *("status", "study", "error", "sim_time_s", "wall_time_s", "cases", "metrics", "audits"),
        *("settings", "versions", "report"),
    ]


def test_a_result_is_read_only_and_pickles(msd_result):
    with pytest.raises(dataclasses.FrozenInstanceError):
        msd_result.status = "failed"
    with pytest.raises(TypeError, match="read-only"):
        msd_result.cases["pd"].metrics["tracking_rms"] = 0.0
    with pytest.raises(TypeError, match="read-only"):
        msd_result.cases.pop("pd")
    assert pickle.loads(pickle.dumps(msd_result)) == msd_result
    row = dataclasses.replace(SweepRow.of("abc", msd_result), wall_time_s=1.5)
    assert pickle.loads(pickle.dumps(row)) == row  # rows come back from worker processes
    assert SweepRow.from_json(json.loads(json.dumps(row.to_json()))) == row
    assert row.metrics["pd"] == msd_result.cases["pd"].metrics


def test_the_only_case_and_a_missing_case(msd_result):
    with pytest.raises(KeyError, match="name one"):
        msd_result.case()
    with pytest.raises(KeyError, match="no case 'pdd'"):
        msd_result.case("pdd")
    assert msd_result.case("pd").status == "ok"


def test_the_versions_a_result_records_are_those_importlib_metadata_finds():
    """Read from the dist-info folders' names (no METADATA parsed): for every installed distribution
    with such a folder, the version importlib.metadata gives, the first on sys.path winning."""
    from importlib import metadata

    from cosim.runner import _normal, installed_versions, package_versions

    found = installed_versions()
    dists = [d for d in metadata.distributions() if str(getattr(d, "_path", "")).endswith(".dist-info")]
    assert len(dists) > 20
    for dist in dists:
        name = dist.metadata["Name"]
        assert found[_normal(name)] == metadata.version(name), name
    versions = package_versions()
    assert versions["numpy"] == metadata.version("numpy") and versions["adaptive-cosim"] == metadata.version(
        "adaptive-cosim"
    )

"""SSP 1.0 out and in (cosim/ssp.py): a study exported, read back by FMPy's SSP reader, run on this master
with the study's own results, and run by FMPy's SSP master as that master steps systems."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import numpy as np
import pytest

from cosim.errors import InputError, StudyError
from cosim.recorder import load_log
from cosim.ssp import load_ssp, study_tables

from .conftest import ROOT, STUDIES

pytest.importorskip("pythonfmu")


def cosim_cli(*args):
    done = subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return done


def _differing(a, b) -> list[str]:
    return [s for s in a.signals if s in b.layout and not np.array_equal(a[s], b[s])]


@pytest.fixture(scope="module")
def msd_ssp(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ssp")
    cosim_cli("export-ssp", STUDIES / "msd_pd.toml", folder / "msd.ssp", "--case", "pd")
    return folder / "msd.ssp"


def test_the_export_is_an_ssp_fmpys_reader_accepts_with_its_fmus_wires_and_parameters(msd_ssp):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(msd_ssp))  # validated against the SSP 1.0 schema
    components = {c.name: c for c in ssd.system.elements}
    assert set(components) == {"plant", "reference", "controller"}
    assert all(c.source == f"resources/{name}.fmu" for name, c in components.items())
    assert {(c.name, c.kind) for c in components["controller"].connectors} == {
        ("r", "input"), ("y", "input"), ("u", "output"), ("e", "output")}  # fmt: skip
    wires = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert wires == {("reference", "y", "controller", "r"), ("plant", "x", "controller", "y"),
                     ("controller", "u", "plant", "F")}  # fmt: skip
    (binding,) = components["plant"].parameterBindings
    values = {p.name: float(p.value) for p in binding.parameterValues[0].parameters}
    assert values == {"m": 1.0, "k": 4.0, "c": 0.4}
    with zipfile.ZipFile(msd_ssp) as archive:
        assert sorted(archive.namelist()) == ["SystemStructure.ssd", "resources/controller.fmu",
                                              "resources/plant.fmu", "resources/reference.fmu"]  # fmt: skip


def test_the_ssp_runs_on_this_master_as_the_study_does_bit_for_bit(msd_ssp, tmp_path):
    """Its rates and decimation travel in the annotation; the plant is the study's FMI 2.0 build."""
    cosim_cli("run", msd_ssp, "--out", tmp_path / "ssp", "--quiet")
    cosim_cli("run", STUDIES / "msd_pd.toml", "--case", "pd", "--set", "plant.fmi_version=2", "--out",
              tmp_path / "study", "--quiet")  # fmt: skip
    system, study = load_log(tmp_path / "ssp" / "default" / "log"), load_log(tmp_path / "study" / "pd" / "log")
    assert len(system) == len(study) == 5001 and _differing(system, study) == []
    assert system.metadata["blocks"]["controller"]["period"] == 2  # the PID at 500 Hz, as in the study


@pytest.mark.slow
def test_figure5s_adaptive_case_round_trips_through_ssp_bit_for_bit(tmp_path):
    """The WAM with its array parameters, six blocks as FMUs at four rates."""
    settings = ["--set", "study.duration=1.5"]
    cosim_cli("export-ssp", STUDIES / "fig5_joint_sine.toml", tmp_path / "f5.ssp", "--case", "adaptive", *settings)
    cosim_cli("run", tmp_path / "f5.ssp", "--out", tmp_path / "ssp", "--quiet")
    cosim_cli("run", STUDIES / "fig5_joint_sine.toml", "--case", "adaptive", "--set", "plant.fmi_version=2",
              *settings, "--out", tmp_path / "study", "--quiet")  # fmt: skip
    system, study = load_log(tmp_path / "ssp" / "default" / "log"), load_log(tmp_path / "study" / "adaptive" / "log")
    assert _differing(system, study) == [] and "adaptive.a_hat" in system.layout
    assert np.max(np.abs(system["adaptive.a_hat"][-1])) > 0.1


def test_fmpys_ssp_master_runs_the_export_with_its_own_scheme(msd_ssp):
    """FMPy's simulate_ssp steps every component at one step and then passes the outputs on (Jacobi):
    each output it records at t is the one after the step from t, so the sine source reads one step on."""
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(msd_ssp), stop_time=2.0, step_size=0.001)
    t = result["time"]
    assert np.allclose(result["reference.y"], 0.1 * np.sin(2 * np.pi * 0.5 * (t + 0.001)), rtol=0, atol=1e-12)
    assert np.all(np.isfinite(result["plant.x"])) and np.max(np.abs(result["plant.x"])) < 0.2


def test_a_system_this_master_cannot_wire_is_named(tmp_path, msd_ssp):
    with zipfile.ZipFile(msd_ssp) as archive:
        archive.extractall(tmp_path / "x")
    ssd = tmp_path / "x" / "SystemStructure.ssd"
    text = ssd.read_text().replace('startConnector="x"', 'startConnector="x[2]"')
    ssd.write_text(text)
    with pytest.raises(StudyError, match=r"plant\.x -> controller\.y: connects elements \[\(2, 1\)\]"):
        study_tables(ssd)
    (tmp_path / "bad.ssp").write_text("not a zip")
    with pytest.raises(InputError, match="not an SSP archive"):
        load_ssp(tmp_path / "bad.ssp")

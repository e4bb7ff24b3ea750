"""Blocks exported as FMUs (cosim export-fmu, through pythonfmu): the same results in this master as the
block in process, and the same outputs in FMPy's simulate_fmu."""

from __future__ import annotations

import subprocess
import sys
import zlib

import numpy as np
import pytest

from cosim.recorder import load_log
from cosim.runner import run_study
from cosim.study import load_study

from .conftest import ROOT, STUDIES

pytest.importorskip("pythonfmu")

FIG5 = STUDIES / "fig5_joint_sine.toml"


def _export(block: str, case: str, out) -> None:
    done = subprocess.run([sys.executable, "-m", "cosim", "export-fmu", FIG5, block, out, "--case", case],
                          capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    assert done.returncode == 0, done.stderr


def _as_fmu(tmp_path, block: str, case: str, period: int, cases: str = "") -> tuple:
    """Figure 5's case with ``block`` replaced by its exported FMU, and the case in process: both logs."""
    _export(block, case, tmp_path / f"{block}.fmu")
    study = tmp_path / "as_fmu.toml"
    study.write_text(
        f'[study]\nextends = "{FIG5}"\nduration = 1.5\n[blocks.{block}]\ntype = "FMU"\nfmu = "{block}.fmu"\n'
        f"period = {period}\n{cases}"
    )
    with_fmu = run_study(load_study(study), tmp_path / "fmu", [case], progress=False, report=False)
    with_fmu.assert_ok()
    run_study(load_study(FIG5, ["study.duration=1.5"]), tmp_path / "py", [case], progress=False, report=False)
    return load_log(tmp_path / "fmu" / case / "log"), load_log(tmp_path / "py" / case / "log")


def _same(a, b, signals) -> list[str]:
    return [s for s in signals if not np.array_equal(a[s], b[s])]


@pytest.mark.slow
def test_the_exported_pd_runs_figure5_as_the_block_does_bit_for_bit(tmp_path):
    """No step of delay: the master sets the inputs, reads the outputs (computed then), steps."""
    fmu, block = _as_fmu(tmp_path, "pd", "pd", 2)
    assert _same(fmu, block, ["pd.tau", "plant.q", "plant.theta_m", "reference.e", "adaptive.tau_ff"]) == []
    assert np.ptp(fmu["pd.tau"]) > 1.0  # a real comparison: the torques swing


@pytest.mark.slow
def test_the_exported_adaptive_controller_reproduces_the_in_process_one_bit_for_bit(tmp_path):
    # The case as Figure 5's, but for its storage audit, which reads the adaptive block's own metadata.
    fmu, block = _as_fmu(tmp_path, "adaptive", "adaptive", 20, "[cases.adaptive]\n[comparisons]\n")
    assert _same(fmu, block, ["adaptive.tau_ff", "adaptive.a_hat", "plant.q", "reference.e", "pd.tau"]) == []
    assert np.max(np.abs(fmu["adaptive.a_hat"][-1])) > 0.1  # it adapted


@pytest.mark.slow
def test_the_exported_adaptive_controller_runs_in_fmpy_with_the_blocks_outputs(tmp_path):
    """FMPy's own master (simulate_fmu), random constant inputs: the outputs the block gives itself."""
    from fmpy import read_model_description, simulate_fmu

    from cosim import registry
    from cosim.block import RunContext
    from cosim.fused import detached_signals
    from cosim.runner import FmuFiles, block_parameters

    path = tmp_path / "adaptive.fmu"
    _export("adaptive", "adaptive", path)
    inputs = [v.name for v in read_model_description(str(path)).modelVariables if v.causality == "input"]
    rng = np.random.default_rng(3)
    values = {name: 0.3 * rng.standard_normal() for name in inputs}
    dt, times = 0.005, np.arange(0.0, 0.2 + 0.0025, 0.005)
    signals = np.array([(t, *values.values()) for t in times], dtype=[("time", float)] + [(n, float) for n in inputs])
    outputs = ["tau_ff[1]", "tau_ff[4]", "a_hat[3]"]
    result = simulate_fmu(str(path), stop_time=0.2, step_size=dt, output_interval=dt, input=signals, output=outputs)
    study = load_study(FIG5)
    spec = next(b for b in study.case("adaptive").blocks if b.name == "adaptive")
    cls = registry.resolve(spec.type)
    block = cls("adaptive", **block_parameters(cls, spec, FmuFiles(study)))
    u, y = detached_signals(block)
    block.reset(RunContext(0.0, 2.5e-4, dt, np.random.default_rng([0, zlib.crc32(b"adaptive")]), None))
    for name, value in values.items():
        port, _, index = name.partition("[")
        u[port][int(index.rstrip("]")) - 1] = value
    expected = []
    for t in times:
        block.output(t, u, y)
        expected.append((y.tau_ff[0], y.tau_ff[3], y.a_hat[2]))
        block.update(t, u)
    assert np.array_equal(np.column_stack([result[name] for name in outputs]), np.array(expected))
    assert np.ptp(result["tau_ff[1]"]) > 0  # the feedforward moved as the estimates adapted


def test_export_fmu_names_a_missing_block_and_refuses_the_plant(tmp_path):
    for block, message in (("nope", "no block 'nope'; the blocks: plant, trajectory"), ("plant", "an FMU already")):
        done = subprocess.run([sys.executable, "-m", "cosim", "export-fmu", FIG5, block, tmp_path / "x.fmu"],
                              capture_output=True, text=True, cwd=ROOT)  # fmt: skip
        assert done.returncode == 2 and message in done.stderr and not (tmp_path / "x.fmu").exists()

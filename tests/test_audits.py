"""Audits of energy and passivity, from logs only."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from cosim.audits import run_audits
from cosim.errors import StudyError
from cosim.recorder import load_log
from cosim.runner import run_study
from cosim.study import load_study

from .conftest import ROOT, STUDIES
from .test_adaptive import TEST_STUDIES

ACTIVE = """
[study]
duration = 6.0
step = 0.001

[plant]
fmu = "msd"
parameters = { x0 = 0.1 }

[blocks.zero]
type = "Constant"
parameters = { value = 0.0, unit = "m" }

[blocks.controller]
type = "PID"
parameters = { kp = 50.0, kd = 5.0, unit_in = "m", unit_out = "N" }

[blocks.active]
type = "tests.helpers:ActiveDamper"
parameters = { c = 3.0, on = 1.0 }

[blocks.total]
type = "Sum"
parameters = { signs = [1.0, 1.0], unit = "N" }

[wires]
"controller.r" = "zero.y"
"controller.y" = "plant.x"
"active.v" = "plant.v"
"total.u0" = "controller.u"
"total.u1" = "active.f"
"plant.F" = "total.y"

[audits.plant_energy]
kind = "energy_balance"
stored = "plant.E"
supplied = "plant.W"
dissipated = "plant.D"
tolerance = 1e-8

[audits.plant_passivity]
kind = "passivity"
effort = "total.y"
flow = "plant.v"
stored = "plant.E"

[audits.element_passivity]   # the element delivers f . v to the plant, so it receives -f . v
kind = "passivity"
effort = "active.f"
flow = "plant.v"
sign = -1.0
"""


def test_passive_plant_with_pd_passes_every_audit(cosim_run):
    result = cosim_run(STUDIES / "msd_pd.toml", case="pd")
    verdicts = result.audits["pd"]
    assert set(verdicts) == {"plant_energy", "plant_passivity", "force_interface"}
    assert all(v.passed for v in verdicts.values()), verdicts
    assert verdicts["plant_energy"].detail["recomputed_work_relative_gap"] < 1e-12


def test_an_active_element_fails_passivity_in_the_window_it_was_switched_on(tmp_path):
    path = tmp_path / "active.toml"
    path.write_text(ACTIVE)
    run = run_study(load_study(path), tmp_path / "out", progress=False)
    assert run.error is None, run.error
    verdicts = run.audits["default"]
    assert verdicts["plant_energy"].passed and verdicts["plant_passivity"].passed
    element = verdicts["element_passivity"]
    assert not element.passed
    start, end = element.window
    assert start <= 1.0 + 1e-9 and end > 1.0  # the window contains the switch-on
    assert element.worst < -1e-3


@pytest.mark.slow
def test_lyapunov_and_eq35_balance_pass_on_the_rigid_ideal_plant(cosim_run):
    verdicts = cosim_run(TEST_STUDIES / "lyapunov_rigid.toml").audits["default"]
    v = verdicts["lyapunov"]
    assert v.passed, v.detail
    assert v.detail["eq35_residual_relative"] < 1e-2  # the adaptation law and its integrator
    assert v.detail["eq34_residual_relative"] < 1e-2  # V - V(0) = -int s^T K_D s
    assert v.detail["V_end"] < v.detail["V0"]
    assert verdicts["plant_energy"].passed


def test_interface_energy_shrinks_linearly_with_the_controller_period(tmp_path):
    periods = [1, 2, 4, 8]
    injected = []
    for p in periods:
        settings = [f"blocks.controller.period={p}", f"record.decimation={p}", "study.duration=5.0"]
        run = run_study(
            load_study(STUDIES / "msd_pd.toml", settings), tmp_path / f"p{p}", ["pd"], progress=False, report=False
        )
        assert run.error is None, run.error
        injected.append(abs(run.audits["pd"]["force_interface"].worst))
    order = np.polyfit(np.log(periods), np.log(injected), 1)[0]
    assert 0.8 < order < 1.3, (injected, order)  # a zero-order hold: first order in the period


def test_cosim_audit_recomputes_the_same_verdicts_from_the_logs(tmp_path):
    out = tmp_path / "run"
    run = run_study(load_study(STUDIES / "msd_pd.toml", ["study.duration=3.0"]), out, progress=False)
    recorded = run.audits
    for case in ("p", "pd"):
        log = load_log(out / case / "log")
        again = {k: v.as_dict() for k, v in run_audits(log, log.metadata["audits"]).items()}
        assert json.loads(json.dumps(again)) == {k: v.as_dict() for k, v in recorded[case].items()}
    done = subprocess.run([sys.executable, "-m", "cosim", "audit", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == (0 if all(v.passed for c in recorded.values() for v in c.values()) else 1)
    assert "plant_passivity" in done.stdout and "force_interface" in done.stdout
    empty = subprocess.run(
        [sys.executable, "-m", "cosim", "audit", str(tmp_path)], capture_output=True, text=True, cwd=ROOT
    )
    assert empty.returncode == 2 and "holds no case logs" in empty.stderr


def test_bad_audit_tables_are_rejected(tmp_path):

    path = tmp_path / "bad.toml"
    path.write_text(ACTIVE.replace('kind = "energy_balance"', 'kind = "energy_balanse"'))
    with pytest.raises(StudyError, match="audits.plant_energy.kind: 'energy_balanse'; did you mean 'energy_balance'"):
        load_study(path)
    path.write_text(ACTIVE.replace("sign = -1.0", "sgn = -1.0"))
    with pytest.raises(StudyError, match="audits.element_passivity.sgn: unknown key; did you mean 'sign'"):
        load_study(path)
    path.write_text(ACTIVE.replace("sign = -1.0", 'sign = "-1"'))
    with pytest.raises(StudyError, match=r"audits.element_passivity.sign: expected a number, got '-1'"):
        load_study(path)
    path.write_text(ACTIVE.replace('flow = "plant.v"\nsign', "sign"))
    with pytest.raises(StudyError, match="audits.element_passivity: give either bond"):
        load_study(path)


def test_an_audit_spec_holds_its_defaults_and_gives_back_the_table_as_written():
    from cosim.audits import PassivityAudit, audit_spec

    table = {"kind": "passivity", "tolerance": 1, "bond": "plant.F"}
    spec = audit_spec("p", table)
    assert isinstance(spec, PassivityAudit) and spec.sign == 1.0 and spec.stored_minimum == 0.0
    assert spec.table() == table and list(spec.table()) == list(table)  # what the log records, in order
    assert audit_spec("p", spec.table()) == spec


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_power_ports_come_from_the_model_description(version):
    from fmpy.validation import validate_fmu

    from cosim import FmuBlock
    from cosim.fmubuild import build_fmu

    fmu = build_fmu(ROOT / "fmus" / "wam4", version)
    assert validate_fmu(str(fmu)) == []  # the annotations keep the schema valid
    with FmuBlock("plant", fmu) as block:
        ports = {p.name: p for p in (*block.inputs, *block.outputs)}
    assert (ports["tau_cmd"].role, ports["tau_cmd"].pair) == ("effort", "omega_m")
    assert (ports["tau_m"].role, ports["tau_m"].pair) == ("effort", "omega_m")
    assert ports["omega_m"].role == "flow" and ports["q"].role is None


def test_a_bond_on_an_input_port_audits_the_signal_wired_to_it(cosim_run):
    result = cosim_run(STUDIES / "msd_pd.toml", case="pd")
    bonds = result.log("pd").metadata["bonds"]
    assert bonds["plant.F"] == {"effort": "controller.u", "flow": "plant.v"}
    verdict = result.audits["pd"]["plant_passivity"]
    assert verdict.passed and verdict.detail["effort"] == "controller.u"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_storage_audits_inertia_product_is_the_mass_matrix_with_rotors(seed):
    from controllers.audits import inertia_product
    from controllers.dynamics.closed_forms import mass_matrix, rotor_inertia_matrix
    from controllers.dynamics.robot_files import find_robot
    from controllers.dynamics.slotine_li import true_parameters
    from controllers.dynamics.tree import from_robot, random_tree

    rng = np.random.default_rng(seed)
    for tree in (from_robot(find_robot("wam4")), random_tree(7, rng, rotors=3)):
        a = true_parameters(tree, rng.uniform(0.1, 1.0, (tree.n, 3)))  # friction must drop out
        product = inertia_product(tree)
        for _ in range(5):
            q, v = rng.uniform(-np.pi, np.pi, tree.n), rng.normal(size=tree.n)
            expected = (mass_matrix(tree, q) + rotor_inertia_matrix(tree)) @ v
            assert np.allclose(product(q, v, a), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "settings, message",
    [
        (
            ["audits.typo.kind='passivity'", "audits.typo.bond='plant.Fx'"],
            r"audits.typo.bond: 'plant.Fx' is not a declared",
        ),
        (
            ["metrics.laps.kind='rms'", "metrics.laps.signal='plant.x'", "metrics.laps.every=50.0"],
            r"metrics.laps.every",
        ),
        (["metrics.late.kind='rms'", "metrics.late.signal='plant.x'", "metrics.late.stop=-1.0"], r"metrics.late.stop"),
    ],
)
def test_a_bad_audit_or_metric_key_is_refused_before_any_case_runs(tmp_path, settings, message):
    """Every key is resolved against the built diagrams first: nothing simulates, nothing is written."""
    out = tmp_path / "run"
    run = run_study(load_study(STUDIES / "msd_pd.toml", settings), out, progress=False, report=False)
    assert run.exit_code == 2 and re.search(message, str(run.error)), run.error
    assert run.cases == {} and run.sim_time_s == 0.0
    assert not any(out.rglob("part-*.parquet"))


def test_a_metric_that_fails_on_the_log_marks_its_case_failed_and_keeps_its_entry(tmp_path):
    """A failure after the simulation keeps what was recorded: here a window that holds no logged row
    (logged every 0.1 s, measured over 0.52-0.53 s)."""
    settings = [
        "study.duration=3.0",
        "record.decimation=100",
        "metrics.gap.kind='rms'",
        "metrics.gap.signal='plant.x'",
        "metrics.gap.start=0.52",
        "metrics.gap.stop=0.53",
    ]
    out = tmp_path / "run"
    run = run_study(load_study(STUDIES / "msd_pd.toml", settings), out, progress=False, report=False)
    first = next(iter(run.cases.values()))
    assert run.exit_code == 2 and first.status == "failed" and "no recorded rows" in first.error, first
    assert first.rows > 0 and (out / first.log).is_dir()
    saved = json.loads((out / "summary.json").read_text())
    assert saved["status"] == "failed" and saved["cases"] == {k: c.to_json() for k, c in run.cases.items()}


@pytest.mark.slow
def test_the_storage_audit_uses_the_k_d_the_loop_ran_with(cosim_run):
    """A --set of the P.D.'s K_D reaches the V audit: eq. 34 (V - V(0) = -int s^T K_D s) still balances
    with K_D halved, which it would not with a copy of the old K_D in the study."""
    halved = "blocks.pd.parameters.kd=[87.25, 73.36, 30.845, 12.9625]"
    result = cosim_run(TEST_STUDIES / "lyapunov_rigid.toml", settings=[halved])
    detail = result.audits["default"]["lyapunov"].detail
    log = result.log("default")
    assert log.metadata["blocks"]["pd"]["kd"] == [87.25, 73.36, 30.845, 12.9625]
    assert detail["eq34_residual_relative"] < 1e-2, detail
    # The check can fail: the same log audited with the study's old K_D (what a copy would have held).
    from controllers.audits import slotine_li_storage
    from cosim.recorder import Log

    stale = json.loads(json.dumps(log.metadata))
    stale["blocks"]["pd"]["kd"] = [174.5, 146.72, 61.69, 25.925]
    spec = dict(log.metadata["audits"]["lyapunov"])
    wrong = slotine_li_storage(Log(log._table, stale), "lyapunov", spec)
    assert wrong.detail["eq34_residual_relative"] > 1e-2, wrong.detail


def test_the_storage_audit_keys_are_checked_before_the_run(tmp_path):
    study = TEST_STUDIES / "lyapunov_rigid.toml"
    for i, (settings, message) in enumerate(
        (
            (
                ["audits.lyapunov.kd=[1.0, 1.0, 1.0, 1.0]"],
                r"audits.lyapunov.kd: not an audit key: the audit reads the K_D",
            ),
            (["audits.lyapunov.pd='motors'"], r"audits.lyapunov.pd: block 'motors' records no K_D"),
            (["audits.lyapunov.adaptive='adaptve'"], r"audits.lyapunov.adaptive: no block 'adaptve'.*adaptive"),
            (["audits.lyapunov.tolerence=1e-3"], r"audits.lyapunov.tolerence: unknown key.*tolerance"),
        )
    ):
        run = run_study(load_study(study, settings), tmp_path / str(i), progress=False, report=False)
        assert run.exit_code == 2 and re.search(message, str(run.error)), run.error
        assert run.cases == {}

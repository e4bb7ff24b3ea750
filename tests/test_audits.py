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
    recomputed = verdicts["plant_energy"].checks[1]  # the work from the held force and the displacement
    assert recomputed.value < 1e-12 * recomputed.scale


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
    assert element.value > 1e-3 and element.unit == "J"  # the energy it gave beyond what it holds (nothing)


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
        injected.append(abs(run.audits["pd"]["force_interface"].detail["injected_J"]))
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
    assert done.returncode == (0 if all(v.ok for c in recorded.values() for v in c.values()) else 3)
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
    assert isinstance(spec, PassivityAudit) and spec.sign == 1.0 and spec.stored is None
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
    wrong = slotine_li_storage(Log(log.table(), stale), "lyapunov", spec)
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


WALL = """
[study]
duration = 0.2
step = 1e-4

[plant]
fmu = "{fmu}"
parameters = {{ defect = {defect}, naive_books = {naive} }}

[blocks.none]
type = "Constant"
parameters = {{ value = 0.0, unit = "N" }}

[wires]
"plant.F" = "none.y"

[record]
decimation = {decimation}

[audits.plant_energy]
kind = "energy_balance"
stored = "plant.E"
supplied = "plant.W"
dissipated = "plant.D"
tolerance = 1e-6

[audits.wall_passivity]       # the wall's port: the mass's force on it with the mass's velocity
kind = "passivity"
bond = "plant.F_wall"
stored = "plant.E_wall"
"""


def _wall(tmp_path, wall_fmu, defect: float, decimation: int = 1, naive: int = 0):
    path = tmp_path / f"wall_{defect}_{decimation}_{naive}.toml"
    path.write_text(WALL.format(fmu=wall_fmu.as_posix(), defect=defect, decimation=decimation, naive=naive))
    run = run_study(load_study(path), tmp_path / path.stem, progress=False, report=False)
    assert run.error is None, run.error
    return run.audits["default"], load_log(tmp_path / path.stem / "default" / "log")


def test_a_wall_that_returns_more_than_it_stored_fails_its_port_passivity(tmp_path, wall_fmu):
    """The contact's dissipation inequality over every window: a passive wall passes to integration
    accuracy; a spring 20 % stiffer on the way out (the plant's own books still balance) fails, in the
    window of the rebound, by about what it returned beyond its spring's energy. Over the whole bounce
    the defective wall still took energy (its damper): a bound on the running total, the audit's
    earlier form, passed it."""
    passive, log = _wall(tmp_path, wall_fmu, 0.0)
    assert log["plant.x"].max() > 0.005  # it did hit the wall, deeply
    assert passive["plant_energy"].passed and passive["wall_passivity"].passed, passive
    assert passive["wall_passivity"].value < 1e-9 * passive["wall_passivity"].scale + 1e-12
    defective, log = _wall(tmp_path, wall_fmu, 0.2)
    assert defective["plant_energy"].passed  # its books close: the balance cannot see this defect
    verdict = defective["wall_passivity"]
    assert not verdict.passed and verdict.unit == "J"
    taken = log["plant.D"].ravel()  # what the wall took beyond its spring, by its own books
    returned = np.max(np.maximum.accumulate(taken) - taken)  # what it gave back of that
    assert taken[-1] > 10 * returned  # on the whole, it took energy
    assert verdict.value == pytest.approx(returned, rel=1e-3)
    lo, hi = verdict.window
    x = log["plant.x"].ravel()
    inside = log.t[x > 0]
    assert inside[0] <= lo < hi <= inside[-1] + 2e-4  # within the contact


def test_a_wall_whose_books_miss_its_defect_fails_the_energy_balance(tmp_path, wall_fmu):
    """The energy balance checks a plant's books: the defective wall booking only its damper's c v^2
    as dissipated (not the energy its spring returned beyond what it stored) fails by far, where with
    its books right it passed (test above)."""
    naive, _ = _wall(tmp_path, wall_fmu, 0.2, naive=1)
    verdict = naive["plant_energy"]
    assert not verdict.passed and verdict.value > 100 * verdict.bound, verdict.describe()
    assert not naive["wall_passivity"].passed  # the port sees it whatever the books say


def test_verdicts_do_not_depend_on_the_logging_rate(tmp_path, wall_fmu):
    """The monitors integrate at the master's rate: a log at every tick and one at every 50th give the
    same verdicts, figure for figure."""
    fine, _ = _wall(tmp_path, wall_fmu, 0.2, decimation=1)
    coarse, _ = _wall(tmp_path, wall_fmu, 0.2, decimation=50)
    for name in fine:
        assert fine[name].checks == coarse[name].checks, name
        assert fine[name].window == coarse[name].window


LATE = """
[study]
duration = 4.0
step = 0.001

[plant]
fmu = "msd"

[blocks.reference]
type = "Sine"
parameters = { amplitude = 0.1, frequency = 0.5, unit = "m" }

[blocks.controller]
type = "PID"
period = 2
parameters = { kp = 400.0, kd = 0.0, unit_in = "m", unit_out = "N" }

[blocks.hold]
type = "tests.helpers:LateHold"
parameters = { unit = "N" }

[wires]
"controller.r" = "reference.y"
"controller.y" = "plant.x"
"hold.u" = "controller.u"
"plant.F" = "WIRED"

[audits.force_interface]      # the plant's own work: it sees what the hold really delivered
kind = "interface"
effort = "controller.u"
flow = "plant.v"
supplied = "plant.W"
"""


@pytest.mark.parametrize("late", [False, True])
def test_a_late_hold_injects_more_than_a_zero_order_hold_and_fails_the_interface_audit(tmp_path, late):
    """A correct 500 Hz hold of a P controller injects energy (about half the loop's work) but no more
    than its first-order term says: it passes. The same hold switching one master tick (1 ms) late
    injects about twice that: it fails, bound to a tenth of the first-order term."""
    path = tmp_path / "late.toml"
    path.write_text(LATE.replace("WIRED", "hold.y" if late else "controller.u"))
    run = run_study(load_study(path), tmp_path / "out", progress=False, report=False)
    assert run.error is None, run.error
    verdict = run.audits["default"]["force_interface"]
    assert verdict.detail["injected_relative_to_work"] > 0.2  # either way the hold feeds the loop
    if late:
        assert not verdict.passed and verdict.value > 0.5 * verdict.scale, verdict.describe()
    else:
        assert verdict.passed and verdict.value < 0.01 * verdict.scale, verdict.describe()


EXPECTED = ACTIVE.replace(
    "sign = -1.0\n", 'sign = -1.0\nexpect = "fail"\nreason = "the active damper feeds the loop on purpose"\n'
)


def test_an_expected_failure_keeps_the_run_ok_and_an_unexpected_one_makes_it_audit_failed(tmp_path):
    """One verdict, one meaning: the console line, summary.json and cosim audit say the same, and a
    verdict the study does not expect is status audit_failed, exit code 3, for cosim run and cosim audit."""
    for name, text, status, code in (
        ("expected", EXPECTED, "ok", 0),
        ("unexpected", ACTIVE, "audit_failed", 3),
        ("stale", EXPECTED.replace("c = 3.0", "c = -3.0"), "audit_failed", 3),  # a damper now: it passes
    ):
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        out = tmp_path / name
        done = subprocess.run(
            [sys.executable, "-m", "cosim", "run", str(path), "--out", str(out)],
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        assert done.returncode == code, (name, done.stdout, done.stderr)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == status
        verdict = summary["audits"]["default"]["element_passivity"]
        assert verdict["ok"] == (status == "ok") and summary["cases"]["default"]["audits_ok"] == (status == "ok")
        assert verdict["unit"] == "J" and verdict["bound"] == pytest.approx(verdict["tolerance"] * verdict["scale"])
        line = next(x for x in done.stdout.splitlines() if "element_passivity" in x)
        again = subprocess.run([sys.executable, "-m", "cosim", "audit", str(out)], capture_output=True, text=True)
        assert again.returncode == code
        assert line.strip().removeprefix("audit ") in again.stdout  # the same words and figures
    assert "fail (expected)" in line or "PASS (expected to fail)" in line


def test_an_expected_failure_needs_its_reason(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(ACTIVE.replace("sign = -1.0\n", 'sign = -1.0\nexpect = "fail"\n'))
    with pytest.raises(StudyError, match=r'audits.element_passivity.reason: required with expect = "fail"'):
        load_study(path)
    path.write_text(ACTIVE.replace("[audits.element_passivity]", '[audits."element.passivity"]'))
    with pytest.raises(StudyError, match=r"an audit name is letters, digits"):
        load_study(path)
    path.write_text(ACTIVE.replace("sign = -1.0\n", 'sign = -1.0\nexpect = "maybe"\n'))
    with pytest.raises(StudyError, match=r'audits.element_passivity.expect: "pass" or "fail"'):
        load_study(path)
    path.write_text(
        ACTIVE.replace(
            'flow = "plant.v"\nstored = "plant.E"\n', 'flow = "plant.v"\nstored = "plant.E"\nstored_minimum = -1.0\n'
        )
    )
    with pytest.raises(StudyError, match=r"audits.plant_passivity.stored_minimum: no longer a key"):
        load_study(path)


def _wam(tmp_path, name: str, settings: list[str], wires: str = ""):
    """studies/wam_pd_sine.toml for 2 s, with ``settings`` and extra blocks and wires."""
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[study]\nextends = "{(STUDIES / "wam_pd_sine.toml").as_posix()}"\nduration = 2.0\n{wires}')
    run = run_study(load_study(path, settings), tmp_path / name, progress=False, report=False)
    assert run.error is None, run.error
    return run.audits["default"]


def _negative_damper(c: float, on: float, velocity: str, torque: str, into: str) -> str:
    """Study tables adding a negative damper ``c velocity`` (4 joints, from ``on``) to ``torque``, fed ``into``."""
    return f"""
[blocks.active]
type = "tests.helpers:ActiveDamper"
parameters = {{ c = {c}, on = {on}, size = 4, unit_in = "rad/s", unit_out = "N.m" }}

[blocks.total]
type = "Sum"
parameters = {{ signs = [1.0, 1.0], size = 4, unit = "N.m" }}

[wires]
"active.v" = "{velocity}"
"total.u0" = "{torque}"
"total.u1" = "active.f"
"{into}" = "total.y"
"""


# an element that feeds energy in through the motor port: a negative damper on the motor velocities
ACTIVE_MOTORS = (
    _negative_damper(0.002, 1.0, "plant.omega_m", "motors.tau_m", "plant.tau_cmd")
    + """
[audits.torque_interface]
enabled = false

[audits.element_passivity]    # the element delivers f . omega_m to the plant: it receives -f . omega_m
kind = "passivity"
effort = "active.f"
flow = "plant.omega_m"
sign = -1.0
"""
)


def test_an_element_that_feeds_the_wam_through_its_motor_port_fails_on_its_side(tmp_path):
    """A negative damper on the motor velocities, switched on at 1 s beside the P.D.: the plant's port
    stays passive (it is the plant's property), the element's own side fails, with the energy it fed in."""
    verdicts = _wam(tmp_path, "active", [], ACTIVE_MOTORS)
    assert verdicts["plant_energy"].passed and verdicts["motor_port_passivity"].passed
    element = verdicts["element_passivity"]
    assert not element.passed and element.window[0] == pytest.approx(1.0, abs=1e-3)
    # It fed in what a damper c omega^2 would have taken, at least a joule in one second.
    assert element.value > 1.0 and element.value == pytest.approx(element.detail["supplied_end_J"] * -1, rel=1e-9)


def test_the_wam_audits_give_the_same_verdicts_logged_at_4_khz_and_at_500_hz(tmp_path):
    """The monitors integrate at the master's 4 kHz: a log of every tick and one of every 8th (where
    500 Hz samples alias the torque ripple) give the same figures for every audit."""
    fine = _wam(tmp_path, "fine", ["record.decimation=1"])
    coarse = _wam(tmp_path, "coarse", ["record.decimation=8"])
    assert set(fine) == {"plant_energy", "motor_port_passivity", "torque_interface"}
    for name in fine:
        assert fine[name].checks == coarse[name].checks, name
        assert fine[name].window == coarse[name].window, name


def _figure5_storage(tmp_path, case: str, duration: float, *settings: str):
    """The lyapunov verdict of one Figure-5 case run for ``duration`` s."""
    study = load_study(STUDIES / "fig5_joint_sine.toml", [f"study.duration={duration}", *settings])
    run = run_study(study, tmp_path, [case], progress=False, report=False)
    assert run.error is None, run.error
    return run.audits[case]["lyapunov"]


@pytest.mark.slow
def test_the_storage_balance_closes_on_the_full_plant_and_says_what_moved_v(tmp_path):
    """Figure 5's adaptive case for 2 s: V's change is the sum of the balance's terms to integration
    accuracy, and the terms say why the P.D.'s dissipation of the links' s does not happen: the loop
    sees the motor side (the measurement term gives back nearly all of it)."""
    verdict = _figure5_storage(tmp_path, "adaptive", 2.0)
    assert verdict.passed and verdict.value < 1e-5 * verdict.scale, verdict.describe()
    terms = verdict.detail["terms_J"]
    assert set(terms) == {"kd", "friction", "actuator", "transmission", "controller", "measurement", "adaptation"}
    assert terms["kd"] < -10.0 and terms["measurement"] > 0.9 * -terms["kd"]
    change = verdict.detail["V_end"] - verdict.detail["V0"]
    assert sum(terms.values()) == pytest.approx(change, abs=1e-5 * verdict.scale)


@pytest.mark.slow
def test_the_storage_balance_on_the_rigid_plant_holds_for_a_minute(tmp_path):
    """Figure 5's adaptive case on the rigid plant for 60 s: the balance closes well within its
    tolerance. Only the applied torque is constant over a hold; the plant's torque beyond it (its
    friction beyond the model's) is continuous. Integrated as if held, it made the residual drift
    by 1.1e-5 J/s, and the check failed at 60 s (5.5e-4 J against a bound of 5.1e-4 J)."""
    closure = _figure5_storage(tmp_path, "adaptive_rigid", 60.0).checks[0]
    assert closure.passed and closure.value < 0.2 * closure.bound, closure  # measured 4.3e-5 J of 5.1e-4 J


@pytest.mark.slow
@pytest.mark.parametrize("case", ["adaptive", "adaptive_rigid"])
def test_the_storage_balance_read_part_by_part_is_the_balance_of_the_whole_log(tmp_path, case):
    """The storage audit reads its log part by part (a hold spanning two parts carries the row
    before into the next): on a log cut into 333-row parts it gives what the same log held in memory
    as one table gives, to round-off, on the plant with its own dynamics and on the one that applies
    the command at once (where the holds' cross products differ)."""
    from controllers.audits import slotine_li_storage
    from cosim.recorder import Log

    parts = _figure5_storage(tmp_path, case, 1.0, "record.chunk_rows=333").detail
    log = load_log(tmp_path / case / "log")
    assert len(list(log.chunks(["plant.q"]))) == -(-len(log) // 333)  # the parts the audit read one by one
    spec = dict(log.metadata["audits"]["lyapunov"])
    whole = slotine_li_storage(Log(log.table(), log.metadata), "lyapunov", spec).detail
    scale = max(abs(v) for v in whole["terms_J"].values())
    for term, value in whole["terms_J"].items():
        assert parts["terms_J"][term] == pytest.approx(value, abs=1e-12 * scale), term
    for name, series in whole["series"].items():
        np.testing.assert_allclose(parts["series"][name], series, rtol=0, atol=1e-12 * max(scale, 1.0), err_msg=name)


# an active term beside eq. 6: a negative damper on the joint velocities, added to the commanded torque
ACTIVE_JOINTS = _negative_damper(5.0, 0.5, "plant.qd", "pd.tau", "motors.tau")


def test_an_active_term_in_the_controller_shows_in_the_balance_as_the_controllers_power(tmp_path):
    """On the proof's setting (tests/studies/lyapunov_rigid.toml), a negative damper added to the
    commanded torque after 0.5 s: V rises (the rise check fails) and the balance, still closed, puts
    the rise on the plant's side of the command (the torque the plant got is not the P.D.'s), beside
    the element's own passivity audit, which fails with the energy it fed in."""
    path = tmp_path / "active.toml"
    body = f'[study]\nextends = "{(TEST_STUDIES / "lyapunov_rigid.toml").as_posix()}"\n'
    audit = '\n[audits.element]\nkind = "passivity"\neffort = "active.f"\nflow = "plant.qd"\nsign = -1.0\n'
    path.write_text(body + ACTIVE_JOINTS + audit)
    run = run_study(load_study(path), tmp_path / "out", progress=False, report=False)
    assert run.error is None, run.error
    verdict, element = run.audits["default"]["lyapunov"], run.audits["default"]["element"]
    assert [c.passed for c in verdict.checks] == [True, False, True], verdict.describe()  # closed; V rose
    assert verdict.window[0] >= 0.5 - 1e-3 and not element.passed and element.value > 1.0
    rise = verdict.detail["terms_over_largest_rise_J"]
    assert max(rise, key=rise.get) == "plant" and rise["plant"] > verdict.detail["largest_rise_J"], rise


@pytest.mark.slow
def test_the_storage_balance_fails_on_a_plant_whose_ground_truth_does_not_hang_together(cosim_run):
    """The balance's closure is an identity of the model for a consistent motion, so it checks the
    ground truth it is built on: the same log with the plant's accelerations 2 % off (as a plant whose
    qdd output lagged or was mis-scaled would report them) no longer closes; and with a Lambda the loop
    did not run with, eq. 35's check fails."""
    import pyarrow.compute as pc

    from controllers.audits import slotine_li_storage
    from cosim.recorder import Log

    result = cosim_run(TEST_STUDIES / "lyapunov_rigid.toml")
    log = result.log("default")
    spec = dict(log.metadata["audits"]["lyapunov"])
    good = slotine_li_storage(log, "lyapunov", spec)
    assert good.passed and good.checks[0].value < 0.2 * good.checks[0].bound, good.describe()
    table = log.table()
    for i in range(4):
        column = f"plant.qdd[{i}]"
        table = table.set_column(table.column_names.index(column), column, pc.multiply(table[column], 1.02))
    skewed = slotine_li_storage(Log(table, log.metadata), "lyapunov", spec)
    assert not skewed.checks[0].passed, skewed.describe()
    stale = json.loads(json.dumps(log.metadata))
    stale["blocks"]["reference"]["lambda"] = [45.0, 62.5, 30.0, 100.0]  # half the loop's
    wrong = slotine_li_storage(Log(log.table(), stale), "lyapunov", spec)
    assert wrong.checks[0].passed and not wrong.checks[2].passed, wrong.describe()

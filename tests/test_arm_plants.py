"""The arm plant FMUs (fmus/wam4, fmus/planar2) against Python, Pinocchio and closed forms."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from controllers.dynamics.arm_dynamics import forward_dynamics
from controllers.dynamics.robot import load_robot
from cosim import Diagram, FmuBlock, Master, Recorder, load_log
from cosim.fmubuild import build_fmu
from cosim.library import Constant, Sine

from .conftest import ROOT
from .helpers import IDEAL, initial_outputs, lossless

VERSIONS = [2, 3]
WAM = ROOT / "fmus" / "wam4"
PLANAR = ROOT / "fmus" / "planar2"


@pytest.fixture(scope="module")
def wam_fmu(_private_fmu_cache):
    return {v: build_fmu(WAM, v) for v in VERSIONS}


@pytest.fixture(scope="module")
def wam():
    return load_robot(WAM / "robot.toml")


def random_state(rng, n):
    return rng.uniform(-1.5, 1.5, n), rng.normal(0.0, 2.0, n), rng.uniform(-1.5, 1.5, n)


@pytest.mark.parametrize("version", VERSIONS)
def test_rigid_accelerations_match_python_and_pinocchio(wam_fmu, wam, version):
    pin = pytest.importorskip("pinocchio")
    from controllers.dynamics.pinocchio_model import to_pinocchio

    pm, pd = to_pinocchio(wam)
    rng = np.random.default_rng(version)
    for _ in range(5):
        q, qd, tau_m = random_state(rng, 4)
        out = initial_outputs(wam_fmu[version], {**IDEAL, **lossless(4), "q0": list(q), "qd0": list(qd)}, tau_m)
        tau = wam.j2mp.T @ tau_m
        python = forward_dynamics(wam, q, qd, tau)
        H = pin.crba(pm, pd, q) + wam.reflected_rotor_inertia()
        oracle = np.linalg.solve(H, tau - pin.rnea(pm, pd, q, qd, np.zeros(4)))
        scale = np.max(np.abs(oracle))
        assert np.max(np.abs(out["qdd"] - oracle)) < 1e-9 * scale
        assert np.max(np.abs(out["qdd"] - python)) < 1e-9 * scale
        assert np.allclose(out["tip"], wam.tip_position(q), atol=1e-12)


def test_payload_changes_the_dynamics_as_the_python_model_says(wam_fmu, wam):
    rng = np.random.default_rng(7)
    q, qd, tau_m = random_state(rng, 4)
    payload = dict(
        payload_mass=2.5, payload_com=[0.01, -0.02, 0.05], payload_inertia=[4e-3, 5e-3, 3e-3, 1e-4, -2e-4, 3e-4]
    )
    out = initial_outputs(wam_fmu[3], {**IDEAL, **lossless(4), **payload, "q0": list(q), "qd0": list(qd)}, tau_m)
    loaded = wam.with_payload(2.5, payload["payload_com"], payload["payload_inertia"])
    expected = forward_dynamics(loaded, q, qd, wam.j2mp.T @ tau_m)
    unloaded = forward_dynamics(wam, q, qd, wam.j2mp.T @ tau_m)
    assert np.max(np.abs(out["qdd"] - expected)) < 1e-9 * np.max(np.abs(expected))
    assert np.max(np.abs(expected - unloaded)) > 0.1  # the payload is not negligible


def test_planar_arm_matches_the_closed_form():
    """Two-link arm in a vertical plane: textbook H(q), C(q, qd) and G(q)."""
    robot = load_robot(PLANAR / "robot.toml")
    fmu = build_fmu(PLANAR, 3)
    m1, m2, l1, lc1, lc2 = 2.0, 1.0, 0.5, 0.25, 0.2
    I1, I2 = m1 * 0.5**2 / 12, m2 * 0.4**2 / 12
    g = 9.81
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, tau_m = random_state(rng, 2)
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        H = np.array(
            [
                [m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2, m2 * (lc2**2 + l1 * lc2 * c2) + I2],
                [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2],
            ]
        )
        h = m2 * l1 * lc2 * s2
        Cqd = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
        G = np.array(
            [
                (m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + m2 * lc2 * g * np.cos(q[0] + q[1]),
                m2 * lc2 * g * np.cos(q[0] + q[1]),
            ]
        )
        tau = robot.j2mp.T @ tau_m
        expected = np.linalg.solve(H + robot.reflected_rotor_inertia(), tau - Cqd - G)
        out = initial_outputs(fmu, {**IDEAL, **lossless(2), "q0": list(q), "qd0": list(qd)}, tau_m)
        assert np.max(np.abs(out["qdd"] - expected)) < 1e-9 * np.max(np.abs(expected))


def run_logged(fmu, parameters, source, duration, tmp_path, decimation=20, signals=("plant.*",)):
    d = Diagram()
    block = d.add(FmuBlock("plant", fmu, parameters=parameters))
    d.add(source)
    d.connect(f"{source.name}.y", "plant.tau_cmd")
    built = d.build()
    with Recorder(tmp_path / "log", built, list(signals), decimation=decimation) as recorder:
        Master(built, 2.5e-4).run(duration, recorder=recorder)
    block.close()
    return load_log(tmp_path / "log")


def test_energy_is_conserved_without_dissipation_or_input(wam_fmu, tmp_path):
    params = {**lossless(4), "q0": [0.0, 0.6, 0.0, 1.6]}
    log = run_logged(wam_fmu[3], params, Constant("u", value=[0.0] * 4, unit="N.m"), 10.0, tmp_path)
    E = log["plant.E_stored"]
    swing = np.max(log["plant.E_kinetic"])
    assert swing > 1.0  # the arm falls and swings: the check is not trivial
    assert np.max(np.abs(E - E[0])) < 1e-8 * swing  # measured: 8.6e-11 J on 10 s


def test_energy_balance_with_inputs_friction_ripple_and_cables(wam_fmu, tmp_path):
    params = {"q0": [0.0, 0.6, 0.0, 1.6]}
    source = Sine("u", amplitude=[0.5, 0.8, 0.4, 0.3], frequency=[1.0, 0.7, 1.3, 0.9], unit="N.m")
    log = run_logged(wam_fmu[2], params, source, 10.0, tmp_path)
    E, W, D = log["plant.E_stored"], log["plant.W_in"], log["plant.D_total"]
    scale = max(np.max(np.abs(W)), D[-1])
    assert D[-1] > 1.0 and log["plant.D_cable"][-1] > 0 and log["plant.D_motor"][-1] > 0
    assert np.max(np.abs(E - E[0] - (W - D))) < 1e-6 * scale
    parts = log["plant.D_friction"] + log["plant.D_cable"] + log["plant.D_motor"]
    assert np.allclose(parts, D, rtol=1e-12, atol=1e-12)


def test_transmission_and_resolver_outputs(wam_fmu, wam, tmp_path):
    source = Sine("u", amplitude=[0.3, 0.3, 0.3, 0.2], frequency=1.0, unit="N.m")
    log = run_logged(wam_fmu[3], {"q0": [0.0, 0.6, 0.0, 1.6]}, source, 1.0, tmp_path, decimation=8)
    step = 2 * np.pi / wam.data["sensor"]["resolver_counts"]  # 4096: the paper's 12-bit resolvers
    meas = log["plant.theta_m_meas"]
    counts = meas / step
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6  # on the resolver grid
    assert np.max(np.abs(meas - log["plant.theta_m"])) <= step / 2 + 1e-12
    assert np.allclose(log["plant.q_meas"], meas @ np.linalg.inv(wam.j2mp).T, atol=1e-12)
    stretch = log["plant.theta_m"] - log["plant.q"] @ wam.j2mp.T
    joint_stretch = stretch @ np.linalg.inv(wam.j2mp).T  # in joint angles
    assert 1e-4 < np.max(np.abs(joint_stretch)) < 0.02  # the cables give, under a degree
    rigid = run_logged(wam_fmu[3], {"q0": [0.0, 0.6, 0.0, 1.6], "rigid": 1.0}, source, 0.5, tmp_path / "r")
    assert np.allclose(rigid["plant.theta_m"], rigid["plant.q"] @ wam.j2mp.T, atol=1e-9)
    assert np.allclose(rigid["plant.omega_m"], rigid["plant.qd"] @ wam.j2mp.T, atol=1e-9)


@pytest.mark.parametrize("extra", [{}, {"rigid": 1.0}, {"payload_mass": 3.0}], ids=["cables", "rigid", "3 kg"])
def test_plant_starts_in_static_equilibrium_with_the_resolvers_at_q0(wam_fmu, wam, extra, tmp_path):
    """start_in_equilibrium: at rest with every acceleration zero, the measured angles at q0 (within half a
    count), the links sagged by the cables' stretch, and the arm stays at rest while the motors' torque is
    held. The older start (links at q0, cables pre-stretched, motors unpowered) fails both checks: its
    resolvers read the stretch and its rotors spring back."""
    q0 = np.array([0.0, 0.6, 0.0, 1.6])
    count = 2 * np.pi / wam.data["sensor"]["resolver_counts"]
    ripple, periods = wam.data["motor"]["ripple"], wam.data["motor"]["ripple_periods"]
    held = None
    for equilibrium in (1.0, 0.0):
        params = {"q0": list(q0), "start_in_equilibrium": equilibrium, **extra}
        out = initial_outputs(wam_fmu[3], params, [0.0] * 4)
        if held is None:  # the command that holds it: the current loop's torque before the ripple
            held = out["tau_m"] / (1.0 + ripple * np.sin(periods * out["theta_m"]))
            assert np.max(np.abs(out["qdd"])) < 1e-9
            sag = out["q"] - q0
            assert (np.max(np.abs(sag)) == 0.0) == ("rigid" in extra)
        reads_q0 = np.max(np.abs(wam.j2mp @ (out["q_meas"] - q0))) <= count / 2 + 1e-12
        log = run_logged(
            wam_fmu[3], params, Constant("u", value=list(held), unit="N.m"), 0.5, tmp_path / str(equilibrium)
        )
        stays = np.max(np.abs(log["plant.qd"])) < 1e-9 and np.max(np.abs(log["plant.q"] - out["q"])) < 1e-12
        if "rigid" in extra:  # no stretch to read, but the old start's current loop holds nothing
            assert reads_q0 and stays == (equilibrium == 1.0)
        else:
            assert reads_q0 == stays == (equilibrium == 1.0), (equilibrium, reads_q0, stays)


@pytest.mark.parametrize("version", VERSIONS)
def test_wam_fmu_validates_and_runs_under_simulate_fmu(wam_fmu, version):
    assert validate_fmu(str(wam_fmu[version])) == []
    result = simulate_fmu(
        str(wam_fmu[version]),
        stop_time=0.05,
        step_size=2.5e-4,
        start_values={"q0[2]": 0.6, "q0[4]": 1.6},
        output=["q[2]", "E_stored"],
    )
    assert len(result) == 201 and np.all(np.isfinite(result["E_stored"]))


def test_bad_plant_parameter_is_rejected_at_initialization(wam_fmu):
    from cosim.errors import FmuInitError

    d = Diagram()
    block = d.add(FmuBlock("plant", wam_fmu[3], parameters={"cable_stiffness": [0.0, 1.0, 1.0, 1.0]}))
    d.add(Constant("u", value=[0.0] * 4, unit="N.m"))
    d.connect("u.y", "plant.tau_cmd")
    with pytest.raises(FmuInitError, match="cable_stiffness .* must be > 0"):
        Master(d, 2.5e-4).run(0.0)
    block.close()


def test_the_current_loop_is_solved_in_closed_form_over_each_step(wam_fmu, tmp_path):
    """With its command held over a step, the current loop's torque obeys
    tau(t + h) = u + (tau(t) - u) exp(-omega h) to round-off (ripple off, so tau_m is the loop's
    torque), at any sub-step and either order; the first version's RK4-integrated lag
    (current_loop_exact = 0) misses it by its truncation, which a command changing every tick exposes."""
    source = Sine("u", amplitude=[0.5, 0.8, 0.4, 0.3], frequency=[900.0, 700.0, 1300.0, 1100.0], unit="N.m")
    omega = tomllib.loads((WAM / "robot.toml").read_text())["motor"]["current_loop_bandwidth"]
    misses = {}
    for exact, step, order in ((1.0, 1.25e-4, 4.0), (1.0, 2.5e-4, 5.0), (0.0, 5e-5, 4.0)):
        params = {"q0": [0.0, 0.6, 0.0, 1.6], "ripple": 0.0, "current_loop_exact": exact, "internal_step": step}
        params["internal_order"] = order
        folder = tmp_path / f"lag{exact}-{step}"
        log = run_logged(wam_fmu[3], params, source, 0.2, folder, decimation=1, signals=["plant.*", "u.*"])
        tau, u = log["plant.tau_m"], log["u.y"]  # row k: the torque at t_k, the command held over [t_k, t_k+1]
        closed_form = u[:-1] + (tau[:-1] - u[:-1]) * np.exp(-omega * 2.5e-4)
        misses[exact, step] = np.max(np.abs(tau[1:] - closed_form)) / np.max(np.abs(tau))
    assert misses[1.0, 1.25e-4] < 1e-14 and misses[1.0, 2.5e-4] < 1e-14, misses
    assert misses[0.0, 5e-5] > 1e-6, misses  # measured 4.6e-5: the RK4 lag at 5 sub-steps


def test_the_plant_with_the_closed_form_loop_converges_to_the_rk4_lag(wam_fmu, tmp_path):
    """The motion with the loop in closed form at the default step is the one the RK4-integrated
    lag converges to as its step shrinks: the two integrations of one model."""
    source = Sine("u", amplitude=[0.5, 0.8, 0.4, 0.3], frequency=[90.0, 70.0, 130.0, 110.0], unit="N.m")
    finals = {}
    for exact, step in ((1.0, None), (0.0, 2.5e-6)):
        params = {"q0": [0.0, 0.6, 0.0, 1.6], "current_loop_exact": exact}
        params.update({"internal_step": step} if step else {})
        log = run_logged(wam_fmu[3], params, source, 0.5, tmp_path / f"c{exact}", decimation=1)
        finals[exact] = np.concatenate([log["plant.theta_m"], log["plant.q"]], axis=1)
    swing = np.max(np.abs(finals[1.0] - finals[1.0][0]))
    assert swing > 0.05  # rad: the arm moves
    assert np.max(np.abs(finals[1.0] - finals[0.0])) < 1e-6 * swing


def test_the_default_integration_has_converged(wam_fmu, tmp_path):
    """The default (the robot file's: one fifth-order sub-step per 0.25 ms, two where a joint is
    within the Coulomb friction's smoothing; the current loop in closed form) keeps the motor
    angles, which the resolvers read, within a fiftieth of a count of RK4 at a tenth of that step
    over 1 s of open-loop swinging (a quarter count is the bar the plant's integration is chosen
    by); one RK4 sub-step per 0.25 ms is many times further off. Both internal_step and
    internal_order are parameters: each changes the motion."""
    source = Sine("u", amplitude=[0.5, 0.8, 0.4, 0.3], frequency=[1.0, 0.7, 1.3, 0.9], unit="N.m")
    robot_file = tomllib.loads((WAM / "robot.toml").read_text())
    count = 2 * np.pi / robot_file["sensor"]["resolver_counts"]
    default = robot_file["simulation"]["internal_step"]
    assert robot_file["simulation"]["internal_order"] == 5
    settings = {
        "default": {},
        "fine": {"internal_step": default / 10, "internal_order": 4.0},
        "rk4": {"internal_step": 2.5e-4, "internal_order": 4.0},
        "half": {"internal_step": default / 2},
        "no_band": {"friction_substep_band": 0.0},
    }
    angles = {}
    for name, integration in settings.items():
        params = {"q0": [0.0, 0.6, 0.0, 1.6], **integration}
        angles[name] = run_logged(wam_fmu[3], params, source, 1.0, tmp_path / name)["plant.theta_m"]
    miss = {name: np.max(np.abs(angles[name] - angles["fine"])) / count for name in settings if name != "fine"}
    assert 0 < miss["half"] < miss["default"], miss  # the step is a parameter and changes the motion
    assert miss["default"] < 0.02, miss  # counts over 1 s (measured 0.006)
    assert miss["no_band"] > 4 * miss["default"], miss  # measured 0.087: the friction band's sub-steps pay
    assert miss["default"] < miss["rk4"] / 4, miss  # measured 35 times better than one RK4 sub-step


def _final_state(fmu, integration, tmp_path):
    """The motor and link angles after 0.2 s of fast motion (ripple on, the loop in closed form),
    without Coulomb friction: its smoothing's steep turn at zero velocity, which a step crosses at
    a random phase, would hide the integrators' order below its own error."""
    source = Sine("u", amplitude=[0.5, 0.8, 0.4, 0.3], frequency=[9.0, 7.0, 13.0, 11.0], unit="N.m")
    params = {"q0": [0.0, 0.6, 0.0, 1.6], "coulomb_positive": [0.0] * 4, "coulomb_negative": [0.0] * 4}
    params.update(integration)
    log = run_logged(fmu, params, source, 0.2, tmp_path, decimation=1)
    return np.concatenate([log["plant.theta_m"][-1], log["plant.q"][-1]])


@pytest.mark.parametrize("order", [4, 5])
def test_the_sub_steps_converge_at_their_order(wam_fmu, tmp_path, order):
    """Halving the sub-step divides the error by 2^order: 16 for RK4, 32 for Dormand and Prince's
    fifth order (against RK4 at 1/400 of the step). A wrong coefficient in either tableau drops its
    order, and a stage evaluated at the wrong time does too."""
    reference = _final_state(wam_fmu[3], {"internal_step": 6.25e-7, "internal_order": 4.0}, tmp_path / "ref")
    errors = []
    for step in (2.5e-4, 1.25e-4):
        state = _final_state(wam_fmu[3], {"internal_step": step, "internal_order": float(order)}, tmp_path / f"{step}")
        errors.append(np.max(np.abs(state - reference)))
    measured = np.log2(errors[0] / errors[1])
    assert errors[1] > 1e-12  # truncation, well above round-off
    assert abs(measured - order) < 0.4, (errors, measured)


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ({"internal_order": 3.0}, r"parameter internal_order must be 4 \(RK4\) or 5 \(Dormand-Prince\), got 3"),
        ({"friction_substep_band": -1.0}, r"friction_substep_band must be >= 0, got -1"),
    ],
)
def test_a_bad_integration_setting_is_refused_at_initialization(wam_fmu, setting, message):
    from cosim.errors import FmuInitError

    d = Diagram()
    block = d.add(FmuBlock("plant", wam_fmu[3], parameters=setting))
    d.add(Constant("u", value=[0.0] * 4, unit="N.m"))
    d.connect("u.y", "plant.tau_cmd")
    with pytest.raises(FmuInitError, match=message):
        Master(d, 2.5e-4).run(0.0)
    block.close()


def test_an_internal_order_set_after_initialization_is_refused_at_the_next_step(wam_fmu, tmp_path):
    """The wrappers let a parameter be set between steps; the step checks the order again."""
    from fmpy import extract, instantiate_fmu, read_model_description
    from fmpy.fmi1 import FMICallException

    md = read_model_description(str(wam_fmu[2]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = instantiate_fmu(extract(str(wam_fmu[2]), str(tmp_path / "wam")), md)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 2.5e-4)
        fmu.setReal([vr["internal_order"]], [6.0])
        with pytest.raises(FMICallException):
            fmu.doStep(2.5e-4, 2.5e-4)
    finally:
        fmu.freeInstance()

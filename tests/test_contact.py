"""Contact in the plant FMU and adaptive impedance control (section 3.3): the drop test, the energy
balance with contact, the impedance reference in free space and in contact, and the curved-surface
study through the real FMU."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.blocks.cartesian import CartesianReference
from controllers.blocks.impedance import ImpedanceReference
from controllers.dynamics.kinematics import tip_state
from cosim.block import RunContext, Signals
from cosim.errors import InputError

from .conftest import STUDIES

TEST_STUDIES = Path(__file__).parent / "studies"


@pytest.mark.slow
def test_drop_onto_a_sphere_penetration_force_and_energy(cosim_run):
    result = cosim_run(TEST_STUDIES / "contact_drop.toml")
    result.assert_ok()
    log = result.log()
    depth, force = log["plant.contact_depth"], log["plant.contact_normal_force"]
    touching = depth > 0
    assert touching.any() and 0.0 < depth.max() < 5e-3  # the ball dents the sphere by millimetres
    assert np.all(force >= 0.0) and np.all(force[~touching] == 0.0)  # it pushes, never pulls
    # the spring's energy is 1/2 k d^2 (k = 2e4 N/m), part of what the plant stores
    assert np.allclose(log["plant.E_contact"], 0.5 * 2e4 * depth**2, rtol=1e-12, atol=1e-15)
    # Coulomb friction stays inside the cone: |F_t| <= mu F_n (mu = 0.1)
    total = np.linalg.norm(log["plant.contact_force"], axis=1)
    tangential = np.sqrt(np.maximum(total**2 - force**2, 0.0))
    assert np.all(tangential <= 0.1 * force + 1e-9)
    # the impact dissipates, never generates
    dissipated = log["plant.D_contact"]
    assert dissipated[-1] > 0.0 and np.all(np.diff(dissipated) >= -1e-12)
    residual = log["plant.E_stored"] + log["plant.D_total"] - log["plant.W_in"]
    assert np.max(np.abs(residual - residual[0])) < 1e-6 * np.max(np.abs(log["plant.E_stored"]))
    audits = result.audits["default"]
    assert audits["energy"].passed and audits["surface_passivity"].passed


@pytest.mark.parametrize(
    "parameters, message",
    [
        ({"surface": 3.0}, r"surface must be 0 \(none\), 1 \(sphere\) or 2 \(cylinder\), got 3"),
        ({"surface": 2.0, "surface_axis": [0.0, 0.0, 0.0]}, "surface_axis must not be zero"),
        ({"surface": 1.0, "surface_radius": 0.0}, "surface_radius must be > 0"),
        ({"surface": 1.0, "contact_friction": -0.1}, "contact_friction must be >= 0"),
    ],
)
def test_bad_contact_parameters_are_rejected_at_initialization(parameters, message):
    from cosim import Diagram, Master
    from cosim.errors import FmuInitError
    from cosim.fmu import FmuBlock
    from cosim.fmubuild import build_fmu, find_plant
    from cosim.library import Constant

    d = Diagram()
    block = d.add(FmuBlock("plant", build_fmu(find_plant("wam4"), 3), parameters=parameters))
    d.add(Constant("u", value=[0.0] * 4, unit="N.m"))
    d.connect("u.y", "plant.tau_cmd")
    with pytest.raises(FmuInitError, match=message):
        Master(d, 2.5e-4).run(0.0)
    block.close()


def _drive(block, q, qd, x_d, xd_d=None, xdd_d=None):
    xd_d = np.zeros(3) if xd_d is None else xd_d
    xdd_d = np.zeros(3) if xdd_d is None else xdd_d
    block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    block.output(0.0, Signals({"q": q, "qd": qd, "x_d": x_d, "xd_d": xd_d, "xdd_d": xdd_d}), y)
    return y


@pytest.mark.parametrize("normal", ["estimated", [0.0, 0.0, 1.0]])
def test_impedance_in_free_space_is_the_plain_cartesian_reference(normal):
    q, qd = np.array([0.1, 0.7, -0.2, 1.5]), np.array([0.3, -0.2, 0.1, 0.4])
    plain = CartesianReference("c", lambda_=48.0, filter_lambda=100.0)
    x_d = tip_state(plain.chain, q).position + 0.002  # within the contact threshold: free
    free = _drive(plain, q, qd, x_d)
    imp = _drive(ImpedanceReference("i", lambda_=48.0, filter_lambda=100.0, normal=normal), q, qd, x_d)
    assert np.array_equal(free.qd_r, imp.qd_r) and np.array_equal(free.qdd_r, imp.qdd_r)
    assert imp.in_contact[0] == 0.0 and np.all(imp.tau_imp == 0.0)


def test_impedance_in_contact_drops_the_normal_reference_and_adds_the_spring():
    """Eq. 38: no reference along n; eq. 39: tau = J^T (-K ((x - x_0) . n) n)."""
    q, qd = np.array([0.1, 0.7, -0.2, 1.5]), np.zeros(4)
    block = ImpedanceReference(
        "i", lambda_=48.0, filter_lambda=100.0, normal=[0.0, 0.0, 1.0], stiffness=400.0, mode="exact"
    )
    tip = tip_state(block.chain, q)
    x_d = tip.position + np.array([0.01, -0.02, -0.03])  # 3 cm below the tool: the surface holds it up
    y = _drive(block, q, qd, x_d, xd_d=np.array([0.2, 0.1, -0.3]))
    J = tip.jacobian[:3]
    assert y.in_contact[0] == 1.0
    assert abs((J @ y.qd_r)[2]) < 1e-12  # eq. 38 along n = z
    assert np.allclose((J @ y.qd_r)[:2], np.array([0.2, 0.1]) - 48.0 * np.array([-0.01, 0.02]))
    assert np.allclose(y.tau_imp, J.T @ np.array([0.0, 0.0, -400.0 * 0.03]))
    assert y.spring_force[0] == pytest.approx(400.0 * 0.03)
    assert np.allclose(y.tangential_err, [-0.01, 0.02, 0.0])


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"normal": "guess"}, "normal"),
        ({"normal": [0.0, 0.0]}, "normal"),
        ({"stiffness": -1.0}, "stiffness"),
        ({"task": "pose"}, "pose task"),
    ],
)
def test_bad_impedance_settings_are_named(setting, message):
    with pytest.raises(InputError, match=message):
        ImpedanceReference("i", **setting)


@pytest.mark.slow
def test_curved_surface_study_runs_makes_contact_and_passes_its_audits(cosim_run):
    """A short run through the real FMU: contact made and kept, audits passing (the full run's figures are in
    the study's header)."""
    result = cosim_run(
        STUDIES / "curved_surface.toml",
        settings=[
            "study.duration=3.0",
            "metrics.tangential_rms_error_cm.stop=3.0",
            "metrics.tangential_rms_error_per_pass_cm.stop=3.0",
            "metrics.normal_force_vs_spring_rms_N.stop=3.0",
            "metrics.mean_normal_force_N.stop=3.0",
        ],
    )
    result.assert_ok()
    for case in ("impedance", "adaptive"):
        metrics = result.cases[case].metrics
        assert metrics["contact_fraction"] > 0.5 and metrics["max_depth_mm"] > 0.0
        audits = result.audits[case]
        assert all(a.passed for a in audits.values()), audits


def test_contact_friction_adaptation_raises_mu_hat_when_the_tool_lags():
    """mu_hat' = -P y^T s: sliding along +x with the tool lagging (s against the motion) raises mu_hat,
    and its torque pushes along the motion."""
    q = np.array([0.1, 0.7, -0.2, 1.5])
    block = ImpedanceReference(
        "i",
        lambda_=30.0,
        filter_lambda=100.0,
        normal=[0.0, 0.0, 1.0],
        stiffness=400.0,
        adapt_contact_friction=True,
        friction_gain=2.0,
    )
    tip = tip_state(block.chain, q)
    J = tip.jacobian[:3]
    block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    lag = np.linalg.pinv(J) @ np.array([-0.05, 0.0, 0.0])  # the tool 5 cm/s behind along x
    for _ in range(3):
        u = Signals(
            {
                "q": q,
                "qd": np.zeros(4),
                "x_d": tip.position + np.array([0.0, 0.0, -0.03]),
                "xd_d": np.array([0.3, 0.0, 0.0]),
                "xdd_d": np.zeros(3),
                "s": lag,
            }
        )
        block.output(0.0, u, y)
        block.update(0.0, u)
    assert block.mu_hat > 0.0
    block.output(0.0, u, y)
    push = np.linalg.pinv(J.T) @ (y.tau_imp - J.T @ np.array([0.0, 0.0, -400.0 * 0.03]))
    assert push[0] > 0.0 and abs(push[1]) < 1e-9 * abs(push[0])


@pytest.mark.slow
def test_box_slides_to_a_stop_as_coulomb_friction_says_and_the_arm_can_hit_it(cosim_run):
    """s = v^2 / (2 mu g), t = v / (mu g), all its kinetic energy dissipated; then the falling arm's
    capsules hit the box top and push it, with the energy balance closed."""
    result = cosim_run(TEST_STUDIES / "box_slide.toml")
    result.assert_ok()
    slide = result.log("slide")
    mu, g, v0, mass = 0.3, 9.81, 1.0, 10.651
    travel = slide["plant.box_pose"][-1, 0] - 2.0
    assert travel == pytest.approx(v0**2 / (2 * mu * g), rel=1e-3)
    stopped = slide.t[np.argmax(np.abs(slide["plant.box_velocity"][:, 0]) < 1e-3)]
    assert stopped == pytest.approx(v0 / (mu * g), abs=2e-3)
    assert slide["plant.D_box"][-1] == pytest.approx(0.5 * mass * v0**2, rel=1e-9)
    assert np.all(slide["plant.box_contact_points"] == 0)  # the arm never reached it
    fall = result.log("fall")
    assert fall["plant.box_contact_points"].max() >= 1
    assert fall["plant.box_pose"][-1, 0] > 0.55 + 1e-3  # pushed away from the arm
    assert fall["plant.D_box"][-1] > 0.0
    # The box's side of the bond: the arm's work on it through the contacts (box_contact_torque . qd)
    # is its kinetic energy, the contact springs' energy and what the contacts and the floor dissipated.
    power = np.sum(fall["plant.box_contact_torque"] * fall["plant.qd"], axis=1)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(fall.t))])
    held = fall["plant.E_box"] + fall["plant.E_contact"] + fall["plant.D_box"]
    assert work[-1] > 0.1
    # The damper's force steps at each first touch, so the logged power's trapezoid is first order there:
    # 1.1 % of the work at this 4 kHz log, 0.5 % at 8 kHz (measured); a missing term would be tens of %.
    assert np.max(np.abs(work - (held - held[0]))) < 2e-2 * work[-1]
    for case in ("slide", "fall"):
        assert result.audits[case]["energy"].passed
        assert result.audits[case]["box_port_passivity"].passed


@pytest.mark.slow
def test_box_push_keeps_line_contact_through_the_whole_push_at_speed(cosim_run):
    """The adaptive box push through the real FMU, first touch to rest: the forearm stays on the
    box's face along its length (two balls or more) through acceleration, cruise and braking,
    and pushes it 0.6 m or more at 0.75 m/s +-10 %; the line-contact and steady-push metrics
    agree with the log, worked out here by other means, and every audit passes."""
    result = cosim_run(STUDIES / "box_push.toml", case="adaptive")
    result.assert_ok()
    log = result.log("adaptive")
    metrics = result.cases["adaptive"].metrics
    line = log["plant.box_contact_points_last"].ravel() >= 2
    first = int(np.argmax(line))
    push = log.t[first:] <= 3.2433 + 1e-9  # the study's end of the push
    recomputed = float(np.mean(line[first:][push]))
    assert metrics["line_contact_fraction"] == pytest.approx(recomputed, abs=1e-9)
    assert recomputed >= 0.95
    # steady push: the box's travel (from its pose, not its speed) over the longest run of rows at speed
    speed = np.hypot(log["plant.box_velocity"][:, 0], log["plant.box_velocity"][:, 1])
    steady = np.abs(speed - 0.75) <= 0.075
    runs = np.split(np.arange(len(steady)), np.flatnonzero(np.diff(steady.astype(int))) + 1)
    longest = max((r for r in runs if steady[r[0]]), key=len)
    path = log["plant.box_pose"][longest, :2]
    travelled = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))  # the path's length
    assert metrics["box_steady_push_m"] == pytest.approx(travelled, rel=1e-3)
    assert travelled >= 0.6
    assert abs(metrics["box_travel_m"][2]) < 0.05  # hardly turned
    assert all(a.passed for a in result.audits["adaptive"].values())


def test_in_contact_the_joint_references_have_no_normal_component_with_the_filter_too():
    q, qd = np.array([0.1, 0.7, -0.2, 1.5]), np.array([0.2, -0.1, 0.3, 0.1])
    block = ImpedanceReference("i", lambda_=30.0, filter_lambda=100.0, normal=[0.0, 0.0, 1.0])  # eq. 29
    tip = tip_state(block.chain, q, qd)
    y = _drive(
        block,
        q,
        qd,
        tip.position + np.array([0.0, 0.0, -0.03]),
        xd_d=np.array([0.3, 0.1, -0.2]),
        xdd_d=np.array([1.0, 0.0, 2.0]),
    )
    J, Jdot = tip.jacobian[:3], tip.jacobian_rate[:3]
    assert y.in_contact[0] == 1.0
    assert abs((J @ y.qd_r)[2]) < 1e-12 and abs((J @ y.qdd_r + Jdot @ y.qd_r)[2]) < 1e-12

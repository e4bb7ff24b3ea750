"""The linearised sampled-data P.D. loop (controllers.analysis.pd_loop) against the nonlinear plant FMU and itself."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controllers.analysis.pd_loop import ControllerSettings, PlantSettings, lifted_loop, margins, stability_bound
from controllers.blocks.pd import JointPD
from controllers.blocks.sensing import JointSensing
from controllers.blocks.transmission import JointToMotor
from controllers.dynamics.robot_files import find_robot
from cosim import Diagram, FmuBlock, Master
from cosim.fmubuild import build_fmu
from cosim.library import Constant, Step

from .conftest import ROOT
from .helpers import Probe

Q0 = np.array([0.0, 0.6, 0.0, 1.6])
KD = np.array([332.2, 300.5, 106.5, 61.04])  # Figure 5's P.D.: 0.8 of the bound at Lambda = 39.2
LAMBDA = 39.2
# What the linear model leaves out by construction (module docstring): Coulomb friction, ripple, quantization.
LINEAR_PLANT = dict(
    q0=list(Q0),
    start_in_equilibrium=1.0,
    quantize=0.0,
    ripple=0.0,
    coulomb_positive=[0.0] * 4,
    coulomb_negative=[0.0] * 4,
)


def controller(**changes) -> ControllerSettings:
    return replace(ControllerSettings(kd=KD, lambda_=LAMBDA * np.ones(4), bandwidth=1000.0), **changes)


@pytest.fixture(scope="module")
def wam_fmu(_private_fmu_cache):
    return build_fmu(ROOT / "fmus" / "wam4", 3)


def nonlinear_step(fmu, joint: int, amplitude: float, t_step: float, duration: float) -> np.ndarray:
    """The measured joint angles at each P.D. period, with a step of ``amplitude`` in one joint's q_d."""
    d = Diagram()
    plant = d.add(FmuBlock("plant", fmu, parameters=LINEAR_PLANT))
    d.add(JointSensing("sensing", bandwidth=1000.0))
    after = Q0.copy()
    after[joint] += amplitude
    d.add(Step("reference", time=t_step, before=list(Q0), after=list(after), unit="rad"))
    d.add(Constant("rest", value=[0.0] * 4, unit="rad/s"))
    d.add(JointPD("pd", kp=list(KD * LAMBDA), kd=list(KD), period=2))
    d.add(JointToMotor("motors", period=2))
    probe = d.add(Probe("probe", size=4, unit="rad", period=2))
    for source, sink in (
        ("plant.theta_m_meas", "sensing.theta_m"),
        ("sensing.q", "pd.q"),
        ("sensing.qd", "pd.qd"),
        ("reference.y", "pd.q_d"),
        ("rest.y", "pd.qd_d"),
        ("pd.tau", "motors.tau"),
        ("motors.tau_m", "plant.tau_cmd"),
        ("sensing.q", "probe.u"),
    ):
        d.connect(source, sink)
    Master(d, 2.5e-4).run(duration)
    plant.close()
    return np.array(probe.seen)


@pytest.fixture(scope="module")
def step_responses(wam_fmu):
    """Per joint stepped: the nonlinear response, with and without the step subtracted (the P.D.'s gravity
    sag after the equilibrium start is the same in both), from the step on."""
    amplitude, t_step, duration = 1e-3, 0.1, 0.4
    out = {}
    for joint in (1, 3):
        rest = nonlinear_step(wam_fmu, joint, 0.0, t_step, duration)
        stepped = nonlinear_step(wam_fmu, joint, amplitude, t_step, duration)
        out[joint] = (stepped - rest)[int(round(t_step / 5e-4)) :]
    return amplitude, out


def step_mismatch(step_responses, joint: int, settings: ControllerSettings, plant: PlantSettings) -> float:
    amplitude, responses = step_responses
    nonlinear = responses[joint]
    linear = lifted_loop(find_robot("wam4"), Q0, settings, plant).step(joint, amplitude, len(nonlinear))
    return float(np.max(np.abs(nonlinear[:, joint] - linear[:, joint])) / amplitude)


@pytest.mark.parametrize("joint", [1, 3])
def test_linear_model_step_response_matches_the_plant_fmu(step_responses, joint):
    """Closed-loop step of 1 mrad at the sinusoid's centre: the lifted linear loop and the FMU agree to 1 %
    of the step over 0.3 s (measured: 0.03 %), overshoot and ringing included."""
    assert step_mismatch(step_responses, joint, controller(), PlantSettings()) < 0.01
    assert np.max(step_responses[1][joint][:, joint]) > 1.0 * step_responses[0]  # it overshoots: not trivial


@pytest.mark.parametrize(
    "defect", ["cables twice as stiff", "velocity filter at 2000 rad/s", "0.3 kg payload", "ideal current loop"]
)
def test_a_wrong_linear_model_misses_the_step_response(step_responses, defect):
    """Each modelling error the comparison above must catch moves the response by more than its 1 %."""
    stiffness = np.asarray(find_robot("wam4").data["transmission"]["cable_stiffness"], float)
    settings, plant = {
        "cables twice as stiff": (controller(), PlantSettings(cable_stiffness=2 * stiffness)),
        "velocity filter at 2000 rad/s": (controller(bandwidth=2000.0), PlantSettings()),
        "0.3 kg payload": (controller(), PlantSettings(payload_mass=0.3)),
        "ideal current loop": (controller(), PlantSettings(current_loop_bandwidth=0.0)),
    }[defect]
    assert step_mismatch(step_responses, 1, settings, plant) > 0.01


def test_gain_margin_is_the_bisected_stability_bound():
    """Two independent computations of the same factor: the frequency response's nearest crossing of the
    negative real axis, and the bisection of the closed loop's spectral radius."""
    arm = find_robot("wam4")
    settings = controller()
    loop = lifted_loop(arm, Q0, settings)
    assert loop.spectral_radius() < 1.0
    for joint in range(4):
        margin = margins(loop.joint(joint))["gain_margin"]
        bound = stability_bound(arm, [Q0], replace(settings, scale=np.ones(4)), joint, tolerance=1e-4)
        assert margin == pytest.approx(bound, rel=2e-3)
        scale = np.ones(4)
        scale[joint] = 1.01 * bound
        assert lifted_loop(arm, Q0, replace(settings, scale=scale)).spectral_radius() > 1.0


def test_the_bound_falls_with_the_filter_lag_and_the_delay():
    """More phase lag in the loop, less gain: a slower velocity filter, a tick of I/O delay."""
    arm = find_robot("wam4")
    base = controller(kd=np.array([10.0, 20.0, 10.0, 2.5]), scale=np.ones(4))
    bounds = [
        stability_bound(arm, [Q0], c, 3, tolerance=1e-3)
        for c in (base, replace(base, bandwidth=500.0), replace(base, delay=1))
    ]
    assert bounds[0] > bounds[1] > 0 and bounds[0] > bounds[2] > 0
    with pytest.raises(ValueError, match="delay"):
        lifted_loop(arm, Q0, replace(base, delay=3))

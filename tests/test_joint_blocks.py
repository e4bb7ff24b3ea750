"""The WAM's controller-side blocks: trajectory, sensing, P.D., torque map."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.blocks.pd import JointPD
from controllers.blocks.sensing import JointSensing
from controllers.blocks.trajectories import JointSine
from controllers.blocks.transmission import JointToMotor
from controllers.dynamics.robot_files import find_robot
from cosim import Diagram, Master
from cosim.block import Block, Port
from cosim.errors import InputError

from .conftest import STUDIES


class MotorAngles(Block):
    """Motor angles of a known joint motion q(t) = q0 + A sin(w t), quantized."""

    feedthrough = False

    def __init__(self, name, j2mp, counts=None, **kw):
        super().__init__(name, **kw)
        self.j2mp, self.counts = j2mp, counts
        self.outputs = (Port("theta_m", len(j2mp), "rad"),)

    @staticmethod
    def q(t):
        return np.array([0.1, 0.6, -0.2, 1.6]) + 0.5 * np.sin(2 * np.pi * t)

    def output(self, t, u, y):
        theta = self.j2mp @ self.q(t)
        if self.counts:
            step = 2 * np.pi / self.counts
            theta = step * np.round(theta / step)
        y.theta_m[:] = theta


def _sensing_run(bandwidth, counts=None, mode="position", duration=2.0):
    wam = find_robot("wam4")
    d = Diagram()
    d.add(MotorAngles("motors", wam.j2mp, counts))
    d.add(JointSensing("sensing", bandwidth=bandwidth, mode=mode))
    d.connect("motors.theta_m", "sensing.theta_m")
    if mode == "error":
        d.add(JointSine("ref", centre=[0.1, 0.6, -0.2, 1.6], amplitude=0.5, cycle=1.0))
        d.connect("ref.q_d", "sensing.q_d")
        d.connect("ref.qd_d", "sensing.qd_d")
    master = Master(d, 2.5e-4)
    master.run(duration)
    out = master.built.outputs["sensing"]
    return out.q.copy(), out.qd.copy()


def test_sensing_recovers_joint_angles_and_velocity():
    q, qd = _sensing_run(bandwidth=4000.0)
    t = 2.0
    assert np.allclose(q, MotorAngles.q(t), atol=1e-12)
    exact = 0.5 * 2 * np.pi * np.cos(2 * np.pi * t) * np.ones(4)
    # a first-order filter lags by about 1/bandwidth plus half a sample
    assert np.allclose(qd, exact, atol=0.5 * 2 * np.pi * 2 * np.pi * (1 / 4000 + 1.25e-4) * 1.5)


def test_quantized_positions_and_the_error_mode_removes_the_lag():
    # At t = 2.25 s the velocity crosses zero at peak acceleration, where lag shows most.
    _, lagged = _sensing_run(bandwidth=180.0, counts=65536, duration=2.25)
    _, exact_mode = _sensing_run(bandwidth=180.0, counts=65536, mode="error", duration=2.25)
    truth = 0.5 * 2 * np.pi * np.cos(2 * np.pi * 2.25)
    assert np.max(np.abs(lagged - truth)) > 0.05  # 180 rad/s lags a 1 Hz motion: about a/180 = 0.11
    assert np.max(np.abs(exact_mode - truth)) < 0.02  # only quantization noise is left


class JointRamp(Block):
    """Motor angles of the joint ramp q(t) = speed t."""

    feedthrough = False

    def __init__(self, name, j2mp, speed, **kw):
        super().__init__(name, **kw)
        self.j2mp, self.speed = j2mp, np.asarray(speed)
        self.outputs = (Port("theta_m", len(j2mp), "rad"),)

    def output(self, t, u, y):
        y.theta_m[:] = self.j2mp @ (self.speed * t)


def test_the_velocity_filter_is_the_first_order_recursion_on_a_ramp():
    # rate_k = decay rate_(k-1) + (1 - decay) speed from the second firing on: rate_k = speed (1 - decay^k)
    wam, speed, bandwidth, h, ticks = find_robot("wam4"), np.array([0.5, -1.0, 2.0, 0.25]), 400.0, 2.5e-4, 40
    d = Diagram()
    d.add(JointRamp("ramp", wam.j2mp, speed))
    d.add(JointSensing("sensing", bandwidth=bandwidth))
    d.connect("ramp.theta_m", "sensing.theta_m")
    master = Master(d, h)
    master.run(ticks * h)
    out = master.built.outputs["sensing"]
    decay = np.exp(-bandwidth * h)
    assert np.allclose(out.q, speed * ticks * h, rtol=1e-12, atol=1e-15)
    assert np.allclose(out.qd, speed * (1 - decay**ticks), rtol=1e-9)


def test_joint_sine_derivatives_and_limits():
    sine = JointSine("s", centre=[0.0, 0.6, 0.0, 1.6], amplitude=0.5, cycle=0.8)
    d = Diagram()
    d.add(sine)
    y = d.build().outputs["s"]
    values = []
    for t in (0.3, 0.3 + 1e-4):
        sine.output(t, None, y)
        values.append((y.q_d.copy(), y.qd_d.copy(), y.qdd_d.copy()))
    (q0, v0, a0), (q1, v1, _) = values
    assert np.allclose((q1 - q0) / 1e-4, (v0 + v1) / 2, rtol=1e-6)
    assert np.allclose((v1 - v0) / 1e-4, a0, rtol=1e-3)
    with pytest.raises(InputError, match="leaves the joint limits"):
        JointSine("bad", centre=[0.0, 0.6, 0.0, -0.5], amplitude=0.785)  # J4 goes below -0.9


def test_pd_and_torque_map():
    wam = find_robot("wam4")
    pd = JointPD("pd", kp=[1, 2, 3, 4], kd=[0.1, 0.2, 0.3, 0.4], scale=[1, 1, 2, 2], torque_limit=[10] * 4)
    mapper = JointToMotor("m")

    class Source(Block):
        feedthrough = False
        outputs = (Port("q", 4, "rad"), Port("qd", 4, "rad/s"), Port("q_d", 4, "rad"), Port("qd_d", 4, "rad/s"))

        def output(self, t, u, y):
            y.q[:], y.qd[:], y.q_d[:], y.qd_d[:] = [0.1] * 4, [0.0] * 4, [1.1, 1.1, 1.1, 9.1], [1.0] * 4

    d = Diagram()
    d.add(Source("src"))
    d.add(pd)
    d.add(mapper)
    for port in ("q", "qd", "q_d", "qd_d"):
        d.connect(f"src.{port}", f"pd.{port}")
    d.connect("pd.tau", "m.tau")
    master = Master(d, 1e-3)
    master.run(0.0)
    tau = master.built.outputs["pd"].tau
    assert np.allclose(tau, [1.1, 2.2, 6.6, 10.0])  # the last one saturated
    tau_m = master.built.outputs["m"].tau_m
    assert np.allclose(wam.j2mp.T @ tau_m, tau)  # power balance: tau = j2mp^T tau_m


@pytest.mark.slow
def test_wam_pd_study_end_to_end(cosim_run):
    result = cosim_run(STUDIES / "wam_pd_sine.toml", settings=["study.duration=3.0"])
    result.assert_ok()
    m = result.case().metrics
    assert len(m["rms_error_after_1s_deg"]) == 4
    assert max(m["rms_error_after_1s_deg"]) < 0.5  # the tuned P.D. tracks to a fraction of a degree
    assert all(
        true > measured
        for true, measured in zip(m["true_rms_error_after_1s_deg"], m["rms_error_after_1s_deg"], strict=True)
    )
    assert abs(m["energy_residual"]) < 1e-6 * m["input_work"]


def test_gain_search_tells_stable_from_unstable():
    from controllers.tools.tune_pd import trial

    study = STUDIES / "wam_pd_sine.toml"
    calm = trial(study, [1.0] * 4, 2.5, "pd", None, 10.0, 10.0)
    wild = trial(study, [1.0, 1.0, 40.0, 1.0], 2.5, "pd", None, 10.0, 10.0)
    assert calm.stable, calm.reason
    assert not wild.stable and "joint 3" in wild.reason


@pytest.mark.slow
def test_nonlinear_stability_boundary_brackets_the_analytic_bound():
    """On the full plant, each joint is stable at 0.85 and unstable at 1.15 of the python-control bound
    (the search's two independent answers agree within 15 %; measured 0.88-0.93 at its 10 % resolution).
    At 0.85 the resolvers' noise fills more than half of the torque spectrum above 10 Hz, which the
    former judge (that share alone) called unstable: the limit-clipping oscillation is what tells."""
    from controllers.tools.tune_pd import analytic_bounds, loop_setup, trial

    study = STUDIES / "wam_pd_sine.toml"
    bounds = analytic_bounds(loop_setup(study), [0.0])
    for joint in range(4):

        def at(factor, joint=joint):
            return [factor * bounds[joint] if i == joint else 1.0 for i in range(4)]

        near, beyond = (
            trial(study, at(0.85), 2.5, "pd", None, 10.0, 10.0),
            trial(study, at(1.15), 2.5, "pd", None, 10.0, 10.0),
        )
        assert near.stable, (joint, near.reason)
        assert not beyond.stable and f"joint {joint + 1}" in beyond.reason, (joint, beyond.reason)
    share = int(near.reason.split("at most ")[1].split(" %")[0])  # joint 4, the last: the noisiest
    assert share > 50, near.reason


def test_a_block_option_outside_its_choices_names_the_key_and_the_closest():
    from controllers.blocks.adaptive import AdaptiveFeedforward
    from controllers.blocks.sensing import JointSensing
    from cosim.errors import InputError

    with pytest.raises(
        InputError, match=r"a.projection must be one of 'none', 'nonnegative', got 'nonegative'.*'nonnegative'"
    ):
        AdaptiveFeedforward("a", projection="nonegative")
    with pytest.raises(InputError, match=r"s.mode must be one of 'error', 'position', got 3"):
        JointSensing("s", mode=3)

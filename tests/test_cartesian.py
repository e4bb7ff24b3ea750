"""Cartesian control (section 3): kinematics against Pinocchio, the inversions of eqs. 20-32, the
null space keeping cyclic motion cyclic, orientation convergence, and the Figure 6 study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.blocks.cartesian import (
    CartesianReference,
    CartesianSquare,
    damping,
    exact_reference,
    filter_input,
    orientation_reference,
    pinv_apply,
    pseudo_inverse,
    pseudo_inverse_rate,
    quaternion_of,
    row_qr,
    triplet_error,
)
from controllers.dynamics.kinematics import Chain, chain_of, tip_state
from controllers.dynamics.robot import dh_transform
from controllers.dynamics.robot_files import find_robot
from controllers.dynamics.tree import random_chain
from cosim.block import RunContext, Signals
from cosim.errors import InputError, RunError

from .conftest import STUDIES

TEST_STUDIES = Path(__file__).parent / "studies"


def random_dh_chain(seed: int, n: int = 6, prismatic: float = 0.3) -> Chain:
    rng = np.random.default_rng(seed)
    tree = random_chain(n, rng, prismatic=prismatic)
    tool_R, tool_p = dh_transform(rng.uniform(-1, 1), rng.uniform(-0.2, 0.2), rng.uniform(0, 0.2), 0.3)
    return Chain(tree, n - 1, tool_R, tool_p)


def _pinocchio_tool(chain: Chain):
    """Pinocchio model of a chain with its tool frame."""
    import pinocchio as pin

    from controllers.dynamics.pinocchio_model import _se3_of_motion_transform, tree_to_pinocchio

    pm, _ = tree_to_pinocchio(chain.tree)
    k = chain.body
    tool = _se3_of_motion_transform(chain.tree.X_after[k]) * pin.SE3(chain.tool_rotation, chain.tool_origin)
    pm.addFrame(pin.Frame("tool", k + 1, tool, pin.FrameType.OP_FRAME))
    return pm, pm.createData(), pm.getFrameId("tool")


@pytest.mark.parametrize("which", ["wam", "chain0", "chain1", "chain2"])
def test_pose_jacobian_and_its_rate_agree_with_pinocchio(which):
    import pinocchio as pin

    if which == "wam":
        from controllers.dynamics.pinocchio_model import to_pinocchio

        chain = chain_of(find_robot("wam4"))
        pm, data = to_pinocchio(find_robot("wam4"))
        fid = pm.getFrameId("tool")
    else:
        chain = random_dh_chain(int(which[-1]))
        pm, data, fid = _pinocchio_tool(chain)
    rng = np.random.default_rng(4)
    n = chain.tree.n
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, n), rng.normal(0, 2, n)
        tip = tip_state(chain, q, qd)
        pin.forwardKinematics(pm, data, q, qd, np.zeros(n))
        pin.updateFramePlacements(pm, data)
        J = pin.computeFrameJacobian(pm, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(pm, data, fid, pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(tip.position, data.oMf[fid].translation, atol=1e-12)
        assert np.allclose(tip.rotation, data.oMf[fid].rotation, atol=1e-12)
        assert np.allclose(tip.jacobian, J, atol=1e-12)
        # classical acceleration at qdd = 0 is Jdot qd
        assert np.allclose(tip.jacobian_rate @ qd, np.concatenate([acc.linear, acc.angular]), atol=1e-10)


def test_jacobian_and_its_rate_against_finite_differences():
    chain = random_dh_chain(5, n=7)
    rng = np.random.default_rng(5)
    q, qd, h = rng.uniform(-2, 2, 7), rng.normal(0, 1, 7), 1e-6
    tip = tip_state(chain, q, qd)
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        dp = (tip_state(chain, q + dq).position - tip_state(chain, q - dq).position) / (2 * h)
        assert np.allclose(tip.jacobian[:3, j], dp, atol=1e-8)
    Jdot = (tip_state(chain, q + h * qd).jacobian - tip_state(chain, q - h * qd).jacobian) / (2 * h)
    assert np.allclose(tip.jacobian_rate, Jdot, atol=1e-7)


def test_qr_solution_equals_lstsq_and_pinv():
    """Eqs. 30-32 on random full-row-rank Jacobians: the pseudo-inverse is never formed."""
    rng = np.random.default_rng(6)
    for m, n in ((3, 3), (3, 4), (3, 7), (6, 7), (6, 9)):
        J, x, v = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
        R, Q = row_qr(J)
        assert np.allclose(R @ Q, J) and np.allclose(np.triu(R, 1), 0) and np.allclose(Q @ Q.T, np.eye(m))
        assert np.allclose(pinv_apply(R, Q, x), np.linalg.lstsq(J, x, rcond=None)[0])
        assert np.allclose(pinv_apply(R, Q, x), np.linalg.pinv(J) @ x)
        # eq. 32 against eq. 29 written out with an explicit pseudo-inverse
        Jdot, qd_r, xd_r, xdd_r, psi, psi_dot = (
            rng.normal(size=(m, n)),
            v,
            *rng.normal(size=(2, m)),
            *rng.normal(size=(2, n)),
        )
        Jp = np.linalg.pinv(J)
        expected = Jp @ (xdd_r + 7.0 * xd_r - Jdot @ qd_r) + (np.eye(n) - Jp @ J) @ (psi_dot + 7.0 * psi)
        assert np.allclose(filter_input(R, Q, Jdot, qd_r, xd_r, xdd_r, psi, psi_dot, 7.0), expected)


def test_pseudo_inverse_rate_is_the_derivative_of_the_pseudo_inverse():
    """Eq. 24 against a central difference of eq. 23 along J(t) = J0 + t J1."""
    rng = np.random.default_rng(7)
    J0, J1, h = rng.normal(size=(3, 5)), rng.normal(size=(3, 5)), 1e-6
    numeric = (pseudo_inverse(J0 + h * J1) - pseudo_inverse(J0 - h * J1)) / (2 * h)
    assert np.allclose(pseudo_inverse_rate(J0, J1), numeric, atol=1e-7)


def test_exact_transformation_is_consistent():
    """Eqs. 25-26: J qd_r = xd_r, J qdd_r + Jdot qd_r = xdd_r, and qdd_r is the derivative of qd_r."""
    chain, rng, h = chain_of(find_robot("wam4")), np.random.default_rng(8), 1e-6
    q, qd = np.array([0.2, 0.7, -0.3, 1.5]), rng.normal(0, 1, 4)
    xd_r, xdd_r = rng.normal(size=(2, 3))

    def at(s):  # along q(s) = q + s qd, xd_r(s) = xd_r + s xdd_r
        tip = tip_state(chain, q + s * qd, qd)
        return exact_reference(
            tip.jacobian[:3], tip.jacobian_rate[:3], xd_r + s * xdd_r, xdd_r, -5.0 * (q + s * qd), -5.0 * qd
        )

    (qd_r, qdd_r), tip = at(0.0), tip_state(chain, q, qd)
    J, Jdot = tip.jacobian[:3], tip.jacobian_rate[:3]
    assert np.allclose(J @ qd_r, xd_r) and np.allclose(J @ qdd_r + Jdot @ qd_r, xdd_r)
    assert np.allclose((at(h)[0] - at(-h)[0]) / (2 * h), qdd_r, atol=1e-6)


def test_damped_inverse_at_an_exact_singularity_is_finite():
    J = np.array([[1.0, 2.0, 0.0, 1.0], [2.0, 4.0, 0.0, 2.0], [0.0, 1.0, 1.0, 0.0]])  # rank 2
    R, Q = row_qr(J)
    sigma, mu2 = damping(R, threshold=0.02, mu_max=0.05)
    assert sigma < 1e-12 and mu2 == pytest.approx(0.05**2)
    out = pinv_apply(R, Q, np.array([1.0, -1.0, 0.5]), mu2)
    assert np.all(np.isfinite(out)) and np.linalg.norm(out) < 1e3
    # a singular WAM posture (found by minimising the smallest singular value; 9e-15 there):
    # the block damps, nothing is NaN, sigma_min says why
    block = CartesianReference("c")
    block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    q = np.array([0.0, 0.64947368, 0.89394583, 0.20599134])
    x = tip_state(block.chain, q).position
    u = Signals({"q": q, "qd": np.zeros(4), "x_d": x + 0.05, "xd_d": np.zeros(3), "xdd_d": np.zeros(3)})
    block.output(0.0, u, y)
    assert y.sigma_min[0] < 1e-6
    assert all(np.all(np.isfinite(y[p.name])) for p in block.outputs)


def _kinematic_run(block: CartesianReference, source, q0, duration: float, dt: float = 5e-3, observe=None):
    """Perfect tracking: the arm moves with qd = qd_r (the reference the controller tracks)."""
    block.reset(RunContext(0.0, dt, dt, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    q, qd = np.array(q0, dtype=float), np.zeros(len(q0))
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        x_d, xd_d, xdd_d = source(t)
        u = Signals({"q": q, "qd": qd, "x_d": x_d, "xd_d": xd_d, "xdd_d": xdd_d})
        block.output(t, u, y)
        if observe is not None:
            observe(t, q, qd, y)
        block.update(t, u)
        q, qd = q + dt * y.qd_r + 0.5 * dt * dt * y.qdd_r, y.qd_r + dt * y.qdd_r
    return q


def _square_source(laps: int):
    square = CartesianSquare("sq", q0=[0.0, 0.6, 0.0, 1.6], centre=[0.40, 0.0, 0.05], laps=laps)
    y = Signals({p.name: np.zeros(p.size) for p in square.outputs})

    def source(t):
        square.output(t, None, y)
        return y.x_d.copy(), y.xd_d.copy(), y.xdd_d.copy()

    return square, source


@pytest.mark.slow
@pytest.mark.parametrize("gain", [5.0, 0.0])
def test_cyclic_cartesian_motion_gives_cyclic_joint_motion(gain):
    """20 laps of the Figure 6 square: with the null-space term the joints repeat every lap (drift
    below 1e-3 rad); the mere pseudo-inverse (gain 0) lets them wander."""
    square, source = _square_source(20)
    at_corner = []

    def observe(t, q, qd, y):
        phase = (t - square.approach) / square.lap_time
        if t >= square.approach - 1e-9 and abs(phase - round(phase)) < 1e-9:
            at_corner.append(q.copy())

    block = CartesianReference("c", lambda_=48.0, filter_lambda=100.0, null_space_gain=gain, stop_at_joint_limits=False)
    _kinematic_run(block, source, [0.0, 0.6, 0.0, 1.6], square.approach + 20 * square.lap_time, observe=observe)
    laps = np.array(at_corner)
    assert len(laps) == 21
    drift = np.max(np.abs(laps[-1] - laps[1]))  # lap 1's end to lap 20's end
    if gain > 0:
        assert drift < 1e-3
    else:
        assert drift > 0.1


@pytest.mark.slow
@pytest.mark.parametrize(
    "hold, dt, tolerance", [("zero", 5e-3, 0.15), ("zero", 1e-3, 0.025), ("first", 5e-3, 0.02), ("first", 1e-3, 1e-3)]
)
def test_filter_matches_the_exact_transformation_in_the_range_space(hold, dt, tolerance):
    """Eq. 29 makes ``e = J qd_r - xd_r`` decay at lambda and ``J qdd_r + Jdot qd_r - xdd_r = -lambda e``
    exactly; after its transient, sampled at 200 Hz (the study's rate) or 1 kHz, e stays within
    ``tolerance`` of ``|xd_r|`` on the Figure 6 square (4.7 m/s, 3.7 g): first order in the step with
    the forcing held, second order with it carried at its rate."""
    square, source = _square_source(2)
    filt = CartesianReference("f", lambda_=48.0, filter_lambda=100.0, filter_hold=hold)
    worst = {"velocity": 0.0, "identity": 0.0}

    def observe(t, q, qd, y):
        tip = tip_state(filt.chain, q, qd)
        J, Jdot = tip.jacobian[:3], tip.jacobian_rate[:3]
        x_d, xd_d, xdd_d = source(t)
        xd_r = xd_d - 48.0 * (tip.position - x_d)
        xdd_r = xdd_d - 48.0 * (J @ qd - xd_d)
        e = J @ y.qd_r - xd_r
        worst["identity"] = max(worst["identity"], np.max(np.abs(J @ y.qdd_r + Jdot @ y.qd_r - xdd_r + 100.0 * e)))
        if t > 0.2:  # the filter's transient (1/lambda = 10 ms) and the start
            worst["velocity"] = max(worst["velocity"], np.max(np.abs(e)) / max(1.0, np.abs(xd_r).max()))

    _kinematic_run(filt, source, [0.0, 0.6, 0.0, 1.6], square.approach + 2 * square.lap_time, dt=dt, observe=observe)
    assert worst["identity"] < 1e-9
    assert worst["velocity"] < tolerance


@pytest.mark.slow
@pytest.mark.parametrize("hold, bound", [("zero", 0.03), ("first", 6e-3)])
def test_implied_desired_joint_trajectory_follows_the_motion(hold, bound):
    """Eq. 22: with qd = qd_r, q_d = q exactly in continuous time; sampled, the gap is a
    discretisation error that shrinks with the step (a lap of the square at 4.7 m/s)."""
    worst = []
    for dt in (5e-3, 1e-3):
        square, source = _square_source(1)
        gaps = []
        block = CartesianReference("c", lambda_=48.0, filter_lambda=100.0, filter_hold=hold)
        _kinematic_run(
            block,
            source,
            [0.0, 0.6, 0.0, 1.6],
            square.approach + square.lap_time,
            dt=dt,
            observe=lambda t, q, qd, y, gaps=gaps: gaps.append(np.max(np.abs(q - y.q_d))),
        )
        assert gaps[0] == 0.0
        worst.append(max(gaps))
    assert worst[0] < bound and worst[1] < worst[0] / 3


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["triplet", "quaternion"])
def test_orientation_converges_on_a_seven_joint_chain(kind):
    """A pose task (eq. 28, or Euler parameters) from a 40-degree orientation error to a fixed pose."""
    from scipy.spatial.transform import Rotation

    chain = random_dh_chain(11, n=7, prismatic=0.0)
    q0 = np.array([0.3, -0.5, 0.4, 1.0, -0.6, 0.8, 0.2])
    tip0 = tip_state(chain, q0)
    R_d = Rotation.from_rotvec(np.deg2rad(40) * np.array([1.0, 2.0, -1.0]) / np.sqrt(6)).as_matrix() @ tip0.rotation
    goal = np.concatenate([tip0.position + [0.02, -0.01, 0.03], R_d.ravel()])
    errors = []
    block = CartesianReference(
        "c", chain=chain, task="pose", lambda_=10.0, filter_lambda=100.0, orientation=kind, null_space_gain=1.0
    )
    q_end = _kinematic_run(
        block,
        lambda t: (goal, np.zeros(6), np.zeros(6)),
        q0,
        2.0,
        dt=1e-3,
        observe=lambda t, q, qd, y: errors.append(np.linalg.norm(y.orientation_err)),
    )
    assert errors[0] > 0.2
    assert errors[-1] < 1e-4 * errors[0]
    assert np.all(np.diff(errors[50:]) <= 1e-12)  # monotone after the start
    R = tip_state(chain, q_end).rotation
    assert np.linalg.norm(triplet_error(R, R_d)) < 1e-4  # from 0.33 (40 degrees)


def test_orientation_references_vanish_on_target_and_quaternion_sign():
    R = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    w_d = np.array([0.1, -0.2, 0.3])
    for kind in ("triplet", "quaternion"):
        w_r, wd_r = orientation_reference(R, R, w_d, w_d, np.zeros(3), 5.0, kind)
        assert np.allclose(w_r, w_d) and np.allclose(wd_r, 0.0, atol=1e-12)
    from scipy.spatial.transform import Rotation

    big = Rotation.from_rotvec(np.deg2rad(200) * np.array([0.0, 0.6, 0.8])).as_matrix()
    quat = quaternion_of(big)  # the same rotation, written with eta >= 0
    assert quat[0] >= 0 and np.allclose(Rotation.from_quat([*quat[1:], quat[0]]).as_matrix(), big)


def test_joint_limits_stop_the_run_with_the_joint_named():
    block = CartesianReference("c")
    block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
    y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
    u = Signals(
        {
            "q": np.array([0.0, 2.1, 0.0, 1.0]),
            "qd": np.zeros(4),
            "x_d": np.zeros(3),
            "xd_d": np.zeros(3),
            "xdd_d": np.zeros(3),
        }
    )
    with pytest.raises(RunError, match=r"joint 2 at 2\.1000 rad left its limits \[-2, 2\]"):
        block.output(0.25, u, y)


def centre_gradient(q):
    return q - np.array([0.1, 0.2, 0.3, 0.4])


def test_user_gradient_equals_the_built_in_one_and_cartesian_pd_torque():
    built_in = CartesianReference("a", null_space_centre=[0.1, 0.2, 0.3, 0.4], cartesian_kd=[50.0, 60.0, 70.0])
    given = CartesianReference("b", gradient="tests.test_cartesian:centre_gradient", cartesian_kd=[50.0, 60.0, 70.0])
    rng = np.random.default_rng(9)
    q, qd = np.array([0.2, 0.7, -0.3, 1.5]), rng.normal(0, 1, 4)
    u = Signals(
        {
            "q": q,
            "qd": qd,
            "x_d": tip_state(built_in.chain, q).position + 0.01,
            "xd_d": rng.normal(size=3),
            "xdd_d": rng.normal(size=3),
        }
    )
    outs = []
    for block in (built_in, given):
        block.reset(RunContext(0.0, 5e-3, 5e-3, np.random.default_rng(0)))
        y = Signals({p.name: np.zeros(p.size) for p in block.outputs})
        block.output(0.0, u, y)
        outs.append(y)
    assert np.allclose(outs[0].qd_r, outs[1].qd_r) and np.allclose(outs[0].qdd_r, outs[1].qdd_r, atol=1e-6)
    tip = tip_state(built_in.chain, q, qd)
    xd_r = u.xd_d - 20.0 * (tip.position - u.x_d)
    J = tip.jacobian[:3]
    assert np.allclose(outs[0].tau_cart, -J.T @ (np.array([50.0, 60.0, 70.0]) * (J @ qd - xd_r)))


@pytest.mark.parametrize(
    "setting, message",
    [
        ({"task": "force"}, "task"),
        ({"mode": "approximate"}, "mode"),
        ({"orientation": "euler"}, "orientation"),
        ({"lambda_": -1.0}, "lambda_"),
        ({"lambda_": [1.0, 2.0]}, "lambda_"),
        ({"gradient": "no_such_module:f"}, "gradient"),
        ({"singular_threshold": 0.0}, "singular_threshold"),
        ({"filter_hold": "cubic"}, "filter_hold"),
    ],
)
def test_bad_cartesian_settings_are_named(setting, message):
    with pytest.raises(InputError, match=message):
        CartesianReference("c", **setting)


def test_square_trajectory_is_smooth_and_closed():
    square = CartesianSquare("sq", q0=[0.0, 0.6, 0.0, 1.6], centre=[0.4, 0.0, 0.05], laps=2)
    y = Signals({p.name: np.zeros(p.size) for p in square.outputs})
    dt = 1e-4
    rows = []
    for t in np.arange(0.0, square.approach + 2 * square.lap_time + 0.2, dt):
        square.output(t, None, y)
        rows.append(np.concatenate([y.x_d, y.xd_d, y.xdd_d]))
    rows = np.array(rows)
    # velocity is the derivative of position, acceleration of velocity (to the step's accuracy)
    assert np.max(np.abs(np.gradient(rows[:, 0:3], dt, axis=0)[1:-1] - rows[1:-1, 3:6])) < 1e-2
    assert np.max(np.abs(np.diff(rows[:, 3:6], axis=0))) < 1e-2  # continuous velocity
    side = np.linalg.norm(square.corners[1] - square.corners[0])
    assert side == pytest.approx(1.0) and np.allclose(rows[-1, :3], square.corners[0])
    assert np.max(np.linalg.norm(rows[:, 3:6], axis=1)) == pytest.approx(1.875 / 0.4, rel=1e-3)  # 4.7 m/s
    with pytest.raises(InputError, match="perpendicular"):
        CartesianSquare("bad", horizontal=[1.0, 0.0, 0.0], vertical=[1.0, 1.0, 0.0])


@pytest.mark.slow
def test_true_parameters_cartesian_error_decays_at_lambda(cosim_run):
    result = cosim_run(TEST_STUDIES / "cartesian_true_parameters.toml")
    result.assert_ok()
    log = result.log()
    error = np.linalg.norm(log["tip.x_err"], axis=1)
    late = (log.t > 0.2) & (log.t < 0.95)  # after s has decayed (K_D / H)
    rate = -np.polyfit(log.t[late], np.log(error[late]), 1)[0]
    assert rate == pytest.approx(10.0, rel=0.02)  # Lambda = 10 1/s
    assert error[0] > 0.015 and error[-1] < 1e-3 * error[0]


@pytest.mark.slow
def test_fig6_end_to_end_short(cosim_run):
    result = cosim_run(
        STUDIES / "fig6_cartesian_square.toml",
        settings=[
            "study.duration=4.3",
            "metrics.cartesian_rms_error_cm.stop=4.2",
            "metrics.rms_error_after_first_lap_cm.stop=4.2",
            "metrics.true_rms_error_after_first_lap_cm.stop=4.2",
            "metrics.joint_drift_rad.stop=4.2",
        ],
    )
    result.assert_ok()
    pd, adaptive = (result.cases[c].metrics for c in ("pd", "adaptive"))
    assert len(pd["cartesian_rms_error_cm"]) == 2 and len(adaptive["cartesian_rms_error_cm"]) == 2
    assert result.comparisons["improvement_after_first_lap"] > 5.0  # lap 2: about 9
    assert result.comparisons["improvement_over_highest_pd"] > 1.5  # lap 2: about 2.5
    # the per-lap metric recomputed from the log: RMS of |x - x_d| over lap 2, in cm
    log = result.log("adaptive")
    lap2 = (log.t >= 2.6 - 1e-12) & (log.t < 4.2 - 1e-12)
    expected = 100 * np.sqrt(np.mean(np.sum(log["tip.x_err"][lap2] ** 2, axis=1)))
    assert adaptive["cartesian_rms_error_cm"][1] == pytest.approx(expected, rel=1e-12)
    report = (Path(result.out_dir) / "report.md").read_text()
    assert "against trajectory.x_d[1]" in report and "tip.x_err" in report


@pytest.mark.parametrize(("jerk_time", "brake"), [(0.0, None), (0.1, None), (0.25, None), (0.1, 0.8)])
def test_trapezoid_profile_integrates_its_own_rates_and_jerk_corners_keep_the_cruise(jerk_time, brake):
    """s, ds, dds of the profile are one another's integrals (checked by the trapezoidal rule), it
    goes rest to rest from 0 to 1, cruises at 1 / (T - (blend + brake) / 2) whatever the corners,
    and with a jerk time its acceleration is continuous, peaking at v / (blend - jerk_time)."""
    from controllers.blocks.cartesian import trapezoid

    T, blend = 1.5, 0.5
    t = np.linspace(0.0, T, 30001)
    s, ds, dds = np.array([trapezoid(x, T, blend, jerk_time, brake) for x in t]).T
    dt = t[1] - t[0]
    assert (
        s[0] == 0.0
        and s[-1] == pytest.approx(1.0, abs=1e-12)
        and ds[0] == 0.0
        and ds[-1] == pytest.approx(0.0, abs=1e-12)
    )
    assert np.allclose(np.cumsum(0.5 * (ds[1:] + ds[:-1])) * dt, s[1:], atol=1e-8)
    assert np.allclose(np.cumsum(0.5 * (dds[1:] + dds[:-1])) * dt, ds[1:], atol=1e-4 if jerk_time == 0 else 1e-8)
    v = 1.0 / (T - 0.5 * (blend + (brake or blend)))
    assert ds.max() == pytest.approx(v) and dds.max() == pytest.approx(v / (blend - jerk_time))
    assert -dds.min() == pytest.approx(v / ((brake or blend) - jerk_time))
    steps = np.abs(np.diff(dds)).max()
    assert steps > 0.5 * v / blend if jerk_time == 0 else steps < 2 * v / (blend - jerk_time) / jerk_time * dt


def test_trapezoidal_waypoints_cruise_and_brake_at_the_set_rates():
    from controllers.blocks.cartesian import CartesianWaypoints

    path = CartesianWaypoints(
        "w",
        q0=[-0.6144, 1.369, 0.4301, 1.2998],
        points=[[0.7, -0.3, -0.2], [0.7, 0.3, -0.2]],
        durations=[0.8, 1.2],
        blend=0.4,
    )
    y = Signals({p.name: np.zeros(p.size) for p in path.outputs})
    speeds, accels = [], []
    for t in np.arange(0.8, 2.0, 1e-3):
        path.output(t, None, y)
        speeds.append(y.xd_d[1])
        accels.append(y.xdd_d[1])
    assert max(speeds) == pytest.approx(0.6 / (1.2 - 0.4)) and max(accels) == pytest.approx(0.75 / 0.4)
    path.output(2.0, None, y)
    assert np.allclose(y.x_d, [0.7, 0.3, -0.2]) and np.allclose(y.xd_d, 0.0)
    with pytest.raises(InputError, match="blend"):
        CartesianWaypoints("bad", points=[[0.5, 0.0, 0.0]], durations=[0.5], blend=0.3)
    with pytest.raises(InputError, match="jerk_time"):
        CartesianWaypoints("bad", points=[[0.5, 0.0, 0.0]], durations=[0.5], blend=0.2, jerk_time=0.15)
    with pytest.raises(InputError, match="jerk_time"):
        CartesianWaypoints("bad", points=[[0.5, 0.0, 0.0]], durations=[0.5], jerk_time=0.1)
    with pytest.raises(InputError, match="blend"):
        CartesianWaypoints("bad", points=[[0.5, 0.0, 0.0]], durations=[0.5], blend=[0.2, 0.4])
    with pytest.raises(InputError, match="blend"):
        CartesianWaypoints("bad", points=[[0.5, 0.0, 0.0]], durations=[0.5], blend=[0.1, 0.1, 0.1])


@pytest.mark.parametrize("gain", [20.0, 60.0])
def test_the_forearm_line_converges_onto_the_face_plane_at_the_rate_its_gain_sets(gain):
    """Whole-arm pushing's line-keeping term (eq. 27 with f = 1/2 y^2, y the forearm's component along the
    face normal), the tool held: with qd = qd_r = -lambda N grad f, dy/dt = -lambda |N grad y|^2 y, so y
    decays at that rate, and to zero."""
    from controllers.blocks.tasks import forearm_in_xz_plane, forearm_y

    q0 = np.array([-0.6144, 1.369, 0.4301, 1.2998]) + np.array([0.0, 0.0, 0.08, 0.0])  # the box push's start, tilted
    block = CartesianReference(
        "c", lambda_=30.0, mode="exact", null_space_gain=gain, gradient="controllers.blocks.tasks:forearm_in_xz_plane"
    )
    tip = tip_state(block.chain, q0).position
    ys, rates = [], []

    def observe(t, q, qd, y):
        J = tip_state(block.chain, q).jacobian[:3]
        N = np.eye(4) - np.linalg.pinv(J) @ J
        grad_y = forearm_in_xz_plane(q) / forearm_y(q)  # grad f = y grad y
        ys.append(forearm_y(q))
        rates.append(gain * grad_y @ N @ grad_y)

    dt = 1e-3
    _kinematic_run(block, lambda t: (tip, np.zeros(3), np.zeros(3)), q0, 0.5, dt=dt, observe=observe)
    ys, rates = np.array(ys), np.array(rates)
    assert abs(ys[0]) > 0.01  # a centimetre off the plane to start
    measured = -np.diff(np.log(np.abs(ys[:100]))) / dt  # the first 0.1 s
    assert np.allclose(measured, 0.5 * (rates[:99] + rates[1:100]), rtol=0.02), (measured[:3], rates[:3])
    assert abs(ys[-1]) < np.exp(-0.8 * rates[0] * 0.5) * abs(ys[0])  # and on to the plane

"""URDF arms as robot files and plant FMUs: the Panda, the UR5 and seeded random chains against Pinocchio."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from controllers.dynamics.closed_forms import gravity_vector, mass_matrix, rnea
from controllers.dynamics.kinematics import chain_of, tip_pose
from controllers.dynamics.robot import load_robot
from controllers.dynamics.tree import from_robot
from controllers.dynamics.urdf import example_robot_urdf, robot_tables, write_plant, write_robot_file

from .conftest import ROOT, STUDIES
from .helpers import IDEAL, initial_outputs, lossless

pin = pytest.importorskip("pinocchio")
ARMS = ["panda", "ur5"]


def _pinocchio(urdf, joint_names):
    """Pinocchio's model of the URDF with every joint off the chain locked at zero (a gripper's fingers)."""
    full = pin.buildModelFromUrdf(str(urdf))
    lock = [full.getJointId(n) for n in full.names[1:] if n not in joint_names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    return model, model.createData()


def _agrees_with_pinocchio(urdf, tip, tables, tmp_path, seed):
    write_robot_file(tables, tmp_path / "robot.toml")
    robot = load_robot(tmp_path / "robot.toml")
    tree = from_robot(robot)
    model, data = _pinocchio(urdf, [j["name"] for j in tables["joint"]])
    assert model.nq == robot.dof
    R0 = np.array(tables["robot"]["base_rotation"]).reshape(3, 3)
    o0 = np.array(tables["robot"]["base_origin"])
    chain = chain_of(robot)
    rng = np.random.default_rng(seed)
    for _ in range(4):
        q, v, a = rng.uniform(-1.5, 1.5, (3, robot.dof))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.max(np.abs(mass_matrix(tree, q) - M)) < 1e-12 * np.max(np.abs(M))
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.max(np.abs(gravity_vector(tree, q) - g)) < 1e-12 * max(1.0, np.max(np.abs(g)))
        tau = pin.rnea(model, data, q, v, a)
        assert np.max(np.abs(rnea(tree, q, v, a) - tau)) < 1e-12 * np.max(np.abs(tau))
        pin.framesForwardKinematics(model, data, q)
        tip_pin = data.oMf[model.getFrameId(tip)]
        R_tool, o_tool = robot.frames(q)[-1]
        assert np.max(np.abs(R0 @ o_tool + o0 - tip_pin.translation)) < 1e-12  # DH frames fit the URDF's
        assert np.max(np.abs(R0 @ R_tool - tip_pin.rotation)) < 1e-12  # the tool frame is the tip link
        position, rotation = tip_pose(chain, q)  # what the Cartesian blocks aim
        assert np.max(np.abs(R0 @ position + o0 - tip_pin.translation)) < 1e-12
        assert np.max(np.abs(R0 @ rotation - tip_pin.rotation)) < 1e-12
    return robot


@pytest.mark.parametrize("arm", ARMS)
def test_example_arm_robot_file_has_pinocchios_dynamics_and_kinematics(arm, tmp_path):
    urdf, tip = example_robot_urdf(arm)
    _agrees_with_pinocchio(urdf, tip, robot_tables(urdf, tip, arm, rotor_inertia=0.0), tmp_path, seed=1)


@pytest.mark.parametrize("arm", ARMS)
def test_the_committed_plant_folder_is_what_the_converter_writes(arm, tmp_path):
    # The committed Panda and UR5 keep one rotor for every joint (reflected 0.1 kg m^2, the first
    # version's default), which their studies were tuned and measured on.
    urdf, tip = example_robot_urdf(arm)
    write_robot_file(robot_tables(urdf, tip, arm, rotor_inertia=1e-5), tmp_path / "robot.toml")
    fresh = tomllib.loads((tmp_path / "robot.toml").read_text())
    committed = tomllib.loads((ROOT / "fmus" / arm / "robot.toml").read_text())
    assert fresh == committed, f"regenerate with: python -m controllers.tools.urdf {arm} --out fmus/{arm} " + (
        "--rotor-inertia 1e-5"
    )


def _inertial(rng, origin: str, digits: int) -> str:
    """A link's random physical inertial element (mass to ``digits`` decimals, inertias to two more)."""
    A = rng.normal(size=(3, 3))
    I_ = 0.05 * (A @ A.T + 0.5 * np.eye(3))
    inertias = " ".join(
        f'{k}="{I_[i, j]:.{digits + 2}f}"'
        for k, (i, j) in zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), INERTIA_ORDER, strict=True)
    )
    return f'<inertial>{origin}<mass value="{rng.uniform(0.5, 3):.{digits}f}"/><inertia {inertias}/></inertial>'


INERTIA_ORDER = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _side_body_and_tip(parent: str, inertial, origin) -> list[str]:
    """A body off the chain (on a joint held at zero, hanging from l1), the tip link, the closing tag."""
    return [
        f'<link name="side">{inertial()}</link>',
        f'<joint name="side_joint" type="revolute"><parent link="l1"/><child link="side"/>{origin()}'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
        f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="tip"/>{origin()}</joint>',
        "</robot>",
    ]


def _random_urdf(path, rng, n):
    """A serial chain with random joint origins, axes and inertias, a fixed link in the middle and a side body."""

    def origin():
        return (
            f'<origin xyz="{" ".join(f"{x:.6f}" for x in rng.normal(0, 0.3, 3))}" '
            f'rpy="{" ".join(f"{x:.6f}" for x in rng.uniform(-np.pi, np.pi, 3))}"/>'
        )

    def inertial():
        return _inertial(rng, origin(), 6)

    parts = ['<robot name="random">', '<link name="base"/>']
    parent = "base"
    for k in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        if k == n // 2:  # a fixed link in the chain
            parts += [
                f'<link name="spacer">{inertial()}</link>',
                f'<joint name="fix" type="fixed"><parent link="{parent}"/><child link="spacer"/>{origin()}</joint>',
            ]
            parent = "spacer"
        parts += [
            f'<link name="l{k}">{inertial()}</link>',
            f'<joint name="j{k}" type="revolute"><parent link="{parent}"/><child link="l{k}"/>{origin()}'
            f'<axis xyz="{" ".join(f"{x:.6f}" for x in axis)}"/>'
            '<limit lower="-2" upper="2" effort="50" velocity="2"/></joint>',
        ]
        parent = f"l{k}"
    path.write_text("\n".join(parts + _side_body_and_tip(parent, inertial, origin)))


@pytest.mark.parametrize("seed", range(6))
def test_random_urdf_chains_agree_with_pinocchio(seed, tmp_path):
    rng = np.random.default_rng(100 + seed)
    urdf = tmp_path / "random.urdf"
    _random_urdf(urdf, rng, n=int(rng.integers(3, 8)))
    _agrees_with_pinocchio(urdf, "tip", robot_tables(urdf, "tip", "random", rotor_inertia=0.0), tmp_path, seed)


@pytest.mark.parametrize("arm", ARMS + ["rounded"])
def test_the_urdf_plant_fmu_accelerates_as_pinocchio_says(arm, _private_fmu_cache, tmp_path):
    """The arm built from the WAM's C sources with the URDF's numbers: rigid, lossless, against aba + armature,
    and its tool at the URDF's tip link. ``rounded``: a URDF written to 4 decimals with two prismatic joints,
    nearly parallel axes (Hayati's beta) and a near miss of 1e-7 m, in a plant folder outside fmus/."""
    from cosim.fmubuild import build_fmu

    if arm == "rounded":
        urdf, tip = tmp_path / "rounded.urdf", "tip"
        rng = np.random.default_rng(706)
        _rounded_urdf(urdf, rng, n=int(rng.integers(3, 8)))
        folder = write_plant(robot_tables(urdf, tip, "rounded"), tmp_path / "rounded", "rounded", urdf.name)
        assert robot_tables(urdf, tip, "rounded")["robot"]["dof"] == 7
    else:
        (urdf, tip), folder = example_robot_urdf(arm), ROOT / "fmus" / arm
    fmu = build_fmu(folder, 3)
    robot = load_robot(folder / "robot.toml")
    assert arm != "rounded" or (robot.prismatic.sum() == 2 and any(abs(link.beta) > 1e-9 for link in robot.links))
    model, data = _pinocchio(urdf, [link.name for link in robot.links])
    R0 = np.array(robot.data["robot"]["base_rotation"]).reshape(3, 3)
    o0 = np.array(robot.data["robot"]["base_origin"])
    n = robot.dof
    model.armature = np.diag(robot.reflected_rotor_inertia()).copy()  # j2mp is diagonal here
    rng = np.random.default_rng(5)
    for _ in range(3):
        q, qd = rng.uniform(-1.0, 1.0, n), rng.normal(0.0, 1.0, n)
        tau_m = rng.uniform(-0.5, 0.5, n) * np.array(robot.data["motor"]["torque_limit"])  # not clipped
        out = initial_outputs(fmu, {**IDEAL, **lossless(n), "q0": list(q), "qd0": list(qd)}, tau_m)
        qdd = out["qdd"]
        oracle = pin.aba(model, data, q, qd, robot.j2mp.T @ tau_m)
        assert np.max(np.abs(qdd - oracle)) < 1e-9 * np.max(np.abs(oracle))
        pin.framesForwardKinematics(model, data, q)
        assert np.max(np.abs(R0 @ out["tip"] + o0 - data.oMf[model.getFrameId(tip)].translation)) < 1e-12


def test_unsupported_chains_and_unknown_links_are_named(tmp_path):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(
        '<robot name="s"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint>'
        '<joint name="turn" type="revolute"><parent link="b"/><child link="c"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="joint 'free' on the chain is floating"):
        robot_tables(urdf, "c", "s")
    with pytest.raises(ValueError, match="no link 'cc' in the URDF"):
        robot_tables(urdf, "cc", "s")


@pytest.mark.slow
def test_the_panda_from_its_urdf_runs_figure_5_and_adaptation_pays(cosim_run):
    # The first 5 s of studies/panda_joint_sine.toml (a 2 s sinusoid, ramped in over 1 s).
    result = cosim_run(
        STUDIES / "panda_joint_sine.toml", settings=["study.duration=5.0", "metrics.rms_error_last_2s_deg.start=3.0"]
    )
    result.assert_ok()
    assert all(all(v.passed for v in audits.values()) for audits in result.audits.values())
    improvement = np.array(result.comparisons["improvement_last_2s"])
    # t = 3-5 s: 3 (joint 5) to 47; the 10 s study's last 2 s: 15 to 155
    assert improvement.shape == (7,) and np.all(improvement > 2.5) and np.median(improvement) > 7, improvement
    growth_pd = np.array(result.comparisons["payload_error_growth_pd"])
    growth_adaptive = np.array(result.comparisons["payload_error_growth_adaptive"])
    assert np.max(growth_pd) > 1.2 and np.max(growth_pd) > np.max(growth_adaptive)


def _rounded_urdf(path, rng, n):
    """A serial chain as URDF writers write one: revolute and prismatic joints along coordinate axes,
    rotations of 0, +-pi/2 or pi about coordinate axes (or arbitrary) and offsets with zeros, all
    written to 4 decimals (pi/2 as 1.5708); a fixed link and a side body lumped in; and one pair of
    consecutive axes that nearly intersect (1e-7 m apart) or are nearly parallel (1e-7 rad)."""
    quarter = [0.0, np.pi / 2, -np.pi / 2, np.pi]

    def number(x):
        return f"{x:.4f}"

    def origin(near=""):
        rpy = [rng.choice(quarter) if rng.random() < 0.8 else rng.uniform(-np.pi, np.pi) for _ in range(3)]
        xyz = [0.0 if rng.random() < 0.5 else rng.uniform(-0.3, 0.3) for _ in range(3)]
        text = [number(x) for x in xyz]
        if near == "intersecting":  # the next axis 1e-7 m off this one's line
            rpy, text = [rng.choice(quarter), 0.0, 0.0], ["1e-7", "0", number(rng.uniform(0.1, 0.3))]
        elif near == "parallel":  # the next axis turned 1e-7 rad
            rpy, text = [1e-7, 0.0, 0.0], [number(rng.uniform(0.1, 0.3)), "0", "0"]
        return f'<origin xyz="{" ".join(text)}" rpy="{" ".join(str(x) if abs(x) < 1e-3 else number(x) for x in rpy)}"/>'

    def inertial():
        return _inertial(rng, origin(), 4)

    near_at, near = int(rng.integers(1, n)), rng.choice(["intersecting", "parallel"])
    parts = ['<robot name="rounded">', '<link name="base"/>']
    parent = "base"
    for k in range(n):
        axis = ["1 0 0", "0 1 0", "0 0 1", "0 0 -1"][int(rng.integers(4))]
        kind = "prismatic" if rng.random() < 0.3 else "revolute"
        if k == n // 2:  # a fixed link in the chain
            parts += [
                f'<link name="spacer">{inertial()}</link>',
                f'<joint name="fix" type="fixed"><parent link="{parent}"/><child link="spacer"/>{origin()}</joint>',
            ]
            parent = "spacer"
        if k == near_at and parent != "spacer":
            axis = "0 0 1"  # along the previous axis' z, so the origin's offsets set the near miss
        lower, upper = (-0.2, 0.2) if kind == "prismatic" else (-2.0, 2.0)
        parts += [
            f'<link name="l{k}">{inertial()}</link>',
            f'<joint name="j{k}" type="{kind}"><parent link="{parent}"/><child link="l{k}"/>'
            f'{origin(near if k == near_at else "")}<axis xyz="{axis}"/>'
            f'<limit lower="{lower}" upper="{upper}" effort="50" velocity="2"/></joint>',
        ]
        parent = f"l{k}"
    path.write_text("\n".join(parts + _side_body_and_tip(parent, inertial, origin)))


ROUNDED_SEEDS = range(12)


@pytest.mark.parametrize("seed", ROUNDED_SEEDS)
def test_rounded_urdfs_agree_with_pinocchio_and_their_base_sets_hold(seed, tmp_path):
    """Dynamics, tool position and orientation against Pinocchio to 1e-12; the rules' base set
    has the numerical rank's count, independent columns and the full parameters' torques."""
    from controllers.dynamics.parameters import checked_base, cross_check, rule_base

    rng = np.random.default_rng(700 + seed)
    urdf = tmp_path / "rounded.urdf"
    _rounded_urdf(urdf, rng, n=int(rng.integers(3, 8)))
    tables = robot_tables(urdf, "tip", "rounded", rotor_inertia=0.0)
    robot = _agrees_with_pinocchio(urdf, "tip", tables, tmp_path, seed)
    tree = from_robot(robot)
    rules = rule_base(tree)
    check = cross_check(tree, rules)
    assert rules.count == check["numerical_rank"] == check["base_rank"]
    assert check["torque_mismatch"] < 1e-9
    base, used = checked_base(tree)
    assert used["source"] == "rules" and base.count == rules.count


ROUNDED_ARM_STUDY = """
[study]
name = "rounded_joint_sine"
description = "the Panda from a URDF with its twists rounded to 4 decimals: adaptive control, base parameters"
duration = {duration}
step = 1e-3

[plant]
fmu = "{folder}"
fmi_version = 3
parameters = {{ rigid = 1.0, q0 = {home} }}

[blocks.trajectory]
type = "JointSine"
parameters = {{ robot = "{robot}", centre = {home}, amplitude = 0.3, cycle = 2.0, ramp = 1.0 }}

[blocks.sensing]
type = "JointSensing"
parameters = {{ robot = "{robot}", bandwidth = 1000.0, mode = "error" }}

[blocks.reference]
type = "JointReference"
parameters = {{ n = 7, lambda_ = [12.0, 12.0, 12.0, 12.0, 8.333, 6.0, 3.333] }}

[blocks.adaptive]
type = "AdaptiveFeedforward"
[blocks.adaptive.parameters]
robot = "{robot}"
adapt = true
gamma = 100.0
base_gains = "projected"
gain_trajectory = {{ centre = {home}, amplitude = 0.3, cycle = 2.0 }}

[blocks.pd]
type = "SlidingPD"
[blocks.pd.parameters]
kd = [50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0]
torque_limit = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]

[blocks.motors]
type = "JointToMotor"
parameters = {{ robot = "{robot}" }}

[wires]
"sensing.theta_m" = "plant.theta_m_meas"
"sensing.q_d" = "trajectory.q_d"
"sensing.qd_d" = "trajectory.qd_d"
"reference.q" = "sensing.q"
"reference.qd" = "sensing.qd"
"reference.q_d" = "trajectory.q_d"
"reference.qd_d" = "trajectory.qd_d"
"reference.qdd_d" = "trajectory.qdd_d"
"adaptive.q" = "sensing.q"
"adaptive.qd" = "sensing.qd"
"adaptive.qd_r" = "reference.qd_r"
"adaptive.qdd_r" = "reference.qdd_r"
"adaptive.s" = "reference.s"
"pd.s" = "reference.s"
"pd.tau_ff" = "adaptive.tau_ff"
"motors.tau" = "pd.tau"
"plant.tau_cmd" = "motors.tau_m"

[record]
signals = ["reference.e", "adaptive.a_hat"]

[metrics.rms_error_last_1s_deg]
kind = "rms"
signal = "reference.e"
start = {last}
scale = 57.29577951308232

[metrics.largest_estimate]
kind = "max_abs"
signal = "adaptive.a_hat"

[cases.pd]
[cases.pd.blocks.adaptive.parameters]
adapt = false

[cases.base]
[cases.base.blocks.adaptive.parameters]
parametrization = "base"

[cases.full]
[cases.full.blocks.adaptive.parameters]
parametrization = "full"
"""


def _rounded_panda(path) -> None:
    """The Panda's URDF as a writer rounding to 4 decimals would give it (pi/2 as 1.5708, pi as 3.1416)."""
    import re

    text = example_robot_urdf("panda")[0].read_text()

    def rounded(match):
        return 'rpy="' + " ".join(f"{float(x):.4f}" for x in match.group(1).split()) + '"'

    path.write_text(re.sub(r'rpy="([^"]*)"', rounded, text))


@pytest.mark.slow
def test_adaptive_control_with_base_parameters_on_a_rounded_urdf_arm(tmp_path, cosim_run, _private_fmu_cache):
    """The Panda with its twists rounded to 4 decimals, converted to a plant folder outside fmus/ (one
    rotor per joint as fmus/panda, for franka_ros's gains): the base set is the rules' again, and the
    base-parameter adaptive controller (the default) tracks as the full one does, its estimates
    bounded, both far below the P.D. (the first version's base set had coefficients of 1e20 here)."""
    from controllers.dynamics.parameters import checked_base, rule_base

    urdf = tmp_path / "panda_rounded.urdf"
    _rounded_panda(urdf)
    tables = robot_tables(urdf, "panda_hand_tcp", "panda_rounded", rotor_inertia=1e-5)
    folder = write_plant(tables, tmp_path / "panda_rounded", "panda_rounded", urdf.name)
    tree = from_robot(load_robot(folder / "robot.toml"))
    base, check = checked_base(tree)
    assert check["source"] == "rules" and base.count == rule_base(tree).count == check["numerical_rank"]
    home = [0.0, 0.0, 0.0, -1.5708, 0.0, 1.8675, 0.0]
    duration = 6.0
    study = tmp_path / "panda_rounded_joint_sine.toml"
    study.write_text(
        ROUNDED_ARM_STUDY.format(
            folder=folder, robot=folder / "robot.toml", home=home, duration=duration, last=duration - 1
        )
    )
    result = cosim_run(study)
    result.assert_ok()
    error = {case: np.array(result.cases[case].metrics["rms_error_last_1s_deg"]) for case in ("pd", "base", "full")}
    largest = {case: float(np.max(result.cases[case].metrics["largest_estimate"])) for case in ("base", "full")}
    assert np.all(np.isfinite(error["base"])) and largest["base"] < 2.0 * largest["full"], (error, largest)
    assert np.max(error["base"]) < 2.0 * np.max(error["full"]), error
    assert np.all(error["pd"] > 2.0 * error["base"]), error

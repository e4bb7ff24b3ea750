"""URDF arms as robot files and plant FMUs: the Panda, the UR5 and seeded random chains against Pinocchio."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from controllers.dynamics.closed_forms import gravity_vector, mass_matrix, rnea
from controllers.dynamics.robot import load_robot
from controllers.dynamics.tree import from_robot
from controllers.dynamics.urdf import example_robot_urdf, robot_tables, write_robot_file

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
        tip_pin = data.oMf[model.getFrameId(tip)].translation
        assert np.max(np.abs(R0 @ robot.tip_position(q) + o0 - tip_pin)) < 1e-12  # DH frames fit the URDF's
    return robot


@pytest.mark.parametrize("arm", ARMS)
def test_example_arm_robot_file_has_pinocchios_dynamics_and_kinematics(arm, tmp_path):
    urdf, tip = example_robot_urdf(arm)
    _agrees_with_pinocchio(urdf, tip, robot_tables(urdf, tip, arm, rotor_inertia=0.0), tmp_path, seed=1)


@pytest.mark.parametrize("arm", ARMS)
def test_the_committed_plant_folder_is_what_the_converter_writes(arm, tmp_path):
    urdf, tip = example_robot_urdf(arm)
    write_robot_file(robot_tables(urdf, tip, arm), tmp_path / "robot.toml")
    fresh = tomllib.loads((tmp_path / "robot.toml").read_text())
    committed = tomllib.loads((ROOT / "fmus" / arm / "robot.toml").read_text())
    assert fresh == committed, "regenerate with: python -m controllers.tools.urdf " + arm + " --out fmus/" + arm


def _random_urdf(path, rng, n):
    """A serial chain with random joint origins, axes and inertias, a fixed link in the middle and a side body."""

    def origin():
        return (
            f'<origin xyz="{" ".join(f"{x:.6f}" for x in rng.normal(0, 0.3, 3))}" '
            f'rpy="{" ".join(f"{x:.6f}" for x in rng.uniform(-np.pi, np.pi, 3))}"/>'
        )

    def inertial():
        A = rng.normal(size=(3, 3))
        I_ = 0.05 * (A @ A.T + 0.5 * np.eye(3))
        return (
            f'<inertial>{origin()}<mass value="{rng.uniform(0.5, 3):.6f}"/><inertia ixx="{I_[0, 0]:.8f}" '
            f'iyy="{I_[1, 1]:.8f}" izz="{I_[2, 2]:.8f}" ixy="{I_[0, 1]:.8f}" ixz="{I_[0, 2]:.8f}" '
            f'iyz="{I_[1, 2]:.8f}"/></inertial>'
        )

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
    parts += [
        f'<link name="side">{inertial()}</link>',  # a body off the chain, on a joint held at zero
        f'<joint name="side_joint" type="revolute"><parent link="l1"/><child link="side"/>{origin()}'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>',
        f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="tip"/>{origin()}</joint>',
        "</robot>",
    ]
    path.write_text("\n".join(parts))


@pytest.mark.parametrize("seed", range(6))
def test_random_urdf_chains_agree_with_pinocchio(seed, tmp_path):
    rng = np.random.default_rng(100 + seed)
    urdf = tmp_path / "random.urdf"
    _random_urdf(urdf, rng, n=int(rng.integers(3, 8)))
    _agrees_with_pinocchio(urdf, "tip", robot_tables(urdf, "tip", "random", rotor_inertia=0.0), tmp_path, seed)


@pytest.mark.parametrize("arm", ARMS)
def test_the_urdf_plant_fmu_accelerates_as_pinocchio_says(arm, _private_fmu_cache):
    """The arm built from the WAM's C sources with the URDF's numbers: rigid, lossless, against aba + armature."""
    from cosim.fmubuild import build_fmu

    fmu = build_fmu(ROOT / "fmus" / arm, 3)
    robot = load_robot(ROOT / "fmus" / arm / "robot.toml")
    urdf, _ = example_robot_urdf(arm)
    model, data = _pinocchio(urdf, [link.name for link in robot.links])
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


def test_unsupported_chains_and_unknown_links_are_named(tmp_path):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(
        '<robot name="s"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="slide" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>'
        '<limit lower="0" upper="1" effort="1" velocity="1"/></joint>'
        '<joint name="turn" type="revolute"><parent link="b"/><child link="c"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="joint 'slide' on the chain is prismatic"):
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

"""Base parameters (section 2.3, appendix B): the rules against the numerical rank, on the WAM, a
Panda-like arm and hundreds of seeded random chains and trees."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from controllers.dynamics.parameters import (
    checked_base,
    cross_check,
    numerical_base,
    reachable_sets,
    rule_base,
    stacked_regressor,
    transfer_matrix,
    unobservable_conditions,
)
from controllers.dynamics.robot import dh_transform
from controllers.dynamics.robot_files import find_robot
from controllers.dynamics.slotine_li import ParameterLayout
from controllers.dynamics.spatial import parameters_of
from controllers.dynamics.tree import PRISMATIC, TreeModel, from_robot, homogeneous_to_motion, random_chain, random_tree
from controllers.tools.parameters import main


def no_rotors(tree: TreeModel) -> TreeModel:
    return replace(tree, rotor_map=np.zeros((0, tree.n)), rotor_inertia=np.zeros(0))


def panda_like(rng: np.random.Generator) -> TreeModel:
    """7 revolute joints on the Panda's modified-DH geometry, random physical inertias."""
    alpha = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    before, params = [], []
    for i in range(7):
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        R = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        before.append(homogeneous_to_motion(R, np.array([a[i], 0, 0]) + R @ np.array([0, 0, d[i]])))
        A = rng.normal(size=(3, 3))
        params.append(parameters_of(rng.uniform(0.5, 4), rng.normal(0, 0.1, 3), 0.02 * (A @ A.T + np.eye(3))))
    return TreeModel(
        parent=np.arange(-1, 6),
        joint_type=np.zeros(7, dtype=np.int64),
        X_before=np.array(before),
        X_after=np.repeat(np.eye(6)[None], 7, axis=0),
        parameters=np.array(params),
        gravity=np.array([0.0, 0.0, -9.81]),
        rotor_map=np.zeros((0, 7)),
        rotor_inertia=np.zeros(0),
    )


def assert_rules_match_the_rank(tree: TreeModel, seed: int) -> None:
    """Rule count == numerical rank, and base torques == full torques at states neither saw."""
    base = rule_base(tree)
    assert base.count == numerical_base(tree, seed=seed).count, f"{tree.name} seed {seed}"
    rng = np.random.default_rng(10_000 + seed)
    W = stacked_regressor(tree, max(4, int(np.ceil(60 / tree.n))), rng)
    a = rng.normal(size=W.shape[1])
    full, reduced = W @ a, W[:, base.independent] @ base.reduce(a)
    assert np.max(np.abs(full - reduced)) < 1e-9 * np.max(np.abs(full))


def test_wam_counts():
    wam = from_robot(find_robot("wam4"))
    friction = 3 * wam.n
    one_per_joint = replace(wam, rotor_map=np.diag(np.abs(np.diag(wam.rotor_map))))
    for tree, inertial in (
        (no_rotors(wam), 22),  # wam4.md
        (one_per_joint, 24),  # the paper's 24
        (wam, 25),
    ):  # the 2-3 differential: Jm2 and Jm3 each couple joints 2, 3
        assert rule_base(tree).count - friction == inertial
        assert numerical_base(tree).count - friction == inertial
        assert_rules_match_the_rank(tree, 0)


def test_wam_groupings_are_the_physical_ones():
    base = rule_base(from_robot(find_robot("wam4")))
    rows = dict(zip(base.base_names, base.mapping, strict=True))
    names = base.names
    # Joint 1 turns about a fixed vertical axis (y of frame 1): one inertia, with motor 1 reflected
    # through its 42:1 cable, and nothing else of link 1 (mass, first moments) enters.
    yy1 = rows["YY1R"]
    assert yy1[names.index("rotor1.J")] == pytest.approx(42.0**2)
    assert not any(f"{p}1" in base.base_names for p in ("M", "MX", "MY", "MZ", "XX", "ZZ"))
    # The shoulder-to-elbow offset d3 = 0.55 m: m3 and m4 are carried onto link 2's first moment.
    mz2 = rows["MZ2R"]
    assert mz2[names.index("link3.m")] == pytest.approx(0.55) and mz2[names.index("link4.m")] == pytest.approx(0.55)


def test_panda_like_arm_has_43_base_inertial_parameters():
    tree = panda_like(np.random.default_rng(1))
    assert rule_base(tree).count - 3 * tree.n == 43  # 7N - 4B - 2 (Mayeda et al.), first axis vertical
    assert_rules_match_the_rank(tree, 1)


@pytest.mark.slow
@pytest.mark.parametrize("block", range(5))
def test_random_chains_rules_equal_the_numerical_rank(block):
    """250 DH chains: revolute and prismatic, parallel, perpendicular and generic axes, offsets or
    not, gravity along the first axis or not, with and without coupled rotors."""
    for seed in range(50 * block, 50 * block + 50):
        rng = np.random.default_rng(seed)
        tree = random_chain(
            int(rng.integers(1, 8)),
            rng,
            prismatic=float(rng.choice([0.0, 0.3, 0.6])),
            gravity_along_first_axis=bool(seed % 2),
            rotors=int(rng.integers(0, 3)),
        )
        assert_rules_match_the_rank(tree, seed)


def _planar(n: int, rng: np.random.Generator) -> TreeModel:
    tree = random_chain(n, rng, prismatic=0.3)
    after = [
        homogeneous_to_motion(*dh_transform(0.0, rng.uniform(-0.5, 0.5), rng.choice([0.0, 0.3]), rng.uniform(-3, 3)))
        for _ in range(n)
    ]
    return replace(tree, X_after=np.array(after))


def _family(family: str, seed: int) -> TreeModel:
    rng = np.random.default_rng(5000 + seed)
    n = int(rng.integers(1, 8))
    if family == "tree":  # branching, random frames before each joint
        return random_tree(n, rng, prismatic=0.4, rotors=int(rng.integers(0, 3)))
    if family == "all_prismatic":
        return random_chain(n, rng, prismatic=1.0, gravity_along_first_axis=bool(seed % 2))
    if family == "planar":  # every axis parallel
        return _planar(n, rng)
    return replace(random_chain(n, rng, rotors=2), gravity=np.zeros(3))


@pytest.mark.parametrize("family", ["tree", "all_prismatic", "planar", "no_gravity"])
def test_special_families_rules_equal_the_numerical_rank(family):
    for seed in range(30):
        assert_rules_match_the_rank(_family(family, seed), seed)


def test_appendix_b_rotational_transfer():
    """The variation Jxx = Jyy = J, pz, m about joint k's axis, in frame k-1, seen in frame k."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        alpha, a, d = rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1), rng.uniform(-1, 1)
        J, pz, m = rng.normal(size=3)
        X = homogeneous_to_motion(*dh_transform(alpha, a, d, 0.0))  # frame k-1 (at q = 0) to frame k
        got = transfer_matrix(np.linalg.inv(X)) @ np.array([J, J, 0, 0, 0, 0, 0, 0, pz, m])
        c, s, K = np.cos(alpha), np.sin(alpha), J + m * d**2 - 2 * d * pz
        expected = [
            K,
            K * c**2 + m * a**2,
            K * s**2 + m * a**2,
            (a * pz - m * a * d) * s,
            (a * pz - m * a * d) * c,
            -K * s * c,
            -m * a,
            (pz - m * d) * s,
            (pz - m * d) * c,
            m,
        ]
        assert np.allclose(got, expected, atol=1e-12)


@pytest.mark.parametrize("joint", ["revolute", "prismatic"])
def test_generic_joint_leaves_the_papers_combinations(joint):
    """Behind a freely moving parent the conditions leave exactly section 2.3's combinations:
    Jxx - Jyy, pz, m across a rotational joint, the six inertias across a translational one."""
    rng = np.random.default_rng(11)
    tree = random_chain(5, rng, prismatic=0.0)
    tree = replace(tree, joint_type=np.array([0, 0, 0, 0, int(joint == "prismatic")]))
    rows, _ = unobservable_conditions(tree, 4, reachable_sets(tree))
    _, sv, Vt = np.linalg.svd(rows)
    free = Vt[np.sum(sv > 1e-9 * sv[0]) :]  # body 5's unobservable variations
    to_joint_frame = transfer_matrix(tree.X_after[4])  # frame 5 -> the joint's frame
    in_joint_frame = free @ to_joint_frame.T
    if joint == "revolute":
        expected = np.array([[1, 1, 0, 0, 0, 0, 0, 0, 0, 0], np.eye(10)[8], np.eye(10)[9]])
    else:
        expected = np.eye(10)[:6]
    assert tree.joint_type[4] == (PRISMATIC if joint == "prismatic" else 0)
    assert len(free) == len(expected)
    # same span: each expected combination lies in the span found, and the dimensions agree
    Q, _ = np.linalg.qr(in_joint_frame.T)
    assert np.allclose(Q @ (Q.T @ expected.T), expected.T, atol=1e-9)


WAM_FILE = str(Path(__file__).parents[1] / "fmus" / "wam4" / "robot.toml")


def test_cli_json_has_the_counts(capsys):
    result = main([WAM_FILE, "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(json.dumps(result))
    assert printed["count"] == printed["numerical_rank"] == 37
    assert printed["inertial"] == 25 and printed["friction"] == 12
    assert len(printed["parameters"]) == 37
    assert {"name": "MZ4", "expression": "pz4"} in printed["parameters"]
    assert main([WAM_FILE, "--no-rotors", "--json"])["inertial"] == 22


def _xarm7(tmp_path) -> TreeModel:
    from importlib.metadata import PackageNotFoundError, distribution

    from controllers.dynamics.urdf import robot_tables, write_robot_file

    try:
        robots = Path(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots"))
    except PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    tables = robot_tables(robots / "xarm_description" / "urdf" / "xarm7.urdf", "link7", "xarm")
    write_robot_file(tables, tmp_path / "robot.toml")
    return from_robot(find_robot(tmp_path / "robot.toml"))


def test_the_rules_are_right_on_rounded_twists(tmp_path):
    """The xArm 7 of example-robot-data writes pi/2 as 1.5708 (3.7e-6 off). The rules take the geometry
    as written: as many parameters as the numerical rank, independent columns, the full torques."""
    tree = _xarm7(tmp_path)
    rules = rule_base(tree)
    check = cross_check(tree, rules)
    assert rules.count == check["numerical_rank"] == check["base_rank"] == 70
    assert check["torque_mismatch"] < 1e-9
    assert np.max(np.abs(rules.mapping)) < 1e5  # bounded regrouping coefficients (1e22 before)
    base, used = checked_base(tree)
    assert used["source"] == "rules" and base.count == 70


def test_a_base_set_is_used_only_once_its_torques_are_verified(tmp_path, capsys, monkeypatch):
    """A rules' set that regroups by what the rounding alone reaches (REACH at round-off, as the
    first version chose) has the numerical rank's count, but columns of lower rank and torques off by
    orders of magnitude: the set used is the numerical one, verified, and the CLI says so."""
    from controllers.dynamics import parameters

    tree = _xarm7(tmp_path)
    monkeypatch.setattr(parameters, "REACH", 1e-6)
    rules = rule_base(tree)
    check = cross_check(tree, rules)
    assert rules.count == check["numerical_rank"] == 70  # the counts agree...
    assert check["base_rank"] < rules.count and check["torque_mismatch"] > 1e-3  # ...the sets do not
    base, used = checked_base(tree)
    assert used["source"] == "numerical" and used["torque_mismatch"] < 1e-12 and used["base_rank"] == base.count
    main([str(tmp_path / "robot.toml")])
    line = capsys.readouterr().out.splitlines()[0]
    assert "fails" in line and "using the numerical set (QR), verified" in line and "agrees" not in line
    monkeypatch.undo()
    wam, kept = checked_base(from_robot(find_robot("wam4")))
    assert kept["source"] == "rules" and wam.count == 37  # where the rules are right, they are used


def test_a_round_off_column_is_not_counted():
    """A parameter that never enters (link 1's mass on the WAM's vertical first axis) whose column holds
    round-off at 1.1e-12 of the largest: the rank stays 37. Scaled to unit norm, as the first version
    scaled every column, the same noise is independent of every other column and would count."""
    wam = from_robot(find_robot("wam4"))
    W = stacked_regressor(wam, 40, np.random.default_rng(4))
    dead = ParameterLayout(wam.n, len(wam.rotor_inertia)).names().index("link1.m")
    assert np.max(np.abs(W[:, dead])) == 0.0
    noise = np.random.default_rng(5).normal(size=W.shape[0])
    W[:, dead] = 1.1e-12 * np.linalg.norm(W, axis=0).max() * noise / np.linalg.norm(noise)
    assert numerical_base(wam, stacked=W).count == 37
    norms = np.linalg.norm(W, axis=0)
    live = norms > 1e-12 * norms.max()  # the first version's rule: live columns scaled to unit norm,
    pivots = np.abs(np.diag(scipy.linalg.qr(W[:, live] / norms[live], mode="r", pivoting=True)[0]))
    assert np.sum(pivots > 1e-8 * pivots[0]) == 38  # rank at 1e-8 of the largest pivot


@pytest.mark.parametrize("rounding", [3.7e-6, 1e-3, 1e-2])
def test_rules_on_nearly_perpendicular_twists(rounding):
    """DH chains whose twists are 0 or +-pi/2 off by ``rounding`` (pi/2 written 1.5708, or a 0.06 deg
    machining error): rule count = numerical rank, independent columns, torques to 1e-9."""
    for seed in range(40):
        tree = _perturbed_chain(seed, rounding)
        rules = rule_base(tree)
        check = cross_check(tree, rules)
        assert rules.count == check["numerical_rank"] == check["base_rank"], f"seed {seed}"
        assert check["torque_mismatch"] < 1e-9, f"seed {seed}"


def _perturbed_chain(seed: int, rounding: float) -> TreeModel:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    tree = random_chain(n, rng, prismatic=float(rng.choice([0.0, 0.3])), rotors=int(rng.integers(0, 3)))
    after = []
    for _ in range(n):
        alpha = rng.choice([0.0, np.pi / 2, -np.pi / 2]) + rounding * rng.choice([-1, 1])
        a, d = (rng.choice([0.0, rng.uniform(-0.5, 0.5)]) for _ in range(2))
        after.append(homogeneous_to_motion(*dh_transform(alpha, a, d, rng.choice([0.0, np.pi / 2]))))
    return replace(tree, X_after=np.array(after))

"""Base parameters found numerically (the cross-check half of issue 6)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from controllers.model import TreeModel, from_robot, homogeneous_to_motion, random_tree
from controllers.parameters import numerical_base, stacked_regressor
from controllers.robot_files import robot
from controllers.spatial import parameters_of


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
    return TreeModel(parent=np.arange(-1, 6), joint_type=np.zeros(7, dtype=np.int64), X_before=np.array(before),
                     X_after=np.repeat(np.eye(6)[None], 7, axis=0), parameters=np.array(params),
                     gravity=np.array([0.0, 0.0, -9.81]), rotor_map=np.zeros((0, 7)), rotor_inertia=np.zeros(0))


def test_wam_counts():
    wam = from_robot(robot("wam4"))
    friction = 3 * wam.n
    assert numerical_base(no_rotors(wam)).count - friction == 22                  # wam4.md
    one_per_joint = replace(wam, rotor_map=np.diag(np.abs(np.diag(wam.rotor_map))))
    assert numerical_base(one_per_joint).count - friction == 24                   # the paper's 24
    assert numerical_base(wam).count - friction == 25  # the 2-3 differential: Jm2 - Jm3 couples joints 2, 3


def test_panda_like_arm_has_43_base_inertial_parameters():
    tree = panda_like(np.random.default_rng(1))
    assert numerical_base(tree).count - 3 * tree.n == 43


@pytest.mark.parametrize("seed", range(6))
def test_base_parameters_give_the_same_torques_as_the_full_set(seed):
    rng = np.random.default_rng(seed)
    tree = random_tree(int(rng.integers(2, 7)), rng, branching=False, rotors=int(rng.integers(0, 3)))
    base = numerical_base(tree, seed=seed)
    a = rng.normal(size=base.mapping.shape[1])
    beta = base.mapping @ a
    samples = int(np.ceil(3 * a.size / tree.n))
    W = stacked_regressor(tree, samples, np.random.default_rng(100 + seed))  # states the QR never saw
    full, reduced = W @ a, W[:, base.independent] @ beta
    assert np.max(np.abs(full - reduced)) < 1e-9 * np.max(np.abs(full))
    assert np.linalg.matrix_rank(W[:, base.independent]) == base.count

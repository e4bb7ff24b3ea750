"""Kinematic trees for the controllers: parent array, joint types, frames, parameters.

Each body k has a joint of type revolute (about z) or prismatic (along z)
between two fixed transforms: ``X_up[k] = X_after[k] @ X_J(q_k) @ X_before[k]``
maps motion vectors from the parent's frame to body k's frame. Standard DH
(joint motion about z of frame k-1, then ``Tz(d) Tx(a) Rx(alpha)``) has
``X_before = 1``; a Featherstone-style tree (joint then body) has
``X_after = 1``. The joint axis in the body's own frame, the paper's ``d_k``,
is then the constant ``X_after[k] @ S_J``.

The true inertial parameters travel with the model for tests and audits
only; a controller starts from its own estimates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import RobotModel
from .spatial import parameters_of, transform

REVOLUTE, PRISMATIC = 0, 1
JOINT_AXES = np.array([[0.0, 0, 1, 0, 0, 0], [0.0, 0, 0, 0, 0, 1]])  # S_J by joint type


@dataclass(frozen=True)
class TreeModel:
    """A kinematic tree with its rotors.

    Attributes
    ----------
    parent
        ``parent[k] < k`` is body k's parent, -1 for the base.
    joint_type
        REVOLUTE or PRISMATIC per joint.
    X_before, X_after
        (n, 6, 6) fixed motion transforms around each joint's motion.
    parameters
        (n, 10) true inertial parameters, each in its body's frame.
    gravity
        (3,) gravity in the base frame (m/s^2).
    rotor_map, rotor_inertia
        Rotor velocities are ``rotor_map @ qd``; their inertias (m,).
    """

    parent: np.ndarray
    joint_type: np.ndarray
    X_before: np.ndarray
    X_after: np.ndarray
    parameters: np.ndarray
    gravity: np.ndarray
    rotor_map: np.ndarray
    rotor_inertia: np.ndarray
    name: str = "tree"

    def __post_init__(self) -> None:
        n = len(self.parent)
        if any(p >= k or p < -1 for k, p in enumerate(self.parent)):
            raise ValueError("parent[k] must be -1 or an earlier body")
        shapes = {"joint_type": (n,), "X_before": (n, 6, 6), "X_after": (n, 6, 6), "parameters": (n, 10)}
        for attr, shape in shapes.items():
            if np.shape(getattr(self, attr)) != shape:
                raise ValueError(f"{attr} must have shape {shape}")
        if self.rotor_map.shape != (len(self.rotor_inertia), n):
            raise ValueError("rotor_map must be (rotors, joints)")

    @property
    def n(self) -> int:
        """Number of joints (bodies)."""
        return len(self.parent)

    @property
    def axes(self) -> np.ndarray:
        """(n, 6) joint axes d_k in their own body frames."""
        return np.einsum("kij,kj->ki", self.X_after, JOINT_AXES[self.joint_type])

    @property
    def base_acceleration(self) -> np.ndarray:
        """The spatial acceleration that stands in for gravity (Table 1: ``wd_0 = -g_0``)."""
        return np.concatenate([np.zeros(3), -self.gravity])

    def ancestors(self, k: int) -> list[int]:
        """Body k and its ancestors, from k down to the root."""
        out = []
        while k >= 0:
            out.append(k)
            k = int(self.parent[k])
        return out


def joint_transform(joint_type: int, q: float) -> np.ndarray:
    """``X_J(q)``: the joint's own motion transform."""
    if joint_type == REVOLUTE:
        c, s = np.cos(q), np.sin(q)
        return transform(np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))
    return transform(np.eye(3), np.array([0.0, 0.0, q]))


def homogeneous_to_motion(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Motion transform into a frame at rotation R, origin p (child in parent coordinates)."""
    return transform(R.T, p)


def from_robot(robot: RobotModel) -> TreeModel:
    """The tree (a chain) of a DH robot model, rotors included."""
    from .robot import dh_transform

    n = robot.dof
    after = []
    for link in robot.links:  # the joint's motion (about or along z) comes first, then the fixed part
        R, p = dh_transform(link.alpha, link.a, link.d, link.theta_offset, link.beta)
        after.append(homogeneous_to_motion(R, p))
    params = np.array([parameters_of(link.mass, link.com, link.inertia) for link in robot.links])
    return TreeModel(
        parent=np.arange(-1, n - 1),
        joint_type=np.where(robot.prismatic, PRISMATIC, REVOLUTE).astype(np.int64),
        X_before=np.repeat(np.eye(6)[None], n, axis=0),
        X_after=np.array(after),
        parameters=params,
        gravity=robot.gravity.copy(),
        rotor_map=robot.j2mp.copy(),
        rotor_inertia=robot.rotor_inertia.copy(),
        name=robot.name,
    )


def random_tree(
    n: int, rng: np.random.Generator, prismatic: float = 0.3, branching: bool = True, rotors: int = 0
) -> TreeModel:
    """A seeded random tree for tests: random joint types, frames and (physical) inertias."""
    from scipy.spatial.transform import Rotation

    # Preorder (depth-first) numbering, as Pinocchio's CRBA requires: a new
    # body hangs from a body on the path to the last one added.
    parent, path = [-1], [0]
    for k in range(1, n):
        j = int(rng.integers(0, len(path))) if branching else len(path) - 1
        parent.append(path[j])
        path = path[: j + 1] + [k]
    parent = np.array(parent)
    jtype = (rng.random(n) < prismatic).astype(np.int64)
    before, params = [], []
    for _ in range(n):
        R = Rotation.random(random_state=rng).as_matrix()
        before.append(homogeneous_to_motion(R, rng.normal(0.0, 0.3, 3)))
        mass = rng.uniform(0.5, 3.0)
        A = rng.normal(size=(3, 3))
        inertia = 0.05 * (A @ A.T + 0.5 * np.eye(3))  # positive definite
        params.append(parameters_of(mass, rng.normal(0.0, 0.2, 3), inertia))
    rotor_map = rng.normal(0.0, 10.0, (rotors, n))
    return TreeModel(
        parent=parent,
        joint_type=jtype,
        X_before=np.array(before),
        X_after=np.repeat(np.eye(6)[None], n, axis=0),
        parameters=np.array(params),
        gravity=np.array([0.0, 0.0, -9.81]),
        rotor_map=rotor_map,
        rotor_inertia=rng.uniform(1e-5, 1e-4, rotors),
        name=f"random{n}",
    )


def random_chain(
    n: int, rng: np.random.Generator, prismatic: float = 0.3, gravity_along_first_axis: bool = True, rotors: int = 0
) -> TreeModel:
    """A seeded random serial chain in standard DH form, for the base-parameter tests.

    Each joint is prismatic with probability ``prismatic``; each twist is 0,
    +-pi/2 (parallel and perpendicular axes) or arbitrary, each length and
    offset zero or arbitrary, so that intersecting, parallel, perpendicular
    and generic consecutive axes all occur. Gravity is along the first axis or
    in a random direction. ``rotors`` rotors with random maps (a coupled
    transmission) are added.
    """
    from .robot import dh_transform

    jtype = (rng.random(n) < prismatic).astype(np.int64)
    after, params = [], []
    for _ in range(n):
        alpha = rng.choice([0.0, np.pi / 2, -np.pi / 2, rng.uniform(-np.pi, np.pi)])
        a, d = (rng.choice([0.0, rng.uniform(-0.5, 0.5)]) for _ in range(2))
        theta = rng.choice([0.0, rng.uniform(-np.pi, np.pi)])
        R, p = dh_transform(alpha, a, d, theta)
        after.append(homogeneous_to_motion(R, p))
        A = rng.normal(size=(3, 3))
        params.append(parameters_of(rng.uniform(0.5, 3.0), rng.normal(0.0, 0.2, 3), 0.05 * (A @ A.T + 0.5 * np.eye(3))))
    gravity = np.array([0.0, 0.0, -9.81])
    if not gravity_along_first_axis:
        direction = rng.normal(size=3)
        gravity = -9.81 * direction / np.linalg.norm(direction)
    return TreeModel(
        parent=np.arange(-1, n - 1),
        joint_type=jtype,
        X_before=np.repeat(np.eye(6)[None], n, axis=0),
        X_after=np.array(after),
        parameters=np.array(params),
        gravity=gravity,
        rotor_map=rng.normal(0.0, 10.0, (rotors, n)) * (rng.random((rotors, n)) < 0.5),
        rotor_inertia=rng.uniform(1e-5, 1e-4, rotors),
        name=f"chain{n}",
    )

"""Tip kinematics of a chain: pose, Jacobian and its time derivative, computed recursively in spatial form.

One upward pass over the bodies from the base to the tool's body gives each
body's pose and spatial velocity in base coordinates. The spatial Jacobian's
column of joint j is its axis ``S_j = X_0j d_j`` (a motion vector about the
base origin, fixed in body j and its parent), and its time derivative is
``v_j x S_j`` with ``v_j`` body j's spatial velocity (the cross product of
eq. 43). The tool point's classical Jacobian follows by moving the reference
point from the base origin to the tip ``p``: ``J_v = S_v - p x S_w``,
``Jdot_v = Sdot_v - pdot x S_w - p x Sdot_w``.

Rows are ``[linear; angular]`` (the tool point's velocity, then the angular
velocity, both in base coordinates), Pinocchio's ``LOCAL_WORLD_ALIGNED``
order; a 3-D position task uses the first three rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .robot import RobotModel
from .spatial import cross_motion, skew
from .tree import TreeModel, from_robot, joint_transform


@dataclass(frozen=True)
class Chain:
    """The bodies from the base to a tool, and the tool frame on the last of them.

    Attributes
    ----------
    tree
        The kinematic tree.
    body
        The body carrying the tool (default: the last).
    tool_rotation, tool_origin
        The tool frame in that body's frame.
    """

    tree: TreeModel
    body: int
    tool_rotation: np.ndarray
    tool_origin: np.ndarray

    @property
    def joints(self) -> list[int]:
        """The joints that move the tool, from the base up."""
        return self.tree.ancestors(self.body)[::-1]


def chain_of(robot: RobotModel) -> Chain:
    """The chain of a robot file's arm with its tool frame (the toolplate, or a URDF arm's tip link)."""
    R, p = robot.tool_frame()
    tree = from_robot(robot)
    return Chain(tree, tree.n - 1, R, p)


@dataclass(frozen=True)
class TipState:
    """The tool frame at one state.

    Attributes
    ----------
    position, rotation
        Tool origin (m) and orientation (columns n, o, a) in the base frame.
    jacobian
        (6, n): ``[tool point velocity; angular velocity] = J qd``.
    jacobian_rate
        (6, n): dJ/dt at the state's qd (zero if no qd was given).
    velocity
        ``J qd``.
    """

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray
    jacobian_rate: np.ndarray
    velocity: np.ndarray


def _pose_of(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of a child frame in its parent from their motion transform."""
    E = X[:3, :3]
    r_cross = -E.T @ X[3:, :3]
    return E.T, np.array([r_cross[2, 1], r_cross[0, 2], r_cross[1, 0]])


def tip_pose(chain: Chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool position and rotation only (forward kinematics)."""
    tree = chain.tree
    R, o = np.eye(3), np.zeros(3)
    for k in chain.joints:
        R_rel, o_rel = _pose_of(tree.X_after[k] @ joint_transform(int(tree.joint_type[k]), q[k]) @ tree.X_before[k])
        R, o = R @ R_rel, o + R @ o_rel
    return o + R @ chain.tool_origin, R @ chain.tool_rotation


def tip_state(chain: Chain, q: np.ndarray, qd: np.ndarray | None = None) -> TipState:
    """Pose, Jacobian and (with qd) its derivative of the chain's tool frame.

    Parameters
    ----------
    q, qd
        Joint positions and velocities of the whole tree (n,).
    """
    tree = chain.tree
    n = tree.n
    qd = np.zeros(n) if qd is None else np.asarray(qd, dtype=float)
    rotation, origin, twist = {}, {}, {}  # per body: base-frame pose and spatial velocity
    S, Sdot = np.zeros((6, n)), np.zeros((6, n))  # spatial Jacobian [angular; linear] about the base origin
    axes = tree.axes
    for k in chain.joints:  # upward pass
        p = int(tree.parent[k])
        R_p, o_p = (rotation[p], origin[p]) if p >= 0 else (np.eye(3), np.zeros(3))
        R_rel, o_rel = _pose_of(tree.X_after[k] @ joint_transform(int(tree.joint_type[k]), q[k]) @ tree.X_before[k])
        R, o = R_p @ R_rel, o_p + R_p @ o_rel
        rotation[k], origin[k] = R, o
        d = axes[k]  # body frame -> base coordinates: [R 0; o x R, R]
        axis = np.concatenate([R @ d[:3], R @ d[3:] + np.cross(o, R @ d[:3])])
        S[:, k] = axis
        twist[k] = (twist[p] if p >= 0 else np.zeros(6)) + axis * qd[k]
        Sdot[:, k] = cross_motion(twist[k], axis)  # d/dt S_j = v_j x S_j
    R_b, o_b = rotation[chain.body], origin[chain.body]
    position, tool = o_b + R_b @ chain.tool_origin, R_b @ chain.tool_rotation
    S_w, S_v, Sd_w, Sd_v = S[:3], S[3:], Sdot[:3], Sdot[3:]
    J_v = S_v - skew(position) @ S_w
    tip_velocity = J_v @ qd
    Jd_v = Sd_v - skew(tip_velocity) @ S_w - skew(position) @ Sd_w
    jacobian = np.vstack([J_v, S_w])
    return TipState(position, tool, jacobian, np.vstack([Jd_v, Sd_w]), jacobian @ qd)

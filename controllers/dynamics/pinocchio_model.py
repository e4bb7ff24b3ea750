"""A Pinocchio model of a RobotModel, the tests' independent oracle.

Pinocchio is a test dependency only. Standard DH puts joint i's rotation
(or, prismatic, its translation along z) before the fixed part ``S_i = Tz(d) Tx(a) Rx(alpha)`` of its transform, so
joint i sits at placement ``S_{i-1}`` in joint i-1's frame, and link i's
inertia (given in DH frame i) hangs at ``S_i`` from joint i.
"""

from __future__ import annotations

import numpy as np

from .robot import RobotModel


def _fixed_part(alpha: float, a: float, d: float, theta_offset: float, beta: float = 0.0):
    import pinocchio as pin

    def rot(axis, angle):
        return pin.SE3(pin.utils.rotate(axis, angle), np.zeros(3))

    return (
        rot("z", theta_offset)
        * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
        * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0]))
        * rot("x", alpha)
        * rot("y", beta)
    )


def to_pinocchio(model: RobotModel):
    """Build ``(pin.Model, pin.Data)`` of the arm (rotors are not included)."""
    import pinocchio as pin

    pm = pin.Model()
    pm.gravity = pin.Motion(np.array(model.gravity), np.zeros(3))
    parent, placement = 0, pin.SE3.Identity()
    for i, link in enumerate(model.links):
        kind = pin.JointModelPZ() if link.prismatic else pin.JointModelRZ()
        joint = pm.addJoint(parent, kind, placement, f"joint{i + 1}")
        fixed = _fixed_part(link.alpha, link.a, link.d, link.theta_offset, link.beta)
        inertia = pin.Inertia(link.mass, link.com, link.inertia)
        pm.appendBodyToJoint(joint, fixed.act(inertia), pin.SE3.Identity())
        parent, placement = joint, fixed
    tool = pin.SE3(*model.tool_frame())
    pm.addFrame(pin.Frame("tool", parent, placement * tool, pin.FrameType.OP_FRAME))
    return pm, pm.createData()


def _se3_of_motion_transform(X: np.ndarray):
    """The placement (child pose in parent) whose motion transform is X."""
    import pinocchio as pin

    E = X[:3, :3]
    r_cross = -E.T @ X[3:, :3]
    return pin.SE3(E.T, np.array([r_cross[2, 1], r_cross[0, 2], r_cross[1, 0]]))


def tree_to_pinocchio(tree):
    """Build ``(pin.Model, pin.Data)`` of a :class:`controllers.dynamics.tree.TreeModel` (no rotors)."""
    import pinocchio as pin

    from .tree import REVOLUTE

    pm = pin.Model()
    pm.gravity = pin.Motion(np.array(tree.gravity), np.zeros(3))
    joint_ids = []
    for k in range(tree.n):
        p = int(tree.parent[k])
        parent_id = joint_ids[p] if p >= 0 else 0
        placement = _se3_of_motion_transform(tree.X_before[k])
        if p >= 0:
            placement = _se3_of_motion_transform(tree.X_after[p]) * placement
        joint = pin.JointModelRZ() if tree.joint_type[k] == REVOLUTE else pin.JointModelPZ()
        jid = pm.addJoint(parent_id, joint, placement, f"joint{k + 1}")
        a = tree.parameters[k]
        m, c = a[9], a[6:9] / a[9]
        J = np.array([[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]])
        inertia = pin.Inertia(m, c, J - m * (c @ c * np.eye(3) - np.outer(c, c)))
        pm.appendBodyToJoint(jid, _se3_of_motion_transform(tree.X_after[k]).act(inertia), pin.SE3.Identity())
        joint_ids.append(jid)
    return pm, pm.createData()

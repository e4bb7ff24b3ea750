"""A Pinocchio model of a RobotModel, the tests' independent oracle.

Pinocchio is a test dependency only. Standard DH puts joint i's rotation
before the fixed part ``S_i = Tz(d) Tx(a) Rx(alpha)`` of its transform, so
joint i sits at placement ``S_{i-1}`` in joint i-1's frame, and link i's
inertia (given in DH frame i) hangs at ``S_i`` from joint i.
"""

from __future__ import annotations

import numpy as np

from .robot import RobotModel


def _fixed_part(alpha: float, a: float, d: float, theta_offset: float):
    import pinocchio as pin

    def rot(axis, angle):
        return pin.SE3(pin.utils.rotate(axis, angle), np.zeros(3))

    return (rot("z", theta_offset) * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
            * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0])) * rot("x", alpha))


def to_pinocchio(model: RobotModel):
    """Build ``(pin.Model, pin.Data)`` of the arm (rotors are not included)."""
    import pinocchio as pin

    pm = pin.Model()
    pm.gravity = pin.Motion(np.array(model.gravity), np.zeros(3))
    parent, placement = 0, pin.SE3.Identity()
    for i, link in enumerate(model.links):
        joint = pm.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        fixed = _fixed_part(link.alpha, link.a, link.d, link.theta_offset)
        inertia = pin.Inertia(link.mass, link.com, link.inertia)
        pm.appendBodyToJoint(joint, fixed.act(inertia), pin.SE3.Identity())
        parent, placement = joint, fixed
    pm.addFrame(pin.Frame("tool", parent, placement * _fixed_part(*model.tool), pin.FrameType.OP_FRAME))
    return pm, pm.createData()

"""Joint torques to motor torque commands through the transmission."""

from __future__ import annotations

import numpy as np

from cosim.block import Block, Port, Signals

from ..dynamics.robot_files import find_robot


class JointToMotor(Block):
    """``tau_m = inv(j2mp)^T tau`` (libbarrett's ``j2mt``), by power balance.

    Parameters
    ----------
    robot
        Plant name or robot-file path.
    """

    plant_data = ("robot",)  # see Block.plant_data

    def __init__(self, name: str, *, robot: str = "wam4", **kw):
        super().__init__(name, **kw)
        model = find_robot(robot)
        self.j2mt = model.j2mt
        n = model.dof
        self.inputs = (Port("tau", n, "N.m", role="effort"),)
        self.outputs = (Port("tau_m", n, "N.m", role="effort"),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        np.dot(self.j2mt, u.tau, out=y.tau_m)

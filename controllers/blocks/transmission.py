"""Joint torques to motor torque commands through the transmission."""

from __future__ import annotations

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.fused import Kernel, call_detached, kernel_ints, memory_of, offset_in_memory

from ..dynamics.robot_files import find_robot
from .kernels import NativeKernels, native


class JointToMotor(NativeKernels, Block):
    """``tau_m = inv(j2mp)^T tau`` (libbarrett's ``j2mt``), by power balance.

    Parameters
    ----------
    robot
        Plant name or robot-file path.
    """

    plant_data = ("robot",)  # see Block.plant_data
    output_cache = ("_memory",)  # the signal memory its outputs are written into, not state

    def __init__(self, name: str, *, robot: str = "wam4", **kw):
        super().__init__(name, **kw)
        model = find_robot(robot)
        self.j2mt = model.j2mt
        n = model.dof
        self.inputs = (Port("tau", n, "N.m", role="effort"),)
        self.outputs = (Port("tau_m", n, "N.m", role="effort"),)
        self._floats = np.ascontiguousarray(self.j2mt, dtype=float).ravel()  # the kernel's floats
        self._y = None

    def bind(self, u: Signals, y: Signals) -> None:
        self._memory, self._y = memory_of(y), y
        memory = self._memory
        ports = (offset_in_memory(u.tau, memory), offset_in_memory(y.tau_m, memory))
        self._ints = kernel_ints(memory, self._floats, self.j2mt.shape[0], *ports)

    def reset(self, ctx: RunContext) -> None:
        native()  # compiled before the first firing

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if y is not self._y:  # called outside its diagram
            return call_detached(self.output, self, t, u, y)
        native().joint_to_motor_output(t, self._memory, self._floats, self._ints)

    def kernel(self) -> Kernel:
        """The compiled output for the fused master (:mod:`cosim.fused`)."""
        return Kernel(output=native().joint_to_motor_output_c.address, floats=self._floats, ints=self._ints)

"""The I/O processor: measured positions in, joint angles and velocities out.

Section 4 of the paper: position from the motor resolvers, velocity "by
filtered differentiation" on a 4 kHz I/O processor. The filter is a
first-order low pass of the backward difference. Its lag at the task
frequency puts a floor under the tracking error (../shared/control-notes.md),
so two variants are offered: ``mode = "position"`` differentiates the
measured angle, and ``mode = "error"`` differentiates the tracking error
``q - q_d`` and adds the exact ``qd_d``, so the known part of the motion
carries no lag.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError
from cosim.fused import Kernel, call_detached, kernel_ints, memory_of, offset_in_memory

from ..dynamics.robot_files import find_robot
from ._checks import choice
from .kernels import NativeKernels, native

SensingMode = Literal["position", "error"]


class JointSensing(NativeKernels, Block):
    """Motor angles to joint angles (``inv(j2mp)``) and filtered joint velocities.

    Parameters
    ----------
    robot
        Plant name or robot-file path (for ``j2mp``).
    bandwidth
        Corner of the velocity low pass (rad/s).
    mode
        ``"position"`` or ``"error"`` (see the module docstring).
    """

    plant_data = ("robot",)  # see Block.plant_data
    # this firing's next rate and signal, committed by update (cosim.contract), in the kernel's floats;
    # the signal memory the outputs are written into
    output_cache = ("_pending", "_floats", "_memory")

    def __init__(
        self, name: str, *, robot: str = "wam4", bandwidth: float = 1000.0, mode: SensingMode = "position", **kw
    ):
        super().__init__(name, **kw)
        model = find_robot(robot)
        choice(mode, SensingMode, f"{name}.mode")
        if not bandwidth > 0:
            raise InputError(f"{name}.bandwidth must be > 0, got {bandwidth!r}")
        n = model.dof
        self.mode = mode
        self.bandwidth = float(bandwidth)
        self.motor_to_joint = np.linalg.inv(model.j2mp)
        inputs = [Port("theta_m", n, "rad", description="measured motor angles")]
        if mode == "error":
            inputs += [Port("q_d", n, "rad"), Port("qd_d", n, "rad/s")]
        self.inputs = tuple(inputs)
        self.outputs = (Port("q", n, "rad"), Port("qd", n, "rad/s"))
        self.n = n
        self.decay = 1.0
        self.dt = 0.0
        self._u = self._y = None
        # The kernel's floats (controllers.blocks.native): decay, dt, started, inv(j2mp), the filter's state
        # (rows: the filtered derivative, the differentiated signal at the last firing), what output computes
        # for update to commit (rows: the next derivative, the signal at this firing), n unused values.
        self._floats = floats = np.zeros(3 + n * n + 5 * n)
        a = 3 + n * n
        self._started = floats[2:3]
        floats[3:a] = self.motor_to_joint.ravel()
        self._state = floats[a : a + 2 * n].reshape(2, n)
        self._pending = floats[a + 2 * n : a + 4 * n].reshape(2, n)

    def bind(self, u: Signals, y: Signals) -> None:
        n = self.n
        self._memory, self._u, self._y = memory_of(y), u, y
        memory, floats = self._memory, self._floats
        error = self.mode == "error"
        offsets = [offset_in_memory(u[p], memory) if error else -1 for p in ("q_d", "qd_d")]
        ports = [offset_in_memory(u.theta_m, memory), *offsets, offset_in_memory(y.q, memory)]
        self._ints = kernel_ints(memory, floats, n, int(error), *ports, offset_in_memory(y.qd, memory))

    def reset(self, ctx: RunContext) -> None:
        self.dt = ctx.dt
        self.decay = float(np.exp(-self.bandwidth * ctx.dt))
        self._floats[:3] = self.decay, self.dt, 0.0
        self._state[:] = 0.0
        self._pending[:] = 0.0
        native()  # compiled before the first firing

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if y is not self._y:  # called outside its diagram
            return call_detached(self.output, self, t, u, y)
        native().sensing_output(t, self._memory, self._floats, self._ints)

    def update(self, t: float, u: Signals) -> None:
        if u is not self._u:
            return call_detached(self.update, self, t, u)
        native().sensing_update(t, self._memory, self._floats, self._ints)  # state <- pending, started

    def kernel(self) -> Kernel:
        """The compiled output and update for the fused master (:mod:`cosim.fused`)."""
        module = native()
        return Kernel(module.sensing_output_c.address, module.sensing_update_c.address, self._floats, self._ints)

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

from ..dynamics.robot_files import find_robot
from ._checks import choice
from .kernels import Deferred, compiled

SensingMode = Literal["position", "error"]


class JointSensing(Block):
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
    output_cache = ("_pending",)  # this firing's next rate and signal, committed by update (cosim.contract)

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
        self._kernel = Deferred(self, "_kernel", _filtered_difference)

    def reset(self, ctx: RunContext) -> None:
        self._kernel = compiled(_filtered_difference)
        self.dt = ctx.dt
        self.decay = float(np.exp(-self.bandwidth * ctx.dt))
        # The filter's state (rows: the filtered derivative, the differentiated
        # signal at the last firing) and what output computes for update to commit
        # (rows: the next derivative, the signal at this firing).
        self._state = np.zeros((2, self.n))
        self._pending = np.zeros((2, self.n))
        self._started = False
        self._unused = np.zeros(self.n)  # q_d, qd_d in position mode

    def output(self, t: float, u: Signals, y: Signals) -> None:
        error = self.mode == "error"
        q_d, qd_d = (u.q_d, u.qd_d) if error else (self._unused, self._unused)
        self._kernel(
            self.motor_to_joint,
            u.theta_m,
            q_d,
            qd_d,
            error,
            self._started,
            self.decay,
            self.dt,
            self._state,
            self._pending,
            y.q,
            y.qd,
        )

    def update(self, t: float, u: Signals) -> None:
        # rate <- next rate, previous <- latest: the arrays trade places (output fills all of pending)
        self._state, self._pending = self._pending, self._state
        self._started = True


RATE, PREVIOUS = 0, 1  # rows of the state; of the pending firing: the next rate, the latest signal


def _filtered_difference(motor_to_joint, theta_m, q_d, qd_d, error, started, decay, dt, state, pending, q, qd):
    """One firing of :class:`JointSensing`: ``q = inv(j2mp) theta_m`` and the filtered derivative.

    ``rate' = decay rate + (1 - decay) (signal - previous) / dt`` with
    ``signal = q`` or ``q - q_d``; ``qd`` is that rate, plus ``qd_d`` in
    error mode. The next rate and the signal go into ``pending`` for
    :meth:`JointSensing.update` to commit; ``state`` is only read.
    """
    n = q.shape[0]
    one_minus_decay = 1.0 - decay
    for i in range(n):
        angle = 0.0
        for j in range(n):
            angle += motor_to_joint[i, j] * theta_m[j]
        q[i] = angle
        signal = angle - q_d[i] if error else angle
        if started:
            pending[RATE, i] = state[RATE, i] * decay + (signal - state[PREVIOUS, i]) * one_minus_decay / dt
        else:
            pending[RATE, i] = state[RATE, i]
        pending[PREVIOUS, i] = signal
        qd[i] = pending[RATE, i] + qd_d[i] if error else pending[RATE, i]

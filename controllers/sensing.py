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

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError

from .robot_files import robot as load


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

    def __init__(self, name: str, *, robot: str = "wam4", bandwidth: float = 1000.0,
                 mode: str = "position", **kw):
        super().__init__(name, **kw)
        model = load(robot)
        if mode not in ("position", "error"):
            raise InputError(f"{name}.mode must be 'position' or 'error', got {mode!r}")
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
        self._q = np.zeros(n)
        self._signal = np.zeros(n)

    def reset(self, ctx: RunContext) -> None:
        self.dt = ctx.dt
        self.decay = np.exp(-self.bandwidth * ctx.dt)
        self._one_minus_decay = 1 - self.decay
        self.rate = np.zeros_like(self._q)   # filtered derivative
        self._next_rate = np.zeros_like(self._q)
        self._step = np.zeros_like(self._q)
        self.previous = np.zeros_like(self._q)  # differentiated signal at the last firing
        self._started = False

    def _differentiated(self, u: Signals) -> np.ndarray:
        np.dot(self.motor_to_joint, u.theta_m, out=self._q)
        if self.mode == "error":
            return np.subtract(self._q, u.q_d, out=self._signal)
        return self._q

    def output(self, t: float, u: Signals, y: Signals) -> None:
        signal = self._differentiated(u)
        if self._started:   # rate = decay rate + (1 - decay) (signal - previous) / dt, in place
            np.subtract(signal, self.previous, out=self._step)
            self._step *= self._one_minus_decay    # the same rounding as the formula, term by term
            self._step /= self.dt
            np.multiply(self.rate, self.decay, out=self._next_rate)
            self._next_rate += self._step
        else:
            self._next_rate[:] = self.rate
        y.q[:] = self._q
        if self.mode == "error":
            np.add(self._next_rate, u.qd_d, out=y.qd)
        else:
            y.qd[:] = self._next_rate
        self._latest = signal

    def update(self, t: float, u: Signals) -> None:
        self.rate, self._next_rate = self._next_rate, self.rate
        self.previous[:] = self._latest
        self._started = True

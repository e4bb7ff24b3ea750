"""Joint-space reference trajectories."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError

from ..dynamics.robot_files import find_robot
from .kernels import Deferred, compiled


class JointSine(Block):
    """The paper's Figure 5 reference: every joint a sinusoid about a posture.

    ``q_d = centre + amplitude sin(2 pi t / cycle + phase)``, with its exact
    first and second derivatives. Defaults: one period per second and about
    +-45 degrees per joint about the robot file's ``postures.sine_centre``
    (section 4 of the paper). The amplitude is checked against the joint
    limits of the robot file.

    Parameters
    ----------
    robot
        Plant name or robot-file path (for the defaults and the limits).
    centre, amplitude, phase
        Per joint (rad); a single number applies to all joints.
    cycle
        Period of the sinusoid (s).
    ramp
        If > 0, the amplitude grows from 0 to full over this time (s) by the
        quintic blend ``10 x^3 - 15 x^4 + 6 x^5``, so that q_d stays twice
        differentiable and the arm, at rest at the centre, is not commanded a
        velocity step. 0: the sinusoid starts at full speed.
    """

    plant_data = ("robot",)  # see Block.plant_data

    feedthrough = False

    def __init__(
        self,
        name: str,
        *,
        robot: str = "wam4",
        centre: Sequence[float] | None = None,
        amplitude: float | Sequence[float] = np.pi / 4,
        cycle: float = 1.0,
        phase: float | Sequence[float] = 0.0,
        ramp: float = 0.0,
        **kw,
    ):
        super().__init__(name, **kw)
        model = find_robot(robot)
        n = model.dof
        postures = model.data.get("postures", {})
        self.centre = np.asarray(centre if centre is not None else postures.get("sine_centre", [0.0] * n), float)
        self.amplitude = np.broadcast_to(np.asarray(amplitude, float), (n,)).copy()
        self.phase = np.broadcast_to(np.asarray(phase, float), (n,)).copy()
        if self.centre.shape != (n,) or not cycle > 0:
            raise InputError(f"{name}: centre must have {n} values and cycle must be > 0")
        self.omega = 2 * np.pi / cycle
        if ramp < 0:
            raise InputError(f"{name}.ramp must be >= 0, got {ramp!r}")
        self.ramp = float(ramp)
        lo = np.array([link.q_min for link in model.links])
        hi = np.array([link.q_max for link in model.links])
        if np.any(self.centre - np.abs(self.amplitude) < lo) or np.any(self.centre + np.abs(self.amplitude) > hi):
            raise InputError(f"{name}: centre +- amplitude leaves the joint limits {list(zip(lo, hi, strict=True))}")
        self.outputs = (Port("q_d", n, "rad"), Port("qd_d", n, "rad/s"), Port("qdd_d", n, "rad/s2"))
        self._kernel = Deferred(self, "_kernel", _sinusoid)

    def reset(self, ctx: RunContext) -> None:
        self._kernel = compiled(_sinusoid)  # bound before the first firing: output leaves the block as it was

    def _blend(self, t: float) -> tuple[float, float, float]:
        """The ramp and its first two time derivatives."""
        if self.ramp <= 0.0 or t >= self.ramp:
            return 1.0, 0.0, 0.0
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        x, T = t / self.ramp, self.ramp
        return (
            10 * x**3 - 15 * x**4 + 6 * x**5,
            (30 * x**2 - 60 * x**3 + 30 * x**4) / T,
            (60 * x - 180 * x**2 + 120 * x**3) / T**2,
        )

    def output(self, t: float, u: Signals, y: Signals) -> None:
        b, bd, bdd = self._blend(t)
        self._kernel(t, self.omega, self.phase, self.amplitude, self.centre, b, bd, bdd, y.q_d, y.qd_d, y.qdd_d)


def _sinusoid(t, omega, phase, amplitude, centre, b, bd, bdd, q_d, qd_d, qdd_d):
    """``q_d = centre + b A sin(omega t + phase)`` and its two exact derivatives, with the ramp ``b(t)``."""
    w = omega
    for i in range(q_d.shape[0]):
        angle = phase[i] + w * t
        s, c, A = np.sin(angle), np.cos(angle), amplitude[i]
        q_d[i] = centre[i] + A * b * s
        qd_d[i] = A * (bd * s + b * w * c)
        qdd_d[i] = A * (bdd * s + 2 * bd * w * c - b * w * w * s)

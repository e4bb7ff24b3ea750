"""Joint-space reference trajectories."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.block import Block, Port, Signals
from cosim.errors import InputError

from .robot_files import robot as load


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
    """

    feedthrough = False

    def __init__(self, name: str, *, robot: str = "wam4", centre: Sequence[float] | None = None,
                 amplitude: float | Sequence[float] = np.pi / 4, cycle: float = 1.0,
                 phase: float | Sequence[float] = 0.0, **kw):
        super().__init__(name, **kw)
        model = load(robot)
        n = model.dof
        postures = model.data.get("postures", {})
        self.centre = np.asarray(centre if centre is not None else postures.get("sine_centre", [0.0] * n), float)
        self.amplitude = np.broadcast_to(np.asarray(amplitude, float), (n,)).copy()
        self.phase = np.broadcast_to(np.asarray(phase, float), (n,)).copy()
        if self.centre.shape != (n,) or not cycle > 0:
            raise InputError(f"{name}: centre must have {n} values and cycle must be > 0")
        self.omega = 2 * np.pi / cycle
        lo = np.array([link.q_min for link in model.links])
        hi = np.array([link.q_max for link in model.links])
        if np.any(self.centre - np.abs(self.amplitude) < lo) or np.any(self.centre + np.abs(self.amplitude) > hi):
            raise InputError(f"{name}: centre +- amplitude leaves the joint limits {list(zip(lo, hi, strict=True))}")
        self.outputs = (Port("q_d", n, "rad"), Port("qd_d", n, "rad/s"), Port("qdd_d", n, "rad/s2"))

    def output(self, t: float, u: Signals, y: Signals) -> None:
        angle = self.omega * t + self.phase
        s, c = np.sin(angle), np.cos(angle)
        y.q_d[:] = self.centre + self.amplitude * s
        y.qd_d[:] = self.amplitude * self.omega * c
        y.qdd_d[:] = -self.amplitude * self.omega**2 * s

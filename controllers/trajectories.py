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
    ramp
        If > 0, the amplitude grows from 0 to full over this time (s) by the
        quintic blend ``10 x^3 - 15 x^4 + 6 x^5``, so that q_d stays twice
        differentiable and the arm, at rest at the centre, is not commanded a
        velocity step. 0: the sinusoid starts at full speed.
    """

    feedthrough = False

    def __init__(self, name: str, *, robot: str = "wam4", centre: Sequence[float] | None = None,
                 amplitude: float | Sequence[float] = np.pi / 4, cycle: float = 1.0,
                 phase: float | Sequence[float] = 0.0, ramp: float = 0.0, **kw):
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
        if ramp < 0:
            raise InputError(f"{name}.ramp must be >= 0, got {ramp!r}")
        self.ramp = float(ramp)
        lo = np.array([link.q_min for link in model.links])
        hi = np.array([link.q_max for link in model.links])
        if np.any(self.centre - np.abs(self.amplitude) < lo) or np.any(self.centre + np.abs(self.amplitude) > hi):
            raise InputError(f"{name}: centre +- amplitude leaves the joint limits {list(zip(lo, hi, strict=True))}")
        self.outputs = (Port("q_d", n, "rad"), Port("qd_d", n, "rad/s"), Port("qdd_d", n, "rad/s2"))
        self._angle, self._sin, self._cos = np.zeros(n), np.zeros(n), np.zeros(n)

    def _blend(self, t: float) -> tuple[float, float, float]:
        """The ramp and its first two time derivatives."""
        if self.ramp <= 0.0 or t >= self.ramp:
            return 1.0, 0.0, 0.0
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        x, T = t / self.ramp, self.ramp
        return (10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / T,
                (60 * x - 180 * x**2 + 120 * x**3) / T**2)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        angle, s, c = self._angle, self._sin, self._cos
        np.add(self.phase, self.omega * t, out=angle)
        np.sin(angle, out=s)
        np.cos(angle, out=c)
        if self.ramp <= 0.0 or t >= self.ramp:
            # The steady sinusoid in place, rounded exactly as the general formulas below with b = 1.
            A, w = self.amplitude, self.omega
            np.multiply(A, s, out=y.q_d)
            y.q_d += self.centre
            np.multiply(c, w, out=y.qd_d)
            y.qd_d *= A
            np.multiply(s, w * w, out=y.qdd_d)
            y.qdd_d *= A
            np.negative(y.qdd_d, out=y.qdd_d)
            return
        b, bd, bdd = self._blend(t)
        w, A = self.omega, self.amplitude
        y.q_d[:] = self.centre + A * b * s
        y.qd_d[:] = A * (bd * s + b * w * c)
        y.qdd_d[:] = A * (bdd * s + 2 * bd * w * c - b * w * w * s)

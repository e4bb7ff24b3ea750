"""Joint-space reference trajectories."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError
from cosim.fused import Kernel, call_detached, kernel_ints, memory_of, offset_in_memory

from ..dynamics.robot_files import find_robot
from .kernels import NativeKernels, native


class JointSine(NativeKernels, Block):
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
    output_cache = ("_memory",)  # the signal memory its outputs are written into, not state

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
        self._floats, self._y = self._layout(), None

    def _layout(self) -> np.ndarray:
        """The kernel's floats (controllers.blocks.native): omega, the ramp, phase, amplitude, centre."""
        return np.concatenate([[self.omega, self.ramp], self.phase, self.amplitude, self.centre])

    def bind(self, u: Signals, y: Signals) -> None:
        self._memory, self._y = memory_of(y), y
        memory = self._memory
        offsets = [offset_in_memory(y[name], memory) for name in ("q_d", "qd_d", "qdd_d")]
        self._ints = kernel_ints(memory, self._floats, self.centre.size, *offsets)

    def reset(self, ctx: RunContext) -> None:
        self._floats[:] = self._layout()
        native()  # compiled before the first firing

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if y is not self._y:  # called outside its diagram
            return call_detached(self.output, self, t, u, y)
        native().sine_output(t, self._memory, self._floats, self._ints)

    def kernel(self) -> Kernel:
        """The compiled output for the fused master (:mod:`cosim.fused`)."""
        return Kernel(output=native().sine_output_c.address, floats=self._floats, ints=self._ints)

"""Small blocks used by several tests."""

from __future__ import annotations

import numpy as np

from cosim.block import Block, Port


class Clock(Block):
    """Outputs its firing time; remembers the ticks and times it fired at."""

    feedthrough = False
    outputs = (Port("t", unit="s"),)

    def __init__(self, name, **kw):
        super().__init__(name, **kw)
        self.fired: list[float] = []

    def reset(self, ctx):
        self.fired = []

    def output(self, t, u, y):
        y.t[0] = t
        self.fired.append(t)


class Probe(Block):
    """Records every input value it is given when it fires (a feedthrough sink)."""

    def __init__(self, name, size=1, unit="", **kw):
        super().__init__(name, **kw)
        self.inputs = (Port("u", size, unit),)
        self.seen: list[np.ndarray] = []

    def reset(self, ctx):
        self.seen = []

    def output(self, t, u, y):
        self.seen.append(u.u.copy())


class Raiser(Block):
    """Raises once the time reaches ``at``."""

    feedthrough = False
    outputs = (Port("y"),)

    def __init__(self, name, at, **kw):
        super().__init__(name, **kw)
        self.at = at

    def output(self, t, u, y):
        if t >= self.at - 1e-12:
            raise RuntimeError(f"boom at {t}")
        y.y[0] = t


class ActiveDamper(Block):
    """A force (or torque) ``c v`` along the velocity from time ``on``: negative damping, an active element."""

    feedthrough = True

    def __init__(self, name, c=1.0, on=0.0, size=1, unit_in="m/s", unit_out="N", **kw):
        super().__init__(name, **kw)
        self.c, self.on = c, on
        self.inputs = (Port("v", size, unit=unit_in),)
        self.outputs = (Port("f", size, unit=unit_out, role="effort"),)

    def output(self, t, u, y):
        y.f[:] = self.c * u.v if t >= self.on else 0.0


def initial_outputs(fmu, parameters, tau_m):
    """An arm plant FMU's outputs right after initialization, with motor torque ``tau_m`` applied."""
    from cosim import Diagram, FmuBlock, Master
    from cosim.library import Constant

    n = len(tau_m)
    d = Diagram()
    block = d.add(FmuBlock("plant", fmu, parameters=parameters, start={"tau_cmd": list(tau_m)}))
    d.add(Constant("u", value=list(tau_m), unit="N.m", size=n))
    d.connect("u.y", "plant.tau_cmd")
    master = Master(d, 2.5e-4)
    master.run(0.0)
    out = {name: master.built.outputs["plant"][name].copy() for name in master.built.outputs["plant"]}
    block.close()
    return out


IDEAL = dict(rigid=1.0, ripple=0.0, current_loop_bandwidth=0.0, quantize=0.0)  # an arm plant without its extras


def lossless(n):
    """Arm plant parameters with every friction and damping zero."""
    return dict(
        joint_viscous=[0.0] * n,
        coulomb_positive=[0.0] * n,
        coulomb_negative=[0.0] * n,
        motor_viscous=[0.0] * n,
        cable_damping=[0.0] * n,
    )


class LateHold(Block):
    """A defective hold: passes its input on one master tick late (the plant gets each value late)."""

    feedthrough = False

    def __init__(self, name, unit="", **kw):
        super().__init__(name, **kw)
        self.inputs = (Port("u", unit=unit),)
        self.outputs = (Port("y", unit=unit),)

    def reset(self, ctx):
        self._held = 0.0

    def output(self, t, u, y):
        y.y[0] = self._held

    def update(self, t, u):
        self._held = float(u.u[0])

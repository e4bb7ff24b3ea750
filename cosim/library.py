"""Generic signal and control blocks that any study may use.

Sources (Constant, Step, Sine), static maps (Gain, Sum), a discrete PID and
a low pass (LowPass).
They know nothing about robots; robot blocks live in ``controllers``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .block import Block, Port, RunContext, Signals
from .errors import InputError


def _vector(value: float | Sequence[float], size: int, label: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape == (1,):
        return np.full(size, arr[0])
    if arr.shape != (size,):
        raise InputError(f"{label} must be a number or a list of {size} numbers, got {value!r}")
    return arr


def _size(value: float | Sequence[float], size: int | None) -> int:
    return size if size is not None else int(np.size(value))


class Constant(Block):
    """Output ``y`` = ``value`` at all times."""

    feedthrough = False
    constant_output = True

    def __init__(
        self, name: str, *, value: float | Sequence[float] = 0.0, size: int | None = None, unit: str = "", **kw
    ):
        super().__init__(name, **kw)
        n = _size(value, size)
        self.value = _vector(value, n, f"{name}.value")
        self.outputs = (Port("y", n, unit),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        y.y[:] = self.value


class Step(Block):
    """Output ``before`` until ``time``, then ``after``."""

    feedthrough = False

    def __init__(
        self,
        name: str,
        *,
        time: float = 0.0,
        before: float | Sequence[float] = 0.0,
        after: float | Sequence[float] = 1.0,
        size: int | None = None,
        unit: str = "",
        **kw,
    ):
        super().__init__(name, **kw)
        n = _size(after, size)
        self.time = float(time)
        self.before = _vector(before, n, f"{name}.before")
        self.after = _vector(after, n, f"{name}.after")
        self.outputs = (Port("y", n, unit),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        y.y[:] = self.after if t >= self.time else self.before


class Sine(Block):
    """``y = mean + amplitude sin(2 pi frequency t + phase)`` and its derivative ``dy``."""

    feedthrough = False

    def __init__(
        self,
        name: str,
        *,
        amplitude: float | Sequence[float] = 1.0,
        frequency: float | Sequence[float] = 1.0,
        phase: float | Sequence[float] = 0.0,
        mean: float | Sequence[float] = 0.0,
        size: int | None = None,
        unit: str = "",
        **kw,
    ):
        super().__init__(name, **kw)
        n = size or max(int(np.size(v)) for v in (amplitude, frequency, phase, mean))
        self.amplitude = _vector(amplitude, n, f"{name}.amplitude")
        self.omega = 2 * np.pi * _vector(frequency, n, f"{name}.frequency")
        self.phase = _vector(phase, n, f"{name}.phase")
        self.mean = _vector(mean, n, f"{name}.mean")
        rate_unit = f"{unit}/s" if unit else ""
        self.outputs = (Port("y", n, unit), Port("dy", n, rate_unit))

    def output(self, t: float, u: Signals, y: Signals) -> None:
        angle = self.omega * t + self.phase
        y.y[:] = self.mean + self.amplitude * np.sin(angle)
        y.dy[:] = self.amplitude * self.omega * np.cos(angle)


class Gain(Block):
    """``y = k u`` (``k`` a number or one per element)."""

    def __init__(
        self, name: str, *, k: float | Sequence[float] = 1.0, size: int = 1, unit_in: str = "", unit_out: str = "", **kw
    ):
        super().__init__(name, **kw)
        self.k = _vector(k, size, f"{name}.k")
        self.inputs = (Port("u", size, unit_in),)
        self.outputs = (Port("y", size, unit_out),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        np.multiply(self.k, u.u, out=y.y)


class UnitConversion(Block):
    """``y = scale u + shift``: a wire between two units that convert (m to cm, degF to degC).

    The diagram puts one on such a wire itself (:meth:`cosim.diagram.Diagram.build`), firing with
    the wire's source, so the input sees the source's value in its own unit.
    """

    def __init__(
        self,
        name: str,
        *,
        scale: float,
        shift: float = 0.0,
        size: int = 1,
        unit_in: str = "",
        unit_out: str = "",
        **kw,
    ):
        super().__init__(name, **kw)
        self.scale, self.shift = float(scale), float(shift)
        self.inputs = (Port("u", size, unit_in),)
        self.outputs = (Port("y", size, unit_out),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        np.multiply(u.u, self.scale, out=y.y)
        y.y += self.shift

    def metadata(self) -> dict:
        return {**super().metadata(), "scale": self.scale, "shift": self.shift}


class Sum(Block):
    """``y = sum_i signs[i] * u<i>`` over inputs ``u0``, ``u1``, ..."""

    def __init__(self, name: str, *, signs: Sequence[float] = (1.0, -1.0), size: int = 1, unit: str = "", **kw):
        super().__init__(name, **kw)
        if not signs:
            raise InputError(f"{name}.signs must list at least one sign")
        self.signs = [float(s) for s in signs]
        self.inputs = tuple(Port(f"u{i}", size, unit) for i in range(len(self.signs)))
        self.outputs = (Port("y", size, unit),)

    def bind(self, u: Signals, y: Signals) -> None:
        self._terms = [(s, u[p.name]) for s, p in zip(self.signs, self.inputs, strict=True)]

    def output(self, t: float, u: Signals, y: Signals) -> None:
        out = y.y
        out[:] = 0.0
        for sign, value in self._terms:
            out += sign * value


class PID(Block):
    """Discrete PID on ``e = r - y``: ``u = kp e + ki sum(e dt) + kd (e - e_prev)/dt``.

    The derivative is a backward difference of the error (zero on the first
    firing); ``limit`` saturates ``u`` symmetrically (and stops integrating
    while saturated, a simple anti-windup).
    """

    def __init__(
        self,
        name: str,
        *,
        kp: float | Sequence[float] = 1.0,
        ki: float | Sequence[float] = 0.0,
        kd: float | Sequence[float] = 0.0,
        limit: float | None = None,
        size: int = 1,
        unit_in: str = "",
        unit_out: str = "",
        **kw,
    ):
        super().__init__(name, **kw)
        self.kp = _vector(kp, size, f"{name}.kp")
        self.ki = _vector(ki, size, f"{name}.ki")
        self.kd = _vector(kd, size, f"{name}.kd")
        if limit is not None and not limit > 0:
            raise InputError(f"{name}.limit must be positive, got {limit!r}")
        self.limit = limit
        self.inputs = (Port("r", size, unit_in), Port("y", size, unit_in))
        self.outputs = (Port("u", size, unit_out), Port("e", size, unit_in))

    def reset(self, ctx: RunContext) -> None:
        self.dt = ctx.dt
        n = len(self.kp)
        self.integral = np.zeros(n)
        self.e_prev = np.zeros(n)
        self.first = True

    def _error(self, u: Signals) -> np.ndarray:
        return u.r - u.y

    def output(self, t: float, u: Signals, y: Signals) -> None:
        e = self._error(u)
        rate = np.zeros_like(e) if self.first else (e - self.e_prev) / self.dt
        command = self.kp * e + self.ki * self.integral + self.kd * rate
        if self.limit is not None:
            np.clip(command, -self.limit, self.limit, out=command)
        y.u[:] = command
        y.e[:] = e

    def update(self, t: float, u: Signals) -> None:
        e = self._error(u)
        if self.limit is None or np.all(np.abs(self.kp * e + self.ki * self.integral) < self.limit):
            self.integral += e * self.dt
        self.e_prev = e
        self.first = False


class LowPass(Block):
    """Discrete low pass: ``order`` cascaded first-order stages at ``cutoff`` Hz.

    Each stage is the exact zero-order-hold discretisation
    ``y += (1 - exp(-2 pi cutoff dt)) (u - y)``. The output is the state
    before this firing's update, so the block has no feedthrough; use it as
    an anti-alias filter in front of a block that samples at a lower rate.
    """

    feedthrough = False

    def __init__(self, name: str, *, cutoff: float, order: int = 2, size: int = 1, unit: str = "", **kw):
        super().__init__(name, **kw)
        if not cutoff > 0 or order not in (1, 2, 3, 4):
            raise InputError(f"{name}: cutoff must be > 0 Hz and order 1 to 4")
        self.cutoff, self.order = float(cutoff), int(order)
        self.inputs = (Port("u", size, unit),)
        self.outputs = (Port("y", size, unit),)

    def reset(self, ctx: RunContext) -> None:
        self.alpha = 1.0 - np.exp(-2 * np.pi * self.cutoff * ctx.dt)
        self.stages = None

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if self.stages is None:  # start settled on the first input
            self.stages = np.repeat(u.u[None, :], self.order, axis=0)
        y.y[:] = self.stages[-1]

    def update(self, t: float, u: Signals) -> None:
        signal = u.u
        for stage in self.stages:
            stage += self.alpha * (signal - stage)
            signal = stage

"""The fixed-step multi-rate master.

Time is an integer tick: ``t = t0 + k*h``, never accumulated. A block fires
when ``k >= offset`` and ``(k - offset) % period == 0``. One tick: due blocks
compute outputs in evaluation order, the signals are checked for NaN/inf,
the recorder samples, due blocks update (discrete state commits, FMUs step
from t to t + period*h). The last tick computes and records outputs only, so
a run of duration T logs t0..t0+T inclusive.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .block import RunContext
from .diagram import BuiltDiagram, Diagram
from .errors import CosimError, InputError, Interrupted, NonFiniteSignal, RunError

Progress = Callable[[int, int], None]


def ticks_for(duration: float, h: float) -> int:
    """Number of base steps in ``duration``; it must be a whole number.

    Raises
    ------
    InputError
        If ``h`` is not positive or ``duration / h`` is not an integer.
    """
    if not (h > 0 and math.isfinite(h)):
        raise InputError(f"step must be a positive number, got {h!r}")
    if not (duration >= 0 and math.isfinite(duration)):
        raise InputError(f"duration must be a non-negative number, got {duration!r}")
    n = round(duration / h)
    if abs(n * h - duration) > 1e-9 * max(1.0, abs(duration)):
        raise InputError(f"duration {duration} s is not a whole number of steps of {h} s")
    return n


@dataclass
class RunResult:
    """What a finished (or stopped) run reached."""

    ticks: int
    t_end: float


class Master:
    """Steps a diagram on integer ticks.

    Parameters
    ----------
    diagram
        A :class:`Diagram` (built here) or a :class:`BuiltDiagram`.
    step
        Base step ``h`` (s).
    t0
        Start time (s).
    seed
        Seed from which each block's random generator is derived.
    """

    def __init__(self, diagram: Diagram | BuiltDiagram, step: float, t0: float = 0.0,
                 seed: int = 0):
        self.built = diagram.build() if isinstance(diagram, Diagram) else diagram
        ticks_for(0.0, step)
        self.h = float(step)
        self.t0 = float(t0)
        self.seed = int(seed)

    def time(self, k: int) -> float:
        """Time of tick ``k``."""
        return self.t0 + k * self.h

    def _contexts(self) -> list[RunContext]:
        # Each block's stream depends on the seed and its name only, so adding
        # a block does not change the others' random numbers.
        return [RunContext(self.t0, self.h, block.period * self.h,
                           np.random.default_rng([self.seed, zlib.crc32(block.name.encode())]))
                for block in self.built.blocks]

    def run(self, duration: float, recorder=None, progress: Progress | None = None,
            progress_every: int = 0) -> RunResult:
        """Run for ``duration`` seconds.

        Parameters
        ----------
        duration
            Length of the run (a whole number of base steps).
        recorder
            Anything with ``sample(k, t)``, ``decimation``, ``flush()`` and
            ``close()``; it is flushed whatever happens.
        progress
            Called as ``progress(k, n)`` every ``progress_every`` ticks.

        Raises
        ------
        RunError
            On an FMU failure, a non-finite signal or Ctrl-C, with the tick.
        """
        n = ticks_for(duration, self.h)
        built = self.built
        entries = [(b, b.period, b.offset, built.inputs[b.name], built.outputs[b.name])
                   for b in built.blocks]
        memory = built.memory
        built.initialize_memory()
        k = -1
        try:
            for block, ctx in zip(built.blocks, self._contexts(), strict=True):
                block.reset(ctx)
            decimation = recorder.decimation if recorder is not None else 0
            every = progress_every if progress is not None else 0
            for k in range(n + 1):
                t = self.t0 + k * self.h
                for block, period, offset, u, y in entries:
                    if k >= offset and (k - offset) % period == 0:
                        block.output(t, u, y)
                if not math.isfinite(memory.sum()):
                    if recorder is not None:
                        recorder.sample(k, t)
                    self._non_finite(k, t)
                if decimation and k % decimation == 0:
                    recorder.sample(k, t)
                if every and k % every == 0:
                    progress(k, n)
                if k == n:
                    break
                for block, period, offset, u, _ in entries:
                    if k >= offset and (k - offset) % period == 0:
                        block.update(t, u)
        except KeyboardInterrupt as exc:
            raise Interrupted(f"interrupted by the user at t={self.time(max(k, 0)):.6g} s (tick {k})",
                              k, self.time(max(k, 0))) from exc
        except RunError as exc:
            if exc.tick is None:
                exc.tick, exc.time = k, self.time(max(k, 0))
            raise
        except CosimError:
            raise
        except Exception as exc:
            raise RunError(f"{type(exc).__name__} at t={self.time(max(k, 0)):.6g} s (tick {k}): {exc}",
                           k, self.time(max(k, 0))) from exc
        finally:
            for block in built.blocks:
                try:
                    block.finish()
                except Exception:  # noqa: BLE001 - finishing must not hide the first error
                    pass
            if recorder is not None:
                recorder.close()
        return RunResult(ticks=n, t_end=self.time(n))

    def _non_finite(self, k: int, t: float) -> None:
        bad = int(np.flatnonzero(~np.isfinite(self.built.memory))[0])
        endpoint = self.built.locate(bad)
        value = self.built.memory[bad]
        block, port = endpoint.split(".", 1)
        raise NonFiniteSignal(f"signal {endpoint} became {value} at t={t:.6g} s (tick {k}): "
                              f"block '{block}', port '{port}'", k, t)

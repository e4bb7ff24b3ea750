"""The fixed-step multi-rate master.

Time is an integer tick: ``t = t0 + k*h``, never accumulated. A block fires
when ``k >= offset`` and ``(k - offset) % period == 0``. One tick: due blocks
compute outputs in evaluation order, the signals are checked for NaN/inf,
the recorder samples, due blocks update (discrete state commits, FMUs step
from t to t + period*h). The last tick computes and records outputs only, so
a run of duration T logs t0..t0+T inclusive.
"""

from __future__ import annotations

import logging
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .block import RunContext
from .diagram import BuiltDiagram, Diagram
from .errors import CosimError, InputError, Interrupted, NonFiniteSignal, RunError

Progress = Callable[[int, int], None]

logger = logging.getLogger("cosim.master")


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
class RunEnd:
    """What a finished run reached: its last tick and time, and why it ended early if it did.

    ``ended_by`` is set when a block ended the run on purpose
    (:attr:`RunContext.end_run`, e.g. an FMU's own stop condition): the
    run is complete up to ``t_end``, its last row recorded.
    """

    ticks: int
    t_end: float
    ended_by: str | None = None
    loop_s: float = 0.0  # wall time of the ticks themselves (the blocks' resets before them excluded)
    fused: bool = False  # the ticks ran in the C loop of cosim.fused


class TickProfile:
    """Wall time spent per block method, the recorder and the master's own bookkeeping.

    Opt-in (``Master.run(..., profile=TickProfile())``): each call is timed
    with ``perf_counter``, which adds about 0.1 µs per call.
    """

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.total = 0.0
        self.ticks = 0

    def timed(self, name: str, fn: Callable) -> Callable:
        """``fn`` wrapped so that its calls and time add up under ``name``."""
        self.seconds.setdefault(name, 0.0)
        self.calls.setdefault(name, 0)
        clock, seconds, calls = time.perf_counter, self.seconds, self.calls

        def wrapper(*args):
            start = clock()
            fn(*args)
            seconds[name] += clock() - start
            calls[name] += 1

        return wrapper

    def as_dict(self) -> dict:
        """Per-tick figures: each part's calls, µs per call and µs per tick, and the master's rest."""
        ticks = max(self.ticks, 1)
        parts = {
            k: {"calls": self.calls[k], "us_per_call": v / self.calls[k] * 1e6, "us_per_tick": v / ticks * 1e6}
            for k, v in sorted(self.seconds.items(), key=lambda kv: -kv[1])
            if self.calls[k]
        }
        rest = self.total - sum(self.seconds.values())
        return {
            "ticks": self.ticks,
            "total_us_per_tick": self.total / ticks * 1e6,
            "master_loop_us_per_tick": rest / ticks * 1e6,
            "parts": parts,
        }


def profile_table(profile: dict) -> str:
    """A :meth:`TickProfile.as_dict` as a text table, largest part first."""
    total = profile["total_us_per_tick"]
    lines = [f"  {'part':30} {'calls':>8} {'us/call':>9} {'us/tick':>9} {'share':>7}"]
    for name, p in profile["parts"].items():
        lines.append(
            f"  {name:30} {p['calls']:8d} {p['us_per_call']:9.2f} {p['us_per_tick']:9.2f} "
            f"{p['us_per_tick'] / total:7.1%}"
        )
    rest = profile["master_loop_us_per_tick"]
    lines.append(f"  {'master loop (the rest)':30} {profile['ticks']:8d} {'':9} {rest:9.2f} {rest / total:7.1%}")
    lines.append(f"  {'total':30} {'':8} {'':9} {total:9.2f}")
    return "\n".join(lines)


def contract_checked(block, output: Callable, firings: int) -> Callable:
    """``output`` with its block held to the contract (:mod:`cosim.contract`) for its first ``firings`` calls.

    Raises
    ------
    RunError
        At the first firing whose ``output`` changes the block's state or
        writes other outputs when called again.
    """
    from .contract import output_violations

    left = [firings]

    def checked(t, u, y):
        if left[0] <= 0:
            output(t, u, y)
            return
        left[0] -= 1
        problems = output_violations(block, t, u, y)
        if problems:
            raise RunError(
                f"block '{block.name}' ({type(block).__name__}) breaks the block contract at t={t:.6g} s: "
                + "; ".join(problems)
                + " (output must leave the state to update; name a per-firing cache in output_cache)"
            )

    return checked


class Schedule:
    """Which blocks fire at each tick, worked out once per run.

    A block fires when ``k >= offset`` and ``(k - offset) % period == 0``.
    Past the largest offset the pattern repeats with the least common
    multiple ``L`` of the periods, so the due blocks of tick k are those of
    phase ``k % L``: one list lookup per tick instead of a test per block.
    Blocks whose ``output`` or ``update`` is the base class's no-op are left
    out of that list, and a constant source's output (``constant_output``)
    is computed at its first firing only. Ticks before the largest offset,
    and diagrams whose ``L`` is too long to tabulate, are checked block by block.
    """

    MAX_PHASES = 100_000

    def __init__(self, built: BuiltDiagram, timings: TickProfile | None = None, check_contract: int = 0):
        from .block import Block

        self.entries = []
        for b in built.blocks:
            u, y = built.inputs[b.name], built.outputs[b.name]
            out_fn, up_fn = b.output, b.update
            if timings is not None:
                out_fn, up_fn = timings.timed(f"{b.name}.output", out_fn), timings.timed(f"{b.name}.update", up_fn)
            if check_contract > 0:
                out_fn = contract_checked(b, out_fn, check_contract)
            output = (out_fn, u, y) if type(b).output is not Block.output else None
            update = (up_fn, u) if type(b).update is not Block.update else None
            self.entries.append((b.period, b.offset, output, update, bool(b.constant_output and not b.inputs)))
        periods = [e[0] for e in self.entries] or [1]
        self.length = math.lcm(*periods)
        # Past every offset, and past the one firing of each constant source's output.
        self.warmup = max((e[1] + e[4] for e in self.entries), default=0)
        self.phases = None
        if self.length <= self.MAX_PHASES:
            self.phases = [self._scan(self.periodic_tick(phase)) for phase in range(self.length)]

    def _scan(self, k: int) -> tuple[list, list]:
        outs, ups = self.due_blocks(k)
        return [self.entries[b][2] for b in outs], [self.entries[b][3] for b in ups]

    def due_blocks(self, k: int) -> tuple[list[int], list[int]]:
        """The indices of the blocks whose output, and whose update, is due at tick k (in order)."""
        outs, ups = [], []
        for b, (period, offset, output, update, once) in enumerate(self.entries):
            if k >= offset and (k - offset) % period == 0:
                if output is not None and not (once and k > offset):
                    outs.append(b)
                if update is not None:
                    ups.append(b)
        return outs, ups

    def periodic_tick(self, phase: int) -> int:
        """A tick past the warm-up whose due blocks are those of every tick ``k % length == phase``."""
        return phase + self.length * (self.warmup // self.length + 1)

    def due(self, k: int) -> tuple[list, list]:
        """``(outputs, updates)`` due at tick k: ``(fn, u, y)`` and ``(fn, u)`` tuples."""
        if self.phases is None or k < self.warmup:
            return self._scan(k)
        return self.phases[k % self.length]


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

    def __init__(self, diagram: Diagram | BuiltDiagram, step: float, t0: float = 0.0, seed: int = 0):
        self.built = diagram.build() if isinstance(diagram, Diagram) else diagram
        ticks_for(0.0, step)
        self.h = float(step)
        self.t0 = float(t0)
        self.seed = int(seed)

    def time(self, k: int) -> float:
        """Time of tick ``k``."""
        return self.t0 + k * self.h

    def _contexts(self, end_run: Callable[[str, bool], None]) -> list[RunContext]:
        # Each block's stream depends on the seed and its name only, so adding
        # a block does not change the others' random numbers.
        return [
            RunContext(
                self.t0,
                self.h,
                block.period * self.h,
                (self.seed, zlib.crc32(block.name.encode())),  # its generator made at its first use
                end_run,
            )
            for block in self.built.blocks
        ]

    def run(
        self,
        duration: float,
        recorder=None,
        progress: Progress | None = None,
        progress_every: int = 0,
        profile: TickProfile | None = None,
        check_contract: int = 0,
        fused: bool | None = None,
    ) -> RunEnd:
        """Run for ``duration`` seconds.

        Parameters
        ----------
        duration
            Length of the run (a whole number of base steps).
        recorder
            Anything with ``sample(k, t)`` and ``decimation``. The caller owns
            it and closes it (``with Recorder(...) as recorder``); the master
            only samples it.
        progress
            Called as ``progress(k, n)`` every ``progress_every`` ticks.
        profile
            If given, filled with the time each block method and the recorder took.
        check_contract
            Hold each block to the contract (:mod:`cosim.contract`) for its first
            ``check_contract`` firings: ``output`` called twice, the block's state
            compared. Off (0) by default: it costs a copy of every block's state.
        fused
            Run the ticks in the C loop of :mod:`cosim.fused` (compiled blocks and
            plant FMUs called from C, the other blocks from Python): True, False,
            or None (the default) to fuse when the diagram has compiled blocks and
            calls Python less than :attr:`FUSE_BELOW` times per tick. Bit for bit
            the same results either way. Never with ``profile`` or ``check_contract``.

        Raises
        ------
        RunError
            On an FMU failure, a non-finite signal or Ctrl-C, with the tick.
        """
        n = ticks_for(duration, self.h)
        built = self.built
        memory = built.memory
        built.initialize_memory()
        schedule = Schedule(built, profile, check_contract)
        k = -1
        fused_loop = None
        start = time.perf_counter()  # set again when the ticks begin: loop_s leaves the resets out
        ends: list[tuple[str, bool]] = []  # end_run requests, looked at once per tick
        ended_by = None
        try:
            contexts = self._contexts(lambda reason, reached: ends.append((reason, reached)))
            for block, ctx in zip(built.blocks, contexts, strict=True):
                block.reset(ctx)
            decimation = recorder.decimation if recorder is not None else 0
            sample = recorder.sample if recorder is not None else None
            if profile is not None and sample is not None:  # wrapped here, the recorder left as it is
                sample = profile.timed("recorder.sample", sample)
            every = progress_every if progress is not None else 0
            # A NaN or inf anywhere makes the dot product with ones non-finite (half a sum's cost). The
            # "ones" are 2^-1000, so that finite values never sum past the largest float (an inf with no inf).
            t0, h, isfinite, total = self.t0, self.h, math.isfinite, memory.dot
            ones = np.full_like(memory, 2.0**-1000)
            phases, length, warmup = schedule.phases, schedule.length, schedule.warmup
            if phases is None:
                warmup = n + 1  # no table: every tick is checked block by block
            fused_loop = self._fused_loop(schedule, n, recorder, fused, profile is not None or check_contract > 0)
            start = time.perf_counter()
            if fused_loop is not None:
                k, ended_by = self._run_fused(fused_loop, n, ends, schedule, sample, progress if every else None)
            else:
                for k in range(n + 1):
                    t = t0 + k * h
                    outputs, updates = phases[k % length] if k >= warmup else schedule.due(k)
                    for output, u, y in outputs:
                        output(t, u, y)
                    if not isfinite(total(ones)):
                        if sample is not None:
                            sample(k, t)
                        self._non_finite(k, t)
                    if decimation and k % decimation == 0:
                        sample(k, t)
                    if every and k % every == 0:
                        progress(k, n)
                    if k == n:
                        break
                    for update, u in updates:
                        update(t, u)
                    if ends:
                        k, ended_by = self._end_early(k, ends, schedule, sample)
                        break
        except KeyboardInterrupt as exc:
            k = k if fused_loop is None else fused_loop.loop.k  # the C loop's place, not Python's
            raise Interrupted(
                f"interrupted by the user at t={self.time(max(k, 0)):.6g} s (tick {k})", k, self.time(max(k, 0))
            ) from exc
        except RunError as exc:
            k = k if fused_loop is None else fused_loop.loop.k
            if exc.tick is None:
                exc.tick, exc.time = k, self.time(max(k, 0))
            raise
        except CosimError:
            raise
        except Exception as exc:
            k = k if fused_loop is None else fused_loop.loop.k
            raise RunError(
                f"{type(exc).__name__} at t={self.time(max(k, 0)):.6g} s (tick {k}): {exc}", k, self.time(max(k, 0))
            ) from exc
        finally:
            loop_s = time.perf_counter() - start
            if profile is not None:
                profile.total += loop_s
                profile.ticks += k + 1
            for block in built.blocks:
                try:
                    block.finish()
                except Exception as exc:  # noqa: BLE001 - logged: finishing must not hide the run's own error
                    logger.warning("block %s: finish failed: %s: %s", block.name, type(exc).__name__, exc)
        was_fused = fused_loop is not None
        if ended_by is not None:
            return RunEnd(ticks=k, t_end=self.time(k), ended_by=ended_by, loop_s=loop_s, fused=was_fused)
        return RunEnd(ticks=n, t_end=self.time(n), loop_s=loop_s, fused=was_fused)

    FUSE_BELOW = 0.5  # Python calls per tick: above it, returning from C to Python costs more than it saves

    def _fused_loop(self, schedule: Schedule, n: int, recorder, fused: bool | None, instrumented: bool):
        """The run's :class:`cosim.fused.FusedLoop`, or None for the Python loop.

        Raises
        ------
        InputError
            If ``fused`` is True and the run cannot be fused (instrumented, text signals recorded,
            a schedule too long to tabulate).
        """
        if fused is False:
            return None
        reason = None
        if instrumented:
            reason = "a profiled or contract-checked run calls every block from Python"
        elif schedule.phases is None or schedule.warmup > Schedule.MAX_PHASES:
            reason = "the schedule is too long to tabulate"
        elif recorder is not None and (
            getattr(recorder, "_texts", None) or not hasattr(recorder, "_index") or not hasattr(recorder, "_values")
        ):
            reason = "the recorder samples text signals (or is not a cosim Recorder)"
        if reason is None:
            kernels = [block.kernel() for block in self.built.blocks]
            if fused is None and not any(k is not None for k in kernels):
                return None
            from .fused import FusedLoop

            loop = FusedLoop(self.built, schedule, kernels, self.t0, self.h, n)
            if fused is None and loop.python_ops_per_tick(schedule) >= self.FUSE_BELOW:
                return None
            loop.bind_recorder(recorder)
            return loop
        if fused:
            raise InputError(f"this run cannot be fused: {reason}")
        return None

    def _run_fused(self, loop, n: int, ends: list, schedule: Schedule, sample, progress) -> tuple[int, str | None]:
        """The ticks in the C loop, Python called where it returns; the last tick and why it ended early."""

        try:
            return self._fused_ticks(loop, n, ends, schedule, sample, progress)
        finally:
            loop.finish()

    def _fused_ticks(self, loop, n: int, ends: list, schedule: Schedule, sample, progress) -> tuple[int, str | None]:
        from .fused import RET_CHUNK, RET_FMU, RET_KERNEL, RET_LAST, RET_NONFINITE, RET_PYTHON, RET_TICK, SEGMENT

        state = loop.loop
        k_stop = min(n, SEGMENT - 1)
        while True:
            code = loop.step(k_stop)
            if code == RET_PYTHON:
                loop.call_python()
            elif code == RET_CHUNK:
                loop.flush_chunk()
            elif code == RET_LAST:
                if progress is not None:
                    progress(n, n)
                return n, None
            elif code == RET_TICK:
                return self._end_early(state.k, ends, schedule, sample)
            elif code == RET_NONFINITE:
                t = self.time(state.k)
                if sample is not None:
                    sample(state.k, t)
                self._non_finite(state.k, t)
            elif code == RET_FMU:
                block, status, what = loop.fmu_failure()
                block.native_status(self.time(state.k), status, what)
            elif code == RET_KERNEL:
                raise loop.failed_kernel()
            else:  # the segment's end
                if progress is not None:
                    progress(state.k - 1, n)
                k_stop = min(n, state.k + SEGMENT - 1)
                continue
            if ends:
                state.stop_after_tick = 1

    def _end_early(self, k: int, ends: list[tuple[str, bool]], schedule, sample) -> tuple[int, str]:
        """A block ended the run after tick ``k``'s updates: the last tick and the reason.

        If every block that asked reached the next tick, that tick's outputs
        are computed and recorded as the last row (whatever the decimation,
        as FMPy records an FMU's last step); else the run ends at tick ``k``.
        """
        reason = "; ".join(r for r, _ in ends)
        if not all(reached for _, reached in ends):
            return k, reason
        k += 1
        t = self.time(k)
        outputs, _ = schedule.due(k)
        for output, u, y in outputs:
            output(t, u, y)
        if not np.all(np.isfinite(self.built.memory)):
            self._non_finite(k, t)
        if sample is not None:
            sample(k, t)
        return k, reason

    def _non_finite(self, k: int, t: float) -> None:
        bad = int(np.flatnonzero(~np.isfinite(self.built.memory))[0])
        endpoint = self.built.locate(bad)
        value = self.built.memory[bad]
        block, port = endpoint.split(".", 1)
        raise NonFiniteSignal(
            f"signal {endpoint} became {value} at t={t:.6g} s (tick {k}): block '{block}', port '{port}'", k, t
        )

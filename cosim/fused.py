"""The fused master: the tick loop in C over compiled blocks, Python blocks called in their turn.

A block that provides a compiled kernel (:meth:`cosim.block.Block.kernel`)
and a plant FMU (whose Set/DoStep/Get the loop calls itself) cost no Python
per tick: the loop in ``csrc/cm_loop.c`` runs whole stretches of ticks in one
call, in the same order as :class:`cosim.master.Master`'s Python loop
(outputs in evaluation order, the NaN/inf check, the recorder's sample,
updates). A block without a kernel is called from Python at its firings: the
C loop returns there and goes on after it. The results are bit for bit those
of the Python loop (the same kernels compute, in the same order):
``tests/test_fused.py``.

Writing a compiled block
------------------------
A kernel is a C function ``int64 f(double t, double *memory, double *floats,
int64 *ints)``: ``memory`` is the diagram's signal memory, ``floats`` and
``ints`` two arrays the block owns (its state and parameters, and its ports'
offsets in the memory, :func:`offset_in_memory`). It returns 0, or a code the
run reports as an error of that block. With numba::

    from numba import carray, cfunc
    from cosim.fused import KERNEL_SIGNATURE

    @cfunc(KERNEL_SIGNATURE, cache=True)
    def gain_output(t, memory, floats, ints):
        n, u, y = ints[0], ints[1], ints[2]  # the size and the ports' offsets
        for i in range(n):
            memory[y + i] = floats[0] * memory[u + i]
        return 0

and the block's ``kernel()`` returns ``Kernel(output=gain_output.address,
floats=self._floats, ints=self._ints)`` after ``reset`` (the master asks for
it then, each run). For the fused and the Python loop to agree bit for bit,
the block's own ``output`` and ``update`` should compute through the same
compiled code (a ``numba.njit`` function the cfunc calls too), and its state
must live in ``floats``: the loop never calls the Python methods of a
block whose kernel covers them.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import sys
import sysconfig
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np

from .cache import cache_root
from .errors import CosimError, RunError

KERNEL_SIGNATURE = "int64(float64, CPointer(float64), CPointer(float64), CPointer(int64))"
SOURCES = tuple(Path(__file__).parent / "csrc" / name for name in ("cm_loop.c", "cm_monitor.c"))
SEGMENT = 4096  # ticks per call at most: Ctrl-C and progress are seen within about 0.05 s

OP_KERNEL, OP_PYTHON, OP_FMU = 0, 1, 2
RET_SEGMENT, RET_PYTHON, RET_NONFINITE, RET_CHUNK, RET_FMU, RET_KERNEL, RET_LAST, RET_TICK = range(8)
STAGE_OUTPUTS, STAGE_CHECK, STAGE_UPDATES = range(3)


@dataclass
class Kernel:
    """A block's compiled ``output`` and ``update``: C function addresses over two arrays it owns.

    ``output`` or ``update`` may be None: that method is then called from Python.
    """

    output: int | None = None
    update: int | None = None
    floats: np.ndarray = field(default_factory=lambda: np.zeros(1))
    ints: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))

    def __post_init__(self) -> None:
        for name, dtype in (("floats", np.float64), ("ints", np.int64)):
            array = getattr(self, name)
            if not (isinstance(array, np.ndarray) and array.dtype == dtype and array.flags.c_contiguous):
                raise CosimError(f"Kernel.{name} must be a C-contiguous {np.dtype(dtype)} array")


@dataclass
class FmuCalls:
    """An FMU block's per-tick C calls, for the loop to make itself (:class:`cosim.fmu.FmuBlock`)."""

    version: int
    instance: int
    set: int
    get: int
    step: int
    vr_in: ctypes.Array
    vr_out: ctypes.Array
    values_in: int
    values_out: int
    inputs: int  # address of the inputs in FMU order
    outputs: int
    dt: float
    feedthrough: bool
    flags: int = 0  # fmi3: the three bools doStep writes
    last_time: int = 0


def memory_of(y) -> np.ndarray:
    """The whole signal memory a block's output :class:`~cosim.block.Signals` lie in."""
    return y._flat.base


def offset_in_memory(view: np.ndarray, memory: np.ndarray) -> int:
    """Where a port's view starts in the signal memory, in elements."""
    return (view.__array_interface__["data"][0] - memory.__array_interface__["data"][0]) // memory.itemsize


def kernel_ints(memory: np.ndarray, floats: np.ndarray, *values: int) -> np.ndarray:
    """A kernel's ``ints``: the memory's and the arrays' sizes first (``carray`` needs them), then ``values``.

    ``ints[0]`` is the memory's size, ``ints[1]`` the size of ``floats``, ``ints[2]``
    that of ``ints`` itself; a kernel reads its own values from ``ints[3]`` on.
    """
    return np.array([memory.size, floats.size, 3 + len(values), *values], dtype=np.int64)


class _Fmu(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_int64),
        ("instance", ctypes.c_void_p),
        ("set", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("step", ctypes.c_void_p),
        ("vr_in", ctypes.c_void_p),
        ("vr_out", ctypes.c_void_p),
        ("n_in", ctypes.c_int64),
        ("n_out", ctypes.c_int64),
        ("values_in", ctypes.c_int64),
        ("values_out", ctypes.c_int64),
        ("inputs", ctypes.c_void_p),
        ("outputs", ctypes.c_void_p),
        ("dt", ctypes.c_double),
        ("feedthrough", ctypes.c_int64),
        ("flags", ctypes.c_void_p),
        ("last_time", ctypes.c_void_p),
        ("warnings", ctypes.c_int64),
        ("what", ctypes.c_int64),
    ]


class _Op(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_int64),
        ("fn", ctypes.c_void_p),
        ("floats", ctypes.c_void_p),
        ("ints", ctypes.c_void_p),
        ("fmu", ctypes.c_void_p),
    ]


class _Loop(ctypes.Structure):
    _fields_ = [
        ("t0", ctypes.c_double),
        ("h", ctypes.c_double),
        ("n", ctypes.c_int64),
        ("mem", ctypes.c_void_p),
        ("n_mem", ctypes.c_int64),
        ("warmup", ctypes.c_int64),
        ("length", ctypes.c_int64),
        ("out_start", ctypes.c_void_p),
        ("out_ops", ctypes.c_void_p),
        ("up_start", ctypes.c_void_p),
        ("up_ops", ctypes.c_void_p),
        ("ops", ctypes.c_void_p),
        ("decimation", ctypes.c_int64),
        ("width", ctypes.c_int64),
        ("chunk_rows", ctypes.c_int64),
        ("row", ctypes.c_int64),
        ("index", ctypes.c_void_p),
        ("values", ctypes.c_void_p),
        ("times", ctypes.c_void_p),
        ("ticks", ctypes.c_void_p),
        ("k", ctypes.c_int64),
        ("stage", ctypes.c_int64),
        ("pos", ctypes.c_int64),
        ("op", ctypes.c_int64),
        ("status", ctypes.c_int64),
        ("stop_after_tick", ctypes.c_int64),
    ]


@cache
def library() -> ctypes.CDLL:
    """``csrc``'s loop and audit monitors compiled (once per source, kept in the user cache) and loaded.

    Compiled without fused multiply-adds (``-ffp-contract=off``): the monitors'
    figures are those of the numba code they replaced, bit for bit.

    Raises
    ------
    CosimError
        If no C compiler could build it.
    """
    digest = hashlib.sha256(b"".join(s.read_bytes() for s in SOURCES) + sys.platform.encode()).hexdigest()[:16]
    folder = cache_root() / "loop" / digest
    target = folder / ("cm_loop.dll" if sys.platform == "win32" else "cm_loop.so")
    if not target.exists():
        folder.mkdir(parents=True, exist_ok=True)
        partial = folder / f".cm_loop-{os.getpid()}.so"  # a parallel worker never loads half a library
        compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
        flags = ["-O3", "-ffp-contract=off", "-shared", "-fPIC"]
        command = [compiler, *flags, "-o", str(partial), *map(str, SOURCES)]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise CosimError(f"could not compile {SOURCES[0].parent} with {compiler}: {done.stderr.strip()[-2000:]}")
        os.replace(partial, target)
    lib = ctypes.CDLL(str(target))  # a foreign call releases the GIL: the recorder's writer thread runs meanwhile
    lib.cm_loop_run.restype = ctypes.c_int64
    lib.cm_loop_run.argtypes = [ctypes.POINTER(_Loop), ctypes.c_int64]
    for kernel in (lib.cm_monitor_output, lib.cm_monitor_update):
        kernel.restype, kernel.argtypes = ctypes.c_int64, [ctypes.c_double] + [ctypes.c_void_p] * 3
    return lib


def _address(array: np.ndarray) -> int:
    return array.__array_interface__["data"][0]


class FusedLoop:
    """One run's C loop: its tables built from the schedule and the blocks' kernels.

    Parameters
    ----------
    built
        The diagram.
    schedule
        Its :class:`cosim.master.Schedule` (its tables are read, not changed).
    kernels
        Per block: its :class:`Kernel`, :class:`FmuCalls` or None.
    """

    def __init__(self, built, schedule, kernels: list, t0: float, h: float, n: int):
        self.built = built
        self._keep: list = []  # everything the C struct points at, alive for the run
        self.python: dict[int, tuple] = {}  # op index -> the Python entry (fn, u, y) or (fn, u)
        self._fmus: dict[int, _Fmu] = {}
        self._fmu_blocks: list[tuple[object, _Fmu]] = []
        ops = (_Op * (2 * len(built.blocks)))()
        for b, (block, kernel) in enumerate(zip(built.blocks, kernels, strict=True)):
            u, y = built.inputs[block.name], built.outputs[block.name]
            self._fill(ops, 2 * b, block, kernel, "output", (block.output, u, y))
            self._fill(ops, 2 * b + 1, block, kernel, "update", (block.update, u))
        rows = [schedule.due_blocks(k) for k in range(schedule.warmup)]
        rows += [schedule.due_blocks(schedule.periodic_tick(p)) for p in range(schedule.length)]
        out_start, out_ops = self._csr([[2 * b for b in outs] for outs, _ in rows])
        up_start, up_ops = self._csr([[2 * b + 1 for b in ups] for _, ups in rows])
        self.loop = loop = _Loop()
        loop.t0, loop.h, loop.n = t0, h, n
        memory = built.memory
        loop.mem, loop.n_mem = _address(memory), memory.size
        loop.warmup, loop.length = schedule.warmup, schedule.length
        loop.out_start, loop.out_ops = _address(out_start), _address(out_ops)
        loop.up_start, loop.up_ops = _address(up_start), _address(up_ops)
        loop.ops = ctypes.addressof(ops)
        self.ops_array = ops
        self._keep += [ops, out_start, out_ops, up_start, up_ops, memory]
        self.run_c = library().cm_loop_run
        self.pointer = ctypes.byref(loop)

    def _fill(self, ops, o: int, block, kernel, method: str, entry: tuple) -> None:
        op = ops[o]
        if isinstance(kernel, FmuCalls):
            fmu = self._fmus.get(id(kernel))
            if fmu is None:
                fmu = _Fmu(
                    kernel.version, kernel.instance, kernel.set, kernel.get, kernel.step,
                    ctypes.addressof(kernel.vr_in), ctypes.addressof(kernel.vr_out),
                    len(kernel.vr_in), len(kernel.vr_out), kernel.values_in, kernel.values_out,
                    kernel.inputs, kernel.outputs, kernel.dt, int(kernel.feedthrough), kernel.flags, kernel.last_time,
                )  # fmt: skip
                self._fmus[id(kernel)] = fmu
                self._fmu_blocks.append((block, fmu))
                self._keep += [fmu, kernel]
            op.kind, op.fmu = OP_FMU, ctypes.addressof(fmu)
            return
        address = getattr(kernel, method, None) if isinstance(kernel, Kernel) else None
        if address:
            op.kind, op.fn, op.floats, op.ints = OP_KERNEL, address, _address(kernel.floats), _address(kernel.ints)
            self._keep.append(kernel)
            return
        op.kind = OP_PYTHON
        self.python[o] = entry

    @staticmethod
    def _csr(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
        start = np.zeros(len(rows) + 1, dtype=np.int64)
        start[1:] = np.cumsum([len(r) for r in rows])
        flat = np.array([o for r in rows for o in r] or [0], dtype=np.int64)
        return start, flat

    def python_ops_per_tick(self, schedule) -> float:
        """How many Python calls a tick makes on average (over the schedule's periodic phases)."""
        calls = 0
        for p in range(schedule.length):
            outs, ups = schedule.due_blocks(schedule.periodic_tick(p))
            calls += sum(2 * b in self.python for b in outs) + sum(2 * b + 1 in self.python for b in ups)
        return calls / schedule.length

    def bind_recorder(self, recorder) -> None:
        """Sample ``recorder`` in C: its chunk buffers, row and column indices."""
        loop = self.loop
        self.recorder = recorder
        if recorder is None:
            loop.decimation = 0
            return
        index = np.ascontiguousarray(recorder._index, dtype=np.int64)
        self._keep.append(index)
        loop.decimation, loop.width, loop.chunk_rows = recorder.decimation, index.size, recorder.chunk_rows
        loop.index = _address(index)
        self._point_at_chunk()

    def _point_at_chunk(self) -> None:
        loop, recorder = self.loop, self.recorder
        buffers = (recorder._values, recorder._times, recorder._ticks)
        loop.values, loop.times, loop.ticks = (_address(a) for a in buffers)
        loop.row = recorder._row

    def step(self, k_stop: int) -> int:
        """Run up to tick ``k_stop``'s updates, or until Python is needed; the RET_* code."""
        code = self.run_c(self.pointer, k_stop)
        if self.loop.decimation:
            self.recorder._row = self.loop.row
        return code

    def flush_chunk(self) -> None:
        """The recorder's chunk is full: hand it to its writer, sample on into the other buffer."""
        self.recorder.flush()
        self._point_at_chunk()

    def call_python(self) -> None:
        """Call the Python block whose turn returned the loop."""
        loop = self.loop
        entry = self.python[loop.op]
        t = loop.t0 + loop.k * loop.h
        if loop.stage == STAGE_OUTPUTS:
            entry[0](t, entry[1], entry[2])
        else:
            entry[0](t, entry[1])

    def fmu_failure(self) -> tuple[object, int, int]:
        """The FMU block whose call returned the loop, the status and which call (0 set, 1 get, 2 doStep)."""
        loop = self.loop
        fmu = _Fmu.from_address(self.ops_array[loop.op].fmu)
        return self.built.blocks[loop.op // 2], int(loop.status), int(fmu.what)

    def finish(self) -> None:
        """Hand the warnings the loop counted to their FMU blocks (FmuBlock.warnings)."""
        for block, fmu in self._fmu_blocks:
            block.warnings += fmu.warnings
            fmu.warnings = 0

    def failed_kernel(self) -> RunError:
        """The error of a kernel that returned a nonzero code."""
        loop = self.loop
        block = self.built.blocks[loop.op // 2]
        method = "update" if loop.op % 2 else "output"
        t = loop.t0 + loop.k * loop.h
        return RunError(
            f"block '{block.name}' ({type(block).__name__}): its compiled {method} returned {loop.status} "
            f"at t={t:.6g} s (tick {loop.k})",
            loop.k,
            t,
        )


def detached_signals(block) -> tuple:
    """A kernel block's own little signal memory, for calls outside a diagram (bound once)."""
    from .block import Signals

    pair = block.__dict__.get("_detached")
    if pair is None:
        memory = np.zeros(sum(p.size for p in (*block.inputs, *block.outputs)))
        views, a = [{}, {}], 0
        for side, ports in enumerate((block.inputs, block.outputs)):
            for port in ports:
                views[side][port.name] = memory[a : a + port.size]
                a += port.size
        first_output = sum(p.size for p in block.inputs)
        pair = (Signals(views[0]), Signals(views[1], memory[first_output:]))
        block.bind(*pair)
        block._detached = pair
    return pair


def call_detached(method, block, t: float, u, y=None) -> None:
    """Call a kernel block's ``output`` (``y`` given) or ``update`` on Signals that are not its diagram's.

    A block whose kernel reads its ports at their offsets in one signal memory
    can still be called directly with any :class:`~cosim.block.Signals`: the
    inputs are copied into a memory of its own, the method runs there and the
    outputs the caller's ``y`` names are copied back.
    """
    u_own, y_own = detached_signals(block)
    for name in u_own:
        u_own[name][:] = u[name]
    if y is None:
        method(t, u_own)
        return
    method(t, u_own, y_own)
    for name in y:  # the outputs the caller asked for
        y[name][:] = y_own[name]

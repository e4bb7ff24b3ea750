"""Blocks: the units a diagram is made of, with declared, named, sized ports.

A block fires every ``period`` master ticks starting at tick ``offset``.
When it fires, the master calls ``output(t, u, y)`` (compute outputs from
inputs and state, write them into ``y``; no state change), then, after every
due block has produced its outputs and the recorder has sampled, ``update(t,
u)`` (commit discrete state, or step a continuous block from t to t + dt).
Outputs are held between firings (zero-order hold).

The contract: ``output`` called again with the same inputs writes the same
outputs and leaves the block as it found it. It may only fill the attributes
its class names in ``output_cache``, values it computed for this firing's
``update`` (never the state itself). :mod:`cosim.contract` checks it, and
``cosim run --check-contract`` holds every block of a run to it.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np

from .errors import DiagramError

PowerRole = Literal["effort", "flow"]
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Port:
    """A named, sized port.

    Parameters
    ----------
    name
        Unique among the block's inputs (or outputs). May not start with ``_``.
    size
        Number of scalar elements.
    unit
        SI unit string (e.g. ``"N.m"``); ``""`` means unspecified and matches
        any unit.
    role
        For power ports: ``"effort"`` or ``"flow"``; None otherwise.
    pair
        For an effort port: the name of the flow port of the same block it
        makes a bond with (power ``effort . flow`` into the block's receiving
        side; see ``cosim.audits``).
    initial
        Value an output holds before its block first fires.
    description
        One line for reports and ``cosim fmu info``.
    feedthrough
        For an input of a feedthrough block: False when ``output`` never reads
        it (only ``update`` does), so a wire into it closes no algebraic loop.
    kind
        The value's type: ``"Float64"`` (every block port), or for an FMU's
        port its FMI type (``"Int32"``, ``"UInt8"``, ``"Boolean"``,
        ``"Enumeration"``, ``"Float32"``, ...). The signal memory holds every
        value as a float64 (integers exactly up to 2^53); the FMU block
        converts, checking each value fits, and the log records the type.
        ``"String"`` is text, for any block: a String output is an object
        array beside the memory (``y.mode[0] = "run"``), wired only to String
        inputs.
    """

    name: str
    size: int = 1
    unit: str = ""
    role: PowerRole | None = None
    pair: str | None = None
    initial: float | tuple[float, ...] = 0.0
    description: str = field(default="", compare=False)
    feedthrough: bool = True
    kind: str = "Float64"

    def __post_init__(self) -> None:
        if not self.name or self.name.startswith("_"):
            raise DiagramError(f"invalid port name {self.name!r}")
        if not isinstance(self.size, int) or self.size < 1:
            raise DiagramError(f"port {self.name!r}: size must be a positive integer")
        if self.role not in (None, "effort", "flow"):
            raise DiagramError(f"port {self.name!r}: role must be 'effort', 'flow' or None")
        if self.pair is not None and self.role != "effort":
            raise DiagramError(f"port {self.name!r}: only an effort port names a flow port to pair with")


@dataclass(frozen=True)
class RunContext:
    """What a block learns at the start of a run.

    Attributes
    ----------
    t0
        Start time (s).
    h
        The master's base step (s).
    dt
        This block's firing interval, ``period * h`` (s).
    seed
        The block's random generator, or its seed (the study seed and a
        hash of the block's name, as the master gives it).
    end_run
        ``end_run(reason, reached)`` asks the master to end the run cleanly
        after this tick's updates, e.g. an FMU that ends the simulation on
        purpose. ``reached``: the block's step reached the next tick, so its
        outputs there are valid and the master records them as the last row.
        None outside a master run (a block then raises instead).
    """

    t0: float
    h: float
    dt: float
    seed: np.random.Generator | Sequence[int]
    end_run: Callable[[str, bool], None] | None = None

    @cached_property
    def rng(self) -> np.random.Generator:
        """The block's random generator, made at its first use from ``seed`` (``numpy.random``'s
        import is about 10 ms of a short run's start, and most blocks draw nothing)."""
        seed = self.seed
        return np.random.default_rng(seed) if isinstance(seed, list | tuple) else seed


class Signals:
    """Named views of a block's port values: ``u.force`` or ``u["force"]``.

    The arrays are views into the master's signal memory, created once; a
    block writes its outputs in place (``y.force[:] = ...``). Input views are
    read-only.
    """

    def __init__(self, arrays: dict[str, np.ndarray], flat: np.ndarray | None = None):
        self.__dict__.update(arrays)
        self._names = tuple(arrays)
        self._flat = flat

    def __getitem__(self, name: str) -> np.ndarray:
        return self.__dict__[name]

    def __iter__(self):
        return iter(self._names)

    def __repr__(self) -> str:
        return "Signals(" + ", ".join(f"{n}={self[n]}" for n in self._names) + ")"


class Block:
    """Base class of every block.

    Subclasses declare ``inputs`` and ``outputs`` (class attributes, or set on
    the instance in ``__init__``), set ``feedthrough`` to False when no output
    depends on the current inputs, and override the methods they need.

    Parameters
    ----------
    name
        The block's name in the diagram (a Python identifier: no dots).
    period
        Fires every ``period`` master ticks (>= 1).
    offset
        First firing tick (>= 0).
    """

    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    feedthrough: bool = True
    # Parameters that name a plant's data file (a plant name such as "wam4", or a
    # path to the file): a study's runner resolves them as it resolves the study's
    # plant FMUs (the study's own fmus/ folders first, a path relative to the study)
    # and passes the block the file's absolute path.
    plant_data: tuple[str, ...] = ()
    #: Attributes ``output`` may set: what it computed for this firing's ``update``
    #: (see the module docstring); everything else is state, changed in ``update``.
    output_cache: tuple[str, ...] = ()
    #: True for a block whose outputs never change during a run (a constant
    #: source: no inputs, no state): the master computes them at its first
    #: firing only.
    constant_output: bool = False
    #: True for a block whose outputs sample signals that vary between its
    #: firings (a continuous plant, such as an FMU): an integral of them is
    #: trapezoidal. False: outputs are held from one firing to the next.
    continuous_outputs: bool = False

    def __init__(self, name: str, *, period: int = 1, offset: int = 0):
        if not isinstance(name, str) or not _NAME.match(name):
            raise DiagramError(f"block name {name!r} must be an identifier (letters, digits, _)")
        for label, value, low in (("period", period, 1), ("offset", offset, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise DiagramError(f"block {name}: {label} must be an integer >= {low}, got {value!r}")
        self.name = name
        self.period = period
        self.offset = offset

    # --- life cycle; override as needed ---------------------------------

    def bind(self, u: Signals, y: Signals) -> None:
        """Called once when the diagram is built, with this block's views."""

    def reset(self, ctx: RunContext) -> None:
        """Prepare for a run: restore initial state."""

    def output(self, t: float, u: Signals, y: Signals) -> None:
        """Write the outputs at time ``t`` into ``y``; no state change (only ``output_cache``)."""

    def update(self, t: float, u: Signals) -> None:
        """Commit state from ``t`` to ``t + dt`` with the inputs held at ``t``."""

    @classmethod
    def warm(cls) -> None:
        """Load what a run of this block type loads first (compiled kernels), ahead of any run.

        A sweep's worker server calls it for every registered type before it
        forks the workers (:mod:`cosim.warm`); the default loads nothing.
        """

    def kernel(self):
        """The block's compiled ``output``/``update`` for the fused loop (:class:`cosim.fused.Kernel`), or None.

        Asked after :meth:`reset`, each run. None (the default): the master
        calls the Python methods. See :mod:`cosim.fused` for writing one.
        """
        return None

    def finish(self) -> None:
        """Called after a run, also after a failed one."""

    def close(self) -> None:
        """Release resources for good (files, libraries)."""

    def metadata(self) -> dict[str, Any]:
        """Facts about this block worth recording with the log."""
        return {"type": type(self).__name__, "period": self.period, "offset": self.offset}

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- helpers --------------------------------------------------------

    def input_port(self, name: str) -> Port:
        """The input port called ``name``."""
        return _find(self, self.inputs, name, "input")

    def output_port(self, name: str) -> Port:
        """The output port called ``name``."""
        return _find(self, self.outputs, name, "output")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, period={self.period}, offset={self.offset})"


def _find(block: Block, ports: tuple[Port, ...], name: str, kind: str) -> Port:
    from .errors import closest

    for port in ports:
        if port.name == name:
            return port
    raise DiagramError(f"block '{block.name}' has no {kind} '{name}'" + closest(name, [p.name for p in ports]))

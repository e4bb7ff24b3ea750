"""On-line audit monitors: the integrals and extremes an audit needs, computed as the run goes.

An audit that integrated a power from the log would depend on the logging
rate: a 500 Hz log aliases a plant's torque ripple that a 4 kHz master
resolves, and a violation between two rows would go unseen. So the runner
puts one :class:`AuditMonitor` block into a case's diagram: every master
tick it reads the energy audits' signals from the signal memory and keeps
each audit's running integrals and worst values as outputs, which the log
records like any signal (``audit.<audit>_<figure>``). The audit then reads
their last row: the same verdict at any logging rate.

The monitor reads and never writes anything the loop uses, so adding it
leaves every other signal of the run bit for bit as it was. All audits of a
case are updated by one compiled call per tick (C, ``csrc/cm_monitor.c``), a
few microseconds.

Sign convention as in :mod:`cosim.audits`: ``e . f`` is the power delivered
into the port's receiving side. What each monitor keeps:

- ``balance`` (energy balance): ``residual`` ``(E - E0) - (W - W0) + (D -
  D0)``, its largest magnitude so far ``worst`` at ``worst_time``, the
  energies' ``scale`` (largest change of E, W or D so far) and, when asked,
  the supplied ``work`` recomputed from an effort and a flow (trapezoidal)
  or from an effort and the flow's integral x (``sum e_k (x_k+1 - x_k)``,
  exact for an effort held over each tick) with its largest distance
  ``work_gap`` from ``W - W0``.
- ``power`` (passivity): with ``P = sign e . f`` and the storage S, the
  dissipation inequality over every window, ``int_t1^t2 P >= S(t2) -
  S(t1)``: the implied dissipation ``D = int P - (S - S0)`` never falls.
  Outputs ``supplied`` (``int P``: trapezoidal in P for an effort that
  varies between ticks, a continuous plant's output; ``e_k (f_k + f_k+1) h
  / 2`` for an effort held over each tick), ``dissipation`` (D),
  ``drawdown`` (D's largest fall so far: what the port returned beyond what
  its storage released), its window ``window_start``, ``window_end`` and
  the ``scale`` (largest ``|int P|`` or ``|S - S0|`` so far).
- ``hold`` (interface), at the hold's own rate: over each hold interval k
  the plant receives its supplied work's increment (or ``e_k (x_k+1 -
  x_k)``) while the sampled side books ``e_k f_k h_k``. Outputs
  ``injected`` (the difference, summed), ``received``, ``first_order``
  (what a correct hold injects to first order, ``sum e_k (f_k+1 - f_k) h_k
  / 2``), ``first_order_abs`` (the sum of its magnitudes) and the largest
  ``|injected - first_order|`` so far, ``departure``, at ``departure_time``.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from .block import Block, Port, RunContext, Signals
from .fused import Kernel, kernel_ints, library

MONITOR_BLOCK = "audit"
BALANCE, POWER, HOLD = 0, 1, 2
FIGURES = {
    BALANCE: ("residual", "worst", "worst_time", "scale"),
    POWER: ("supplied", "dissipation", "drawdown", "window_start", "window_end", "scale"),
    HOLD: ("injected", "received", "first_order", "first_order_abs", "departure", "departure_time"),
}
_RECOMPUTED = ("work", "work_gap")
_STATE = 12  # scalar slots of a monitor's state; its last vectors follow


def monitored_signal(audit: str, figure: str) -> str:
    """The recorded signal of an audit's figure: ``audit.<audit>_<figure>``."""
    return f"{MONITOR_BLOCK}.{audit}_{figure}"


@dataclass
class Monitor:
    """One audit's monitor: its kind, the signals it reads (role -> ``block.port``) and its options.

    Roles: ``E``, ``W``, ``D`` (balance, with ``e`` and ``g``, the flow or
    its integral, when it recomputes the work), ``e``, ``f`` (vectors of
    ``size``), ``S0``, ``S1``... (power: signals that sum to the storage),
    ``through`` (hold: ``W`` or ``x``).
    """

    audit: str
    kind: int
    size: int
    signals: dict[str, str]
    sign: float = 1.0
    held: bool = False
    recompute: int = 0  # balance: 0 none, 1 from the flow, 2 from the position
    from_work: bool = False  # hold: the plant's own received work
    period: int = 1
    offset: int = 0
    figures: tuple[str, ...] = field(init=False)

    @property
    def storages(self) -> int:
        """How many signals sum to a power monitor's storage."""
        return sum(1 for role in self.signals if role.startswith("S"))

    def __post_init__(self) -> None:
        self.figures = FIGURES[self.kind] + (_RECOMPUTED if self.kind == BALANCE and self.recompute else ())

    def reads(self) -> list[tuple[str, int]]:
        """The (role, size) of each input, in the order the kernel reads them."""
        n = self.size
        if self.kind == BALANCE:
            return [("E", 1), ("W", 1), ("D", 1)] + ([("e", n), ("g", n)] if self.recompute else [])
        if self.kind == POWER:
            return [("e", n), ("f", n)] + [(f"S{i}", 1) for i in range(self.storages)]
        return [("e", n), ("f", n), ("through", 1 if self.from_work else n)]


class AuditMonitor(Block):
    """The energy audits' monitors of a case, one compiled update of them all per master tick."""

    # output fills the next figures for update to commit, and writes its outputs through _memory
    # (the signal memory the diagram lays out, not state of the block)
    output_cache = ("_next", "_memory", "_floats")

    def __init__(self, monitors: list[Monitor]):
        super().__init__(MONITOR_BLOCK)
        self.monitors = monitors
        inputs, outputs = [], []
        for m in monitors:
            inputs += [Port(f"{m.audit}_{role}", size) for role, size in m.reads()]
            unit = {"worst_time": "s", "window_start": "s", "window_end": "s", "departure_time": "s"}
            outputs += [Port(f"{m.audit}_{name}", 1, unit.get(name, "J")) for name in m.figures]
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)

    def wires(self) -> dict[str, str]:
        """Each input of the block (``audit.<audit>_<role>``) -> the signal it reads."""
        out = {}
        for m in self.monitors:
            for role, _ in m.reads():
                out[f"{MONITOR_BLOCK}.{m.audit}_{role}"] = m.signals[role]
        return out

    def bind(self, u: Signals, y: Signals) -> None:
        memory = y[self.outputs[0].name].base
        start = memory.ctypes.data

        def offset(view: np.ndarray) -> int:
            return (view.__array_interface__["data"][0] - start) // memory.itemsize

        self._memory = memory
        rows = []
        indices: list[int] = []
        for m in self.monitors:
            first_input = len(indices)
            for role, size in m.reads():
                indices += range(offset(u[f"{m.audit}_{role}"]), offset(u[f"{m.audit}_{role}"]) + size)
            out = offset(y[f"{m.audit}_{m.figures[0]}"])
            flags = (int(m.held), m.recompute, int(m.from_work), m.storages)
            rows.append((m.kind, m.size, *flags, m.period, m.offset, first_input, out))
        config = np.array(rows, dtype=np.int64)
        m, width = len(self.monitors), _STATE + 3 * max(m.size for m in self.monitors)
        # The kernel's floats: the tick, the signs, the figures committed and those output computes.
        self._floats = floats = np.zeros(1 + m + 2 * m * width)
        floats[1 : 1 + m] = [mon.sign for mon in self.monitors]
        self._state = floats[1 + m : 1 + m + m * width].reshape(m, width)
        self._next = floats[1 + m + m * width :].reshape(m, width)
        self._ints = kernel_ints(memory, floats, m, width, *config.ravel(), *indices)

    def reset(self, ctx: RunContext) -> None:
        lib = library()
        self._output_c, self._update_c = lib.cm_monitor_output, lib.cm_monitor_update
        # the arrays' addresses, fixed for the run (bind laid them out): a call passes them as they are
        self._pointers = tuple(array.ctypes.data for array in (self._memory, self._floats, self._ints))
        self._floats[0] = 0.0
        self._state[:] = 0.0
        self._next[:] = 0.0

    def output(self, t: float, u: Signals, y: Signals) -> None:
        self._output_c(t, *self._pointers)

    def update(self, t: float, u: Signals) -> None:
        self._update_c(t, *self._pointers)

    def kernel(self) -> Kernel:
        """The compiled output and update for the fused master (:mod:`cosim.fused`)."""
        address = ctypes.cast(self._output_c, ctypes.c_void_p).value, ctypes.cast(self._update_c, ctypes.c_void_p).value
        return Kernel(*address, self._floats, self._ints)

    def metadata(self) -> dict:
        """The block's facts, with each monitor's audit and kind."""
        kinds = {BALANCE: "balance", POWER: "power", HOLD: "hold"}
        return super().metadata() | {"monitors": {m.audit: kinds[m.kind] for m in self.monitors}}

"""The stepping block: a co-simulation or model-exchange FMU as a :class:`~cosim.block.Block`."""

from __future__ import annotations

import ctypes
import logging
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..block import Block, RunContext, Signals
from ..errors import FmuInitError, FmuLoadError, FmuStatusError, InputError, RunError
from ..units import fmu_units
from .exchange import ModelExchange, solver_settings
from .files import FmuFile, open_fmu
from .messages import Fmi2Callbacks, MessageLog, status_name
from .ports import (
    PORT_KINDS,
    Feedthrough,
    PortMap,
    group_ports,
    map_ports,
    model_feedthrough,
    power_ports,
    value_count,
    with_role,
)
from .prototypes import fmpy_class
from .settings import INTEGER_RANGES, resolve_settings

logger = logging.getLogger("cosim.fmu")

# fmi2StatusKind values (fmi2FunctionTypes.h)
_FMI2_LAST_SUCCESSFUL_TIME = 2
_FMI2_TERMINATED = 3

_instance_counter = 0
# FMUs that declare canBeInstantiatedOnlyOncePerProcess, by identifier: the block holding the instance.
_ONLY_INSTANCE: dict[str, tuple[str, int]] = {}  # identifier -> (block name, id(block))


# Each port kind's C function suffix and ctypes type, by FMI version (FMI 2.0 enumerations are Integers,
# FMI 3.0's Int64; fmi2Boolean is an int, fmi3Boolean a bool).
_FMI2_CALLS = {
    "Int32": ("Integer", ctypes.c_int),
    "Enumeration": ("Integer", ctypes.c_int),
    "Boolean": ("Boolean", ctypes.c_int),
}
_FMI3_CTYPES = {
    "Float32": ctypes.c_float,
    "Int8": ctypes.c_int8,
    "UInt8": ctypes.c_uint8,
    "Int16": ctypes.c_int16,
    "UInt16": ctypes.c_uint16,
    "Int32": ctypes.c_int32,
    "UInt32": ctypes.c_uint32,
    "Int64": ctypes.c_int64,
    "UInt64": ctypes.c_uint64,
    "Boolean": ctypes.c_bool,
}
EXACT = 2.0**53  # the largest magnitude the float64 signal memory holds every integer up to


def typed_function(version: int, kind: str) -> tuple[str, type]:
    """``(suffix, ctypes type)`` of the FMI call for a port kind: ``("Integer", c_int)``, ``("UInt8", c_uint8)``."""
    if version == 2:
        return _FMI2_CALLS[kind]
    if kind == "Enumeration":
        return "Int64", ctypes.c_int64
    return kind, _FMI3_CTYPES[kind]


@dataclass(frozen=True)
class TypedCall:
    """A non-Float64 port's bound C call: its typed buffer (``values``) and its signal-memory view."""

    port: str
    kind: str
    fn: Any
    args: tuple
    values: np.ndarray
    view: np.ndarray


def typed_input(call: TypedCall, block: str, t: float) -> np.ndarray:
    """The memory's float64 values for an integer, boolean or Float32 input, checked to fit its type."""
    values = call.view
    if call.kind == "Float32":
        return values
    low, high = (0, 1) if call.kind == "Boolean" else INTEGER_RANGES.get(call.kind, INTEGER_RANGES["Int64"])
    if np.all(values == np.floor(values)) and np.all(values >= low) and np.all(values <= high):
        return values
    raise RunError(
        f"input '{call.port}' of FMU block {block} is {call.kind} ({low}..{high}, whole numbers), "
        f"got {values.tolist()} at t={t:.6g} s",
        time=t,
    )


def typed_output(call: TypedCall, block: str, t: float) -> np.ndarray:
    """A typed output's values as float64, refused where a 64-bit integer is past 2^53 (float64's exact range)."""
    values = call.values
    if call.kind in ("Int64", "UInt64", "Enumeration") and np.any(np.abs(values.astype(float)) > EXACT):
        raise RunError(
            f"output '{call.port}' of FMU block {block} ({call.kind}) is {values.tolist()} at t={t:.6g} s, past "
            "2^53: the signal memory (float64) cannot hold it exactly",
            time=t,
        )
    return values


class FmuBlock(Block):
    """A co-simulation or model-exchange FMU as a block.

    Parameters
    ----------
    name
        Block name.
    fmu
        Path to the ``.fmu`` or an already opened :class:`FmuFile`.
    parameters
        FMU parameter values by variable name (an array port's base name
        takes a list).
    start
        Start values of non-parameter variables (inputs, states).
    period, offset
        Firing in master ticks; the FMU steps ``period * h`` each firing.
    logging
        Ask the FMU for debug messages (errors and warnings always arrive).
    feedthrough
        Override the model structure's answer to whether an output depends on
        an input at the same instant. Without it, the model structure is read
        as FMI defines it: an output without ``dependencies`` depends on
        every input (see :func:`~cosim.fmu.ports.model_feedthrough`).
    interface
        ``"co_simulation"`` (the FMU's own solver steps it) or
        ``"model_exchange"`` (CVode integrates it inside the block, see
        :mod:`cosim.fmu.exchange`); by default co-simulation where the FMU
        offers it.
    solver
        Model exchange only: ``relative_tolerance`` and ``max_step`` (s).

    Raises
    ------
    FmuLoadError, InputError
        For a bad FMU or an unknown variable (with the closest names).
    """

    # The staging buffer a feedthrough FMU's inputs pass through (scaled by a port map) on their way
    # into the FMU in output: filled anew each firing, not state.
    output_cache = ("_in_buffer", "_in_copies")

    continuous_outputs = True  # samples of the model's continuous-time outputs

    def __init__(
        self,
        name: str,
        fmu: Path | str | FmuFile,
        *,
        parameters: dict | None = None,
        start: dict | None = None,
        period: int = 1,
        offset: int = 0,
        logging: bool = False,
        feedthrough: bool | None = None,
        ports: dict | None = None,
        interface: str | None = None,
        solver: dict | None = None,
    ):
        super().__init__(name, period=period, offset=offset)
        self._owns_file = not isinstance(fmu, FmuFile)
        self.file = open_fmu(fmu) if self._owns_file else fmu
        self._logging = bool(logging)
        self.fmu_log = MessageLog(name)
        self.warnings = 0
        md = self.file.model_description
        self.interface = self._choose_interface(interface, solver)
        self._solver_settings = None
        if self.interface == "model_exchange":
            experiment = md.defaultExperiment
            self._solver_settings = solver_settings(solver, experiment.tolerance if experiment else None)
        variables = list(md.modelVariables)
        self.unit_definitions = fmu_units(md)  # its UnitDefinitions: wires to its ports convert by them
        in_ports, in_members = group_ports(variables, "input")
        out_ports, out_members = group_ports(variables, "output")
        roles = power_ports(self.file.unzip_dir / "modelDescription.xml")
        in_ports = [with_role(p, roles) for p in in_ports]
        out_ports = [with_role(p, roles) for p in out_ports]
        self.port_maps: dict[str, PortMap] = {}
        if ports:
            in_ports, out_ports, self.port_maps = map_ports(
                ports, in_ports, out_ports, self.file.path.name, self.unit_definitions
            )
        self.inputs = tuple(in_ports)
        self.outputs = tuple(out_ports)
        self.ignored = [
            v.name for v in variables if v.causality in ("input", "output") and v.type not in PORT_KINDS
        ]  # binaries and clocks do not become ports
        self._in_vars = [v for p, group in zip(in_ports, in_members, strict=True) if p.kind == "Float64" for v in group]
        self._out_vars = [
            v for p, group in zip(out_ports, out_members, strict=True) if p.kind == "Float64" for v in group
        ]
        numeric = ("Float64", "String")  # neither has a typed call: Float64's is one call, String's is text
        self._typed_in = [(p, g) for p, g in zip(self.inputs, in_members, strict=True) if p.kind not in numeric]
        self._typed_out = [(p, g) for p, g in zip(self.outputs, out_members, strict=True) if p.kind not in numeric]
        self._text_in = [(p, [v.valueReference for v in g]) for p, g in zip(self.inputs, in_members, strict=True)
                         if p.kind == "String"]  # fmt: skip
        self._text_out = [(p, [v.valueReference for v in g]) for p, g in zip(self.outputs, out_members, strict=True)
                          if p.kind == "String"]  # fmt: skip
        structure = model_feedthrough(md, [v for group in in_members for v in group])  # every input, typed too
        if feedthrough is not None:
            structure = Feedthrough(bool(feedthrough), f"set by the study (the model structure says: {structure.rule})")
        self.feedthrough_rule = structure
        self.feedthrough = structure.direct
        self._settings = resolve_settings(self.file.variables, parameters or {}, start or {}, self.file.path.name)
        self._slave = None
        self._initialized = False
        self._terminated = False
        self._exchange: ModelExchange | None = None
        self._last_inputs: np.ndarray | None = None
        self._run_ended = False

    def _choose_interface(self, interface: str | None, solver: dict | None) -> str:
        """The interface asked for (or the FMU's default), refused where the FMU does not offer it."""
        offered = self.file.interfaces
        chosen = self.file.default_interface() if interface is None else interface
        if chosen not in offered:
            raise InputError(
                f"interface: '{chosen}' is not offered by FMU {self.file.path.name} (it offers: {', '.join(offered)})"
            )
        if solver and chosen != "model_exchange":
            raise InputError(
                "solver: only a model-exchange FMU block has one (a co-simulation FMU steps with its own solver; "
                'set interface = "model_exchange" if the FMU offers it)'
            )
        return chosen

    # --- set-up (not per tick) --------------------------------------------

    def _instantiate(self) -> None:
        global _instance_counter
        md, file = self.file.model_description, self.file
        info = file.interface_info(self.interface)
        self._identifier = file.identifier_for(self.interface)
        once = bool(info.canBeInstantiatedOnlyOncePerProcess)
        if once and self._identifier in _ONLY_INSTANCE:
            raise FmuLoadError(
                f"FMU {file.path.name} can be instantiated only once per process "
                f"(canBeInstantiatedOnlyOncePerProcess), and block '{_ONLY_INSTANCE[self._identifier][0]}' "
                f"holds its instance: block '{self.name}' cannot have a second one (run it in another "
                "process, e.g. a sweep worker)"
            )
        _instance_counter += 1
        instance_name = f"{self.name}#{_instance_counter}"
        kwargs = dict(
            guid=md.guid,
            unzipDirectory=str(file.unzip_dir),
            modelIdentifier=self._identifier,
            instanceName=instance_name,
        )
        exchange = self.interface == "model_exchange"
        try:
            if file.fmi_version == 2:
                self._slave = fmpy_class(2, exchange)(**kwargs)
                self._fmi2_callbacks = Fmi2Callbacks(self.fmu_log)  # this block's, routed to its log
                self._slave.instantiate(callbacks=self._fmi2_callbacks.functions, loggingOn=self._logging)
            else:
                self._slave = fmpy_class(3, exchange)(**kwargs)
                self._slave.instantiate(loggingOn=self._logging, logMessage=self._fmi3_log)
        except Exception as exc:
            hint = (
                " (the FMU declares needsExecutionTool: the tool it was exported from must be installed here)"
                if info.needsExecutionTool
                else ""
            )
            raise FmuLoadError(
                f"FMU {file.path.name}: could not instantiate: {exc}{hint}" + self.fmu_log.tail()
            ) from exc
        if once:
            _ONLY_INSTANCE[self._identifier] = (self.name, id(self))
        self._bind_calls()

    def _fmi3_log(self, env, status, category, message) -> None:
        self.fmu_log.receive(status, category, message)

    @property
    def messages(self) -> deque[str]:
        """The FMU's last messages, ``[Status] text``."""
        return self.fmu_log.lines

    def _bind_calls(self) -> None:
        """Resolve the per-tick C functions once, from a private handle.

        FMPy's function objects convert every argument through ``argtypes``;
        the hot path instead calls fresh function objects of the same loaded
        library with arguments converted once, which halves the call cost.
        """
        version = self.file.fmi_version
        prefix, kind = ("fmi2", "Real") if version == 2 else ("fmi3", "Float64")
        self._dll = ctypes.CDLL(self._slave.dll._name)  # same library, refcounted
        names = (f"Set{kind}", f"Get{kind}") + (("DoStep",) if self.interface == "co_simulation" else ())
        calls = [getattr(self._dll, f"{prefix}{name}") for name in names]
        for fn in calls:
            fn.restype = ctypes.c_int
        self._set_fn, self._get_fn = calls[:2]
        self._step_fn = calls[2] if len(calls) > 2 else None
        self._comp = ctypes.c_void_p(self._slave.component)
        self._vr_in = (ctypes.c_uint * len(self._in_vars))(*[v.valueReference for v in self._in_vars])
        self._vr_out = (ctypes.c_uint * len(self._out_vars))(*[v.valueReference for v in self._out_vars])
        self._n_in = ctypes.c_size_t(len(self._in_vars))
        self._n_out = ctypes.c_size_t(len(self._out_vars))
        # FMI 3 counts values apart from references: an array's one reference holds all its elements.
        self._values_in = ctypes.c_size_t(sum(value_count(v) for v in self._in_vars))
        self._values_out = ctypes.c_size_t(sum(value_count(v) for v in self._out_vars))
        if version == 2:
            self._terminate_flag = None
            self._step_tail = (ctypes.c_int(1),)
        else:
            # eventHandlingNeeded, terminateSimulation, earlyReturn: side by side, for the fused loop too
            self._step_flags = flags = (ctypes.c_bool * 3)()
            self._terminate_flag = ctypes.c_bool.from_buffer(flags, ctypes.sizeof(ctypes.c_bool))
            self._last_time = ctypes.c_double(0.0)
            self._step_tail = (
                ctypes.c_bool(True),
                *[ctypes.byref(flags, i * ctypes.sizeof(ctypes.c_bool)) for i in range(3)],
                ctypes.byref(self._last_time),
            )

    def bind(self, u: Signals, y: Signals) -> None:
        """Point the FMU's value buffers at the master's signal memory."""
        self._bound = (u, y)
        if self._slave is not None:
            self._bind_buffers()

    def _bind_buffers(self) -> None:
        u, y = self._bound
        version = self.file.fmi_version
        floats = [p for p in self.inputs if p.kind == "Float64"]  # the typed ones have their own calls
        views = [u[p.name] for p in floats]
        # A mapped port's FMU value is (study - offset) / scale (study = scale * FMU + offset).
        inverse = [self._inverse(p.name) for p in floats]
        contiguous = all(a.ctypes.data + a.nbytes == b.ctypes.data for a, b in zip(views, views[1:], strict=False))
        if views and contiguous and all(i is None for i in inverse):
            self._in_copies = []  # the sources already lie in FMU order
            in_address = views[0].ctypes.data
        else:
            self._in_buffer = np.zeros(self._values_in.value)
            in_address = self._in_buffer.ctypes.data
            offsets = np.cumsum([0] + [p.size for p in floats])
            self._in_copies = [
                (self._in_buffer[a:b], v, i)
                for a, b, v, i in zip(offsets[:-1], offsets[1:], views, inverse, strict=True)
            ]
        self._out_scaled = [
            (y[p.name], self.port_maps[p.name].scale, self.port_maps[p.name].offset)
            for p in self.outputs
            if p.name in self.port_maps and (self.port_maps[p.name].scale != 1.0 or self.port_maps[p.name].offset)
        ]
        # Whole argument lists, built once; FMI 3 repeats the value count.
        in_ptr, out_ptr = ctypes.c_void_p(in_address), ctypes.c_void_p(y._flat.ctypes.data)
        self._set_args = (self._comp, self._vr_in, self._n_in, in_ptr) + ((self._values_in,) if version == 3 else ())
        self._get_args = (self._comp, self._vr_out, self._n_out, out_ptr) + (
            (self._values_out,) if version == 3 else ()
        )
        self._typed_gets = [self._typed_call(port, members, "Get", y[port.name]) for port, members in self._typed_out]
        self._typed_sets = [self._typed_call(port, members, "Set", u[port.name]) for port, members in self._typed_in]
        self._has_inputs = bool(self._in_vars) or bool(self._typed_in) or bool(self._text_in)
        self._text_views = ([(u[p.name], vrs, p.name) for p, vrs in self._text_in],
                            [(y[p.name], vrs, p.name) for p, vrs in self._text_out])  # fmt: skip
        self._input_views = [u[p.name] for p in self.inputs]  # model exchange compares them for input events

    def _inverse(self, port: str) -> tuple[float, float] | None:
        """``(1 / scale, offset)`` of a mapped input, None where the study's value is the FMU's."""
        mapping = self.port_maps.get(port)
        if mapping is None or (mapping.scale == 1.0 and not mapping.offset):
            return None
        return 1.0 / mapping.scale, mapping.offset

    def _typed_call(self, port, members: list, direction: str, view: np.ndarray) -> TypedCall:
        """One non-Float64 port's C call (fmi2GetInteger, fmi3SetUInt8, ...) over its own typed buffer."""
        version = self.file.fmi_version
        name, ctype = typed_function(version, port.kind)
        fn = getattr(self._dll, f"fmi{version}{direction}{name}")
        fn.restype = ctypes.c_int
        n, values = len(members), sum(value_count(v) for v in members)
        buffer = (ctype * values)()
        vrs = (ctypes.c_uint * n)(*[v.valueReference for v in members])
        args = (self._comp, vrs, ctypes.c_size_t(n), buffer) + ((ctypes.c_size_t(values),) if version == 3 else ())
        return TypedCall(port.name, port.kind, fn, args, np.ctypeslib.as_array(buffer), view)

    def reset(self, ctx: RunContext) -> None:
        """Instantiate (first run) or reset the FMU, apply settings, initialize."""
        if self._slave is None:
            self._instantiate()
            if hasattr(self, "_bound"):
                self._bind_buffers()
        elif self._initialized:
            self._call_setup(self._slave.reset, "reset")
        self._initialized = self._terminated = False
        self._dt = ctypes.c_double(ctx.dt)
        self._t = ctypes.c_double(ctx.t0)
        self._end_run = ctx.end_run
        self.fmu_log.clear()
        self.warnings = 0
        for var, value in self._settings:
            self._call_setup(
                lambda var=var, value=value: self._setter(var)(
                    [var.valueReference], list(value) if isinstance(value, tuple) else [value]
                ),
                f"setting '{var.name}'",
            )
        if self.file.fmi_version == 2:
            self._call_setup(lambda: self._slave.setupExperiment(startTime=ctx.t0), "setupExperiment")
            self._call_setup(self._slave.enterInitializationMode, "enterInitializationMode")
        else:
            self._call_setup(lambda: self._slave.enterInitializationMode(startTime=ctx.t0), "enterInitializationMode")
        self._call_setup(self._slave.exitInitializationMode, "exitInitializationMode")
        self._initialized = True
        self._run_ended = False
        if self.interface == "model_exchange":
            self._start_exchange(ctx.t0)

    def _start_exchange(self, t0: float) -> None:
        """Model exchange: the initial event iteration and a fresh solver for this run."""
        md = self.file.model_description
        info = md.modelExchange
        self._exchange = ModelExchange(
            self._slave,
            self._dll,
            self.file.fmi_version,
            nx=md.numberOfContinuousStates,
            nz=md.numberOfEventIndicators,
            needs_step_event=bool(
                info.needsCompletedIntegratorStep
                if self.file.fmi_version == 3
                else not info.completedIntegratorStepNotNeeded
            ),
            settings=self._solver_settings,
            name=self.name,
        )
        self._last_inputs = None
        try:
            ended = self._exchange.start(t0)
        except FmuStatusError as exc:
            raise FmuInitError(f"{exc}" + self.fmu_log.tail()) from exc
        except Exception as exc:  # FMPy's FMICallException from an event-mode call
            raise FmuInitError(
                f"FMU {self.name} ({self.file.path.name}) failed at the initial event update: {exc}"
                + self.fmu_log.tail()
            ) from exc
        if ended:
            raise FmuInitError(
                f"FMU {self.name} ({self.file.path.name}) ended the simulation during its initial event update"
                + self.fmu_log.tail()
            )

    def _setter(self, var: Any):
        kind = var.type
        if self.file.fmi_version == 2:
            name = {
                "Real": "setReal",
                "Integer": "setInteger",
                "Enumeration": "setInteger",
                "Boolean": "setBoolean",
                "String": "setString",
            }[kind]
        else:
            name = "setInt64" if kind == "Enumeration" else f"set{kind}"
        return getattr(self._slave, name)

    def _call_setup(self, call, what: str) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            call()
        except FMICallException as exc:
            raise FmuInitError(
                f"FMU {self.name} ({self.file.path.name}) failed at {what}: {exc}" + self.fmu_log.tail()
            ) from exc

    # --- per tick -------------------------------------------------------------

    def _set_inputs(self, t: float) -> None:
        if self._exchange is None:
            self._write_inputs(t)
            return
        # Model exchange: a change of the held inputs is an input event (FMI sets discrete inputs
        # in event mode only, and the solver must restart where its right-hand side jumps).
        current = np.concatenate([view.ravel() for view in self._input_views]) if self._input_views else None
        if current is None or (self._last_inputs is not None and np.array_equal(current, self._last_inputs)):
            return
        self._last_inputs = current
        if self._exchange_call(lambda: self._exchange.event(t, lambda: self._write_inputs(t)), "an input event", t):
            self._ended(t, t)

    def _write_inputs(self, t: float) -> None:
        for dst, src, inverse in self._in_copies:
            if inverse is None:
                dst[:] = src
            else:
                np.multiply(src, inverse[0], out=dst)
                if inverse[1]:  # a unit offset (degC to degF): most maps have none, so one operation
                    dst -= inverse[1] * inverse[0]
        if self._in_vars:
            status = self._set_fn(*self._set_args)
            if status:
                self._status(status, "set inputs", t)
        for call in self._typed_sets:
            call.values[:] = typed_input(call, self.name, t)
            status = call.fn(*call.args)
            if status:
                self._status(status, f"set {call.kind} input '{call.port}'", t)
        for view, vrs, port in self._text_views[0]:
            self._text_call(lambda view=view, vrs=vrs: self._slave.setString(vrs, list(view)), port, "set", t)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        """Read the FMU's outputs at ``t`` straight into the signal memory.

        A feedthrough FMU is given its inputs at ``t`` first; its sources have
        already fired this tick, so those inputs also hold for the step.
        """
        if self.feedthrough and self._has_inputs:
            self._set_inputs(t)
        if self._out_vars:
            status = self._get_fn(*self._get_args)
            if status:
                self._status(status, "get outputs", t)
        for values, scale, offset in self._out_scaled:
            values *= scale
            if offset:
                values += offset
        for call in self._typed_gets:
            status = call.fn(*call.args)
            if status:
                self._status(status, f"get {call.kind} output '{call.port}'", t)
            call.view[:] = typed_output(call, self.name, t)
        for view, vrs, port in self._text_views[1]:
            texts = self._text_call(lambda vrs=vrs: self._slave.getString(vrs), port, "get", t)
            view[:] = [text.decode("utf-8") if isinstance(text, bytes) else text for text in texts]

    def update(self, t: float, u: Signals) -> None:
        """Set the held inputs and step the FMU from ``t`` to ``t + period*h``.

        A model-exchange FMU is integrated over the period instead (:meth:`ModelExchange.advance`).
        """
        if self._run_ended:
            return  # the FMU ended the simulation in this tick's output (an input event)
        if self._has_inputs and not self.feedthrough:
            self._set_inputs(t)
            if self._run_ended:
                return
        if self._exchange is not None:
            t_end = t + self._dt.value
            reached = self._exchange_call(lambda: self._exchange.advance(t, t_end), "integration", t)
            if reached is not None:
                self._ended(t, reached)
            return
        self._t.value = t  # one ctypes double, reused: no allocation per step
        self._stepped(t, self._step_fn(self._comp, self._t, self._dt, *self._step_tail))

    def _stepped(self, t: float, status: int) -> None:
        """What doStep from ``t`` returned: an error, the FMU ending the simulation, or nothing to do."""
        if status == 2 and self.file.fmi_version == 2 and self._fmi2_terminated():
            self._ended(t, self._fmi2_last_successful_time(t))
        elif status:
            self._status(status, "doStep", t)
        elif self._terminate_flag is not None and self._terminate_flag.value:
            self._ended(t, self._last_time.value)

    def kernel(self):
        """The per-tick C calls for the fused loop (:class:`cosim.fused.FmuCalls`), or None.

        A co-simulation FMU whose ports are all Float64, with no port maps and
        its inputs already in FMU order in the memory, is stepped by the loop
        itself: the same three calls as :meth:`output` and :meth:`update`.
        """
        from ..fused import FmuCalls

        plain = (
            self._exchange is None
            and self._step_fn is not None
            and not self._in_copies
            and not self._out_scaled
            and not self._typed_gets
            and not self._typed_sets
            and not any(self._text_views)
            and not self._run_ended
        )
        if not plain:
            return None
        v3 = self.file.fmi_version == 3

        def address(fn) -> int:
            return ctypes.cast(fn, ctypes.c_void_p).value

        return FmuCalls(
            version=self.file.fmi_version,
            instance=self._comp.value,
            set=address(self._set_fn),
            get=address(self._get_fn),
            step=address(self._step_fn),
            vr_in=self._vr_in,
            vr_out=self._vr_out,
            values_in=self._values_in.value,
            values_out=self._values_out.value,
            inputs=self._set_args[3].value or 0,
            outputs=self._get_args[3].value or 0,
            dt=self._dt.value,
            feedthrough=bool(self.feedthrough),
            flags=ctypes.addressof(self._step_flags) if v3 else 0,
            last_time=ctypes.addressof(self._last_time) if v3 else 0,
        )

    def native_status(self, t: float, status: int, what: int) -> None:
        """A call the fused loop made returned ``status``: reported as :meth:`output` and :meth:`update` do.

        ``what``: 0 set inputs, 1 get outputs, 2 doStep (``status`` -1: it
        returned OK and the FMU ended the simulation).
        """
        if what == 2:
            self._stepped(t, 0 if status == -1 else status)
        else:
            self._status(status, "set inputs" if what == 0 else "get outputs", t)

    def _fmi2_terminated(self) -> bool:
        """After fmi2Discard from doStep: whether the FMU ended the simulation (fmi2Terminated)."""
        from fmpy.fmi1 import FMICallException

        try:
            return bool(self._slave.getBooleanStatus(_FMI2_TERMINATED))
        except FMICallException:
            return False  # the FMU does not say: a plain discard, an error below

    def _fmi2_last_successful_time(self, t: float) -> float:
        """fmi2LastSuccessfulTime, or the step's start if the FMU does not say (then its row is not kept)."""
        from fmpy.fmi1 import FMICallException

        try:
            return float(self._slave.getRealStatus(_FMI2_LAST_SUCCESSFUL_TIME))
        except FMICallException:
            return t

    def _ended(self, t: float, reached_time: float) -> None:
        """The FMU ended the simulation on purpose in its step from ``t``: end the run cleanly.

        FMI 2.0 section 4.2.2 (doStep's fmi2Discard with fmi2Terminated) and FMI 3.0
        section 4.2.4 (terminateSimulation): the FMU is valid up to its last
        successful time; it must not be stepped again.
        """
        step_end = t + self._dt.value
        reached = abs(reached_time - step_end) <= 1e-9 * (1.0 + abs(step_end))
        said = self.fmu_log.lines[-1] if self.fmu_log.lines else "no reason given"
        reason = f"FMU {self.name} ended the simulation at t={reached_time:.6g} s ({said})"
        self._run_ended = True
        if self._end_run is None:
            raise FmuStatusError(reason + self.fmu_log.tail(), time=t)
        self._end_run(reason, reached)

    def _text_call(self, call, port: str, direction: str, t: float):
        """An FMU's String get or set through FMPy (text is not on the per-tick fast path)."""
        from fmpy.fmi1 import FMICallException

        try:
            return call()
        except FMICallException as exc:
            raise FmuStatusError(
                f"FMU {self.name}: {direction} String {'input' if direction == 'set' else 'output'} '{port}' "
                f"failed at t={t:.6g} s: {exc}" + self.fmu_log.tail(),
                time=t,
            ) from exc
        except (UnicodeError, AttributeError, TypeError) as exc:
            raise RunError(f"FMU {self.name}: String port '{port}' at t={t:.6g} s: {exc}", time=t) from exc

    def _exchange_call(self, call, what: str, t: float):
        """A model-exchange step, with FMPy's call errors (event mode, discrete updates) as run errors."""
        from fmpy.fmi1 import FMICallException

        try:
            return call()
        except FMICallException as exc:
            raise FmuStatusError(
                f"FMU {self.name} failed in {what} at t={t:.6g} s: {exc}" + self.fmu_log.tail(), time=t
            ) from exc
        except FmuStatusError as exc:
            raise FmuStatusError(str(exc) + self.fmu_log.tail(), time=exc.time) from exc

    def _status(self, status: int, what: str, t: float) -> None:
        if status == 1:
            self.warnings += 1
            return  # the FMU's message was logged as a warning on arrival
        raise FmuStatusError(
            f"FMU {self.name} returned {status_name(status)} from {what} at t={t:.6g} s" + self.fmu_log.tail(), time=t
        )

    # --- life cycle -----------------------------------------------------------

    def finish(self) -> None:
        """Terminate the FMU instance (it is reset on the next run)."""
        if self._slave is not None and self._initialized and not self._terminated:
            self._terminated = True
            try:
                self._slave.terminate()
            except Exception as exc:  # noqa: BLE001 - report, do not mask the run's outcome
                logger.warning("FMU %s: terminate failed: %s", self.name, exc)

    def close(self) -> None:
        """Free the instance and the library; remove the extracted files."""
        slave, self._slave = self._slave, None
        if slave is not None:
            from fmpy import freeLibrary

            identifier = getattr(self, "_identifier", self.file.identifier)
            if _ONLY_INSTANCE.get(identifier, (None, None))[1] == id(self):
                del _ONLY_INSTANCE[identifier]
            self._exchange = None
            try:
                if getattr(slave, "component", None):
                    slave.freeInstance()  # frees the instance and FMPy's library handle
                else:
                    slave.freeLibrary()  # instantiation had failed
            finally:
                dll = self.__dict__.pop("_dll", None)
                if dll is not None:
                    freeLibrary(dll._handle)  # our second reference to the library
        if self._owns_file:
            self.file.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def metadata(self) -> dict[str, Any]:
        """FMU file name, hash, FMI version and the settings applied."""
        return {
            **super().metadata(),
            "fmu": str(self.file.path),
            "fmu_sha256": self.file.sha256,
            "fmi_version": self.file.fmi_version,
            "interface": self.interface,
            **(
                {"solver": {"name": "CVode (FMPy)", **vars(self._solver_settings)}}
                if self._solver_settings is not None
                else {}
            ),
            "settings": {var.name: value for var, value in self._settings},
        }

"""The FMPy bridge: FMI 2.0 and 3.0 co-simulation FMUs as blocks.

:func:`open_fmu` checks an FMU file before anything runs (a zip, safe entry
paths, a valid model description, co-simulation, a binary for this
platform). :class:`FmuBlock` exposes the FMU's Float64 inputs and outputs as
ports (``q[1]``...``q[4]`` become one port ``q`` of size 4), sets parameters
and start values from the study, and steps the FMU. Value references are
resolved once; the per-tick path calls the FMU's C functions through FMPy's
loaded library with preallocated buffers that alias the master's signal
memory, so no value is copied in Python when ports are contiguous. Every
status is checked: Warning is logged, Discard/Error/Fatal raise with the
FMU's own log messages. The FMI version is handled here and nowhere else.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import math
import re
import shutil
import tempfile
import weakref
import zipfile
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from .block import Block, Port, RunContext, Signals
from .errors import FmuInitError, FmuLoadError, FmuStatusError, InputError, closest

log = logging.getLogger("cosim.fmu")

_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
_REAL_TYPES = ("Real", "Float64")
MAX_LOGGED_WARNINGS = 20  # per run; a warning on every tick must not flood the terminal
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class FmuFile:
    """An FMU that passed the pre-run checks, extracted to a private folder.

    Attributes
    ----------
    path
        The ``.fmu`` file.
    sha256
        Its hash, for the log's metadata.
    model_description
        FMPy's parsed model description.
    unzip_dir
        Where it was extracted (removed by :meth:`close`).
    fmi_version
        2 or 3.
    """

    path: Path
    sha256: str
    model_description: Any
    unzip_dir: Path
    fmi_version: int

    @property
    def identifier(self) -> str:
        """The co-simulation model identifier."""
        return self.model_description.coSimulation.modelIdentifier

    @property
    def variables(self) -> dict[str, Any]:
        """Model variables by name."""
        return {v.name: v for v in self.model_description.modelVariables}

    def close(self) -> None:
        """Remove the extracted files."""
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


def binary_platform(fmi_version: int) -> str:
    """The ``binaries/`` folder name for this machine."""
    import fmpy

    return fmpy.platform if fmi_version == 2 else fmpy.platform_tuple


def _safe_members(zf: zipfile.ZipFile, path: Path) -> list[zipfile.ZipInfo]:
    members = zf.infolist()
    for info in members:
        name = info.filename
        parts = PurePosixPath(name).parts
        if (name.startswith(("/", "\\")) or "\\" in name or ":" in name or ".." in parts):
            raise FmuLoadError(f"{path}: zip entry '{name}' would be extracted outside the "
                               "extraction folder; refusing to extract this FMU")
    return members


def open_fmu(path: Path | str) -> FmuFile:
    """Check and extract an FMU.

    Parameters
    ----------
    path
        The ``.fmu`` file.

    Returns
    -------
    FmuFile

    Raises
    ------
    FmuLoadError
        For a missing file, a file that is not a zip, an unsafe entry path, a
        missing or invalid model description, an FMU that is not
        co-simulation FMI 2.0/3.0, or one without a binary for this platform.
    """
    from fmpy import read_model_description

    path = Path(path)
    if not path.exists():
        raise FmuLoadError(f"FMU not found: {path}")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise FmuLoadError(f"{path} is not an FMU: it is not a zip archive")
    unzip_dir = Path(tempfile.mkdtemp(prefix=f"cosim-{path.stem}-"))
    try:
        with zipfile.ZipFile(path) as zf:
            members = _safe_members(zf, path)
            if "modelDescription.xml" not in zf.namelist():
                raise FmuLoadError(f"{path}: the archive has no modelDescription.xml")
            zf.extractall(unzip_dir, members)
        try:
            md = read_model_description(str(unzip_dir), validate=True)
        except Exception as exc:  # FMPy raises several types for a bad XML
            raise FmuLoadError(f"{path}: invalid modelDescription.xml: {exc}") from exc
        version = {"2.0": 2}.get(md.fmiVersion, 3 if str(md.fmiVersion).startswith("3.") else 0)
        if not version:
            raise FmuLoadError(f"{path}: FMI version {md.fmiVersion} is not supported (2.0 or 3.0)")
        if md.coSimulation is None:
            raise FmuLoadError(f"{path}: not a co-simulation FMU (model exchange only)")
        _check_binary(path, unzip_dir, version, md.coSimulation.modelIdentifier)
        return FmuFile(path, sha256_file(path), md, unzip_dir, version)
    except BaseException:
        shutil.rmtree(unzip_dir, ignore_errors=True)
        raise


def _check_binary(path: Path, unzip_dir: Path, version: int, identifier: str) -> None:
    import fmpy

    platform = binary_platform(version)
    library = unzip_dir / "binaries" / platform / (identifier + fmpy.sharedLibraryExtension)
    if library.is_file():
        return
    present = sorted(p.name for p in (unzip_dir / "binaries").glob("*") if p.is_dir())
    have = ", ".join(present) if present else "none"
    raise FmuLoadError(f"{path}: no binary for this platform ({platform}/{library.name}); "
                       f"the FMU has binaries for: {have}. Rebuild it from its sources for {platform}.")


# --- ports from variables ----------------------------------------------------


def _unit(var: Any) -> str:
    if getattr(var, "unit", None):
        return var.unit
    declared = getattr(var, "declaredType", None)
    return getattr(declared, "unit", None) or ""


def group_ports(variables: list[Any], causality: str) -> tuple[list[Port], list[list[Any]]]:
    """Group an FMU's Float64 variables of one causality into ports.

    ``q[1]``...``q[n]`` become one port ``q`` of size n; other names stay
    scalar ports.

    Returns
    -------
    ports, members
        The ports and, for each, its variables in element order.

    Raises
    ------
    FmuLoadError
        If array elements are not numbered 1..n or differ in unit.
    """
    groups: dict[str, list[tuple[int, Any]]] = {}
    for var in variables:
        if var.causality != causality or var.type not in _REAL_TYPES:
            continue
        if getattr(var, "dimensions", None):
            raise FmuLoadError(f"{causality} '{var.name}' is an FMI 3 array variable; array variables "
                               f"are not supported yet (scalars named '{var.name}[1]', ... are)")
        match = _ELEMENT.match(var.name)
        base, index = (match["base"], int(match["index"])) if match else (var.name, 0)
        groups.setdefault(base, []).append((index, var))
    ports, members = [], []
    for base, items in groups.items():
        items.sort(key=lambda item: item[0])
        indices = [i for i, _ in items]
        if indices != [0] and indices != list(range(1, len(items) + 1)):
            raise FmuLoadError(f"variables of port '{base}' are not numbered 1..{len(items)}: {indices}")
        units = {_unit(v) for _, v in items}
        if len(units) > 1:
            raise FmuLoadError(f"elements of port '{base}' have different units: {sorted(units)}")
        ports.append(Port(base, size=len(items), unit=units.pop(),
                          description=items[0][1].description or ""))
        members.append([v for _, v in items])
    return ports, members


def power_ports(model_description: Path) -> dict[str, tuple[str, str | None]]:
    """Power-port roles and pairs from the FMU's vendor annotations, by port name.

    The project's builder writes them (FMI 2 ``VendorAnnotations/Tool``, FMI 3
    ``Annotations/Annotation``, both named ``adaptive-cosim``); an FMU without
    them simply has no power ports.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(model_description).getroot()
    except (ET.ParseError, OSError):
        return {}
    out = {}
    for holder in root.iter("PowerPorts"):
        for port in holder.iter("PowerPort"):
            if port.get("name") and port.get("role") in ("effort", "flow"):
                out[port.get("name")] = (port.get("role"), port.get("pair"))
    return out


def _with_role(port: Port, roles: dict[str, tuple[str, str | None]]) -> Port:
    if port.name not in roles:
        return port
    from dataclasses import replace

    role, pair = roles[port.name]
    return replace(port, role=role, pair=pair)


# --- the log callback --------------------------------------------------------

# FMI 2 loggers are variadic and go through FMPy's native formatting proxy,
# which is installed once per callback struct; one dispatcher routes every
# message to its block by instance name.
_BLOCKS_BY_INSTANCE: weakref.WeakValueDictionary[str, FmuBlock] = weakref.WeakValueDictionary()


def _fmi2_dispatch(env, instance_name, status, category, message) -> None:
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    block = _BLOCKS_BY_INSTANCE.get(name)
    if block is not None:
        block._receive(status, category, message)


_FMI2_CALLBACKS = None


def _fmi2_callbacks():
    global _FMI2_CALLBACKS
    if _FMI2_CALLBACKS is None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        _FMI2_CALLBACKS = callbacks
    return _FMI2_CALLBACKS


# --- port mapping: a study's names for another FMU's variables ----------------

# Factors f with (value in the second unit) = f * (value in the first).
UNIT_FACTORS = {
    ("deg", "rad"): math.pi / 180.0, ("deg/s", "rad/s"): math.pi / 180.0, ("deg/s2", "rad/s2"): math.pi / 180.0,
    ("rpm", "rad/s"): 2.0 * math.pi / 60.0, ("mm", "m"): 1e-3, ("cm", "m"): 1e-2, ("mm/s", "m/s"): 1e-3,
    ("N.mm", "N.m"): 1e-3, ("mN.m", "N.m"): 1e-3, ("kN", "N"): 1e3, ("g", "kg"): 1e-3, ("kJ", "J"): 1e3,
    ("mrad", "rad"): 1e-3, ("kW", "W"): 1e3,
}


def unit_factor(unit_from: str, unit_to: str) -> float | None:
    """``f`` with value[unit_to] = f * value[unit_from]; None if the units are not convertible."""
    if unit_from == unit_to or not unit_from or not unit_to:
        return 1.0
    if (unit_from, unit_to) in UNIT_FACTORS:
        return UNIT_FACTORS[(unit_from, unit_to)]
    if (unit_to, unit_from) in UNIT_FACTORS:
        return 1.0 / UNIT_FACTORS[(unit_to, unit_from)]
    return None


@dataclass(frozen=True)
class PortMap:
    """One study port mapped onto an FMU port: ``study value = scale * FMU value``."""

    name: str          # the study's port name
    variable: str      # the FMU's port (variable base name)
    scale: float       # gain times the unit factor
    unit: str          # the study's unit


def parse_port_maps(ports: dict, fmu_name: str) -> list[tuple[str, str, float, str | None]]:
    """``(study name, FMU variable, gain, unit)`` from a study's ``ports`` table, checked."""
    out = []
    for name, spec in ports.items():
        if isinstance(spec, str):
            spec = {"variable": spec}
        if not isinstance(spec, dict) or "variable" not in spec:
            raise InputError(f"ports.{name} of FMU {fmu_name}: expected a variable name or "
                             "{ variable = ..., gain = ..., unit = ... }")
        unknown = set(spec) - {"variable", "gain", "unit"}
        if unknown:
            raise InputError(f"ports.{name}: unknown keys {sorted(unknown)} (expected variable, gain, unit)")
        gain = spec.get("gain", 1.0)
        if isinstance(gain, bool) or not isinstance(gain, int | float) or gain == 0 or not math.isfinite(gain):
            raise InputError(f"ports.{name}.gain: expected a finite non-zero number, got {gain!r}")
        out.append((name, str(spec["variable"]), float(gain), spec.get("unit")))
    return out


# --- the block ---------------------------------------------------------------

_instance_counter = 0


class FmuBlock(Block):
    """A co-simulation FMU as a block.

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
        an input at the same instant. Without dependency information
        co-simulation outputs are taken to depend on the state only.

    Raises
    ------
    FmuLoadError, InputError
        For a bad FMU or an unknown variable (with the closest names).
    """

    def __init__(self, name: str, fmu: Path | str | FmuFile, *, parameters: dict | None = None,
                 start: dict | None = None, period: int = 1, offset: int = 0,
                 logging: bool = False, feedthrough: bool | None = None, ports: dict | None = None):
        super().__init__(name, period=period, offset=offset)
        self._owns_file = not isinstance(fmu, FmuFile)
        self.file = open_fmu(fmu) if self._owns_file else fmu
        self._logging = bool(logging)
        self.messages: deque[str] = deque(maxlen=100)
        self.warnings = 0
        self._warnings_logged = 0
        md = self.file.model_description
        variables = list(md.modelVariables)
        in_ports, in_members = group_ports(variables, "input")
        out_ports, out_members = group_ports(variables, "output")
        roles = power_ports(self.file.unzip_dir / "modelDescription.xml")
        in_ports = [_with_role(p, roles) for p in in_ports]
        out_ports = [_with_role(p, roles) for p in out_ports]
        self.port_maps: dict[str, PortMap] = {}
        if ports:
            in_ports, out_ports = self._map_ports(ports, in_ports, out_ports)
        self.inputs = tuple(in_ports)
        self.outputs = tuple(out_ports)
        self.ignored = [v.name for v in variables if v.causality in ("input", "output")
                        and v.type not in _REAL_TYPES]  # only Float64 signals become ports
        self._in_vars = [v for group in in_members for v in group]
        self._out_vars = [v for group in out_members for v in group]
        self.feedthrough = self._model_feedthrough(md) if feedthrough is None else bool(feedthrough)
        self._settings = self._resolve_settings(parameters or {}, start or {})
        self._slave = None
        self._initialized = False
        self._terminated = False

    # --- set-up (not per tick) --------------------------------------------

    def _map_ports(self, ports: dict, in_ports: list[Port], out_ports: list[Port]) -> tuple[list, list]:
        """Rename FMU ports to the study's names, with their gain and unit conversion."""
        fmu_name = self.file.path.name
        by_name = {p.name: p for p in (*in_ports, *out_ports)}
        renamed: dict[str, str] = {}
        for name, variable, gain, unit in parse_port_maps(ports, fmu_name):
            if variable not in by_name:
                raise InputError(f"ports.{name}: FMU {fmu_name} has no input or output '{variable}'"
                                 + closest(variable, list(by_name)))
            if variable in renamed.values():
                raise InputError(f"ports.{name}: FMU variable '{variable}' is already mapped")
            port = by_name[variable]
            factor = unit_factor(port.unit, unit) if unit is not None else 1.0
            if factor is None:
                raise InputError(f"ports.{name}: FMU {fmu_name}'s '{variable}' is in '{port.unit}', which does "
                                 f"not convert to '{unit}' (convertible: {sorted({a for a, _ in UNIT_FACTORS})})")
            renamed[name] = variable
            self.port_maps[name] = PortMap(name, variable, gain * factor, unit if unit is not None else port.unit)
        taken = set(by_name) - set(renamed.values())
        clash = taken & set(renamed)
        if clash:
            raise InputError(f"ports: {sorted(clash)} already name other ports of FMU {fmu_name}")
        back = {v: k for k, v in renamed.items()}

        def rename(port: Port) -> Port:
            if port.name not in back:
                return replace(port, pair=back.get(port.pair, port.pair)) if port.pair else port
            mapping = self.port_maps[back[port.name]]
            return replace(port, name=mapping.name, unit=mapping.unit, pair=back.get(port.pair, port.pair),
                           description=(port.description + f" (FMU variable '{port.name}')").strip())
        return [rename(p) for p in in_ports], [rename(p) for p in out_ports]

    def _model_feedthrough(self, md: Any) -> bool:
        inputs = {id(v) for v in self._in_vars}
        return any(any(id(d) in inputs for d in (u.dependencies or [])) for u in md.outputs)

    def _resolve_settings(self, parameters: dict, start: dict) -> list[tuple[Any, Any]]:
        variables = self.file.variables
        arrays: dict[str, list[str]] = {}
        for vname in variables:
            match = _ELEMENT.match(vname)
            if match:
                arrays.setdefault(match["base"], []).append(vname)
        settings = []
        for table, want_parameter in ((parameters, True), (start, False)):
            label = "parameter" if want_parameter else "start value"
            for key, value in table.items():
                if key in variables:
                    names, values = [key], [value]
                elif key in arrays:
                    names = sorted(arrays[key], key=lambda n: int(_ELEMENT.match(n)["index"]))
                    if not isinstance(value, (list, tuple)) or len(value) != len(names):
                        raise InputError(f"{label} '{key}' of FMU {self.file.path.name} is an array "
                                         f"of {len(names)}: give a list of {len(names)} values")
                    values = list(value)
                else:
                    raise InputError(f"FMU {self.file.path.name} has no variable '{key}'"
                                     + closest(key, [*variables, *arrays]))
                for vname, v in zip(names, values, strict=True):
                    var = variables[vname]
                    is_parameter = var.causality == "parameter"
                    if is_parameter != want_parameter or var.variability == "constant":
                        kind = "a parameter" if is_parameter else f"a variable of causality {var.causality}"
                        raise InputError(f"'{vname}' of FMU {self.file.path.name} is {kind}; "
                                         + ("set it under parameters" if is_parameter
                                            else "it cannot be set as a parameter"))
                    settings.append((var, _checked_value(var, v, self.file.path.name)))
        return settings

    def _instantiate(self) -> None:
        global _instance_counter
        md, file = self.file.model_description, self.file
        _instance_counter += 1
        instance_name = f"{self.name}#{_instance_counter}"
        kwargs = dict(guid=md.guid, unzipDirectory=str(file.unzip_dir),
                      modelIdentifier=file.identifier, instanceName=instance_name)
        try:
            if file.fmi_version == 2:
                from fmpy.fmi2 import FMU2Slave

                self._slave = FMU2Slave(**kwargs)
                _BLOCKS_BY_INSTANCE[instance_name] = self
                self._slave.instantiate(callbacks=_fmi2_callbacks(), loggingOn=self._logging)
            else:
                from fmpy.fmi3 import FMU3Slave

                self._slave = FMU3Slave(**kwargs)
                self._slave.instantiate(loggingOn=self._logging, logMessage=self._fmi3_log)
        except Exception as exc:
            raise FmuLoadError(f"FMU {file.path.name}: could not instantiate: {exc}"
                               + self._log_tail()) from exc
        self._bind_calls()

    def _fmi3_log(self, env, status, category, message) -> None:
        self._receive(status, category, message)

    def _receive(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.messages.append(f"[{label}] {text}")
        if status == 1:
            self._warnings_logged += 1
            if self._warnings_logged <= MAX_LOGGED_WARNINGS:
                log.warning("FMU %s: %s", self.name, text)
            if self._warnings_logged == MAX_LOGGED_WARNINGS:
                log.warning("FMU %s: further warnings this run are counted, not printed", self.name)
        elif status >= 2:
            log.error("FMU %s: %s", self.name, text)
        else:
            log.debug("FMU %s: %s", self.name, text)

    def _bind_calls(self) -> None:
        """Resolve the per-tick C functions once, from a private handle.

        FMPy's function objects convert every argument through ``argtypes``;
        the hot path instead calls fresh function objects of the same loaded
        library with arguments converted once, which halves the call cost.
        """
        version = self.file.fmi_version
        prefix, kind = ("fmi2", "Real") if version == 2 else ("fmi3", "Float64")
        self._dll = ctypes.CDLL(self._slave.dll._name)  # same library, refcounted
        self._set_fn, self._get_fn, self._step_fn = (
            getattr(self._dll, f"{prefix}{name}") for name in (f"Set{kind}", f"Get{kind}", "DoStep"))
        for fn in (self._set_fn, self._get_fn, self._step_fn):
            fn.restype = ctypes.c_int
        self._comp = ctypes.c_void_p(self._slave.component)
        self._vr_in = (ctypes.c_uint * len(self._in_vars))(*[v.valueReference for v in self._in_vars])
        self._vr_out = (ctypes.c_uint * len(self._out_vars))(*[v.valueReference for v in self._out_vars])
        self._n_in = ctypes.c_size_t(len(self._in_vars))
        self._n_out = ctypes.c_size_t(len(self._out_vars))
        if version == 2:
            self._terminate_flag = None
            self._step_tail = (ctypes.c_int(1),)
        else:
            flags = [ctypes.c_bool(False) for _ in range(3)]
            self._terminate_flag = flags[1]
            self._last_time = ctypes.c_double(0.0)
            self._step_tail = (ctypes.c_bool(True), *[ctypes.byref(f) for f in flags],
                               ctypes.byref(self._last_time))

    def bind(self, u: Signals, y: Signals) -> None:
        """Point the FMU's value buffers at the master's signal memory."""
        self._bound = (u, y)
        if self._slave is not None:
            self._bind_buffers()

    def _bind_buffers(self) -> None:
        u, y = self._bound
        version = self.file.fmi_version
        views = [u[p.name] for p in self.inputs]
        # A mapped port's FMU value is the study's value over its scale (study = scale * FMU).
        inverse = [1.0 / self.port_maps[p.name].scale if p.name in self.port_maps else None for p in self.inputs]
        contiguous = all(a.ctypes.data + a.nbytes == b.ctypes.data for a, b in zip(views, views[1:], strict=False))
        if views and contiguous and all(i is None or i == 1.0 for i in inverse):
            self._in_copies = []  # the sources already lie in FMU order
            in_address = views[0].ctypes.data
        else:
            self._in_buffer = np.zeros(len(self._in_vars))
            in_address = self._in_buffer.ctypes.data
            offsets = np.cumsum([0] + [p.size for p in self.inputs])
            self._in_copies = [(self._in_buffer[a:b], v, i if i != 1.0 else None)
                               for a, b, v, i in zip(offsets[:-1], offsets[1:], views, inverse, strict=True)]
        self._out_scaled = [(y[p.name], self.port_maps[p.name].scale) for p in self.outputs
                            if p.name in self.port_maps and self.port_maps[p.name].scale != 1.0]
        # Whole argument lists, built once; FMI 3 repeats the value count.
        in_ptr, out_ptr = ctypes.c_void_p(in_address), ctypes.c_void_p(y._flat.ctypes.data)
        self._set_args = (self._comp, self._vr_in, self._n_in, in_ptr) + ((self._n_in,) if version == 3 else ())
        self._get_args = (self._comp, self._vr_out, self._n_out, out_ptr) + ((self._n_out,) if version == 3 else ())
        self._has_inputs = bool(self._in_vars)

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
        self.messages.clear()
        self.warnings = self._warnings_logged = 0
        for var, value in self._settings:
            self._call_setup(lambda var=var, value=value: self._setter(var)([var.valueReference], [value]),
                             f"setting '{var.name}'")
        if self.file.fmi_version == 2:
            self._call_setup(lambda: self._slave.setupExperiment(startTime=ctx.t0), "setupExperiment")
            self._call_setup(self._slave.enterInitializationMode, "enterInitializationMode")
        else:
            self._call_setup(lambda: self._slave.enterInitializationMode(startTime=ctx.t0),
                             "enterInitializationMode")
        self._call_setup(self._slave.exitInitializationMode, "exitInitializationMode")
        self._initialized = True

    def _setter(self, var: Any):
        kind = var.type
        if self.file.fmi_version == 2:
            name = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                    "Boolean": "setBoolean", "String": "setString"}[kind]
        else:
            name = "setInt64" if kind == "Enumeration" else f"set{kind}"
        return getattr(self._slave, name)

    def _call_setup(self, call, what: str) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            call()
        except FMICallException as exc:
            raise FmuInitError(f"FMU {self.name} ({self.file.path.name}) failed at {what}: {exc}"
                               + self._log_tail()) from exc

    def _log_tail(self) -> str:
        if not self.messages:
            return ""
        return "\nFMU log:\n  " + "\n  ".join(list(self.messages)[-20:])

    # --- per tick -------------------------------------------------------------

    def _set_inputs(self, t: float) -> None:
        for dst, src, inverse in self._in_copies:
            if inverse is None:
                dst[:] = src
            else:
                np.multiply(src, inverse, out=dst)
        status = self._set_fn(*self._set_args)
        if status:
            self._status(status, "set inputs", t)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        """Read the FMU's outputs at ``t`` straight into the signal memory.

        A feedthrough FMU is given its inputs at ``t`` first; its sources have
        already fired this tick, so those inputs also hold for the step.
        """
        if self.feedthrough and self._has_inputs:
            self._set_inputs(t)
        status = self._get_fn(*self._get_args)
        if status:
            self._status(status, "get outputs", t)
        for values, scale in self._out_scaled:
            values *= scale

    def update(self, t: float, u: Signals) -> None:
        """Set the held inputs and step the FMU from ``t`` to ``t + period*h``."""
        if self._has_inputs and not self.feedthrough:
            self._set_inputs(t)
        self._t.value = t               # one ctypes double, reused: no allocation per step
        status = self._step_fn(self._comp, self._t, self._dt, *self._step_tail)
        if status:
            self._status(status, "doStep", t)
        if self._terminate_flag is not None and self._terminate_flag.value:
            raise FmuStatusError(f"FMU {self.name} requested termination at t={t:.6g} s"
                                 + self._log_tail(), time=t)

    def _status(self, status: int, what: str, t: float) -> None:
        if status == 1:
            self.warnings += 1
            return  # the FMU's message was logged as a warning on arrival
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        raise FmuStatusError(f"FMU {self.name} returned {label} from {what} at t={t:.6g} s"
                             + self._log_tail(), time=t)

    # --- life cycle -----------------------------------------------------------

    def finish(self) -> None:
        """Terminate the FMU instance (it is reset on the next run)."""
        if self._slave is not None and self._initialized and not self._terminated:
            self._terminated = True
            try:
                self._slave.terminate()
            except Exception as exc:  # noqa: BLE001 - report, do not mask the run's outcome
                log.warning("FMU %s: terminate failed: %s", self.name, exc)

    def close(self) -> None:
        """Free the instance and the library; remove the extracted files."""
        slave, self._slave = self._slave, None
        if slave is not None:
            from fmpy import freeLibrary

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
        return {**super().metadata(), "fmu": str(self.file.path), "fmu_sha256": self.file.sha256,
                "fmi_version": self.file.fmi_version,
                "settings": {var.name: value for var, value in self._settings}}


def _checked_value(var: Any, value: Any, fmu: str) -> Any:
    kind = var.type
    ok = {
        "Boolean": isinstance(value, bool),
        "String": isinstance(value, str),
    }.get(kind)
    if ok is None:
        if kind in _REAL_TYPES or kind == "Float32":
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            value = float(value) if ok else value
        else:  # integers and enumerations
            ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok:
        raise InputError(f"'{var.name}' of FMU {fmu} is {kind}; got {type(value).__name__} {value!r}")
    return value

"""Build FMUs (FMI 2.0 and 3.0, co-simulation and model exchange) from a plant folder of C sources.

A plant folder holds ``fmu.toml`` (the model's variables, sizes, units and
start values) and ``sources/*.c`` implementing the model interface of
``cosim/csrc/cm_model.h``. ``fmu.toml`` may name a data file (``[model] data``,
e.g. a robot file): the builder writes every number in it into ``cm_data.h``,
and variables take sizes and start values from it by reference
(``start = "@motor.torque_limit"``), so the data file stays the single source
of truth. ``[model] extends`` reuses another plant folder's variables and
sources, so one set of sources builds plants from different data files:
``fmus/arm`` holds the serial-arm sources and variables, and each robot
folder names it (by plant name, ``extends = "arm"``, or by a relative path)
beside its own robot file.
``[model] interfaces`` lists what the FMU offers: co-simulation (the
wrapper integrates with fixed-step Runge-Kutta sub-steps) and model exchange (the importer's
solver integrates the variables marked ``state = true``, each with a
generated ``der(x)``; ``events = true`` adds event indicators and an event
update, for model exchange only); ``step_end = true`` says the model
implements ``cm_model_step_end``, for a part it solves in closed form over
each co-simulation step, and ``substeps = true`` that it implements
``cm_model_substeps``, which may ask for more sub-steps over a step its
fixed sub-step does not resolve (cosim/csrc/cm_model.h).
The builder generates the model description and
``cm_config.h`` from ``fmu.toml`` (so a value reference is never typed twice),
adds the engine's FMI wrapper, compiles with FMPy's CMake project and the
system C compiler, zips, validates with FMPy's validator and caches the FMU
under a hash of everything that went into it.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import tomllib
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .cache import fmu_cache_dir
from .errors import BuildError, closest
from .schema import check_table, key

BUILDER_VERSION = "6"  # 2: power-port annotations; 3: [model] constants allow-list, one sub-step setting;
# 4: a model may end the simulation (cm_request_termination: fmi2Discard + fmi2Terminated, terminateSimulation);
# 5: variables of every FMI numeric type and Boolean (`type`), each value reference type-checked;
# 6: model exchange (interfaces, state variables and their derivatives, event indicators and updates);
# String variables (text in inst->s)
CSRC = Path(__file__).parent / "csrc"
COMMON_SOURCES = ("cm_model.c", "cm_model.h")
WRAPPERS = {2: "cm_fmi2.c", 3: "cm_fmi3.c"}
FMI_VERSIONS = (2, 3)

_MODEL_KEYS = {
    "identifier": key(str, required=True),
    "description": key(str),
    "states": key(int, str, required=True),  # a count, or a C expression over cm_data.h
    "max_substep": key(float),  # or a parameter named internal_step: one of the two
    "constants": key(list),  # data-file keys the C sources use as compile-time constants
    "data_defaults": key(dict),  # {"tool.origin" = [0, 0, 0]}: a data-file key's value where the data file has none
    "step_size": key(float),
    "stop_time": key(float),
    "sources": key(list, required=True),
    "data": key(str),
    "extends": key(str),
    "interfaces": key(list),  # "co_simulation" (the default) and/or "model_exchange"
    "events": key(bool),  # the model implements cm_model_event_indicators / cm_model_event_update
    "event_indicators": key(int),
    "step_end": key(bool),  # the model implements cm_model_step_end (a part solved in closed form per step)
    "substeps": key(bool),  # the model implements cm_model_substeps (more sub-steps where it asks)
}
INTERFACES = ("co_simulation", "model_exchange")
_VARIABLE_KEYS = {
    "name": key(str, required=True),
    "causality": key(str, required=True),
    "unit": key(str),
    "start": key(float, list, str),
    "size": key(int, str),
    "description": key(str),
    "feedthrough": key(bool),
    "role": key(str),
    "pair": key(str),
    "type": key(str),
    "fmi3_array": key(bool),
    "dimension": key(str),
    "state": key(bool),
}
# The variable types a plant may declare (each held as a double in the C model: the integer
# types exactly up to 2^53), in cm_type's order; FMI 2.0 has three of them.
TYPES = (
    "Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Boolean", "String",
)  # fmt: skip
FMI2_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
_PRINTABLE = re.compile(r"^[ !#-\[\]-~]*$")  # printable ASCII without quote or backslash: a C literal as is
_CAUSALITIES = ("input", "output", "parameter", "structuralParameter", "local")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class VariableSpec:
    """A variable (or array of them) of a plant: Float64 unless ``type`` says otherwise."""

    name: str
    causality: str
    unit: str
    start: tuple[float, ...]
    size: int
    description: str
    feedthrough: bool = False  # an output that depends on the inputs at the same instant
    role: str | None = None  # "effort" or "flow": a power port
    pair: str | None = None  # for an effort: the flow variable (port) of its bond
    type: str = "Float64"  # one of TYPES
    # FMI 3.0: one array variable (a Dimension of ``size``, or of the structural parameter named by a
    # string size) instead of scalars name[1]..name[n]; FMI 2.0 builds keep the scalars.
    fmi3_array: bool = False
    size_parameter: str | None = None
    text: str = ""  # a String variable's start
    state: bool = False  # a continuous state (its scalars in order are inst->x): model exchange integrates it
    derivative_of: str | None = None  # generated: the derivative of this state variable

    def scalar_names(self) -> list[str]:
        """FMI names of the scalars: ``q[1]``...``q[n]`` for arrays, ``der(q[1])`` for a derivative."""
        base = self.derivative_of or self.name
        names = [base] if self.size == 1 else [f"{base}[{i}]" for i in range(1, self.size + 1)]
        return [f"der({n})" for n in names] if self.derivative_of else names


@dataclass(frozen=True)
class PlantSpec:
    """A plant folder as read from its ``fmu.toml``."""

    folder: Path
    identifier: str
    description: str
    states: int | str
    max_substep: float | None  # None: the internal_step parameter gives it, per run
    step_size: float
    stop_time: float
    sources: tuple[str, ...]
    variables: tuple[VariableSpec, ...]
    source_folder: Path | None = None
    data_file: Path | None = None
    data: dict | None = None
    definition_files: tuple[Path, ...] = ()
    constants: tuple[str, ...] = ()
    interfaces: tuple[str, ...] = ("co_simulation",)
    events: bool = False
    step_end: bool = False  # cm_model_step_end runs after each co-simulation step's sub-steps
    substeps: bool = False  # cm_model_substeps sets each co-simulation step's sub-step count
    event_indicators: int = 0

    @property
    def sources_dir(self) -> Path:
        """Where the C sources are (another plant's, with ``extends``)."""
        return self.source_folder or self.folder / "sources"

    def scalars(self) -> list[tuple[int, str, VariableSpec]]:
        """Every scalar as (value reference, FMI name, its variable); 0 is time."""
        out = []
        vr = 1
        for var in self.variables:
            for name in var.scalar_names():
                out.append((vr, name, var))
                vr += 1
        return out


def _read_toml(path: Path) -> dict:
    """A plant folder's TOML file, parsed once per content (a study's run reads each several times:
    the WAM's robot file took 0.12 s of every Figure-5 run to parse again); a fresh copy each call."""
    try:
        status = path.stat()
    except FileNotFoundError:
        raise BuildError(f"{path} does not exist") from None
    return copy.deepcopy(_parsed_toml(path.resolve(), status.st_mtime_ns, status.st_size))


@functools.lru_cache(maxsize=64)
def _parsed_toml(path: Path, mtime_ns: int, size: int) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise BuildError(f"{path}: {exc}") from exc
    except FileNotFoundError:
        raise BuildError(f"{path} does not exist") from None


_SPECS: dict[Path, tuple[tuple, PlantSpec]] = {}  # folder -> (its files' stamps, the spec read from them)


def load_plant_spec(folder: Path | str) -> PlantSpec:
    """Read and check a plant folder's ``fmu.toml`` (and its base and data file).

    A run asks for its plants' specs several times (building, the robot file
    its blocks name, content ids): while none of a spec's files (definitions
    and sources) has changed, the spec read before is returned, the same
    object. It is frozen; its ``data`` is the data file's tables, to be read,
    never changed.

    Raises
    ------
    BuildError
        If a file is missing or malformed, a reference into the data file
        does not resolve, or a source is absent.
    """
    folder = Path(folder).resolve()
    known = _SPECS.get(folder)
    if known is not None and known[0] == _stamps(known[1]):
        return known[1]
    spec = _read_plant_spec(folder)
    _SPECS[folder] = (_stamps(spec), spec)
    return spec


def _stamps(spec: PlantSpec) -> tuple:
    """Each of a spec's files with its modification time and size (None for a file gone)."""
    files = [*spec.definition_files, *(spec.sources_dir / source for source in spec.sources)]
    stamps = []
    for file in files:
        try:
            status = file.stat()
        except OSError:
            return (None,)  # never equal to a stamp taken while the file was there
        stamps.append((file, status.st_mtime_ns, status.st_size))
    return tuple(stamps)


def _read_plant_spec(folder: Path) -> PlantSpec:
    """:func:`load_plant_spec`'s reading and checking, every time."""
    path = folder / "fmu.toml"
    if not path.is_file():
        raise BuildError(f"{folder} is not a plant folder: it has no fmu.toml")
    data = _read_toml(path)
    check_table(data, {"model": key(dict, required=True), "variable": key(list)}, path, "", BuildError)
    files = [path]
    model = dict(data["model"])
    variables_raw = list(data.get("variable", []))
    source_folder = None
    data_base = folder  # a data path is relative to the fmu.toml that names it
    if "extends" in data["model"]:
        base = _base_folder(folder, data["model"]["extends"], path)
        base_data = _read_toml(base / "fmu.toml")
        files.append(base / "fmu.toml")
        model = {**base_data.get("model", {}), **model}
        model.pop("extends")
        if "data" not in data["model"]:
            data_base = base
        variables_raw = list(base_data.get("variable", [])) + variables_raw
        source_folder = base / "sources"
    check_table(model, _MODEL_KEYS, path, "model", BuildError)
    if not _NAME.match(model["identifier"]):
        raise BuildError(f"{path}: model.identifier must be a C identifier")
    if not variables_raw:
        raise BuildError(f"{path}: no [[variable]] tables")
    data_file = (data_base / model["data"]).resolve() if "data" in model else None
    if data_file is None and any(_references(v) for v in variables_raw):
        raise BuildError(
            f"{path}: model.data: the variables take values from a data file ('@table.key') but "
            f"none is named; {folder.name} is a base for robot folders (extends = "
            f'"{folder.name}", data = "robot.toml"), not a plant of its own'
        )
    values = _read_toml(data_file) if data_file else {}
    if data_file:
        files.append(data_file)
    values = _with_defaults(values, model.get("data_defaults", {}), model.get("constants", []), variables_raw, path)
    if isinstance(model["states"], int) and model["states"] < 0:
        raise BuildError(f"{path}: model.states must be >= 0")
    _check_substep(model, variables_raw, path)
    constants = _constants(model.get("constants", []), values, variables_raw, path)
    sources_dir = source_folder or folder / "sources"
    for source in model["sources"]:
        if not isinstance(source, str) or not (sources_dir / source).is_file():
            raise BuildError(f"{path}: model.sources: no file {sources_dir / str(source)}")
    variables = [_variable(_resolve(v, values, path, i), path, i) for i, v in enumerate(variables_raw)]
    interfaces, events, indicators = _interfaces(model, variables, path)
    variables += _generated_variables(variables, indicators)
    names = [v.name for v in variables]
    if len(set(names)) != len(names) or "time" in names:
        raise BuildError(f"{path}: variable names must be unique and not 'time'")
    _check_dimensions(variables, path)
    return PlantSpec(
        folder=folder,
        identifier=model["identifier"],
        description=model.get("description", ""),
        states=model["states"],
        max_substep=float(model["max_substep"]) if "max_substep" in model else None,
        step_size=float(model.get("step_size", 1e-3)),
        stop_time=float(model.get("stop_time", 1.0)),
        sources=tuple(model["sources"]),
        variables=tuple(variables),
        source_folder=source_folder,
        data_file=data_file,
        data=values,
        definition_files=tuple(files),
        constants=constants,
        interfaces=interfaces,
        events=events,
        event_indicators=indicators,
        step_end=bool(model.get("step_end", False)),
        substeps=bool(model.get("substeps", False)),
    )


def _interfaces(model: dict, variables: list[VariableSpec], path: Path) -> tuple[tuple[str, ...], bool, int]:
    """``[model] interfaces``, ``events`` and ``event_indicators``, checked against the state variables."""
    interfaces = model.get("interfaces", ["co_simulation"])
    if not interfaces or any(i not in INTERFACES for i in interfaces) or len(set(interfaces)) != len(interfaces):
        bad = next((i for i in interfaces if i not in INTERFACES), None)
        hint = closest(str(bad), INTERFACES) if bad is not None else ""
        raise BuildError(
            f"{path}: model.interfaces: a non-empty list of {', '.join(INTERFACES)}, got {interfaces!r}{hint}"
        )
    events, indicators = bool(model.get("events", False)), int(model.get("event_indicators", 0))
    if indicators < 0 or (indicators and not events):
        raise BuildError(f"{path}: model.event_indicators: >= 0, and only with events = true")
    if events and "co_simulation" in interfaces:
        raise BuildError(
            f'{path}: model.events: events need model exchange only (interfaces = ["model_exchange"]): the '
            "co-simulation wrapper's fixed-step Runge-Kutta does not locate them"
        )
    states = sum(v.size for v in variables if v.state)
    for var in variables:
        if var.state and (var.type != "Float64" or var.fmi3_array or var.causality not in ("output", "local")):
            raise BuildError(
                f"{path}: variable '{var.name}'.state: a state is a Float64 output or local, not an fmi3_array"
            )
    if "model_exchange" in interfaces and states != model["states"]:
        raise BuildError(
            f"{path}: model.states is {model['states']!r}, but the variables marked state = true hold {states} "
            "values: model exchange needs each continuous state as a variable"
        )
    return tuple(interfaces), events, indicators


def _generated_variables(variables: list[VariableSpec], indicators: int) -> list[VariableSpec]:
    """``der(x)`` of each state variable, and the event indicators (FMI 3.0 lists them as variables)."""
    out = [
        VariableSpec(
            f"der_{v.name}",
            "local",
            _per_second(v.unit),
            (0.0,) * v.size,
            v.size,
            f"derivative of {v.name}",
            derivative_of=v.name,
        )
        for v in variables
        if v.state
    ]
    if indicators:
        out.append(
            VariableSpec(
                "event_indicator",
                "local",
                "",
                (0.0,) * indicators,
                indicators,
                "the model's event indicators (an event where one changes sign)",
            )
        )
    return out


def _per_second(unit: str) -> str:
    """The unit of a derivative: ``m`` -> ``m/s``, ``m/s`` -> ``m/s2``."""
    if not unit:
        return ""
    return f"{unit}2" if unit.endswith("/s") else f"{unit}/s"


def _check_dimensions(variables: list[VariableSpec], path: Path) -> None:
    """A ``dimension`` names a UInt64 structural parameter whose start is the array's size."""
    by_name = {v.name: v for v in variables}
    for var in variables:
        if var.causality == "structuralParameter" and (var.type != "UInt64" or var.size != 1):
            raise BuildError(f"{path}: variable '{var.name}': a structural parameter is one UInt64")
        if var.size_parameter is None:
            continue
        sizer = by_name.get(var.size_parameter)
        if sizer is None or sizer.causality != "structuralParameter":
            raise BuildError(
                f"{path}: variable '{var.name}'.dimension: '{var.size_parameter}' is not a structural parameter"
            )
        if sizer.start[0] != var.size:
            raise BuildError(
                f"{path}: variable '{var.name}' has size {var.size}, but its dimension '{sizer.name}' starts at "
                f"{sizer.start[0]:g}: the C model's sizes are fixed at build time"
            )


def _check_substep(model: dict, variables: list, path: Path) -> None:
    """The Runge-Kutta sub-step is set once: ``[model] max_substep`` (fixed at build) or a parameter named
    ``internal_step`` (set per run), not both and not neither."""
    if "co_simulation" not in model.get("interfaces", ["co_simulation"]):
        return  # model exchange only: the importer's solver integrates
    tunable = any(v.get("name") == "internal_step" and v.get("causality") == "parameter" for v in variables)
    if tunable and "max_substep" in model:
        raise BuildError(
            f"{path}: model.max_substep: the sub-step is also the parameter internal_step; give it once "
            "(remove max_substep, or the parameter)"
        )
    if not tunable and "max_substep" not in model:
        raise BuildError(f"{path}: model.max_substep: required (s), unless a parameter internal_step sets it")
    if "max_substep" in model and not model["max_substep"] > 0:
        raise BuildError(f"{path}: model.max_substep must be > 0")


def _constants(names: list, values: dict, variables: list, path: Path) -> tuple[str, ...]:
    """``[model] constants``: the data-file keys emitted into ``cm_data.h`` as C constants.

    Only these: a number the C code reads as a constant cannot be changed with
    ``--set``, so a number that is also a parameter's start value stays a
    parameter only.

    Raises
    ------
    BuildError
        Naming ``model.constants`` for a key the data file lacks, a key that
        is not a number or an array of numbers, or one that a variable also
        takes as its start value.
    """
    started = {
        v["start"][1:]
        for v in variables
        if v.get("causality") == "parameter" and isinstance(v.get("start"), str) and v["start"].startswith("@")
    }
    for name in names:
        if not isinstance(name, str):
            raise BuildError(f"{path}: model.constants: expected data-file keys like 'robot.dof', got {name!r}")
        try:
            value = lookup(values, name)
        except KeyError as exc:
            raise BuildError(f"{path}: model.constants: '{name}': the data file has no {exc.args[0]}") from None
        if _flat_numbers(value) is None:
            raise BuildError(f"{path}: model.constants: '{name}' is not a number or an array of numbers")
        if name in started:
            raise BuildError(
                f"{path}: model.constants: '{name}' is also a parameter's start value; a C constant would "
                "shadow the parameter (--set would not reach the code that reads it): keep it a parameter"
            )
    return tuple(names)


def _with_defaults(values: dict, defaults: dict, constants: list, variables: list, path: Path) -> dict:
    """The data file's tables with ``[model] data_defaults`` filled in where a key is absent.

    A key through an array of tables (``joint.prismatic``) takes its default in every table that
    lacks it. A default is used for a key the plant reads: one of its ``model.constants``, or a
    parameter's start (``"@simulation.internal_order"``). A default for a key it does not read (a
    robot folder that lists fewer constants than its base) is not used.

    Raises
    ------
    BuildError
        Naming ``model.data_defaults`` for a key whose table the data file does not have.
    """
    started = {
        v["start"][1:]
        for v in variables
        if isinstance(v, dict) and isinstance(v.get("start"), str) and v["start"].startswith("@")
    }
    filled = copy.deepcopy(values)
    for dotted, default in defaults.items():
        if dotted not in constants and dotted not in started:
            continue
        *tables, last = dotted.split(".")
        try:
            holders = lookup(filled, ".".join(tables)) if tables else filled
        except KeyError as exc:
            where = f"{path}: model.data_defaults: '{dotted}'"
            raise BuildError(f"{where}: the data file has no {exc.args[0]}") from None
        for holder in holders if isinstance(holders, list) else [holders]:
            if not isinstance(holder, dict):
                raise BuildError(f"{path}: model.data_defaults: '{dotted}' is not in a table of the data file")
            holder.setdefault(last, copy.deepcopy(default))
    return filled


def lookup(data: dict, dotted: str) -> object:
    """The value at ``a.b.c`` in a data file; through an array of tables it
    collects the key from every element (``joint.mass`` -> one per joint).

    Raises
    ------
    KeyError
        Naming the part of the path that does not exist.
    """
    value: object = data
    for part in dotted.split("."):
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            value = [v[part] for v in value]
        elif isinstance(value, dict) and part in value:
            value = value[part]
        else:
            raise KeyError(f"'{part}' of '{dotted}'")
    return value


def _base_folder(folder: Path, extends: str, path: Path) -> Path:
    """The plant folder ``[model] extends`` names: a bare name is a plant on the search path
    (``extends = "arm"``, so a plant folder builds wherever it is written), anything else a
    path relative to ``folder``."""
    if is_plant_name(extends):
        try:
            return find_plant(extends).resolve()
        except BuildError as exc:
            raise BuildError(f"{path}: model.extends: {exc}") from None
    base = (folder / extends).resolve()
    if not (base / "fmu.toml").is_file():
        raise BuildError(f"{path}: model.extends: {base} is not a plant folder (no fmu.toml)")
    if base == folder:
        raise BuildError(f"{path}: model.extends: the folder extends itself")
    return base


def _references(table: object) -> bool:
    """Whether a variable table takes its size or start from the data file (a String's start is its text)."""
    if not isinstance(table, dict):
        return False
    keys = ("size",) if table.get("type") == "String" else ("start", "size")
    return any(isinstance(table.get(k), str) for k in keys)


def _resolve(table: object, values: dict, path: Path, index: int) -> object:
    """Replace ``"@a.b"`` references in a variable table by data-file values."""
    if not isinstance(table, dict):
        return table
    out = dict(table)
    for name in ("size",) if out.get("type") == "String" else ("start", "size"):
        ref = out.get(name)
        if isinstance(ref, str):
            if not ref.startswith("@"):
                raise BuildError(f"{path}: variable[{index}].{name}: a string must be a reference '@key.path'")
            try:
                out[name] = lookup(values, ref[1:])
            except KeyError as exc:
                raise BuildError(
                    f"{path}: variable[{index}].{name}: {ref} is not in the data file: no {exc.args[0]}"
                ) from None
    return out


def _variable(table: object, path: Path, index: int) -> VariableSpec:
    where = f"variable[{index}]"
    check_table(table, _VARIABLE_KEYS, path, where, BuildError)
    assert isinstance(table, dict)
    name, causality = table["name"], table["causality"]
    if not _NAME.match(name):
        raise BuildError(f"{path}: {where}.name: '{name}' is not a C identifier")
    if causality not in _CAUSALITIES:
        raise BuildError(f"{path}: {where}.causality: '{causality}'{closest(causality, _CAUSALITIES)}")
    if table.get("type") == "String":
        return _text_variable(table, path, where)
    size = table.get("size", 1)
    if isinstance(size, bool) or not isinstance(size, int):
        raise BuildError(f"{path}: {where}.size: expected an integer, got {size!r}")
    start = table.get("start", 0.0)
    try:
        starts = tuple(float(s) for s in start) if isinstance(start, list) else (float(start),) * size
    except (TypeError, ValueError):
        raise BuildError(f"{path}: {where}.start: expected numbers, got {start!r}") from None
    if size < 1 or len(starts) != size:
        raise BuildError(f"{path}: {where}: start must have size {size} values")
    if causality not in ("output", "local") and "start" not in table:
        raise BuildError(f"{path}: {where}: an {causality} needs a start value")
    if table.get("feedthrough") and causality != "output":
        raise BuildError(f"{path}: {where}.feedthrough: only outputs can have it")
    role, pair = table.get("role"), table.get("pair")
    if role not in (None, "effort", "flow") or (pair is not None and role != "effort"):
        raise BuildError(f"{path}: {where}: role must be 'effort' or 'flow', and only an effort has a pair")
    kind = table.get("type", "Float64")
    array, dimension = bool(table.get("fmi3_array", False)), table.get("dimension")
    if dimension is not None and not array:
        raise BuildError(f"{path}: {where}.dimension: only an fmi3_array variable has one")
    if kind not in TYPES:
        raise BuildError(f"{path}: {where}.type: '{kind}'{closest(kind, TYPES)}")
    if kind not in ("Float64", "Float32") and (table.get("unit") or role):
        raise BuildError(f"{path}: {where}: a {kind} variable has no unit and no power-port role")
    if kind == "Boolean" and any(v not in (0.0, 1.0) for v in starts):
        raise BuildError(f"{path}: {where}.start: a Boolean starts at 0 or 1 (false or true), got {start!r}")
    if kind not in ("Float64", "Float32", "Boolean") and any(v != int(v) for v in starts):
        raise BuildError(f"{path}: {where}.start: a {kind} starts at a whole number, got {start!r}")
    return VariableSpec(
        name,
        causality,
        table.get("unit", ""),
        starts,
        size,
        table.get("description", ""),
        table.get("feedthrough", False),
        role,
        pair,
        kind,
        array,
        dimension,
        state=bool(table.get("state", False)),
    )


def _text_variable(table: dict, path: Path, where: str) -> VariableSpec:
    """A String variable: one value, its start a text (printable ASCII, at most 255 bytes)."""
    name, causality = table["name"], table["causality"]
    keys = ("size", "unit", "role", "pair", "fmi3_array", "dimension", "state", "feedthrough")
    extra = [k for k in keys if k in table]
    if extra and not (extra == ["feedthrough"] and causality == "output"):
        raise BuildError(f"{path}: {where}.{extra[0]}: a String variable is one text value without it")
    start = table.get("start", "")
    if not isinstance(start, str) or len(start) > 255 or not _PRINTABLE.match(start):
        raise BuildError(f"{path}: {where}.start: a String starts at printable ASCII text of at most 255 bytes, "
                         f"without quotes or backslashes; got {start!r}")  # fmt: skip
    if causality not in ("output", "local") and "start" not in table:
        raise BuildError(f"{path}: {where}: an {causality} needs a start value")
    return VariableSpec(name, causality, "", (0.0,), 1, table.get("description", ""),
                        bool(table.get("feedthrough", False)), type="String", text=start)  # fmt: skip


# --- generated files -------------------------------------------------------


def _guid(digest: str) -> str:
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "adaptive-cosim:" + digest)) + "}"


def value_counts(spec: PlantSpec, fmi_version: int) -> list[int]:
    """How many values each value reference addresses (time's first): 1 for a scalar; for an
    FMI 3.0 array its first element's reference addresses all n, the others none; 0 also for a
    structural parameter in FMI 2.0, which has none."""
    counts = [1]
    for i, (_, _, var) in _indexed(spec.scalars()):
        if fmi_version == 2 and var.causality == "structuralParameter":
            counts.append(0)
        elif fmi_version == 3 and var.fmi3_array:
            counts.append(var.size if i == 0 else 0)
        else:
            counts.append(1)
    return counts


def config_header(spec: PlantSpec, guid: str, fmi_version: int = 3) -> str:
    """``cm_config.h``: value references, sizes, start values, types, value counts, the GUID."""
    scalars = spec.scalars()
    starts = ["0.0"] + [repr(var.start[i % var.size]) for i, (_, _, var) in _indexed(scalars)]
    states = f"({spec.states})"
    lines = [
        "/* Generated from fmu.toml by cosim.fmubuild; do not edit. */",
        "#ifndef CM_CONFIG_H",
        "#define CM_CONFIG_H",
        *(['#include "cm_data.h"'] if spec.data_file else []),
        f'#define CM_GUID "{guid}"',
        f"#define CM_NUM_REALS {len(scalars) + 1}",
        f"#define CM_NUM_STATES {states}",
        f"#define CM_STATE_STORAGE ({states} > 0 ? {states} : 1)",
        "#define VR_time 0",
    ]
    if "co_simulation" not in spec.interfaces:
        lines.append("#define CM_MAX_SUBSTEP 1.0  /* model exchange only: cm_step is never called */")
    elif spec.max_substep is None:
        lines.append("#define CM_INTERNAL_STEP_VR VR_internal_step  /* the sub-step is a parameter */")
    else:
        lines.append(f"#define CM_MAX_SUBSTEP {spec.max_substep!r}")
    if "co_simulation" in spec.interfaces and any(
        v.name == "internal_order" and v.causality == "parameter" for v in spec.variables
    ):
        lines.append("#define CM_INTERNAL_ORDER_VR VR_internal_order  /* the sub-steps' order is a parameter */")
    seen = set()
    for vr, _, var in scalars:
        if var.name not in seen:
            seen.add(var.name)
            lines.append(f"#define VR_{var.name} {vr}")
            if var.size > 1:
                lines.append(f"#define SIZE_{var.name} {var.size}")
    types = ["0"] + [str(TYPES.index(var.type)) for _, _, var in scalars]  # time is Float64
    counts = [str(c) for c in value_counts(spec, fmi_version)]
    texts = [(vr, var) for vr, _, var in scalars if var.type == "String"]
    slot = {vr: i for i, (vr, _) in enumerate(texts)}
    slots = ["-1"] + [str(slot.get(vr, -1)) for vr, _, _ in scalars]
    state_vrs = [str(vr) for vr, _, var in scalars if var.state]
    derivative_vrs = [str(vr) for vr, _, var in scalars if var.derivative_of]
    lines += [
        f"#define CM_CO_SIMULATION {int('co_simulation' in spec.interfaces)}",
        f"#define CM_MODEL_EXCHANGE {int('model_exchange' in spec.interfaces)}",
        f"#define CM_HAS_EVENTS {int(spec.events)}",
        f"#define CM_HAS_STEP_END {int(spec.step_end)}",
        f"#define CM_HAS_SUBSTEPS {int(spec.substeps)}",
        f"#define CM_NUM_EVENT_INDICATORS {spec.event_indicators}",
        f"#define CM_NUM_STATE_VRS {len(state_vrs)}",
        f"#define CM_NUM_STRINGS {len(texts)}",
        f"#define CM_STRING_STORAGE {max(len(texts), 1)}",
        f"#define CM_STRING_STARTS {{{', '.join(chr(34) + var.text + chr(34) for _, var in texts) or chr(34) * 2}}}",
        f"#define CM_VR_SLOTS {{{', '.join(slots)}}}",
        *(f"#define SLOT_{var.name} {slot[vr]}" for vr, var in texts),
    ]
    if state_vrs:
        lines += [
            f"#define CM_STATE_VRS {{{', '.join(state_vrs)}}}",
            f"#define CM_DERIVATIVE_VRS {{{', '.join(derivative_vrs)}}}",
        ]
    lines += [
        f"#define CM_START_VALUES {{{', '.join(starts)}}}",
        f"#define CM_VR_TYPES {{{', '.join(types)}}}",
        f"#define CM_VR_COUNTS {{{', '.join(counts)}}}",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _c_name(parts: list[str]) -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", "_".join(parts)).upper()


def _flat_numbers(value: object) -> list[float] | None:
    """Row-major numbers of a (nested) list, or None if it holds anything else."""
    if isinstance(value, bool):
        return [float(value)]
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, list) and value:
        out: list[float] = []
        for item in value:
            numbers = _flat_numbers(item)
            if numbers is None:
                return None
            out += numbers
        return out
    return None


def data_header(data: dict, source: Path, constants: tuple[str, ...] = ()) -> str:
    """``cm_data.h``: the data file's numbers the plant lists in ``[model] constants``, as C constants.

    ``robot.dof = 4`` becomes ``#define ROBOT_DOF 4``; an array (nested ones
    row-major, or one key collected over an array of tables such as
    ``joint.mass``) becomes ``static const double JOINT_MASS[]`` with
    ``JOINT_MASS_LEN``. Nothing else of the data file reaches the C code: its
    other numbers enter as parameters' start values, which ``--set`` changes.
    """
    lines = [
        f"/* Generated by cosim.fmubuild from {source.name}; do not edit. */",
        "#ifndef CM_DATA_H",
        "#define CM_DATA_H",
    ]
    for dotted in constants:
        name, value = _c_name(dotted.split(".")), lookup(data, dotted)
        if isinstance(value, bool):
            lines.append(f"#define {name} {int(value)}")
        elif isinstance(value, int):
            lines.append(f"#define {name} {value}")
        elif isinstance(value, float):
            lines.append(f"#define {name} {value!r}")
        else:
            numbers = _flat_numbers(value)
            body = ", ".join(repr(x) for x in numbers)
            lines.append(f"static const double {name}[{len(numbers)}] = {{{body}}};")
            lines.append(f"#define {name}_LEN {len(numbers)}")
    lines += ["#endif", ""]
    return "\n".join(lines)


def _indexed(scalars):
    """Each scalar with its element index within its variable."""
    counts: dict[str, int] = {}
    for item in scalars:
        var = item[2]
        i = counts.get(var.name, 0)
        counts[var.name] = i + 1
        yield i, item


def model_description(spec: PlantSpec, fmi_version: int, guid: str, source_files: list[str]) -> str:
    """The ``modelDescription.xml`` of a plant for FMI 2.0 or 3.0."""
    scalars = spec.scalars()
    units = sorted({var.unit for _, _, var in scalars if var.unit})
    if fmi_version == 2:
        for var in spec.variables:
            if var.type not in FMI2_TYPES and var.causality != "structuralParameter":  # the latter: not in FMI 2
                raise BuildError(
                    f"{spec.identifier}: variable '{var.name}' is {var.type}, which FMI 2.0 does not have "
                    f"({', '.join(FMI2_TYPES)} only): build it for FMI 3.0"
                )
        root = ET.Element(
            "fmiModelDescription",
            fmiVersion="2.0",
            modelName=spec.identifier,
            guid=guid,
            description=spec.description,
            generationTool="adaptive-cosim",
            variableNamingConvention="structured",
            numberOfEventIndicators=str(spec.event_indicators),
        )
        _interface_elements(root, spec, 2, source_files)
    else:
        root = ET.Element(
            "fmiModelDescription",
            fmiVersion="3.0",
            modelName=spec.identifier,
            instantiationToken=guid,
            description=spec.description,
            generationTool="adaptive-cosim",
            variableNamingConvention="structured",
        )
        _interface_elements(root, spec, 3, source_files)
    if units:
        unit_defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            ET.SubElement(unit_defs, "Unit", name=unit)
    ET.SubElement(
        root, "DefaultExperiment", startTime="0.0", stopTime=repr(spec.stop_time), stepSize=repr(spec.step_size)
    )
    if fmi_version == 2:  # the schemas fix the place: FMI 2 here, FMI 3 last
        _power_port_annotations(root, spec, fmi_version)
    variables = ET.SubElement(root, "ModelVariables")
    _add_variable(variables, fmi_version, 0, "time", "independent", "", None, "simulation time")
    outputs = []
    derivatives, indicators, initial = [], [], []
    emitted = [0]  # value references in the order of their elements: FMI 2 refers to positions
    counts = value_counts(spec, fmi_version)
    inputs = [vr for vr, _, var in scalars if var.causality == "input" and counts[vr]]
    first = {var.name: vr for vr, _, var in reversed(scalars)}
    for i, (vr, name, var) in _indexed(scalars):
        if not counts[vr]:
            continue  # an FMI 3 array's later elements, or a structural parameter in FMI 2
        emitted.append(vr)
        array = counts[vr] > 1 or (fmi_version == 3 and var.fmi3_array)
        computed = var.causality in ("output", "local") and not var.state
        start = None if computed else var.text if var.type == "String" else list(var.start) if array else var.start[i]
        extra = {"initial": "exact"} if var.state else {}
        if var.derivative_of:  # FMI 2.0: the state's 1-based position; FMI 3.0: its value reference
            state_vr = first[var.derivative_of] + i
            extra["derivative"] = str(emitted.index(state_vr) + 1 if fmi_version == 2 else state_vr)
            derivatives.append(vr)
        if var.name == "event_indicator" and var.causality == "local":
            indicators.append(vr)
        element = _add_variable(
            variables,
            fmi_version,
            vr,
            var.name if array else name,
            var.causality,
            var.unit,
            start,
            var.description,
            var.type,
            extra,
        )
        if array:
            dimension = (
                {"start": str(var.size)}
                if var.size_parameter is None
                else {"valueReference": str(first[var.size_parameter])}
            )
            ET.SubElement(element, "Dimension", dimension)
        if var.causality == "output":
            outputs.append((vr, var.feedthrough))
        if var.causality == "output" and not var.state or var.derivative_of:
            initial.append(vr)  # computed at initialization (a state starts at its start value)
    structure = ET.SubElement(root, "ModelStructure")
    if fmi_version == 2:
        # FMI 2 refers to variables by 1-based position; time is position 1.
        position = {vr: i + 1 for i, vr in enumerate(emitted)}
        direct = " ".join(str(position[vr]) for vr in inputs)
        for tag, unknowns in (("Outputs", outputs), ("Derivatives", [(vr, None) for vr in derivatives])):
            if unknowns:
                holder = ET.SubElement(structure, tag)
                for vr, feedthrough in unknowns:
                    depends = {} if feedthrough is None else {"dependencies": direct if feedthrough else ""}
                    ET.SubElement(holder, "Unknown", index=str(position[vr]), **depends)
        if initial:
            init = ET.SubElement(structure, "InitialUnknowns")
            for vr in initial:
                ET.SubElement(init, "Unknown", index=str(position[vr]))
    else:
        direct = " ".join(str(vr) for vr in inputs)
        for vr, feedthrough in outputs:
            ET.SubElement(structure, "Output", valueReference=str(vr), dependencies=direct if feedthrough else "")
        for vr in derivatives:
            ET.SubElement(structure, "ContinuousStateDerivative", valueReference=str(vr))
        for vr in initial:
            ET.SubElement(structure, "InitialUnknown", valueReference=str(vr))
        for vr in indicators:
            ET.SubElement(structure, "EventIndicator", valueReference=str(vr))
    if fmi_version == 3:
        _power_port_annotations(root, spec, fmi_version)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# Each interface's element and attributes, by FMI version (FMI 2.0 says "completedIntegratorStepNotNeeded",
# FMI 3.0 "needsCompletedIntegratorStep"); neither offers FMU state.
_INTERFACE_ELEMENTS = {
    2: {
        "model_exchange": ("ModelExchange", {"completedIntegratorStepNotNeeded": "true"}),
        "co_simulation": ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true"}),
        "fixed": {"canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUstate": "false",
                  "canSerializeFMUstate": "false"},
    },
    3: {
        "model_exchange": ("ModelExchange", {"needsCompletedIntegratorStep": "false"}),
        "co_simulation": ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true",
                                            "providesIntermediateUpdate": "false",
                                            "canReturnEarlyAfterIntermediateUpdate": "false",
                                            "hasEventMode": "false"}),
        "fixed": {"canGetAndSetFMUState": "false", "canSerializeFMUState": "false"},
    },
}  # fmt: skip


def _interface_elements(root: ET.Element, spec: PlantSpec, fmi_version: int, source_files: list[str]) -> None:
    """The ``ModelExchange`` and ``CoSimulation`` elements the plant offers, in the schemas' order."""
    table = _INTERFACE_ELEMENTS[fmi_version]
    for interface in ("model_exchange", "co_simulation"):
        if interface not in spec.interfaces:
            continue
        tag, attrs = table[interface]
        element = ET.SubElement(root, tag, modelIdentifier=spec.identifier, **attrs, **table["fixed"])
        if fmi_version == 2:  # FMI 3.0 lists the sources in sources/buildDescription.xml
            files = ET.SubElement(element, "SourceFiles")
            for name in source_files:
                ET.SubElement(files, "File", name=name)


def _add_variable(parent, fmi_version, vr, name, causality, unit, start, description, kind="Float64", extra=None):
    """One variable's element (FMI 2.0 ScalarVariable, FMI 3.0 typed element); ``start`` a list for an array;
    ``extra`` holds ``initial`` (a state's "exact") and ``derivative`` (a state derivative's state)."""
    continuous = kind in ("Float64", "Float32")  # FMI: integers and booleans change only at events
    fixed = causality in ("parameter", "structuralParameter")
    variability = "fixed" if fixed else "continuous" if continuous else "discrete"
    attrs = {"name": name, "valueReference": str(vr), "causality": causality, "variability": variability}
    extra = dict(extra or {})
    derivative = extra.pop("derivative", None)
    if description:
        attrs["description"] = description
    if causality in ("output", "local"):
        attrs["initial"] = extra.pop("initial", "calculated")

    def text(value):
        if kind == "String":
            return value
        return ("true" if value else "false") if kind == "Boolean" else repr(value) if continuous else str(int(value))

    start_text = None if start is None else " ".join(map(text, start)) if isinstance(start, list) else text(start)
    if fmi_version == 2:
        sv = ET.SubElement(parent, "ScalarVariable", attrs)
        typed = {"unit": unit} if unit else {}
        if derivative is not None:
            typed["derivative"] = derivative
        if start_text is not None:
            typed["start"] = start_text
        ET.SubElement(sv, FMI2_TYPES[kind], typed)
        return sv
    if unit:
        attrs["unit"] = unit
    if derivative is not None:
        attrs["derivative"] = derivative
    if start_text is not None and kind != "String":
        attrs["start"] = start_text
    element = ET.SubElement(parent, kind, attrs)
    if start_text is not None and kind == "String":  # FMI 3.0: a String's start is a child element
        ET.SubElement(element, "Start", value=start_text)
    return element


POWER_PORTS_TOOL = "adaptive-cosim"


def _power_port_annotations(root: ET.Element, spec: PlantSpec, fmi_version: int) -> None:
    """Power-port roles and bonds as vendor annotations (FMI has no standard place)."""
    ports = [v for v in spec.variables if v.role]
    if not ports:
        return
    if fmi_version == 2:
        tool = ET.SubElement(ET.SubElement(root, "VendorAnnotations"), "Tool", name=POWER_PORTS_TOOL)
    else:
        tool = ET.SubElement(ET.SubElement(root, "Annotations"), "Annotation", type=POWER_PORTS_TOOL)
    holder = ET.SubElement(tool, "PowerPorts")
    for v in ports:
        attrs = {"name": v.name, "role": v.role, **({"pair": v.pair} if v.pair else {})}
        ET.SubElement(holder, "PowerPort", attrs)


def build_description(spec: PlantSpec, source_files: list[str]) -> str:
    """FMI 3.0 ``sources/buildDescription.xml``."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=spec.identifier)
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    for name in source_files:
        ET.SubElement(files, "SourceFile", name=name)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# --- building and caching ---------------------------------------------------


def cache_dir() -> Path:
    """Where built FMUs are kept: ``$COSIM_CACHE_DIR`` or the user cache (``cosim.cache``)."""
    return fmu_cache_dir()


def source_digest(spec: PlantSpec, fmi_version: int) -> str:
    """Hash of everything that determines the built FMU."""
    h = hashlib.sha256(f"builder={BUILDER_VERSION};fmi={fmi_version}".encode())
    files = list(spec.definition_files or [spec.folder / "fmu.toml"])
    files += [spec.sources_dir / s for s in spec.sources] + sorted(spec.sources_dir.glob("*.h"))
    files += [CSRC / name for name in (*COMMON_SOURCES, WRAPPERS[fmi_version])]
    for path in files:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def build_fmu(
    folder: Path | str,
    fmi_version: int = 3,
    out_dir: Path | str | None = None,
    force: bool = False,
) -> Path:
    """Build (or fetch from the cache) the FMU of a plant folder.

    Parameters
    ----------
    folder
        The plant folder (``fmu.toml`` and ``sources/``).
    fmi_version
        2 or 3.
    out_dir
        Also copy the FMU here (as ``<identifier>.fmu``).
    force
        Rebuild even if the cache has this exact build.

    Returns
    -------
    Path
        The FMU (the copy in ``out_dir`` if given, else the cached file).

    Raises
    ------
    BuildError
        On an invalid plant folder, a compiler error (its output attached) or
        an FMU that FMPy's validator rejects.
    """
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    spec = load_plant_spec(folder)
    digest = source_digest(spec, fmi_version)
    cached = cache_dir() / f"{spec.identifier}-fmi{fmi_version}-{digest[:16]}.fmu"
    if force or not cached.is_file():
        _build_into(spec, fmi_version, digest, cached)
    if out_dir is None:
        return cached
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    target = out / copy_name(spec.identifier, fmi_version)
    shutil.copyfile(cached, target)
    return target


def copy_name(identifier: str, fmi_version: int) -> str:
    """The file name of a build copied out (``--out``): ``wam4.fmu`` for FMI 3.0 (the default),
    ``wam4_fmi2.fmu`` for FMI 2.0, so the two builds of a plant never overwrite each other."""
    return f"{identifier}.fmu" if fmi_version == 3 else f"{identifier}_fmi{fmi_version}.fmu"


def _build_into(spec: PlantSpec, fmi_version: int, digest: str, target: Path) -> None:
    from fmpy.build import create_cmake_settings
    from fmpy.validation import validate_fmu

    guid = _guid(digest)
    wrapper = WRAPPERS[fmi_version]
    source_files = [*spec.sources, "cm_model.c", wrapper]
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"cosim-build-{spec.identifier}-") as tmp:
        # FMPy's CMake project wants absolute paths throughout.
        unzipdir = Path(tmp).resolve() / "fmu"
        build_dir = Path(tmp).resolve() / "build"
        sources = unzipdir / "sources"
        sources.mkdir(parents=True)
        build_dir.mkdir()
        for name in spec.sources:
            shutil.copyfile(spec.sources_dir / name, sources / name)
        for name in spec.sources_dir.glob("*.h"):  # the sources' own headers
            shutil.copyfile(name, sources / name.name)
        if spec.data_file:
            (sources / "cm_data.h").write_text(data_header(spec.data or {}, spec.data_file, spec.constants))
            shutil.copyfile(spec.data_file, sources / spec.data_file.name)
        for name in (*COMMON_SOURCES, wrapper):
            shutil.copyfile(CSRC / name, sources / name)
        (sources / "cm_config.h").write_text(config_header(spec, guid, fmi_version))
        (unzipdir / "modelDescription.xml").write_text(model_description(spec, fmi_version, guid, source_files))
        if fmi_version == 3:
            (sources / "buildDescription.xml").write_text(build_description(spec, source_files))
        # FMPy's CMakeLists does not link libm; the models need it.
        try:
            create_cmake_settings(unzipdir, build_dir, cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
        except Exception as exc:  # FMPy reads (and validates) the generated model description here
            raise BuildError(f"{spec.identifier}: the generated modelDescription.xml is invalid: {exc}") from exc
        _cmake(["-S", str(Path(__import__("fmpy").__file__).parent / "c-code"), "-B", str(build_dir)], spec)
        _cmake(["--build", str(build_dir), "--target", "install", "--config", "Release"], spec)
        partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        _zip_reproducibly(unzipdir, partial)
        problems = validate_fmu(str(partial))
        if problems:
            partial.unlink()
            raise BuildError(f"built FMU of {spec.identifier} failed validation:\n  " + "\n  ".join(problems))
        os.replace(partial, target)  # atomic: concurrent builders never see half a file


def _zip_reproducibly(folder: Path, target: Path) -> None:
    """Zip ``folder`` so that the same files give the same bytes: sorted entries, a fixed
    timestamp (1980-01-01, zip's epoch) and fixed permissions, whatever the build's clock."""
    with zipfile.ZipFile(target, "w") as zf:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(folder).as_posix(), date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if os.access(path, os.X_OK) else 0o644) << 16
            zf.writestr(info, path.read_bytes())


def _cmake(args: list[str], spec: PlantSpec) -> None:
    if shutil.which("cmake") is None:
        raise BuildError("cmake is not installed; it is needed to build plant FMUs")
    done = subprocess.run(["cmake", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise BuildError(
            f"building {spec.identifier} failed (cmake {' '.join(args[:1])}):\n"
            + (done.stdout[-4000:] + done.stderr[-4000:])
        )


def is_plant_name(reference: str) -> bool:
    """Whether ``reference`` is a bare plant name (looked up on the search path), not a folder's path."""
    return bool(_NAME.match(reference))


def shipped_plants() -> Path:
    """The plants that come with the package: ``cosim/plants`` when installed, ``fmus/`` in a source tree."""
    here = Path(__file__).resolve().parent
    installed = here / "plants"
    return installed if installed.is_dir() else here.parent / "fmus"


def plant_search_path(extra: list[Path] | None = None) -> list[Path]:
    """Folders searched for plant names, in order: the given folders (a study's own ``fmus/``),
    ``$COSIM_FMU_PATH``, then the plants shipped with the package (:func:`shipped_plants`)."""
    paths = list(extra or [])
    env = os.environ.get("COSIM_FMU_PATH", "")
    paths += [Path(p) for p in env.split(os.pathsep) if p]
    paths.append(shipped_plants())
    return paths


def plant_data_file(name: str, extra: list[Path] | None = None) -> Path:
    """The data file (e.g. robot file) of the plant called ``name``, its base's if it names none itself.

    Raises
    ------
    BuildError
        If there is no such plant, or the plant has no data file.
    """
    spec = load_plant_spec(find_plant(name, extra))
    if spec.data_file is None:
        raise BuildError(f"plant '{name}' has no data file ([model] data in its fmu.toml)")
    return spec.data_file


def find_plant(name: str, extra: list[Path] | None = None) -> Path:
    """Locate a plant: a bare name (``"wam4"``) on the search path (:func:`plant_search_path`, ``extra``
    first), or a path to a plant folder. The one plant resolver: the runner, ``cosim fmu build`` and the
    blocks' robot files all come here.

    Raises
    ------
    BuildError
        If a path holds no ``fmu.toml``, or no folder on the search path has
        ``name/fmu.toml``; the message lists the plants that do exist.
    """
    if not is_plant_name(name):
        folder = Path(name)
        if not (folder / "fmu.toml").is_file():
            raise BuildError(f"{folder} is not a plant folder (no fmu.toml)")
        return folder
    found = []
    for base in plant_search_path(extra):
        if (base / name / "fmu.toml").is_file():
            return base / name
        if base.is_dir():
            found += [p.parent.name for p in base.glob("*/fmu.toml")]
    raise BuildError(f"no plant named '{name}'{closest(name, found)}")

"""Study files: TOML read into frozen dataclasses, strictly checked.

A study names a plant and blocks with their rates, the wires between them,
the run's length and step, what to record, metrics of the log, and cases:
named variants that override some settings (e.g. ``pd`` and ``adaptive``)
and are run one after the other, with comparisons across cases. Unknown
keys, wrong types and references to cases or metrics that do not exist are
errors naming the file, the key and what was expected.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import re
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .audits import AuditSpec, audit_spec
from .errors import InputError, StudyError, closest
from .schema import Key, check_table, key

CASE_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
METRIC_KINDS = ("rms", "max_abs", "mean", "final", "change", "min", "max", "fraction", "steady_distance")
DEFAULT_CASE = "default"

_STUDY = {
    "name": key(str),
    "description": key(str),
    "duration": key(float, required=True),
    "step": key(float, required=True),
    "start_time": key(float),
    "seed": key(int),
    "extends": key(str),
}
_BLOCK = {
    "type": key(str),
    "period": key(int),
    "offset": key(int),
    "parameters": key(dict),
    "fmu": key(str),
    "fmi_version": key(int),
    "start": key(dict),
    "feedthrough": key(bool),
    "logging": key(bool),
    "description": key(str),
    "ports": key(dict),
    "interface": key(str),
    "solver": key(dict),
}
_FMU_ONLY = ("fmu", "fmi_version", "start", "feedthrough", "logging", "ports", "interface", "solver")
INTERFACES = ("co_simulation", "model_exchange")
_RECORD = {"signals": key(list), "decimation": key(int), "chunk_rows": key(int)}
_METRIC = {
    "kind": key(str, required=True),
    "signal": key(str, required=True),
    "minus": key(str, list),
    "plus": key(list),
    "start": key(float),
    "stop": key(float),
    "scale": key(float),
    "description": key(str),
    "norm": key(bool),
    "every": key(float),
    "above": key(float),
    "from_first": key(bool),
    "elements": key(list),
    "target": key(float),
    "band": key(float),
}
_REPORT = {
    "signals": key(list),
    "format": key(str),
    "paths": key(list),
    "units": key(dict),
    "plots": key(list),
    "limits": key(dict),
    "images": key(str),
}
IMAGE_FORMATS = ("png", "svg", "pdf")
_TOP = {
    "study": key(dict, required=True),
    "plant": key(dict),
    "blocks": key(dict),
    "audits": key(dict),
    "wires": key(dict),
    "record": key(dict),
    "metrics": key(dict),
    "report": key(dict),
    "cases": key(dict),
    "comparisons": key(dict),
    "sweep": key(dict),
}
_CASE = {k: Key(v.types) for k, v in _TOP.items() if k not in ("cases", "comparisons", "sweep")}
_CASE["description"] = key(str)
_COMPARISON = re.compile(r"^\s*(\w+)\.(\w+)\s*([/\-])\s*(\w+)\.(\w+)\s*$")


@dataclass(frozen=True)
class BlockSpec:
    """One block of a study: its type, rate and parameters."""

    name: str
    type: str
    period: int = 1
    offset: int = 0
    parameters: Mapping[str, Any] = field(default_factory=dict)
    fmu: str | None = None
    fmi_version: int = 3
    start: Mapping[str, Any] = field(default_factory=dict)
    feedthrough: bool | None = None
    logging: bool = False
    ports: Mapping[str, Any] = field(default_factory=dict)  # study port -> FMU variable (an FMU block)
    interface: str | None = None  # an FMU block: "co_simulation" or "model_exchange" (None: the FMU's default)
    solver: Mapping[str, Any] = field(default_factory=dict)  # model exchange: CVode's settings


@dataclass(frozen=True)
class MetricSpec:
    """A scalar (or per-element) figure computed from the log.

    It is of ``signal + sum(plus) - sum(minus)``; ``change`` is its final value
    minus its first (e.g. an energy balance's residual).
    """

    name: str
    kind: str
    signal: str
    minus: tuple[str, ...] = ()
    plus: tuple[str, ...] = ()
    start: float | None = None
    stop: float | None = None
    scale: float = 1.0  # e.g. 57.29577951308232 to report radians in degrees
    norm: bool = False  # the Euclidean norm over a vector signal's elements, per row, first
    every: float | None = None  # windows of this length from start: one value per window (e.g. per lap)
    above: float = 0.0  # fraction: the share of rows with the value above this
    from_first: bool = False  # fraction: count from the first row above ``above`` (e.g. after first contact)
    elements: tuple[int, ...] | None = None  # only these elements of a vector signal (0-based), before norm
    target: float | None = None  # steady_distance: the speed to hold
    band: float = 0.1  # steady_distance: within this fraction of the target


@dataclass(frozen=True)
class RecordSpec:
    """What to record and how often."""

    signals: tuple[str, ...] = ()
    decimation: int = 1
    chunk_rows: int = 10_000


@dataclass(frozen=True)
class CaseConfig:
    """A fully resolved case: everything one run needs."""

    name: str
    description: str
    duration: float
    step: float
    start_time: float
    seed: int
    blocks: tuple[BlockSpec, ...]
    wires: Mapping[str, str]
    record: RecordSpec
    metrics: tuple[MetricSpec, ...]
    report_signals: tuple[str, ...]
    audits: Mapping[str, AuditSpec] = field(default_factory=dict)


@dataclass(frozen=True)
class Comparison:
    """``left op right`` over two cases' metrics (op: ``/`` or ``-``)."""

    name: str
    left: tuple[str, str]
    op: str
    right: tuple[str, str]


@dataclass(frozen=True)
class ReportPlot:
    """``[[report.plots]]``: signals drawn on shared axes, one per element (``"a.x"`` or ``"a.x - b.y"``)."""

    title: str
    signals: tuple[str, ...]
    labels: tuple[str, ...]


@dataclass(frozen=True)
class Study:
    """A loaded study file."""

    path: Path
    sha256: str
    name: str
    description: str
    cases: tuple[CaseConfig, ...]
    comparisons: tuple[Comparison, ...]
    report_format: str = "md"
    settings: tuple[str, ...] = ()
    report_paths: tuple[tuple[str, str], ...] = ()  # (x, y) signal elements, e.g. ("arm.x[0]", "arm.x[2]")
    report_units: Mapping[str, str] = field(default_factory=dict)  # recorded unit -> shown unit
    extends: tuple[Path, ...] = ()  # the files this one extends, nearest first
    report_plots: tuple[ReportPlot, ...] = ()
    report_limits: Mapping[str, tuple[float, ...] | str] = field(default_factory=dict)  # signal -> +-limit
    report_images: str = "svg"

    @property
    def folder(self) -> Path:
        """The folder of the study file (relative paths start here)."""
        return self.path.parent

    @property
    def folders(self) -> tuple[Path, ...]:
        """This file's folder, then those of the files it extends (where plants are looked up)."""
        return (self.folder, *(p.parent for p in self.extends))

    def _repr_html_(self) -> str:
        from .display import study_html

        return study_html(self)

    @classmethod
    def from_toml_string(cls, text: str, folder: Path | str = ".", name: str = "study.toml") -> Study:
        """A study from TOML text (:func:`study_from_toml_string`)."""
        return study_from_toml_string(text, folder, name)

    @classmethod
    def from_dict(cls, data: Mapping, folder: Path | str = ".", name: str = "study.toml") -> Study:
        """A study from its tables as a dict (:func:`study_from_dict`)."""
        return study_from_dict(data, folder, name)

    @classmethod
    def from_file(cls, path: Path | str, settings: Iterable[str] = ()) -> Study:
        """A study file (:func:`load_study`)."""
        return load_study(path, settings)

    def case(self, name: str) -> CaseConfig:
        """The case called ``name``."""
        for case in self.cases:
            if case.name == name:
                return case
        raise StudyError(f"{self.path}: no case named '{name}'" + closest(name, [c.name for c in self.cases]))

    def selected(self, names: Iterable[str] | None = None) -> list[CaseConfig]:
        """The cases called ``names`` (every case if none), in that order; an unknown name raises."""
        return [self.case(n) for n in names] if names else list(self.cases)


# --- loading ---------------------------------------------------------------


def parse_setting(text: str) -> tuple[list[str], Any]:
    """Parse ``--set key.path=value``; the value is TOML, else a bare string."""
    if "=" not in text:
        raise StudyError(f"--set {text!r}: expected key=value (e.g. plant.parameters.m=2.0)")
    path, _, raw = text.partition("=")
    keys = [k.strip() for k in path.strip().split(".")]
    if not all(keys):
        raise StudyError(f"--set {text!r}: empty key in '{path}'")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise StudyError(f"--set {text!r}: the value is nested too deeply") from None
    return keys, value


def apply_setting(data: dict, keys: list[str], value: Any, text: str) -> None:
    """Set ``keys`` to ``value`` in the study's tables; a block or case that does not exist is refused
    (a typo must not create one), unless the setting gives a new block its ``type``."""
    for section in ("blocks", "cases"):
        names = data.get(section) or {}
        if len(keys) > 1 and keys[0] == section and keys[1] not in names:
            if section == "blocks" and keys[2:] == ["type"]:
                break
            kind = "block" if section == "blocks" else "case"
            raise StudyError(f"--set {text}: the study has no {kind} '{keys[1]}'" + closest(keys[1], names))
    table = data
    for k in keys[:-1]:
        table = table.setdefault(k, {})
        if not isinstance(table, dict):
            raise StudyError(f"--set {text}: '{k}' is not a table")
    table[keys[-1]] = value


def _merge_study(base: dict, override: Mapping) -> dict:
    """A study layer (an extending file, a case) over its base: :func:`_merge`, except that a block
    whose ``type`` the layer changes is the layer's table alone: the base's parameters were another
    type's (a ``PID``'s ``kp`` means nothing to a ``JointPD``)."""
    blocks, replacing = base.get("blocks"), override.get("blocks")
    if isinstance(blocks, dict) and isinstance(replacing, Mapping):
        changed = [
            name
            for name, table in replacing.items()
            if isinstance(table, Mapping)
            and isinstance(blocks.get(name), dict)
            and "type" in table
            and table["type"] != blocks[name].get("type")
        ]
        if changed:
            base = {**base, "blocks": {k: v for k, v in blocks.items() if k not in changed}}
    return _merge(base, override)


def _merge(base: dict, override: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in override.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read(path: Path) -> tuple[dict, bytes]:
    if not path.is_file():
        raise StudyError(f"study file not found: {path}")
    return _parse(path.read_bytes(), path)


def _parse(raw_bytes: bytes, path: Path) -> tuple[dict, bytes]:
    try:
        return tomllib.loads(raw_bytes.decode("utf-8")), raw_bytes
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: not valid TOML: {exc}") from exc
    except RecursionError:
        raise StudyError(f"{path}: not a study file: its arrays or tables are nested too deeply") from None


REPLACED_BY_EXTENSION = ("cases", "comparisons")


def names_fmu_file(ref: str) -> bool:
    """Whether a block's ``fmu`` is a path (``*.fmu``, or with a ``/``: a file or a plant folder),
    relative to the study file, rather than a plant name."""
    return ref.endswith(".fmu") or "/" in ref


def _fmu_tables(data: dict) -> Iterator[dict]:
    """The tables of a study file that may name an FMU: the plant and blocks, also inside cases."""
    for scope in (data, *(c for c in (data.get("cases") or {}).values() if isinstance(c, dict))):
        if isinstance(scope.get("plant"), dict):
            yield scope["plant"]
        yield from (b for b in (scope.get("blocks") or {}).values() if isinstance(b, dict))


def _rebase_fmu_files(data: dict, folder: Path, study_folder: Path) -> None:
    """Make a base file's relative ``.fmu`` paths relative to the extending study's folder.

    A path in a file is relative to that file; the study resolves FMU paths
    from its own folder, so a base's paths are rewritten to mean the same file.
    """
    for table in _fmu_tables(data):
        ref = table.get("fmu")
        if isinstance(ref, str) and names_fmu_file(ref) and not Path(ref).is_absolute():
            table["fmu"] = os.path.relpath((folder / ref).resolve(), study_folder.resolve())


def read_chain(path: Path, text: str | None = None) -> tuple[dict, str, tuple[Path, ...]]:
    """The study's tables over those of the files it extends (``[study] extends``), its hash and the chain.

    ``text``: the study's TOML itself, for a study that is not a file (``path``
    then names it in errors, and its folder is where relative paths start).

    Tables merge key by key, this file's values winning, except ``[cases]``
    and ``[comparisons]``: a file that has them replaces the base's; and a
    block whose ``type`` this file changes takes none of the base's keys. The hash
    covers every file of the chain, so editing a base changes the study's
    identity.
    """
    data, raw = _read(path) if text is None else _parse(text.encode("utf-8"), path)
    digest = hashlib.sha256(raw)
    chain: list[Path] = []
    layers = [data]
    current = path
    while isinstance(layers[-1].get("study"), dict) and "extends" in layers[-1]["study"]:
        target = layers[-1]["study"]["extends"]
        if not isinstance(target, str):
            raise StudyError(f"{current}: study.extends: expected a file name, got {target!r}")
        base = (current.parent / target).resolve()
        if base in chain or base == path.resolve():
            raise StudyError(f"{current}: study.extends: '{target}' extends itself through {base.name}")
        if not base.is_file():
            raise StudyError(f"{current}: study.extends: no study file {base}")
        base_data, base_raw = _read(base)
        _rebase_fmu_files(base_data, base.parent, path.parent)
        digest.update(b"\0" + base_raw)
        chain.append(base)
        layers.append(base_data)
        current = base
    merged = layers[-1]
    for layer in reversed(layers[:-1]):
        # A file that names its own cases (or comparisons) replaces the base's list: it says which runs it is.
        base = {k: v for k, v in merged.items() if k not in REPLACED_BY_EXTENSION or k not in layer}
        merged = _merge_study(base, layer)
    merged.get("study", {}).pop("extends", None)
    return merged, digest.hexdigest(), tuple(chain)


def load_study(path: Path | str, settings: Iterable[str] = ()) -> Study:
    """Read and check a study file.

    Parameters
    ----------
    path
        The ``.toml`` file.
    settings
        ``key.path=value`` overrides applied before checking (``--set``).

    Raises
    ------
    StudyError
        Naming the file, the key and what was expected.
    """
    path = Path(path)
    data, digest, chain = read_chain(path)
    return _study_from(path, data, digest, chain, tuple(settings))


def study_from_toml_string(text: str, folder: Path | str = ".", name: str = "study.toml",
                           settings: Iterable[str] = ()) -> Study:  # fmt: skip
    """A study from TOML text, as if it were the file ``folder/name`` (where its relative paths, the
    files it extends and its ``module:Class`` blocks are looked up; errors name it so).

    Raises
    ------
    StudyError
        As :func:`load_study`.
    """
    path = Path(folder).resolve() / name
    data, digest, chain = read_chain(path, text)
    return _study_from(path, data, digest, chain, tuple(settings))


def study_from_dict(data: Mapping, folder: Path | str = ".", name: str = "study.toml",
                    settings: Iterable[str] = ()) -> Study:  # fmt: skip
    """A study from its tables as a dict (what ``tomllib.loads`` gives of a study file), as
    :func:`study_from_toml_string`.

    Raises
    ------
    StudyError
        As :func:`load_study`, or for a value TOML cannot hold.
    """
    import tomli_w

    try:
        text = tomli_w.dumps(dict(data))
    except (TypeError, ValueError) as exc:
        raise StudyError(f"{Path(folder) / name}: not a study's tables: {exc}") from None
    return study_from_toml_string(text, folder, name, settings)


def _study_from(path: Path, data: dict, digest: str, chain: tuple[Path, ...], settings: tuple[str, ...]) -> Study:
    """The checked study of ``data`` (its file's tables over its bases', ``settings`` to apply)."""
    for text in settings:
        keys, value = parse_setting(text)
        apply_setting(data, keys, value, text)
    check_table(data, _TOP, path, "")
    cases_raw = data.pop("cases", {})
    comparisons_raw = data.pop("comparisons", {})
    report = check_table(data.get("report", {}), _REPORT, path, "report")
    fmt = report.get("format", "md")
    if fmt not in ("md", "html"):
        raise StudyError(f"{path}: report.format: expected 'md' or 'html', got {fmt!r}")
    if cases_raw:
        cases = []
        for name, override in cases_raw.items():
            if not CASE_NAME.match(name):
                raise StudyError(
                    f"{path}: cases.{name!r}: a case name is letters, digits, '_' and '-' (it names the case's "
                    "folder in the results)"
                )
            check_table(override, _CASE, path, f"cases.{name}")
            merged = _merge_study(data, {k: v for k, v in override.items() if k != "description"})
            cases.append(_case_or_base(data, merged, path, name, override.get("description", "")))
    else:
        cases = [_case(data, path, DEFAULT_CASE, "", "")]
    study = data["study"]
    comparisons = tuple(_comparison(n, t, path, cases) for n, t in comparisons_raw.items())
    return Study(
        path=path.resolve(),
        sha256=digest,
        extends=chain,
        name=study.get("name", path.stem),
        description=study.get("description", ""),
        cases=tuple(cases),
        comparisons=comparisons,
        report_format=fmt,
        settings=settings,
        report_paths=_report_paths(report.get("paths", []), path),
        report_units=MappingProxyType(_report_units(report.get("units", {}), path)),
        report_plots=_report_plots(report.get("plots", []), path),
        report_limits=MappingProxyType(_report_limits(report.get("limits", {}), path)),
        report_images=_report_images(report.get("images", "svg"), path),
    )


def _report_plots(plots: list, path: Path) -> tuple[ReportPlot, ...]:
    """``[[report.plots]] title = "...", signals = ["a.x", "b.y - c.z"], labels = [...]``, checked."""
    out = []
    for i, entry in enumerate(plots):
        where = f"{path}: report.plots[{i}]"
        if not isinstance(entry, dict):
            raise StudyError(f"{where}: expected a table with title, signals and labels")
        unknown = set(entry) - {"title", "signals", "labels"}
        if unknown:
            raise StudyError(f"{where}.{sorted(unknown)[0]}: unknown key (title, signals, labels)")
        signals = entry.get("signals")
        if not (isinstance(signals, list) and signals and all(isinstance(s, str) for s in signals)):
            raise StudyError(f'{where}.signals: expected a list of signals, e.g. ["reference.e", "a.y - b.y"]')
        for signal in signals:
            if len(signal.split(" - ")) > 2 or not all(part.strip() for part in signal.split(" - ")):
                raise StudyError(f"{where}.signals: {signal!r}: a signal, or the difference of two ('a.x - b.y')")
        labels = entry.get("labels", signals)
        if not (isinstance(labels, list) and len(labels) == len(signals) and all(isinstance(x, str) for x in labels)):
            raise StudyError(f"{where}.labels: expected one label (a string) per signal")
        title = entry.get("title", ", ".join(signals))
        if not isinstance(title, str):
            raise StudyError(f"{where}.title: expected a string")
        out.append(ReportPlot(title, tuple(signals), tuple(labels)))
    return tuple(out)


def _report_limits(limits: dict, path: Path) -> dict[str, tuple[float, ...] | str]:
    """``[report] limits = { "plant.tau_m" = "plant.torque_limit" }`` (a block's recorded value or an FMU's
    parameter) or numbers: +-limit lines."""
    out: dict[str, tuple[float, ...] | str] = {}
    for signal, limit in limits.items():
        numbers = [limit] if isinstance(limit, int | float) and not isinstance(limit, bool) else limit
        if isinstance(limit, str) and "." in limit:
            out[signal] = limit
        elif (
            isinstance(numbers, list)
            and numbers
            and all(isinstance(x, int | float) and not isinstance(x, bool) and x > 0 for x in numbers)
        ):
            out[signal] = tuple(float(x) for x in numbers)
        else:
            raise StudyError(
                f'{path}: report.limits."{signal}": expected a positive number, one per element, or an FMU '
                f'block\'s parameter ("plant.torque_limit"), got {limit!r}'
            )
    return out


def _report_images(images: str, path: Path) -> str:
    if images not in IMAGE_FORMATS:
        raise StudyError(f"{path}: report.images: expected one of {', '.join(IMAGE_FORMATS)}, got {images!r}")
    return images


def _report_paths(paths: list, path: Path) -> tuple[tuple[str, str], ...]:
    """``[report] paths = [["a.x[0]", "a.x[2]"], ...]``: element against element, one plot each."""
    out = []
    for i, entry in enumerate(paths):
        if not (isinstance(entry, list) and len(entry) == 2 and all(isinstance(e, str) for e in entry)):
            raise StudyError(
                f"{path}: report.paths[{i}]: expected a pair of signal elements, "
                f'e.g. ["arm.x[0]", "arm.x[2]"], got {entry!r}'
            )
        out.append((entry[0], entry[1]))
    return tuple(out)


def _report_units(units: dict, path: Path) -> dict[str, str]:
    """``[report] units = { m = "cm" }``: the unit a recorded unit is shown in (a scale of it, cosim.units)."""
    from .units import conversion

    for recorded, shown in units.items():
        converted = conversion(recorded, shown) if isinstance(shown, str) else None
        if converted is None or converted[1]:
            raise StudyError(
                f"{path}: report.units.{recorded}: cannot show '{recorded}' in {shown!r}: the plots scale a "
                "unit into another of the same kind (m in cm, rad/s in deg/s), without offsets"
            )
    return dict(units)


def _case_or_base(base: dict, merged: dict, path: Path, name: str, description: str) -> CaseConfig:
    """Case ``name``; its error says "(in cases.NAME)" only when the base tables alone do not have it."""
    try:
        return _case(merged, path, name, description, f"cases.{name}")
    except StudyError as exc:
        try:
            _case(base, path, name, description, "")
        except StudyError as base_exc:
            if str(exc) == f"{base_exc} (in cases.{name})":
                raise base_exc from None  # the base's own error: no case is to blame
        raise


def _case(data: dict, path: Path, name: str, description: str, origin: str) -> CaseConfig:
    where = f" (in {origin})" if origin else ""
    try:
        study = check_table(data["study"], _STUDY, path, "study")
        blocks = _blocks(data, path)
        wires = _wires(data.get("wires", {}), path)
        record = check_table(data.get("record", {}), _RECORD, path, "record")
        metrics = tuple(_metric(n, t, path) for n, t in data.get("metrics", {}).items())
        audits = {n: spec for n, t in data.get("audits", {}).items() if (spec := _audit(n, t, path)) is not None}
        report = data.get("report", {})
    except StudyError as exc:
        raise StudyError(f"{exc}{where}") from None
    _check_numbers(study, record, path, where)
    signals = record.get("signals", [])
    if not all(isinstance(s, str) for s in signals):
        raise StudyError(f"{path}: record.signals: expected an array of strings{where}")
    return CaseConfig(
        name=name,
        description=description,
        duration=float(study["duration"]),
        step=float(study["step"]),
        start_time=float(study.get("start_time", 0.0)),
        seed=int(study.get("seed", 0)),
        blocks=blocks,
        wires=MappingProxyType(wires),
        record=RecordSpec(tuple(signals), record.get("decimation", 1), record.get("chunk_rows", 10_000)),
        metrics=metrics,
        report_signals=tuple(report.get("signals", [])),
        audits=MappingProxyType(audits),
    )


def _check_numbers(study: dict, record: dict, path: Path, where: str) -> None:
    """The run's numbers: a finite positive step, a finite duration of whole steps, a seed, record sizes."""
    from .master import ticks_for

    step, duration = study["step"], study["duration"]
    if not (math.isfinite(step) and step > 0):
        raise StudyError(f"{path}: study.step: a positive number of seconds, got {step!r}{where}")
    if not (math.isfinite(duration) and duration >= 0):
        raise StudyError(f"{path}: study.duration: a finite number of seconds >= 0, got {duration!r}{where}")
    try:
        ticks_for(duration, step)
    except InputError as exc:
        raise StudyError(f"{path}: study.duration: {exc}{where}") from None
    seed = study.get("seed", 0)
    if not 0 <= seed < 2**63:
        raise StudyError(f"{path}: study.seed: a whole number from 0 to 2^63 - 1, got {seed}{where}")
    for name in ("decimation", "chunk_rows"):
        if record.get(name, 1) < 1:
            raise StudyError(f"{path}: record.{name}: must be >= 1, got {record[name]}{where}")


def _blocks(data: dict, path: Path) -> tuple[BlockSpec, ...]:
    tables = {}
    if "plant" in data:
        tables["plant"] = ("plant", data["plant"])
    for name, table in data.get("blocks", {}).items():
        if name in tables:
            raise StudyError(f"{path}: blocks.{name}: the name 'plant' is taken by [plant]")
        tables[name] = (f"blocks.{name}", table)
    specs = []
    for name, (dotted, table) in tables.items():
        check_table(table, _BLOCK, path, dotted)
        kind = table.get("type", "FMU" if dotted == "plant" else None)
        if kind is None:
            raise StudyError(f"{path}: {dotted}.type: required key is missing")
        if kind == "FMU" and "fmu" not in table:
            raise StudyError(
                f"{path}: {dotted}.fmu: required for an FMU block (a plant name under fmus/ or a path to an .fmu file)"
            )
        if kind != "FMU":
            extra = [k for k in _FMU_ONLY if k in table]
            if extra:
                raise StudyError(f"{path}: {dotted}.{extra[0]}: only FMU blocks take this key")
        if table.get("fmi_version", 3) not in (2, 3):
            raise StudyError(f"{path}: {dotted}.fmi_version: expected 2 or 3")
        if table.get("interface", INTERFACES[0]) not in INTERFACES:
            interface = table["interface"]
            raise StudyError(f"{path}: {dotted}.interface: '{interface}'{closest(interface, INTERFACES)}")
        specs.append(
            BlockSpec(
                name=name,
                type=kind,
                period=table.get("period", 1),
                offset=table.get("offset", 0),
                parameters=MappingProxyType(dict(table.get("parameters", {}))),
                fmu=table.get("fmu"),
                fmi_version=table.get("fmi_version", 3),
                start=MappingProxyType(dict(table.get("start", {}))),
                feedthrough=table.get("feedthrough"),
                logging=table.get("logging", False),
                ports=MappingProxyType(dict(table.get("ports", {}))),
                interface=table.get("interface"),
                solver=MappingProxyType(dict(table.get("solver", {}))),
            )
        )
    if not specs:
        raise StudyError(f"{path}: the study has neither [plant] nor [blocks]")
    return tuple(specs)


def _wires(table: dict, path: Path) -> dict[str, str]:
    for dest, source in table.items():
        if not isinstance(source, str):
            raise StudyError(f"{path}: wires.\"{dest}\": expected a string 'block.port', got {source!r}")
    return dict(table)


def _metric(name: str, table: Any, path: Path) -> MetricSpec:
    check_table(table, _METRIC, path, f"metrics.{name}")
    if table["kind"] not in METRIC_KINDS:
        raise StudyError(f"{path}: metrics.{name}.kind: '{table['kind']}'" + closest(table["kind"], METRIC_KINDS))
    minus = table.get("minus", [])
    minus = [minus] if isinstance(minus, str) else minus
    plus = table.get("plus", [])
    if not all(isinstance(s, str) for s in [*minus, *plus]):
        raise StudyError(f"{path}: metrics.{name}: plus and minus name signals (strings)")
    every = table.get("every")
    if every is not None and every <= 0:
        raise StudyError(f"{path}: metrics.{name}.every: must be > 0 (a window length in s), got {every}")
    elements = table.get("elements")
    if elements is not None and (not elements or not all(type(e) is int and e >= 0 for e in elements)):
        raise StudyError(f"{path}: metrics.{name}.elements: a non-empty list of element indices (0, 1, ...)")
    _check_steady(name, table, path)
    return MetricSpec(
        name,
        table["kind"],
        table["signal"],
        tuple(minus),
        tuple(plus),
        table.get("start"),
        table.get("stop"),
        float(table.get("scale", 1.0)),
        bool(table.get("norm", False)),
        None if every is None else float(every),
        float(table.get("above", 0.0)),
        bool(table.get("from_first", False)),
        None if elements is None else tuple(elements),
        table.get("target"),
        float(table.get("band", 0.1)),
    )


def _check_steady(name: str, table: Any, path: Path) -> None:
    """``target`` and ``band`` belong to ``steady_distance``, which needs a positive target."""
    if table["kind"] != "steady_distance":
        for key_name in ("target", "band"):
            if key_name in table:
                raise StudyError(f"{path}: metrics.{name}.{key_name}: only a steady_distance metric takes it")
        return
    if table.get("target") is None or table["target"] <= 0:
        raise StudyError(f"{path}: metrics.{name}.target: steady_distance needs the speed to hold (> 0)")
    if not 0 < table.get("band", 0.1) < 1:
        raise StudyError(f"{path}: metrics.{name}.band: a fraction of the target, between 0 and 1")


def _audit(name: str, table: Any, path: Path) -> AuditSpec | None:
    """The audit's table as its kind's spec; None when ``enabled = false`` (an extending study's way to drop one)."""
    where = f"{path}: audits.{name}"
    if not isinstance(table, dict):
        raise StudyError(f"{where}: expected a table")
    enabled = table.get("enabled", True)
    if not isinstance(enabled, bool):
        raise StudyError(f"{where}.enabled: expected true or false, got {enabled!r}")
    if not enabled:
        return None
    try:
        return audit_spec(name, {k: v for k, v in table.items() if k != "enabled"})
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None


def _comparison(name: str, text: Any, path: Path, cases: list[CaseConfig]) -> Comparison:
    where = f"{path}: comparisons.{name}"
    match = _COMPARISON.match(text) if isinstance(text, str) else None
    if not match:
        raise StudyError(f"{where}: expected 'case.metric / case.metric' (or '-'), got {text!r}")
    by_name = {c.name: c for c in cases}
    left, op, right = (match[1], match[2]), match[3], (match[4], match[5])
    for case_name, metric in (left, right):
        if case_name not in by_name:
            raise StudyError(f"{where}: no case named '{case_name}'" + closest(case_name, by_name))
        metrics = [m.name for m in by_name[case_name].metrics]
        if metric not in metrics:
            raise StudyError(f"{where}: case '{case_name}' has no metric '{metric}'" + closest(metric, metrics))
    return Comparison(name, left, op, right)

"""Running a study: build each case's diagram, run it, compute its metrics,
and write ``summary.json``, the logs and the report into one folder.

The result is a :class:`~cosim.results.StudyResult`, whose ``to_json`` is
the ``summary.json`` contract.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import platform
import re
import signal as signals_os
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from . import registry
from .audits import MONITORED, Verdict, check_audits, monitors_for, run_audits
from .diagram import Diagram
from .errors import CosimError, DiagramError, InputError, Interrupted, RunError, StudyError, closest
from .fmu import FmuBlock, FmuFile, open_fmu
from .fmubuild import build_fmu, find_plant, is_plant_name, load_plant_spec, plant_data_file, source_digest
from .master import Master, TickProfile, ticks_for
from .metrics import check_metric_window, compare, compute_metric
from .monitors import MONITOR_BLOCK
from .progress import ProgressBar
from .recorder import Recorder, declared_bonds, holds_log, load_log, select_signals
from .results import CaseResult, StudyResult
from .study import BlockSpec, CaseConfig, Study, load_study, names_fmu_file

_PACKAGES = ("adaptive-cosim", "fmpy", "numpy", "scipy", "pyarrow")


def _normal(name: str) -> str:
    """A distribution's name as its ``.dist-info`` folder spells it (PEP 503, with underscores)."""
    return re.sub(r"[-_.]+", "_", name).lower()


def installed_versions() -> dict[str, str]:
    """Every distribution's version, from the names of the ``NAME-VERSION.dist-info`` folders on
    ``sys.path``, the first of each name winning (as :mod:`importlib.metadata` finds them).

    A listing of each folder: parsing each package's METADATA, as ``importlib.metadata.version``
    does, imports the email parser and costs about 30 ms of a short run's start.
    """
    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:  # a zip, a missing folder
            continue
        for folder in names:
            if folder.endswith(".dist-info") and "-" in folder:
                name, _, version = folder[: -len(".dist-info")].partition("-")
                found.setdefault(_normal(name), version)
    return found


@cache
def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    found = installed_versions()
    for name in _PACKAGES:
        versions[name] = found.get(_normal(name)) or _metadata_version(name)
    return versions


def _metadata_version(name: str) -> str:
    """The version importlib.metadata finds (an egg, a layout without a dist-info folder)."""
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a result depends on (read once per process)."""
    return dict(_versions())


class FmuFiles:
    """Opened FMU files of one study, shared by its cases and closed together."""

    def __init__(self, study: Study):
        self.study = study
        self._open: dict[Path, FmuFile] = {}

    def path_for(self, spec: BlockSpec, dotted: str) -> Path:
        """The ``.fmu`` a block names: a file, or a plant under ``fmus/`` built here."""
        file = self._file(spec)
        return file if file is not None else build_fmu(self._plant_folder(spec, dotted), spec.fmi_version)

    def content_id(self, spec: BlockSpec, dotted: str) -> str:
        """What a block's FMU is, without building it: a hash of a plant's sources, or of an FMU file.

        A result computed with one plant is then never taken for another's
        (a sweep resumes only runs whose plant is unchanged).
        """
        file = self._file(spec)
        if file is None:
            folder = self._plant_folder(spec, dotted)
            return "sources:" + source_digest(load_plant_spec(folder), spec.fmi_version)[:16]
        if not file.is_file():
            raise StudyError(f"{self.study.path}: {dotted}.fmu: no such file {file}")
        return "file:" + hashlib.sha256(file.read_bytes()).hexdigest()[:16]

    def _file(self, spec: BlockSpec) -> Path | None:
        """The ``.fmu`` file a block names (relative to the study file), None for a plant to build."""
        ref = spec.fmu or ""
        if names_fmu_file(ref):
            path = Path(ref)
            path = path if path.is_absolute() else (self.study.folder / path)
            return None if (path / "fmu.toml").is_file() else path  # a plant folder's path is built
        return None

    def _plant_folder(self, spec: BlockSpec, dotted: str) -> Path:
        ref = spec.fmu or ""
        if not is_plant_name(ref):  # a plant folder's path, relative to the study file
            ref = str(Path(ref) if Path(ref).is_absolute() else self.study.folder / ref)
        try:
            return find_plant(ref, self.plant_search_path())
        except InputError as exc:
            raise StudyError(f"{self.study.path}: {dotted}.fmu: {exc}") from None

    def plant_search_path(self) -> list[Path]:
        """Where the study's plant names are looked up first: ``fmus/`` beside or above each of its files."""
        return [f for d in self.study.folders for f in (d / "fmus", d.parent / "fmus")]

    def plant_data(self, reference: str, where: str) -> Path:
        """The data file (e.g. a robot file) a block parameter names: a plant name, looked up as the
        study's plants are, or a ``.toml`` path relative to the study file.

        Raises
        ------
        StudyError
            Naming ``where``, for no such file or plant, or a plant without a data file.
        """
        if reference.endswith(".toml"):
            path = Path(reference)
            path = path if path.is_absolute() else self.study.folder / path
            if not path.is_file():
                raise StudyError(f"{self.study.path}: {where}: no file {path}")
            return path.resolve()
        try:
            return plant_data_file(reference, self.plant_search_path())
        except InputError as exc:
            raise StudyError(f"{self.study.path}: {where}: {exc}") from None

    def get(self, path: Path) -> FmuFile:
        """Open ``path`` once per study."""
        path = path.resolve() if path.exists() else path
        if path not in self._open:
            self._open[path] = open_fmu(path)
        return self._open[path]

    def close(self) -> None:
        """Remove every extracted FMU."""
        for file in self._open.values():
            file.close()
        self._open.clear()


def fmu_content_ids(study: Study, cases: list[str] | None = None) -> dict[str, str]:
    """``"case.plant"`` -> :meth:`FmuFiles.content_id` for every FMU block of the cases run."""
    fmus = FmuFiles(study)
    selected = study.selected(cases)
    return {
        f"{case.name}.{_dotted(spec)}": fmus.content_id(spec, _dotted(spec))
        for case in selected
        for spec in case.blocks
        if spec.fmu
    }


def _dotted(spec: BlockSpec) -> str:
    return "plant" if spec.name == "plant" else f"blocks.{spec.name}"


def make_block(spec: BlockSpec, fmus: FmuFiles):
    """Construct one block of a study; errors name the study key."""
    where = f"{fmus.study.path}: {_dotted(spec)}"
    try:
        cls = registry.resolve(spec.type, fmus.study.folders)
    except InputError as exc:
        raise StudyError(f"{where}.type: {exc}") from None
    try:
        if issubclass(cls, FmuBlock):
            file = fmus.get(fmus.path_for(spec, _dotted(spec)))
            return cls(
                spec.name,
                file,
                parameters=dict(spec.parameters),
                start=dict(spec.start),
                period=spec.period,
                offset=spec.offset,
                logging=spec.logging,
                feedthrough=spec.feedthrough,
                ports=dict(spec.ports),
                interface=spec.interface,
                solver=dict(spec.solver),
            )
        return cls(spec.name, period=spec.period, offset=spec.offset, **block_parameters(cls, spec, fmus))
    except StudyError:
        raise
    except InputError as exc:
        raise StudyError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise StudyError(f"{where}.parameters: {exc}") from None


def block_parameters(cls: type, spec: BlockSpec, fmus: FmuFiles) -> dict:
    """A Python block's constructor parameters as the study gives them, checked, its plant data files
    found (an absolute path each)."""
    where = f"{fmus.study.path}: {_dotted(spec)}"
    _check_parameters(cls, spec, where)
    parameters = dict(spec.parameters)
    for key in getattr(cls, "plant_data", ()):
        if isinstance(parameters.get(key), str):
            parameters[key] = str(fmus.plant_data(parameters[key], f"{_dotted(spec)}.parameters.{key}"))
    return parameters


def accepted_parameters(cls: type) -> list[str]:
    """Keyword parameters a block class takes: its own, and through ``**kwargs``
    those of its bases up the MRO, or of the block class it ``composes``
    (a class attribute) when it forwards them there."""
    accepted: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(vars(klass)["__init__"]).parameters
        accepted += [
            n
            for n, p in params.items()
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
            and n not in ("self", "name", "period", "offset")
            and n not in accepted
        ]
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            break
        composed = vars(klass).get("composes")  # a block built around another takes its parameters
        if composed is not None:
            accepted += [n for n in accepted_parameters(composed) if n not in accepted]
            break
    return accepted


def _check_parameters(cls: type, spec: BlockSpec, where: str) -> None:
    from .errors import closest

    accepted = accepted_parameters(cls)
    for name in spec.parameters:
        if name not in accepted:
            raise StudyError(
                f"{where}.parameters.{name}: {spec.type} has no parameter '{name}'" + closest(name, accepted)
            )


def build_case(study: Study, case: CaseConfig, fmus: FmuFiles):
    """The case's blocks wired into a checked diagram, every key of the case resolved against it.

    Returns
    -------
    blocks, built
        The blocks (to close after the run) and the built diagram.

    Raises
    ------
    StudyError
        Naming the file and key: a wire, a recorded signal, a metric's signals
        or window, an audit's signals, bond or storage-audit keys.
    """
    blocks = []
    try:
        for spec in case.blocks:
            blocks.append(make_block(spec, fmus))
        built = _wired(study, case, blocks, dict(case.wires))
        _check_case(study, case, built, blocks)
        monitor = monitors_for(
            case.audits,
            built.ports,
            declared_bonds(built),
            {b.name: (b.period, b.offset, b.continuous_outputs) for b in blocks},
        )
        if monitor is not None:  # the audits' on-line monitor joins the diagram, reading what they audit
            if monitor.name in {b.name for b in blocks}:
                raise StudyError(f"{study.path}: a block is named '{monitor.name}', the name of the audits' monitor")
            blocks.append(monitor)
            built = _wired(study, case, blocks, dict(case.wires) | monitor.wires())
    except BaseException:
        for block in blocks:
            block.close()
        raise
    return blocks, built


def _status(error: CosimError | None, results: dict[str, CaseResult]) -> str:
    """The study's status: its error's, else ``audit_failed`` when an audit's verdict is not the expected one."""
    if error is not None:
        return "interrupted" if isinstance(error, Interrupted) else "failed"
    return "audit_failed" if any(c.audits_ok is False for c in results.values()) else "ok"


def _wired(study: Study, case: CaseConfig, blocks: list, wires: dict[str, str]):
    """The blocks wired (input -> output) into a built diagram; a wiring error names the study's wires."""
    diagram = Diagram()
    try:
        for block in blocks:
            diagram.add(block)
        for dest, source in wires.items():
            diagram.connect(source, dest)
        return diagram.build()
    except DiagramError as exc:
        which = f" (case '{case.name}')" if len(study.cases) > 1 else ""
        raise StudyError(f"{study.path}: wires: {exc}{which}") from None


def recorded_patterns(case: CaseConfig) -> list[str]:
    """What a case records: its ``record.signals`` (every signal when empty) and its audits' monitors."""
    patterns = list(case.record.signals)
    if patterns:
        monitored = (name for name, audit in case.audits.items() if isinstance(audit, MONITORED))
        patterns += [f"{MONITOR_BLOCK}.{name}_*" for name in monitored]
    return patterns


def _check_report(study: Study, built) -> None:
    """The report's plots and limits name signals of the diagram (a typo is refused before the run)."""
    signals = list(built.slices)
    for i, plot in enumerate(study.report_plots):
        for part in (p.strip() for signal in plot.signals for p in signal.split(" - ")):
            if part not in signals:
                raise StudyError(
                    f"{study.path}: report.plots[{i}].signals: no signal '{part}'" + closest(part, signals)
                )
    for signal in study.report_limits:
        if signal not in signals:
            raise StudyError(f'{study.path}: report.limits."{signal}": no such signal' + closest(signal, signals))


def _check_case(study: Study, case: CaseConfig, built, blocks: list) -> None:
    """Every metric and audit key of ``case`` against its built diagram (``build_case``)."""
    ticks_for(case.duration, case.step)
    recorded = select_signals(built, list(case.record.signals))
    t_end = case.start_time + case.duration
    for metric in case.metrics:
        named = [("signal", metric.signal)] + [("plus", s) for s in metric.plus]
        for label, name in named + [("minus", s) for s in metric.minus]:
            if name not in recorded:
                raise StudyError(
                    f"{study.path}: metrics.{metric.name}.{label}: '{name}' is not "
                    "a recorded signal" + closest(name, recorded)
                )
            if built.ports[name].kind == "String":
                raise StudyError(f"{study.path}: metrics.{metric.name}.{label}: '{name}' is text (a String port)")
        width = built.ports[metric.signal].size
        if metric.elements is not None and max(metric.elements) >= width:
            raise StudyError(
                f"{study.path}: metrics.{metric.name}.elements: '{metric.signal}' has {width} element(s), "
                f"so {max(metric.elements)} is out of range"
            )
        try:
            check_metric_window(metric, case.start_time, t_end)
        except StudyError as exc:
            raise StudyError(f"{study.path}: {exc}") from None
    _check_report(study, built)
    try:
        check_audits(
            case.audits, {b.name: b.metadata() for b in blocks}, recorded, declared_bonds(built), list(built.slices)
        )
    except StudyError as exc:
        raise StudyError(f"{study.path}: case '{case.name}': {exc}") from None


def fresh_folder(default: Path) -> Path:
    """The default result folder, or ``NAME-2``, ``NAME-3``... if it holds results already: running a
    command again never overwrites a run nor is refused. An explicit ``--out`` is guarded instead."""
    folder, n = default, 1
    while folder.exists() and any(folder.iterdir()):
        n += 1
        folder = default.with_name(f"{default.name}-{n}")
    return folder


def run(
    study: Study | Path | str,
    out: Path | str | None = None,
    cases: list[str] | None = None,
    *,
    settings: list[str] | tuple[str, ...] = (),
    report: bool = True,
    progress: bool = False,
    fused: bool | None = None,
) -> StudyResult:
    """Run a study from Python, as ``cosim run`` does: every case, its metrics, audits and report.

    Parameters
    ----------
    study
        A :class:`~cosim.study.Study` (``Study.from_dict``, ``Study.from_toml_string``)
        or the path of a study file.
    out
        The result folder; default ``results/<study name>`` (``-2``, ``-3``... if used).
    cases
        Only these cases (default: all).
    settings
        ``key.path=value`` overrides, as ``--set`` (only with a path).
    report, progress, fused
        As :func:`run_study`.

    Returns
    -------
    StudyResult
        ``result.case("pd").metrics``, ``result.audits``, ``result.log("pd")``;
        a failed run is in ``result.error`` (``result.assert_ok()`` raises it).
    """
    if not isinstance(study, Study):
        study = load_study(study, settings)
    elif settings:
        raise InputError("settings apply to a study file; set them in the Study's tables instead")
    folder = fresh_folder(Path("results") / study.name) if out is None else Path(out)
    return run_study(study, folder, cases, progress=progress, report=report, fused=fused)


def run_study(
    study: Study,
    out_dir: Path | str,
    cases: list[str] | None = None,
    progress: bool = True,
    report: bool = True,
    profile: bool = False,
    check_contract: bool = False,
    check_disk: bool = True,
    fused: bool | None = None,
) -> StudyResult:
    """Run a study's cases one after the other and write the result folder.

    Never raises for a failed run: the error is in the returned
    :class:`~cosim.results.StudyResult` and in ``summary.json``, which is
    always written. With ``profile``, each case's result gets the time per
    tick of every block method and of the recorder
    (:class:`cosim.master.TickProfile`). With ``check_contract``, every block
    is held to the block contract at every firing (:mod:`cosim.contract`).
    With ``check_disk``, the cases' logs are estimated before any runs and
    refused if they would not fit on the output folder's disk. ``fused``: as
    :meth:`cosim.master.Master.run` (None: the fused C loop where it pays;
    False: every block from Python; the same results bit for bit).

    Raises
    ------
    StudyError, InputError
        Before anything runs or is written, for a case the study does not
        have or an output folder that already holds one of the cases' logs
        (whose ``summary.json`` is then left as it was).
    """
    out = Path(out_dir)
    selected = study.selected(cases)
    for case in selected:
        if holds_log(out / case.name / "log"):
            raise InputError(
                f"{out / case.name / 'log'} already holds a log; choose another output folder, or --force to "
                "move the earlier results aside (nothing was run or overwritten)"
            )
    earlier = _earlier_results(study, out, [c.name for c in selected])
    out.mkdir(parents=True, exist_ok=True)
    wall = time.perf_counter()
    # Cases run into a folder that holds other cases of the same study join its summary.
    results: dict[str, CaseResult] = dict(earlier.cases) if earlier else {}
    audits: dict[str, dict[str, Verdict]] = dict(earlier.audits) if earlier else {}
    logs: dict[str, Path] = dict(earlier.logs) if earlier else {}
    error: CosimError | None = None
    fmus = FmuFiles(study)
    prepared: list[tuple[CaseConfig, list, Any]] = []
    try:
        # Every case is built and checked before the first one runs: a typo in
        # the last case's audit must not cost the first case's simulation.
        for case in selected:
            prepared.append((case, *build_case(study, case, fmus)))
        if check_disk:
            check_disk_space(study, [(case, built) for case, _, built in prepared], out)
        for case, blocks, built in prepared:
            ran = _run_case(study, case, out, blocks, built, progress, profile, check_contract, fused)
            results[case.name] = ran.result
            if ran.verdicts:
                audits[case.name] = ran.verdicts
            if ran.result.rows:
                logs[case.name] = out / ran.result.log
            if ran.error is not None:
                error = ran.error
                break
    except CosimError as exc:
        error = exc
    except KeyboardInterrupt:  # between cases, or while building them: the summary still says what ran
        error = Interrupted("interrupted by the user" + (" before the first case ran" if not results else ""))
    finally:
        with ctrl_c_noted() as late:  # the summary below must be written, whenever the Ctrl-C comes
            for _, blocks, _ in prepared:
                for block in blocks:
                    block.close()
            fmus.close()
    with ctrl_c_noted() as later:
        result = _summary(study, out, error, results, audits, logs, wall)
        if late or later:
            result = _interrupted_after_the_runs(result)
    if report and logs:
        from .report import write_report

        try:
            result = result.replace(report=str(write_report(study, result)))
        except Exception as exc:  # noqa: BLE001 - a plotting problem must not lose the results
            result = result.replace(report_error=f"{type(exc).__name__}: {exc}")
        except KeyboardInterrupt:  # the runs and their figures are complete; the report is not
            stopped = Interrupted("interrupted by the user while writing the report (the runs are complete)")
            result = result.replace(
                status="interrupted",
                error=result.error or str(stopped),
                exception=result.exception or stopped,
                report_error=str(stopped),
            )
        result.write()
    return result


@contextmanager
def ctrl_c_noted():
    """Hold a Ctrl-C over bookkeeping that must finish (closing the runs, writing their summary): the
    ``with`` target is a list that holds True if one came. In the main thread only (where Python
    handles signals); elsewhere nothing is held."""
    seen: list[bool] = []
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous = signals_os.signal(signals_os.SIGINT, lambda *_: seen.append(True))
    try:
        yield seen
    finally:
        signals_os.signal(signals_os.SIGINT, previous)


def _summary(study: Study, out: Path, error, results: dict, audits: dict, logs: dict, wall: float) -> StudyResult:
    """The study's result from its cases', written to ``summary.json``."""
    results = {c.name: results[c.name] for c in study.cases if c.name in results}  # the study's order
    case_metrics = {name: c.metrics for name, c in results.items() if c.metrics}
    result = StudyResult(
        study=str(study.path),
        out_dir=out,
        status=_status(error, results),
        error=None if error is None else str(error),
        sim_time_s=sum((c.sim_time_s for c in results.values()), 0.0),
        wall_time_s=time.perf_counter() - wall,
        cases=results,
        comparisons={c.name: compare(c, case_metrics) for c in study.comparisons},
        audits=audits,
        settings=tuple(study.settings),
        versions=package_versions(),
        logs=logs,
        exception=error,
    )
    result.write()
    return result


def _interrupted_after_the_runs(result: StudyResult) -> StudyResult:
    """A Ctrl-C came while the runs were closed or summed up: said so, the results kept as complete."""
    if result.status != "ok":
        return result
    stopped = Interrupted("interrupted by the user after the runs (their results are complete)")
    result = result.replace(status="interrupted", error=str(stopped), exception=stopped)
    result.write()
    return result


ROW_OVERHEAD_BYTES = 16  # tick and t


def log_bytes(case: CaseConfig, built) -> int:
    """An upper estimate of a case's log on disk: its rows times 8 bytes per recorded value (Parquet's
    compression gives some back on smooth signals; none is counted)."""
    rows = ticks_for(case.duration, case.step) // case.record.decimation + 1
    columns = sum(built.ports[s].size for s in select_signals(built, recorded_patterns(case)))
    return rows * (ROW_OVERHEAD_BYTES + 8 * columns)


def check_disk_space(study: Study, cases: list, out: Path) -> None:
    """Refuse, before anything runs, logs that would fill the output folder's disk.

    Raises
    ------
    InputError
        Naming the estimate, the free space and the keys that set the size.
    """
    import shutil

    needed = sum(log_bytes(case, built) for case, built in cases)
    probe = out if out.exists() else next((p for p in out.parents if p.exists()), Path("."))
    free = shutil.disk_usage(probe).free
    if needed > 0.9 * free:
        biggest = max(cases, key=lambda item: log_bytes(*item))[0]
        raise InputError(
            f"{study.path}: the logs would take about {needed / 1e9:.3g} GB and {probe} has {free / 1e9:.3g} GB "
            f"free (case '{biggest.name}': study.duration = {biggest.duration:g} s at step {biggest.step:g} s, "
            f"record.decimation = {biggest.record.decimation}); shorten the run, record fewer signals or a "
            "coarser decimation, or pass --ignore-disk-space (nothing was run)"
        )


def _earlier_results(study: Study, out: Path, running: list[str]) -> StudyResult | None:
    """The results already in ``out`` that a run of ``running`` joins: other cases of the same study.

    Raises
    ------
    InputError
        If ``out`` holds the results of another study, or a summary that cannot be read.
    """
    summary = out / "summary.json"
    if not summary.is_file():
        return None
    try:
        earlier = StudyResult.read(out)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{summary}: cannot be read ({exc}); choose another output folder, or --force") from None
    if earlier.study != str(study.path):
        raise InputError(
            f"{out} holds the results of another study ({earlier.study}); choose another output folder, or "
            "--force to move them aside (nothing was run or overwritten)"
        )
    kept = {name: case for name, case in earlier.cases.items() if name not in running}
    return earlier.replace(
        cases=kept,
        audits={k: v for k, v in earlier.audits.items() if k in kept},
        logs={k: v for k, v in earlier.logs.items() if k in kept},
    )


@dataclass(frozen=True)
class _CaseRun:
    """What running one case gave: its result, its audits' verdicts and the error that stops the study."""

    result: CaseResult
    verdicts: dict[str, Verdict]
    error: CosimError | None


def _run_case(
    study: Study,
    case: CaseConfig,
    out: Path,
    blocks: list,
    built,
    progress: bool,
    profile: bool = False,
    check_contract: bool = False,
    fused: bool | None = None,
) -> _CaseRun:
    """Run one built case (``build_case``), record it and evaluate its metrics and audits.

    A failure in the metrics or audits marks the case failed and keeps its
    result (and its log). The case's blocks are closed when it ends.
    """
    folder = out / case.name / "log"
    fields: dict[str, Any] = {"status": "ok", "description": case.description, "log": str(folder.relative_to(out))}
    error: CosimError | None = None
    verdicts: dict[str, Verdict] = {}
    try:
        metadata = {
            "study": str(study.path),
            "study_sha256": study.sha256,
            "case": case.name,
            "seed": case.seed,
            "step": case.step,
            "start_time": case.start_time,
            "duration": case.duration,
            "settings": list(study.settings),
            "blocks": {b.name: b.metadata() for b in blocks},
            "audits": {k: v.table() for k, v in case.audits.items()},
            "versions": package_versions(),
        }
        master = Master(built, case.step, case.start_time, case.seed)
        n = ticks_for(case.duration, case.step)
        bar = ProgressBar(case.name) if progress else None
        timings = TickProfile() if profile else None
        record = case.record
        with Recorder(
            folder, built, recorded_patterns(case), record.decimation, record.chunk_rows, metadata
        ) as recorder:
            start = time.perf_counter()
            try:
                every_firing = n + 1 if check_contract else 0
                end = master.run(case.duration, recorder, bar, max(1, n // 500), timings, every_firing, fused)
                fields["sim_time_s"] = end.t_end - case.start_time
                fields["loop_time_s"] = end.loop_s
                fields["fused"] = end.fused
                if end.ended_by is not None:
                    fields.update(status="terminated", ended_by=end.ended_by, stopped_at_s=end.t_end)
            except RunError as exc:
                status = "interrupted" if isinstance(exc, Interrupted) else "failed"
                fields.update(status=status, error=str(exc), stopped_at_s=exc.time)
                fields["sim_time_s"] = (exc.time or case.start_time) - case.start_time
                error = exc
            finally:
                if bar is not None:
                    bar.close()
        fields["wall_time_s"] = time.perf_counter() - start  # the last parts' writing included
        if timings is not None:
            fields["profile"] = timings.as_dict()
        fields["rows"] = recorder.rows_written
        if fields["status"] in ("ok", "terminated"):
            try:
                log = load_log(folder)
                fields["metrics"] = {m.name: compute_metric(m, log) for m in case.metrics}
                if case.audits:
                    verdicts = run_audits(log, case.audits)
                    fields["audits_ok"] = all(v.ok for v in verdicts.values())
            except CosimError as exc:  # the case failed, its result and log kept
                fields.update(status="failed", error=f"metrics and audits: {exc}")
                error = exc
            except KeyboardInterrupt:  # the run is complete and recorded: only its figures are missing
                error = Interrupted("interrupted by the user while computing the metrics and audits")
                fields.update(status="interrupted", error=str(error))
    finally:
        with ctrl_c_noted() as late:  # the case's result stands: a Ctrl-C now stops the study after it
            for block in blocks:  # at once: a long study must not hold every case's FMU instances
                block.close()
    if late and error is None:
        error = Interrupted(f"interrupted by the user after case {case.name} ran (its results are complete)")
    return _CaseRun(CaseResult(**fields), verdicts, error)

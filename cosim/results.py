"""What a run produced, typed: a case's result, a study's result and a sweep's row.

Each has one ``to_json`` that writes its documented file (``summary.json``
for a study, ``sweep_run.json`` for a sweep's run) and a ``from_json`` that
reads it back. The ``summary.json`` contract (other tools rely on it):
``status`` ("ok"; "audit_failed": every case ran, but an audit did not give
the verdict its study expects; "failed"; or "interrupted": Ctrl-C, every
case that ran kept; a case's may also be "terminated": a block, such as an FMU with its
own stop condition, ended it cleanly, ``ended_by`` saying why), ``study`` (path), ``error`` (null or the
reason), ``sim_time_s``, ``wall_time_s``, ``cases`` (name ->
:meth:`CaseResult.to_json`), ``metrics`` (the comparisons across cases),
``audits`` (case -> audit -> verdict; may be empty), ``settings``,
``versions``, and ``report`` or ``report_error`` once the report is written.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from .audits import Verdict
from .errors import CosimError
from .recorder import Log, load_log

AUDIT_FAILED_EXIT = 3  # cosim run and cosim audit: the run is complete, an audit's verdict is not the expected one
Status = Literal["ok", "audit_failed", "failed", "interrupted"]
CaseStatus = Literal["ok", "failed", "terminated", "interrupted"]


class FrozenDict(dict):
    """A dict that refuses changes: a result's tables stay what the run wrote.

    A dict (not a mapping proxy) so that results pickle (a sweep's rows come
    back from worker processes) and ``json`` writes them as they are.
    """

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a result is read-only; use .replace() for a changed copy")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse  # type: ignore[assignment]
    __ior__ = _refuse  # type: ignore[assignment]

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __copy__(self) -> FrozenDict:
        return self

    def __deepcopy__(self, memo: dict) -> FrozenDict:
        return self


def _frozen(mapping: Mapping | None) -> FrozenDict:
    return mapping if isinstance(mapping, FrozenDict) else FrozenDict(mapping or {})


@dataclass(frozen=True)
class CaseResult:
    """One case's outcome: its status, its metrics and where its log is.

    ``error`` and ``stopped_at_s`` are set when the case failed (a run
    stopped at ``stopped_at_s``, or its metrics or audits could not be
    computed); ``ended_by`` and ``stopped_at_s`` when a block ended it cleanly
    (status "terminated": every row up to ``stopped_at_s`` recorded, metrics
    and audits computed on them); ``audits_ok`` when the case has audits:
    whether every one gave the verdict the study expects (``expect``);
    ``profile`` with ``cosim run --profile``.
    """

    status: CaseStatus
    description: str
    log: str  # the log folder, relative to the result folder
    metrics: Mapping[str, Any] = field(default_factory=dict)
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    loop_time_s: float = 0.0  # the master's ticks alone (wall_time_s less set-up, metrics and audits)
    fused: bool = False  # the ticks ran in the fused C loop (cosim.fused)
    rows: int = 0
    error: str | None = None
    stopped_at_s: float | None = None
    audits_ok: bool | None = None
    profile: Mapping[str, Any] | None = None
    ended_by: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "metrics", _frozen(self.metrics))

    def to_json(self) -> dict[str, Any]:
        """The case's entry in ``summary.json``: optional keys only when set."""
        out: dict[str, Any] = {
            "status": self.status,
            "description": self.description,
            "metrics": dict(self.metrics),
            "log": self.log,
        }
        if self.error is not None:
            out["error"] = self.error
        if self.ended_by is not None:
            out["ended_by"] = self.ended_by
        if self.stopped_at_s is not None:
            out["stopped_at_s"] = self.stopped_at_s
        out["sim_time_s"] = self.sim_time_s
        out["wall_time_s"] = self.wall_time_s
        out["loop_time_s"] = self.loop_time_s
        out["fused"] = self.fused
        if self.profile is not None:
            out["profile"] = dict(self.profile)
        out["rows"] = self.rows
        if self.audits_ok is not None:
            out["audits_ok"] = self.audits_ok
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CaseResult:
        """The case :meth:`to_json` wrote."""
        return cls(**{k: data[k] for k in cls.__dataclass_fields__ if k in data})


@dataclass(frozen=True)
class StudyResult:
    """The outcome of :func:`cosim.runner.run_study`: ``summary.json`` typed, with the logs' folders.

    ``exception`` is the error that ended the run (not written; ``error`` is
    its text). In a test (the ``cosim_run`` fixture), :meth:`assert_ok`,
    :meth:`case` and :meth:`log` are the usual way in.
    """

    study: str
    out_dir: Path
    status: Status = "ok"
    error: str | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    cases: Mapping[str, CaseResult] = field(default_factory=dict)
    comparisons: Mapping[str, Any] = field(default_factory=dict)  # "metrics" in summary.json
    audits: Mapping[str, Mapping[str, Verdict]] = field(default_factory=dict)
    settings: tuple[str, ...] = ()
    versions: Mapping[str, str] = field(default_factory=dict)
    report: str | None = None
    report_error: str | None = None
    logs: Mapping[str, Path] = field(default_factory=dict, compare=False)
    exception: CosimError | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("cases", "comparisons", "versions", "logs"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "audits", _frozen({c: _frozen(v) for c, v in self.audits.items()}))
        object.__setattr__(self, "settings", tuple(self.settings))

    @property
    def exit_code(self) -> int:
        """0 ok, 1 the run failed or was interrupted, 2 bad input, 3 an audit did not give its expected verdict."""
        if self.exception is not None:
            return self.exception.exit_code
        return AUDIT_FAILED_EXIT if self.status == "audit_failed" else 0

    def to_json(self) -> dict[str, Any]:
        """``summary.json``'s contents, in the contract's order."""
        out: dict[str, Any] = {
            "status": self.status,
            "study": self.study,
            "error": self.error,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "cases": {name: case.to_json() for name, case in self.cases.items()},
            "metrics": dict(self.comparisons),
            "audits": {c: {k: v.as_dict() for k, v in vs.items()} for c, vs in self.audits.items()},
            "settings": list(self.settings),
            "versions": dict(self.versions),
        }
        if self.report is not None:
            out["report"] = self.report
        if self.report_error is not None:
            out["report_error"] = self.report_error
        return out

    def write(self) -> Path:
        """Write ``summary.json`` into the result folder, atomically: a reader (or a second Ctrl-C)
        never finds half a summary."""
        path = self.out_dir / "summary.json"
        partial = path.with_name(f".summary.json.{os.getpid()}.tmp")
        partial.write_text(json.dumps(self.to_json(), indent=2) + "\n")
        os.replace(partial, path)
        return path

    @classmethod
    def from_json(cls, data: Mapping[str, Any], out_dir: Path | str) -> StudyResult:
        """The result a ``summary.json`` holds (its logs found under ``out_dir``)."""
        out = Path(out_dir)
        cases = {name: CaseResult.from_json(c) for name, c in data["cases"].items()}
        return cls(
            study=data["study"],
            out_dir=out,
            status=data["status"],
            error=data["error"],
            sim_time_s=data["sim_time_s"],
            wall_time_s=data["wall_time_s"],
            cases=cases,
            comparisons=data.get("metrics", {}),
            audits={c: {k: Verdict.from_dict(v) for k, v in vs.items()} for c, vs in data.get("audits", {}).items()},
            settings=tuple(data.get("settings", ())),
            versions=data.get("versions", {}),
            report=data.get("report"),
            report_error=data.get("report_error"),
            logs={name: out / c.log for name, c in cases.items() if c.rows},
        )

    @classmethod
    def read(cls, out_dir: Path | str) -> StudyResult:
        """The result in a folder ``cosim run`` wrote."""
        out = Path(out_dir)
        return cls.from_json(json.loads((out / "summary.json").read_text()), out)

    def _repr_html_(self) -> str:
        from .display import result_html

        return result_html(self)

    def replace(self, **changes: Any) -> StudyResult:
        """A copy with ``changes`` (the result is frozen)."""
        return replace(self, **changes)

    # --- in tests ------------------------------------------------------------

    def assert_ok(self) -> None:
        """Raise AssertionError with the run's error if it did not succeed."""
        if self.status == "audit_failed":
            unexpected = [f"{c}: {v.describe()}" for c, vs in self.audits.items() for v in vs.values() if not v.ok]
            raise AssertionError(f"study {self.study}: audits not as expected: " + " | ".join(unexpected))
        if self.status != "ok":
            raise AssertionError(f"study {self.study} failed: {self.error}")

    def case(self, name: str | None = None) -> CaseResult:
        """A case's result (the only case's if there is one)."""
        return self.cases[self._only(name, self.cases, "cases")]

    def log(self, case: str | None = None) -> Log:
        """A case's recorded log."""
        return load_log(self.logs[self._only(case, self.logs, "logs for")])

    @staticmethod
    def _only(name: str | None, names: Mapping, what: str) -> str:
        if name is not None:
            if name not in names:
                raise KeyError(f"no case '{name}'; the study has {what} {sorted(names)}")
            return name
        if len(names) != 1:
            raise KeyError(f"the study has {what} {sorted(names)}: name one")
        return next(iter(names))


@dataclass(frozen=True)
class SweepRow:
    """One sweep run's outcome, as ``sweep_run.json`` holds it (with the run's settings)."""

    run_id: str
    status: Status = "failed"
    error: str | None = None
    metrics: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # case -> metric -> value
    audits_ok: Mapping[str, bool | None] = field(default_factory=dict)
    comparisons: Mapping[str, Any] = field(default_factory=dict)
    wall_time_s: float = float("nan")
    resumed: bool = False  # found finished in its folder, not run again (not written)

    def __post_init__(self) -> None:
        for name in ("metrics", "audits_ok", "comparisons"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    @classmethod
    def of(cls, run_id: str, result: StudyResult) -> SweepRow:
        """The row of a study run (its wall time is set by the sweep)."""
        return cls(
            run_id,
            result.status,
            result.error,
            metrics={name: c.metrics for name, c in result.cases.items()},
            audits_ok={name: c.audits_ok for name, c in result.cases.items()},
            comparisons=result.comparisons,
        )

    def to_json(self) -> dict[str, Any]:
        """``sweep_run.json``'s contents (without the settings, which the sweep adds)."""
        out: dict[str, Any] = {"run_id": self.run_id, "status": self.status, "error": self.error}
        if self.metrics or self.status == "ok":
            out["metrics"] = {c: dict(m) for c, m in self.metrics.items()}
            out["audits_ok"] = dict(self.audits_ok)
            out["comparisons"] = dict(self.comparisons)
        out["wall_time_s"] = self.wall_time_s
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any], resumed: bool = False) -> SweepRow:
        """The row :meth:`to_json` wrote."""
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data and k != "resumed"}
        return cls(**known, resumed=resumed)
